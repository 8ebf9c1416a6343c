"""The analysis of section 4: Jacobians, the linear system of eq. (9), the pixel masks,
the pyramid, and the coarse-to-fine tracker recovering known parameters from renders.

Recovery tests render a "real" frame at known parameters exactly as a y4m of the render
would hold it (integer luma) and estimate from the neutral start at 176x144, where the
tracker uses two pyramid levels. Each tolerance is a few times the error the estimate
leaves on this model, so it catches a regression without being trivial.
"""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from parameter_helpers import params_with

from fapcodec.analysis.estimator import FrameEstimator
from fapcodec.analysis.jacobian import vertex_jacobian
from fapcodec.analysis.pyramid import auto_levels, level_camera, pyramid
from fapcodec.analysis.sequence import track
from fapcodec.analysis.settings import AnalysisSettings
from fapcodec.analysis.solve import damped_solve
from fapcodec.analysis.state import AnalysisState
from fapcodec.analysis.synthetic import synthetic_luma
from fapcodec.analysis.system import (
    EDGE_MARGIN,
    ControlPatches,
    build_system,
    smoothed,
    usable_pixels,
)
from fapcodec.camera import Camera
from fapcodec.params import HEAD_ROTATION_FAPS, TRANSLATIONS
from fapcodec.quality import psnr
from fapcodec.scene import Scene
from fapcodec.synthesis import table1, talking

SMALL = (176, 144)
GLOBAL_COLUMNS = ("tx", "ty", "tz", "fap48", "fap49", "fap50")


# --- fixtures ----------------------------------------------------------------------------


@pytest.fixture(scope="module")
def small_scene(model):
    return Scene(model, Camera.for_size(*SMALL))


@pytest.fixture(scope="module")
def small_renderer(gl, model, small_scene):
    from fapcodec.render.renderer import Renderer

    return Renderer(model, small_scene.camera)


@pytest.fixture(scope="module")
def tracker(gl, small_scene):
    return FrameEstimator(small_scene)


@pytest.fixture(scope="module")
def real_frame(small_scene, small_renderer):
    """The luma a y4m of the render at ``params`` holds."""

    def render(params):
        return synthetic_luma(small_renderer.render(small_scene.vertices(params)))

    return render


@pytest.fixture(scope="module")
def patches(model):
    return ControlPatches.of_model(model)


def random_params(layout, rng, fap=0.3, translation=5.0):
    p = rng.uniform(-fap, fap, len(layout))
    p[: len(TRANSLATIONS)] = rng.uniform(-translation, translation, len(TRANSLATIONS))
    return p


# --- 1: exact control-point derivatives ---------------------------------------------------


def test_control_point_jacobian_matches_central_differences(model, scene):
    rng = np.random.default_rng(7)
    layout = model.layout
    p = random_params(layout, rng)
    control, J = scene.control_points_and_jacobian(p, np.ones(len(layout), bool))
    np.testing.assert_allclose(control, scene.control_points(p), rtol=0, atol=1e-9)
    assert J.shape == (len(model.control_points), 3, len(layout))
    for k, column in enumerate(layout.columns):
        h = 1e-3 if k < len(TRANSLATIONS) else 1e-5
        step = np.zeros(len(layout))
        step[k] = h
        fd = (scene.control_points(p + step) - scene.control_points(p - step)) / (2 * h)
        scale = np.linalg.norm(fd)
        assert scale > 0, column  # every parameter moves something
        error = np.linalg.norm(J[:, :, k] - fd) / scale
        assert error < 1e-6, (column, error)


def test_inactive_jacobian_columns_are_zero(model, scene):
    layout = model.layout
    p = random_params(layout, np.random.default_rng(3))
    active = np.zeros(len(layout), bool)
    active[[0, layout.fap_index(19), layout.fap_index(49)]] = True
    _, J = scene.control_points_and_jacobian(p, active)
    _, full = scene.control_points_and_jacobian(p, np.ones(len(layout), bool))
    assert not J[:, :, ~active].any()
    np.testing.assert_allclose(J[:, :, active], full[:, :, active], rtol=1e-12, atol=1e-12)


def test_compact_jacobian_is_the_full_ones_active_columns_and_rows(model, scene):
    """Computed for the active parameters' columns alone (a head translation, a rotation
    FAP, a translation FAP) and for chosen vertices alone, the vertex Jacobian is the
    full one's columns and rows, to the bit; and the compact columns come in order."""
    from fapcodec.analysis.jacobian import vertex_jacobian

    layout = model.layout
    p = random_params(layout, np.random.default_rng(5))
    active = np.zeros(len(layout), bool)
    active[[1, layout.fap_index(3), layout.fap_index(19), layout.fap_index(49)]] = True
    _, compact = scene.control_points_and_jacobian(p, active, compact=True)
    _, full = scene.control_points_and_jacobian(p, active)
    assert compact.shape[2] == active.sum()
    assert np.array_equal(compact, full[:, :, active])
    rows = np.array([40, 7, 3000])
    vertices, jacobian = vertex_jacobian(scene, p, active, compact=True, rows=rows)
    all_vertices, all_jacobian = vertex_jacobian(scene, p, active, compact=True)
    assert np.array_equal(vertices, all_vertices[rows])
    assert np.array_equal(jacobian, all_jacobian[rows])
    # computed on demand, the rows asked for (repeated, out of order) are the same bits
    shown_vertices, on_demand = vertex_jacobian(scene, p, active, compact=True, on_demand=True)
    assert np.array_equal(shown_vertices, all_vertices)
    assert on_demand.shape == all_jacobian.shape and len(on_demand) == len(all_vertices)
    asked = np.array([3000, 7, 40, 7])
    assert np.array_equal(on_demand[asked], all_jacobian[asked])
    assert np.array_equal(on_demand.whole(), all_jacobian)


# --- 2: the per-pixel motion of eq. (8) ---------------------------------------------------


@pytest.mark.parametrize(
    "column", ["tx", "tz", "fap3", "fap19", "fap31", "fap48", "fap49", "fap50"]
)
def test_pixel_motion_of_eq_8_matches_finite_differences(
    gl_checked, model, small_scene, small_renderer, column
):
    """The image motion that eq. (9) assumes, ``-(f/z)(t_x + X_n t_z)`` per unit of a
    parameter, is the derivative of the projection (2) of the visible surface point (6),
    up to the forward difference's own error."""
    layout, camera = model.layout, small_scene.camera
    rng = np.random.default_rng(11)
    p = random_params(layout, rng, fap=0.1, translation=3.0)
    k = layout.index(column)
    vertices, J = vertex_jacobian(small_scene, p, np.ones(len(layout), bool))
    frame = small_renderer.render(vertices)
    rows, cols = np.nonzero(frame.silhouette)
    corners = small_renderer.triangles[frame.triangle[rows, cols]]  # (n, 3)
    lam = frame.barycentric[rows, cols].astype(np.float64)  # (n, 3)
    x = np.einsum("nc,ncd->nd", lam, vertices[corners])
    T = np.einsum("nc,ncd->nd", lam, J[corners, :, k])  # (n, 3): dx/da_k of eq. (7)
    z = x[:, 2]
    Xn, Yn = camera.normalised(np.stack([cols, rows], axis=1).astype(float)).T
    delta = 1e-2 if k < len(TRANSLATIONS) else 1e-4
    predicted = np.stack(
        [
            -(camera.fx / z) * (T[:, 0] + Xn * T[:, 2]) * delta,
            -(camera.fy / z) * (T[:, 1] + Yn * T[:, 2]) * delta,
        ],
        axis=1,
    )
    step = np.zeros(len(layout))
    step[k] = delta
    moved = small_scene.vertices(p + step)
    x_moved = np.einsum("nc,ncd->nd", lam, moved[corners])
    actual = camera.project(x_moved) - camera.project(x)
    motion = np.linalg.norm(actual, axis=1)
    assert motion.max() > 0, column
    error = np.linalg.norm(predicted - actual, axis=1)
    # within 2 % of the motion: everywhere relative to the largest, and pixel by pixel
    # where a pixel moves by at least a tenth of it
    assert error.max() <= 0.02 * motion.max(), (column, error.max() / motion.max())
    strong = motion >= 0.1 * motion.max()
    assert strong.sum() >= 20, column
    assert np.all(error[strong] <= 0.02 * motion[strong]), column


# --- 3: the linear system of eq. (9) ------------------------------------------------------


@pytest.fixture(scope="module")
def neutral_system_parts(gl, model, small_scene, small_renderer):
    p = model.layout.zeros()
    vertices, J = vertex_jacobian(small_scene, p, np.ones(len(model.layout), bool))
    frame = small_renderer.render(vertices)
    return p, frame, synthetic_luma(frame), J


def _system(parts, real, small_scene, small_renderer, patches):
    _, frame, synthetic, J = parts
    return build_system(
        frame, synthetic, real, small_scene.camera, small_renderer.triangles, patches, J
    )


def test_motion_rows_gather_the_shown_vertices_rows_as_the_formula_does(
    gl_checked, model, small_scene, small_renderer, neutral_system_parts
):
    """The rows of eq. (9), from the Jacobian's rows of the vertices the pixels show alone
    (renumbered), are the formula's over the whole Jacobian; from a VertexJacobian they
    are the whole array's to the bit."""
    from fapcodec.analysis.system import _MotionRows

    p, frame, _, J = neutral_system_parts
    camera = small_scene.camera
    rng = np.random.default_rng(4)
    gx, gy = (rng.normal(0, 5, frame.depth.shape).astype(np.float32) for _ in range(2))
    rows, cols = np.nonzero(frame.silhouette)
    points = (frame.triangle[rows, cols], frame.barycentric[rows, cols], frame.depth[rows, cols])
    triangles = small_renderer.triangles
    A = _MotionRows(camera, triangles, J)(gx, gy, points, rows, cols)
    # eq. (9): per pixel, the bracket per axis of t, through the corners' Jacobians
    z = points[2].astype(np.float64)
    Ix, Iy = gx[rows, cols], gy[rows, cols]
    Xn, Yn = (cols - camera.X0) / camera.fx, (rows - camera.Y0) / camera.fy
    g = np.stack(
        [Ix * camera.fx / z, Iy * camera.fy / z, (Ix * camera.fx * Xn + Iy * camera.fy * Yn) / z], 1
    )
    corners = triangles[points[0]]
    expected = np.einsum("nc,na,ncap->np", points[1].astype(np.float64), g, J[corners])
    assert len(rows) > 1000 and np.abs(expected).max() > 0
    np.testing.assert_allclose(A, expected, rtol=1e-9, atol=1e-9 * np.abs(expected).max())
    _, on_demand = vertex_jacobian(small_scene, p, np.ones(len(model.layout), bool), on_demand=True)
    assert np.array_equal(_MotionRows(camera, triangles, on_demand)(gx, gy, points, rows, cols), A)


def test_system_right_side_is_zero_at_the_truth(
    gl_checked, model, small_scene, small_renderer, patches, neutral_system_parts
):
    _, frame, synthetic, _ = neutral_system_parts
    system = _system(neutral_system_parts, synthetic.copy(), small_scene, small_renderer, patches)
    n = len(system.b)
    assert n > 1000
    assert system.A.shape == (n, len(model.layout))
    assert np.all(system.b == 0.0)
    assert np.all(frame.silhouette[system.rows, system.cols])
    assert np.isfinite(system.A).all()


# one linearised step, not the iterated estimate: the single-parameter solve lands near
# the truth, within what the first-order model of eq. (9) leaves
@pytest.mark.parametrize(
    ("column", "change"),
    [("tx", 0.5), ("ty", 0.5), ("tz", 2.0), ("fap48", 0.01), ("fap49", 0.01), ("fap50", 0.01)],
)
def test_system_solve_recovers_a_small_global_change(
    gl_checked,
    model,
    small_scene,
    small_renderer,
    patches,
    neutral_system_parts,
    real_frame,
    column,
    change,
):
    layout = model.layout
    p = neutral_system_parts[0]
    k = layout.index(column)
    real = real_frame(p + params_with(layout, **{column: change}))
    system = _system(neutral_system_parts, real, small_scene, small_renderer, patches)
    assert np.abs(system.b).max() > 0
    (lstsq,), *_ = np.linalg.lstsq(system.A[:, [k]], system.b, rcond=None)
    active = np.zeros(len(layout), bool)
    active[k] = True
    negligible_prior = np.full(len(layout), 1e-12)  # the observable part is then plain LS
    update = damped_solve(system, np.ones(len(system.b)), active, negligible_prior, 0.0)
    assert update[k] == pytest.approx(lstsq, rel=1e-6)
    assert not update[~active].any()
    assert lstsq == pytest.approx(change, rel=0.2), (column, lstsq)


# --- 4: which pixels are trusted ----------------------------------------------------------


def test_control_patches_are_apart_where_their_corners_share_no_control_point(model, patches):
    corners = model.triangles[model.basis.patch]
    rng = np.random.default_rng(3)
    ta, tb = rng.integers(0, len(corners), (2, 20000))
    # neighbours along the surface as well as random pairs: both answers are common
    tb[::2] = np.minimum(ta[::2] + 1, len(corners) - 1)
    shared = (corners[ta][:, :, None] == corners[tb][:, None, :]).any(axis=(1, 2))
    assert shared.any() and not shared.all()
    assert np.array_equal(patches.apart(ta, tb), ~shared)


def test_usable_pixels_leave_out_background_silhouette_band_and_eyeball_rim(
    gl_checked, model, scene, renderer, patches
):
    frame = renderer.render(scene.vertices(model.layout.zeros()))  # CIF, eyes open
    mask = usable_pixels(frame, patches)
    background = ~frame.silhouette
    assert not (mask & background).any()
    # nothing within EDGE_MARGIN pixels (chessboard distance) of the background
    reach = 2 * EDGE_MARGIN + 1
    band = cv2.dilate(background.astype(np.uint8), np.ones((reach, reach), np.uint8)) > 0
    assert not (mask & band).any()
    obj = np.where(frame.silhouette, model.rendered_object[np.maximum(frame.triangle, 0)], -1)
    names = model.object_names
    skin = obj == names.index("skin")
    eyeball = np.isin(obj, [names.index("eyeball_l"), names.index("eyeball_r")])
    cross = np.array([[0, 1, 0], [1, 1, 1], [0, 1, 0]], np.uint8)
    next_to_skin = cv2.dilate(skin.astype(np.uint8), cross) > 0
    rim = eyeball & next_to_skin
    assert rim.sum() >= 20  # the eyes are open: each eyeball shows, bordered by its lids
    assert not (mask & rim).any()
    # only the band along the silhouette and the occlusion edges is left out of the skin
    kept = (mask & skin).sum() / skin.sum()
    assert kept > 0.85, kept


# --- 10: the pyramid ----------------------------------------------------------------------


def test_auto_levels():
    assert auto_levels(352, 288) == 3
    assert auto_levels(176, 144) == 2
    assert auto_levels(88, 72) == 1
    assert auto_levels(351, 288) == 1  # an odd size cannot halve exactly


def test_level_camera_halves_the_focal_length_and_keeps_pixel_centres():
    camera = Camera.for_size(352, 288)
    for level in (1, 2):
        c = level_camera(camera, level)
        s = 0.5**level
        assert (c.width, c.height) == (352 >> level, 288 >> level)
        assert c.fx == pytest.approx(camera.fx * s) and c.fy == pytest.approx(camera.fy * s)
        centre = np.array([c.X0, c.Y0])
        np.testing.assert_allclose(centre, (np.array([camera.X0, camera.Y0]) + 0.5) * s - 0.5)
        # a point lands where the finer level's pixel grid, averaged 2x2, puts it
        rng = np.random.default_rng(level)
        points = np.column_stack([rng.uniform(-100, 100, (50, 2)), rng.uniform(800, 1200, 50)])
        np.testing.assert_allclose(c.project(points), (camera.project(points) + 0.5) * s - 0.5)
    assert level_camera(camera, 0) == camera


def test_pyramid_levels_halve():
    image = np.random.default_rng(0).uniform(16, 235, (144, 176))
    levels = pyramid(image, 3)
    assert [lv.shape for lv in levels] == [(144, 176), (72, 88), (36, 44)]
    assert all(lv.dtype == np.float32 for lv in levels)
    np.testing.assert_array_equal(levels[0], image.astype(np.float32))
    flat = pyramid(np.full((144, 176), 100.0), 3)
    for lv in flat:
        np.testing.assert_allclose(lv, 100.0, atol=1e-3)  # averaging keeps a flat image


# --- 5-7: recovery of known parameters ----------------------------------------------------


def errors(layout, estimate, truth):
    return {c: float(e) for c, e in zip(layout.columns, estimate - truth, strict=True)}


@pytest.mark.slow
@pytest.mark.parametrize("seed", [1, 2, 3])
def test_recovers_a_small_pose_change(gl_checked, model, tracker, real_frame, seed):
    """A random small change of the pose is recovered: translations within 0.1 mm, the
    head rotations within 0.002, every other FAP (left at 0) within 0.02."""
    layout = model.layout
    rng = np.random.default_rng(seed)
    truth = layout.zeros()
    truth[:2] = rng.uniform(-2, 2, 2)
    truth[2] = rng.uniform(-5, 5)
    for fap in HEAD_ROTATION_FAPS:
        truth[layout.fap_index(fap)] = rng.uniform(-0.05, 0.05)
    found, report = tracker.estimate(real_frame(truth), AnalysisState(layout.zeros()))
    estimate = found.params
    err = errors(layout, estimate, truth)
    for column, e in err.items():
        if column in ("tx", "ty", "tz"):
            assert abs(e) < 0.1, (column, e)
        elif column in ("fap48", "fap49", "fap50"):
            assert abs(e) < 0.002, (column, e)
        else:
            assert abs(e) < 0.02, (column, e)
    assert len(report.iterations) == tracker.levels == 2
    assert report.residual < 1.0  # luma levels: the estimate explains the frame


# fmt: off
SINGLE_FAPS = {
    # FAP: xfail reason, or None where 0.1 of it is recovered alone
    3: None,
    19: None,
    20: None,
    31: None,
    32: None,
    35: None,
    36: None,
    37: None,
    38: None,
    41: None,
    42: None,  # estimated a little low: near the observability threshold at 4 samples a pixel
    48: None,
    49: None,
    50: None,
    61: None,
    62: None,
    63: None,
    64: None,
    6: "mouth ambiguity: the lip-corner stretch is nearly unobserved",
    7: "mouth ambiguity: the lip-corner stretch is nearly unobserved",
    53: None,
    54: None,
}
# fmt: on


@pytest.mark.parametrize(
    "fap",
    [
        pytest.param(f, marks=pytest.mark.xfail(strict=True, reason=r)) if r else f
        for f, r in SINGLE_FAPS.items()
    ],
)
@pytest.mark.slow
def test_recovers_a_single_fap(gl_checked, model, small_scene, real_frame, fap):
    layout = model.layout
    truth = params_with(layout, **{f"fap{fap}": 0.1})
    # a closing lid at this size moves few pixels a step, so it needs more than the
    # default 4 steps a level
    tracker = FrameEstimator(small_scene, AnalysisSettings(max_iterations=8))
    estimate = tracker.estimate(real_frame(truth), AnalysisState(layout.zeros()))[0].params
    err = errors(layout, estimate, truth)
    assert abs(err[f"fap{fap}"]) < 0.02, (fap, estimate[layout.fap_index(fap)])
    # the head moves little along with a single FAP
    for column in ("tx", "ty", "tz"):
        assert abs(err[column]) < 0.2, (column, err[column])
    for column in ("fap48", "fap49", "fap50"):
        assert abs(err[column]) < 0.005, (column, err[column])


def test_the_estimates_render_is_kept_for_the_mouths_watch(
    gl_checked, model, small_scene, small_renderer, real_frame
):
    """With the light from the quantiles, a frame's last render is at its estimate: the
    estimator keeps it (what the encoder's mouth watch takes instead of drawing the
    frame again), and its geometry is a plain render's at the estimate."""
    layout = model.layout
    truth = params_with(layout, fap3=0.2, fap19=0.1)
    settings = AnalysisSettings(light_fit="quantiles", max_iterations=2)
    estimator = FrameEstimator(small_scene, settings)
    estimate = estimator.estimate(real_frame(truth), AnalysisState(layout.zeros()))[0]
    kept = estimator.kept_render(estimate.params)
    assert kept is not None
    plain = small_renderer.render(small_scene.vertices(estimate.params), colour=False)
    for name in ("triangle", "barycentric", "depth"):
        assert np.array_equal(getattr(kept, name), getattr(plain, name)), name
    assert estimator.kept_render(estimate.params + 0.01) is None


@pytest.mark.slow
def test_the_eyes_turn_together_with_a_gaze_spread(gl_checked, model, small_scene, real_frame):
    """One eyeball turned alone by 0.1 of its range: on its own each eye is recovered as
    it is; with a gaze spread the two turn alike, and a gaze (both eyes turned alike) is
    still recovered."""
    layout = model.layout
    truth = params_with(layout, fap23=0.1)
    left, right = layout.fap_index(23), layout.fap_index(24)
    apart = FrameEstimator(small_scene, AnalysisSettings(max_iterations=8))
    estimate = apart.estimate(real_frame(truth), AnalysisState(layout.zeros()))[0].params
    assert estimate[left] == pytest.approx(0.1, abs=0.02)
    assert abs(estimate[right]) < 0.02
    # the render is exact, so its pixels say far more than a real face's: a tighter pull
    together = FrameEstimator(small_scene, AnalysisSettings(max_iterations=8, gaze_spread=0.005))
    estimate = together.estimate(real_frame(truth), AnalysisState(layout.zeros()))[0].params
    assert abs(estimate[left] - estimate[right]) < 0.02
    gaze = params_with(layout, fap23=0.1, fap24=0.1)
    estimate = together.estimate(real_frame(gaze), AnalysisState(layout.zeros()))[0].params
    assert estimate[[left, right]] == pytest.approx([0.1, 0.1], abs=0.03)


@pytest.fixture(scope="module")
def several_faps(gl, model, tracker, real_frame):
    layout = model.layout
    truth = params_with(
        layout,
        tx=1.0,
        **{f"fap{f}": 0.1 for f in range(31, 37)},
        fap19=0.2,
        fap20=0.2,
        fap48=0.03,
        fap49=0.03,
        fap50=0.03,
    )
    estimate = tracker.estimate(real_frame(truth), AnalysisState(layout.zeros()))[0].params
    return errors(layout, estimate, truth)


@pytest.mark.slow
def test_recovers_several_faps_together(gl_checked, several_faps):
    """Brows, head rotations and a translation change together and are each recovered."""
    err = several_faps
    for fap in range(31, 37):
        assert abs(err[f"fap{fap}"]) < 0.03, (fap, err[f"fap{fap}"])
    for fap in HEAD_ROTATION_FAPS:
        assert abs(err[f"fap{fap}"]) < 0.003, (fap, err[f"fap{fap}"])
    assert abs(err["tx"]) < 0.1, err["tx"]


@pytest.mark.parametrize(
    "fap",
    [
        19,
        20,
    ],
)
def test_recovers_eyelids_among_several_faps(gl_checked, several_faps, fap):
    assert abs(several_faps[f"fap{fap}"]) < 0.03, several_faps[f"fap{fap}"]


def _pose_errors(layout, tracker, real_frame, truth):
    estimate = tracker.estimate(real_frame(truth), AnalysisState(layout.zeros()))[0].params
    err = errors(layout, estimate, truth)
    rotation = max(abs(err[f"fap{f}"]) for f in HEAD_ROTATION_FAPS)
    translation = max(abs(err[c]) for c in ("tx", "ty", "tz"))
    return rotation, translation


@pytest.mark.slow
def test_hierarchy_converges_from_a_pose_offset(gl_checked, model, tracker, real_frame):
    """Yaw 0.25 (4.3 degrees), pitch -0.2, ty 4 mm: recovered within 0.005 rad and 0.2 mm
    (an offset this small converges without the hierarchy as well)."""
    truth = params_with(model.layout, fap49=0.25, fap48=-0.2, ty=4.0)
    rotation, translation = _pose_errors(model.layout, tracker, real_frame, truth)
    assert rotation < 0.005 and translation < 0.2, (rotation, translation)


@pytest.mark.slow
def test_a_pose_beyond_the_ranges_is_recovered_within_the_reach(
    gl_checked, model, tracker, real_frame
):
    """Roll 1.4 (24 degrees) and 260 mm towards the camera, beyond the ranges (17 degrees,
    200 mm) that once bounded the estimate: from roll 1.3 and 250 mm, recovered within
    0.005 and 0.2 mm."""
    layout = model.layout
    truth = params_with(layout, fap50=1.4, tz=260.0)
    start = params_with(layout, fap50=1.3, tz=250.0)
    estimate = tracker.estimate(real_frame(truth), AnalysisState(start))[0].params
    err = errors(layout, estimate, truth)
    assert abs(err["fap50"]) < 0.005 and abs(err["tz"]) < 0.2, err


@pytest.mark.slow
def test_hierarchy_matters_for_a_larger_pose_offset(gl_checked, model, small_scene, real_frame):
    """Yaw 0.8 (14 degrees), pitch -0.4, 8 mm up and sideways. With the default two levels
    the coarse one takes the offset and the finest needs few steps. The finest level alone
    gets there too, as a level keeps stepping while the fit still improves, but with more
    steps at full size. Without the illumination unknowns, so that the hierarchy is what
    is compared."""
    layout = model.layout
    truth = params_with(layout, fap49=0.8, fap48=-0.4, ty=8.0, tx=8.0)
    real = real_frame(truth)
    steps = {}
    for levels in (None, 1):
        tracker = FrameEstimator(small_scene, AnalysisSettings(levels=levels, illumination=False))
        found, report = tracker.estimate(real, AnalysisState(layout.zeros()))
        estimate = found.params
        err = errors(layout, estimate, truth)
        rotation = max(abs(err[f"fap{f}"]) for f in HEAD_ROTATION_FAPS)
        translation = max(abs(err[c]) for c in ("tx", "ty", "tz"))
        assert rotation < 0.005 and translation < 0.2, (levels, rotation, translation)
        steps[levels] = report.iterations[-1]  # on the finest level
    assert steps[1] >= 2 * steps[None], steps


@pytest.mark.slow
def test_hidden_eyeballs_stay_put(gl_checked, model, tracker, real_frame):
    """Closed lids hide the eyeballs: their FAPs have (almost) empty columns and the prior
    keeps them at the start while the head turns."""
    layout = model.layout
    start = params_with(layout, fap19=1.0, fap20=1.0)
    truth = start + params_with(layout, fap49=0.03)
    estimate = tracker.estimate(real_frame(truth), AnalysisState(start))[0].params
    for fap in (23, 24, 25, 26):
        assert abs(estimate[layout.fap_index(fap)]) < 0.01, fap
    assert abs(estimate[layout.fap_index(49)] - 0.03) < 0.002


@pytest.mark.slow
@pytest.mark.parametrize("gaze_spread", [None, 0.05])
def test_eyeballs_the_closing_lids_hide_stay_where_the_frame_started(
    gl_checked, model, scene, renderer, gaze_spread
):
    """The Table 1 pair closes the lids to 0.9 and 0.7 within one frame: the eyeballs still
    show in the early steps, where the lids' mismatch pushes them, and once hidden nothing
    pulls them back; what the finest level
    does not show at the estimate therefore keeps its start value. The eyes' gaze prior
    shows no eyeball: with it too they keep theirs."""
    layout = model.layout
    truth = table1(layout)
    real = synthetic_luma(renderer.render(scene.vertices(truth[1])))
    estimator = FrameEstimator(scene, AnalysisSettings(gaze_spread=gaze_spread))
    estimate = estimator.estimate(real, AnalysisState(truth[0]))[0].params
    for fap in (23, 24, 25, 26):
        assert estimate[layout.fap_index(fap)] == truth[1, layout.fap_index(fap)], fap
    for fap in (19, 20):
        i = layout.fap_index(fap)
        assert abs(estimate[i] - truth[1, i]) < 0.005, fap


# --- 8-9: settings and the sequence loop --------------------------------------------------


@pytest.mark.slow
def test_global_only_changes_only_pose(gl_checked, model, small_scene, real_frame):
    layout = model.layout
    start = params_with(layout, fap3=0.1, fap19=0.3, fap31=-0.2)
    truth = start + params_with(layout, tx=1.0, fap49=0.04, fap31=0.1, fap3=0.05)
    global_tracker = FrameEstimator(small_scene, AnalysisSettings(global_only=True))
    estimate = global_tracker.estimate(real_frame(truth), AnalysisState(start))[0].params
    is_global = np.isin(layout.columns, GLOBAL_COLUMNS)
    np.testing.assert_array_equal(estimate[~is_global], start[~is_global])
    assert not np.array_equal(estimate[is_global], start[is_global])
    assert abs(estimate[layout.index("tx")] - 1.0) < 0.5  # the pose still moves towards it


@pytest.mark.slow
def test_track_runs_every_frame_from_the_previous_estimate(
    gl_checked, model, small_scene, real_frame
):
    layout = model.layout
    truths = [params_with(layout, tx=0.5 * k, fap49=0.01 * k) for k in range(3)]
    frames = [real_frame(t) for t in truths]
    tracker = FrameEstimator(small_scene, AnalysisSettings(max_iterations=4))
    starts = []
    estimate = tracker.estimate

    def spy(real, start, landmarks=None):
        starts.append(np.array(start.params))
        return estimate(real, start, landmarks)

    tracker.estimate = spy
    calls = []
    initial = params_with(layout, ty=0.3)
    values, reports = track(tracker, iter(frames), initial, progress=calls.append)
    assert values.shape == (3, len(layout))
    assert len(reports) == 3 and all(len(r.iterations) == 2 for r in reports)
    assert calls == [1, 1, 1]
    np.testing.assert_array_equal(starts[0], initial)
    np.testing.assert_array_equal(starts[1], values[0])
    np.testing.assert_array_equal(starts[2], values[1])
    assert np.abs(values[:, 0] - [0.0, 0.5, 1.0]).max() < 0.1


@pytest.mark.slow
def test_a_nearly_closed_mouth_shows_an_upper_lip_left_too_low(gl_checked, model, scene, renderer):
    """The talking head's frame 24: the mouth nearly closed (the inner lips 1.8 mm apart,
    under a pixel). Started with the upper inner lip a fifth of its range too low, the
    pixels along the slit, the only ones that show it is open, bring it back; they must
    not be left out as an occlusion edge."""
    layout = model.layout
    truth = talking(layout, 25, 12.5)[24]
    start = truth + params_with(layout, fap4=0.2, fap8=0.1, fap9=0.23, fap11=-0.11)
    real = synthetic_luma(renderer.render(scene.vertices(truth)))
    estimate = FrameEstimator(scene).estimate(real, AnalysisState(start))[0].params
    for fap in (4, 8, 9, 11):
        i = layout.fap_index(fap)
        assert abs(estimate[i] - truth[i]) < 0.08, (fap, estimate[i] - truth[i])


@pytest.mark.slow
def test_a_slightly_open_mouth_is_fitted_beyond_the_two_layer_rows(
    gl_checked, model, scene, renderer
):
    """The talking head's frame 17, from frame 16's truth: the mouth slightly open, the
    lower teeth a thin strip under the cavity. Where teeth, cavity and lip meet in one
    smoothing kernel the two-layer rows' first-order model is off by a few levels, and
    near the estimate the steps they set make the fit worse; the closing steps on the
    plain rows get past that."""
    script = talking(model.layout, 18, 12.5)
    real = synthetic_luma(renderer.render(scene.vertices(script[17])))
    estimate = FrameEstimator(scene).estimate(real, AnalysisState(script[16]))[0].params
    assert psnr(real, synthetic_luma(renderer.render(scene.vertices(estimate)))) > 62.0


def test_two_layer_rows_follow_the_mouths_edge(gl_checked, model, scene, renderer, patches):
    """At the Table 1 pair's open mouth nearly all of an inner-lip FAP's picture change
    lies along the mouth's opening (benchmarks.edges); there the rows built from the
    render of what the lips hide explain most of it, against central differences of real
    renders."""
    layout = model.layout
    tracker = FrameEstimator(scene)
    params = table1(layout)[1]
    active = np.zeros(len(layout), bool)
    faps = (3, 12)
    for fap in faps:
        active[layout.fap_index(fap)] = True
    vertices, J = vertex_jacobian(scene, params, active, compact=True)
    frame = renderer.render(vertices)
    layers = tracker.synthetic.layers(renderer, vertices)
    shown = layers.behind.triangle[layers.behind.triangle >= 0]
    assert len(shown) and not np.any(tracker.synthetic.outer_triangles[shown])  # the lips are gone
    synthetic = synthetic_luma(frame)
    args = (frame, synthetic, synthetic, scene.camera, renderer.triangles, patches, J)
    without, with_layers = build_system(*args), build_system(*args, layers=layers)
    used = np.zeros(frame.triangle.shape, bool)
    used[without.rows, without.cols] = True
    edge = ~used[with_layers.rows, with_layers.cols]
    assert edge.sum() > 100  # pixels along the mouth's opening
    rows, cols = with_layers.rows[edge], with_layers.cols[edge]
    smooth = lambda p: smoothed(synthetic_luma(renderer.render(scene.vertices(p))))  # noqa: E731
    step = 0.05
    for k, fap in enumerate(faps):
        delta = np.zeros(len(layout))
        delta[layout.fap_index(fap)] = step
        change = ((smooth(params + delta) - smooth(params - delta)) / (2 * step))[rows, cols]
        row = with_layers.A[edge, k]
        explained = 1.0 - np.sum((change - row) ** 2) / np.sum(change**2)
        assert explained > 0.5, (fap, explained)


# --- the light from the grey levels' distribution (fapcodec.analysis.light) ------------------


def _texture(seed: int = 3) -> np.ndarray:
    """A smooth grey picture with detail at a few pixels' scale, as a face's."""
    noise = np.random.default_rng(seed).normal(size=(144, 176)).astype(np.float32)
    return np.clip(128.0 + 400.0 * cv2.GaussianBlur(noise, (0, 0), 2.0), 16, 235)


def test_quantile_light_is_not_biased_by_a_misfit():
    """Real = the synthetic picture moved by a few pixels, 10 % brighter and 4 levels up:
    the quantiles find that light, where the least-squares slope, which a misfit
    decorrelates, falls far below it."""
    from fapcodec.analysis.light import matched_light

    synthetic = _texture()
    real = np.roll(synthetic, (3, 4), axis=(0, 1)) * 1.1 + 4.0
    gain, offset = matched_light(real, synthetic)
    assert gain == pytest.approx(0.1, abs=0.01)
    assert offset == pytest.approx(4.0, abs=1.0)
    slope = np.polyfit(synthetic.ravel(), real.ravel(), 1)[0]
    assert slope < 0.8


def test_quantile_light_of_a_head_moved_over_its_background():
    """A textured head (a disc a third of the picture wide) moved by 8 pixels over a
    background of other grey levels, which it uncovers on one side and covers on the
    other, under a light 10 % brighter and 4 levels up: the grey levels' distribution
    changes a little, the light found by no more."""
    from fapcodec.analysis.light import matched_light

    background, face = 0.6 * _texture(5) + 30.0, _texture(3)
    rows, columns = np.mgrid[:144, :176]

    def head_at(x):
        picture = background.copy()
        inside = (columns - x) ** 2 + (rows - 72) ** 2 < 30**2
        picture[inside] = face[inside]
        return picture

    gain, offset = matched_light(head_at(96) * 1.1 + 4.0, head_at(88))
    assert gain == pytest.approx(0.1, abs=0.02)
    assert offset == pytest.approx(4.0, abs=2.0)


def test_quantiles_of_grey_levels_are_numpys():
    """The histogram's quantiles are np.quantile's, to the bit, on 8-bit grey levels of
    any count (ties, a single pixel, a frame's size), and values that are not grey levels
    (fractions, negatives, above 255) go to np.quantile itself."""
    from fapcodec.analysis.light import QUANTILES, quantiles

    rng = np.random.default_rng(7)
    for size in (1, 2, 5, 144 * 176):
        for values in (
            rng.integers(0, 256, size),
            np.rint(np.clip(rng.normal(100.0, 3.0, size), 0, 255)),  # many ties
            np.full(size, 255.0),
        ):
            for grey in (values.astype(np.float32), values.astype(np.uint8)):
                found = quantiles(grey, QUANTILES)
                expected = np.quantile(grey.astype(np.float64), QUANTILES)
                assert found.dtype == np.float64 and np.array_equal(found, expected)
    for other in (np.arange(10.0) + 0.5, np.arange(-5.0, 5.0), np.arange(250.0, 260.0)):
        assert np.array_equal(quantiles(other, QUANTILES), np.quantile(other, QUANTILES))
    with pytest.raises(IndexError):  # as np.quantile: an empty picture has no quantiles
        quantiles(np.zeros(0, np.float32), QUANTILES)


def test_quantile_light_of_a_flat_picture_is_an_offset():
    from fapcodec.analysis.light import matched_light

    assert matched_light(np.full((8, 8), 130.0), np.full((8, 8), 120.0)) == (0.0, 10.0)
