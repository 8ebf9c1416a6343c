"""The person's appearance: the first frame mapped onto the fitted model as its texture.

The paper's real-video experiment textures a laser scan; we texture the fitted generic
head with the first frame itself (projective texture mapping). Each rendered vertex gets
the texture coordinate of its projection into frame 0 at the fitted parameters and its
depth there; the renderer compares, per pixel, that depth with the depth frame 0 saw at
that texture coordinate (as in shadow mapping), so a surface point shows the photo where
frame 0 saw it and the model's own texture where it was hidden: the mouth cavity and the
teeth behind the lips (darkened, see ``INTERIOR_SHADE`` in the renderer), eyelid
undersides, the back of the head. Surface points outside
frame 0's picture take its nearest edge. Rendering the model at the fitted parameters
reproduces frame 0 up to resampling, so the analysis-by-synthesis loop compares every
later frame with the person, not with the generic face.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from fapcodec.model import HeadModel
from fapcodec.model.shape import Shape, adapt_model
from fapcodec.render.camera import Camera
from fapcodec.scene import Scene

DEPTH_TOLERANCE = 3.0  # mm: a point this far behind the surface frame 0 saw was hidden
# The depth frame 0 saw is taken as the farthest within this many pixels: a steep surface
# (chin, neck, the silhouette) changes depth by more than the tolerance from one pixel to
# the next, and the photo would flicker in stripes there; a hidden surface (teeth behind
# the lips, an eyelid's underside) lies far behind everything near it.
DEPTH_REACH = 1  # pixels


@dataclass(frozen=True)
class Photo:
    image: np.ndarray  # (H, W, 3) uint8 RGB: the (decoded) first frame
    depth: np.ndarray  # (H, W) float32: camera z frame 0 saw, mm; 0 off the model
    vertex_uv: np.ndarray  # (V, 2) float32: texture coordinates in image (t = 0 at the top)
    vertex_depth: np.ndarray  # (V,) float32: each vertex's camera z in frame 0, mm


def photo_from_frame(scene: Scene, params: np.ndarray, image: np.ndarray, geometry) -> Photo:
    """Map ``image`` (frame 0, at the camera's size) onto the model at ``params``;
    ``geometry`` is the model rendered there (a ``RenderedFrame``), for the visibility."""
    camera = scene.camera
    if image.shape != (camera.height, camera.width, 3):
        raise ValueError(f"a photo of shape {image.shape} does not fit the camera")
    vertices = scene.vertices(params)
    uv = (camera.project(vertices) + 0.5) / np.array([camera.width, camera.height])
    return Photo(
        image=np.ascontiguousarray(image, dtype=np.uint8),
        depth=cv2.dilate(
            geometry.depth.astype(np.float32), np.ones((2 * DEPTH_REACH + 1,) * 2, np.uint8)
        ),
        vertex_uv=uv.astype(np.float32),
        vertex_depth=vertices[:, 2].astype(np.float32),
    )


def photographed_scene(
    model: HeadModel, camera: Camera, shape: Shape, mapping: np.ndarray, picture: np.ndarray
) -> tuple[Scene, Photo]:
    """The scene of a real video and the person's photo on it: the generic ``model``
    adapted by ``shape``, seen by ``camera``, with ``picture`` (the decoded frame 0) mapped
    on at the parameters ``mapping``. The encoder and the decoder both build it from what
    the stream carries, so both render the same person."""
    from fapcodec.render.renderer import Renderer

    scene = Scene(adapt_model(model, shape), camera)
    geometry = Renderer(scene.model, camera).render(scene.vertices(mapping))
    return scene, photo_from_frame(scene, mapping, picture, geometry)
