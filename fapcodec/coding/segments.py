"""The ``PKTS`` chunk: one segment per refresh period, a packet with its check per frame
(docs/FORMAT.md, "Packets", "Integrity and damage").

The writer quantises in the closed loop and writes the packets; the reader decodes them
and conceals damage: a segment that fails is replaced by the last good frame before it
until the next refresh, and reported as ``Damage``. Both sides record every packet they
used (``fapcodec.coding.accounting``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fapcodec.coding.accounting import PacketRecord
from fapcodec.coding.bits import BitReader, BitWriter
from fapcodec.coding.header import Segment, StreamHeader, in_range
from fapcodec.coding.huffman import HuffmanCode
from fapcodec.coding.integrity import packet_check, segment_crc
from fapcodec.coding.packets import (
    read_delta_packet,
    read_refresh_packet,
    write_delta_packet,
    write_refresh_packet,
)
from fapcodec.coding.quantiser import ClosedLoop, CodedParameter
from fapcodec.errors import BitstreamError


@dataclass(frozen=True)
class Damage:
    """Frames ``first..last`` could not be decoded and repeat the last good frame."""

    first: int
    last: int
    reason: str


def closed_loop(coded: tuple[CodedParameter, ...]) -> ClosedLoop:
    return ClosedLoop(
        [c.step for c in coded], [c.order for c in coded], [c.max_level for c in coded]
    )


def quantise(header: StreamHeader, micro: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The quantiser indices of every frame of ``micro`` ((frames, coded), what the packets
    code) and the residuals of the delta frames (0 in refresh frames), as the decoder will
    reconstruct them."""
    loop = closed_loop(header.coded)
    indices = np.empty(micro.shape, np.int64)
    residuals = np.zeros(micro.shape, np.int64)
    for frame in range(header.frame_count):
        if frame % header.refresh_interval == 0:
            indices[frame] = loop.start(loop.nearest_indices(micro[frame]))
        else:
            residuals[frame] = loop.encode(micro[frame])
            indices[frame] = loop.previous
    return indices, residuals


def first_frame_record(first: np.ndarray) -> PacketRecord:
    """Frame 0's record: its indices travel in the header, without a check."""
    writer = BitWriter()
    write_refresh_packet(writer, first)
    return PacketRecord(0, len(writer), (), ())


def write_segment(
    header: StreamHeader,
    code: HuffmanCode,
    indices: np.ndarray,
    residuals: np.ndarray,
    frames: range,
    records: list[PacketRecord],
) -> bytes:
    """The bytes of one segment; appends the record of each of its packets to ``records``."""
    writer = BitWriter()
    for frame in frames:
        packet = BitWriter()
        if frame % header.refresh_interval == 0:
            write_refresh_packet(packet, indices[frame])
            symbols, coded = (), ()
        else:
            symbols = write_delta_packet(packet, code, residuals[frame])
            coded = tuple(int(r) for r in residuals[frame])
        writer.extend(packet.bits)
        writer.uint(packet_check(frame, packet.bits, header.check_bits), header.check_bits)
        records.append(PacketRecord(frame, len(packet) + header.check_bits, symbols, coded))
    writer.pad_to_byte()
    return writer.tobytes()


def decode_packets(
    header: StreamHeader,
    code: HuffmanCode,
    first: np.ndarray,
    table: list[Segment],
    packets: bytes,
) -> tuple[np.ndarray, list[Damage], list[PacketRecord]]:
    """The quantiser indices of every frame, the damage concealed, and the records of the
    packets used (frame 0's first)."""
    loop = closed_loop(header.coded)
    indices = np.empty((header.frame_count, len(header.coded)), np.int64)
    indices[0] = loop.start(first)
    records = [first_frame_record(first)]
    damage = []
    for segment in table:
        data = packets[segment.offset : segment.offset + segment.length]
        reader = BitReader.of_bytes(data, f"packet data of frames {_span(segment.frames)}")
        read: dict[int, PacketRecord] = {}
        failed = _decode_segment(header, code, loop, segment.frames, reader, indices, read)
        if failed is None and segment_crc(data) != segment.crc:
            failed = (segment.frames.start, "segment CRC mismatch")
        good = segment.frames
        if failed is not None and len(segment.frames):
            first_bad, reason = failed
            # A damaged packet passes its own check with probability 2**-W, but then puts the
            # next packet out of alignment, which fails: distrust the packet before, too.
            start = max(first_bad - 1, segment.frames.start)
            indices[start : segment.frames.stop] = indices[start - 1]
            damage.append(Damage(start, segment.frames.stop - 1, reason))
            good = range(segment.frames.start, start)
        records += [read[frame] for frame in good]
    return indices, damage, records


def _decode_segment(header, code, loop, frames, reader, indices, read):
    """Decode one segment into ``indices``, recording each packet in ``read``; returns
    (first bad frame, reason), or None if all is well."""
    count = len(header.coded)
    for frame in frames:
        start = reader.position
        refresh = frame % header.refresh_interval == 0
        try:
            if refresh:
                absolute = read_refresh_packet(reader, count)
                if not in_range(absolute, header.coded):
                    raise BitstreamError("refresh packet outside the parameters' ranges")
                symbols, residuals = [], []
            else:
                residuals, symbols = read_delta_packet(reader, code, count)
            end = reader.position
            check = reader.uint(header.check_bits)
            if check != packet_check(frame, reader.bits[start:end], header.check_bits):
                raise BitstreamError("packet check mismatch")
            decoded = loop.start(absolute) if refresh else loop.decode(residuals)
            if decoded is None:
                raise BitstreamError("packet leaves the parameters' ranges")
        except BitstreamError as exc:
            return frame, str(exc)
        indices[frame] = decoded
        read[frame] = PacketRecord(frame, reader.position - start, tuple(symbols), tuple(residuals))
    try:
        reader.skip_padding()
        if reader.remaining:
            raise BitstreamError("segment has bits after its last packet")
    except BitstreamError as exc:
        return frames.start, str(exc)
    return None


def _span(frames: range) -> str:
    return f"{frames.start}-{frames.stop - 1}" if len(frames) else "(none)"
