"""Finding the face again once tracking has lost it (real video).

The tracker starts every frame from the previous estimate. Fast motion can carry that
estimate off the face, and from there no local step finds the way back: on suzie_qcif
the head turned and tilted within three frames (18-20), the estimate slid 35 pixels
aside and stayed there for the rest of the clip. The Haar detector of the first-frame fit
(``fapcodec.analysis.first_frame``) does not depend on any earlier estimate. Where it
finds the eyes far from where the estimate puts them, a second estimate starts from the
head placed on the detected points. The tracker keeps whichever of the two estimates
leaves the smaller residual, so a false detection costs one more estimate, not a frame.
"""

from __future__ import annotations

import numpy as np

from fapcodec.analysis.first_frame import (
    EYE_SIGMA,
    EYES,
    LIP_CORNERS,
    MOUTH_SIGMA,
    ROLL_FAP,
    FacePoints,
    detect_face_points,
)
from fapcodec.params import TRANSLATIONS
from fapcodec.scene import Scene

# The estimate has lost the face when the detected eyes' midpoint is this far from the
# estimate's (in eye distances), or their distance differs by this part. On the
# development clips, where tracking holds, the two agree to within 0.05 and 0.06.
LOST_OFFSET, LOST_SCALE = 0.25, 0.2
POSE_STEPS = 10
# finite-difference steps of the fitted unknowns: tx, ty, tz (mm), roll (range units)
POSE_DIFFERENCES = np.array([0.1, 0.1, 1.0, 1e-4])


class Reacquirer:
    """Where the face detector disagrees with an estimate, the head placed on the face it
    found: translation and roll fitted to its eyes and mouth, the rest as in
    ``reference`` (the parameters of frame 0, whose photo the head shows)."""

    def __init__(self, scene: Scene, reference: np.ndarray):
        self.scene = scene
        self.reference = np.asarray(reference, dtype=float)
        self.roll = scene.layout.fap_index(ROLL_FAP)
        features = scene.model.feature_points
        self.feature_rows = [features[name] for name in (*EYES, *LIP_CORNERS)]

    def restart(self, luma: np.ndarray, estimate: np.ndarray) -> np.ndarray | None:
        """The parameters to estimate frame ``luma`` again from, or None when no face is
        found or the found face is where ``estimate`` puts it."""
        points = detect_face_points(luma)
        # eyes placed by the box alone (a blink) are too rough to overrule a track
        if points is None or points.source != "detected" or not self.lost(points, estimate):
            return None
        return self.placed_on(points)

    def lost(self, points: FacePoints, estimate: np.ndarray) -> bool:
        """Whether the eyes of ``estimate`` are far from the detected ones."""
        found = np.asarray(points.eyes)
        shown = self.feature_pixels(estimate)[:2]
        distance = np.linalg.norm(found[1] - found[0])
        offset = np.linalg.norm(found.mean(axis=0) - shown.mean(axis=0)) / distance
        scale = np.linalg.norm(shown[1] - shown[0]) / distance
        return bool(offset > LOST_OFFSET or abs(scale - 1.0) > LOST_SCALE)

    def placed_on(self, points: FacePoints) -> np.ndarray:
        """``reference`` with the translation and roll (Gauss-Newton, numerical
        derivatives) that put its eyes and mouth centre on ``points``."""
        unknowns = [*range(len(TRANSLATIONS)), self.roll]
        found_eyes = np.asarray(points.eyes)
        found_mouth = np.mean(points.mouth, axis=0)

        def residuals(x):
            params = self.reference.copy()
            params[unknowns] = x
            features = self.feature_pixels(params)
            return np.concatenate(
                [
                    (features[:2] - found_eyes).ravel() / EYE_SIGMA,
                    (features[2:].mean(axis=0) - found_mouth) / MOUTH_SIGMA,
                ]
            )

        x = self.reference[unknowns].copy()
        for _ in range(POSE_STEPS):
            r = residuals(x)
            jacobian = np.stack(
                [(residuals(x + e) - r) / e[k] for k, e in enumerate(np.diag(POSE_DIFFERENCES))],
                axis=1,
            )
            update = np.linalg.lstsq(jacobian, -r, rcond=None)[0]
            x = x + update
            if np.max(np.abs(update) / POSE_DIFFERENCES) < 1e-2:
                break
        params = self.reference.copy()
        params[unknowns] = x
        limits = np.array([s.range for s in TRANSLATIONS])
        params[: len(TRANSLATIONS)] = np.clip(params[: len(TRANSLATIONS)], -limits, limits)
        params[self.roll] = np.clip(params[self.roll], -1.0, 1.0)
        return params

    def feature_pixels(self, params: np.ndarray) -> np.ndarray:
        """Pixels of the eyes and then the lip corners, each pair image-left first."""
        limit = self.scene.model.basis.N[self.feature_rows] @ self.scene.control_points(params)
        pixels = self.scene.camera.project(limit)
        eyes, corners = pixels[:2], pixels[2:]
        return np.vstack([eyes[np.argsort(eyes[:, 0])], corners[np.argsort(corners[:, 0])]])
