"""fapcodec synth: render a parameter sequence to video."""

from __future__ import annotations

import contextlib
from fractions import Fraction
from pathlib import Path

import click

from fapcodec.camera import Camera
from fapcodec.fileio import atomic_output, check_outputs
from fapcodec.model import load_model
from fapcodec.params import parameter_csv_text
from fapcodec.pipeline.sequence import render_sequence
from fapcodec.scene import Scene
from fapcodec.synthesis import SCRIPT_FILE_SUFFIXES, load_script, script_frame_rate
from fapcodec.video import DEFAULT_FPS

from .common import (
    OutputPath,
    frames_phrase,
    model_option,
    parse_fps,
    parse_size,
    progress_bar,
    quiet_option,
)


@click.command()
@click.option(
    "--script",
    default="talking",
    show_default=True,
    help="table1 (the paper's Table 1 pair), talking (a speaking head), a parameter .csv or "
    "an MPEG-4 .fap file.",
)
@click.option("--frames", type=click.IntRange(1, 100_000), help="Frames to render.")
@click.option(
    "--fps", callback=parse_fps, help="Frame rate (default: a .fap script's own, else 12.5)."
)
@click.option(
    "--size", default="352x288", show_default=True, callback=parse_size, help="WIDTHxHEIGHT."
)
@click.option(
    "-o",
    "--output",
    required=True,
    type=OutputPath(frames=True),
    help="Video: .y4m (4:2:0), .mp4 (H.264) or a directory of PNGs.",
)
@click.option(
    "--truth",
    type=OutputPath(),
    help="Also write the rendered parameters to this CSV.",
)
@model_option
@quiet_option
def synth(script, frames, fps: Fraction, size, output: Path, truth, model_path, quiet):
    """Render the head model animated by a parameter sequence.

    \b
    Example:
      fapcodec synth --script talking -o talking.y4m --truth talking.csv
      fapcodec synth --script table1 --size 176x144 -o pair/
      fapcodec synth --script anger.fap -o anger.mp4        # at the file's frame rate
    """
    script_path = [Path(script)] if script.lower().endswith(SCRIPT_FILE_SUFFIXES) else []
    check_outputs([output, truth], script_path)
    model = load_model(model_path)
    fps = fps or script_frame_rate(script, DEFAULT_FPS)
    values = load_script(script, model.layout, frames, float(fps))
    scene = Scene(model, Camera.for_size(*size))
    with contextlib.ExitStack() as outputs:
        # the truth file is claimed first and committed last: a run that cannot write it
        # fails before rendering and leaves every existing output as it was
        truth_tmp = outputs.enter_context(atomic_output(truth)) if truth else None
        with progress_bar(len(values), "rendering", quiet) as bar:
            render_sequence(scene, values, output, fps, progress=bar.update)
        if truth_tmp is not None:
            truth_tmp.write_text(parameter_csv_text(model.layout, values))
    click.echo(
        f"wrote {frames_phrase(len(values))} {size[0]}x{size[1]} at {float(fps):g} Hz to {output}"
    )
