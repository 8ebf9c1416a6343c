"""``fapcodec report``: the bit accounting behind it agrees with the stream, its JSON and
plot are written whole or not at all, and against a reference it measures the decoded
quality; ``encode --verbose`` and every command's examples."""

from __future__ import annotations

import json
import math
import re

import cv2
import numpy as np
import pytest
from cli_assertions import assert_ok, assert_user_error
from cli_assertions import run_quiet as run
from click.testing import CliRunner
from fapcodec_cli.main import main
from stream_helpers import header, packets_offset

from fapcodec.coding import CodedParameter, parameter_id, read_stream, write_stream
from fapcodec.coding.packets import CHANGE_OFFSET, END, ESCAPE, RUN_BASE
from fapcodec.coding.quantiser import step_micro
from fapcodec.coding.statistics import stream_report
from fapcodec.quality import MAX_PSNR_DB, mean_psnr
from fapcodec.video import Y4MWriter

SIZE = (176, 144)
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
DOCUMENTED_KEYS = {
    "stream",
    "frames",
    "fps",
    "payload_kbit_per_s",
    "total_kbit_per_s",
    "bits",
    "symbol_entropy_bits",
    "huffman_bits",
    "bits_per_frame",
    "refresh_packets",
    "parameters",
    "symbol_histogram",
    "coding_efficiency",
    "active_faps",
}
QUALITY_KEYS = {"reference", "psnr_db", "face_psnr_db", "psnr_mean_db", "face_psnr_mean_db"}
QUALITY_KEYS |= {"face_box", "face_box_psnr_db", "face_box_psnr_mean_db"}
QUALITY_KEYS |= {"identical_frames"}


def leftovers(directory) -> list[str]:
    """Temporary files an interrupted write would have left."""
    return [p.name for p in directory.iterdir() if p.name.startswith(".")]


def busy_stream(model=None, frames: int = 40, refresh: int = 10) -> bytes:
    return busy_encoded(model, frames, refresh).data


def busy_encoded(model=None, frames: int = 40, refresh: int = 10):
    """Two fast FAPs (their changes need escapes), four slow ones (small changes and runs of
    unchanged values) and a translation: every kind of symbol occurs."""
    columns = ("fap3", "fap4", "fap5", "fap6", "fap19", "fap20", "tx")
    coded = [CodedParameter(parameter_id(c), 16) for c in columns]  # 1024 micro-units
    t = np.arange(frames)[:, None]
    fast = 0.6e6 * np.sin(2 * np.pi * t / [9.0, 7.0])
    slow = 3e4 * np.sin(2 * np.pi * t / [40.0, 25.0, 31.0, 17.0]) * (t % 3 == 0)
    translation = 2e6 * np.sin(2 * np.pi * t / 50.0)  # 2 mm
    micro = np.rint(np.hstack([fast, slow, translation])).astype(np.int64)
    return write_stream(header(coded, frames, refresh, model=model), micro)


def test_the_writer_reports_what_the_reader_finds():
    """The statistics come from the packets as written, and match the stream read back."""
    encoded = busy_encoded()
    decoded = read_stream(encoded.data)
    assert stream_report(encoded) == stream_report(decoded)


def damaged(data: bytes) -> bytes:
    """One flipped bit in the middle of the packet data."""
    offset = packets_offset(data)
    broken = bytearray(data)
    broken[offset + (len(data) - offset) // 2] ^= 0x10
    return bytes(broken)


def png_size(path) -> tuple[int, int]:
    """(width, height) of a PNG, after checking it decodes to a picture that is not blank."""
    data = path.read_bytes()
    assert data[:8] == PNG_SIGNATURE and data[12:16] == b"IHDR"
    picture = cv2.imread(str(path))
    assert picture is not None and picture.std() > 10  # it decodes, and shows something
    height, width = picture.shape[:2]
    assert (int.from_bytes(data[16:20], "big"), int.from_bytes(data[20:24], "big")) == (
        width,
        height,
    )
    return width, height


# --- the accounting in the reader -----------------------------------------------------------


def test_each_symbol_is_charged_to_the_parameters_it_codes():
    # frame 1 changes by [3, 0, 0, 0, -40, 0, 0] steps: "+3", a run of 3, an escape, an end
    coded = [CodedParameter(parameter_id(f"fap{n}"), 16) for n in range(3, 10)]
    residual = np.array([3, 0, 0, 0, -40, 0, 0])
    micro = np.vstack([np.zeros(7, np.int64), residual * step_micro(16)])
    decoded = read_stream(write_stream(header(coded, 2, check_bits=4), micro).data)
    length = decoded.statistics.code_lengths
    change, run, end = length[CHANGE_OFFSET + 3], length[RUN_BASE + 3], length[END]
    np.testing.assert_allclose(
        decoded.statistics.parameter_codeword_bits,
        [change, run / 3, run / 3, run / 3, length[ESCAPE], end / 2, end / 2],
    )
    # after the escape: ue(40 - 32) is 0001001, 7 bits, then the sign bit
    assert decoded.statistics.parameter_escape_bits.tolist() == [0, 0, 0, 0, 8, 0, 0]
    assert decoded.statistics.frame_bits[1] == change + run + length[ESCAPE] + 8 + end + 4


@pytest.mark.parametrize("is_damaged", [False, True])
def test_the_report_is_consistent_with_the_stream(is_damaged):
    data = busy_stream()
    if is_damaged:
        data = damaged(data)
    stream = read_stream(data)
    assert bool(stream.damage) == is_damaged
    report = stream_report(stream)
    frames, refresh = report["frames"], report["refresh_interval"]

    bits = np.array(report["bits_per_frame"])
    assert len(bits) == frames and bits.tolist() == stream.statistics.frame_bits.tolist()
    segments = math.ceil(frames / refresh)
    # every packet bit is a frame's, but for the byte alignment of each segment
    padding = 8 * stream.statistics.packet_bytes - bits[1:].sum()
    assert padding >= 0
    if not is_damaged:
        assert padding < 8 * segments

    refresh_frames = list(range(refresh, frames, refresh))
    assert [r["frame"] for r in report["refresh_packets"]] == refresh_frames
    assert [r["bits"] for r in report["refresh_packets"]] == bits[refresh_frames].tolist()
    assert sum(bits[refresh_frames]) == report["bits"]["refresh_packets"]

    parameters = report["parameters"]
    assert [p["parameter"] for p in parameters] == [c.spec.column for c in stream.header.coded]
    codeword = sum(p["codeword_bits"] for p in parameters)
    escapes = sum(p["escape_bits"] for p in parameters)
    assert codeword == pytest.approx(report["huffman_bits"])
    assert escapes > 0 and escapes == report["bits"]["delta_escapes"]
    assert all(p["bits"] == p["codeword_bits"] + p["escape_bits"] for p in parameters)
    intact = [
        f
        for f in range(1, frames)
        if f % refresh and not any(d.first <= f <= d.last for d in stream.damage)
    ]
    checks = stream.header.check_bits * len(intact)
    assert bits[intact].sum() == codeword + escapes + checks  # counted against derived

    histogram = report["symbol_histogram"]
    assert sum(s["count"] for s in histogram) == report["symbols"]
    assert sum(s["count"] * s["codeword_length"] for s in histogram) == report["huffman_bits"]
    meanings = {s["meaning"].split()[0] for s in histogram}
    assert {"change", "escape", "run", "end"} <= meanings
    assert report["symbol_entropy_bits"] <= report["huffman_bits"]
    assert report["coding_efficiency"] == pytest.approx(
        report["symbol_entropy_bits"] / report["huffman_bits"]
    )
    assert 0 < report["coding_efficiency"] <= 1


def test_the_active_faps_are_the_ones_that_move_most():
    report = stream_report(read_stream(busy_stream()))
    tracks = report["active_faps"]
    assert "tx" not in tracks  # a translation is not a FAP
    assert list(tracks)[:2] == ["fap3", "fap4"]  # the fast ones
    spreads = [np.std(track) for track in tracks.values()]
    assert spreads == sorted(spreads, reverse=True)
    assert all(len(track) == report["frames"] for track in tracks.values())


# --- the command without a reference (no GL) ------------------------------------------------


def test_report_prints_text_and_writes_json_and_plot(tmp_path):
    stream_path, json_path, plot_path = tmp_path / "s.fapc", tmp_path / "r.json", tmp_path / "r.png"
    stream_path.write_bytes(busy_stream())
    result = run("report", stream_path, "--json", json_path, "--plot", plot_path)
    assert_ok(result)
    text = result.stdout
    for word in ("FAP payload", "efficiency", "parameter", "symbol", "escape", "fap19"):
        assert word in text
    rows = [line.split() for line in text.splitlines() if line[:5].strip().isdigit()]
    frame_rows = [row for row in rows if len(row) >= 2 and row[-1] in ("header", "refresh")]
    assert [int(row[0]) for row in frame_rows] == [0, 10, 20, 30]

    saved = json.loads(json_path.read_text())
    assert set(saved) >= DOCUMENTED_KEYS
    assert "quality" not in saved
    assert saved["stream"] == str(stream_path)
    assert (
        saved["bits_per_frame"]
        == read_stream(stream_path.read_bytes()).statistics.frame_bits.tolist()
    )
    width, height = png_size(plot_path)
    assert 600 <= width <= 2000 and 300 <= height <= 2000
    assert leftovers(tmp_path) == []


def test_report_refuses_outputs_over_its_inputs(tmp_path):
    stream_path = tmp_path / "s.fapc"
    stream_path.write_bytes(busy_stream())
    assert_user_error(run("report", stream_path, "--json", stream_path), "also an input")
    json_path = tmp_path / "r.json"
    assert_user_error(run("report", stream_path, "--json", json_path, "--plot", json_path))
    assert stream_path.read_bytes() == busy_stream()
    assert not json_path.exists()


def test_a_bad_stream_is_one_line_and_writes_nothing(tmp_path):
    stream_path = tmp_path / "s.fapc"
    stream_path.write_bytes(b"not a stream at all")
    outputs = tmp_path / "r.json", tmp_path / "r.png"
    result = run("report", stream_path, "--json", outputs[0], "--plot", outputs[1])
    assert_user_error(result, "signature")
    assert not any(p.exists() for p in outputs) and leftovers(tmp_path) == []


def write_y4m(path, frames: int, size) -> None:
    rng = np.random.default_rng(0)
    with Y4MWriter(path, *size, fps=12.5) as writer:
        for _ in range(frames):
            writer.write(rng.integers(0, 256, (size[1], size[0], 3), dtype=np.uint8))


def test_a_reference_that_does_not_match_is_refused(model, tmp_path):
    """A reference of another size or rate is conformed (as encode conforms its input);
    one that still holds another number of frames is refused."""
    stream_path = tmp_path / "s.fapc"
    stream_path.write_bytes(busy_stream(model, frames=12))
    reference = tmp_path / "reference.y4m"
    write_y4m(reference, 5, (352, 288))
    words = ["5 frames", "the stream 12"]
    outputs = tmp_path / "r.json", tmp_path / "r.png"
    result = run(
        "report", stream_path, "--reference", reference, "--json", outputs[0], "--plot", outputs[1]
    )
    assert_user_error(result, "does not match", *words)
    assert not any(p.exists() for p in outputs) and leftovers(tmp_path) == []


def test_every_command_has_an_example():
    commands = [[], *([name] for name in main.commands)]
    assert {"synth", "analyze", "encode", "decode", "info", "report"} <= set(main.commands)
    for command in commands:
        result = CliRunner().invoke(main, [*command, "--help"])
        assert result.exit_code == 0, command
        assert re.search(r"Example:\n +fapcodec ", result.stdout), command


# --- against the reference (GL) -------------------------------------------------------------


@pytest.fixture(scope="module")
def talking_clip(gl, tmp_path_factory):
    """Six frames of the talking head at 176x144, and the stream coded from their truth."""
    directory = tmp_path_factory.mktemp("report")
    clip, truth, stream = directory / "talking.y4m", directory / "truth.csv", directory / "x.fapc"
    size = "x".join(map(str, SIZE))
    assert_ok(run("synth", "--frames", 6, "--size", size, "-o", clip, "--truth", truth))
    assert_ok(run("encode", truth, "--size", size, "-o", stream))
    return clip, stream


@pytest.mark.slow
def test_report_measures_the_decoded_quality(gl_checked, talking_clip, tmp_path):
    clip, stream = talking_clip
    json_path, plot_path, plain_plot = tmp_path / "r.json", tmp_path / "r.png", tmp_path / "p.png"
    result = run("report", stream, "--reference", clip, "--json", json_path, "--plot", plot_path)
    assert_ok(result)
    quality = json.loads(json_path.read_text())["quality"]
    assert set(quality) == QUALITY_KEYS
    assert len(quality["psnr_db"]) == len(quality["face_psnr_db"]) == 6
    # frame 0 decodes identically: its capped figure stays out of the means
    identical = [v for v in quality["psnr_db"] if v >= MAX_PSNR_DB]
    assert quality["identical_frames"] == len(identical) == 1
    differing = [v for v in quality["psnr_db"] if v < MAX_PSNR_DB]
    assert quality["psnr_mean_db"] == pytest.approx(np.mean(differing))
    assert "left out of the means: 1 frame identical to the reference" in result.stdout
    assert quality["psnr_mean_db"] > 40
    # the background is drawn exactly; the error is all on the face
    face = quality["face_psnr_mean_db"]
    assert face is not None and 20 < face <= quality["psnr_mean_db"]
    assert f"inside the head's silhouette {face:.2f} dB" in result.stdout
    # the facial area is the reference's own face box, on the talking head's face
    x0, y0, x1, y1 = quality["face_box"]
    assert 0 < x0 < 176 / 2 < x1 < 176 and 0 < y0 < 144 / 2 < y1 <= 144
    boxed = quality["face_box_psnr_mean_db"]
    assert len(quality["face_box_psnr_db"]) == 6 and quality["psnr_mean_db"] > boxed > 20
    assert f"facial area (the reference's face box) {boxed:.2f} dB" in result.stdout
    assert_ok(run("report", stream, "--plot", plain_plot))
    with_psnr, without = png_size(plot_path), png_size(plain_plot)
    assert with_psnr[0] == without[0] and with_psnr[1] > without[1]  # one more panel


def test_the_decoded_video_as_reference_is_identical(gl_checked, talking_clip, tmp_path):
    _, stream = talking_clip
    decoded, json_path = tmp_path / "decoded.y4m", tmp_path / "r.json"
    assert_ok(run("decode", stream, "-o", decoded))
    assert_ok(run("report", stream, "--reference", decoded, "--json", json_path))
    quality = json.loads(json_path.read_text())["quality"]
    assert quality["psnr_db"] == quality["face_psnr_db"] == [MAX_PSNR_DB] * 6
    assert quality["face_box_psnr_db"] == [MAX_PSNR_DB] * 6
    assert quality["psnr_mean_db"] == quality["face_psnr_mean_db"] == MAX_PSNR_DB
    assert quality["identical_frames"] == 6


def test_a_raw_yuv_reference_takes_its_frame_size(gl_checked, talking_clip, tmp_path):
    from fapcodec.video import open_video

    clip, stream = talking_clip
    raw = tmp_path / "talking.yuv"
    raw.write_bytes(b"".join(plane.tobytes() for f in open_video(clip).frames_yuv() for plane in f))
    size = "x".join(map(str, SIZE))
    error = assert_user_error(run("report", stream, "--reference", raw), "--input-size")
    assert "--fps" not in error  # the stream gives the rate
    from_yuv, from_y4m = tmp_path / "yuv.json", tmp_path / "y4m.json"
    assert_ok(run("report", stream, "--reference", raw, "--input-size", size, "--json", from_yuv))
    assert_ok(run("report", stream, "--reference", clip, "--json", from_y4m))
    quality = [json.loads(p.read_text())["quality"]["psnr_db"] for p in (from_yuv, from_y4m)]
    assert quality[0] == quality[1]


@pytest.mark.slow
def test_encode_verbose_prints_the_analysis_of_every_frame(gl_checked, tmp_path):
    clip = tmp_path / "two.y4m"
    size = "x".join(map(str, SIZE))
    assert_ok(run("synth", "--frames", 2, "--size", size, "-o", clip))
    result = run("encode", clip, "--size", size, "-o", tmp_path / "two.fapc", "--verbose")
    assert_ok(result)
    lines = result.stderr.splitlines()
    frames = [line for line in lines if line.startswith("frame ")]
    assert [line.split(":")[0] for line in frames] == ["frame 0", "frame 1"]
    for line in frames:
        iterations = line.split("iterations per level ")[1].split(",")[0].split()
        assert len(iterations) == 2 and all(int(n) >= 1 for n in iterations)  # two levels
        assert "residual" in line
    assert lines[-1].startswith("mean iterations per level")
    quiet = run("encode", clip, "-o", tmp_path / "again.fapc")
    assert_ok(quiet)
    assert not quiet.stderr


def test_mean_psnr_leaves_out_identical_frames():
    # an identical frame's capped 99 dB stands for an infinite figure, not for 99
    assert mean_psnr([MAX_PSNR_DB, 40.0, 50.0]) == 45.0
    assert mean_psnr([float("nan"), 30.0]) == 30.0  # an empty facial area
    assert mean_psnr([MAX_PSNR_DB, MAX_PSNR_DB]) == MAX_PSNR_DB
    assert np.isnan(mean_psnr([]))


def test_the_encode_summary_counts_held_frames_and_faces_found_again():
    from cli.verbose import tracking_note
    from fapcodec.analysis.estimator import FrameReport

    assert tracking_note([FrameReport(estimated=False), FrameReport()]) == ""
    reports = [
        FrameReport(),
        FrameReport(gave_up="residual 22.5 against 6.6 usually"),
        FrameReport(gave_up="residual 21.0 against 6.6 usually"),
        FrameReport(reacquired=True),
    ]
    assert tracking_note(reports) == (
        "; held 2 frames (first: frame 1, residual 22.5 against 6.6 usually)"
        "; found the face again in 1 frame (first: frame 3)"
    )
