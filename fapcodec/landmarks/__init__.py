"""Dense facial landmarks: MediaPipe's face detector, face mesh and iris networks run by
OpenCV's TFLite importer (no mediapipe runtime)."""

from fapcodec.landmarks.models import (
    LandmarkModelError,
    fetch_models,
    missing_models,
    models_directory,
)

__all__ = ["LandmarkModelError", "fetch_models", "missing_models", "models_directory"]
