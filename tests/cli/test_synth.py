"""``fapcodec synth`` and the parameter scripts it renders."""

from __future__ import annotations

import os
import stat
from fractions import Fraction

import numpy as np
import pytest
from cli_assertions import assert_ok, assert_user_error
from click.testing import CliRunner
from fapcodec_cli.main import main

from fapcodec.errors import InputError
from fapcodec.params import read_parameter_csv, write_parameter_csv
from fapcodec.synthesis import TABLE1, load_script, table1, talking
from fapcodec.video import open_video, rgb_to_luma

EYELID_FAPS = (19, 20, 21, 22)


def run(*args):
    result = CliRunner().invoke(main, ["synth", "--quiet", *map(str, args)])
    return result


# --- the scripts (no GL) -----------------------------------------------------------------


def test_table1_script(model):
    layout = model.layout
    values = table1(layout)
    assert values.shape == (2, len(layout))
    assert not values[0].any()
    changed = {layout.columns[i] for i in np.flatnonzero(values[1])}
    assert changed == {f"fap{f}" for f in TABLE1}
    assert len(changed) == 10
    assert values[1, layout.fap_index(3)] == 0.4
    assert values[1, layout.fap_index(13)] == -0.7


@pytest.fixture(scope="module")
def talking_values(model):
    return talking(model.layout, 100, 12.5)


def test_talking_starts_neutral_and_moves_every_parameter(model, talking_values):
    values = talking_values
    layout = model.layout
    assert values.shape == (100, len(layout))
    assert not values[0].any()
    moving = np.abs(values).max(axis=0)
    still = [c for c, m in zip(layout.columns, moving, strict=True) if m <= 0.01]
    assert not still
    assert np.abs(values[:, 3:]).max() <= 1.0
    assert np.abs(values[:, :3]).max() < 20.0  # mm: the head wanders a little


def test_talking_is_deterministic(model, talking_values):
    np.testing.assert_array_equal(talking(model.layout, 100, 12.5), talking_values)


def test_talking_is_a_function_of_time(model, talking_values):
    """The same instants at a doubled frame rate give the same values."""
    fast = talking(model.layout, 200, 25.0)
    np.testing.assert_allclose(fast[::2], talking_values, atol=1e-6)


def test_talking_changes_moderately_between_frames(model, talking_values):
    layout = model.layout
    step = np.abs(np.diff(talking_values, axis=0)).max(axis=0)
    for column, change in zip(layout.columns, step, strict=True):
        if column in ("tx", "ty", "tz"):
            assert change < 1.5, (column, change)  # mm per frame at 12.5 Hz
        elif int(column[3:]) in EYELID_FAPS:
            # a blink closes the eye within about 0.15 s: two frames at 12.5 Hz
            assert change < 0.6, (column, change)
        else:
            assert change < 0.35, (column, change)


def test_talking_blinks(model, talking_values):
    lid = talking_values[:, model.layout.fap_index(19)]
    closed = lid > 0.8
    assert closed.any()
    starts = np.flatnonzero(closed[1:] & ~closed[:-1])
    assert len(starts) >= 2


def test_load_script(model, tmp_path):
    layout = model.layout
    np.testing.assert_array_equal(load_script("table1", layout, None, 12.5), table1(layout))
    assert load_script("talking", layout, 7, 12.5).shape == (7, len(layout))
    assert load_script("talking", layout, None, 12.5).shape == (100, len(layout))
    path = tmp_path / "s.csv"
    write_parameter_csv(path, layout, talking(layout, 5, 12.5))
    assert load_script(str(path), layout, 3, 12.5).shape == (3, len(layout))
    with pytest.raises(InputError, match="fewer than"):
        load_script(str(path), layout, 6, 12.5)
    with pytest.raises(InputError, match="exactly 2"):
        load_script("table1", layout, 5, 12.5)
    with pytest.raises(InputError, match="unknown script"):
        load_script("dancing", layout, None, 12.5)
    with pytest.raises(InputError, match=r"missing\.csv does not exist"):
        load_script(str(tmp_path / "missing.csv"), layout, None, 12.5)
    stream_by_mistake = tmp_path / "stream.csv"
    stream_by_mistake.write_bytes(b"FAPC\x89\xff\x00")
    with pytest.raises(InputError, match=r"stream\.csv is not a parameter CSV: it is not text"):
        load_script(str(stream_by_mistake), layout, None, 12.5)


# --- the command -------------------------------------------------------------------------


def test_synth_table1_y4m_with_truth(gl_checked, tmp_path, model, renderer, scene):
    out, truth = tmp_path / "out.y4m", tmp_path / "t.csv"
    assert_ok(run("--script", "table1", "-o", out, "--truth", truth))
    video = open_video(out)
    assert (video.width, video.height) == (352, 288)
    assert video.frame_count == 2
    assert video.fps == Fraction(25, 2)
    np.testing.assert_array_equal(read_parameter_csv(truth, model.layout), table1(model.layout))
    # the frames are what the renderer draws (up to 4:2:0 and rounding)
    luma = list(video.frames_luma())
    expected = [renderer.render(scene.vertices(row)).colour_uint8() for row in table1(model.layout)]
    for got, want in zip(luma, expected, strict=True):
        assert np.abs(got - rgb_to_luma(want)).mean() < 1.0
    assert np.abs(luma[1] - luma[0]).mean() > 1.0


def test_synth_talking_mp4(gl_checked, tmp_path):
    out = tmp_path / "out.mp4"
    result = run("--script", "talking", "--frames", 6, "--size", "176x144", "--fps", 25, "-o", out)
    assert_ok(result)
    video = open_video(out)
    assert video.frame_count == 6
    assert (video.width, video.height) == (176, 144)
    assert video.fps == 25
    frames = list(video.frames_rgb())
    assert len(frames) == 6 and frames[0].shape == (144, 176, 3)


def test_synth_png_directory(gl_checked, tmp_path, renderer, scene):
    out = tmp_path / "frames"
    assert_ok(run("--script", "table1", "-o", out))
    names = sorted(p.name for p in out.iterdir())
    assert names == ["frame_000000.png", "frame_000001.png"]
    video = open_video(out)
    first = next(iter(video.frames_rgb()))
    # lossless: the first frame is exactly the neutral render
    np.testing.assert_array_equal(
        first, renderer.render(scene.vertices(scene.layout.zeros())).colour_uint8()
    )
    # running again replaces the directory
    assert_ok(run("--script", "table1", "--size", "176x144", "-o", out))
    assert open_video(out).width == 176


def test_synth_csv_script_round_trip(gl_checked, tmp_path, model):
    layout = model.layout
    values = talking(layout, 4, 12.5)
    values[2, layout.index("tx")] = 3.5
    script, truth = tmp_path / "script.csv", tmp_path / "truth.csv"
    write_parameter_csv(script, layout, values)
    out = tmp_path / "out.y4m"
    assert_ok(run("--script", script, "--size", "176x144", "-o", out, "--truth", truth))
    assert open_video(out).frame_count == 4
    np.testing.assert_array_equal(
        read_parameter_csv(truth, layout), read_parameter_csv(script, layout)
    )


# --- bad input ---------------------------------------------------------------------------


@pytest.fixture
def bad_csv(tmp_path):
    path = tmp_path / "bad.csv"
    path.write_text("frame,fap3\n0,0.1\n1,oops\n")
    return path


def test_unknown_script_name(tmp_path):
    assert_user_error(run("--script", "dancing", "-o", tmp_path / "o.y4m"), "dancing")
    assert not (tmp_path / "o.y4m").exists()


@pytest.mark.parametrize("size", ["3x3", "abc", "353x288", "0x0"])
def test_bad_size(tmp_path, size):
    line = assert_user_error(run("--size", size, "-o", tmp_path / "o.y4m"))
    assert "--size" in line
    assert not list(tmp_path.iterdir())


@pytest.mark.parametrize("fps", ["0", "-5", "abc", "1/0"])
def test_bad_fps(tmp_path, fps):
    assert_user_error(run("--fps", fps, "-o", tmp_path / "o.y4m"), "--fps")


def test_output_in_missing_directory(gl, tmp_path):
    out = tmp_path / "missing" / "out.y4m"
    assert_user_error(run("--script", "table1", "--size", "176x144", "-o", out), "missing")
    assert not (tmp_path / "missing").exists()


def test_malformed_csv_script(tmp_path, bad_csv):
    line = assert_user_error(run("--script", bad_csv, "-o", tmp_path / "o.y4m"))
    assert ":3:" in line and "oops" in line
    assert not (tmp_path / "o.y4m").exists()


def test_frames_with_table1(tmp_path):
    assert_user_error(run("--script", "table1", "--frames", 5, "-o", tmp_path / "o.y4m"), "2")


def test_failed_run_leaves_existing_output_untouched(tmp_path, bad_csv):
    out = tmp_path / "existing.y4m"
    sentinel = b"precious bytes that must survive\x00\x01"
    out.write_bytes(sentinel)
    assert_user_error(run("--script", bad_csv, "-o", out))
    assert out.read_bytes() == sentinel
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.csv", "existing.y4m"]


def test_unsupported_output_format(gl, tmp_path):
    unsupported = tmp_path / "out.avi"
    assert_user_error(run("--script", "table1", "--size", "176x144", "-o", unsupported), ".avi")
    assert not list(tmp_path.iterdir())  # no temporary left behind either


def test_failed_truth_leaves_existing_output_untouched(gl, tmp_path):
    out = tmp_path / "existing.y4m"
    sentinel = b"precious"
    out.write_bytes(sentinel)
    truth = tmp_path / "missing" / "t.csv"
    assert_user_error(run("--script", "table1", "--size", "176x144", "-o", out, "--truth", truth))
    assert out.read_bytes() == sentinel


def current_umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


@pytest.mark.parametrize("name", ["out.y4m", "truth.csv", "frames"])
def test_outputs_get_normal_permissions(gl, tmp_path, name):
    video = tmp_path / ("frames" if name == "frames" else "out.y4m")
    truth = tmp_path / "truth.csv"
    assert_ok(run("--script", "table1", "--size", "176x144", "-o", video, "--truth", truth))
    target = tmp_path / name
    mode = stat.S_IMODE(target.stat().st_mode)
    expected = (0o777 if target.is_dir() else 0o666) & ~current_umask()
    assert mode == expected, f"{oct(mode)} != {oct(expected)}"


def test_output_equal_to_script_is_refused(tmp_path, model):
    script = tmp_path / "script.csv"
    write_parameter_csv(script, model.layout, model.layout.zeros(2))
    before = script.read_bytes()
    assert_user_error(run("--script", script, "-o", script), "input")
    assert script.read_bytes() == before


def test_truth_equal_to_output_is_refused(tmp_path):
    out = tmp_path / "o.csv"
    assert_user_error(run("--script", "table1", "-o", out, "--truth", out), "named twice")
    assert not out.exists()
