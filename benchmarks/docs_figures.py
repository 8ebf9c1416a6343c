"""``make docs-figures``: the figures of README.md and docs/*.md, from ``benchmarks/results``.

A document holds a generated table between two marker comments, each on a line of its
own::

    <!-- figures:NAME -->
    ...generated markdown, replaced on every run...
    <!-- /figures:NAME -->

:data:`RENDERERS` maps each NAME to a function that takes the results (``Results``: the
JSON files of ``benchmarks/results`` by file name) and returns the markdown between the
markers. A region whose JSON file is missing keeps what it holds and is reported; a
region whose NAME has no renderer is reported and makes the command fail. To add a table,
write a renderer and add it to :data:`RENDERERS`. ``make bench`` ends with this command.
"""

from __future__ import annotations

import argparse
import json
import re
import statistics
import sys
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path

from benchmarks.real_video import FAPCODEC_ROW, FLOOR, LOWEST_RATE, expression_cell
from fapcodec.synthesis import TABLE1

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "benchmarks" / "results"
PAPER_PAYLOAD_KBIT_PER_S = 0.57

# markers stand on lines of their own (a marker quoted in a sentence is no marker)
REGION = re.compile(
    r"^(?P<open><!-- figures:(?P<name>[A-Za-z0-9_-]+) -->\n)"
    r"(?P<body>.*?)"
    r"^(?P<close><!-- /figures:(?P=name) -->)$",
    re.DOTALL | re.MULTILINE,
)
MARKER = re.compile(r"^<!-- (/?)figures:([A-Za-z0-9_-]+) -->$", re.MULTILINE)


class MissingResultsError(Exception):
    """A renderer asked for a results file that does not exist."""

    def __init__(self, name: str) -> None:
        super().__init__(name)
        self.name = name


class Results:
    """The JSON files of a results directory, read on demand by file name."""

    def __init__(self, directory: Path) -> None:
        self.directory = Path(directory)
        self._cache: dict[str, dict] = {}

    def __getitem__(self, name: str) -> dict:
        if name not in self._cache:
            path = self.directory / name
            if not path.is_file():
                raise MissingResultsError(name)
            self._cache[name] = json.loads(path.read_text())
        return self._cache[name]

    def matching(self, pattern: str) -> dict[str, dict]:
        """Every file matching the glob ``pattern``, by file name, sorted by name."""
        return {p.name: self[p.name] for p in sorted(self.directory.glob(pattern))}


Renderer = Callable[[Results], str]


def table(header: Iterable[str], rows: Iterable[Iterable[str]]) -> str:
    header = list(header)
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return "\n".join(lines) + "\n"


def default_row(coding: dict) -> dict:
    return next(r for r in coding["rows"] if r["quality_db"] == coding["default_quality_db"])


def table1_errors(t1: dict) -> dict[int, float]:
    """Error of each changed Table 1 parameter, in % of range."""
    return {f: 100 * abs(t1["estimates"][f"fap{f}"] - v) for f, v in TABLE1.items()}


def largest_fap_errors(talking: dict, count: int = 3) -> str:
    faps = {c: e for c, e in talking["mean_abs_error"].items() if c.startswith("fap")}
    worst = sorted(faps, key=faps.get, reverse=True)[:count]
    return ", ".join(f"FAP {c[3:]}: {100 * faps[c]:.1f} %" for c in worst)


def render_summary(results: Results) -> str:
    """README: fapcodec on the talking head next to the paper's figures."""
    analysis, coding, speed = (
        results["analysis.json"],
        results["coding.json"],
        results["speed.json"],
    )
    t1, tk = analysis["table1"], analysis["talking"]
    row, low = default_row(coding), coding["rows"][0]
    errors = table1_errors(t1)
    corners = [errors[12], errors[13]]
    others = [e for f, e in errors.items() if f not in (12, 13)]
    return table(
        ["", "fapcodec", "paper"],
        [
            [
                "FAP payload",
                f"{row['payload_kbit_per_s']:.3f} kbit/s at {row['psnr_mean_db']:.1f} dB decoded "
                f"PSNR, {row['facial_psnr_mean_db']:.1f} dB facial (`--quality "
                f"{low['quality_db']:g}`: {low['payload_kbit_per_s']:.3f} kbit/s at "
                f"{low['psnr_mean_db']:.1f} dB)",
                f"{PAPER_PAYLOAD_KBIT_PER_S} kbit/s",
            ],
            [
                "re-rendered analysis estimates, median PSNR",
                f"{tk['median_psnr_db']:.1f} dB (first / last 10 frames "
                f"{tk['first10_mean_psnr_db']:.1f} / {tk['last10_mean_psnr_db']:.1f} dB)",
                "about 70 dB",
            ],
            [
                "Table 1 pair, mean error of the 10 changed parameters",
                f"{t1['changed_mean_error_percent']:.3f} % of range (the lip corners 12, 13: "
                f"{corners[0]:.2f} and {corners[1]:.2f} %; the other eight "
                f"{sum(others) / len(others):.2f} %); largest unchanged "
                f"{t1['unchanged_max_error_percent']:.1f} %",
                "0.06 %; 0.1 %",
            ],
            [
                "analysis speed at CIF",
                f"{speed['analysis_frames_per_second']:.2f} frames/s",
                "-",
            ],
            [
                "decoding to y4m / mp4 at CIF",
                f"{speed['decode_y4m_frames_per_second']:.0f} / "
                f"{speed['decode_mp4_frames_per_second']:.0f} frames/s",
                "-",
            ],
        ],
    )


def _needed(cell: dict) -> str:
    """One codec's rate for fapcodec's facial PSNR, with its ratio to fapcodec's rate."""
    if cell["ratio"] is None:
        return cell["text"]
    ratio = f"{cell['ratio']:.0f}" if cell["ratio"] >= 10 else f"{cell['ratio']:.1f}"
    if cell["upper_bound"]:
        return f"at most {cell['kbit_per_s']:.2f} (<= {ratio}x)"
    return f"{cell['kbit_per_s']:.2f} ({ratio}x)"


def render_comparison(results: Results) -> str:
    """README: the rate each classic codec needs for fapcodec's facial PSNR, one row per
    ``comparison_*.json`` (the talking head; ``make bench CLIP=path`` adds a clip)."""
    comparisons = results.matching("comparison_*.json")
    if "comparison_talking.json" not in comparisons:
        raise MissingResultsError("comparison_talking.json")
    ordered = [comparisons.pop("comparison_talking.json"), *comparisons.values()]
    labels = list(ordered[0]["classic"])
    rows = []
    for result in ordered:
        match = result["to_match_fapcodec"]
        if match is None:
            failure = result["fapcodec_failure"] or "no default stream"
            rows.append([result["clip"], f"failed ({failure})", *["" for _ in labels]])
            continue
        point = next(p for p in result["fapcodec"] if p["default"])
        cells = [
            f"{_needed(match['codecs'][label]['inter'])} inter, "
            f"{_needed(match['codecs'][label]['total'])} total"
            for label in labels
        ]
        rows.append(
            [
                f"{result['clip']}, {match['facial_psnr_db']:.1f} dB facial",
                f"{point['inter_kbit_per_s']:.3f} kbit/s payload, "
                f"{point['total_kbit_per_s']:.3f} total",
                *cells,
            ]
        )
    settings = [ordered[0]["classic"][label]["settings"] for label in labels]
    header = [
        "clip (CIF 12.5 Hz)",
        "fapcodec",
        *(f"{label} (kbit/s, x fapcodec)" for label in labels),
    ]
    return (
        table(header, rows)
        + "\nSettings: "
        + "; ".join(f"{label}: `{s}`" for label, s in zip(labels, settings, strict=True))
        + ".\n"
    )


def render_analysis(results: Results) -> str:
    """docs/ANALYSIS.md: the paper's two synthetic experiments at CIF."""
    analysis = results["analysis.json"]
    t1, tk = analysis["table1"], analysis["talking"]
    est = t1["estimates"]
    errors = table1_errors(t1)
    others = [e for f, e in errors.items() if f not in (12, 13)]
    bound = t1["cramer_rao"]

    def values(*faps: int) -> str:
        return ", ".join(f"{est[f'fap{f}']:.4f}" for f in faps)

    def truths(*faps: int) -> str:
        return ", ".join(f"{TABLE1[f]:g}" for f in faps)

    stages = ", ".join(
        f"{name} {seconds:.2f} s" for name, seconds in tk["seconds_per_frame_by_stage"].items()
    )
    translation = ", ".join(f"{v:.4f}" for v in t1["translation_error_mm"])
    rows = [
        [
            "Table 1 pair: mean error of the 10 changed parameters",
            f"{t1['changed_mean_error_percent']:.3f} % of range (the 8 besides the lip "
            f"corners: {sum(others) / len(others):.3f} %, largest {max(others):.3f} %)",
            "0.06 %",
        ],
        [
            f"Table 1 pair: head pitch, yaw, roll 48-50 ({truths(48, 49, 50)})",
            values(48, 49, 50),
            "",
        ],
        [
            f"Table 1 pair: jaw 3 ({truths(3)}); eyelids 19, 20 ({truths(19, 20)})",
            f"{values(3)}; {values(19, 20)}",
            "",
        ],
        [f"Table 1 pair: brows 35, 36 ({truths(35, 36)})", values(35, 36), ""],
        [f"Table 1 pair: lip corners 12, 13 ({truths(12, 13)})", values(12, 13), ""],
        [
            "Table 1 pair: largest error of an unchanged FAP; translation error x, y, z",
            f"{t1['unchanged_max_error_percent']:.2f} % of range; {translation} mm",
            "0.1 %",
        ],
        [
            "Table 1 pair: Cramer-Rao bound (`benchmarks.bound`), std",
            f"{bound['changed_mean_std_percent']:.3f} % of range on average over the changed "
            f"ones; the largest of an unchanged one {bound['unchanged_max_std_percent']:.2f} %",
            "",
        ],
        [
            f"talking head, {tk['frames']} frames: median PSNR of the re-rendered estimates",
            f"{tk['median_psnr_db']:.1f} dB (over the frames that differ from the input)",
            "about 70 dB",
        ],
        [
            "talking head: first 10 / last 10 frames",
            f"{tk['first10_mean_psnr_db']:.1f} / {tk['last10_mean_psnr_db']:.1f} dB (frames "
            "1-10: frame 0 re-renders identically and is left out)",
            "within 3 dB",
        ],
        [
            "talking head, global motion only (Figure 4)",
            f"{tk['global_only_median_psnr_db']:.1f} dB median",
            "",
        ],
        [
            "talking head: mean FAP error; mean translation error",
            f"{tk['mean_fap_error_percent']:.2f} % of range (largest: {largest_fap_errors(tk)}); "
            f"{tk['mean_translation_error_mm']:.4f} mm",
            "",
        ],
        [
            "speed at CIF",
            f"{tk['frames_per_second']:.2f} frames/s, {tk['steps_per_frame']:.0f} steps a frame "
            f"(per frame: {stages})",
            "12.5 frames/s",
        ],
    ]
    return table(["measure", "result", "paper / target"], rows)


def render_coding(results: Results) -> str:
    """docs/FORMAT.md: rate and decoded quality at each ``--quality`` setting."""
    coding = results["coding.json"]
    rows = []
    for row in coding["rows"]:
        default = row["quality_db"] == coding["default_quality_db"]
        quality = f"**{row['quality_db']:g}** (default)" if default else f"{row['quality_db']:g}"
        payload = f"{row['payload_kbit_per_s']:.3f} kbit/s"
        psnr = f"{row['psnr_mean_db']:.1f}"
        rows.append(
            [
                quality,
                f"**{payload}**" if default else payload,
                f"{row['total_kbit_per_s']:.3f} kbit/s",
                str(row["coded_parameters"]),
                f"{row['entropy_bits_per_frame']:.1f} / {row['huffman_bits_per_frame']:.1f} "
                "bits/frame",
                f"{f'**{psnr}**' if default else psnr} / {row['psnr_min_db']:.1f} dB",
                f"{row['facial_psnr_mean_db']:.1f} dB",
                "yes" if row["reconstruction_exact"] else "**no**",
            ]
        )
    header = [
        "--quality",
        "FAP payload",
        "total",
        "coded parameters",
        "symbols: entropy / Huffman",
        "decoded PSNR mean / worst",
        "facial",
        "exact",
    ]
    return (
        table(header, rows)
        + f"\n{coding['frames']} frames {coding['size']} at {coding['fps']:g} Hz. Unquantised, "
        f"the analysis' estimates render at {coding['analysis_psnr_mean_db']:.1f} dB mean PSNR "
        f"(worst {coding['analysis_psnr_min_db']:.1f} dB, facial "
        f"{coding['analysis_facial_psnr_mean_db']:.1f} dB). Decoding the default stream at "
        f"{coding['size']}: {coding['decode_y4m_frames_per_second']:.0f} frames/s to y4m, "
        f"{coding['decode_mp4_frames_per_second']:.0f} to mp4.\n"
    )


def render_speed(results: Results) -> str:
    """README: speed at CIF and the time of the bench itself, on the machine of the run."""
    speed = results["speed.json"]
    rows = [
        ["fapcodec analysis (all FAPs)", f"{speed['analysis_frames_per_second']:.2f} frames/s"],
        [
            "fapcodec encode (analysis, steps, coding)",
            f"{speed['encode_frames_per_second']:.2f} frames/s",
        ],
        ["fapcodec decode to y4m", f"{speed['decode_y4m_frames_per_second']:.1f} frames/s"],
        ["fapcodec decode to mp4", f"{speed['decode_mp4_frames_per_second']:.1f} frames/s"],
    ]
    rows += [
        [f"{label} encode, mean over its sweep", f"{fps:.1f} frames/s"]
        for label, fps in speed["classic_encode_frames_per_second"].items()
    ]
    rows.append(["peak memory of the bench process", f"{speed['peak_rss_mib']:.0f} MiB"])
    if "landmark_milliseconds_per_frame" in speed:
        rows.append(
            [
                "landmarks of a frame (face mesh, both irises; target 10 ms)",
                f"{speed['landmark_milliseconds_per_frame']:.1f} ms",
            ]
        )
    parts = speed.get("bench_seconds_by_part", {})
    if parts:
        rows.append(["`make bench` itself", f"{sum(parts.values()) / 60:.1f} minutes"])
    return table(["talking head, CIF", "speed"], rows)


def _setting(value) -> str:
    return f"{value:g}" if isinstance(value, float) else str(value)


def _fixed_seconds(clip: dict) -> float:
    """What a clip's encode spends outside its analysed frames (frame 0's fit and intra
    picture before them; the quantiser's sensitivities, the surround's reach and the
    coding after them): the encode's time less the analysis' of frames 1 on."""
    frames = clip["frames"]
    encode = frames / clip["encode_frames_per_second"]
    return encode - (frames - 1) / clip["analysis_frames_per_second"]


def _against_precise(preset: dict, reference: dict, clips: list[str]) -> str:
    """The mean and the worst of a preset's face box less ``precise``'s over the clips."""
    shortfall = {
        c: preset["clips"][c]["facial_psnr_db"] - reference[c]["facial_psnr_db"]
        for c in clips
        if c in preset["clips"] and c in reference
    }
    if not shortfall:
        return "-"
    worst = min(shortfall, key=shortfall.get)
    mean = statistics.fmean(shortfall.values())
    return f"{mean:+.2f} dB, {shortfall[worst]:+.2f} dB ({worst})"


def _median_speeds(clips: dict) -> tuple[float, float]:
    """The analysis' and the encode's frames/s, each the median over the clips."""
    analysis = statistics.median(c["analysis_frames_per_second"] for c in clips.values())
    encode = statistics.median(c["encode_frames_per_second"] for c in clips.values())
    return analysis, encode


def _median_ratio(clips: dict, reference: dict, key: str) -> float:
    """The median over the clips both measured of ``clips``' figure ``key`` over
    ``reference``'s."""
    return statistics.median(clips[c][key] / reference[c][key] for c in clips if c in reference)


def render_presets_summary(results: Results) -> str:
    """README: per preset, its speed on the real clips against ``precise``'s (the median
    over the clips of each clip's ratio) and its face box's shortfall from it."""
    presets = results["presets.json"]["presets"]
    clips = sorted({c for p in presets.values() for c in p["clips"]})
    reference = presets.get("precise", {}).get("clips", {})
    header = [
        "preset",
        "real clips, frames/s: analysis (encode), median",
        "times `precise`'s: analysis (encode)",
        "face box against `precise`: mean, worst",
    ]
    rows = []
    for name, p in presets.items():
        own = p["clips"]
        if not own:
            continue
        speed = "-"
        if name != "precise" and any(c in reference for c in own):
            speed = (
                f"{_median_ratio(own, reference, 'analysis_frames_per_second'):.1f} "
                f"({_median_ratio(own, reference, 'encode_frames_per_second'):.1f})"
            )
        rows.append(
            [
                f"`{name}`",
                "{:.2f} ({:.2f})".format(*_median_speeds(own)),
                speed,
                _against_precise(p, reference, clips) if name != "precise" else "-",
            ]
        )
    return table(header, rows)


def render_fast_variants(results: Results) -> str:
    """docs/ANALYSIS.md: the variants ``fast`` was chosen over (fast_variants.json) and
    ``fast`` itself (presets.json), each one's face box against ``precise``'s, on clips of
    one length. No speed: the two files are runs apart, and the machine's load moves a
    run's frames/s by more than the variants differ (their renders a frame tell)."""
    measured = results["fast_variants.json"]
    presets = results["presets.json"]
    if measured["clip_frames"] != presets["clip_frames"]:
        raise ValueError(
            f"fast_variants.json's clips hold {measured['clip_frames']} frames, "
            f"presets.json's {presets['clip_frames']}: run both on clips of one length"
        )
    reference = presets["presets"]["precise"]["clips"]
    rows = {**measured["variants"], "`fast`": presets["presets"]["fast"]}
    header = ["`fast` variant", "face box against `precise`: mean, worst"]
    lines = [
        [name, _against_precise(variant, reference, sorted(variant["clips"]))]
        for name, variant in rows.items()
    ]
    return table(header, lines)


def render_presets(results: Results) -> str:
    """README and docs/ANALYSIS.md: the analysis presets side by side (presets.json): per
    preset its speed and synthetic figures and how far its face box falls from
    ``precise``'s, then every clip's face box and speed under each preset."""
    figures = results["presets.json"]
    presets = figures["presets"]
    clips = sorted({c for p in presets.values() for c in p["clips"]})
    reference = presets.get("precise", {}).get("clips", {})
    header = ["preset", "changes", "talking head: frames/s", "Table 1", "re-render median"]
    header += [
        "real clips: frames/s (encode; its fixed cost), median",
        "face box against `precise`: mean, worst",
    ]
    rows = []
    for name, p in presets.items():
        t = p["talking"]
        changes = ", ".join(f"{k}={_setting(v)}" for k, v in p["settings"].items())
        speed = "-"
        if p["clips"]:
            fixed = statistics.median(_fixed_seconds(c) for c in p["clips"].values())
            analysis, encode = _median_speeds(p["clips"])
            speed = f"{analysis:.2f} ({encode:.2f}; {fixed:.1f} s fixed)"
        against = _against_precise(p, reference, clips) if name != "precise" else "-"
        rows.append(
            [
                f"`{name}`",
                changes or "none (the paper's analysis)",
                f"{t['frames_per_second']:.2f} ({t['steps_per_frame']:.1f} steps)",
                f"{t['table1_mean_error_percent']:.3f} %",
                f"{t['median_psnr_db']:.1f} dB",
                speed,
                against,
            ]
        )
    clip_rows = []
    for clip in clips:
        row = [clip]
        for p in presets.values():
            c = p["clips"].get(clip)
            row.append(
                f"{c['facial_psnr_db']:.2f} dB, {c['analysis_frames_per_second']:.2f} "
                f"({c['encode_frames_per_second']:.2f})"
                if c
                else "-"
            )
        clip_rows.append(row)
    stages = sorted(
        {k for p in presets.values() for k in p["talking"]["seconds_per_frame_by_stage"]}
    )
    time_rows = [
        [f"`{name}`"]
        + [f"{1000 * p['talking']['seconds_per_frame_by_stage'].get(k, 0.0):.0f}" for k in stages]
        for name, p in presets.items()
    ]

    def decoding(key: str) -> list[float]:
        return [c[key] for p in presets.values() for c in p["clips"].values() if key in c]

    end_to_end, steady = (
        decoding("decode_frames_per_second"),
        decoding("decode_steady_frames_per_second"),
    )
    decode_note = (
        f"Decoding these streams to y4m (pooled over every preset's): median "
        f"{statistics.median(end_to_end):.1f} frames/s end to end, slowest "
        f"{min(end_to_end):.1f}"
        if end_to_end
        else ""
    )
    if steady:
        decode_note += (
            f"; once the scene is built (its photo, surround and mouth pictures, once a "
            f"stream), median {statistics.median(steady):.1f}, slowest {min(steady):.1f}"
        )
    decode_note += ". " if decode_note else ""
    clip_note = (
        f"\nTalking head: {figures['talking_frames']} frames at CIF. Real clips: the first "
        f"{figures['clip_frames']} frames of each at CIF 12.5 Hz; frames/s of the analysis "
        "after frame 0 and (in brackets) of the encode end to end, with what the encode "
        "spends outside the analysed frames (frame 0's fit and intra picture, the "
        "quantiser's sensitivities, the surround's reach, the coding): a longer clip "
        "spends the same; facial PSNR: luma in the "
        f"reference's face box, mean over frames. {decode_note}Per clip, face box, "
        "frames/s (encode):\n\n"
    )
    time_note = "\nWhere the talking head's time goes, ms a frame:\n\n"
    clip_header = ["clip", *(f"`{name}`" for name in presets)]
    return (
        table(header, rows)
        + clip_note
        + table(clip_header, clip_rows)
        + time_note
        + table(["preset", *stages], time_rows)
    )


# --- make bench-real's clips (real_video.json)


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
    if r.get("mouth_pictures"):
        pictures = r["mouth_pictures"]
        notes.append(f"{pictures} mouth picture{'' if pictures == 1 else 's'}")
    return name + (f" ({', '.join(notes)})" if notes else "")


def real_video_tables(results: dict[str, dict]) -> str:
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
    third = expression_table(results)
    return "\n".join([*first, "", *second, *(["", *third] if third else [])]) + "\n"


def expression_table(results: dict[str, dict]) -> list[str]:
    """The expression-fidelity rows (mouth and eye opening: correlation / mean absolute
    difference per codec), or nothing where the results hold none."""
    coded = (FAPCODEC_ROW, *LOWEST_RATE)
    clips = {
        n: r for n, r in results.items() if "failure" not in r and "expression" in r[FAPCODEC_ROW]
    }
    if not clips:
        return []
    header = " | ".join(f"{c} mouth | {c} eyes" for c in coded)
    rows = [f"| clip | {header} |", "|---" * (1 + 2 * len(coded)) + "|"]
    for name, r in clips.items():
        cells = " | ".join(
            expression_cell(r[c], opening)
            for c in coded
            for opening in ("mouth_opening", "eye_opening")
        )
        rows.append(f"| {name} | {cells} |")
    return rows


def _crf(results: dict[str, dict], name: str) -> str:
    crfs = sorted({r[name]["crf"] for r in results.values() if "failure" not in r})
    return "/".join(str(c) for c in crfs) or "?"


def render_real_video(results: Results) -> str:
    return real_video_tables(results["real_video.json"])


def render_face_points(results: Results) -> str:
    """Facial PSNR (face box) and held frames with Haar's and with the mesh's face points."""
    haar, mesh = results["real_video.json"], results["real_video_mesh.json"]
    rows = []
    for name in haar:
        a, b = haar[name], mesh.get(name, {"failure": "not run"})
        cells = []
        for r in (a, b):
            if "failure" in r:
                cells += ["failed", "-"]
            else:
                cells += [_db(r[FAPCODEC_ROW]["facial_psnr_db"]), str(r["held_frames"])]
        rows.append([name, *cells])
    header = ["clip", "Haar: facial dB", "held", "mesh: facial dB", "held"]
    return table(header, rows)


def render_surround_reach(results: Results) -> str:
    """docs/ANALYSIS.md: the reach each clip's stream carries, and the PSNR of the whole
    picture and the face box at it and at the default reach (the same decoded parameters)."""
    rows = []
    for name, r in results["real_video.json"].items():
        surround = r.get("surround")
        if "failure" in r or not surround or surround["psnr_db"] is None:
            rows.append([name, "-", "-", "-", "-"])
            continue
        cells = []
        for key in ("facial_psnr_db", "psnr_db"):
            f = surround[key]
            cells.append(
                "-"
                if f is None
                else f"{f['default_reach']:.2f} -> {f['stream_reach']:.2f} "
                f"({f['stream_reach'] - f['default_reach']:+.2f})"
            )
        reach = f"{surround['followed']:.2f} + {surround['falloff']:.2f}"
        rows.append([name, reach, f"{surround['below']:.1f}", *cells])
    header = ["clip", "reach (radii)", "shorter below", "face box dB, default -> measured"]
    header.append("whole picture dB")
    return table(header, rows)


def render_landmark_rows(results: Results) -> str:
    """docs/ANALYSIS.md: over how many pixels each clip's decoded error inside the
    silhouette is correlated (what a landmark row is weighed against), and the lid gain
    measured on its frame 0."""
    rows = []
    for name, r in results["real_video.json"].items():
        pixels = None if "failure" in r else r[FAPCODEC_ROW].get("error_correlation_pixels")
        gain = None if "failure" in r else r.get("lid_gain")
        cells = ("-" if pixels is None else f"{pixels:.0f}", "-" if gain is None else f"{gain:.2f}")
        rows.append([name, *cells])
    return table(["clip", "error correlated over (pixels)", "lid gain"], rows)


def render_retexture(results: Results) -> str:
    """docs/ANALYSIS.md: the bound of new pictures of the person (retexture.json), beside
    x265's and AV1's figures of the same clips (real_video.json)."""
    real = results["real_video.json"]
    variants = ("stream", "every 25", "every 5")
    rows = []
    for name, r in results["retexture.json"].items():
        classic = real.get(name, {})

        def cell(figures: dict | None) -> str:
            if not figures or figures.get("facial_psnr_db") is None:
                return "-"
            gain = figures.get("changed_gain_over_floor_db")
            return f"{figures['facial_psnr_db']:.2f} (+{gain:.1f})" if gain is not None else "-"

        cells = [cell(r.get(v)) for v in variants]
        rows.append([name, *cells, *(cell(classic.get(c)) for c in LOWEST_RATE)])
    header = [
        "clip",
        "fapcodec's stream",
        "re-taken every 25 frames (2 s)",
        "every 5 (0.4 s)",
        *(f"{c} lowest rate" for c in LOWEST_RATE),
    ]
    return table(header, rows)


RENDERERS: dict[str, Renderer] = {
    "summary": render_summary,
    "comparison": render_comparison,
    "speed": render_speed,
    "analysis": render_analysis,
    "coding": render_coding,
    "real_video": render_real_video,
    "face_points": render_face_points,
    "presets": render_presets,
    "presets_summary": render_presets_summary,
    "fast_variants": render_fast_variants,
    "surround_reach": render_surround_reach,
    "landmark_rows": render_landmark_rows,
    "retexture": render_retexture,
}


@dataclass
class Report:
    """What a rewrite did: regions replaced, left for a missing file, or not known."""

    updated: list[str] = field(default_factory=list)
    missing: list[tuple[str, str]] = field(default_factory=list)  # (region, file)
    unknown: list[str] = field(default_factory=list)
    unmatched: list[str] = field(default_factory=list)  # markers without their pair

    @property
    def failed(self) -> bool:
        return bool(self.unknown or self.unmatched)


def rewrite(
    text: str, results: Results, renderers: dict[str, Renderer] | None = None
) -> tuple[str, Report]:
    """``text`` with every known region's content rendered afresh, and the report."""
    renderers = RENDERERS if renderers is None else renderers
    report = Report()

    def replace(match: re.Match) -> str:
        name = match["name"]
        if name not in renderers:
            report.unknown.append(name)
            return match[0]
        try:
            body = renderers[name](results)
        except MissingResultsError as missing:
            report.missing.append((name, missing.name))
            return match[0]
        report.updated.append(name)
        return match["open"] + body.rstrip("\n") + "\n" + match["close"]

    new = REGION.sub(replace, text)
    paired = {m.start() for m in REGION.finditer(text)} | {
        m.start("close") for m in REGION.finditer(text)
    }
    report.unmatched = [m[0] for m in MARKER.finditer(text) if m.start() not in paired]
    return new, report


def documents(root: Path) -> list[Path]:
    return [root / "README.md", *sorted((root / "docs").glob("*.md"))]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.docs_figures", description=__doc__)
    parser.add_argument("--results", type=Path, default=RESULTS, help="[benchmarks/results]")
    parser.add_argument("--root", type=Path, default=ROOT, help="where README.md and docs/ are")
    args = parser.parse_args(argv)
    results = Results(args.results)
    failed = False
    for path in documents(args.root):
        if not path.is_file():
            continue
        text = path.read_text()
        new, report = rewrite(text, results)
        if new != text:
            path.write_text(new)
        where = path.relative_to(args.root)
        for name in report.updated:
            print(f"{where}: figures:{name} rendered")
        for name, file in report.missing:
            print(f"{where}: figures:{name} left as it is: {args.results / file} is missing")
        for name in report.unknown:
            print(f"{where}: figures:{name} has no renderer (benchmarks/docs_figures.RENDERERS)")
        for marker in report.unmatched:
            print(f"{where}: {marker} has no matching marker")
        failed |= report.failed
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
