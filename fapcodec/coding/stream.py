"""Writing and reading a whole .fapc stream (docs/FORMAT.md is normative).

``write_stream`` codes a parameter sequence and returns the stream with the values the
decoder will get and where the bits went; ``read_stream`` checks and decodes one and
returns the same. The reader trusts nothing (``container``, ``header``): every failure is
a one-line BitstreamError, except damage inside the packet data, which is concealed and
reported in ``DecodedStream.damage`` (``segments``).
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import ClassVar

import numpy as np

from fapcodec.coding.accounting import PacketRecord, StreamStatistics, tally
from fapcodec.coding.container import (
    LIGHT_MINOR_VERSION,
    MOUTH_MINOR_VERSION,
    REACH_MINOR_VERSION,
    SURROUND_MINOR_VERSION,
    container_bytes,
    read_container,
)
from fapcodec.coding.header import StreamHeader, check_header, head_data, parse_head
from fapcodec.coding.huffman import HuffmanCode
from fapcodec.coding.intra import (
    IntraPicture,
    mapping_offsets,
    pack_intra,
    pack_shape_points,
    unpack_intra,
)
from fapcodec.coding.mouth import MouthPicture, pack_mouth, unpack_mouth
from fapcodec.coding.packets import ALPHABET_SIZE, symbol_counts
from fapcodec.coding.preset_chunk import (
    ABSENT,
    PRESENT,
    PRESET_CHUNK,
    pack_preset,
    read_preset,
)
from fapcodec.coding.quantiser import (
    FIRST_LIGHT_PARAMETER,
    CodedParameter,
    from_micro,
    layout_columns,
)
from fapcodec.coding.segments import (
    Damage,
    decode_packets,
    first_frame_record,
    quantise,
    write_segment,
)
from fapcodec.coding.surround_chunk import pack_reach, unpack_reach
from fapcodec.errors import BitstreamError, InputError
from fapcodec.params import ParameterLayout

# Far beyond any FAP stream (a day at 12.5 Hz is a few MB): a larger file is not one.
MAX_STREAM_BYTES = 1 << 28


@dataclass
class Reconstruction:
    """Decoded parameter values, as the writer predicts them or the reader finds them, and
    where the stream's bits went."""

    header: StreamHeader
    # (frames, coded) micro-units in header.coded order, what the packets code: with an
    # intra picture the offsets from its mapping
    micro: np.ndarray
    statistics: StreamStatistics
    intra: IntraPicture | None = None  # the person (real video); None: the model's texture
    # the analysis preset that made the stream (its encr chunk), None when unknown, and
    # what the reader found of that chunk (fapcodec.coding.preset_chunk)
    preset: str | None = None
    preset_chunk: str = ABSENT
    # the pictures of the open mouth (MOUT chunks), by frame, but for damaged ones, which a
    # decoder conceals by showing the stream as without them (their count)
    mouths: tuple[MouthPicture, ...] = ()
    mouths_damaged: int = 0
    # how far out frame 0's picture follows the head (SURR: followed radius, falloff and
    # shortening below, in thousandths), None for a stream without one or with a damaged
    # one (concealed: the decoder shows the default reach)
    surround_reach: tuple[int, int, int] | None = None
    surround_damaged: bool = False

    def values(self, layout: ParameterLayout) -> np.ndarray:
        """(frames, parameters) in ``layout``'s columns; parameters not coded are 0, or
        their mapping value with an intra picture. The light's parameters fill the light
        columns of a layout that has them and are left out of one that has not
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
        """(frames, 2): the gain (1 + light_gain) and the offset (grey levels) each frame
        is shown with; 1 and 0 where the stream codes no light."""
        micro = np.zeros((self.header.frame_count, 2), np.int64)
        for k, c in enumerate(self.header.coded):
            if c.parameter >= FIRST_LIGHT_PARAMETER:
                micro[:, c.parameter - FIRST_LIGHT_PARAMETER] = self.micro[:, k]
        return from_micro(micro) + np.array([1.0, 0.0])


@dataclass
class EncodedStream(Reconstruction):
    data: bytes = b""  # the complete stream; decoding it gives exactly ``micro``
    damage: ClassVar[tuple[Damage, ...]] = ()  # a written stream is whole


@dataclass
class DecodedStream(Reconstruction):
    damage: list[Damage] = field(default_factory=list)


def write_stream(
    header: StreamHeader,
    micro: np.ndarray,
    intra: IntraPicture | None = None,
    preset: str | None = None,
    mouths: Sequence[MouthPicture] = (),
    surround_reach: tuple[int, int, int] | None = None,
) -> EncodedStream:
    """Code ``micro`` ((frames, coded) absolute values in micro-units, header.coded order),
    with the intra picture of a real video if given (the packets then code the offsets
    from its mapping), the name of the analysis preset that made it if given (an
    ``encr`` chunk), the pictures of the open mouth (``MOUT`` chunks, only with an
    intra picture, frames increasing) and the surround's reach (``SURR``, thousandths,
    only with an intra picture)."""
    micro = np.asarray(micro, dtype=np.int64)
    check_header(header)
    if micro.shape != (header.frame_count, len(header.coded)):
        raise ValueError(f"values of shape {micro.shape} do not match the header")
    mouths = tuple(mouths)
    frames = [0, *(m.frame for m in mouths), header.frame_count]
    if mouths and (intra is None or np.any(np.diff(frames) <= 0)):
        raise ValueError("mouth pictures need an intra picture and increasing frames after 0")
    if surround_reach is not None and intra is None:
        raise ValueError("a surround's reach needs an intra picture")
    offsets = mapping_offsets(micro, [c.parameter for c in header.coded], intra)
    header = _reaching_as_needed(header, offsets)
    indices, residuals = quantise(header, offsets)
    delta_frames = [f for f in range(header.frame_count) if f % header.refresh_interval]
    code = HuffmanCode.from_counts(symbol_counts(residuals[delta_frames]), ALPHABET_SIZE)
    records = [first_frame_record(indices[0])]
    segments = [
        write_segment(header, code, indices, residuals, frames, records)
        for frames in header.segments()
    ]
    minor = _minor_version(header, intra, bool(mouths), surround_reach is not None)
    packets = b"".join(segments)
    data = container_bytes(
        minor,
        head_data(header, code, indices[0], segments),
        None if intra is None else pack_intra(intra),
        packets,
        () if preset is None else ((PRESET_CHUNK, pack_preset(preset)),),
        None if intra is None else pack_shape_points(intra),
        tuple(pack_mouth(mouth) for mouth in mouths),
        None if surround_reach is None else pack_reach(surround_reach),
    )
    micro, statistics = _values_and_statistics(
        header, code, indices, records, len(data), len(packets), minor
    )
    return EncodedStream(
        header,
        micro,
        statistics,
        intra,
        preset,
        ABSENT if preset is None else PRESENT,
        mouths,
        surround_reach=surround_reach,
        data=data,
    )


def with_surround_reach(
    stream: EncodedStream, surround_reach: tuple[int, int, int]
) -> EncodedStream:
    """``stream`` (as this encoder writes it: no chunks but its own) with the surround's
    reach (thousandths) in a SURR chunk; its packets, and so the values it decodes to, stay
    as they are."""
    if stream.intra is None:
        raise ValueError("a surround's reach needs an intra picture")
    container = read_container(stream.data)
    if container.skipped or not all(ok for _, ok in (*container.presets, *container.mouths)):
        raise ValueError("only a whole stream of this encoder's chunks takes a reach")
    data = container_bytes(
        max(container.minor, SURROUND_MINOR_VERSION),
        container.head,
        container.intra,
        container.packets,
        tuple((PRESET_CHUNK, chunk_data) for chunk_data, _ in container.presets),
        container.shape_points,
        tuple(chunk_data for chunk_data, _ in container.mouths),
        pack_reach(surround_reach),
    )
    decoded = read_stream(data)
    assert np.array_equal(decoded.micro, stream.micro)  # the packets are the same bytes
    return replace(stream, statistics=decoded.statistics, surround_reach=surround_reach, data=data)


def read_stream_file(path: Path | str) -> DecodedStream:
    """Read, check and decode a .fapc file; errors name the file."""
    path = Path(path)
    try:
        if path.stat().st_size > MAX_STREAM_BYTES:
            raise BitstreamError(f"{path}: {path.stat().st_size} bytes is not a fapcodec stream")
        data = path.read_bytes()
    except OSError as exc:
        raise InputError(f"cannot read {path}: {exc.strerror}") from None
    try:
        return read_stream(data)
    except BitstreamError as exc:
        raise BitstreamError(f"{path}: {exc.message}", exc.options) from None


def read_stream(data: bytes) -> DecodedStream:
    """Check and decode a whole stream; BitstreamError for anything malformed."""
    data = bytes(data)
    container = read_container(data)
    intra = None
    if container.intra is not None:
        intra = unpack_intra(container.intra, container.shape_points)
    header, code, first, table = parse_head(container.head, len(container.packets), container.minor)
    indices, damage, records = decode_packets(header, code, first, table, container.packets)
    micro, statistics = _values_and_statistics(
        header,
        code,
        indices,
        records,
        len(data),
        len(container.packets),
        container.minor,
        container.skipped,
    )
    preset, found = read_preset(container.presets)
    mouths = _mouth_pictures(header, container.mouths)
    damaged = sum(not crc_ok for _, crc_ok in container.mouths)
    surround_reach, surround_damaged = None, False
    if container.surround is not None:
        surround, surround_damaged = container.surround[0], not container.surround[1]
        surround_reach = None if surround_damaged else unpack_reach(surround)
    return DecodedStream(
        header,
        micro,
        statistics,
        intra,
        preset,
        found,
        mouths,
        damaged,
        surround_reach,
        surround_damaged,
        damage=damage,
    )


def _mouth_pictures(
    header: StreamHeader, chunks: Sequence[tuple[bytes, bool]]
) -> tuple[MouthPicture, ...]:
    """The intact MOUT chunks ((data, CRC matches) each), checked; their frames must
    increase."""
    camera = header.camera
    mouths = tuple(
        unpack_mouth(data, header.frame_count, camera.width, camera.height)
        for data, crc_ok in chunks
        if crc_ok
    )
    if any(b.frame <= a.frame for a, b in itertools.pairwise(mouths)):
        raise BitstreamError("the mouth pictures' frames do not increase")
    return mouths


def _values_and_statistics(
    header: StreamHeader,
    code: HuffmanCode,
    indices: np.ndarray,
    records: Sequence[PacketRecord],
    file_bytes: int,
    packet_bytes: int,
    minor_version: int,
    skipped_chunks: Sequence[str] = (),
) -> tuple[np.ndarray, StreamStatistics]:
    """The values (micro-units) of the quantiser ``indices`` and the statistics of the
    packets' ``records``."""
    statistics = tally(
        records,
        header.frame_count,
        len(header.coded),
        code.lengths,
        file_bytes=file_bytes,
        packet_bytes=packet_bytes,
        minor_version=minor_version,
        skipped_chunks=skipped_chunks,
    )
    steps = np.array([c.step for c in header.coded], dtype=np.int64)
    return indices * steps, statistics


def _codes_light(coded: Sequence[CodedParameter]) -> bool:
    return any(c.parameter >= FIRST_LIGHT_PARAMETER for c in coded)


def _reaching_as_needed(header: StreamHeader, offsets: np.ndarray) -> StreamHeader:
    """``header`` with its parameters limited by their reach (version 1.4) only where the
    level of an offset of a parameter that reaches further than its range (the pose) lies
    beyond that range, so that a stream within it stays readable by 1.3."""
    narrow = [replace(c, reaching=False) for c in header.coded]
    steps = np.array([c.step for c in narrow], dtype=np.int64)
    # the quantiser's rounding (ClosedLoop.nearest_indices: halves up), unclipped
    levels = np.abs(np.floor_divide(2 * np.asarray(offsets, np.int64) + steps, 2 * steps))
    reaches = np.array([c.spec.reach > 1.0 for c in narrow], dtype=bool)
    passes = levels > np.array([c.max_level for c in narrow], dtype=np.int64)
    beyond = bool(np.any(passes[:, reaches]))
    return replace(header, coded=tuple(replace(c, reaching=beyond) for c in header.coded))


def _minor_version(
    header: StreamHeader, intra: IntraPicture | None, mouths: bool, surround: bool
) -> int:
    lowest = 0 if intra is None else intra.minor_version
    if surround:
        lowest = max(lowest, SURROUND_MINOR_VERSION)
    if mouths:
        lowest = max(lowest, MOUTH_MINOR_VERSION)
    if any(c.reaching for c in header.coded):
        lowest = max(lowest, REACH_MINOR_VERSION)
    return max(lowest, LIGHT_MINOR_VERSION) if _codes_light(header.coded) else lowest
