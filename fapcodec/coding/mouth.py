"""The ``MOUT`` chunk (version 1.5): a picture of the open mouth.

Frame 0 mostly shows the mouth closed, so the intra picture holds nothing of the teeth
and cavity an opening mouth shows. Where the mouth opens wider than the pictures so far
show, the encoder sends that part of the frame as a still picture
(``fapcodec.video.still``) with the parameters at which it is mapped onto the model's
mouth interior; from the chunk's frame on the decoder shows what it paints there
(``fapcodec.render.appearance.InteriorTexture``). This module packs and checks the chunk;
it never decodes the picture.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

import numpy as np

from fapcodec.coding.intra import CODEC_AV1, ChunkReader
from fapcodec.coding.quantiser import FIRST_LIGHT_PARAMETER, parameter_id
from fapcodec.errors import BitstreamError
from fapcodec.params import PARAMETER_TABLE, ParameterLayout, ParameterSpec

# the mapping's unit: this part of a parameter's range (its CSV unit for a translation,
# the range itself for a FAP): 0.012 mm of tx or ty, 3.7e-5 rad of a head rotation (0.004
# mm at the lips, 100 mm from the pivot), far below a pixel's 2 mm at the mouth's
# distance; an i16 holds any parameter's reach (3 ranges at most) in it
MAPPING_LEVELS = 8192


@dataclass(frozen=True)
class MouthPicture:
    frame: int  # the first frame that shows it
    # (parameter number, value in 1/MAPPING_LEVELS of its range), non-zero
    mapping: tuple[tuple[int, int], ...]
    x: int  # the picture's top left pixel in the frame; x, y, width and height are even
    y: int
    width: int
    height: int
    codec: int
    picture: bytes  # one AV1 temporal unit of the width x height picture

    @classmethod
    def create(
        cls, frame: int, mapping: np.ndarray, layout: ParameterLayout, box, picture: bytes
    ) -> MouthPicture:
        """From the first frame that shows it, the parameters it is mapped at
        (``layout``'s columns; rounded to the mapping's unit, as the decoder sees them), its
        ``box`` in the frame ((x, y, width, height)) and the coded picture."""
        x, y, width, height = (int(v) for v in box)
        pairs = []
        for spec, value in zip(layout.specs, np.asarray(mapping, float), strict=True):
            most = round(spec.reach * MAPPING_LEVELS)
            level = int(np.clip(np.round(value / _unit(spec)), -most, most))
            if level:
                pairs.append((parameter_id(spec.column), level))
        pairs = tuple(pairs)
        return cls(frame, pairs, x, y, width, height, CODEC_AV1, picture)

    def mapping_values(self, layout: ParameterLayout) -> np.ndarray:
        """The mapping parameters in ``layout``'s columns (0 where not listed)."""
        values = layout.zeros()
        for number, level in self.mapping:
            spec = PARAMETER_TABLE[number]
            if spec.column not in layout.columns:
                raise BitstreamError(
                    f"the mouth picture is mapped with {spec.column}, not in the model"
                )
            values[layout.index(spec.column)] = level * _unit(spec)
        return values

    @property
    def origin(self) -> tuple[int, int]:
        return self.x, self.y


def pack_mouth(mouth: MouthPicture) -> bytes:
    """The ``MOUT`` chunk's data (layout in docs/FORMAT.md)."""
    return b"".join(
        [
            struct.pack(">IB", mouth.frame, len(mouth.mapping)),
            *(struct.pack(">Bh", number, level) for number, level in mouth.mapping),
            struct.pack(">4HB", mouth.x, mouth.y, mouth.width, mouth.height, mouth.codec),
            mouth.picture,
        ]
    )


def unpack_mouth(data: bytes, frame_count: int, width: int, height: int) -> MouthPicture:
    """Parse and check a ``MOUT`` chunk of a stream of ``frame_count`` frames of
    ``width`` x ``height``; the picture itself is checked when decoded."""
    reader = ChunkReader(data, "mouth chunk")
    (frame,) = reader.unpack(">I")
    if not 0 < frame < frame_count:
        raise BitstreamError(
            f"the mouth picture's frame {frame} is not one of frames 1-{frame_count - 1}"
        )
    mapping = tuple(reader.unpack(">Bh") for _ in range(reader.unpack(">B")[0]))
    numbers = [number for number, _ in mapping]
    known = all(
        n < FIRST_LIGHT_PARAMETER and abs(v) <= PARAMETER_TABLE[n].reach * MAPPING_LEVELS
        for n, v in mapping
    )
    if len(set(numbers)) != len(numbers) or not known:
        raise BitstreamError(
            "the mouth chunk's mapping parameters are unknown, repeated or too large"
        )
    x, y, w, h, codec = reader.unpack(">4HB")
    if min(w, h) <= 0 or x + w > width or y + h > height or (x | y | w | h) & 1:
        raise BitstreamError(
            f"the mouth picture's box {w}x{h} at ({x}, {y}) is not even and inside the "
            f"{width}x{height} frame"
        )
    if codec != CODEC_AV1:
        raise BitstreamError(f"the mouth picture's codec {codec} is not AV1 ({CODEC_AV1})")
    picture = reader.rest()
    if not picture:
        raise BitstreamError("the mouth chunk holds no picture")
    return MouthPicture(frame, mapping, x, y, w, h, codec, picture)


def _unit(spec: ParameterSpec) -> float:
    """The mapping's unit of a parameter, in its CSV unit."""
    return spec.limit / spec.reach / MAPPING_LEVELS
