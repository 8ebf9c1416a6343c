"""How much the rendered picture changes with each parameter: what the quantiser steps
are chosen from (``fapcodec.coding.allocation``).

Geometry alone is a poor guide: a cheek lift moves many vertices but hardly changes the
shading, while a head rotation shifts the silhouette against the background. So the
sensitivity is measured on rendered luma, by finite differences at a few frames of the
sequence being coded.
"""

from __future__ import annotations

import numpy as np

from fapcodec.render.renderer import Renderer
from fapcodec.scene import Scene
from fapcodec.video.colour import rgb_to_luma

SAMPLE_FRAMES = 3
# Each parameter is moved until its furthest vertex shifts by this much: large enough to
# change whole pixels of an 8-bit rendering, small enough to stay close to linear.
PROBE_PIXELS = 0.5
_GEOMETRY_PROBE = 1e-3  # parameter change for the geometric displacement estimate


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
    sensitivity = np.zeros(values.shape[1])
    for frame in frames:
        pose = values[frame]
        base_points = scene.camera.project(scene.vertices(pose))
        base = _luma(renderer, scene, pose)
        for k in np.flatnonzero(wanted):
            probe = pose.copy()
            probe[k] += _GEOMETRY_PROBE
            shift = np.linalg.norm(
                scene.camera.project(scene.vertices(probe)) - base_points, axis=1
            )
            pixels_per_unit = shift.max() / _GEOMETRY_PROBE
            if pixels_per_unit < 1e-9:
                continue  # moves nothing: no picture error either
            probe[k] = pose[k] + PROBE_PIXELS / pixels_per_unit
            change = (_luma(renderer, scene, probe) - base) / (probe[k] - pose[k])
            sensitivity[k] += np.mean(change**2)
    return sensitivity / len(frames)


def _luma(renderer: Renderer, scene: Scene, params: np.ndarray) -> np.ndarray:
    """Luma as the decoded 8-bit video holds it."""
    return rgb_to_luma(renderer.render_colour(scene.vertices(params))).astype(float)
