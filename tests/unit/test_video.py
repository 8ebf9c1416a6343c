"""Round trips and failure modes of the video readers and writers; conforming inputs."""

from __future__ import annotations

import math
from fractions import Fraction
from pathlib import Path

import av
import cv2
import numpy as np
import pytest
from cli_assertions import assert_user_error
from click.testing import CliRunner
from fapcodec_cli.main import main
from shared_data import CLIPS, require_clips

from fapcodec.errors import InputError
from fapcodec.video import (
    CIF,
    AvVideo,
    ConformedVideo,
    CropWindow,
    Mp4Writer,
    PngDirVideo,
    PngDirWriter,
    Timeline,
    Video,
    Y4MVideo,
    Y4MWriter,
    YuvVideo,
    centre_crop,
    conform,
    open_video,
    open_video_writer,
    read_png_dir,
    read_video,
    read_y4m,
    read_yuv,
    resample,
    rgb_to_luma,
    rgb_to_yuv420,
    yuv420_to_rgb,
)
from fapcodec.video.base import Planes

WIDTH, HEIGHT = 64, 48
FPS = Fraction(25, 2)
HEADER = b"YUV4MPEG2 W64 H48 F25:2 Ip A1:1 C420jpeg\n"
FRAME_SIZE = WIDTH * HEIGHT * 3 // 2


def synthetic_frames(count: int = 5, seed: int = 1) -> list[np.ndarray]:
    """Colour gradients that move, plus grey noise so luma has detail at every pixel."""
    rng = np.random.default_rng(seed)
    y, x = np.mgrid[0:HEIGHT, 0:WIDTH]
    frames = []
    for index in range(count):
        base = np.stack([3 * x + 2 * index, 4 * y + 40, 200 - x - y], axis=-1)
        noise = rng.normal(0, 3, (HEIGHT, WIDTH, 1))
        frames.append(np.clip(base + noise, 0, 255).astype(np.uint8))
    return frames


def write_all(writer, frames: list[np.ndarray]) -> None:
    with writer as w:
        for frame in frames:
            w.write(frame)


def write_raw_y4m(path: Path, header: bytes, frames: int = 2, tail: bytes = b"") -> Path:
    path.write_bytes(header + (b"FRAME\n" + bytes(FRAME_SIZE)) * frames + tail)
    return path


def luma_psnr(reference: np.ndarray, test: np.ndarray) -> float:
    mse = float(np.mean((reference.astype(np.float64) - test) ** 2))
    return 10 * np.log10(255.0**2 / mse)


# --- colour -----------------------------------------------------------------------------


def test_luma_of_white_and_black_spans_studio_range() -> None:
    assert rgb_to_luma(np.full((2, 2, 3), 255, np.uint8)).tolist() == [[235.0] * 2] * 2
    assert rgb_to_luma(np.zeros((2, 2, 3))).tolist() == [[16.0] * 2] * 2


def test_luma_of_float_input_is_not_rounded() -> None:
    luma = rgb_to_luma(np.full((1, 1, 3), 100.5, np.float32))
    assert luma.dtype == np.float32
    assert luma[0, 0] == pytest.approx(16 + 219 * 100.5 / 255, abs=1e-4)


def test_yuv420_round_trip_stays_close() -> None:
    frame = synthetic_frames(1)[0]
    Y, U, V = rgb_to_yuv420(frame)
    assert (Y.shape, U.shape, V.shape) == ((48, 64), (24, 32), (24, 32))
    assert Y.dtype == U.dtype == V.dtype == np.uint8
    assert np.abs(yuv420_to_rgb(Y, U, V).astype(int) - frame).max() <= 6


def test_yuv420_of_odd_size_is_refused() -> None:
    with pytest.raises(InputError, match="odd"):
        rgb_to_yuv420(np.zeros((48, 63, 3), np.uint8))


# --- y4m --------------------------------------------------------------------------------


def test_y4m_round_trip(tmp_path: Path) -> None:
    frames = synthetic_frames()
    path = tmp_path / "clip.y4m"
    write_all(Y4MWriter(path, WIDTH, HEIGHT, FPS), frames)

    assert path.read_bytes().startswith(HEADER + b"FRAME\n")
    video = read_y4m(path)
    assert isinstance(video, Y4MVideo)
    assert (video.width, video.height, video.fps, video.frame_count) == (64, 48, FPS, 5)
    decoded = list(video.frames_yuv())
    assert len(decoded) == 5
    for frame, planes, rgb, luma in zip(
        frames, decoded, video.frames_rgb(), video.frames_luma(), strict=True
    ):
        for stored, expected in zip(planes, rgb_to_yuv420(frame), strict=True):
            np.testing.assert_array_equal(stored, expected)
        np.testing.assert_array_equal(rgb, yuv420_to_rgb(*planes))
        assert np.abs(rgb.astype(int) - frame).max() <= 6
        assert luma.dtype == np.float32
        np.testing.assert_array_equal(luma, planes[0])


def test_y4m_write_yuv_is_stored_verbatim(tmp_path: Path) -> None:
    rng = np.random.default_rng(2)
    Y = rng.integers(0, 256, (HEIGHT, WIDTH), dtype=np.uint8)
    U = rng.integers(0, 256, (HEIGHT // 2, WIDTH // 2), dtype=np.uint8)
    V = rng.integers(0, 256, (HEIGHT // 2, WIDTH // 2), dtype=np.uint8)
    path = tmp_path / "planes.y4m"
    with Y4MWriter(path, WIDTH, HEIGHT, FPS) as writer:
        writer.write_yuv(Y, U, V)
        with pytest.raises(ValueError, match="U must be uint8"):
            writer.write_yuv(Y, V.T, U)
    assert path.read_bytes() == HEADER + b"FRAME\n" + Y.tobytes() + U.tobytes() + V.tobytes()
    (back,) = read_y4m(path).frames_yuv()
    for stored, given in zip(back, (Y, U, V), strict=True):
        np.testing.assert_array_equal(stored, given)


def test_y4m_accepts_frame_parameters_and_other_420_sitings(tmp_path: Path) -> None:
    path = tmp_path / "params.y4m"
    frame = b"FRAME Ixyz\n" + bytes(range(256)) * (FRAME_SIZE // 256)
    path.write_bytes(b"YUV4MPEG2 W64 H48 F30000:1001 C420mpeg2 XYSCSS=420MPEG2\n" + frame * 3)
    video = read_y4m(path)
    assert (video.fps, video.frame_count) == (Fraction(30000, 1001), 3)
    assert [Y[0, 1] for Y, _, _ in video.frames_yuv()] == [1, 1, 1]


def test_truncated_y4m_names_the_file(tmp_path: Path) -> None:
    path = write_raw_y4m(tmp_path / "cut.y4m", HEADER, tail=b"FRAME\n" + bytes(100))
    with pytest.raises(InputError, match=r"cut\.y4m.*truncated.*frame 2"):
        read_y4m(path)


def test_y4m_garbage_between_frames_is_refused(tmp_path: Path) -> None:
    path = write_raw_y4m(tmp_path / "junk.y4m", HEADER, tail=b"JUNK\n")
    with pytest.raises(InputError, match="frame 2 does not start with a FRAME marker"):
        read_y4m(path)


@pytest.mark.parametrize(
    ("header", "message"),
    [
        (b"RIFF\x00\x00WAVEfmt \n", "not a YUV4MPEG2 file"),
        (b"YUV4MPEG2 W64 H48 F25:2 C444\n", "only 8-bit 4:2:0 is supported"),
        (b"YUV4MPEG2 W64 H48 F25:2 C420p10\n", "only 8-bit 4:2:0 is supported"),
        (b"YUV4MPEG2 W64 H48 F25:2 It\n", "only progressive"),
        (b"YUV4MPEG2 H48 F25:2\n", "valid width W and height H"),
        (b"YUV4MPEG2 W64 Hx F25:2\n", "valid width W and height H"),
        (b"YUV4MPEG2 W64 H0 F25:2\n", "not within 1..8192"),
        (b"YUV4MPEG2 W64 H9000 F25:2\n", "not within 1..8192"),
        (b"YUV4MPEG2 W63 H48 F25:2\n", "odd"),
        (b"YUV4MPEG2 W64 H48\n", "frame rate"),
        (b"YUV4MPEG2 W64 H48 F25:0\n", "frame rate"),
    ],
)
def test_malformed_y4m_header_is_refused(tmp_path: Path, header: bytes, message: str) -> None:
    path = write_raw_y4m(tmp_path / "bad.y4m", header)
    with pytest.raises(InputError, match=message):
        read_y4m(path)


def test_y4m_header_without_end_of_line_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "short.y4m"
    path.write_bytes(HEADER[:-1])
    with pytest.raises(InputError, match="not a YUV4MPEG2 file"):
        read_y4m(path)


def test_y4m_without_frames_is_refused(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="no frames"):
        read_y4m(write_raw_y4m(tmp_path / "empty.y4m", HEADER, frames=0))


# --- PNG directories --------------------------------------------------------------------


def test_png_dir_round_trip_is_exact(tmp_path: Path) -> None:
    frames = synthetic_frames(3)
    path = tmp_path / "frames"
    write_all(PngDirWriter(path, WIDTH, HEIGHT, FPS), frames)

    assert sorted(p.name for p in path.iterdir()) == [f"frame_00000{i}.png" for i in range(3)]
    video = read_png_dir(path)
    assert isinstance(video, PngDirVideo)
    assert (video.width, video.height, video.fps, video.frame_count) == (64, 48, FPS, 3)
    for frame, back in zip(frames, video.frames_rgb(), strict=True):
        np.testing.assert_array_equal(back, frame)
    assert read_png_dir(path, fps=Fraction(25)).fps == 25


def test_png_dir_replaces_only_its_own_frames(tmp_path: Path) -> None:
    path = tmp_path / "frames"
    write_all(PngDirWriter(path, WIDTH, HEIGHT, FPS), synthetic_frames(3))
    write_all(PngDirWriter(path, WIDTH, HEIGHT, FPS), synthetic_frames(1))
    assert [p.name for p in path.iterdir()] == ["frame_000000.png"]

    (path / "notes.txt").write_text("mine")
    with pytest.raises(InputError, match="refusing to replace"):
        write_all(PngDirWriter(path, WIDTH, HEIGHT, FPS), synthetic_frames(1))
    assert (path / "notes.txt").read_text() == "mine"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["frames"]


def test_png_dir_of_mixed_sizes_is_refused(tmp_path: Path) -> None:
    cv2.imwrite(str(tmp_path / "frame_000000.png"), np.zeros((48, 64, 3), np.uint8))
    cv2.imwrite(str(tmp_path / "frame_000001.png"), np.zeros((32, 64, 3), np.uint8))
    with pytest.raises(InputError, match=r"frame_000001\.png: frame size 64x32 differs"):
        read_png_dir(tmp_path)


def test_empty_or_fake_png_dir_is_refused(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="no PNG frames"):
        read_png_dir(tmp_path)
    (tmp_path / "frame_000000.png").write_bytes(b"not a png at all, really not")
    with pytest.raises(InputError, match="not a PNG file"):
        read_png_dir(tmp_path)


# --- mp4 --------------------------------------------------------------------------------


def test_mp4_round_trip(tmp_path: Path) -> None:
    frames = synthetic_frames(10)
    path = tmp_path / "clip.mp4"
    write_all(Mp4Writer(path, WIDTH, HEIGHT, FPS), frames)

    with av.open(str(path)) as container:
        stream = container.streams.video[0]
        assert stream.codec_context.name == "h264"
        assert stream.average_rate == Fraction(25, 2)
        assert sum(1 for _ in container.decode(stream)) == 10

    video = read_video(path)
    assert isinstance(video, AvVideo)
    assert (video.width, video.height, video.fps, video.frame_count) == (64, 48, FPS, 10)
    lumas = list(video.frames_luma())
    assert len(lumas) == 10
    for frame, luma, rgb in zip(frames, lumas, video.frames_rgb(), strict=True):
        assert rgb.shape == (48, 64, 3)
        assert luma_psnr(rgb_to_luma(frame), luma) > 35


def test_lossless_mp4_keeps_our_planes(tmp_path: Path) -> None:
    frames = synthetic_frames(2)
    path = tmp_path / "lossless.mp4"
    write_all(Mp4Writer(path, WIDTH, HEIGHT, FPS, crf=0), frames)
    for frame, planes in zip(frames, read_video(path).frames_yuv(), strict=True):
        for stored, expected in zip(planes, rgb_to_yuv420(frame), strict=True):
            np.testing.assert_array_equal(stored, expected)


@pytest.mark.parametrize("degrees", [90, -90, 180])
def test_a_video_stored_turned_is_read_as_a_player_shows_it(tmp_path: Path, degrees) -> None:
    """A phone stores an upright video on its side with a display matrix: read, its
    pictures are the upright ones, luma, planes and RGB alike, at the upright size."""
    upright = np.full((48, 64, 3), 40, np.uint8)
    upright[4:16, 4:20] = 230  # a mark at the top left
    turns = degrees // 90
    stored = np.ascontiguousarray(np.rot90(upright, -turns))
    path = tmp_path / "turned.mp4"
    with av.open(str(path), "w") as container:
        stream = container.add_stream("libx264", rate=12)
        stream.width, stream.height = stored.shape[1], stored.shape[0]
        stream.pix_fmt, stream.options = "yuv420p", {"crf": "0"}
        stream.set_display_rotation(degrees)
        for k in range(2):
            frame = av.VideoFrame.from_ndarray(stored, format="rgb24")
            frame.pts = k
            container.mux(stream.encode(frame))
        container.mux(stream.encode(None))
    video = open_video(path)
    assert (video.width, video.height) == (64, 48)
    assert video.stored_size == stored.shape[1::-1]
    luma, (y, u, v), rgb = (
        next(iter(video.frames_luma())),
        next(iter(video.frames_yuv())),
        next(iter(video.frames_rgb())),
    )
    assert luma.shape == y.shape == (48, 64) and u.shape == v.shape == (24, 32)
    assert rgb.shape == (48, 64, 3)
    assert luma_psnr(rgb_to_luma(upright), luma) > 35
    assert luma[10, 12] > 150 and luma[40, 50] < 80
    assert np.abs(rgb.astype(int) - upright).mean() < 8
    conformed = open_video(path, size=(32, 24))
    assert next(iter(conformed.frames_luma()))[5, 6] > 150


def test_a_video_of_an_odd_size_loses_its_last_column_and_row(tmp_path: Path) -> None:
    """4:2:0 needs even sizes: a 65x49 video (4:4:4, as x264 stores odd sizes) is read as
    its 64x48 top left, luma, planes and RGB alike, and conforms to CIF."""
    rng = np.random.default_rng(7)
    picture = cv2.GaussianBlur(rng.uniform(30, 220, (49, 65, 3)).astype(np.uint8), (0, 0), 2)
    path = tmp_path / "odd.mp4"
    with av.open(str(path), "w") as container:
        stream = container.add_stream("libx264", rate=12)
        stream.width, stream.height = 65, 49
        stream.pix_fmt, stream.options = "yuv444p", {"crf": "0"}
        frame = av.VideoFrame.from_ndarray(picture, format="rgb24")
        frame.pts = 0
        container.mux(stream.encode(frame))
        container.mux(stream.encode(None))
    video = open_video(path)
    assert (video.width, video.height, video.stored_size) == (64, 48, (65, 49))
    (luma,), ((y, u, v),), (rgb,) = (
        list(video.frames_luma()),
        list(video.frames_yuv()),
        list(video.frames_rgb()),
    )
    assert y.shape == luma.shape == (48, 64) and u.shape == v.shape == (24, 32)
    assert luma_psnr(rgb_to_luma(picture[:48, :64]), luma) > 35
    assert np.abs(rgb.astype(int) - picture[:48, :64]).mean() < 4
    assert next(iter(open_video(path, size=(352, 288)).frames_luma())).shape == (288, 352)


def test_unreadable_video_file_is_an_input_error(tmp_path: Path) -> None:
    garbage = tmp_path / "garbage.mp4"
    garbage.write_bytes(b"\x00" * 1000)
    with pytest.raises(InputError, match=r"cannot read .*garbage\.mp4"):
        read_video(garbage)
    with pytest.raises(InputError, match="cannot read"):
        open_video(tmp_path / "missing.mp4")


def test_mp4_crf_outside_x264_range_is_refused(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="crf"):
        Mp4Writer(tmp_path / "a.mp4", WIDTH, HEIGHT, FPS, crf=60)


# --- atomicity and dispatch -------------------------------------------------------------


@pytest.mark.parametrize("name", ["out.y4m", "out.mp4", "out"])
def test_failure_inside_with_leaves_nothing(tmp_path: Path, name: str) -> None:
    with (
        pytest.raises(RuntimeError, match="boom"),
        open_video_writer(tmp_path / name, WIDTH, HEIGHT, FPS) as writer,
    ):
        for frame in synthetic_frames(2):
            writer.write(frame)
        raise RuntimeError("boom")
    assert list(tmp_path.iterdir()) == []


def test_failure_while_finishing_leaves_nothing(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    def fail() -> None:
        raise OSError("disk full")

    writer = Mp4Writer(tmp_path / "out.mp4", WIDTH, HEIGHT, FPS)
    monkeypatch.setattr(writer, "_finish", fail)
    with pytest.raises(OSError, match="disk full"):
        write_all(writer, synthetic_frames(2))
    assert list(tmp_path.iterdir()) == []


def test_failure_keeps_the_previous_output(tmp_path: Path) -> None:
    path = tmp_path / "out.y4m"
    write_all(Y4MWriter(path, WIDTH, HEIGHT, FPS), synthetic_frames(2))
    before = path.read_bytes()
    with pytest.raises(ValueError, match="frame must be uint8"):
        write_all(Y4MWriter(path, WIDTH, HEIGHT, FPS), [np.zeros((48, 64), np.uint8)])
    assert path.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["out.y4m"]


def test_writer_outside_its_with_block_is_a_bug(tmp_path: Path) -> None:
    writer = Y4MWriter(tmp_path / "out.y4m", WIDTH, HEIGHT, FPS)
    with pytest.raises(RuntimeError, match="outside its with-block"):
        writer.write(synthetic_frames(1)[0])


@pytest.mark.parametrize(
    ("name", "kind"),
    [("a.y4m", Y4MWriter), ("b.MP4", Mp4Writer), ("frames", PngDirWriter)],
)
def test_writer_is_chosen_by_suffix(tmp_path: Path, name: str, kind: type) -> None:
    assert type(open_video_writer(tmp_path / name, WIDTH, HEIGHT, FPS)) is kind


def test_existing_directory_gets_png_frames(tmp_path: Path) -> None:
    (tmp_path / "dir.mp4").mkdir()
    assert type(open_video_writer(tmp_path / "dir.mp4", WIDTH, HEIGHT, FPS)) is PngDirWriter


def test_unknown_suffix_is_refused(tmp_path: Path) -> None:
    with pytest.raises(InputError, match=r"unsupported output format '\.xyz'"):
        open_video_writer(tmp_path / "out.xyz", WIDTH, HEIGHT, FPS)


@pytest.mark.parametrize(("width", "height"), [(63, 48), (64, 47), (0, 48), (8194, 48)])
def test_bad_size_is_refused(tmp_path: Path, width: int, height: int) -> None:
    with pytest.raises(InputError, match="frame size"):
        open_video_writer(tmp_path / "out.y4m", width, height, FPS)


def test_non_positive_fps_is_refused(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="frame rate"):
        open_video_writer(tmp_path / "out.y4m", WIDTH, HEIGHT, Fraction(0))


def test_open_video_chooses_reader_and_takes_the_rate_of_rate_less_inputs(tmp_path: Path) -> None:
    frames = synthetic_frames(2)
    for name in ("a.y4m", "b.mp4", "c"):
        write_all(open_video_writer(tmp_path / name, WIDTH, HEIGHT, FPS), frames)
    assert isinstance(open_video(tmp_path / "a.y4m"), Y4MVideo)
    assert isinstance(open_video(tmp_path / "b.mp4"), AvVideo)
    assert isinstance(open_video(tmp_path / "c"), PngDirVideo)
    assert open_video(tmp_path / "c").fps == FPS
    png_at_30 = open_video(tmp_path / "c", fps=Fraction(30))
    assert isinstance(png_at_30, PngDirVideo)  # a PNG directory has no rate of its own
    assert (png_at_30.fps, png_at_30.frame_count) == (30, 2)
    # a y4m has one, so another rate resamples it: 12.5 -> 25 Hz shows each frame twice
    y4m_at_25 = open_video(tmp_path / "a.y4m", fps=Fraction(25))
    assert (y4m_at_25.fps, y4m_at_25.frame_count) == (25, 4)


# --- every input kind, as the analysis reads it -----------------------------------------

LEVEL_STEP = 6  # luma levels between consecutive frames of a numbered clip


def numbered_planes(index: int, width: int = WIDTH, height: int = HEIGHT) -> Planes:
    """A flat grey frame whose luma tells its index, which any codec keeps to +-1 level."""
    Y = np.full((height, width), 20 + LEVEL_STEP * index, np.uint8)
    chroma = np.full((height // 2, width // 2), 128, np.uint8)
    return Y, chroma, chroma.copy()


def frame_numbers(video: Video) -> list[int]:
    return [round((float(Y.mean()) - 20) / LEVEL_STEP) for Y in video.frames_luma()]


def write_av_clip(
    path: Path,
    container_format: str,
    codec: str,
    rate: Fraction,
    count: int,
    times_ms: list[int] | None = None,
) -> Path:
    """A numbered clip encoded by PyAV; ``times_ms`` gives it irregular timestamps."""
    if codec not in av.codecs_available:
        pytest.skip(f"this PyAV build cannot encode {codec}")
    with av.open(str(path), "w", format=container_format) as container:
        stream = container.add_stream(codec, rate=rate)
        stream.width, stream.height, stream.pix_fmt = WIDTH, HEIGHT, "yuv420p"
        # mpeg4's default rate blurs the levels together
        stream.codec_context.bit_rate = 4_000_000
        time_base = Fraction(1, 1000) if times_ms else 1 / rate
        stream.codec_context.time_base = time_base
        for index in range(count):
            planes = np.concatenate([plane.ravel() for plane in numbered_planes(index)])
            frame = av.VideoFrame.from_ndarray(
                planes.reshape(HEIGHT * 3 // 2, WIDTH), format="yuv420p"
            )
            frame.pts = times_ms[index] if times_ms else index
            frame.time_base = time_base
            container.mux(stream.encode(frame))
        container.mux(stream.encode(None))
    return path


def write_numbered_y4m(path: Path, count: int, rate: Fraction) -> Path:
    with Y4MWriter(path, WIDTH, HEIGHT, rate) as writer:
        for index in range(count):
            writer.write_yuv(*numbered_planes(index))
    return path


def write_numbered_yuv(path: Path, count: int) -> Path:
    with path.open("wb") as file:
        for index in range(count):
            for plane in numbered_planes(index):
                file.write(plane.tobytes())
    return path


# (suffix, container, codec): each input kind FFmpeg reads that a talking-head clip comes in
AV_KINDS = [
    ("mp4", "mp4", "libx264"),
    ("mov", "mov", "libx264"),
    ("mkv", "matroska", "libx264"),
    ("webm", "webm", "libvpx-vp9"),
    ("avi", "avi", "mpeg4"),
    ("264", "h264", "libx264"),
]


@pytest.mark.parametrize(("suffix", "container_format", "codec"), AV_KINDS)
def test_every_ffmpeg_kind_opens_with_size_count_and_rate(
    tmp_path: Path, suffix: str, container_format: str, codec: str
) -> None:
    path = write_av_clip(tmp_path / f"clip.{suffix}", container_format, codec, Fraction(30), 7)
    video = open_video(path)
    assert (video.width, video.height, video.fps, video.frame_count) == (WIDTH, HEIGHT, 30, 7)
    assert frame_numbers(video) == list(range(7))


@pytest.mark.parametrize(("suffix", "container_format", "codec"), AV_KINDS)
def test_30_hz_is_resampled_to_12_5_by_timestamps(
    tmp_path: Path, suffix: str, container_format: str, codec: str
) -> None:
    path = write_av_clip(tmp_path / f"clip.{suffix}", container_format, codec, Fraction(30), 30)
    video = open_video(path, fps=Fraction(25, 2))
    # output time k/12.5 s shows the latest frame n with n/30 <= k/12.5, n = floor(2.4 k);
    # the clip lasts 1 s, so 12.5 output frames, rounded up
    expected = [k * 12 // 5 for k in range(13)]
    assert (video.fps, video.frame_count) == (Fraction(25, 2), 13)
    assert frame_numbers(video) == expected


def test_25_and_29_97_hz_are_resampled_to_12_5(tmp_path: Path) -> None:
    at_25 = write_av_clip(tmp_path / "25.mp4", "mp4", "libx264", Fraction(25), 20)
    video = open_video(at_25, fps=Fraction(25, 2))
    assert frame_numbers(video) == list(range(0, 20, 2))
    ntsc = Fraction(30000, 1001)
    # n * 1001/30000 <= k/12.5  <=>  n <= 2400 k / 1001; 30 frames last 1.001 s -> 13 frames
    expected = [2400 * k // 1001 for k in range(13)]
    for name, container_format in (("ntsc.mp4", "mp4"), ("ntsc.mkv", "matroska")):
        # Matroska stores frame 12 at 400 ms, not 400.4: still after output time 0.4 s
        at_29_97 = write_av_clip(tmp_path / name, container_format, "libx264", ntsc, 30)
        assert frame_numbers(open_video(at_29_97, fps=Fraction(25, 2))) == expected, name


def test_millisecond_timestamps_do_not_add_a_frame(tmp_path: Path) -> None:
    # Matroska stores 11/30 s as 367 ms; 12 frames end at 0.4 s = 5 output frames exactly
    path = write_av_clip(tmp_path / "clip.mkv", "matroska", "libx264", Fraction(30), 12)
    video = open_video(path, fps=Fraction(25, 2))
    assert frame_numbers(video) == [0, 2, 4, 7, 9]


def test_irregular_timestamps_decide_the_picks(tmp_path: Path) -> None:
    times_ms = [0, 30, 70, 200, 210, 400]
    path = write_av_clip(tmp_path / "vfr.mp4", "mp4", "libx264", Fraction(25), 6, times_ms)
    video = open_video(path, fps=Fraction(25, 2))
    # output times 0, 80, 160, 240, 320, 400 ms: the latest frame at or before each
    assert frame_numbers(video)[:6] == [0, 2, 2, 4, 4, 5]


def test_resampling_y4m_goes_by_its_rate_both_ways(tmp_path: Path) -> None:
    at_25 = write_numbered_y4m(tmp_path / "25.y4m", 9, Fraction(25))
    assert frame_numbers(open_video(at_25, fps=Fraction(25, 2))) == [0, 2, 4, 6, 8]
    at_12_5 = write_numbered_y4m(tmp_path / "12.5.y4m", 3, Fraction(25, 2))
    assert frame_numbers(open_video(at_12_5, fps=Fraction(25))) == [0, 0, 1, 1, 2, 2]


def test_resample_rule_on_a_timeline() -> None:
    assert resample(Timeline.uniform(10, Fraction(25)), Fraction(25, 2)) == [0, 2, 4, 6, 8]
    assert resample(Timeline.uniform(11, Fraction(25)), Fraction(25, 2)) == [0, 2, 4, 6, 8, 10]
    assert resample(Timeline.uniform(1, Fraction(25)), Fraction(25, 2)) == [0]


def test_raw_h264_takes_its_rate_from_the_stream_not_ffmpegs_default(tmp_path: Path) -> None:
    # FFmpeg's raw H.264 demuxer assumes 25 Hz; x264 wrote 30 Hz into the SPS
    path = write_av_clip(tmp_path / "clip.h264", "h264", "libx264", Fraction(30), 30)
    assert open_video(path).fps == 30
    assert frame_numbers(open_video(path, fps=Fraction(25, 2))) == [k * 12 // 5 for k in range(13)]


def test_raw_stream_without_a_rate_needs_fps(tmp_path: Path) -> None:
    path = tmp_path / "clip.mjpeg"
    with av.open(str(path), "w", format="mjpeg") as container:
        stream = container.add_stream("mjpeg", rate=25)
        stream.width, stream.height, stream.pix_fmt = WIDTH, HEIGHT, "yuvj420p"
        for rgb in synthetic_frames(3):
            frame = av.VideoFrame.from_ndarray(rgb, format="rgb24").reformat(format="yuvj420p")
            container.mux(stream.encode(frame))
        container.mux(stream.encode(None))
    with pytest.raises(
        InputError, match=r"clip\.mjpeg: the stream states no frame rate: give one"
    ) as error:
        open_video(path)
    assert error.value.options == ("fps",)
    video = open_video(path, fps=Fraction(10))
    assert (video.fps, video.frame_count) == (10, 3)


def test_raw_yuv_reads_with_its_size_and_rate(tmp_path: Path) -> None:
    path = write_numbered_yuv(tmp_path / "clip.yuv", 5)
    video = open_video(path, fps=Fraction(25, 2), input_size=(WIDTH, HEIGHT))
    assert isinstance(video, YuvVideo)
    assert (video.width, video.height, video.fps, video.frame_count) == (64, 48, FPS, 5)
    for index, planes in enumerate(video.frames_yuv()):
        for stored, written in zip(planes, numbered_planes(index), strict=True):
            np.testing.assert_array_equal(stored, written)
    assert frame_numbers(video) == list(range(5))
    conformed = open_video(path, fps=Fraction(25, 2), size=(32, 24), input_size=(WIDTH, HEIGHT))
    assert (conformed.width, conformed.height, conformed.frame_count) == (32, 24, 5)


@pytest.mark.parametrize(
    ("input_size", "fps", "missing"),
    [
        (None, Fraction(25, 2), ("frame size", "input_size")),
        ((WIDTH, HEIGHT), None, ("rate", "fps")),
        (None, None, ("frame size and rate", "input_size, fps")),
    ],
)
def test_raw_yuv_without_size_or_rate_is_refused(tmp_path: Path, input_size, fps, missing) -> None:
    path = write_numbered_yuv(tmp_path / "clip.yuv", 2)
    what, options = missing
    with pytest.raises(InputError, match=f"give its {what} \\({options}\\)$"):
        open_video(path, fps=fps, input_size=input_size)


def test_raw_yuv_of_a_partial_frame_or_nothing_is_refused(tmp_path: Path) -> None:
    path = write_numbered_yuv(tmp_path / "clip.yuv", 2)
    with path.open("ab") as file:
        file.write(bytes(100))
    with pytest.raises(InputError, match=r"9316 bytes is not a whole number of 64x48 I420"):
        read_yuv(path, (WIDTH, HEIGHT), FPS)
    path.write_bytes(b"")
    with pytest.raises(InputError, match="holds no frames"):
        read_yuv(path, (WIDTH, HEIGHT), FPS)


def test_input_size_is_only_for_raw_yuv(tmp_path: Path) -> None:
    path = write_numbered_y4m(tmp_path / "clip.y4m", 1, FPS)
    with pytest.raises(InputError, match=r"only for raw \.yuv") as error:
        open_video(path, input_size=(WIDTH, HEIGHT))
    assert error.value.options == ("input_size",)


def test_png_directory_is_conformed_too(tmp_path: Path) -> None:
    path = tmp_path / "frames"
    write_all(PngDirWriter(path, WIDTH, HEIGHT, FPS), synthetic_frames(4))
    video = open_video(path, fps=FPS, size=(32, 24))
    assert (video.width, video.height, video.fps, video.frame_count) == (32, 24, FPS, 4)
    assert all(rgb.shape == (24, 32, 3) for rgb in video.frames_rgb())


def test_unreadable_or_empty_files_are_one_line_errors(tmp_path: Path) -> None:
    garbage = tmp_path / "garbage.mkv"
    garbage.write_bytes(b"\x1a\x45\xdf\xa3 not really matroska" * 20)
    with pytest.raises(InputError, match=r"cannot read .*garbage\.mkv") as error:
        open_video(garbage)
    assert "\n" not in str(error.value)
    empty = tmp_path / "empty.avi"
    with av.open(str(empty), "w", format="avi") as container:
        stream = container.add_stream("mpeg4", rate=25)
        stream.width, stream.height, stream.pix_fmt = WIDTH, HEIGHT, "yuv420p"
        container.start_encoding()
    with pytest.raises(InputError, match=r"empty\.avi: holds no frames"):
        open_video(empty)


@pytest.mark.parametrize("suffix", ["y4m", "mp4"])
def test_a_one_frame_clip_is_valid(tmp_path: Path, suffix: str) -> None:
    path = tmp_path / f"one.{suffix}"
    if suffix == "y4m":
        write_numbered_y4m(path, 1, Fraction(25))
    else:
        write_av_clip(path, "mp4", "libx264", Fraction(25), 1)
    video = open_video(path, fps=Fraction(25, 2), size=(88, 72))
    assert (video.width, video.height, video.frame_count) == (88, 72, 1)
    (Y,) = video.frames_luma()
    assert Y.shape == (72, 88)


# --- crop and scale ---------------------------------------------------------------------


def test_centre_crop_follows_ffmpegs_crop_expression() -> None:
    # crop='min(iw,ih*11/9)':'min(ih,iw*9/11)', sizes and offsets rounded down to even
    assert centre_crop(352, 288, CIF) == CropWindow(0, 0, 352, 288)
    assert centre_crop(176, 144, CIF) == CropWindow(0, 0, 176, 144)
    # 844 * 9/11 = 690.5 -> 690; (844 - 690) / 2 = 77 -> 76
    assert centre_crop(844, 844, CIF) == CropWindow(0, 76, 844, 690)
    # 524 * 9/11 = 428.7 -> 428; (524 - 428) / 2 = 48
    assert centre_crop(524, 524, CIF) == CropWindow(0, 48, 524, 428)
    # 320 * 9/11 = 261.8 -> 261 -> 260; (262 - 260) / 2 = 1 -> 0
    assert centre_crop(320, 262, CIF) == CropWindow(0, 0, 320, 260)
    # wide: 480 * 11/9 = 586.7 -> 586; (1280 - 586) / 2 = 347 -> 346
    assert centre_crop(1280, 480, CIF) == CropWindow(346, 0, 586, 480)


def test_crop_and_scale_keep_the_centre_and_drop_the_sides(tmp_path: Path) -> None:
    # 160x96 to 64x48 (4:3): the window is x 16..144 of the full height, scaled by 1/2
    rgb = np.full((96, 160, 3), 60, np.uint8)
    rgb[:, :16] = rgb[:, 144:] = 250  # the bands the crop drops
    rgb[32:64, 64:96] = 200  # a 32x32 square about the centre (80, 48)
    path = tmp_path / "pattern.y4m"
    write_all(Y4MWriter(path, 160, 96, FPS), [rgb])
    video = open_video(path, size=(64, 48))
    assert isinstance(video, ConformedVideo)
    assert video.crop == CropWindow(16, 0, 128, 96)
    ((Y, U, V),) = video.frames_yuv()
    assert (Y.shape, U.shape, V.shape) == ((48, 64), (24, 32), (24, 32))
    background, square = rgb_to_yuv420(rgb)[0][0, 20], rgb_to_yuv420(rgb)[0][48, 80]
    expected = np.full((48, 64), background)
    expected[16:32, 24:40] = square  # the square, halved, about the centre (32, 24)
    np.testing.assert_array_equal(Y, expected)
    (luma,) = video.frames_luma()
    np.testing.assert_array_equal(luma, Y)


def test_enlarging_and_keeping_the_size(tmp_path: Path) -> None:
    path = tmp_path / "qcif.y4m"
    write_all(Y4MWriter(path, 176, 144, FPS), [np.full((144, 176, 3), 90, np.uint8)])
    before = next(read_y4m(path).frames_yuv())
    (after,) = open_video(path, size=CIF).frames_yuv()
    for small, large in zip(before, after, strict=True):
        assert large.shape == (small.shape[0] * 2, small.shape[1] * 2)
        assert np.all(large == small[0, 0])  # flat stays flat: no ringing at the borders
    # a video already at the size and rate is the file's own reader, untouched
    assert isinstance(open_video(path, fps=FPS, size=(176, 144)), Y4MVideo)


def test_stored_size_is_the_files(tmp_path: Path) -> None:
    path = write_numbered_y4m(tmp_path / "clip.y4m", 2, FPS)
    video = conform(read_y4m(path), size=CIF)
    assert (video.width, video.height) == CIF
    assert video.stored_size == (WIDTH, HEIGHT)


def test_frames_after_the_last_pick_are_not_read(tmp_path: Path) -> None:
    path = write_numbered_y4m(tmp_path / "clip.y4m", 4, Fraction(25))
    # 4 frames at 25 Hz last 0.16 s: 12.5 Hz shows frames 0 and 2, never 3
    video = open_video(path, fps=Fraction(25, 2))
    path.write_bytes(path.read_bytes()[: -FRAME_SIZE // 2])  # frame 3 is now damaged
    assert frame_numbers(video) == [0, 2]


# --- the development clips --------------------------------------------------------------


def readme_clips() -> list[tuple[str, Fraction, int]]:
    """(file, fps, frames) from the table in the clips' README."""
    rows = []
    for line in (CLIPS / "README.md").read_text().splitlines():
        cells = [cell.strip() for cell in line.strip("|").split("|")]
        if len(cells) > 2 and cells[0].endswith(".mp4"):
            _, rate, frames = (part.strip() for part in cells[1].split(","))
            fps = Fraction(30000, 1001) if rate == "29.97" else Fraction(rate)
            rows.append((cells[0], fps, int(frames)))
    return rows


def test_development_clips_conform_to_cif_at_12_5_hz() -> None:
    require_clips()
    clips = readme_clips()
    # the README's table lists every clip there is, and each row is read
    assert clips and sorted(name for name, _, _ in clips) == sorted(
        path.name for path in CLIPS.glob("*.mp4")
    )
    for name, fps, frames in clips:
        video = open_video(CLIPS / name, fps=Fraction(25, 2), size=CIF)
        # as long as the source, rounded up to whole 12.5 Hz frames
        expected = math.ceil(frames / fps * Fraction(25, 2))
        assert (video.width, video.height, video.frame_count) == (*CIF, expected), name
        assert sum(1 for _ in video.frames_luma()) == expected, name


# --- the command line -------------------------------------------------------------------


def test_analyze_refuses_a_garbage_file_in_one_line(tmp_path: Path) -> None:
    garbage = tmp_path / "garbage.mp4"
    garbage.write_bytes(bytes(range(256)) * 8)
    result = CliRunner().invoke(main, ["analyze", str(garbage), "--faps", str(tmp_path / "o.csv")])
    assert_user_error(result, "garbage.mp4", "cannot read")


def test_analyze_refuses_a_yuv_without_its_size_in_one_line(tmp_path: Path) -> None:
    path = write_numbered_yuv(tmp_path / "clip.yuv", 2)
    result = CliRunner().invoke(main, ["analyze", str(path), "--faps", str(tmp_path / "o.csv")])
    assert_user_error(
        result,
        "raw .yuv stores no frame size or rate; give its frame size and rate (--input-size, --fps)",
    )
