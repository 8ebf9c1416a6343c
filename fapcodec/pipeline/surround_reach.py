"""How far out frame 0's picture follows the head: measured by the encoder on the clip.

Around the rendered head the decoder shows frame 0's picture moved with the head, fully
near it and less and less farther out (``fapcodec.render.surround``). How far is the
person's and the room's: hair that reaches the shoulders wants it far, a patterned wall
beside the face near (moved with the head, the wall bends), and so does how well the
head's pose is tracked; no one reach serves every clip (docs/ANALYSIS.md, "How far the
surround follows"). So the encoder decodes its own
stream once, draws each frame's head once, and shows it over the surround at every
candidate reach; the reach whose pictures are nearest the clip's frames (squared luma
error over the whole picture, under the coded light) goes into the stream's ``SURR``
chunk.

The analysis is not affected: it measures only pixels inside the head's silhouette,
where the reach changes nothing, and the light it codes is fitted to the picture's grey
levels as a whole (``fapcodec.analysis.light``).
"""

from __future__ import annotations

import itertools
from collections.abc import Iterable, Sequence

import numpy as np

from fapcodec.coding import EncodedStream, read_stream
from fapcodec.coding.surround_chunk import REACH_UNIT
from fapcodec.model import HeadModel
from fapcodec.pipeline.decoder import DecodedScene, decoded_scene
from fapcodec.render.surround import Reach
from fapcodec.video.colour import rgb_to_luma

# The candidates, in radii of the head's ellipse (Reach): from the head's own outline out
# to twice it, falling off over half a radius (the steepest the format allows,
# fapcodec.coding.surround_chunk) to two
FOLLOWED = (1.0, 1.15, 1.35, 1.6, 2.0)
FALLOFF = (0.5, 0.75, 1.0, 2.0)
CANDIDATES = tuple(
    Reach(followed, falloff, clears_frame0_head=True)
    for followed, falloff in itertools.product(FOLLOWED, FALLOFF)
)
# every second frame is measured: the head moves little between two frames at 12.5 Hz
MEASURED_EVERY = 2


def measured_reach(
    stream: EncodedStream, model: HeadModel, frames_luma: Iterable[np.ndarray]
) -> Reach | None:
    """The candidate reach whose decoded pictures of ``stream`` (a real video's, with its
    intra picture) come nearest ``frames_luma``, the clip's frames; None for a clip of one
    frame, which shows no surround but frame 0's."""
    decoded = read_stream(stream.data)
    if decoded.header.frame_count < 2:
        return None
    shown = decoded_scene(decoded, model)
    values = decoded.values(model.layout)
    errors = reach_errors(shown, values, decoded.light(), frames_luma)
    return CANDIDATES[int(np.argmin(errors))]


def reach_errors(
    shown: DecodedScene,
    values: np.ndarray,
    light: np.ndarray,
    frames_luma: Iterable[np.ndarray],
    candidates: Sequence[Reach] = CANDIDATES,
    region: np.ndarray | None = None,
) -> np.ndarray:
    """The squared luma error of the decoded pictures of ``values`` (frames, in the
    scene's layout) under ``light`` ((frames, 2): gain, offset) against ``frames_luma``,
    summed over every MEASURED_EVERY-th frame from frame 1 on, at each of ``candidates``,
    over the pixels of ``region`` ((H, W) bool; None: the whole picture)."""
    backdrop = rgb_to_luma(shown.backdrop)
    errors = np.zeros(len(candidates))
    rows = zip(values, light, frames_luma, strict=False)
    with shown.renderer() as renderer:
        for frame, (row, (gain, offset), reference) in enumerate(rows):
            shown.before_frame(renderer, frame)
            if frame == 0 or (frame - 1) % MEASURED_EVERY:
                continue
            vertices = shown.scene.vertices(row)
            pictures = renderer.luma_at_reaches(vertices, list(candidates), backdrop)
            reference = np.asarray(reference, np.float32)
            for k, luma in enumerate(pictures):
                lit = np.clip(gain * luma + offset, 0.0, 255.0)
                squared = (lit - reference) ** 2
                errors[k] += float(np.sum(squared if region is None else squared[region]))
    return errors


def measured_frames(frame_count: int) -> int:
    """How many frames of a clip of ``frame_count`` :func:`reach_errors` measures."""
    return len(range(1, frame_count, MEASURED_EVERY))


def reach_thousandths(reach: Reach) -> tuple[int, int]:
    """``reach`` as a SURR chunk carries it."""
    return round(reach.followed * REACH_UNIT), round(reach.falloff * REACH_UNIT)
