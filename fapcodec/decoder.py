"""The decoder: stream file -> parameters -> head model -> rendered video (orchestration).

Only the way from the stream to parameter values is bit-exact and checksummed; rendering
depends on the GL implementation and is not.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fapcodec.coding import DecodedStream, StreamHeader, read_stream
from fapcodec.errors import BitstreamError, InputError
from fapcodec.model import HeadModel
from fapcodec.scene import Scene

# Far beyond any FAP stream (a day at 12.5 Hz is a few MB): a larger file is not one.
MAX_STREAM_BYTES = 1 << 28


def read_stream_file(path: Path | str, model: HeadModel | None = None) -> DecodedStream:
    """Read, check and decode a .fapc file, and check it was coded for ``model`` if given;
    errors name the file."""
    path = Path(path)
    try:
        if path.stat().st_size > MAX_STREAM_BYTES:
            raise BitstreamError(f"{path}: {path.stat().st_size} bytes is not a fapcodec stream")
        data = path.read_bytes()
    except OSError as exc:
        raise InputError(f"cannot read {path}: {exc.strerror}") from None
    try:
        stream = read_stream(data)
        if model is not None:
            check_model(stream.header, model)
    except BitstreamError as exc:
        raise BitstreamError(f"{path}: {exc}") from None
    return stream


def check_model(header: StreamHeader, model: HeadModel) -> None:
    """The stream must be decoded with the very model it was coded with."""
    if header.model_fingerprint != model.fingerprint:
        raise BitstreamError(
            f"coded with head model '{header.model_name}' (fingerprint "
            f"{header.model_fingerprint[:12]}), not '{model.name}' "
            f"({model.fingerprint[:12]}); give its directory with --model"
        )


def render_decoded(
    stream: DecodedStream,
    model: HeadModel,
    output: Path,
    progress: Callable[[int], None] | None = None,
) -> None:
    """Render every decoded frame at the stream's picture size and camera to ``output``."""
    from fapcodec.render.sequence import render_sequence  # GL only once there is work

    check_model(stream.header, model)
    scene = Scene(model, stream.header.camera)
    render_sequence(scene, stream.values(model.layout), output, stream.header.fps, progress)


@dataclass(frozen=True)
class DecodedPicture:
    rgb: np.ndarray  # (H, W, 3) uint8, what the decoder shows
    face: np.ndarray  # (H, W) bool: inside the head model's silhouette (the facial area)


def decoded_pictures(stream: DecodedStream, model: HeadModel) -> Iterator[DecodedPicture]:
    """Every decoded frame as shown, with the facial area it covers (for quality figures)."""
    from fapcodec.render.renderer import Renderer

    check_model(stream.header, model)
    scene = Scene(model, stream.header.camera)
    renderer = Renderer(model, scene.camera)
    for row in stream.values(model.layout):
        frame = renderer.render(scene.vertices(row))
        yield DecodedPicture(rgb=frame.colour_uint8(), face=frame.silhouette)
