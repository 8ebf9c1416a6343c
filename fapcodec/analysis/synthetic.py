"""The synthetic side of eq. (9): the model rendered at an estimate on each pyramid level,
as 8-bit video would store its luma, and what the outer surface hides (the two-layer rows
of fapcodec.analysis.system); the last renders are kept for reuse."""

from __future__ import annotations

import cv2
import numpy as np

from fapcodec.analysis.pyramid import level_camera, pyramid
from fapcodec.analysis.system import Layers
from fapcodec.analysis.timing import StageTimer
from fapcodec.render.appearance import Photo
from fapcodec.render.renderer import RenderedFrame, Renderer
from fapcodec.scene import Scene
from fapcodec.video.colour import rgb_to_luma

# the head model's outer surface; the other objects (eyeballs, teeth, mouth cavity) show
# through its openings (see fapcodec.analysis.system.Layers). The mouth's edges get the
# two-layer rows; the eyes' stay left out, since under a nearly closed lid their rows push
# an eyeball's pitch far off with too little of it in view to pull it back
OUTER_OBJECTS = ("skin", "neck")
LAYERED_OBJECTS = ("teeth_upper", "teeth_lower", "mouth_cavity")
# the view without the outer surface changes little between a frame's finest steps; it is
# drawn again once a parameter has moved by more than this (range units, mm) since it was:
# far fewer draws for estimates as accurate (docs/ANALYSIS.md)
LAYERS_REDRAWN_AFTER = 0.1
# a stage starts where the previous one ended, and a level that runs out of steps ends at
# its best state, drawn some steps before: the last few renders are kept
RENDERS_KEPT = 4


def synthetic_luma(frame: RenderedFrame) -> np.ndarray:
    """Luma exactly as a rendered frame stored in 8-bit video would have it."""
    return luma_of_8bit(frame.colour_uint8())


def luma_of_8bit(colour: np.ndarray) -> np.ndarray:
    return np.rint(rgb_to_luma(colour))


class SyntheticFrames:
    """Renders the model of ``scene`` on ``levels`` pyramid levels; ``photo`` and
    ``backdrop`` make it show the person of a real video (see
    ``fapcodec.render.appearance``). With ``layered_edges``, and when the outer surface
    can be hidden leaving every other object whole, it also draws what that surface hides
    (``layered``)."""

    def __init__(
        self,
        scene: Scene,
        levels: int,
        photo: Photo | None,
        backdrop: np.ndarray | None,
        layered_edges: bool,
        timer: StageTimer,
        native_coarse: bool = False,
    ):
        camera = scene.camera
        self.cameras = [level_camera(camera, k) for k in range(levels)]
        self.native_coarse = native_coarse and levels > 1
        self.renderers = [Renderer(scene.model, camera, photo=photo, backdrop=backdrop)]
        if self.native_coarse:
            # each level's colour drawn at its own size: they show what the full size does
            backdrops = [None] * levels
            if backdrop is not None:
                backdrops = [
                    np.clip(np.rint(b), 0, 255).astype(np.uint8) for b in pyramid(backdrop, levels)
                ]
            self.renderers += [
                Renderer(scene.model, c, photo=photo, backdrop=b)
                for c, b in zip(self.cameras[1:], backdrops[1:], strict=True)
            ]
        else:
            # only the full-size colour is used (see level): the coarser renderers need no photo
            self.renderers += [Renderer(scene.model, c) for c in self.cameras[1:]]
        model = scene.model
        self.outer_triangles = _triangles_of(model, OUTER_OBJECTS)
        self.inner_triangles = _triangles_of(model, LAYERED_OBJECTS)
        rendered = model.basis.triangles
        self.outer_vertices = np.unique(rendered[self.outer_triangles])
        # hiding the outer surface's vertices must leave every other object whole
        shared = np.intersect1d(self.outer_vertices, rendered[~self.outer_triangles])
        self.layered = layered_edges and self.outer_triangles.any() and not len(shared)
        self.timer = timer
        # what the outer surface hides, and the parameters it was drawn at (see hidden)
        self._layers_drawn_at: tuple[Layers, np.ndarray] | None = None
        # the last renders by level and parameters (see RENDERS_KEPT)
        self._rendered: dict[tuple[int, bytes], tuple[RenderedFrame, np.ndarray]] = {}
        # native_coarse: where the frame starts, and per coarse level what the full-size
        # picture's pyramid shows there beyond the level's own render
        self._start: tuple[np.ndarray, np.ndarray] | None = None
        self._corrections: dict[int, np.ndarray] = {}

    def show_mouth(self, atlas: np.ndarray) -> None:
        """From now on the renderers that show the person show the mouth's interior as
        ``atlas`` (``InteriorTexture.atlas``) has it, as the decoder does from the frame
        whose stream sends the picture that painted it."""
        for renderer in self.renderers:
            if renderer.shows_photo:
                renderer.show_mouth(atlas)
        # what was drawn before shows the interior without it
        self._rendered.clear()
        self._corrections = {}
        self._layers_drawn_at = None

    def level(
        self, level: int, params: np.ndarray, vertices: np.ndarray
    ) -> tuple[RenderedFrame, np.ndarray]:
        """The rendered geometry of ``level`` at ``params`` (whose vertices are
        ``vertices``) and its synthetic luma."""
        key = (level, params.tobytes())
        if key not in self._rendered:
            finest = self.kept(0, params) if level else None
            self._rendered[key] = self._render(level, vertices, finest)
            if len(self._rendered) > RENDERS_KEPT:
                del self._rendered[next(iter(self._rendered))]  # the oldest
        return self._rendered[key]

    def kept(self, level: int, params: np.ndarray) -> RenderedFrame | None:
        """The render of ``level`` at ``params`` if it is still kept (see level), else None."""
        kept = self._rendered.get((level, np.asarray(params).tobytes()))
        return None if kept is None else kept[0]

    def new_frame(self, params: np.ndarray, vertices: np.ndarray | None) -> None:
        """Forgets the hidden layers (a frame's first finest step draws them anew) and, with
        ``native_coarse``, the coarse levels' corrections: they are taken at the frame's
        start, ``params`` (whose vertices are ``vertices``; None without native_coarse)."""
        self._layers_drawn_at = None
        self._start = (params.copy(), vertices)
        self._corrections = {}

    def hidden(self, params: np.ndarray, vertices: np.ndarray) -> Layers:
        """What the outer surface hides at full size, drawn again only once ``params``
        have moved by more than LAYERS_REDRAWN_AFTER since it was drawn in this frame."""
        drawn = self._layers_drawn_at
        if drawn is None or np.max(np.abs(params - drawn[1])) > LAYERS_REDRAWN_AFTER:
            with self.timer("render"):
                self._layers_drawn_at = (self.layers(self.renderers[0], vertices), params.copy())
        return self._layers_drawn_at[0]

    def layers(self, renderer: Renderer, vertices: np.ndarray) -> Layers:
        """What the outer surface hides at ``vertices``, rendered by ``renderer``."""
        behind = renderer.render(vertices, hidden=self.outer_vertices)
        return Layers(behind, synthetic_luma(behind), self.outer_triangles, self.inner_triangles)

    def _correction(self, level: int) -> np.ndarray:
        """The full-size picture's pyramid level minus the level's own render, both at the
        frame's start: the level's render plus it agrees with the real pyramid at the
        start, and a small move changes both alike (the full-size render there is mostly
        the previous frame's last one, kept)."""
        if level not in self._corrections:
            params, vertices = self._start
            full = self.level(0, params, vertices)[1]
            with self.timer("render"):
                own = _own_luma(self.renderers[level].render(vertices))
            with self.timer("pyramid"):
                self._corrections[level] = pyramid(full, level + 1)[level] - own
        return self._corrections[level]

    def _render(
        self, level: int, vertices: np.ndarray, finest: RenderedFrame | None
    ) -> tuple[RenderedFrame, np.ndarray]:
        """``level``'s render at ``vertices``; ``finest``, the finest level's there if it
        is kept, gives a coarser level its full-size colour undrawn (as where a frame's
        first coarse step starts at the previous frame's last render). Its vertices are
        these up to float32, which the draw takes."""
        if level and self.native_coarse:
            with self.timer("render"):
                frame = self.renderers[level].render(vertices)
            return frame, _own_luma(frame) + self._correction(level)
        with self.timer("render"):
            # on coarser levels the full-size colour only feeds the synthetic image
            frame = self.renderers[level].render(vertices, colour=level == 0)
            if level == 0:
                colour = frame.colour_uint8()
            elif finest is not None:
                colour = finest.colour_uint8()
            else:
                colour = self.renderers[0].render_colour(vertices)
        # The synthetic image goes through the same pyramid as the real one, so that at the
        # true parameters the two agree on every level; only the geometry is rendered at
        # the level's own resolution.
        with self.timer("pyramid"):
            return frame, pyramid(luma_of_8bit(colour), level + 1)[level]


def _own_luma(frame: RenderedFrame) -> np.ndarray:
    """A coarse level's own luma, unrounded: the real pyramid's levels are averages of
    8-bit pixels, far finer than 8 bits, and rounding here would add a grey level's noise
    to every small change."""
    luma = rgb_to_luma(frame.colour).astype(np.float32)
    return cv2.GaussianBlur(luma, (0, 0), 0.35)


def _triangles_of(model, names: tuple[str, ...]) -> np.ndarray:
    """Which rendered triangles belong to the model's objects of these names."""
    wanted = [k for k, name in enumerate(model.object_names) if name in names]
    return np.isin(model.rendered_object, wanted)
