"""``fapcodec analyze``: a rendered clip in, a parameter CSV out; bad input -> exit 2."""

from __future__ import annotations

from fractions import Fraction

import numpy as np
import pytest
from cli_assertions import assert_ok, assert_user_error
from click.testing import CliRunner
from fapcodec_cli.main import main

from fapcodec.camera import Camera
from fapcodec.params import read_parameter_csv, write_parameter_csv
from fapcodec.scene import Scene
from fapcodec.synthesis import talking
from fapcodec.video import Y4MWriter

SIZE = (176, 144)
FRAMES = 3
GLOBAL_COLUMNS = ("tx", "ty", "tz", "fap48", "fap49", "fap50")


def run(*args):
    # the clips are QCIF: analysed at their own size, not conformed to the default CIF
    return CliRunner().invoke(main, ["analyze", "--quiet", "--size", "176x144", *map(str, args)])


@pytest.fixture(scope="module")
def truth(model):
    return talking(model.layout, FRAMES, 12.5)


@pytest.fixture(scope="module")
def clip(gl, model, truth, tmp_path_factory):
    """Three frames of the talking script rendered at 176x144 into a y4m."""
    from fapcodec.pipeline.sequence import render_sequence

    path = tmp_path_factory.mktemp("analyze") / "in.y4m"
    render_sequence(Scene(model, Camera.for_size(*SIZE)), truth, path, Fraction(25, 2))
    return path


@pytest.mark.slow
def test_analyze_writes_one_row_per_frame(gl_checked, model, clip, truth, tmp_path):
    out = tmp_path / "out.csv"
    result = run(clip, "--faps", out, "--verbose")
    assert_ok(result)
    assert f"analysed {FRAMES} frames" in result.stdout
    frame_lines = [line for line in result.stderr.splitlines() if line.startswith("frame ")]
    assert [line.split(":")[0] for line in frame_lines] == ["frame 0", "frame 1", "frame 2"]
    assert all("iterations per level" in line and "residual" in line for line in frame_lines)
    header = out.read_text().splitlines()[0].split(",")
    assert header == ["frame", *model.layout.columns]
    values = read_parameter_csv(out, model.layout)
    assert values.shape == (FRAMES, len(model.layout))
    # the clip barely moves (0.2 mm, 0.004 of a FAP): the tolerances are tight enough to
    # tell an estimate from the neutral start
    np.testing.assert_allclose(values[:, :3], truth[:, :3], atol=0.1)
    np.testing.assert_allclose(values[:, 3:], truth[:, 3:], atol=0.02)


@pytest.mark.slow
def test_analyze_is_quiet_without_verbose(gl_checked, clip, tmp_path):
    result = run(clip, "--faps", tmp_path / "out.csv", "--max-iterations", "2")
    assert_ok(result)
    assert not any(line.startswith("frame ") for line in result.output.splitlines())


@pytest.mark.slow
def test_global_only_leaves_every_other_fap_at_zero(gl_checked, model, clip, tmp_path):
    out = tmp_path / "out.csv"
    assert_ok(run(clip, "--faps", out, "--global-only"))
    values = read_parameter_csv(out, model.layout)
    assert values.shape == (FRAMES, len(model.layout))
    for k, column in enumerate(model.layout.columns):
        if column not in GLOBAL_COLUMNS:
            assert not values[:, k].any(), column
    assert values[:, :3].any()  # the pose was estimated


@pytest.mark.slow
def test_init_csv_gives_the_first_start(gl_checked, model, clip, truth, tmp_path):
    init = tmp_path / "init.csv"
    start = model.layout.zeros(2)
    start[:, model.layout.index("tx")] = 1.0
    write_parameter_csv(init, model.layout, start)
    out = tmp_path / "out.csv"
    assert_ok(run(clip, "--faps", out, "--init", init, "--levels", "2"))
    values = read_parameter_csv(out, model.layout)
    assert values.shape == (FRAMES, len(model.layout))
    # frame 0 starts 1 mm off and still converges to the truth
    assert abs(values[0, 0] - truth[0, 0]) < 0.1


@pytest.mark.slow
def test_init_row_is_where_the_estimate_starts(gl_checked, model, clip, truth, tmp_path):
    """With --global-only every other FAP keeps its start: the --init row's brow value."""
    layout = model.layout
    init = tmp_path / "init.csv"
    init.write_text("frame,tx,fap31\n0,1.0,0.05\n1,0,0\n")
    out = tmp_path / "out.csv"
    assert_ok(run(clip, "--faps", out, "--init", init, "--global-only"))
    values = read_parameter_csv(out, layout)
    assert np.all(values[:, layout.fap_index(31)] == 0.05)  # the second init row is unused
    others = [k for k, c in enumerate(layout.columns) if c not in (*GLOBAL_COLUMNS, "fap31")]
    assert not values[:, others].any()
    assert abs(values[0, 0] - truth[0, 0]) < 0.1  # despite the brow offset


def test_malformed_init_csv_is_a_user_error(gl_checked, clip, tmp_path):
    init = tmp_path / "bad.csv"
    init.write_text("frame,tx\n0,abc\n")
    out = tmp_path / "out.csv"
    assert_user_error(run(clip, "--faps", out, "--init", init), "bad.csv", "not a number")
    assert not out.exists()


@pytest.mark.parametrize("name", ["notes.txt", "notes.y4m"])
def test_a_text_file_is_not_a_video(tmp_path, name):
    video = tmp_path / name
    video.write_text("this is not a video\n" * 20)
    out = tmp_path / "out.csv"
    assert_user_error(run(video, "--faps", out), name)
    assert not out.exists()


def test_missing_video_is_a_usage_error(tmp_path):
    assert_user_error(run(tmp_path / "missing.y4m", "--faps", tmp_path / "o.csv"), "missing.y4m")


def test_too_small_video_is_refused(tmp_path):
    video = tmp_path / "tiny.y4m"
    with Y4MWriter(video, 32, 32, Fraction(25, 2)) as writer:
        writer.write(np.full((32, 32, 3), 128, np.uint8))
    out = tmp_path / "out.csv"
    assert_user_error(run(video, "--faps", out), "too small", "32x32")
    assert not out.exists()


def test_output_over_the_input_is_refused(clip):
    before = clip.read_bytes()
    assert_user_error(run(clip, "--faps", clip), "also an input")
    assert clip.read_bytes() == before


def test_bad_levels_is_a_usage_error(clip, tmp_path):
    assert_user_error(run(clip, "--faps", tmp_path / "o.csv", "--levels", "0"), "--levels")


@pytest.mark.slow
def test_a_bad_output_path_fails_before_the_analysis(gl_checked, clip, tmp_path, monkeypatch):
    import fapcodec_cli.analyze

    def analysis_started(*_args, **_kwargs):
        raise AssertionError("the analysis ran before the output path was checked")

    monkeypatch.setattr(fapcodec_cli.analyze, "analyse", analysis_started)
    missing = tmp_path / "missing" / "out.csv"
    assert_user_error(run(clip, "--faps", missing), "does not exist")
