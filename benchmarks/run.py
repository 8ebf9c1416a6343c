"""``make bench``: fapcodec on the built-in talking head (and a clip), next to x264, x265, AV1.

One analysis of the 100-frame talking head at CIF serves the analysis table (accuracy,
speed), the coding table (rate, decoded PSNR, decoding speed; ``benchmarks/coding.py``)
and the codec comparison (``benchmarks/classic.py``, ``benchmarks/comparison.py``); a
global-motion-only analysis gives the paper's Figure 4, and ``benchmarks/bound.py`` the
Cramer-Rao bound of the Table 1 pair next to its errors. The analysis presets are compared
on the same talking head and on every clip of ../shared/clips (``benchmarks/presets.py``;
``precise`` is the run above on the talking head). ``--clip PATH`` (``make bench
CLIP=path``) adds the comparison on a real clip conformed to CIF 12.5 Hz, with fapcodec run
through its CLI (``benchmarks/clip.py``). Prints the tables and the time of each part;
writes ``benchmarks/results/*.json``, ``figure4.png`` and the R-D plots ``rd_*.png``.
Nothing is random and every encoder runs single-threaded: a run in the same environment
repeats its figures (the timings aside), but the tracked talking head is sensitive to the
last bits of floating-point sums, and another build or memory layout can part from it at
some frame (docs/ANALYSIS.md, "Known limits"). The figures in README/docs come from this
command.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import resource
import sys
import tempfile
import time
from collections.abc import Iterator
from fractions import Fraction
from pathlib import Path

import numpy as np

from benchmarks.bound import bound_figures, bounds
from benchmarks.classic import Planes
from fapcodec.analysis.estimator import FrameEstimator
from fapcodec.analysis.sequence import track
from fapcodec.analysis.settings import AnalysisSettings
from fapcodec.analysis.synthetic import synthetic_luma
from fapcodec.camera import Camera
from fapcodec.errors import FapcodecError
from fapcodec.facial_area import facial_area_mask
from fapcodec.model import load_model
from fapcodec.pipeline.encoder import DEFAULT_QUALITY_DB
from fapcodec.quality import differing, mean_psnr, psnr
from fapcodec.scene import Scene
from fapcodec.synthesis import TABLE1, TALKING_FRAMES, table1, talking
from fapcodec.video import open_video

RESULTS = Path(__file__).parent / "results"
FPS = Fraction(25, 2)
CLIP_FRAMES = 100  # 8 s at 12.5 Hz, as in the reference figures of ../shared/clips/README
PRESET_CLIP_FRAMES = 40  # of each of benchmarks.presets' clips


def render_luma(tracker: FrameEstimator, values: np.ndarray) -> list[np.ndarray]:
    renderer = tracker.synthetic.renderers[0]
    return [synthetic_luma(renderer.render(tracker.scene.vertices(v))) for v in values]


def table1_run(tracker: FrameEstimator) -> dict:
    layout = tracker.scene.layout
    truth = table1(layout)
    frames = render_luma(tracker, truth)
    estimate, _ = track(tracker, frames, truth[0])
    error = np.abs(estimate[1] - truth[1])
    changed = [layout.fap_index(f) for f in TABLE1]
    unchanged = [i for i in range(3, len(layout)) if i not in changed]
    return {
        "changed_mean_error_percent": 100 * float(error[changed].mean()),
        "changed_max_error_percent": 100 * float(error[changed].max()),
        "unchanged_max_error_percent": 100 * float(error[unchanged].max()),
        "translation_error_mm": error[:3].tolist(),
        "estimates": {f"fap{f}": float(estimate[1, layout.fap_index(f)]) for f in TABLE1},
    }


def talking_run(tracker: FrameEstimator, frames: list[np.ndarray], truth: np.ndarray):
    """Track the talking head ``frames`` (rendered from ``truth``); returns the estimates
    and the figures."""
    layout = tracker.scene.layout
    tracker.timer.clear()
    start = time.perf_counter()
    estimate, reports = track(tracker, frames, truth[0])
    elapsed = time.perf_counter() - start
    rendered = render_luma(tracker, estimate)
    curve = [psnr(a, b) for a, b in zip(frames, rendered, strict=True)]
    # frame 0, estimated from its own truth, re-renders identically: the figures leave out
    # such frames (fapcodec.quality.differing), so "the first 10" are frames 1-10
    shown = differing(curve)
    error = np.abs(estimate - truth)
    return estimate, {
        "frames": len(frames),
        "median_psnr_db": float(np.median(shown)),
        "first10_mean_psnr_db": mean_psnr(shown[:10]),
        "last10_mean_psnr_db": mean_psnr(shown[-10:]),
        "psnr_per_frame_db": [round(float(v), 2) for v in curve],
        "mean_abs_error": {c: float(error[:, i].mean()) for i, c in enumerate(layout.columns)},
        "mean_fap_error_percent": 100 * float(error[:, 3:].mean()),
        "mean_translation_error_mm": float(error[:, :3].mean()),
        "analysis_seconds": elapsed,
        "frames_per_second": len(frames) / elapsed,
        "steps_per_frame": float(np.mean([sum(r.iterations) for r in reports])),
        "seconds_per_frame_by_stage": {
            k: v / len(frames) for k, v in sorted(tracker.timer.seconds.items())
        },
    }


def global_only_run(
    global_only_tracker: FrameEstimator, frames: list[np.ndarray], truth: np.ndarray
):
    """PSNR per frame after the global-motion analysis alone (the paper's Figure 4)."""
    estimate, _ = track(global_only_tracker, frames, truth[0])
    rendered = render_luma(global_only_tracker, estimate)
    curve = [psnr(a, b) for a, b in zip(frames, rendered, strict=True)]
    return {
        "global_only_median_psnr_db": float(np.median(differing(curve))),
        "global_only_psnr_per_frame_db": [round(float(v), 2) for v in curve],
    }


def talking_reference(scene: Scene, truth: np.ndarray) -> list[Planes]:
    """The talking head as a y4m holds it (what ``fapcodec encode`` reads, and what every
    codec of the comparison codes): 4:2:0 planes of each rendered frame."""
    from fapcodec.pipeline.sequence import render_sequence

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "talking.y4m"
        render_sequence(scene, truth, path, FPS)
        return list(open_video(path).frames_yuv())


def plot_figure4(talking_results: dict, path: Path) -> None:
    """The paper's Figure 4: PSNR per frame after global and after global + local analysis."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 3.5), dpi=120)
    frames = np.arange(len(talking_results["psnr_per_frame_db"]))
    ax.plot(frames, talking_results["global_only_psnr_per_frame_db"], label="global motion")
    ax.plot(frames, talking_results["psnr_per_frame_db"], label="global + local (all FAPs)")
    ax.set_xlabel("frame (12.5 Hz)")
    ax.set_ylabel("PSNR of the re-rendered estimate [dB]")
    ax.set_title("Synthetic talking head, CIF (cf. the paper's Figure 4)")
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


class Stopwatch:
    """Wall-clock seconds of each part of the bench, in the order they ran."""

    def __init__(self) -> None:
        self.seconds: dict[str, float] = {}

    @contextlib.contextmanager
    def part(self, name: str) -> Iterator[None]:
        start = time.perf_counter()
        yield
        self.seconds[name] = time.perf_counter() - start


def write_json(name: str, value: dict) -> None:
    (RESULTS / name).write_text(json.dumps(value, indent=2) + "\n")


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.run", description=__doc__)
    parser.add_argument(
        "--talking-frames",
        type=int,
        default=TALKING_FRAMES,
        help=f"frames of the talking head (fewer for a quick check) [{TALKING_FRAMES}]",
    )
    parser.add_argument("--clip", type=Path, help="also compare the codecs on this video")
    parser.add_argument(
        "--clip-frames",
        type=int,
        default=CLIP_FRAMES,
        help=f"frames of the clip at 12.5 Hz to code [{CLIP_FRAMES}]",
    )
    parser.add_argument(
        "--preset-clip-frames",
        type=int,
        default=PRESET_CLIP_FRAMES,
        help="frames of each real clip the presets are compared on (benchmarks.presets) "
        f"[{PRESET_CLIP_FRAMES}]",
    )
    args = parser.parse_args(argv)
    try:
        run(args.talking_frames, args.clip, args.clip_frames, args.preset_clip_frames)
    except FapcodecError as error:
        sys.exit(f"bench: {error}")


def run(talking_frames: int, clip: Path | None, clip_frames: int, preset_clip_frames: int) -> None:
    from benchmarks.classic import classic_results
    from benchmarks.clip import conform, fapcodec_on_clip
    from benchmarks.coding import coding_results, default_row, print_table
    from benchmarks.comparison import comparison, fapcodec_point, plot_rd, print_comparison

    clock = Stopwatch()
    RESULTS.mkdir(exist_ok=True)
    with clock.part("talking head: render the reference video"):
        model = load_model()
        scene = Scene(model, Camera.for_size(352, 288))
        truth = talking(model.layout, talking_frames, float(FPS))
        reference = talking_reference(scene, truth)
        frames = [Y.astype(np.float32) for Y, _, _ in reference]
        face = facial_area_mask(reference[0][0])
    tracker = FrameEstimator(scene, AnalysisSettings())
    with clock.part("analysis: talking head, all FAPs"):
        estimate, talking_results = talking_run(tracker, frames, truth)
    with clock.part("analysis: talking head, global motion only"):
        talking_results |= global_only_run(
            FrameEstimator(scene, AnalysisSettings(global_only=True)), frames, truth
        )
    with clock.part("analysis: Table 1 pair"):
        # a sequence of its own: a fresh tracker, as `fapcodec analyze` would start it
        results = {
            "table1": table1_run(FrameEstimator(scene, AnalysisSettings())),
            "talking": talking_results,
        }
    with clock.part("analysis: Table 1 pair, Cramer-Rao bound"):
        results["table1"]["cramer_rao"] = bound_figures(bounds(model, (352, 288)))
    with clock.part("landmarks: the talking head's face mesh, spread and cost"):
        from benchmarks.landmark_spread import measure

        landmarks = measure(talking_frames)
    with clock.part("fapcodec: code and decode the estimates, 6 qualities"):
        coding = coding_results(estimate, frames, face)
    with clock.part("classic codecs: talking head"):
        classic = classic_results(reference, FPS, face)
    with clock.part("presets: talking head and real clips"):
        from benchmarks.presets import default_clips, preset_results, summary

        presets = preset_results(
            model,
            scene,
            frames,
            truth,
            default_clips(),
            preset_clip_frames,
            precise=summary(talking_results, results["table1"]),
        )
    points = [
        fapcodec_point(f"q{row['quality_db']:g}", row, row is default_row(coding))
        for row in coding["rows"]
    ]
    comparisons = {"talking": comparison("talking head (synthetic)", classic, points, None)}
    if clip is not None:
        with clock.part("clip: conform to CIF 12.5 Hz"):
            clip_reference = conform(clip, clip_frames)
            clip_face = facial_area_mask(clip_reference[0][0])
        with clock.part("clip: classic codecs"):
            clip_classic = classic_results(clip_reference, FPS, clip_face)
        with (
            clock.part("clip: fapcodec encode + decode (CLI)"),
            tempfile.TemporaryDirectory() as tmp,
        ):
            clip_fapcodec = fapcodec_on_clip(clip_reference, clip_face, Path(tmp))
        failure = clip_fapcodec.get("failure")
        clip_points = (
            [] if failure else [fapcodec_point(f"q{DEFAULT_QUALITY_DB:g}", clip_fapcodec, True)]
        )
        clip_result = comparison(
            f"{clip.name} ({len(clip_reference)} frames)", clip_classic, clip_points, failure
        )
        clip_result["fapcodec_cli"] = clip_fapcodec
        comparisons[clip.stem] = clip_result

    speed = speed_figures(talking_results, coding, classic)
    speed["landmark_milliseconds_per_frame"] = landmarks["milliseconds_per_frame"]
    write_json("landmark_spread.json", landmarks)
    write_json("analysis.json", results)
    write_json("coding.json", coding)
    plot_figure4(results["talking"], RESULTS / "figure4.png")
    for name, result in comparisons.items():
        write_json(f"comparison_{name}.json", result)
        plot_rd(result, RESULTS / f"rd_{name}.png")
    write_json("speed.json", {**speed, "bench_seconds_by_part": clock.seconds})
    write_json("presets.json", presets)

    print_analysis_table(results)
    print()
    print_table(coding)
    print()
    for result in comparisons.values():
        print_comparison(result)
    print_speed_table(speed, [r for name, r in comparisons.items() if name != "talking"])
    print()
    from benchmarks.presets import print_table as print_presets

    print_presets(presets)
    print()
    print("Time of each part of this bench")
    width = max(len(name) for name in clock.seconds)
    for name, seconds in clock.seconds.items():
        print(f"  {name:<{width}}  {seconds:6.1f} s")
    print(f"  {'total':<{width}}  {sum(clock.seconds.values()):6.1f} s")
    plots = ", ".join(["figure4.png", *(f"rd_{name}.png" for name in comparisons)])
    print(f"(results in {RESULTS}: *.json, {plots})")


def speed_figures(talking_results: dict, coding: dict, classic: dict) -> dict:
    """Speed at CIF on this machine, from the timings of the parts that ran anyway."""
    frames = talking_results["frames"]
    encode_seconds = (
        talking_results["analysis_seconds"]
        + coding["sensitivity_seconds"]
        + coding["coding_seconds"]
    )
    return {
        "frames": frames,
        "analysis_frames_per_second": talking_results["frames_per_second"],
        "encode_frames_per_second": frames / encode_seconds,
        "decode_y4m_frames_per_second": coding["decode_y4m_frames_per_second"],
        "decode_mp4_frames_per_second": coding["decode_mp4_frames_per_second"],
        # Linux reports ru_maxrss in KiB: the resident peak of the whole bench process
        "peak_rss_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
        "classic_encode_frames_per_second": {
            label: float(np.mean([p["encode_frames_per_second"] for p in result["points"]]))
            for label, result in classic.items()
        },
    }


def print_speed_table(speed: dict, clip_comparisons: list[dict]) -> None:
    print(f"Speed at CIF on this machine (talking head, {speed['frames']} frames)")
    rows = [
        ("fapcodec analysis (all FAPs)", speed["analysis_frames_per_second"]),
        ("fapcodec encode (analysis + steps + coding)", speed["encode_frames_per_second"]),
        ("fapcodec decode (render + y4m)", speed["decode_y4m_frames_per_second"]),
        ("fapcodec decode (render + mp4)", speed["decode_mp4_frames_per_second"]),
    ]
    rows += [
        (f"{label} encode, mean over its sweep", fps)
        for label, fps in speed["classic_encode_frames_per_second"].items()
    ]
    for result in clip_comparisons:
        cli = result["fapcodec_cli"]
        for step in ("encode", "decode"):
            if f"{step}_frames_per_second" in cli:
                rows.append(
                    (f"fapcodec {step} CLI, {result['clip']}", cli[f"{step}_frames_per_second"])
                )
    width = max(len(r[0]) for r in rows)
    for name, fps in rows:
        print(f"  {name:<{width}}  {fps:8.2f} frames/s")
    memory = "peak memory, whole bench process (ru_maxrss)"
    print(f"  {memory:<{width}}  {speed['peak_rss_mib']:8.0f} MiB")
    landmark = "landmarks of a frame (face mesh and both irises)"
    print(f"  {landmark:<{width}}  {speed['landmark_milliseconds_per_frame']:8.1f} ms")
    for result in clip_comparisons:
        for step in ("encode", "decode"):
            if f"{step}_peak_rss_mib" in result["fapcodec_cli"]:
                name = f"peak memory, fapcodec {step} CLI (VmHWM)"
                print(
                    f"  {name:<{width}}  {result['fapcodec_cli'][f'{step}_peak_rss_mib']:8.0f} MiB"
                )


def print_analysis_table(results: dict) -> None:
    t1, tk = results["table1"], results["talking"]
    rows = [
        (
            "Table 1: mean error, 10 changed parameters",
            f"{t1['changed_mean_error_percent']:.3f} % of range",
            "<= 0.06 % (aim 0.03)",
        ),
        (
            "Table 1: largest error, unchanged FAPs",
            f"{t1['unchanged_max_error_percent']:.3f} % of range",
            "<= 0.1 %",
        ),
        (
            "Table 1: Cramer-Rao bound, changed / unchanged",
            f"{t1['cramer_rao']['changed_mean_std_percent']:.3f} / "
            f"{t1['cramer_rao']['unchanged_max_std_percent']:.3f} % (std)",
            "(benchmarks.bound)",
        ),
        (
            "Talking: median PSNR of re-rendered estimates",
            f"{tk['median_psnr_db']:.1f} dB",
            ">= 70 dB",
        ),
        (
            "Talking: first 10 / last 10 frames",
            f"{tk['first10_mean_psnr_db']:.1f} / {tk['last10_mean_psnr_db']:.1f} dB",
            "within 3 dB",
        ),
        (
            "Talking: global motion only, median PSNR",
            f"{tk['global_only_median_psnr_db']:.1f} dB",
            "(Figure 4)",
        ),
        ("Talking: mean FAP error", f"{tk['mean_fap_error_percent']:.2f} % of range", ""),
        ("Talking: mean translation error", f"{tk['mean_translation_error_mm']:.4f} mm", ""),
        ("Analysis speed at CIF", f"{tk['frames_per_second']:.2f} frames/s", ">= 12.5 (aim 25)"),
    ]
    rows += [
        (f"  time per frame: {stage}", f"{1000 * sec:.0f} ms", "")
        for stage, sec in tk["seconds_per_frame_by_stage"].items()
    ]
    width = max(len(r[0]) for r in rows)
    print(f"{'measure':<{width}}  {'result':<24}  target")
    for name, value, target in rows:
        print(f"{name:<{width}}  {value:<24}  {target}")
    print(f"(details: {RESULTS / 'analysis.json'}, plot: {RESULTS / 'figure4.png'})")


if __name__ == "__main__":
    main()
