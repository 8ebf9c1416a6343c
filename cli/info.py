"""fapcodec info: what a .fapc stream holds and where its bits go."""

from __future__ import annotations

import json
from pathlib import Path

import click

from fapcodec.coding.statistics import stream_statistics
from fapcodec.decoder import read_stream_file


@click.command()
@click.argument(
    "stream_path", metavar="IN.fapc", type=click.Path(exists=True, dir_okay=False, path_type=Path)
)
@click.option("--json", "as_json", is_flag=True, help="Print the figures as one JSON object.")
def info(stream_path: Path, as_json: bool):
    """Print the header of IN.fapc, its frame count, bits per frame and rates.

    The FAP payload is the packet data plus the first frame's values; the total counts
    every byte of the file. Both are per second at the stream's frame rate.

    \b
    Example:
      fapcodec info talking.fapc
      fapcodec info talking.fapc --json
    """
    stats = stream_statistics(read_stream_file(stream_path))
    if as_json:
        click.echo(json.dumps(stats, indent=2))
        return
    bits = stats["bits"]
    symbols = stats["symbols"]
    frames = stats["frames"]
    coded = ", ".join(
        f"{c['parameter']} {c['step']:g}{' (linear)' if c['predictor'] == 'linear' else ''}"
        for c in stats["coded_parameters"]
    )
    camera = stats["camera"]
    lines = [
        ("stream", f"{stream_path}: version {stats['version']}, {stats['bytes']} bytes"),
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
            f"{symbols}: entropy {stats['symbol_entropy_bits'] / max(frames - 1, 1):.2f} "
            f"bits/frame, Huffman {stats['huffman_bits'] / max(frames - 1, 1):.2f} bits/frame",
        ),
        (
            "payload",
            ", ".join(f"{name.replace('_', ' ')} {value}" for name, value in bits.items())
            + " (bits)",
        ),
        ("header", f"{stats['header_bytes']} bytes"),
    ]
    if stats["skipped_chunks"]:
        lines.append(("skipped", ", ".join(stats["skipped_chunks"])))
    damage = stats["damage"]
    lines.append(
        (
            "damage",
            "; ".join(f"frames {d['first']}-{d['last']}: {d['reason']}" for d in damage)
            if damage
            else "none",
        )
    )
    for name, text in lines:
        click.echo(f"{name:<11} {text}")
