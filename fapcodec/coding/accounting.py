"""Where a stream's bits went, from one record per packet.

The writer records every packet it writes, the reader every packet it decodes and uses
(a concealed frame has none); ``tally`` turns either list into the one
``StreamStatistics``, so a written stream and the same stream read back report the same
figures (``fapcodec.coding.statistics`` makes them JSON).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np

from fapcodec.coding.packets import ESCAPE, escape_length, symbol_spans


@dataclass(frozen=True)
class PacketRecord:
    """One packet as it lies in the stream."""

    frame: int
    bits: int  # with its check; frame 0's are its values in the header
    symbols: tuple[int, ...]  # the Huffman symbols of a delta packet; () for a refresh
    residuals: tuple[int, ...]  # what a delta packet codes, in scan order; () for a refresh


@dataclass(frozen=True)
class StreamStatistics:
    """The bits of a stream by frame, parameter and symbol, and the sizes of its parts."""

    frame_bits: np.ndarray  # (frames,); 0 for a frame whose packet was not used
    used: np.ndarray  # (frames,) bool: the frames whose packet was decoded and used
    symbol_counts: dict[int, int]  # over the used delta packets
    # Per coded parameter, the codeword bits of the used delta packets: a run's or an
    # end's codeword is shared equally by the parameters it covers.
    parameter_codeword_bits: np.ndarray
    parameter_escape_bits: np.ndarray  # the bits after its escape codewords
    code_lengths: tuple[int, ...]  # of the stream's Huffman code, per symbol
    file_bytes: int
    packet_bytes: int  # the PKTS chunk's data
    minor_version: int
    skipped_chunks: tuple[str, ...] = ()


def tally(
    records: Iterable[PacketRecord],
    frames: int,
    coded_count: int,
    code_lengths: Sequence[int],
    *,
    file_bytes: int,
    packet_bytes: int,
    minor_version: int,
    skipped_chunks: Sequence[str] = (),
) -> StreamStatistics:
    """The statistics of a stream of ``frames`` frames and ``coded_count`` coded
    parameters from the records of its packets, in frame order."""
    frame_bits = np.zeros(frames, np.int64)
    used = np.zeros(frames, bool)
    counts: dict[int, int] = {}
    codeword_bits = np.zeros(coded_count)
    escape_bits = np.zeros(coded_count, np.int64)
    for record in records:
        frame_bits[record.frame] = record.bits
        used[record.frame] = True
        for symbol, position, span in symbol_spans(record.symbols, coded_count):
            counts[symbol] = counts.get(symbol, 0) + 1
            codeword_bits[position : position + span] += code_lengths[symbol] / span
            if symbol == ESCAPE:
                escape_bits[position] += escape_length(record.residuals[position])
    return StreamStatistics(
        frame_bits=frame_bits,
        used=used,
        symbol_counts=counts,
        parameter_codeword_bits=codeword_bits,
        parameter_escape_bits=escape_bits,
        code_lengths=tuple(code_lengths),
        file_bytes=file_bytes,
        packet_bytes=packet_bytes,
        minor_version=minor_version,
        skipped_chunks=tuple(skipped_chunks),
    )
