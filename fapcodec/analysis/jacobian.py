"""How the model's geometry moves with each parameter, at the current estimate.

The columns ``d_k`` of eq. (5), generalised to rotations: the derivative of every
control point with respect to every parameter, by central differences of the exact
deformation (translations are linear, so exact; rotations to O(h^2)), then pushed through
``N`` (eq. 1) to the rendered vertices.
"""

from __future__ import annotations

import numpy as np

from fapcodec.params import TRANSLATIONS
from fapcodec.scene import Scene

TRANSLATION_STEP = 0.01  # mm
FAP_STEP = 1e-4  # of the FAP's range


def control_jacobian(scene: Scene, params: np.ndarray, active: np.ndarray) -> np.ndarray:
    """(C, 3, P) derivatives of the camera-frame control points; zero for inactive ones."""
    C = len(scene.model.control_points)
    J = np.zeros((C, 3, len(params)))
    for p in np.flatnonzero(active):
        h = TRANSLATION_STEP if p < len(TRANSLATIONS) else FAP_STEP
        up, down = params.copy(), params.copy()
        up[p] += h
        down[p] -= h
        J[:, :, p] = (scene.control_points(up) - scene.control_points(down)) / (2 * h)
    return J


def vertex_jacobian(scene: Scene, params: np.ndarray, active: np.ndarray) -> np.ndarray:
    """(V, 3, P) derivatives of the rendered vertices, ``N @ dc/da``."""
    J = control_jacobian(scene, params, active)
    C, _, P = J.shape
    return np.asarray(scene.model.basis.N @ J.reshape(C, 3 * P)).reshape(-1, 3, P)
