"""The coarse-to-fine analysis-by-synthesis loop (section 4).

For each frame: starting from the previous estimate, render the model, set up eq. (9)
between the real frame and the synthetic one, solve for the parameter change, move the
model and render again, until the change is negligible. On the coarsest level the
global motion (head rotation about the neck pivot and translation) is estimated first,
then all parameters; the finer levels refine all parameters. Because every step compares
with a fresh rendering of the current estimate, errors do not accumulate between frames.

Illumination: real lighting changes (a cloud, automatic exposure) would be read as motion.
The synthetic luma is compensated by a gain and an offset over the face, estimated with
the motion as two more unknowns of eq. (9): ``I_real = (1 + g) I_synth + o`` linearises
to two more columns, ``I_synth`` and 1, on the right of the system (the simplest of the
models of Eisert & Girod's illumination-compensated motion estimation). They carry over
from frame to frame, as lighting does.
"""

from __future__ import annotations

import contextlib
import dataclasses
import time
from collections import defaultdict
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field

import numpy as np

from fapcodec.analysis.jacobian import vertex_jacobian
from fapcodec.analysis.pyramid import auto_levels, level_camera, pyramid
from fapcodec.analysis.reacquire import Reacquirer
from fapcodec.analysis.solve import LUMA_NOISE, ObservableSolver, huber_weights, prior_weights
from fapcodec.analysis.system import GRADIENT_SMOOTHING, Layers, build_system, smoothed
from fapcodec.params import HEAD_ROTATION_FAPS, TRANSLATIONS
from fapcodec.render.appearance import Photo
from fapcodec.render.renderer import RenderedFrame, Renderer
from fapcodec.scene import Scene
from fapcodec.video.colour import rgb_to_luma

# An update below these is converged: 0.001 mm, 0.001 % of a FAP's range.
TRANSLATION_TOLERANCE = 1e-3
FAP_TOLERANCE = 1e-5
MU_START = 1e-3  # Levenberg-Marquardt damping, relative to the information
MU_GIVE_UP = 1e3  # no step helps any more: keep the best estimate
MIN_PIXELS_PER_PARAMETER = 4
# a level whose last step still lowered the mean squared difference by more than this part
# (a large change between two frames) gets more steps, up to this many times the setting
FAR_FROM_CONVERGED, EXTRA_ITERATIONS = 0.01, 3
# per-step prior spreads of the illumination unknowns: relative gain, offset in levels
PRIOR_GAIN, PRIOR_OFFSET = 0.05, 5.0
ANCHOR_GAIN, ANCHOR_OFFSET = 0.2, 20.0  # and spreads of their absolute values
GAIN_LIMIT, OFFSET_LIMIT = 0.5, 60.0
# divergence guard: a frame whose residual exceeds this many times the running median of
# the previous frames' (and the floor, in luma levels) is not trusted; the estimate holds
DIVERGENCE_FACTOR, DIVERGENCE_FLOOR, DIVERGENCE_HISTORY = 3.0, 6.0, 25
# ... unless the estimate explains the change: fast motion leaves a large residual, but far
# less than the previous estimate does; an occluder or a cut is not explained by motion
EXPLAINED_BY_MOTION = 0.8
MAX_HELD = 3  # frames in a row
# re-acquisition: the estimate from the head placed on the detected face replaces the
# tracked one only where its residual is below this part of it (suzie_qcif: 0.72 where the
# track was lost; 0.99 for a false pair of eyes 83 pixels apart instead of 58)
REACQUIRED_RESIDUAL = 0.9
FRAME_0_LIGHT = (0.0, 0.0)  # gain - 1 and offset: the light of the picture the head shows
# the head model's outer surface; the other objects (eyeballs, teeth, mouth cavity) show
# through its openings (see fapcodec.analysis.system.Layers). The mouth's edges get the
# two-layer rows; the eyes' stay left out (with them, the pitch of an eyeball under the Table
# 1 pair's nearly closed lid runs far off)
OUTER_OBJECTS = ("skin", "neck")
LAYERED_OBJECTS = ("teeth_upper", "teeth_lower", "mouth_cavity")
# the view without the outer surface changes little between a frame's finest steps; it is
# drawn again once a parameter has moved by more than this (range units, mm) since it was.
# From truth, 25 talking frames: drawn every step 64.8 dB mean, 0.42 % FAP error, 0.71
# frames/s; after 0.03: 64.9 dB, 0.41 %, 0.73; after 0.1: 64.7 dB, 0.43 %, 0.78 (35 draws
# against 125); Table 1 0.129 / 0.130 / 0.130 %
LAYERS_REDRAWN_AFTER = 0.1
# a stage starts where the previous one ended, and a level that runs out of steps ends at
# its best state, drawn some steps before: the last few renders are kept (25 talking frames
# from truth and the Table 1 pair: 49 of 654 renders saved, the estimates identical)
RENDERS_KEPT = 4


@dataclass(frozen=True)
class AnalysisSettings:
    levels: int | None = None  # None: halve until the coarsest is about 88 pixels wide
    # per level (and stage), more while a step still gains (FAR_FROM_CONVERGED).
    # `python -m benchmarks.sweep --frames 25 max_iterations=...`, median re-render PSNR:
    # 3 -> 59.3 dB in 17.3 steps a frame, 4 -> 58.8 dB in 18.5, 8 -> 60.7 dB in 30.2
    max_iterations: int = 4
    # a level stops when a step lowers the mean squared difference by less than this part
    stall: float = 1e-3
    global_only: bool = False
    illumination: bool = True  # estimate a gain and offset of the face's luma per frame
    # rms luma difference (levels) the model cannot explain even at the right parameters:
    # a rendering of the model itself leaves about 2, a real face far more
    luma_noise: float = LUMA_NOISE
    gradient_smoothing: float = GRADIENT_SMOOTHING  # pixels (see fapcodec.analysis.system)
    # on the finest level, the rows along the openings' edges from a second render of what
    # the outer surface hides, instead of leaving those pixels out
    layered_edges: bool = True
    # spread of the FAPs' absolute values (range units) that pulls them towards neutral;
    # None: no pull, as for synthetic video, where the model is exact
    expression_anchor: float | None = None
    # spreads (mm, range units) of the head pose's change from the previous frame: a head
    # holds still unless the picture clearly shows it move; None: no pull
    motion_anchor: tuple[float, float] | None = None


# Real video: the generic head with a photo matches a face only roughly (measured on the
# development clips: 6-10 levels rms after the fit); an expression must be clearly seen.
# A real picture's noise wants the smoothing antialiased renders do not need (measured,
# facial PSNR with 0.6 against 0.8 px: suzie 21.7 against 23.1 dB, the others within 0.15).
# The photo shows frame 0's lips on the teeth and cavity too, so the second layer holds
# nothing new (`make bench-real` with it: vtc1nw 25.98 -> 25.81 dB facial, man's payload
# 0.260 -> 0.359 kbit/s at 33.88 -> 33.82 dB, the others within 0.03 dB)
REAL_VIDEO_SETTINGS = AnalysisSettings(
    luma_noise=8.0,
    expression_anchor=0.25,
    motion_anchor=(3.0, 0.02),
    gradient_smoothing=0.8,
    layered_edges=False,
)


@dataclass
class FrameReport:
    iterations: list[int] = field(default_factory=list)  # per level, coarsest first
    residual: float = 0.0  # rms temporal difference on the finest level at the estimate
    # of the illumination compensation (synthetic luma x gain + offset); a held frame keeps
    # the light it started with
    gain: float = 1.0
    offset: float = 0.0
    gave_up: str = ""  # why the estimate was not trusted ("" when it was)
    # started again from the head placed on the detected face (fapcodec.analysis.reacquire)
    reacquired: bool = False
    # False for a real video's frame 0, the intra picture the head was fitted to
    estimated: bool = True


def synthetic_luma(frame: RenderedFrame) -> np.ndarray:
    """Luma exactly as a rendered frame stored in 8-bit video would have it."""
    return luma_of_8bit(frame.colour_uint8())


def luma_of_8bit(colour: np.ndarray) -> np.ndarray:
    return np.rint(rgb_to_luma(colour))


class Tracker:
    """Estimates the parameters of successive frames of one video.

    ``photo`` and ``backdrop`` make the synthetic frames show the person of a real video
    (see ``fapcodec.render.appearance``); without them the model shows its own texture.
    The internal state is the parameter vector followed by the illumination's gain - 1
    and offset.
    """

    def __init__(
        self,
        scene: Scene,
        settings: AnalysisSettings = AnalysisSettings(),
        photo: Photo | None = None,
        backdrop: np.ndarray | None = None,
    ):
        self.scene = scene
        self.settings = settings
        camera = scene.camera
        self.levels = settings.levels or auto_levels(camera.width, camera.height)
        self.cameras = [level_camera(camera, k) for k in range(self.levels)]
        # only the full-size colour is used (see _system): the coarser renderers need no photo
        self.renderers = [Renderer(scene.model, camera, photo=photo, backdrop=backdrop)]
        self.renderers += [Renderer(scene.model, c) for c in self.cameras[1:]]
        layout = scene.layout
        n = self.parameters = len(layout)
        self.global_mask = np.zeros(n + 2, bool)
        self.global_mask[: len(TRANSLATIONS)] = True
        for fap in HEAD_ROTATION_FAPS:
            self.global_mask[layout.fap_index(fap)] = True
        self.global_mask[n:] = settings.illumination
        self.all_mask = self.global_mask.copy()
        if not settings.global_only:
            self.all_mask[:n] = True
        model = scene.model
        self.patch_corners = model.triangles[model.basis.patch]
        self.outer_triangles = _triangles_of(model, OUTER_OBJECTS)
        self.inner_triangles = _triangles_of(model, LAYERED_OBJECTS)
        rendered = model.basis.triangles
        self.outer_vertices = np.unique(rendered[self.outer_triangles])
        # hiding the outer surface's vertices must leave every other object whole
        shared = np.intersect1d(self.outer_vertices, rendered[~self.outer_triangles])
        self.layered = settings.layered_edges and self.outer_triangles.any() and not len(shared)
        self.timings: dict[str, float] = defaultdict(float)
        noise = settings.luma_noise
        light_prior = (noise / np.array([PRIOR_GAIN * 128.0, PRIOR_OFFSET])) ** 2
        self.prior = np.concatenate([prior_weights(len(TRANSLATIONS), n, noise), light_prior])
        # pulls on absolute values: the light towards gain 1 and offset 0, the FAPs towards
        # neutral, the head pose towards where the frame started (self.pose_is_anchored)
        self.anchor = np.zeros(n + 2)
        self.anchor[n:] = (noise / np.array([ANCHOR_GAIN * 128.0, ANCHOR_OFFSET])) ** 2
        self.pose_is_anchored = np.zeros(n + 2, bool)
        if settings.expression_anchor is not None:
            faps = np.ones(n, bool)
            faps[: len(TRANSLATIONS)] = False
            faps &= ~self.global_mask[:n]
            self.anchor[:n][faps] = (noise / settings.expression_anchor) ** 2
        if settings.motion_anchor is not None:
            translation, rotation = settings.motion_anchor
            spread = np.where(np.arange(n) < len(TRANSLATIONS), translation, rotation)
            self.pose_is_anchored[:n] = self.global_mask[:n]
            self.anchor[:n][self.global_mask[:n]] = (noise / spread[self.global_mask[:n]]) ** 2
        self.centre = np.zeros(n + 2)  # of the anchors, set per frame
        self.limits = np.array(
            [s.range for s in TRANSLATIONS]
            + [1.0] * (n - len(TRANSLATIONS))
            + [GAIN_LIMIT, OFFSET_LIMIT]
        )
        self.tolerance = np.where(
            np.arange(n + 2) < len(TRANSLATIONS), TRANSLATION_TOLERANCE, FAP_TOLERANCE
        )
        self.tolerance[n:] = (1e-4, 0.01)
        self.light = np.array(FRAME_0_LIGHT)  # carried from frame to frame
        # what the outer surface hides, and the parameters it was drawn at (see _system)
        self._layers_drawn_at: tuple[Layers, np.ndarray] | None = None
        # the last render: level, parameters, geometry, synthetic luma (see _system)
        # the last renders by level and parameters (see RENDERS_KEPT)
        self._rendered: dict[tuple[int, bytes], tuple[RenderedFrame, np.ndarray]] = {}

    def estimate(self, real_luma: np.ndarray, start: np.ndarray) -> tuple[np.ndarray, FrameReport]:
        """Parameters of the frame ``real_luma``, starting from ``start`` (and from the
        previous frame's illumination)."""
        with self._timed("pyramid"):
            levels = pyramid(real_luma, self.levels)
        initial = np.concatenate([np.asarray(start, dtype=float), self.light])
        self.centre = np.where(self.pose_is_anchored, initial, 0.0)
        state = initial
        report = FrameReport()
        self._layers_drawn_at = None
        for level in reversed(range(self.levels)):
            # the coarsest level finds the global motion first, as in the paper
            coarsest = level == self.levels - 1
            stages = [(self.global_mask, True)] if coarsest else []
            stages.append((self.all_mask, True))
            if level == 0 and self.layered:
                # the two-layer rows carry a large change of the lips (without them Table
                # 1's mean error is 7.8 % of range), but their first-order model errs by
                # more than what is left once the estimate is close, and steps they set
                # then make the fit worse (see docs/ANALYSIS.md); the level ends with
                # steps from the plain rows, judged on all rows
                stages.append((self.all_mask, False))
            steps = 0
            for active, two_layer_steps in stages:
                state, used, cost, shown = self._refine(
                    level, levels[level], state, active, two_layer_steps
                )
                steps += used
                # a coarse level with too few pixels is skipped; the finest one decides
                if np.isnan(cost) and level == 0:
                    report.gave_up = "too little of the head in view"
            report.iterations.append(steps)
            if level == 0:
                report.residual = float(np.sqrt(cost))
                if shown is not None:
                    # what the finest picture does not show at the estimate (an eyeball
                    # under a closed lid) was not measured, only pushed while it still
                    # showed: it stays where the frame started
                    hidden = np.flatnonzero(active)[~shown]
                    state[hidden] = initial[hidden]
        params, self.light = state[: self.parameters], state[self.parameters :]
        report.gain, report.offset = 1.0 + float(self.light[0]), float(self.light[1])
        return params, report

    def residual(self, real_luma: np.ndarray, params: np.ndarray, light: np.ndarray) -> float:
        """The rms temporal difference on the finest level at ``params`` and ``light``
        (gain - 1, offset)."""
        real = pyramid(real_luma, 1)[0]
        state = np.concatenate([np.asarray(params, dtype=float), light])
        b = self._system(0, real, state, self.global_mask).b
        return float(np.sqrt(np.mean(b**2))) if len(b) else np.inf

    def _refine(self, level, real, state, active, two_layer_steps=True):
        """Gauss-Newton steps with Levenberg-Marquardt control on one level: a step that
        raises the mean squared temporal difference is undone and retried, more damped.
        Without ``two_layer_steps`` the two-layer rows' equations take no part in the
        steps; their temporal differences still count in whether a step helped.

        Returns the state, the steps taken, the mean squared difference and which of the
        active parameters the last solved system shows (``ObservableSolver.shown``; None
        when nothing was solved)."""
        tolerance = (self.tolerance * 4.0**level)[active]
        prior = self.prior[active]
        mu, best, best_cost, solver = MU_START, state, np.inf, None
        limit, step = self.settings.max_iterations, 0
        while step < limit:
            step += 1
            candidate = self._system(level, real, state, active)
            cost = float(np.mean(candidate.b**2)) if len(candidate.b) else 0.0
            if len(candidate.b) < MIN_PIXELS_PER_PARAMETER * int(active.sum()):
                shown = solver.shown if solver else None
                return (best if solver else state), step, np.nan, shown  # the head is out of view
            if cost <= best_cost:
                if cost > (1.0 - self.settings.stall) * best_cost:
                    # converged as far as the picture tells
                    return state, step, cost, solver.shown
                if step == limit and cost < (1.0 - FAR_FROM_CONVERGED) * best_cost:
                    limit = min(limit + 1, EXTRA_ITERATIONS * self.settings.max_iterations)
                best, best_cost = state, cost
                weights = huber_weights(candidate)
                if not two_layer_steps:
                    weights[len(weights) - candidate.two_layer :] = 0.0
                with self._timed("solve"):
                    solver = ObservableSolver(
                        candidate.A,
                        candidate.b,
                        weights,
                        prior,
                        self.anchor[active],
                        (state - self.centre)[active],
                    )
                mu = max(mu / 3.0, MU_START)
            else:
                mu = 2.0 * mu + 1.0  # halves the step
                if mu > MU_GIVE_UP:
                    break
            update = solver.step(mu)
            state = best.copy()
            state[active] = np.clip(
                best[active] + update, -self.limits[active], self.limits[active]
            )
            if np.all(np.abs(update) <= tolerance):
                return state, step, best_cost, solver.shown
        return best, step, best_cost, solver.shown

    def _render(self, level: int, vertices: np.ndarray) -> tuple[RenderedFrame, np.ndarray]:
        """The rendered geometry of ``level`` and its synthetic luma."""
        with self._timed("render"):
            # on coarser levels the full-size colour only feeds the synthetic image
            frame = self.renderers[level].render(vertices, colour=level == 0)
            colour = (
                frame.colour_uint8() if level == 0 else self.renderers[0].render_colour(vertices)
            )
        # The synthetic image goes through the same pyramid as the real one, so that at the
        # true parameters the two agree on every level; only the geometry is rendered at
        # the level's own resolution.
        with self._timed("pyramid"):
            return frame, pyramid(luma_of_8bit(colour), level + 1)[level]

    def layers(self, renderer: Renderer, vertices: np.ndarray) -> Layers:
        """What the outer surface hides at ``vertices``, rendered by ``renderer``."""
        behind = renderer.render(vertices, hidden=self.outer_vertices)
        return Layers(behind, synthetic_luma(behind), self.outer_triangles, self.inner_triangles)

    def _system(self, level: int, real, state: np.ndarray, active: np.ndarray):
        n = self.parameters
        params, (gain, offset) = state[:n], state[n:]
        with self._timed("model"):
            # the system gets one column per active parameter
            vertices, jacobian = vertex_jacobian(self.scene, params, active[:n], compact=True)
        key = (level, params.tobytes())
        if key not in self._rendered:
            self._rendered[key] = self._render(level, vertices)
            if len(self._rendered) > RENDERS_KEPT:
                del self._rendered[next(iter(self._rendered))]  # the oldest
        frame, synthetic = self._rendered[key]
        layers = None
        if level == 0 and self.layered:
            drawn = self._layers_drawn_at
            if drawn is None or np.max(np.abs(params - drawn[1])) > LAYERS_REDRAWN_AFTER:
                with self._timed("render"):
                    self._layers_drawn_at = (
                        self.layers(self.renderers[0], vertices),
                        params.copy(),
                    )
            layers = self._layers_drawn_at[0]
        with self._timed("system"):
            system = build_system(
                frame,
                (1.0 + gain) * synthetic + offset,
                real,
                self.cameras[level],
                self.renderers[level].triangles,
                self.patch_corners,
                jacobian,
                self.settings.gradient_smoothing,
                layers,
            )
            if not active[n:].any():
                return system
            # d(I_t)/d(gain) = I_synth and d(I_t)/d(offset) = 1, on the right of eq. (9)
            shown = smoothed(synthetic, self.settings.gradient_smoothing)[system.rows, system.cols]
            light = np.stack([shown, np.ones_like(shown)], axis=1)[:, active[n:]]
            return dataclasses.replace(system, A=np.hstack([system.A, light]))

    @contextlib.contextmanager
    def _timed(self, stage: str):
        """Accumulates wall time per stage in ``self.timings`` (for ``make bench``)."""
        start = time.perf_counter()
        try:
            yield
        finally:
            self.timings[stage] += time.perf_counter() - start


def _triangles_of(model, names: tuple[str, ...]) -> np.ndarray:
    """Which rendered triangles belong to the model's objects of these names."""
    wanted = [k for k, name in enumerate(model.object_names) if name in names]
    return np.isin(model.rendered_object, wanted)


def track(
    tracker: Tracker,
    frames: Iterable[np.ndarray],
    initial: np.ndarray,
    progress: Callable[[int], None] | None = None,
    reacquirer: Reacquirer | None = None,
) -> tuple[np.ndarray, list[FrameReport]]:
    """Estimate every frame from the previous estimate; the first from ``initial``.

    Re-acquisition (with a ``reacquirer``): where the face detector finds the face away
    from the estimate, the frame is estimated again from the head placed on the detected
    face. The second estimate is kept (marked ``reacquired``) where its residual is clearly
    the smaller (REACQUIRED_RESIDUAL) or the first gave up; the divergence guard then
    judges it like any other, and the residual history starts anew from it.

    Divergence guard: a frame whose residual is far above the recent ones (a hand over the
    face, a cut, a head leaving the picture) that the estimated motion does not explain
    either (the previous frame's estimate fits nearly as well) keeps that estimate, and the
    next frame starts from it again; such frames are marked in their report
    (``gave_up``). A large residual that the estimate clearly lowers (fast motion) is kept.
    After ``MAX_HELD`` held frames in a row the estimate is taken again and the residuals
    start anew: the picture has changed for good (the head moved on behind the hand, a
    new shot), and holding on would never catch up.
    """
    values, reports = [], []
    params = np.asarray(initial, dtype=float)
    recent: list[float] = []
    held = 0
    for frame in frames:
        light = tracker.light.copy()
        estimate, report = tracker.estimate(frame, params)
        restart = reacquirer.restart(frame, estimate) if reacquirer else None
        if restart is not None:
            first_light = tracker.light
            # a lost track's light has absorbed the misplaced face (suzie, frames 20-37: at
            # its limits, gain 0.5 and offset +60), so the restart takes frame 0's
            tracker.light = np.array(FRAME_0_LIGHT)
            second, second_report = tracker.estimate(frame, restart)
            if not second_report.gave_up and (
                report.gave_up or second_report.residual < REACQUIRED_RESIDUAL * report.residual
            ):
                estimate, report = second, dataclasses.replace(second_report, reacquired=True)
            else:
                tracker.light = first_light
        usual = float(np.median(recent)) if recent else np.inf
        if held >= MAX_HELD:
            recent, held = [], 0
        elif report.gave_up == "" and report.residual > max(
            DIVERGENCE_FACTOR * usual, DIVERGENCE_FLOOR
        ):
            holding = tracker.residual(frame, params, light)
            if report.residual > EXPLAINED_BY_MOTION * holding:
                report.gave_up = (
                    f"residual {report.residual:.1f} against {usual:.1f} usually and "
                    f"{holding:.1f} holding the previous estimate"
                )
        if report.gave_up:
            tracker.light = light
            report.gain, report.offset = 1.0 + float(light[0]), float(light[1])
            report.reacquired = False  # not kept either
            held += 1
        else:
            held = 0
            params = estimate
            # the residuals of a lost track say nothing about the found one
            recent = [] if report.reacquired else recent
            recent = [*recent, report.residual][-DIVERGENCE_HISTORY:]
        values.append(params)
        reports.append(report)
        if progress:
            progress(1)
    return np.array(values), reports
