"""The person's head: the generic head's feature points moved onto frame 0's landmarks.

The six shape parameters (``fapcodec.analysis.first_frame``) give the face's proportions;
the face mesh says where each of the person's lip contours, lids, brows, nose, chin and
cheeks is. This module moves the model's feature points (``Shape.points``, interpolated
over the surface by ``fapcodec.model.shape.PointWarp``) so that, at the parameters frame 0
is mapped at, each projects where the landmark marks the same feature. The texture mapping
then puts the person's lips on the model's lips, and a moving lip carries lip, not chin.

The mesh marks a feature where it was trained to, which is not exactly where the generic
head's builder put the feature vertex (its chin is painted, its brows sit on a ridge): the
landmark of each point is corrected by the offset between the two measured on the generic
head itself, rendered at its neutral placement, in units of its pupil distance along its
eye line; on the person the same offset is scaled by the person's pupil distance and
turned with their eye line.
"""

from __future__ import annotations

import numpy as np

from fapcodec.analysis.landmark_rows import LIDS, observed_points
from fapcodec.camera import Camera
from fapcodec.landmarks import MESH_FEATURE_POINTS, FaceLandmarker, Landmarks
from fapcodec.model import HeadModel
from fapcodec.model.shape import Shape, adapt_model
from fapcodec.params import SHAPE_POINT_LIMIT
from fapcodec.render.renderer import Renderer
from fapcodec.scene import Scene

# every point the mesh marks, but for the lids, whose mesh points barely follow the lids
# (the iris network's do: fapcodec.analysis.landmark_rows.LIDS)
LID_NAMES = tuple(name for name, *_ in LIDS)
MESH_SHAPE_POINTS = tuple(name for name in MESH_FEATURE_POINTS if name not in LID_NAMES)
# Moves of the points are refined this often: a feature vertex is the limit of its control
# point, which its neighbours' moves pull too, so one linear step leaves a part
FIT_STEPS = 4
_PROBE = 1.0  # mm: the move along each axis that measures the pixels' motion
PUPILS = ("3.5", "3.6")
# the fit puts the pupils on a face's within a few pixels (docs/ANALYSIS.md, "Real video"):
# a quarter of the eye distance off is another face, as re-acquisition judges a lost one
SAME_FACE_PUPILS = 0.25


def feature_landmarks(landmarks: Landmarks) -> dict[str, np.ndarray]:
    """The feature points the landmarks mark, frame pixels: the mesh's and the iris
    network's lids (as the landmark rows observe them) and the pupils."""
    points = observed_points(landmarks, MESH_SHAPE_POINTS)
    points["3.5"] = landmarks.left_iris[0, :2]
    points["3.6"] = landmarks.right_iris[0, :2]
    return points


def _eye_frame(points: dict[str, np.ndarray]) -> tuple[float, np.ndarray]:
    """The pupil distance and the rotation taking eye-line coordinates to the picture's."""
    line = points["3.5"] - points["3.6"]  # the person's right pupil is image-left
    distance = float(np.hypot(*line))
    c, s = line / distance
    return distance, np.array([[c, -s], [s, c]])


_OFFSETS: dict[tuple[str, int, int], dict[str, np.ndarray]] = {}


def mesh_offsets(model: HeadModel, camera: Camera) -> dict[str, np.ndarray]:
    """Per feature point, where the generic head's feature vertex lies from the landmark
    that marks it, in pupil distances along (x) and across (y) the eye line; computed on
    the neutral head once per model and picture size."""
    key = (model.fingerprint, camera.width, camera.height)
    if key not in _OFFSETS:
        neutral_camera = Camera.for_size(camera.width, camera.height)
        scene = Scene(model, neutral_camera)
        vertices = scene.vertices(model.layout.zeros())
        with Renderer(model, neutral_camera) as renderer:
            picture = renderer.render_colour(vertices)
        found = FaceLandmarker()(picture)
        if found is None:
            _OFFSETS[key] = {}
            return _OFFSETS[key]
        marked = feature_landmarks(found)
        distance, turn = _eye_frame(marked)
        _OFFSETS[key] = {
            name: turn.T
            @ (neutral_camera.project(vertices[model.feature_points[name]]) - xy)
            / distance
            for name, xy in marked.items()
            if name in model.feature_points
        }
    return _OFFSETS[key]


def feature_targets(
    model: HeadModel, camera: Camera, landmarks: Landmarks
) -> dict[str, np.ndarray]:
    """Where the person's feature vertices are in frame 0: the landmarks, corrected by the
    generic head's offsets (``mesh_offsets``)."""
    marked = feature_landmarks(landmarks)
    offsets = mesh_offsets(model, camera)
    distance, turn = _eye_frame(marked)
    return {
        name: xy + distance * (turn @ offsets[name])
        for name, xy in marked.items()
        if name in offsets
    }


def fit_feature_points(
    model: HeadModel,
    camera: Camera,
    shape: Shape,
    params: np.ndarray,
    targets: dict[str, np.ndarray],
) -> Shape:
    """``shape`` with its feature points moved so that the adapted head at ``params``
    projects each feature point onto its pixel in ``targets`` (``feature_targets`` of
    frame 0's landmarks). The pose stays the first-frame fit's: refitted to all the points,
    it took the proportions' misfit for a turn and tracked worse (docs/ANALYSIS.md)."""
    names = list(targets)
    if not names:
        return shape
    rows = np.array([model.feature_points[name] for name in names])
    wanted = np.array([targets[name] for name in names])
    if not _same_face(model, camera, shape, params, targets):
        return shape
    moves = np.zeros((len(names), 2))

    def projected(moves_mm: np.ndarray) -> np.ndarray:
        points = tuple(
            (name, float(dx), float(dy)) for name, (dx, dy) in zip(names, moves_mm, strict=True)
        )
        scene = Scene(adapt_model(model, Shape(shape.values, points)), camera)
        return camera.project(scene.vertices(params)[rows])

    for _ in range(FIT_STEPS):
        now = projected(moves)
        # pixels per mm of every point's move along x and y (all points moved together:
        # the interpolation then moves each feature vertex by the move itself)
        along = np.stack(
            [(projected(moves + _PROBE * axis) - now) / _PROBE for axis in np.eye(2)], axis=2
        )
        step = np.linalg.solve(along, (wanted - now)[:, :, None])[:, :, 0]
        moves = np.clip(moves + step, _PROBE - SHAPE_POINT_LIMIT, SHAPE_POINT_LIMIT - _PROBE)
    points = tuple(
        (name, float(dx), float(dy)) for name, (dx, dy) in zip(names, moves, strict=True)
    )
    return Shape(shape.values, points)


def _same_face(model, camera, shape, params, targets) -> bool:
    """Whether the landmarks' pupils lie where the fitted head's are, within
    SAME_FACE_PUPILS of the eye distance: the mesh may have found another face than the
    fit (Haar's), and moving the head's points onto it would tear the head. Targets without
    the pupils are taken as given."""
    if not all(name in targets for name in PUPILS):
        return True
    rows = [model.feature_points[name] for name in PUPILS]
    fitted = camera.project(Scene(adapt_model(model, shape), camera).vertices(params)[rows])
    seen = np.array([targets[name] for name in PUPILS])
    distance = float(np.hypot(*(seen[0] - seen[1])))
    return float(np.hypot(*(fitted - seen).T).max()) < SAME_FACE_PUPILS * distance
