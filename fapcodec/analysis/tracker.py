"""The coarse-to-fine analysis-by-synthesis loop (section 4).

For each frame: starting from the previous estimate, render the model, set up eq. (9)
between the real frame and the synthetic one, solve for the parameter change, move the
model and render again, until the change is negligible. On the coarsest level the
global motion (head rotation about the neck pivot and translation) is estimated first,
then all parameters; the finer levels refine all parameters. Because every step compares
with a fresh rendering of the current estimate, errors do not accumulate between frames.
"""

from __future__ import annotations

import contextlib
import time
from collections import defaultdict
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field

import numpy as np

from fapcodec.analysis.jacobian import vertex_jacobian
from fapcodec.analysis.pyramid import auto_levels, level_camera, pyramid
from fapcodec.analysis.solve import ObservableSolver, huber_weights, prior_weights
from fapcodec.analysis.system import build_system
from fapcodec.params import HEAD_ROTATION_FAPS, TRANSLATIONS
from fapcodec.render.renderer import RenderedFrame, Renderer
from fapcodec.scene import Scene
from fapcodec.video.colour import rgb_to_luma

# An update below these is converged: 0.001 mm, 0.001 % of a FAP's range.
TRANSLATION_TOLERANCE = 1e-3
FAP_TOLERANCE = 1e-5
MU_START = 1e-3  # Levenberg-Marquardt damping, relative to the information
MU_GIVE_UP = 1e3  # no step helps any more: keep the best estimate
MIN_PIXELS_PER_PARAMETER = 4


@dataclass(frozen=True)
class AnalysisSettings:
    levels: int | None = None  # None: halve until the coarsest is about 88 pixels wide
    max_iterations: int = 8  # per level
    global_only: bool = False


@dataclass
class FrameReport:
    iterations: list[int] = field(default_factory=list)  # per level, coarsest first
    residual: float = 0.0  # rms temporal difference on the finest level at the estimate


def synthetic_luma(frame: RenderedFrame) -> np.ndarray:
    """Luma exactly as a rendered frame stored in 8-bit video would have it."""
    return luma_of_8bit(frame.colour_uint8())


def luma_of_8bit(colour: np.ndarray) -> np.ndarray:
    return np.rint(rgb_to_luma(colour))


class Tracker:
    """Estimates the parameters of successive frames of one video."""

    def __init__(self, scene: Scene, settings: AnalysisSettings = AnalysisSettings()):
        self.scene = scene
        self.settings = settings
        camera = scene.camera
        self.levels = settings.levels or auto_levels(camera.width, camera.height)
        self.cameras = [level_camera(camera, k) for k in range(self.levels)]
        self.renderers = [Renderer(scene.model, c) for c in self.cameras]
        layout = scene.layout
        n = len(layout)
        self.global_mask = np.zeros(n, bool)
        self.global_mask[: len(TRANSLATIONS)] = True
        for fap in HEAD_ROTATION_FAPS:
            self.global_mask[layout.fap_index(fap)] = True
        self.all_mask = self.global_mask.copy() if settings.global_only else np.ones(n, bool)
        self.patch_corners = scene.model.triangles[scene.model.basis.patch]
        self.timings: dict[str, float] = defaultdict(float)
        self.prior = prior_weights(len(TRANSLATIONS), n)
        self.limits = np.array([s.range for s in TRANSLATIONS] + [1.0] * (n - len(TRANSLATIONS)))
        self.tolerance = np.where(
            np.arange(n) < len(TRANSLATIONS), TRANSLATION_TOLERANCE, FAP_TOLERANCE
        )

    def estimate(self, real_luma: np.ndarray, start: np.ndarray) -> tuple[np.ndarray, FrameReport]:
        """Parameters of the frame ``real_luma``, starting from ``start``."""
        with self._timed("pyramid"):
            levels = pyramid(real_luma, self.levels)
        params = np.array(start, dtype=float)
        report = FrameReport()
        for level in reversed(range(self.levels)):
            # the coarsest level finds the global motion first, as in the paper
            coarsest = level == self.levels - 1
            stages = [self.global_mask, self.all_mask] if coarsest else [self.all_mask]
            steps = 0
            for active in stages:
                params, used, cost = self._refine(level, levels[level], params, active)
                steps += used
            report.iterations.append(steps)
            if level == 0:
                report.residual = float(np.sqrt(cost))
        return params, report

    def _refine(self, level, real, params, active):
        """Gauss-Newton steps with Levenberg-Marquardt control on one level: a step that
        raises the mean squared temporal difference is undone and retried, more damped."""
        tolerance = (self.tolerance * 4.0**level)[active]
        prior = self.prior[active]
        mu, best, best_cost, solver = MU_START, params, np.inf, None
        for step in range(1, self.settings.max_iterations + 1):
            candidate = self._system(level, real, params, active)
            cost = float(np.mean(candidate.b**2)) if len(candidate.b) else 0.0
            if len(candidate.b) < MIN_PIXELS_PER_PARAMETER * int(active.sum()):
                return best if solver else params, step, cost  # the head is out of view
            if cost <= best_cost:
                best, best_cost = params, cost
                with self._timed("solve"):
                    solver = ObservableSolver(
                        candidate.A, candidate.b, huber_weights(candidate), prior
                    )
                mu = max(mu / 3.0, MU_START)
            else:
                mu *= 10.0
                if mu > MU_GIVE_UP:
                    break
            update = solver.step(mu)
            params = best.copy()
            params[active] = np.clip(
                best[active] + update, -self.limits[active], self.limits[active]
            )
            if np.all(np.abs(update) <= tolerance):
                return params, step, best_cost
        return best, step, best_cost

    def _system(self, level: int, real, params: np.ndarray, active: np.ndarray):
        with self._timed("model"):
            # the system gets one column per active parameter
            vertices, jacobian = vertex_jacobian(self.scene, params, active, compact=True)
        with self._timed("render"):
            frame = self.renderers[level].render(vertices)
            # on coarser levels the full-size render only feeds the synthetic image
            colour = (
                frame.colour_uint8() if level == 0 else self.renderers[0].render_colour(vertices)
            )
        # The synthetic image goes through the same pyramid as the real one, so that at the
        # true parameters the two agree on every level; only the geometry is rendered at
        # the level's own resolution.
        with self._timed("pyramid"):
            synthetic = pyramid(luma_of_8bit(colour), level + 1)[level]
        with self._timed("system"):
            return build_system(
                frame,
                synthetic,
                real,
                self.cameras[level],
                self.renderers[level].triangles,
                self.patch_corners,
                jacobian,
            )

    @contextlib.contextmanager
    def _timed(self, stage: str):
        """Accumulates wall time per stage in ``self.timings`` (for ``make bench``)."""
        start = time.perf_counter()
        try:
            yield
        finally:
            self.timings[stage] += time.perf_counter() - start


def track(
    tracker: Tracker,
    frames: Iterable[np.ndarray],
    initial: np.ndarray,
    progress: Callable[[int], None] | None = None,
) -> tuple[np.ndarray, list[FrameReport]]:
    """Estimate every frame from the previous estimate; the first from ``initial``."""
    values, reports = [], []
    params = np.asarray(initial, dtype=float)
    for frame in frames:
        params, report = tracker.estimate(frame, params)
        values.append(params)
        reports.append(report)
        if progress:
            progress(1)
    return np.array(values), reports
