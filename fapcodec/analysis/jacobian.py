"""How the rendered vertices move with each parameter at the current estimate.

The control-point derivatives (the ``d_k`` of eq. 5, exact, from the deformation) pushed
through the spline basis ``N`` of eq. (1).
"""

from __future__ import annotations

import numpy as np

from fapcodec.scene import Scene


def vertex_jacobian(scene: Scene, params: np.ndarray, active: np.ndarray, compact=False, rows=None):
    """Camera-frame rendered vertices (V, 3) and their derivatives (V, 3, P), zero for
    inactive parameters; with ``compact`` only the active parameters' columns; with
    ``rows`` (rendered-vertex indices) only those vertices, in that order."""
    control, J = scene.control_points_and_jacobian(params, active, compact)
    C, _, P = J.shape
    N = scene.model.basis.N if rows is None else scene.model.basis.N[rows]
    return N @ control, np.asarray(N @ J.reshape(C, 3 * P)).reshape(-1, 3, P)
