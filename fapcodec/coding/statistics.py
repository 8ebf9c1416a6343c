"""A stream's figures, JSON-ready, from its ``StreamStatistics`` (written or read alike):
rates, bits per frame, and the symbols' entropy against the Huffman bits actually spent
(``fapcodec info``, the encoder's summary and the coding benchmark); per frame, per
refresh packet, per parameter and per symbol (``fapcodec report``)."""

from __future__ import annotations

import math

import numpy as np

from fapcodec.coding.packets import symbol_meaning
from fapcodec.coding.quantiser import PREDICT_LINEAR, from_micro
from fapcodec.coding.stream import DecodedStream, EncodedStream
from fapcodec.coding.surround_chunk import REACH_UNIT
from fapcodec.params import SHAPE_NAMES


def stream_statistics(stream: EncodedStream | DecodedStream) -> dict:
    """A JSON-ready summary of a written or a decoded stream."""
    header = stream.header
    statistics = stream.statistics
    frames = header.frame_count
    seconds = frames / float(header.fps)
    refresh = _refresh_frames(header)
    delta = ~refresh
    delta[0] = False
    counts = statistics.symbol_counts
    symbols = sum(counts.values())
    # a single symbol has entropy 0, not -0 (printed '-0.00')
    entropy = sum(c * math.log2(symbols / c) for c in counts.values()) if symbols else 0.0
    codewords = sum(c * statistics.code_lengths[s] for s, c in counts.items())
    bits = statistics.frame_bits
    intact = delta & statistics.used
    packet_bytes, file_bytes = statistics.packet_bytes, statistics.file_bytes
    payload = 8 * packet_bytes + int(bits[0])
    camera = header.camera
    return {
        "version": f"1.{statistics.minor_version}",
        "bytes": file_bytes,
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
                "unit": "range" if c.spec.fap is not None else c.spec.unit,
                "predictor": "linear" if c.order == PREDICT_LINEAR else "previous",
            }
            for c in header.coded
        ],
        "bits_per_frame_mean": float(bits.mean()),
        "bits_per_frame_max": int(bits.max()),
        "payload_bits": payload,
        "payload_kbit_per_s": payload / seconds / 1000,
        "total_kbit_per_s": 8 * file_bytes / seconds / 1000,
        "header_bytes": file_bytes - packet_bytes,
        "bits": {
            "first_frame": int(bits[0]),
            "refresh_packets": int(bits[refresh].sum()),
            "delta_codewords": codewords,
            "delta_escapes": int(bits[intact].sum())
            - codewords
            - header.check_bits * int(intact.sum()),
            "delta_checks": header.check_bits * int(intact.sum()),
            # byte alignment of the segments, and the packets of damaged frames
            "padding_and_unreadable": 8 * packet_bytes - int(bits[1:].sum()),
        },
        "symbols": symbols,
        "symbol_entropy_bits": entropy,
        "huffman_bits": codewords,
        "damage": [{"first": d.first, "last": d.last, "reason": d.reason} for d in stream.damage],
        "skipped_chunks": list(statistics.skipped_chunks),
        # the analysis preset that made the stream; None: unknown, its encr chunk absent
        # or damaged (preset_chunk says which)
        "preset": stream.preset,
        "preset_chunk": stream.preset_chunk,
        "intra": None
        if stream.intra is None
        else {
            "picture_bytes": len(stream.intra.picture),
            "codec": "AV1",
            "shape": dict(zip(SHAPE_NAMES, stream.intra.shape_values(), strict=True)),
            # the moved feature points (SHAP): name -> [dx, dy] in mm
            "shape_points": {name: [dx, dy] for name, dx, dy in stream.intra.shape_points()},
        },
        # the pictures of the open mouth (MOUT): the frame each shows from, its box in the
        # frame (x, y, width, height) and its bytes; and how many were damaged (concealed)
        "mouths": [
            {
                "frame": m.frame,
                "box": [m.x, m.y, m.width, m.height],
                "picture_bytes": len(m.picture),
                "mapping_parameters": len(m.mapping),
            }
            for m in stream.mouths
        ],
        "mouths_damaged": stream.mouths_damaged,
        # how far out frame 0's picture follows the head (SURR): radii of the head's
        # ellipse, and the shortening below it; None without an intact chunk (the default
        # reach), and whether one was damaged (concealed)
        "surround_reach": None
        if stream.surround_reach is None
        else dict(
            zip(
                ("followed", "falloff", "below"),
                (v / REACH_UNIT for v in stream.surround_reach),
                strict=True,
            )
        ),
        "surround_damaged": stream.surround_damaged,
        # the gain and offset (grey levels) the frames are shown under, least and most
        "light": _light_ranges(stream) if stream.codes_light else None,
    }


def _light_ranges(stream: EncodedStream | DecodedStream) -> dict:
    gain, offset = stream.light().T
    return {
        "gain": [float(gain.min()), float(gain.max())],
        "offset": [float(offset.min()), float(offset.max())],
    }


ACTIVE_FAPS = 6  # the FAP tracks a report shows


def stream_report(stream: EncodedStream | DecodedStream, active_faps: int = ACTIVE_FAPS) -> dict:
    """``stream_statistics`` and the detail behind it, JSON-ready: the bits of every frame
    (frame 0's are its values in the header; a damaged frame's are 0) and of every refresh
    packet, the bits each coded parameter costs, the symbol histogram, the coding
    efficiency (entropy / Huffman bits), and the decoded tracks of the ``active_faps``
    FAPs whose values vary most (standard deviation over the frames, normalised units)."""
    stats = stream_statistics(stream)
    statistics = stream.statistics
    bits = statistics.frame_bits
    header = stream.header
    parameters = [
        {
            "parameter": c.spec.column,
            "name": c.spec.name,
            "codeword_bits": float(codeword),
            "escape_bits": int(escape),
            "bits": float(codeword + escape),
        }
        for c, codeword, escape in zip(
            header.coded,
            statistics.parameter_codeword_bits,
            statistics.parameter_escape_bits,
            strict=True,
        )
    ]
    histogram = [
        {
            "symbol": symbol,
            "meaning": symbol_meaning(symbol),
            "count": count,
            "codeword_length": statistics.code_lengths[symbol],
        }
        for symbol, count in sorted(statistics.symbol_counts.items())
    ]
    values = from_micro(stream.micro)
    faps = [k for k, c in enumerate(header.coded) if c.spec.fap is not None]
    spread = values[:, faps].std(axis=0) if faps else np.zeros(0)
    active = [faps[k] for k in np.argsort(-spread, kind="stable")[:active_faps]]
    return {
        **stats,
        "bits_per_frame": bits.tolist(),
        "refresh_packets": [
            {"frame": int(f), "bits": int(bits[f])} for f in np.flatnonzero(_refresh_frames(header))
        ],
        "parameters": parameters,
        "symbol_histogram": histogram,
        # no symbols (every frame a refresh, or one frame): nothing was coded, no efficiency
        "coding_efficiency": (
            stats["symbol_entropy_bits"] / stats["huffman_bits"] if stats["huffman_bits"] else None
        ),
        "active_faps": {header.coded[k].spec.column: values[:, k].tolist() for k in active},
    }


def _refresh_frames(header) -> np.ndarray:
    """Which frames are coded by a refresh packet (frame 0 travels in the header)."""
    refresh = np.arange(header.frame_count) % header.refresh_interval == 0
    refresh[0] = False
    return refresh
