"""``make bench``: the analysis and the codec on the built-in synthetic sequences.

Prints the analysis table (accuracy, speed) and the coding table (rate, decoded PSNR,
decoding speed; ``benchmarks/coding.py``) and writes ``benchmarks/results/*.json``.
Everything is seeded and deterministic; the figures in README/docs come from this command.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from fapcodec.analysis.tracker import AnalysisSettings, Tracker, synthetic_luma, track
from fapcodec.model import load_model
from fapcodec.quality import psnr
from fapcodec.render.camera import Camera
from fapcodec.scene import Scene
from fapcodec.synthesis import TABLE1, table1, talking

RESULTS = Path(__file__).parent / "results"
TALKING_FRAMES = 100
FPS = 12.5


def render_luma(tracker: Tracker, values: np.ndarray) -> list[np.ndarray]:
    renderer = tracker.renderers[0]
    return [synthetic_luma(renderer.render(tracker.scene.vertices(v))) for v in values]


def table1_run(tracker: Tracker) -> dict:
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


def talking_run(tracker: Tracker, global_only_tracker: Tracker):
    """Track the talking head; returns the estimates, the input frames and the figures."""
    layout = tracker.scene.layout
    truth = talking(layout, TALKING_FRAMES, FPS)
    frames = render_luma(tracker, truth)
    tracker.timings.clear()
    start = time.perf_counter()
    estimate, reports = track(tracker, frames, truth[0])
    elapsed = time.perf_counter() - start
    rendered = render_luma(tracker, estimate)
    curve = [psnr(a, b) for a, b in zip(frames, rendered, strict=True)]
    finite = np.minimum(curve, 99.0)
    global_estimate, _ = track(global_only_tracker, frames, truth[0])
    global_curve = [
        psnr(a, b) for a, b in zip(frames, render_luma(tracker, global_estimate), strict=True)
    ]
    error = np.abs(estimate - truth)
    return (
        estimate,
        frames,
        {
            "frames": TALKING_FRAMES,
            "median_psnr_db": float(np.median(finite)),
            "first10_mean_psnr_db": float(finite[:10].mean()),
            "last10_mean_psnr_db": float(finite[-10:].mean()),
            "global_only_median_psnr_db": float(np.median(np.minimum(global_curve, 99.0))),
            "psnr_per_frame_db": [round(float(v), 2) for v in finite],
            "global_only_psnr_per_frame_db": [round(float(min(v, 99.0)), 2) for v in global_curve],
            "mean_abs_error": {c: float(error[:, i].mean()) for i, c in enumerate(layout.columns)},
            "mean_fap_error_percent": 100 * float(error[:, 3:].mean()),
            "mean_translation_error_mm": float(error[:, :3].mean()),
            "frames_per_second": TALKING_FRAMES / elapsed,
            "steps_per_frame": float(np.mean([sum(r.iterations) for r in reports])),
            "seconds_per_frame_by_stage": {
                k: v / TALKING_FRAMES for k, v in sorted(tracker.timings.items())
            },
        },
    )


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


def main() -> None:
    model = load_model()
    scene = Scene(model, Camera.for_size(352, 288))
    tracker = Tracker(scene, AnalysisSettings())
    global_only = Tracker(scene, AnalysisSettings(global_only=True))
    from benchmarks.coding import coding_results, print_table

    estimate, frames, talking_results = talking_run(tracker, global_only)
    results = {"table1": table1_run(tracker), "talking": talking_results}
    coding = coding_results(estimate, frames)
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / "analysis.json").write_text(json.dumps(results, indent=2) + "\n")
    (RESULTS / "coding.json").write_text(json.dumps(coding, indent=2) + "\n")
    plot_figure4(results["talking"], RESULTS / "figure4.png")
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
    print()
    print_table(coding)


if __name__ == "__main__":
    main()
