"""Raw .yuv files: I420 frames (Y, then U, then V at half size) back to back, no header.

The file stores neither its frame size nor its rate, so both come from the caller.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from dataclasses import dataclass
from fractions import Fraction
from pathlib import Path

from fapcodec.errors import InputError
from fapcodec.video.base import (
    PlanarVideo,
    Planes,
    check_fps,
    check_frame_size,
    open_for_reading,
    read_planes,
)


@dataclass
class YuvVideo(PlanarVideo):
    def frames_yuv(self) -> Iterator[Planes]:
        with open_for_reading(self.path) as file:
            for index in range(self.frame_count):
                planes = read_planes(file, self.width, self.height)
                if planes is None:
                    raise InputError(f"{self.path}: frame {index} ends early (file shrank?)")
                yield planes


def read_yuv(path: Path | str, size: tuple[int, int] | None, fps: Fraction | None) -> YuvVideo:
    """Open a raw I420 file of ``size`` (width, height) frames at ``fps``."""
    path = Path(path)
    missing = [
        (what, option)
        for what, option, value in (("frame size", "input_size", size), ("rate", "fps", fps))
        if not value
    ]
    if missing:
        raise InputError(
            f"{path}: raw .yuv stores no frame size or rate; give its "
            + " and ".join(what for what, _ in missing),
            options=tuple(option for _, option in missing),
        )
    width, height = size
    check_frame_size(width, height, path)
    with open_for_reading(path) as file:
        file_size = os.fstat(file.fileno()).st_size
    frame_size = width * height * 3 // 2
    if file_size % frame_size:
        raise InputError(
            f"{path}: {file_size} bytes is not a whole number of {width}x{height} I420 frames "
            f"({frame_size} bytes each)"
        )
    return YuvVideo(path, width, height, check_fps(fps, path), file_size // frame_size)
