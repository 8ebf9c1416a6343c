"""Building small streams for the coding tests, and taking them apart again."""

from __future__ import annotations

import struct
from fractions import Fraction

import numpy as np

from fapcodec.camera import Camera
from fapcodec.coding import CodedParameter, StreamHeader, write_stream
from fapcodec.coding.container import CHUNK_OVERHEAD, MAJOR_VERSION, SIGNATURE, chunk
from fapcodec.coding.quantiser import limit_micro, step_micro
from fapcodec.params import PARAMETER_TABLE

FINGERPRINT = "5a" * 32


def header(coded, frames: int, refresh: int = 25, check_bits: int = 4, size=(176, 144), model=None):
    """A stream header; for ``model`` if given, else for a model that does not exist."""
    return StreamHeader(
        camera=Camera.for_size(*size),
        fps=Fraction(25, 2),
        frame_count=frames,
        model_name="test-model" if model is None else model.name,
        model_fingerprint=FINGERPRINT if model is None else model.fingerprint,
        coded=tuple(coded),
        refresh_interval=refresh,
        check_bits=check_bits,
    )


def random_coded(rng: np.random.Generator, count: int) -> list[CodedParameter]:
    """``count`` distinct parameters with steps of 1/2000 .. 1/20 of their limit."""
    parameters = rng.choice(len(PARAMETER_TABLE), size=count, replace=False)
    coded = []
    for parameter in parameters:
        limit = limit_micro(PARAMETER_TABLE[parameter], reaching=False)
        indices = [e for e in range(128) if limit / 2000 <= step_micro(e) <= limit / 20]
        order = int(rng.integers(1, 3))
        coded.append(CodedParameter(int(parameter), int(rng.choice(indices)), order))
    return coded


def random_walk(rng: np.random.Generator, coded, frames: int) -> np.ndarray:
    """Smooth random motion within 90 % of each parameter's range (its limit without the
    reach: a stream of any version), in micro-units."""
    limits = np.array([limit_micro(c.spec, reaching=False) for c in coded], dtype=float)
    steps = np.array([c.step for c in coded], dtype=float)
    velocity = np.cumsum(rng.normal(0, 0.3, (frames, len(coded))), axis=0) * steps
    walk = np.cumsum(velocity, axis=0) + rng.uniform(-0.5, 0.5, len(coded)) * limits
    bounded = 0.9 * limits * np.sin(walk / limits)  # folds back instead of clipping
    return np.rint(bounded).astype(np.int64)


def small_stream(seed: int = 0, frames: int = 30, count: int = 6, refresh: int = 10, **kw):
    rng = np.random.default_rng(seed)
    coded = random_coded(rng, count)
    return write_stream(header(coded, frames, refresh, **kw), random_walk(rng, coded, frames))


def split(data: bytes) -> list[tuple[bytes, bytes]]:
    """(type, data) of every chunk of a well-formed stream."""
    chunks, offset = [], len(SIGNATURE) + 2
    while offset < len(data):
        (length,) = struct.unpack_from(">I", data, offset)
        chunks.append((data[offset + 4 : offset + 8], data[offset + 8 : offset + 8 + length]))
        offset += CHUNK_OVERHEAD + length
    return chunks


def join(chunks, version: tuple[int, int] = (MAJOR_VERSION, 0)) -> bytes:
    """A stream of these chunks, with correct CRCs."""
    return SIGNATURE + bytes(version) + b"".join(chunk(t, d) for t, d in chunks)


def with_head(data: bytes, edit) -> bytes:
    """The stream with its HEAD data replaced by ``edit(head)`` and a matching CRC."""
    chunks = split(data)
    return join([(t, edit(d) if t == b"HEAD" else d) for t, d in chunks])


def packets_offset(data: bytes) -> int:
    """Byte offset of the PKTS data in the file."""
    offset = len(SIGNATURE) + 2
    for chunk_type, body in split(data):
        if chunk_type == b"PKTS":
            return offset + 8
        offset += CHUNK_OVERHEAD + len(body)
    raise ValueError("no PKTS chunk")
