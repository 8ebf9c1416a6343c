"""Landmark observations beside the optical-flow rows of eq. (9).

Every frame's face mesh (``fapcodec.landmarks``) says where the person's jaw, lips, lids,
brows, eye corners and nose have moved since frame 0. The head model's feature vertices
are to move the same way: the observation of feature point ``i`` in frame ``t`` is

    P(v_i(a)) = P(v_i(a_0)) + (L_i(t) - L_i(0))

with ``P`` the camera's projection (eq. 2), ``a_0`` the parameters frame 0 was mapped at
and ``L`` the landmark. The displacement, not the position, is observed: the generic head's
feature vertices lie on the person's only to a pixel or two (the first-frame fit), and a
fixed offset between the two would otherwise pull every frame. Each such equation enters
the least squares as two rows (x and y), linear in the parameter change through the vertex
Jacobian, weighted against the pixels' rows by the ratio of the luma noise to the
landmark's spread, times landmark_row_scale (the pixels' errors are not independent).
The lids' displacements are scaled by the lid gain (the iris network follows a closing
lid only part of the way). The rows are robust like the pixels' (Huber weights
over all rows): a landmark that jumps is down-weighted. Pose, including pitch and yaw, the
jaw and the lips get the points' say; the detail comes from the flow. The lids come from
their points alone (fapcodec.analysis.estimator, LID_FAPS).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from fapcodec.analysis.first_frame import FacePoints
from fapcodec.analysis.landmark_points import as_rgb, face_points
from fapcodec.camera import Camera
from fapcodec.landmarks import MESH_FEATURE_POINTS, FaceLandmarker, Landmarks
from fapcodec.landmarks.measures import EYE_CORNERS, LID_PAIRS, gap
from fapcodec.scene import Scene

# the feature points observed: those of the mesh whose spread LANDMARK_SPREAD measures (the
# lips' corners and middles, jaw, eye corners, brows, nose; the mesh's lids barely move,
# the iris network's do: LIDS). The lips' other points and the cheeks mark the person's
# shape in frame 0 (fapcodec.analysis.feature_shape) but, as rows, they take a fast move
# of the head away from the truth the other points find (tests/unit/test_landmark_rows.py)
MESH_OBSERVED = (
    *("2.1", "2.2", "2.3", "2.4", "2.5", "3.7", "3.8", "3.11", "3.12"),
    *("4.1", "4.2", "4.3", "4.4", "4.5", "4.6", "8.1", "8.2", "8.3", "8.4"),
    *("9.1", "9.2", "9.3", "9.15"),
)
# MPEG-4 lid points from the iris network's contour, the middle pair across each eye:
# (feature point, which eye, contour row)
_UPPER, _LOWER = LID_PAIRS[len(LID_PAIRS) // 2]
LIDS = (
    ("3.1", "left", _UPPER),
    ("3.2", "right", _UPPER),
    ("3.3", "left", _LOWER),
    ("3.4", "right", _LOWER),
)
# How far a landmark's motion strays from the motion of the surface point it marks, as a
# part of the distance between the eyes' outer corners (the mesh's errors scale with the
# face it sees): the rms difference per axis between the landmarks' and the model's
# feature vertices' displacements on renders of the generic head through the talking
# script at 12.5 Hz, 0.010 over all points (0.007-0.012 by group; `python -m
# benchmarks.landmark_spread`): the mesh was trained on people, and a rendered head is no
# harder for it.
LANDMARK_SPREAD = 0.01
# The model's error on a real face is not independent from pixel to pixel: a mismatched
# cheek or lip is one error spread over many pixels. The area of its autocorrelation inside
# the silhouette at CIF (`make bench-real`, benchmarks.error_correlation; docs/ANALYSIS.md,
# "Landmark rows") is 32 pixels on the clip where it is smallest, so a pixel's row carries
# at most a 32nd of an independent observation, while each landmark's error is its own: a
# landmark row weighs as many pixels' rows as that area holds (landmark_row_scale).
ERROR_CORRELATION_PIXELS = 32.0


def landmark_row_scale(level: int) -> float:
    """How much a landmark row outweighs a pixel's on pyramid ``level`` (0: the finest): the
    root of the pixels one error spans there (a quarter as many a level coarser), at least
    1."""
    return float(np.sqrt(max(1.0, ERROR_CORRELATION_PIXELS / 4.0**level)))


# The iris network moves a closing lid's contour only part of the way the lid goes (it
# marks a closed eye's lids still apart), so a blink followed point for point closes the
# model's eye halfway, and the decoded eye, to a viewer and to the network, stays open.
# The lids' displacements within their eyes (from the eye corners' mean displacement), and
# their spreads, are scaled by the lid gain, measured on the decoder's own picture of
# frame 0 (lid_gain): the model's lid gap closed over the gap the network sees closing.
# At most MAX_LID_GAIN: where the network sees a closure that little, its jitter would
# grow more than the blink.
MAX_LID_GAIN = 4.0


@dataclass(frozen=True)
class LandmarkTargets:
    """Where the model's feature vertices ``vertices`` should project in one frame
    (``pixels``, (n, 2)), each with a spread in pixels."""

    vertices: np.ndarray  # (n,) rendered-vertex indices
    pixels: np.ndarray  # (n, 2)
    spread: np.ndarray  # (n,)


def observed_points(
    landmarks: Landmarks, mesh_names: tuple[str, ...] = MESH_OBSERVED
) -> dict[str, np.ndarray]:
    """The feature points ``mesh_names`` of one frame's landmarks and the lids (LIDS), in
    frame pixels."""
    points = {name: landmarks.points[MESH_FEATURE_POINTS[name], :2] for name in mesh_names}
    eyes = {"left": landmarks.left_eye, "right": landmarks.right_eye}
    for name, eye, row in LIDS:
        points[name] = eyes[eye][row, :2]
    return points


class LandmarkObserver:
    """The landmark targets of each frame of one video: ``frame0`` (luma or RGB) shows the
    face the head was mapped onto at ``mapping``; later frames are given in order.

    ``render`` (parameters -> the decoder's RGB picture of them; None: no lid gains) measures
    the lids' gain (:func:`lid_gain`)."""

    def __init__(
        self,
        scene: Scene,
        mapping: np.ndarray,
        frame0: np.ndarray,
        face: int = 0,
        render: Callable[[np.ndarray], np.ndarray] | None = None,
    ):
        self.landmarker = FaceLandmarker(face=face)
        model = scene.model
        self.names = (*MESH_OBSERVED, *(name for name, *_ in LIDS))
        self.vertices = np.array([model.feature_points[n] for n in self.names])
        # each lid's row, and the rows of its eye's corners
        self._lids = [
            (self.names.index(name), [self.names.index(c) for c in EYES[eye][2:4]])
            for name, eye, _row in LIDS
        ]
        self.lid_gain = 1.0
        if render is not None:
            self.lid_gain = lid_gain(scene, mapping, render, self.landmarker)
            self.landmarker.reset()
        found = self.landmarker(as_rgb(frame0))
        self._at_frame0 = None
        self.last: Landmarks | None = found  # the landmarks of the frame given last
        if found is not None:
            points = observed_points(found)
            self._at_frame0 = np.array([points[n] for n in self.names])
            self._model_at_frame0 = scene.camera.project(scene.vertices(mapping)[self.vertices])
            corners = [points["3.7"], points["3.8"]]
            self.spread = LANDMARK_SPREAD * float(np.hypot(*np.subtract(*corners)))

    def __call__(self, frame: np.ndarray) -> LandmarkTargets | None:
        """The targets of the next frame; None when frame 0 or this frame shows no face."""
        if self._at_frame0 is None:
            return None
        found = self.last = self.landmarker(as_rgb(frame))
        if found is None:
            return None
        points = observed_points(found)
        moved = np.array([points[n] for n in self.names]) - self._at_frame0
        spread = np.full(len(self.names), self.spread)
        for lid, corners in self._lids:
            # the lid's move within its eye is what the network shortens, not the head's
            with_eye = moved[corners].mean(axis=0)
            moved[lid] = with_eye + self.lid_gain * (moved[lid] - with_eye)
            spread[lid] *= self.lid_gain
        return LandmarkTargets(self.vertices, self._model_at_frame0 + moved, spread)


# each eye's lid points: upper, lower, outer corner, inner corner (MPEG-4 names, all among
# the observed points), and the FAP that closes its upper lid
EYES = {"left": ("3.1", "3.3", "3.7", "3.11", 19), "right": ("3.2", "3.4", "3.8", "3.12", 20)}
_CLOSING_STEPS = 12


def lid_gain(
    scene: Scene,
    mapping: np.ndarray,
    render: Callable[[np.ndarray], np.ndarray],
    landmarker: FaceLandmarker,
) -> float:
    """How much farther the model's lid gaps (upper over lower lid middle, over the eye's
    width) close than the iris network sees them close, both eyes together (a gain of each
    eye's own would close one eye more than the other: a wink), between ``render`` of the
    head at ``mapping`` and with its upper lids come down onto the lower ones. Within [1,
    MAX_LID_GAIN]; 1 where the network sees no face."""
    closed = closed_upper_lids(scene, mapping)
    seen = []
    for params in (mapping, closed):
        landmarker.reset()
        found = landmarker(as_rgb(render(params)))
        if found is None:
            return 1.0
        seen.append(found)
    model_travel = sum(_model_gap(scene, mapping, e) - _model_gap(scene, closed, e) for e in EYES)
    network_travel = sum(
        _network_gap(contour(seen[0])) - _network_gap(contour(seen[1]))
        for contour in (lambda f: f.left_eye, lambda f: f.right_eye)
    )
    if network_travel * MAX_LID_GAIN <= model_travel:
        return MAX_LID_GAIN
    return float(np.clip(model_travel / network_travel, 1.0, MAX_LID_GAIN))


def closed_upper_lids(scene: Scene, mapping: np.ndarray) -> np.ndarray:
    """``mapping`` with each upper lid's FAP raised until its middle meets the lower lid's
    (by bisection; the lower lids stay)."""
    layout = scene.layout
    closed = np.array(mapping, dtype=float)
    for eye, (*_points, fap) in EYES.items():
        column = layout.fap_index(fap)
        low, high = closed[column], 1.0
        for _ in range(_CLOSING_STEPS):
            closed[column] = (low + high) / 2
            if _model_gap(scene, closed, eye) > 0.0:
                low = closed[column]
            else:
                high = closed[column]
        closed[column] = high
    return closed


def _model_gap(scene: Scene, params: np.ndarray, eye: str) -> float:
    upper, lower, outer, inner, _fap = EYES[eye]
    vertices = [scene.model.feature_points[n] for n in (upper, lower, outer, inner)]
    return gap(*scene.camera.project(scene.vertices(params)[vertices]))


def _network_gap(contour: np.ndarray) -> float:
    return gap(contour[_UPPER], contour[_LOWER], *contour[list(EYE_CORNERS)])


def landmark_rows(
    targets: LandmarkTargets,
    vertices: np.ndarray,
    vertex_jacobian: np.ndarray,
    camera: Camera,
    weight: float,
) -> tuple[np.ndarray, np.ndarray]:
    """(A, b) of the targets' equations at the current estimate (``vertices`` (V, 3) in
    the camera frame, ``vertex_jacobian`` (V, 3, P)), linearised: two rows per target, x
    then y, each times ``weight`` / its spread."""
    points = vertices[targets.vertices]
    jacobian = vertex_jacobian[targets.vertices]  # (n, 3, P)
    x, y, z = points.T
    # eq. (2): X = X0 - fx x / z, Y = Y0 - fy y / z, differentiated
    dX = np.stack([-camera.fx / z, np.zeros_like(z), camera.fx * x / z**2], -1)
    dY = np.stack([np.zeros_like(z), -camera.fy / z, camera.fy * y / z**2], -1)
    rows_x = np.einsum("nc,ncp->np", dX, jacobian)
    rows_y = np.einsum("nc,ncp->np", dY, jacobian)
    residual = targets.pixels - camera.project(points)
    scale = (weight / targets.spread)[:, None]
    A = np.vstack([rows_x * scale, rows_y * scale])
    b = np.concatenate([residual[:, 0] * scale[:, 0], residual[:, 1] * scale[:, 0]])
    return A, b


def landmark_misfit(targets: LandmarkTargets, vertices: np.ndarray, camera: Camera) -> float:
    """The rms distance of the targets' vertices (``vertices``: (V, 3), camera frame) from
    where the targets put them, each in units of its spread."""
    residual = targets.pixels - camera.project(vertices[targets.vertices])
    return float(np.sqrt(np.mean((residual / targets.spread[:, None]) ** 2)))


def last_face_points(observer: LandmarkObserver) -> Callable[[np.ndarray], FacePoints | None]:
    """A re-acquisition's ``locate`` (fapcodec.analysis.reacquire) from the landmarks
    ``observer`` found in the frame it was given last, the one being estimated: the face
    is looked for once a frame, not twice."""

    def located(_frame: np.ndarray) -> FacePoints | None:
        return None if observer.last is None else face_points(observer.last)

    return located
