"""``make bench-real``: every real clip of a directory through fapcodec, x265 and AV1.

Per clip: ``fapcodec encode CLIP --fps 12.5`` (the CLI, conformed to CIF 12.5 Hz, defaults
otherwise); the clip conformed the same way (``fapcodec.video.open_video(path, fps=12.5,
size=(352, 288))``) is the reference, and also goes, in memory, through x265 at crf 51 and
SVT-AV1 at crf 63, each codec's lowest rate (``benchmarks.classic``). The stream is
decoded with the library and every video measured on the same yardstick in one pass over
the frames (``benchmarks.yardstick``): luma PSNR in the reference's face box (the
headline), over the full frame, and at the pixels that changed since frame 0, next to the
floor (frame 0 shown throughout). The silhouette figure of ``fapcodec report`` (inside the
decoded head, an area the decoder chose) is kept as a labelled column. Writes a contact
sheet per clip (``benchmarks.sheet``) and ``benchmarks/results/real_video.json``; ``make
docs-figures`` turns that JSON into the README's table. The clips default to
``../shared/clips`` next to the repository.
"""

from __future__ import annotations

import argparse
import json
import re
import tempfile
import time
from pathlib import Path

import numpy as np

from benchmarks.classic import CODECS, code_clip, rates
from benchmarks.clip import CLI_TIMEOUT_SECONDS, FAPCODEC, FPS, run_measured
from benchmarks.error_correlation import ErrorCorrelation
from benchmarks.expression import expression_figures, opening_tracks_of_luma
from benchmarks.sheet import write_contact_sheet
from benchmarks.yardstick import FLOOR, finite, measure_videos, sheet_frames
from fapcodec.analysis.landmark_rows import lid_gain
from fapcodec.coding.statistics import stream_statistics
from fapcodec.errors import FapcodecError, InputError
from fapcodec.facial_area import face_box
from fapcodec.landmarks import FaceLandmarker
from fapcodec.model import load_model
from fapcodec.pipeline.decoder import decoded_pictures, decoded_scene, open_stream
from fapcodec.pipeline.encoder import start_analysis
from fapcodec.pipeline.surround_reach import measured_frames, reach_mse
from fapcodec.quality import mean_psnr, psnr
from fapcodec.render.surround import DEFAULT_REACH
from fapcodec.video import CIF, open_video, rgb_to_yuv420

RESULTS = Path(__file__).parent / "results"
DEFAULT_CLIPS = Path(__file__).resolve().parents[2] / "shared" / "clips"
VIDEO_SUFFIXES = (".mp4", ".mov", ".mkv", ".webm", ".avi", ".y4m")
TARGET_PAYLOAD_KBIT, TARGET_FACIAL_DB = 0.6, 28.0  # issue 5's targets
# each at the last point of its sweep, its lowest rate; short names for the tables
LOWEST_RATE = {"x265": "libx265", "AV1": "libsvtav1"}
CLASSIC = tuple(next(c for c in CODECS if c.encoder == e) for e in LOWEST_RATE.values())
FAPCODEC_ROW = "fapcodec"
VIDEOS = (FAPCODEC_ROW, FLOOR, *LOWEST_RATE)


def clip_results(
    clip: Path,
    workdir: Path,
    sheets: Path = RESULTS,
    face_points: str = "haar",
    shape: str = "features",
) -> dict:
    """Encode ``clip`` with the CLI (``--face-points``, ``--shape``) and measure it and the
    classic codecs on it: the figures, or ``{"failure": reason}``; the contact sheet goes
    to ``sheets``."""
    stream = workdir / f"{clip.stem}.fapc"
    command = ["encode", str(clip), "--fps", "12.5", "-o", str(stream), "--quiet"]
    command += ["--face-points", face_points, "--shape", shape]
    start = time.perf_counter()
    run = run_measured([str(FAPCODEC), *command], workdir / "encode.log")
    seconds = time.perf_counter() - start
    if run.returncode is None:
        return {"failure": f"encode took more than {CLI_TIMEOUT_SECONDS} s"}
    if run.returncode != 0:
        lines = run.output.strip().splitlines() or ["no message"]
        return {"failure": f"encode: exit {run.returncode}, {lines[-1]}"}
    held = re.search(r"held (\d+) frames?", run.output)
    found = re.search(r"found the face again in (\d+) frames?", run.output)
    try:
        measured = measure_clip(clip, stream, sheets / f"sheet_{clip.stem}.png")
    except FapcodecError as error:
        return {"failure": f"measure: {error}"}
    return {
        "frames": measured.pop("frames"),
        "held_frames": int(held.group(1)) if held else 0,
        "reacquired_frames": int(found.group(1)) if found else 0,
        "encode_seconds": seconds,
        "lid_gain": measured_lid_gain(clip, face_points, shape),
        **measured,
    }


def measured_lid_gain(clip: Path, face_points: str, shape: str) -> float:
    """The lid gain the encoder's landmark rows measure on ``clip``'s frame 0
    (``fapcodec.analysis.landmark_rows.lid_gain``), from the same start as ``encode``'s."""
    model = load_model()
    video = open_video(clip, fps=FPS, size=CIF)
    start = start_analysis(model, video.first_frame_rgb(), face_points=face_points, shape=shape)
    with start.pictures() as render:
        return lid_gain(start.scene, start.initial, render, FaceLandmarker(face=start.face))


def measure_clip(clip: Path, stream_path: Path, sheet: Path) -> dict:
    """The yardstick's figures of fapcodec's stream, the floor, x265 and AV1 on ``clip``."""
    reference = list(open_video(clip, fps=FPS, size=CIF).frames_yuv())
    lumas = [Y for Y, _, _ in reference]
    model = load_model()
    stream = open_stream(stream_path, model)
    if stream.header.frame_count != len(lumas):
        raise InputError(
            f"the stream has {stream.header.frame_count} frames, the conformed clip {len(lumas)}"
        )
    try:
        box = face_box(lumas[0])
    except InputError:
        box = None  # the facial figures are then None, the others stand
    mask = None
    if box is not None:
        x0, y0, x1, y1 = box
        mask = np.zeros(lumas[0].shape, bool)
        mask[y0:y1, x0:x1] = True

    classic, classic_luma = {}, {}
    for name, codec in zip(LOWEST_RATE, CLASSIC, strict=True):
        crf = codec.sweep[-1]
        coded = code_clip(codec, reference, FPS, crf)
        classic[name] = {
            "codec": codec.label,
            "settings": f"{codec.describe()} crf={crf}",
            "crf": crf,
            **rates(coded, FPS),
            "encode_seconds": coded.encode_seconds,
        }
        classic_luma[name] = coded.decoded_luma

    shown = sheet_frames(len(lumas))
    kept: dict[str, list[np.ndarray]] = {FAPCODEC_ROW: [], "AV1": []}
    silhouette: list[float] = []
    fapcodec_lumas: list[np.ndarray] = []
    correlation = ErrorCorrelation()

    def decoded():
        pictures = decoded_pictures(stream, model)
        for t, (luma, picture) in enumerate(zip(lumas, pictures, strict=True)):
            fapcodec = rgb_to_yuv420(picture.rgb)[0]  # the luma a decoded 8-bit video carries
            fapcodec_lumas.append(fapcodec)
            silhouette.append(psnr(luma, fapcodec, picture.face))
            correlation.add(t, luma, fapcodec, picture.face)
            videos = {FAPCODEC_ROW: fapcodec, **{k: v[t] for k, v in classic_luma.items()}}
            if t in shown:
                for name, pictures_kept in kept.items():
                    pictures_kept.append(videos[name])
            yield videos

    figures = measure_videos(lumas, decoded(), mask)
    videos = figures["videos"]
    # every video's landmarks on its luma: the classic codecs' decoded pictures are luma only
    reference_tracks = opening_tracks_of_luma(lumas)
    decoded_lumas = {FAPCODEC_ROW: fapcodec_lumas, **classic_luma}
    for name, decoded_luma in decoded_lumas.items():
        videos[name]["expression"] = expression_figures(
            reference_tracks, opening_tracks_of_luma(decoded_luma)
        )
    stats = stream_statistics(stream)
    av1 = classic["AV1"]
    rate = (
        f"{stats['payload_kbit_per_s']:.3f} kbit/s payload, {stats['total_kbit_per_s']:.1f} total"
    )
    write_contact_sheet(
        sheet,
        [
            (
                "reference (conformed to CIF 12.5 Hz); green: the face box",
                [lumas[t] for t in shown],
            ),
            (f"fapcodec, {rate}", kept[FAPCODEC_ROW]),
            (f"AV1 (SVT-AV1) crf {av1['crf']}, {av1['total_kbit_per_s']:.1f} kbit/s", kept["AV1"]),
        ],
        shown,
        box,
    )
    return {
        "frames": len(lumas),
        "payload_kbit_per_s": stats["payload_kbit_per_s"],
        "total_kbit_per_s": stats["total_kbit_per_s"],
        # the pictures of the open mouth the stream sends (MOUT), counted in the total
        "mouth_pictures": len(stats["mouths"]),
        "face_box": list(box) if box is not None else None,
        "changed_pixel_share": figures["changed_pixel_share"],
        FAPCODEC_ROW: {
            **videos[FAPCODEC_ROW],
            "silhouette_psnr_db": finite(mean_psnr(silhouette)),
            # over how many pixels the error inside the silhouette is correlated
            "error_correlation_pixels": correlation.pixels,
        },
        FLOOR: videos[FLOOR],
        **{name: {**classic[name], **videos[name]} for name in LOWEST_RATE},
        "sheet": sheet.name,
        "sheet_frames": shown,
        "surround": surround_figures(stream, model, lumas, mask),
    }


def surround_figures(
    stream, model, lumas: list[np.ndarray], mask: np.ndarray | None
) -> dict | None:
    """The reach the stream carries and the PSNR of the whole picture and of the face box
    at it and at the default reach, the same decoded parameters shown over the surround
    (on the frames and pixels the encoder measures: ``fapcodec.pipeline.surround_reach``);
    None for a stream without a person or a surround to measure."""
    if stream.intra is None or len(lumas) < 2:
        return None
    shown = decoded_scene(stream, model)
    reach = shown.surround_reach
    frames = measured_frames(shown, stream.values(model.layout), stream.light(), lumas)
    figures = {"followed": reach.followed, "falloff": reach.falloff, "below": reach.below}
    for name, region in (("psnr_db", None), ("facial_psnr_db", mask)):
        if name == "facial_psnr_db" and mask is None:
            figures[name] = None
            continue
        mse = reach_mse(shown, frames, [DEFAULT_REACH, reach], region)
        db = 10 * np.log10(255.0**2 / np.maximum(mse, 1e-9))
        figures[name] = {"default_reach": float(db[0]), "stream_reach": float(db[1])}
    return figures


def db(value: float | None, width: int = 0) -> str:
    return f"{'-' if value is None else f'{value:.2f}':>{width}}"


def target_met(r: dict) -> bool:
    facial = r[FAPCODEC_ROW]["facial_psnr_db"]
    return (
        r["payload_kbit_per_s"] <= TARGET_PAYLOAD_KBIT
        and facial is not None
        and facial >= TARGET_FACIAL_DB
    )


def print_table(results: dict[str, dict]) -> None:
    x265, av1 = (CLASSIC[0], CLASSIC[1])
    print(
        "Real clips at CIF 12.5 Hz: luma PSNR in the reference's face box (frame 0's Haar box "
        "+20 %, the same pixels for every codec), mean over frames"
    )
    print(
        f"{'clip':18} {'frames':>6} {'held':>4} {'found':>5} {'payload':>8} {'total':>6} "
        f"{'facial':>6} {'floor':>6} {'x265 dB @ inter/total':>21} "
        f"{'AV1 dB @ inter/total':>21} {'silhouette':>10}  target"
    )
    for name, r in results.items():
        if "failure" in r:
            print(f"{name:18} failed: {r['failure']}")
            continue
        cells = []
        for short in LOWEST_RATE:
            c = r[short]
            rate = f"{c['inter_kbit_per_s']:.2f}/{c['total_kbit_per_s']:.2f}"
            cells.append(f"{db(c['facial_psnr_db'])} @ {rate}")
        f = r[FAPCODEC_ROW]
        print(
            f"{name[:18]:18} {r['frames']:6d} {r['held_frames']:4d} {r['reacquired_frames']:5d} "
            f"{r['payload_kbit_per_s']:8.3f} {r['total_kbit_per_s']:6.2f} "
            f"{db(f['facial_psnr_db'], 6)} {db(r[FLOOR]['facial_psnr_db'], 6)} "
            f"{cells[0]:>21} {cells[1]:>21} {db(f['silhouette_psnr_db'], 10)}  "
            f"{'met' if target_met(r) else '-'}"
        )
    print(
        "kbit/s: fapcodec's FAP payload and total (with its intra picture); "
        f"{x265.label} crf {x265.sweep[-1]} and {av1.label} crf {av1.sweep[-1]} (their lowest "
        "rates): inter frames and total. floor: frame 0 shown throughout. silhouette: "
        "fapcodec report's facial area (inside the decoded head)"
    )
    print(
        f"target: payload <= {TARGET_PAYLOAD_KBIT} kbit/s with face-box PSNR >= "
        f"{TARGET_FACIAL_DB} dB (the paper: 26.4 dB at 0.57 kbit/s)"
    )
    print()
    print(
        "Full frame, and the changed pixels (luma more than 16 levels from frame 0's, frames "
        ">= 1, squared errors pooled over the clip), in dB"
    )
    order = " / ".join(VIDEOS)
    full, changed = "full: " + order, "at them: " + order
    print(f"{'clip':18} {full:>40} {'changed':>7} {changed:>43}  gain over floor")
    for name, r in results.items():
        if "failure" in r:
            continue
        full = " / ".join(db(r[v]["psnr_db"]) for v in VIDEOS)
        changed = " / ".join(db(r[v]["changed_psnr_db"]) for v in VIDEOS)
        gains = " / ".join(
            "-" if (g := r[v]["changed_gain_over_floor_db"]) is None else f"{g:+.2f}"
            for v in VIDEOS
            if v != FLOOR
        )
        share = r["changed_pixel_share"]
        share_text = "-" if share is None else f"{100 * share:.1f} %"
        print(f"{name[:18]:18} {full:>40} {share_text:>7} {changed:>43}  {gains}")
    print(
        "changed: their share of the pixels of frames >= 1; gain over floor: "
        + " / ".join(v for v in VIDEOS if v != FLOOR)
    )
    print()
    print_expression_table(results)


def expression_cell(video: dict, opening: str) -> str:
    """'correlation / mean absolute difference' of one opening track, '-' where undefined."""
    figures = video.get("expression", {}).get(opening)
    if figures is None:
        return "-"
    corr, mad = figures["correlation"], figures["mean_abs_difference"]
    return f"{'-' if corr is None else f'{corr:.2f}'} / {'-' if mad is None else f'{mad:.3f}'}"


def print_expression_table(results: dict[str, dict]) -> None:
    coded = [v for v in VIDEOS if v != FLOOR]
    print(
        "Expression fidelity: the mouth opening (inner-lip gap over mouth width) and the eye "
        "opening (lid gap over eye width) from face-mesh landmarks of the reference and of each "
        "decoded video; correlation / mean absolute difference"
    )
    header = " ".join(f"{v + ' mouth':>15} {v + ' eyes':>15}" for v in coded)
    print(f"{'clip':18} {header}")
    for name, r in results.items():
        if "failure" in r:
            continue
        cells = " ".join(
            f"{expression_cell(r[v], opening):>15}"
            for v in coded
            for opening in ("mouth_opening", "eye_opening")
        )
        print(f"{name[:18]:18} {cells}")


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.real_video", description=__doc__)
    parser.add_argument("--clips", type=Path, default=DEFAULT_CLIPS, help="directory of clips")
    parser.add_argument(
        "--face-points",
        choices=("haar", "mesh"),
        default="haar",
        help="encode's --face-points; mesh writes real_video_mesh.json and sheet_mesh_*.png",
    )
    parser.add_argument(
        "--shape",
        choices=("features", "proportions"),
        default="features",
        help="encode's --shape (compare the two with --results elsewhere)",
    )
    parser.add_argument(
        "--results",
        type=Path,
        default=RESULTS,
        help="where the JSON and the contact sheets go (default: benchmarks/results)",
    )
    parser.add_argument(
        "--streams",
        type=Path,
        help="keep the streams here, as <clip>.fapc (default: a temporary directory); "
        "python -m benchmarks.retexture reads them",
    )
    args = parser.parse_args(argv)
    suffix = "" if args.face_points == "haar" else f"_{args.face_points}"
    clips = sorted(p for p in args.clips.glob("*") if p.suffix.lower() in VIDEO_SUFFIXES)
    if not clips:
        raise SystemExit(f"no video clips in {args.clips}")
    args.results.mkdir(parents=True, exist_ok=True)
    results = {}
    sheets = args.results if not suffix else args.results / args.face_points
    sheets.mkdir(exist_ok=True)
    if args.streams is not None:
        args.streams.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        for clip in clips:
            start = time.perf_counter()
            workdir = args.streams or Path(tmp)
            results[clip.stem] = clip_results(clip, workdir, sheets, args.face_points, args.shape)
            print(f"{clip.stem}: {time.perf_counter() - start:.0f} s", flush=True)
    print()
    print_table(results)
    path = args.results / f"real_video{suffix}.json"
    path.write_text(json.dumps(results, indent=2) + "\n")
    print(f"(results in {path}, contact sheets {sheets}/sheet_*.png; make docs-figures")
    print(" rewrites the README's table from them)")


if __name__ == "__main__":
    main()
