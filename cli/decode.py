"""fapcodec decode: a .fapc stream back to parameters and rendered video."""

from __future__ import annotations

import contextlib
import time
from pathlib import Path

import click

from fapcodec.errors import InputError
from fapcodec.fileio import atomic_output, check_outputs
from fapcodec.model import load_model
from fapcodec.params import parameter_csv_text
from fapcodec.pipeline.decoder import open_stream, render_decoded

from .common import (
    OutputPath,
    echo_damage,
    frames_phrase,
    model_option,
    progress_bar,
    quiet_option,
    stream_named,
)


@click.command()
@click.argument(
    "stream_path", metavar="IN.fapc", type=click.Path(exists=True, dir_okay=False, path_type=Path)
)
@click.option(
    "-o",
    "--output",
    type=OutputPath(frames=True),
    help="Video: .mp4 (H.264), .y4m (lossless 4:2:0) or a directory of PNGs.",
)
@click.option(
    "--faps",
    "faps_path",
    type=OutputPath(),
    help="Write the decoded parameters to this CSV (no rendering needed for this alone).",
)
@model_option
@quiet_option
def decode(stream_path: Path, output, faps_path, model_path, quiet):
    """Decode IN.fapc and render every frame at the stream's picture size and camera.

    Damaged packets are reported on stderr; their frames repeat the last good values
    until the next refresh packet.

    \b
    Example:
      fapcodec decode talking.fapc -o decoded.mp4 --faps decoded.csv
      fapcodec decode talking.fapc --faps decoded.csv
    """
    started = time.perf_counter()
    if output is None and faps_path is None:
        raise InputError("nothing to write: give -o VIDEO and/or --faps CSV")
    check_outputs([output, faps_path], [stream_path])
    model = load_model(model_path)
    stream = open_stream(stream_path, model)
    echo_damage(stream, pictures=output is not None)
    header = stream.header
    with contextlib.ExitStack() as outputs:
        faps_tmp = outputs.enter_context(atomic_output(faps_path)) if faps_path else None
        if output is not None:
            bar = outputs.enter_context(progress_bar(header.frame_count, "rendering", quiet))
            with stream_named(stream_path):
                render_decoded(stream, model, output, progress=bar.update)
        if faps_tmp is not None:
            # with the light's columns when the stream codes it: every decoded value
            shown = model.layout.with_light(stream.codes_light)
            faps_tmp.write_text(parameter_csv_text(shown, stream.values(shown)))
    written = " and ".join(str(p) for p in (output, faps_path) if p is not None)
    click.echo(
        f"decoded {frames_phrase(header.frame_count)} {header.camera.width}x{header.camera.height} "
        f"at {float(header.fps):g} Hz in {time.perf_counter() - started:.1f} s -> {written}"
    )
