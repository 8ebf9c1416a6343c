"""The ``SURR`` chunk: how far out frame 0's picture follows the head (docs/FORMAT.md,
"SURR"). The values are thousandths (of the head's radius, or of 1); what they mean is
``fapcodec.render.surround.Reach``.

Critical (a reader that cannot show the reach must refuse the stream), but a damaged one
is concealed: the picture is then shown at the reach of a stream without it.
"""

from __future__ import annotations

import struct

from fapcodec.errors import BitstreamError

SURROUND_CHUNK = b"SURR"
REACH_UNIT = 1000  # the chunk's values are thousandths of a radius
# The reaches a stream may carry, in thousandths of a radius. Frame 0's face lies within 1
# radius (2 standard deviations of its skin), so it follows fully; a falloff under half a
# radius folds the picture into rings of stretched edges once the head has moved a tenth of
# its size from where frame 0 shows it (the field's slope, up to 1.5 / falloff, times
# the motion passes 1).
FOLLOWED_LIMITS = (1000, 3000)
FALLOFF_LIMITS = (500, 3000)
# below the head the reach shortens by up to 1 + 2 = 3 times (fapcodec.render.surround)
BELOW_LIMITS = (0, 2000)


CHUNK_BYTES = 6


def pack_reach(reach: tuple[int, int, int]) -> bytes:
    """The chunk's data for a reach of (followed, falloff, below) thousandths."""
    _check(reach, ValueError)
    return struct.pack(">HHH", *reach)


def unpack_reach(data: bytes) -> tuple[int, int, int]:
    """(followed, falloff, below) in thousandths; BitstreamError if malformed."""
    if len(data) != CHUNK_BYTES:
        raise BitstreamError(f"the surround chunk has {len(data)} bytes, not {CHUNK_BYTES}")
    reach = struct.unpack(">HHH", data)
    _check(reach, BitstreamError)
    return reach


def _check(reach: tuple[int, int, int], error: type[Exception]) -> None:
    for name, value, (low, high) in zip(
        ("followed radius", "falloff", "shortening below"),
        reach,
        (FOLLOWED_LIMITS, FALLOFF_LIMITS, BELOW_LIMITS),
        strict=True,
    ):
        if not low <= value <= high:
            raise error(f"the surround's {name} {value} is outside {low}-{high} thousandths")
