"""The virtual scene of sections 2-3: the head model, its placement and the camera.

Parameter vectors go in, camera-frame geometry comes out; rendering (GL) is separate, so
the analysis and the coding layers can use the scene without a GL context.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from fapcodec.camera import Camera, Placement
from fapcodec.model import Deformer, HeadModel


@dataclass
class Scene:
    model: HeadModel
    camera: Camera
    placement: Placement = field(default_factory=Placement.neutral)

    def __post_init__(self):
        self.deformer = Deformer(self.model)

    @property
    def layout(self):
        return self.model.layout

    def control_points(self, params: np.ndarray) -> np.ndarray:
        """Control points in the camera frame."""
        return self.placement.to_camera(self.deformer.control_points(params))

    def control_points_and_jacobian(self, params: np.ndarray, active: np.ndarray, compact=False):
        """Camera-frame control points and their (C, 3, P) parameter derivatives (with
        ``compact`` the active parameters' columns only: Deformer.control_points_and_jacobian)."""
        c, J = self.deformer.control_points_and_jacobian(params, active, compact)
        R = self.placement.rotation
        return self.placement.to_camera(c), np.einsum("ij,njp->nip", R, J)

    def vertices(self, params: np.ndarray) -> np.ndarray:
        """Rendered vertices (eq. 1) in the camera frame."""
        return self.model.basis.N @ self.control_points(params)
