"""Headless rendering of the head model: colour plus the geometry the analysis needs.

Shading is baked: a fixed ambient + directional light is evaluated once on the neutral
surface and travels with it like texture, as in a scanned texture. Lighting that changed
with the geometry would break the brightness constancy that eq. (4) assumes.

One call gives the colour image, the depth z of eq. (9), and per pixel the rendered
triangle and the barycentric coordinates of the visible surface point in it (eq. 6),
interpolated perspective-correctly, so they are the 3D barycentrics of that point.

The model's colour is antialiased, as a camera integrates light over each pixel: an edge
that moves by a fraction of a pixel changes the pixels along it by that fraction, so the
picture is a smooth function of the parameters, which eq. (9) linearises. Aliased, a
pixel flips from lip to mouth cavity all at once. 4 samples a pixel (llvmpipe's most)
still move in steps of a quarter of the edge's contrast; the colour is therefore drawn at
twice the picture's size, 4 samples a pixel there, and each 2x2 block averaged: 16 samples
a pixel (docs/ANALYSIS.md compares the sample counts; `python -m benchmarks.sweep`
measures them). The geometry (triangle, barycentrics, depth) is of one point per pixel, its
centre, and comes from a second, single-sampled pass; single-sampled itself (a person's
photo over frame 0), the colour is drawn with it, in one pass writing both.

A renderer holds GL objects: ``release`` (or a ``with`` block) frees them.
"""

from __future__ import annotations

from dataclasses import dataclass
from importlib import resources

import cv2
import numpy as np

from fapcodec.camera import Camera
from fapcodec.model.assets import HeadModel
from fapcodec.render.appearance import INTERIOR_OBJECTS, MouthOpening, Photo
from fapcodec.render.context import gl_context
from fapcodec.render.surround import DEFAULT_REACH, Reach, photo_surround, seam_weight
from fapcodec.video.colour import rgb_to_luma

NEAR, FAR = 100.0, 5000.0  # mm; the head sits about 1 m from the camera
LIGHT_DIRECTION = np.array([-0.35, 0.45, 0.82])  # model frame: from the viewer's upper right
AMBIENT, DIFFUSE = 0.55, 0.5
BACKGROUND = (0.42, 0.45, 0.5)
COLOUR_SAMPLES = 4  # per pixel of the drawn colour; the most llvmpipe offers
SUPERSAMPLING = 2  # the drawn colour's size, in pictures' sizes (see the module docstring)
# what the colour pass's alpha is where a photo's mouth shows its interior in the model's
# own colour or as a mouth picture painted it (1 on the photo), and the blur (standard
# deviation, pixels) that smooths the own colour and the interior's outline
INTERIOR_ALPHA = {"own": 0.5, "painted": 0.75}
INTERIOR_BLUR_PIXELS = 1.0


PixelBox = tuple[int, int, int, int]  # x0, y0, x1, y1: columns x0..x1-1, rows y0..y1-1


@dataclass(frozen=True)
class DrawnHead:
    """The head drawn alone over a surround (``Renderer.drawn_head``)."""

    luma: np.ndarray  # (H, W) float32, unrounded, before the light
    weight: np.ndarray  # (H, W) float32: how much of the head the picture shows
    anchors: np.ndarray  # the surround anchors' camera-frame positions (Surround.pictures)


@dataclass(frozen=True)
class RenderedFrame:
    colour: np.ndarray | None  # (H, W, 3) float32 RGB in [0, 255], unrounded; None if
    # only the geometry was asked for
    depth: np.ndarray  # (H, W) float32 camera z in mm, 0 where no model is visible
    triangle: np.ndarray  # (H, W) int32 rendered triangle index, -1 on the background
    barycentric: np.ndarray  # (H, W, 3) float32

    @property
    def silhouette(self) -> np.ndarray:
        """Pixels covered by the model."""
        return self.triangle >= 0

    def colour_uint8(self) -> np.ndarray:
        return np.clip(np.rint(self.colour), 0, 255).astype(np.uint8)


def _smoothed_interior(colour: np.ndarray, alpha: np.ndarray) -> np.ndarray:
    """``colour`` blurred over the covered pixels on and next to the mouth's own interior
    and along the interior's outline (``alpha``: INTERIOR_ALPHA, colour.frag.glsl): the
    head is drawn one sample a pixel, and the teeth's and the cavity's edges, a pixel wide
    and stepped, would show as jagged black lines where a camera shows a soft shadow. A
    mouth picture's painted pixels within the outline are a camera's already."""
    own = np.abs(alpha - INTERIOR_ALPHA["own"]) < 0.1
    interior = own | (np.abs(alpha - INTERIOR_ALPHA["painted"]) < 0.1)
    if not interior.any():
        return colour
    # the mouth is a small part of the picture: the work is done in its box, wide enough
    # for the dilation and the blur's kernel (4 standard deviations) to see what they would
    rows, columns = np.nonzero(interior)
    margin = 2 + int(np.ceil(4 * INTERIOR_BLUR_PIXELS))
    box = (
        slice(max(rows.min() - margin, 0), rows.max() + margin + 1),
        slice(max(columns.min() - margin, 0), columns.max() + margin + 1),
    )
    own, interior, covered = own[box], interior[box], alpha[box] > 0
    around = np.ones((3, 3), np.uint8)
    outline = _dilated(interior, around) & _dilated(covered & ~interior, around)
    near = _dilated(own, around) | outline
    weight = covered.astype(np.float32)
    window = colour[box]
    blurred = cv2.GaussianBlur(window * weight[..., None], (0, 0), INTERIOR_BLUR_PIXELS)
    share = cv2.GaussianBlur(weight, (0, 0), INTERIOR_BLUR_PIXELS)
    smoothed = colour.copy()
    smoothed[box][near] = blurred[near] / np.maximum(share[near], 1e-6)[:, None]
    return smoothed


def _dilated(mask: np.ndarray, kernel: np.ndarray) -> np.ndarray:
    return cv2.dilate(mask.astype(np.uint8), kernel) > 0


def vertex_normals(vertices: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """Area-weighted vertex normals, unit length."""
    face = np.cross(
        vertices[triangles[:, 1]] - vertices[triangles[:, 0]],
        vertices[triangles[:, 2]] - vertices[triangles[:, 0]],
    )
    normals = np.zeros_like(vertices)
    for corner in range(3):
        np.add.at(normals, triangles[:, corner], face)
    return normals / np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-12)


def baked_shading(model: HeadModel) -> np.ndarray:
    """Per rendered vertex: ambient + diffuse light on the neutral surface."""
    normals = vertex_normals(model.neutral_vertices, model.basis.triangles)
    light = LIGHT_DIRECTION / np.linalg.norm(LIGHT_DIRECTION)
    return AMBIENT + DIFFUSE * np.abs(normals @ light)


def _shader(name: str, with_geometry: bool = False) -> str:
    """A shader's source; ``with_geometry``: with WITH_GEOMETRY defined (colour.frag.glsl
    then writes the geometry pass's output as well)."""
    source = (resources.files("fapcodec.render") / "shaders" / name).read_text()
    if with_geometry:
        version, rest = source.split("\n", 1)
        source = f"{version}\n#define WITH_GEOMETRY\n{rest}"
    return source


class Renderer:
    """Renders one model at one picture size; reuse it for every frame of a sequence.

    With a ``photo`` (a person's first frame mapped onto the model, see
    ``fapcodec.render.appearance``) the surface shows the photo instead of the model's own
    texture; ``backdrop`` (an (H, W, 3) uint8 picture of the camera's size)
    fills what the model does not cover, else the flat ``background`` colour. With both,
    the backdrop is frame 0 and moves with the head, blended into the render at the
    silhouette (``fapcodec.render.surround``), out to ``surround_reach``.
    """

    def __init__(
        self,
        model: HeadModel,
        camera: Camera,
        background=BACKGROUND,
        photo: Photo | None = None,
        backdrop: np.ndarray | None = None,
        surround_reach: Reach = DEFAULT_REACH,
    ):
        self.model = model
        self.camera = camera
        self.background = tuple(background)
        self._backdrop = None
        if backdrop is not None:
            if backdrop.shape != (camera.height, camera.width, 3):
                raise ValueError(f"a backdrop of shape {backdrop.shape} does not fit {camera}")
            self._backdrop = np.asarray(backdrop, np.float32)
        self._surround = None
        if backdrop is not None and photo is not None:
            self._surround = photo_surround(model, camera, photo, backdrop, surround_reach)
        self._anchors_now = None  # the surround anchors' camera-frame positions, as drawn
        self.triangles = model.basis.triangles
        ctx = gl_context()
        # here, not at the top: every command imports this module, and gl_context() has
        # turned a missing moderngl into a one-line RenderError by now
        import moderngl

        self._ctx = ctx
        # The photo carries the camera's own antialiasing; multisampling it again blurs the
        # person's texture, so only the model's own colour is antialiased
        self._samples = min(COLOUR_SAMPLES, ctx.max_samples) if photo is None else 0
        # Single-sampled over a backdrop, the colour and the geometry have one size, one
        # sample a pixel and one clear (0): one draw gives both (the "both" view, the
        # colour's shader writing the geometry too), the same pixels as two draws at a
        # raster pass less
        self._drawn_together = not self._samples and backdrop is not None
        views = ("colour", "geometry", "both") if self._drawn_together else ("colour", "geometry")
        # one vertex shader; the colour and the geometry passes each shade only their own
        # (drawn together, the colour's shader writes both)
        self._programs = {
            view: ctx.program(
                vertex_shader=_shader("head.vert.glsl"),
                fragment_shader=_shader("colour.frag.glsl", with_geometry=True)
                if view == "both"
                else _shader(f"{view}.frag.glsl"),
            )
            for view in views
        }
        self._colour_programs = [p for v, p in self._programs.items() if v != "geometry"]
        k = self._supersampling = SUPERSAMPLING if self._samples else 1
        # pixel centres sit at integers: the k x k block of pixel X is centred at k X + (k-1)/2
        self._views = {
            "geometry": (
                (camera.fx, camera.fy, camera.X0, camera.Y0),
                (camera.width, camera.height),
            ),
            "colour": (
                (
                    k * camera.fx,
                    k * camera.fy,
                    k * camera.X0 + (k - 1) / 2,
                    k * camera.Y0 + (k - 1) / 2,
                ),
                (k * camera.width, k * camera.height),
            ),
        }
        self._views["both"] = self._views["geometry"]  # drawn together only where k = 1
        for program in self._programs.values():
            program["depth_range"].value = (NEAR, FAR)
        texture = model.texture
        self._texture = ctx.texture((texture.shape[1], texture.shape[0]), 3, texture.tobytes())
        self._texture.build_mipmaps()
        self._texture.filter = (moderngl.LINEAR_MIPMAP_LINEAR, moderngl.LINEAR)
        # The texture's level of detail must not jump as a surface turns: the analysis reads
        # such steps as motion. Single-sampled, isotropic trilinear filtering jumps and
        # anisotropic filtering does not; multisampled, trilinear does not either, where
        # anisotropic filtering would double the draw time on llvmpipe. Under a photo the
        # texture shows only in the mouth's interior, whose own colour is smoothed by a
        # pixel's Gaussian after the draw (_smoothed_interior): no anisotropic detail
        # survives there, and the shader samples it at every pixel of the head.
        sharp = self._samples <= 1 and photo is None
        self._texture.anisotropy = 8.0 if sharp else 1.0
        self._texture.repeat_x = self._texture.repeat_y = False
        corners = self.triangles.reshape(-1)
        vertex_count = model.basis.N.shape[0]
        # The colour pass draws indexed (each vertex shaded once, not once per triangle on
        # it: half its draw time on llvmpipe, the same pixels); the geometry pass draws
        # every triangle's own corners, whose order gives the barycentrics and its id.
        # So the colour shader must not read v_bary or v_triangle (gl_VertexID is then
        # the vertex's index), and what it reads flat is per vertex already
        uv = (model.basis.N @ model.texture_coordinates).astype("f4")
        shade = baked_shading(model).astype("f4")
        self._positions = ctx.buffer(reserve=len(corners) * 12)  # per corner
        self._vertex_positions = ctx.buffer(reserve=vertex_count * 12)
        self._corner_index = ctx.buffer(corners.astype("i4").tobytes())
        # With a photo, the mouth's interior shows the model's own colour where frame 0 did
        # not show it (fapcodec.render.appearance): the photo's alpha names the interior
        # object frame 0 shows at each pixel, a vertex attribute the object of the surface
        if photo is None:
            photo_uv, photo_image = np.zeros((vertex_count, 2), "f4"), np.zeros((1, 1, 4), np.uint8)
            interior, interior_gain = np.zeros(vertex_count, "f4"), 1.0
        else:
            photo_uv = photo.vertex_uv.astype("f4")
            photo_image = np.ascontiguousarray(np.dstack([photo.image, photo.seen_interior]))
            interior = photo.vertex_interior.astype("f4")
            interior_gain = photo.interior_gain
        self._set_colour_uniforms(
            use_photo=photo is not None,
            own_alpha=INTERIOR_ALPHA["own"],
            painted_alpha=INTERIOR_ALPHA["painted"],
            interior_gain=interior_gain,
            interior_light=1.0,
            albedo=0,
            photo=1,
            mouth=2,
            use_mouth=False,
            mouth_layers=len(INTERIOR_OBJECTS),
        )
        # the model's own interior, shown with a photo, is lit through the lips' opening
        self._mouth = MouthOpening(model) if photo is not None else None
        self._photo = self._picture_texture(photo_image)
        # the mouth's interior as pictures of the open mouth painted it (show_mouth)
        self._mouth_texture = self._picture_texture(np.zeros((1, 1, 4), np.uint8))
        self._photo_size = photo_image.shape[:2]
        arrays = (uv, shade, photo_uv, interior)
        self._buffers = [ctx.buffer(a.tobytes()) for a in arrays]

        def colour_attributes(positions, buffers) -> list:
            """The colour shader's inputs: positions, then ``arrays``' buffers in order."""
            formats = [("2f", "in_uv"), ("1f", "in_shade"), ("2f", "in_photo_uv")]
            formats.append(("1f", "in_interior"))
            return [(positions, "3f", "in_position")] + [
                (buffer, *format_) for buffer, format_ in zip(buffers, formats, strict=True)
            ]

        self._vertex_arrays = {
            "colour": ctx.vertex_array(
                self._programs["colour"],
                colour_attributes(self._vertex_positions, self._buffers),
                index_buffer=self._corner_index,
                index_element_size=4,
            ),
            "geometry": ctx.vertex_array(
                self._programs["geometry"], [(self._positions, "3f", "in_position")]
            ),
        }
        # drawn together: one corner a vertex, as the geometry pass draws, its attributes
        # per corner
        self._corner_buffers = (
            [ctx.buffer(a[corners].tobytes()) for a in arrays] if self._drawn_together else []
        )
        if self._drawn_together:
            self._vertex_arrays["both"] = ctx.vertex_array(
                self._programs["both"], colour_attributes(self._positions, self._corner_buffers)
            )
        size = (camera.width, camera.height)
        drawn = (k * camera.width, k * camera.height)
        # colour is drawn here, and resolved into the second one when multisampled; 8 bits
        # a sample are enough when 16 are averaged (the mean has 12 bits), and faster
        colour_format = "f1" if self._samples else "f4"
        self._colour_drawn = ctx.framebuffer(
            [ctx.renderbuffer(drawn, 4, samples=self._samples, dtype=colour_format)],
            ctx.depth_renderbuffer(drawn, samples=self._samples),
        )
        self._colour_resolved = (
            ctx.framebuffer([ctx.renderbuffer(drawn, 4, dtype=colour_format)])
            if self._samples
            else self._colour_drawn
        )
        self._geometry = ctx.framebuffer(
            [ctx.renderbuffer(size, 4, dtype="f4")], ctx.depth_renderbuffer(size)
        )
        # drawn together: into the colour's and the geometry's own buffers at once
        self._both = (
            ctx.framebuffer(
                [self._colour_drawn.color_attachments[0], self._geometry.color_attachments[0]],
                self._colour_drawn.depth_attachment,
            )
            if self._drawn_together
            else None
        )

    def __enter__(self) -> Renderer:
        return self

    def __exit__(self, *_exc) -> None:
        self.release()

    def release(self) -> None:
        """Free every GL object of this renderer; it cannot render afterwards."""
        # moderngl binds its last framebuffer again after making a new one: leave the
        # default one bound, not one deleted here
        self._ctx.detect_framebuffer(0).use()
        framebuffers = {
            id(f): f for f in (self._colour_drawn, self._colour_resolved, self._geometry)
        }
        owned = [*self._vertex_arrays.values(), *self._programs.values(), *self._buffers]
        owned += [*self._corner_buffers, self._both]  # the last's attachments are others'
        owned += [self._positions, self._vertex_positions, self._corner_index]
        owned += [self._texture, self._photo, self._mouth_texture]
        for framebuffer in framebuffers.values():
            owned += [framebuffer, *framebuffer.color_attachments, framebuffer.depth_attachment]
        for gl_object in owned:
            if gl_object is not None:
                gl_object.release()
        self._vertex_arrays = {}

    def _picture_texture(self, rgba: np.ndarray):
        """A picture mapped about 1:1 onto the drawn one: no mipmaps needed."""
        import moderngl  # loaded by __init__ already; local for the reason given there

        rgba = np.ascontiguousarray(rgba, np.uint8)
        texture = self._ctx.texture((rgba.shape[1], rgba.shape[0]), 4, rgba.tobytes())
        texture.filter = (moderngl.LINEAR, moderngl.LINEAR)
        texture.repeat_x = texture.repeat_y = False
        return texture

    def _set_colour_uniforms(self, **values) -> None:
        """The colour shader's uniforms, in every program that runs it."""
        for program in self._colour_programs:
            for name, value in values.items():
                program[name].value = value

    @property
    def shows_photo(self) -> bool:
        """Whether this renderer shows a person's photo (and can show a mouth picture)."""
        return self._mouth is not None

    def show_mouth(self, atlas: np.ndarray) -> None:
        """From now on the mouth's interior shows ``atlas`` (``InteriorTexture.atlas``,
        fapcodec.render.appearance) where frame 0's photo does not show it and the atlas
        is painted; only with a photo."""
        if self._mouth is None:
            raise ValueError("a picture of the mouth needs a person's photo")
        height, width = self._photo_size
        if atlas.shape != (len(INTERIOR_OBJECTS) * height, width, 4):
            raise ValueError(f"a mouth atlas of shape {atlas.shape} does not fit the photo")
        self._mouth_texture.release()
        # premultiplied by alpha (0 or 255 a texel), so that filtering blends painted
        # texels only (the colour shader divides by the filtered alpha)
        self._mouth_texture = self._picture_texture(np.where(atlas[..., 3:] > 0, atlas, 0))
        self._set_colour_uniforms(use_mouth=True)

    def render(
        self, vertices_camera: np.ndarray, colour: bool = True, hidden: np.ndarray | None = None
    ) -> RenderedFrame:
        """Render rendered-mesh vertices given in the camera frame (mm); ``colour=False``
        skips the colour pass when only the geometry is needed. ``hidden`` (indices of
        rendered vertices) leaves out every triangle on them: they go behind the camera,
        where the clipper drops them."""
        self._follow_vertices(vertices_camera)
        if hidden is not None:
            vertices_camera = np.array(vertices_camera, dtype=np.float32)
            vertices_camera[hidden, 2] = -FAR
        together = colour and self._drawn_together
        self._upload(vertices_camera, colour=colour and not together, geometry=True)
        if together:
            self._draw(self._both, view="both")
        else:
            self._draw(self._geometry, view="geometry")
        colour = self._read_colour(already_drawn=together) if colour else None
        w, h = self.camera.width, self.camera.height
        geometry = self._geometry.read(components=4, dtype="f4")
        geometry = np.frombuffer(geometry, "f4")
        geometry = geometry.reshape(h, w, 4)[::-1]
        # cleared to 0, so the background's barycentrics, depth and triangle (id + 1) are 0
        triangle = np.rint(geometry[..., 3]).astype(np.int32) - 1
        bary = np.empty((h, w, 3), np.float32)
        bary[..., :2] = geometry[..., :2]
        np.subtract(1.0, geometry[..., 0], out=bary[..., 2])
        bary[..., 2] -= geometry[..., 1]
        bary[..., 2] *= triangle >= 0
        return RenderedFrame(
            colour=colour, depth=geometry[..., 2].copy(), triangle=triangle, barycentric=bary
        )

    def render_colour(self, vertices_camera: np.ndarray) -> np.ndarray:
        """Only the 8-bit colour image (what a decoder shows), without reading back the
        geometry; equal to ``render(...).colour_uint8()``."""
        self._follow_vertices(vertices_camera)
        self._upload(vertices_camera)
        return np.clip(np.rint(self._read_colour()), 0, 255).astype(np.uint8)

    def render_colour_region(self, vertices_camera: np.ndarray, region: PixelBox) -> np.ndarray:
        """``render_colour(vertices_camera)[y0:y1, x0:x1]`` for ``region`` = (x0, y0, x1,
        y1), drawn and read there alone (the scissor test): what a change confined to it
        costs. Only the model's own colour (no photo, no backdrop), whose every pixel
        depends on the triangles over it alone."""
        if self.shows_photo or self._backdrop is not None:
            raise ValueError("a region is drawn alone only of the model's own colour")
        x0, y0, x1, y1 = region
        if not (0 <= x0 < x1 <= self.camera.width and 0 <= y0 < y1 <= self.camera.height):
            raise ValueError(f"region {region} is not within {self.camera}")
        self._upload(vertices_camera)
        colour, _ = self._drawn_colour(region)
        return np.clip(np.rint(colour), 0, 255).astype(np.uint8)

    def _follow_vertices(self, vertices_camera: np.ndarray) -> None:
        # from the vertices as given: hiding a surface must not move the surround or
        # change the light in the mouth
        if self._surround is not None:
            self._anchors_now = np.asarray(vertices_camera, np.float64)[self._surround.anchors]
        if self._mouth is not None:
            light = self._mouth.light(vertices_camera)
            self._set_colour_uniforms(interior_light=light)

    def _upload(self, vertices_camera: np.ndarray, colour=True, geometry=False) -> None:
        """The vertices for the passes about to be drawn."""
        v = np.asarray(vertices_camera, dtype=np.float32)
        if colour:
            self._vertex_positions.write(v.tobytes())
        if geometry:
            self._positions.write(v[self.triangles.reshape(-1)].tobytes())

    def _draw(self, framebuffer, view: str, clear=(0.0, 0.0, 0.0)) -> None:
        import moderngl  # loaded by __init__ already; local for the reason given there

        ctx = self._ctx
        intrinsics, size = self._views[view]
        program = self._programs[view]
        program["intrinsics"].value = intrinsics
        program["image_size"].value = size
        framebuffer.use()
        ctx.enable(moderngl.DEPTH_TEST)
        ctx.disable(moderngl.CULL_FACE)
        framebuffer.clear(*clear, 0.0, depth=1.0)
        if view != "geometry":
            self._texture.use(0)
            self._photo.use(1)
            self._mouth_texture.use(2)
        self._vertex_arrays[view].render(moderngl.TRIANGLES)

    def _read_colour(self, already_drawn: bool = False) -> np.ndarray:
        """Draws the antialiased colour: (H, W, 3) float32 in [0, 255], the background
        filled in where the model covers less than the whole pixel. The flat background is
        the clear colour, so the resolve blends it in with the part of the samples the
        model leaves uncovered; a backdrop (single-sampled: a pixel is covered or not) is
        filled in where alpha is 0. ``already_drawn``: the colour is drawn (the "both"
        view), only read."""
        colour, alpha = self._drawn_colour(already_drawn=already_drawn)
        if self._surround is not None:
            surround = self._surround.picture(self._anchors_now)
            weight = seam_weight(alpha > 0)[..., None]
            colour = surround + weight * (colour - surround)
        elif self._backdrop is not None:
            uncovered = alpha == 0
            colour[uncovered] = self._backdrop[uncovered]
        return colour

    def drawn_head(self, vertices_camera: np.ndarray) -> DrawnHead:
        """The model of ``vertices_camera`` drawn alone, as the decoder blends it into the
        surround (``Surround.pictures``: ``surround + weight * (luma - surround)``, then the
        light). Only with a photo and a backdrop."""
        if self._surround is None:
            raise ValueError("only a person's photo over frame 0 has a surround")
        self._follow_vertices(vertices_camera)
        self._upload(vertices_camera)
        colour, alpha = self._drawn_colour()
        return DrawnHead(rgb_to_luma(colour), seam_weight(alpha > 0), self._anchors_now)

    def _drawn_colour(
        self, region: PixelBox | None = None, already_drawn: bool = False
    ) -> tuple[np.ndarray, np.ndarray]:
        """The model drawn alone: colour (H, W, 3) float32 in [0, 255] and its coverage
        (> 0 where it covers the pixel); with a ``region`` (x0, y0, x1, y1), drawn,
        resolved and read there alone, of its size; ``already_drawn``: only read
        (single-sampled, drawn with the geometry)."""
        w, h, k = self.camera.width, self.camera.height, self._supersampling
        x0, y0, x1, y1 = region or (0, 0, w, h)
        # GL's rows count from the bottom; the scissor holds the clear, the draw and the
        # resolve's blit to the region (none of them writes outside it)
        scissor = (k * x0, k * (h - y1), k * (x1 - x0), k * (y1 - y0))
        if not already_drawn:
            self._colour_drawn.scissor = scissor if region else None
            try:
                self._draw(
                    self._colour_drawn,
                    view="colour",
                    clear=self.background if self._backdrop is None else (0,) * 3,
                )
                if self._samples:
                    self._ctx.copy_framebuffer(self._colour_resolved, self._colour_drawn)
            finally:
                self._colour_drawn.scissor = None
        columns, rows = x1 - x0, y1 - y0
        if self._samples:
            # 8 bits a sample: read as such and summed exactly in 16 bits over each k x k
            # block, by slices; a quarter of the bytes of a float read, and the sum is exact
            # (`python -m benchmarks.draws` times it)
            read = self._colour_resolved.read(viewport=scissor, components=4, dtype="f1")
            resolved = np.frombuffer(read, np.uint8).reshape(rows * k, columns * k, 4)[::-1]
            total = resolved[::k, ::k].astype(np.uint16)
            for i, j in np.ndindex(k, k):
                if i or j:
                    total += resolved[i::k, j::k]
            return total[..., :3] * np.float32(1.0 / k**2), total[..., 3]
        read = self._colour_resolved.read(viewport=scissor, components=4, dtype="f4")
        rgba = np.frombuffer(read, "f4").reshape(rows, columns, 4)[::-1]
        colour, alpha = rgba[..., :3] * np.float32(255.0), rgba[..., 3]
        return _smoothed_interior(colour, alpha), alpha
