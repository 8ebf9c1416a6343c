"""Parameter sequence -> rendered video file (used by ``synth`` and by the decoder)."""

from __future__ import annotations

from collections.abc import Callable
from fractions import Fraction
from pathlib import Path

import numpy as np

from fapcodec.render.renderer import Renderer
from fapcodec.scene import Scene
from fapcodec.video import open_video_writer
from fapcodec.video.colour import lit


def render_sequence(
    scene: Scene,
    values: np.ndarray,
    output: Path,
    fps: Fraction,
    progress: Callable[[int], None] | None = None,
    renderer: Renderer | None = None,
    light: np.ndarray | None = None,
    before_frame: Callable[[Renderer, int], None] | None = None,
) -> None:
    """Render every row of ``values`` and write the frames to ``output`` (atomically),
    with ``renderer`` if given (one showing a person's photo; the caller releases it) or
    the model's own texture, under ``light`` ((frames, 2) gain and offset,
    ``DecodedStream.light``) if given, calling ``before_frame(renderer, k)`` before frame
    ``k`` if given (``DecodedScene.before_frame``)."""
    if renderer is None:
        with Renderer(scene.model, scene.camera) as own:
            render_sequence(scene, values, output, fps, progress, own, light, before_frame)
        return
    with open_video_writer(output, scene.camera.width, scene.camera.height, fps) as writer:
        for k, row in enumerate(values):
            if before_frame:
                before_frame(renderer, k)
            picture = renderer.render_colour(scene.vertices(row))
            writer.write(picture if light is None else lit(picture, *light[k]))
            if progress:
                progress(1)
