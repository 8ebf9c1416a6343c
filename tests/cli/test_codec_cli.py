"""``fapcodec encode``, ``decode`` and ``info``: the whole chain on a tiny clip, and every
kind of bad input ending as one line and exit code 2 with nothing left behind."""

from __future__ import annotations

import dataclasses
import json
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest
from cli_assertions import FAPCODEC, assert_ok, assert_user_error
from cli_assertions import run_quiet as run
from click.testing import CliRunner
from fapcodec_cli.main import main
from stream_helpers import header, join, packets_offset, small_stream, split

from fapcodec.camera import Camera
from fapcodec.coding import CodedParameter, parameter_id, read_stream, write_stream
from fapcodec.params import read_parameter_csv, write_parameter_csv
from fapcodec.scene import Scene
from fapcodec.synthesis import talking
from fapcodec.video import Y4MWriter, open_video

SIZE = (176, 144)
FRAMES = 4


def info(*args):
    return CliRunner().invoke(main, ["info", *map(str, args)])


def leftovers(directory) -> list[str]:
    """Temporary files an interrupted write would have left."""
    return [p.name for p in directory.iterdir() if p.name.startswith(".")]


@pytest.fixture(scope="module")
def clip(gl, model, tmp_path_factory):
    """Four frames of the talking head at 176x144."""
    from fapcodec.pipeline.sequence import render_sequence

    path = tmp_path_factory.mktemp("codec") / "clip.y4m"
    values = talking(model.layout, FRAMES, 12.5)
    render_sequence(Scene(model, Camera.for_size(*SIZE)), values, path, Fraction(25, 2))
    return path


@pytest.fixture(scope="module")
def csv_stream(gl, model, tmp_path_factory):
    """The talking head's parameters coded straight from a CSV (no analysis)."""
    directory = tmp_path_factory.mktemp("csv")
    script = directory / "talking.csv"
    write_parameter_csv(script, model.layout, talking(model.layout, 12, 12.5))
    stream = directory / "talking.fapc"
    result = run("encode", script, "--size", "176x144", "--fps", "25", "-o", stream)
    assert_ok(result)
    return script, stream


@pytest.fixture
def model_stream(model, tmp_path):
    """A stream for the real head model, written without GL."""
    coded = [CodedParameter(parameter_id("fap3"), 30), CodedParameter(parameter_id("tx"), 44)]
    micro = np.array([[0, 0], [100_000, 1_000_000], [150_000, 1_200_000]] * 4)
    path = tmp_path / "model.fapc"
    path.write_bytes(write_stream(header(coded, len(micro), refresh=4, model=model), micro).data)
    return path


def test_a_still_stream_has_zero_symbol_entropy(model, tmp_path):
    """One symbol throughout: entropy 0 bits, printed as 0.00, not -0.00."""
    coded = [CodedParameter(parameter_id("fap3"), 30)]
    still = tmp_path / "still.fapc"
    still.write_bytes(write_stream(header(coded, 8, refresh=4, model=model), np.zeros((8, 1))).data)
    result = info(still, "--json")
    entropy = json.loads(result.stdout)["symbol_entropy_bits"]
    assert entropy == 0.0 and str(entropy) == "0.0"
    assert "-0.00" not in info(still).stdout


# --- the whole chain ----------------------------------------------------------------------


@pytest.mark.slow
def test_encode_decode_info_on_a_tiny_clip(gl_checked, model, clip, tmp_path):
    stream, raw = tmp_path / "clip.fapc", tmp_path / "raw.csv"
    result = run("encode", clip, "--size", "176x144", "-o", stream, "--faps", raw)
    assert_ok(result)
    summary = result.stdout.strip()
    assert summary.startswith(f"encoded {FRAMES} frames 176x144 at 12.5 Hz: FAP payload")
    assert "kbit/s" in summary and summary.endswith(f"-> {stream}")
    estimates = read_parameter_csv(raw, model.layout)
    assert estimates.shape == (FRAMES, len(model.layout))

    video, decoded_csv = tmp_path / "decoded.y4m", tmp_path / "decoded.csv"
    result = run("decode", stream, "-o", video, "--faps", decoded_csv)
    assert_ok(result)
    assert result.stdout.startswith(f"decoded {FRAMES} frames 176x144 at 12.5 Hz")
    decoded_video = open_video(video)
    assert (decoded_video.width, decoded_video.height) == SIZE
    assert decoded_video.frame_count == FRAMES
    decoded = read_parameter_csv(decoded_csv, model.layout)
    parsed = read_stream(stream.read_bytes())
    assert np.array_equal(decoded, parsed.values(model.layout))
    for coded in parsed.header.coded:  # within half a step of the unquantised estimate
        k = model.layout.index(coded.spec.column)
        assert np.all(np.abs(decoded[:, k] - estimates[:, k]) <= coded.step / 2e6 + 1e-9)

    result = info(stream)
    assert_ok(result)
    for word in ("bits/frame", "mean", "max", "FAP payload", "total", "entropy", "176x144"):
        assert word in result.stdout
    stats = json.loads(info(stream, "--json").stdout)
    assert stats["frames"] == FRAMES and stats["width"] == 176 and stats["fps"] == 12.5
    assert stats["total_kbit_per_s"] > stats["payload_kbit_per_s"] > 0


@pytest.mark.slow
def test_encode_from_a_csv_is_deterministic(gl_checked, csv_stream, tmp_path):
    script, stream = csv_stream
    again = tmp_path / "again.fapc"
    assert_ok(run("encode", script, "--size", "176x144", "--fps", "25", "-o", again))
    assert again.read_bytes() == stream.read_bytes()
    parsed = read_stream(stream.read_bytes())
    assert (parsed.header.camera.width, parsed.header.camera.height) == SIZE
    assert parsed.header.fps == 25
    assert parsed.header.refresh_interval == 50  # 2 s


@pytest.mark.parametrize("name", ["decoded.mp4", "frames"])
def test_decode_to_mp4_and_png_directory(gl_checked, csv_stream, tmp_path, name):
    _, stream = csv_stream
    output = tmp_path / name
    assert_ok(run("decode", stream, "-o", output))
    video = open_video(output, Fraction(25))
    assert video.frame_count == 12 and (video.width, video.height) == SIZE


def test_decode_parameters_alone(model, model_stream, tmp_path):
    out = tmp_path / "decoded.csv"
    assert_ok(run("decode", model_stream, "--faps", out))
    values = read_parameter_csv(out, model.layout)
    assert values.shape == (12, len(model.layout))
    assert values[1, model.layout.fap_index(3)] == pytest.approx(0.1, abs=0.01)


def test_damaged_packets_are_concealed_with_a_warning(model, model_stream, tmp_path):
    data = bytearray(model_stream.read_bytes())
    data[packets_offset(bytes(data)) + 2] ^= 0x40
    damaged = tmp_path / "damaged.fapc"
    damaged.write_bytes(bytes(data))
    out = tmp_path / "decoded.csv"
    result = run("decode", damaged, "--faps", out)
    assert result.exit_code == 0, result.output
    warnings = result.stderr.strip().splitlines()
    assert len(warnings) == 1 and warnings[0].startswith("fapcodec: warning: frames ")
    assert "held the last good values" in warnings[0]
    assert read_parameter_csv(out, model.layout).shape[0] == 12
    assert "damage" in info(damaged).stdout
    exported = CliRunner().invoke(main, ["export-fap", str(damaged), "-o", str(tmp_path / "x.fap")])
    assert exported.exit_code == 0 and exported.stderr.strip() == warnings[0]


def decoded_with_a_flipped_bit(stream: Path, at: int, bit: int, tmp_path: Path):
    """``stream`` with bit ``bit`` of byte ``at`` flipped, decoded to a video and its
    parameters: (the damaged file, the decode's result, the parameters' CSV); the decode
    succeeds, and decoding the parameters alone warns of nothing."""
    data = bytearray(stream.read_bytes())
    data[at] ^= bit
    damaged = tmp_path / "damaged.fapc"
    damaged.write_bytes(bytes(data))
    out, faps = tmp_path / "decoded.y4m", tmp_path / "decoded.csv"
    result = run("decode", damaged, "-o", out, "--faps", faps)
    assert result.exit_code == 0, result.output
    assert out.stat().st_size > 0
    # the parameters alone need no picture: no warning
    exported = run("decode", damaged, "--faps", tmp_path / "again.csv")
    assert exported.exit_code == 0 and not exported.stderr.strip()
    return damaged, result, faps


def test_a_damaged_mouth_picture_is_concealed_with_a_warning(gl_checked, tmp_path):
    """bitstreams/person-mouth.fapc with one byte of its MOUT picture flipped: decoded
    with one warning, the parameters as the whole stream's; info says what it holds."""
    stream = Path(__file__).resolve().parents[2] / "bitstreams" / "person-mouth.fapc"
    whole = info(stream)
    assert_ok(whole)
    assert "version 1.5" in whole.stdout
    assert "1 AV1 picture of the open mouth, from frame" in whole.stdout
    at = stream.read_bytes().index(b"MOUT") + 40  # in the mapping: its CRC-32 fails
    damaged, result, faps = decoded_with_a_flipped_bit(stream, at, 0x10, tmp_path)
    assert result.stderr.strip() == (
        "fapcodec: warning: 1 picture of the open mouth damaged (CRC-32 mismatch); "
        "decoded as without it"
    )
    assert faps.read_text() == stream.with_suffix(".csv").read_text()
    assert "1 damaged (concealed" in info(damaged).stdout


def test_a_damaged_surround_reach_is_concealed_with_a_warning(gl_checked, tmp_path):
    """bitstreams/person-surround.fapc with its SURR chunk's CRC failing: decoded at the
    default reach with one warning, the parameters as the whole stream's; info says so."""
    stream = Path(__file__).resolve().parents[2] / "bitstreams" / "person-surround.fapc"
    whole = info(stream)
    assert_ok(whole)
    assert "version 1.6" in whole.stdout
    assert "surround    reach 2.00 + 2.00 head radii (measured)" in whole.stdout
    at = stream.read_bytes().index(b"SURR") + 5  # the followed radius: its CRC-32 fails
    damaged, result, faps = decoded_with_a_flipped_bit(stream, at, 0x01, tmp_path)
    assert result.stderr.strip() == (
        "fapcodec: warning: the surround's reach damaged (CRC-32 mismatch); "
        "shown at the default reach"
    )
    assert faps.read_text() == stream.with_suffix(".csv").read_text()
    assert "surround    damaged (CRC-32 mismatch); shown at the default, reach 1.35" in (
        info(damaged).stdout
    )


def test_a_mouth_picture_that_does_not_decode_is_an_error_naming_the_stream(gl_checked, tmp_path):
    """A MOUT chunk whose CRC holds but whose picture is no 8-bit AV1 picture of its box
    (checked when decoded, as INTR's): one line naming the file, exit 2, no video."""
    from fapcodec.coding.mouth import pack_mouth, unpack_mouth

    stream = Path(__file__).resolve().parents[2] / "bitstreams" / "person-mouth.fapc"
    chunks = split(stream.read_bytes())
    version = tuple(stream.read_bytes()[8:10])
    mouth = unpack_mouth(dict(chunks)[b"MOUT"], 10, 352, 288)
    garbage = dataclasses.replace(mouth, picture=b"\x12\x00" + bytes(range(40)))
    bad = tmp_path / "bad.fapc"
    bad.write_bytes(
        join([(t, pack_mouth(garbage) if t == b"MOUT" else d) for t, d in chunks], version)
    )
    out = tmp_path / "decoded.y4m"
    result = run("decode", bad, "-o", out)
    assert_user_error(result)
    assert result.output.startswith(f"fapcodec: error: {bad}: the mouth picture")
    assert not out.exists()


def test_commands_have_examples():
    for command in ("encode", "decode", "info"):
        result = CliRunner().invoke(main, [command, "--help"])
        assert result.exit_code == 0 and "Example" in result.stdout


# --- bad input ----------------------------------------------------------------------------


@pytest.fixture
def bad_streams(tmp_path, model_stream) -> dict:
    good = model_stream.read_bytes()
    (_, head), packets = split(good)
    streams = {
        "garbage": b"this is not a stream at all",
        "signature": b"\x89PNG\r\n\x1a\n" + good[8:],
        "version": good[:8] + b"\x07\x00" + good[10:],
        "truncated header": good[:40],
        "truncated packets": good[:-5],
        "flipped header bit": good[:25] + bytes([good[25] ^ 4]) + good[26:],
        "absurd count": join([(b"HEAD", head[:12] + b"\xff\xff\xff\xff" + head[16:]), packets]),
        "other model": small_stream(1).data,
    }
    paths = {}
    for name, data in streams.items():
        paths[name] = tmp_path / f"{name.replace(' ', '-')}.fapc"
        paths[name].write_bytes(data)
    return paths


@pytest.mark.parametrize(
    ("name", "words"),
    [
        ("garbage", ["not a fapcodec stream"]),
        ("signature", ["wrong signature"]),
        ("version", ["version 7.0 is not supported"]),
        ("truncated header", ["truncated"]),
        ("truncated packets", ["truncated"]),
        ("flipped header bit", ["header is damaged"]),
        ("absurd count", ["frame count"]),
        ("other model", ["coded with head model 'test-model'", "--model"]),
    ],
)
def test_bad_streams_give_one_line_and_no_output(bad_streams, tmp_path, name, words):
    stream = bad_streams[name]
    video, faps = tmp_path / "out.y4m", tmp_path / "out.csv"
    assert_user_error(run("decode", stream, "-o", video, "--faps", faps), str(stream), *words)
    assert not video.exists() and not faps.exists()
    assert leftovers(tmp_path) == []
    if name != "other model":  # info needs no model
        assert_user_error(info(stream), *words)


def test_decode_needs_an_output(model_stream):
    assert_user_error(run("decode", model_stream), "nothing to write")


def test_outputs_over_the_input_are_refused(model_stream, tmp_path):
    before = model_stream.read_bytes()
    assert_user_error(run("decode", model_stream, "--faps", model_stream), "also an input")
    assert_user_error(run("encode", model_stream, "-o", model_stream), "also an input")
    assert model_stream.read_bytes() == before


def test_two_outputs_on_one_path_are_refused(model_stream, tmp_path):
    same = tmp_path / "same.out"
    error = assert_user_error(run("decode", model_stream, "-o", same, "--faps", same), "twice")
    assert "input" not in error and not same.exists()


def test_a_trailing_slash_never_writes_a_file(model_stream, tmp_path):
    """'x.y4m/' is refused, not written as the file x.y4m (which may be the user's)."""
    mine = tmp_path / "mine.y4m"
    mine.write_bytes(b"the user's")
    assert_user_error(run("decode", model_stream, "-o", f"{mine}/"), "without a suffix")
    exported = CliRunner().invoke(
        main, ["export-fap", str(model_stream), "-o", f"{tmp_path}/x.fap/"]
    )
    assert_user_error(exported, "is a file")
    assert mine.read_bytes() == b"the user's" and sorted(p.name for p in tmp_path.iterdir()) == [
        "mine.y4m",
        "model.fapc",
    ]


def test_a_frame_rate_that_rounds_to_zero_is_refused(model, tmp_path):
    script = tmp_path / "p.csv"
    write_parameter_csv(script, model.layout, model.layout.zeros(2))
    out = tmp_path / "out.fapc"
    assert_user_error(run("encode", script, "-o", out, "--fps", "0.0004"), "outside (0, 240]")
    assert not out.exists()


@pytest.mark.slow
def test_a_payload_cap_that_cannot_be_met_is_reported(gl_checked, csv_stream, tmp_path):
    script, _ = csv_stream
    out = tmp_path / "capped.fapc"
    result = run("encode", script, "--size", "176x144", "-o", out, "--max-rate", "0.001")
    assert_ok(result)
    assert "warning: the FAP payload" in result.stderr and "--max-rate 0.001" in result.stderr
    assert out.exists()


def test_encode_options_that_do_not_fit_the_input(model, tmp_path, model_stream):
    script = tmp_path / "p.csv"
    write_parameter_csv(script, model.layout, model.layout.zeros(2))
    out = tmp_path / "out.fapc"
    assert_user_error(run("encode", script, "-o", out, "--faps", tmp_path / "r.csv"), "--faps")
    assert_user_error(run("encode", script, "-o", out, "--input-size", "176x144"), "--input-size")
    assert_user_error(run("encode", script, "-o", out, "--texture", "video"), "--texture")
    points = "150,110,200,110,155,170,195,170"
    assert_user_error(run("encode", script, "-o", out, "--init-points", points), "--init-points")
    assert_user_error(run("encode", script, "-o", out, "--intra-crf", "30"), "--intra-crf")
    refused = run("encode", script, "-o", out, "--no-surround-reach")
    assert_user_error(refused, "--no-surround-reach")
    assert not out.exists()


@pytest.mark.slow
def test_an_mpeg4_fap_file_is_coded_like_its_csv(gl_checked, model, csv_stream, tmp_path):
    script, from_csv = csv_stream
    fap, from_fap = tmp_path / "talking.fap", tmp_path / "talking.fapc"
    assert_ok(CliRunner().invoke(main, ["export-fap", str(script), "-o", str(fap), "--fps", "25"]))
    assert_ok(run("encode", fap, "--size", "176x144", "-o", from_fap))  # at the file's 25 Hz
    streams = [read_stream(p.read_bytes()) for p in (from_csv, from_fap)]
    assert streams[0].header.fps == streams[1].header.fps == 25
    # the .fap file has no head translation; each stream quantises with its own steps,
    # so the values differ by up to a step
    csv_values, fap_values = (s.values(model.layout)[:, 3:] for s in streams)
    np.testing.assert_allclose(fap_values, csv_values, atol=0.06)


def test_encode_bad_csv_and_missing_directory(tmp_path):
    script = tmp_path / "bad.csv"
    script.write_text("frame,nonsense\n0,1\n")
    out = tmp_path / "out.fapc"
    assert_user_error(run("encode", script, "-o", out), "unknown column 'nonsense'")
    assert not out.exists() and leftovers(tmp_path) == []
    missing = tmp_path / "missing" / "out.fapc"
    assert_user_error(run("encode", script, "-o", missing), "does not exist")


def test_unreadable_video_input_is_a_user_error(tmp_path):
    video = tmp_path / "broken.y4m"
    video.write_bytes(b"YUV4MPEG2 W0 H0\n")
    out = tmp_path / "out.fapc"
    assert_user_error(run("encode", video, "-o", out))
    assert not out.exists() and leftovers(tmp_path) == []


def test_a_rate_the_stream_cannot_carry_is_refused_before_the_analysis(tmp_path):
    video = tmp_path / "fast.y4m"
    with Y4MWriter(video, 64, 48, Fraction(300)) as writer:
        writer.write(np.full((48, 64, 3), 128, np.uint8))
    out = tmp_path / "out.fapc"
    assert_user_error(run("encode", video, "-o", out), "frame rate 300")
    assert not out.exists() and leftovers(tmp_path) == []


@pytest.mark.parametrize("signal_name", ["SIGTERM", "SIGINT"])
def test_a_terminated_command_leaves_no_temporary_file(gl_checked, tmp_path, signal_name):
    import signal
    import subprocess
    import time

    signum = getattr(signal, signal_name)

    out = tmp_path / "long.y4m"
    synth = [str(FAPCODEC), "synth", "--script", "talking", "--frames", "2000", "-o", str(out)]
    process = subprocess.Popen(synth, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 120
        while not leftovers(tmp_path) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert leftovers(tmp_path), "the output was never started"
        process.send_signal(signum)
        assert process.wait(timeout=60) == 128 + signum
    finally:
        process.kill()
        process.wait()
    assert list(tmp_path.iterdir()) == []


def test_a_reader_that_stops_early_ends_info_silently():
    """``fapcodec info stream | head -1``: the reader gone, the rest goes nowhere, with
    nothing on stderr and the shell's code for SIGPIPE (141), as any command line tool."""
    import subprocess

    stream = Path(__file__).resolve().parents[2] / "bitstreams" / "person-points.fapc"
    process = subprocess.Popen(
        [str(FAPCODEC), "info", str(stream)], stdout=subprocess.PIPE, stderr=subprocess.PIPE
    )
    process.stdout.close()  # the reader stops before the first line
    error = process.stderr.read()
    assert process.wait(timeout=60) == 141
    assert error == b""
