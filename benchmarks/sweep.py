"""Analysis settings side by side on the talking head and the Table 1 pair.

``python -m benchmarks.sweep --frames 30 gradient_smoothing=0.6 gradient_smoothing=0.8``:
each argument is one run with those fields of ``AnalysisSettings`` changed (several
separated by commas: ``luma_noise=1,max_iterations=8``; none: the defaults). The code's
comments point here for the choice of its settings.

Tracking a sequence is sensitive to rounding: two runs of the same code whose floating-
point sums differ in the last bits (a different memory layout, another import order) part
at some frame where a step is accepted in one and undone in the other, and their figures
then differ by more than most settings change them. The "from truth" columns therefore
also estimate frames 1, 1 + ``--every``, ... of 100
alone, each from the previous frame's true parameters: without a trajectory to part,
settings compare on what one frame's analysis does.
"""

from __future__ import annotations

import argparse
import dataclasses

import numpy as np

from benchmarks.run import FPS, render_luma, table1_run, talking_reference, talking_run
from fapcodec.analysis.estimator import FrameEstimator
from fapcodec.analysis.settings import AnalysisSettings
from fapcodec.analysis.state import AnalysisState
from fapcodec.camera import Camera
from fapcodec.model import load_model
from fapcodec.quality import mean_psnr, psnr
from fapcodec.scene import Scene
from fapcodec.synthesis import talking

ALONE_FRAMES = 100  # of the talking head, for the "from truth" columns


def settings_of(text: str) -> AnalysisSettings:
    """``"field=value,field=value"`` as settings (values are numbers); ``""``: defaults."""
    fields = {f.name for f in dataclasses.fields(AnalysisSettings)}
    changes = {}
    for item in filter(None, text.split(",")):
        name, _, value = item.partition("=")
        if name not in fields:
            raise SystemExit(f"sweep: AnalysisSettings has no field {name!r}")
        changes[name] = int(value) if value.lstrip("-").isdigit() else float(value)
    return dataclasses.replace(AnalysisSettings(), **changes)


def from_truth_run(
    tracker: FrameEstimator, frames: list[np.ndarray], truth: np.ndarray, every: int
):
    """Mean and worst re-render PSNR and mean FAP error (% of range) over the frames
    ``1, 1 + every, ...``, each estimated from the previous frame's truth."""
    picked = range(1, len(frames), every)
    estimates = []
    for k in picked:
        estimates.append(tracker.estimate(frames[k], AnalysisState(truth[k - 1]))[0].params)
    rendered = render_luma(tracker, np.array(estimates))
    curve = [psnr(frames[k], r) for k, r in zip(picked, rendered, strict=True)]
    error = np.abs(np.array(estimates) - truth[list(picked)])[:, 3:]
    return mean_psnr(curve), float(np.min(curve)), 100 * float(error.mean())


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.sweep", description=__doc__)
    parser.add_argument("--frames", type=int, default=30, help="talking-head frames [30]")
    parser.add_argument(
        "--every", type=int, default=4, help="from truth: frames 1, 1 + N, ... of 100 [4]"
    )
    parser.add_argument("runs", nargs="*", default=[""], help="field=value[,field=value]")
    args = parser.parse_args(argv)
    model = load_model()
    scene = Scene(model, Camera.for_size(352, 288))
    # one rendering serves both: the script is a function of time, not of its length
    script = talking(model.layout, max(args.frames, ALONE_FRAMES), float(FPS))
    rendered = [Y.astype(np.float32) for Y, _, _ in talking_reference(scene, script)]
    truth, frames = script[: args.frames], rendered[: args.frames]
    alone, alone_frames = script[:ALONE_FRAMES], rendered[:ALONE_FRAMES]
    print(f"{'':36} {'tracked':-^58} {'from truth':-^24}")
    print(
        f"{'settings':36} {'median dB':>9} {'first10':>7} {'last10':>7} {'FAP err %':>9} "
        f"{'steps':>5} {'fps':>5} {'Table 1 %':>9} {'mean dB':>7} {'worst':>6} {'FAP %':>6}"
    )
    for run in args.runs:
        settings = settings_of(run)
        _, talk = talking_run(FrameEstimator(scene, settings), frames, truth)
        pair = table1_run(FrameEstimator(scene, settings))
        mean, worst, fap = from_truth_run(
            FrameEstimator(scene, settings), alone_frames, alone, args.every
        )
        print(
            f"{run or 'defaults':36} {talk['median_psnr_db']:9.1f} "
            f"{talk['first10_mean_psnr_db']:7.1f} {talk['last10_mean_psnr_db']:7.1f} "
            f"{talk['mean_fap_error_percent']:9.2f} {talk['steps_per_frame']:5.1f} "
            f"{talk['frames_per_second']:5.2f} {pair['changed_mean_error_percent']:9.2f} "
            f"{mean:7.1f} {worst:6.1f} {fap:6.2f}"
        )


if __name__ == "__main__":
    main()
