"""fapcodec export-fap: a stream or a parameter CSV as an MPEG-4 .fap file."""

from __future__ import annotations

import re
from fractions import Fraction
from pathlib import Path

import click
import numpy as np

from fapcodec.errors import InputError
from fapcodec.fapfile import fap_sequence, write_fap_file
from fapcodec.fileio import check_outputs
from fapcodec.model import load_model
from fapcodec.params import TRANSLATIONS, read_parameter_csv
from fapcodec.pipeline.decoder import open_stream
from fapcodec.video import DEFAULT_FPS

from .common import OutputPath, echo_damage, frames_phrase, model_option, parse_fps


@click.command("export-fap")
@click.argument(
    "source",
    metavar="IN.fapc|IN.csv",
    type=click.Path(exists=True, dir_okay=False, path_type=Path),
)
@click.option(
    "-o",
    "--output",
    required=True,
    type=OutputPath(),
    help="The .fap file to write.",
)
@click.option("--name", help="Sequence name in the header (default: IN's name without suffix).")
@click.option(
    "--fps", callback=parse_fps, help="Frame rate of a CSV input [12.5]; a stream has its own."
)
@model_option
def export_fap(source: Path, output: Path, name, fps: Fraction | None, model_path):
    """Write IN (a .fapc stream or a parameter CSV) as an MPEG-4 ASCII .fap file, the
    format FAP players such as Xface and Greta read.

    Every frame has a mask line and a value line; values are integers in each FAP's
    MPEG-4 unit, measured with this head model's FAPUs (1/1024 of its feature-point
    distances; 1e-5 rad for angles). FAPs the model does not implement are masked off.
    Head translation (tx, ty, tz) has no MPEG-4 FAP (it belongs to the scene transform)
    and is left out.

    \b
    Example:
      fapcodec export-fap talking.fapc -o talking.fap
      fapcodec export-fap estimated.csv --fps 25 --name smile -o smile.fap
    """
    kind = source.suffix.lower()
    if kind not in (".fapc", ".csv"):
        raise InputError(f"{source}: IN must be a .fapc stream or a parameter .csv")
    if kind == ".fapc" and fps is not None:
        raise InputError("--fps is for a CSV input; a stream carries its own frame rate")
    check_outputs([output], [source])
    model = load_model(model_path)
    if kind == ".fapc":
        stream = open_stream(source, model)
        echo_damage(stream, pictures=False)
        values, fps = stream.values(model.layout), stream.header.fps
    else:
        values, fps = read_parameter_csv(source, model.layout), fps or DEFAULT_FPS
    name = name or re.sub(r"[\s#]+", "_", source.stem)  # the header's name is one word
    sequence = fap_sequence(model.layout, values, name, fps)
    write_fap_file(output, sequence)
    translation = np.abs(values[:, : len(TRANSLATIONS)]).max()
    dropped = f"; head translation (up to {translation:.1f} mm) left out" if translation else ""
    click.echo(
        f"wrote {frames_phrase(len(sequence))} at {float(fps):g} Hz, {len(model.layout.faps)} FAPs "
        f"-> {output}{dropped}"
    )
