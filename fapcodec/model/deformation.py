"""Control points for a parameter vector: the FAP tables of eq. (5) applied to the model.

Order of application, fixed so that every table means the same thing in every state:
all FAP translations (summed, in the neutral frame), then the rotations in FAP-number order
(jaw, eyelids, eyeballs, then head pitch, yaw and roll about the neck pivot), then the head
translation. Rotations are applied exactly (Rodrigues), not linearised.
"""

from __future__ import annotations

import numpy as np

from fapcodec.model.assets import HeadModel
from fapcodec.params import FAPS, TRANSLATIONS


def rotate(points: np.ndarray, pivot: np.ndarray, axis: np.ndarray, angles: np.ndarray):
    """Rotate each point about ``axis`` through ``pivot`` by its own angle (Rodrigues)."""
    p = points - pivot
    c, s = np.cos(angles)[:, None], np.sin(angles)[:, None]
    cross = np.cross(axis, p)
    dot = (p @ axis)[:, None]
    return pivot + p * c + cross * s + axis * dot * (1.0 - c)


class Deformer:
    """Maps parameter vectors (the model's :class:`ParameterLayout`) to control points."""

    def __init__(self, model: HeadModel):
        self.model = model
        self.layout = model.layout
        n = len(model.control_points)
        first = len(TRANSLATIONS)
        # (3 n, FAPs) dense: a few hundred points by some fifty FAPs is small and fast.
        self._translation = np.zeros((n, 3, len(self.layout.faps)))
        self._rotations = []
        for k, fap in enumerate(self.layout.faps):
            table = model.fap_tables[fap]
            unit = model.fapus[FAPS[fap].unit]
            np.add.at(
                self._translation[:, :, k],
                table.translation_indices,
                table.translations * unit * FAPS[fap].range,
            )
            for r in table.rotations:
                self._rotations.append((first + k, r, r.rates * FAPS[fap].range))

    def control_points(self, params: np.ndarray) -> np.ndarray:
        """Control points in the model frame (mm) for one parameter vector."""
        params = np.asarray(params, dtype=float)
        first = len(TRANSLATIONS)
        c = self.model.control_points + self._translation @ params[first:]
        for index, r, rates in self._rotations:
            value = params[index]
            if value != 0.0:
                c[r.indices] = rotate(c[r.indices], r.pivot, r.axis, value * rates)
        return c + params[:first]

    def vertices(self, params: np.ndarray) -> np.ndarray:
        """Rendered vertices (eq. 1) in the model frame."""
        return self.model.basis.N @ self.control_points(params)
