"""The per-pixel linear system of eqs. (4)-(9).

For every pixel showing the head, the optical-flow constraint (4)
``I_X u + I_Y v + I_t = 0`` is combined with the model's motion: FAP changes ``a`` move
the control points (5), the rendered vertices through ``N`` (1) and the visible surface
point through its barycentric coordinates (6), ``x' = x + T a`` (7); projected to first
order (8) this gives one equation per pixel (9)

    (1/z) [I_X fx t_x + I_Y fy t_y + (I_X fx X_n + I_Y fy Y_n) t_z] a = I_t

with ``I_t`` = real frame - synthetic frame and ``z`` the model's depth. Built without
Python loops over pixels: the barycentric gather is one sparse matrix (9 entries per row).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
import scipy.sparse as sp

from fapcodec.render.camera import Camera
from fapcodec.render.renderer import RenderedFrame

GRADIENT_SMOOTHING = 0.8  # pixels: pre-smoothing of both images before differentiating
EDGE_MARGIN = 2  # pixels near the silhouette are left out: the background does not move
OCCLUSION_MARGIN = 1  # pixels on either side of an occlusion edge are left out


@dataclass(frozen=True)
class LinearSystem:
    A: np.ndarray  # (pixels, parameters)
    b: np.ndarray  # (pixels,) I_t
    rows: np.ndarray  # (pixels,) image row and column of each equation
    cols: np.ndarray


def image_gradients(image: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Central differences of the pre-smoothed image, per pixel."""
    smooth = cv2.GaussianBlur(image, (0, 0), GRADIENT_SMOOTHING)
    gx = cv2.Sobel(smooth, cv2.CV_32F, 1, 0, ksize=1, scale=0.5)
    gy = cv2.Sobel(smooth, cv2.CV_32F, 0, 1, ksize=1, scale=0.5)
    return gx, gy


def occlusion_edges(frame: RenderedFrame, patch_corners: np.ndarray) -> np.ndarray:
    """Pixels next to a neighbour showing a part of the surface that is not adjacent to
    theirs: an eyelid over the eyeball, the upper lip over the lower one, the nose over a
    cheek. Two rendered triangles are adjacent when their control patches share a control
    point (``patch_corners``: the control triangle of each rendered triangle)."""
    tri = frame.triangle
    edge = np.zeros(tri.shape, bool)
    for a, b in (
        ((slice(None), slice(1, None)), (slice(None), slice(None, -1))),
        ((slice(1, None), slice(None)), (slice(None, -1), slice(None))),
    ):
        ta, tb = tri[a], tri[b]
        both = (ta >= 0) & (tb >= 0) & (ta != tb)
        pa, pb = patch_corners[ta[both]], patch_corners[tb[both]]
        apart = ~(pa[:, :, None] == pb[:, None, :]).any(axis=(1, 2))
        cut = np.zeros(ta.shape, bool)
        cut[both] = apart
        edge[a] |= cut
        edge[b] |= cut
    if OCCLUSION_MARGIN > 1:
        size = 2 * OCCLUSION_MARGIN - 1
        edge = cv2.dilate(edge.astype(np.uint8), np.ones((size, size), np.uint8)) > 0
    return edge


def usable_pixels(frame: RenderedFrame, patch_corners: np.ndarray) -> np.ndarray:
    """Pixels whose equations are trusted: inside the silhouette by a margin (the
    background does not move with the head) and off occlusion edges, where the motion is
    discontinuous and the first-order flow of eq. (8) does not hold."""
    inside = frame.silhouette.astype(np.uint8)
    kernel = np.ones((2 * EDGE_MARGIN + 1, 2 * EDGE_MARGIN + 1), np.uint8)
    core = cv2.erode(inside, kernel, borderType=cv2.BORDER_CONSTANT, borderValue=0) > 0
    return core & ~occlusion_edges(frame, patch_corners)


def build_system(
    frame: RenderedFrame,
    synthetic: np.ndarray,
    real: np.ndarray,
    camera: Camera,
    triangles: np.ndarray,
    patch_corners: np.ndarray,
    vertex_jacobian: np.ndarray,
) -> LinearSystem:
    """Eq. (9) at every usable pixel.

    ``vertex_jacobian`` is (V, 3, P): d(camera-frame vertex)/d(parameter) at the current
    estimate. ``synthetic`` and ``real`` are luma images of the camera's size;
    ``patch_corners`` gives the control triangle of each rendered triangle.
    """
    mask = usable_pixels(frame, patch_corners)
    gx_s, gy_s = image_gradients(synthetic)
    gx_r, gy_r = image_gradients(real)
    rows, cols = np.nonzero(mask)
    Ix = 0.5 * (gx_s[rows, cols] + gx_r[rows, cols])
    Iy = 0.5 * (gy_s[rows, cols] + gy_r[rows, cols])
    It = (real[rows, cols] - synthetic[rows, cols]).astype(np.float64)
    z = frame.depth[rows, cols].astype(np.float64)
    Xn = (cols - camera.X0) / camera.fx
    Yn = (rows - camera.Y0) / camera.fy
    g = np.stack(
        [Ix * camera.fx / z, Iy * camera.fy / z, (Ix * camera.fx * Xn + Iy * camera.fy * Yn) / z],
        axis=1,
    )  # (n, 3): the bracket of eq. (9) per axis of t
    corners = triangles[frame.triangle[rows, cols]]  # (n, 3) rendered vertices
    lam = frame.barycentric[rows, cols].astype(np.float64)  # (n, 3)
    n = len(rows)
    values = (lam[:, :, None] * g[:, None, :]).reshape(n, 9)
    columns = (corners[:, :, None] * 3 + np.arange(3)[None, None, :]).reshape(n, 9)
    V, _, P = vertex_jacobian.shape
    gather = sp.csr_matrix(
        (values.ravel(), columns.ravel(), np.arange(0, 9 * n + 1, 9)), shape=(n, 3 * V)
    )
    A = gather @ vertex_jacobian.reshape(3 * V, P)
    return LinearSystem(A=np.asarray(A), b=It, rows=rows, cols=cols)
