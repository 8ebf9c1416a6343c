"""The intra picture: what a real-video stream carries besides the FAPs (chunk ``INTR``).

For a real person the decoder needs the person: the shape adaptation of the generic head
(``fapcodec.model.shape``), the parameters at which frame 0 was mapped onto it as texture,
and frame 0 itself, coded once as a still picture that is both the face's texture and the
background. The still coder is AV1 (SVT-AV1 to encode, dav1d to decode, through PyAV):
measured on the four development clips at CIF it needs 35-45 % fewer bytes than WebP and
about half of JPEG at equal luma PSNR (docs/FORMAT.md, "Intra picture"). AV1 decoding is
exact by specification, so the encoder, which analyses against its own decoded picture,
and every decoder see the same pixels. No GL here.
"""

from __future__ import annotations

import contextlib
import os
import struct
from dataclasses import dataclass
from fractions import Fraction

import numpy as np

from fapcodec.coding.quantiser import from_micro, parameter_id, to_micro
from fapcodec.errors import BitstreamError, InputError
from fapcodec.model.shape import SHAPE_PARAMETERS, Shape
from fapcodec.params import PARAMETER_TABLE, ParameterLayout
from fapcodec.video.colour import rgb_to_yuv420, yuv420_to_rgb

CODEC_AV1 = 1
DEFAULT_INTRA_CRF = 40  # about 39 dB luma PSNR on the development clips, 2 kB at CIF
MAX_INTRA_CRF = 63
MAX_MAPPING_PARAMETERS = 255


@dataclass(frozen=True)
class IntraPicture:
    shape: tuple[int, ...]  # micro-units, in fapcodec.model.shape.SHAPE_PARAMETERS order
    mapping: tuple[tuple[int, int], ...]  # (parameter number, value in micro-units), non-zero
    codec: int
    picture: bytes  # one AV1 temporal unit (low-overhead OBU format) of the frame-0 picture

    @classmethod
    def create(cls, shape: Shape, mapping: np.ndarray, layout: ParameterLayout, picture: bytes):
        """From a shape, the parameters frame 0 was mapped at (``layout``) and the picture;
        values are rounded to micro-units, as the decoder will see them."""
        micro = to_micro(mapping)
        pairs = tuple(
            (parameter_id(column), int(value))
            for column, value in zip(layout.columns, micro, strict=True)
            if value
        )
        return cls(tuple(int(v) for v in to_micro(shape.values)), pairs, CODEC_AV1, picture)

    def shape_values(self) -> Shape:
        return Shape(tuple(float(v) for v in from_micro(np.array(self.shape))))

    def mapping_micro(self, layout: ParameterLayout) -> np.ndarray:
        """The mapping parameters in ``layout``'s columns, micro-units (int64)."""
        micro = np.zeros(len(layout), np.int64)
        for number, value in self.mapping:
            column = PARAMETER_TABLE[number].column
            if column not in layout.columns:
                raise BitstreamError(f"the intra picture is mapped with {column}, not in the model")
            micro[layout.index(column)] = value
        return micro

    def mapping_values(self, layout: ParameterLayout) -> np.ndarray:
        return from_micro(self.mapping_micro(layout))


def encode_picture(rgb: np.ndarray, crf: int = DEFAULT_INTRA_CRF) -> bytes:
    """One RGB picture as an AV1 intra frame (BT.601 limited-range 4:2:0, as all of fapcodec)."""
    import av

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


def decode_picture(data: bytes, width: int, height: int) -> np.ndarray:
    """The RGB picture of an AV1 intra frame; BitstreamError unless it is one of that size."""
    import av

    try:
        context = av.CodecContext.create("libdav1d", "r")
        frames = [*context.decode(av.Packet(data)), *context.decode(None)]
    except av.FFmpegError as exc:
        raise BitstreamError(f"the intra picture does not decode: {exc}") from None
    if len(frames) != 1 or (frames[0].width, frames[0].height) != (width, height):
        raise BitstreamError(f"the intra picture is not one {width}x{height} picture")
    picture = frames[0].reformat(format="yuv420p", dst_color_range="MPEG").to_ndarray()
    Y = picture[:height]
    chroma = picture[height:].reshape(2, height // 2, width // 2)
    return yuv420_to_rgb(Y, chroma[0], chroma[1])


def pack_intra(intra: IntraPicture) -> bytes:
    """The ``INTR`` chunk's data (layout in docs/FORMAT.md)."""
    if len(intra.mapping) > MAX_MAPPING_PARAMETERS:
        raise ValueError("too many mapping parameters")
    parts = [
        struct.pack(">B", len(intra.shape)),
        struct.pack(f">{len(intra.shape)}i", *intra.shape),
    ]
    parts.append(struct.pack(">B", len(intra.mapping)))
    parts += [struct.pack(">Bi", number, value) for number, value in intra.mapping]
    parts.append(struct.pack(">B", intra.codec))
    parts.append(intra.picture)
    return b"".join(parts)


def unpack_intra(data: bytes) -> IntraPicture:
    """Parse and check an ``INTR`` chunk; the picture itself is checked when decoded."""
    reader = _Reader(data)
    count = reader.unpack(">B")[0]
    if count != len(SHAPE_PARAMETERS):
        raise BitstreamError(
            f"the intra chunk has {count} shape values, not {len(SHAPE_PARAMETERS)}"
        )
    shape = reader.unpack(f">{count}i")
    mapping = tuple(reader.unpack(">Bi") for _ in range(reader.unpack(">B")[0]))
    numbers = [number for number, _ in mapping]
    if len(set(numbers)) != len(numbers) or not all(n < len(PARAMETER_TABLE) for n in numbers):
        raise BitstreamError("the intra chunk's mapping parameters are unknown or repeated")
    try:
        Shape(tuple(float(v) for v in from_micro(np.array(shape))))
    except InputError as exc:
        raise BitstreamError(f"the intra chunk's {exc}") from None
    codec = reader.unpack(">B")[0]
    if codec != CODEC_AV1:
        raise BitstreamError(f"the intra picture's codec {codec} is not AV1 ({CODEC_AV1})")
    picture = reader.rest()
    if not picture:
        raise BitstreamError("the intra chunk holds no picture")
    return IntraPicture(tuple(shape), mapping, codec, picture)


class _Reader:
    def __init__(self, data: bytes):
        self.data, self.offset = data, 0

    def unpack(self, layout: str) -> tuple:
        size = struct.calcsize(layout)
        if self.offset + size > len(self.data):
            raise BitstreamError("the intra chunk is truncated")
        values = struct.unpack_from(layout, self.data, self.offset)
        self.offset += size
        return values

    def rest(self) -> bytes:
        return self.data[self.offset :]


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
