"""Bit-level writing and reading, MSB first, with the Exp-Golomb codes of the format.

The reader never reads past the data it was given: every overrun is a one-line
:class:`~fapcodec.errors.BitstreamError`, and Exp-Golomb prefixes longer than
:data:`MAX_EXP_GOLOMB_PREFIX` are refused before any number is built from them.
"""

from __future__ import annotations

from bitarray import bitarray
from bitarray.util import ba2int, int2ba

from fapcodec.errors import BitstreamError

# Exp-Golomb values below 2**32 - 1 have prefixes of at most 31 zeros; no field needs more.
MAX_EXP_GOLOMB_PREFIX = 31


def exp_golomb_length(value: int) -> int:
    """Bits of the unsigned Exp-Golomb code of ``value``."""
    return 2 * (value + 1).bit_length() - 1


class BitWriter:
    """Appends fields to a growing bit sequence."""

    def __init__(self) -> None:
        self.bits = bitarray(endian="big")

    def __len__(self) -> int:
        return len(self.bits)

    def uint(self, value: int, width: int) -> None:
        if width:
            self.bits.extend(int2ba(value, length=width, endian="big"))

    def extend(self, bits: bitarray) -> None:
        self.bits.extend(bits)

    def exp_golomb(self, value: int) -> None:
        """Unsigned order-0 Exp-Golomb: ``k`` zeros, then ``value + 1`` in ``k + 1`` bits."""
        code = value + 1
        width = code.bit_length()
        if width - 1 > MAX_EXP_GOLOMB_PREFIX:
            raise ValueError(f"{value} is too large for an Exp-Golomb field")
        self.uint(0, width - 1)
        self.uint(code, width)

    def signed_exp_golomb(self, value: int) -> None:
        """Signed Exp-Golomb: 0, 1, -1, 2, -2, ... are coded as 0, 1, 2, 3, 4, ..."""
        self.exp_golomb(2 * value - 1 if value > 0 else -2 * value)

    def pad_to_byte(self) -> None:
        self.uint(0, -len(self.bits) % 8)

    def tobytes(self) -> bytes:
        """The bits, zero-padded to whole bytes."""
        return self.bits.tobytes()


class BitReader:
    """Reads fields from ``bits`` starting at ``position``; ``what`` names the data in errors."""

    def __init__(self, bits: bitarray, what: str, position: int = 0) -> None:
        self.bits = bits
        self.what = what
        self.position = position

    @classmethod
    def of_bytes(cls, data: bytes, what: str) -> BitReader:
        bits = bitarray(endian="big")
        bits.frombytes(data)
        return cls(bits, what)

    @property
    def remaining(self) -> int:
        return len(self.bits) - self.position

    def require(self, count: int) -> None:
        if count > self.remaining:
            raise BitstreamError(f"{self.what} is truncated")

    def uint(self, width: int) -> int:
        if width == 0:
            return 0
        self.require(width)
        value = ba2int(self.bits[self.position : self.position + width])
        self.position += width
        return value

    def take(self, count: int) -> bitarray:
        self.require(count)
        chunk = self.bits[self.position : self.position + count]
        self.position += count
        return chunk

    def exp_golomb(self) -> int:
        start = self.position
        end = min(len(self.bits), start + MAX_EXP_GOLOMB_PREFIX + 1)
        try:
            zeros = self.bits.index(1, start, end) - start
        except ValueError:
            if end - start <= MAX_EXP_GOLOMB_PREFIX:
                raise BitstreamError(f"{self.what} is truncated") from None
            raise BitstreamError(f"{self.what} holds an overlong Exp-Golomb code") from None
        self.position += zeros
        return self.uint(zeros + 1) - 1

    def signed_exp_golomb(self) -> int:
        code = self.exp_golomb()
        return (code + 1) // 2 if code % 2 else -(code // 2)

    def skip_padding(self) -> None:
        """Consume the zero bits up to the next byte boundary; any one bit is damage."""
        count = -self.position % 8
        if self.uint(count):
            raise BitstreamError(f"{self.what} has non-zero padding bits")
