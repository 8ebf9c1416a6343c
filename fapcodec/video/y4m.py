"""YUV4MPEG2 (.y4m) 4:2:0 files: the lossless format the codec's quality is measured on.

The planes are stored as they are, so writing Y and reading it back is exact.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator
from dataclasses import dataclass
from fractions import Fraction
from pathlib import Path
from typing import BinaryIO

import numpy as np

from fapcodec.errors import InputError
from fapcodec.video.base import (
    PlanarVideo,
    Planes,
    VideoWriter,
    check_frame_size,
    open_for_reading,
    read_planes,
)
from fapcodec.video.colour import rgb_to_yuv420

_MAGIC = b"YUV4MPEG2"
_MAX_LINE = 4096  # far beyond any real header; stops a binary file being read as one line
# 8-bit 4:2:0 under its various chroma-siting names; siting does not change the layout.
_PLANAR_420 = {"420", "420jpeg", "420paldv", "420mpeg2"}


class Y4MWriter(VideoWriter):
    """Writes ``C420jpeg``, the siting that matches the 2x2 chroma averaging."""

    def _open(self, temporary: Path, stack: contextlib.ExitStack) -> None:
        self._file = stack.enter_context(temporary.open("wb"))
        rate = f"{self.fps.numerator}:{self.fps.denominator}"
        header = f"YUV4MPEG2 W{self.width} H{self.height} F{rate} Ip A1:1 C420jpeg\n"
        self._file.write(header.encode("ascii"))

    def write_yuv(self, Y: np.ndarray, U: np.ndarray, V: np.ndarray) -> None:
        """Append one frame given as uint8 4:2:0 planes, bypassing the colour conversion."""
        chroma = (self.height // 2, self.width // 2)
        self._check_plane("Y", Y, (self.height, self.width))
        self._check_plane("U", U, chroma)
        self._check_plane("V", V, chroma)
        self._write_planes((Y, U, V))
        self.frames_written += 1

    def _write_rgb(self, rgb: np.ndarray) -> None:
        self._write_planes(rgb_to_yuv420(rgb))

    def _write_planes(self, planes: Planes) -> None:
        self._file.write(b"FRAME\n")
        for plane in planes:
            self._file.write(np.ascontiguousarray(plane))


@dataclass
class Y4MVideo(PlanarVideo):
    data_offset: int  # where the first FRAME marker starts

    def frames_yuv(self) -> Iterator[Planes]:
        with open_for_reading(self.path) as file:
            file.seek(self.data_offset)
            for index in range(self.frame_count):
                _read_frame_marker(file, self.path, index)
                planes = read_planes(file, self.width, self.height)
                if planes is None:
                    raise _truncated(self.path, index)
                yield planes


def read_y4m(path: Path | str) -> Y4MVideo:
    """Open a .y4m file, checking its header and that every frame is complete."""
    path = Path(path)
    with open_for_reading(path) as file:
        header = file.readline(_MAX_LINE)
        width, height, fps = _parse_header(header, path)
        frame_count = _count_frames(file, path, width * height * 3 // 2)
    return Y4MVideo(path, width, height, fps, frame_count, data_offset=len(header))


def _parse_header(line: bytes, path: Path) -> tuple[int, int, Fraction]:
    tokens = line.split()
    if not tokens or tokens[0] != _MAGIC or not line.endswith(b"\n"):
        raise InputError(f"{path}: not a YUV4MPEG2 file")
    fields = {token[:1]: token[1:] for token in line.decode("ascii", "replace").split()[1:]}
    try:
        width, height = int(fields["W"]), int(fields["H"])
    except (KeyError, ValueError):
        raise InputError(f"{path}: y4m header lacks a valid width W and height H") from None
    check_frame_size(width, height, path)
    colour = fields.get("C", "420jpeg")
    if colour not in _PLANAR_420:
        raise InputError(f"{path}: y4m colour space C{colour}: only 8-bit 4:2:0 is supported")
    if fields.get("I", "p") != "p":
        raise InputError(f"{path}: y4m interlacing I{fields['I']}: only progressive is supported")
    return width, height, _parse_rate(fields.get("F"), path)


def _parse_rate(value: str | None, path: Path) -> Fraction:
    try:
        numerator, denominator = (int(part) for part in (value or "").split(":"))
        if numerator > 0 and denominator > 0:
            return Fraction(numerator, denominator)
    except ValueError:
        pass
    raise InputError(f"{path}: y4m header lacks a valid frame rate F<num>:<den>")


def _count_frames(file: BinaryIO, path: Path, frame_size: int) -> int:
    """Walk the FRAME markers without reading the planes, so a bad file fails up front."""
    file_size = os.fstat(file.fileno()).st_size
    count = 0
    while file.tell() < file_size:
        _read_frame_marker(file, path, count)
        end = file.tell() + frame_size
        if end > file_size:
            raise _truncated(path, count)
        file.seek(end)
        count += 1
    return count


def _read_frame_marker(file: BinaryIO, path: Path, index: int) -> None:
    # Parameters may follow "FRAME "; fapcodec has no use for them.
    line = file.readline(_MAX_LINE)
    if not line.endswith(b"\n") or line.split(maxsplit=1)[:1] != [b"FRAME"]:
        raise InputError(f"{path}: frame {index} does not start with a FRAME marker")


def _truncated(path: Path, index: int) -> InputError:
    return InputError(f"{path}: truncated y4m file, frame {index} is incomplete")
