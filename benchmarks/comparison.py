"""fapcodec next to the classic codecs on one clip: the table, the ratio and the R-D plot.

fapcodec's points are its streams at the bench's quality settings (one, the default, for a
given clip); the classic codecs' curves come from ``benchmarks.classic``. Rates compare
like with like: fapcodec's FAP payload against the classic codecs' inter frames, and total
against total. The ratio that matters is the rate a classic codec needs, on its curve, to
reach the facial PSNR of fapcodec's default stream, divided by fapcodec's rate.
"""

from __future__ import annotations

from pathlib import Path

from benchmarks.classic import rates_to_match


def fapcodec_point(label: str, row: dict, default: bool) -> dict:
    """One fapcodec stream as a point of the comparison, from a ``coding_results`` row or
    the figures of a clip's stream (payload and total kbit/s, PSNR full and facial)."""
    return {
        "label": label,
        "default": default,
        "inter_kbit_per_s": row["payload_kbit_per_s"],
        "total_kbit_per_s": row["total_kbit_per_s"],
        "psnr_db": row["psnr_mean_db"],
        "facial_psnr_db": row["facial_psnr_mean_db"],
    }


def comparison(
    clip: str, classic: dict, fapcodec_points: list[dict], fapcodec_failure: str | None
) -> dict:
    """The JSON-ready comparison on ``clip``; ``fapcodec_failure`` says why fapcodec has no
    point (its points are then empty and there is no ratio)."""
    result = {
        "clip": clip,
        "classic": classic,
        "fapcodec": fapcodec_points,
        "fapcodec_failure": fapcodec_failure,
        "to_match_fapcodec": None,
    }
    default = next((p for p in fapcodec_points if p["default"]), None)
    if default is None:
        return result
    needed = rates_to_match(classic, default["facial_psnr_db"])
    result["to_match_fapcodec"] = {
        "facial_psnr_db": default["facial_psnr_db"],
        "codecs": {
            label: {
                kind: {
                    "kbit_per_s": rate.kbit_per_s,
                    "upper_bound": rate.upper_bound,
                    "text": rate.text(),
                    "ratio": None
                    if rate.kbit_per_s is None
                    else rate.kbit_per_s / default[f"{kind}_kbit_per_s"],
                }
                for kind, rate in kinds.items()
            }
            for label, kinds in needed.items()
        },
    }
    return result


def print_comparison(result: dict) -> None:
    print(f"Rate and quality on {result['clip']}: luma PSNR (mean over frames), full frame and")
    print("facial area (enlarged Haar face box of the first reference frame, fixed for the clip)")
    print(
        f"{'codec':<15} {'setting':>8} {'inter kbit/s':>13} {'total kbit/s':>13} "
        f"{'PSNR dB':>8} {'facial dB':>10}"
    )
    for point in result["fapcodec"]:
        mark = "*" if point["default"] else " "
        print(
            f"{'fapcodec':<15} {point['label'] + mark:>8} {point['inter_kbit_per_s']:>13.3f} "
            f"{point['total_kbit_per_s']:>13.3f} {point['psnr_db']:>8.2f} "
            f"{point['facial_psnr_db']:>10.2f}"
        )
    if result["fapcodec_failure"]:
        print(f"fapcodec: failed ({result['fapcodec_failure']})")
    for label, codec in result["classic"].items():
        for point in codec["points"]:
            print(
                f"{label:<15} {'crf ' + str(point['crf']):>8} {point['inter_kbit_per_s']:>13.2f} "
                f"{point['total_kbit_per_s']:>13.2f} {point['psnr_db']:>8.2f} "
                f"{point['facial_psnr_db']:>10.2f}"
            )
    print("fapcodec's inter column is its FAP payload; * its default quality")
    match = result["to_match_fapcodec"]
    if match is None:
        print()
        return
    default = next(p for p in result["fapcodec"] if p["default"])
    print()
    print(
        f"Rate each codec needs for fapcodec's facial PSNR on {result['clip']} "
        f"({match['facial_psnr_db']:.2f} dB at {default['inter_kbit_per_s']:.3f} kbit/s "
        f"payload, {default['total_kbit_per_s']:.3f} total)"
    )
    ratio = "x fapcodec"
    print(f"{'codec':<15} {'inter kbit/s':>13} {ratio:>11} {'total kbit/s':>13} {ratio:>11}")
    for label, kinds in match["codecs"].items():
        cells = []
        for kind in ("inter", "total"):
            needed = kinds[kind]
            ratio = "" if needed["ratio"] is None else f"{needed['ratio']:.1f}"
            if ratio and needed["upper_bound"]:
                ratio = "<= " + ratio
            cells.append(f"{needed['text']:>13} {ratio:>11}")
        print(f"{label:<15} " + " ".join(cells))
    print("('<=': the codec's lowest rate already exceeds that PSNR, so it needs at most this)")
    print()


def plot_rd(result: dict, path: Path) -> None:
    """Facial PSNR against the inter-frame rate (fapcodec: FAP payload), log rate axis."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.5), dpi=120)
    for label, codec in result["classic"].items():
        points = sorted(codec["points"], key=lambda p: p["inter_kbit_per_s"])
        ax.plot(
            [p["inter_kbit_per_s"] for p in points],
            [p["facial_psnr_db"] for p in points],
            marker="o",
            markersize=3,
            label=label,
        )
    if result["fapcodec"]:
        ax.scatter(
            [p["inter_kbit_per_s"] for p in result["fapcodec"]],
            [p["facial_psnr_db"] for p in result["fapcodec"]],
            marker="*",
            s=90,
            color="black",
            zorder=3,
            label="fapcodec (FAP payload)",
        )
    ax.set_xscale("log")
    ax.set_xlabel("kbit/s of inter frames (log scale)")
    ax.set_ylabel("facial-area luma PSNR [dB]")
    title = f"{result['clip']}, CIF 12.5 Hz"
    if result["fapcodec_failure"]:
        title += f" (fapcodec failed: {result['fapcodec_failure'][:40]})"
    ax.set_title(title)
    ax.grid(alpha=0.3, which="both")
    ax.legend()
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
