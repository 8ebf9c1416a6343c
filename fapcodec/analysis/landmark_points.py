"""The face points of a frame from dense landmarks (``fapcodec.landmarks``): the pupils, the
lip corners and more of the head model's feature points where MediaPipe's face mesh and
iris networks put them. They start the first-frame fit and find a lost face again."""

from __future__ import annotations

import numpy as np

from fapcodec.analysis.first_frame import FacePoints
from fapcodec.landmarks import MESH_FEATURE_POINTS, FaceLandmarker, Landmarks, detect_faces

# fitted besides the pupils and the lip corners: the eye corners give the eyes' spacing,
# the outer lips' mid points the mouth's height, the nose tip the nose's, the chin the
# face's height
FITTED_FEATURES = ("3.7", "3.8", "3.11", "3.12", "8.1", "8.2", "9.3", "2.1")
LIP_CORNERS = ("8.3", "8.4")


def face_points(landmarks: Landmarks) -> FacePoints:
    """The face points of one frame's landmarks, each pair image-left first."""
    xy = landmarks.points[:, :2]
    pupils = sorted(
        tuple(map(float, iris[0, :2])) for iris in (landmarks.right_iris, landmarks.left_iris)
    )
    corners = sorted(tuple(map(float, xy[MESH_FEATURE_POINTS[name]])) for name in LIP_CORNERS)
    features = {name: tuple(map(float, xy[MESH_FEATURE_POINTS[name]])) for name in FITTED_FEATURES}
    return FacePoints(
        eyes=(pupils[0], pupils[1]),
        mouth=(corners[0], corners[1]),
        source="landmarks",
        features=features,
    )


def as_rgb(picture: np.ndarray) -> np.ndarray:
    """An RGB picture as it is, or a luma picture (16..235, as ``Video.frames_luma``) as a
    full-range grey one, which is what the networks take."""
    if picture.ndim == 3:
        return np.ascontiguousarray(picture, dtype=np.uint8)
    grey = np.clip(np.rint((picture - 16.0) * (255.0 / 219.0)), 0, 255).astype(np.uint8)
    return np.repeat(grey[..., None], 3, axis=2)


class LandmarkLocator:
    """The face points of one face through the frames of a video, given in order: the
    ``face``-th largest where it is detected (0: the largest), followed from frame to
    frame by its mesh."""

    def __init__(self, face: int = 0):
        self.landmarker = FaceLandmarker(face=face)

    def __call__(self, picture: np.ndarray) -> FacePoints | None:
        found = self.landmarker(as_rgb(picture))
        return None if found is None else face_points(found)


def count_faces(picture: np.ndarray) -> int:
    """How many faces the face detector finds in ``picture``."""
    return len(detect_faces(as_rgb(picture)))
