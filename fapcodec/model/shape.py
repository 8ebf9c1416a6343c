"""Shape adaptation: the generic head warped to one person's proportions.

The paper's real-video experiment uses a laser scan of the person; we have one generic head
and adapt it with a few shape parameters estimated from the first frame (and carried in
the bitstream, so the decoder builds the same head). Each parameter is a smooth warp of
the model frame (x the face's left, y up, z out of the face; mm, origin at the skull
centre): two relative scales of the whole head, and mm shifts of the eye, nose and mouth
regions with Gaussian fall-off, so the surface stays smooth. Rigid parts (eyeballs, teeth,
the mouth cavity) move with the region they sit in, and the pivots of the FAP rotations
(eyelids about the eyeball centre, the jaw) are warped with the same function, so every
FAP means the same motion on the adapted head. FAPUs are recomputed from the warped
feature points, as MPEG-4 defines them on the person's face.

On top of the six, a shape may move feature points one by one (``Shape.points``: the
person's lips, lids, brows, nose and chin where the face mesh sees them): the moves are
interpolated over the surface by Gaussians around each point, each as wide as its
neighbourhood is, so that a dense cluster (the lips) moves in detail and the face between
the clusters follows smoothly (``PointWarp``, docs/MODEL.md).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from fapcodec.errors import InputError
from fapcodec.model.assets import HeadModel, Rotation
from fapcodec.params import (
    SHAPE_LIMITS,
    SHAPE_NAMES,
    SHAPE_PARAMETERS,
    shape_points_problem,
    shape_problem,
)

# Regional shifts move a core rigidly (so eyelids stay on their eyeball and lips on their
# teeth) and fall off as a Gaussian beyond it: (core radius, fall-off sigma), mm
EYE_REGION, NOSE_REGION, MOUTH_REGION = (16.0, 12.0), (8.0, 10.0), (27.0, 14.0)
RIGID_IN_REGION = {"eyeball_l": "eye_l", "eyeball_r": "eye_r", "teeth_upper": "mouth"}
RIGID_IN_REGION |= {"teeth_lower": "mouth", "mouth_cavity": "mouth"}
# Each moved point's Gaussian: its sigma is this part of the distance to the nearest other
# moved point, within POINT_SIGMA_RANGE mm (narrow enough that the two lips move apart,
# wide enough that the skin between the lips' and the eyes' points moves smoothly)
POINT_SIGMA_PER_SPACING, POINT_SIGMA_RANGE = 0.75, (2.0, 10.0)
# Rigid parts move with the point they sit behind: the eyeballs with the pupils, the teeth
# with their lip's inner middle, the cavity with both (the mean)
RIGID_WITH_POINTS = {"eyeball_l": ("3.5",), "eyeball_r": ("3.6",), "teeth_upper": ("2.2",)}
RIGID_WITH_POINTS |= {"teeth_lower": ("2.3",), "mouth_cavity": ("2.2", "2.3")}


@dataclass(frozen=True)
class Shape:
    """Values of :data:`SHAPE_PARAMETERS`, in that order; all zero is the generic head."""

    values: tuple[float, ...] = (0.0,) * len(SHAPE_PARAMETERS)
    # (feature point, dx, dy): moves of single feature points in the model frame's x and y
    # (mm), after the values' warp, each point at most once
    points: tuple[tuple[str, float, float], ...] = ()

    def __post_init__(self):
        problem = shape_problem(self.values) or shape_points_problem(self.points)
        if problem:
            raise InputError(f"the {problem}")

    @classmethod
    def clipped(cls, values) -> Shape:
        return cls(tuple(float(v) for v in np.clip(values, -SHAPE_LIMITS, SHAPE_LIMITS)))

    @property
    def is_generic(self) -> bool:
        return not any(self.values) and not self.points

    def as_dict(self) -> dict[str, float]:
        return dict(zip(SHAPE_NAMES, self.values, strict=True))


class ShapeWarp:
    """The warp of one shape over the generic model; ``apply`` maps model-frame points."""

    def __init__(self, model: HeadModel, shape: Shape):
        self.shape = shape
        features = model.feature_positions()
        self.eyes = (features["3.5"], features["3.6"])  # the eyes' centres (pupils), l/r
        self.nose = features["9.3"]
        self.mouth = 0.5 * (features["8.3"] + features["8.4"])
        # Rigid parts follow their region's centre: their control points get its weight.
        self.rigid_region = np.full(len(model.control_points), "", dtype=object)
        # ... and move as the feature points they sit behind do (RIGID_WITH_POINTS)
        self.rigid_part = np.full(len(model.control_points), "", dtype=object)
        for k, name in enumerate(model.object_names):
            if name in RIGID_IN_REGION:
                corners = np.unique(model.triangles[model.triangle_object == k])
                self.rigid_region[corners] = RIGID_IN_REGION[name]
                self.rigid_part[corners] = name
        self.point_warp = PointWarp(model, shape.points)
        control = model.control_points
        self.part_moves = {
            part: np.mean(
                self.point_warp.at(control[[model.feature_points[n] for n in refs]], False), 0
            )
            for part, refs in RIGID_WITH_POINTS.items()
        }

    def apply(
        self,
        points: np.ndarray,
        rigid_region: np.ndarray | None = None,
        rigid_part: np.ndarray | None = None,
    ) -> np.ndarray:
        """The warped points; ``rigid_region`` names, per point, a region it moves with
        rigidly ('' for none), e.g. the eyeball of a control point, and ``rigid_part`` the
        rigid part whose feature-point move it takes ('' for none)."""
        width, height, separation, eye_up, nose_up, mouth_up = self.shape.values
        p = np.asarray(points, dtype=float)
        regions = np.full(len(p), "", dtype=object) if rigid_region is None else rigid_region
        eye_l = self._weight(p, self.eyes[0], EYE_REGION, regions == "eye_l")
        eye_r = self._weight(p, self.eyes[1], EYE_REGION, regions == "eye_r")
        nose = self._weight(p, self.nose, NOSE_REGION, np.zeros(len(p), bool))
        mouth = self._weight(p, self.mouth, MOUTH_REGION, regions == "mouth")
        shift = np.zeros_like(p)
        shift[:, 0] = 0.5 * separation * (eye_l - eye_r)
        shift[:, 1] = eye_up * np.maximum(eye_l, eye_r) + nose_up * nose + mouth_up * mouth
        warped = p + shift
        warped[:, 0] *= 1.0 + width
        warped[:, 1] *= 1.0 + height  # about y = 0, the eyes' height
        if self.shape.points:
            moves = self.point_warp.at(p)
            if rigid_part is not None:
                for part, move in self.part_moves.items():
                    moves[rigid_part == part] = move
            warped += moves
        return warped

    @staticmethod
    def _weight(points, centre, region, rigid) -> np.ndarray:
        """1 within the region's core (in the face's plane x, y) and on rigid parts, a
        Gaussian fall-off outside. Only points in front of the skull centre take part:
        the back of the head keeps its shape."""
        core, sigma = region
        distance = np.linalg.norm(points[:, :2] - centre[:2], axis=1)
        outside = np.maximum(distance - core, 0.0)
        front = np.clip(points[:, 2] / 40.0, 0.0, 1.0)
        return np.where(rigid, 1.0, np.exp(-(outside**2) / (2.0 * sigma**2)) * front)


class PointWarp:
    """The interpolation of ``points`` (name, dx, dy) over the generic ``model``: ``at``
    gives the move of model-frame points at their generic positions."""

    def __init__(self, model: HeadModel, points):
        missing = [name for name, *_ in points if name not in model.feature_points]
        if missing:
            raise InputError(f"the shape moves feature point {missing[0]}, not in the model")
        # at the feature points' control points, which then move exactly by their moves
        control = model.control_points
        self.anchors = np.array(
            [control[model.feature_points[name], :2] for name, *_ in points]
        ).reshape(-1, 2)
        moves = np.array([move for _, *move in points], dtype=float).reshape(-1, 2)
        self.sigma = np.zeros(len(self.anchors))
        self.weights = np.zeros((0, 2))
        if len(self.anchors):
            spacing = np.linalg.norm(self.anchors[:, None] - self.anchors[None], axis=2)
            np.fill_diagonal(spacing, np.inf)
            nearest = spacing.min(axis=1) if len(self.anchors) > 1 else np.full(1, np.inf)
            self.sigma = np.clip(POINT_SIGMA_PER_SPACING * nearest, *POINT_SIGMA_RANGE)
            # the Gaussians' weights that move every point exactly by its move
            self.weights = np.linalg.solve(self._gaussians(self.anchors), moves)

    def _gaussians(self, xy: np.ndarray) -> np.ndarray:
        squared = np.sum((xy[:, None] - self.anchors[None]) ** 2, axis=2)
        return np.exp(-squared / (2.0 * self.sigma**2))

    def at(self, points: np.ndarray, front_only: bool = True) -> np.ndarray:
        """(n, 3) moves of model-frame ``points``; only points in front of the skull centre
        move (weight clip(z / 40 mm, 0, 1), as the regions'), unless ``front_only`` is
        False (a rigid part's reference point)."""
        p = np.asarray(points, dtype=float).reshape(-1, 3)
        move = np.zeros_like(p)
        move[:, :2] = self._gaussians(p[:, :2]) @ self.weights
        if front_only:
            move *= np.clip(p[:, 2] / 40.0, 0.0, 1.0)[:, None]
        return move


def adapt_model(model: HeadModel, shape: Shape) -> HeadModel:
    """``model`` with its control points and FAP rotation pivots warped by ``shape``.

    The result keeps the generic model's name and fingerprint (a stream records the generic
    model and the shape) and its spline basis, which depends on the topology only."""
    if shape.is_generic:
        return model
    warp = ShapeWarp(model, shape)
    control_points = warp.apply(model.control_points, warp.rigid_region, warp.rigid_part)
    tables = {
        fap: dataclasses.replace(
            table,
            rotations=tuple(
                dataclasses.replace(r, pivot=_warp_pivot(warp, r)) for r in table.rotations
            ),
        )
        for fap, table in model.fap_tables.items()
    }
    adapted = dataclasses.replace(model, control_points=control_points, fap_tables=tables)
    adapted.__dict__["basis"] = model.basis  # cached_property: same topology, same N
    return adapted


def _warp_pivot(warp: ShapeWarp, rotation: Rotation) -> np.ndarray:
    """A pivot moves rigidly with the points it turns when they are a rigid part."""
    regions = set(warp.rigid_region[rotation.indices])
    region = regions.pop() if len(regions) == 1 else ""
    parts = set(warp.rigid_part[rotation.indices])
    part = parts.pop() if len(parts) == 1 else ""
    return warp.apply(
        rotation.pivot[None], np.array([region], dtype=object), np.array([part], dtype=object)
    )[0]
