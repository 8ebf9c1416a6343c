"""How far out frame 0's picture follows the head: measured by the encoder on the clip.

Around the rendered head the decoder shows frame 0's picture moved with the head, fully
near it and less and less farther out (``fapcodec.render.surround``). How far is the
person's and the room's: hair that reaches the shoulders wants it far, a patterned wall
beside the face near (moved with the head, the wall bends), shoulders that stay while the
head nods want it short below the head, and a head whose pose is tracked badly drags
the room with it; no one reach serves every clip (docs/ANALYSIS.md, "How far the surround
follows"). So the encoder takes its own stream as decoded, draws the head of up to MEASURED_FRAMES
frames once, and shows each over the surround at every candidate reach, at every second
pixel of every second row; the reach whose pictures are nearest the clip's frames
(squared luma error over the whole picture, under the coded light) goes into the
stream's ``SURR`` chunk.

The analysis renders at the default reach: its rows lie inside the head's silhouette,
where the reach changes nothing but the seam's few pixels, and its light is fitted to
the grey levels of the whole picture, which the reach hardly moves.
"""

from __future__ import annotations

import itertools
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np

from fapcodec.coding import EncodedStream
from fapcodec.coding.surround_chunk import REACH_UNIT
from fapcodec.model import HeadModel
from fapcodec.pipeline.decoder import DecodedScene, decoded_scene
from fapcodec.render.renderer import DrawnHead
from fapcodec.render.surround import Reach, photo_surround
from fapcodec.video.colour import rgb_to_luma

# The candidates, in radii of the head's ellipse (Reach): from the head's own outline out
# to twice it, falling off over half a radius (the steepest the format allows,
# fapcodec.coding.surround_chunk) to two, and as far below the head or up to half as far
FOLLOWED = (1.0, 1.15, 1.35, 1.6, 2.0)
FALLOFF = (0.5, 0.75, 1.0, 2.0)
BELOW = (0.0, 0.5, 1.0)
CANDIDATES = tuple(
    Reach(followed, falloff, below, clears_frame0_head=True)
    for followed, falloff, below in itertools.product(FOLLOWED, FALLOFF, BELOW)
)
# Frames measured: every second one (the head moves little between two frames at 12.5
# Hz), at most this many spread over the clip, which holds the measure's time and memory
# for a clip of any length; and of each, every second pixel of every second row (the
# following changes over tens of pixels)
MEASURED_EVERY = 2
MEASURED_FRAMES = 100
MEASURED_STRIDE = 2


@dataclass(frozen=True)
class MeasuredFrame:
    """One measured frame, at its measured pixels (MEASURED_STRIDE): the decoded head
    drawn alone, the light it is shown under, and the clip's frame."""

    head: DrawnHead
    gain: float
    offset: float
    reference: np.ndarray  # float32 luma


def measured_reach(
    stream: EncodedStream, model: HeadModel, frames_luma: Iterable[np.ndarray]
) -> Reach | None:
    """The candidate reach whose decoded pictures of ``stream`` (a real video's, with its
    intra picture) come nearest ``frames_luma``, the clip's frames; None for a clip of one
    frame, which shows no surround but frame 0's."""
    if stream.header.frame_count < 2:
        return None
    # a written stream holds exactly the values and light its decoder will show
    shown = decoded_scene(stream, model)
    frames = measured_frames(shown, stream.values(model.layout), stream.light(), frames_luma)
    return CANDIDATES[int(np.argmin(reach_mse(shown, frames, CANDIDATES)))]


def measured_frame_numbers(frame_count: int) -> np.ndarray:
    """The frames the measure takes of a clip of ``frame_count``: every MEASURED_EVERY-th
    from frame 1 on, at most MEASURED_FRAMES of them, spread evenly."""
    frames = np.arange(1, frame_count, MEASURED_EVERY)
    if len(frames) > MEASURED_FRAMES:
        frames = frames[np.linspace(0, len(frames) - 1, MEASURED_FRAMES).round().astype(int)]
    return frames


def measured_frames(
    shown: DecodedScene,
    values: np.ndarray,
    light: np.ndarray,
    frames_luma: Iterable[np.ndarray],
) -> list[MeasuredFrame]:
    """The head of ``values`` (frames, in the scene's layout) drawn at each measured frame
    (``measured_frame_numbers``), with its ``light`` ((frames, 2): gain, offset) and the
    frame of ``frames_luma``."""
    wanted = set(measured_frame_numbers(len(values)).tolist())
    measured = []
    with shown.renderer() as renderer:
        rows = zip(values, light, frames_luma, strict=False)
        for frame, (row, (gain, offset), reference) in enumerate(rows):
            shown.before_frame(renderer, frame)  # every frame, in order: the mouth pictures
            if frame in wanted:
                head = renderer.drawn_head(shown.scene.vertices(row))
                measured_pixels = np.s_[::MEASURED_STRIDE, ::MEASURED_STRIDE]
                head = DrawnHead(
                    head.luma[measured_pixels], head.weight[measured_pixels], head.anchors
                )
                luma = np.asarray(reference, np.float32)[measured_pixels]
                measured.append(MeasuredFrame(head, float(gain), float(offset), luma))
    return measured


def reach_mse(
    shown: DecodedScene,
    frames: Sequence[MeasuredFrame],
    candidates: Sequence[Reach],
    region: np.ndarray | None = None,
) -> np.ndarray:
    """The mean squared luma error of the decoded pictures of ``frames`` against the
    clip's, over them and their measured pixels, at each of ``candidates``, within
    ``region`` ((H, W) bool, of the whole picture; None: the whole picture)."""
    backdrop = rgb_to_luma(shown.backdrop)
    scene = shown.scene
    surround = photo_surround(scene.model, scene.camera, shown.photo, shown.backdrop)
    errors, pixels = np.zeros(len(candidates)), 0
    if region is not None:
        region = region[::MEASURED_STRIDE, ::MEASURED_STRIDE]
    for measured in frames:
        head = measured.head
        pictures = surround.pictures(head.anchors, list(candidates), backdrop, MEASURED_STRIDE)
        for k, picture in enumerate(pictures):
            luma = picture + head.weight * (head.luma - picture)
            lit = np.clip(measured.gain * luma + measured.offset, 0.0, 255.0)
            squared = (lit - measured.reference) ** 2
            errors[k] += float(np.sum(squared if region is None else squared[region]))
        pixels += measured.reference.size if region is None else int(region.sum())
    return errors / max(pixels, 1)


def reach_thousandths(reach: Reach) -> tuple[int, int, int]:
    """``reach`` as a SURR chunk carries it."""
    return tuple(round(v * REACH_UNIT) for v in (reach.followed, reach.falloff, reach.below))
