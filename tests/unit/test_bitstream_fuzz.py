"""Hostile input: mutated and truncated streams may only ever raise BitstreamError, and
reading them stays within bounded memory. Derandomised, so every run tries the same
10,000 streams."""

from __future__ import annotations

import tracemalloc

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from stream_helpers import join, small_stream, split

from fapcodec.coding import read_stream
from fapcodec.coding.quantiser import limit_micro
from fapcodec.errors import BitstreamError

EXAMPLES = 10_000
MEMORY_LIMIT = 8 << 20  # bytes; the seeds decode in well under 1 MB


def _seeds() -> list[bytes]:
    plain = small_stream(1, frames=30, count=6, refresh=10).data
    head, packets = split(plain)
    return [
        plain,
        small_stream(2, frames=12, count=3, refresh=1, check_bits=1).data,  # all refresh
        small_stream(3, frames=40, count=12, refresh=40, check_bits=16).data,
        small_stream(4, frames=5, count=0).data,  # nothing coded
        small_stream(5, frames=1, count=4).data,  # the header only
        join([head, (b"note", b"an ancillary chunk"), packets]),
    ]


SEEDS = _seeds()


@st.composite
def hostile_streams(draw) -> bytes:
    """A seed stream with a few mutations: anywhere in the file; or inside the header with
    its CRC repaired, so that the checks behind the CRC are reached; or bit and byte
    changes inside the packet data, which the decoder must conceal."""
    data = draw(st.sampled_from(SEEDS))
    target = draw(st.sampled_from(["file", "header", "packets"]))
    kinds = ["flip", "byte"] if target == "packets" else ["flip", "byte", "insert", "delete"]
    operations = st.tuples(
        st.sampled_from([*kinds, "truncate"] if target == "file" else kinds),
        st.integers(0, 1 << 16),
        st.integers(0, 255),
    )
    edits = draw(st.lists(operations, min_size=1, max_size=4))
    if target == "file":
        return _mutate(data, edits)
    chunks = split(data)
    index = 0 if target == "header" else len(chunks) - 1
    chunks[index] = (chunks[index][0], _mutate(chunks[index][1], edits))
    return join(chunks)


def _mutate(data: bytes, edits) -> bytes:
    data = bytearray(data)
    for kind, position, value in edits:
        if not data:
            break
        at = position % len(data)
        if kind == "flip":
            data[at] ^= 1 << (value % 8)
        elif kind == "byte":
            data[at] = value
        elif kind == "insert":
            data[at:at] = bytes([value]) * (1 + value % 5)
        elif kind == "delete":
            del data[at : at + 1 + value % 8]
        else:
            del data[at:]
    return bytes(data)


@settings(
    max_examples=EXAMPLES,
    derandomize=True,
    database=None,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)
@pytest.mark.slow
@given(data=hostile_streams())
def test_only_bitstream_errors_and_bounded_memory(data):
    tracemalloc.start()  # traces the reader only, not hypothesis
    try:
        decoded = read_stream(data)
    except BitstreamError as exc:
        message = str(exc)
        assert message and "\n" not in message
        decoded = None
    finally:
        peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
    assert peak < MEMORY_LIMIT
    if decoded is not None:
        limits = np.array([limit_micro(c.spec, c.reaching) for c in decoded.header.coded])
        assert decoded.micro.shape == (decoded.header.frame_count, len(limits))
        assert np.all(np.abs(decoded.micro) <= limits)


def test_the_seeds_are_valid_streams():
    for data in SEEDS:
        assert not read_stream(data).damage
