"""The ``INTR`` chunk: what a real-video stream carries besides the FAPs.

For a real person the decoder needs the person: the shape adaptation of the generic head
(values of ``fapcodec.params.SHAPE_PARAMETERS`` and, from version 1.3, moves of single
feature points), the parameters at which frame 0 was
mapped onto it as texture, and frame 0 itself, coded once as a still picture
(``fapcodec.video.still``) that is both the face's texture and the background. This module
packs and checks the chunk; it never decodes the picture.
"""

from __future__ import annotations

import struct
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from fapcodec.coding.container import INTRA_MINOR_VERSION, SHAPE_POINTS_MINOR_VERSION
from fapcodec.coding.quantiser import from_micro, parameter_id, to_micro
from fapcodec.errors import BitstreamError
from fapcodec.params import (
    PARAMETER_TABLE,
    SHAPE_PARAMETERS,
    ParameterLayout,
    shape_points_problem,
    shape_problem,
)

CODEC_AV1 = 1  # the only still-picture codec a stream may name (docs/FORMAT.md)
MAX_MAPPING_PARAMETERS = 255
MAX_SHAPE_POINTS = 255
POINT_UNIT = 0.01  # mm: a hundredth of a pixel on a face filling CIF, in an i16


@dataclass(frozen=True)
class IntraPicture:
    shape: tuple[int, ...]  # micro-units, in fapcodec.params.SHAPE_PARAMETERS order
    # moved feature points: (FDP group, number within it, dx, dy in POINT_UNIT mm)
    points: tuple[tuple[int, int, int, int], ...]
    mapping: tuple[tuple[int, int], ...]  # (parameter number, value in micro-units), non-zero
    codec: int
    picture: bytes  # one AV1 temporal unit (low-overhead OBU format) of the frame-0 picture

    @classmethod
    def create(
        cls, shape, points, mapping: np.ndarray, layout: ParameterLayout, picture: bytes
    ) -> IntraPicture:
        """From the shape's values and moved points (name, dx, dy), the parameters frame 0
        was mapped at (``layout``) and the picture; values are rounded to micro-units, as
        the decoder will see them."""
        micro = to_micro(mapping)
        pairs = tuple(
            (parameter_id(column), int(value))
            for column, value in zip(layout.columns, micro, strict=True)
            if value
        )
        points = tuple(
            (*_fdp_numbers(name), *(round(v / POINT_UNIT) for v in (dx, dy)))
            for name, dx, dy in points
        )
        values = tuple(int(v) for v in to_micro(np.asarray(shape, float)))
        return cls(values, points, pairs, CODEC_AV1, picture)

    def shape_values(self) -> tuple[float, ...]:
        """The shape's values as the decoder builds the head from them."""
        return tuple(float(v) for v in from_micro(np.array(self.shape)))

    def shape_points(self) -> tuple[tuple[str, float, float], ...]:
        """The moved feature points (name, dx, dy in mm) as the decoder builds the head."""
        return tuple(
            (f"{group}.{number}", dx * POINT_UNIT, dy * POINT_UNIT)
            for group, number, dx, dy in self.points
        )

    @property
    def minor_version(self) -> int:
        """The lowest stream version that holds this chunk."""
        return SHAPE_POINTS_MINOR_VERSION if self.points else INTRA_MINOR_VERSION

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

    def mapping_of(self, parameters: Sequence[int]) -> np.ndarray:
        """The mapping parameters by stream parameter number, micro-units (int64); 0 for
        any not in the mapping (the light never is)."""
        mapping = dict(self.mapping)
        return np.array([mapping.get(number, 0) for number in parameters], dtype=np.int64)


def mapping_offsets(
    micro: np.ndarray, parameters: Sequence[int], intra: IntraPicture | None
) -> np.ndarray:
    """What the packets code of absolute values ``micro`` ((frames, parameters) with these
    stream parameter numbers, micro-units): with an intra picture, the offset from its
    mapping (docs/FORMAT.md, "HEAD"), so frame 0 shows the mapping exactly whatever the
    steps; without one, the values themselves."""
    micro = np.asarray(micro, dtype=np.int64)
    return micro if intra is None else micro - intra.mapping_of(parameters)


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


def pack_shape_points(intra: IntraPicture) -> bytes | None:
    """The ``SHAP`` chunk's data (layout in docs/FORMAT.md); None without moved points."""
    if not intra.points:
        return None
    if len(intra.points) > MAX_SHAPE_POINTS:
        raise ValueError("too many moved feature points")
    count = struct.pack(">B", len(intra.points))
    return count + b"".join(struct.pack(">BBhh", *point) for point in intra.points)


def unpack_intra(data: bytes, shape_points: bytes | None = None) -> IntraPicture:
    """Parse and check an ``INTR`` chunk and, if the stream has one, its ``SHAP`` chunk;
    the picture itself is checked when decoded."""
    reader = ChunkReader(data)
    count = reader.unpack(">B")[0]
    if count != len(SHAPE_PARAMETERS):
        raise BitstreamError(
            f"the intra chunk has {count} shape values, not {len(SHAPE_PARAMETERS)}"
        )
    shape = reader.unpack(f">{count}i")
    points = () if shape_points is None else _unpack_points(shape_points)
    mapping = tuple(reader.unpack(">Bi") for _ in range(reader.unpack(">B")[0]))
    numbers = [number for number, _ in mapping]
    if len(set(numbers)) != len(numbers) or not all(n < len(PARAMETER_TABLE) for n in numbers):
        raise BitstreamError("the intra chunk's mapping parameters are unknown or repeated")
    problem = shape_problem(from_micro(np.array(shape)))
    if problem:
        raise BitstreamError(f"the intra chunk's {problem}")
    codec = reader.unpack(">B")[0]
    if codec != CODEC_AV1:
        raise BitstreamError(f"the intra picture's codec {codec} is not AV1 ({CODEC_AV1})")
    picture = reader.rest()
    if not picture:
        raise BitstreamError("the intra chunk holds no picture")
    return IntraPicture(tuple(shape), points, mapping, codec, picture)


def _unpack_points(data: bytes) -> tuple[tuple[int, int, int, int], ...]:
    reader = ChunkReader(data, "shape's feature points")
    count = reader.unpack(">B")[0]
    points = tuple(reader.unpack(">BBhh") for _ in range(count))
    if reader.rest():
        raise BitstreamError("the shape's feature points chunk is longer than its count")
    names = [(group, number) for group, number, *_ in points]
    if not count or not all(group and number for group, number in names):
        raise BitstreamError("the shape's feature points are invalid")
    problem = shape_points_problem(
        [(f"{g}.{n}", dx * POINT_UNIT, dy * POINT_UNIT) for g, n, dx, dy in points]
    )
    if problem:
        raise BitstreamError(f"the {problem}")
    return points


def _fdp_numbers(name: str) -> tuple[int, int]:
    group, number = name.split(".")
    return int(group), int(number)


class ChunkReader:
    """Reads a chunk's fields in order; BitstreamError (naming ``what`` it reads) when the
    data ends first."""

    def __init__(self, data: bytes, what: str = "intra chunk"):
        self.data, self.offset, self.what = data, 0, what

    def unpack(self, layout: str) -> tuple:
        size = struct.calcsize(layout)
        if self.offset + size > len(self.data):
            raise BitstreamError(f"the {self.what} is truncated")
        values = struct.unpack_from(layout, self.data, self.offset)
        self.offset += size
        return values

    def rest(self) -> bytes:
        return self.data[self.offset :]
