"""Reading and writing video files: the only part of fapcodec that touches them.

Formats: YUV4MPEG2 (.y4m, lossless 4:2:0), H.264 (.mp4) and directories of PNG frames;
reading also accepts any other container FFmpeg can decode.
"""

from __future__ import annotations

from fractions import Fraction
from pathlib import Path

from fapcodec.errors import InputError
from fapcodec.video.base import DEFAULT_FPS, Video, VideoWriter, check_fps
from fapcodec.video.colour import rgb_to_luma, rgb_to_yuv420, yuv420_to_rgb
from fapcodec.video.mp4 import AvVideo, Mp4Writer, read_video
from fapcodec.video.png_dir import PngDirVideo, PngDirWriter, read_png_dir
from fapcodec.video.y4m import Y4MVideo, Y4MWriter, read_y4m

__all__ = [
    "DEFAULT_FPS",
    "AvVideo",
    "Mp4Writer",
    "PngDirVideo",
    "PngDirWriter",
    "Video",
    "VideoWriter",
    "Y4MVideo",
    "Y4MWriter",
    "open_video",
    "open_video_writer",
    "read_png_dir",
    "read_video",
    "read_y4m",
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


def open_video(path: Path | str, fps: Fraction | None = None) -> Video:
    """Open ``path`` for reading; ``fps`` overrides the file's rate (PNGs default to 12.5 Hz)."""
    path = Path(path)
    if path.is_dir():
        return read_png_dir(path, DEFAULT_FPS if fps is None else fps)
    video = read_y4m(path) if path.suffix.lower() == ".y4m" else read_video(path)
    if fps is not None:
        video.fps = check_fps(fps, path)
    return video
