"""``fapcodec encode --preset`` and ``analyze --preset``: the stream names its preset,
decodes like any other, and a preset that does not exist is one line and exit code 2."""

from __future__ import annotations

import json
from fractions import Fraction

import numpy as np
import pytest
from cli_assertions import assert_ok, assert_user_error
from cli_assertions import run as run_loud
from cli_assertions import run_quiet as run

from fapcodec.camera import Camera
from fapcodec.coding import read_stream
from fapcodec.params import read_parameter_csv, write_parameter_csv
from fapcodec.scene import Scene
from fapcodec.synthesis import talking

SIZE = (176, 144)
FRAMES = 3


@pytest.fixture(scope="module")
def clip(gl, model, tmp_path_factory):
    """Three frames of the talking head at 176x144."""
    from fapcodec.pipeline.sequence import render_sequence

    path = tmp_path_factory.mktemp("presets") / "clip.y4m"
    values = talking(model.layout, FRAMES, 12.5)
    render_sequence(Scene(model, Camera.for_size(*SIZE)), values, path, Fraction(25, 2))
    return path


def info_json(stream) -> dict:
    from click.testing import CliRunner
    from fapcodec_cli.main import main

    result = CliRunner().invoke(main, ["info", "--json", str(stream)])
    assert_ok(result)
    return json.loads(result.stdout)


@pytest.mark.slow
def test_a_fast_stream_decodes_and_info_names_its_preset(gl_checked, model, clip, tmp_path):
    stream, raw = tmp_path / "fast.fapc", tmp_path / "fast.csv"
    result = run("encode", clip, "--size", "176x144", "-o", stream, "--preset", "fast")
    assert_ok(result)
    assert ", preset fast" in result.stdout
    video, decoded_csv = tmp_path / "decoded.y4m", tmp_path / "decoded.csv"
    assert_ok(run("decode", stream, "-o", video, "--faps", decoded_csv))
    decoded = read_parameter_csv(decoded_csv, model.layout)
    assert decoded.shape == (FRAMES, len(model.layout))
    assert np.array_equal(decoded, read_stream(stream.read_bytes()).values(model.layout))
    result = run_loud("info", stream)
    assert_ok(result)
    assert any(line.split() == ["preset", "fast"] for line in result.stdout.splitlines())
    assert info_json(stream)["preset"] == "fast"
    assert not raw.exists()


@pytest.mark.slow
def test_analyze_takes_a_preset(gl_checked, model, clip, tmp_path):
    faps = tmp_path / "estimated.csv"
    result = run("analyze", clip, "--size", "176x144", "--faps", faps, "--preset", "fast")
    assert_ok(result)
    assert "preset fast" in result.stdout
    assert read_parameter_csv(faps, model.layout).shape == (FRAMES, len(model.layout))


def test_an_unknown_preset_is_one_line_and_writes_nothing(tmp_path):
    video = tmp_path / "in.y4m"
    video.write_bytes(b"")  # never read: the option is refused first
    out = tmp_path / "out.fapc"
    assert_user_error(run("encode", video, "-o", out, "--preset", "ultrafast"), "--preset")
    faps = tmp_path / "out.csv"
    assert_user_error(run("analyze", video, "--faps", faps, "--preset", "slow"), "--preset")
    assert not out.exists() and not faps.exists()


def test_a_parameter_file_is_not_analysed_so_takes_no_preset(gl_checked, model, tmp_path):
    script = tmp_path / "p.csv"
    write_parameter_csv(script, model.layout, model.layout.zeros(2))
    out = tmp_path / "out.fapc"
    assert_user_error(run("encode", script, "-o", out, "--preset", "fast"), "--preset")
    assert_ok(run("encode", script, "-o", out))
    stats = info_json(out)
    assert stats["preset"] is None and stats["preset_chunk"] == "absent"
