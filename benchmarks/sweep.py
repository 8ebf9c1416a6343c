"""Analysis settings side by side on the talking head and the Table 1 pair.

``python -m benchmarks.sweep --frames 30 gradient_smoothing=0.6 gradient_smoothing=0.8``:
each argument is one run with those fields of ``AnalysisSettings`` changed (several
separated by commas: ``luma_noise=1,max_iterations=8``; none: the defaults). The figures
the code's comments quote for its settings come from here.
"""

from __future__ import annotations

import argparse
import dataclasses

import numpy as np

from benchmarks.run import FPS, table1_run, talking_reference, talking_run
from fapcodec.analysis.tracker import AnalysisSettings, Tracker
from fapcodec.model import load_model
from fapcodec.render.camera import Camera
from fapcodec.scene import Scene
from fapcodec.synthesis import talking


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


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.sweep", description=__doc__)
    parser.add_argument("--frames", type=int, default=30, help="talking-head frames [30]")
    parser.add_argument("runs", nargs="*", default=[""], help="field=value[,field=value]")
    args = parser.parse_args(argv)
    model = load_model()
    scene = Scene(model, Camera.for_size(352, 288))
    truth = talking(model.layout, args.frames, float(FPS))
    frames = [Y.astype(np.float32) for Y, _, _ in talking_reference(scene, truth)]
    print(
        f"{'settings':36} {'median dB':>9} {'first10':>7} {'last10':>7} {'FAP err %':>9} "
        f"{'steps':>5} {'fps':>5} {'Table 1 %':>9}"
    )
    for run in args.runs:
        settings = settings_of(run)
        _, talk = talking_run(Tracker(scene, settings), frames, truth)
        pair = table1_run(Tracker(scene, settings))
        print(
            f"{run or 'defaults':36} {talk['median_psnr_db']:9.1f} "
            f"{talk['first10_mean_psnr_db']:7.1f} {talk['last10_mean_psnr_db']:7.1f} "
            f"{talk['mean_fap_error_percent']:9.2f} {talk['steps_per_frame']:5.1f} "
            f"{talk['frames_per_second']:5.2f} {pair['changed_mean_error_percent']:9.2f}"
        )


if __name__ == "__main__":
    main()
