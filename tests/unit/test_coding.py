"""The coding layer: quantiser, Huffman code, packets, stream round trips, damage, header
checks, allocation and the conformance streams. No GL anywhere in this file."""

from __future__ import annotations

import dataclasses
import hashlib
import re
import struct
import subprocess
import sys
import tracemalloc
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest
from bitarray import bitarray
from bitarray.util import canonical_huffman
from hypothesis import given, settings
from hypothesis import strategies as st
from stream_helpers import (
    FINGERPRINT,
    header,
    join,
    packets_offset,
    random_coded,
    random_walk,
    small_stream,
    split,
    with_head,
)

from fapcodec.camera import Camera
from fapcodec.coding import (
    PREDICT_LINEAR,
    PREDICT_PREVIOUS,
    ClosedLoop,
    CodedParameter,
    parameter_id,
    read_stream,
    to_micro,
    write_stream,
)
from fapcodec.coding.allocation import allocate, target_mse
from fapcodec.coding.bits import BitReader, BitWriter
from fapcodec.coding.header import MAX_FRAMES, check_header
from fapcodec.coding.huffman import MAX_CODE_LENGTH, HuffmanCode
from fapcodec.coding.integrity import segment_crc
from fapcodec.coding.packets import (
    ALPHABET_SIZE,
    END,
    ESCAPE,
    read_delta_packet,
    residual_symbols,
    write_delta_packet,
)
from fapcodec.coding.quantiser import step_micro
from fapcodec.coding.statistics import stream_statistics
from fapcodec.errors import BitstreamError, InputError
from fapcodec.params import parameter_csv_text
from fapcodec.pipeline.decoder import check_model
from fapcodec.scene import Scene

BITSTREAMS = Path(__file__).resolve().parents[2] / "bitstreams"
REPEATABLE = settings(derandomize=True, database=None)  # the same examples on every run


def steps_of(coded) -> np.ndarray:
    return np.array([c.step for c in coded])


# --- quantiser ---------------------------------------------------------------------------


def test_closed_loop_encoder_and_decoder_hold_the_same_levels():
    rng = np.random.default_rng(3)
    coded = random_coded(rng, 8)
    micro = random_walk(rng, coded, 200)
    args = (steps_of(coded), [c.order for c in coded], [c.max_level for c in coded])
    encoder, decoder = ClosedLoop(*args), ClosedLoop(*args)
    encoder.start(encoder.nearest_indices(micro[0]))
    decoder.start(encoder.previous)
    for frame in micro[1:]:
        residuals = encoder.encode(frame)
        assert np.array_equal(decoder.decode(residuals), encoder.previous)
        # the change was quantised relative to the decoder's state: error <= half a step
        assert np.all(np.abs(encoder.previous * encoder.steps - frame) <= encoder.steps // 2)


def test_closed_loop_reconstruction_is_the_input_on_the_step_grid():
    """Predictions are on the grid, so either predictor reconstructs round(x / step)."""
    rng = np.random.default_rng(4)
    micro = rng.integers(-400_000, 400_000, size=(50, 4))
    steps = np.array([1000, 2500, 64, 77777])
    for order in (PREDICT_PREVIOUS, PREDICT_LINEAR):
        loop = ClosedLoop(steps, [order] * 4, 10**6 // steps)
        loop.start(loop.nearest_indices(micro[0]))
        for frame in micro[1:]:
            loop.encode(frame)
            assert np.array_equal(loop.previous, np.floor(frame / steps + 0.5).astype(int))


def test_linear_prediction_codes_steady_motion_with_zero_residuals():
    loop = ClosedLoop([100], [PREDICT_LINEAR], [10_000])
    loop.start(loop.nearest_indices([0]))
    residuals = [int(loop.encode([300 * k])[0]) for k in range(1, 10)]
    assert residuals == [3] + [0] * 8


def test_decoder_refuses_levels_outside_the_range():
    loop = ClosedLoop([1000], [PREDICT_PREVIOUS], [5])
    loop.start(np.array([4]))
    assert loop.decode([2]) is None
    assert loop.previous[0] == 4  # state unchanged


# --- bits and Huffman --------------------------------------------------------------------


@REPEATABLE
@given(st.lists(st.integers(-(2**30), 2**30), max_size=40))
def test_exp_golomb_round_trip(values):
    writer = BitWriter()
    for v in values:
        writer.signed_exp_golomb(v)
    reader = BitReader(writer.bits, "test")
    assert [reader.signed_exp_golomb() for _ in values] == values
    assert reader.remaining == 0


def test_exp_golomb_overlong_and_truncated_codes_are_bitstream_errors():
    with pytest.raises(BitstreamError, match="overlong"):
        BitReader(bitarray("0" * 40 + "1"), "test").exp_golomb()
    with pytest.raises(BitstreamError, match="truncated"):
        BitReader(bitarray("0001"), "test").exp_golomb()
    with pytest.raises(BitstreamError, match="truncated"):
        BitReader(bitarray("000"), "test").exp_golomb()


@REPEATABLE
@given(st.dictionaries(st.integers(0, ALPHABET_SIZE - 1), st.integers(1, 10**6), min_size=1))
def test_huffman_round_trip(counts):
    code = HuffmanCode.from_counts(counts, ALPHABET_SIZE)
    symbols = [s for s, c in counts.items() for _ in range(min(c, 3))]
    bits = code.encode(symbols)
    assert list(code.decode(bits)) == symbols
    assert HuffmanCode(code.lengths).codewords == code.codewords  # rebuilt from lengths


def test_huffman_code_is_optimal_for_its_counts():
    counts = {1: 40, 2: 30, 3: 20, 4: 10}
    code = HuffmanCode.from_counts(counts, 8)
    assert [code.lengths[s] for s in (1, 2, 3, 4)] == [1, 2, 3, 3]
    assert code.codewords[1] == bitarray("0")  # canonical: shortest first, zeros first


def test_huffman_single_symbol_has_a_one_bit_code():
    code = HuffmanCode.from_counts({END: 99}, ALPHABET_SIZE)
    assert code.lengths[END] == 1 and sum(code.lengths) == 1
    assert code.codewords[END] == bitarray("0")
    assert list(code.decode(bitarray("000"))) == [END] * 3
    with pytest.raises(BitstreamError):
        list(code.decode(bitarray("1")))


def test_empty_huffman_code_decodes_nothing():
    code = HuffmanCode.from_counts({}, ALPHABET_SIZE)
    assert not code
    with pytest.raises(BitstreamError, match="no Huffman code"):
        list(code.decode(bitarray("0")))


def test_huffman_lengths_must_form_a_complete_prefix_code():
    for lengths, kind in (
        ([1, 1, 1], "over-subscribed"),
        ([1, 2], "incomplete"),
        ([2], "one-symbol"),
        ([MAX_CODE_LENGTH + 1, 1], "outside"),
    ):
        with pytest.raises(BitstreamError, match=kind):
            HuffmanCode(lengths)


def test_huffman_depth_is_limited():
    fibonacci = [1, 1]
    while len(fibonacci) < 40:
        fibonacci.append(fibonacci[-1] + fibonacci[-2])
    counts = dict(enumerate(fibonacci))
    assert max(len(w) for w in canonical_huffman(counts)[0].values()) == 39  # unlimited
    code = HuffmanCode.from_counts(counts, 40)
    assert max(code.lengths) <= MAX_CODE_LENGTH
    HuffmanCode(code.lengths)  # still a complete code


# --- packets ------------------------------------------------------------------------------


def test_residual_symbols_use_runs_escapes_and_end():
    symbols = [s for s, _ in residual_symbols([0, 0, 0, 5, 0, -40] + [0] * 30)]
    assert symbols == [62 + 3, 31 + 5, 31, ESCAPE, END]
    assert [s for s, _ in residual_symbols([0] * 10)] == [END]
    assert [s for s, _ in residual_symbols([1] + [0] * 20 + [2])] == [32, 62 + 16, 62 + 4, 33]
    assert list(residual_symbols([])) == []


@REPEATABLE
@given(st.lists(st.sampled_from([0, 0, 0, 1, -1]) | st.integers(-200, 200), max_size=70))
def test_delta_packet_round_trip(residuals):
    symbols = [s for s, _ in residual_symbols(residuals)]
    code = HuffmanCode.from_counts({s: symbols.count(s) for s in symbols}, ALPHABET_SIZE)
    writer = BitWriter()
    write_delta_packet(writer, code, residuals)
    reader = BitReader(writer.bits, "packet")
    decoded, read_symbols = read_delta_packet(reader, code, len(residuals))
    assert decoded == residuals and read_symbols == symbols
    assert reader.remaining == 0


def test_run_past_the_end_of_the_frame_is_damage():
    code = HuffmanCode.from_counts({62 + 5: 1, 32: 1}, ALPHABET_SIZE)
    writer = BitWriter()
    writer.extend(code.codewords[62 + 5])
    with pytest.raises(BitstreamError, match="passes the end"):
        read_delta_packet(BitReader(writer.bits, "packet"), code, 3)


# --- streams ------------------------------------------------------------------------------


@settings(max_examples=60, deadline=None, derandomize=True, database=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    frames=st.integers(1, 60),
    count=st.integers(0, 20),
    refresh=st.integers(1, 30),
    check_bits=st.integers(1, 16),
)
def test_random_parameter_sequences_round_trip_exactly(seed, frames, count, refresh, check_bits):
    rng = np.random.default_rng(seed)
    coded = random_coded(rng, count)
    micro = random_walk(rng, coded, frames)
    encoded = write_stream(header(coded, frames, refresh, check_bits), micro)
    decoded = read_stream(encoded.data)
    assert not decoded.damage
    assert decoded.header == encoded.header
    assert np.array_equal(decoded.micro, encoded.micro)
    assert np.all(np.abs(decoded.micro - micro) <= steps_of(coded) // 2)


def test_ten_thousand_frames_do_not_drift():
    rng = np.random.default_rng(10_000)
    coded = random_coded(rng, 12)
    micro = random_walk(rng, coded, 10_000)
    encoded = write_stream(header(coded, 10_000, refresh=65535), micro)  # no refresh at all
    decoded = read_stream(encoded.data)
    assert np.array_equal(decoded.micro, encoded.micro)
    error = np.abs(decoded.micro - micro)
    assert np.all(error <= steps_of(coded) // 2)
    # the error does not grow: the last thousand frames are no worse than the first
    assert error[-1000:].max() <= steps_of(coded).max() // 2


def test_values_map_the_coded_parameters_into_the_layout(model):
    layout = model.layout
    coded = [CodedParameter(parameter_id("fap3"), 20), CodedParameter(parameter_id("tx"), 40)]
    micro = np.array([[100_000, 2_000_000], [-50_000, 0]])
    decoded = read_stream(write_stream(header(coded, 2), micro).data)
    values = decoded.values(layout)
    assert values.shape == (2, len(layout))
    assert values[0, layout.index("tx")] == pytest.approx(2.0, abs=coded[1].step / 2e6)
    assert values[1, layout.fap_index(3)] == pytest.approx(-0.05, abs=0.001)
    assert np.count_nonzero(values[:, 4:]) == 0
    # six decimals, exactly: the CSV text is the integer micro-units
    assert f"{values[0, layout.fap_index(3)]:.6f}" == f"{decoded.micro[0, 0] / 1e6:.6f}"


def test_the_light_travels_in_a_version_1_2_stream(model):
    """The light's parameters (71, 72) decode exactly, apart from the model's values, and
    make the stream version 1.2; a stream of an older minor version may not code them."""
    coded = [
        CodedParameter(parameter_id("fap3"), 20),
        CodedParameter(parameter_id("light_gain"), 30),
        CodedParameter(parameter_id("light_offset"), 40),
    ]
    assert [c.parameter for c in coded[1:]] == [71, 72]
    micro = np.array([[100_000, 0, 0], [100_000, -80_000, 2_000_000]])
    encoded = write_stream(header(coded, 2), micro)
    decoded = read_stream(encoded.data)
    assert decoded.statistics.minor_version == 2
    np.testing.assert_array_equal(decoded.micro, encoded.micro)
    gain_step, offset_step = coded[1].step, coded[2].step
    np.testing.assert_allclose(
        decoded.light(),
        [[1.0, 0.0], [1.0 + round(-80_000 / gain_step) * gain_step / 1e6, 2.0]],
        atol=offset_step / 2e6,
    )
    assert decoded.values(model.layout).shape == (2, len(model.layout))  # the light left out
    with_light = model.layout.with_light()
    values = decoded.values(with_light)
    assert values[:, -2:] + [1.0, 0.0] == pytest.approx(decoded.light())
    older = encoded.data[:9] + b"\x01" + encoded.data[10:]
    with pytest.raises(
        BitstreamError, match=r"parameter number 71 \(the light\) in a stream of version 1\.1"
    ):
        read_stream(older)
    without = write_stream(header(coded[:1], 2), micro[:, :1])
    assert read_stream(without.data).statistics.minor_version == 0
    np.testing.assert_array_equal(read_stream(without.data).light(), [[1.0, 0.0]] * 2)


def test_a_pose_beyond_its_range_travels_in_a_version_1_4_stream():
    """Head roll to 2.4 of its range (0.72 rad) and tz to 450 mm decode exactly in a 1.4
    stream; in a stream that claims 1.3 the same levels are damage (concealed), and a
    stream within the ranges stays at its older version."""
    coded = [
        CodedParameter(parameter_id("tz"), 40),
        CodedParameter(parameter_id("fap50"), 30),
        CodedParameter(parameter_id("fap3"), 20),
    ]
    micro = np.array([[0, 0, 0], [150_000_000, 900_000, 100_000], [450_000_000, 2_400_000, 0]])
    encoded = write_stream(header(coded, 3), micro)
    decoded = read_stream(encoded.data)
    assert decoded.statistics.minor_version == 4
    assert all(c.reaching for c in decoded.header.coded)
    np.testing.assert_array_equal(decoded.micro, encoded.micro)
    assert np.abs(decoded.micro - micro).max() <= max(c.step for c in coded) // 2
    older = read_stream(encoded.data[:9] + b"\x03" + encoded.data[10:])
    assert [d.reason for d in older.damage] == ["packet leaves the parameters' ranges"]
    np.testing.assert_array_equal(older.micro[2], older.micro[1])  # held
    within = write_stream(header(coded, 2), micro[:2])
    assert read_stream(within.data).statistics.minor_version == 0
    assert not any(c.reaching for c in read_stream(within.data).header.coded)
    # beyond the reach, the encoder clips to it
    clipped = write_stream(header(coded, 2), np.array([[0, 0, 0], [0, 3_500_000, 0]]))
    assert clipped.micro[1, 1] == pytest.approx(3_000_000, abs=coded[1].step)


def test_only_the_pose_passing_its_range_makes_a_stream_1_4():
    """A lid closed fully (FAP 19 at its limit, whose level rounds one past it) and a roll
    a half step short of its range's edge, on the quantiser's rounding (halves up), keep a
    stream at its older version; a 1.4 step beyond the range is read only from 1.4 on."""
    lid = CodedParameter(parameter_id("fap19"), 13)
    roll = CodedParameter(parameter_id("fap50"), 30)
    assert round(1_000_000 / lid.step) > lid.max_level
    edge = 1_000_000 // roll.step  # the roll's max_level without the reach
    half_past = -(edge * roll.step + roll.step // 2)  # rounds up, to -edge
    micro = np.array([[0, 0], [1_000_000, half_past]])
    within = read_stream(write_stream(header([lid, roll], 2), micro).data)
    assert within.statistics.minor_version == 0
    wide_step = CodedParameter(parameter_id("fap50"), 60)  # 2.1 ranges
    assert 1_000_000 < step_micro(60) <= 3_000_000
    data = write_stream(header([wide_step], 2), np.array([[0], [2_097_152]])).data
    assert read_stream(data).statistics.minor_version == 4
    with pytest.raises(BitstreamError, match="exceeds its limit"):
        read_stream(data[:9] + b"\x03" + data[10:])


def test_lit_moves_the_luma_by_the_gain_and_offset():
    from fapcodec.video.colour import lit, rgb_to_luma

    rgb = np.random.default_rng(3).integers(40, 200, (8, 8, 3)).astype(np.uint8)
    shown = lit(rgb, 0.9, 4.0)
    expected = 0.9 * rgb_to_luma(rgb) + 4.0
    assert np.abs(rgb_to_luma(shown) - expected).max() <= 0.6  # the RGB rounding
    assert lit(rgb, 1.0, 0.0) is rgb


def test_a_parameter_the_model_lacks_is_a_bitstream_error(model):
    coded = [CodedParameter(parameter_id("fap47"), 20)]  # tongue roll: not in the model
    decoded = read_stream(write_stream(header(coded, 1), np.zeros((1, 1), int)).data)
    with pytest.raises(BitstreamError, match="fap47"):
        decoded.values(model.layout)


def test_same_input_gives_the_same_bytes():
    assert small_stream(7).data == small_stream(7).data


# --- refresh packets and damage -----------------------------------------------------------


def corrupt_packet_data(data: bytes, byte: int, mask: int = 0x08) -> bytes:
    damaged = bytearray(data)
    damaged[packets_offset(data) + byte] ^= mask
    return bytes(damaged)


def test_damaged_packet_holds_the_last_good_values_until_the_next_refresh():
    stream = small_stream(11, frames=60, count=8, refresh=10)
    good = read_stream(stream.data)
    # a byte in the middle of the packet data: segment 2 or 3 of 6
    damaged = read_stream(corrupt_packet_data(stream.data, stream_packet_bytes(stream) // 2))
    assert len(damaged.damage) == 1
    hit = damaged.damage[0]
    segment_end = (hit.first // 10 + 1) * 10
    assert hit.last == segment_end - 1
    assert np.array_equal(damaged.micro[: hit.first], good.micro[: hit.first])
    assert np.all(damaged.micro[hit.first : segment_end] == good.micro[hit.first - 1])
    assert np.array_equal(damaged.micro[segment_end:], good.micro[segment_end:])  # recovered


def stream_packet_bytes(stream) -> int:
    return read_stream(stream.data).statistics.packet_bytes


def test_every_single_bit_flip_in_the_packets_is_caught():
    """Each flip is concealed within its segment; the other segments decode exactly."""
    stream = small_stream(12, frames=24, count=4, refresh=8)
    good = read_stream(stream.data)
    for bit in range(8 * good.statistics.packet_bytes):
        damaged = read_stream(corrupt_packet_data(stream.data, bit // 8, 0x80 >> bit % 8))
        assert len(damaged.damage) == 1, bit
        hit = damaged.damage[0]
        outside = np.ones(24, bool)
        outside[hit.first : hit.last + 1] = False
        assert np.array_equal(damaged.micro[outside], good.micro[outside]), bit


def test_damage_in_the_first_segment_holds_frame_zero():
    stream = small_stream(13, frames=20, count=5, refresh=10)
    damaged = read_stream(corrupt_packet_data(stream.data, 0, 0x80))
    assert damaged.damage[0].first >= 1
    hit = damaged.damage[0]
    assert np.all(damaged.micro[hit.first : 10] == damaged.micro[hit.first - 1])


# --- header and container checks ----------------------------------------------------------


@pytest.fixture(scope="module")
def stream_bytes() -> bytes:
    return small_stream(21).data


def test_wrong_signature(stream_bytes):
    with pytest.raises(BitstreamError, match="signature"):
        read_stream(b"GIF89a" + stream_bytes[6:])
    with pytest.raises(BitstreamError, match="too short"):
        read_stream(stream_bytes[:5])


def test_unknown_major_version(stream_bytes):
    with pytest.raises(BitstreamError, match=r"version 2\.0 is not supported"):
        read_stream(stream_bytes[:8] + b"\x02\x00" + stream_bytes[10:])


def test_newer_minor_version_is_read(stream_bytes):
    decoded = read_stream(stream_bytes[:8] + b"\x01\x07" + stream_bytes[10:])
    assert decoded.statistics.minor_version == 7


@pytest.mark.parametrize("keep", [10, 14, 30, 60, 100, -3])
def test_truncated_stream(stream_bytes, keep):
    with pytest.raises(BitstreamError, match="truncated"):
        read_stream(stream_bytes[:keep])


def test_flipped_header_bit_fails_the_crc(stream_bytes):
    damaged = bytearray(stream_bytes)
    damaged[30] ^= 0x01
    with pytest.raises(BitstreamError, match="header is damaged"):
        read_stream(bytes(damaged))


@pytest.mark.parametrize(
    ("offset", "value", "message"),
    [
        (0, 0, "picture size"),  # width 0
        (0, 9999, "picture size"),
        (2, 145, r"picture size 176x145 \(even"),
        (4, 0, "frame rate"),
        (4, 10**6, "frame rate"),
        (12, 0, "frame count"),
        (12, MAX_FRAMES + 1, "frame count"),
        (12, 10**5, "segments"),  # more segments than the header holds
    ],
)
def test_absurd_header_fields(stream_bytes, offset, value, message):
    width = 2 if offset < 4 else 4
    packed = value.to_bytes(width, "big")

    def edit(head: bytes) -> bytes:
        return head[:offset] + packed + head[offset + width :]

    with pytest.raises(BitstreamError, match=message) as refused:
        read_stream(with_head(stream_bytes, edit))
    assert message == "segments" or "the stream's header is malformed" in str(refused.value)


@pytest.mark.parametrize(
    ("field", "value", "what"),
    [
        ("camera", Camera.for_size(176, 145), "picture size 176x145"),
        ("fps", Fraction(300), "frame rate 300"),
        ("frame_count", 0, "frame count 0"),
        ("refresh_interval", 70000, "refresh interval 70000"),
        ("check_bits", 17, "17 check bits"),
        ("model_name", "x" * 256, "model name"),
    ],
)
def test_writer_and_reader_hold_the_header_to_the_same_limits(field, value, what):
    """The writer refuses what was asked for, naming it (the reader's side of the same limits:
    ``test_absurd_header_fields``)."""
    wanted = dataclasses.replace(header([], 1), **{field: value})
    with pytest.raises(InputError, match=f"^a stream cannot carry this {re.escape(what)}"):
        check_header(wanted)


def test_a_huge_frame_count_is_refused_before_anything_is_allocated(stream_bytes):
    def edit(head: bytes) -> bytes:  # a million frames, one refresh every 65535
        return head[:12] + (10**6).to_bytes(4, "big") + head[16:48] + b"\xff\xff" + head[50:]

    tracemalloc.start()
    try:
        with pytest.raises(BitstreamError, match="segment"):
            read_stream(with_head(stream_bytes, edit))
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 1 << 20


def test_absurd_parameter_count_and_steps(stream_bytes):
    head = split(stream_bytes)[0][1]
    count_at = 51 + 1 + len("test-model") + 32  # fixed fields, name length, name, fingerprint

    def set_byte(at, value):
        return lambda h: h[:at] + bytes([value]) + h[at + 1 :]

    assert head[count_at] == 6
    with pytest.raises(BitstreamError, match="coded parameters"):
        read_stream(with_head(stream_bytes, set_byte(count_at, 200)))
    with pytest.raises(BitstreamError, match="unknown parameter"):
        read_stream(with_head(stream_bytes, set_byte(count_at + 1, 99)))
    with pytest.raises(BitstreamError, match="exceeds its limit"):
        read_stream(with_head(stream_bytes, set_byte(count_at + 2, 127)))


def test_camera_must_be_sane(stream_bytes):
    def edit(head: bytes) -> bytes:
        return head[:16] + struct.pack(">d", float("nan")) + head[24:]

    with pytest.raises(BitstreamError, match="camera"):
        read_stream(with_head(stream_bytes, edit))


def test_chunk_rules(stream_bytes):
    head, packets = split(stream_bytes)
    with pytest.raises(BitstreamError, match="not 'HEAD'"):
        read_stream(join([(b"note", b"first"), head, packets]))
    with pytest.raises(BitstreamError, match="no packet data"):
        read_stream(join([head]))
    with pytest.raises(BitstreamError, match="two 'HEAD'"):
        read_stream(join([head, head, packets]))
    with pytest.raises(BitstreamError, match="critical chunk 'TXTR'"):
        read_stream(join([head, (b"TXTR", b"pixels"), packets]))
    with pytest.raises(BitstreamError, match="must be the last"):
        read_stream(stream_bytes + b"\x00" * 12)
    with pytest.raises(BitstreamError, match="chunk type"):
        read_stream(join([head, (b"tx\x00t", b""), packets]))
    decoded = read_stream(join([head, (b"note", b"made by a test"), packets]))
    assert decoded.statistics.skipped_chunks == ("note",)


def test_segment_table_must_match_the_packet_data(stream_bytes):
    head, (_, data) = split(stream_bytes)
    with pytest.raises(BitstreamError, match="longer than its segments"):
        read_stream(join([head, (b"PKTS", data + b"\x00")]))
    with pytest.raises(BitstreamError, match="shorter"):
        read_stream(join([head, (b"PKTS", data[:-1])]))


def test_model_fingerprint_must_match(model, stream_bytes):
    decoded = read_stream(stream_bytes)
    assert decoded.header.model_fingerprint == FINGERPRINT
    with pytest.raises(BitstreamError, match="coded with head model 'test-model'"):
        check_model(decoded.header, model)


def test_segment_crc_is_crc16_ccitt_false():
    assert segment_crc(b"123456789") == 0x29B1


# --- allocation ----------------------------------------------------------------------------


def test_allocation_meets_the_distortion_target_at_lower_rates_for_lower_quality(model):
    layout = model.layout
    rng = np.random.default_rng(5)
    values = layout.zeros(80)
    t = np.arange(80) / 12.5
    values[:, layout.fap_index(3)] = 0.3 * np.sin(2 * np.pi * 2.5 * t) ** 2
    values[:, layout.fap_index(49)] = 0.1 * np.sin(2 * np.pi * 0.2 * t)
    values[:, layout.index("tx")] = 5 * np.sin(2 * np.pi * 0.1 * t)
    values[:, layout.fap_index(31)] = 0.2 * (t > 3)
    values = np.round(values + rng.normal(0, 1e-4, values.shape) * (values != 0), 6)
    sensitivity = np.ones(len(layout)) * 10.0
    sensitivity[layout.fap_index(49)] = 30_000.0
    rates = []
    for quality in (35.0, 45.0, 55.0):
        coded = allocate(to_micro(values), layout, sensitivity, target_mse(quality), 25)
        encoded = write_stream(header(coded, 80), to_micro(values[:, cols(coded, layout)]))
        error = (encoded.values(layout) - values) ** 2 @ sensitivity
        assert error.mean() <= target_mse(quality)
        assert {c.spec.column for c in coded} <= {"fap3", "fap49", "tx", "fap31"}
        rates.append(len(encoded.data))
    assert rates[0] < rates[1] < rates[2]
    predictors = {c.spec.column: c.order for c in coded}
    assert predictors["fap49"] == PREDICT_LINEAR  # slow, smooth motion
    assert predictors["fap3"] == PREDICT_PREVIOUS  # speech rate: extrapolation overshoots


def cols(coded, layout):
    return [layout.index(c.spec.column) for c in coded]


def test_the_most_often_changing_parameters_are_scanned_first(model):
    layout = model.layout
    values = layout.zeros(20)
    values[10:, layout.fap_index(3)] = 0.5  # changes once
    values[:, layout.fap_index(4)] = 0.2 * (np.arange(20) % 2)  # changes every frame
    coded = allocate(to_micro(values), layout, np.full(len(layout), 100.0), target_mse(50), 25)
    assert [c.spec.column for c in coded] == ["fap4", "fap3"]


def test_invisible_and_still_parameters_are_not_coded(model):
    layout = model.layout
    values = layout.zeros(10)
    values[:, layout.fap_index(3)] = np.linspace(0, 0.5, 10)
    values[:, layout.fap_index(4)] = 0.3  # constant, but not zero: must be coded
    sensitivity = np.full(len(layout), 1000.0)
    sensitivity[layout.fap_index(3)] = 0.0  # moves, but changes no pixel
    coded = allocate(to_micro(values), layout, sensitivity, target_mse(50), 5)
    assert [c.spec.column for c in coded] == ["fap4"]


# --- statistics ----------------------------------------------------------------------------


@pytest.mark.parametrize("damaged", [False, True])
def test_statistics_account_for_every_payload_bit(damaged):
    data = small_stream(31, frames=50, count=10, refresh=10).data
    if damaged:
        data = corrupt_packet_data(data, 40)
    decoded = read_stream(data)
    assert bool(decoded.damage) == damaged
    stats = stream_statistics(decoded)
    assert sum(stats["bits"].values()) == stats["payload_bits"]
    assert min(stats["bits"].values()) >= 0
    assert stats["symbol_entropy_bits"] <= stats["huffman_bits"]
    assert stats["huffman_bits"] < stats["symbol_entropy_bits"] + stats["symbols"]
    assert stats["frames"] == 50 and stats["seconds"] == 4.0
    assert stats["payload_kbit_per_s"] < stats["total_kbit_per_s"]
    assert stats["bits_per_frame_max"] >= stats["bits_per_frame_mean"]


# --- no GL in the coding layer ------------------------------------------------------------


def test_parsing_a_stream_never_imports_gl(stream_bytes, tmp_path):
    path = tmp_path / "s.fapc"
    path.write_bytes(stream_bytes)
    script = (
        "import sys\n"
        "import fapcodec.coding, fapcodec.coding.allocation, fapcodec.coding.statistics\n"
        "from fapcodec.coding import read_stream_file\n"
        f"read_stream_file({str(path)!r})\n"
        "assert 'moderngl' not in sys.modules, 'moderngl imported'\n"
        "assert 'fapcodec.render.renderer' not in sys.modules\n"
        "assert 'fapcodec.render.context' not in sys.modules\n"
    )
    subprocess.run([sys.executable, "-c", script], check=True)


# --- conformance --------------------------------------------------------------------------


def conformance_streams() -> list[Path]:
    return sorted(BITSTREAMS.glob("*.fapc"))


def test_there_are_conformance_streams():
    assert len(conformance_streams()) >= 2


@pytest.mark.parametrize("stream_path", conformance_streams(), ids=lambda p: p.name)
def test_conformance_stream_decodes_bit_for_bit(model, stream_path):
    sums = dict(
        reversed(line.split(maxsplit=1))
        for line in (BITSTREAMS / "SHA256SUMS").read_text().splitlines()
    )
    expected = stream_path.with_suffix(".csv")
    assert hashlib.sha256(stream_path.read_bytes()).hexdigest() == sums[stream_path.name]
    assert hashlib.sha256(expected.read_bytes()).hexdigest() == sums[expected.name]
    decoded = read_stream(stream_path.read_bytes())
    check_model(decoded.header, model)
    shown = model.layout.with_light(decoded.codes_light)
    assert parameter_csv_text(shown, decoded.values(shown)) == expected.read_text()


def test_info_tells_the_light_a_stream_shows_its_frames_under():
    lit = stream_statistics(read_stream((BITSTREAMS / "talking-lit.fapc").read_bytes()))
    assert lit["version"] == "1.2"
    gain, offset = lit["light"]["gain"], lit["light"]["offset"]
    # the conformance stream fades to a gain of 0.85 and an offset of 3 levels, and back
    assert gain[0] == pytest.approx(0.85, abs=0.01) and gain[1] == 1.0
    assert offset[0] == 0.0 and offset[1] == pytest.approx(3.0, abs=1.3)  # a 2.5-level step
    units = {c["parameter"]: c["unit"] for c in lit["coded_parameters"]}
    assert (units["light_gain"], units["light_offset"], units["tx"]) == ("relative", "level", "mm")
    assert units["fap3"] == "range"
    plain = stream_statistics(read_stream((BITSTREAMS / "talking.fapc").read_bytes()))
    assert plain["light"] is None


def test_the_turning_stream_carries_a_pose_beyond_the_ranges(model):
    turning = read_stream((BITSTREAMS / "turning.fapc").read_bytes())
    assert stream_statistics(turning)["version"] == "1.4"
    values = turning.values(model.layout)
    assert values[-1, model.layout.fap_index(50)] == pytest.approx(2.0, abs=0.01)
    assert values[-1, model.layout.index("tz")] == pytest.approx(350.0, abs=1.0)


def test_the_sensitivity_skips_only_what_no_step_can_err_on(gl_checked, model):
    """Parameters whose coded values stay 0 are not probed: their sensitivity is 0, the
    others' are what probing every parameter gives, and the stream is the same."""
    from fapcodec.pipeline.encoder import encode_parameters
    from fapcodec.pipeline.sensitivity import image_sensitivity

    scene = Scene(model, Camera.for_size(176, 144))
    layout = model.layout
    values = np.zeros((4, len(layout)))
    values[:, layout.fap_index(3)] = [0.0, 0.1, 0.25, 0.2]
    values[:, layout.fap_index(48)] = [0.0, 0.05, 0.1, 0.12]
    moving = np.any(values != 0, axis=0)
    everything = image_sensitivity(scene, values)
    probed = image_sensitivity(scene, values, wanted=moving)
    assert np.array_equal(probed[moving], everything[moving])
    assert np.all(everything[moving] > 0) and not probed[~moving].any()
    measured = encode_parameters(scene, values, Fraction(25, 2))
    given_all = encode_parameters(scene, values, Fraction(25, 2), sensitivity=everything)
    assert measured.data == given_all.data


def test_the_allocations_entropy_is_each_columns_own_to_the_bit():
    from fapcodec.coding.allocation import _entropy_bits

    def column_by_column(symbols):
        bits = np.zeros(symbols.shape[1])
        for k in range(symbols.shape[1] if len(symbols) else 0):
            _, counts = np.unique(symbols[:, k], return_counts=True)
            bits[k] = -np.sum(counts * np.log2(counts / counts.sum()))
        return bits

    rng = np.random.default_rng(5)
    for frames, columns, spread in ((39, 30, 3.0), (1, 5, 2.0), (0, 4, 1.0), (500, 40, 50.0)):
        symbols = np.rint(rng.laplace(0.0, spread, (frames, columns))).astype(np.int64)
        symbols[:, 0] = 0  # a column of one symbol: no bits
        assert np.array_equal(_entropy_bits(symbols), column_by_column(symbols))
        assert frames == 0 or _entropy_bits(symbols)[0] == 0.0


def test_allocation_codes_a_fap_and_its_mirror_together(model):
    """A blink whose right lid shows less than the left: chosen apart, the left lid alone
    would be coded (a wink); chosen together, both are, at one step."""
    from fapcodec.coding import allocation

    layout = model.layout
    t = np.arange(50) / 12.5
    values = layout.zeros(50)
    blink = 0.8 * np.exp(-(((t - 2.0) / 0.15) ** 2))
    values[:, layout.fap_index(19)] = blink
    values[:, layout.fap_index(20)] = 0.9 * blink
    values[:, layout.fap_index(3)] = 0.2 * np.sin(2 * np.pi * 1.5 * t) ** 2
    sensitivity = np.ones(len(layout)) * 5000.0
    sensitivity[layout.fap_index(20)] = 50.0  # the right lid barely shows
    micro = to_micro(np.round(values, 6))
    mse = target_mse(40.0)
    coded = {c.spec.column: c.step for c in allocate(micro, layout, sensitivity, mse, 25)}
    assert "fap19" in coded and coded.get("fap20") == coded["fap19"]
    # the same allocation with the sides apart leaves the right lid out
    alone = [(k,) for k in range(len(layout))]
    original = allocation._mirror_groups
    try:
        allocation._mirror_groups = lambda *_args: alone
        apart = {c.spec.column for c in allocate(micro, layout, sensitivity, mse, 25)}
    finally:
        allocation._mirror_groups = original
    assert "fap19" in apart and "fap20" not in apart
