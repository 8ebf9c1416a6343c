"""The one table of animation parameters, and the parameter CSV shared by every command.

A parameter vector holds, in this order, the head translation ``tx, ty, tz`` (millimetres
from the neutral placement, along the model's axes: x the face's left, y up, z towards the
camera) and then the FAPs the head model implements, in FAP-number order, each normalised
to [-1, 1] by its range (the paper's Table 1 convention). A FAP's value in MPEG-4 units is
``normalised * range``; one unit moves its feature point by one FAPU (or 1e-5 rad for AU).
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fapcodec.errors import InputError
from fapcodec.fileio import atomic_output, read_text_file


@dataclass(frozen=True)
class ParameterSpec:
    """One animation parameter: an MPEG-4 FAP, or a head translation (``fap is None``)."""

    fap: int | None
    name: str
    # FAPU name (MNS, MW, ENS, ES, IRISD, AU), "mm" for head translation, "relative" and
    # "level" (8-bit luma) for the light
    unit: str
    direction: str  # the MPEG-4 direction of positive values
    range: float  # in units of ``unit``: normalised values are value / range
    step: int  # MPEG-4 default quantiser step, in units of ``unit``
    # largest magnitude, in ranges: 1 but for the head's pose, a rigid motion that folds no
    # mesh, which a person in a video call moves further (stream version 1.4; docs/FORMAT.md)
    reach: float = 1.0

    @property
    def limit(self) -> float:
        """The largest magnitude of its CSV value: ``reach`` times the range for a
        translation or the light (their CSV unit), ``reach`` for a FAP (normalised)."""
        return self.reach * (self.range if self.fap is None else 1.0)

    @property
    def column(self) -> str:
        """The parameter's column name in the parameter CSV."""
        return self.name if self.fap is None else f"fap{self.fap}"


def _fap(number: int, name: str, unit: str, direction: str, rng: float, step: int, reach=1.0):
    return ParameterSpec(number, name, unit, direction, rng, step, reach)


# Ranges are this project's choice (MPEG-4 leaves them to the application): large enough for
# strong expressions, small enough that the generic mesh does not fold. Lips and jaw: a full
# range is 6-20 mm; eyelids: 1024 IRISD closes the eye; rotations: 0.3 rad (17 degrees).
# The head's pose reaches further: 250 mm across, 500 mm in depth (half the neutral
# distance: twice or two thirds the size) and 0.9 rad (52 degrees) of turn, past which a
# face shows too little of itself to be fitted.
POSE_REACH, ROTATION_REACH = 2.5, 3.0
PARAMETER_TABLE: tuple[ParameterSpec, ...] = (
    ParameterSpec(None, "tx", "mm", "left", 100.0, 1, POSE_REACH),
    ParameterSpec(None, "ty", "mm", "up", 100.0, 1, POSE_REACH),
    ParameterSpec(None, "tz", "mm", "forward", 200.0, 1, POSE_REACH),
    _fap(1, "viseme", "-", "-", 1, 1),
    _fap(2, "expression", "-", "-", 1, 1),
    _fap(3, "open_jaw", "MNS", "down", 1024, 4),
    _fap(4, "lower_t_midlip", "MNS", "down", 300, 2),
    _fap(5, "raise_b_midlip", "MNS", "up", 300, 2),
    _fap(6, "stretch_l_cornerlip", "MW", "left", 200, 2),
    _fap(7, "stretch_r_cornerlip", "MW", "right", 200, 2),
    _fap(8, "lower_t_lip_lm", "MNS", "down", 300, 2),
    _fap(9, "lower_t_lip_rm", "MNS", "down", 300, 2),
    _fap(10, "raise_b_lip_lm", "MNS", "up", 300, 2),
    _fap(11, "raise_b_lip_rm", "MNS", "up", 300, 2),
    _fap(12, "raise_l_cornerlip", "MNS", "up", 300, 2),
    _fap(13, "raise_r_cornerlip", "MNS", "up", 300, 2),
    _fap(14, "thrust_jaw", "MNS", "forward", 300, 1),
    _fap(15, "shift_jaw", "MW", "right", 200, 1),
    _fap(16, "push_b_lip", "MNS", "forward", 300, 1),
    _fap(17, "push_t_lip", "MNS", "forward", 300, 1),
    _fap(18, "depress_chin", "MNS", "up", 300, 1),
    _fap(19, "close_t_l_eyelid", "IRISD", "down", 1024, 1),
    _fap(20, "close_t_r_eyelid", "IRISD", "down", 1024, 1),
    _fap(21, "close_b_l_eyelid", "IRISD", "up", 512, 1),
    _fap(22, "close_b_r_eyelid", "IRISD", "up", 512, 1),
    _fap(23, "yaw_l_eyeball", "AU", "left", 30000, 128),
    _fap(24, "yaw_r_eyeball", "AU", "left", 30000, 128),
    _fap(25, "pitch_l_eyeball", "AU", "down", 30000, 128),
    _fap(26, "pitch_r_eyeball", "AU", "down", 30000, 128),
    _fap(27, "thrust_l_eyeball", "ES", "forward", 100, 1),
    _fap(28, "thrust_r_eyeball", "ES", "forward", 100, 1),
    _fap(29, "dilate_l_pupil", "IRISD", "growing", 300, 1),
    _fap(30, "dilate_r_pupil", "IRISD", "growing", 300, 1),
    _fap(31, "raise_l_i_eyebrow", "ENS", "up", 300, 2),
    _fap(32, "raise_r_i_eyebrow", "ENS", "up", 300, 2),
    _fap(33, "raise_l_m_eyebrow", "ENS", "up", 300, 2),
    _fap(34, "raise_r_m_eyebrow", "ENS", "up", 300, 2),
    _fap(35, "raise_l_o_eyebrow", "ENS", "up", 300, 2),
    _fap(36, "raise_r_o_eyebrow", "ENS", "up", 300, 2),
    _fap(37, "squeeze_l_eyebrow", "ES", "right", 200, 1),
    _fap(38, "squeeze_r_eyebrow", "ES", "left", 200, 1),
    _fap(39, "puff_l_cheek", "ES", "left", 200, 2),
    _fap(40, "puff_r_cheek", "ES", "right", 200, 2),
    _fap(41, "lift_l_cheek", "ENS", "up", 300, 2),
    _fap(42, "lift_r_cheek", "ENS", "up", 300, 2),
    _fap(43, "shift_tongue_tip", "MW", "right", 200, 1),
    _fap(44, "raise_tongue_tip", "MNS", "up", 300, 1),
    _fap(45, "thrust_tongue_tip", "MW", "forward", 200, 1),
    _fap(46, "raise_tongue", "MNS", "up", 300, 1),
    _fap(47, "tongue_roll", "AU", "concave upward", 30000, 512),
    _fap(48, "head_pitch", "AU", "down", 30000, 170, ROTATION_REACH),
    _fap(49, "head_yaw", "AU", "left", 30000, 170, ROTATION_REACH),
    _fap(50, "head_roll", "AU", "right", 30000, 170, ROTATION_REACH),
    _fap(51, "lower_t_midlip_o", "MNS", "down", 300, 2),
    _fap(52, "raise_b_midlip_o", "MNS", "up", 300, 2),
    _fap(53, "stretch_l_cornerlip_o", "MW", "left", 200, 2),
    _fap(54, "stretch_r_cornerlip_o", "MW", "right", 200, 2),
    _fap(55, "lower_t_lip_lm_o", "MNS", "down", 300, 2),
    _fap(56, "lower_t_lip_rm_o", "MNS", "down", 300, 2),
    _fap(57, "raise_b_lip_lm_o", "MNS", "up", 300, 2),
    _fap(58, "raise_b_lip_rm_o", "MNS", "up", 300, 2),
    _fap(59, "raise_l_cornerlip_o", "MNS", "up", 300, 2),
    _fap(60, "raise_r_cornerlip_o", "MNS", "up", 300, 2),
    _fap(61, "stretch_l_nose", "ENS", "left", 200, 1),
    _fap(62, "stretch_r_nose", "ENS", "right", 200, 1),
    _fap(63, "raise_nose", "ENS", "up", 200, 1),
    _fap(64, "bend_nose", "ENS", "right", 200, 1),
    _fap(65, "raise_l_ear", "ENS", "up", 200, 1),
    _fap(66, "raise_r_ear", "ENS", "up", 200, 1),
    _fap(67, "pull_l_ear", "ENS", "left", 200, 1),
    _fap(68, "pull_r_ear", "ENS", "right", 200, 1),
)

TRANSLATIONS: tuple[ParameterSpec, ...] = tuple(p for p in PARAMETER_TABLE if p.fap is None)
# The light of an analysed video's frame (docs/FORMAT.md, version 1.2): the decoder shows
# each picture with its luma at ``(1 + light_gain) Y + light_offset`` (8-bit levels;
# fapcodec.video.colour.lit), as the analysis estimates it (fapcodec.analysis.estimator,
# "Illumination"). Not FAPs: a stream numbers them after the table above (71, 72); the
# ranges are the analysis' limits.
LIGHT_PARAMETERS: tuple[ParameterSpec, ...] = (
    ParameterSpec(None, "light_gain", "relative", "brighter", 0.5, 1),
    ParameterSpec(None, "light_offset", "level", "brighter", 60.0, 1),
)
# The shape adaptation of the generic head to a person (fapcodec.model.shape), carried once
# by a real-video stream: (name, unit, limit); the limits keep a shape a face, whatever a
# detector returned.
SHAPE_PARAMETERS: tuple[tuple[str, str, float], ...] = (
    ("face_width", "relative", 0.35),  # x scale of the whole head, minus 1
    ("face_height", "relative", 0.35),  # y scale about eye level, minus 1
    ("eye_separation", "mm", 12.0),  # each eye region moves outwards by half of this
    ("eye_height", "mm", 15.0),  # both eye regions (eyes, lids, brows) move up
    ("nose_height", "mm", 15.0),  # the nose moves up
    ("mouth_height", "mm", 15.0),  # lips, teeth and mouth cavity move up
)
SHAPE_NAMES = tuple(name for name, _, _ in SHAPE_PARAMETERS)
SHAPE_LIMITS = np.array([limit for _, _, limit in SHAPE_PARAMETERS])


def shape_problem(values) -> str | None:
    """Why ``values`` are not a shape (one finite value per shape parameter, each within
    its limit), or None if they are."""
    values = np.asarray(values, dtype=float)
    if values.shape != (len(SHAPE_PARAMETERS),) or not np.all(np.isfinite(values)):
        return f"shape has not {len(SHAPE_PARAMETERS)} finite values"
    outside = np.abs(values) > SHAPE_LIMITS + 1e-12
    if np.any(outside):
        return f"shape parameter {SHAPE_NAMES[int(np.argmax(outside))]} is outside its limit"
    return None


# A shape's move of one feature point may be this long (mm, each axis; fapcodec.model.shape):
# a lip is about 8 mm high, and a longer move than the six parameters leave means the
# landmarks lost the face
SHAPE_POINT_LIMIT = 12.0


def shape_points_problem(points) -> str | None:
    """Why ``points`` (name, dx, dy) are not a shape's moves of feature points, or None."""
    names = [name for name, *_ in points]
    if len(set(names)) != len(names):
        return "shape moves a feature point twice"
    moves = np.array([move for _, *move in points], dtype=float).reshape(-1, 2)
    if not np.all(np.isfinite(moves)) or np.any(np.abs(moves) > SHAPE_POINT_LIMIT + 1e-12):
        return f"shape moves a feature point by more than {SHAPE_POINT_LIMIT:g} mm"
    return None


FAPS: dict[int, ParameterSpec] = {p.fap: p for p in PARAMETER_TABLE if p.fap is not None}
HEAD_ROTATION_FAPS = (48, 49, 50)


def _mirrored(name: str) -> str:
    """The FAP name of the face's other side ("close_t_l_eyelid" -> "close_t_r_eyelid")."""
    parts = name.split("_")
    swap = {"l": "r", "r": "l", "lm": "rm", "rm": "lm"}
    return "_".join(swap.get(part, part) for part in parts)


# FAP -> the same FAP on the face's other side, for the FAPs that have one (the lids, the
# lip corners and the lips' left and right middles, the brows, the eyeballs, ...)
MIRROR_FAPS: dict[int, int] = {
    fap: other
    for fap, spec in FAPS.items()
    for other, mirrored in FAPS.items()
    if other != fap and mirrored.name == _mirrored(spec.name)
}
# Unit vectors of the MPEG-4 directions in the model frame (x = face's left, y up, z forward).
DIRECTION_VECTORS: dict[str, tuple[float, float, float]] = {
    "left": (1.0, 0.0, 0.0),
    "right": (-1.0, 0.0, 0.0),
    "up": (0.0, 1.0, 0.0),
    "down": (0.0, -1.0, 0.0),
    "forward": (0.0, 0.0, 1.0),
}


class ParameterLayout:
    """The order of parameters in a vector: head translation, then the implemented FAPs;
    with ``light``, then the light (LIGHT_PARAMETERS), as a stream codes it."""

    def __init__(self, faps: Sequence[int], light: bool = False):
        unknown = [f for f in faps if f not in FAPS]
        if unknown:
            raise ValueError(f"unknown FAP numbers {unknown}")
        self.faps: tuple[int, ...] = tuple(sorted(faps))
        self.light = light
        self.specs: tuple[ParameterSpec, ...] = TRANSLATIONS + tuple(FAPS[f] for f in self.faps)
        self.specs += LIGHT_PARAMETERS if light else ()
        self.columns: tuple[str, ...] = tuple(s.column for s in self.specs)
        self._index = {c: i for i, c in enumerate(self.columns)}
        self.ranges = np.array([s.range for s in self.specs])
        self.limits = np.array([s.limit for s in self.specs])

    def with_light(self, light: bool = True) -> ParameterLayout:
        """The same parameters, with the light's two columns at the end or without them."""
        return ParameterLayout(self.faps, light=light)

    def __len__(self) -> int:
        return len(self.specs)

    def index(self, column: str) -> int:
        """Position of a parameter (``"tx"`` or ``"fap3"``) in the vector."""
        return self._index[column]

    def fap_index(self, fap: int) -> int:
        return self._index[f"fap{fap}"]

    def zeros(self, frames: int | None = None) -> np.ndarray:
        shape = (len(self),) if frames is None else (frames, len(self))
        return np.zeros(shape)

    def to_fap_units(self, values: np.ndarray) -> np.ndarray:
        """Normalised FAP values -> MPEG-4 units (translations stay in millimetres)."""
        units = np.asarray(values, dtype=float).copy()
        units[..., len(TRANSLATIONS) :] *= self.ranges[len(TRANSLATIONS) :]
        return units


# Six decimals: 1e-6 of a FAP's range, far below any quantiser step; values are rounded to
# this before rendering so that a CSV written and read back is exactly what was rendered.
CSV_DECIMALS = 6


def round_for_csv(values: np.ndarray) -> np.ndarray:
    return np.round(np.asarray(values, dtype=float), CSV_DECIMALS)


def write_parameter_csv(path: Path | str, layout: ParameterLayout, values: np.ndarray) -> None:
    """Write one row per frame: ``frame, tx, ty, tz, fap3, ...`` (the layout's columns)."""
    text = parameter_csv_text(layout, values)
    with atomic_output(path) as tmp:
        tmp.write_text(text)


def parameter_csv_text(layout: ParameterLayout, values: np.ndarray) -> str:
    values = np.atleast_2d(np.asarray(values, dtype=float))
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(("frame", *layout.columns))
    for frame, row in enumerate(round_for_csv(values)):
        writer.writerow((frame, *(f"{v:.{CSV_DECIMALS}f}" for v in row)))
    return buffer.getvalue()


def read_parameter_csv(path: Path | str, layout: ParameterLayout) -> np.ndarray:
    """Read a parameter CSV into a (frames, parameters) array.

    Any subset of the layout's columns may be present (missing ones are 0). Frames must be
    numbered 0, 1, 2, ... in order. Every problem is an :class:`InputError` naming the line.
    The light's columns (``decode --faps`` of a stream that codes the light) are read and
    checked, and left out of a layout without the light.
    """
    wanted, layout = layout, layout.with_light()
    path = Path(path)
    text = read_text_file(path, "parameter CSV")
    rows = [r for r in csv.reader(io.StringIO(text))]
    if not rows or not any(cell.strip() for cell in rows[0]):
        raise InputError(f"{path}: empty parameter file (expected a header 'frame,tx,ty,...')")
    header = [cell.strip() for cell in rows[0]]
    if header[0] != "frame":
        raise InputError(f"{path}:1: the first column must be 'frame', not '{header[0]}'")
    columns = header[1:]
    for name in columns:
        if name not in layout.columns:
            raise InputError(f"{path}:1: unknown column '{name}' (the model has {_known(wanted)})")
    duplicates = sorted({c for c in columns if columns.count(c) > 1})
    if duplicates:
        raise InputError(f"{path}:1: column '{duplicates[0]}' appears twice")
    targets = [layout.index(c) for c in columns]
    data = []
    for line, row in enumerate(rows[1:], start=2):
        if not any(cell.strip() for cell in row):
            continue
        if len(row) != len(header):
            raise InputError(f"{path}:{line}: {len(row)} fields, the header has {len(header)}")
        frame = _number(path, line, "frame", row[0])
        if frame != len(data):
            raise InputError(
                f"{path}:{line}: frame {row[0].strip()} where {len(data)} was expected"
            )
        values = np.zeros(len(layout))
        for target, name, cell in zip(targets, columns, row[1:], strict=True):
            value = _number(path, line, name, cell)
            limit = layout.specs[target].limit
            if abs(value) > limit:
                raise InputError(f"{path}:{line}: {name} = {value} is outside [-{limit}, {limit}]")
            values[target] = value
        data.append(values)
    if not data:
        raise InputError(f"{path}: no frames after the header")
    return np.array(data)[:, : len(wanted)]


def _number(path: Path, line: int, name: str, cell: str) -> float:
    try:
        value = float(cell)
    except ValueError:
        raise InputError(f"{path}:{line}: {name} = '{cell.strip()}' is not a number") from None
    if not math.isfinite(value):
        raise InputError(f"{path}:{line}: {name} = '{cell.strip()}' is not a finite number")
    return value


def _known(layout: ParameterLayout) -> str:
    return f"{layout.columns[0]} ... {layout.columns[-1]}"
