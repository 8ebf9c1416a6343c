"""x264, x265 and AV1 (SVT-AV1) on the same clip as fapcodec: their rate-distortion curves.

Every codec codes the clip's 4:2:0 planes in memory through PyAV (raw packets, no
container, so the rates are bitstream bytes alone) and is decoded again with FFmpeg's
decoders. Each sweeps its constant-quality setting from a high quality down to the lowest
rate it reaches (crf 51 for x264/x265, 63 for SVT-AV1), with one intra picture at the
start (no periodic or scene-cut key frames), tuned for PSNR and single-threaded so that a
run is repeatable bit for bit. Per point: the rate of the inter frames (every packet but
the first, intra one: mean bits per inter frame times the frame rate), the total rate
(all packets over the clip's duration), and the mean over frames of the luma PSNR, full
frame and in the facial area (``fapcodec.facial_area``, the same pixels for every codec).

``rate_for_psnr`` interpolates a curve (linear in log-rate) to the rate a codec needs for
a given PSNR: the ratio of that rate to fapcodec's is the figure issue 6 asks for.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from fractions import Fraction

import av
import numpy as np
from av.bitstream import BitStreamFilterContext

from fapcodec.quality import mean_psnr, psnr

# SVT-AV1 prints its whole configuration to stderr at every encoder start unless its log
# level (read when the library first logs) is at most 1, errors only.
os.environ.setdefault("SVT_LOG", "1")

Planes = tuple[np.ndarray, np.ndarray, np.ndarray]  # Y, U, V uint8 of one 4:2:0 frame


@dataclass(frozen=True)
class ClassicCodec:
    label: str
    encoder: str  # FFmpeg encoder name
    decoder: str  # FFmpeg decoder name
    sweep: tuple[int, ...]  # crf values, highest quality first, ending at the lowest rate
    options: dict[str, str] = field(default_factory=dict)
    # an FFmpeg bitstream filter applied to the packets before they are counted
    packet_filter: str | None = None

    def describe(self) -> str:
        settings = " ".join(f"{k}={v}" for k, v in self.options.items())
        return f"{self.encoder} {settings}" + (
            f" | {self.packet_filter}" if self.packet_filter else ""
        )


CODECS = (
    ClassicCodec(
        "x264",
        "libx264",
        "h264",
        (18, 26, 34, 40, 45, 51),
        {"preset": "veryslow", "tune": "psnr", "x264-params": "threads=1:scenecut=0"},
        # x264 writes its version and full option string (about 660 bytes) as an SEI
        # message into the first picture; no decoder needs it, so it is not counted.
        packet_filter="filter_units=remove_types=6",
    ),
    ClassicCodec(
        "x265",
        "libx265",
        "hevc",
        (18, 26, 34, 40, 45, 51),
        {
            "preset": "veryslow",
            "tune": "psnr",
            "x265-params": "log-level=error:pools=none:frame-threads=1:scenecut=0:info=0",
        },
    ),
    ClassicCodec(
        "AV1 (SVT-AV1)",
        "libsvtav1",
        "libdav1d",
        (10, 20, 32, 44, 52, 58, 63),
        # preset 4 of 0 (slowest) to 13: about as fast here as x264 veryslow. tune=1 is
        # PSNR; lp=1 one thread; scd=0 no scene-change key frames.
        {"preset": "4", "svtav1-params": "tune=1:lp=1:scd=0"},
    ),
)


@dataclass(frozen=True)
class CodedClip:
    packet_bytes: list[int]  # in decoding order; the first is the intra picture
    decoded_luma: list[np.ndarray]  # in display order
    encode_seconds: float


def code_clip(codec: ClassicCodec, frames: Sequence[Planes], fps: Fraction, crf: int) -> CodedClip:
    """Encode ``frames`` with ``codec`` at ``crf`` and decode the packets again."""
    height, width = frames[0][0].shape
    encoder = av.CodecContext.create(codec.encoder, "w")
    encoder.width, encoder.height, encoder.pix_fmt = width, height, "yuv420p"
    encoder.time_base, encoder.framerate = 1 / fps, fps
    encoder.gop_size = len(frames) + 1  # the first picture is the only intra one
    encoder.thread_count = 1
    encoder.options = {**codec.options, "crf": str(crf)}
    start = time.perf_counter()
    packets = []
    for index, (Y, U, V) in enumerate(frames):
        picture = np.concatenate([Y.ravel(), U.ravel(), V.ravel()])
        frame = av.VideoFrame.from_ndarray(
            picture.reshape(height * 3 // 2, width), format="yuv420p"
        )
        frame.pts = index
        packets += encoder.encode(frame)
    packets += encoder.encode(None)
    encode_seconds = time.perf_counter() - start
    if codec.packet_filter:
        bsf = BitStreamFilterContext(codec.packet_filter, codec.decoder)
        packets = [out for packet in [*packets, None] for out in bsf.filter(packet)]
    if not packets or not packets[0].is_keyframe:
        raise RuntimeError(f"{codec.encoder}: the first packet is not an intra picture")
    decoder = av.CodecContext.create(codec.decoder, "r")
    decoder.thread_count = 1
    decoded = [f for packet in [*packets, None] for f in decoder.decode(packet)]
    if len(decoded) != len(frames):
        raise RuntimeError(f"{codec.decoder}: decoded {len(decoded)} of {len(frames)} frames")
    luma = [f.to_ndarray()[:height] for f in sorted(decoded, key=lambda f: f.pts)]
    return CodedClip([p.size for p in packets], luma, encode_seconds)


def rates(coded: CodedClip, fps: Fraction) -> dict:
    """The intra picture's bytes, the inter-frame rate (every packet but the first, intra
    one, over the frames after it) and the total rate (all packets over the clip)."""
    frames = len(coded.decoded_luma)
    bits = 8 * np.asarray(coded.packet_bytes, dtype=np.int64)
    return {
        "intra_bytes": int(coded.packet_bytes[0]),
        "inter_kbit_per_s": float(bits[1:].sum()) * float(fps) / max(frames - 1, 1) / 1000,
        "total_kbit_per_s": float(bits.sum()) * float(fps) / frames / 1000,
    }


def measure(
    coded: CodedClip, reference_luma: Sequence[np.ndarray], fps: Fraction, face: np.ndarray
) -> dict:
    """Rates and mean luma PSNR (full frame, facial area) of one coded clip."""
    frames = len(reference_luma)
    full = [psnr(r, d) for r, d in zip(reference_luma, coded.decoded_luma, strict=True)]
    facial = [psnr(r, d, face) for r, d in zip(reference_luma, coded.decoded_luma, strict=True)]
    return {
        **rates(coded, fps),
        "psnr_db": mean_psnr(full),
        "facial_psnr_db": mean_psnr(facial),
        "encode_frames_per_second": frames / coded.encode_seconds,
    }


def sweep(
    codec: ClassicCodec, frames: Sequence[Planes], fps: Fraction, face: np.ndarray
) -> list[dict]:
    """One point per crf of ``codec.sweep`` (the first reference frame is ``frames[0]``)."""
    reference = [Y for Y, _, _ in frames]
    return [
        {"crf": crf, **measure(code_clip(codec, frames, fps, crf), reference, fps, face)}
        for crf in codec.sweep
    ]


def classic_results(frames: Sequence[Planes], fps: Fraction, face: np.ndarray) -> dict:
    """Every codec of :data:`CODECS` swept on ``frames``, and the seconds each sweep took."""
    results = {}
    for codec in CODECS:
        start = time.perf_counter()
        points = sweep(codec, frames, fps, face)
        results[codec.label] = {
            "settings": codec.describe(),
            "points": points,
            "seconds": time.perf_counter() - start,
        }
    return results


@dataclass(frozen=True)
class RateNeeded:
    """The rate a codec needs for a PSNR: interpolated on its curve, or only an upper bound
    (its lowest rate already does better), or None (its best point falls short)."""

    kbit_per_s: float | None
    upper_bound: bool = False

    def text(self) -> str:
        if self.kbit_per_s is None:
            return "not reached"
        return ("<= " if self.upper_bound else "") + f"{self.kbit_per_s:.2f}"


def rate_for_psnr(rates: Sequence[float], psnrs: Sequence[float], target_db: float) -> RateNeeded:
    """The lowest rate at which the curve ``(rates, psnrs)`` reaches ``target_db``: from the
    lowest rate up, the first segment that crosses it, interpolated linearly in log-rate
    (R-D curves are close to straight in PSNR against log-rate)."""
    order = np.argsort(rates)
    rate = np.asarray(rates, dtype=float)[order]
    quality = np.asarray(psnrs, dtype=float)[order]
    if quality[0] >= target_db:
        return RateNeeded(float(rate[0]), upper_bound=True)
    for i in range(len(rate) - 1):
        if quality[i] < target_db <= quality[i + 1]:
            fraction = (target_db - quality[i]) / (quality[i + 1] - quality[i])
            log_rate = math.log(rate[i]) + fraction * (math.log(rate[i + 1]) - math.log(rate[i]))
            return RateNeeded(math.exp(log_rate))
    return RateNeeded(None)


def rates_to_match(classic: dict, facial_psnr_db: float) -> dict:
    """For each codec, the inter and total rates it needs for ``facial_psnr_db``."""
    needed = {}
    for label, result in classic.items():
        facial = [p["facial_psnr_db"] for p in result["points"]]
        needed[label] = {
            kind: rate_for_psnr(
                [p[f"{kind}_kbit_per_s"] for p in result["points"]], facial, facial_psnr_db
            )
            for kind in ("inter", "total")
        }
    return needed
