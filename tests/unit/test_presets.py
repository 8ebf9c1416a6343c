"""Analysis presets: named transforms of the analysis settings, and the ``encr`` chunk
that names the one a stream was made with (docs/FORMAT.md)."""

from __future__ import annotations

import dataclasses
from fractions import Fraction

import numpy as np
import pytest
from stream_helpers import join, small_stream, split

from fapcodec.analysis.presets import (
    DEFAULT_PRESET,
    PRESET_NAMES,
    PRESETS,
    check_preset,
    preset_settings,
)
from fapcodec.analysis.settings import REAL_VIDEO_SETTINGS, AnalysisSettings
from fapcodec.coding import read_stream, write_stream
from fapcodec.coding.preset_chunk import pack_preset
from fapcodec.coding.statistics import stream_statistics
from fapcodec.errors import InputError
from fapcodec.reporting import summary_lines

FIELDS = {f.name for f in dataclasses.fields(AnalysisSettings)}


@pytest.mark.parametrize("base", [AnalysisSettings(), REAL_VIDEO_SETTINGS])
@pytest.mark.parametrize("name", PRESET_NAMES)
def test_a_preset_changes_the_settings_its_table_names_and_no_other(base, name):
    changed = preset_settings(base, name)
    for field in FIELDS:
        expected = PRESETS[name].get(field, getattr(base, field))
        assert getattr(changed, field) == expected, field


def test_precise_is_the_analysis_as_it_was_and_the_others_are_faster_settings():
    assert preset_settings(AnalysisSettings(), "precise") == AnalysisSettings()
    assert DEFAULT_PRESET in PRESETS and set(PRESET_NAMES) == {"fast", "medium", "precise"}
    for name in ("fast", "medium"):
        assert set(PRESETS[name]) <= FIELDS
        fewer = preset_settings(AnalysisSettings(), name)
        assert fewer.max_iterations < AnalysisSettings().max_iterations
    fast, medium = (preset_settings(AnalysisSettings(), n) for n in ("fast", "medium"))
    assert fast.max_iterations <= medium.max_iterations


def test_an_unknown_preset_is_a_one_line_input_error():
    with pytest.raises(InputError) as error:
        check_preset("ultrafast")
    message = str(error.value)
    assert "ultrafast" in message and "precise" in message and "\n" not in message
    with pytest.raises(InputError):
        preset_settings(AnalysisSettings(), "Fast")


def _with_encr(data: bytes, body: bytes, copies: int = 1) -> bytes:
    """``data`` with ``copies`` encr chunks holding ``body`` before PKTS."""
    *front, packets = split(data)
    return join([*front, *[(b"encr", body)] * copies, packets], (data[8], data[9]))


def test_the_stream_names_its_preset_and_reads_back_the_same():
    plain = small_stream()
    named = write_stream(plain.header, plain.micro, preset="fast")
    assert named.preset == "fast" and named.data != plain.data
    decoded = read_stream(named.data)
    assert decoded.preset == "fast" and decoded.preset_chunk == "present"
    assert np.array_equal(decoded.micro, plain.micro)
    assert decoded.statistics.skipped_chunks == ()
    stats = stream_statistics(decoded)
    assert stats["preset"] == "fast"
    assert any(line.split() == ["preset", "fast"] for line in summary_lines("x", stats))


def test_a_stream_without_the_chunk_decodes_and_names_no_preset():
    plain = small_stream()
    decoded = read_stream(plain.data)
    assert decoded.preset is None and decoded.preset_chunk == "absent"
    lines = summary_lines("x", stream_statistics(decoded))
    assert any("preset" in line and "unknown" in line for line in lines)


@pytest.mark.parametrize(
    "body, copies",
    [
        (b"\x02\x04fast", 1),  # another version
        (b"\x01\x05fast", 1),  # length and data disagree
        (b"\x01\x04Fast", 1),  # not lower-case letters
        (b"\x01\x00", 1),  # empty name
        (b"\x01\x04fastx", 1),  # bytes after the name
        (pack_preset("fast"), 2),  # more than once
        (None, 1),  # the CRC-32 fails
    ],
)
def test_a_damaged_chunk_is_ignored_and_the_stream_still_decodes(body, copies):
    plain = small_stream()
    if body is None:
        damaged = _with_encr(plain.data, pack_preset("fast"))
        damaged = damaged.replace(b"\x04fast", b"\x04fash")  # after its CRC was computed
    else:
        damaged = _with_encr(plain.data, body, copies)
    assert damaged != plain.data
    decoded = read_stream(damaged)
    assert decoded.preset is None and decoded.preset_chunk == "damaged"
    assert np.array_equal(decoded.micro, read_stream(plain.data).micro)
    lines = summary_lines("x", stream_statistics(decoded))
    assert any("preset" in line and "damaged" in line for line in lines)


@pytest.mark.parametrize("name", ["", "Fast", "fast1", "a" * 17])
def test_only_lower_case_names_are_written(name):
    with pytest.raises(ValueError):
        pack_preset(name)


# --- what the presets' settings do in the estimator ---------------------------------------

SMALL = (176, 144)


def _frame_pair(model):
    """A small scene, the talking head's frames 0 and 2 rendered there, and their truth."""
    from fapcodec.analysis.synthetic import synthetic_luma
    from fapcodec.camera import Camera
    from fapcodec.render.renderer import Renderer
    from fapcodec.scene import Scene
    from fapcodec.synthesis import talking

    scene = Scene(model, Camera.for_size(*SMALL))
    truth = talking(model.layout, 3, 12.5)[[0, 2]]
    with Renderer(model, scene.camera) as renderer:
        frames = [synthetic_luma(renderer.render(scene.vertices(v))) for v in truth]
    return scene, frames, truth


def test_max_levels_keeps_only_the_finest_levels(gl, model):
    from fapcodec.analysis.estimator import FrameEstimator
    from fapcodec.camera import Camera
    from fapcodec.scene import Scene

    scene = Scene(model, Camera.for_size(352, 288))
    assert FrameEstimator(scene, AnalysisSettings()).levels == 3
    assert FrameEstimator(scene, AnalysisSettings(max_levels=1)).levels == 1
    assert FrameEstimator(scene, AnalysisSettings(levels=2, max_levels=5)).levels == 2


@pytest.mark.slow
def test_jacobian_once_takes_one_vertex_jacobian_a_stage(gl, model, monkeypatch):
    import fapcodec.analysis.estimator as estimator
    from fapcodec.analysis.sequence import track

    scene, frames, truth = _frame_pair(model)
    calls = []
    original = estimator.vertex_jacobian
    monkeypatch.setattr(
        estimator, "vertex_jacobian", lambda *a, **k: calls.append(1) or original(*a, **k)
    )
    counts = {}
    for once in (False, True):
        settings = AnalysisSettings(levels=2, layered_edges=False, jacobian_once=once)
        calls.clear()
        _, reports = track(estimator.FrameEstimator(scene, settings), frames, truth[0])
        counts[once] = (len(calls), sum(sum(r.iterations) for r in reports))
    # two frames, each a global and an all-parameter stage on the coarse level and one on
    # the fine one
    assert counts[True][0] == 2 * 3
    assert counts[False][0] == counts[False][1] > counts[True][0]


@pytest.mark.slow
def test_native_coarse_levels_follow_the_full_size_pyramid(gl, model):
    from fapcodec.analysis.pyramid import pyramid
    from fapcodec.analysis.synthetic import SyntheticFrames
    from fapcodec.analysis.timing import StageTimer

    scene, _, truth = _frame_pair(model)
    native = SyntheticFrames(scene, 2, None, None, False, StageTimer(), native_coarse=True)
    halved = SyntheticFrames(scene, 2, None, None, False, StageTimer())
    start = truth[0]
    moved = start.copy()
    moved[0] += 2.0  # mm to the side, and the jaw opens
    moved[model.layout.fap_index(3)] += 0.05
    for frames in (native, halved):
        frames.new_frame(start, scene.vertices(start))
    at_start = [f.level(1, start, scene.vertices(start))[1] for f in (native, halved)]
    assert np.allclose(at_start[0], at_start[1], atol=1e-3)  # the correction's definition
    after = [f.level(1, moved, scene.vertices(moved))[1] for f in (native, halved)]
    full = pyramid(halved.level(0, moved, scene.vertices(moved))[1], 2)[1]
    assert np.array_equal(after[1], full)
    change = after[1] - at_start[1]
    assert np.abs(change).mean() > 0.5
    assert np.abs(after[0] - after[1]).mean() < 0.5 * np.abs(change).mean()


def _recorded_systems(monkeypatch) -> list[int]:
    """The systems the frame estimator solves from now on, each as its count of unknowns."""
    import fapcodec.analysis.estimator as estimator

    systems: list[int] = []
    original = estimator.FrameEstimator._system
    monkeypatch.setattr(
        estimator.FrameEstimator,
        "_system",
        lambda self, *a, **k: systems.append(int(a[3].sum())) or original(self, *a, **k),
    )
    return systems


@pytest.mark.slow
def test_fast_takes_one_system_a_stage_and_its_last_step_unjudged(gl, model, monkeypatch):
    import fapcodec.analysis.estimator as estimator
    from fapcodec.analysis.state import AnalysisState

    scene, frames, truth = _frame_pair(model)
    systems = _recorded_systems(monkeypatch)
    fast = preset_settings(AnalysisSettings(), "fast")
    estimates, counts = {}, {}
    for judged in (True, False):
        settings = dataclasses.replace(fast, judge_last_step=judged)
        tracker = estimator.FrameEstimator(scene, settings)
        assert tracker.levels == 2
        systems.clear()
        estimate, _ = tracker.estimate(frames[1], AnalysisState(truth[0]))
        estimates[judged], counts[judged] = estimate.params, len(systems)
    # the global and the all-parameter stage at half size, all parameters at full size:
    # one system each
    assert counts == {True: 3, False: 3}
    # judged, a single step is only ever measured, never taken
    assert np.array_equal(estimates[True], truth[0])
    moved = np.abs(truth[1] - truth[0]).sum()
    assert np.abs(estimates[False] - truth[1]).sum() < 0.7 * moved


@pytest.mark.slow
def test_landmark_pose_takes_the_pose_from_the_landmarks_in_place_of_the_global_stage(
    gl, model, monkeypatch
):
    """With landmarks, fast fits the head's pose to them before its pixels' steps and
    leaves out the coarse level's global stage (a system and a render fewer); it finds a
    pose the landmarks show. Without landmarks the stage stays."""
    import fapcodec.analysis.estimator as estimator
    from fapcodec.analysis.landmark_rows import LandmarkTargets
    from fapcodec.analysis.state import AnalysisState
    from fapcodec.analysis.synthetic import synthetic_luma
    from fapcodec.render.renderer import Renderer

    scene, _, truth = _frame_pair(model)
    start, moved = truth[0], truth[0].copy()
    layout = model.layout
    moved[0] += 3.0  # mm to the side, and the head turns by a degree
    moved[layout.fap_index(49)] += 0.06
    with Renderer(model, scene.camera) as renderer:
        frame = synthetic_luma(renderer.render(scene.vertices(moved)))
    vertices = np.array(sorted(model.feature_points.values()))
    pixels = scene.camera.project(scene.vertices(moved)[vertices])
    targets = LandmarkTargets(vertices, pixels, np.ones(len(vertices)))
    systems = _recorded_systems(monkeypatch)
    fast = preset_settings(AnalysisSettings(), "fast")
    assert fast.landmark_pose
    pose = np.r_[0:3, [layout.fap_index(f) for f in (48, 49, 50)]]
    counts, errors = {}, {}
    for given in (targets, None):
        tracker = estimator.FrameEstimator(scene, fast)
        systems.clear()
        estimate, _ = tracker.estimate(frame, AnalysisState(start), given)
        counts[given is None] = len(systems)
        errors[given is None] = np.abs(estimate.params[pose] - moved[pose]) / layout.ranges[pose]
    assert counts == {False: 2, True: 3}
    moved_by = np.abs(moved[pose] - start[pose]) / layout.ranges[pose]
    assert errors[False].sum() < 0.1 * moved_by.sum()
    # a single level keeps its global stage, started where the frame starts
    systems.clear()
    one_level = estimator.FrameEstimator(scene, dataclasses.replace(fast, max_levels=1))
    one_level.estimate(frame, AnalysisState(start), targets)
    assert len(systems) == 2 and systems[0] < systems[1]  # the global unknowns, then all


@pytest.mark.slow
def test_a_coarse_level_takes_the_kept_finest_colour_as_drawing_it_would(gl, model):
    """A coarse level's render at the parameters of a kept finest render takes that
    render's colour: the same synthetic picture as drawing the full-size colour anew."""
    from fapcodec.analysis.synthetic import SyntheticFrames
    from fapcodec.analysis.timing import StageTimer

    scene, _, truth = _frame_pair(model)
    kept, fresh = (SyntheticFrames(scene, 2, None, None, False, StageTimer()) for _ in range(2))
    vertices = scene.vertices(truth[1])
    kept.level(0, truth[1], vertices)
    drawn = fresh.renderers[0].render_colour
    calls = []
    fresh_luma = fresh.level(1, truth[1], vertices)[1]
    kept.renderers[0].render_colour = lambda *a: calls.append(1) or drawn(*a)
    assert np.array_equal(kept.level(1, truth[1], vertices)[1], fresh_luma)
    assert not calls  # not drawn again


def test_a_preset_sets_at_how_many_frames_the_sensitivities_are_measured(monkeypatch):
    import fapcodec.pipeline.encoder as encoder
    from fapcodec.analysis.presets import SENSITIVITY_FRAMES
    from fapcodec.camera import Camera
    from fapcodec.model import load_model
    from fapcodec.pipeline.sensitivity import SAMPLE_FRAMES
    from fapcodec.scene import Scene

    model = load_model()
    scene = Scene(model, Camera.for_size(176, 144))
    values = np.zeros((10, len(model.layout.columns)))
    values[:, model.layout.fap_index(3)] = np.linspace(0, 0.3, 10)
    asked = []

    def measured(scene, values, samples, wanted):
        asked.append(samples)
        return np.ones(values.shape[1])

    monkeypatch.setattr(encoder, "image_sensitivity", measured)
    for preset in ("fast", "precise", None):
        encoder.encode_parameters(scene, values, Fraction(25, 2), preset=preset)
    assert asked == [SENSITIVITY_FRAMES["fast"], SAMPLE_FRAMES, SAMPLE_FRAMES]
    assert SENSITIVITY_FRAMES["fast"] < SAMPLE_FRAMES
