"""Tracking a sequence: every frame estimated from the previous estimate, with the
divergence guard and, for real video, re-acquisition of a lost face."""

from __future__ import annotations

import contextlib
import dataclasses
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from fapcodec.analysis.estimator import FrameEstimator, FrameReport
from fapcodec.analysis.landmark_rows import (
    LandmarkObserver,
    LandmarkTargets,
    Observation,
    landmark_misfit,
)
from fapcodec.analysis.reacquire import Reacquirer
from fapcodec.analysis.state import FRAME_0_LIGHT, AnalysisState

# divergence guard: a frame whose residual exceeds this many times the running median of
# the previous frames' (and the floor, in grey levels) is not trusted; the estimate holds
DIVERGENCE_FACTOR, DIVERGENCE_FLOOR, DIVERGENCE_HISTORY = 3.0, 6.0, 25
# ... unless the estimate explains the change: fast motion leaves a large residual, but far
# less than the previous estimate does; an occluder or a cut is not explained by motion.
# The landmarks, where there are any, are a second witness: a frame whose estimate puts
# the feature points this much closer to them than holding would (in their spreads) has
# moved, whatever the pixels say (a fast move blurs the picture; a hand or the phone the
# mesh sees past is not the head)
EXPLAINED_BY_MOTION = 0.8
# ... and only a sudden rise: what lifts the residual DIVERGENCE_FACTOR times within two
# frames lifts it by at least the factor's square root in one of them, from the last
# trusted frame's; a slower climb is the face changing into what the model cannot show
# (vtc1nw's laugh), which holding the last estimate does not mend
SUDDEN_RISE = DIVERGENCE_FACTOR**0.5
MAX_HELD = 3  # frames in a row
# re-acquisition: the estimate from the head placed on the detected face replaces the
# tracked one only where its residual is below this part of it: a lost track's restart
# fits far better, one from a false detection (a wrong pair of eyes) barely
REACQUIRED_RESIDUAL = 0.9


def track(
    estimator: FrameEstimator,
    frames: Iterable[np.ndarray],
    initial: np.ndarray,
    progress: Callable[[int], None] | None = None,
    reacquirer: Reacquirer | None = None,
    observer: LandmarkObserver | None = None,
    after_frame: Callable[[int, np.ndarray], None] | None = None,
) -> tuple[np.ndarray, list[FrameReport]]:
    """Estimate every frame from the previous estimate; the first from ``initial``, under
    frame 0's light. With an ``observer`` every frame's landmarks join its estimate
    (fapcodec.analysis.landmark_rows).

    Re-acquisition (with a ``reacquirer``): where the face detector finds the face away
    from the estimate, the frame is estimated again from the head placed on the detected
    face. The second estimate is kept (marked ``reacquired``) where its residual is clearly
    the smaller (REACQUIRED_RESIDUAL) or the first gave up; the divergence guard then
    judges it like any other, and the residual history starts anew from it.

    Divergence guard: a frame whose residual is far above the recent ones and rose
    suddenly (a hand over the face, a cut, a head leaving the picture; SUDDEN_RISE) that
    the estimated motion does not explain
    either (the previous frame's estimate fits nearly as well) keeps that estimate, and the
    next frame starts from it again; such frames are marked in their report
    (``gave_up``). A large residual that the estimate clearly lowers (fast motion) is kept.
    After ``MAX_HELD`` held frames in a row the estimate is taken again and the residuals
    start anew: the picture has changed for good (the head moved on behind the hand, a
    new shot), and holding on would never catch up. A frame in which the observer's face
    mesh finds no face at all, where frame 0 showed one, is held however many there are:
    the face has left the picture or is hidden, and the flow of an empty picture would
    drag the head anywhere.

    ``after_frame(k, params)``, if given, hears each frame's parameters as tracked (``k``
    counts the frames given, from 0) before the next frame is estimated.
    """
    values, reports = [], []
    state = AnalysisState(np.asarray(initial, dtype=float), np.array(FRAME_0_LIGHT))
    recent: list[float] = []
    held = 0
    observed = _observed_ahead(observer, frames) if observer else ((f, None) for f in frames)
    # closed with the loop, however it ends: the observations' worker ends with it
    with contextlib.closing(observed):
        for k, (frame, observation) in enumerate(observed):
            landmarks = observer.accept(observation) if observer else None
            lost = observer is not None and observer.face_lost
            restart = None
            if lost:
                # nothing for the head to follow, for as long as it lasts: what the pixels
                # make of an empty picture is no head, so no estimate is made of it
                estimate = state
                report = FrameReport(
                    residual=estimator.residual(frame, state),
                    gave_up="the face mesh finds no face in the frame",
                )
            else:
                estimate, report = estimator.estimate(frame, state, landmarks)
                restart = reacquirer.restart(frame, estimate.params) if reacquirer else None
            if restart is not None:
                # a lost track's light has absorbed the misplaced face, so the restart takes
                # frame 0's
                second, second_report = estimator.estimate(frame, AnalysisState(restart), landmarks)
                if not second_report.gave_up and (
                    report.gave_up or second_report.residual < REACQUIRED_RESIDUAL * report.residual
                ):
                    estimate, report = second, dataclasses.replace(second_report, reacquired=True)
            usual = float(np.median(recent)) if recent else np.inf
            last = recent[-1] if recent else np.inf
            if held >= MAX_HELD and not lost:
                recent, held = [], 0
            elif (
                report.gave_up == ""
                and report.residual > max(DIVERGENCE_FACTOR * usual, DIVERGENCE_FLOOR)
                and report.residual > SUDDEN_RISE * last
            ):
                holding = estimator.residual(frame, state)
                if report.residual > EXPLAINED_BY_MOTION * holding and not _landmarks_moved(
                    estimator, landmarks, estimate, state
                ):
                    report.gave_up = (
                        f"residual {report.residual:.1f} against {usual:.1f} usually and "
                        f"{holding:.1f} holding the previous estimate"
                    )
            if report.gave_up:
                report.gain, report.offset = 1.0 + float(state.light[0]), float(state.light[1])
                report.reacquired = False  # not kept either
                held += 1
            else:
                held = 0
                state = estimate
                # the residuals of a lost track say nothing about the found one
                recent = [] if report.reacquired else recent
                recent = [*recent, report.residual][-DIVERGENCE_HISTORY:]
            values.append(state.params)
            reports.append(report)
            if after_frame:
                after_frame(k, state.params)
            if progress:
                progress(1)
    return np.array(values), reports


def _observed_ahead(
    observer: LandmarkObserver, frames: Iterable[np.ndarray]
) -> Iterator[tuple[np.ndarray, Observation]]:
    """Each frame with ``observer``'s observation of it, the next frame's made on a worker
    thread while this one is estimated: the face mesh (OpenCV's network, which releases
    the GIL) runs on the second core beside the analysis. The observations are those of
    observing the frames in order one by one."""
    frames = iter(frames)
    with ThreadPoolExecutor(max_workers=1, thread_name_prefix="landmarks") as worker:
        frame = next(frames, None)
        if frame is None:
            return
        pending = worker.submit(observer.observe, frame)
        for following in frames:
            # one worker observes in the order submitted: this frame's first
            ahead = worker.submit(observer.observe, following)
            yield frame, pending.result()
            frame, pending = following, ahead
        yield frame, pending.result()


def _landmarks_moved(
    estimator: FrameEstimator,
    landmarks: LandmarkTargets | None,
    estimate: AnalysisState,
    held: AnalysisState,
) -> bool:
    """Whether the frame's landmarks (if any) say the head moved as estimated: they fit
    the estimate clearly better than the estimate held (EXPLAINED_BY_MOTION)."""
    if landmarks is None:
        return False
    scene = estimator.scene
    moved = landmark_misfit(landmarks, scene.vertices(estimate.params), scene.camera)
    still = landmark_misfit(landmarks, scene.vertices(held.params), scene.camera)
    return moved < EXPLAINED_BY_MOTION * still
