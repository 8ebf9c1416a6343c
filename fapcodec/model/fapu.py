"""Facial animation parameter units, measured on the neutral model (MPEG-4 FBA).

Each FAPU is a distance between feature points of the neutral face divided by 1024, so a
FAP value of 1 moves its feature point by 1/1024 of that distance. Angles use AU = 1e-5 rad.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

ANGLE_UNIT = 1e-5  # AU, radians

# name -> (feature point a, feature point b, axis): FAPU = (a - b)[axis] / 1024
FAPU_DEFINITIONS: dict[str, tuple[str, str, int]] = {
    "IRISD": ("3.1", "3.3", 1),  # upper to lower eyelid of the left eye: the iris diameter
    "ES": ("3.5", "3.6", 0),  # eye separation: left to right pupil
    "ENS": ("3.5", "9.15", 1),  # eye to nose separation
    "MNS": ("9.15", "2.2", 1),  # mouth to nose separation
    "MW": ("8.3", "8.4", 0),  # mouth width: left to right outer lip corner
}
FAPU_FEATURE_POINTS = sorted({p for a, b, _ in FAPU_DEFINITIONS.values() for p in (a, b)})


def compute_fapus(feature_positions: Mapping[str, np.ndarray]) -> dict[str, float]:
    """FAPUs in millimetres per unit (and radians per unit for AU) from feature points."""
    units = {
        name: float(feature_positions[a][axis] - feature_positions[b][axis]) / 1024.0
        for name, (a, b, axis) in FAPU_DEFINITIONS.items()
    }
    units["AU"] = ANGLE_UNIT
    return units
