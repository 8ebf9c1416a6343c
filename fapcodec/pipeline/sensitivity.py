"""How much the rendered picture changes with each parameter: what the quantiser steps
are chosen from (``fapcodec.coding.allocation``).

Geometry alone is a poor guide: a cheek lift moves many vertices but hardly changes the
shading, while a head rotation shifts the silhouette against the background. So the
sensitivity is measured on rendered luma, by finite differences at a few frames of the
sequence being coded.
"""

from __future__ import annotations

import numpy as np

from fapcodec.camera import Camera
from fapcodec.render.renderer import NEAR, PixelBox, Renderer
from fapcodec.scene import Scene
from fapcodec.video.colour import rgb_to_luma

SAMPLE_FRAMES = 3
# Each parameter is moved until its furthest vertex shifts by this much: large enough to
# change whole pixels of an 8-bit rendering, small enough to stay close to linear.
PROBE_PIXELS = 0.5
_GEOMETRY_PROBE = 1e-3  # parameter change for the geometric displacement estimate
# pixels around the moved triangles' footprint: half a pixel holds a pixel's samples, the
# rest is room for the projection's rounding against the rasteriser's
_REGION_MARGIN = 2.0


def image_sensitivity(
    scene: Scene,
    values: np.ndarray,
    samples: int = SAMPLE_FRAMES,
    wanted: np.ndarray | None = None,
):
    """Per parameter: mean squared luma change per pixel and per unit of it squared,
    averaged over ``samples`` frames spread over ``values`` (frames, parameters); only for
    the ``wanted`` parameters (a mask; default all), 0 for the others."""
    values = np.atleast_2d(np.asarray(values, dtype=float))
    frames = np.unique(np.linspace(0, len(values) - 1, min(samples, len(values))).round())
    wanted = np.ones(values.shape[1], bool) if wanted is None else np.asarray(wanted, bool)
    with Renderer(scene.model, scene.camera) as renderer:
        return _sensitivity(renderer, scene, values, frames.astype(int), wanted)


def _sensitivity(
    renderer: Renderer, scene: Scene, values: np.ndarray, frames, wanted: np.ndarray
) -> np.ndarray:
    camera, triangles = scene.camera, scene.model.basis.triangles
    sensitivity = np.zeros(values.shape[1])
    for frame in frames:
        pose = values[frame]
        base_vertices = scene.vertices(pose)
        base_points = camera.project(base_vertices)
        base = _luma(renderer.render_colour(base_vertices))
        for k in np.flatnonzero(wanted):
            probe = pose.copy()
            probe[k] += _GEOMETRY_PROBE
            shift = np.linalg.norm(camera.project(scene.vertices(probe)) - base_points, axis=1)
            pixels_per_unit = shift.max() / _GEOMETRY_PROBE
            if pixels_per_unit < 1e-9:
                continue  # moves nothing: no picture error either
            probe[k] = pose[k] + PROBE_PIXELS / pixels_per_unit
            vertices = scene.vertices(probe)
            region = _changed_region(camera, triangles, base_vertices, vertices)
            if region is None:
                continue  # what moves is out of the picture
            x0, y0, x1, y1 = region
            # the picture changes within the region only: the whole picture's change is
            # the region's and 0 elsewhere, its mean as over a whole render
            shown = _luma(renderer.render_colour_region(vertices, region))
            change = np.zeros_like(base)
            change[y0:y1, x0:x1] = (shown - base[y0:y1, x0:x1]) / (probe[k] - pose[k])
            sensitivity[k] += np.mean(change**2)
    return sensitivity / len(frames)


def _changed_region(
    camera: Camera, triangles: np.ndarray, before: np.ndarray, after: np.ndarray
) -> PixelBox | None:
    """The pixel box (x0, y0, x1, y1) outside which the model's own picture is the same
    at rendered vertices ``before`` and ``after``: every pixel a triangle with a moved
    corner covers at either, and a margin. A pixel's colour depends only on the
    triangles over it (no photo, no backdrop; the shading is baked on the neutral
    surface), and pixel X's samples lie within X - 0.5 .. X + 0.5. None where no
    triangle moves or the box lies outside the picture; the whole picture where a moved
    corner is not in front of the near plane, whose triangle the corners do not bound
    once clipped."""
    moved = np.any(before != after, axis=1)[triangles].any(axis=1)
    if not moved.any():
        return None
    corners = np.unique(triangles[moved])
    depths = np.concatenate([before[corners, 2], after[corners, 2]])
    if not np.all(depths > NEAR):
        return 0, 0, camera.width, camera.height
    points = np.vstack([camera.project(before[corners]), camera.project(after[corners])])
    low = np.floor(points.min(axis=0) - _REGION_MARGIN).astype(int)
    high = np.ceil(points.max(axis=0) + _REGION_MARGIN).astype(int) + 1
    x0, y0 = np.maximum(low, 0)
    x1, y1 = np.minimum(high, (camera.width, camera.height))
    if x0 >= x1 or y0 >= y1:
        return None
    return int(x0), int(y0), int(x1), int(y1)


def _luma(rgb: np.ndarray) -> np.ndarray:
    """Luma as the decoded 8-bit video holds it."""
    return rgb_to_luma(rgb).astype(float)
