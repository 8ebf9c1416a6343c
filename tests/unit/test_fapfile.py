"""MPEG-4 .fap files: the integer units, files as the players write them, every malformed
line, ``export-fap`` and the .fap import of ``synth`` and ``analyze``."""

from __future__ import annotations

import warnings
from fractions import Fraction

import numpy as np
import pytest
from cli_assertions import assert_ok, assert_user_error, run

from fapcodec.errors import InputError
from fapcodec.fapfile import (
    FAP_COUNT,
    FapFileWarning,
    fap_sequence,
    fap_text,
    parse_fap_text,
    read_fap_file,
    read_parameter_sequence,
    write_fap_file,
)
from fapcodec.model import Deformer
from fapcodec.params import FAPS, read_parameter_csv, write_parameter_csv
from fapcodec.synthesis import talking
from fapcodec.video import Y4MWriter, open_video

SIZE = (64, 48)


def mask_line(*faps, fields=FAP_COUNT):
    """A mask with the given FAPs on (``fields=69`` adds the trailing 0 some writers emit)."""
    return " ".join("1" if f in faps else "0" for f in range(1, fields + 1))


def random_values(layout, frames, seed=7):
    """Every implemented FAP over its whole range, translation too."""
    rng = np.random.default_rng(seed)
    values = rng.uniform(-1.0, 1.0, (frames, len(layout)))
    values[:, :3] = rng.uniform(-20.0, 20.0, (frames, 3))
    return np.round(values, 6)


def parameters_from_text(model, directory, text):
    path = directory / "script.fap"
    path.write_text(text)
    return read_parameter_sequence(path, model.layout)


def fap_units(layout, values, fap):
    return values[:, layout.fap_index(fap)] * FAPS[fap].range


# --- units and round trip ------------------------------------------------------------------


def test_round_trip_csv_fap_csv_within_one_fapu(model, tmp_path):
    layout = model.layout
    values = random_values(layout, 40)
    csv_path, fap_path, back_path = tmp_path / "in.csv", tmp_path / "x.fap", tmp_path / "back.csv"
    write_parameter_csv(csv_path, layout, values)
    assert_ok(run("export-fap", csv_path, "-o", fap_path))
    write_parameter_csv(back_path, layout, read_parameter_sequence(fap_path, layout))
    back = read_parameter_csv(back_path, layout)
    errors = {
        f: np.abs(fap_units(layout, back, f) - fap_units(layout, values, f)).max()
        for f in layout.faps
    }
    # half a unit from rounding to integers, plus the CSV's 1e-6 of the range
    too_far = {f: e for f, e in errors.items() if e > 0.5 + 1e-6 * FAPS[f].range}
    assert not too_far
    worst = max(errors.values())
    assert worst < 1.0
    assert worst > 0.4  # 40 random frames do get close to half a unit: the values were rounded
    assert not back[:, :3].any()  # head translation is no FAP


def test_file_values_are_integers_in_the_models_fapus(model, tmp_path):
    """A value of u units moves the FAP's feature point u FAPUs of this model (MODEL.md)."""
    feature_points = {4: "2.2", 6: "2.4", 31: "4.1", 61: "9.1"}  # lip, corner, brow, nose
    units = 40
    path = tmp_path / "one.fap"
    deformer = Deformer(model)
    neutral = model.neutral_vertices
    for fap, point in feature_points.items():
        path.write_text(f"2.1 one 25 1\n{mask_line(fap)}\n0 {units}\n")
        (params,) = read_parameter_sequence(path, model.layout)
        moved = deformer.vertices(params)[model.feature_points[point]]
        direction = {"down": (0, -1, 0), "left": (1, 0, 0), "up": (0, 1, 0)}[FAPS[fap].direction]
        distance = (moved - neutral[model.feature_points[point]]) @ np.array(direction)
        assert distance == pytest.approx(units * model.fapus[FAPS[fap].unit], rel=0.05), fap


def test_written_file_layout(model, tmp_path):
    layout = model.layout
    values = random_values(layout, 3)
    path = tmp_path / "w.fap"
    write_fap_file(path, fap_sequence(layout, values, "smile", Fraction(30000, 1001)))
    lines = path.read_text().splitlines()
    assert lines[0].split()[0] == "2.1" and lines[0].split()[1:] == ["smile", "29.97002997", "3"]
    assert len(lines) == 1 + 2 * 3
    implemented = set(layout.faps)
    for k in range(3):
        mask = lines[1 + 2 * k].split()
        assert len(mask) == FAP_COUNT
        assert {f for f in range(1, 69) if mask[f - 1] == "1"} == implemented
        fields = [int(v) for v in lines[2 + 2 * k].split()]
        assert fields[0] == k
        expected = [round(values[k, layout.fap_index(f)] * FAPS[f].range) for f in layout.faps]
        assert np.abs(np.array(fields[1:]) - expected).max() == 0
    assert read_fap_file(path).fps == Fraction(30000, 1001)


def test_text_written_back_reads_the_same(model):
    sequence = parse_fap_text(GRETA_STYLE, "greta.fap")
    again = parse_fap_text(fap_text(sequence), "again.fap")
    np.testing.assert_array_equal(again.values, sequence.values)
    np.testing.assert_array_equal(again.masks, sequence.masks)
    assert again.high_level == sequence.high_level
    assert (again.name, again.fps) == (sequence.name, sequence.fps)


# --- files as the players write them ---------------------------------------------------------

# Xface's writer: its own name in the header, a FAP's mask on only where its value is not 0.
XFACE_STYLE = f"""2.1 Xface::FapFile 25 3
{mask_line(3, 19, 20)}
0 200 500 500
{mask_line(3, 49)}
1 400 -1500
{mask_line()}
2
"""

# Greta-style: comments, blank lines, the 69-field mask quirk, visemes and expressions.
GRETA_STYLE = f"""# FAP file exported by a Greta-like tool
# fields: mask of 68 FAPs, then frame number and values

2.1 greeting 12.5 3
# frame 0: viseme 3/5 blend 40, expression joy at 30, jaw open
{mask_line(1, 2, 3, fields=69)}
0 3 5 40 0 1 30 0 0 1 0 100
{mask_line(1, 31, 32, fields=69)}
1 4 6 20 1 150 -150   # a trailing comment
{mask_line(fields=69)}
2
"""


def test_xface_style_file(model, tmp_path):
    sequence = parse_fap_text(XFACE_STYLE, "x.fap")
    assert (sequence.name, sequence.fps, len(sequence)) == ("Xface::FapFile", 25, 3)
    assert sequence.lines == (3, 5, 7)
    values = parameters_from_text(model, tmp_path, XFACE_STYLE)
    layout = model.layout
    # masked-off FAPs hold the previous frame's value
    np.testing.assert_allclose(fap_units(layout, values, 3), [200, 400, 400])
    np.testing.assert_allclose(fap_units(layout, values, 19), [500, 500, 500])
    np.testing.assert_allclose(fap_units(layout, values, 49), [0, -1500, -1500])
    untouched = [f for f in layout.faps if f not in (3, 19, 20, 49)]
    assert not values[:, [layout.fap_index(f) for f in untouched]].any()


def test_greta_style_file_with_69_mask_fields_visemes_and_expressions(model, tmp_path):
    sequence = parse_fap_text(GRETA_STYLE, "g.fap")
    assert (sequence.name, sequence.fps, len(sequence)) == ("greeting", Fraction(25, 2), 3)
    assert sequence.high_level == (
        {1: (3, 5, 40, 0), 2: (1, 30, 0, 0, 1, 0)},
        {1: (4, 6, 20, 1)},
        {},
    )
    assert sequence.lines == (7, 9, 11)
    with pytest.warns(FapFileWarning) as caught:
        values = parameters_from_text(model, tmp_path, GRETA_STYLE)
    assert len(caught) == 1  # one warning for the file, not one per frame or per FAP
    message = str(caught[0].message)
    assert "1 (viseme)" in message and "2 (expression)" in message
    layout = model.layout
    np.testing.assert_allclose(fap_units(layout, values, 3), [100, 100, 100])
    np.testing.assert_allclose(fap_units(layout, values, 31), [0, 150, 150])
    np.testing.assert_allclose(fap_units(layout, values, 32), [0, -150, -150])


def test_unimplemented_low_level_faps_are_ignored_with_one_warning(model, tmp_path):
    text = f"2.1 t 25 2\n{mask_line(44, 65)}\n0 30 10\n{mask_line(44)}\n1 60\n"
    with pytest.warns(FapFileWarning) as caught:
        values = parameters_from_text(model, tmp_path, text)
    assert len(caught) == 1
    assert "44 (raise_tongue_tip)" in str(caught[0].message)
    assert "65 (raise_l_ear)" in str(caught[0].message)
    assert not values.any()


def test_no_warning_for_a_file_the_model_can_show(model, tmp_path):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        parameters_from_text(model, tmp_path, XFACE_STYLE)


# --- malformed files: one error naming the line -------------------------------------------

GOOD_MASK = mask_line(3, 19)
MALFORMED = {
    "empty": ("# only a comment\n", "empty"),
    "short header": ("2.1 anger 25\n", ":1:"),
    "version": ("v2 anger 25 1\n", ":1:"),
    "fps": ("2.1 anger fast 1\n", ":1:"),
    "zero fps": ("2.1 anger 0 1\n", ":1:"),
    "frame count": ("2.1 anger 25 1.5\n", ":1:"),
    "mask fields": (f"2.1 a 25 1\n{GOOD_MASK} 0 0\n0 1 2\n", ":2:"),
    "FAP 69": (f"2.1 a 25 1\n{GOOD_MASK} 1\n0 1 2\n", ":2:"),
    "mask value": (f"2.1 a 25 1\n{GOOD_MASK.replace('1', '2', 1)}\n0 1 2\n", ":2:"),
    "missing value line": (f"2.1 a 25 2\n{GOOD_MASK}\n0 1 2\n{GOOD_MASK}\n", ":4:"),
    "too few values": (f"2.1 a 25 1\n# c\n{GOOD_MASK}\n0 1\n", ":4:"),
    "too many values": (f"2.1 a 25 1\n{GOOD_MASK}\n0 1 2 3\n", ":3:"),
    "viseme tokens": (f"2.1 a 25 1\n{mask_line(1)}\n0 3 5 40\n", ":3:"),
    "expression tokens": (f"2.1 a 25 1\n{mask_line(2)}\n0 1 30 0 0 1\n", ":3:"),
    "non-integer": (f"2.1 a 25 1\n{GOOD_MASK}\n0 1.5 2\n", ":3:"),
    "word": (f"2.1 a 25 1\n{GOOD_MASK}\n0 1 oops\n", ":3:"),
    "frame number": (f"2.1 a 25 2\n{GOOD_MASK}\n0 1 2\n{GOOD_MASK}\n2 1 2\n", ":5:"),
    "more frames": (f"2.1 a 25 1\n{GOOD_MASK}\n0 1 2\n{GOOD_MASK}\n1 1 2\n", ":4:"),
    "fewer frames": (f"2.1 a 25 3\n{GOOD_MASK}\n0 1 2\n", "line 1"),
    "out of range": (f"2.1 a 25 2\n{GOOD_MASK}\n0 1 2\n{GOOD_MASK}\n1 1025 0\n", ":5:"),
}


def test_the_head_turns_within_its_reach_and_not_beyond(model, tmp_path):
    """Head roll (FAP 50) up to three ranges, 90000 AU (0.9 rad), as in a CSV; beyond it
    an error naming the line and the limit."""
    roll = mask_line(50)
    values = parameters_from_text(model, tmp_path, f"2.1 a 25 1\n{roll}\n0 -90000\n")
    assert values[0, model.layout.fap_index(50)] == -3.0
    with pytest.raises(InputError, match=r"script\.fap:3: .*limit -90000\.\.90000"):
        parameters_from_text(model, tmp_path, f"2.1 a 25 1\n{roll}\n0 90001\n")


@pytest.mark.parametrize("case", sorted(MALFORMED))
def test_malformed_file_names_the_line(model, tmp_path, case):
    text, where = MALFORMED[case]
    with pytest.raises(InputError) as caught:
        parameters_from_text(model, tmp_path, text)
    message = str(caught.value)
    assert "script.fap" in message and where in message, message
    assert "\n" not in message


# --- the commands ------------------------------------------------------------------------------


def test_export_fap_from_csv_with_name_and_fps(model, tmp_path):
    csv_path, out = tmp_path / "in.csv", tmp_path / "out.fap"
    values = talking(model.layout, 5, 25)
    write_parameter_csv(csv_path, model.layout, values)
    result = run("export-fap", csv_path, "-o", out, "--fps", "25", "--name", "speech")
    assert_ok(result)
    assert "head translation" in result.output  # talking moves the head: say it was left out
    assert out.read_text().splitlines()[0] == "2.1 speech 25 5"
    sequence = read_fap_file(out)
    assert not sequence.masks[:, [0, 1, 26, 27, 28, 29, 42, 43, 44, 45, 46, 64, 65, 66, 67]].any()


def test_export_fap_refuses_bad_input(model, tmp_path):
    csv_path = tmp_path / "in.csv"
    write_parameter_csv(csv_path, model.layout, talking(model.layout, 2, 12.5))
    stream = tmp_path / "in.fapc"
    stream.write_bytes(b"not a stream")
    other = tmp_path / "in.txt"
    other.write_text("frame\n0\n")
    assert_user_error(run("export-fap", csv_path, "-o", csv_path), "also an input")
    assert_user_error(run("export-fap", other, "-o", tmp_path / "o.fap"), ".fapc")
    assert_user_error(run("export-fap", stream, "--fps", "25", "-o", tmp_path / "o.fap"), "--fps")
    assert_user_error(run("export-fap", stream, "-o", tmp_path / "o.fap"), "in.fapc")
    assert_user_error(run("export-fap", csv_path, "--name", "two words", "-o", tmp_path / "o.fap"))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["in.csv", "in.fapc", "in.txt"]
    assert "Head translation" in run("export-fap", "--help").output


def test_synth_refuses_a_malformed_fap_script(tmp_path):
    script = tmp_path / "bad.fap"
    script.write_text(f"2.1 a 25 1\n{mask_line(3)}\n0 x\n")
    line = assert_user_error(run("synth", "--script", script, "-o", tmp_path / "o.y4m"))
    assert "bad.fap:3:" in line
    assert_user_error(run("synth", "--script", script, "-o", script), "also an input")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.fap"]


def test_analyze_init_from_a_fap_file(tmp_path):
    video = tmp_path / "clip.y4m"
    with Y4MWriter(video, *SIZE, Fraction(25, 2)) as writer:
        writer.write(np.full((SIZE[1], SIZE[0], 3), 128, np.uint8))
    bad = tmp_path / "bad.fap"
    bad.write_text(f"2.1 a 25 1\n{mask_line(3)} 0 0\n0 1\n")
    out = tmp_path / "out.csv"
    line = assert_user_error(run("analyze", video, "--init", bad, "--faps", out))
    assert "bad.fap:2:" in line
    assert not out.exists()


@pytest.fixture(scope="module")
def integer_script(model, tmp_path_factory):
    """A CSV whose FAPs are whole units (what a .fap holds exactly), no head translation."""
    layout = model.layout
    values = talking(layout, 3, 12.5)
    values[:, :3] = 0
    values[:, 3:] = np.rint(values[:, 3:] * layout.ranges[3:]) / layout.ranges[3:]
    path = tmp_path_factory.mktemp("fap") / "script.csv"
    write_parameter_csv(path, layout, values)
    return path


@pytest.mark.slow
def test_export_fap_from_a_stream(gl, model, integer_script, tmp_path):
    stream, out = tmp_path / "x.fapc", tmp_path / "x.fap"
    assert_ok(
        run("encode", "--quiet", integer_script, "--size", "176x144", "--fps", "25", "-o", stream)
    )
    decoded = tmp_path / "decoded.csv"
    assert_ok(run("decode", "--quiet", stream, "--faps", decoded))
    assert_ok(run("export-fap", stream, "-o", out))
    sequence = read_fap_file(out)
    assert (sequence.name, sequence.fps) == ("x", 25)
    expected = read_parameter_csv(decoded, model.layout)
    for fap in model.layout.faps:
        np.testing.assert_array_equal(
            sequence.values[:, fap - 1], np.rint(fap_units(model.layout, expected, fap))
        )


def test_synth_fap_script_renders_the_frames_of_its_csv(gl, model, integer_script, tmp_path):
    fap = tmp_path / "script.fap"
    assert_ok(run("export-fap", integer_script, "--fps", "25", "-o", fap))
    from_csv, from_fap, truth = tmp_path / "csv.y4m", tmp_path / "fap.y4m", tmp_path / "truth.csv"
    size = "x".join(map(str, SIZE))
    assert_ok(run("synth", "--quiet", "--script", integer_script, "--size", size, "-o", from_csv))
    result = run(
        "synth", "--quiet", "--script", fap, "--size", size, "-o", from_fap, "--truth", truth
    )
    assert_ok(result)
    assert not result.stderr  # a file the model can show gives no warning
    np.testing.assert_allclose(
        read_parameter_csv(truth, model.layout),
        read_parameter_csv(integer_script, model.layout),
        atol=1e-6,
    )
    csv_video, fap_video = open_video(from_csv), open_video(from_fap)
    assert fap_video.fps == 25  # the .fap's own rate, as no --fps was given
    frames_csv, frames_fap = list(csv_video.frames_luma()), list(fap_video.frames_luma())
    assert len(frames_fap) == 3
    for a, b in zip(frames_csv, frames_fap, strict=True):
        assert np.abs(a.astype(int) - b.astype(int)).max() <= 1


def test_synth_warns_once_for_visemes(gl, tmp_path):
    script = tmp_path / "greta.fap"
    script.write_text(GRETA_STYLE)
    size = "x".join(map(str, SIZE))
    result = run("synth", "--quiet", "--script", script, "--size", size, "-o", tmp_path / "o.y4m")
    assert_ok(result)
    warning_lines = result.stderr.splitlines()
    assert len(warning_lines) == 1 and warning_lines[0].startswith("fapcodec: warning: "), (
        result.stderr
    )
    assert "viseme" in warning_lines[0] and "greta.fap" in warning_lines[0]


@pytest.mark.slow
def test_analyze_starts_from_the_first_frame_of_a_fap_file(gl, model, tmp_path):
    """With --global-only every FAP but the head rotation keeps its start: the .fap's brow."""
    from fapcodec.camera import Camera
    from fapcodec.pipeline.sequence import render_sequence
    from fapcodec.scene import Scene

    video = tmp_path / "clip.y4m"
    render_sequence(
        Scene(model, Camera.for_size(176, 144)), model.layout.zeros(2), video, Fraction(25, 2)
    )
    init, out = tmp_path / "init.fap", tmp_path / "out.csv"
    init.write_text(f"2.1 start 25 2\n{mask_line(31)}\n0 15\n{mask_line(31)}\n1 90\n")
    assert_ok(run("analyze", "--quiet", video, "--init", init, "--faps", out, "--global-only"))
    values = read_parameter_csv(out, model.layout)
    assert np.all(values[:, model.layout.fap_index(31)] == 15 / FAPS[31].range)
