"""The decoder: stream file -> parameters -> head model -> rendered video (orchestration).

Only the way from the stream to parameter values is bit-exact and checksummed; rendering
depends on the GL implementation and is not.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from fapcodec.coding import DecodedStream, StreamHeader, read_stream_file
from fapcodec.coding.intra import IntraPicture
from fapcodec.coding.stream import Reconstruction
from fapcodec.coding.surround_chunk import REACH_UNIT
from fapcodec.errors import BitstreamError
from fapcodec.model import HeadModel
from fapcodec.model.shape import Shape
from fapcodec.pipeline.sequence import render_sequence
from fapcodec.render.appearance import InteriorTexture, Photo, photographed_scene
from fapcodec.render.renderer import Renderer
from fapcodec.render.surround import DEFAULT_REACH, Reach
from fapcodec.scene import Scene
from fapcodec.video.colour import lit
from fapcodec.video.still import decode_picture


def open_stream(path: Path | str, model: HeadModel) -> DecodedStream:
    """Read, check and decode a .fapc file coded for ``model``; errors name the file."""
    stream = read_stream_file(path)
    try:
        check_model(stream.header, model)
    except BitstreamError as exc:
        raise BitstreamError(f"{path}: {exc.message}", exc.options) from None
    return stream


def check_model(header: StreamHeader, model: HeadModel) -> None:
    """The stream must be decoded with the very model it was coded with."""
    if header.model_fingerprint != model.fingerprint:
        raise BitstreamError(
            f"coded with head model '{header.model_name}' (fingerprint "
            f"{header.model_fingerprint[:12]}), not '{model.name}' "
            f"({model.fingerprint[:12]}); give its directory",
            options=("model",),
        )


@dataclass(frozen=True)
class DecodedScene:
    """What the decoder renders: the scene and, for a real video, the person's photo and
    the backdrop (both from the stream's intra picture) and the mouth's interior as the
    pictures of the open mouth (MOUT chunks) have painted it by each one's frame, and how
    far out the backdrop follows the head (SURR)."""

    scene: Scene
    photo: Photo | None = None
    backdrop: np.ndarray | None = None
    # the first frame that shows each picture -> the interior's atlas painted by then
    mouths: dict[int, np.ndarray] = field(default_factory=dict)
    surround_reach: Reach = DEFAULT_REACH

    def renderer(self) -> Renderer:
        """A renderer of this scene; the caller releases it."""
        return Renderer(
            self.scene.model,
            self.scene.camera,
            photo=self.photo,
            backdrop=self.backdrop,
            surround_reach=self.surround_reach,
        )

    def before_frame(self, renderer: Renderer, frame: int) -> None:
        """Prepare ``renderer`` (of this scene, rendering the frames in order) to render
        ``frame``: from a mouth picture's frame on, the interior shows what the pictures
        so far have painted."""
        if frame in self.mouths:
            renderer.show_mouth(self.mouths[frame])


def decoded_scene(stream: Reconstruction, model: HeadModel) -> DecodedScene:
    """The scene of ``stream``: the generic head, or the person of its intra picture."""
    check_model(stream.header, model)
    camera = stream.header.camera
    intra = stream.intra
    if intra is None:
        return DecodedScene(Scene(model, camera))
    picture = decode_picture(intra.picture, camera.width, camera.height)
    mapping = intra.mapping_values(model.layout)
    scene, photo = photographed_scene(model, camera, decoded_shape(intra), mapping, picture)
    mouths = painted_interiors(scene, photo, stream, model)
    return DecodedScene(scene, photo, picture, mouths, decoded_reach(stream))


def decoded_reach(stream: Reconstruction) -> Reach:
    """How far out the stream's backdrop follows the head: its SURR chunk's reach, or the
    default one without an intact chunk."""
    if stream.surround_reach is None:
        return DEFAULT_REACH
    followed, falloff, below = (v / REACH_UNIT for v in stream.surround_reach)
    return Reach(followed, falloff, below, clears_frame0_head=True)


def painted_interiors(
    scene: Scene, photo: Photo, stream: Reconstruction, model: HeadModel
) -> dict[int, np.ndarray]:
    """The interior's atlas (``InteriorTexture``) as the stream's pictures of the open
    mouth have painted it, by the first frame that shows each."""
    if not stream.mouths:
        return {}
    interior, atlases = InteriorTexture(scene, photo), {}
    with Renderer(scene.model, scene.camera) as renderer:
        for mouth in stream.mouths:
            inside = decode_picture(mouth.picture, mouth.width, mouth.height, "mouth picture")
            mapping = mouth.mapping_values(model.layout)
            interior.paint(inside, mouth.origin, mapping, renderer)
            atlases[mouth.frame] = interior.atlas.copy()
    return atlases


def render_decoded(
    stream: DecodedStream,
    model: HeadModel,
    output: Path,
    progress: Callable[[int], None] | None = None,
) -> None:
    """Render every decoded frame at the stream's picture size and camera to ``output``."""
    shown = decoded_scene(stream, model)
    values = stream.values(model.layout)
    with shown.renderer() as renderer:
        render_sequence(
            shown.scene,
            values,
            output,
            stream.header.fps,
            progress,
            renderer,
            stream.light(),
            shown.before_frame,
        )


@dataclass(frozen=True)
class DecodedPicture:
    rgb: np.ndarray  # (H, W, 3) uint8, what the decoder shows
    face: np.ndarray  # (H, W) bool: inside the head model's silhouette (the facial area)


def decoded_pictures(stream: DecodedStream, model: HeadModel) -> Iterator[DecodedPicture]:
    """Every decoded frame as shown, with the facial area it covers (for quality figures)."""
    shown = decoded_scene(stream, model)
    with shown.renderer() as renderer:
        rows = zip(stream.values(model.layout), stream.light(), strict=True)
        for k, (row, light) in enumerate(rows):
            shown.before_frame(renderer, k)
            frame = renderer.render(shown.scene.vertices(row))
            yield DecodedPicture(rgb=lit(frame.colour_uint8(), *light), face=frame.silhouette)


def decoded_shape(intra: IntraPicture) -> Shape:
    """The person's shape as a decoder builds the head from the intra chunk."""
    return Shape(intra.shape_values(), intra.shape_points())
