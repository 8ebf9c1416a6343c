"""Parameter sequences to render: the paper's Table 1 pair, a talking head, or a file
(parameter CSV or MPEG-4 .fap)."""

from __future__ import annotations

from fractions import Fraction
from pathlib import Path

import numpy as np

from fapcodec.errors import InputError
from fapcodec.fapfile import read_fap_header, read_parameter_sequence
from fapcodec.params import ParameterLayout, round_for_csv

# The paper's Table 1: ten parameters changed between two frames, all others 0.
TABLE1 = {
    3: 0.4,
    12: 0.6,
    13: -0.7,
    19: 0.9,
    20: 0.7,
    35: 0.5,
    36: -0.5,
    48: 0.2,
    49: -0.1,
    50: 0.3,
}
BUILTIN_SCRIPTS = ("table1", "talking")
TALKING_FRAMES = 100


def table1(layout: ParameterLayout) -> np.ndarray:
    values = layout.zeros(2)
    for fap, value in TABLE1.items():
        values[1, layout.fap_index(fap)] = value
    return values


def _bump(t: np.ndarray, centre: float, width: float) -> np.ndarray:
    """A raised-cosine pulse: 1 at ``centre``, 0 beyond ``width`` seconds from it."""
    x = np.clip((t - centre) / width, -1.0, 1.0)
    return 0.5 + 0.5 * np.cos(np.pi * x)


def talking(layout: ParameterLayout, frames: int, fps: float) -> np.ndarray:
    """A deterministic speech-like performance, a function of time so any rate works.

    Jaw and lips at syllable rate inside phrases, blinks, brow raises, a smile, gaze shifts,
    a few degrees of head rotation and millimetres of translation. Frame 0 is neutral (every
    term starts at 0) and every implemented parameter moves at some point.
    """
    t = np.arange(frames) / fps
    start = np.clip(t / 0.6, 0.0, 1.0) ** 2  # ease in from the neutral first frame
    phrases = _bump(t, 1.6, 1.3) + _bump(t, 4.4, 1.5) + _bump(t, 7.0, 1.1)
    syllable = 0.5 - 0.5 * np.cos(2 * np.pi * 2.6 * t)  # 0..1, about 2.6 syllables/s
    vowel_round = np.sin(2 * np.pi * 1.3 * t + 0.7)  # alternates spread and rounded lips
    speech = phrases * syllable
    curves: dict[str, np.ndarray] = {
        "tx": 6.0 * np.sin(2 * np.pi * 0.11 * t) * start,
        "ty": 3.0 * np.sin(2 * np.pi * 0.17 * t + 1.0) * start,
        "tz": 8.0 * np.sin(2 * np.pi * 0.07 * t) * start,
        "fap3": 0.32 * speech,
        "fap48": 0.12 * np.sin(2 * np.pi * 0.23 * t) * start,
        "fap49": 0.16 * np.sin(2 * np.pi * 0.13 * t + 0.4) * start - 0.06 * start,
        "fap50": 0.10 * np.sin(2 * np.pi * 0.19 * t + 2.0) * start - 0.03 * start,
    }
    smile = _bump(t, 5.6, 1.4)
    brows = _bump(t, 2.6, 0.8)
    blink = sum(_bump(t, c, 0.17) for c in (1.28, 3.92, 6.48))
    gaze_x = 0.25 * (_bump(t, 3.2, 0.7) - _bump(t, 6.0, 0.6))
    gaze_y = 0.18 * _bump(t, 4.8, 0.6)
    for side in ("l", "r"):
        lip_lm = {"l": (8, 10, 55, 57), "r": (9, 11, 56, 58)}[side]
        corner = {"l": (6, 12, 53, 59), "r": (7, 13, 54, 60)}[side]
        curves |= {
            f"fap{lip_lm[0]}": 0.22 * speech * (0.6 + 0.4 * vowel_round),
            f"fap{lip_lm[1]}": -0.25 * speech * (0.7 + 0.3 * vowel_round),
            f"fap{lip_lm[2]}": 0.15 * speech,
            f"fap{lip_lm[3]}": -0.18 * speech,
            f"fap{corner[0]}": 0.25 * phrases * vowel_round * syllable + 0.25 * smile,
            f"fap{corner[1]}": 0.55 * smile,
            f"fap{corner[2]}": 0.2 * smile + 0.12 * phrases * vowel_round * syllable,
            f"fap{corner[3]}": 0.45 * smile,
        }
        eye = {
            "l": (19, 21, 23, 25, 31, 33, 35, 37, 39, 41, 61),
            "r": (20, 22, 24, 26, 32, 34, 36, 38, 40, 42, 62),
        }[side]
        curves |= {
            f"fap{eye[0]}": 0.95 * blink + 0.15 * smile,
            f"fap{eye[1]}": 0.25 * blink + 0.35 * smile,
            f"fap{eye[2]}": gaze_x,
            f"fap{eye[3]}": gaze_y,
            f"fap{eye[4]}": 0.45 * brows,
            f"fap{eye[5]}": 0.5 * brows,
            f"fap{eye[6]}": 0.4 * brows,
            f"fap{eye[7]}": 0.3 * _bump(t, 7.4, 0.5),
            f"fap{eye[8]}": 0.35 * _bump(t, 3.4, 0.6),
            f"fap{eye[9]}": 0.5 * smile,
            f"fap{eye[10]}": 0.3 * smile,
        }
    curves |= {
        "fap4": 0.2 * speech * (0.6 + 0.4 * vowel_round),
        "fap5": -0.22 * speech * (0.7 + 0.3 * vowel_round),
        "fap51": 0.12 * speech,
        "fap52": -0.15 * speech,
        "fap14": 0.2 * _bump(t, 7.2, 0.5),
        "fap15": 0.2 * _bump(t, 5.0, 0.5),
        "fap16": 0.3 * phrases * np.maximum(-vowel_round, 0) * syllable,
        "fap17": 0.3 * phrases * np.maximum(-vowel_round, 0) * syllable,
        "fap18": 0.3 * _bump(t, 2.0, 0.5),
        "fap63": 0.3 * _bump(t, 6.6, 0.5),
        "fap64": 0.25 * _bump(t, 4.0, 0.5),
    }
    values = layout.zeros(frames)
    for column, curve in curves.items():
        if column in layout.columns:
            values[:, layout.index(column)] = curve
    # anything the script does not name (a model with more FAPs) still moves once
    silent = [i for i, c in enumerate(layout.columns) if c not in curves]
    for k, i in enumerate(silent):
        values[:, i] = 0.2 * _bump(t, 1.0 + (0.37 * k) % 6.5, 0.4)
    return round_for_csv(values)


SCRIPT_FILE_SUFFIXES = (".csv", ".fap")


def load_script(script: str, layout: ParameterLayout, frames: int | None, fps: float):
    """The values of ``script``: a built-in name, a parameter CSV or an MPEG-4 .fap file."""
    if script == "table1":
        if frames not in (None, 2):
            raise InputError("the table1 script has exactly 2 frames", options=("frames",))
        return table1(layout)
    if script == "talking":
        return talking(layout, TALKING_FRAMES if frames is None else frames, fps)
    path = Path(script)
    if path.suffix.lower() in SCRIPT_FILE_SUFFIXES and not path.is_file():
        raise InputError(f"script file {script} does not exist")
    if path.suffix.lower() not in SCRIPT_FILE_SUFFIXES:
        raise InputError(
            f"unknown script '{script}': use {' or '.join(BUILTIN_SCRIPTS)}, "
            "a parameter .csv or an MPEG-4 .fap file"
        )
    values = read_parameter_sequence(path, layout)
    if frames is not None:
        if frames > len(values):
            raise InputError(
                f"{path} has {len(values)} frames, fewer than the {frames} asked for",
                options=("frames",),
            )
        values = values[:frames]
    return values


def script_frame_rate(script: str, default: Fraction) -> Fraction:
    """The rate a script carries: a .fap file's header rate; ``default`` for the others."""
    path = Path(script)
    if path.suffix.lower() == ".fap" and path.is_file():
        return read_fap_header(path).fps
    return default
