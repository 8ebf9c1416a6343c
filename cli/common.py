"""Options and error handling shared by the commands."""

from __future__ import annotations

import contextlib
import os
import re
import sys
from fractions import Fraction
from pathlib import Path

import click

from fapcodec.analysis.first_frame import parse_init_points
from fapcodec.analysis.presets import DEFAULT_PRESET, PRESET_NAMES
from fapcodec.errors import BitstreamError, FapcodecError

EXIT_BAD_INPUT = 2
EXIT_INTERRUPTED = 128 + 2  # SIGINT
EXIT_BROKEN_PIPE = 128 + 13  # SIGPIPE: what a shell reports for a reader that stopped early


class FapcodecGroup(click.Group):
    """Every user error ends as one line on stderr and exit code 2, never a traceback;
    Ctrl-C as one line and 130; a reader that stops early (``| head``) silently and 141."""

    def invoke(self, ctx):
        try:
            return super().invoke(ctx)
        except BrokenPipeError:
            # what is left to print goes nowhere, also at the interpreter's exit
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
            sys.exit(EXIT_BROKEN_PIPE)
        except FapcodecError as exc:
            command = self.commands.get(ctx.invoked_subcommand or "")
            click.echo(f"fapcodec: error: {exc.describe(flag_namer(command))}", err=True)
            sys.exit(EXIT_BAD_INPUT)
        except OSError as exc:
            click.echo(f"fapcodec: error: {exc.strerror or exc}: {exc.filename or ''}", err=True)
            sys.exit(EXIT_BAD_INPUT)
        except click.exceptions.NoArgsIsHelpError:
            raise  # a command given nothing shows its help
        except click.UsageError as exc:
            # one line, as fapcodec's own errors, where click's usage block takes four
            where = exc.ctx.command_path if exc.ctx is not None else ctx.command_path
            message = exc.format_message()
            click.echo(f"fapcodec: error: {message} ('{where} --help' lists the options)", err=True)
            sys.exit(exc.exit_code)
        except KeyboardInterrupt:
            # the outputs being written are gone by now; the shell's code for Ctrl-C
            click.echo("fapcodec: interrupted", err=True)
            sys.exit(EXIT_INTERRUPTED)


def flag_namer(command: click.Command | None):
    """The flag of ``command`` that gives a library option (``init_points``: --init-points)."""
    flags = {}
    for param in command.params if command else ():
        for opt in param.opts:
            if opt.startswith("--"):
                flags[opt[2:].replace("-", "_")] = flags[param.name] = opt
    return lambda option: flags.get(option, "--" + option.replace("_", "-"))


def parse_size(_ctx, _param, value: str | None):
    if value is None:
        return None
    match = re.fullmatch(r"(\d+)x(\d+)", value.strip())
    if not match:
        raise click.BadParameter(f"'{value}' is not WIDTHxHEIGHT, e.g. 352x288")
    width, height = int(match[1]), int(match[2])
    if not (64 <= width <= 4096 and 48 <= height <= 4096):
        raise click.BadParameter(f"{width}x{height} is outside 64x48 .. 4096x4096")
    if width % 2 or height % 2:
        raise click.BadParameter(f"{width}x{height}: width and height must be even (4:2:0)")
    return width, height


def parse_fps(_ctx, _param, value: str | None):
    if value is None:
        return None
    try:
        given = Fraction(value.strip())
    except (ValueError, ZeroDivisionError):
        raise click.BadParameter(
            f"'{value}' is not a frame rate (e.g. 12.5 or 30000/1001)"
        ) from None
    fps = given.limit_denominator(1001)
    if not 0 < given <= 240 or fps == 0:
        raise click.BadParameter(f"{value} is outside (0, 240] frames per second")
    return fps


class OutputPath(click.ParamType):
    """A path to write. A trailing '/' asks for a directory, which only an output of PNG
    frames can be, and then without a file suffix: ``out.y4m/`` is refused rather than
    written as the file ``out.y4m`` (which may be the user's)."""

    name = "path"

    def __init__(self, frames: bool = False):
        self.frames = frames

    def convert(self, value, param, ctx):
        text = os.fspath(value)
        path = Path(text)
        if text.endswith(("/", os.sep)):
            if not self.frames:
                self.fail(f"{text} ends with '/', but this output is a file", param, ctx)
            if path.suffix:
                self.fail(
                    f"{text}: a directory of PNG frames is named without a suffix "
                    f"({path.suffix} names a video file)",
                    param,
                    ctx,
                )
        return path


model_option = click.option(
    "--model",
    "model_path",
    type=click.Path(file_okay=False),
    envvar="FAPCODEC_MODEL_DIR",
    help="Head model directory (default: the built-in generic head; env FAPCODEC_MODEL_DIR).",
)
quiet_option = click.option("--quiet", "-q", is_flag=True, help="No progress bar.")


def preset_option(help_text: str):
    """``--preset``, the analysis preset (fapcodec.analysis.presets)."""
    return click.option(
        "--preset",
        type=click.Choice(PRESET_NAMES),
        default=DEFAULT_PRESET,
        show_default=True,
        help=help_text,
    )


def progress_bar(length: int, label: str, quiet: bool):
    """A progress bar on stderr, shown only on a terminal and without --quiet."""
    hidden = quiet or not sys.stderr.isatty()
    return click.progressbar(length=length, label=label, file=sys.stderr, hidden=hidden)


texture_option = click.option(
    "--texture",
    type=click.Choice(["auto", "model", "video"]),
    default="auto",
    show_default=True,
    help="What the head shows: 'video' fits the head to the person in frame 0 and maps "
    "frame 0 onto it (coded once as an intra picture); 'model' keeps the model's texture "
    "(for synthetic video of the model); 'auto' picks 'model' when frame 0 shows the model.",
)
init_points_option = click.option(
    "--init-points",
    "init_points",
    callback=lambda _ctx, _param, value: None if value is None else parse_init_points(value),
    metavar="X,Y,...",
    help="Eye centres, then mouth corners in frame 0 (pixels of the analysed picture, "
    "image-left first: 8 numbers), when the face detector does not find the face.",
)


def frames_phrase(count: int) -> str:
    """'1 frame', '2 frames'."""
    return f"{count} frame" if count == 1 else f"{count} frames"


def echo_damage(stream, pictures: bool = True) -> None:
    """On stderr, one warning per damaged run of frames of a decoded stream and, with
    ``pictures`` (the video is shown), one for its damaged pictures of the open mouth."""
    for damage in stream.damage:
        click.echo(
            f"fapcodec: warning: {_frame_range(damage.first, damage.last)} damaged "
            f"({damage.reason}); "
            "held the last good values",
            err=True,
        )
    damaged = stream.mouths_damaged
    if damaged and pictures:
        click.echo(
            f"fapcodec: warning: {damaged} picture{'' if damaged == 1 else 's'} of the open "
            "mouth damaged (CRC-32 mismatch); decoded as without it",
            err=True,
        )
    if stream.surround_damaged and pictures:
        click.echo(
            "fapcodec: warning: the surround's reach damaged (CRC-32 mismatch); "
            "shown at the default reach",
            err=True,
        )


def _frame_range(first: int, last: int) -> str:
    return f"frame {first}" if first == last else f"frames {first}-{last}"


@contextlib.contextmanager
def stream_named(path):
    """Errors of a stream found only while it is shown (its pictures, decoded then) name
    the stream's file, as those its reader finds do."""
    try:
        yield
    except BitstreamError as exc:
        raise BitstreamError(f"{path}: {exc.message}", exc.options) from None
