"""The person's appearance: the first frame mapped onto the fitted model as its texture.

The paper's real-video experiment textures a laser scan; we texture the fitted generic
head with the first frame itself (projective texture mapping). Each rendered vertex gets
the texture coordinate of its projection into frame 0 at the fitted parameters, and every
surface point shows the photo there: what frame 0 saw of it, or, where frame 0 did not
see it (the mouth's inside behind closed lips, an eyeball's part under the lid, the neck
under the chin), what covered it there, the person's own lips, lids and chin: colours of
this person, where the generic head's teeth, mouth cavity and sclera are another face's.
Surface points outside frame 0's picture take its nearest edge.
Rendering the model at the fitted parameters reproduces frame 0 up to resampling, so the
analysis-by-synthesis loop compares every later frame with the person, not with the
generic face.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fapcodec.camera import Camera
from fapcodec.model import HeadModel
from fapcodec.model.shape import Shape, adapt_model
from fapcodec.scene import Scene


@dataclass(frozen=True)
class Photo:
    image: np.ndarray  # (H, W, 3) uint8 RGB: the (decoded) first frame
    vertex_uv: np.ndarray  # (V, 2) float32: texture coordinates in image (t = 0 at the top)


def photo_from_frame(scene: Scene, params: np.ndarray, image: np.ndarray) -> Photo:
    """Map ``image`` (frame 0, at the camera's size) onto the model at ``params``."""
    camera = scene.camera
    if image.shape != (camera.height, camera.width, 3):
        raise ValueError(f"a photo of shape {image.shape} does not fit the camera")
    uv = (camera.project(scene.vertices(params)) + 0.5) / np.array([camera.width, camera.height])
    return Photo(image=np.ascontiguousarray(image, dtype=np.uint8), vertex_uv=uv.astype(np.float32))


def photographed_scene(
    model: HeadModel, camera: Camera, shape: Shape, mapping: np.ndarray, picture: np.ndarray
) -> tuple[Scene, Photo]:
    """The scene of a real video and the person's photo on it: the generic ``model``
    adapted by ``shape``, seen by ``camera``, with ``picture`` (the decoded frame 0) mapped
    on at the parameters ``mapping``. The encoder and the decoder both build it from what
    the stream carries, so both render the same person."""
    scene = Scene(adapt_model(model, shape), camera)
    return scene, photo_from_frame(scene, mapping, picture)
