"""Bringing any video to the picture size and frame rate the codec works at.

The counterpart of the reference ``ffmpeg -vf "crop='min(iw,ih*11/9)':'min(ih,iw*9/11)',
scale=352:288,fps=12.5"`` (other sizes crop to their own aspect): the same crop window;
each 4:2:0 plane scaled by area averaging when shrinking and bicubic when enlarging
(ffmpeg's scale is bicubic both ways); the frame shown at each output time as the fps
filter picks it with ``round=up`` (:func:`resample`). One frame at a time, so memory
stays bounded whatever the length.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from fractions import Fraction
from typing import TypeVar

import cv2
import numpy as np

from fapcodec.errors import InputError
from fapcodec.video.base import Planes, Timeline, Video, check_fps, check_frame_size
from fapcodec.video.colour import yuv420_to_rgb

CIF = (352, 288)  # the paper's picture size, the default for analysis

_Frame = TypeVar("_Frame")
_Converted = TypeVar("_Converted")


@dataclass(frozen=True)
class CropWindow:
    x: int
    y: int
    width: int
    height: int


def centre_crop(width: int, height: int, aspect: tuple[int, int]) -> CropWindow:
    """The largest centred window of ``aspect`` (width, height) in a width x height picture.

    As ffmpeg's ``crop='min(iw,ih*W/H)':'min(ih,iw*H/W)'`` computes it for 4:2:0: the sizes
    are truncated and then, like the offsets, rounded down to even numbers, so the window
    starts and ends on whole chroma samples.
    """
    aspect_width, aspect_height = aspect
    crop_width = min(width, height * aspect_width // aspect_height) & ~1
    crop_height = min(height, width * aspect_height // aspect_width) & ~1
    x = (width - crop_width) // 2 & ~1
    y = (height - crop_height) // 2 & ~1
    return CropWindow(x, y, crop_width, crop_height)


def resample(timeline: Timeline, fps: Fraction) -> list[int]:
    """For each output time k / fps, the index of the source frame shown at that time.

    That is the frame with the latest timestamp <= k / fps; output times run while they
    fall before the end of the last frame, so the result lasts as long as the source
    (rounded up to whole output frames). This is ffmpeg's ``fps`` filter with
    ``round=up``; its default, ``round=near``, instead shows the latest frame before
    (k + 1/2) / fps, which can be one source frame later.
    """
    times = timeline.times
    picks: list[int] = []
    shown = 0
    while not picks or Fraction(len(picks)) / fps < timeline.end:
        now = Fraction(len(picks)) / fps
        while shown + 1 < len(times) and times[shown + 1] <= now:
            shown += 1
        picks.append(shown)
    return picks


@dataclass
class ConformedVideo(Video):
    """``source`` resampled in time (``picks``) and centre-cropped and scaled (``crop``).

    A frame that several output frames show is converted once and given out as the same
    array each time.
    """

    source: Video = field(repr=False)
    picks: tuple[int, ...] = field(repr=False)  # per output frame, the source frame shown
    crop: CropWindow | None  # None keeps the source's pictures as they are

    @property
    def stored_size(self) -> tuple[int, int]:
        return self.source.stored_size

    def frames_yuv(self) -> Iterator[Planes]:
        return self._pick(self.source.frames_yuv(), self._conform_planes)

    def frames_rgb(self) -> Iterator[np.ndarray]:
        if self.crop is None:
            return self._pick(self.source.frames_rgb(), _unchanged)
        return self._pick(
            self.source.frames_yuv(), lambda planes: yuv420_to_rgb(*self._conform_planes(planes))
        )

    def frames_luma(self) -> Iterator[np.ndarray]:
        if self.crop is None:
            return self._pick(self.source.frames_luma(), _unchanged)
        crop, size = self.crop, (self.width, self.height)
        return self._pick(
            self.source.frames_yuv(),
            lambda planes: _crop_and_scale(planes[0], crop, size, 1).astype(np.float32),
        )

    def _conform_planes(self, planes: Planes) -> Planes:
        if self.crop is None:
            return planes
        crop, size = self.crop, (self.width, self.height)
        Y, U, V = planes
        return (
            _crop_and_scale(Y, crop, size, 1),
            _crop_and_scale(U, crop, size, 2),
            _crop_and_scale(V, crop, size, 2),
        )

    def _pick(
        self, frames: Iterator[_Frame], convert: Callable[[_Frame], _Converted]
    ) -> Iterator[_Converted]:
        """The picked frames, converted; frames after the last pick are never decoded."""
        numbered = enumerate(frames)
        index, frame = -1, None
        converted_index, converted = -1, None
        for pick in self.picks:
            while index < pick:
                item = next(numbered, None)
                if item is None:
                    raise InputError(
                        f"{self.path}: ended after {index + 1} frames, "
                        f"{self.source.frame_count} were counted"
                    )
                index, frame = item
            if converted_index != index:
                converted_index, converted = index, convert(frame)
            yield converted


def _unchanged(frame: _Frame) -> _Frame:
    return frame


def _crop_and_scale(
    plane: np.ndarray, crop: CropWindow, size: tuple[int, int], subsampling: int
) -> np.ndarray:
    """One plane, whose samples each cover ``subsampling`` pixels each way, cut and scaled."""
    x, y = crop.x // subsampling, crop.y // subsampling
    window = plane[y : y + crop.height // subsampling, x : x + crop.width // subsampling]
    width, height = size[0] // subsampling, size[1] // subsampling
    if window.shape == (height, width):
        return np.ascontiguousarray(window)
    # Area averaging is the alias-free way down; cubic keeps edges sharper going up.
    interpolation = cv2.INTER_AREA if width < window.shape[1] else cv2.INTER_CUBIC
    return cv2.resize(window, (width, height), interpolation=interpolation)


def conform(
    video: Video, size: tuple[int, int] | None = None, fps: Fraction | None = None
) -> Video:
    """``video`` at ``size`` (width, height) and ``fps``; None keeps the video's own.

    The size is reached by :func:`centre_crop` to its aspect and then scaling; the rate by
    :func:`resample` on the video's timestamps. A video that already has both is returned
    as it is, so it is read exactly as before.
    """
    picks = list(range(video.frame_count))
    if fps is None:
        fps = video.fps
    else:
        fps = check_fps(fps, video.path)
        picks = resample(video.timeline(), fps)
    crop = None
    if size is not None and size != (video.width, video.height):
        check_frame_size(*size, video.path)
        crop = centre_crop(video.width, video.height, size)
        if crop.width == 0 or crop.height == 0:
            raise InputError(
                f"{video.path}: a {video.width}x{video.height} picture is too "
                f"small to crop to {size[0]}:{size[1]}"
            )
    if crop is None and fps == video.fps and picks == list(range(video.frame_count)):
        return video
    width, height = (video.width, video.height) if crop is None else size
    return ConformedVideo(
        video.path, width, height, fps, len(picks), source=video, picks=tuple(picks), crop=crop
    )
