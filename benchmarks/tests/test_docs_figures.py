"""``make docs-figures``: marked regions of the docs rewritten from benchmarks/results."""

from __future__ import annotations

import json

import pytest

from benchmarks import docs_figures
from benchmarks.docs_figures import RENDERERS, Results, main, rewrite

DOC = """# A doc

Before.

<!-- figures:numbers -->
| old | table |
|---|---|
| 1 | 2 |
<!-- /figures:numbers -->

Between.

<!-- figures:absent -->
kept as it is
<!-- /figures:absent -->

<!-- figures:nobody -->
also kept
<!-- /figures:nobody -->

After: a marker quoted in a sentence, `<!-- figures:numbers -->`, is no marker.
"""


def numbers(results: Results) -> str:
    value = results["numbers.json"]["value"]
    return f"| value |\n|---|\n| {value:.2f} |\n"


def absent(results: Results) -> str:
    return str(results["absent.json"]["value"])


RENDER = {"numbers": numbers, "absent": absent}


@pytest.fixture
def results(tmp_path):
    directory = tmp_path / "results"
    directory.mkdir()
    (directory / "numbers.json").write_text(json.dumps({"value": 3.14159}))
    return Results(directory)


def test_a_region_is_replaced_between_its_markers_and_the_rest_stays(results):
    new, report = rewrite(DOC, results, RENDER)
    assert report.updated == ["numbers"] and report.unmatched == []
    assert "| old | table |" not in new
    expected = "<!-- figures:numbers -->\n| value |\n|---|\n| 3.14 |\n<!-- /figures:numbers -->"
    assert expected in new
    assert new.startswith("# A doc\n\nBefore.\n\n")
    assert "\nBetween.\n" in new and new.endswith("is no marker.\n")
    # a second run changes nothing
    again, _ = rewrite(new, results, RENDER)
    assert again == new


def test_a_region_whose_json_is_missing_is_left_as_it_is_and_reported(results):
    new, report = rewrite(DOC, results, RENDER)
    assert report.missing == [("absent", "absent.json")]
    assert "<!-- figures:absent -->\nkept as it is\n<!-- /figures:absent -->" in new
    # a missing file alone is no failure: the bench may not have run yet
    only_absent = DOC[DOC.index("<!-- figures:absent") : DOC.index("<!-- figures:nobody")]
    assert not rewrite(only_absent, results, RENDER)[1].failed


def test_an_unknown_region_is_reported_and_fails(results):
    new, report = rewrite(DOC, results, RENDER)
    assert report.unknown == ["nobody"]
    assert "<!-- figures:nobody -->\nalso kept\n<!-- /figures:nobody -->" in new
    assert report.failed


def test_a_marker_without_its_pair_is_reported(results):
    _, report = rewrite("<!-- figures:numbers -->\n| x |\n", results, RENDER)
    assert report.updated == [] and report.unmatched == ["<!-- figures:numbers -->"]
    assert report.failed


def test_main_rewrites_the_files_and_returns_failure_for_an_unknown_region(
    tmp_path, results, monkeypatch, capsys
):
    (tmp_path / "docs").mkdir()
    (tmp_path / "README.md").write_text(DOC)
    (tmp_path / "docs" / "X.md").write_text("<!-- figures:numbers -->\n<!-- /figures:numbers -->\n")
    monkeypatch.setattr(docs_figures, "RENDERERS", RENDER)
    status = main(["--root", str(tmp_path), "--results", str(results.directory)])
    out = capsys.readouterr().out
    assert status == 1
    assert "README.md: figures:nobody has no renderer" in out
    assert "README.md: figures:absent left as it is" in out and "absent.json is missing" in out
    assert "| 3.14 |" in (tmp_path / "docs" / "X.md").read_text()
    assert "kept as it is" in (tmp_path / "README.md").read_text()


def test_every_region_of_the_docs_has_a_renderer():
    for path in docs_figures.documents(docs_figures.ROOT):
        _, report = rewrite(path.read_text(), Results(docs_figures.RESULTS), RENDERERS)
        assert not report.failed, (path, report)


def test_the_renderers_read_the_committed_results():
    results = Results(docs_figures.RESULTS)
    for name, render in RENDERERS.items():
        try:
            body = render(results)
        except docs_figures.MissingResultsError:
            continue
        assert body.startswith("|") and "nan" not in body, name


def test_the_presets_table_has_a_row_per_preset(tmp_path):
    stages = {"model": 0.1, "render": 0.5}
    talking = {
        "frames_per_second": 1.5,
        "median_psnr_db": 64.3,
        "mean_fap_error_percent": 0.7,
        "steps_per_frame": 25.0,
        "seconds_per_frame_by_stage": stages,
        "table1_mean_error_percent": 0.096,
    }
    clip = {
        "frames": 40,
        "analysis_frames_per_second": 2.5,
        "encode_frames_per_second": 2.0,
        "decode_frames_per_second": 40.0,
        "decode_steady_frames_per_second": 55.0,
        "steps_per_frame": 6.0,
        "facial_psnr_db": 31.25,
        "payload_kbit_per_s": 0.4,
    }
    presets = {
        "fast": {"settings": {"max_iterations": 1, "stall": 0.01}, "talking": talking},
        "precise": {"settings": {}, "talking": talking},
    }
    lower = {**clip, "facial_psnr_db": 30.75, "analysis_frames_per_second": 9.5}
    lower["decode_frames_per_second"] = 30.0
    lower["decode_steady_frames_per_second"] = 50.0
    presets["fast"]["clips"] = {"suzie_qcif": lower, "vtc1nw": clip}
    presets["precise"]["clips"] = {"suzie_qcif": clip, "vtc1nw": clip}
    figures = {"talking_frames": 100, "clip_frames": 40, "presets": presets}
    (tmp_path / "presets.json").write_text(json.dumps(figures))
    body = RENDERERS["presets"](Results(tmp_path))
    rows = [line for line in body.splitlines() if line.startswith("| `")]
    assert [r.split(" | ")[0] for r in rows] == ["| `fast`", "| `precise`"] * 2
    assert "max_iterations=1, stall=0.01" in rows[0] and "0.096 %" in rows[1]
    assert "none (the paper's analysis)" in rows[1]
    # the median speed over the clips, and the mean and worst shortfall from precise
    # and the fixed cost: 20 s less 39 frames at 9.5 and at 2.5 frames/s, median 10.1 s
    assert "6.00 (2.00; 10.1 s fixed)" in rows[0] and "-0.25 dB, -0.50 dB (suzie_qcif)" in rows[0]
    clip_rows = [line for line in body.splitlines() if line.startswith("| suzie")]
    assert clip_rows == ["| suzie_qcif | 30.75 dB, 9.50 (2.00) | 31.25 dB, 2.50 (2.00) |"]
    # decoding, pooled over every preset's streams: the median and the slowest, end to end
    # and once the scene is built
    assert "median 40.0 frames/s end to end, slowest 30.0" in body
    assert "once a stream), median 55.0, slowest 50.0." in body
    # the README's summary: fast's speed over precise's, clip by clip (9.5 / 2.5 and 2.5 /
    # 2.5: median 2.4), and the same shortfall
    summary = RENDERERS["presets_summary"](Results(tmp_path))
    rows = [line for line in summary.splitlines() if line.startswith("| `")]
    assert rows[0] == "| `fast` | 6.00 (2.00) | 2.4 (1.0) | -0.25 dB, -0.50 dB (suzie_qcif) |"
    assert rows[1] == "| `precise` | 2.50 (2.00) | - | - |"


def test_the_fast_variants_table_sets_each_against_precise(tmp_path):
    def clip(db: float, speed: float) -> dict:
        return {
            "frames": 40,
            "analysis_frames_per_second": speed,
            "encode_frames_per_second": speed / 2,
            "facial_psnr_db": db,
        }

    precise = {"suzie_qcif": clip(24.5, 1.0), "vtc1nw": clip(27.75, 1.0)}
    fast = {"suzie_qcif": clip(24.75, 8.0), "vtc1nw": clip(27.5, 10.0)}
    presets = {
        "clip_frames": 40,
        "presets": {"precise": {"clips": precise}, "fast": {"clips": fast}},
    }
    variants = {
        "one level": {
            "changes": {"max_levels": 1},
            "clips": {"suzie_qcif": clip(24.0, 12.0), "vtc1nw": clip(27.75, 14.0)},
        },
    }
    (tmp_path / "presets.json").write_text(json.dumps(presets))
    measured = {"clip_frames": 40, "variants": variants}
    (tmp_path / "fast_variants.json").write_text(json.dumps(measured))
    body = RENDERERS["fast_variants"](Results(tmp_path))
    rows = [line for line in body.splitlines() if line.startswith("| ") and "---" not in line]
    assert rows[1] == "| one level | -0.25 dB, -0.50 dB (suzie_qcif) |"
    # fast's own row is make bench's
    assert rows[2] == "| `fast` | +0.00 dB, -0.25 dB (vtc1nw) |"
    # clips of another length are not set against each other
    (tmp_path / "fast_variants.json").write_text(json.dumps({**measured, "clip_frames": 100}))
    with pytest.raises(ValueError, match="one length"):
        RENDERERS["fast_variants"](Results(tmp_path))


def test_the_retexture_table_sets_the_bound_beside_the_classic_codecs(tmp_path):
    def figures(facial, gain):
        return {"facial_psnr_db": facial, "psnr_db": facial, "changed_gain_over_floor_db": gain}

    bound = {
        "suzie_qcif": {
            "frames": 10,
            "floor": figures(20.0, 0.0),
            "stream": figures(23.5, 4.25),
            "every 25": figures(24.0, 5.0),
            "every 5": figures(26.0, 9.0),
        }
    }
    real = {"suzie_qcif": {"x265": figures(28.25, 12.0), "AV1": figures(30.0, 14.5)}}
    (tmp_path / "retexture.json").write_text(json.dumps(bound))
    (tmp_path / "real_video.json").write_text(json.dumps(real))
    body = RENDERERS["retexture"](Results(tmp_path))
    row = next(line for line in body.splitlines() if line.startswith("| suzie"))
    cells = ["23.50 (+4.2)", "24.00 (+5.0)", "26.00 (+9.0)", "28.25 (+12.0)", "30.00 (+14.5)"]
    assert row == "| suzie_qcif | " + " | ".join(cells) + " |"
