"""The fapcodec command line: a thin layer over the library."""

from __future__ import annotations

import contextlib
import signal
import warnings

import click

from fapcodec.fapfile import FapFileWarning

from .analyze import analyze
from .common import FapcodecGroup
from .decode import decode
from .encode import encode
from .export_fap import export_fap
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


def _terminated(signum, _frame):
    """SIGTERM ends the command as an exception would, so that every output being written
    is removed again (fapcodec.fileio.atomic_output) instead of left as a temporary file."""
    raise SystemExit(128 + signum)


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
    with contextlib.suppress(ValueError):  # only the main thread may; a library caller's is
        signal.signal(signal.SIGTERM, _terminated)


main.add_command(synth)
main.add_command(analyze)
main.add_command(encode)
main.add_command(decode)
main.add_command(info)
main.add_command(report)
main.add_command(export_fap)
