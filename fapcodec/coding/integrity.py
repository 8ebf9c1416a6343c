"""The checks that protect a stream: CRC-32 per chunk, CRC-16 per segment, a short check
per packet. Which failure is fatal and which is concealed is decided by the reader."""

from __future__ import annotations

import binascii
import zlib

from bitarray import bitarray

CRC16_INIT = 0xFFFF  # CRC-16/CCITT-FALSE: polynomial 0x1021, initial value 0xFFFF
DEFAULT_CHECK_BITS = 4
MAX_CHECK_BITS = 16


def chunk_crc(chunk_type: bytes, data: bytes) -> int:
    """CRC-32 (ISO-HDLC, as in PNG and zlib) over the chunk type and data."""
    return zlib.crc32(data, zlib.crc32(chunk_type))


def segment_crc(data: bytes) -> int:
    return binascii.crc_hqx(data, CRC16_INIT)


def packet_check(frame: int, packet: bitarray, width: int) -> int:
    """The low ``width`` bits of the CRC-16 of (frame number, packet length, packet bits).

    The frame number and length are not transmitted but enter the check, so a packet that
    is read at the wrong place or with the wrong length fails it too.
    """
    header = frame.to_bytes(4, "big") + len(packet).to_bytes(4, "big")
    return segment_crc(header + packet.tobytes()) & ((1 << width) - 1)
