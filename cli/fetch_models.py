"""fapcodec fetch-models: the landmark networks, taken once from the mediapipe wheel."""

from __future__ import annotations

from pathlib import Path

import click

from fapcodec.landmarks.models import ENV_VARIABLE, MEDIAPIPE_VERSION, fetch_models


@click.command("fetch-models")
@click.option(
    "--dir",
    "directory",
    type=click.Path(file_okay=False, path_type=Path),
    help=f"Where to keep them (default: ${ENV_VARIABLE}, else ~/.cache/fapcodec/...).",
)
@click.option(
    "--wheel",
    type=click.Path(exists=True, dir_okay=False, path_type=Path),
    help=f"Take them from this mediapipe-{MEDIAPIPE_VERSION} wheel instead of downloading it.",
)
def fetch_models_command(directory: Path | None, wheel: Path | None):
    """Fetch MediaPipe's face detector, face mesh and iris networks (Apache-2.0).

    pip downloads the mediapipe wheel (about 36 MB, once; nothing is installed), the
    three .tflite files (4 MB) are taken out of it, checked by size and SHA-256 and
    kept; the wheel is deleted. Files already present and correct are kept as they are.

    \b
    Example:
      fapcodec fetch-models
      FAPCODEC_LANDMARK_MODELS=/opt/models fapcodec fetch-models
    """
    fetch_models(directory, wheel, log=lambda line: click.echo(f"fapcodec: {line}", err=True))
