"""The first frame from dense landmarks: a changed shape recovered, a face anywhere in the
picture and of any size, and the largest (or the chosen) of several faces."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from cli_assertions import assert_ok, assert_user_error, run_quiet

from fapcodec.analysis.first_frame import fit_first_frame
from fapcodec.analysis.landmark_points import LandmarkLocator, count_faces
from fapcodec.camera import Camera
from fapcodec.errors import InputError
from fapcodec.model.shape import SHAPE_NAMES, Shape, adapt_model
from fapcodec.pipeline.encoder import start_analysis
from fapcodec.render.renderer import Renderer
from fapcodec.scene import Scene
from fapcodec.video import Y4MWriter

CIF = (352, 288)


def render(model, shape: Shape | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The neutral head of ``shape`` at CIF, and its pupils' pixels (image-left first)."""
    adapted = adapt_model(model, shape or Shape())
    scene = Scene(adapted, Camera.for_size(*CIF))
    vertices = scene.vertices(scene.layout.zeros())
    with Renderer(adapted, scene.camera) as renderer:
        rgb = renderer.render_colour(vertices)
    pupils = np.array([vertices[adapted.feature_points[n]] for n in ("3.5", "3.6")])
    eyes = scene.camera.project(pupils)
    return rgb, eyes[np.argsort(eyes[:, 0])]


def pasted(canvas, picture, x, y, scale):
    small = cv2.resize(picture, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)
    h, w = small.shape[:2]
    canvas[y : y + h, x : x + w] = small
    return canvas


def moved(points, x, y, scale):
    return (np.asarray(points) + 0.5) * scale - 0.5 + (x, y)


def canvas_of(picture):
    return np.broadcast_to(picture[0, 0], (CIF[1], CIF[0], 3)).copy()


def fitted_eyes(model, start) -> np.ndarray:
    """The pupils of the fitted head at its start parameters, in pixels."""
    scene = start.scene
    vertices = scene.vertices(start.initial)
    pupils = np.array([vertices[scene.model.feature_points[n]] for n in ("3.5", "3.6")])
    eyes = scene.camera.project(pupils)
    return eyes[np.argsort(eyes[:, 0])]


def projected(model, shape, camera, params, names) -> np.ndarray:
    scene = Scene(adapt_model(model, shape), camera)
    vertices = scene.vertices(params)
    return camera.project(np.array([vertices[scene.model.feature_points[n]] for n in names]))


@pytest.mark.parametrize(
    "truth",
    [{"eye_separation": -4.0, "mouth_height": 5.0}, {"eye_height": 4.0, "nose_height": -4.0}],
)
def test_a_changed_head_is_fitted_where_its_features_are(gl, model, truth):
    """The landmark fit of a head whose proportions were changed puts the model's lips,
    eyes and nose where that head shows them (what the texture mapping needs), to a pixel
    or two at CIF; the fitted shape moves the way the change did, though not all the way
    (the pose and the distance absorb part of it with this few points)."""
    shape = Shape(tuple(truth.get(name, 0.0) for name in SHAPE_NAMES))
    rgb, _ = render(model, shape)
    points = LandmarkLocator()(rgb)
    assert points is not None and points.source == "landmarks"
    fit = fit_first_frame(model, *CIF, points)
    names = ("3.5", "3.6", "3.7", "3.8", "3.11", "3.12", "8.1", "8.2", "8.3", "8.4", "9.3")
    camera = Camera.for_size(*CIF)
    shown = projected(model, shape, camera, model.layout.zeros(), names)
    placed = projected(model, fit.shape, fit.camera, fit.params, names)
    error = np.linalg.norm(placed - shown, axis=1)
    # the networks themselves place the nose tip and lip mids on this head to 2-3 pixels
    assert error.mean() < 1.5 and error.max() < 4.0, dict(zip(names, error.round(2), strict=True))
    generic = fit_first_frame(model, *CIF, LandmarkLocator()(render(model)[0])).shape.as_dict()
    fitted = fit.shape.as_dict()
    for name, value in truth.items():
        assert np.sign(fitted[name] - generic[name]) == np.sign(value), name


def test_a_small_face_in_a_corner_is_fitted(gl, model):
    head, eyes = render(model)
    x, y, scale = 200, 150, 0.4
    picture = pasted(canvas_of(head), head, x, y, scale)
    start = start_analysis(model, picture, texture="video", face_points="mesh")
    assert start.faces == 1 and start.face_points == "mesh"
    assert np.max(np.abs(fitted_eyes(model, start) - moved(eyes, x, y, scale))) < 1.5
    assert CIF[0] / 2 + 50 < start.scene.camera.X0  # the camera is centred on the face


def test_of_two_faces_the_largest_or_the_chosen_is_coded(gl, model):
    head, eyes = render(model)
    picture = pasted(canvas_of(head), head, 0, 30, 0.55)
    picture = pasted(picture, head, 200, 100, 0.4)
    assert count_faces(picture) == 2
    largest = start_analysis(model, picture, texture="video", face_points="mesh")
    assert largest.faces == 2 and largest.face == 0
    assert np.max(np.abs(fitted_eyes(model, largest) - moved(eyes, 0, 30, 0.55))) < 1.5
    chosen = start_analysis(model, picture, texture="video", face=1, face_points="mesh")
    assert np.max(np.abs(fitted_eyes(model, chosen) - moved(eyes, 200, 100, 0.4))) < 1.5
    with pytest.raises(InputError, match="by the face mesh") as error:
        start_analysis(model, picture, texture="video", face=1)
    assert error.value.options == ("face", "face_points")
    with pytest.raises(InputError, match="shows 2 faces") as error:
        start_analysis(model, picture, texture="video", face=2, face_points="mesh")
    assert error.value.options == ("face",)


@pytest.mark.slow
def test_encode_says_which_of_several_faces_it_codes(gl, model, tmp_path):
    head, _ = render(model)
    picture = pasted(pasted(canvas_of(head), head, 0, 30, 0.55), head, 200, 100, 0.4)
    clip = tmp_path / "two.y4m"
    with Y4MWriter(clip, *CIF, 12.5) as writer:
        for _ in range(2):
            writer.write(picture)
    result = run_quiet(
        "encode", clip, "-o", tmp_path / "two.fapc", "--face-points", "mesh", "--face", 1
    )
    assert_ok(result)
    assert "frame 0 shows 2 faces, coded face 1 (0 is the largest)" in result.output


def test_encode_without_the_landmark_networks_says_how_to_fetch_them(
    gl, model, tmp_path, monkeypatch
):
    head, _ = render(model)
    clip = tmp_path / "head.y4m"
    with Y4MWriter(clip, *CIF, 12.5) as writer:
        writer.write(pasted(canvas_of(head), head, 100, 60, 0.5))  # not the model itself
    monkeypatch.setenv("FAPCODEC_LANDMARK_MODELS", str(tmp_path / "empty"))
    result = run_quiet("encode", clip, "-o", tmp_path / "x.fapc", "--face-points", "mesh")
    assert_user_error(result, "fapcodec fetch-models")
    assert not (tmp_path / "x.fapc").exists()
