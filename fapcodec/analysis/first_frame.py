"""Fitting the generic head to the person in the first frame (real video).

The paper starts from a laser scan placed by hand; we start from the picture. The face
points come from dense landmarks (``fapcodec.analysis.landmark_points``: pupils, lip
corners, eye corners, lips, nose tip and chin), from the user (eye centres and mouth
corners, the ``init_points``), or, where the face mesh finds no face, from OpenCV's Haar
cascades here: the face box and the eyes (where they find no eye pair, the eyes go where
they are in a face box on average), the mouth line the darkest row of the lower face. A
small Gauss-Newton fit finds the camera (its focal length and principal point put the
neutral head on the face, wherever it is in the picture), the head translation and roll
(with the landmarks, pitch and yaw too) and the shape parameters of
``fapcodec.model.shape`` that project the model's feature points onto them. A Haar face
box enters through where the detector puts it on the generic head itself (rendered at the
neutral placement), so no box-to-face convention is assumed.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field

import cv2
import numpy as np

from fapcodec.camera import Camera, Placement
from fapcodec.errors import InputError
from fapcodec.model import HeadModel
from fapcodec.model.shape import SHAPE_NAMES, Shape, ShapeWarp, adapt_model
from fapcodec.params import TRANSLATIONS
from fapcodec.render.renderer import Renderer
from fapcodec.scene import Scene

EYES, LIP_CORNERS = ("3.5", "3.6"), ("8.3", "8.4")  # the face's left first
ROLL_FAP = 50
TURN_FAPS = (48, 49)  # head pitch and yaw
# Measurement noise of each kind of point, in pixels at CIF, or as a fraction of the face
# box for its edges (a Haar box is placed to about a tenth of its size)
EYE_SIGMA, MOUTH_SIGMA, USER_SIGMA, BOX_SIGMA = 2.0, 3.0, 1.0, 0.08
# Prior spread of each shape parameter (the same order as SHAPE_PARAMETERS); nose height
# has no measurement and follows the eyes and the mouth, between which it sits.
SHAPE_PRIOR = {"face_width": 0.08, "face_height": 0.08, "eye_separation": 4.0}
SHAPE_PRIOR |= {"eye_height": 4.0, "mouth_height": 4.0}
# Landmarks' spread as a part of the eye distance: the networks see every face scaled to
# one crop, so their error scales with the face; the pupils (iris network) are the surest,
# the chin (an outline without a shading edge on many faces) the least
LANDMARK_PUPIL_SIGMA, LANDMARK_SIGMA, LANDMARK_CHIN_SIGMA = 0.02, 0.04, 0.1
NOSE_HEIGHT_PRIOR = 4.0  # mm, where the nose tip is seen
GAUSS_NEWTON_STEPS = 12
# finite-difference steps of the fitted pose: tx, ty, tz (mm), roll (range units)
POSE_DIFFERENCES = (0.1, 0.1, 1.0, 1e-4)
# Where OpenCV's frontal-face cascade puts a face's eyes in its box, with spreads: the
# cascade was trained on boxes aligned to the eyes, so the proportions are the detector's,
# not one person's, and the spreads cover faces' own variation
EYE_DISTANCE_PER_BOX, EYE_DISTANCE_SPREAD = 0.38, 0.05
EYE_HEIGHT_SPREAD, EYE_CENTRE_SPREAD = 0.08, 0.08
EYE_PAIR_MISFIT = 4.0  # squared spreads, summed (two spreads off)
# Where the eye cascades find no pair, the eyes go where the face cascade puts them on
# average: their midpoint across and down the box and their distance, as parts of the
# box's width and height (the detector's proportions, as above), trusted to this part of
# the box's width
EYES_IN_BOX = (0.49, 0.40, 0.365)
BOX_EYE_SIGMA = 0.03
FACE_WIDTH_PER_EYE_DISTANCE = 2.3
# where no face is found, the user can give it (the option ``init_points``)
INIT_POINTS_HINT = "give the eye centres and mouth corners"


@dataclass(frozen=True)
class FacePoints:
    """Where the face is in a picture, in pixels (x right, y down); image-left first."""

    eyes: tuple[tuple[float, float], tuple[float, float]]
    mouth: tuple[tuple[float, float], ...]  # the two lip corners, or the mouth centre alone
    box: tuple[float, float, float, float] | None = None  # x, y, width, height (Haar)
    # "landmarks" (the face mesh), "detected" (Haar), "given" (by the user), "face box"
    # (Haar's box alone, the eyes where they sit in it on average)
    source: str = "detected"
    # more of the model's feature points (MPEG-4 names) where the landmarks put them
    features: dict[str, tuple[float, float]] = field(default_factory=dict)

    @property
    def eye_distance(self) -> float:
        (lx, ly), (rx, ry) = self.eyes
        return float(np.hypot(rx - lx, ry - ly))


@dataclass(frozen=True)
class FirstFrameFit:
    shape: Shape
    params: np.ndarray  # the first frame's parameters on the adapted model
    camera: Camera
    points: FacePoints
    rms_error: float  # pixels, of the eye centres after the fit

    @property
    def face_width(self) -> float:
        """The face's width in pixels, from its eye distance (a face is about 2.3 eye
        distances wide between the cheeks; the generic head: 147 mm against 64 mm)."""
        (lx, ly), (rx, ry) = self.points.eyes
        return FACE_WIDTH_PER_EYE_DISTANCE * float(np.hypot(rx - lx, ry - ly))


def parse_init_points(text: str) -> FacePoints:
    """``--init-points``: eight numbers, the eye centres then the mouth corners, each pair
    x,y in pixels of the analysed picture, image-left first."""
    try:
        numbers = [float(v) for v in text.replace(";", ",").split(",")]
    except ValueError:
        numbers = []
    if len(numbers) != 8 or not np.all(np.isfinite(numbers)):
        raise InputError(
            f"the face points '{text}' are not 8 numbers: left eye x,y, right eye x,y, "
            "left mouth corner x,y, right mouth corner x,y (image left first, pixels)",
            options=("init_points",),
        )
    p = [(numbers[k], numbers[k + 1]) for k in range(0, 8, 2)]
    if not (p[0][0] < p[1][0] and p[2][0] < p[3][0]):
        raise InputError(
            "the face points give the image-left eye and mouth corner first",
            options=("init_points",),
        )
    return FacePoints(eyes=(p[0], p[1]), mouth=(p[2], p[3]), source="given")


def _cascade(name: str) -> cv2.CascadeClassifier:
    cascade = cv2.CascadeClassifier(cv2.data.haarcascades + name)
    if cascade.empty():
        raise InputError(f"OpenCV's Haar cascade {name} is missing (opencv-python-headless < 5)")
    return cascade


@functools.cache
def _cascades():
    return (
        _cascade("haarcascade_frontalface_default.xml"),
        _cascade("haarcascade_eye.xml"),
        _cascade("haarcascade_eye_tree_eyeglasses.xml"),
    )


def detect_face_box(gray: np.ndarray) -> tuple[int, int, int, int] | None:
    """The largest frontal face (Haar), or None."""
    face, _, _ = _cascades()
    smallest = max(24, min(gray.shape) // 8)
    faces = face.detectMultiScale(gray, 1.1, 5, minSize=(smallest, smallest))
    if not len(faces):
        return None
    return tuple(int(v) for v in max(faces, key=lambda f: f[2] * f[3]))


def detect_face_points(picture: np.ndarray) -> FacePoints | None:
    """Face box, eye centres and mouth centre in an RGB picture or a luma picture (HxW on
    the 16..235 scale, as ``Video.frames_luma``), or None without a face. Where the eye
    cascades find no pair, the eyes are placed by the box alone (``source`` "face box")."""
    if picture.ndim == 3:
        gray = cv2.cvtColor(np.ascontiguousarray(picture), cv2.COLOR_RGB2GRAY)
    else:  # to the full range RGB2GRAY gives, so the cascades see what frame 0's fit saw
        gray = np.clip(np.rint((picture - 16.0) * (255.0 / 219.0)), 0, 255).astype(np.uint8)
    box = detect_face_box(gray)
    if box is None:
        return None
    eyes, source = _detect_eyes(gray, box), "detected"
    if eyes is None:  # closed or hidden eyes, or too few pixels for the eye cascades
        eyes, source = _eyes_in_box(box), "face box"
    return FacePoints(eyes=eyes, mouth=(_mouth_centre(gray, eyes),), box=box, source=source)


def _eyes_in_box(box) -> tuple[tuple[float, float], tuple[float, float]]:
    """Where a face's eyes are in its Haar box, on average (EYES_IN_BOX)."""
    x, y, w, h = box
    across, down, apart = EYES_IN_BOX
    cx, cy = x + across * w, y + down * h
    return (cx - apart * w / 2, cy), (cx + apart * w / 2, cy)


def _detect_eyes(gray, box):
    """The eye pair in the band of the face box where eyes are, searched enlarged (the
    cascades need about 20 pixels per eye): one eye in each half, the largest each, of
    the plain eye cascade or else of the one for eyes behind glasses. A pair that does not
    fit a face (:func:`_eye_pair_misfit`) gives way to the best fitting pair of all their
    candidates."""
    x, y, w, h = box
    top, bottom = y + h // 5, y + (3 * h) // 5
    band = gray[top:bottom, x : x + w]
    scale = max(1.5, 300.0 / w)
    band = cv2.resize(band, None, fx=scale, fy=scale, interpolation=cv2.INTER_CUBIC)
    _, eye, eye_glasses = _cascades()
    candidates = []
    for cascade in (eye, eye_glasses):
        found = cascade.detectMultiScale(band, 1.05, 3, minSize=(band.shape[1] // 8,) * 2)
        centres = [
            ((ex + ew / 2) / scale + x, (ey + eh / 2) / scale + top, ew) for ex, ey, ew, eh in found
        ]
        candidates += centres
        left = [c for c in centres if c[0] < x + 0.5 * w]
        right = [c for c in centres if c[0] >= x + 0.5 * w]
        if left and right:
            pair = [max(side, key=lambda c: c[2])[:2] for side in (left, right)]
            if _eye_pair_misfit(pair, box) <= EYE_PAIR_MISFIT:
                return tuple((float(cx), float(cy)) for cx, cy in pair)
    left = [c[:2] for c in candidates if c[0] < x + 0.5 * w]
    right = [c[:2] for c in candidates if c[0] >= x + 0.5 * w]
    if not (left and right):
        return None
    pair = min(((a, b) for a in left for b in right), key=lambda p: _eye_pair_misfit(p, box))
    return tuple((float(cx), float(cy)) for cx, cy in pair)


def _eye_pair_misfit(pair, box) -> float:
    """How far two eye candidates are from a face's eyes in its Haar box, in squared spreads
    summed: their distance from EYE_DISTANCE_PER_BOX of the box's width, their height
    difference (a rolled head), the offset of their midpoint from the box's centre line.
    The largest candidate of each half can be a glasses frame's corner; the pair that
    fits a face's proportions is not."""
    (lx, ly), (rx, ry) = pair
    x, _, w, _ = box
    distance = np.hypot(rx - lx, ry - ly) / w
    return float(
        ((distance - EYE_DISTANCE_PER_BOX) / EYE_DISTANCE_SPREAD) ** 2
        + ((ry - ly) / (EYE_HEIGHT_SPREAD * w)) ** 2
        + (((lx + rx) / 2 - (x + w / 2)) / (EYE_CENTRE_SPREAD * w)) ** 2
    )


def _mouth_centre(gray, eyes) -> tuple[float, float]:
    """The lip line: the darkest row of a band about one eye distance below the eyes
    (on the generic head, and on most faces, the mouth is 0.9-1.1 eye distances below)."""
    (lx, ly), (rx, ry) = eyes
    distance = float(np.hypot(rx - lx, ry - ly))
    cx, cy = (lx + rx) / 2.0, (ly + ry) / 2.0
    rows = np.arange(int(cy + 0.8 * distance), int(cy + 1.25 * distance) + 1)
    half = int(0.25 * distance)
    columns = slice(max(int(cx) - half, 0), int(cx) + half + 1)
    rows = rows[(rows >= 0) & (rows < gray.shape[0])]
    if not len(rows):
        return cx, cy + distance
    profile = cv2.GaussianBlur(gray.astype(np.float32), (0, 0), 1.0)[rows, columns].mean(axis=1)
    return cx, float(rows[int(np.argmin(profile))])


def fit_first_frame(model: HeadModel, width: int, height: int, points: FacePoints) -> FirstFrameFit:
    """Camera, translation, roll and shape that put the model's feature points on
    ``points`` in a picture of ``width`` x ``height``; with the landmarks' feature points
    (nose, chin, eye corners), the head's pitch and yaw too."""
    camera = fitted_camera(model, width, height, points)
    layout = model.layout
    params = layout.zeros()
    roll = layout.fap_index(ROLL_FAP)
    # roll first; pitch and yaw only where points off the eyes' and mouth's line show them
    rotations = [roll, *(layout.fap_index(f) for f in TURN_FAPS if points.features)]
    pose = len(TRANSLATIONS) + len(rotations)
    priors = dict(SHAPE_PRIOR)
    sees_nose = "9.3" in points.features
    if sees_nose:
        priors["nose_height"] = NOSE_HEIGHT_PRIOR
    prior_sigma = np.array([priors.get(name, np.inf) for name in SHAPE_NAMES])
    fitted = [k for k, s in enumerate(prior_sigma) if np.isfinite(s)]
    feature_sigma = {
        name: (LANDMARK_CHIN_SIGMA if name == "2.1" else LANDMARK_SIGMA) * points.eye_distance
        for name in points.features
    }
    box_reference = _box_on_generic_head(model, camera) if points.box is not None else None

    def unknowns_to(x):
        p = params.copy()
        p[: len(TRANSLATIONS)] = x[: len(TRANSLATIONS)]
        p[rotations] = x[len(TRANSLATIONS) : pose]
        shape_values = np.zeros(len(SHAPE_NAMES))
        shape_values[fitted] = x[pose:]
        index = {n: k for k, n in enumerate(SHAPE_NAMES)}
        if not sees_nose:  # it sits between the eyes and the mouth
            shape_values[index["nose_height"]] = 0.5 * (
                shape_values[index["eye_height"]] + shape_values[index["mouth_height"]]
            )
        return p, Shape.clipped(shape_values)

    def residuals(x):
        p, shape = unknowns_to(x)
        predicted = _project_features(model, camera, shape, p, box_reference, points.features)
        r = [(predicted["eyes"] - np.array(points.eyes)).ravel() / _eye_sigma(points)]
        if len(points.mouth) == 2:
            corner_sigma = (
                LANDMARK_SIGMA * points.eye_distance if points.source == "landmarks" else USER_SIGMA
            )
            r.append((predicted["corners"] - np.array(points.mouth)).ravel() / corner_sigma)
        else:
            r.append((predicted["mouth"] - np.array(points.mouth[0])) / MOUTH_SIGMA)
        if points.box is not None:
            bx, by, bw, bh = points.box
            edges = np.array([bx, bx + bw, by, by + bh], float)
            r.append((predicted["box"] - edges) / (BOX_SIGMA * np.array([bw, bw, bh, bh])))
        for name, seen in points.features.items():
            r.append((predicted["features"][name] - np.array(seen)) / feature_sigma[name])
        r.append(x[pose:] / prior_sigma[fitted])
        return np.concatenate(r)

    x = np.concatenate([params[: len(TRANSLATIONS)], params[rotations], np.zeros(len(fitted))])
    turns = np.full(len(rotations) - 1, POSE_DIFFERENCES[-1])
    differences = np.concatenate([POSE_DIFFERENCES, turns, np.full(len(fitted), 1e-3)])
    p, shape = unknowns_to(gauss_newton(residuals, x, differences))
    predicted = _project_features(model, camera, shape, p, None, {})
    observed = np.array(points.eyes)
    error = np.sqrt(np.mean(np.sum((predicted["eyes"] - observed) ** 2, axis=1)))
    if np.any(np.abs(p) > layout.limits):
        if points.source == "given":
            raise InputError(
                "the face points place the face too far from the camera's centre or too "
                "close/far to be fitted: they are the eye centres, then the mouth corners, "
                "image-left first, in pixels of the analysed picture",
                options=("init_points",),
            )
        if points.source == "landmarks":  # the mesh found it: only the points are left
            raise InputError(
                "the face the face mesh found in the first frame cannot be fitted (too far "
                "from the camera's centre, too close/far or turned too far, such as on its "
                f"side); {INIT_POINTS_HINT}",
                options=("init_points",),
            )
        raise InputError(
            "the face found in the first frame cannot be fitted (too far from the camera's "
            f"centre or too close/far); {INIT_POINTS_HINT}, or find it with the face mesh, "
            "which fits a face anywhere in the picture",
            options=("init_points", "face_points"),
        )
    return FirstFrameFit(shape, p, camera, points, float(error))


def _eye_sigma(points: FacePoints) -> float:
    # eyes placed by the box repeat the box's edges, which the fit also takes: they only
    # add where a face's eyes usually sit in its box, hence the loose spread
    if points.source == "given":
        return USER_SIGMA
    if points.source == "face box":
        return BOX_EYE_SIGMA * points.box[2]
    if points.source == "landmarks":
        return LANDMARK_PUPIL_SIGMA * points.eye_distance
    return EYE_SIGMA


def _neutral_eye_depth(model: HeadModel) -> float:
    return float(Placement.neutral().to_camera(model.feature_positions()[EYES[0]])[2])


def fitted_camera(model: HeadModel, width: int, height: int, points: FacePoints) -> Camera:
    """The camera that shows the generic head at its neutral placement where the face is:
    its focal length gives the observed eye distance (a real face may be nearer or farther
    than the neutral placement); with landmarks, its principal point puts the neutral eyes
    on the observed ones (a face may sit anywhere in the picture, as in a crop of a wider
    view), else it is the picture's centre. Both go into the stream's header, so the head
    translation stays small and within its coded range."""
    features = model.feature_positions()
    eye_mm = float(np.linalg.norm(features[EYES[0]] - features[EYES[1]]))
    eye_pixels = max(points.eye_distance, 4.0)
    focal = eye_pixels * _neutral_eye_depth(model) / eye_mm
    centred = Camera(width, height, focal, focal, (width - 1) / 2.0, (height - 1) / 2.0)
    if points.source != "landmarks":
        return centred
    placement = Placement.neutral()
    neutral_eyes = centred.project(
        np.stack([placement.to_camera(features[name]) for name in EYES])
    ).mean(axis=0)
    shift = np.mean(points.eyes, axis=0) - neutral_eyes
    # within what a stream's header may carry
    x0 = float(np.clip(centred.X0 + shift[0], -width + 1, 2 * width - 1))
    y0 = float(np.clip(centred.Y0 + shift[1], -height + 1, 2 * height - 1))
    return Camera(width, height, focal, focal, x0, y0)


def gauss_newton(residuals, x: np.ndarray, differences) -> np.ndarray:
    """Up to GAUSS_NEWTON_STEPS Gauss-Newton steps on ``residuals(x)``, derivatives by
    forward differences of ``differences``; stops once no unknown moves by a hundredth of
    its difference."""
    differences = np.asarray(differences, dtype=float)
    for _ in range(GAUSS_NEWTON_STEPS):
        r = residuals(x)
        jacobian = np.stack(
            [(residuals(x + e) - r) / e[k] for k, e in enumerate(np.diag(differences))],
            axis=1,
        )
        update = np.linalg.lstsq(jacobian, -r, rcond=None)[0]
        x = x + update
        if np.max(np.abs(update) / differences) < 1e-2:
            break
    return x


def feature_pixels(scene: Scene, params: np.ndarray) -> np.ndarray:
    """(4, 2) pixels of the eyes (FDP 3.5/3.6) and then the lip corners (8.3/8.4), each
    pair image-left first."""
    rows = [scene.model.feature_points[name] for name in (*EYES, *LIP_CORNERS)]
    # a feature point is the limit of its control point (rendered vertex i <-> control i)
    pixels = scene.camera.project(scene.model.basis.N[rows] @ scene.control_points(params))
    eyes, corners = pixels[:2], pixels[2:]
    return np.vstack([eyes[np.argsort(eyes[:, 0])], corners[np.argsort(corners[:, 0])]])


def _project_features(model, camera, shape, params, box_reference, names) -> dict[str, np.ndarray]:
    """Image positions of the eyes, lip corners, mouth centre, face-box edges and the
    feature points ``names``."""
    scene = Scene(adapt_model(model, shape), camera)
    pixels = feature_pixels(scene, params)
    eyes, corners = pixels[:2], pixels[2:]
    result = {"eyes": eyes, "corners": corners, "mouth": corners.mean(axis=0)}
    if names:
        rows = [scene.model.feature_points[name] for name in names]
        seen = camera.project(scene.model.basis.N[rows] @ scene.control_points(params))
        result["features"] = dict(zip(names, seen, strict=True))
    if box_reference is not None:
        # the box edges as points on the face plane, carried by the pose and the scales
        # (the roll of a few degrees that the fit allows moves them little)
        box_points = ShapeWarp(model, shape).apply(box_reference) + params[: len(TRANSLATIONS)]
        box_pixels = camera.project(scene.placement.to_camera(box_points))
        result["box"] = np.array(
            [box_pixels[0, 0], box_pixels[1, 0], box_pixels[2, 1], box_pixels[3, 1]]
        )
    return result


_GENERIC_BOXES: dict[tuple[str, int, int], np.ndarray] = {}


def _box_on_generic_head(model: HeadModel, camera: Camera) -> np.ndarray:
    """Model-frame points of the face box's left, right, top and bottom edge centres where
    the Haar detector puts the box on the generic head at the neutral placement (computed
    once per model and picture size)."""
    key = (model.fingerprint, camera.width, camera.height)
    if key not in _GENERIC_BOXES:
        neutral_camera = Camera.for_size(camera.width, camera.height)
        scene = Scene(model, neutral_camera)
        with Renderer(model, neutral_camera) as renderer:
            rgb = renderer.render_colour(scene.vertices(model.layout.zeros()))
        box = detect_face_box(cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY))
        if box is None:
            raise InputError("the Haar face detector does not find the generic head itself")
        x, y, w, h = box
        edges = np.array(
            [[x, y + h / 2], [x + w, y + h / 2], [x + w / 2, y], [x + w / 2, y + h]], float
        )
        depth = _neutral_eye_depth(model)
        xn, yn = neutral_camera.normalised(edges).T
        # eq. (2) inverted at the eyes' depth: x = -Xn z, y = -Yn z
        points = np.column_stack([-xn * depth, -yn * depth, np.full(4, depth)])
        placement = scene.placement
        _GENERIC_BOXES[key] = (points - placement.translation) @ placement.rotation
    return _GENERIC_BOXES[key]
