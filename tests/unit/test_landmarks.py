"""Dense landmarks (fapcodec.landmarks): the MediaPipe networks on the rendered generic
head, composites of it, the development clips, and the networks' files."""

from __future__ import annotations

import zipfile
from fractions import Fraction

import cv2
import numpy as np
import pytest
from cli_assertions import assert_ok, assert_user_error, run
from shared_data import require_clips

from fapcodec.landmarks import (
    MESH_FEATURE_POINTS,
    FaceLandmarker,
    LandmarkModelError,
    detect_faces,
    missing_models,
    models_directory,
    opening_tracks,
)
from fapcodec.landmarks.crop import Crop
from fapcodec.landmarks.detector import LEFT_EYE, NOSE_TIP, RIGHT_EYE, anchors, weighted_nms
from fapcodec.landmarks.models import ENV_VARIABLE, FETCH_COMMAND, MODEL_FILES, load_net
from fapcodec.video import open_video

# the features a shape fit leans on: eye and mouth corners, the nose tip
KEY_FEATURES = ("3.7", "3.8", "3.11", "3.12", "8.3", "8.4", "9.3")
KEY_TOLERANCE = 3.5  # pixels, about 3 % of the rendered face's width
# the generic head's chin and brows are painted, not shaped like a real face's, and its
# chin has no shading edge against the neck: the rest of the table lands more loosely
TABLE_TOLERANCE = 7.0


@pytest.fixture(scope="module")
def head(renderer, scene):
    """The neutral generic head rendered at CIF, and its feature points projected."""
    vertices = scene.vertices(scene.layout.zeros())
    picture = renderer.render(vertices).colour_uint8()
    points = {
        name: scene.camera.project(vertices[index])
        for name, index in scene.model.feature_points.items()
    }
    return picture, points


def rendered(renderer, scene, **faps: float) -> np.ndarray:
    """The generic head with the given FAPs (``fap3=0.3``), as RGB."""
    values = scene.layout.zeros()
    for column, value in faps.items():
        values[scene.layout.index(column)] = value
    return renderer.render(scene.vertices(values)).colour_uint8()


def pasted(canvas: np.ndarray, picture: np.ndarray, x: int, y: int, scale: float = 1.0):
    """``picture`` scaled and pasted into ``canvas`` with its top-left corner at (x, y)."""
    if scale != 1.0:
        picture = cv2.resize(picture, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)
    h, w = picture.shape[:2]
    canvas[y : y + h, x : x + w] = picture
    return canvas


def moved(point: np.ndarray, x: int, y: int, scale: float = 1.0) -> np.ndarray:
    """Where a pixel-centre point of a picture lands after :func:`pasted`."""
    return (np.asarray(point) + 0.5) * scale - 0.5 + (x, y)


def background_canvas(picture: np.ndarray, width: int, height: int) -> np.ndarray:
    return np.broadcast_to(picture[0, 0], (height, width, 3)).copy()


# --- geometry, without the networks ------------------------------------------------------


def test_crop_maps_points_there_and_back():
    crop = Crop((120.3, 80.7), 97.0, 0.3)
    points = np.array([[100.0, 60.0, 5.0], [130.0, 95.5, -2.0]])
    affine = crop.to_crop(192)
    inside = points[:, :2] @ affine[:, :2].T + affine[:, 2]
    back = crop.to_frame(np.column_stack([inside, points[:, 2] * 192 / 97.0]), 192)
    np.testing.assert_allclose(back, points, atol=1e-9)
    # the centre maps to the crop's centre; its x axis turned by the angle
    np.testing.assert_allclose(crop.to_frame(np.array([[96.0, 96.0]]), 192), [crop.centre])
    step = crop.to_frame(np.array([[97.0, 96.0]]), 192)[0] - crop.centre
    np.testing.assert_allclose(step / np.hypot(*step), [np.cos(0.3), np.sin(0.3)])


def test_warp_puts_a_pixel_where_to_crop_says():
    image = np.zeros((100, 140, 3), np.uint8)
    image[40, 90] = 255  # its centre is (90.5, 40.5) in continuous coordinates
    crop = Crop((80.0, 50.0), 64.0, 0.2)
    warped = crop.warp(image, 64).max(axis=2).astype(float)
    affine = crop.to_crop(64)
    expected = affine[:, :2] @ [90.5, 40.5] + affine[:, 2] - 0.5
    rows, cols = np.indices(warped.shape)
    centroid = np.array([(cols * warped).sum(), (rows * warped).sum()]) / warped.sum()
    np.testing.assert_allclose(centroid, expected, atol=0.05)


def test_anchors_are_the_two_ssd_grids():
    grid = anchors()
    assert grid.shape == (896, 2)
    np.testing.assert_allclose(grid[:2], [[1 / 32, 1 / 32]] * 2)  # 16x16, 2 a cell
    np.testing.assert_allclose(grid[512:518], [[1 / 16, 1 / 16]] * 6)  # 8x8, 6 a cell
    np.testing.assert_allclose(grid[-1], [15 / 16, 15 / 16])


def test_weighted_nms_merges_overlapping_detections():
    rows = np.zeros((3, 16))
    rows[:, :4] = [[0.1, 0.1, 0.3, 0.3], [0.12, 0.1, 0.32, 0.3], [0.6, 0.6, 0.8, 0.8]]
    merged = weighted_nms(rows, np.array([0.9, 0.6, 0.7]))
    assert [score for _, score in merged] == [0.9, 0.7]
    np.testing.assert_allclose(merged[0][0][0], (0.1 * 0.9 + 0.12 * 0.6) / 1.5)


def test_mapping_table_names_the_models_feature_points(model):
    assert set(MESH_FEATURE_POINTS) <= set(model.feature_points)
    assert all(0 <= index < 468 for index in MESH_FEATURE_POINTS.values())
    assert len(set(MESH_FEATURE_POINTS.values())) == len(MESH_FEATURE_POINTS)


# --- the networks' files -----------------------------------------------------------------


def test_missing_models_raise_one_line_naming_the_fetch(tmp_path):
    with pytest.raises(LandmarkModelError) as caught:
        FaceLandmarker(tmp_path)
    message = str(caught.value)
    assert "\n" not in message and FETCH_COMMAND in message and "missing" in message


@pytest.mark.parametrize("damage", ["size", "content"])
def test_corrupt_models_are_refused(tmp_path, damage):
    model = MODEL_FILES[0]
    size = model.size + 1 if damage == "size" else model.size
    (tmp_path / model.name).write_bytes(b"\0" * size)
    with pytest.raises(LandmarkModelError) as caught:
        load_net(model, tmp_path)
    message = str(caught.value)
    assert "\n" not in message and FETCH_COMMAND in message
    assert ("bytes" if damage == "size" else "SHA-256") in message


def test_models_directory_follows_the_variable(monkeypatch, tmp_path):
    monkeypatch.setenv(ENV_VARIABLE, str(tmp_path))
    assert models_directory() == tmp_path
    monkeypatch.delenv(ENV_VARIABLE)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    assert models_directory().parent == tmp_path / "cache" / "fapcodec"


def test_fetch_models_refuses_a_wrong_wheel_with_exit_code_2(tmp_path):
    wheel = tmp_path / "mediapipe-0.10.21-py3-none-any.whl"
    with zipfile.ZipFile(wheel, "w") as archive:
        for model in MODEL_FILES:
            archive.writestr(model.member, b"not a network")
    result = run("fetch-models", "--wheel", wheel, "--dir", tmp_path / "models")
    assert_user_error(result, MODEL_FILES[0].member)
    assert not (tmp_path / "models").exists()  # nothing written unless all three check


def test_fetch_models_takes_the_files_out_of_a_wheel(landmark_models, tmp_path):
    wheel = tmp_path / "mediapipe-0.10.21-py3-none-any.whl"
    with zipfile.ZipFile(wheel, "w") as archive:
        for model in MODEL_FILES:
            archive.write(landmark_models / model.name, model.member)
    assert_ok(run("fetch-models", "--wheel", wheel, "--dir", tmp_path / "models"))
    assert missing_models(tmp_path / "models") == []


# --- the networks on the rendered head ---------------------------------------------------


def test_detector_finds_the_rendered_head(gl, landmark_models, head):
    picture, points = head
    faces = detect_faces(picture, landmark_models)
    assert len(faces) == 1
    face = faces[0]
    assert face.score > 0.7
    x0, y0, x1, y1 = face.box
    assert x0 < points["3.8"][0] and points["3.7"][0] < x1
    assert y0 < points["3.5"][1] and points["8.1"][1] < y1
    eye_distance = np.hypot(*(points["3.5"] - points["3.6"]))
    # "right" is the person's: the image's left eye
    assert np.hypot(*(face.keypoints[RIGHT_EYE] - points["3.6"])) < 0.1 * eye_distance
    assert np.hypot(*(face.keypoints[LEFT_EYE] - points["3.5"])) < 0.1 * eye_distance
    assert np.hypot(*(face.keypoints[NOSE_TIP] - points["9.3"])) < 0.1 * eye_distance


def test_mesh_lands_on_the_models_feature_points(gl, landmark_models, head):
    picture, points = head
    found = FaceLandmarker(landmark_models)(picture)
    assert found is not None and found.detected and found.score > 0.9
    for name, index in MESH_FEATURE_POINTS.items():
        error = np.hypot(*(found.points[index, :2] - points[name]))
        limit = KEY_TOLERANCE if name in KEY_FEATURES else TABLE_TOLERANCE
        assert error < limit, (name, index, error)
    # the iris network's centres are the pupils
    assert np.hypot(*(found.right_iris[0, :2] - points["3.6"])) < 1.0
    assert np.hypot(*(found.left_iris[0, :2] - points["3.5"])) < 1.0
    # the eye contour's corners are the eyes' corners
    assert np.hypot(*(found.right_eye[0, :2] - points["3.8"])) < KEY_TOLERANCE
    assert np.hypot(*(found.left_eye[0, :2] - points["3.7"])) < KEY_TOLERANCE


def test_a_still_face_gives_still_points(gl, landmark_models, head):
    picture, _ = head
    landmarker = FaceLandmarker(landmark_models)
    frames = [landmarker(picture) for _ in range(5)]
    assert [f.detected for f in frames] == [True, False, False, False, False]
    change = max(np.abs(f.points - frames[0].points).max() for f in frames[1:])
    assert change < 0.5, change  # the detected frame is framed as the tracked ones


def test_openings_follow_the_jaw_and_the_lids(gl, landmark_models, renderer, scene, head):
    landmarker = FaceLandmarker(landmark_models)
    neutral = landmarker(head[0])
    landmarker.reset()
    open_jaw = landmarker(rendered(renderer, scene, fap3=0.4))
    landmarker.reset()
    closing = landmarker(rendered(renderer, scene, fap19=0.9, fap20=0.9))
    assert neutral.mouth_opening < 0.1 < 0.3 < open_jaw.mouth_opening
    assert min(neutral.eye_openings) > 0.25
    assert max(closing.eye_openings) < 0.6 * min(neutral.eye_openings)
    assert abs(closing.mouth_opening - neutral.mouth_opening) < 0.02


def test_a_fast_move_is_followed_as_a_fresh_detection_finds_it(
    gl, landmark_models, renderer, scene, head
):
    """The head moves 40 px and nods between two frames: the tracked frame's crop, from the
    previous frame's points, is off its centre, and its points are found again in the
    crop they frame, landing where a detection of that frame alone puts them."""
    moving = rendered(renderer, scene, tx=25.0, ty=-15.0, fap48=0.87, fap49=0.7)
    landmarker = FaceLandmarker(landmark_models)
    landmarker(head[0])
    tracked = landmarker(moving)
    fresh = FaceLandmarker(landmark_models)(moving)
    assert not tracked.detected
    features = [MESH_FEATURE_POINTS[name] for name in KEY_FEATURES]
    apart = np.hypot(*(tracked.points[features, :2] - fresh.points[features, :2]).T)
    assert apart.max() < 2.0, apart


def test_opening_tracks_are_a_row_a_frame(gl, landmark_models, renderer, scene, head):
    blank = np.broadcast_to(head[0][0, 0], head[0].shape).copy()
    frames = [head[0], rendered(renderer, scene, fap3=0.4), blank, head[0]]
    tracks = opening_tracks(frames, landmark_models)
    assert tracks.shape == (4, 3)
    assert np.isnan(tracks[2]).all() and not np.isnan(tracks[[0, 1, 3]]).any()
    assert tracks[1, 0] > tracks[0, 0] + 0.2
    np.testing.assert_allclose(tracks[3], tracks[0], atol=0.01)


def test_a_face_off_centre_is_found(gl, landmark_models, head):
    picture, points = head
    x, y = 270, 180
    canvas = pasted(background_canvas(picture, 640, 480), picture, x, y)
    faces = detect_faces(canvas, landmark_models)
    assert len(faces) == 1
    found = FaceLandmarker(landmark_models)(canvas)
    for name in KEY_FEATURES:
        target = moved(points[name], x, y)
        assert np.hypot(*(found.points[MESH_FEATURE_POINTS[name], :2] - target)) < KEY_TOLERANCE


def test_two_faces_come_largest_first(gl, landmark_models, head):
    picture, points = head
    # the heads cut close, so that both are large enough for the short-range detector
    left, top = 95, 20
    portrait = picture[top:230, left:257]
    small, at_small, at_big = 0.65, (172, 50), (0, 0)
    canvas = pasted(background_canvas(picture, 280, 210), portrait, *at_big)
    canvas = pasted(canvas, portrait, *at_small, scale=small)
    faces = detect_faces(canvas, landmark_models)
    assert len(faces) == 2
    assert faces[0].area > 2 * faces[1].area
    nose = points["9.3"] - (left, top)
    nose_big, nose_small = moved(nose, *at_big), moved(nose, *at_small, small)
    assert np.hypot(*(faces[0].keypoints[NOSE_TIP] - nose_big)) < 6
    assert np.hypot(*(faces[1].keypoints[NOSE_TIP] - nose_small)) < 6
    # the second face followed on request
    second = FaceLandmarker(landmark_models, face=1)(canvas)
    nose = second.points[MESH_FEATURE_POINTS["9.3"], :2]
    assert np.hypot(*(nose - nose_small)) < KEY_TOLERANCE


# --- real video --------------------------------------------------------------------------


def test_a_face_in_every_frame_of_the_clips(landmark_models):
    clips = sorted(require_clips().glob("*.mp4"))
    assert clips
    for clip in clips:
        video = open_video(clip, fps=Fraction(25, 2), size=(352, 288))
        landmarker = FaceLandmarker(landmark_models)
        frames = [f for _, f in zip(range(12), video.frames_rgb(), strict=False)]
        found = [landmarker(frame) for frame in frames]
        assert all(f is not None for f in found), clip.name
        assert found[0].detected and not any(f.detected for f in found[1:]), clip.name
