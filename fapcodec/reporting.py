"""What ``fapcodec info`` and ``fapcodec report`` show: the text of a stream's figures, the
decoded quality against a reference video, and the one-page plot.

The figures themselves come from ``fapcodec.coding.statistics`` (no GL). Only
:func:`reference_quality` renders (through ``fapcodec.pipeline.decoder.decoded_pictures``),
and only :func:`write_plot` needs matplotlib, imported when it is called.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path

import numpy as np

from fapcodec.coding import DecodedStream
from fapcodec.errors import InputError
from fapcodec.facial_area import face_box
from fapcodec.model import HeadModel
from fapcodec.params import PARAMETER_TABLE
from fapcodec.pipeline.decoder import decoded_pictures
from fapcodec.quality import differing, identical_count, mean_psnr, psnr
from fapcodec.render.surround import DEFAULT_REACH
from fapcodec.video import Video, rgb_to_yuv420

_NAMES = {spec.column: spec.name for spec in PARAMETER_TABLE}


def check_reference(stream: DecodedStream, reference: Video) -> None:
    """The reference must show the stream's pictures: same size, same number of frames."""
    camera = stream.header.camera
    frames = stream.header.frame_count
    differences = []
    if (reference.width, reference.height) != (camera.width, camera.height):
        differences.append(
            f"{reference.width}x{reference.height} pictures, the stream "
            f"{camera.width}x{camera.height}"
        )
    if reference.frame_count != frames:
        differences.append(f"{reference.frame_count} frames, the stream {frames}")
    if differences:
        raise InputError(
            f"reference {reference.path} does not match the stream: it has "
            + "; it has ".join(differences)
        )


def reference_quality(
    stream: DecodedStream,
    model: HeadModel,
    reference: Video,
    progress: Callable[[int], None] | None = None,
) -> dict:
    """Luma PSNR of every decoded frame against ``reference``: over the full frame, over the
    facial area (the reference's face box, ``fapcodec.facial_area``: the same pixels for
    every codec; None where the reference's frame 0 shows no face) and inside the decoded
    head model's silhouette (a region the decoder chose, so not for comparisons), with
    their means over the frames (a frame without silhouette has none and is left out of
    that mean). JSON-ready."""

    check_reference(stream, reference)
    full, face, boxed = [], [], []
    box = None
    # a container's frame count can be wrong: the frames actually there must match, too
    references = reference.frames_luma()
    for picture in decoded_pictures(stream, model):
        luma = next(references, None)
        if luma is None:
            raise InputError(f"reference {reference.path} ends after {len(full)} frames")
        if not full:
            box = _face_box_or_none(luma)
        shown = rgb_to_yuv420(picture.rgb)[0]  # the luma a decoded 8-bit video carries
        full.append(psnr(luma, shown))
        face.append(psnr(luma, shown, picture.face))
        if box is not None:
            x0, y0, x1, y1 = box
            boxed.append(psnr(luma[y0:y1, x0:x1], shown[y0:y1, x0:x1]))
        if progress:
            progress(1)
    if next(references, None) is not None:
        raise InputError(f"reference {reference.path} has more than {len(full)} frames")
    face_mean = mean_psnr(face)
    return {
        "reference": str(reference.path),
        "psnr_db": full,
        "face_box": None if box is None else list(box),
        "face_box_psnr_db": boxed if box is not None else None,
        "face_psnr_db": [None if math.isnan(v) else v for v in face],
        # the means leave out the frames identical to the reference (fapcodec.quality)
        "psnr_mean_db": mean_psnr(full),
        "face_box_psnr_mean_db": mean_psnr(boxed) if box is not None else None,
        "face_psnr_mean_db": None if math.isnan(face_mean) else face_mean,
        "identical_frames": identical_count(full),
    }


def _face_box_or_none(luma: np.ndarray) -> tuple[int, int, int, int] | None:
    try:
        return face_box(luma)
    except InputError:  # no face in the reference: no facial area to compare
        return None


# ---------------------------------------------------------------------------------- text


def _light_text(light: dict | None) -> str:
    if light is None:
        return "not coded (every frame shown as rendered)"
    (g0, g1), (o0, o1) = light["gain"], light["offset"]
    return f"gain {g0:.3f} to {g1:.3f}, offset {o0:+.1f} to {o1:+.1f} levels"


def _identical_note(identical: int) -> str:
    """The frames the means leave out, if any."""
    if not identical:
        return ""
    frames = "1 frame" if identical == 1 else f"{identical} frames"
    return f" (left out of the means: {frames} identical to the reference)"


def summary_lines(path: Path | str, stats: dict) -> list[str]:
    """``fapcodec info``: the header, rates and bit budget of ``stream_statistics``."""
    bits = stats["bits"]
    frames = stats["frames"]
    delta_frames = max(frames - 1, 1)
    coded = ", ".join(
        f"{c['parameter']} {c['step']:g}{' (linear)' if c['predictor'] == 'linear' else ''}"
        for c in stats["coded_parameters"]
    )
    camera = stats["camera"]
    damage = stats["damage"]
    lines = [
        ("stream", f"{path}: version {stats['version']}, {stats['bytes']} bytes"),
        (
            "picture",
            f"{stats['width']}x{stats['height']}, fx {camera['fx']:.2f} fy {camera['fy']:.2f} "
            f"X0 {camera['X0']:.2f} Y0 {camera['Y0']:.2f}",
        ),
        ("frames", f"{frames} at {stats['fps']:g} Hz ({stats['seconds']:.2f} s)"),
        ("model", f"{stats['model']} (fingerprint {stats['model_fingerprint'][:16]}...)"),
        (
            "packets",
            f"refresh every {stats['refresh_interval']} frames, "
            f"{stats['check_bits']} check bits each",
        ),
        ("coded", f"{len(stats['coded_parameters'])} parameters, steps: {coded}"),
        (
            "bits/frame",
            f"mean {stats['bits_per_frame_mean']:.1f}, max {stats['bits_per_frame_max']}",
        ),
        (
            "rate",
            f"FAP payload {stats['payload_kbit_per_s']:.3f} kbit/s, "
            f"total {stats['total_kbit_per_s']:.3f} kbit/s",
        ),
        (
            "symbols",
            f"{stats['symbols']}: entropy {stats['symbol_entropy_bits'] / delta_frames:.2f} "
            f"bits/frame, Huffman {stats['huffman_bits'] / delta_frames:.2f} bits/frame",
        ),
        (
            "payload",
            ", ".join(f"{name.replace('_', ' ')} {value}" for name, value in bits.items())
            + " (bits)",
        ),
        ("header", f"{stats['header_bytes']} bytes"),
        *([("intra", _intra_text(stats["intra"]))] if stats.get("intra") else []),
        *([("mouth", _mouth_text(stats))] if stats["mouths"] or stats["mouths_damaged"] else []),
        *([("surround", _surround_text(stats))] if stats.get("intra") else []),
        ("light", _light_text(stats["light"])),
    ]
    lines.append(("preset", _preset_text(stats)))
    if stats["skipped_chunks"]:
        lines.append(("skipped", ", ".join(stats["skipped_chunks"])))
    lines.append(
        (
            "damage",
            "; ".join(f"frames {d['first']}-{d['last']}: {d['reason']}" for d in damage)
            if damage
            else "none",
        )
    )
    return _labelled(lines)


def report_lines(path: Path | str, report: dict) -> list[str]:
    """``fapcodec report``: the summary, then where the bits go per parameter, per symbol
    and per frame (with the PSNR of each frame when ``report`` has a ``quality``)."""
    efficiency = report["coding_efficiency"]
    refresh = [r["bits"] for r in report["refresh_packets"]]
    lines = [
        (
            "efficiency",
            "no symbols coded"
            if efficiency is None
            else f"entropy {report['symbol_entropy_bits']:.1f} bits against "
            f"{report['huffman_bits']} Huffman bits: {100 * efficiency:.1f} %",
        ),
        (
            "refresh",
            f"{len(refresh)} packets, mean {np.mean(refresh):.1f} bits, max {max(refresh)}"
            if refresh
            else "no refresh packets",
        ),
        (
            "active",
            ", ".join(
                f"{column} {_NAMES[column]} (sd {np.std(track):.3f})"
                for column, track in report["active_faps"].items()
            )
            or "no FAPs coded",
        ),
    ]
    quality = report.get("quality")
    if quality is not None:
        lines.append(
            (
                "quality",
                f"luma PSNR against {quality['reference']}: mean {quality['psnr_mean_db']:.2f} "
                f"dB, facial area (the reference's face box) "
                f"{_db(quality['face_box_psnr_mean_db'])} dB, inside the head's silhouette "
                f"{_db(quality['face_psnr_mean_db'])} dB"
                + _identical_note(quality["identical_frames"]),
            )
        )
    text = [*summary_lines(path, report), *_labelled(lines)]
    text += ["", "parameter  name                       codeword   escape     bits  share"]
    total = sum(p["bits"] for p in report["parameters"]) or 1.0
    for p in report["parameters"]:
        text.append(
            f"{p['parameter']:<10} {p['name']:<24} {p['codeword_bits']:>9.1f} "
            f"{p['escape_bits']:>8} {p['bits']:>8.1f} {100 * p['bits'] / total:>5.1f} %"
        )
    text += ["", "symbol  meaning      count  length     bits"]
    for s in report["symbol_histogram"]:
        text.append(
            f"{s['symbol']:>6}  {s['meaning']:<11} {s['count']:>6} {s['codeword_length']:>7} "
            f"{s['count'] * s['codeword_length']:>8}"
        )
    text += ["", "frame    bits" + ("  PSNR dB  face dB" if quality else "")]
    refresh_frames = {r["frame"] for r in report["refresh_packets"]}
    for frame, bits in enumerate(report["bits_per_frame"]):
        row = f"{frame:>5} {bits:>7}"
        if quality:
            row += f" {_db(quality['psnr_db'][frame]):>8} {_db(quality['face_psnr_db'][frame]):>8}"
        if frame == 0:
            row += "  header"
        elif frame in refresh_frames:
            row += "  refresh"
        text.append(row)
    return text


def _labelled(lines: list[tuple[str, str]]) -> list[str]:
    return [f"{name:<11} {text}" for name, text in lines]


def _db(value: float | None) -> str:
    return "-" if value is None else f"{value:.2f}"


# ---------------------------------------------------------------------------------- plot


def write_plot(path: Path | str, report: dict, title: str) -> None:
    """One PNG: bits per frame, PSNR per frame with lines at the means (when ``report`` has
    a ``quality``), and the decoded tracks of the most active FAPs."""
    # here, not at the top: matplotlib loads when a plot is drawn, not for every command
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    quality = report.get("quality")
    rows = 3 if quality else 2
    figure = Figure(figsize=(9, 2.6 * rows), dpi=100, layout="constrained")
    FigureCanvasAgg(figure)
    axes = figure.subplots(rows, 1, sharex=True)
    frames = np.arange(report["frames"])
    bits = np.asarray(report["bits_per_frame"])
    refresh = [r["frame"] for r in report["refresh_packets"]]
    axes[0].bar(frames, bits, width=0.8, color="tab:blue", label="delta packet")
    if refresh:
        axes[0].bar(refresh, bits[refresh], width=0.8, color="tab:orange", label="refresh packet")
    axes[0].bar([0], bits[:1], width=0.8, color="tab:gray", label="frame 0 (header)")
    axes[0].set_ylabel("bits")
    axes[0].legend(loc="upper right", fontsize="small")
    axes[0].set_title(
        f"{title}: FAP payload {report['payload_kbit_per_s']:.3f} kbit/s, "
        f"total {report['total_kbit_per_s']:.3f} kbit/s at {report['fps']:g} Hz"
    )
    if quality:
        plot = axes[1]
        face = np.array([np.nan if v is None else v for v in quality["face_psnr_db"]])
        full = np.asarray(quality["psnr_db"])
        for values, mean, colour, label in (
            (full, quality["psnr_mean_db"], "tab:blue", "full frame"),
            (face, quality["face_psnr_mean_db"], "tab:red", "facial area"),
        ):
            plot.plot(frames, values, color=colour, label=f"{label}, mean {_db(mean)} dB")
            if mean is not None:
                plot.axhline(mean, color=colour, linestyle="--", linewidth=0.8)
        # identical pictures (the capped figure) would squash the curves of all the others
        shown = differing(np.concatenate([full, face]))
        if len(shown):
            plot.set_ylim(shown.min() - 2, shown.max() + 2)
        plot.set_ylabel("luma PSNR (dB)")
        plot.legend(loc="lower left", fontsize="small")
    tracks = axes[-1]
    for column, track in report["active_faps"].items():
        tracks.plot(frames, track, label=f"{column} {_NAMES[column]}")
    tracks.set_ylabel("decoded value (range)")
    tracks.set_xlabel("frame")
    if report["active_faps"]:
        tracks.legend(loc="upper left", fontsize="x-small", ncol=2)
    figure.savefig(path, format="png")


def _intra_text(intra: dict) -> str:
    shape = ", ".join(f"{name} {value:+.3g}" for name, value in intra["shape"].items())
    text = f"{intra['codec']} picture of {intra['picture_bytes']} bytes; shape {shape}"
    moves = [np.hypot(*move) for move in intra.get("shape_points", {}).values()]
    if moves:
        text += f"; {len(moves)} feature points moved (up to {max(moves):.1f} mm)"
    return text


def _mouth_text(stats: dict) -> str:
    """The pictures of the open mouth: how many, from which frames, their bytes."""
    mouths = stats["mouths"]
    text = f"{len(mouths)} AV1 picture{'' if len(mouths) == 1 else 's'} of the open mouth"
    if mouths:
        text += ", " + ", ".join(
            f"from frame {m['frame']} ({m['box'][2]}x{m['box'][3]}, {m['picture_bytes']} bytes)"
            for m in mouths
        )
    if stats["mouths_damaged"]:
        text += f"; {stats['mouths_damaged']} damaged (concealed: decoded as without it)"
    return text


def _surround_text(stats: dict) -> str:
    """How far out frame 0's picture follows the head."""
    reach, default = stats["surround_reach"], DEFAULT_REACH
    if reach is None:
        reach = {"followed": default.followed, "falloff": default.falloff, "below": 0.0}
    text = f"reach {reach['followed']:.2f} + {reach['falloff']:.2f} head radii"
    if reach["below"]:
        text += f", {1 + reach['below']:.1f} times shorter below the head"
    if stats["surround_damaged"]:
        return f"damaged (CRC-32 mismatch); shown at the default, {text}"
    return text + (" (measured)" if stats["surround_reach"] else " (the default)")


def _preset_text(stats: dict) -> str:
    """The analysis preset the stream names, or why it is unknown."""
    if stats["preset"] is not None:
        return stats["preset"]
    if stats["preset_chunk"] == "damaged":
        return "unknown (its encr chunk is damaged and was ignored)"
    return "unknown (the stream does not name it)"
