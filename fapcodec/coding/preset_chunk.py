"""The ``encr`` chunk: which analysis preset made a stream (docs/FORMAT.md, "encr").

Ancillary: decoding never needs it, so a damaged one is ignored (the preset is then
unknown) rather than refused.
"""

from __future__ import annotations

from collections.abc import Sequence

from fapcodec.errors import BitstreamError

PRESET_CHUNK = b"encr"
ENCR_VERSION = 1
MAX_NAME_BYTES = 16
# what a reader found of the chunk (docs/FORMAT.md)
PRESENT, ABSENT, DAMAGED = "present", "absent", "damaged"


def pack_preset(name: str) -> bytes:
    """The chunk's data for preset ``name`` (1 to 16 lower-case ASCII letters)."""
    data = name.encode("ascii")
    if not (0 < len(data) <= MAX_NAME_BYTES and data.isalpha() and data.islower()):
        raise ValueError(f"preset name {name!r} cannot be written to an encr chunk")
    return bytes([ENCR_VERSION, len(data)]) + data


def unpack_preset(data: bytes) -> str:
    """The preset named by an ``encr`` chunk's data; BitstreamError if it is malformed."""
    if len(data) < 2 or data[0] != ENCR_VERSION:
        raise BitstreamError("the encr chunk is not of version 1")
    size, name = data[1], data[2:]
    if not 0 < size <= MAX_NAME_BYTES or len(name) != size:
        raise BitstreamError("the encr chunk's name length does not match its data")
    if not (name.isascii() and name.isalpha() and name.islower()):
        raise BitstreamError("the encr chunk's name is not lower-case ASCII letters")
    return name.decode("ascii")


def read_preset(chunks: Sequence[tuple[bytes, bool]]) -> tuple[str | None, str]:
    """(the preset, PRESENT) from the stream's ``encr`` chunks ((data, CRC matches) each);
    (None, ABSENT) without one; (None, DAMAGED) when its CRC fails, its data is
    malformed or there is more than one."""
    if not chunks:
        return None, ABSENT
    (data, crc_ok), *others = chunks
    if others or not crc_ok:
        return None, DAMAGED
    try:
        return unpack_preset(data), PRESENT
    except BitstreamError:
        return None, DAMAGED
