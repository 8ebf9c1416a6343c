"""What the readers and writers of every format share.

Readers all present :class:`Video`, so the analysis never cares where frames came from.
Writers all derive from :class:`VideoWriter`, which owns the atomic-output discipline:
a writer's output appears at its path only when its ``with`` block ends without error.
"""

from __future__ import annotations

import contextlib
from abc import ABC, abstractmethod
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from fractions import Fraction
from pathlib import Path
from types import TracebackType
from typing import BinaryIO, TypeVar

import numpy as np

from fapcodec.errors import InputError
from fapcodec.fileio import atomic_output
from fapcodec.video.colour import rgb_to_luma, rgb_to_yuv420, yuv420_to_rgb

MAX_SIZE = 8192  # larger than any talking-head video; a bigger value is a corrupt header
DEFAULT_FPS = Fraction(25, 2)  # the paper's 12.5 Hz

Planes = tuple[np.ndarray, np.ndarray, np.ndarray]  # Y, U, V of one 4:2:0 frame


def check_frame_size(width: int, height: int, path: Path | str) -> None:
    """Refuse sizes 4:2:0 cannot carry and sizes no sane file has."""
    if not (0 < width <= MAX_SIZE and 0 < height <= MAX_SIZE):
        raise InputError(f"{path}: frame size {width}x{height} is not within 1..{MAX_SIZE}")
    if width % 2 or height % 2:
        raise InputError(f"{path}: frame size {width}x{height} is odd; 4:2:0 needs even sizes")


def check_fps(fps: Fraction, path: Path | str) -> Fraction:
    """``fps`` as an exact Fraction, refused unless positive."""
    rate = Fraction(fps)
    if rate <= 0:
        raise InputError(f"{path}: frame rate {rate} is not positive")
    return rate


def open_for_reading(path: Path) -> BinaryIO:
    try:
        return open(path, "rb")
    except OSError as error:
        raise InputError(f"cannot read {path}: {error.strerror}") from error


def read_planes(file: BinaryIO, width: int, height: int) -> Planes | None:
    """The next I420 frame (Y, then U, then V, no padding), or None if the file ends first."""
    luma_size = width * height
    chroma_size = luma_size // 4
    data = bytearray(luma_size + 2 * chroma_size)
    if file.readinto(data) != len(data):
        return None
    samples = np.frombuffer(data, np.uint8)
    chroma_shape = (height // 2, width // 2)
    return (
        samples[:luma_size].reshape(height, width),
        samples[luma_size : luma_size + chroma_size].reshape(chroma_shape),
        samples[luma_size + chroma_size :].reshape(chroma_shape),
    )


@dataclass(frozen=True)
class Timeline:
    """When each frame of a video is shown, in seconds from the first, and when the last ends."""

    times: Sequence[Fraction]  # non-decreasing, starting at 0
    end: Fraction

    @classmethod
    def uniform(cls, frame_count: int, fps: Fraction) -> Timeline:
        """Frame n at n / fps: formats that store a rate but no timestamps."""
        return cls([Fraction(n) / fps for n in range(frame_count)], frame_count / fps)


@dataclass
class Video(ABC):
    """A video opened for reading; the ``frames_*`` iterators each restart at frame 0.

    Frames are read one at a time, so memory stays bounded whatever the length.
    """

    path: Path
    width: int
    height: int
    fps: Fraction
    frame_count: int

    def __post_init__(self) -> None:
        if self.frame_count == 0:
            raise InputError(f"{self.path}: holds no frames")

    @property
    def stored_size(self) -> tuple[int, int]:
        """Width and height of the pictures in the file, before any conforming."""
        return self.width, self.height

    def timeline(self) -> Timeline:
        """When each frame is shown; what resampling to another rate goes by."""
        return Timeline.uniform(self.frame_count, self.fps)

    @abstractmethod
    def frames_rgb(self) -> Iterator[np.ndarray]:
        """HxWx3 uint8 RGB frames."""

    def first_frame_rgb(self) -> np.ndarray:
        """Frame 0 as HxWx3 uint8 RGB."""
        return next(iter(self.frames_rgb()))

    def frames_yuv(self) -> Iterator[Planes]:
        """(Y, U, V) uint8 4:2:0 planes."""
        return (rgb_to_yuv420(rgb) for rgb in self.frames_rgb())

    def frames_luma(self) -> Iterator[np.ndarray]:
        """HxW float32 luma on the 16..235 scale."""
        return (rgb_to_luma(rgb) for rgb in self.frames_rgb())


class PlanarVideo(Video):
    """A video whose frames are 4:2:0 planes; RGB and luma derive from them."""

    @abstractmethod
    def frames_yuv(self) -> Iterator[Planes]:
        """(Y, U, V) uint8 4:2:0 planes."""

    def frames_rgb(self) -> Iterator[np.ndarray]:
        return (yuv420_to_rgb(*planes) for planes in self.frames_yuv())

    def frames_luma(self) -> Iterator[np.ndarray]:
        return (Y.astype(np.float32) for Y, _, _ in self.frames_yuv())


_Writer = TypeVar("_Writer", bound="VideoWriter")


class VideoWriter(ABC):
    """Context manager writing frames to ``path`` through :func:`atomic_output`.

    Subclasses open their resources on the exit stack in :meth:`_open`, so a failure
    anywhere, including in :meth:`_finish`, closes them and discards the partial output.
    """

    _directory = False  # whether the output is a directory rather than a file

    def __init__(self, path: Path | str, width: int, height: int, fps: Fraction) -> None:
        self.path = Path(path)
        check_frame_size(width, height, self.path)
        self.fps = check_fps(fps, self.path)
        self.width = width
        self.height = height
        self.frames_written = 0
        self._stack: contextlib.ExitStack | None = None

    def __enter__(self: _Writer) -> _Writer:
        with contextlib.ExitStack() as stack:
            temporary = stack.enter_context(atomic_output(self.path, directory=self._directory))
            self._open(temporary, stack)
            self._stack = stack.pop_all()
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> bool:
        stack, self._stack = self._check_open(), None
        if exc_type is None:
            # Runs first; if finishing fails, that error unwinds the rest and aborts.
            stack.callback(self._finish)
        return stack.__exit__(exc_type, exc, tb)

    def write(self, rgb: np.ndarray) -> None:
        """Append one HxWx3 uint8 RGB frame."""
        self._check_plane("frame", rgb, (self.height, self.width, 3))
        self._write_rgb(rgb)
        self.frames_written += 1

    def _check_open(self) -> contextlib.ExitStack:
        if self._stack is None:
            raise RuntimeError(f"{type(self).__name__} is used outside its with-block")
        return self._stack

    def _check_plane(self, name: str, array: np.ndarray, shape: tuple[int, ...]) -> None:
        self._check_open()
        if array.shape != shape or array.dtype != np.uint8:
            raise ValueError(
                f"{name} must be uint8 of shape {shape}, got {array.dtype} {array.shape}"
            )

    @abstractmethod
    def _open(self, temporary: Path, stack: contextlib.ExitStack) -> None:
        """Start writing to ``temporary``; register anything to close on ``stack``."""

    @abstractmethod
    def _write_rgb(self, rgb: np.ndarray) -> None:
        """Write one validated frame; :attr:`frames_written` is its index."""

    def _finish(self) -> None:  # noqa: B027 (an optional hook: only some formats need it)
        """Complete the output after the last frame (before resources close)."""
