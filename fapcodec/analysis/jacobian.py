"""How the rendered vertices move with each parameter at the current estimate.

The control-point derivatives (the ``d_k`` of eq. 5, exact, from the deformation) pushed
through the spline basis ``N`` of eq. (1).
"""

from __future__ import annotations

import numpy as np

from fapcodec.scene import Scene


class VertexJacobian:
    """The vertex Jacobian (V, 3, P), computed for the vertices it is indexed with alone:
    ``jacobian[vertices]`` (n, 3, P), for an index array, equals the whole product's rows
    to the bit (the basis is CSR: each vertex's row is its own basis row's sum, in the
    row's order). A system needs only the vertices its pixels show, a part of the mesh's."""

    def __init__(self, basis, control_jacobian: np.ndarray):
        C, _, P = control_jacobian.shape
        self._basis = basis
        self._control = control_jacobian.reshape(C, 3 * P)
        self.shape = (basis.shape[0], 3, P)

    def __len__(self) -> int:
        return self.shape[0]

    def __getitem__(self, vertices) -> np.ndarray:
        rows = self._basis[np.asarray(vertices)]
        return np.asarray(rows @ self._control).reshape(-1, 3, self.shape[2])

    def whole(self) -> np.ndarray:
        """Every vertex's rows (V, 3, P): what indexing it again and again would repeat."""
        return np.asarray(self._basis @ self._control).reshape(self.shape)


def vertex_jacobian(
    scene: Scene, params: np.ndarray, active: np.ndarray, compact=False, rows=None, on_demand=False
):
    """Camera-frame rendered vertices (V, 3) and their derivatives (V, 3, P), zero for
    inactive parameters; with ``compact`` only the active parameters' columns; with
    ``rows`` (rendered-vertex indices) only those vertices, in that order; ``on_demand``, the
    derivatives as a :class:`VertexJacobian`, computed for the vertices asked for."""
    control, J = scene.control_points_and_jacobian(params, active, compact)
    N = scene.model.basis.N if rows is None else scene.model.basis.N[rows]
    jacobian = VertexJacobian(N, J)
    return N @ control, jacobian if on_demand else jacobian.whole()
