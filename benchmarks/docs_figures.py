"""``make docs-figures``: the README's real-video tables, rendered from the bench's JSON.

The tables sit in README.md between :data:`BEGIN` and :data:`END`; this rewrites that
region from ``benchmarks/results/real_video.json`` (``make bench-real``) and nothing
else, so the figures in the README are the ones the bench wrote.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from benchmarks.real_video import FAPCODEC_ROW, FLOOR, LOWEST_RATE, RESULTS

BEGIN = "<!-- bench-real:begin (make docs-figures writes this region) -->"
END = "<!-- bench-real:end -->"
README = Path(__file__).resolve().parents[1] / "README.md"


def _db(value: float | None) -> str:
    return "-" if value is None else f"{value:.1f}"


def _gain(value: float | None) -> str:
    return "-" if value is None else f"{value:+.1f}"


def _clip_cell(name: str, r: dict) -> str:
    notes = []
    if r["held_frames"]:
        notes.append(f"{r['held_frames']} held")
    if r["reacquired_frames"]:
        notes.append(f"found again in {r['reacquired_frames']}")
    return name + (f" ({', '.join(notes)})" if notes else "")


def markdown_tables(results: dict[str, dict]) -> str:
    """Two markdown tables of ``real_video.json``'s figures: rates and face-box PSNR, then
    full-frame and changed-pixel PSNR; a failed clip is one row saying why."""
    x265, av1 = (f"{name} crf {_crf(results, name)}" for name in LOWEST_RATE)
    first = [
        f"| clip | frames | fapcodec payload / total kbit/s | facial dB (face box) | floor dB "
        f"| {x265}: dB @ inter / total kbit/s | {av1}: dB @ inter / total kbit/s "
        "| silhouette dB |",
        "|---|---|---|---|---|---|---|---|",
    ]
    second = [
        "| clip | full frame dB: fapcodec / floor / x265 / AV1 | changed pixels "
        "| at them, dB: fapcodec / floor / x265 / AV1 | gain over floor: fapcodec / x265 / AV1 |",
        "|---|---|---|---|---|",
    ]
    videos = (FAPCODEC_ROW, FLOOR, *LOWEST_RATE)
    for name, r in results.items():
        if "failure" in r:
            first.append(f"| {name} | failed: {r['failure']} | | | | | | |")
            continue
        f = r[FAPCODEC_ROW]
        classic = [
            f"{_db(r[c]['facial_psnr_db'])} @ {r[c]['inter_kbit_per_s']:.2f} / "
            f"{r[c]['total_kbit_per_s']:.2f}"
            for c in LOWEST_RATE
        ]
        first.append(
            f"| {_clip_cell(name, r)} | {r['frames']} | {r['payload_kbit_per_s']:.3f} / "
            f"{r['total_kbit_per_s']:.2f} | **{_db(f['facial_psnr_db'])}** | "
            f"{_db(r[FLOOR]['facial_psnr_db'])} | {classic[0]} | {classic[1]} | "
            f"{_db(f['silhouette_psnr_db'])} |"
        )
        share = r["changed_pixel_share"]
        second.append(
            f"| {name} | {' / '.join(_db(r[v]['psnr_db']) for v in videos)} | "
            f"{'-' if share is None else f'{100 * share:.1f} %'} | "
            f"{' / '.join(_db(r[v]['changed_psnr_db']) for v in videos)} | "
            + " / ".join(_gain(r[v]["changed_gain_over_floor_db"]) for v in videos if v != FLOOR)
            + " |"
        )
    return "\n".join([*first, "", *second]) + "\n"


def _crf(results: dict[str, dict], name: str) -> str:
    crfs = sorted({r[name]["crf"] for r in results.values() if "failure" not in r})
    return "/".join(str(c) for c in crfs) or "?"


def replace_region(text: str, content: str, begin: str = BEGIN, end: str = END) -> str:
    """``text`` with what lies between the lines ``begin`` and ``end`` replaced by
    ``content``; ValueError unless each marker is there exactly once, in that order."""
    counts = (text.count(begin), text.count(end))
    if counts != (1, 1):
        raise ValueError(f"the markers must each occur once: {counts[0]} and {counts[1]} times")
    start, stop = text.index(begin), text.index(end)
    if stop < start:
        raise ValueError("the end marker comes before the begin marker")
    body = content.rstrip("\n")
    return f"{text[:start]}{begin}\n{body}\n{end}{text[stop + len(end) :]}"


def update_readme(results_path: Path, readme_path: Path) -> bool:
    """Rewrite ``readme_path``'s region from ``results_path``; whether the text changed."""
    results = json.loads(results_path.read_text())
    old = readme_path.read_text()
    new = replace_region(old, markdown_tables(results))
    if new != old:
        readme_path.write_text(new)
    return new != old


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.docs_figures", description=__doc__)
    parser.add_argument("--results", type=Path, default=RESULTS / "real_video.json")
    parser.add_argument("--readme", type=Path, default=README)
    args = parser.parse_args(argv)
    if not args.results.is_file():
        raise SystemExit(f"{args.results} is absent: run make bench-real first")
    changed = update_readme(args.results, args.readme)
    print(f"{args.readme}: {'rewrote' if changed else 'already showed'} {args.results.name}")


if __name__ == "__main__":
    main()
