"""The coarse-to-fine analysis-by-synthesis estimate of one frame (section 4).

Starting from the previous estimate: render the model, set up eq. (9) between the real
frame and the synthetic one, solve for the parameter change, move the model and render
again, until the change is negligible. On the coarsest pyramid level the global motion
(head rotation about the neck pivot and translation) is estimated first, then all
parameters (with ``landmark_pose`` the frame's landmarks give the pose instead); the finer
levels refine all parameters. Because every step compares with a
fresh rendering of the current estimate, errors do not accumulate between frames.

Illumination: real lighting changes (a cloud, automatic exposure) would be read as motion.
The synthetic luma is compensated by a gain and an offset over the face, estimated with
the motion as two more unknowns of eq. (9): ``I_real = (1 + g) I_synth + o`` linearises
to two more columns, ``I_synth`` and 1, on the right of the system (the simplest of the
models of Eisert & Girod's illumination-compensated motion estimation). The light comes in
with the start of a frame and goes out with its estimate (fapcodec.analysis.state).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

from fapcodec.analysis.jacobian import VertexJacobian, vertex_jacobian
from fapcodec.analysis.landmark_rows import LandmarkTargets, landmark_row_scale, landmark_rows
from fapcodec.analysis.light import matched_light
from fapcodec.analysis.pyramid import auto_levels, pyramid
from fapcodec.analysis.settings import AnalysisSettings
from fapcodec.analysis.solve import ObservableSolver, huber_weights, prior_weights
from fapcodec.analysis.state import AnalysisState, StateLayout
from fapcodec.analysis.synthetic import SyntheticFrames
from fapcodec.analysis.system import ControlPatches, build_system, smoothed
from fapcodec.analysis.timing import StageTimer
from fapcodec.params import HEAD_ROTATION_FAPS, TRANSLATIONS
from fapcodec.render.appearance import Photo
from fapcodec.render.renderer import RenderedFrame
from fapcodec.scene import Scene

# An update below these is converged: 0.001 mm, 0.001 % of a FAP's range.
TRANSLATION_TOLERANCE = 1e-3
FAP_TOLERANCE = 1e-5
GAIN_TOLERANCE, OFFSET_TOLERANCE = 1e-4, 0.01
MU_START = 1e-3  # Levenberg-Marquardt damping, relative to the information
MU_GIVE_UP = 1e3  # no step helps any more: keep the best estimate
MIN_PIXELS_PER_PARAMETER = 4
# a pyramid level whose last step still lowered the mean squared difference by more than
# this part (a large change between two frames) gets more steps, up to this many times the
# setting
FAR_FROM_CONVERGED, EXTRA_ITERATIONS = 0.01, 3
# per-step prior spreads of the illumination unknowns: relative gain, offset in grey levels
PRIOR_GAIN, PRIOR_OFFSET = 0.05, 5.0
ANCHOR_GAIN, ANCHOR_OFFSET = 0.2, 20.0  # and spreads of their absolute values
GAIN_LIMIT, OFFSET_LIMIT = 0.5, 60.0
# The lids' feature points and the FAP that moves each (MPEG-4: 3.1/3.2 the upper lids'
# middles, left/right, 3.3/3.4 the lower ones). With landmarks of the lids, the lids are
# fitted to them and not to the pixels: a blink moves a lid edge by most of the eye's
# height within a frame, beyond what the linearised eq. (9) follows, and a lid opened
# wider shows the eyeball's part frame 0 did not see as the lid that covered it then,
# which mimics a closed eye, so the pixels pull a closing lid open.
LID_FAPS = {"3.1": 19, "3.2": 20, "3.3": 21, "3.4": 22}
# the eyeballs' yaw (left, right) and pitch: MPEG-4 turns both eyes the same way for the
# same value (fapcodec.params), so a gaze is the pair equal
GAZE_PAIRS = ((23, 24), (25, 26))
LID_STEPS = 3  # Gauss-Newton steps of the lids' fit: the lid points move nearly linearly
# ... and of the pose's fit to the landmarks (settings.landmark_pose): a frame's pose
# changes by a few degrees, over which the landmarks move nearly linearly too
POSE_STEPS = 2


@dataclass
class FrameReport:
    iterations: list[int] = field(default_factory=list)  # per pyramid level, coarsest first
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


class FrameEstimator:
    """Estimates the parameters and the light of single frames of one video.

    ``photo`` and ``backdrop`` make the synthetic frames show the person of a real video
    (see ``fapcodec.render.appearance``); without them the model shows its own texture.
    The solver steps a vector in ``self.state_layout``: the parameters, then the light.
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
        if settings.max_levels is not None:
            self.levels = max(1, min(self.levels, settings.max_levels))
        self.timer = StageTimer()
        self.synthetic = SyntheticFrames(
            scene,
            self.levels,
            photo,
            backdrop,
            settings.layered_edges,
            self.timer,
            settings.native_coarse,
        )
        layout = scene.layout
        n = len(layout)
        vec = self.state_layout = StateLayout(n)
        translation = np.arange(n) < len(TRANSLATIONS)
        self.global_mask = np.zeros(len(vec), bool)
        vec.params(self.global_mask)[translation] = True
        for fap in HEAD_ROTATION_FAPS:
            vec.params(self.global_mask)[layout.fap_index(fap)] = True
        # the rows' light is solved for with the head's motion; the quantiles' light is
        # set once the motion is found (self._quantile_light)
        self.light_from_quantiles = settings.illumination and settings.light_fit == "quantiles"
        vec.light(self.global_mask)[:] = settings.illumination and not self.light_from_quantiles
        self.all_mask = self.global_mask.copy()
        if not settings.global_only:
            vec.params(self.all_mask)[:] = True
        self.patches = ControlPatches.of_model(scene.model)
        # the eyeballs' FAPs that turn together, as state indices (settings.gaze_spread)
        self.gaze_pairs = [
            (layout.fap_index(a), layout.fap_index(b))
            for a, b in GAZE_PAIRS
            if f"fap{a}" in layout.columns and f"fap{b}" in layout.columns
        ]
        noise = settings.luma_noise
        light_prior = (noise / np.array([PRIOR_GAIN * 128.0, PRIOR_OFFSET])) ** 2
        self.prior = vec.join(prior_weights(len(TRANSLATIONS), n, noise), light_prior)
        # pulls on absolute values: the light towards gain 1 and offset 0, the FAPs towards
        # neutral, the head pose towards where the frame started (self.pose_is_anchored)
        self.anchor = np.zeros(len(vec))
        vec.light(self.anchor)[:] = (noise / np.array([ANCHOR_GAIN * 128.0, ANCHOR_OFFSET])) ** 2
        self.pose_is_anchored = np.zeros(len(vec), bool)
        is_global = vec.params(self.global_mask)
        if settings.expression_anchor is not None:
            faps = ~translation & ~is_global
            vec.params(self.anchor)[faps] = (noise / settings.expression_anchor) ** 2
        if settings.motion_anchor is not None:
            translation_spread, rotation_spread = settings.motion_anchor
            spread = np.where(translation, translation_spread, rotation_spread)
            vec.params(self.pose_is_anchored)[:] = is_global
            vec.params(self.anchor)[is_global] = (noise / spread[is_global]) ** 2
        self.centre = np.zeros(len(vec))  # of the anchors, set per frame
        self._pixels_blind = None  # the unknowns the pixels' rows leave alone, per frame
        self.reach = vec.join(layout.limits, [GAIN_LIMIT, OFFSET_LIMIT])
        # the head's pose reaches beyond its range (ParameterSpec.reach), but one frame
        # moves it by no more than the range (17 degrees, 100 mm, 200 mm in depth) from
        # where the frame started: a fast nod's flow otherwise finds a minimum far off
        self.frame_reach = vec.join(
            np.where(translation, layout.ranges, 1.0), [GAIN_LIMIT, OFFSET_LIMIT]
        )
        # (2, unknowns): the lower and upper bounds of the frame being estimated
        self.limits = np.stack([-self.reach, self.reach])
        self.tolerance = vec.join(
            np.where(translation, TRANSLATION_TOLERANCE, FAP_TOLERANCE),
            [GAIN_TOLERANCE, OFFSET_TOLERANCE],
        )
        points = scene.model.feature_points
        lids = {n: f for n, f in LID_FAPS.items() if n in points and f in layout.faps}
        self.lid_vertices = np.array([points[n] for n in lids], dtype=int)
        self.lid_mask = np.zeros(len(vec), bool)
        for fap in lids.values():
            vec.params(self.lid_mask)[layout.fap_index(fap)] = True

    def show_mouth(self, atlas: np.ndarray) -> None:
        """From the next frame on the synthetic frames show the mouth's interior as
        ``atlas`` has it (``fapcodec.render.appearance.InteriorTexture``), as the decoder
        does from the frame whose stream sends the picture that painted it."""
        self.synthetic.show_mouth(atlas)

    def kept_render(self, params: np.ndarray) -> RenderedFrame | None:
        """The finest level's render at ``params`` if the analysis still keeps it (its last
        ones, SyntheticFrames.level), else None."""
        return self.synthetic.kept(0, params)

    def estimate(
        self,
        real_luma: np.ndarray,
        start: AnalysisState,
        landmarks: LandmarkTargets | None = None,
    ) -> tuple[AnalysisState, FrameReport]:
        """The parameters and the light of the frame ``real_luma``, starting from
        ``start``; ``landmarks`` add their rows to every step's system
        (fapcodec.analysis.landmark_rows)."""
        with self.timer("pyramid"):
            levels = pyramid(real_luma, self.levels)
        initial = self.state_layout.pack(start)
        self.centre = np.where(self.pose_is_anchored, initial, 0.0)
        reaching = self.reach > self.frame_reach
        self.limits = np.stack(
            [
                np.where(
                    reaching, np.maximum(-self.reach, initial - self.frame_reach), -self.reach
                ),
                np.where(reaching, np.minimum(self.reach, initial + self.frame_reach), self.reach),
            ]
        )
        vector = initial
        report = FrameReport()
        if self.light_from_quantiles:
            # a change of exposure shows at the start's pose already (the grey levels'
            # distribution hardly depends on where the head is), and the motion is found
            # under it; the render is mostly the previous frame's last one, kept
            vector = self._quantile_light(levels[0], vector)
        # only native_coarse's corrections need the start's vertices: no work per frame else
        at_start = self.scene.vertices(start.params) if self.settings.native_coarse else None
        self.synthetic.new_frame(start.params, at_start)
        lids = self._lid_targets(landmarks)
        # the landmarks' pose stands in for a coarse level's global stage; a single level
        # keeps the stage, started where the frame starts (docs/ANALYSIS.md, "Presets")
        pose_from_landmarks = (
            self.settings.landmark_pose and landmarks is not None and self.levels > 1
        )
        if pose_from_landmarks:
            # every landmark, at one pixel's weight, as the rows weigh in the global stage
            vector = self._fit_to_landmarks(vector, landmarks, self.global_mask, 1.0, POSE_STEPS)
        # with the lids' landmarks, the pixels' rows do not move the lids (LID_FAPS)
        self._pixels_blind = self.lid_mask if lids is not None else None
        for level in reversed(range(self.levels)):
            # the coarsest level finds the global motion first, as in the paper (unless the
            # landmarks gave the pose)
            coarsest = level == self.levels - 1
            stages = [(self.global_mask, True)] if coarsest and not pose_from_landmarks else []
            stages.append((self.all_mask, True))
            if level == 0 and self.synthetic.layered:
                # the two-layer rows carry a large change of the lips, but their first-order
                # model errs by more than what is left once the estimate is close, and
                # steps they set then make the fit worse (see docs/ANALYSIS.md); the level
                # ends with steps from the plain rows, judged on all rows
                stages.append((self.all_mask, False))
            steps = 0
            for active, two_layer_steps in stages:
                vector, used, cost, shown = self._refine(
                    level, levels[level], vector, active, landmarks, two_layer_steps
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
                    vector[hidden] = initial[hidden]
        if lids is not None:
            # the landmark rows weigh as in the finest level's steps
            vector = self._fit_to_landmarks(
                vector, lids, self.lid_mask, landmark_row_scale(0), LID_STEPS
            )
        if self.light_from_quantiles:
            vector = self._quantile_light(levels[0], vector)
        estimate = self.state_layout.unpack(vector)
        report.gain, report.offset = 1.0 + float(estimate.light[0]), float(estimate.light[1])
        return estimate, report

    def _lid_targets(self, landmarks: LandmarkTargets | None) -> LandmarkTargets | None:
        """The targets of the lids' feature points among ``landmarks``, if all are there."""
        if landmarks is None or not len(self.lid_vertices):
            return None
        rows = [np.flatnonzero(landmarks.vertices == v) for v in self.lid_vertices]
        if any(len(r) == 0 for r in rows):
            return None
        rows = np.array([r[0] for r in rows])
        return LandmarkTargets(
            landmarks.vertices[rows], landmarks.pixels[rows], landmarks.spread[rows]
        )

    def _fit_to_landmarks(
        self,
        vector: np.ndarray,
        targets: LandmarkTargets,
        mask: np.ndarray,
        row_scale: float,
        steps: int,
    ) -> np.ndarray:
        """``vector`` with the unknowns of ``mask`` moved so that the ``targets``' vertices
        fall on them, in the least squares (``steps`` Gauss-Newton steps), pulled by the
        anchors as in every step (towards neutral, or for the pose towards where the frame
        started); the landmark rows weigh ``row_scale`` pixels' rows."""
        vector = vector.copy()
        mask = mask.copy()
        self.state_layout.light(mask)[:] = False  # the light moves no landmark
        columns = self.state_layout.params(mask)
        anchor = self.anchor[mask]
        # the rows are in the targets' spreads; the anchor is in luma-noise units
        weight = (1.0 / (self.settings.luma_noise * row_scale)) ** 2
        # the targets' vertices alone, renumbered: their rows need no other vertex
        alone = LandmarkTargets(np.arange(len(targets.vertices)), targets.pixels, targets.spread)
        for _ in range(steps):
            params = self.state_layout.unpack(vector).params
            vertices, jacobian = vertex_jacobian(
                self.scene, params, columns, compact=True, rows=targets.vertices
            )
            A, b = landmark_rows(alone, vertices, jacobian, self.scene.camera, 1.0)
            normal = A.T @ A + weight * np.diag(anchor)
            right = A.T @ b - weight * anchor * (vector - self.centre)[mask]
            update = np.linalg.solve(normal + 1e-9 * np.eye(len(normal)), right)
            vector[mask] = np.clip(vector[mask] + update, *self.limits[:, mask])
        return vector

    def _quantile_light(self, real: np.ndarray, vector: np.ndarray) -> np.ndarray:
        """``vector`` with the light that maps the grey levels of the finest synthetic
        picture at it onto those of ``real`` (fapcodec.analysis.light)."""
        params = self.state_layout.params(vector)
        _, synthetic = self.synthetic.level(0, params, self.scene.vertices(params))
        vector = vector.copy()
        light = self.state_layout.light(vector)
        reach = self.state_layout.light(self.reach)
        light[:] = np.clip(matched_light(real, synthetic), -reach, reach)
        return vector

    def residual(self, real_luma: np.ndarray, state: AnalysisState) -> float:
        """The rms temporal difference on the finest level at ``state``."""
        real = pyramid(real_luma, 1)[0]
        system, _ = self._system(0, real, self.state_layout.pack(state), self.global_mask, None)
        return float(np.sqrt(system.pixel_cost)) if len(system.b) else np.inf

    def _refine(self, level, real, vector, active, landmarks, two_layer_steps=True):
        """Gauss-Newton steps with Levenberg-Marquardt control on one pyramid level: a
        step that raises the mean squared temporal difference is undone and retried, more
        damped. Without ``two_layer_steps`` the two-layer rows' equations take no part in
        the steps; their temporal differences still count in whether a step helped.

        With landmark rows a step must lower the sum of both rows' squares; the mean
        squared difference returned is the pixels' alone.

        Returns the state vector, the steps taken, the mean squared difference and which
        of the active unknowns the last solved system shows (``ObservableSolver.shown``;
        None when nothing was solved)."""
        tolerance = (self.tolerance * 4.0**level)[active]
        prior = self.prior[active]
        mu, best, best_cost, solver = MU_START, vector, np.inf, None
        kept = None  # the stage's vertex Jacobian (settings.jacobian_once)
        best_pixels = np.inf
        limit, step = self.settings.max_iterations, 0
        while step < limit:
            step += 1
            candidate, jacobian = self._system(level, real, vector, active, landmarks, kept)
            if self.settings.jacobian_once and kept is None:
                # every vertex's rows once: the stage's later steps show other pixels
                kept = jacobian.whole()
            cost = candidate.cost
            pixels = len(candidate.b) - candidate.observed
            if pixels < MIN_PIXELS_PER_PARAMETER * int(active.sum()):
                shown = solver.shown if solver else None
                return (best if solver else vector), step, np.nan, shown  # the head is out of view
            if cost <= best_cost:
                if cost > (1.0 - self.settings.stall) * best_cost:
                    # converged as far as the picture tells
                    return vector, step, candidate.pixel_cost, solver.shown
                far = cost < (1.0 - FAR_FROM_CONVERGED) * best_cost
                if step == limit and far and self.settings.extra_steps:
                    limit = min(limit + 1, EXTRA_ITERATIONS * self.settings.max_iterations)
                best, best_cost, best_pixels = vector, cost, candidate.pixel_cost
                weights = huber_weights(candidate)
                weights[: candidate.priors] = 1.0
                if not two_layer_steps:
                    weights[len(weights) - candidate.two_layer :] = 0.0
                with self.timer("solve"):
                    solver = ObservableSolver(
                        candidate.A,
                        candidate.b,
                        weights,
                        prior,
                        self.anchor[active],
                        (vector - self.centre)[active],
                        candidate.priors,
                    )
                mu = max(mu / 3.0, MU_START)
            else:
                mu = 2.0 * mu + 1.0  # halves the step
                if mu > MU_GIVE_UP:
                    break
            update = solver.step(mu)
            vector = best.copy()
            vector[active] = np.clip(best[active] + update, *self.limits[:, active])
            if np.all(np.abs(update) <= tolerance):
                return vector, step, best_pixels, solver.shown
        else:  # out of steps, not given up
            if not self.settings.judge_last_step:
                # the last solved step taken unjudged: its render would cost what a step
                # does; the next stage (or frame) starts from it and judges it
                return vector, step, best_pixels, solver.shown
        return best, step, best_pixels, solver.shown

    def _system(
        self,
        level: int,
        real,
        vector: np.ndarray,
        active: np.ndarray,
        landmarks: LandmarkTargets | None,
        jacobian: np.ndarray | VertexJacobian | None = None,
    ):
        """The system of eq. (9) at ``vector`` and the vertex Jacobian it used: the one
        given (a stage's kept rows), else the one at ``vector``, computed on demand."""
        state = self.state_layout.unpack(vector)
        params, (gain, offset) = state.params, state.light
        with self.timer("model"):
            # the system gets one column per active parameter
            if jacobian is not None:
                vertices = self.scene.vertices(params)
            else:
                vertices, jacobian = vertex_jacobian(
                    self.scene,
                    params,
                    self.state_layout.params(active),
                    compact=True,
                    on_demand=True,
                )
        frame, synthetic = self.synthetic.level(level, params, vertices)
        layers = None
        if level == 0 and self.synthetic.layered:
            layers = self.synthetic.hidden(params, vertices)
        with self.timer("system"):
            system = build_system(
                frame,
                (1.0 + gain) * synthetic + offset,
                real,
                self.synthetic.cameras[level],
                self.synthetic.renderers[level].triangles,
                self.patches,
                jacobian,
                self.settings.gradient_smoothing,
                layers,
            )
            active_light = self.state_layout.light(active)
            if active_light.any():
                # d(I_t)/d(gain) = I_synth and d(I_t)/d(offset) = 1, on the right of eq. (9)
                smooth = smoothed(synthetic, self.settings.gradient_smoothing)
                shown = smooth[system.rows, system.cols]
                light = np.stack([shown, np.ones_like(shown)], axis=1)[:, active_light]
                system = dataclasses.replace(system, A=np.hstack([system.A, light]))
            if not len(system.b):
                return system, jacobian
            rows = self._gaze_rows(vector, active)
            priors = len(rows)
            if landmarks is not None:
                # the landmarks' rows first, in the full picture's pixels on every level;
                # at one pixel's weight in the global stage, where a large move is found:
                # heavier there, they stall it far from a fast move
                # (tests/unit/test_landmark_rows.py)
                scale = 1.0 if active is self.global_mask else landmark_row_scale(level)
                weight = self.settings.luma_noise * scale
                A, b = landmark_rows(landmarks, vertices, jacobian, self.scene.camera, weight)
                rows.append((np.hstack([A, np.zeros((len(A), int(active_light.sum())))]), b))
                if self._pixels_blind is not None:
                    # in place: the system was built for this step alone
                    system.A[:, self._pixels_blind[active]] = 0.0
            if not rows:
                return system, jacobian
            A = np.vstack([a for a, _ in rows])
            b = np.concatenate([b for _, b in rows])
            system = dataclasses.replace(
                system,
                A=np.vstack([A, system.A]),
                b=np.concatenate([b, system.b]),
                observed=len(b),
                priors=priors,
            )
            return system, jacobian

    def _gaze_rows(self, vector: np.ndarray, active: np.ndarray) -> list:
        """One row per eyeball pair (GAZE_PAIRS) whose both FAPs are active, in the
        system's columns: the pull of the settings' gaze_spread on their difference (its
        change since frame 0, whose eyeball FAPs are 0), weighted against the pixels'
        rows by the luma noise."""
        spread = self.settings.gaze_spread
        if spread is None:
            return []
        columns = np.cumsum(active) - 1  # state index -> the system's column
        weight = self.settings.luma_noise / spread
        rows = []
        for left, right in self.gaze_pairs:
            if active[left] and active[right]:
                row = np.zeros(int(active.sum()))
                row[columns[left]], row[columns[right]] = weight, -weight
                rows.append((row[None], np.array([-weight * (vector[left] - vector[right])])))
        return rows
