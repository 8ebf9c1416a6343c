"""The fapcodec command line: a thin layer over the library."""

from __future__ import annotations

import contextlib
import os
import signal
import warnings

import click

from fapcodec.fapfile import FapFileWarning
from fapcodec.fileio import remove_unfinished_outputs

from .analyze import analyze
from .common import FapcodecGroup
from .decode import decode
from .encode import encode
from .export_fap import export_fap
from .fetch_models import fetch_models_command
from .info import info
from .report import report
from .synth import synth


@contextlib.contextmanager
def warnings_as_lines():
    """The library's warnings to the user print as one line on stderr, like its errors."""
    with warnings.catch_warnings():
        show_default = warnings.showwarning

        def show(message, category, filename, lineno, file=None, line=None):
            if issubclass(category, FapFileWarning):
                click.echo(f"fapcodec: warning: {message}", err=True)
            else:
                show_default(message, category, filename, lineno, file, line)

        warnings.showwarning = show
        yield


def _stopped(signum, _frame):
    """SIGTERM and Ctrl-C end the command at once: every output being written is removed
    (fapcodec.fileio.atomic_output) and the exit code is the shell's, 128 + the signal.

    Not by raising an exception: one that arrives while a finaliser runs (a GL or video
    object freed by the garbage collector) is printed and ignored by Python, and the
    command ran on to its end (a test run once saw `synth` exit 0 after SIGINT)."""
    remove_unfinished_outputs()
    if signum == signal.SIGINT:
        click.echo("fapcodec: interrupted", err=True)
    os._exit(128 + signum)


@contextlib.contextmanager
def _stopping_at_once():
    """:func:`_stopped` handles SIGTERM and SIGINT while a command runs; the handlers
    before are back afterwards (a test runner's Ctrl-C stays its own)."""
    previous = {}
    with contextlib.suppress(ValueError):  # only the main thread may set them
        for signum in (signal.SIGTERM, signal.SIGINT):
            previous[signum] = signal.signal(signum, _stopped)
    try:
        yield
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)


@click.group(cls=FapcodecGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="fapcodec")
@click.pass_context
def main(ctx):
    """Model-based video coding of talking heads (Eisert & Girod 1997).

    A 3D head model animated by MPEG-4 facial animation parameters (FAPs) is fitted to
    video, the FAPs are coded at well under 1 kbit/s, and the decoder renders the head.

    \b
    Example:
      fapcodec synth --script talking -o talking.y4m
      fapcodec encode talking.y4m -o talking.fapc
      fapcodec decode talking.fapc -o decoded.mp4
      fapcodec report talking.fapc --reference talking.y4m --plot report.png
    """
    ctx.with_resource(warnings_as_lines())
    ctx.with_resource(_stopping_at_once())


main.add_command(synth)
main.add_command(analyze)
main.add_command(encode)
main.add_command(decode)
main.add_command(info)
main.add_command(report)
main.add_command(export_fap)
main.add_command(fetch_models_command)
