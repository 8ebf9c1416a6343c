"""``make bench-real``: every real clip of a directory through fapcodec's own commands.

Per clip, exactly what the README's real-video table states: ``fapcodec encode CLIP --fps
12.5`` (conformed to CIF 12.5 Hz, defaults otherwise), then ``fapcodec report STREAM
--reference CLIP`` (the reference conformed as the encoder conformed its input; the facial
area is inside the decoded head's silhouette). Prints one table and writes
``benchmarks/results/real_video.json``. The clips default to ``../shared/clips`` next to
the repository.
"""

from __future__ import annotations

import argparse
import json
import re
import tempfile
import time
from pathlib import Path

from benchmarks.clip import CLI_TIMEOUT_SECONDS, FAPCODEC, run_measured

RESULTS = Path(__file__).parent / "results"
DEFAULT_CLIPS = Path(__file__).resolve().parents[2] / "shared" / "clips"
VIDEO_SUFFIXES = (".mp4", ".mov", ".mkv", ".webm", ".avi", ".y4m")
TARGET_PAYLOAD_KBIT, TARGET_FACIAL_DB = 0.6, 28.0  # issue 5's targets


def clip_results(clip: Path, workdir: Path) -> dict:
    """Encode and report ``clip`` with the CLI: its figures, or ``{"failure": reason}``."""
    stream, report = workdir / f"{clip.stem}.fapc", workdir / f"{clip.stem}.json"
    commands = {
        "encode": ["encode", str(clip), "--fps", "12.5", "-o", str(stream)],
        "report": ["report", str(stream), "--reference", str(clip), "--json", str(report)],
    }
    outputs, seconds = {}, {}
    for step, command in commands.items():
        start = time.perf_counter()
        run = run_measured([str(FAPCODEC), *command, "--quiet"], workdir / f"{step}.log")
        seconds[step] = time.perf_counter() - start
        if run.returncode is None:
            return {"failure": f"{step} took more than {CLI_TIMEOUT_SECONDS} s"}
        if run.returncode != 0:
            lines = run.output.strip().splitlines() or ["no message"]
            return {"failure": f"{step}: exit {run.returncode}, {lines[-1]}"}
        outputs[step] = run.output
    figures = json.loads(report.read_text())
    held = re.search(r"held (\d+) frames?", outputs["encode"])
    found = re.search(r"found the face again in (\d+) frames?", outputs["encode"])
    return {
        "frames": figures["frames"],
        "held_frames": int(held.group(1)) if held else 0,
        "reacquired_frames": int(found.group(1)) if found else 0,
        "payload_kbit_per_s": figures["payload_kbit_per_s"],
        "total_kbit_per_s": figures["total_kbit_per_s"],
        "facial_psnr_mean_db": figures["quality"]["face_psnr_mean_db"],
        "psnr_mean_db": figures["quality"]["psnr_mean_db"],
        "encode_seconds": seconds["encode"],
    }


def print_table(results: dict[str, dict]) -> None:
    print("Real clips at CIF 12.5 Hz, fapcodec defaults: encode, then report --reference")
    print(
        f"{'clip':28} {'frames':>6} {'held':>4} {'found':>5} {'payload kbit/s':>14} "
        f"{'total kbit/s':>12} {'facial dB':>9} {'full dB':>7} {'encode s':>8}  target"
    )
    for name, r in results.items():
        if "failure" in r:
            print(f"{name:28} failed: {r['failure']}")
            continue
        met = (
            r["payload_kbit_per_s"] <= TARGET_PAYLOAD_KBIT
            and r["facial_psnr_mean_db"] >= TARGET_FACIAL_DB
        )
        print(
            f"{name:28} {r['frames']:6d} {r['held_frames']:4d} {r['reacquired_frames']:5d} "
            f"{r['payload_kbit_per_s']:14.3f} "
            f"{r['total_kbit_per_s']:12.2f} {r['facial_psnr_mean_db']:9.2f} "
            f"{r['psnr_mean_db']:7.2f} {r['encode_seconds']:8.1f}  {'met' if met else '-'}"
        )
    print(
        f"target: payload <= {TARGET_PAYLOAD_KBIT} kbit/s with facial PSNR >= "
        f"{TARGET_FACIAL_DB} dB (the paper: 26.4 dB at 0.57 kbit/s)"
    )


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.real_video", description=__doc__)
    parser.add_argument("--clips", type=Path, default=DEFAULT_CLIPS, help="directory of clips")
    args = parser.parse_args(argv)
    clips = sorted(p for p in args.clips.glob("*") if p.suffix.lower() in VIDEO_SUFFIXES)
    if not clips:
        raise SystemExit(f"no video clips in {args.clips}")
    results = {}
    with tempfile.TemporaryDirectory() as tmp:
        for clip in clips:
            results[clip.stem] = clip_results(clip, Path(tmp))
    print_table(results)
    RESULTS.mkdir(exist_ok=True)
    path = RESULTS / "real_video.json"
    path.write_text(json.dumps(results, indent=2) + "\n")
    print(f"(results in {path})")


if __name__ == "__main__":
    main()
