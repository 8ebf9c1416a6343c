"""The FAP table, the parameter layout and the parameter CSV."""

from __future__ import annotations

import re

import numpy as np
import pytest

from fapcodec.errors import InputError
from fapcodec.params import (
    DIRECTION_VECTORS,
    FAPS,
    HEAD_ROTATION_FAPS,
    PARAMETER_TABLE,
    TRANSLATIONS,
    ParameterLayout,
    read_parameter_csv,
    round_for_csv,
    write_parameter_csv,
)


@pytest.fixture(scope="module")
def layout(model):
    return model.layout


# --- the table ---------------------------------------------------------------------------


def test_fap_table_has_68_faps_and_three_translations():
    assert sorted(FAPS) == list(range(1, 69))
    assert [p.name for p in TRANSLATIONS] == ["tx", "ty", "tz"]
    assert len(PARAMETER_TABLE) == 71
    assert all(p.fap is None for p in PARAMETER_TABLE[:3])
    assert [p.fap for p in PARAMETER_TABLE[3:]] == list(range(1, 69))
    assert len({p.name for p in PARAMETER_TABLE}) == 71


def test_fap_specs_are_consistent():
    for number, spec in FAPS.items():
        assert spec.fap == number
        assert spec.column == f"fap{number}"
        assert spec.range > 0 and spec.step >= 1
        if number > 2:
            assert spec.unit in {"MNS", "MW", "ENS", "ES", "IRISD", "AU"}
    for spec in TRANSLATIONS:
        assert spec.unit == "mm" and spec.column == spec.name
    for f in HEAD_ROTATION_FAPS:
        assert FAPS[f].unit == "AU"
    assert FAPS[3].name == "open_jaw" and FAPS[3].direction == "down"
    assert FAPS[48].name == "head_pitch"
    assert FAPS[49].name == "head_yaw"
    assert FAPS[50].name == "head_roll"


def test_only_the_head_pose_reaches_beyond_its_range():
    """The reach (stream version 1.4) is the pose's: 0.9 rad of turn, 500 mm in depth; an
    expression stays within the range that keeps the mesh unfolded."""
    for spec in PARAMETER_TABLE:
        pose = spec.fap is None or spec.fap in HEAD_ROTATION_FAPS
        assert (spec.reach > 1.0) == pose, spec.name
        assert spec.limit == spec.reach * (spec.range if spec.fap is None else 1.0)
    assert FAPS[50].limit * FAPS[50].range * 1e-5 == pytest.approx(0.9)  # AU: 1e-5 rad
    assert TRANSLATIONS[2].limit == 500.0


def test_csv_reads_a_pose_within_its_reach(tmp_path, layout):
    path = tmp_path / "turned.csv"
    path.write_text("frame,tz,fap50\n0,0,0\n1,480.5,-2.9\n")
    values = read_parameter_csv(path, layout)
    assert values[1, layout.index("tz")] == 480.5
    assert values[1, layout.fap_index(50)] == -2.9


def test_direction_vectors_are_the_model_axes():
    for vector in DIRECTION_VECTORS.values():
        assert np.linalg.norm(vector) == pytest.approx(1.0)
    assert DIRECTION_VECTORS["left"] == (1.0, 0.0, 0.0)
    assert DIRECTION_VECTORS["up"] == (0.0, 1.0, 0.0)
    assert DIRECTION_VECTORS["forward"] == (0.0, 0.0, 1.0)
    assert np.array_equal(-np.array(DIRECTION_VECTORS["left"]), DIRECTION_VECTORS["right"])
    assert np.array_equal(-np.array(DIRECTION_VECTORS["up"]), DIRECTION_VECTORS["down"])


# --- the layout --------------------------------------------------------------------------


def test_layout_columns_order():
    layout = ParameterLayout([50, 3, 19, 48])
    assert layout.columns == ("tx", "ty", "tz", "fap3", "fap19", "fap48", "fap50")
    assert layout.faps == (3, 19, 48, 50)
    assert len(layout) == 7
    assert layout.index("tz") == 2
    assert layout.fap_index(19) == 4
    np.testing.assert_array_equal(layout.ranges, [100, 100, 200, 1024, 1024, 30000, 30000])
    assert layout.zeros().shape == (7,) and layout.zeros(4).shape == (4, 7)


def test_model_layout_starts_with_translations_then_ascending_faps(layout):
    assert layout.columns[:3] == ("tx", "ty", "tz")
    numbers = [int(c[3:]) for c in layout.columns[3:]]
    assert all(c.startswith("fap") for c in layout.columns[3:])
    assert numbers == sorted(numbers) and len(set(numbers)) == len(numbers)


def test_layout_refuses_unknown_faps():
    with pytest.raises(ValueError, match="69"):
        ParameterLayout([3, 69])


def test_to_fap_units_scales_faps_only():
    layout = ParameterLayout([3, 48])
    values = np.array([[1.5, -2.0, 3.0, 0.5, -0.25]])
    units = layout.to_fap_units(values)
    np.testing.assert_array_equal(units, [[1.5, -2.0, 3.0, 512.0, -7500.0]])
    assert values[0, 3] == 0.5  # not modified in place


# --- the CSV -----------------------------------------------------------------------------


def random_values(layout, frames: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    values = rng.uniform(-1.0, 1.0, (frames, len(layout)))
    values[:, :3] *= 50.0  # translations in mm
    return values


def test_csv_round_trip_is_exact_after_rounding(tmp_path, layout):
    values = random_values(layout, 7)
    path = tmp_path / "p.csv"
    write_parameter_csv(path, layout, values)
    back = read_parameter_csv(path, layout)
    assert back.shape == values.shape
    np.testing.assert_array_equal(back, round_for_csv(values))
    np.testing.assert_allclose(back, values, atol=5e-7)
    # a second round trip changes nothing
    write_parameter_csv(tmp_path / "q.csv", layout, back)
    assert (tmp_path / "q.csv").read_text() == path.read_text()


def test_csv_layout_on_disk(tmp_path, layout):
    path = tmp_path / "p.csv"
    write_parameter_csv(path, layout, layout.zeros(3))
    lines = path.read_text().splitlines()
    assert lines[0] == ",".join(("frame", *layout.columns))
    assert [line.split(",")[0] for line in lines[1:]] == ["0", "1", "2"]
    assert len(lines) == 4
    assert not list(tmp_path.glob(".*"))  # no temporary left behind


def test_csv_single_frame_vector(tmp_path, layout):
    values = random_values(layout, 1)[0]
    write_parameter_csv(tmp_path / "p.csv", layout, values)
    back = read_parameter_csv(tmp_path / "p.csv", layout)
    np.testing.assert_array_equal(back, round_for_csv(values)[None])


def test_csv_subset_of_columns(tmp_path, layout):
    path = tmp_path / "p.csv"
    path.write_text("frame,fap19,tx\n0,0.5,12.25\n1,-0.25,0\n\n")
    back = read_parameter_csv(path, layout)
    expected = layout.zeros(2)
    expected[0, layout.index("fap19")] = 0.5
    expected[0, layout.index("tx")] = 12.25
    expected[1, layout.index("fap19")] = -0.25
    np.testing.assert_array_equal(back, expected)


def test_csv_whitespace_around_cells(tmp_path, layout):
    path = tmp_path / "p.csv"
    path.write_text("frame, fap3\n0, 0.5\n1 ,-0.5\n")
    back = read_parameter_csv(path, layout)
    assert back[:, layout.index("fap3")].tolist() == [0.5, -0.5]


BAD_CSV = {
    "unknown column": ("frame,fap3,fap999\n0,0,0\n", 1, "fap999"),
    "fap outside range": ("frame,fap3\n0,0.5\n1,1.5\n", 3, "outside"),
    "fap below range": ("frame,fap3\n0,-1.0001\n", 2, "outside"),
    "translation outside reach": ("frame,tz\n0,500.5\n", 2, "outside"),
    "head roll outside reach": ("frame,fap50\n0,2.5\n1,-3.01\n", 3, "outside"),
    "not a number": ("frame,fap3\n0,0.1\n1,abc\n", 3, "not a number"),
    "nan": ("frame,fap3\n0,nan\n", 2, "finite"),
    "infinity": ("frame,tx\n0,0\n1,inf\n", 3, "finite"),
    "missing frame": ("frame,fap3\n0,0\n1,0\n3,0\n", 4, "frame 3"),
    "frames start at 1": ("frame,fap3\n1,0\n", 2, "frame 1"),
    "header without frame": ("fap3,frame\n0,0\n", 1, "frame"),
    "duplicate column": ("frame,fap3,fap4,fap3\n0,0,0,0\n", 1, "fap3"),
    "too few fields": ("frame,fap3,fap4\n0,0,0\n1,0\n", 3, "fields"),
    "too many fields": ("frame,fap3\n0,0,0\n", 2, "fields"),
    "bad frame number": ("frame,fap3\nzero,0\n", 2, "not a number"),
}


@pytest.mark.parametrize("case", sorted(BAD_CSV))
def test_csv_errors_name_the_line(tmp_path, layout, case):
    text, line, words = BAD_CSV[case]
    path = tmp_path / "bad.csv"
    path.write_text(text)
    with pytest.raises(InputError) as info:
        read_parameter_csv(path, layout)
    message = str(info.value)
    assert "\n" not in message
    assert re.search(rf":{line}:", message), message
    assert words in message
    assert str(path) in message


@pytest.mark.parametrize("text", ["", "\n", " , \n"])
def test_empty_csv_is_refused(tmp_path, layout, text):
    path = tmp_path / "empty.csv"
    path.write_text(text)
    with pytest.raises(InputError, match="empty"):
        read_parameter_csv(path, layout)


def test_header_only_csv_is_refused(tmp_path, layout):
    path = tmp_path / "header.csv"
    path.write_text("frame,fap3\n")
    with pytest.raises(InputError, match="no frames"):
        read_parameter_csv(path, layout)


def test_unreadable_csv_is_an_input_error(tmp_path, layout):
    with pytest.raises(InputError, match="cannot read"):
        read_parameter_csv(tmp_path / "missing.csv", layout)
    binary = tmp_path / "binary.csv"
    binary.write_bytes(b"\xff\xfe\x00garbage")
    with pytest.raises(InputError):
        read_parameter_csv(binary, layout)


def test_write_into_missing_directory_is_an_input_error(tmp_path, layout):
    with pytest.raises(InputError, match="does not exist"):
        write_parameter_csv(tmp_path / "nope" / "p.csv", layout, layout.zeros(1))
