"""fapcodec analyze: estimate head pose and FAPs of every frame of a video."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import click
import numpy as np

from fapcodec.analysis.presets import preset_settings
from fapcodec.analysis.pyramid import check_analysable
from fapcodec.fapfile import read_parameter_sequence
from fapcodec.fileio import atomic_output, check_outputs
from fapcodec.model import load_model
from fapcodec.params import parameter_csv_text
from fapcodec.pipeline.encoder import analyse, start_analysis
from fapcodec.video import CIF, open_video

from .common import (
    OutputPath,
    frames_phrase,
    init_points_option,
    model_option,
    parse_fps,
    parse_size,
    preset_option,
    progress_bar,
    quiet_option,
    texture_option,
)
from .verbose import echo_analysis_statistics, tracking_note


@click.command()
@click.argument("video", type=click.Path(exists=True, path_type=Path))
@click.option(
    "--faps",
    "faps_path",
    required=True,
    type=OutputPath(),
    help="Write the estimated parameters of every frame to this CSV.",
)
@click.option(
    "--fps",
    callback=parse_fps,
    help="Resample VIDEO to this rate by its timestamps (default: its own). The rate of a "
    ".yuv (required) or of PNGs [12.5], which store none.",
)
@click.option(
    "--size",
    callback=parse_size,
    help="WIDTHxHEIGHT to analyse at: VIDEO is centre-cropped to its aspect and scaled [352x288].",
)
@click.option(
    "--input-size",
    callback=parse_size,
    help="WIDTHxHEIGHT of the frames of a raw .yuv VIDEO (not the analysis size: --size).",
)
@click.option(
    "--init",
    "init_path",
    type=click.Path(exists=True, dir_okay=False, path_type=Path),
    help="Parameter CSV or MPEG-4 .fap file whose first frame is the first frame's start "
    "(default: neutral).",
)
@click.option(
    "--levels",
    type=click.IntRange(1, 6),
    help="Pyramid levels (default: halve until the coarsest is about 88 pixels wide).",
)
@preset_option(
    "The analysis' speed against its accuracy, as encode's (--levels and "
    "--max-iterations replace what it sets)."
)
@click.option(
    "--max-iterations",
    type=click.IntRange(1, 100),
    help="Gauss-Newton steps per pyramid level and stage (global motion, all parameters, "
    "the finest level's closing steps), up to 3 times as many while a step still gains "
    "[default: the preset's].",
)
@click.option("--global-only", is_flag=True, help="Estimate head rotation and translation only.")
@texture_option
@init_points_option
@model_option
@quiet_option
@click.option(
    "--verbose", "-v", is_flag=True, help="Print per-frame iterations per level and residual."
)
def analyze(
    video,
    faps_path,
    fps,
    size,
    input_size,
    init_path,
    levels,
    preset,
    max_iterations,
    global_only,
    texture,
    init_points,
    model_path,
    quiet,
    verbose,
):
    """Estimate the parameters of every frame of VIDEO by analysis-by-synthesis.

    The head model is fitted coarse to fine (eqs. 4-9 of Eisert & Girod), each frame
    starting from the previous frame's estimate. The output is the parameter CSV (FAPs
    normalised to [-1, 1], head translation in mm), unquantised.

    \b
    Example:
      fapcodec synth --script talking -o talking.y4m
      fapcodec analyze talking.y4m --faps estimated.csv
    """
    check_outputs([faps_path], [video, init_path])
    source = open_video(video, fps=fps, size=size or CIF, input_size=input_size)
    check_analysable(*source.stored_size, video)
    model = load_model(model_path)
    initial = None
    if init_path is not None:
        initial = read_parameter_sequence(init_path, model.layout)[0]
    start = start_analysis(model, source.first_frame_rgb(), texture, initial, init_points)
    settings = preset_settings(start.settings, preset)
    settings = dataclasses.replace(
        settings,
        levels=levels or settings.levels,
        # explicit levels are all used, whatever the preset caps
        max_levels=None if levels else settings.max_levels,
        max_iterations=max_iterations or settings.max_iterations,
        global_only=global_only,
    )
    # claimed before the slow analysis, so a bad output path fails at once
    with atomic_output(faps_path) as faps_tmp:
        with progress_bar(source.frame_count, "analysing", quiet) as bar:
            values, reports = analyse(start, source.frames_luma(), bar.update, settings)
        if verbose:
            echo_analysis_statistics(reports)
        faps_tmp.write_text(parameter_csv_text(model.layout, values))
    steps = np.mean([sum(r.iterations) for r in reports if r.estimated] or [0])
    click.echo(
        f"analysed {frames_phrase(len(values))} ({steps:.1f} steps per frame, texture "
        f"{start.texture}, preset {preset}){tracking_note(reports)} -> {faps_path}"
    )
