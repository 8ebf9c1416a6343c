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


def rotation_matrices(axis: np.ndarray, angles: np.ndarray) -> np.ndarray:
    """(n, 3, 3) rotations about one unit ``axis`` by each angle (Rodrigues)."""
    K = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
    c, s = np.cos(angles)[:, None, None], np.sin(angles)[:, None, None]
    return np.eye(3) + s * K + (1.0 - c) * (K @ K)


def rotate(points: np.ndarray, pivot: np.ndarray, axis: np.ndarray, angles: np.ndarray):
    """Rotate each point about ``axis`` through ``pivot`` by its own angle."""
    return pivot + np.einsum("nij,nj->ni", rotation_matrices(axis, angles), points - pivot)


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

    def control_points_and_jacobian(
        self, params: np.ndarray, active: np.ndarray | None = None, compact: bool = False
    ):
        """Control points and their derivatives (C, 3, P) with respect to every parameter.

        The derivative columns are the ``d_k`` of eq. (5) at the current state, exact: a
        translation FAP's column is its table entry turned by every rotation applied after
        it; a rotation's column is ``rate * axis x (c - pivot)`` at the rotated point, turned
        by the later rotations; the head translation's columns are the identity. Columns of
        parameters outside ``active`` are left zero; with ``compact`` there are none, only
        the active parameters' columns, in order (each column is turned on its own, so the
        others cost nothing).
        """
        params = np.asarray(params, dtype=float)
        first = len(TRANSLATIONS)
        n, P = len(self.model.control_points), len(params)
        active = np.ones(P, bool) if active is None else np.asarray(active, bool)
        columns = np.flatnonzero(active) if compact else np.arange(P)
        column_of = {int(p): k for k, p in enumerate(columns)}
        c = self.model.control_points + self._translation @ params[first:]
        J = np.zeros((n, 3, len(columns)))
        faps = columns >= first
        J[:, :, faps] = self._translation[:, :, columns[faps] - first] * active[columns[faps]]
        for index, r, rates in self._rotations:
            R = rotation_matrices(r.axis, params[index] * rates)
            c[r.indices] = r.pivot + np.einsum("nij,nj->ni", R, c[r.indices] - r.pivot)
            J[r.indices] = np.einsum("nij,njp->nip", R, J[r.indices])
            if active[index]:
                J[r.indices, :, column_of[index]] += rates[:, None] * np.cross(
                    r.axis, c[r.indices] - r.pivot
                )
        for k, p in enumerate(columns):
            if p < first and active[p]:
                J[:, p, k] = 1.0
        return c + params[:first], J

    def vertices(self, params: np.ndarray) -> np.ndarray:
        """Rendered vertices (eq. 1) in the model frame."""
        return self.model.basis.N @ self.control_points(params)
