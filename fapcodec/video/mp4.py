"""H.264 .mp4 output and reading any container FFmpeg knows, both through PyAV.

The writer converts with fapcodec's own BT.601 matrix and tags the stream as BT.601
limited range, so players and :func:`read_video` decode it with the same matrix.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from fractions import Fraction
from pathlib import Path
from typing import TypeVar

import av
import numpy as np

from fapcodec.errors import InputError
from fapcodec.video.base import Planes, Timeline, Video, VideoWriter, check_frame_size
from fapcodec.video.colour import rgb_to_yuv420

# H.264 VUI code points (ITU-T H.273): SMPTE 170M is BT.601 at 525 lines; 1 is limited range.
_BT601 = 6
_LIMITED_RANGE = 1
# libavformat's flag for demuxers whose files carry no timestamps (raw elementary streams).
_AVFMT_NOTIMESTAMPS = 0x0080

_Frame = TypeVar("_Frame")


@contextlib.contextmanager
def _av_errors(action: str, path: Path) -> Iterator[None]:
    """Turn FFmpeg's failures, which carry errno-style reasons, into one-line InputErrors."""
    try:
        yield
    except (av.error.FFmpegError, OSError) as error:
        reason = getattr(error, "strerror", None) or str(error)
        raise InputError(f"cannot {action} {path}: {reason}") from error


class Mp4Writer(VideoWriter):
    """H.264 at x264's constant quality ``crf``; 18 is about visually lossless."""

    def __init__(
        self, path: Path | str, width: int, height: int, fps: Fraction, crf: int = 18
    ) -> None:
        super().__init__(path, width, height, fps)
        if not 0 <= crf <= 51:
            raise InputError(f"{self.path}: x264 crf {crf} is not within 0..51")
        self.crf = crf

    def _open(self, temporary: Path, stack: contextlib.ExitStack) -> None:
        with _av_errors("write", self.path):
            # The temporary name ends in .tmp, so the container cannot come from the suffix.
            self._container = av.open(str(temporary), "w", format="mp4")
            stack.callback(self._container.close)  # on abort; closing twice is harmless
            self._stream = self._container.add_stream("libx264", rate=self.fps)
            self._stream.width = self.width
            self._stream.height = self.height
            self._stream.pix_fmt = "yuv420p"
            self._stream.options = {"crf": str(self.crf)}
            context = self._stream.codec_context
            context.time_base = 1 / self.fps
            context.colorspace = context.color_primaries = context.color_trc = _BT601
            context.color_range = _LIMITED_RANGE

    def _write_rgb(self, rgb: np.ndarray) -> None:
        planes = np.concatenate([plane.ravel() for plane in rgb_to_yuv420(rgb)])
        frame = av.VideoFrame.from_ndarray(
            planes.reshape(self.height * 3 // 2, self.width), format="yuv420p"
        )
        frame.pts = self.frames_written
        frame.time_base = 1 / self.fps
        with _av_errors("write", self.path):
            self._container.mux(self._stream.encode(frame))

    def _finish(self) -> None:
        with _av_errors("write", self.path):
            self._container.mux(self._stream.encode(None))  # drain x264's look-ahead
            self._container.close()  # writes the index; an error here must abort the output


@dataclass
class AvVideo(Video):
    """A video decoded by FFmpeg; the first video stream is the one read.

    Planes and luma come from the decoded picture itself rather than through RGB, so
    they carry none of swscale's YUV-to-RGB rounding (about half a level, biased down).

    A stream whose display matrix turns its pictures by a quarter turn or a half (a
    phone's upright video is stored on its side) is read turned as a player shows it, and
    pictures of an odd width or height lose their last column or row (4:2:0 needs even
    sizes); ``width`` and ``height`` are the pictures' as read.
    """

    timestamps: Timeline = field(repr=False)
    # counterclockwise quarter turns from the stored pictures to the shown ones
    quarter_turns: int = 0
    stored: tuple[int, int] | None = None  # the decoded pictures' size (None: as read)

    def timeline(self) -> Timeline:
        return self.timestamps

    @property
    def stored_size(self) -> tuple[int, int]:
        return self.stored or (self.width, self.height)

    @property
    def _even(self) -> tuple[int, int]:
        width, height = self.stored_size
        return width & ~1, height & ~1

    def frames_rgb(self) -> Iterator[np.ndarray]:
        return self._decode(lambda frame: self._turned(self._rgb(frame)))

    def _rgb(self, frame: av.VideoFrame) -> np.ndarray:
        width, height = self._even
        return frame.to_ndarray(format="rgb24")[:height, :width]

    def frames_yuv(self) -> Iterator[Planes]:
        check_frame_size(self.width, self.height, self.path)
        return self._decode(self._planes)

    def frames_luma(self) -> Iterator[np.ndarray]:
        return (Y.astype(np.float32) for Y, _, _ in self.frames_yuv())

    def _planes(self, frame: av.VideoFrame) -> Planes:
        if self._even != self.stored_size:  # odd: cropped in RGB, which has no chroma grid
            return tuple(self._turned(plane) for plane in rgb_to_yuv420(self._rgb(frame)))
        # Full-range (yuvj) and non-4:2:0 sources are converted; ours pass through untouched.
        picture = frame.reformat(format="yuv420p", dst_color_range="MPEG").to_ndarray()
        width, height = self.stored_size
        chroma = picture[height:].reshape(2, height // 2, width // 2)
        return self._turned(picture[:height]), self._turned(chroma[0]), self._turned(chroma[1])

    def _turned(self, picture: np.ndarray) -> np.ndarray:
        if not self.quarter_turns:
            return picture
        return np.ascontiguousarray(np.rot90(picture, self.quarter_turns))

    def _decode(self, convert: Callable[[av.VideoFrame], _Frame]) -> Iterator[_Frame]:
        with _av_errors("decode", self.path), av.open(str(self.path)) as container:
            stream = container.streams.video[0]
            stream.thread_type = "AUTO"
            for frame in container.decode(stream):
                _check_same_size(frame, *self.stored_size, self.path)
                yield convert(frame)


def read_video(path: Path | str, fps: Fraction | None = None) -> AvVideo:
    """Open a video file with PyAV, decoding it once to count its frames and time them.

    Containers often state no frame count (Matroska, raw streams) or one that is not what
    decodes, so the count is what the decoder gives. ``fps`` is the rate of a raw stream
    that states none (an H.264 stream without timing information, MJPEG); other files
    keep their own.
    """
    path = Path(path)
    with _av_errors("read", path), av.open(str(path)) as container:
        if not container.streams.video:
            raise InputError(f"{path}: holds no video stream")
        stream = container.streams.video[0]
        stream.thread_type = "AUTO"
        frames = container.decode(stream)
        first = next(frames, None)
        if first is None:
            raise InputError(f"{path}: holds no frames")
        width, height = first.width, first.height
        stamps = [first.pts]
        for frame in frames:
            _check_same_size(frame, width, height, path)
            stamps.append(frame.pts)
        if container.format.flags & _AVFMT_NOTIMESTAMPS or None in stamps:
            # A raw stream's timestamps are FFmpeg's invention (25 Hz unless the codec
            # states a rate); only the rate the bitstream itself carries counts.
            rate = stream.codec_context.framerate or fps
            if not rate:
                raise InputError(
                    f"{path}: the stream states no frame rate: give one", options=("fps",)
                )
            timeline = Timeline.uniform(len(stamps), Fraction(rate))
        else:
            rate = stream.average_rate or stream.guessed_rate or fps
            if not rate:
                raise InputError(f"{path}: the video stream declares no frame rate")
            timeline = _container_timeline(stamps, Fraction(stream.time_base), Fraction(rate))
    turns = _quarter_turns(first, path)
    stored = (width, height)
    width, height = width & ~1, height & ~1
    if turns % 2:
        width, height = height, width
    return AvVideo(path, width, height, Fraction(rate), len(stamps), timeline, turns, stored)


def _quarter_turns(frame: av.VideoFrame, path: Path) -> int:
    """The counterclockwise quarter turns the frame's display matrix asks for (0 to 3)."""
    # counterclockwise, -180..180; 0 without a display matrix (or a PyAV too old to read it)
    degrees = getattr(frame, "rotation", 0)
    turns = round(degrees / 90)
    if abs(degrees - 90 * turns) > 1:
        raise InputError(
            f"{path}: pictures shown turned by {degrees} degrees, not by quarter turns"
        )
    return turns % 4


def _container_timeline(stamps: list[int], tick: Fraction, fps: Fraction) -> Timeline:
    """Times from the first frame; the last frame lasts one nominal frame period.

    A time within half a tick of the nominal grid n / fps is put on it: containers round
    (Matroska to milliseconds, so 12 frames at 29.97 Hz start at 400 ms instead of 400.4),
    and rounding must not decide which frame is shown at an output time.
    """
    times, latest = [], stamps[0]
    for stamp in stamps:
        # The decoder returns frames in display order; a stamp that goes back is damage,
        # and holding the previous time keeps the timeline non-decreasing.
        latest = max(latest, stamp)
        time = (latest - stamps[0]) * tick
        on_grid = round(time * fps) / fps
        times.append(on_grid if abs(time - on_grid) <= tick / 2 else time)
    return Timeline(times, times[-1] + 1 / fps)


def _check_same_size(frame: av.VideoFrame, width: int, height: int, path: Path) -> None:
    if (frame.width, frame.height) != (width, height):
        raise InputError(f"{path}: frame size changes within the video")
