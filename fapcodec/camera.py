"""The perspective camera of eqs. (2)-(3) and the head's neutral placement in front of it.

Camera frame (the paper's Figure 3): origin at the focal point, z along the optical axis
into the scene (depth, positive in front of the camera), y up and x to the image's left, so
that eq. (2) holds as written with image columns X growing to the right and rows Y growing
downwards: ``X = X0 - fx x / z``, ``Y = Y0 - fy y / z``. Pixel centres sit at integer
coordinates. No GL here: the analysis and the bitstream use this module too.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

DEFAULT_VIEW_ANGLE = 25.0  # degrees, horizontal, as in the paper's experiments


@dataclass(frozen=True)
class Camera:
    width: int
    height: int
    fx: float  # focal length in pixels (the paper's "focal length multiplied by scaling")
    fy: float
    X0: float  # image centre, pixels
    Y0: float

    @classmethod
    def for_size(cls, width: int, height: int, view_angle: float = DEFAULT_VIEW_ANGLE):
        """Square pixels, centred optical axis, ``view_angle`` degrees across the width."""
        f = (width / 2.0) / math.tan(math.radians(view_angle) / 2.0)
        return cls(width, height, f, f, (width - 1) / 2.0, (height - 1) / 2.0)

    def project(self, points: np.ndarray) -> np.ndarray:
        """Eq. (2): camera-frame points (..., 3) -> pixel coordinates (..., 2)."""
        p = np.asarray(points, dtype=float)
        z = p[..., 2]
        return np.stack([self.X0 - self.fx * p[..., 0] / z, self.Y0 - self.fy * p[..., 1] / z], -1)

    def normalised(self, pixels: np.ndarray) -> np.ndarray:
        """Eq. (3): pixel coordinates -> normalised coordinates (Xn, Yn)."""
        p = np.asarray(pixels, dtype=float)
        return np.stack([(p[..., 0] - self.X0) / self.fx, (p[..., 1] - self.Y0) / self.fy], -1)


# Model frame -> camera frame: the model faces the camera, so its x (the face's left) is
# the camera's -x and its z (out of the face) the camera's -z.
MODEL_TO_CAMERA = np.diag([-1.0, 1.0, -1.0])
NEUTRAL_DISTANCE = 1000.0  # mm from the focal point to the model origin (skull centre)
NEUTRAL_AXIS_HEIGHT = -52.0  # model y on the optical axis: head above, shoulders below


@dataclass(frozen=True)
class Placement:
    """Rigid transform of the model frame into the camera frame: ``x_c = R x_m + t``."""

    rotation: np.ndarray
    translation: np.ndarray

    @classmethod
    def neutral(cls) -> Placement:
        """The head-and-shoulders framing that ``synth`` and ``analyze`` start from."""
        t = np.array([0.0, -NEUTRAL_AXIS_HEIGHT, NEUTRAL_DISTANCE])
        return cls(MODEL_TO_CAMERA.copy(), t)

    def to_camera(self, points: np.ndarray) -> np.ndarray:
        return np.asarray(points) @ self.rotation.T + self.translation
