"""MediaPipe's face mesh (468 points with depth) and iris networks on their crops."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fapcodec.landmarks.crop import Crop, crop_around, level_angle
from fapcodec.landmarks.models import IRIS, MESH, load_net

MESH_SIZE = 192
IRIS_SIZE = 64
MESH_SCALE = 1.5  # crop side over the longer side of the face box
IRIS_SCALE = 2.3  # crop side over the eye's width
MIN_PRESENCE = 0.5
# the mesh's eye corners: the person's right eye (image left), then the left one
RIGHT_EYE_CORNERS = (33, 133)
LEFT_EYE_CORNERS = (362, 263)


@dataclass(frozen=True)
class MeshResult:
    points: np.ndarray  # (468, 3), continuous frame coordinates; depth scaled like x
    presence: float  # probability that the crop holds a face


@dataclass(frozen=True)
class EyeResult:
    contour: np.ndarray  # (71, 3): lids (0-15 as the mesh's eye ring), then brows and rings
    iris: np.ndarray  # (5, 3): centre, then four points on the iris' rim


def _rgb_blob(image: np.ndarray) -> np.ndarray:
    """An HxWx3 uint8 crop as a (1, 3, H, W) blob in [0, 1] (OpenCV's TFLite import
    takes NCHW)."""
    return (image.astype(np.float32) / 255.0).transpose(2, 0, 1)[None]


def _outputs_by_size(net, blob: np.ndarray) -> dict[int, np.ndarray]:
    """The net's outputs for ``blob`` flattened, keyed by their length."""
    net.setInput(blob)
    names = net.getUnconnectedOutLayersNames()
    return {out.size: out.reshape(-1) for out in net.forward(names)}


def mesh_crop_from_points(points: np.ndarray) -> Crop:
    """The next frame's mesh window from this frame's mesh (MediaPipe's tracking rect):
    around every point, levelled on the outer eye corners."""
    angle = level_angle(points[RIGHT_EYE_CORNERS[0]], points[LEFT_EYE_CORNERS[1]])
    return crop_around(points, MESH_SCALE, angle)


def mesh_crop_from_face(box: np.ndarray, right_eye: np.ndarray, left_eye: np.ndarray) -> Crop:
    """The mesh window of a detected face (continuous coordinates): around its box,
    levelled on its two eye keypoints."""
    corners = np.asarray(box, np.float64).reshape(2, 2)
    return crop_around(corners, MESH_SCALE, level_angle(right_eye, left_eye))


def eye_crop(points: np.ndarray, corners: tuple[int, int]) -> Crop:
    """The iris window of one eye: around its two mesh corners, levelled on them."""
    pair = points[list(corners)]
    return crop_around(pair, IRIS_SCALE, level_angle(pair[0], pair[1]))


class MeshModel:
    """The face mesh network on a crop."""

    def __init__(self, directory: Path | None = None):
        self.net = load_net(MESH, directory)

    def __call__(self, rgb: np.ndarray, window: Crop) -> MeshResult:
        outputs = _outputs_by_size(self.net, _rgb_blob(window.warp(rgb, MESH_SIZE)))
        raw = outputs[468 * 3].reshape(468, 3).astype(np.float64)
        presence = 1.0 / (1.0 + np.exp(-float(outputs[1][0])))
        return MeshResult(window.to_frame(raw, MESH_SIZE), presence)


class IrisModel:
    """The iris network on one eye's crop; it knows left eyes only, so the person's left
    eye is mirrored in and its points mirrored back."""

    def __init__(self, directory: Path | None = None):
        self.net = load_net(IRIS, directory)

    def __call__(self, rgb: np.ndarray, window: Crop, mirrored: bool) -> EyeResult:
        image = window.warp(rgb, IRIS_SIZE)
        if mirrored:
            image = image[:, ::-1]
        outputs = _outputs_by_size(self.net, _rgb_blob(np.ascontiguousarray(image)))
        contour = outputs[71 * 3].reshape(71, 3).astype(np.float64)
        iris = outputs[5 * 3].reshape(5, 3).astype(np.float64)
        if mirrored:
            contour[:, 0] = IRIS_SIZE - contour[:, 0]
            iris[:, 0] = IRIS_SIZE - iris[:, 0]
        return EyeResult(window.to_frame(contour, IRIS_SIZE), window.to_frame(iris, IRIS_SIZE))
