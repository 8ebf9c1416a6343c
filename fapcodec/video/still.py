"""The still-picture codec: one RGB picture as an AV1 intra frame and back (PyAV).

SVT-AV1 encodes, dav1d decodes. AV1 decoding is exact by specification, so the encoder,
which analyses against its own decoded picture, and every decoder see the same pixels.
"""

from __future__ import annotations

import contextlib
import os
from fractions import Fraction

import av
import numpy as np

from fapcodec.errors import BitstreamError, InputError
from fapcodec.video.colour import rgb_to_yuv420, yuv420_to_rgb

# docs/FORMAT.md, "Intra picture", tabulates bytes and PSNR against the crf
DEFAULT_INTRA_CRF = 40
MAX_INTRA_CRF = 63


def encode_picture(rgb: np.ndarray, crf: int = DEFAULT_INTRA_CRF) -> bytes:
    """One RGB picture as an AV1 intra frame (BT.601 limited-range 4:2:0, as all of fapcodec)."""
    if not 0 <= crf <= MAX_INTRA_CRF:
        raise InputError(f"intra picture quality (crf) {crf} is outside 0..{MAX_INTRA_CRF}")
    height, width = rgb.shape[:2]
    planes = np.concatenate([plane.ravel() for plane in rgb_to_yuv420(rgb)])
    frame = av.VideoFrame.from_ndarray(planes.reshape(height * 3 // 2, width), format="yuv420p")
    with _quiet_svt():
        context = av.CodecContext.create("libsvtav1", "w")
        context.width, context.height = width, height
        context.pix_fmt = "yuv420p"
        context.time_base = Fraction(1, 25)
        context.options = {"crf": str(crf), "preset": "6"}
        packets = [*context.encode(frame), *context.encode(None)]
    return b"".join(bytes(p) for p in packets)


def decode_picture(data: bytes, width: int, height: int, what: str = "intra picture") -> np.ndarray:
    """The RGB picture of an AV1 intra frame; BitstreamError (naming ``what`` it is)
    unless it is one of that size."""
    try:
        context = av.CodecContext.create("libdav1d", "r")
        frames = [*context.decode(av.Packet(data)), *context.decode(None)]
    except av.FFmpegError as exc:
        raise BitstreamError(f"the {what} does not decode: {exc}") from None
    if len(frames) != 1 or (frames[0].width, frames[0].height) != (width, height):
        raise BitstreamError(f"the {what} is not one {width}x{height} picture")
    if frames[0].format.name != "yuv420p":
        raise BitstreamError(
            f"the {what} is {frames[0].format.name}, not an 8-bit 4:2:0 picture (yuv420p)"
        )
    picture = frames[0].reformat(format="yuv420p", dst_color_range="MPEG").to_ndarray()
    Y = picture[:height]
    chroma = picture[height:].reshape(2, height // 2, width // 2)
    return yuv420_to_rgb(Y, chroma[0], chroma[1])


@contextlib.contextmanager
def _quiet_svt():
    """SVT-AV1 prints its configuration on stderr unless told not to (SVT_LOG=1: errors)."""
    previous = os.environ.get("SVT_LOG")
    os.environ["SVT_LOG"] = "1"
    try:
        yield
    finally:
        if previous is None:
            del os.environ["SVT_LOG"]
        else:
            os.environ["SVT_LOG"] = previous
