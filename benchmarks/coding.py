"""Issue 4's benchmark: rate, decoded-video PSNR and decoding speed of the FAP codec.

``coding_results(talking_values, reference_luma, face)`` codes the analysis' estimates of
the talking head at several quality settings, decodes every stream, checks the decoded
parameters against the encoder's reconstruction, renders them and compares with the input
video, full frame and in the facial area; it also times the coding and the decoding of
the default stream to y4m and to mp4. ``python -m benchmarks.coding``
runs the whole chain (synth, analysis, coding) and prints a table; the figures in
docs/FORMAT.md come from it.
"""

from __future__ import annotations

import json
import tempfile
import time
from fractions import Fraction
from pathlib import Path

import numpy as np

from fapcodec.camera import Camera
from fapcodec.coding import read_stream
from fapcodec.coding.statistics import stream_statistics
from fapcodec.facial_area import facial_area_mask
from fapcodec.model import load_model
from fapcodec.pipeline.decoder import render_decoded
from fapcodec.pipeline.encoder import (
    DEFAULT_QUALITY_DB,
    AnalysisStart,
    EncoderSettings,
    analyse,
    encode_parameters,
)
from fapcodec.pipeline.sensitivity import image_sensitivity
from fapcodec.quality import mean_psnr, psnr
from fapcodec.scene import Scene
from fapcodec.synthesis import TALKING_FRAMES, talking
from fapcodec.video import open_video

RESULTS = Path(__file__).parent / "results"
FPS = Fraction(25, 2)
CIF = (352, 288)
QUALITIES_DB = (40.0, 42.0, DEFAULT_QUALITY_DB, 46.0, 48.0, 50.0)


def coding_results(
    talking_values: np.ndarray, reference_luma: list[np.ndarray], face: np.ndarray
) -> dict:
    """Rate and quality of coding ``talking_values`` (the analysis' estimates of the input
    video whose luma planes are ``reference_luma``), one row per quality setting, and the
    speed of coding and of decoding. PSNR is luma, full frame and over the facial-area
    mask ``face`` (``fapcodec.facial_area``, the area every codec is measured on). Every
    stream is decoded to a y4m and read back, exactly as ``fapcodec decode`` writes it;
    the default one is also decoded to mp4 for its speed."""
    from fapcodec.pipeline.sequence import render_sequence

    height, width = reference_luma[0].shape
    frames = len(talking_values)
    model = load_model()
    scene = Scene(model, Camera.for_size(width, height))
    start = time.perf_counter()
    sensitivity = image_sensitivity(scene, talking_values)
    sensitivity_seconds = time.perf_counter() - start
    rows, timings = [], {"sensitivity_seconds": sensitivity_seconds}
    with tempfile.TemporaryDirectory() as tmp:

        def video_psnr(path: Path) -> tuple[list[float], list[float]]:
            decoded = list(open_video(path).frames_luma())
            pairs = list(zip(reference_luma, decoded, strict=True))
            return [psnr(a, b) for a, b in pairs], [psnr(a, b, face) for a, b in pairs]

        unquantised_path = Path(tmp) / "unquantised.y4m"
        render_sequence(scene, talking_values, unquantised_path, FPS)
        unquantised, unquantised_facial = video_psnr(unquantised_path)
        for quality in QUALITIES_DB:
            start = time.perf_counter()
            stream = encode_parameters(
                scene, talking_values, FPS, EncoderSettings(quality_db=quality), sensitivity
            )
            coding_seconds = time.perf_counter() - start
            decoded = read_stream(stream.data)
            stats = stream_statistics(decoded)
            path = Path(tmp) / f"decoded-{quality:g}.y4m"
            start = time.perf_counter()
            render_decoded(decoded, model, path)
            if quality == DEFAULT_QUALITY_DB:
                timings["coding_seconds"] = coding_seconds
                timings["decode_y4m_frames_per_second"] = frames / (time.perf_counter() - start)
                start = time.perf_counter()
                render_decoded(decoded, model, Path(tmp) / "decoded.mp4")
                timings["decode_mp4_frames_per_second"] = frames / (time.perf_counter() - start)
            curve, facial = video_psnr(path)
            delta_frames = max(frames - 1, 1)
            rows.append(
                {
                    "quality_db": quality,
                    "payload_kbit_per_s": stats["payload_kbit_per_s"],
                    "total_kbit_per_s": stats["total_kbit_per_s"],
                    "bits_per_frame_mean": stats["bits_per_frame_mean"],
                    "coded_parameters": len(stats["coded_parameters"]),
                    "entropy_bits_per_frame": stats["symbol_entropy_bits"] / delta_frames,
                    "huffman_bits_per_frame": stats["huffman_bits"] / delta_frames,
                    "psnr_mean_db": mean_psnr(curve),
                    "psnr_min_db": float(np.min(curve)),
                    "facial_psnr_mean_db": mean_psnr(facial),
                    "reconstruction_exact": bool(np.array_equal(decoded.micro, stream.micro)),
                }
            )
    return {
        "frames": frames,
        "fps": float(FPS),
        "size": f"{width}x{height}",
        "default_quality_db": DEFAULT_QUALITY_DB,
        "rows": rows,
        "analysis_psnr_mean_db": mean_psnr(unquantised),
        "analysis_psnr_min_db": float(np.min(unquantised)),
        "analysis_facial_psnr_mean_db": mean_psnr(unquantised_facial),
        **timings,
    }


def default_row(results: dict) -> dict:
    """The row of ``coding_results`` coded at the encoder's default quality."""
    return next(r for r in results["rows"] if r["quality_db"] == results["default_quality_db"])


def talking_input() -> tuple[np.ndarray, list[np.ndarray]]:
    """The analysis' estimates of the built-in talking head at CIF, and its frames as
    ``fapcodec encode`` sees them (through a y4m)."""
    from fapcodec.pipeline.sequence import render_sequence

    model = load_model()
    scene = Scene(model, Camera.for_size(*CIF))
    truth = talking(model.layout, TALKING_FRAMES, float(FPS))
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "talking.y4m"
        render_sequence(scene, truth, path, FPS)
        frames = list(open_video(path).frames_luma())
    return analyse(AnalysisStart(scene, scene.layout.zeros()), frames)[0], frames


def main() -> None:
    values, frames = talking_input()
    results = coding_results(values, frames, facial_area_mask(frames[0]))
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / "coding.json").write_text(json.dumps(results, indent=2) + "\n")
    print_table(results)


def print_table(results: dict) -> None:
    print(
        f"talking head, {results['frames']} frames {results['size']} at {results['fps']:g} Hz; "
        f"unquantised analysis: {results['analysis_psnr_mean_db']:.1f} dB mean PSNR"
    )
    print(
        f"{'quality':>8} {'payload':>14} {'total':>14} {'coded':>6} "
        f"{'entropy/Huffman':>16} {'PSNR mean/min':>15} {'facial':>7}  exact"
    )
    for row in results["rows"]:
        mark = "*" if row["quality_db"] == results["default_quality_db"] else " "
        print(
            f"{row['quality_db']:>6.0f}{mark}  {row['payload_kbit_per_s']:>7.3f} kbit/s "
            f"{row['total_kbit_per_s']:>7.3f} kbit/s {row['coded_parameters']:>6} "
            f"{row['entropy_bits_per_frame']:>7.1f}/{row['huffman_bits_per_frame']:<5.1f}b/f "
            f"{row['psnr_mean_db']:>6.1f}/{row['psnr_min_db']:<5.1f}dB "
            f"{row['facial_psnr_mean_db']:>5.1f}dB  {row['reconstruction_exact']}"
        )
    print("targets: payload <= 0.57 kbit/s (aim 0.40), PSNR >= 40 dB (aim 50), exact; * default")
    print(
        f"decoding at {results['size']}: to y4m {results['decode_y4m_frames_per_second']:.1f} "
        f"frames/s (target >= 50), to mp4 {results['decode_mp4_frames_per_second']:.1f} frames/s"
    )
    print(f"(details: {RESULTS / 'coding.json'})")


if __name__ == "__main__":
    main()
