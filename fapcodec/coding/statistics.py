"""Where a stream's bits go: rates, bits per frame, and the symbols' entropy against the
Huffman bits actually spent (``fapcodec info`` and the coding benchmark)."""

from __future__ import annotations

import math

import numpy as np

from fapcodec.coding.quantiser import PREDICT_LINEAR
from fapcodec.coding.stream import DecodedStream


def stream_statistics(stream: DecodedStream) -> dict:
    """A JSON-ready summary of a decoded stream."""
    header = stream.header
    frames = header.frame_count
    seconds = frames / float(header.fps)
    refresh = np.arange(frames) % header.refresh_interval == 0
    refresh[0] = False  # frame 0 travels in the header
    delta = ~refresh
    delta[0] = False
    counts = stream.symbol_counts
    symbols = sum(counts.values())
    entropy = -sum(c * math.log2(c / symbols) for c in counts.values()) if symbols else 0.0
    codewords = sum(c * stream.code_lengths[s] for s, c in counts.items())
    bits = stream.frame_bits
    intact = delta.copy()
    for damage in stream.damage:
        intact[damage.first : damage.last + 1] = False
    payload = 8 * stream.packet_bytes + int(bits[0])
    camera = header.camera
    return {
        "version": f"1.{stream.minor_version}",
        "bytes": stream.file_bytes,
        "width": camera.width,
        "height": camera.height,
        "camera": {"fx": camera.fx, "fy": camera.fy, "X0": camera.X0, "Y0": camera.Y0},
        "fps": float(header.fps),
        "fps_exact": str(header.fps),
        "frames": frames,
        "seconds": seconds,
        "model": header.model_name,
        "model_fingerprint": header.model_fingerprint,
        "refresh_interval": header.refresh_interval,
        "check_bits": header.check_bits,
        "coded_parameters": [
            {
                "parameter": c.spec.column,
                "step": c.step / 1e6,
                "unit": "mm" if c.spec.fap is None else "range",
                "predictor": "linear" if c.order == PREDICT_LINEAR else "previous",
            }
            for c in header.coded
        ],
        "bits_per_frame_mean": float(bits.mean()),
        "bits_per_frame_max": int(bits.max()),
        "payload_bits": payload,
        "payload_kbit_per_s": payload / seconds / 1000,
        "total_kbit_per_s": 8 * stream.file_bytes / seconds / 1000,
        "header_bytes": stream.file_bytes - stream.packet_bytes,
        "bits": {
            "first_frame": int(bits[0]),
            "refresh_packets": int(bits[refresh].sum()),
            "delta_codewords": codewords,
            "delta_escapes": int(bits[intact].sum())
            - codewords
            - header.check_bits * int(intact.sum()),
            "delta_checks": header.check_bits * int(intact.sum()),
            # byte alignment of the segments, and the packets of damaged frames
            "padding_and_unreadable": 8 * stream.packet_bytes - int(bits[1:].sum()),
        },
        "symbols": symbols,
        "symbol_entropy_bits": entropy,
        "huffman_bits": codewords,
        "damage": [{"first": d.first, "last": d.last, "reason": d.reason} for d in stream.damage],
        "skipped_chunks": stream.skipped_chunks,
    }
