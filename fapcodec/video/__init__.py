"""Reading and writing video files: the only part of fapcodec that touches them.

Formats: YUV4MPEG2 (.y4m, lossless 4:2:0), H.264 (.mp4) and directories of PNG frames;
reading also accepts raw I420 (.yuv) and anything else FFmpeg can decode (.mov .mkv .webm
.avi, raw .264), and conforms what it reads to a picture size and frame rate.
"""

from __future__ import annotations

from fractions import Fraction
from pathlib import Path

from fapcodec.errors import InputError
from fapcodec.video.arrays import ArrayVideo
from fapcodec.video.base import DEFAULT_FPS, Timeline, Video, VideoWriter, check_fps
from fapcodec.video.colour import rgb_to_luma, rgb_to_yuv420, yuv420_to_rgb
from fapcodec.video.conform import CIF, ConformedVideo, CropWindow, centre_crop, conform, resample
from fapcodec.video.mp4 import AvVideo, Mp4Writer, read_video
from fapcodec.video.png_dir import PngDirVideo, PngDirWriter, read_png_dir
from fapcodec.video.y4m import Y4MVideo, Y4MWriter, read_y4m
from fapcodec.video.yuv import YuvVideo, read_yuv

__all__ = [
    "CIF",
    "DEFAULT_FPS",
    "ArrayVideo",
    "AvVideo",
    "ConformedVideo",
    "CropWindow",
    "Mp4Writer",
    "PngDirVideo",
    "PngDirWriter",
    "Timeline",
    "Video",
    "VideoWriter",
    "Y4MVideo",
    "Y4MWriter",
    "YuvVideo",
    "centre_crop",
    "conform",
    "open_video",
    "open_video_writer",
    "read_png_dir",
    "read_video",
    "read_y4m",
    "read_yuv",
    "resample",
    "rgb_to_luma",
    "rgb_to_yuv420",
    "yuv420_to_rgb",
]


def open_video_writer(path: Path | str, width: int, height: int, fps: Fraction) -> VideoWriter:
    """A writer for ``path``, by suffix: .y4m, .mp4, or no suffix (or a directory) for PNGs."""
    path = Path(path)
    if path.is_dir() or not path.suffix:
        return PngDirWriter(path, width, height, fps)
    suffix = path.suffix.lower()
    if suffix == ".y4m":
        return Y4MWriter(path, width, height, fps)
    if suffix == ".mp4":
        return Mp4Writer(path, width, height, fps)
    raise InputError(f"unsupported output format '{path.suffix}': use .y4m, .mp4 or a directory")


def open_video(
    path: Path | str,
    fps: Fraction | None = None,
    size: tuple[int, int] | None = None,
    input_size: tuple[int, int] | None = None,
) -> Video:
    """Open ``path`` for reading, conformed to ``fps`` and ``size`` when they are given.

    ``fps`` is the frame rate of the result. A video that times its frames is resampled to
    it (:func:`resample`); one that does not (a PNG directory, a raw .yuv, a raw stream
    that states no rate) is taken to run at it, PNGs at 12.5 Hz without it. ``size``
    (width, height) centre-crops to its aspect and scales (:func:`conform`). A raw .yuv
    stores no size: ``input_size`` gives its frames' (not the result's).
    """
    path = Path(path)
    raw = path.suffix.lower() == ".yuv" and not path.is_dir()
    if input_size is not None and not raw:
        raise InputError(
            f"{path}: an input frame size is only for raw .yuv input, which stores none",
            options=("input_size",),
        )
    if fps is not None:
        fps = check_fps(fps, path)
    if path.is_dir():
        video: Video = read_png_dir(path, DEFAULT_FPS if fps is None else fps)
    elif raw:
        video = read_yuv(path, input_size, fps)
    elif path.suffix.lower() == ".y4m":
        video = read_y4m(path)
    else:
        video = read_video(path, fps)
    return conform(video, size, fps)
