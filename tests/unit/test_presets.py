"""Analysis presets: named transforms of the analysis settings, and the ``encr`` chunk
that names the one a stream was made with (docs/FORMAT.md)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from stream_helpers import join, small_stream, split

from fapcodec.analysis.presets import (
    DEFAULT_PRESET,
    PRESET_NAMES,
    PRESETS,
    check_preset,
    preset_settings,
)
from fapcodec.analysis.settings import REAL_VIDEO_SETTINGS, AnalysisSettings
from fapcodec.coding import read_stream, write_stream
from fapcodec.coding.preset_chunk import pack_preset
from fapcodec.coding.statistics import stream_statistics
from fapcodec.errors import InputError
from fapcodec.reporting import summary_lines

FIELDS = {f.name for f in dataclasses.fields(AnalysisSettings)}


@pytest.mark.parametrize("base", [AnalysisSettings(), REAL_VIDEO_SETTINGS])
@pytest.mark.parametrize("name", PRESET_NAMES)
def test_a_preset_changes_the_settings_its_table_names_and_no_other(base, name):
    changed = preset_settings(base, name)
    for field in FIELDS:
        expected = PRESETS[name].get(field, getattr(base, field))
        assert getattr(changed, field) == expected, field


def test_precise_is_the_analysis_as_it_was_and_the_others_are_faster_settings():
    assert preset_settings(AnalysisSettings(), "precise") == AnalysisSettings()
    assert DEFAULT_PRESET in PRESETS and set(PRESET_NAMES) == {"fast", "medium", "precise"}
    for name in ("fast", "medium"):
        assert set(PRESETS[name]) <= FIELDS
        fewer = preset_settings(AnalysisSettings(), name)
        assert fewer.max_iterations < AnalysisSettings().max_iterations
    fast, medium = (preset_settings(AnalysisSettings(), n) for n in ("fast", "medium"))
    assert fast.max_iterations <= medium.max_iterations


def test_an_unknown_preset_is_a_one_line_input_error():
    with pytest.raises(InputError) as error:
        check_preset("ultrafast")
    message = str(error.value)
    assert "ultrafast" in message and "precise" in message and "\n" not in message
    with pytest.raises(InputError):
        preset_settings(AnalysisSettings(), "Fast")


def _with_encr(data: bytes, body: bytes, copies: int = 1) -> bytes:
    """``data`` with ``copies`` encr chunks holding ``body`` before PKTS."""
    *front, packets = split(data)
    return join([*front, *[(b"encr", body)] * copies, packets], (data[8], data[9]))


def test_the_stream_names_its_preset_and_reads_back_the_same():
    plain = small_stream()
    named = write_stream(plain.header, plain.micro, preset="fast")
    assert named.preset == "fast" and named.data != plain.data
    decoded = read_stream(named.data)
    assert decoded.preset == "fast" and decoded.preset_chunk == "present"
    assert np.array_equal(decoded.micro, plain.micro)
    assert decoded.statistics.skipped_chunks == ()
    stats = stream_statistics(decoded)
    assert stats["preset"] == "fast"
    assert any(line.split() == ["preset", "fast"] for line in summary_lines("x", stats))


def test_a_stream_without_the_chunk_decodes_and_names_no_preset():
    plain = small_stream()
    decoded = read_stream(plain.data)
    assert decoded.preset is None and decoded.preset_chunk == "absent"
    lines = summary_lines("x", stream_statistics(decoded))
    assert any("preset" in line and "unknown" in line for line in lines)


@pytest.mark.parametrize(
    "body, copies",
    [
        (b"\x02\x04fast", 1),  # another version
        (b"\x01\x05fast", 1),  # length and data disagree
        (b"\x01\x04Fast", 1),  # not lower-case letters
        (b"\x01\x00", 1),  # empty name
        (b"\x01\x04fastx", 1),  # bytes after the name
        (pack_preset("fast"), 2),  # more than once
        (None, 1),  # the CRC-32 fails
    ],
)
def test_a_damaged_chunk_is_ignored_and_the_stream_still_decodes(body, copies):
    plain = small_stream()
    if body is None:
        damaged = _with_encr(plain.data, pack_preset("fast"))
        damaged = damaged.replace(b"\x04fast", b"\x04fash")  # after its CRC was computed
    else:
        damaged = _with_encr(plain.data, body, copies)
    assert damaged != plain.data
    decoded = read_stream(damaged)
    assert decoded.preset is None and decoded.preset_chunk == "damaged"
    assert np.array_equal(decoded.micro, read_stream(plain.data).micro)
    lines = summary_lines("x", stream_statistics(decoded))
    assert any("preset" in line and "damaged" in line for line in lines)


@pytest.mark.parametrize("name", ["", "Fast", "fast1", "a" * 17])
def test_only_lower_case_names_are_written(name):
    with pytest.raises(ValueError):
        pack_preset(name)
