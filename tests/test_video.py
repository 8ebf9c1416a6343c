"""Round trips and failure modes of the video readers and writers."""

from __future__ import annotations

from fractions import Fraction
from pathlib import Path

import av
import cv2
import numpy as np
import pytest

from fapcodec.errors import InputError
from fapcodec.video import (
    AvVideo,
    Mp4Writer,
    PngDirVideo,
    PngDirWriter,
    Y4MVideo,
    Y4MWriter,
    open_video,
    open_video_writer,
    read_png_dir,
    read_video,
    read_y4m,
    rgb_to_luma,
    rgb_to_yuv420,
    yuv420_to_rgb,
)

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


def test_open_video_chooses_reader_and_overrides_fps(tmp_path: Path) -> None:
    frames = synthetic_frames(2)
    for name in ("a.y4m", "b.mp4", "c"):
        write_all(open_video_writer(tmp_path / name, WIDTH, HEIGHT, FPS), frames)
    assert isinstance(open_video(tmp_path / "a.y4m"), Y4MVideo)
    assert isinstance(open_video(tmp_path / "b.mp4"), AvVideo)
    assert isinstance(open_video(tmp_path / "c"), PngDirVideo)
    assert open_video(tmp_path / "c").fps == FPS
    assert open_video(tmp_path / "c", fps=Fraction(30)).fps == 30
    assert open_video(tmp_path / "a.y4m", fps=Fraction(25)).fps == 25
