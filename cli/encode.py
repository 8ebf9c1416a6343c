"""fapcodec encode: analyse a video (or take a parameter file) and write a .fapc stream."""

from __future__ import annotations

import contextlib
import dataclasses
import time
from pathlib import Path

import click

from fapcodec.analysis.pyramid import check_analysable
from fapcodec.camera import Camera
from fapcodec.coding.statistics import stream_statistics
from fapcodec.errors import InputError
from fapcodec.fapfile import read_parameter_sequence
from fapcodec.fileio import atomic_output, check_outputs
from fapcodec.model import load_model
from fapcodec.params import parameter_csv_text
from fapcodec.pipeline.encoder import (
    DEFAULT_QUALITY_DB,
    DEFAULT_REFRESH_SECONDS,
    MIN_QUALITY_DB,
    REAL_VIDEO_MAX_PAYLOAD,
    EncoderSettings,
    analyse,
    encode_parameters,
    light_of,
    start_analysis,
    stream_header,
)
from fapcodec.scene import Scene
from fapcodec.synthesis import SCRIPT_FILE_SUFFIXES, script_frame_rate
from fapcodec.video import CIF, DEFAULT_FPS, open_video
from fapcodec.video.still import DEFAULT_INTRA_CRF, MAX_INTRA_CRF

from .common import (
    OutputPath,
    first_frame,
    frames_phrase,
    init_points_option,
    model_option,
    parse_fps,
    parse_size,
    progress_bar,
    quiet_option,
    texture_option,
)
from .verbose import echo_analysis_statistics, tracking_note

# what only the analysis of a video uses: refused for a parameter file, not ignored
VIDEO_ONLY_OPTIONS = ("faps_path", "input_size", "texture", "init_points", "intra_crf")


@click.command()
@click.argument("source", metavar="INPUT", type=click.Path(exists=True, path_type=Path))
@click.option(
    "-o",
    "--output",
    required=True,
    type=OutputPath(),
    help="The stream to write (.fapc).",
)
@click.option(
    "--faps",
    "faps_path",
    type=OutputPath(),
    help="Also write the unquantised estimates of the analysis to this CSV.",
)
@click.option(
    "--fps",
    callback=parse_fps,
    help="Frame rate: a video is resampled to it by its timestamps (default: its own); "
    "the rate of a CSV [12.5] or .fap file [its own], a .yuv (required) or PNGs [12.5].",
)
@click.option(
    "--size",
    callback=parse_size,
    help="WIDTHxHEIGHT: a video is centre-cropped to its aspect and scaled to it for the "
    "analysis; the picture of a parameter file [352x288].",
)
@click.option(
    "--input-size",
    callback=parse_size,
    help="WIDTHxHEIGHT of the frames of a raw .yuv INPUT (not the analysis size: --size).",
)
@click.option(
    "--quality",
    type=click.FloatRange(20, 80),
    help="PSNR (dB) the quantisation error alone may leave; higher costs more bits "
    f"[default: {DEFAULT_QUALITY_DB:g}, lowered for a real video until --max-rate holds].",
)
@click.option(
    "--max-rate",
    "max_rate",
    type=click.FloatRange(0, 1000),
    help="Cap on the FAP payload in kbit/s: the quality is lowered in 1 dB steps until the "
    f"stream fits; 0 for no cap [default: {REAL_VIDEO_MAX_PAYLOAD:g} for a real video, "
    "none for video of the model].",
)
@click.option(
    "--refresh",
    type=click.FloatRange(0, 3600),
    default=DEFAULT_REFRESH_SECONDS,
    show_default=True,
    help="Seconds between refresh packets (absolute values); 0 refreshes every frame.",
)
@texture_option
@init_points_option
@click.option(
    "--intra-crf",
    type=click.IntRange(0, MAX_INTRA_CRF),
    default=DEFAULT_INTRA_CRF,
    show_default=True,
    help="AV1 quality of the intra picture (frame 0) of a real video; higher is smaller.",
)
@model_option
@quiet_option
@click.option(
    "--verbose", "-v", is_flag=True, help="Print the analysis' iterations per level and residual."
)
def encode(
    source: Path,
    output,
    faps_path,
    fps,
    size,
    input_size,
    quality,
    max_rate,
    refresh,
    texture,
    init_points,
    intra_crf,
    model_path,
    quiet,
    verbose,
):
    """Analyse INPUT and code its parameters into a stream.

    INPUT is a video (.y4m, .mp4, .mov, .mkv, .webm, .avi, raw .264 or .yuv, or a directory
    of PNGs), conformed to --size and --fps and analysed frame by frame, or a
    parameter CSV or MPEG-4 .fap file, coded as it is (no analysis; --size and --fps give
    the picture).
    A video of a real person is fitted in its first frame, which the stream carries once
    as an AV1 intra picture (the person's texture and the background).

    \b
    Example:
      fapcodec synth --script talking -o talking.y4m
      fapcodec encode talking.y4m -o talking.fapc --faps estimated.csv
      fapcodec encode estimated.csv --size 352x288 --fps 12.5 -o again.fapc
      fapcodec encode person.y4m -o person.fapc --init-points 150,110,200,110,155,170,195,170
    """
    started = time.perf_counter()
    is_parameters = source.suffix.lower() in SCRIPT_FILE_SUFFIXES and source.is_file()
    if is_parameters:
        context = click.get_current_context()
        for option in context.command.params:
            given = context.get_parameter_source(option.name)
            if option.name in VIDEO_ONLY_OPTIONS and given != click.core.ParameterSource.DEFAULT:
                raise InputError(
                    f"{option.opts[-1]} is for a video INPUT; a parameter file is not analysed"
                )
    check_outputs([output, faps_path], [source])
    model = load_model(model_path)
    settings = EncoderSettings(
        quality_db=quality or DEFAULT_QUALITY_DB,
        refresh_seconds=refresh,
        max_payload_kbit_per_s=max_rate or None,
    )
    intra, light, note = None, None, ""
    with contextlib.ExitStack() as outputs:
        # claimed before the slow analysis, so a bad output path fails at once
        stream_tmp = outputs.enter_context(atomic_output(output))
        faps_tmp = outputs.enter_context(atomic_output(faps_path)) if faps_path else None
        if is_parameters:
            values = read_parameter_sequence(source, model.layout)
            scene = Scene(model, Camera.for_size(*(size or CIF)))
            fps = fps or script_frame_rate(str(source), DEFAULT_FPS)
        else:
            video = open_video(source, fps=fps, size=size or CIF, input_size=input_size)
            check_analysable(*video.stored_size, source)
            fps = video.fps
            stream_header(
                Scene(model, Camera.for_size(video.width, video.height)),
                fps,
                video.frame_count,
                settings,
            )  # refuse before analysing
            start = start_analysis(
                model, first_frame(video), texture, init_points=init_points, intra_crf=intra_crf
            )
            scene, intra = start.scene, start.intra
            if max_rate is None and start.photo is not None:
                settings = dataclasses.replace(
                    settings, max_payload_kbit_per_s=REAL_VIDEO_MAX_PAYLOAD
                )
            with progress_bar(video.frame_count, "analysing", quiet) as bar:
                values, reports = analyse(start, video.frames_luma(), progress=bar.update)
            if verbose:
                echo_analysis_statistics(reports)
            note = tracking_note(reports)
            light = light_of(reports)
        stream = encode_parameters(scene, values, fps, settings, intra=intra, light=light)
        stream_tmp.write_bytes(stream.data)
        if faps_tmp is not None:
            faps_tmp.write_text(parameter_csv_text(model.layout, values))
    stats = stream_statistics(stream)
    cap = settings.max_payload_kbit_per_s
    if cap is not None and stats["payload_kbit_per_s"] > cap:
        click.echo(
            f"fapcodec: warning: the FAP payload {stats['payload_kbit_per_s']:.3f} kbit/s is "
            f"above --max-rate {cap:g} even at the lowest quality ({MIN_QUALITY_DB:g} dB)",
            err=True,
        )
    click.echo(
        f"encoded {frames_phrase(len(values))} {scene.camera.width}x{scene.camera.height} at "
        f"{float(fps):g} Hz: FAP payload {stats['payload_kbit_per_s']:.3f} kbit/s, total "
        f"{stats['total_kbit_per_s']:.3f} kbit/s ({len(stream.data)} bytes) in "
        f"{time.perf_counter() - started:.1f} s{note} -> {output}"
    )
