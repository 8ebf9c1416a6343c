"""The per-pixel linear system of eqs. (4)-(9).

For every pixel showing the head, the optical-flow constraint (4)
``I_X u + I_Y v + I_t = 0`` is combined with the model's motion: FAP changes ``a`` move
the control points (5), the rendered vertices through ``N`` (1) and the visible surface
point through its barycentric coordinates (6), ``x' = x + T a`` (7); projected to first
order (8) this gives one equation per pixel (9)

    (1/z) [I_X fx t_x + I_Y fy t_y + (I_X fx X_n + I_Y fy Y_n) t_z] a = I_t

with ``I_t`` = real frame - synthetic frame and ``z`` the model's depth. Built without
Python loops over pixels: the barycentric gather is one sparse matrix (9 entries per row).

Along the edges of the outer surface's openings (lids over the eyeballs, lips over teeth
and mouth cavity) the smoothed picture mixes two surfaces that move differently, and the
edge moves with the front one. With the picture of what lies behind (``Layers``: the same
view without the outer surface) the change of the smoothed picture ``S`` there is, to
first order, with ``C`` the front surface's smoothed coverage and ``B`` the smoothed
picture behind it,

    dS = -grad S . u_front - (1 - C) grad B . (u_behind - u_front)

(S = C F + (1 - C) B; the front's texture and its edge move with u_front, the surface
behind with u_behind), so such pixels get that row instead of being left out.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
import scipy.sparse as sp

from fapcodec.analysis.jacobian import VertexJacobian
from fapcodec.camera import Camera
from fapcodec.model.assets import HeadModel
from fapcodec.render.renderer import RenderedFrame

# pixels: pre-smoothing of both images before differentiating (the default; the analysis'
# settings choose): the least that keeps the Table 1 pair out of a local minimum, and more
# blurs the edges the estimate rests on (`python -m benchmarks.sweep gradient_smoothing=`)
GRADIENT_SMOOTHING = 0.6
EDGE_MARGIN = 2  # pixels near the silhouette are left out: the background does not move
OCCLUSION_REACH = 2  # pixels behind an occlusion edge that are left out
FRONT_REACH = 1  # pixels in front of it that are left out: smoothing mixes the far side in
# ... where the lips meet over the mouth's inside. A nearly closed mouth is a slit under a
# pixel wide between two parts of the same surface, and the pixels along it are the only
# ones that show whether it is open: left out at the reaches above, an upper lip that ends
# too low stays there. Elsewhere the wider reaches hold, as smoothing mixes the far side in
MOUTH_OCCLUSION_REACH, MOUTH_FRONT_REACH = 1, 0


@dataclass(frozen=True)
class Layers:
    """What the outer surface hides, for the rows along its openings' edges."""

    behind: RenderedFrame  # the same view without the outer surface
    behind_luma: np.ndarray  # its luma, as the synthetic frame's
    outer_triangles: np.ndarray  # (rendered triangles,) bool: part of the outer surface
    inner_triangles: np.ndarray  # ... of the objects whose edges with it get such rows


@dataclass(frozen=True)
class LinearSystem:
    A: np.ndarray  # (pixels, parameters)
    b: np.ndarray  # (pixels,) I_t
    rows: np.ndarray  # (pixels,) image row and column of each equation
    cols: np.ndarray
    two_layer: int = 0  # the last rows are this many two-layer rows (Layers)
    observed: int = 0  # the first rows are this many rows of landmarks or priors (not pixels)
    # ... of which the first are this many pulls of a prior (the eyes' gaze), not
    # observations: never down-weighted as outliers
    priors: int = 0

    @property
    def pixel_cost(self) -> float:
        """The mean squared temporal difference over the pixels' rows."""
        pixels = self.b[self.observed :]
        return float(np.mean(pixels**2)) if len(pixels) else 0.0

    @property
    def cost(self) -> float:
        """What a step must lower: the squared residuals of every row, per pixel."""
        pixels = len(self.b) - self.observed
        return float(np.sum(self.b**2) / pixels) if pixels else 0.0


def smoothed(image: np.ndarray, sigma: float = GRADIENT_SMOOTHING) -> np.ndarray:
    return cv2.GaussianBlur(np.asarray(image, np.float32), (0, 0), sigma)


def gradients(image: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Central differences, per pixel."""
    gx = cv2.Sobel(image, cv2.CV_32F, 1, 0, ksize=1, scale=0.5)
    gy = cv2.Sobel(image, cv2.CV_32F, 0, 1, ksize=1, scale=0.5)
    return gx, gy


class ControlPatches:
    """Which control patch (control triangle) each rendered triangle lies on, and which
    patches share a control point: those of two rendered triangles that share none meet
    at an occlusion edge (``occluded_pixels``), not along the surface."""

    def __init__(self, patch_corners: np.ndarray):
        """``patch_corners``: (rendered triangles, 3) the control points of each one's patch."""
        corners, patch = np.unique(np.sort(patch_corners, axis=1), axis=0, return_inverse=True)
        self.patch = patch.reshape(-1)
        # patch x control point incidence; two patches touch where they share a point
        incidence = sp.csr_matrix(
            (np.ones(corners.size), (np.repeat(np.arange(len(corners)), 3), corners.ravel())),
            shape=(len(corners), int(corners.max()) + 1),
        )
        self.touching = (incidence @ incidence.T).toarray() > 0

    @classmethod
    def of_model(cls, model: HeadModel) -> ControlPatches:
        return cls(model.triangles[model.basis.patch])

    def apart(self, ta: np.ndarray, tb: np.ndarray) -> np.ndarray:
        """Whether the patches of rendered triangles ``ta`` and ``tb`` share no control point."""
        return self.apart_from_patches(self.patch[ta], tb)

    def apart_from_patches(self, pa: np.ndarray, tb: np.ndarray) -> np.ndarray:
        """``apart`` of triangles ``tb`` from those lying on patches ``pa``."""
        return ~self.touching[pa, self.patch[tb]]


def occluded_pixels(
    frame: RenderedFrame, patches: ControlPatches, narrow: np.ndarray | None = None
) -> np.ndarray:
    """Pixels just behind an occlusion edge: an eyeball next to the lid over it, teeth
    next to a lip, the lower lip where the upper one overlaps it.

    Two pixels meet at an occlusion edge when their control patches share no control
    point (``patches``). The edge
    moves with the front surface, so a pixel with a nearer, non-adjacent surface within
    the reach of the gradient filter sees the edge move over it with the wrong motion and
    is left out; on the front side only the pixels right at the edge go, because the
    pre-smoothing mixes what the far side disoccludes into them. The pixels of
    ``narrow`` ((H, W) bool) use MOUTH_OCCLUSION_REACH and MOUTH_FRONT_REACH instead.
    """
    tri, depth = frame.triangle, frame.depth
    h, w = tri.shape
    r = max(OCCLUSION_REACH, MOUTH_OCCLUSION_REACH)
    # first a cheap pass over 4-neighbours finds the band along occlusion edges
    edge = np.zeros(tri.shape, bool)
    for dr, dc in ((0, 1), (1, 0)):
        a = tri[: h - dr, : w - dc]
        b = tri[dr:, dc:]
        both = (a >= 0) & (b >= 0) & (a != b)
        cut = np.zeros(a.shape, bool)
        cut[both] = patches.apart(a[both], b[both])
        edge[: h - dr, : w - dc] |= cut
        edge[dr:, dc:] |= cut
    narrow = np.zeros(tri.shape, bool) if narrow is None else narrow
    band = np.where(narrow, _dilated(edge, MOUTH_OCCLUSION_REACH), _dilated(edge, OCCLUSION_REACH))
    rows, cols = np.nonzero(band & (tri >= 0))
    reach = np.where(narrow[rows, cols], MOUTH_OCCLUSION_REACH, OCCLUSION_REACH)
    front_reach = np.where(narrow[rows, cols], MOUTH_FRONT_REACH, FRONT_REACH)
    occluded = np.zeros(len(rows), bool)
    # flat indices into the pictures padded by the reach with no triangle: every
    # neighbour within it is an index, none falls off the picture
    stride = w + 2 * r
    tri_padded = np.pad(tri, r, constant_values=-1).ravel()
    depth_padded = np.pad(depth, r).ravel()
    at_pixel = (rows + r) * stride + (cols + r)
    own, own_depth = tri_padded[at_pixel], depth_padded[at_pixel]
    own_patch = patches.patch[own]
    for dr in range(-r, r + 1):
        for dc in range(-r, r + 1):
            distance = max(abs(dr), abs(dc))
            at = at_pixel + (dr * stride + dc)
            other = tri_padded[at]
            check = (other >= 0) & (other != own) & ~occluded & (distance <= reach)
            far = check & (distance > front_reach)  # beyond it only the far side is cut
            check[far] = depth_padded[at[far]] < own_depth[far]
            checked = np.flatnonzero(check)
            apart = patches.apart_from_patches(own_patch[checked], other[checked])
            occluded[checked[apart]] = True
    out = np.zeros(tri.shape, bool)
    out[rows[occluded], cols[occluded]] = True
    return out


def _dilated(mask: np.ndarray, reach: int) -> np.ndarray:
    kernel = np.ones((2 * reach + 1, 2 * reach + 1), np.uint8)
    return cv2.dilate(mask.astype(np.uint8), kernel) > 0


def silhouette_core(frame: RenderedFrame) -> np.ndarray:
    """Pixels inside the silhouette by EDGE_MARGIN: the background does not move with the
    head."""
    inside = frame.silhouette.astype(np.uint8)
    kernel = np.ones((2 * EDGE_MARGIN + 1, 2 * EDGE_MARGIN + 1), np.uint8)
    return cv2.erode(inside, kernel, borderType=cv2.BORDER_CONSTANT, borderValue=0) > 0


def usable_pixels(
    frame: RenderedFrame, patches: ControlPatches, layers: Layers | None = None
) -> np.ndarray:
    """Pixels whose equations are trusted: inside the silhouette's core and not just behind
    an occlusion edge. With ``layers``, where the view behind the outer surface shows the
    mouth's inside, the edges there (the upper lip over the lower one as the mouth closes)
    leave out only MOUTH_OCCLUSION_REACH behind them and nothing in front."""
    mouth = None
    if layers is not None:
        behind = layers.behind.triangle
        mouth = (behind >= 0) & layers.inner_triangles[np.maximum(behind, 0)]
    return silhouette_core(frame) & ~occluded_pixels(frame, patches, mouth)


def build_system(
    frame: RenderedFrame,
    synthetic: np.ndarray,
    real: np.ndarray,
    camera: Camera,
    triangles: np.ndarray,
    patches: ControlPatches,
    vertex_jacobian: np.ndarray | VertexJacobian,
    smoothing: float = GRADIENT_SMOOTHING,
    layers: Layers | None = None,
) -> LinearSystem:
    """Eq. (9) at every usable pixel; with ``layers``, also the two-layer rows along the
    edges of the outer surface's openings (the module docstring), whose pixels would
    otherwise be left out.

    ``vertex_jacobian`` is (V, 3, P): d(camera-frame vertex)/d(parameter) at the current
    estimate (an array, or a VertexJacobian that computes the rows the pixels need).
    ``synthetic`` and ``real`` are luma images of the camera's size; ``patches`` tells
    which rendered triangles meet at occlusion edges.
    """
    mask = usable_pixels(frame, patches, layers)
    # both images are pre-smoothed once; gradients and the temporal difference come from
    # the same smoothed images, so I_t holds no detail finer than the gradients can explain
    synthetic, real = smoothed(synthetic, smoothing), smoothed(real, smoothing)
    gx_s, gy_s = gradients(synthetic)
    gx_r, gy_r = gradients(real)
    gx, gy = 0.5 * (gx_s + gx_r), 0.5 * (gy_s + gy_r)
    if layers is not None:
        edge = _opening_edges(frame, layers)
        mask &= ~edge.pixels
    rows, cols = np.nonzero(mask)
    motion = _MotionRows(camera, triangles, vertex_jacobian)
    A = motion(gx, gy, _points(frame, rows, cols), rows, cols)
    if layers is not None:
        r, c = edge.rows, edge.cols
        # the smoothing of (1 - C) grad B, as one: the surface behind shows only where the
        # outer one leaves it uncovered
        uncovered = (~edge.outer).astype(np.float32)
        wx, wy = (
            smoothed(g * uncovered, smoothing)
            for g in gradients(np.asarray(layers.behind_luma, np.float32))
        )
        # with W = G * ((1 - C) grad B): grad S . u_front + W . (u_behind - u_front), gathered
        # per surface as (grad S - W) . u_front + W . u_behind
        edge_rows = motion(gx - wx, gy - wy, edge.front, r, c) + motion(wx, wy, edge.behind, r, c)
        A, rows, cols = (
            np.vstack([A, edge_rows]),
            np.concatenate([rows, r]),
            np.concatenate([cols, c]),
        )
    It = (real[rows, cols] - synthetic[rows, cols]).astype(np.float64)
    two_layer = len(edge.rows) if layers is not None else 0
    return LinearSystem(A=A, b=It, rows=rows, cols=cols, two_layer=two_layer)


def _points(frame: RenderedFrame, rows: np.ndarray, cols: np.ndarray) -> tuple:
    """The surface points ``frame`` shows at the pixels: triangle, barycentrics, depth."""
    return frame.triangle[rows, cols], frame.barycentric[rows, cols], frame.depth[rows, cols]


class _MotionRows:
    """The left side of eq. (9) at given pixels, for given gradient images and, per pixel,
    the surface point whose motion they follow (triangle, barycentrics, depth)."""

    def __init__(
        self, camera: Camera, triangles: np.ndarray, vertex_jacobian: np.ndarray | VertexJacobian
    ):
        self.camera, self.triangles, self.jacobian = camera, triangles, vertex_jacobian

    def __call__(self, gx, gy, points, rows, cols) -> np.ndarray:
        camera = self.camera
        triangle, barycentric, depth = points
        Ix, Iy = gx[rows, cols], gy[rows, cols]
        z = depth.astype(np.float64)
        Xn = (cols - camera.X0) / camera.fx
        Yn = (rows - camera.Y0) / camera.fy
        g = np.stack(
            [
                Ix * camera.fx / z,
                Iy * camera.fy / z,
                (Ix * camera.fx * Xn + Iy * camera.fy * Yn) / z,
            ],
            axis=1,
        )  # (n, 3): the bracket of eq. (9) per axis of t
        corners = self.triangles[triangle]  # (n, 3) rendered vertices
        # the Jacobian's rows of the vertices shown alone, renumbered in order
        shown = np.zeros(len(self.jacobian), bool)
        shown[corners] = True
        vertices = np.flatnonzero(shown)
        renumbered = np.zeros(len(shown), np.int64)
        renumbered[vertices] = np.arange(len(vertices))
        jacobian = self.jacobian[vertices]
        jacobian = jacobian.reshape(3 * len(vertices), jacobian.shape[2])
        lam = barycentric.astype(np.float64)  # (n, 3)
        n = len(rows)
        values = (lam[:, :, None] * g[:, None, :]).reshape(n, 9)
        columns = (renumbered[corners][:, :, None] * 3 + np.arange(3)[None, None, :]).reshape(n, 9)
        gather = sp.csr_matrix(
            (values.ravel(), columns.ravel(), np.arange(0, 9 * n + 1, 9)),
            shape=(n, jacobian.shape[0]),
        )
        return np.asarray(gather @ jacobian)


@dataclass(frozen=True)
class _OpeningEdges:
    pixels: np.ndarray  # (H, W) bool: the rows of these pixels are the two-layer ones
    rows: np.ndarray
    cols: np.ndarray
    outer: np.ndarray  # (H, W) bool: the outer surface is what a pixel shows
    front: tuple  # per pixel (see _points): the outer surface's point
    behind: tuple  # ... and the point behind it


def _opening_edges(frame: RenderedFrame, layers: Layers) -> _OpeningEdges:
    """Pixels within OCCLUSION_REACH of an edge between the outer surface and what shows
    through its openings, inside the silhouette's core, with both surfaces' points: a
    pixel of the outer surface has its own and the one behind (from ``layers.behind``); a
    pixel behind it takes the front point of the nearest outer pixel."""
    tri = frame.triangle
    outer = (tri >= 0) & layers.outer_triangles[np.maximum(tri, 0)]
    inner = (tri >= 0) & layers.inner_triangles[np.maximum(tri, 0)]
    edge = np.zeros(tri.shape, bool)
    for a, b in ((np.s_[:, 1:], np.s_[:, :-1]), (np.s_[1:, :], np.s_[:-1, :])):
        meet = (outer[a] & inner[b]) | (inner[a] & outer[b])
        edge[a] |= meet
        edge[b] |= meet
    r = OCCLUSION_REACH
    band = _dilated(edge, r)
    behind = layers.behind
    band &= silhouette_core(frame) & ((outer & (behind.triangle >= 0)) | inner)
    # where the opening is a slit (outer pixels on both sides within the reach) the two
    # lips, moving apart, meet inside one smoothing kernel, which the rows assume not
    h, w = tri.shape
    rows, cols = np.nonzero(band & inner)
    slit = np.zeros(len(rows), bool)
    for axis in ((1, 0), (0, 1)):
        sides = []
        for sign in (-1, 1):
            near = np.zeros(len(rows), bool)
            for d in range(1, r + 1):
                nr = np.clip(rows + sign * d * axis[0], 0, h - 1)
                nc = np.clip(cols + sign * d * axis[1], 0, w - 1)
                near |= outer[nr, nc]
            sides.append(near)
        slit |= sides[0] & sides[1]
    band[rows[slit], cols[slit]] = False
    rows, cols = rows[~slit], cols[~slit]
    # the nearest outer pixel of each inner one, nearest first
    source = np.full((len(rows), 2), -1)
    offsets = [(i, j) for i in range(-r - 1, r + 2) for j in range(-r - 1, r + 2) if i or j]
    for dr, dc in sorted(offsets, key=lambda o: o[0] ** 2 + o[1] ** 2):
        nr, nc = np.clip(rows + dr, 0, h - 1), np.clip(cols + dc, 0, w - 1)
        found = (source[:, 0] < 0) & outer[nr, nc]
        source[found] = np.stack([nr[found], nc[found]], axis=1)
    lost = source[:, 0] < 0
    band[rows[lost], cols[lost]] = False
    source = source[~lost]
    # both in raster order: the inner pixels of the band are those just kept
    rows, cols = np.nonzero(band)
    on_outer = outer[rows, cols]
    front_rows, front_cols = rows.copy(), cols.copy()
    front_rows[~on_outer], front_cols[~on_outer] = source[:, 0], source[:, 1]
    back = _points(frame, rows, cols)
    for own, hidden in zip(back, _points(behind, rows[on_outer], cols[on_outer]), strict=True):
        own[on_outer] = hidden
    return _OpeningEdges(band, rows, cols, outer, _points(frame, front_rows, front_cols), back)
