"""The analysis settings: the defaults, exact for synthetic video, and those for real
video (``REAL_VIDEO_SETTINGS``)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from fapcodec.analysis.solve import LUMA_NOISE
from fapcodec.analysis.system import GRADIENT_SMOOTHING


@dataclass(frozen=True)
class AnalysisSettings:
    # pyramid levels; None: halve until the coarsest is about 88 pixels wide
    levels: int | None = None
    # at most this many of those levels, the finest ones (None: all); a preset's cap
    max_levels: int | None = None
    # steps per pyramid level (and stage), more while a step still gains (FAR_FROM_CONVERGED
    # in fapcodec.analysis.estimator); `python -m benchmarks.sweep max_iterations=...`
    # compares values
    max_iterations: int = 4
    # ... up to EXTRA_ITERATIONS times as many while a step gains much (False: never more)
    extra_steps: bool = True
    # a level stops when a step lowers the mean squared difference by less than this part
    stall: float = 1e-3
    global_only: bool = False
    # the head's pose fitted to the frame's landmarks alone (no render) before the pixels'
    # steps, in place of the coarsest level's global stage where a finer level follows
    # (real video, with landmark_rows; a frame without landmarks keeps the stage)
    landmark_pose: bool = False
    illumination: bool = True  # estimate a gain and offset of the face's luma per frame
    # how: "rows", as two more unknowns of eq. (9), exact where the model is; "quantiles",
    # from the whole picture's grey levels once the frame's motion is found, which a
    # model that sits on a face only roughly hardly biases (fapcodec.analysis.light)
    light_fit: Literal["rows", "quantiles"] = "rows"
    # rms luma difference (grey levels) the model cannot explain even at the right
    # parameters: a rendering of the model itself leaves little, a real face far more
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
    # every frame's face-mesh landmarks as observations beside the pixels (real video;
    # fapcodec.analysis.landmark_rows)
    landmark_rows: bool = False
    # spread (range units) of the change of the two eyeballs' difference in yaw and in
    # pitch since frame 0: the eyes turn together (fapcodec.analysis.estimator,
    # GAZE_PAIRS); None: each eye on its own, as for video of the model, which is exact
    gaze_spread: float | None = None
    # the vertex Jacobian of a level's stage taken at its first step and kept for its
    # later ones (a chord step for the geometry; the pixels' gradients stay fresh)
    jacobian_once: bool = False
    # a stage that runs out of steps ends with its last solved step taken without the
    # render that would judge it (a step that made the fit worse stays undone otherwise)
    judge_last_step: bool = True
    # the coarse levels' colour drawn at their own size, plus the full-size picture's
    # pyramid's difference from it at the frame's start, instead of the full-size colour
    # drawn and halved at every step (fapcodec.analysis.synthetic)
    native_coarse: bool = False

    def __post_init__(self) -> None:
        if self.light_fit not in ("rows", "quantiles"):
            raise ValueError(f"light_fit {self.light_fit!r} is not 'rows' or 'quantiles'")


# The eyes turn together (conjugate gaze): what differs between them is their vergence,
# which a talking person looking at one screen or camera keeps. A change of a degree
# (0.06 of the eyeball FAPs' 17 degrees) is already a cross-eyed look on the model; a
# real face's eyes, tracked by pixels, would otherwise turn one at a time (one eye
# looking sideways, the eyeball's white showing in a crescent)
GAZE_SPREAD = 0.05

# Real video: the generic head with a photo matches a face only roughly, so the luma noise
# is that of the fit's remaining error and an expression must be clearly seen; a camera's
# noise wants the smoothing antialiased renders do not need. The mouth's edges keep their
# two-layer rows: the teeth and cavity behind the lips show the model's own colour where
# frame 0 did not see them (fapcodec.render.appearance), so the second layer holds what
# an opening mouth reveals (docs/ANALYSIS.md, "Real video")
REAL_VIDEO_SETTINGS = AnalysisSettings(
    luma_noise=8.0,
    expression_anchor=0.25,
    motion_anchor=(3.0, 0.02),
    gradient_smoothing=0.8,
    landmark_rows=True,
    light_fit="quantiles",
    gaze_spread=GAZE_SPREAD,
)
