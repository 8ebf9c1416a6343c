"""Dense facial landmarks: MediaPipe's face detector, face mesh (468 points with depth)
and iris networks, run by OpenCV's TFLite importer (no mediapipe runtime)."""

from fapcodec.landmarks.detector import Face, FaceDetector, detect_faces
from fapcodec.landmarks.measures import eye_opening, mouth_opening
from fapcodec.landmarks.models import (
    LandmarkModelError,
    fetch_models,
    missing_models,
    models_directory,
)
from fapcodec.landmarks.mpeg4 import MESH_FEATURE_POINTS
from fapcodec.landmarks.tracker import FaceLandmarker, Landmarks, opening_tracks

__all__ = [
    "MESH_FEATURE_POINTS",
    "Face",
    "FaceDetector",
    "FaceLandmarker",
    "LandmarkModelError",
    "Landmarks",
    "detect_faces",
    "eye_opening",
    "fetch_models",
    "missing_models",
    "models_directory",
    "mouth_opening",
    "opening_tracks",
]
