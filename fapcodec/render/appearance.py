"""The person's appearance: the first frame mapped onto the fitted model as its texture.

The paper's real-video experiment textures a laser scan; we texture the fitted generic
head with the first frame itself (projective texture mapping). Each rendered vertex gets
the texture coordinate of its projection into frame 0 at the fitted parameters, and a
weight saying how well frame 0 saw it: 1 where it faced the camera and was not hidden,
falling to 0 at grazing angles and behind other surfaces. What frame 0 did not show (the
mouth cavity, the teeth, surfaces turned away) keeps the model's own texture. Rendering
the model at the fitted parameters then reproduces frame 0 up to resampling, so the
analysis-by-synthesis loop compares every later frame with the person, not with the
generic face.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fapcodec.model import HeadModel
from fapcodec.model.shape import Shape, adapt_model
from fapcodec.render.camera import Camera
from fapcodec.scene import Scene

# Objects frame 0 can show as they are; the others keep the model's texture.
PHOTOGRAPHED_OBJECTS = ("skin", "neck", "eyeball_l", "eyeball_r")
DEPTH_TOLERANCE = 2.0  # mm: a vertex farther behind the visible surface was hidden
# |cos| of the viewing angle: below the first the photo is smeared (weight 0), above the
# second it is sharp (weight 1)
GRAZING, FACING = 0.2, 0.5
BORDER = 2  # pixels: projections closer to the picture's edge are not trusted


@dataclass(frozen=True)
class Photo:
    image: np.ndarray  # (H, W, 3) uint8 RGB: the (decoded) first frame
    vertex_uv: np.ndarray  # (V, 2) float32: texture coordinates in image (t = 0 at the top)
    vertex_weight: np.ndarray  # (V,) float32 in [0, 1]: photo versus model texture


def photo_from_frame(scene: Scene, params: np.ndarray, image: np.ndarray, geometry) -> Photo:
    """Map ``image`` (frame 0, at the camera's size) onto the model at ``params``;
    ``geometry`` is the model rendered there (a ``RenderedFrame``) for the visibility."""
    camera = scene.camera
    if image.shape != (camera.height, camera.width, 3):
        raise ValueError(f"a photo of shape {image.shape} does not fit the camera")
    model = scene.model
    vertices = scene.vertices(params)
    pixels = camera.project(vertices)
    uv = (pixels + 0.5) / np.array([camera.width, camera.height])

    from fapcodec.render.renderer import vertex_normals

    normals = vertex_normals(vertices, model.basis.triangles)
    facing = np.abs(np.sum(normals * vertices, axis=1)) / np.linalg.norm(vertices, axis=1)
    weight = np.clip((facing - GRAZING) / (FACING - GRAZING), 0.0, 1.0)

    column, row = np.rint(pixels).astype(int).T
    inside = (
        (column >= BORDER)
        & (column < camera.width - BORDER)
        & (row >= BORDER)
        & (row < camera.height - BORDER)
    )
    seen_depth = np.zeros(len(vertices))
    seen_depth[inside] = geometry.depth[row[inside], column[inside]]
    visible = inside & (seen_depth > 0) & (vertices[:, 2] <= seen_depth + DEPTH_TOLERANCE)

    photographed = np.zeros(len(vertices), bool)
    for name in PHOTOGRAPHED_OBJECTS:
        if name in model.object_names:
            k = model.object_names.index(name)
            photographed[np.unique(model.basis.triangles[model.rendered_object == k])] = True
    # a vertex shared with a non-photographed object (a lip edge at the cavity) keeps
    # the photo: it is on the surface frame 0 saw
    weight = np.where(visible & photographed, weight, 0.0)
    return Photo(
        image=np.ascontiguousarray(image, dtype=np.uint8),
        vertex_uv=uv.astype(np.float32),
        vertex_weight=weight.astype(np.float32),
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
