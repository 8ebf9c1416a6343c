"""Real video (issue 5): shape adaptation, first-frame fitting, the photo texture, the intra
picture, illumination compensation, the divergence guard, and the whole chain on a clip."""

from __future__ import annotations

import dataclasses
import json
from fractions import Fraction

import cv2
import numpy as np
import pytest
from cli_assertions import assert_ok, assert_user_error, run
from parameter_helpers import params_with
from shared_data import require_clips
from stream_helpers import header

from fapcodec.analysis.first_frame import (
    EYES,
    LIP_CORNERS,
    FacePoints,
    detect_face_points,
    feature_pixels,
    fit_first_frame,
    parse_init_points,
)
from fapcodec.camera import Camera
from fapcodec.coding import read_stream, write_stream
from fapcodec.coding.intra import IntraPicture
from fapcodec.errors import BitstreamError, InputError
from fapcodec.model.shape import SHAPE_NAMES, Shape, adapt_model
from fapcodec.params import read_parameter_csv
from fapcodec.quality import psnr
from fapcodec.scene import Scene
from fapcodec.video import Y4MWriter
from fapcodec.video.colour import rgb_to_luma
from fapcodec.video.still import decode_picture, encode_picture

SMALL = (176, 144)


def shape_with(**values) -> Shape:
    return Shape(tuple(values.get(name, 0.0) for name in SHAPE_NAMES))


@pytest.fixture(scope="module")
def cif_render(gl, model):
    """RGB of the generic head at ``params`` seen by the neutral CIF camera."""
    from fapcodec.render.renderer import Renderer

    scene = Scene(model, Camera.for_size(352, 288))
    renderer = Renderer(model, scene.camera)
    return lambda params: renderer.render_colour(scene.vertices(params))


# --- shape adaptation --------------------------------------------------------------------


def test_generic_shape_is_the_model_itself(model):
    assert adapt_model(model, Shape()) is model


def test_shape_parameters_move_the_feature_points_they_name(model):
    before = model.feature_positions()
    after = adapt_model(
        model, shape_with(eye_separation=6.0, mouth_height=4.0, face_height=0.1)
    ).feature_positions()
    separation = np.linalg.norm(before[EYES[0]] - before[EYES[1]])
    assert np.linalg.norm(after[EYES[0]] - after[EYES[1]]) == pytest.approx(
        separation + 6, abs=0.05
    )
    for corner in LIP_CORNERS:  # up by 4 mm, then the y scale about eye level
        assert after[corner][1] == pytest.approx((before[corner][1] + 4.0) * 1.1, abs=0.1)
    back = model.control_points[:, 2] < -40.0  # the back of the head only scales
    adapted = adapt_model(model, shape_with(eye_separation=6.0, face_height=0.1))
    assert np.allclose(adapted.control_points[back], model.control_points[back] * [1, 1.1, 1])


def test_an_adapted_model_keeps_eyelids_on_their_eyeballs(model):
    """Eyelid rotation pivots move with the eyes, so a closed lid lands where it did."""
    from fapcodec.model import Deformer

    adapted = adapt_model(model, shape_with(eye_separation=8.0, eye_height=5.0))
    layout = model.layout
    closed = params_with(layout, fap19=1.0)
    lid = model.feature_points["3.1"]  # top of the left upper eyelid
    moved = Deformer(adapted).control_points(closed)[lid] - adapted.control_points[lid]
    generic = Deformer(model).control_points(closed)[lid] - model.control_points[lid]
    assert np.allclose(moved, generic, atol=0.05)


def test_shapes_outside_their_limits_are_refused():
    with pytest.raises(InputError, match="face_width"):
        shape_with(face_width=0.9)
    assert Shape.clipped([0.9] + [0.0] * 5).values[0] == pytest.approx(0.35)


# --- first frame ----------------------------------------------------------------------------


def _projected_points(model, camera, params) -> FacePoints:
    scene = Scene(model, camera)
    vertices = scene.vertices(params)
    points = camera.project(vertices[[model.feature_points[n] for n in (*EYES, *LIP_CORNERS)]])
    eyes = sorted(map(tuple, points[:2]))
    corners = sorted(map(tuple, points[2:]))
    return FacePoints(eyes=tuple(eyes), mouth=tuple(corners), source="given")


def test_fit_to_given_points_recovers_roll_and_position(model):
    camera = Camera.for_size(352, 288)
    truth = params_with(model.layout, tx=6.0, ty=-5.0, fap50=0.1)
    points = _projected_points(model, camera, truth)
    fit = fit_first_frame(model, camera.width, camera.height, points)
    assert fit.rms_error < 0.5
    assert fit.params[model.layout.fap_index(50)] == pytest.approx(0.1, abs=0.01)
    fitted = _projected_points(adapt_model(model, fit.shape), fit.camera, fit.params)
    assert np.allclose(np.array(fitted.eyes), np.array(points.eyes), atol=0.7)
    assert np.allclose(np.array(fitted.mouth), np.array(points.mouth), atol=1.5)


def test_detected_face_on_a_render_gives_its_pose(gl, model, cif_render):
    """The Haar detector on the generic head rolled by 0.1 (1.7 degrees) and moved: the
    fitted roll and the eyes' image positions come back."""
    truth = params_with(model.layout, tx=-8.0, ty=6.0, fap50=0.1)
    camera = Camera.for_size(352, 288)
    points = detect_face_points(cif_render(truth))
    assert points is not None
    fit = fit_first_frame(model, 352, 288, points)
    assert fit.params[model.layout.fap_index(50)] == pytest.approx(0.1, abs=0.06)
    true_eyes = np.array(_projected_points(model, camera, truth).eyes)
    fitted = _projected_points(adapt_model(model, fit.shape), fit.camera, fit.params)
    assert np.max(np.abs(np.array(fitted.eyes) - true_eyes)) < 4.0


def test_closed_eyes_in_frame_0_are_placed_from_the_face_box(gl, model, cif_render):
    """The eye cascades find no open eye on the generic head with its lids closed; the eyes
    then go where a face box has them, and the fit puts the head's eyes there."""
    truth = params_with(model.layout, tx=-8.0, ty=6.0, fap19=1.0, fap20=1.0)
    points = detect_face_points(cif_render(truth))
    assert points is not None and points.source == "face box"
    true_eyes = np.array(_projected_points(model, Camera.for_size(352, 288), truth).eyes)
    # a face box only roughly places the pupils; the fit's eyes come closer (the box's
    # edges pull on them too)
    assert np.max(np.abs(np.array(points.eyes) - true_eyes)) < 6.0
    fit = fit_first_frame(model, 352, 288, points)
    fitted = _projected_points(adapt_model(model, fit.shape), fit.camera, fit.params)
    assert np.max(np.abs(np.array(fitted.eyes) - true_eyes)) < 4.0


@pytest.mark.parametrize("clip", ["woman_glasses_524", "man_webcam_844", "vtc1nw_320x262"])
def test_detected_eyes_do_not_depend_on_the_face_being_mirrored(clip):
    """Frame 0 of a development clip and its mirror image: the mirror's eyes are the
    original's, mirrored: the choice among eye candidates does not depend on the side,
    also where a glasses frame offers corners."""
    from fapcodec.video import open_video

    path = require_clips() / f"{clip}.mp4"
    rgb = next(iter(open_video(path, fps=Fraction(25, 2), size=(352, 288)).frames_rgb()))
    found, mirrored = (
        detect_face_points(rgb),
        detect_face_points(np.ascontiguousarray(rgb[:, ::-1])),
    )
    assert found is not None and mirrored is not None
    width = rgb.shape[1]
    # the mirror's image-left eye is the original's image-right one, at x -> width - 1 - x
    back = [(width - 1 - x, y) for x, y in reversed(mirrored.eyes)]
    assert np.max(np.abs(np.array(back) - np.array(found.eyes))) < 4.0


def test_init_points_are_checked():
    points = parse_init_points("150,110, 200,110, 155,170, 195,170")
    assert points.eyes == ((150.0, 110.0), (200.0, 110.0)) and points.source == "given"
    for bad in ("1,2,3", "a,b,c,d,e,f,g,h", "200,110,150,110,155,170,195,170"):
        with pytest.raises(InputError, match="the face points") as error:
            parse_init_points(bad)
        assert error.value.options == ("init_points",)


def test_given_points_that_cannot_be_fitted_are_named(model):
    """Points far off the picture: the error is about the given points, not a detected face."""
    points = parse_init_points("500,50,600,50,510,100,590,100")
    with pytest.raises(InputError, match="the face points place the face") as error:
        fit_first_frame(model, 176, 144, points)
    assert "face found" not in str(error.value) and error.value.options == ("init_points",)


def test_points_the_mesh_found_that_cannot_be_fitted_do_not_suggest_the_mesh(model):
    """A face turned on its side (a phone video's frames stored unrotated): from the face
    mesh's points the hint is the points alone, not the mesh again; Haar's get both."""
    sideways = FacePoints(eyes=((100.0, 40.0), (100.0, 100.0)), mouth=((40.0, 45.0), (40.0, 95.0)))
    for source, options in (("landmarks", ("init_points",)), ("detected", None)):
        points = dataclasses.replace(sideways, source=source)
        with pytest.raises(InputError, match="cannot be fitted") as error:
            fit_first_frame(model, 176, 144, points)
        suggests_mesh = "find it with the face mesh" in str(error.value)
        assert suggests_mesh == (source == "detected")
        assert error.value.options == (options or ("init_points", "face_points"))


# --- the photo and the intra picture ---------------------------------------------------------


def test_intra_picture_round_trips(gl, model, cif_render):
    rgb = cif_render(model.layout.zeros())
    data = encode_picture(rgb, 30)
    decoded = decode_picture(data, 352, 288)
    assert psnr(rgb_to_luma(rgb), rgb_to_luma(decoded)) > 38.0
    assert np.array_equal(decode_picture(data, 352, 288), decoded)  # exact, as AV1 is
    assert len(encode_picture(rgb, 55)) < len(data)
    with pytest.raises(BitstreamError):
        decode_picture(data, 176, 144)
    with pytest.raises(BitstreamError):
        decode_picture(data[: len(data) // 3], 352, 288)


def test_the_intra_chunk_travels_in_the_stream(model):
    shape = shape_with(face_width=0.05, eye_height=-2.5)
    mapping = params_with(model.layout, tx=3.25, fap50=-0.125)
    intra = IntraPicture.create(
        shape.values, shape.points, mapping, model.layout, b"\x12\x00\x0a\x0b picture"
    )
    micro = np.zeros((3, 0), np.int64)
    stream = write_stream(header((), 3, model=model), micro, intra)
    decoded = read_stream(stream.data)
    assert decoded.statistics.minor_version == 1 and decoded.intra == intra
    assert Shape(decoded.intra.shape_values()) == shape
    assert np.array_equal(decoded.intra.mapping_values(model.layout), mapping)
    assert read_stream(write_stream(header((), 3, model=model), micro).data).intra is None
    # a damaged intra chunk cannot be concealed
    at = stream.data.index(b"INTR") + 8
    damaged = stream.data[:at] + bytes([stream.data[at] ^ 1]) + stream.data[at + 1 :]
    with pytest.raises(BitstreamError, match="intra picture is damaged"):
        read_stream(damaged)


def test_the_photo_reproduces_frame_0_and_the_mouth_opens_on_the_models_interior(
    gl, model, cif_render
):
    from fapcodec.render.appearance import MouthOpening, photographed_scene
    from fapcodec.render.renderer import Renderer

    camera = Camera.for_size(352, 288)
    neutral = model.layout.zeros()
    photo_picture = 255 - cif_render(neutral)  # a person who looks nothing like the model
    scene, photo = photographed_scene(model, camera, Shape(), neutral, photo_picture)
    renderer = Renderer(model, camera, photo=photo, backdrop=photo_picture)
    again = renderer.render(scene.vertices(neutral))
    assert psnr(rgb_to_luma(photo_picture), rgb_to_luma(again.colour_uint8())) > 60.0
    # the open mouth shows the cavity frame 0 did not see: not the photo where the cavity
    # projected in frame 0, behind the closed lips, but the model's own cavity brought to
    # the person's colours
    opened = params_with(model.layout, fap3=0.6)
    model_only = Renderer(model, camera).render(scene.vertices(opened))
    shown = renderer.render(scene.vertices(opened))
    cavity = model.object_names.index("mouth_cavity")
    inside = np.isin(shown.triangle, np.nonzero(model.rendered_object == cavity)[0])
    inside = cv2.erode(inside.astype(np.uint8), np.ones((3, 3), np.uint8)) > 0
    assert inside.sum() > 50
    corners = model.basis.triangles[shown.triangle[inside]]
    uv = np.einsum("nc,ncd->nd", shown.barycentric[inside], photo.vertex_uv[corners])
    pixel = uv * np.array([camera.width, camera.height]) - 0.5
    covering_lips = cv2.remap(
        photo_picture.astype(np.float32),
        pixel[:, 0].astype(np.float32)[:, None],
        pixel[:, 1].astype(np.float32)[:, None],
        cv2.INTER_LINEAR,
    )[:, 0]
    light = MouthOpening(model).light(scene.vertices(opened))
    persons = model_only.colour[inside] * photo.interior_gain * light
    assert np.abs(shown.colour[inside] - persons).mean() < 4.0
    assert np.abs(shown.colour[inside] - covering_lips).mean() > 30.0


# --- tracking that survives real video -----------------------------------------------------------


@pytest.mark.slow
@pytest.mark.parametrize("light_fit", ["rows", "quantiles"])
def test_a_brightness_ramp_is_not_read_as_motion(gl, model, light_fit):
    """Luma gains 12 % and 6 levels over 5 frames of a still head: with the light found,
    as unknowns of eq. (9) or from the grey levels' quantiles, the FAPs stay put; without
    it the same frames move them."""
    from fapcodec.analysis.estimator import FrameEstimator
    from fapcodec.analysis.sequence import track
    from fapcodec.analysis.settings import AnalysisSettings
    from fapcodec.analysis.synthetic import synthetic_luma
    from fapcodec.render.renderer import Renderer

    scene = Scene(model, Camera.for_size(*SMALL))
    still = synthetic_luma(
        Renderer(model, scene.camera).render(scene.vertices(model.layout.zeros()))
    )
    frames = [np.clip(still * (1 + 0.03 * k) + 1.5 * k, 0, 255) for k in range(5)]
    start = model.layout.zeros()
    settings = AnalysisSettings(light_fit=light_fit)
    compensated, reports = track(FrameEstimator(scene, settings), frames, start)
    assert reports[-1].gain == pytest.approx(1.12, abs=0.01)
    assert np.max(np.abs(compensated[:, 3:])) < 0.01
    fooled, _ = track(FrameEstimator(scene, AnalysisSettings(illumination=False)), frames, start)
    assert np.max(np.abs(fooled[:, 3:])) > 5 * max(np.max(np.abs(compensated[:, 3:])), 0.002)


@pytest.mark.slow
def test_a_brightness_ramp_is_coded_and_decoded(gl, cif_render, model, tmp_path):
    """A still head whose light fades by 20 % over 6 frames: the stream carries the light
    (version 1.2) and the decoded video fades with it, where without the light every frame
    would show frame 0's brightness."""
    from fapcodec.video import open_video
    from fapcodec.video.colour import lit

    still = cif_render(model.layout.zeros())
    gains = 1.0 - 0.04 * np.arange(6)
    clip, stream, decoded = tmp_path / "fade.y4m", tmp_path / "fade.fapc", tmp_path / "out.y4m"
    _write_clip(clip, [lit(still, g, 0.0) for g in gains])
    assert_ok(run("encode", clip, "-o", stream, "-q"))
    coded = read_stream(stream.read_bytes())
    assert coded.statistics.minor_version == 2
    np.testing.assert_allclose(coded.light()[:, 0], gains, atol=0.01)
    csv_path = tmp_path / "out.csv"
    assert_ok(run("decode", stream, "-o", decoded, "--faps", csv_path, "-q"))
    # every decoded value, the light's too; read back as parameters, the light is left out
    assert csv_path.read_text().splitlines()[0].endswith(",light_gain,light_offset")
    assert read_parameter_csv(csv_path, model.layout).shape == (6, len(model.layout))
    pairs = zip(open_video(clip).frames_luma(), open_video(decoded).frames_luma(), strict=True)
    quality = [psnr(reference, shown) for reference, shown in pairs]
    assert min(quality) > 35.0
    unlit = rgb_to_luma(lit(still, gains[0], 0.0))
    assert psnr(rgb_to_luma(lit(still, gains[-1], 0.0)), unlit) < 25.0  # what it would be


@pytest.mark.slow
def test_a_frame_hidden_by_an_occluder_is_held_and_tracking_recovers(gl, model):
    from fapcodec.analysis.estimator import FrameEstimator
    from fapcodec.analysis.sequence import track
    from fapcodec.analysis.synthetic import synthetic_luma
    from fapcodec.render.renderer import Renderer

    scene = Scene(model, Camera.for_size(*SMALL))
    renderer = Renderer(model, scene.camera)
    layout = model.layout
    truth = [params_with(layout, fap49=0.01 * k, fap3=0.02 * k) for k in range(6)]
    frames = [synthetic_luma(renderer.render(scene.vertices(p))) for p in truth]
    occluded = frames[3].copy()
    occluded[30:110, 50:130] = np.random.default_rng(3).uniform(16, 235, (80, 80))  # a "hand"
    frames[3] = occluded
    values, reports = track(FrameEstimator(scene), frames, truth[0])
    assert [bool(r.gave_up) for r in reports] == [False, False, False, True, False, False]
    assert np.array_equal(values[3], values[2])
    # two frames later: within 0.1 mm and 2.5 % of each FAP's range (the yaw of an
    # eyeball, which 176x144 barely shows, takes most of that)
    error = np.abs(values[5] - truth[5])
    assert error[:3].max() < 0.1 and error[3:].max() < 0.025, error


def test_frames_without_a_face_are_held_however_many_there_are():
    """The face leaves the picture for five frames (more than MAX_HELD): each of them keeps
    the last estimate, though the pixels' estimate (here: a step in depth every frame,
    with a small residual) would drag the head away; the face back, tracking goes on."""
    from types import SimpleNamespace

    from fapcodec.analysis.estimator import FrameReport
    from fapcodec.analysis.landmark_rows import Observation
    from fapcodec.analysis.sequence import MAX_HELD, track
    from fapcodec.analysis.state import AnalysisState

    step = np.array([0.0, 0.0, 40.0])
    estimator = SimpleNamespace(
        estimate=lambda frame, state, landmarks: (
            AnalysisState(state.params + step, state.light),
            FrameReport(residual=1.0),
        ),
        residual=lambda frame, state: 1.0,
    )
    away = [False, False, True, True, True, True, True, False, False]
    assert sum(away) > MAX_HELD

    class Observer:  # frame 0 showed a face; the mesh finds none in the frames away
        face_lost = False

        def observe(self, frame):
            return Observation(found=None if away[frame] else "a face", targets=None)

        def accept(self, observation):
            self.face_lost = observation.found is None
            return observation.targets

    values, reports = track(estimator, range(len(away)), np.zeros(3), observer=Observer())
    assert [bool(r.gave_up) for r in reports] == away
    np.testing.assert_array_equal(values[2:7], np.repeat(values[1:2], 5, axis=0))
    np.testing.assert_array_equal(values[7], values[6] + step)


def test_landmarks_that_followed_the_head_keep_a_frame_the_pixels_would_hold(model):
    """The divergence guard's second witness: where the frame's landmarks fit the estimate
    clearly better than the estimate held, the head moved (not held); where they fit the
    held one as well or better (a hand the estimate followed), or there are none, the
    pixels decide alone."""
    from types import SimpleNamespace

    from fapcodec.analysis.landmark_rows import LandmarkTargets
    from fapcodec.analysis.sequence import _landmarks_moved
    from fapcodec.analysis.state import AnalysisState

    scene = Scene(model, Camera.for_size(*SMALL))
    estimator = SimpleNamespace(scene=scene)
    layout = model.layout
    before = AnalysisState(params_with(layout, fap49=0.0))
    after = AnalysisState(params_with(layout, fap49=0.2, tx=5.0))
    vertices = np.array([model.feature_points[n] for n in ("3.5", "3.6", "8.3", "8.4", "2.10")])

    def seen_at(state):
        pixels = scene.camera.project(scene.vertices(state.params))[vertices]
        return LandmarkTargets(vertices, pixels, np.full(len(vertices), 1.0))

    assert _landmarks_moved(estimator, seen_at(after), after, before)
    assert not _landmarks_moved(estimator, seen_at(before), after, before)
    assert not _landmarks_moved(estimator, None, after, before)


def test_the_head_placed_on_detected_points_takes_their_pose(model):
    """Eyes and mouth centre seen at a known translation and roll: the head placed on them
    has that pose, the rest of the reference, and is lost where it started."""
    from fapcodec.analysis.reacquire import Reacquirer

    layout = model.layout
    reference = params_with(layout, fap3=0.1)  # an open jaw the placement keeps
    reacquirer = Reacquirer(Scene(model, Camera.for_size(352, 288)), reference)
    truth = params_with(layout, tx=25.0, ty=-10.0, tz=15.0, fap50=0.08, fap3=0.1)
    features = feature_pixels(reacquirer.scene, truth)
    points = FacePoints(eyes=tuple(map(tuple, features[:2])), mouth=(features[2:].mean(0),))
    placed = reacquirer.placed_on(points)
    np.testing.assert_allclose(placed[:3], truth[:3], atol=0.05)
    np.testing.assert_allclose(placed[3:], truth[3:], atol=1e-4)
    assert reacquirer.lost(points, reference) and not reacquirer.lost(points, placed)


@pytest.mark.slow
def test_a_lost_track_is_found_again_by_the_face_detector(gl, model):
    """The estimate starts a head's width off the face, which the coarse-to-fine steps do
    not bridge; with the face detector's restart the frame's estimate is the truth."""
    from fapcodec.analysis.estimator import FrameEstimator
    from fapcodec.analysis.reacquire import Reacquirer
    from fapcodec.analysis.sequence import track
    from fapcodec.analysis.synthetic import synthetic_luma
    from fapcodec.render.renderer import Renderer

    layout = model.layout
    scene = Scene(model, Camera.for_size(352, 288))
    renderer = Renderer(model, scene.camera)
    truth = params_with(layout, tx=15.0, ty=5.0, fap3=0.05)
    frames = [synthetic_luma(renderer.render(scene.vertices(truth)))] * 2
    lost = params_with(layout, tx=-85.0)
    values, _ = track(FrameEstimator(scene), frames, lost)
    assert np.abs(values[-1, 0] - truth[0]) > 20.0  # what the restart is for
    reacquirer = Reacquirer(scene, layout.zeros())
    values, reports = track(FrameEstimator(scene), frames, lost, reacquirer=reacquirer)
    assert reports[0].reacquired and not reports[1].reacquired
    assert not any(r.gave_up for r in reports)
    # the restart puts the head back on the face; without it the track stays lost
    error = np.abs(values - truth)
    assert error[:, :3].max() < 0.2 and error[:, 3:].max() < 0.03, error


@pytest.mark.slow
def test_a_restart_that_fits_no_better_leaves_the_track_as_it_was(gl, model):
    """A detector that always disagrees, with a pose far off: every frame is estimated
    twice, and the first estimates, their light and their reports stay."""
    from fapcodec.analysis.estimator import FrameEstimator
    from fapcodec.analysis.sequence import track
    from fapcodec.analysis.synthetic import synthetic_luma
    from fapcodec.render.renderer import Renderer

    layout = model.layout
    scene = Scene(model, Camera.for_size(*SMALL))
    renderer = Renderer(model, scene.camera)
    truth = [params_with(layout, fap49=0.01 * k, fap3=0.02 * k) for k in range(3)]
    frames = [synthetic_luma(renderer.render(scene.vertices(p))) for p in truth]

    class FarOff:
        restarts = 0

        def restart(self, luma, estimate):
            self.restarts += 1
            return params_with(layout, tx=60.0, ty=-40.0)

    plain_tracker, tracker = FrameEstimator(scene), FrameEstimator(scene)
    plain, plain_reports = track(plain_tracker, frames, truth[0])
    far_off = FarOff()
    values, reports = track(tracker, frames, truth[0], reacquirer=far_off)
    assert far_off.restarts == 3 and not any(r.reacquired or r.gave_up for r in reports)
    assert np.array_equal(values, plain)
    assert [(r.gain, r.offset) for r in reports] == [(r.gain, r.offset) for r in plain_reports]


def test_eyes_placed_by_the_face_box_do_not_restart_a_track(gl, model, cif_render):
    """With the lids closed the eye cascades find nothing, and a box is too rough to
    overrule the estimate; the same face with open eyes restarts it."""
    from fapcodec.analysis.reacquire import Reacquirer

    layout = model.layout
    reacquirer = Reacquirer(Scene(model, Camera.for_size(352, 288)), layout.zeros())
    far_off = params_with(layout, tx=-40.0)
    open_eyes = rgb_to_luma(cif_render(layout.zeros()))
    closed = rgb_to_luma(cif_render(params_with(layout, fap19=1.0, fap20=1.0)))
    assert reacquirer.restart(open_eyes, far_off) is not None
    assert reacquirer.restart(closed, far_off) is None


@pytest.mark.slow
def test_a_head_that_partly_leaves_the_picture_is_tracked_out_and_back(gl, model):
    """The head slides until only 36 % of it is in view, then comes back, the jaw moving:
    no frame is given up and the estimates stay on the truth."""
    from fapcodec.analysis.estimator import FrameEstimator
    from fapcodec.analysis.sequence import track
    from fapcodec.analysis.synthetic import synthetic_luma
    from fapcodec.render.renderer import Renderer

    centred = Camera.for_size(*SMALL)
    # the principal point moved so that the head starts near the right edge
    camera = Camera(*SMALL, centred.fx, centred.fy, centred.X0 + 60, centred.Y0)
    scene = Scene(model, camera)
    renderer = Renderer(model, camera)
    wide = Renderer(
        model, Camera(3 * SMALL[0], SMALL[1], camera.fx, camera.fy, camera.X0, camera.Y0)
    )
    slide = [0, 15, 30, 45, 60, 75, 90, 90, 75, 60, 45, 30, 15, 0]
    truth = [params_with(model.layout, tx=x, fap3=0.03 * (k % 7)) for k, x in enumerate(slide)]
    rendered = [renderer.render(scene.vertices(p)) for p in truth]
    in_view = [
        f.silhouette.sum() / wide.render(scene.vertices(p)).silhouette.sum()
        for f, p in zip(rendered, truth, strict=True)
    ]
    assert min(in_view) < 0.4 and max(in_view) > 0.9
    values, reports = track(FrameEstimator(scene), [synthetic_luma(f) for f in rendered], truth[0])
    assert not any(r.gave_up for r in reports)
    # the head leaving the view costs accuracy, not the track
    error = np.abs(values - np.array(truth))
    assert error[:, :3].max() < 0.2 and error[:, 3:].max() < 0.1


# --- the whole chain ---------------------------------------------------------------------------


def _write_clip(path, frames, fps=Fraction(25, 2)):
    height, width = frames[0].shape[:2]
    with Y4MWriter(path, width, height, fps) as writer:
        for frame in frames:
            writer.write(frame)


@pytest.mark.slow
def test_a_face_is_fitted_coded_once_and_decoded(gl, model, cif_render, tmp_path):
    """Encoding the generic head as if it were a person (--texture video): frame 0 is the
    intra picture, the decoded video reproduces it, and a one-frame clip codes just it."""
    layout = model.layout
    frames = [cif_render(params_with(layout, fap49=0.02 * k, fap3=0.05 * k)) for k in range(3)]
    clip, stream, decoded = tmp_path / "face.y4m", tmp_path / "face.fapc", tmp_path / "out.y4m"
    _write_clip(clip, frames)
    encoded = run("encode", clip, "-o", stream, "--texture", "video", "-q", "--verbose")
    assert_ok(encoded)
    frame_lines = [line for line in encoded.stderr.splitlines() if line.startswith("frame ")]
    assert frame_lines[0] == "frame 0: the intra picture, fitted, not estimated"
    assert all("iterations per level" in line for line in frame_lines[1:])
    assert encoded.stderr.splitlines()[-1].startswith("mean iterations per level")
    coded = read_stream(stream.read_bytes())
    assert coded.intra is not None and coded.surround_reach is not None  # it measured it
    plain = tmp_path / "plain.fapc"
    assert_ok(run("encode", clip, "-o", plain, "--texture", "video", "-q", "--no-surround-reach"))
    without = read_stream(plain.read_bytes())
    assert without.surround_reach is None and np.array_equal(without.micro, coded.micro)
    assert_ok(run("decode", stream, "-o", decoded, "-q"))
    report = tmp_path / "report.json"
    assert_ok(run("report", stream, "--reference", clip, "--json", report, "-q"))
    quality = json.loads(report.read_text())["quality"]
    assert quality["face_psnr_db"][0] > 34.0 and min(quality["face_psnr_db"]) > 28.0

    single, single_stream = tmp_path / "one.y4m", tmp_path / "one.fapc"
    _write_clip(single, frames[:1])
    assert_ok(run("encode", single, "-o", single_stream, "--texture", "video", "-q"))
    # one frame shows no surround to measure
    assert read_stream(single_stream.read_bytes()).surround_reach is None
    one_frame = tmp_path / "one-out.y4m"
    assert_ok(run("decode", single_stream, "-o", one_frame, "-q"))
    assert_ok(run("report", single_stream, "--reference", single, "--json", report, "-q"))
    assert json.loads(report.read_text())["quality"]["psnr_db"][0] > 34.0


def test_no_face_found_names_the_option_that_helps(gl, tmp_path):
    clip = tmp_path / "grey.y4m"
    _write_clip(clip, [np.full((288, 352, 3), 128, np.uint8)] * 2)
    error = assert_user_error(run("encode", clip, "-o", tmp_path / "x.fapc", "--texture", "video"))
    assert "no face" in error and "--init-points" in error
    assert not (tmp_path / "x.fapc").exists()


@pytest.mark.slow
def test_a_development_clip_codes_at_a_low_rate(gl, tmp_path):
    """The first 0.4 s of a real talking head at CIF 12.5 Hz: the person is found, coded
    and decoded; the facial area (inside the model's silhouette) keeps its likeness."""
    clip = require_clips() / "man_webcam_844.mp4"
    stream = tmp_path / "man.fapc"
    conformed = tmp_path / "man.y4m"
    from fapcodec.video import open_video

    video = open_video(clip, fps=Fraction(25, 2), size=(352, 288))
    _write_clip(conformed, [f for _, f in zip(range(5), video.frames_rgb(), strict=False)])
    assert_ok(run("encode", conformed, "-o", stream, "-q"))
    report = tmp_path / "report.json"
    assert_ok(run("report", stream, "--reference", conformed, "--json", report, "-q"))
    result = json.loads(report.read_text())
    assert result["quality"]["face_psnr_mean_db"] > 27.0
    assert result["payload_kbit_per_s"] < 2.0


def test_the_person_conformance_stream_carries_the_person():
    from pathlib import Path

    stream = read_stream((Path(__file__).parents[2] / "bitstreams" / "person.fapc").read_bytes())
    assert stream.statistics.minor_version == 1 and stream.intra is not None
    camera = stream.header.camera
    picture = decode_picture(stream.intra.picture, camera.width, camera.height)
    assert picture.shape == (camera.height, camera.width, 3) and picture.std() > 10


@pytest.mark.slow
def test_a_payload_cap_lowers_the_quality_until_the_stream_fits(gl, model):
    from fapcodec.pipeline.encoder import EncoderSettings, encode_parameters, payload_kbit_per_s
    from fapcodec.synthesis import talking

    scene = Scene(model, Camera.for_size(*SMALL))
    values = talking(model.layout, 25, 12.5)
    free = encode_parameters(scene, values, Fraction(25, 2), EncoderSettings(quality_db=50))
    cap = 0.5 * payload_kbit_per_s(free)
    capped = encode_parameters(
        scene, values, Fraction(25, 2), EncoderSettings(quality_db=50, max_payload_kbit_per_s=cap)
    )
    assert payload_kbit_per_s(capped) <= cap < payload_kbit_per_s(free)
    assert (
        np.abs(capped.values(model.layout) - values).max()
        > np.abs(free.values(model.layout) - values).max()
    )


def test_a_residual_that_climbs_frame_by_frame_is_not_held_and_a_jump_is():
    """The divergence guard holds a sudden rise only: a residual climbing by a quarter a
    frame past three times its usual value (a face changing into what the model cannot
    show) keeps every estimate; the same value reached in one frame is held."""
    from types import SimpleNamespace

    from fapcodec.analysis.estimator import FrameReport
    from fapcodec.analysis.sequence import DIVERGENCE_FACTOR, SUDDEN_RISE, track
    from fapcodec.analysis.state import AnalysisState

    def tracked(residuals):
        estimator = SimpleNamespace(
            estimate=lambda k, state, landmarks: (
                AnalysisState(state.params + 1.0, state.light),
                FrameReport(residual=residuals[k]),
            ),
            residual=lambda k, state: residuals[k],  # holding fits no better
        )
        _, reports = track(estimator, range(len(residuals)), np.zeros(3))
        return [bool(r.gave_up) for r in reports]

    climb = [4.0] * 5 + [4.0 * 1.25**k for k in range(1, 9)]
    assert climb[-1] > DIVERGENCE_FACTOR * 4.0 and SUDDEN_RISE > 1.25
    assert not any(tracked(climb))
    jump = [4.0] * 5 + [climb[-1], 4.0]
    assert tracked(jump) == [False] * 5 + [True, False]
