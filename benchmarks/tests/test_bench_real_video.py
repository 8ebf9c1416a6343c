"""``make bench-real``: a clip through encode, the yardstick and the classic codecs, its
tables, its contact sheet and the README region made from its JSON."""

from __future__ import annotations

import json
import subprocess

import pytest

from benchmarks.clip import FAPCODEC
from benchmarks.docs_figures import REGION, ROOT, Results, real_video_tables, rewrite
from benchmarks.real_video import clip_results, print_table
from benchmarks.sheet import sheet_size


@pytest.fixture(scope="module")
def bench(tmp_path_factory):
    """The bench's results on a 4-frame synthetic head and on a missing clip."""
    tmp = tmp_path_factory.mktemp("bench")
    clip = tmp / "head.y4m"
    synth = ["synth", "--script", "talking", "--frames", "4", "--size", "176x144"]
    subprocess.run([str(FAPCODEC), *synth, "-o", str(clip), "--quiet"], check=True)
    work = tmp / "work"
    work.mkdir()
    results = {
        "head": clip_results(clip, work, sheets=tmp),
        "broken": clip_results(tmp / "no.y4m", work, sheets=tmp),
    }
    return tmp, results


@pytest.mark.slow
def test_a_clip_goes_through_encode_and_the_yardstick(gl, bench, capsys):
    _, results = bench
    head = results["head"]
    assert head["frames"] == 4 and head["held_frames"] == 0
    assert 0 < head["payload_kbit_per_s"] < head["total_kbit_per_s"]
    fapcodec, floor = head["fapcodec"], head["floor"]
    assert fapcodec["facial_psnr_db"] > 30.0  # the model coding itself
    assert fapcodec["silhouette_psnr_db"] > 30.0 and fapcodec["psnr_db"] > 30.0
    assert floor["identical_frames"] == 1  # frame 0 is the reference's own
    for codec, crf in (("x265", 51), ("AV1", 63)):
        assert head[codec]["crf"] == crf
        assert 0 < head[codec]["inter_kbit_per_s"] < head[codec]["total_kbit_per_s"]
        assert 10 < head[codec]["facial_psnr_db"] < 99
    x0, y0, x1, y1 = head["face_box"]
    assert 0 <= x0 < x1 <= 352 and 0 <= y0 < y1 <= 288
    # the landmarks find the head in every frame of the reference and of each decoded video
    for video in ("fapcodec", "x265", "AV1"):
        expression = head[video]["expression"]
        assert expression["mouth_opening"]["frames"] == expression["eye_opening"]["frames"] == 4
    assert results["broken"]["failure"].startswith("encode: exit 2")
    print_table(results)
    table = capsys.readouterr().out
    assert "head" in table and "broken" in table and "failed" in table
    assert "Expression fidelity" in table


@pytest.mark.slow
def test_the_contact_sheet_has_every_row_and_frame(gl, bench):
    import cv2

    tmp, results = bench
    head = results["head"]
    assert head["sheet_frames"] == [0, 1, 2, 3]
    sheet = cv2.imread(str(tmp / head["sheet"]))
    width, height = sheet_size(3, 4, 352, 288)  # reference, fapcodec, AV1
    assert sheet.shape == (height, width, 3)


@pytest.mark.slow
def test_the_readme_region_is_rewritten_from_the_json(gl, bench, tmp_path):
    _, results = bench
    (tmp_path / "real_video.json").write_text(json.dumps(results))
    opening, closing = "<!-- figures:real_video -->", "<!-- /figures:real_video -->"
    text = f"# title\n\nbefore\n{opening}\n| old | table |\n{closing}\nafter\n"
    new, report = rewrite(text, Results(tmp_path))
    assert report.updated == ["real_video"] and not report.failed
    assert new.startswith("# title\n\nbefore\n" + opening + "\n| clip |")
    assert new.endswith(closing + "\nafter\n") and "| old |" not in new
    assert real_video_tables(results) in new
    head = results["head"]
    assert f"**{head['fapcodec']['facial_psnr_db']:.1f}**" in new
    assert "| broken | failed: encode: exit 2" in new
    assert "| clip | fapcodec mouth | fapcodec eyes |" in new  # the expression rows
    assert rewrite(new, Results(tmp_path))[0] == new  # a second run changes nothing


def test_the_readme_has_the_real_video_region():
    text = (ROOT / "README.md").read_text()
    assert "real_video" in [match["name"] for match in REGION.finditer(text)]
