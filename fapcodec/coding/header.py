"""The ``HEAD`` chunk (docs/FORMAT.md, "HEAD"): the stream's parameters, the Huffman
code lengths, the first frame and the segment table.

One table of limits, ``header_problems``, serves both sides: the writer refuses a request
the format cannot carry (InputError), the reader a header outside them (BitstreamError).
The reader checks every count against the bytes that are there before it allocates
anything from it.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from fractions import Fraction

import numpy as np

from fapcodec.camera import Camera
from fapcodec.coding.bits import BitReader, BitWriter
from fapcodec.coding.container import LIGHT_MINOR_VERSION, REACH_MINOR_VERSION
from fapcodec.coding.huffman import LENGTH_FIELD_BITS, HuffmanCode
from fapcodec.coding.integrity import MAX_CHECK_BITS, segment_crc
from fapcodec.coding.packets import ALPHABET_SIZE, read_refresh_packet, write_refresh_packet
from fapcodec.coding.quantiser import (
    FIRST_LIGHT_PARAMETER,
    PREDICT_LINEAR,
    PREDICT_PREVIOUS,
    STEP_INDEX_LIMIT,
    STREAM_PARAMETERS,
    CodedParameter,
    limit_micro,
)
from fapcodec.errors import BitstreamError, InputError

MAX_FRAMES = 1_000_000  # 22 hours at 12.5 Hz
MIN_PICTURE, MAX_PICTURE = 16, 8192
MAX_FPS = 240
MAX_FOCAL = 1e6  # pixels
MAX_REFRESH_INTERVAL = 65535
MAX_MODEL_NAME = 255  # bytes: the length is a u8
SEGMENT_CRC_BITS = 16

_FIXED = struct.Struct(">HHIIIddddHB")  # size, rate, frames, camera, refresh, check bits


@dataclass(frozen=True)
class StreamHeader:
    """The stream's parameters (the Huffman code, the first frame and the segment table
    are derived by the writer and checked by the reader)."""

    camera: Camera  # picture size and intrinsics of the rendered video
    fps: Fraction
    frame_count: int
    model_name: str
    model_fingerprint: str  # sha256 hex of the head model's data
    coded: tuple[CodedParameter, ...]  # in scan order; uncoded parameters are 0
    refresh_interval: int  # frames; frames 0, K, 2K, ... are coded absolutely
    check_bits: int  # per packet

    def segments(self) -> Iterator[range]:
        """The frames of each segment: frames 1..K-1 (frame 0 is in the header), then each
        refresh frame with the frames up to the next."""
        k, n = self.refresh_interval, self.frame_count
        for start in range(0, n, k):
            yield range(max(start, 1), min(start + k, n))


@dataclass(frozen=True)
class Segment:
    """One entry of the segment table: its frames and where its bytes lie in PKTS."""

    frames: range
    offset: int
    length: int
    crc: int


def header_problems(
    camera: Camera,
    fps_numerator: int,
    fps_denominator: int,
    frames: int,
    refresh_interval: int,
    check_bits: int,
    model_name: bytes,
) -> list[tuple[str, str]]:
    """(the field with its value, what the format allows) of every header field outside
    the format's limits; empty if the header is one a stream can carry."""
    width, height = camera.width, camera.height
    rate = f"{fps_numerator / fps_denominator:g}" if fps_denominator else f"{fps_numerator}/0"
    try:
        name = model_name.decode()
    except UnicodeDecodeError:
        name = None
    limits = [
        (
            MIN_PICTURE <= width <= MAX_PICTURE
            and MIN_PICTURE <= height <= MAX_PICTURE
            and width % 2 == height % 2 == 0,
            f"picture size {width}x{height}",
            f"even, {MIN_PICTURE}..{MAX_PICTURE}",
        ),
        (
            fps_numerator > 0
            and fps_denominator > 0
            and fps_numerator <= MAX_FPS * fps_denominator,
            f"frame rate {rate}",
            f"above 0, at most {MAX_FPS}",
        ),
        (1 <= frames <= MAX_FRAMES, f"frame count {frames}", f"1..{MAX_FRAMES}"),
        (
            all(math.isfinite(v) for v in (camera.fx, camera.fy, camera.X0, camera.Y0))
            and 0 < camera.fx <= MAX_FOCAL
            and 0 < camera.fy <= MAX_FOCAL
            and -width <= camera.X0 <= 2 * width
            and -height <= camera.Y0 <= 2 * height,
            f"camera fx {camera.fx:g}, fy {camera.fy:g}, X0 {camera.X0:g}, Y0 {camera.Y0:g}",
            f"focal lengths 0..{MAX_FOCAL:g} pixels, the principal point within a picture's "
            "width and height of the picture",
        ),
        (
            1 <= refresh_interval <= MAX_REFRESH_INTERVAL,
            f"refresh interval {refresh_interval}",
            f"1..{MAX_REFRESH_INTERVAL}",
        ),
        (1 <= check_bits <= MAX_CHECK_BITS, f"{check_bits} check bits", f"1..{MAX_CHECK_BITS}"),
        (
            0 < len(model_name) <= MAX_MODEL_NAME and name is not None and name.isprintable(),
            f"model name {name!r}" if name is not None else "model name (not UTF-8)",
            f"1..{MAX_MODEL_NAME} bytes of printable UTF-8",
        ),
    ]
    return [(what, allowed) for ok, what, allowed in limits if not ok]


def check_header(header: StreamHeader) -> None:
    """The writer's side of ``header_problems``: a request the format cannot carry (say,
    300 frames per second) is the user's error."""
    for what, allowed in _problems_of(header):
        raise InputError(f"a stream cannot carry this {what} ({allowed})")
    if len({c.parameter for c in header.coded}) != len(header.coded):
        raise ValueError("a parameter is coded twice")


def _problems_of(header: StreamHeader) -> list[tuple[str, str]]:
    return header_problems(
        header.camera,
        header.fps.numerator,
        header.fps.denominator,
        header.frame_count,
        header.refresh_interval,
        header.check_bits,
        header.model_name.encode(),
    )


def head_data(
    header: StreamHeader, code: HuffmanCode, first: np.ndarray, segments: Sequence[bytes]
) -> bytes:
    """The ``HEAD`` chunk's data; ``first`` is frame 0's quantiser indices."""
    camera = header.camera
    name = header.model_name.encode()
    fixed = _FIXED.pack(
        camera.width,
        camera.height,
        header.fps.numerator,
        header.fps.denominator,
        header.frame_count,
        camera.fx,
        camera.fy,
        camera.X0,
        camera.Y0,
        header.refresh_interval,
        header.check_bits,
    )
    coded = b"".join(
        bytes([c.parameter, c.step_index | (0x80 if c.order == PREDICT_LINEAR else 0)])
        for c in header.coded
    )
    bits = BitWriter()
    for length in code.lengths:
        bits.uint(length > 0, 1)
        if length:
            bits.uint(length, LENGTH_FIELD_BITS)
    write_refresh_packet(bits, first)
    for segment in segments:
        bits.exp_golomb(len(segment))
        bits.uint(segment_crc(segment), SEGMENT_CRC_BITS)
    bits.pad_to_byte()
    return b"".join(
        [
            fixed,
            bytes([len(name)]),
            name,
            bytes.fromhex(header.model_fingerprint),
            bytes([len(header.coded)]),
            coded,
            bits.tobytes(),
        ]
    )


def parse_head(
    head: bytes, packet_bytes: int, minor: int
) -> tuple[StreamHeader, HuffmanCode, np.ndarray, list[Segment]]:
    """The header, the Huffman code, frame 0's quantiser indices and the segment table of a
    ``HEAD`` chunk; BitstreamError for anything malformed."""
    if len(head) < _FIXED.size + 1:
        raise BitstreamError("the header is truncated")
    (width, height, fps_num, fps_den, frames, fx, fy, x0, y0, refresh, check_bits) = (
        _FIXED.unpack_from(head)
    )
    offset = _FIXED.size
    name_length = head[offset]
    offset += 1
    name_bytes = head[offset : offset + name_length]
    fingerprint = head[offset + name_length : offset + name_length + 32]
    offset += name_length + 32
    _require(offset < len(head), "the header is truncated")
    camera = Camera(width, height, fx, fy, x0, y0)
    for what, allowed in header_problems(
        camera, fps_num, fps_den, frames, refresh, check_bits, name_bytes
    ):
        raise BitstreamError(f"the stream's header is malformed: {what} ({allowed})")
    count = head[offset]
    offset += 1
    _require(count <= len(STREAM_PARAMETERS), f"{count} coded parameters")
    _require(offset + 2 * count <= len(head), "the header is truncated")
    coded = tuple(
        _coded_parameter(head[offset + 2 * k], head[offset + 2 * k + 1], minor)
        for k in range(count)
    )
    _require(len({c.parameter for c in coded}) == count, "a parameter is coded twice")
    header = StreamHeader(
        camera=camera,
        fps=Fraction(fps_num, fps_den),
        frame_count=frames,
        model_name=name_bytes.decode(),
        model_fingerprint=fingerprint.hex(),
        coded=coded,
        refresh_interval=refresh,
        check_bits=check_bits,
    )
    bits = BitReader.of_bytes(head[offset + 2 * count :], "the header")
    lengths = [bits.uint(LENGTH_FIELD_BITS) if bits.uint(1) else -1 for _ in range(ALPHABET_SIZE)]
    _require(0 not in lengths, "a Huffman code length of 0 is marked as used")
    code = HuffmanCode([max(n, 0) for n in lengths])
    first = read_refresh_packet(bits, count)
    _require(in_range(first, coded), "the first frame is outside the parameters' ranges")
    table = _segment_table(header, bits, packet_bytes)
    bits.skip_padding()
    _require(bits.remaining == 0, "the header has trailing bytes")
    return header, code, first, table


def in_range(indices: np.ndarray, coded: Sequence[CodedParameter]) -> bool:
    """Whether every quantiser index lies within its parameter's ``max_level``."""
    return all(abs(int(v)) <= c.max_level for v, c in zip(indices, coded, strict=True))


def _coded_parameter(parameter: int, step_code: int, minor: int) -> CodedParameter:
    _require(parameter < len(STREAM_PARAMETERS), f"unknown parameter number {parameter}")
    _require(
        parameter < FIRST_LIGHT_PARAMETER or minor >= LIGHT_MINOR_VERSION,
        f"parameter number {parameter} (the light) in a stream of version 1.{minor}",
    )
    index = step_code & (STEP_INDEX_LIMIT - 1)
    order = PREDICT_LINEAR if step_code & 0x80 else PREDICT_PREVIOUS
    coded = CodedParameter(parameter, index, order, reaching=minor >= REACH_MINOR_VERSION)
    _require(
        coded.step <= limit_micro(coded.spec, coded.reaching),
        f"the step of {coded.spec.column} exceeds its limit",
    )
    return coded


def _segment_table(header: StreamHeader, bits: BitReader, packet_bytes: int) -> list[Segment]:
    count = -(-header.frame_count // header.refresh_interval)
    # every entry takes at least 17 bits: refuse a count the header cannot hold
    _require(
        count * (1 + SEGMENT_CRC_BITS) <= bits.remaining,
        f"the header is too short for {count} segments",
    )
    has_symbols = 1 if header.coded else 0
    table, offset = [], 0
    for frames in header.segments():
        length = bits.exp_golomb()
        crc = bits.uint(SEGMENT_CRC_BITS)
        _require(len(frames) > 0 or length == 0, "an empty segment holds data")
        _require(
            8 * length >= len(frames) * (header.check_bits + has_symbols),
            f"a segment of {length} bytes cannot hold {len(frames)} packets",
        )
        table.append(Segment(frames, offset, length, crc))
        offset += length
        _require(offset <= packet_bytes, "the packet data is shorter than its segments")
    _require(offset == packet_bytes, "the packet data is longer than its segments")
    return table


def _require(condition: bool, message: str) -> None:
    if not condition:
        raise BitstreamError(message)
