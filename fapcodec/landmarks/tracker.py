"""A face followed through a video: detection where needed, the mesh tracked from frame
to frame, the iris network on both eyes."""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fapcodec.landmarks.crop import Crop, from_pixels, to_pixels
from fapcodec.landmarks.detector import LEFT_EYE, RIGHT_EYE, Face, FaceDetector, check_rgb
from fapcodec.landmarks.measures import eye_opening, mouth_opening
from fapcodec.landmarks.mesh import (
    LEFT_EYE_CORNERS,
    MIN_PRESENCE,
    RIGHT_EYE_CORNERS,
    IrisModel,
    MeshModel,
    MeshResult,
    eye_crop,
    mesh_crop_from_face,
    mesh_crop_from_points,
)

SETTLE_PASSES = 4
SETTLED = 0.002  # of the crop's side (a few tenths of a pixel at CIF), or radians
# a tracked frame whose points frame a crop this far from the one they were found in
# (of its side, or radians) is found again in that crop: a talking face moves less
# between two frames at 12.5 Hz, a fast turn or lean more
RESETTLE = 0.05


@dataclass(frozen=True)
class Landmarks:
    """One face in one frame, in frame pixels (pixel centres at integers). Depth is
    relative, in the units of x, smaller nearer the camera. "Right" is the person's."""

    points: np.ndarray  # (468, 3) face mesh
    right_eye: np.ndarray  # (71, 3) iris network contour: lids (0-15), brow, rings
    left_eye: np.ndarray  # (71, 3)
    right_iris: np.ndarray  # (5, 3) centre, then four rim points
    left_iris: np.ndarray  # (5, 3)
    score: float  # the mesh's face presence
    detected: bool  # this frame's crop came from the detector, not the previous frame

    @property
    def box(self) -> np.ndarray:
        """(x0, y0, x1, y1) around the mesh points."""
        xy = self.points[:, :2]
        return np.concatenate([xy.min(axis=0), xy.max(axis=0)])

    @property
    def mouth_opening(self) -> float:
        return mouth_opening(self.points)

    @property
    def eye_openings(self) -> tuple[float, float]:
        """(right, left) lid gap over eye width."""
        return eye_opening(self.right_eye), eye_opening(self.left_eye)


def face_crop(face: Face) -> Crop:
    """The mesh window of a detected face."""
    keypoints = from_pixels(face.keypoints)
    box = from_pixels(face.box.reshape(2, 2)).reshape(4)
    return mesh_crop_from_face(box, keypoints[RIGHT_EYE], keypoints[LEFT_EYE])


def _moved(before: Crop, after: Crop) -> float:
    """How far a crop moved: the largest of its centre's shift and its side's change, as
    fractions of its side, and its turn (radians)."""
    shift = np.hypot(*np.subtract(after.centre, before.centre)) / before.side
    turn = abs(np.angle(np.exp(1j * (after.angle - before.angle))))  # across +-pi too
    return max(shift, abs(after.side / before.side - 1.0), turn)


class FaceLandmarker:
    """Landmarks of one face per frame of a video, frames given in order.

    The first frame, and any frame after the face was lost (presence below one half), is
    detected and the ``face``-th largest face taken; every other frame's mesh crop comes
    from the previous frame's points.
    """

    def __init__(self, directory: Path | None = None, face: int = 0):
        self.detector = FaceDetector(directory)
        self.mesh = MeshModel(directory)
        self.iris = IrisModel(directory)
        self.face = face
        self._window: Crop | None = None

    def reset(self) -> None:
        """The next frame is detected afresh (a cut, a new video)."""
        self._window = None

    def __call__(self, rgb: np.ndarray) -> Landmarks | None:
        """The face's landmarks in ``rgb`` (H, W, 3 uint8), None where there is none."""
        check_rgb(rgb)
        detected = self._window is None
        result = None if detected else self._tracked(rgb)
        if result is None:
            detected = True
            result = self._detected(rgb)
        if result is None:
            self._window = None
            return None
        self._window = mesh_crop_from_points(result.points)
        return self._landmarks(rgb, result, detected)

    def _tracked(self, rgb: np.ndarray) -> MeshResult | None:
        result = self.mesh(rgb, self._window)
        if result.presence < MIN_PRESENCE:
            return None
        # a face that moved far within the previous frame's crop is off its centre, where
        # the mesh puts its points short of the move: it is framed again as a detected one
        if _moved(self._window, mesh_crop_from_points(result.points)) < RESETTLE:
            return result
        return self._settled(rgb, self._window, result)

    def _detected(self, rgb: np.ndarray) -> MeshResult | None:
        faces = self.detector(rgb)
        if len(faces) <= self.face:
            return None
        window = face_crop(faces[self.face])
        # framed as the tracked frames after it are, so the points do not jump between them
        return self._settled(rgb, window, self.mesh(rgb, window))

    def _settled(self, rgb: np.ndarray, window: Crop, result: MeshResult) -> MeshResult | None:
        """The mesh re-run from its own points until the crop settles."""
        for _ in range(SETTLE_PASSES):
            if result.presence < MIN_PRESENCE:
                return None
            following = mesh_crop_from_points(result.points)
            if _moved(window, following) < SETTLED:
                break
            window, result = following, self.mesh(rgb, following)
        return result if result.presence >= MIN_PRESENCE else None

    def _landmarks(self, rgb: np.ndarray, result: MeshResult, detected: bool) -> Landmarks:
        right = self.iris(rgb, eye_crop(result.points, RIGHT_EYE_CORNERS), mirrored=False)
        left = self.iris(rgb, eye_crop(result.points, LEFT_EYE_CORNERS), mirrored=True)
        return Landmarks(
            points=to_pixels(result.points),
            right_eye=to_pixels(right.contour),
            left_eye=to_pixels(left.contour),
            right_iris=to_pixels(right.iris),
            left_iris=to_pixels(left.iris),
            score=result.presence,
            detected=detected,
        )


def opening_tracks(
    frames: Iterable[np.ndarray], directory: Path | None = None, face: int = 0
) -> np.ndarray:
    """(frames, 3): mouth opening, right and left eye opening of each frame (NaN where
    the face is not found), the ``face``-th largest face followed through ``frames``."""
    landmarker = FaceLandmarker(directory, face)
    rows = []
    for rgb in frames:
        found = landmarker(rgb)
        rows.append((np.nan,) * 3 if found is None else (found.mouth_opening, *found.eye_openings))
    return np.array(rows, np.float64).reshape(-1, 3)
