"""Build fapcodec's generic head model (``make model`` writes ``models/generic/``).

Everything here is made by the project: a procedural adult head in millimetres whose control
mesh follows the face (rings around eyes and mouth, rows along brows and nose, a coarse
skull), eyeballs, teeth, a mouth cavity, a neck with shoulders, the FAP tables of eq. (5)
and a painted texture. The output format is documented in docs/MODEL.md; the library reads
it with :func:`fapcodec.model.load_model`, which validates it. Deterministic: the same
script always writes the same bytes.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import cv2
import numpy as np
from scipy.spatial import ConvexHull

from fapcodec.model.fapu import compute_fapus
from fapcodec.model.subdivision import spline_basis
from fapcodec.params import DIRECTION_VECTORS, FAPS

# Head ellipsoid half-axes (width, height, depth) and facial layout, model frame (mm):
# x the face's left, y up, z out of the face; origin at the centre of the skull.
A, B, C = 76.0, 115.0, 95.0
EYE_X, EYE_Y = 32.0, 0.0
EYE_HALF_WIDTH = 14.5
EYEBALL_RADIUS = 12.0
EYEBALL_Z = 68.0
MOUTH_Y = -62.0
MOUTH_HALF_WIDTH = 24.0
NECK_PIVOT = np.array([0.0, -70.0, -20.0])  # feature point 7.1, top of the spine
JAW_HINGE = np.array([0.0, -30.0, -5.0])
SUBDIVISION_LEVELS = 2

# Texture atlas: the skin chart is the left square, the small charts sit in a right column.
ATLAS_W, ATLAS_H = 1280, 1024
SKIN_CELL = (0, 0, 1024, 1024)
EYE_CELL = (1024, 0, 256, 256)
TEETH_CELL = (1024, 256, 256, 128)
MOUTH_CELL = (1024, 384, 256, 128)
CHART_RHO = 2.45  # skin chart radius (rad from the face centre); the neck hole lies beyond


def smoothstep(e0: float, e1: float, x):
    t = np.clip((np.asarray(x, dtype=float) - e0) / (e1 - e0), 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


class Mesh:
    """Control points with a role tag and texture coordinates, and triangles per object."""

    def __init__(self):
        self.points: list[np.ndarray] = []
        self.uv: list[tuple[float, float]] = []
        self.tags: list[set[str]] = []
        self.objects: dict[str, list[tuple[int, int, int]]] = {}
        self.features: dict[str, int] = {}

    def add(self, p, uv, tags=()) -> int:
        self.points.append(np.asarray(p, dtype=float))
        self.uv.append(uv)
        self.tags.append(set(tags))
        return len(self.points) - 1

    def array(self) -> np.ndarray:
        return np.array(self.points)

    def tagged(self, tag: str) -> np.ndarray:
        return np.array([i for i, t in enumerate(self.tags) if tag in t], dtype=int)


# ---------------------------------------------------------------------------------------
# Skin: feature-following point layout in design coordinates (x, y) on the face
# ---------------------------------------------------------------------------------------


def lid_shape(t, height):
    return height * (1.0 - t * t) ** 0.8


def skin_design_points():
    """(x, y, tags, feature) for the front of the face; left side mirrored to the right."""
    pts = []

    def both(x, y, tags, left=None, right=None):
        pts.append((x, y, set(tags) | {"l"}, left))
        pts.append((-x, y, set(tags) | {"r"}, right))

    def centre(x, y, tags, feature=None):
        pts.append((x, y, set(tags) | {"centre"}, feature))

    ts = np.array([-2 / 3, -1 / 3, 0.0, 1 / 3, 2 / 3])
    # eyes: the opening contour (corners shared by both lids), then two rings around it
    for side in ("l", "r"):
        s = 1.0 if side == "l" else -1.0

        def add(x, y, tg, f=None, s=s, side=side):
            pts.append((s * x, y, set(tg) | {side}, f))

        inner, outer = EYE_X - EYE_HALF_WIDTH, EYE_X + EYE_HALF_WIDTH
        add(inner, EYE_Y - 0.5, {"eye_contour", "eye_corner"}, "3.11" if s > 0 else "3.12")
        add(outer, EYE_Y + 1.0, {"eye_contour", "eye_corner"}, "3.7" if s > 0 else "3.8")
        for t in ts:
            x = EYE_X + t * EYE_HALF_WIDTH
            tilt = 0.75 * t
            up = "3.1" if s > 0 else "3.2"
            lo = "3.3" if s > 0 else "3.4"
            add(
                x,
                EYE_Y + tilt + lid_shape(t, 5.6),
                {"eye_contour", "upper_lid"},
                up if t == 0 else None,
            )
            add(
                x,
                EYE_Y + tilt - lid_shape(t, 5.0),
                {"eye_contour", "lower_lid"},
                lo if t == 0 else None,
            )
        for scale, up_h, lo_h, tag in (
            (1.45, 9.0, 7.5, "eye_ring2"),
            (2.0, 12.5, 12.5, "eye_ring3"),
        ):
            hw = EYE_HALF_WIDTH * scale if tag == "eye_ring2" else EYE_HALF_WIDTH + 10
            add(EYE_X - hw, EYE_Y - 0.5, {tag, "ring_corner"})
            add(EYE_X + hw, EYE_Y + 1.0, {tag, "ring_corner"})
            for t in ts:
                x = EYE_X + t * hw
                add(x, EYE_Y + 0.75 * t + lid_shape(t, up_h), {tag, "ring_upper"})
                add(x, EYE_Y + 0.75 * t - lid_shape(t, lo_h), {tag, "ring_lower"})
    # brows: a row along the brow and one above it
    for k, x in enumerate((17.0, 25.0, 33.0, 41.0, 49.0)):
        y = 17.0 + 2.5 * np.sin(np.pi * (x - 15) / 38)
        feature = {0: ("4.1", "4.2"), 2: ("4.3", "4.4"), 4: ("4.5", "4.6")}.get(k, (None, None))
        both(x, y, {"brow"}, *feature)
        both(x + 1.0, y + 7.0, {"brow_top"})
    centre(0.0, 16.0, {"glabella"})
    # forehead rows
    for y, xs in ((33.0, (0, 14, 28, 42, 55)), (50.0, (0, 16, 32, 48)), (68.0, (0, 20, 40))):
        for x in xs:
            if x == 0:
                centre(0.0, y, {"forehead"})
            else:
                both(float(x), y, {"forehead"})
    # nose: bridge, sides, tip, wings, nostrils
    for y in (4.0, -8.0, -20.0):
        centre(0.0, y, {"nose", "nose_bridge"})
    both(8.0, -6.0, {"nose", "nose_side"})
    both(9.5, -20.0, {"nose", "nose_side"})
    centre(0.0, -31.0, {"nose", "nose_tip"}, "9.3")
    both(6.5, -29.0, {"nose", "nose_tip_side"})
    both(15.5, -35.0, {"nose", "nose_wing"}, "9.1", "9.2")
    both(7.0, -39.5, {"nose", "nostril"})
    centre(0.0, -41.0, {"nose", "nose_bottom"}, "9.15")
    both(20.0, -25.0, {"cheek", "nose_cheek"})
    # mouth: inner contour (2.x), outer contour (8.x), a ring around the lips
    both(
        MOUTH_HALF_WIDTH,
        MOUTH_Y,
        {"mouth_corner", "upper_inner", "lower_inner", "inner_lip"},
        "2.4",
        "2.5",
    )
    for x, feat_u, feat_l in ((0.0, "2.2", "2.3"), (12.0, "2.6", "2.8"), (19.0, None, None)):
        ys = 3.0 * (1 - (x / MOUTH_HALF_WIDTH) ** 2) ** 0.5
        if x == 0:
            centre(0.0, MOUTH_Y + ys, {"upper_inner", "inner_lip"}, feat_u)
            centre(0.0, MOUTH_Y - ys, {"lower_inner", "inner_lip"}, feat_l)
        else:
            both(x, MOUTH_Y + ys, {"upper_inner", "inner_lip"}, feat_u, "2.7" if feat_u else None)
            both(x, MOUTH_Y - ys, {"lower_inner", "inner_lip"}, feat_l, "2.9" if feat_l else None)
    both(27.0, MOUTH_Y, {"outer_corner", "upper_outer", "lower_outer", "outer_lip"}, "8.3", "8.4")
    centre(0.0, MOUTH_Y + 8.5, {"upper_outer", "outer_lip"}, "8.1")
    centre(0.0, MOUTH_Y - 10.0, {"lower_outer", "outer_lip"}, "8.2")
    both(5.5, MOUTH_Y + 9.5, {"upper_outer", "outer_lip"})
    both(13.0, MOUTH_Y + 8.0, {"upper_outer", "outer_lip"}, "8.5", "8.6")
    both(20.5, MOUTH_Y + 5.0, {"upper_outer", "outer_lip"})
    both(12.0, MOUTH_Y - 9.5, {"lower_outer", "outer_lip"}, "8.7", "8.8")
    both(20.5, MOUTH_Y - 6.0, {"lower_outer", "outer_lip"})
    centre(0.0, MOUTH_Y + 16.0, {"lip_ring", "upper_ring"})
    both(11.0, MOUTH_Y + 16.5, {"lip_ring", "upper_ring"})
    both(23.0, MOUTH_Y + 12.0, {"lip_ring", "upper_ring"})
    both(33.0, MOUTH_Y + 3.0, {"lip_ring"})
    both(31.0, MOUTH_Y - 8.0, {"lip_ring", "lower_ring"})
    both(20.0, MOUTH_Y - 16.0, {"lip_ring", "lower_ring"})
    both(8.0, MOUTH_Y - 18.5, {"lip_ring", "lower_ring"})
    centre(0.0, MOUTH_Y - 19.0, {"lip_ring", "lower_ring"})
    # chin and jaw
    centre(0.0, -95.0, {"chin"}, "2.10")
    centre(0.0, -110.0, {"chin"}, "2.1")
    both(15.0, -93.0, {"chin"})
    both(20.0, -106.0, {"chin"}, "2.11", "2.12")
    both(34.0, -88.0, {"chin", "jaw"})
    # cheeks
    both(45.0, -45.0, {"cheek"}, "5.1", "5.2")
    both(44.0, -20.0, {"cheek"}, "5.3", "5.4")
    both(56.0, -32.0, {"cheek"})
    both(33.0, -34.0, {"cheek"})
    both(46.0, -62.0, {"cheek", "jaw"})
    return pts


def topology_y(x, y):
    """Vertical stretch around the eye and mouth openings, used only to triangulate: it makes
    the thin lid and lip slits round enough that a Delaunay triangulation keeps their
    contours as edges. It is monotone in y, so it never changes which side a point is on."""
    y = np.asarray(y, dtype=float)
    for ex in (EYE_X, -EYE_X):
        y = EYE_Y + (y - EYE_Y) * (1 + np.exp(-(((x - ex) / 20) ** 2) - ((y - EYE_Y) / 10) ** 2))
    return MOUTH_Y + (y - MOUTH_Y) * (1 + 2 * np.exp(-((x / 30) ** 2) - ((y - MOUTH_Y) / 14) ** 2))


def front_direction(x, y):
    u, v = x / A, y / B
    w = 1.0 - u * u - v * v
    if w <= 0:
        raise ValueError(f"design point ({x}, {y}) lies outside the face ellipse")
    return np.array([u, v, np.sqrt(w)])


def fibonacci_sphere(n):
    k = np.arange(n) + 0.5
    phi = np.arccos(1 - 2 * k / n)
    theta = np.pi * (1 + 5**0.5) * k
    return np.stack([np.cos(theta) * np.sin(phi), np.sin(theta) * np.sin(phi), np.cos(phi)], 1)


NECK_DIRECTION = np.array([0.0, -0.86, -0.51]) / np.linalg.norm([0.0, -0.86, -0.51])
NECK_HOLE_ANGLE = 0.62  # radians around NECK_DIRECTION on the unit sphere
NECK_COLUMNS = 16


def neck_hole_ring():
    a = np.cross(NECK_DIRECTION, [1.0, 0, 0])
    a /= np.linalg.norm(a)
    b = np.cross(NECK_DIRECTION, a)
    angles = 2 * np.pi * np.arange(NECK_COLUMNS) / NECK_COLUMNS
    return np.array(
        [
            np.cos(NECK_HOLE_ANGLE) * NECK_DIRECTION
            + np.sin(NECK_HOLE_ANGLE) * (np.cos(t) * a + np.sin(t) * b)
            for t in angles
        ]
    )


def skin_shape(q):
    """3D skin position for a unit direction q of the head ellipsoid: the ellipsoid, a face
    pushed forward below the eyes, and the relief of nose, brows, lips, cheeks and chin."""
    x, y, z = A * q[0], B * q[1], C * q[2]
    front = smoothstep(0.0, 45.0, z)
    z = z + 30.0 * smoothstep(-20.0, -100.0, y) * front
    x = x * (1.0 - 0.18 * smoothstep(-30.0, -110.0, y))
    relief = (
        21.0 * np.exp(-((x / 8.0) ** 2)) * smoothstep(8.0, -30.0, y) * smoothstep(-44.0, -33.0, y)
        + 8.0 * np.exp(-(((abs(x) - 11.0) / 6.0) ** 2) - ((y + 34.0) / 6.0) ** 2)
        + 4.5 * np.exp(-(((y - 15.0) / 7.0) ** 2)) * np.exp(-((x / 55.0) ** 4))
        - 6.0 * np.exp(-(((abs(x) - EYE_X) / 15.0) ** 2) - ((y - EYE_Y) / 9.0) ** 2)
        + 4.0 * np.exp(-(((abs(x) - 45.0) / 12.0) ** 2) - ((y + 20.0) / 12.0) ** 2)
        + 6.0 * np.exp(-((x / 22.0) ** 4) - ((y - MOUTH_Y) / 9.0) ** 2)
        + 4.0 * np.exp(-((x / 14.0) ** 2) - ((y + 96.0) / 9.0) ** 2)
    )
    return np.array([x, y, z + relief * front])


def eyeball_front_z(x, y, cx):
    r2 = (EYEBALL_RADIUS + 0.6) ** 2 - (x - cx) ** 2 - (y - EYE_Y) ** 2
    return EYEBALL_Z + np.sqrt(max(r2, 0.0))


def build_skin(mesh: Mesh):
    design = skin_design_points()
    directions, tags, topo = [], [], []
    for x, y, tg, feature in design:
        q = front_direction(x, y)
        directions.append(q)
        topo.append(front_direction(x, float(topology_y(x, y))))
        tags.append((tg, feature, (x, y)))
    # fill: a jittered grid over the face, then sparse points on the sides and back
    rng = np.random.default_rng(7)
    feature_xy = np.array([(x, y) for x, y, _, _ in design])
    for gy in np.arange(-100.0, 90.0, 13.0):
        for gx in np.arange(0.0, 70.0, 12.0):
            for s in (1.0,) if gx == 0 else (1.0, -1.0):
                x = s * (gx + rng.uniform(-2, 2)) if gx else 0.0
                y = gy + rng.uniform(-2, 2)
                if (x / A) ** 2 + (y / B) ** 2 > 0.72:
                    continue
                if np.min(np.hypot(*(feature_xy - (x, y)).T)) < 9.0:
                    continue
                feature_xy = np.vstack([feature_xy, (x, y)])
                directions.append(front_direction(x, y))
                topo.append(front_direction(x, float(topology_y(x, y))))
                tags.append(({"fill", "front_fill"}, None, (x, y)))
    ring = neck_hole_ring()
    for q in fibonacci_sphere(150):
        if q[2] > 0 and (q[0] ** 2 + q[1] ** 2) < 0.80:
            continue  # the face is laid out above
        if np.arccos(np.clip(q @ NECK_DIRECTION, -1, 1)) < NECK_HOLE_ANGLE + 0.22:
            continue
        if np.min(np.linalg.norm(np.array(directions) - q, axis=1)) < 0.16:
            continue
        directions.append(q)
        topo.append(q)
        tags.append(({"fill", "skull"}, None, None))
    first_ring = len(directions)
    for q in ring:
        directions.append(q)
        topo.append(q)
        tags.append(({"neck_ring", "skull"}, None, None))
    topo = np.array(topo)
    hull = ConvexHull(topo)
    tri = hull.simplices.copy()
    normal = np.cross(topo[tri[:, 1]] - topo[tri[:, 0]], topo[tri[:, 2]] - topo[tri[:, 0]])
    flip = np.einsum("ij,ij->i", normal, topo[tri].mean(axis=1)) < 0
    tri[flip] = tri[flip][:, ::-1]
    # cut the openings: eyes and mouth (in design coordinates) and the neck hole
    design_xy = [t[2] for t in tags]
    keep = []
    contours = {
        "l": [i for i, t in enumerate(tags) if "eye_contour" in t[0] and "l" in t[0]],
        "r": [i for i, t in enumerate(tags) if "eye_contour" in t[0] and "r" in t[0]],
        "mouth": [i for i, t in enumerate(tags) if "inner_lip" in t[0]],
    }
    polygons = {k: _contour_polygon(v, design_xy) for k, v in contours.items()}
    for t in tri:
        if all(i >= first_ring for i in t):
            continue
        if all(design_xy[i] is not None for i in t):
            cx, cy = np.mean([design_xy[i] for i in t], axis=0)
            if any(_inside(poly, cx, cy) for poly in polygons.values()):
                continue
        keep.append(t)
    tri = np.array(keep)
    for name, poly in polygons.items():
        _require_loop(tri, poly, name)
    base = len(mesh.points)
    for q, (tg, feature, xy) in zip(directions, tags, strict=True):
        p = skin_shape(q)
        if "eye_contour" in tg or "eye_ring2" in tg:
            cx = EYE_X if "l" in tg else -EYE_X
            lift = 0.0 if "eye_contour" in tg else 1.8
            p[2] = (
                max(p[2], eyeball_front_z(p[0], p[1], cx) + lift)
                if lift
                else eyeball_front_z(p[0], p[1], cx)
            )
        if "inner_lip" in tg:
            # in 3D the lips nearly meet, leaving a slit of 1.8 mm at the middle
            p[1] = MOUTH_Y + (xy[1] - MOUTH_Y) * (0.9 / 3.0)
        index = mesh.add(p, skin_uv(q), tg | {"skin", "head"})
        if feature:
            mesh.features[feature] = index
    mesh.objects["skin"] = [tuple(int(i) + base for i in t) for t in tri]
    return [base + first_ring + k for k in range(NECK_COLUMNS)]


def _contour_polygon(indices, design_xy):
    pts = np.array([design_xy[i] for i in indices])
    centre = pts.mean(axis=0)
    order = np.argsort(np.arctan2(pts[:, 1] - centre[1], pts[:, 0] - centre[0]))
    return [indices[k] for k in order], pts[order]


def _inside(poly, x, y):
    path = poly[1]
    inside = False
    for (x0, y0), (x1, y1) in zip(path, np.roll(path, -1, axis=0), strict=True):
        if (y0 > y) != (y1 > y) and x < x0 + (y - y0) * (x1 - x0) / (y1 - y0):
            inside = not inside
    return inside


def _require_loop(tri, poly, name):
    edges = {
        tuple(sorted((int(a), int(b)))) for t in tri for a, b in zip(t, np.roll(t, -1), strict=True)
    }
    ids = poly[0]
    for a, b in zip(ids, ids[1:] + ids[:1], strict=True):
        if tuple(sorted((a, b))) not in edges:
            raise SystemExit(
                f"triangulation lost the {name} contour edge {a}-{b}; adjust the layout"
            )


def skin_uv(q):
    """Skin chart: azimuthal-equidistant map centred on the face, compressed beyond the
    face so the whole head fits; its singular point is the back of the head."""
    rho = np.arccos(np.clip(q[2], -1.0, 1.0))
    alpha = np.arctan2(q[1], q[0])
    r = min(float(chart_radius(rho) / chart_radius(CHART_RHO)), 0.99)
    x0, y0, w, h = SKIN_CELL
    s = (x0 + w * (0.5 + 0.5 * r * np.cos(alpha))) / ATLAS_W
    t = (y0 + h * (0.5 - 0.5 * r * np.sin(alpha))) / ATLAS_H
    return (float(s), float(t))


def chart_radius(rho):
    return np.where(rho < 1.1, rho, 1.1 + 0.45 * (rho - 1.1))


def chart_rho(r):
    return np.where(r < 1.1, r, 1.1 + (r - 1.1) / 0.45)


# ---------------------------------------------------------------------------------------
# Neck and shoulders, eyeballs, teeth, mouth cavity
# ---------------------------------------------------------------------------------------

NECK_RINGS = (  # (y, centre z, half-width, half-depth, head-rotation weight)
    (-142.0, -22.0, 48.0, 46.0, 0.55),
    (-172.0, -24.0, 53.0, 48.0, 0.15),
    (-197.0, -26.0, 112.0, 62.0, 0.0),
    (-240.0, -26.0, 178.0, 80.0, 0.0),
)


def build_neck(mesh: Mesh, hole: list[int]):
    pts = mesh.array()
    top = pts[hole]
    centre = top.mean(axis=0)
    angles = np.arctan2(top[:, 2] - centre[2], top[:, 0] - centre[0])
    previous = hole
    tris = []
    for k, (y, cz, rx, rz, weight) in enumerate(NECK_RINGS):
        ring = []
        for col, a in enumerate(angles):
            p = (rx * np.cos(a), y, cz + rz * np.sin(a))
            uv = _towards_chart_edge(mesh.uv[hole[col]], (k + 1) / len(NECK_RINGS))
            ring.append(mesh.add(p, uv, {"neck", "skin", f"neck_weight={weight}"}))
        for c in range(NECK_COLUMNS):
            a0, a1 = previous[c], previous[(c + 1) % NECK_COLUMNS]
            b0, b1 = ring[c], ring[(c + 1) % NECK_COLUMNS]
            tris += [(a0, b0, a1), (a1, b0, b1)]
        previous = ring
    # orient outwards: the first quad's normal must point away from the neck axis
    p = mesh.array()
    t = tris[0]
    n = np.cross(p[t[1]] - p[t[0]], p[t[2]] - p[t[0]])
    outward = p[list(t)].mean(axis=0) - np.array([0.0, p[t[0]][1], -24.0])
    if n @ outward < 0:
        tris = [(a, c, b) for a, b, c in tris]
    mesh.objects["neck"] = tris


def _towards_chart_edge(uv, fraction):
    """Neck texture coordinates: from the neck hole outwards to the skin chart's rim."""
    x0, y0, w, h = SKIN_CELL
    cx = (uv[0] * ATLAS_W - x0) / w * 2 - 1
    cy = 1 - (uv[1] * ATLAS_H - y0) / h * 2
    r, alpha = np.hypot(cx, cy), np.arctan2(cy, cx)
    r = r + (0.995 - r) * fraction
    return (
        float((x0 + w * (0.5 + 0.5 * r * np.cos(alpha))) / ATLAS_W),
        float((y0 + h * (0.5 - 0.5 * r * np.sin(alpha))) / ATLAS_H),
    )


def icosphere(levels: int):
    g = (1 + 5**0.5) / 2
    v = np.array(
        [
            [-1, g, 0],
            [1, g, 0],
            [-1, -g, 0],
            [1, -g, 0],
            [0, -1, g],
            [0, 1, g],
            [0, -1, -g],
            [0, 1, -g],
            [g, 0, -1],
            [g, 0, 1],
            [-g, 0, -1],
            [-g, 0, 1],
        ],
        dtype=float,
    )
    f = [
        [0, 11, 5],
        [0, 5, 1],
        [0, 1, 7],
        [0, 7, 10],
        [0, 10, 11],
        [1, 5, 9],
        [5, 11, 4],
        [11, 10, 2],
        [10, 7, 6],
        [7, 1, 8],
        [3, 9, 4],
        [3, 4, 2],
        [3, 2, 6],
        [3, 6, 8],
        [3, 8, 9],
        [4, 9, 5],
        [2, 4, 11],
        [6, 2, 10],
        [8, 6, 7],
        [9, 8, 1],
    ]
    verts = [p / np.linalg.norm(p) for p in v]
    for _ in range(levels):
        cache, nf = {}, []
        for a, b, c in f:
            m = []
            for i, j in ((a, b), (b, c), (c, a)):
                key = (min(i, j), max(i, j))
                if key not in cache:
                    p = verts[i] + verts[j]
                    verts.append(p / np.linalg.norm(p))
                    cache[key] = len(verts) - 1
                m.append(cache[key])
            nf += [[a, m[0], m[2]], [b, m[1], m[0]], [c, m[2], m[1]], m]
        f = nf
    verts = np.array(verts)
    # rotate so that vertex 5 ((0, 1, g) normalised) points forward: the pupil is a vertex
    axis = verts[5]
    rot = _rotation_between(axis, np.array([0.0, 0.0, 1.0]))
    return verts @ rot.T, np.array(f)


def _rotation_between(a, b):
    v = np.cross(a, b)
    c = a @ b
    vx = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    return np.eye(3) + vx + vx @ vx / (1 + c)


def limit_scale(verts, faces):
    """Loop's limit surface of a sphere's control mesh is smaller than the mesh; this is
    the factor that brings the limit points back onto the unit sphere."""
    basis = spline_basis(faces, len(verts), SUBDIVISION_LEVELS)
    return 1.0 / np.linalg.norm(basis.N @ verts, axis=1).mean()


def build_eyes(mesh: Mesh):
    verts, faces = icosphere(1)
    scale = limit_scale(verts, faces)
    for side, cx in (("l", EYE_X), ("r", -EYE_X)):
        base = len(mesh.points)
        for k, v in enumerate(verts):
            p = np.array([cx, EYE_Y, EYEBALL_Z]) + EYEBALL_RADIUS * scale * v
            index = mesh.add(p, eye_uv(v), {"eyeball", side, "head"})
            if k == 5:
                mesh.features["3.5" if side == "l" else "3.6"] = index
        mesh.objects[f"eyeball_{side}"] = [tuple(int(i) + base for i in f) for f in faces]


def eye_uv(v):
    rho = np.arccos(np.clip(v[2], -1, 1)) / np.pi
    alpha = np.arctan2(v[1], v[0])
    x0, y0, w, h = EYE_CELL
    return (
        float((x0 + w * (0.5 + 0.5 * rho * np.cos(alpha))) / ATLAS_W),
        float((y0 + h * (0.5 - 0.5 * rho * np.sin(alpha))) / ATLAS_H),
    )


def build_teeth(mesh: Mesh, lip_z: float):
    columns = np.linspace(-22.0, 22.0, 9)
    for name, rows in (
        ("teeth_upper", (MOUTH_Y + 8.0, MOUTH_Y - 0.8)),
        ("teeth_lower", (MOUTH_Y - 0.8, MOUTH_Y - 9.0)),
    ):
        grid = []
        for r, y in enumerate(rows):
            row = []
            for c, x in enumerate(columns):
                z = lip_z - 7.0 - 0.02 * x * x
                x0, y0, w, h = TEETH_CELL
                half = 0 if name == "teeth_upper" else 1
                uv = (
                    (x0 + w * c / (len(columns) - 1)) / ATLAS_W,
                    (y0 + h * (half + r) / 2 + (1 - 2 * r) * 2) / ATLAS_H,
                )
                row.append(mesh.add((x, y, z), uv, {"teeth", name, "head"}))
            grid.append(row)
        tris = []
        for c in range(len(columns) - 1):
            a, b, d, e = grid[0][c], grid[0][c + 1], grid[1][c], grid[1][c + 1]
            tris += [(a, d, b), (b, d, e)]
        mesh.objects[name] = tris


def build_mouth_cavity(mesh: Mesh, lip_z: float):
    verts, faces = icosphere(1)
    scale = limit_scale(verts, faces)
    centre = np.array([0.0, MOUTH_Y - 2.0, lip_z - 32.0])
    radii = np.array([25.0, 17.0, 20.0]) * scale
    base = len(mesh.points)
    for v in verts:
        x0, y0, w, h = MOUTH_CELL
        uv = ((x0 + w * (0.5 + 0.45 * v[0])) / ATLAS_W, (y0 + h * (0.5 - 0.45 * v[1])) / ATLAS_H)
        mesh.add(centre + radii * v, uv, {"mouth_cavity", "head"})
    mesh.objects["mouth_cavity"] = [tuple(int(i) + base for i in f) for f in faces]


# ---------------------------------------------------------------------------------------
# FAP tables (eq. 5)
# ---------------------------------------------------------------------------------------


class FapTables:
    def __init__(self, mesh: Mesh, basis, fapus):
        self.mesh = mesh
        self.points = mesh.array()
        self.basis = basis
        self.fapus = fapus
        self.tables: dict[int, dict] = {}

    def feature(self, name):
        return self.mesh.features[name]

    def translation(self, fap, feature, weights):
        """Control points move along the FAP's direction with the given weights, scaled so
        that the feature point on the surface moves exactly one FAPU per unit."""
        spec = FAPS[fap]
        direction = np.array(DIRECTION_VECTORS[spec.direction])
        d = weights[:, None] * direction
        surface = (self.basis.N @ d)[self.feature(feature)] @ direction
        d /= surface
        entries = [[int(i), *np.round(d[i], 6).tolist()] for i in np.flatnonzero(weights > 1e-3)]
        self.tables[fap] = {"fap": fap, "translations": entries}

    def rotation(self, fap, pivot, axis, weights, feature=None, reference=None):
        """Control points rotate about ``axis`` through ``pivot`` by ``weight`` radians per
        unit; for FAPs in a length unit, rescaled so the feature point's surface moves one
        FAPU per unit, in the FAP's direction (checked)."""
        spec = FAPS[fap]
        axis = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
        rates = weights.astype(float)
        if spec.unit == "AU":
            rates = rates * self.fapus["AU"]
        else:
            lever = np.cross(axis, self.points - pivot) * rates[:, None]
            motion = (self.basis.N @ lever)[self.feature(feature)]
            direction = np.array(DIRECTION_VECTORS[spec.direction])
            along = motion @ direction
            if along <= 0:
                raise SystemExit(f"FAP {fap}: rotation moves {feature} against its direction")
            rates = rates * (self.fapus[spec.unit] / along)
        entries = [
            [int(i), round(float(rates[i]), 10)] for i in np.flatnonzero(np.abs(weights) > 1e-3)
        ]
        self.tables[fap] = {
            "fap": fap,
            "rotations": [
                {
                    "pivot": np.round(pivot, 4).tolist(),
                    "axis": np.round(axis, 6).tolist(),
                    "points": entries,
                }
            ],
        }


def gaussian(points, centre, sigma, mask):
    d2 = ((points[:, :2] - centre[:2]) ** 2).sum(axis=1)
    w = np.exp(-d2 / (2.0 * sigma**2)) * mask
    w[w < 0.02] = 0.0
    return w


def build_fap_tables(mesh: Mesh, basis, fapus) -> dict[int, dict]:
    ft = FapTables(mesh, basis, fapus)
    P = mesh.array()

    def mask(*names):
        m = np.zeros(len(P))
        for n in names:
            m[mesh.tagged(n)] = 1.0
        return m

    def side_mask(side):
        return mask(side) + mask("centre")

    def feat(name):
        return P[ft.feature(name)]

    skin_front = (mask("skin") - mask("neck")) * (P[:, 2] > 0)
    lips = mask("inner_lip", "outer_lip", "lip_ring")
    upper = mask("upper_inner", "upper_outer", "upper_ring")
    lower = mask("lower_inner", "lower_outer", "lower_ring")
    # inner-lip FAPs move the lips' inner edge, outer-lip FAPs their outer border and the
    # skin around it: distinct fields, so the analysis can tell the two apart
    inner_w = 1.0 * mask("inner_lip") + 0.2 * mask("outer_lip")
    outer_w = 0.2 * mask("inner_lip") + 1.0 * mask("outer_lip") + 0.4 * mask("lip_ring")
    # jaw: everything below the mouth line in front of the neck, fading at the corners/sides
    jaw = (
        skin_front
        * smoothstep(MOUTH_Y + 1.0, MOUTH_Y - 8.0, P[:, 1])
        * smoothstep(66.0, 40.0, np.abs(P[:, 0]))
    )
    jaw[mesh.tagged("lower_inner")] = 1.0
    jaw[mesh.tagged("lower_outer")] = 1.0
    jaw[mesh.tagged("lower_ring")] = 1.0
    jaw[mesh.tagged("mouth_corner")] = 0.5
    jaw[mesh.tagged("outer_corner")] = 0.45
    jaw[mesh.tagged("teeth_lower")] = 1.0
    cavity = mesh.tagged("mouth_cavity")
    jaw[cavity] = smoothstep(MOUTH_Y, MOUTH_Y - 14.0, P[cavity, 1])
    jaw[mesh.tagged("eyeball")] = 0.0
    ft.rotation(3, JAW_HINGE, (1.0, 0.0, 0.0), jaw, feature="2.1")
    ft.translation(14, "2.1", jaw * (mask("teeth") + skin_front + mask("mouth_cavity") > 0))
    ft.translation(15, "2.1", jaw * (mask("teeth") + skin_front + mask("mouth_cavity") > 0))

    lip_faps = {  # fap: (feature, sigma, layer weights, region)
        4: ("2.2", 10.0, inner_w, upper),
        5: ("2.3", 10.0, inner_w, lower),
        8: ("2.6", 7.0, inner_w, upper),
        9: ("2.7", 7.0, inner_w, upper),
        10: ("2.8", 7.0, inner_w, lower),
        11: ("2.9", 7.0, inner_w, lower),
        6: ("2.4", 9.0, inner_w, lips),
        7: ("2.5", 9.0, inner_w, lips),
        12: ("2.4", 9.0, inner_w, lips),
        13: ("2.5", 9.0, inner_w, lips),
        51: ("8.1", 10.0, outer_w, upper),
        52: ("8.2", 10.0, outer_w, lower),
        55: ("8.5", 7.0, outer_w, upper),
        56: ("8.6", 7.0, outer_w, upper),
        57: ("8.7", 7.0, outer_w, lower),
        58: ("8.8", 7.0, outer_w, lower),
        53: ("8.3", 9.0, outer_w, lips),
        54: ("8.4", 9.0, outer_w, lips),
        59: ("8.3", 9.0, outer_w, lips),
        60: ("8.4", 9.0, outer_w, lips),
        16: ("2.3", 14.0, inner_w, lower),
        17: ("2.2", 14.0, inner_w, upper),
    }
    for fap, (name, sigma, layers, region) in lip_faps.items():
        ft.translation(fap, name, gaussian(P, feat(name), sigma, layers * np.minimum(region, 1.0)))
    chin = mask("chin") + 0.5 * mask("lower_ring") + 0.3 * mask("fill") * skin_front
    ft.translation(18, "2.10", gaussian(P, feat("2.10"), 12.0, chin))

    # eyelids slide over the eyeballs: rotations about each eyeball's horizontal axis
    for side, s, upper_fap, lower_fap in (("l", 1.0, 19, 21), ("r", -1.0, 20, 22)):
        centre = np.array([s * EYE_X, EYE_Y, EYEBALL_Z])
        side_pts = np.minimum(mask(side) + mask("centre"), 1.0) * mask("skin")

        def angle(i, centre=centre):
            d = P[i] - centre
            return np.arctan2(d[1], d[2])

        up_w = np.zeros(len(P))
        lo_w = np.zeros(len(P))
        uppers = [i for i in mesh.tagged("upper_lid") if side_pts[i]]
        lowers = [i for i in mesh.tagged("lower_lid") if side_pts[i]]
        mid_u = ft.feature("3.1" if s > 0 else "3.2")
        mid_l = ft.feature("3.3" if s > 0 else "3.4")
        travel = angle(mid_u) - angle(mid_l)
        for i in uppers:  # each upper point closes onto the lower point below it
            j = min(lowers, key=lambda k, i=i: abs(P[k, 0] - P[i, 0]))
            up_w[i] = (angle(i) - angle(j)) / travel
            lo_w[j] = up_w[i]
        for i in np.flatnonzero(side_pts * mask("eye_ring2") * mask("ring_upper")):
            up_w[i] = 0.45
        for i in np.flatnonzero(side_pts * mask("eye_ring2") * mask("ring_lower")):
            lo_w[i] = 0.3
        ft.rotation(upper_fap, centre, (1.0, 0.0, 0.0), up_w, feature="3.1" if s > 0 else "3.2")
        ft.rotation(lower_fap, centre, (-1.0, 0.0, 0.0), lo_w, feature="3.3" if s > 0 else "3.4")
        ball = mask("eyeball") * mask(side)
        ft.rotation(23 if s > 0 else 24, centre, (0.0, 1.0, 0.0), ball)
        ft.rotation(25 if s > 0 else 26, centre, (1.0, 0.0, 0.0), ball)

        brow = (
            mask("brow")
            + mask("brow_top")
            + 0.5 * mask("forehead")
            + 0.6 * mask("eye_ring3") * mask("ring_upper")
        )
        brow *= side_pts
        for fap, name in (
            (31 if s > 0 else 32, "4.1"),
            (33 if s > 0 else 34, "4.3"),
            (35 if s > 0 else 36, "4.5"),
        ):
            name = name if s > 0 else name[:2] + str(int(name[2]) + 1)
            ft.translation(fap, name, gaussian(P, feat(name), 9.0, brow))
        inner_brow = "4.1" if s > 0 else "4.2"
        ft.translation(
            37 if s > 0 else 38,
            inner_brow,
            gaussian(P, feat(inner_brow), 10.0, brow + mask("glabella")),
        )
        cheek = (
            (mask("cheek") + mask("fill") + 0.5 * mask("lip_ring") + 0.4 * mask("eye_ring3"))
            * side_pts
            * skin_front
        )
        puff = "5.1" if s > 0 else "5.2"
        lift = "5.3" if s > 0 else "5.4"
        ft.translation(39 if s > 0 else 40, puff, gaussian(P, feat(puff), 15.0, cheek))
        ft.translation(41 if s > 0 else 42, lift, gaussian(P, feat(lift), 12.0, cheek))
        wing = "9.1" if s > 0 else "9.2"
        ft.translation(
            61 if s > 0 else 62, wing, gaussian(P, feat(wing), 6.0, mask("nose") * side_pts)
        )
    nose = mask("nose") + 0.3 * mask("nose_cheek")
    ft.translation(63, "9.3", gaussian(P, feat("9.3"), 9.0, nose))
    ft.translation(64, "9.3", gaussian(P, feat("9.3"), 9.0, nose))

    # head rotation about the top of the spine: the neck bends, the shoulders stay
    head = mask("head")
    for i, t in enumerate(mesh.tags):
        for item in t:
            if item.startswith("neck_weight="):
                head[i] = float(item.split("=")[1])
    ft.rotation(48, NECK_PIVOT, (1.0, 0.0, 0.0), head)
    ft.rotation(49, NECK_PIVOT, (0.0, 1.0, 0.0), head)
    ft.rotation(50, NECK_PIVOT, (0.0, 0.0, 1.0), head)
    return ft.tables


# ---------------------------------------------------------------------------------------
# Texture
# ---------------------------------------------------------------------------------------


def value_noise(shape, cells, rng):
    """Smooth noise: a random grid of ``cells`` upsampled with cubic interpolation."""
    grid = rng.standard_normal((cells[0] + 3, cells[1] + 3)).astype(np.float32)
    big = cv2.resize(
        grid,
        (shape[1] + 3 * shape[1] // cells[1], shape[0] + 3 * shape[0] // cells[0]),
        interpolation=cv2.INTER_CUBIC,
    )
    oy, ox = shape[0] // cells[0], shape[1] // cells[1]
    return big[oy : oy + shape[0], ox : ox + shape[1]]


def fractal_noise(shape, rng, octaves=((8, 1.0), (24, 0.6), (72, 0.4), (200, 0.3))):
    total = np.zeros(shape, np.float32)
    for cells, amp in octaves:
        total += amp * value_noise(shape, (cells, cells), rng)
    return total / sum(a for _, a in octaves)


def paint_skin(rng):
    _, _, w, h = SKIN_CELL
    js, is_ = np.meshgrid(np.arange(w), np.arange(h))
    cx = (js + 0.5) / w * 2 - 1
    cy = 1 - (is_ + 0.5) / h * 2
    r = np.hypot(cx, cy) * chart_radius(CHART_RHO)
    rho = chart_rho(r)
    alpha = np.arctan2(cy, cx)
    q = np.stack([np.sin(rho) * np.cos(alpha), np.sin(rho) * np.sin(alpha), np.cos(rho)], -1)
    X, Y = A * q[..., 0], B * q[..., 1]
    front = q[..., 2] > 0
    ax = np.abs(X)
    noise = fractal_noise((h, w), rng)
    pores = value_noise((h, w), (400, 400), rng)
    skin = np.array([196.0, 150.0, 126.0]) / 255.0
    img = np.ones((h, w, 3), np.float32) * skin
    img *= (1.0 + 0.10 * noise + 0.035 * pores)[..., None]
    # cheeks and lips
    blush = np.exp(-(((ax - 42) / 14) ** 2) - ((Y + 35) / 14) ** 2) * front
    img = img * (1 - 0.12 * blush[..., None]) + 0.12 * blush[..., None] * np.array(
        [0.85, 0.45, 0.42]
    )
    lip = _lip_mask(X, Y) * front
    # lips: fine lines and mottling
    lines = np.sin(2 * np.pi * X / 1.7 + 2.0 * value_noise((h, w), (60, 60), rng)) * (
        0.5 + 0.5 * value_noise((h, w), (90, 30), rng)
    )
    lip_texture = 1 + 0.22 * noise + 0.14 * lines + 0.08 * pores
    lip_colour = np.array([0.66, 0.32, 0.33]) * lip_texture[..., None]
    img = img * (1 - lip[..., None]) + lip[..., None] * lip_colour
    # eye sockets slightly darker, eyelid crease, lash lines
    for ex in (EYE_X, -EYE_X):
        d = np.exp(-(((X - ex) / 17) ** 2) - ((Y - EYE_Y) / 11) ** 2) * front
        img *= (1 - 0.22 * d)[..., None]
        t = np.clip((X - ex) / EYE_HALF_WIDTH, -1.2, 1.2)
        top = EYE_Y + 0.75 * t + lid_shape(np.clip(t, -1, 1), 5.6)
        crease = np.exp(-(((Y - (top + 3.2)) / 1.0) ** 2)) * (np.abs(t) < 1.05) * front
        img *= (1 - 0.28 * crease)[..., None]
        lash = np.exp(-(((Y - top + 0.3) / 0.8) ** 2)) * (np.abs(t) < 1.05) * front
        img *= (1 - 0.85 * lash)[..., None]
        bottom = EYE_Y + 0.75 * t - lid_shape(np.clip(t, -1, 1), 5.0)
        low = np.exp(-(((Y - bottom - 0.2) / 0.7) ** 2)) * (np.abs(t) < 1.0) * front
        img *= (1 - 0.45 * low)[..., None]
    # nostrils and the shadow under the nose
    for nx in (7.0, -7.0):
        n = np.exp(-(((X - nx) / 3.6) ** 2) - ((Y + 39.0) / 2.0) ** 2) * front
        img *= (1 - 0.75 * n)[..., None]
    # brows: hair strokes
    brow_img = np.zeros((h, w), np.float32)
    to_px = lambda x, y: _design_to_pixel(x, y)  # noqa: E731
    for s in (1.0, -1.0):
        for _ in range(260):
            u = rng.uniform(0, 1)
            bx = 14.0 + 38.0 * u
            by = 17.0 + 2.5 * np.sin(np.pi * (bx - 15) / 38) + rng.normal(0, 1.6) * (1.1 - 0.5 * u)
            length = rng.uniform(3.0, 6.0)
            ang = np.deg2rad(rng.uniform(10, 35) - 25 * u)
            p0 = to_px(s * bx, by)
            p1 = to_px(s * (bx + length * np.cos(ang)), by + length * np.sin(ang))
            cv2.line(brow_img, p0, p1, float(rng.uniform(0.5, 1.0)), 2, cv2.LINE_AA, shift=4)
    brow_img = cv2.GaussianBlur(brow_img, (0, 0), 0.8)
    brow_colour = np.array([0.20, 0.13, 0.09])
    a = np.clip(brow_img, 0, 1)[..., None] * 0.9
    img = img * (1 - a) + a * brow_colour
    # hair: everything above the hairline and at the back, with strands
    hairline = 78.0 - 0.012 * X**2
    hair = np.where(front, smoothstep(hairline - 4, hairline + 4, Y), 1.0)
    hair = np.maximum(hair, smoothstep(60, 72, ax) * smoothstep(-40, -10, Y))
    hair = np.where(Y < -60, hair * smoothstep(-110, -60, Y), hair)
    strands = value_noise((h, w), (40, 300), rng) * 0.5 + value_noise((h, w), (120, 600), rng) * 0.5
    hair_colour = np.array([0.17, 0.11, 0.07]) * (1 + 0.35 * strands[..., None])
    img = img * (1 - hair[..., None]) + hair[..., None] * hair_colour
    return np.clip(img, 0, 1)


def _lip_mask(X, Y):
    t = np.clip(np.abs(X) / 27.0, 0, 1)
    top = MOUTH_Y + 9.0 * (1 - t**2) ** 0.7 + 1.0 * np.exp(-(((np.abs(X) - 6) / 4) ** 2))
    bottom = MOUTH_Y - 10.0 * (1 - t**2) ** 0.7
    inside = (top > Y) & (bottom < Y) & (np.abs(X) < 27.0)
    m = inside.astype(np.float32)
    return cv2.GaussianBlur(m, (0, 0), 1.2)


def _design_to_pixel(x, y):
    q = front_direction(x, y)
    s, t = skin_uv(q)
    return (round(s * ATLAS_W * 16), round(t * ATLAS_H * 16))  # 4 fractional bits


def paint_atlas(rng):
    atlas = np.zeros((ATLAS_H, ATLAS_W, 3), np.float32)
    x0, y0, w, h = SKIN_CELL
    atlas[y0 : y0 + h, x0 : x0 + w] = paint_skin(rng)
    # eye: sclera with veins, a radial iris, the pupil
    x0, y0, w, h = EYE_CELL
    js, is_ = np.meshgrid(np.arange(w), np.arange(h))
    cx = (js + 0.5) / w * 2 - 1
    cy = 1 - (is_ + 0.5) / h * 2
    rho = np.hypot(cx, cy) * np.pi
    ang = np.arctan2(cy, cx)
    iris_r = np.arcsin(5.8 / EYEBALL_RADIUS)
    pupil_r = np.arcsin(2.2 / EYEBALL_RADIUS)
    veins = value_noise((h, w), (30, 30), rng)
    eye = np.ones((h, w, 3), np.float32) * np.array([0.93, 0.90, 0.87])
    eye *= (1 - 0.06 * np.abs(veins))[..., None]
    eye = eye * (1 - 0.3 * smoothstep(0.9, 1.6, rho)[..., None])
    radial = 0.5 + 0.5 * np.sin(ang * 37) * np.sin(ang * 11 + rho * 20)
    iris = (
        np.array([0.30, 0.42, 0.50])
        * (0.7 + 0.5 * radial[..., None])
        * (1 - 0.4 * smoothstep(iris_r * 0.7, iris_r, rho)[..., None])
    )
    m = smoothstep(iris_r + 0.02, iris_r - 0.02, rho)[..., None]
    eye = eye * (1 - m) + m * iris
    p = smoothstep(pupil_r + 0.02, pupil_r - 0.02, rho)[..., None]
    eye = eye * (1 - p) + p * np.array([0.03, 0.03, 0.04])
    atlas[y0 : y0 + h, x0 : x0 + w] = eye
    # teeth: ivory with dark gaps between teeth
    x0, y0, w, h = TEETH_CELL
    js = np.arange(w)[None, :] / w
    gaps = np.abs(np.sin(np.pi * js * 8.5)) ** 0.25
    tooth = np.array([0.92, 0.89, 0.80]) * (0.55 + 0.45 * gaps)[..., None]
    tooth = (
        np.broadcast_to(tooth, (h, w, 3))
        * (1 + 0.05 * value_noise((h, w), (16, 32), rng))[..., None]
    )
    atlas[y0 : y0 + h, x0 : x0 + w] = tooth
    # mouth cavity: dark red
    x0, y0, w, h = MOUTH_CELL
    cav = np.array([0.22, 0.05, 0.06]) * (1 + 0.3 * value_noise((h, w), (12, 24), rng))[..., None]
    atlas[y0 : y0 + h, x0 : x0 + w] = cav
    return (np.clip(atlas, 0, 1) * 255 + 0.5).astype(np.uint8)


# ---------------------------------------------------------------------------------------


def build():
    mesh = Mesh()
    hole = build_skin(mesh)
    build_neck(mesh, hole)
    build_eyes(mesh)
    lip_z = mesh.points[mesh.features["8.1"]][2]
    build_teeth(mesh, lip_z)
    build_mouth_cavity(mesh, lip_z)
    mesh.features["7.1"] = mesh.add(NECK_PIVOT, (0.0, 0.0), {"pivot"})
    points = mesh.array()
    triangles = np.array([t for tris in mesh.objects.values() for t in tris])
    basis = spline_basis(triangles, len(points), SUBDIVISION_LEVELS)
    surface = basis.N @ points
    fapus = compute_fapus({k: surface[v] for k, v in mesh.features.items()})
    tables = build_fap_tables(mesh, basis, fapus)
    return mesh, tables


def write(out_dir: Path):
    mesh, tables = build()
    out_dir.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(1997)
    atlas = paint_atlas(rng)
    cv2.imwrite(
        str(out_dir / "texture.png"),
        cv2.cvtColor(atlas, cv2.COLOR_RGB2BGR),
        [cv2.IMWRITE_PNG_COMPRESSION, 9],
    )
    document = {
        "format": "fapcodec-head-model",
        "version": 1,
        "name": "fapcodec-generic-head",
        "units": "mm",
        "axes": {"x": "the face's left", "y": "up", "z": "out of the face, towards the viewer"},
        "index_base": 0,
        "subdivision": {"scheme": "loop-limit", "levels": SUBDIVISION_LEVELS},
        "control_points": np.round(mesh.array(), 4).tolist(),
        "texture": {"file": "texture.png", "width": ATLAS_W, "height": ATLAS_H},
        "texture_coordinates": [[round(s, 6), round(t, 6)] for s, t in mesh.uv],
        "objects": [
            {"name": name, "triangles": [list(map(int, t)) for t in tris]}
            for name, tris in mesh.objects.items()
        ],
        "feature_points": dict(
            sorted(mesh.features.items(), key=lambda kv: [int(p) for p in kv[0].split(".")])
        ),
        "faps": [tables[k] for k in sorted(tables)],
    }
    (out_dir / "head.json").write_text(json.dumps(document, separators=(",", ":")) + "\n")


if __name__ == "__main__":
    write(Path(sys.argv[1] if len(sys.argv) > 1 else Path(__file__).parent / "generic"))
