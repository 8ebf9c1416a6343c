"""The fapcodec command line: a thin layer over the library."""

from __future__ import annotations

import click

from .analyze import analyze
from .common import FapcodecGroup
from .decode import decode
from .encode import encode
from .info import info
from .report import report
from .synth import synth


@click.group(cls=FapcodecGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="fapcodec")
def main():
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


main.add_command(synth)
main.add_command(analyze)
main.add_command(encode)
main.add_command(decode)
main.add_command(info)
main.add_command(report)
