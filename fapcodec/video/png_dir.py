"""A directory of numbered PNG frames: lossless RGB that any image tool can inspect.

A PNG directory stores no frame rate, so the reader takes it from the caller.
"""

from __future__ import annotations

import contextlib
import struct
from collections.abc import Iterator
from dataclasses import dataclass, field
from fractions import Fraction
from pathlib import Path

import cv2
import numpy as np

from fapcodec.errors import InputError
from fapcodec.video.base import DEFAULT_FPS, Video, VideoWriter, check_fps

_PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


class PngDirWriter(VideoWriter):
    """Writes ``frame_000000.png``, ... into a fresh directory swapped in at the end."""

    _directory = True

    def _open(self, temporary: Path, stack: contextlib.ExitStack) -> None:
        self._directory_path = temporary

    def _write_rgb(self, rgb: np.ndarray) -> None:
        # atomic_output replaces a directory only if it holds nothing but frame_* files.
        target = self._directory_path / f"frame_{self.frames_written:06d}.png"
        if not cv2.imwrite(str(target), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR)):
            raise InputError(f"cannot write {self.path}: encoding {target.name} failed")


@dataclass
class PngDirVideo(Video):
    files: list[Path] = field(repr=False)

    def frames_rgb(self) -> Iterator[np.ndarray]:
        for file in self.files:
            bgr = cv2.imread(str(file), cv2.IMREAD_COLOR)
            if bgr is None:
                raise InputError(f"{file}: cannot decode this PNG")
            if bgr.shape[:2] != (self.height, self.width):
                raise InputError(f"{file}: changed size while being read")
            yield cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)


def read_png_dir(path: Path | str, fps: Fraction = DEFAULT_FPS) -> PngDirVideo:
    """Open every ``*.png`` in ``path``, in name order, as one video at ``fps``."""
    path = Path(path)
    if not path.is_dir():
        raise InputError(f"{path}: not a directory of PNG frames")
    files = sorted(p for p in path.iterdir() if p.suffix.lower() == ".png" and p.is_file())
    if not files:
        raise InputError(f"{path}: holds no PNG frames")
    width, height = _png_size(files[0])
    for file in files[1:]:
        other_width, other_height = _png_size(file)
        if (other_width, other_height) != (width, height):
            raise InputError(
                f"{file}: frame size {other_width}x{other_height} differs from "
                f"{width}x{height} of {files[0].name}"
            )
    return PngDirVideo(path, width, height, check_fps(fps, path), len(files), files)


def _png_size(file: Path) -> tuple[int, int]:
    """Width and height from the IHDR chunk, so checking all frames decodes none of them."""
    try:
        with open(file, "rb") as stream:
            head = stream.read(24)
    except OSError as error:
        raise InputError(f"cannot read {file}: {error.strerror}") from error
    if len(head) < 24 or head[:8] != _PNG_SIGNATURE or head[12:16] != b"IHDR":
        raise InputError(f"{file}: not a PNG file")
    width, height = struct.unpack(">II", head[16:24])
    return width, height
