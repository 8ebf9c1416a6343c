"""Packets: one per frame, the Huffman-coded residuals or, in a refresh, the absolute
quantiser indices.

Symbols of the Huffman alphabet (docs/FORMAT.md, "Packets"):

- 0..62: the 6-bit change symbols, a residual of ``symbol - 31`` steps (-31..31);
- 63, escape: a larger residual follows, Exp-Golomb ``|r| - 32`` and a sign bit;
- 64..78: a run of ``symbol - 62`` (2..16) unchanged parameters;
- 79, end: every remaining parameter of the frame is unchanged.

Parameters are visited in the header's order (most active first), so a still frame costs
one symbol and a typical frame a few nonzero changes and an end.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence

import numpy as np

from fapcodec.coding.bits import BitReader, BitWriter, exp_golomb_length
from fapcodec.coding.huffman import MAX_CODE_LENGTH, HuffmanCode
from fapcodec.errors import BitstreamError

CHANGE_OFFSET = 31  # symbol of a zero residual
MAX_CHANGE = 31
ESCAPE = 63
RUN_BASE = 62  # symbol = RUN_BASE + run length
MAX_RUN = 16
END = 79
ALPHABET_SIZE = 80


def residual_symbols(residuals: Sequence[int]) -> Iterator[tuple[int, int | None]]:
    """(symbol, escaped residual or None) for one frame's residuals in scan order."""
    residuals = [int(r) for r in residuals]
    last = max((k for k, r in enumerate(residuals) if r), default=-1)
    position = 0
    while position <= last:
        r = residuals[position]
        if r == 0:
            run = 1
            while run < MAX_RUN and residuals[position + run] == 0:
                run += 1  # stops at the last nonzero residual at the latest
            yield (CHANGE_OFFSET if run == 1 else RUN_BASE + run), None
            position += run
        elif abs(r) <= MAX_CHANGE:
            yield CHANGE_OFFSET + r, None
            position += 1
        else:
            yield ESCAPE, r
            position += 1
    if position < len(residuals):
        yield END, None


def write_delta_packet(
    writer: BitWriter, code: HuffmanCode, residuals: Sequence[int]
) -> tuple[int, ...]:
    """Write one frame's residuals; returns the symbols that coded them."""
    symbols = []
    for symbol, escaped in residual_symbols(residuals):
        symbols.append(symbol)
        writer.extend(code.codewords[symbol])
        if escaped is not None:
            writer.exp_golomb(abs(escaped) - (MAX_CHANGE + 1))
            writer.uint(escaped < 0, 1)
    return tuple(symbols)


def read_delta_packet(
    reader: BitReader, code: HuffmanCode, count: int
) -> tuple[list[int], list[int]]:
    """The ``count`` residuals of one frame and the symbols that coded them; damage raises
    BitstreamError."""
    residuals: list[int] = []
    symbols_read: list[int] = []
    while len(residuals) < count:
        # a window long enough for the remaining codewords keeps the slicing per packet short
        window = (count - len(residuals)) * MAX_CODE_LENGTH
        symbols = code.decode(reader.bits[reader.position : reader.position + window])
        for symbol in symbols:
            reader.position += code.lengths[symbol]
            symbols_read.append(symbol)
            if symbol == ESCAPE:
                magnitude = reader.exp_golomb() + MAX_CHANGE + 1
                residuals.append(-magnitude if reader.uint(1) else magnitude)
                break  # the escape's bits interrupt the codewords: decode afresh after them
            if symbol < ESCAPE:
                residuals.append(symbol - CHANGE_OFFSET)
            elif symbol == END:
                residuals.extend([0] * (count - len(residuals)))
            else:
                residuals.extend([0] * (symbol - RUN_BASE))
            if len(residuals) >= count:
                break
        else:
            raise BitstreamError("packet is truncated")
    if len(residuals) != count:
        raise BitstreamError("a run of unchanged parameters passes the end of the frame")
    return residuals, symbols_read


def symbol_spans(symbols: Sequence[int], count: int) -> Iterator[tuple[int, int, int]]:
    """(symbol, first parameter, how many parameters it codes) of each symbol of one
    decoded delta packet of ``count`` parameters, in scan order."""
    position = 0
    for symbol in symbols:
        if symbol <= ESCAPE:
            span = 1
        elif symbol == END:
            span = count - position
        else:
            span = symbol - RUN_BASE
        yield symbol, position, span
        position += span


def symbol_meaning(symbol: int) -> str:
    """What a symbol of the alphabet codes, in words."""
    if symbol < ESCAPE:
        return f"change {symbol - CHANGE_OFFSET:+d}" if symbol != CHANGE_OFFSET else "unchanged"
    if symbol == ESCAPE:
        return "escape"
    if symbol == END:
        return "end"
    return f"run {symbol - RUN_BASE}"


def escape_length(residual: int) -> int:
    """Bits that follow an escape codeword: the Exp-Golomb magnitude and the sign."""
    return exp_golomb_length(abs(residual) - (MAX_CHANGE + 1)) + 1


def write_refresh_packet(writer: BitWriter, indices: Sequence[int]) -> None:
    """Absolute quantiser indices, signed Exp-Golomb: the frame decodes without any earlier
    one."""
    for index in indices:
        writer.signed_exp_golomb(int(index))


def read_refresh_packet(reader: BitReader, count: int) -> np.ndarray:
    return np.array([reader.signed_exp_golomb() for _ in range(count)], dtype=np.int64)


def symbol_counts(frames_residuals: np.ndarray) -> dict[int, int]:
    """How often each symbol occurs in the delta packets of these frames."""
    counts: dict[int, int] = {}
    for residuals in frames_residuals:
        for symbol, _ in residual_symbols(residuals):
            counts[symbol] = counts.get(symbol, 0) + 1
    return counts
