"""A video held in memory: RGB arrays a program already has (rendered or captured)."""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from fractions import Fraction
from pathlib import Path

import numpy as np

from fapcodec.errors import InputError
from fapcodec.video.base import Video, check_fps


@dataclass
class ArrayVideo(Video):
    """Frames given as HxWx3 uint8 RGB arrays of one size, shown at ``fps``."""

    frames: Sequence[np.ndarray] = field(default=(), repr=False)

    @classmethod
    def of(cls, frames: Sequence[np.ndarray], fps: Fraction, name: str = "frames") -> ArrayVideo:
        """``frames`` as a video; ``name`` stands for its path in messages."""
        if not len(frames):
            raise InputError(f"{name}: holds no frames")
        height, width = np.shape(frames[0])[:2]
        if any(np.shape(f) != (height, width, 3) for f in frames):
            raise InputError(f"{name}: the frames are not all {width}x{height} RGB pictures")
        path = Path(name)
        return cls(path, width, height, check_fps(fps, path), len(frames), frames)

    def frames_rgb(self) -> Iterator[np.ndarray]:
        return (np.asarray(f, dtype=np.uint8) for f in self.frames)
