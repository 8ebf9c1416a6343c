"""Landmark observations beside the pixels' rows (issue 19): their linearisation, and a nod
tracked with them."""

from __future__ import annotations

import numpy as np
import pytest
from parameter_helpers import params_with

from fapcodec.analysis.jacobian import vertex_jacobian
from fapcodec.analysis.landmark_rows import LandmarkTargets, landmark_rows
from fapcodec.camera import Camera
from fapcodec.scene import Scene

CIF = (352, 288)


@pytest.fixture(scope="module")
def cif_scene(model):
    return Scene(model, Camera.for_size(*CIF))


def test_one_step_on_the_landmark_rows_alone_finds_the_pose_and_the_jaw(model, cif_scene):
    layout = model.layout
    truth = params_with(layout, tx=4.0, ty=-3.0, fap48=0.06, fap49=-0.05, fap3=0.2)
    names = ("2.1", "2.2", "2.3", "8.3", "8.4", "3.7", "3.8", "3.11", "3.12", "9.3", "4.3", "4.4")
    vertices = np.array([model.feature_points[n] for n in names])
    camera = cif_scene.camera
    targets = LandmarkTargets(
        vertices=vertices,
        pixels=camera.project(cif_scene.vertices(truth)[vertices]),
        spread=np.full(len(names), 0.5),
    )
    active = np.zeros(len(layout), bool)
    for column in ("tx", "ty", "fap48", "fap49", "fap3"):
        active[layout.index(column)] = True
    estimate = layout.zeros()
    for _ in range(3):  # Gauss-Newton: the rows are the residual's linearisation
        points, jacobian = vertex_jacobian(cif_scene, estimate, active, compact=True)
        A, b = landmark_rows(targets, points, jacobian, camera, weight=2.0)
        assert A.shape == (2 * len(names), active.sum())
        estimate[active] += np.linalg.lstsq(A, b, rcond=None)[0]
    np.testing.assert_allclose(estimate[active], truth[active], atol=1e-3)
    # weighted by weight / spread: the same rows at another weight scale alike
    A2, b2 = landmark_rows(targets, points, jacobian, camera, weight=4.0)
    np.testing.assert_allclose(A2, 2.0 * A)
    np.testing.assert_allclose(b2, 2.0 * b)


@pytest.fixture(scope="module")
def fast_move(gl, model, cif_scene):
    """The generic head nodding 15 degrees down, turning 12 degrees, moving 25 mm
    sideways, 15 mm down and opening the jaw between two frames (head pitch and yaw: 0.3
    rad a unit), rendered at CIF."""
    from fapcodec.render.renderer import Renderer

    layout = model.layout
    truth = np.zeros((2, len(layout)))
    truth[1] = params_with(
        layout,
        fap48=np.radians(15.0) / 0.3,
        fap49=np.radians(12.0) / 0.3,
        tx=25.0,
        ty=-15.0,
        fap3=0.3,
    )
    with Renderer(model, cif_scene.camera) as renderer:
        return truth, [renderer.render_colour(cif_scene.vertices(p)) for p in truth]


def test_a_move_too_fast_for_the_flow_is_found_with_the_landmark_rows(
    model, cif_scene, fast_move, landmark_models
):
    from fapcodec.analysis.estimator import FrameEstimator
    from fapcodec.analysis.landmark_rows import LandmarkObserver
    from fapcodec.analysis.state import AnalysisState
    from fapcodec.video.colour import rgb_to_luma

    truth, pictures = fast_move
    layout = model.layout
    pose = [layout.index(c) for c in ("fap48", "fap49", "tx", "ty")]
    errors = {}
    for with_rows in (False, True):
        observer = LandmarkObserver(cif_scene, truth[0], pictures[0]) if with_rows else None
        targets = observer(pictures[1]) if observer else None
        estimate, _ = FrameEstimator(cif_scene).estimate(
            rgb_to_luma(pictures[1]), AnalysisState(truth[0].copy()), targets
        )
        errors[with_rows] = np.abs(estimate.params - truth[1])[pose]
    # the flow alone ends in a local minimum, degrees and millimetres off
    assert errors[False].max() > 3.0 / 17.2
    # the landmarks take it to the truth: a tenth of a degree, a few tenths of a mm
    np.testing.assert_array_less(errors[True], [0.1 / 17.2, 0.1 / 17.2, 0.3, 0.3])


def test_a_blink_is_fitted_to_the_lids_landmarks_not_to_the_pixels(gl, model, cif_scene):
    """The lids' landmarks say the lids closed by 0.9 and 0.7 while the picture shows them
    open (on a real face the pixels mislead so: a blink outruns the linearised flow, and a
    wider lid shows what frame 0 hid as lid): with those landmarks the lids land on them,
    within 0.05 of their range; without them the pixels keep the lids open."""
    from fapcodec.analysis.estimator import FrameEstimator
    from fapcodec.analysis.state import AnalysisState
    from fapcodec.render.renderer import Renderer
    from fapcodec.video.colour import rgb_to_luma

    layout = model.layout
    start = params_with(layout, fap19=0.05, fap20=0.05)
    seen = params_with(layout, fap19=0.05, fap20=0.05, fap49=0.1)
    said = params_with(layout, fap19=0.9, fap20=0.7, fap21=0.2, fap49=0.1)
    with Renderer(model, cif_scene.camera) as renderer:
        picture = rgb_to_luma(renderer.render_colour(cif_scene.vertices(seen)))
    lids = ("3.1", "3.2", "3.3", "3.4")
    lid_columns = [layout.fap_index(f) for f in (19, 20, 21, 22)]

    def estimate(names):
        vertices = np.array([model.feature_points[n] for n in names])
        pixels = cif_scene.camera.project(cif_scene.vertices(said)[vertices])
        targets = LandmarkTargets(vertices, pixels, np.full(len(names), 0.5))
        found, _ = FrameEstimator(cif_scene).estimate(picture, AnalysisState(start), targets)
        return found.params[lid_columns]

    others = ("3.7", "3.8", "3.11", "3.12", "9.3", "2.2", "2.3")
    np.testing.assert_allclose(estimate(lids + others), said[lid_columns], atol=0.05)
    np.testing.assert_allclose(estimate(others), seen[lid_columns], atol=0.05)


def test_a_rendered_blink_is_observed_closed_with_the_lid_gain(
    gl, model, cif_scene, landmark_models
):
    """The iris network follows the generic head's lids only part of the way as they close:
    point for point, the lids' targets of a full blink leave the model's eyes a third
    open. Scaled by the lid gain measured on the head's own render, they close them; a
    head that moves, nods and turns with its eyes open keeps them open."""
    from fapcodec.analysis.landmark_rows import (
        LIDS,
        MAX_LID_GAIN,
        LandmarkObserver,
        closed_upper_lids,
    )
    from fapcodec.render.renderer import Renderer

    layout = model.layout
    camera = cif_scene.camera
    start = layout.zeros()
    closed = closed_upper_lids(cif_scene, start)
    for fap in (19, 20):  # the upper lids come down onto the lower ones, a little more
        assert 0.3 < closed[layout.fap_index(fap)] < 1.0
    upper = [model.feature_points[name] for name in ("3.1", "3.2")]
    lower = [model.feature_points[name] for name in ("3.3", "3.4")]

    def gaps(pixels):  # per eye, the upper lid's middle above the lower one's, in pixels
        return pixels[1] - pixels[0]

    with Renderer(model, camera) as renderer:

        def render(params):
            return renderer.render_colour(cif_scene.vertices(params))

        # the head moves, nods and turns; the eyes stay open
        moved = params_with(layout, tx=12.0, ty=-6.0, fap48=0.45, fap49=0.7)
        pictures = [render(start), render(closed), render(moved)]
        observers = {
            gain: LandmarkObserver(cif_scene, start, pictures[0], render=render if gain else None)
            for gain in (False, True)
        }
    open_gap = gaps(camera.project(cif_scene.vertices(start)[upper + lower])[:, 1].reshape(2, 2))
    names = observers[True].names
    rows = [names.index(name) for name, *_ in LIDS]  # 3.1, 3.2, 3.3, 3.4
    assert 1.0 < observers[True].lid_gain <= MAX_LID_GAIN
    assert observers[False].lid_gain == 1.0
    left_open = {}
    for gain, observer in observers.items():
        targets = observer(pictures[1])
        target_gap = gaps(targets.pixels[rows, 1].reshape(2, 2))
        # 0: closed, 1: as open as frame 0; both eyes' mean, as the gain is both eyes'
        left_open[gain] = float(np.mean(target_gap / open_gap))
    # point for point the network leaves the eyes a third open; with the gain they close
    assert left_open[False] > 0.25
    assert abs(left_open[True]) < 0.1
    # the gain lengthens the change of the lids' gap, not the head's move: at the largest
    # gain, the lids of the head moved 13 mm, nodded 8 degrees and turned 12 stay within
    # a pixel of the model's open lids across the picture, and up and down within the
    # network's own error of the gap lengthened by the gain (under a third of the gap)
    lids = [model.feature_points[name] for name, *_ in LIDS]
    at_most = observers[True]
    at_most.lid_gain = MAX_LID_GAIN
    targets = at_most(pictures[2])
    off = targets.pixels[rows] - camera.project(cif_scene.vertices(moved)[lids])
    assert np.abs(off[:, 0]).max() < 1.0, off
    assert np.abs(off[:, 1]).max() < 0.3 * open_gap.min(), off


def test_a_landmark_row_weighs_the_pixels_one_error_spans():
    from fapcodec.analysis.landmark_rows import ERROR_CORRELATION_PIXELS, landmark_row_scale

    # the rows' scale is the root of the pixels one error spans: a quarter as many a
    # level coarser, and never less than one pixel's
    scales = [landmark_row_scale(level) for level in range(4)]
    np.testing.assert_allclose(
        np.square(scales[:3]), ERROR_CORRELATION_PIXELS / 4.0 ** np.arange(3)
    )
    assert scales[3] == 1.0 == landmark_row_scale(6)


def test_no_lid_gain_is_measured_on_a_frame_0_with_closed_eyes(
    gl, model, cif_scene, landmark_models
):
    """Frame 0 caught in a blink: the network sees no closure between the renders, and the
    gain stays 1 instead of lengthening the next opening to the limit."""
    from fapcodec.analysis.landmark_rows import closed_upper_lids, lid_gain
    from fapcodec.landmarks import FaceLandmarker
    from fapcodec.render.renderer import Renderer

    blinking = closed_upper_lids(cif_scene, model.layout.zeros())
    with Renderer(model, cif_scene.camera) as renderer:
        gain = lid_gain(
            cif_scene,
            blinking,
            lambda params: renderer.render_colour(cif_scene.vertices(params)),
            FaceLandmarker(landmark_models),
        )
    assert gain == 1.0


def test_the_next_frames_landmarks_are_observed_in_order_while_this_one_is_estimated():
    import threading
    import time

    from fapcodec.analysis.landmark_rows import Observation
    from fapcodec.analysis.sequence import _observed_ahead

    class Recording:
        def __init__(self):
            self.observed, self.threads = [], set()

        def observe(self, frame):
            self.observed.append(int(frame[0, 0]))
            self.threads.add(threading.current_thread().name)
            return Observation(found=None, targets=int(frame[0, 0]))

    def observed_by_and_by(count: int) -> bool:
        give_up = time.monotonic() + 10.0
        while len(observer.observed) < count and time.monotonic() < give_up:
            time.sleep(0.001)
        return len(observer.observed) >= count

    observer = Recording()
    frames = [np.full((2, 2), k) for k in range(5)]
    for frame, observation in _observed_ahead(observer, frames):
        k = int(frame[0, 0])
        assert observation.targets == k  # each frame with its own observation
        # the next frame went to the worker before this one came out
        assert observed_by_and_by(min(k + 2, len(frames)))
    assert observer.observed == list(range(5))
    assert threading.current_thread().name not in observer.threads
    assert list(_observed_ahead(observer, [])) == []


def test_a_failing_observation_surfaces_with_its_frame_and_the_worker_ends():
    import threading

    from fapcodec.analysis.landmark_rows import Observation
    from fapcodec.analysis.sequence import _observed_ahead

    class Failing:
        def observe(self, frame):
            if int(frame[0, 0]) == 2:
                raise RuntimeError("no network")
            return Observation(found=None, targets=int(frame[0, 0]))

    frames = [np.full((2, 2), k) for k in range(5)]
    seen = []
    with pytest.raises(RuntimeError, match="no network"):
        for _frame, observation in _observed_ahead(Failing(), frames):
            seen.append(observation.targets)
    assert seen == [0, 1]  # the frames before it, each with its own
    # a loop left early closes the generator: its worker thread ends with it
    early = _observed_ahead(Failing(), frames)
    assert next(early)[1].targets == 0
    early.close()
    assert not [t for t in threading.enumerate() if t.name.startswith("landmarks")]
