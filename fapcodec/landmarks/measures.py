"""Openings of the mouth and the eyes, relative to their width, from landmarks: the
figures a benchmark compares between a reference and a decoded video."""

from __future__ import annotations

import numpy as np

INNER_LIP_MIDDLE = (13, 14)  # upper, lower
MOUTH_CORNERS = (61, 291)
# rows of the iris network's contour: corners, then upper/lower lid pairs above each other
EYE_CORNERS = (0, 8)
LID_PAIRS = ((11, 3), (12, 4), (13, 5))


def across(start: np.ndarray, end: np.ndarray) -> tuple[np.ndarray, float]:
    """The unit normal of the line from ``start`` to ``end`` that points up in the image
    (either end first), and the line's length; a zero normal for a line of no length."""
    axis = end[:2] - start[:2]
    if axis[0] < 0:  # either corner first: the normal is taken from left to right
        axis = -axis
    width = float(np.hypot(*axis))
    if width == 0.0:
        return np.zeros(2), 0.0
    return np.array([axis[1], -axis[0]]) / width, width


def gap(upper: np.ndarray, lower: np.ndarray, start: np.ndarray, end: np.ndarray) -> float:
    """How far ``upper`` lies above ``lower`` across the line between ``start`` and
    ``end``, over that line's length (signed: negative when they cross)."""
    normal, width = across(start, end)
    return float((upper[:2] - lower[:2]) @ normal) / width if width else 0.0


def mouth_opening(points: np.ndarray) -> float:
    """Inner-lip gap over mouth width (corner to corner), from the 468 mesh points."""
    upper, lower = points[list(INNER_LIP_MIDDLE)]
    start, end = points[list(MOUTH_CORNERS)]
    return gap(upper, lower, start, end)


def eye_opening(contour: np.ndarray) -> float:
    """Lid gap over eye width, from one eye's 71 iris-network contour points: the mean
    of three upper/lower pairs across the middle of the eye."""
    start, end = contour[list(EYE_CORNERS)]
    gaps = [gap(contour[up], contour[low], start, end) for up, low in LID_PAIRS]
    return float(np.mean(gaps))
