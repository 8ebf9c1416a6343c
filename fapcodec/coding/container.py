"""The .fapc container: signature, version and chunks (docs/FORMAT.md, "File layout").

``container_bytes`` puts chunks together behind the signature; ``read_container`` checks
the signature, the version and every chunk's framing and CRC-32, and hands back the data
of the chunks this version knows. What is inside a chunk is the business of the modules
that read it.
"""

from __future__ import annotations

import struct
from collections.abc import Iterator
from dataclasses import dataclass

from fapcodec.coding.integrity import chunk_crc
from fapcodec.coding.preset_chunk import PRESET_CHUNK
from fapcodec.coding.surround_chunk import SURROUND_CHUNK
from fapcodec.errors import BitstreamError

SIGNATURE = b"\x89FAP\r\n\x1a\n"
# minor 1 adds the INTR chunk (real video), minor 2 the light's parameters (71, 72), minor 3
# the shape's moved feature points (INTR), minor 4 the head's pose beyond its range (its
# reach, fapcodec.params), minor 5 the picture of the open mouth (MOUT), minor 6 the
# surround's reach (SURR); a stream is written with the lowest minor version that holds
# what it carries
MAJOR_VERSION, MINOR_VERSION = 1, 6
LIGHT_MINOR_VERSION, INTRA_MINOR_VERSION, SHAPE_POINTS_MINOR_VERSION = 2, 1, 3
REACH_MINOR_VERSION, MOUTH_MINOR_VERSION, SURROUND_MINOR_VERSION = 4, 5, 6
HEAD, INTRA, SHAPE_POINTS, MOUTH, PACKETS = b"HEAD", b"INTR", b"SHAP", b"MOUT", b"PKTS"
CHUNK_OVERHEAD = 12  # u32 length, 4-byte type, u32 CRC-32


def chunk(chunk_type: bytes, data: bytes) -> bytes:
    """One chunk: u32 data length, the 4-letter type, the data, CRC-32 of type and data."""
    return (
        struct.pack(">I", len(data))
        + chunk_type
        + data
        + struct.pack(">I", chunk_crc(chunk_type, data))
    )


def container_bytes(
    minor: int,
    head: bytes,
    intra: bytes | None,
    packets: bytes,
    ancillary: tuple[tuple[bytes, bytes], ...] = (),
    shape_points: bytes | None = None,
    mouths: tuple[bytes, ...] = (),
    surround: bytes | None = None,
) -> bytes:
    """A whole stream: signature, version, then the HEAD, INTR, SHAP and SURR (if any),
    the ``mouths`` (MOUT chunks), the ``ancillary`` chunks ((type, data) each) and PKTS."""
    return b"".join(
        [
            SIGNATURE,
            bytes([MAJOR_VERSION, minor]),
            chunk(HEAD, head),
            b"" if intra is None else chunk(INTRA, intra),
            b"" if shape_points is None else chunk(SHAPE_POINTS, shape_points),
            b"" if surround is None else chunk(SURROUND_CHUNK, surround),
            *(chunk(MOUTH, mouth) for mouth in mouths),
            *(chunk(chunk_type, data) for chunk_type, data in ancillary),
            chunk(PACKETS, packets),
        ]
    )


@dataclass(frozen=True)
class Container:
    """The checked chunks of a stream: HEAD with a good CRC, the INTR and SHAP data if the
    version has them, PKTS (damage inside is found per segment), the ``encr`` chunks as
    found (data, CRC matches: an ancillary chunk's damage is its reader's to judge), the
    MOUT chunks and the SURR chunk (data, CRC matches: a damaged one is concealed, not
    refused), and the other ancillary chunks skipped."""

    minor: int
    head: bytes
    intra: bytes | None
    packets: bytes
    skipped: tuple[str, ...]
    presets: tuple[tuple[bytes, bool], ...] = ()
    shape_points: bytes | None = None
    mouths: tuple[tuple[bytes, bool], ...] = ()
    surround: tuple[bytes, bool] | None = None


def read_container(data: bytes) -> Container:
    """Check the signature, the version and the chunks; BitstreamError for anything wrong."""
    if len(data) < len(SIGNATURE) + 2:
        raise BitstreamError("not a fapcodec stream: too short for the signature")
    if data[: len(SIGNATURE)] != SIGNATURE:
        raise BitstreamError("not a fapcodec stream: wrong signature")
    major, minor = data[len(SIGNATURE)], data[len(SIGNATURE) + 1]
    if major != MAJOR_VERSION:
        raise BitstreamError(
            f"stream version {major}.{minor} is not supported (this fapcodec reads "
            f"{MAJOR_VERSION}.x)"
        )
    head = packets = intra = shape_points = surround = None
    skipped, presets, mouths = [], [], []
    for chunk_type, chunk_data, crc_ok in _chunks(data, len(SIGNATURE) + 2):
        name = chunk_type.decode("ascii")
        if head is None and chunk_type != HEAD:
            raise BitstreamError(f"the first chunk is '{name}', not 'HEAD'")
        if chunk_type == HEAD and head is not None:
            raise BitstreamError("the stream has two 'HEAD' chunks")
        if chunk_type == HEAD:
            if not crc_ok:
                raise BitstreamError("the header is damaged (CRC-32 mismatch)")
            head = chunk_data
        elif chunk_type == PACKETS:
            packets = chunk_data
        elif chunk_type == INTRA and minor >= INTRA_MINOR_VERSION:
            if intra is not None:
                raise BitstreamError("the stream has two 'INTR' chunks")
            if not crc_ok:
                raise BitstreamError("the intra picture is damaged (CRC-32 mismatch)")
            intra = chunk_data
        elif chunk_type == PRESET_CHUNK:
            presets.append((chunk_data, crc_ok))
        elif chunk_type == SHAPE_POINTS and minor >= SHAPE_POINTS_MINOR_VERSION:
            if shape_points is not None or intra is None:
                raise BitstreamError("a 'SHAP' chunk must follow the one 'INTR' chunk, once")
            if not crc_ok:
                raise BitstreamError("the shape's feature points are damaged (CRC-32 mismatch)")
            shape_points = chunk_data
        elif chunk_type == MOUTH and minor >= MOUTH_MINOR_VERSION:
            if intra is None:
                raise BitstreamError("a 'MOUT' chunk must follow the 'INTR' chunk")
            mouths.append((chunk_data, crc_ok))
        elif chunk_type == SURROUND_CHUNK and minor >= SURROUND_MINOR_VERSION:
            if surround is not None or intra is None:
                raise BitstreamError("a 'SURR' chunk must follow the one 'INTR' chunk, once")
            surround = (chunk_data, crc_ok)
        elif chunk_type[:1].isupper():
            raise BitstreamError(
                f"unsupported critical chunk '{name}' (stream version {major}.{minor})"
            )
        else:
            skipped.append(name)
    if packets is None:
        raise BitstreamError("the stream is truncated: no packet data")
    return Container(
        minor,
        head,
        intra,
        packets,
        tuple(skipped),
        tuple(presets),
        shape_points,
        tuple(mouths),
        surround,
    )


def _chunks(data: bytes, offset: int) -> Iterator[tuple[bytes, bytes, bool]]:
    """(type, data, CRC matches) of every chunk; the packet chunk must be the last."""
    while offset < len(data):
        if len(data) - offset < CHUNK_OVERHEAD:
            raise BitstreamError("the stream is truncated inside a chunk header")
        (length,) = struct.unpack_from(">I", data, offset)
        chunk_type = data[offset + 4 : offset + 8]
        if not (chunk_type.isascii() and chunk_type.isalpha()):
            raise BitstreamError(f"invalid chunk type {chunk_type!r} at byte {offset + 4}")
        if length > len(data) - offset - CHUNK_OVERHEAD:
            raise BitstreamError(
                f"the stream is truncated: chunk '{chunk_type.decode()}' needs {length} "
                f"bytes, {max(len(data) - offset - CHUNK_OVERHEAD, 0)} remain"
            )
        body = data[offset + 8 : offset + 8 + length]
        (crc,) = struct.unpack_from(">I", data, offset + 8 + length)
        offset += CHUNK_OVERHEAD + length
        if chunk_type == PACKETS and offset != len(data):
            raise BitstreamError("bytes follow the packet chunk, which must be the last")
        yield chunk_type, body, crc == chunk_crc(chunk_type, body)
