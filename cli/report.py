"""fapcodec report: where a stream's bits go, its decoded quality, and a plot of both."""

from __future__ import annotations

import contextlib
import json
from pathlib import Path

import click

from fapcodec.coding import read_stream_file
from fapcodec.coding.statistics import stream_report
from fapcodec.fileio import atomic_output, check_outputs
from fapcodec.model import load_model
from fapcodec.pipeline.decoder import open_stream
from fapcodec.reporting import reference_quality, report_lines, write_plot
from fapcodec.video import open_video

from .common import OutputPath, model_option, parse_size, progress_bar, quiet_option, stream_named


@click.command()
@click.argument(
    "stream_path", metavar="IN.fapc", type=click.Path(exists=True, dir_okay=False, path_type=Path)
)
@click.option(
    "--reference",
    "reference_path",
    type=click.Path(exists=True, path_type=Path),
    help="The video the stream was coded from: adds luma PSNR per frame, full and facial area.",
)
@click.option(
    "--input-size",
    callback=parse_size,
    help="WIDTHxHEIGHT of the frames of a raw .yuv reference (its rate is the stream's).",
)
@click.option(
    "--json",
    "json_path",
    type=OutputPath(),
    help="Also write the report as one JSON object to this file.",
)
@click.option(
    "--plot",
    "plot_path",
    type=OutputPath(),
    help="Also draw bits per frame, PSNR per frame and the most active FAPs into this PNG.",
)
@model_option
@quiet_option
def report(stream_path: Path, reference_path, input_size, json_path, plot_path, model_path, quiet):
    """Report where the bits of IN.fapc go and, with --reference, its decoded quality.

    Prints the summary of `fapcodec info`, the coding efficiency (symbol entropy against
    the Huffman bits spent), the bits of each coded parameter (a run's or an end's codeword
    shared by the parameters it covers), the symbol histogram and the bits of every frame.
    With --reference VIDEO (conformed as encode conforms its input: cropped and scaled
    to the stream's picture, resampled to its rate; as many frames), every frame is rendered
    and its luma PSNR measured over the full frame, over the facial area (the reference's
    face box: OpenCV's Haar box of its frame 0, enlarged 20 %, the same pixels for every
    codec) and inside the head model's silhouette; this needs OpenGL and the stream's head
    model (--model).

    The JSON holds every key of `fapcodec info --json` plus bits_per_frame,
    refresh_packets, parameters, symbol_histogram, coding_efficiency, active_faps (the
    decoded tracks of the FAPs that vary most) and, with --reference, quality (psnr_db,
    face_box, face_box_psnr_db, face_psnr_db (the silhouette), psnr_mean_db,
    face_box_psnr_mean_db, face_psnr_mean_db, identical_frames: the means leave out frames
    identical to the reference).

    \b
    Example:
      fapcodec report talking.fapc
      fapcodec report talking.fapc --reference talking.y4m --json report.json --plot report.png
    """
    outputs = [p for p in (json_path, plot_path) if p is not None]
    inputs = [stream_path, *([reference_path] if reference_path else [])]
    check_outputs(outputs, inputs)
    reference = model = None
    if reference_path is not None:
        model = load_model(model_path)
    stream = read_stream_file(stream_path) if model is None else open_stream(stream_path, model)
    if reference_path is not None:
        # conformed as encode conforms its input: the original clip is a valid reference
        camera = stream.header.camera
        reference = open_video(
            reference_path,
            fps=stream.header.fps,
            size=(camera.width, camera.height),
            input_size=input_size,
        )
    figures = stream_report(stream)
    with contextlib.ExitStack() as files:
        # claimed before the rendering, so a bad output path fails at once
        json_tmp = files.enter_context(atomic_output(json_path)) if json_path else None
        plot_tmp = files.enter_context(atomic_output(plot_path)) if plot_path else None
        if reference is not None:
            with progress_bar(stream.header.frame_count, "measuring", quiet) as bar:
                with stream_named(stream_path):
                    quality = reference_quality(stream, model, reference, bar.update)
                figures["quality"] = quality
        if json_tmp is not None:
            json_tmp.write_text(json.dumps({"stream": str(stream_path), **figures}, indent=2))
        if plot_tmp is not None:
            write_plot(plot_tmp, figures, stream_path.name)
    for line in report_lines(stream_path, figures):
        click.echo(line)
    if outputs:
        click.echo(f"wrote {' and '.join(str(p) for p in outputs)}")
