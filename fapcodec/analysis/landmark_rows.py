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
The change of the lids' gaps is lengthened by the lid gain (the iris network follows a
closing lid only part of the way). The rows are robust like the pixels' (Huber weights
over all rows): a landmark that jumps is down-weighted. Pose, including pitch and yaw, the
jaw and the lips get the points' say; the detail comes from the flow. The lids come from
their points alone (fapcodec.analysis.estimator, LID_FAPS).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from fapcodec.analysis.first_frame import FacePoints
from fapcodec.analysis.jacobian import VertexJacobian
from fapcodec.analysis.landmark_points import as_rgb, face_points
from fapcodec.camera import Camera
from fapcodec.landmarks import MESH_FEATURE_POINTS, FaceLandmarker, Landmarks
from fapcodec.landmarks.measures import EYE_CORNERS, LID_PAIRS, across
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
# "Landmark rows") is about 32 pixels on the clip where it is smallest, so a pixel's row
# carries about a 32nd of an independent observation there and less elsewhere, while each
# landmark's error is its own: a landmark row weighs as many pixels' rows as that area
# holds (landmark_row_scale).
ERROR_CORRELATION_PIXELS = 32.0


def landmark_row_scale(level: int) -> float:
    """How much a landmark row outweighs a pixel's on pyramid ``level`` (0: the finest): the
    root of the pixels one error spans there (a quarter as many a level coarser), at least
    1."""
    return float(np.sqrt(max(1.0, ERROR_CORRELATION_PIXELS / 4.0**level)))


# The iris network moves a closing lid's contour only part of the way the lid goes (it
# marks a closed eye's lids still apart), so a blink followed point for point closes the
# model's eye halfway, and the decoded eye, to a viewer and to the network, stays open.
# So the change of each eye's lid gap across the eye is lengthened by the lid gain (the
# upper lid taking the rest, its spread lengthened alike), measured on the decoder's own
# picture of frame 0 (lid_gain): the model's lid gap closed over the gap the network sees
# closing. At most MAX_LID_GAIN: where the network sees a closure that little, its jitter
# would grow more than the blink.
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


class Eye(NamedTuple):
    """One eye's lid middles and corners (MPEG-4 names, all among the observed points) and
    the FAP that closes its upper lid."""

    upper: str
    lower: str
    outer: str
    inner: str
    closing_fap: int


EYES = {"left": Eye("3.1", "3.3", "3.7", "3.11", 19), "right": Eye("3.2", "3.4", "3.8", "3.12", 20)}


class Observation(NamedTuple):
    """One frame's face mesh (None: no face found) and its targets (None: no face, in the
    frame or in frame 0)."""

    found: Landmarks | None
    targets: LandmarkTargets | None


class LandmarkObserver:
    """The landmark targets of each frame of one video: ``frame0`` (luma or RGB) shows the
    face the head was mapped onto at ``mapping``; later frames are given in order.

    ``render`` (parameters -> the decoder's RGB picture of them; None: a gain of 1) measures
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
        # each eye's rows: upper and lower lid, outer and inner corner
        self._eyes = [[self.names.index(n) for n in eye[:4]] for eye in EYES.values()]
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

    @property
    def face_lost(self) -> bool:
        """Whether frame 0 showed a face and the frame given last shows none: the face has
        left the picture or is hidden."""
        return self._at_frame0 is not None and self.last is None

    def __call__(self, frame: np.ndarray) -> LandmarkTargets | None:
        """The targets of the next frame; None when frame 0 or this frame shows no face."""
        return self.accept(self.observe(frame))

    def observe(self, frame: np.ndarray) -> Observation:
        """What the face mesh finds in the next frame, and its targets, without making it
        the frame given last: frames are observed in order (the mesh tracks its window
        from frame to frame), one frame ahead of the one accepted at most, which lets
        the next frame's mesh run while this one is estimated."""
        if self._at_frame0 is None:
            return Observation(None, None)
        found = self.landmarker(as_rgb(frame))
        return Observation(found, None if found is None else self._targets(found))

    def accept(self, observation: Observation) -> LandmarkTargets | None:
        """Make ``observation``'s frame the one given last (``last``, ``face_lost``) and
        return its targets."""
        self.last = observation.found
        return observation.targets

    def _targets(self, found: Landmarks) -> LandmarkTargets:
        points = observed_points(found)
        now = np.array([points[n] for n in self.names])
        moved = now - self._at_frame0
        spread = np.full(len(self.names), self.spread)
        for upper, lower, outer, inner in self._eyes:
            # what the network shortens is the change of the gap across the eye; the lids'
            # common move (the head's, a gaze's) it follows as it is. The upper lid, which
            # closes an eye, takes the rest of the closing
            normal, _width = across(now[outer], now[inner])
            closing = float((moved[upper] - moved[lower]) @ normal)
            moved[upper] = moved[upper] + (self.lid_gain - 1.0) * closing * normal
            spread[upper] *= self.lid_gain
        return LandmarkTargets(self.vertices, self._model_at_frame0 + moved, spread)


_CLOSING_STEPS = 12


def lid_gain(
    scene: Scene,
    mapping: np.ndarray,
    render: Callable[[np.ndarray], np.ndarray],
    landmarker: FaceLandmarker,
) -> float:
    """How much farther the model's lid gaps (upper over lower lid middle, across the eye,
    in pixels) close than the iris network sees them close, both eyes together (a gain of
    each eye's own would close one eye more than the other: a wink), between ``render`` of
    the head at ``mapping`` and with its upper lids come down onto the lower ones. Within
    [1, MAX_LID_GAIN]; 1 where it cannot be measured: a model without the lids' FAPs, no
    face in a render, or a network that sees no closure at all (frame 0's eyes closed)."""
    if any(eye.closing_fap not in scene.layout.faps for eye in EYES.values()):
        return 1.0
    closed = closed_upper_lids(scene, mapping)
    seen = []
    for params in (mapping, closed):
        landmarker.reset()
        found = landmarker(as_rgb(render(params)))
        if found is None:
            return 1.0
        seen.append(found)
    model_travel = float(np.sum(_model_gaps(scene, mapping) - _model_gaps(scene, closed)))
    network_travel = sum(
        _network_gap(contour(seen[0])) - _network_gap(contour(seen[1]))
        for contour in (lambda f: f.left_eye, lambda f: f.right_eye)
    )
    if network_travel * 2.0 * MAX_LID_GAIN <= model_travel:
        return 1.0
    return float(np.clip(model_travel / network_travel, 1.0, MAX_LID_GAIN))


def closed_upper_lids(scene: Scene, mapping: np.ndarray) -> np.ndarray:
    """``mapping`` with each upper lid's FAP raised until its middle meets the lower lid's
    (by bisection, both eyes at once; the lower lids stay)."""
    columns = [scene.layout.fap_index(eye.closing_fap) for eye in EYES.values()]
    closed = np.array(mapping, dtype=float)
    low, high = closed[columns], np.ones(len(columns))
    for _ in range(_CLOSING_STEPS):
        closed[columns] = (low + high) / 2
        still_open = _model_gaps(scene, closed) > 0.0
        low = np.where(still_open, closed[columns], low)
        high = np.where(still_open, high, closed[columns])
    closed[columns] = high
    return closed


def _model_gaps(scene: Scene, params: np.ndarray) -> np.ndarray:
    """Per eye (EYES' order), the upper lid's middle above the lower one's across the eye,
    in pixels."""
    projected = scene.camera.project(scene.vertices(params))
    points = [projected[[scene.model.feature_points[n] for n in eye[:4]]] for eye in EYES.values()]
    return np.array([_gap_pixels(*eye_points) for eye_points in points])


def _network_gap(contour: np.ndarray) -> float:
    """The same of the iris network's contour."""
    start, end = contour[list(EYE_CORNERS)]
    return _gap_pixels(contour[_UPPER], contour[_LOWER], start, end)


def _gap_pixels(upper, lower, start, end) -> float:
    normal, _width = across(start, end)
    return float((upper[:2] - lower[:2]) @ normal)


def landmark_rows(
    targets: LandmarkTargets,
    vertices: np.ndarray,
    vertex_jacobian: np.ndarray | VertexJacobian,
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
