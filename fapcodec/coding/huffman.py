"""Canonical Huffman codes, transmitted as code lengths.

The encoder takes the lengths of an optimal code for the sequence's own symbol counts
(bitarray's ``canonical_huffman``) and both sides rebuild the canonical code from the
lengths alone, with the symbols of equal length in increasing order (bitarray orders them
by its tree, which the decoder cannot know). Decoding uses bitarray's ``canonical_decode``.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping, Sequence

from bitarray import bitarray, frozenbitarray
from bitarray.util import canonical_decode, canonical_huffman, int2ba

from fapcodec.errors import BitstreamError

# Deep enough for any symbol counts the encoder limits; 5 bits in the header hold it.
MAX_CODE_LENGTH = 24
LENGTH_FIELD_BITS = 5


class HuffmanCode:
    """A canonical prefix code over symbols ``0 .. alphabet_size - 1`` (unused: length 0)."""

    def __init__(self, lengths: Sequence[int]):
        self.lengths = tuple(int(n) for n in lengths)
        _check_prefix_code(self.lengths)
        used = sorted((n, s) for s, n in enumerate(self.lengths) if n)
        self.symbols = [s for _, s in used]  # canonical order
        self.count = [0] * (max((n for n, _ in used), default=0) + 1)
        for n, _ in used:
            self.count[n] += 1
        self.codewords: dict[int, frozenbitarray] = {}
        code, previous = 0, 0
        for n, s in used:
            code <<= n - previous
            self.codewords[s] = frozenbitarray(int2ba(code, length=n, endian="big"))
            code, previous = code + 1, n

    @classmethod
    def from_counts(cls, counts: Mapping[int, int], alphabet_size: int) -> HuffmanCode:
        """An optimal code for ``counts`` whose longest codeword is MAX_CODE_LENGTH at most.

        One symbol gets a one-bit code; no symbols, the empty code. If the optimal code is too
        deep (only for astronomically skewed counts), the counts are halved until it is not.
        """
        counts = {s: c for s, c in counts.items() if c > 0}
        while True:
            lengths = [0] * alphabet_size
            if counts:
                code, _, _ = canonical_huffman(counts)
                for symbol, word in code.items():
                    lengths[symbol] = len(word)
            if max(lengths, default=0) <= MAX_CODE_LENGTH:
                return cls(lengths)
            counts = {s: (c + 1) // 2 for s, c in counts.items()}

    def __bool__(self) -> bool:
        return bool(self.symbols)

    def encode(self, symbols: Sequence[int]) -> bitarray:
        bits = bitarray(endian="big")
        for s in symbols:
            bits.extend(self.codewords[s])
        return bits

    def decode(self, bits: bitarray) -> Iterator[int]:
        """Symbols from the start of ``bits``, lazily; an invalid or cut codeword raises
        BitstreamError when it is reached."""
        if not self.symbols:
            raise BitstreamError("a packet holds symbols but the stream has no Huffman code")
        symbols = canonical_decode(bits, self.count, self.symbols)
        while True:
            try:
                yield next(symbols)
            except StopIteration:
                return
            except ValueError:
                raise BitstreamError("invalid or truncated Huffman codeword") from None


def _check_prefix_code(lengths: Sequence[int]) -> None:
    """Lengths must describe a complete prefix code (Kraft sum exactly 1), except that a
    single symbol has the one-bit code '0'. Anything else is not a code this format uses."""
    used = [n for n in lengths if n]
    if any(not 0 < n <= MAX_CODE_LENGTH for n in used):
        raise BitstreamError(f"Huffman code length outside 1..{MAX_CODE_LENGTH}")
    if len(used) == 1:
        if used[0] != 1:
            raise BitstreamError("a one-symbol Huffman code must have length 1")
        return
    kraft = sum(1 << (MAX_CODE_LENGTH - n) for n in used)
    if used and kraft != 1 << MAX_CODE_LENGTH:
        kind = "over-subscribed" if kraft > 1 << MAX_CODE_LENGTH else "incomplete"
        raise BitstreamError(f"Huffman code lengths form an {kind} prefix code")
