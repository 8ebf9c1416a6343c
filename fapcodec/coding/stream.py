"""The .fapc container: signature, chunks, the header, and the segments of packets.

``write_stream`` codes a parameter sequence; ``read_stream`` checks and decodes one. The
layout is normative in docs/FORMAT.md. The reader trusts nothing: every count is checked
against sane limits and against the bytes that are actually there before anything is
allocated from it, and every failure is a one-line BitstreamError, except damage inside
the packet data, which is concealed (the last good values are held until the next
refresh) and reported in ``DecodedStream.damage``.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from fractions import Fraction

import numpy as np

from fapcodec.camera import Camera
from fapcodec.coding.bits import BitReader, BitWriter
from fapcodec.coding.huffman import LENGTH_FIELD_BITS, HuffmanCode
from fapcodec.coding.integrity import MAX_CHECK_BITS, chunk_crc, packet_check, segment_crc
from fapcodec.coding.intra import IntraPicture, pack_intra, unpack_intra
from fapcodec.coding.packets import (
    ALPHABET_SIZE,
    ESCAPE,
    escape_length,
    read_delta_packet,
    read_refresh_packet,
    symbol_counts,
    symbol_spans,
    write_delta_packet,
    write_refresh_packet,
)
from fapcodec.coding.quantiser import (
    FIRST_LIGHT_PARAMETER,
    PREDICT_LINEAR,
    PREDICT_PREVIOUS,
    STEP_INDEX_LIMIT,
    STREAM_PARAMETERS,
    ClosedLoop,
    CodedParameter,
    from_micro,
    layout_columns,
    limit_micro,
)
from fapcodec.errors import BitstreamError, InputError
from fapcodec.params import ParameterLayout

SIGNATURE = b"\x89FAP\r\n\x1a\n"
# minor 1 adds the INTR chunk (real video), minor 2 the light's parameters (71, 72); a
# stream is written with the lowest minor version that holds what it carries
MAJOR_VERSION, MINOR_VERSION = 1, 2
LIGHT_MINOR_VERSION, INTRA_MINOR_VERSION = 2, 1
HEAD, INTRA, PACKETS = b"HEAD", b"INTR", b"PKTS"
CHUNK_OVERHEAD = 12  # u32 length, 4-byte type, u32 CRC-32

MAX_FRAMES = 1_000_000  # 22 hours at 12.5 Hz
MIN_PICTURE, MAX_PICTURE = 16, 8192
MAX_FPS = 240
MAX_FOCAL = 1e6  # pixels
MAX_REFRESH_INTERVAL = 65535

_FIXED = struct.Struct(">HHIIIddddHB")  # size, rate, frames, camera, refresh, check bits
_SEGMENT_CRC_BITS = 16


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
class Damage:
    """Frames ``first..last`` could not be decoded and repeat the last good frame."""

    first: int
    last: int
    reason: str


@dataclass
class Reconstruction:
    """Decoded parameter values, as the encoder predicts them or the decoder finds them."""

    header: StreamHeader
    micro: np.ndarray  # (frames, coded) values in micro-units, in header.coded order
    intra: IntraPicture | None = None  # the person (real video); None: the model's texture

    def values(self, layout: ParameterLayout) -> np.ndarray:
        """(frames, parameters) in ``layout``'s columns; parameters not coded are 0. With an
        intra picture the coded values are offsets from its mapping parameters, so frame 0
        can show the mapping exactly whatever the steps. The light's parameters fill the
        light columns of a layout that has them and are left out of one that has not
        (:meth:`light` gives them as the decoder applies them)."""
        wanted = [
            k
            for k, c in enumerate(self.header.coded)
            if layout.light or c.parameter < FIRST_LIGHT_PARAMETER
        ]
        try:
            columns = layout_columns([self.header.coded[k] for k in wanted], layout)
        except KeyError as exc:
            raise BitstreamError(
                f"the stream codes {exc.args[0]}, which this head model does not have"
            ) from None
        micro = np.zeros((self.header.frame_count, len(layout)), np.int64)
        micro[:, columns] = self.micro[:, wanted]
        if self.intra is not None:
            micro += self.intra.mapping_micro(layout)
        return from_micro(micro)

    @property
    def codes_light(self) -> bool:
        return _codes_light(self.header.coded)

    def light(self) -> np.ndarray:
        """(frames, 2): the gain (1 + light_gain) and the offset (levels) each frame is
        shown with; 1 and 0 where the stream codes no light."""
        micro = np.zeros((self.header.frame_count, 2), np.int64)
        for k, c in enumerate(self.header.coded):
            if c.parameter >= FIRST_LIGHT_PARAMETER:
                micro[:, c.parameter - FIRST_LIGHT_PARAMETER] = self.micro[:, k]
        return from_micro(micro) + np.array([1.0, 0.0])


@dataclass
class EncodedStream(Reconstruction):
    data: bytes = b""  # the complete stream; decoding it gives exactly ``micro``


@dataclass
class DecodedStream(Reconstruction):
    damage: list[Damage] = field(default_factory=list)
    frame_bits: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    symbol_counts: dict[int, int] = field(default_factory=dict)  # undamaged delta packets
    # Where the codeword bits of the undamaged delta packets go, per coded parameter: a run's
    # or an end's codeword is shared equally by the parameters it covers.
    parameter_codeword_bits: np.ndarray = field(default_factory=lambda: np.zeros(0))
    # the bits after each parameter's escape codewords (magnitude and sign)
    parameter_escape_bits: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    code_lengths: tuple[int, ...] = ()
    file_bytes: int = 0
    packet_bytes: int = 0  # the PKTS chunk's data
    skipped_chunks: list[str] = field(default_factory=list)
    minor_version: int = MINOR_VERSION


def write_stream(
    header: StreamHeader, micro: np.ndarray, intra: IntraPicture | None = None
) -> EncodedStream:
    """Code ``micro`` ((frames, coded) values in micro-units, header.coded order), with the
    intra picture of a real video if given."""
    micro = np.asarray(micro, dtype=np.int64)
    check_header(header)
    if micro.shape != (header.frame_count, len(header.coded)):
        raise ValueError(f"values of shape {micro.shape} do not match the header")
    loop = _closed_loop(header.coded)
    levels = np.empty(micro.shape, np.int64)
    residuals = np.zeros(micro.shape, np.int64)
    for frame in range(header.frame_count):
        if frame % header.refresh_interval == 0:
            levels[frame] = loop.start(loop.quantise_levels(micro[frame]))
        else:
            residuals[frame] = loop.encode(micro[frame])
            levels[frame] = loop.previous
    delta_frames = [f for f in range(header.frame_count) if f % header.refresh_interval]
    code = HuffmanCode.from_counts(symbol_counts(residuals[delta_frames]), ALPHABET_SIZE)
    segments = [
        _write_segment(header, code, levels, residuals, frames) for frames in header.segments()
    ]
    head = _head_data(header, code, levels[0], segments)
    data = b"".join(
        [
            SIGNATURE,
            bytes([MAJOR_VERSION, _minor_version(header, intra)]),
            chunk(HEAD, head),
            b"" if intra is None else chunk(INTRA, pack_intra(intra)),
            chunk(PACKETS, b"".join(segments)),
        ]
    )
    return EncodedStream(header, levels * loop.steps, intra, data)


def _codes_light(coded: Sequence[CodedParameter]) -> bool:
    return any(c.parameter >= FIRST_LIGHT_PARAMETER for c in coded)


def _minor_version(header: StreamHeader, intra: IntraPicture | None) -> int:
    if _codes_light(header.coded):
        return LIGHT_MINOR_VERSION
    return 0 if intra is None else INTRA_MINOR_VERSION


def chunk(chunk_type: bytes, data: bytes) -> bytes:
    """One chunk: u32 data length, the 4-letter type, the data, CRC-32 of type and data."""
    return (
        struct.pack(">I", len(data))
        + chunk_type
        + data
        + struct.pack(">I", chunk_crc(chunk_type, data))
    )


def _closed_loop(coded: tuple[CodedParameter, ...]) -> ClosedLoop:
    return ClosedLoop(
        [c.step for c in coded], [c.order for c in coded], [c.max_level for c in coded]
    )


def _write_segment(header, code, levels, residuals, frames: range) -> bytes:
    writer = BitWriter()
    for frame in frames:
        packet = BitWriter()
        if frame % header.refresh_interval == 0:
            write_refresh_packet(packet, levels[frame])
        else:
            write_delta_packet(packet, code, residuals[frame])
        writer.extend(packet.bits)
        writer.uint(packet_check(frame, packet.bits, header.check_bits), header.check_bits)
    writer.pad_to_byte()
    return writer.tobytes()


def _head_data(header: StreamHeader, code: HuffmanCode, first, segments) -> bytes:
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
        bits.uint(segment_crc(segment), _SEGMENT_CRC_BITS)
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


def check_header(header: StreamHeader) -> None:
    """The limits the reader enforces, on the writer's side: a request the format cannot
    carry (say, 300 frames per second) is the user's error."""
    camera = header.camera
    problems = [
        (
            MIN_PICTURE <= camera.width <= MAX_PICTURE
            and MIN_PICTURE <= camera.height <= MAX_PICTURE
            and camera.width % 2 == camera.height % 2 == 0,
            f"picture size {camera.width}x{camera.height} (even, {MIN_PICTURE}..{MAX_PICTURE})",
        ),
        (0 < header.fps <= MAX_FPS, f"frame rate {float(header.fps):g} (at most {MAX_FPS})"),
        (1 <= header.frame_count <= MAX_FRAMES, f"{header.frame_count} frames (1..{MAX_FRAMES})"),
        (
            1 <= header.refresh_interval <= MAX_REFRESH_INTERVAL,
            f"refresh interval {header.refresh_interval} (1..{MAX_REFRESH_INTERVAL})",
        ),
        (1 <= header.check_bits <= MAX_CHECK_BITS, f"{header.check_bits} check bits (1..16)"),
        (0 < len(header.model_name.encode()) < 256, "model name (1..255 bytes)"),
    ]
    for ok, what in problems:
        if not ok:
            raise InputError(f"a stream cannot carry this {what}")
    if len({c.parameter for c in header.coded}) != len(header.coded):
        raise ValueError("a parameter is coded twice")


# ---------------------------------------------------------------------------- reading


def read_stream(data: bytes) -> DecodedStream:
    """Check and decode a whole stream; BitstreamError for anything malformed."""
    data = bytes(data)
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
    head = packets = intra = None
    skipped = []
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
            packets = chunk_data  # damage inside is found per segment and concealed
        elif chunk_type == INTRA and minor >= INTRA_MINOR_VERSION:
            if intra is not None:
                raise BitstreamError("the stream has two 'INTR' chunks")
            if not crc_ok:
                raise BitstreamError("the intra picture is damaged (CRC-32 mismatch)")
            intra = unpack_intra(chunk_data)
        elif chunk_type[:1].isupper():
            raise BitstreamError(
                f"unsupported critical chunk '{name}' (stream version {major}.{minor})"
            )
        else:
            skipped.append(name)
    if packets is None:
        raise BitstreamError("the stream is truncated: no packet data")
    header, code, first, table = _parse_head(head, len(packets), minor)
    decoded = _decode_packets(header, code, first, table, packets)
    decoded.intra = intra
    decoded.file_bytes = len(data)
    decoded.packet_bytes = len(packets)
    decoded.skipped_chunks = skipped
    decoded.minor_version = minor
    return decoded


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


@dataclass(frozen=True)
class _Segment:
    frames: range
    offset: int
    length: int
    crc: int


def _parse_head(head: bytes, packet_bytes: int, minor: int):
    if len(head) < _FIXED.size + 1:
        raise BitstreamError("the header is truncated")
    (width, height, fps_num, fps_den, frames, fx, fy, x0, y0, refresh, check_bits) = (
        _FIXED.unpack_from(head)
    )
    _require(
        MIN_PICTURE <= width <= MAX_PICTURE and MIN_PICTURE <= height <= MAX_PICTURE,
        f"picture size {width}x{height} is outside {MIN_PICTURE}..{MAX_PICTURE}",
    )
    _require(width % 2 == 0 and height % 2 == 0, f"picture size {width}x{height} is odd")
    _require(fps_num > 0 and fps_den > 0, f"frame rate {fps_num}/{fps_den} is invalid")
    fps = Fraction(fps_num, fps_den)
    _require(fps <= MAX_FPS, f"frame rate {float(fps):g} exceeds {MAX_FPS}")
    _require(1 <= frames <= MAX_FRAMES, f"frame count {frames} is outside 1..{MAX_FRAMES}")
    _require(
        all(math.isfinite(v) for v in (fx, fy, x0, y0))
        and 0 < fx <= MAX_FOCAL
        and 0 < fy <= MAX_FOCAL
        and -width <= x0 <= 2 * width
        and -height <= y0 <= 2 * height,
        "camera parameters are not sane",
    )
    _require(refresh >= 1, "the refresh interval is 0")
    _require(1 <= check_bits <= MAX_CHECK_BITS, f"{check_bits} check bits per packet")
    offset = _FIXED.size
    name_length = head[offset]
    offset += 1
    _require(name_length > 0, "empty model name")
    name_bytes = head[offset : offset + name_length]
    fingerprint = head[offset + name_length : offset + name_length + 32]
    offset += name_length + 32
    _require(offset < len(head), "the header is truncated")
    try:
        name = name_bytes.decode()
    except UnicodeDecodeError:
        raise BitstreamError("the model name is not UTF-8") from None
    _require(name.isprintable(), "the model name holds control characters")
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
        camera=Camera(width, height, fx, fy, x0, y0),
        fps=fps,
        frame_count=frames,
        model_name=name,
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
    _require(_in_range(first, coded), "the first frame is outside the parameters' ranges")
    table = _segment_table(header, bits, packet_bytes)
    bits.skip_padding()
    _require(bits.remaining == 0, "the header has trailing bytes")
    return header, code, first, table


def _coded_parameter(parameter: int, step_code: int, minor: int) -> CodedParameter:
    _require(parameter < len(STREAM_PARAMETERS), f"unknown parameter number {parameter}")
    _require(
        parameter < FIRST_LIGHT_PARAMETER or minor >= LIGHT_MINOR_VERSION,
        f"parameter number {parameter} (the light) in a stream of version 1.{minor}",
    )
    index = step_code & (STEP_INDEX_LIMIT - 1)
    order = PREDICT_LINEAR if step_code & 0x80 else PREDICT_PREVIOUS
    coded = CodedParameter(parameter, index, order)
    _require(
        coded.step <= limit_micro(coded.spec),
        f"the step of {coded.spec.column} exceeds its range",
    )
    return coded


def _segment_table(header: StreamHeader, bits: BitReader, packet_bytes: int) -> list[_Segment]:
    count = -(-header.frame_count // header.refresh_interval)
    # every entry takes at least 17 bits: refuse a count the header cannot hold
    _require(
        count * (1 + _SEGMENT_CRC_BITS) <= bits.remaining,
        f"the header is too short for {count} segments",
    )
    has_symbols = 1 if header.coded else 0
    table, offset = [], 0
    for frames in header.segments():
        length = bits.exp_golomb()
        crc = bits.uint(_SEGMENT_CRC_BITS)
        _require(len(frames) > 0 or length == 0, "an empty segment holds data")
        _require(
            8 * length >= len(frames) * (header.check_bits + has_symbols),
            f"a segment of {length} bytes cannot hold {len(frames)} packets",
        )
        table.append(_Segment(frames, offset, length, crc))
        offset += length
        _require(offset <= packet_bytes, "the packet data is shorter than its segments")
    _require(offset == packet_bytes, "the packet data is longer than its segments")
    return table


def _decode_packets(header, code, first, table, packets: bytes) -> DecodedStream:
    count = len(header.coded)
    loop = _closed_loop(header.coded)
    levels = np.empty((header.frame_count, count), np.int64)
    levels[0] = loop.start(first)
    frame_bits = np.zeros(header.frame_count, np.int64)
    frame_bits[0] = _refresh_bits(first)
    counts: dict[int, int] = {}
    codeword_bits = np.zeros(count)
    escape_bits = np.zeros(count, np.int64)
    damage = []
    for segment in table:
        data = packets[segment.offset : segment.offset + segment.length]
        reader = BitReader.of_bytes(data, f"packet data of frames {_span(segment.frames)}")
        symbols: dict[int, list[int]] = {}
        failed = _decode_segment(header, code, loop, segment.frames, reader, levels, symbols)
        if failed is None and segment_crc(data) != segment.crc:
            failed = (segment.frames.start, "segment CRC mismatch")
        good = segment.frames
        if failed is not None and len(segment.frames):
            first_bad, reason = failed
            # A damaged packet passes its own check with probability 2**-W, but then puts the
            # next packet out of alignment, which fails: distrust the packet before, too.
            start = max(first_bad - 1, segment.frames.start)
            levels[start : segment.frames.stop] = levels[start - 1]
            damage.append(Damage(start, segment.frames.stop - 1, reason))
            good = range(segment.frames.start, start)
        for frame in good:  # statistics of the packets that were used
            bits, frame_symbols, residuals = symbols[frame]
            frame_bits[frame] = bits
            for symbol, position, span in symbol_spans(frame_symbols, count):
                counts[symbol] = counts.get(symbol, 0) + 1
                codeword_bits[position : position + span] += code.lengths[symbol] / span
                if symbol == ESCAPE:
                    escape_bits[position] += escape_length(residuals[position])
    return DecodedStream(
        header=header,
        micro=levels * loop.steps,
        damage=damage,
        frame_bits=frame_bits,
        symbol_counts=counts,
        parameter_codeword_bits=codeword_bits,
        parameter_escape_bits=escape_bits,
        code_lengths=code.lengths,
    )


def _decode_segment(header, code, loop, frames, reader, levels, symbols):
    """Decode one segment into ``levels``, recording (bits, Huffman symbols, residuals) of
    each packet in ``symbols``; returns (first bad frame, reason), or None if all is well."""
    count = len(header.coded)
    for frame in frames:
        start = reader.position
        refresh = frame % header.refresh_interval == 0
        try:
            if refresh:
                absolute = read_refresh_packet(reader, count)
                if not _in_range(absolute, header.coded):
                    raise BitstreamError("refresh packet outside the parameters' ranges")
                frame_symbols, residuals = [], []
            else:
                residuals, frame_symbols = read_delta_packet(reader, code, count)
            end = reader.position
            check = reader.uint(header.check_bits)
            if check != packet_check(frame, reader.bits[start:end], header.check_bits):
                raise BitstreamError("packet check mismatch")
            decoded = loop.start(absolute) if refresh else loop.decode(residuals)
            if decoded is None:
                raise BitstreamError("packet leaves the parameters' ranges")
        except BitstreamError as exc:
            return frame, str(exc)
        levels[frame] = decoded
        symbols[frame] = (reader.position - start, frame_symbols, residuals)
    try:
        reader.skip_padding()
        _require(reader.remaining == 0, "segment has bits after its last packet")
    except BitstreamError as exc:
        return frames.start, str(exc)
    return None


def _in_range(levels: np.ndarray, coded) -> bool:
    return all(abs(int(v)) <= c.max_level for v, c in zip(levels, coded, strict=True))


def _refresh_bits(levels: np.ndarray) -> int:
    writer = BitWriter()
    write_refresh_packet(writer, levels)
    return len(writer)


def _span(frames: range) -> str:
    return f"{frames.start}-{frames.stop - 1}" if len(frames) else "(none)"


def _require(condition: bool, message: str) -> None:
    if not condition:
        raise BitstreamError(message)
