"""fapcodec info: what a .fapc stream holds and where its bits go."""

from __future__ import annotations

import json
from pathlib import Path

import click

from fapcodec.coding import read_stream_file
from fapcodec.coding.statistics import stream_statistics
from fapcodec.reporting import summary_lines


@click.command()
@click.argument(
    "stream_path", metavar="IN.fapc", type=click.Path(exists=True, dir_okay=False, path_type=Path)
)
@click.option("--json", "as_json", is_flag=True, help="Print the figures as one JSON object.")
def info(stream_path: Path, as_json: bool):
    """Print the header of IN.fapc, its frame count, bits per frame and rates.

    The FAP payload is the packet data plus the first frame's values; the total counts
    every byte of the file. Both are per second at the stream's frame rate.

    \b
    Example:
      fapcodec info talking.fapc
      fapcodec info talking.fapc --json
    """
    stats = stream_statistics(read_stream_file(stream_path))
    if as_json:
        click.echo(json.dumps(stats, indent=2))
        return
    for line in summary_lines(stream_path, stats):
        click.echo(line)
