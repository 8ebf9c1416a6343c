"""The analysis presets side by side (part of ``make bench``; alone: ``python -m
benchmarks.presets``): per preset, the talking head's analysis speed at CIF, where its time
goes, its synthetic figures (Table 1, the re-render median), and on every clip of
../shared/clips the analysis and encode speed and the luma PSNR in the reference's face
box (which must hold against ``precise``'s on each), and the speed of decoding each
stream to a y4m, end to end and once the decoder's scene is built.

Every preset runs on the same frames, one after the other, so that the machine's load
weighs on each alike. The clips are the first ``--clip-frames`` frames of each, conformed
to CIF 12.5 Hz as ``fapcodec encode CLIP --fps 12.5`` reads it, and encoded with the
library as that command does (``encode_video``): analysis speed is over the frames after
frame 0 (whose fit and intra picture are the encode's fixed cost), encode speed end to
end. Writes ``benchmarks/results/presets.json``; ``make docs-figures`` renders it.
"""

from __future__ import annotations

import argparse
import itertools
import json
import tempfile
import time
from pathlib import Path

import numpy as np

from benchmarks.clip import FPS
from benchmarks.real_video import DEFAULT_CLIPS, VIDEO_SUFFIXES
from fapcodec.analysis.estimator import FrameEstimator
from fapcodec.analysis.presets import PRESET_NAMES, PRESETS, preset_settings
from fapcodec.analysis.settings import AnalysisSettings
from fapcodec.coding import read_stream
from fapcodec.facial_area import face_box
from fapcodec.model import HeadModel, load_model
from fapcodec.pipeline.decoder import decoded_pictures, render_decoded
from fapcodec.pipeline.encoder import EncodeOptions, encode_video
from fapcodec.quality import mean_psnr, psnr
from fapcodec.scene import Scene
from fapcodec.video import CIF, Y4MWriter, open_video, rgb_to_yuv420

RESULTS = Path(__file__).parent / "results"
CLIP_FRAMES = 40  # 3.2 s at 12.5 Hz


def talking_figures(scene: Scene, frames: list[np.ndarray], truth: np.ndarray, name: str):
    """Preset ``name`` on the talking head and on the Table 1 pair."""
    from benchmarks.run import table1_run, talking_run

    settings = preset_settings(AnalysisSettings(), name)
    _, talking = talking_run(FrameEstimator(scene, settings), frames, truth)
    table1 = table1_run(FrameEstimator(scene, settings))
    return summary(talking, table1)


def summary(talking: dict, table1: dict) -> dict:
    """What the presets' table keeps of ``benchmarks.run``'s talking and Table 1 figures."""
    keep = ("frames_per_second", "median_psnr_db", "mean_fap_error_percent", "steps_per_frame")
    return {
        **{key: talking[key] for key in keep},
        "seconds_per_frame_by_stage": talking["seconds_per_frame_by_stage"],
        "table1_mean_error_percent": table1["changed_mean_error_percent"],
    }


def clip_figures(model: HeadModel, path: Path, name: str) -> dict:
    """Preset ``name`` encoding the conformed clip ``path`` (a y4m): speed and face-box
    PSNR of the decoded stream."""
    video = open_video(path)
    ticks: list[float] = []
    start = time.perf_counter()
    encoded = encode_video(
        model,
        video,
        EncodeOptions(preset=name),
        progress=lambda _: ticks.append(time.perf_counter()),
    )
    encode_seconds = time.perf_counter() - start
    reference = [Y for Y, _, _ in video.frames_yuv()]
    x0, y0, x1, y1 = face_box(reference[0])
    stream = read_stream(encoded.stream.data)
    facial = [
        psnr(Y[y0:y1, x0:x1], rgb_to_yuv420(picture.rgb)[0][y0:y1, x0:x1])
        for Y, picture in zip(reference, decoded_pictures(stream, model), strict=True)
    ]
    estimated = [r for r in encoded.reports if r.estimated]
    decode_ticks: list[float] = []
    with tempfile.TemporaryDirectory() as tmp:
        start = time.perf_counter()
        render_decoded(  # as `fapcodec decode` does
            stream,
            model,
            Path(tmp) / "decoded.y4m",
            progress=lambda _: decode_ticks.append(time.perf_counter()),
        )
        decode_seconds = time.perf_counter() - start
    return {
        "frames": len(reference),
        # ticks[0]: frame 0 is the intra picture, the analysis starts after it
        "analysis_frames_per_second": (len(ticks) - 1) / (ticks[-1] - ticks[0]),
        "encode_frames_per_second": len(reference) / encode_seconds,
        "decode_frames_per_second": len(reference) / decode_seconds,
        # once the scene is built (photo, surround, mouth pictures: once a stream)
        "decode_steady_frames_per_second": (len(decode_ticks) - 1)
        / (decode_ticks[-1] - decode_ticks[0]),
        "steps_per_frame": float(np.mean([sum(r.iterations) for r in estimated])),
        "facial_psnr_db": mean_psnr(facial),
        "payload_kbit_per_s": encoded.payload_kbit_per_s,
    }


def conform_to(clip: Path, frames: int, directory: Path) -> Path:
    """The first ``frames`` frames of ``clip`` at CIF 12.5 Hz, as a y4m in ``directory``."""
    path = directory / f"{clip.stem}.y4m"
    with Y4MWriter(path, *CIF, FPS) as writer:
        for planes in itertools.islice(open_video(clip, fps=FPS, size=CIF).frames_yuv(), frames):
            writer.write_yuv(*planes)
    return path


def preset_results(
    model: HeadModel,
    scene: Scene,
    frames: list[np.ndarray],
    truth: np.ndarray,
    clips: list[Path],
    clip_frames: int,
    precise: dict | None = None,
    progress=print,
) -> dict:
    """Every preset's figures; ``precise``: its talking-head figures already measured
    (``summary`` of the bench's own run), not measured again."""
    presets = {name: {"settings": PRESETS[name], "clips": {}} for name in PRESET_NAMES}
    for name in PRESET_NAMES:
        progress(f"presets: {name} on the talking head")
        if name == "precise" and precise is not None:
            presets[name]["talking"] = precise
        else:
            presets[name]["talking"] = talking_figures(scene, frames, truth, name)
    with tempfile.TemporaryDirectory() as tmp:
        for clip in clips:
            conformed = conform_to(clip, clip_frames, Path(tmp))
            for name in PRESET_NAMES:  # one after the other on the same frames
                progress(f"presets: {name} on {clip.name}")
                presets[name]["clips"][clip.stem] = clip_figures(model, conformed, name)
    return {"talking_frames": len(frames), "clip_frames": clip_frames, "presets": presets}


def print_table(results: dict) -> None:
    presets = results["presets"]
    clips = sorted({c for p in presets.values() for c in p["clips"]})
    print(
        f"Analysis presets at CIF (talking head {results['talking_frames']} frames; real clips "
        f"the first {results['clip_frames']} frames at 12.5 Hz)"
    )
    print(f"{'preset':8} {'talking f/s':>11} {'steps':>5} {'median dB':>9} {'Table 1 %':>9}")
    for name, p in presets.items():
        t = p["talking"]
        print(
            f"{name:8} {t['frames_per_second']:11.2f} {t['steps_per_frame']:5.1f} "
            f"{t['median_psnr_db']:9.1f} {t['table1_mean_error_percent']:9.3f}"
        )
    print("  per clip: facial dB, analysis f/s (encode f/s)")
    print(f"  {'clip':22}" + "".join(f" {name:>24}" for name in presets))
    for clip in clips:
        cells = []
        for p in presets.values():
            c = p["clips"].get(clip)
            cells.append(
                f"{c['facial_psnr_db']:6.2f} {c['analysis_frames_per_second']:6.2f} "
                f"({c['encode_frames_per_second']:5.2f})"
                if c
                else "-"
            )
        print(f"  {clip[:22]:22}" + "".join(f" {cell:>24}" for cell in cells))
    print("  time per frame on the talking head (ms):")
    for name, p in presets.items():
        stages = p["talking"]["seconds_per_frame_by_stage"]
        print(f"    {name:8} " + ", ".join(f"{k} {1000 * v:.0f}" for k, v in stages.items()))


def default_clips(directory: Path = DEFAULT_CLIPS) -> list[Path]:
    """Every clip of ``directory`` (../shared/clips): a preset's face box must hold on each."""
    if not directory.is_dir():
        return []
    return sorted(p for p in directory.glob("*") if p.suffix.lower() in VIDEO_SUFFIXES)


def main(argv: list[str] | None = None) -> None:
    from benchmarks.run import talking_reference
    from fapcodec.camera import Camera
    from fapcodec.synthesis import TALKING_FRAMES, talking

    parser = argparse.ArgumentParser(prog="python -m benchmarks.presets", description=__doc__)
    parser.add_argument("--talking-frames", type=int, default=TALKING_FRAMES)
    parser.add_argument("--clip-frames", type=int, default=CLIP_FRAMES)
    parser.add_argument("--clips", type=Path, nargs="*", help="[every clip of ../shared/clips]")
    parser.add_argument("--results", type=Path, default=RESULTS, help="[benchmarks/results]")
    args = parser.parse_args(argv)
    model = load_model()
    scene = Scene(model, Camera.for_size(*CIF))
    truth = talking(model.layout, args.talking_frames, float(FPS))
    frames = [Y.astype(np.float32) for Y, _, _ in talking_reference(scene, truth)]
    clips = default_clips() if args.clips is None else args.clips
    results = preset_results(model, scene, frames, truth, clips, args.clip_frames)
    args.results.mkdir(parents=True, exist_ok=True)
    (args.results / "presets.json").write_text(json.dumps(results, indent=2) + "\n")
    print_table(results)


if __name__ == "__main__":
    main()
