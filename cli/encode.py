"""fapcodec encode: analyse a video (or take a parameter file) and write a .fapc stream."""

from __future__ import annotations

import contextlib
import time
from pathlib import Path

import click

from fapcodec.coding.statistics import stream_statistics
from fapcodec.errors import InputError
from fapcodec.fapfile import read_parameter_sequence
from fapcodec.fileio import atomic_output, check_outputs
from fapcodec.model import load_model
from fapcodec.params import parameter_csv_text
from fapcodec.pipeline.encoder import (
    DEFAULT_QUALITY_DB,
    DEFAULT_REFRESH_SECONDS,
    FACE_POINTS,
    MIN_QUALITY_DB,
    REAL_VIDEO_MAX_PAYLOAD,
    SHAPES,
    EncodeOptions,
    encode_parameter_sequence,
    encode_video,
)
from fapcodec.synthesis import SCRIPT_FILE_SUFFIXES, script_frame_rate
from fapcodec.video import CIF, DEFAULT_FPS, open_video
from fapcodec.video.still import DEFAULT_INTRA_CRF, MAX_INTRA_CRF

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

# what only the analysis of a video uses: refused for a parameter file, not ignored
VIDEO_ONLY_OPTIONS = ("faps_path", "input_size", "texture", "init_points", "intra_crf", "face")
VIDEO_ONLY_OPTIONS += ("face_points", "shape", "preset", "mouth_picture", "surround_reach")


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
@click.option(
    "--face-points",
    type=click.Choice(FACE_POINTS),
    default="haar",
    show_default=True,
    help="What finds the face in a real video: OpenCV's Haar cascades, or the face mesh "
    "(fetch-models), which fits pitch and yaw too, fits a face anywhere in the picture "
    "and chooses among several faces (--face).",
)
@click.option(
    "--face",
    type=click.IntRange(0, 31),
    default=0,
    show_default=True,
    help="With --face-points mesh, of several faces in the first frame the one to code "
    "and follow: 0 the largest, 1 the next largest, ...",
)
@click.option(
    "--shape",
    type=click.Choice(SHAPES),
    default="features",
    show_default=True,
    help="How the generic head is made the person's in a real video: its proportions (six "
    "parameters) and its feature points moved onto the first frame's face-mesh landmarks, "
    "or the proportions alone.",
)
@click.option(
    "--mouth-picture/--no-mouth-picture",
    default=True,
    show_default=True,
    help="In a real video, send the mouth as a small AV1 picture where it opens wider than "
    "before, so that the decoded mouth shows the person's teeth and cavity (stream "
    "version 1.5; 4 kbit of them at once, then at most 0.25 kbit/s).",
)
@click.option(
    "--surround-reach/--no-surround-reach",
    default=True,
    show_default=True,
    help="In a real video, measure on the clip how far out the first frame's picture "
    "follows the head (hair, neck, the room beside the face) and send it (stream version "
    "1.6, 18 bytes; a few seconds after the analysis); without, the decoder shows the "
    "default reach, 1.35 + 1.0 head radii.",
)
@preset_option(
    "The analysis' speed against its accuracy, as x264's presets: precise is the "
    "paper's analysis, fast the fewest steps; decoding does not depend on it."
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
    face_points,
    face,
    shape,
    mouth_picture,
    surround_reach,
    preset,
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
      fapcodec encode talking.y4m -o talking.fapc --preset fast
      fapcodec encode estimated.csv --size 352x288 --fps 12.5 -o again.fapc
      fapcodec encode person.y4m -o person.fapc --init-points 150,110,200,110,155,170,195,170
    """
    started = time.perf_counter()
    is_parameters = source.suffix.lower() in SCRIPT_FILE_SUFFIXES and source.is_file()
    if is_parameters:
        refuse_video_only_options(click.get_current_context())
    check_outputs([output, faps_path], [source])
    model = load_model(model_path)
    options = EncodeOptions(
        quality_db=quality,
        max_payload_kbit_per_s=max_rate,
        refresh_seconds=refresh,
        texture=texture,
        init_points=init_points,
        intra_crf=intra_crf,
        face=face,
        face_points=face_points,
        shape=shape,
        preset=preset,
        mouth_picture=mouth_picture,
        surround_reach=surround_reach,
    )
    with contextlib.ExitStack() as outputs:
        # claimed before the slow analysis, so a bad output path fails at once
        stream_tmp = outputs.enter_context(atomic_output(output))
        faps_tmp = outputs.enter_context(atomic_output(faps_path)) if faps_path else None
        if is_parameters:
            values = read_parameter_sequence(source, model.layout)
            fps = fps or script_frame_rate(str(source), DEFAULT_FPS)
            result = encode_parameter_sequence(model, values, fps, size or CIF, options)
        else:
            video = open_video(source, fps=fps, size=size or CIF, input_size=input_size)
            with progress_bar(video.frame_count, "analysing", quiet) as bar:
                result = encode_video(model, video, options, progress=bar.update)
            if verbose:
                echo_analysis_statistics(result.reports)
        stream_tmp.write_bytes(result.stream.data)
        if faps_tmp is not None:
            faps_tmp.write_text(parameter_csv_text(model.layout, result.values))
    stats = stream_statistics(result.stream)
    if result.over_cap:
        click.echo(
            f"fapcodec: warning: the FAP payload {stats['payload_kbit_per_s']:.3f} kbit/s is "
            f"above --max-rate {result.settings.max_payload_kbit_per_s:g} even at the lowest "
            f"quality ({MIN_QUALITY_DB:g} dB)",
            err=True,
        )
    camera = result.scene.camera
    click.echo(
        f"encoded {frames_phrase(len(result.values))} {camera.width}x{camera.height} at "
        f"{float(result.fps):g} Hz: FAP payload {stats['payload_kbit_per_s']:.3f} kbit/s, total "
        f"{stats['total_kbit_per_s']:.3f} kbit/s ({len(result.stream.data)} bytes) in "
        f"{time.perf_counter() - started:.1f} s"
        f"{'' if is_parameters else f', preset {preset}'}{tracking_note(result.reports)}"
        f"{faces_note(result.faces, result.face)} -> {output}"
    )


def faces_note(faces: int, face: int) -> str:
    """'' for one face; else which of them was coded and how to choose another."""
    if faces < 2:
        return ""
    which = "the largest" if face == 0 else f"face {face} (0 is the largest)"
    return f"; frame 0 shows {faces} faces, coded {which} (--face chooses another)"


def refuse_video_only_options(context: click.Context) -> None:
    """A parameter file is not analysed: an option only the analysis uses is an error."""
    for option in context.command.params:
        given = context.get_parameter_source(option.name)
        if option.name in VIDEO_ONLY_OPTIONS and given != click.core.ParameterSource.DEFAULT:
            flag = option.opts[-1]
            if getattr(option, "secondary_opts", None) and context.params[option.name] is False:
                flag = option.secondary_opts[-1]  # the --no- form was given
            raise InputError(f"{flag} is for a video INPUT; a parameter file is not analysed")
