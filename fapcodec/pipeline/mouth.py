"""The pictures of the open mouth: which frames the encoder sends them at, and what part.

Frame 0 mostly shows the mouth closed, so its picture holds nothing of the teeth and
cavity an opening mouth shows. Where the tracked estimate shows much of the model's mouth
interior that no picture sent so far shows (frame 0's, or a mouth picture), the
part of the frame where the model shows its interior is coded as a still picture (a
``MOUT`` chunk, docs/FORMAT.md) and mapped onto the interior at that frame's parameters;
it paints the points it shows (``fapcodec.render.appearance.InteriorTexture``) over what
earlier ones painted. The analysis shows them from the chunk's frame on, as the decoder
will. A mouth that shows more of its interior than before is sent again, and so is one
that opens far wider than when its inside was painted (a slit's shadowed teeth would
stand for a wide mouth's lit ones); one that opens as before sends nothing more.
"""

from __future__ import annotations

import numpy as np

from fapcodec.analysis.estimator import FrameEstimator
from fapcodec.coding.container import CHUNK_OVERHEAD
from fapcodec.coding.mouth import MouthPicture, pack_mouth
from fapcodec.render.appearance import (
    InteriorTexture,
    MouthOpening,
    Photo,
    interior_box,
    interior_map,
)
from fapcodec.render.renderer import Renderer
from fapcodec.scene import Scene
from fapcodec.video import Video
from fapcodec.video.base import PlanarVideo
from fapcodec.video.colour import yuv420_to_rgb
from fapcodec.video.still import decode_picture, encode_picture

# A picture is sent where the model shows this many pixels of its interior unshown: a
# blob of about 6 x 6 pixels, which a viewer sees as a dark hole in the mouth at any size
# of the face (the model's own interior, dimmed by the opening's light, stands in for
# the unshown); a slit's line of a few pixels is left to it
UNSHOWN_PIXELS = 40
# ... and at least this share of the interior it shows: a mouth the pictures so far show
# for the most part is not sent again for its edges
UNSHOWN_SHARE = 0.25
# ... and only where the lips' opening lets in at least this share of the light outside
# (MouthOpening): 0.08 at the generic head's slit, 0.2 at a gap of a twelfth of the
# mouth's width, 0.4 at a fifth (the gap over the width, so for any face). Behind a
# narrower one the inside is in shadow in any face, and what frame 0
# showed at its own slit sets its colour; a picture of it would spend the pictures' bits
# (BUCKET_KBIT) that the wide opening after it needs
MIN_OPENING_LIGHT = 0.2
# The pictures' rate, as a leaky bucket: it fills at RATE (kbit/s, half the FAP payload's
# cap for a real video) up to BUCKET (kbit: two pictures of a mouth at CIF), starts full,
# and a picture is sent only when the bucket holds its bits: a person who talks with
# the mouth wide open costs at most RATE beyond the first two
RATE_KBIT_PER_S = 0.25
BUCKET_KBIT = 4.0
# an interior that shows this share more pixels than the frame before is still opening;
# less is the estimate's jitter about an opening that has stopped: man_grey's mouth held
# wide open over frames 30-38 varied by up to 4.4 % between frames (1070-1117 pixels),
# its lips' edges moving by about a pixel; a share, so it holds for a mouth of any size
STILL_GROWING = 0.05
# pixels around the interior the picture also holds: what sampling it bilinearly reads
MARGIN = 2
# the parameters that move what the picture's box shows by less than this (pixels), all
# together, are left out of the picture's mapping (3 bytes each): the eyes' and brows',
# and the lips' least; a tenth of a pixel, which neither a viewer nor the analysis tells
MAPPING_MOVES = 0.1


class MouthWatch:
    """Watches the tracked estimates of a real video (``watching``) and sends the mouth
    (``crf``: the still pictures' quality) where the model shows much of its interior
    unshown; ``pictures`` are the chunks' contents. It holds a renderer: use it in a
    ``with`` block.

    A mouth opens over a few frames: the picture is taken where the opening stops growing,
    the frame before one that shows no more of the interior, so that one picture shows
    the widest opening; it is known one frame later, and shown from the frame after that
    (the analysis of the frames before it has seen the interior without it, as the
    decoder shows them)."""

    def __init__(self, scene: Scene, photo: Photo, video: Video, crf: int):
        self.scene, self.photo, self.video, self.crf = scene, photo, video, crf
        self.pictures: list[MouthPicture] = []
        self.interior: InteriorTexture | None = None  # as the pictures sent painted it
        self._opening = MouthOpening(scene.model)
        self._renderer: Renderer | None = None
        # the last frame looked at: its number, parameters, interior map (None where it
        # was not rendered: a narrow opening) and whether it showed enough of the
        # interior unshown
        self._last: tuple[int, np.ndarray, np.ndarray | None, bool] | None = None
        self._bucket = BUCKET_KBIT * 1000  # bits
        self._fill = RATE_KBIT_PER_S * 1000 / float(video.fps)  # bits a frame
        # the bits of a picture the bucket could not take: none is coded again before the
        # bucket holds as many (a mouth that stays open would be coded every other frame)
        self._refused_bits = 0
        # the video's frames, read beside the analysis' luma: the last two of them, a
        # planar video's as its planes, turned into RGB only for a picture sent (few are:
        # the conversion is what reading them costs), any other's as RGB
        self._frames, self._next = None, 0
        self._recent: dict[int, np.ndarray | tuple[np.ndarray, ...]] = {}  # planes or RGB
        self._planar = isinstance(video, PlanarVideo)

    def __enter__(self) -> MouthWatch:
        return self

    def __exit__(self, *_exc) -> None:
        if self._renderer is not None:
            self._renderer.release()
            self._renderer = None

    def watching(self, estimator: FrameEstimator):
        """The ``after_frame`` of ``fapcodec.analysis.sequence.track`` given frames 1 on."""

        def after_frame(k: int, params: np.ndarray) -> None:
            self._look(k + 1, params, estimator)

        return after_frame

    def _look(self, frame: int, params: np.ndarray, estimator: FrameEstimator) -> None:
        scene = self.scene
        if self._renderer is None:
            self._renderer = Renderer(scene.model, scene.camera)
        if self.interior is None:
            self.interior = InteriorTexture(scene, self.photo)
        vertices = scene.vertices(params)
        light = self._opening.light(vertices)
        self._bucket = min(self._bucket + self._fill, BUCKET_KBIT * 1000)
        self._read_to(frame)
        if light < MIN_OPENING_LIGHT and (self._last is None or not self._last[3]):
            # not wide, and no wide frame waits for this one's interior: nothing to render
            self._last = (frame, np.array(params), None, False)
            return
        # the analysis' last render is mostly at these parameters: the same scene and
        # camera, and the geometry pass shows neither photo nor backdrop, so its geometry
        # is this frame's (its vertices equal these up to float32, which the draw takes)
        geometry = estimator.kept_render(params)
        if geometry is None:
            geometry = self._renderer.render(vertices, colour=False)
        interior = interior_map(scene.model, geometry)
        unshown = self.interior.unshown(geometry, light)
        missing = np.count_nonzero(unshown)
        wide = missing >= max(UNSHOWN_PIXELS, UNSHOWN_SHARE * np.count_nonzero(interior))
        wide &= light >= MIN_OPENING_LIGHT
        last, self._last = self._last, (frame, np.array(params), interior, wide)
        if last is None or not last[3] or frame + 1 >= self.video.frame_count:
            return
        if np.count_nonzero(interior) > (1.0 + STILL_GROWING) * np.count_nonzero(last[2]):
            return  # still opening
        self._send(*last[:3], frame + 1, estimator)
        self._last = None

    def _send(self, taken: int, params, interior, shown_from: int, estimator) -> None:
        """Code frame ``taken``'s mouth (the model at ``params`` shows ``interior`` there),
        shown from frame ``shown_from`` on."""
        scene = self.scene
        if self._bucket < self._refused_bits:
            return
        box = x, y, w, h = interior_box(interior, MARGIN)
        rgb = yuv420_to_rgb(*self._recent[taken]) if self._planar else self._recent[taken]
        data = encode_picture(np.ascontiguousarray(rgb[y : y + h, x : x + w]), self.crf)
        mapping = _mouth_mapping(scene, params, box)
        picture = MouthPicture.create(shown_from, mapping, scene.layout, box, data)
        bits = 8 * (len(pack_mouth(picture)) + CHUNK_OVERHEAD)
        if bits > self._bucket:
            self._refused_bits = bits
            return
        self._bucket -= bits
        self._refused_bits = 0
        decoded = decode_picture(data, w, h, "mouth picture")
        mapping = picture.mapping_values(scene.layout)
        self.interior.paint(decoded, (x, y), mapping, self._renderer)
        self.pictures.append(picture)
        estimator.show_mouth(self.interior.atlas)

    def _read_to(self, frame: int) -> None:
        """Read the video's frames up to ``frame``, keeping it and the one before."""
        if self._frames is None:
            video = self.video
            self._frames = iter(video.frames_yuv() if self._planar else video.frames_rgb())
        while self._next <= frame:
            self._recent[self._next] = next(self._frames)
            self._recent.pop(self._next - 2, None)
            self._next += 1


def _mouth_mapping(scene: Scene, params: np.ndarray, box) -> np.ndarray:
    """``params`` with the parameters zeroed that, together, move what the picture in
    ``box`` ((x, y, width, height)) shows by less than MAPPING_MOVES: the decoder maps
    the picture at what the chunk lists, the rest 0, so both ends map it alike whatever
    is left out; the least moving are left out first."""
    x, y, w, h = box
    camera = scene.camera
    shown = camera.project(scene.vertices(params))
    near = np.all((shown >= [x - 1, y - 1]) & (shown <= [x + w, y + h]), axis=1)

    def moved(candidate: np.ndarray) -> float:
        return float(np.max(np.abs(camera.project(scene.vertices(candidate)[near]) - shown[near])))

    def without(values: np.ndarray, k: int) -> np.ndarray:
        values = values.copy()
        values[k] = 0.0
        return values

    mapping = np.array(params, dtype=float)
    alone = {k: moved(without(mapping, k)) for k in np.flatnonzero(mapping)}
    for k in sorted(alone, key=alone.get):
        candidate = without(mapping, k)
        if moved(candidate) < MAPPING_MOVES:
            mapping = candidate
    return mapping
