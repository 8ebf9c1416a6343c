"""The ``SURR`` chunk: how far out frame 0's picture follows the head (docs/FORMAT.md,
"SURR"). The values are in thousandths of the head's radius; what they mean is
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


def pack_reach(followed: int, falloff: int) -> bytes:
    """The chunk's data for a reach of ``followed`` and ``falloff`` thousandths."""
    _check(followed, falloff, ValueError)
    return struct.pack(">HH", followed, falloff)


def unpack_reach(data: bytes) -> tuple[int, int]:
    """(followed, falloff) in thousandths of a radius; BitstreamError if malformed."""
    if len(data) != 4:
        raise BitstreamError(f"the surround chunk has {len(data)} bytes, not 4")
    followed, falloff = struct.unpack(">HH", data)
    _check(followed, falloff, BitstreamError)
    return followed, falloff


def _check(followed: int, falloff: int, error: type[Exception]) -> None:
    for name, value, (low, high) in (
        ("followed radius", followed, FOLLOWED_LIMITS),
        ("falloff", falloff, FALLOFF_LIMITS),
    ):
        if not low <= value <= high:
            raise error(f"the surround's {name} {value} is outside {low}-{high} thousandths")
