"""Finding the face again once tracking has lost it (real video).

Tracking starts every frame from the previous estimate. Fast motion (a head turning and
tilting within a few frames) can carry that estimate off the face, and from there no
local step finds the way back. The Haar detector of the first-frame fit
(``fapcodec.analysis.first_frame``) does not depend on any earlier estimate. Where it
finds the eyes far from where the estimate puts them, a second estimate starts from the
head placed on the detected points. Tracking keeps the second estimate only where it
leaves a clearly smaller residual (``fapcodec.analysis.sequence.track``), so a false
detection costs one more estimate, not a frame.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from fapcodec.analysis.first_frame import (
    EYE_SIGMA,
    MOUTH_SIGMA,
    POSE_DIFFERENCES,
    ROLL_FAP,
    FacePoints,
    detect_face_points,
    feature_pixels,
    gauss_newton,
)
from fapcodec.params import TRANSLATIONS
from fapcodec.scene import Scene

# The estimate has lost the face when the detected eyes' midpoint is more than LOST_OFFSET
# eye distances from the estimate's, or their distance differs by more than LOST_SCALE of
# it and by more than LOST_PIXELS: on a small face the detector's own jitter in the eye
# distance reaches LOST_SCALE, but not two eye spreads as well.
LOST_OFFSET, LOST_SCALE, LOST_PIXELS = 0.25, 0.2, 2 * EYE_SIGMA


class Reacquirer:
    """Where the face detector disagrees with an estimate, the head placed on the face it
    found: translation and roll fitted to its eyes and mouth, the rest as in
    ``reference`` (the parameters of frame 0, whose photo the head shows)."""

    def __init__(
        self,
        scene: Scene,
        reference: np.ndarray,
        locate: Callable[[np.ndarray], FacePoints | None] = detect_face_points,
    ):
        self.scene = scene
        self.locate = locate  # a frame's face points (frames given in order), or None
        self.reference = np.asarray(reference, dtype=float)
        self.roll = scene.layout.fap_index(ROLL_FAP)

    def restart(self, luma: np.ndarray, estimate: np.ndarray) -> np.ndarray | None:
        """The parameters to estimate frame ``luma`` (16..235) again from, or None when no
        eyes are found or the found ones are where ``estimate`` puts them."""
        points = self.locate(luma)
        # eyes placed by the box alone (a blink) are too rough to overrule a track
        if points is None or points.source == "face box" or not self.lost(points, estimate):
            return None
        return self.placed_on(points)

    def lost(self, points: FacePoints, estimate: np.ndarray) -> bool:
        """Whether the eyes of ``estimate`` are away from the detected ones, or apart by
        another distance (LOST_OFFSET, LOST_SCALE, LOST_PIXELS)."""
        found = np.asarray(points.eyes)
        shown = feature_pixels(self.scene, estimate)[:2]
        distance = np.linalg.norm(found[1] - found[0])
        offset = np.linalg.norm(found.mean(axis=0) - shown.mean(axis=0)) / distance
        misfit = abs(np.linalg.norm(shown[1] - shown[0]) - distance)
        return bool(offset > LOST_OFFSET or misfit > max(LOST_SCALE * distance, LOST_PIXELS))

    def placed_on(self, points: FacePoints) -> np.ndarray:
        """``reference`` with the translation and roll that put its eyes and mouth centre
        on ``points`` (``first_frame.gauss_newton``), within their limits (the pose's reach)."""
        unknowns = [*range(len(TRANSLATIONS)), self.roll]
        found_eyes = np.asarray(points.eyes)
        found_mouth = np.mean(points.mouth, axis=0)

        def with_pose(x):
            params = self.reference.copy()
            params[unknowns] = x
            return params

        def residuals(x):
            features = feature_pixels(self.scene, with_pose(x))
            return np.concatenate(
                [
                    (features[:2] - found_eyes).ravel() / EYE_SIGMA,
                    (features[2:].mean(axis=0) - found_mouth) / MOUTH_SIGMA,
                ]
            )

        params = with_pose(gauss_newton(residuals, self.reference[unknowns], POSE_DIFFERENCES))
        limits = self.scene.layout.limits
        return np.clip(params, -limits, limits)
