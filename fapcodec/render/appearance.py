"""The person's appearance: the first frame mapped onto the fitted model as its texture.

The paper's real-video experiment textures a laser scan; we texture the fitted generic
head with the first frame itself (projective texture mapping). Each rendered vertex gets
the texture coordinate of its projection into frame 0 at the fitted parameters, and every
surface point shows the photo there: what frame 0 saw of it, or, where frame 0 did not
see it (an eyeball's part under the lid, the neck under the chin), what covered it there,
the person's own lids and chin. Surface points outside frame 0's picture take its nearest
edge.

The mouth's interior (teeth and cavity) is the exception. Frame 0 mostly shows the mouth
closed, and the photo at the interior's projection is then the lips that covered it: an
opened mouth would show the lips' texture stretched over its inside, a red blob where
the person shows dark cavity and teeth. So a point of the interior shows the photo only
where frame 0 showed that very object at its projection (the model rendered at the
fitted parameters, pixel by pixel: a mouth already open shows the person's own mouth,
and the cavity behind teeth frame 0 saw is not painted with them), and elsewhere the
model's own teeth and cavity, their colour scaled to the person's by the ratio of the
person's luma to the model's around the mouth in frame 0: the light and the camera's
exposure act on the teeth as on the skin. The hue stays the model's, since a skin's hue
is the person's more than the light's and would tint the teeth. The light that reaches
the inside comes in through the opening between the lips (``MouthOpening``): a slit
leaves the teeth in shadow, as in any face, where a wide-open mouth shows them lit. Both
ends build the photo from the decoded frame 0 and the stream's parameters, so they decide
alike.

Rendering the model at the fitted parameters reproduces frame 0 up to resampling (the
interior it did not see is hidden there), so the analysis-by-synthesis loop compares
every later frame with the person, not with the generic face.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fapcodec.camera import Camera
from fapcodec.model import HeadModel
from fapcodec.model.shape import Shape, adapt_model
from fapcodec.scene import Scene
from fapcodec.video.colour import rgb_to_luma

# what the lips hide and an opened mouth shows
INTERIOR_OBJECTS = ("teeth_upper", "teeth_lower", "mouth_cavity")
# the person's luma is compared with the model's on the skin frame 0 shows within this
# many mouth widths of the mouth's centre: the lips, the skin around them and the chin,
# the surface nearest the mouth's inside and under its light; in mouth widths, so it
# scales with any face, and short of the eyes on any face (a mouth is narrower than its
# distance to the eyes)
INTERIOR_REFERENCE_MOUTH_WIDTHS = 1.0
# a point of the interior is the one a render shows at its pixel when their depths agree
# this closely: far less than the teeth's depth behind each other or the cavity's behind
# the teeth, more than a depth's change across a pixel on a surface seen at a slant
SAME_POINT_MM = 2.0
# A texel a picture of the open mouth painted under this many times less light through
# the lips' opening than a frame lets in shows that frame's inside at half its brightness
# or less (a slit's shadowed teeth in a mouth now wide open), a mouth a viewer sees as
# dark: an encoder sends it again. Two, not less: the few frames of one opening that
# widens differ by less, and each would cost a picture
LIGHTER_REPAINTED = 2.0


@dataclass(frozen=True)
class Photo:
    image: np.ndarray  # (H, W, 3) uint8 RGB: the (decoded) first frame
    vertex_uv: np.ndarray  # (V, 2) float32: texture coordinates in image (t = 0 at the top)
    vertex_camera: np.ndarray  # (V, 3): the camera-frame vertices the photo was mapped at
    # (V,) uint8: 1 + the object's index at the vertices of the mouth's interior, else 0
    vertex_interior: np.ndarray
    seen_interior: np.ndarray  # (H, W) uint8: the same of the surface frame 0 shows
    # the factor that brings the model's own colour to the person's light (_interior_gain)
    interior_gain: float


def photo_from_frame(scene: Scene, params: np.ndarray, image: np.ndarray) -> Photo:
    """Map ``image`` (frame 0, at the camera's size) onto the model at ``params``."""
    # here, not at the top: the renderer's module imports this one for Photo
    from fapcodec.render.renderer import Renderer

    camera = scene.camera
    if image.shape != (camera.height, camera.width, 3):
        raise ValueError(f"a photo of shape {image.shape} does not fit the camera")
    vertices = scene.vertices(params)
    uv = (camera.project(vertices) + 0.5) / np.array([camera.width, camera.height])
    # frame 0 as the model's own colour shows it, and which surface it shows where
    with Renderer(scene.model, camera) as renderer:
        frame = renderer.render(vertices)
    model = scene.model
    triangle_interior, vertex_interior = _interior_objects(model)
    return Photo(
        image=np.ascontiguousarray(image, dtype=np.uint8),
        vertex_uv=uv.astype(np.float32),
        vertex_camera=np.asarray(vertices, np.float64),
        vertex_interior=vertex_interior,
        seen_interior=_seen_interior(frame.triangle, triangle_interior),
        interior_gain=_interior_gain(frame, model, image),
    )


def _interior_objects(model: HeadModel) -> tuple[np.ndarray, np.ndarray]:
    """Per rendered triangle and per rendered vertex (uint8): 1 + the index of its object
    in INTERIOR_OBJECTS, else 0."""
    # the interior's objects share no vertex with the others (the analysis hides the outer
    # surface by its vertices and checks as much), so every corner of a triangle agrees
    number = {name: k + 1 for k, name in enumerate(INTERIOR_OBJECTS)}
    triangle_interior = np.array([number.get(name, 0) for name in model.object_names], np.uint8)
    triangle_interior = triangle_interior[model.rendered_object]
    vertex_interior = np.zeros(len(model.neutral_vertices), np.uint8)
    vertex_interior[model.basis.triangles.reshape(-1)] = np.repeat(triangle_interior, 3)
    return triangle_interior, vertex_interior


def _seen_interior(triangle: np.ndarray, triangle_interior: np.ndarray) -> np.ndarray:
    """Per pixel of a render's triangle map: the interior object it shows (as
    _interior_objects), 0 elsewhere."""
    shown = triangle_interior[np.maximum(triangle, 0)]
    return np.where(triangle >= 0, shown, 0).astype(np.uint8)


class InteriorTexture:
    """The mouth's interior as pictures of the open mouth showed it, built up picture by
    picture: what the teeth and cavity look like where frame 0 showed the lips over them.

    One layer per interior object (INTERIOR_OBJECTS), each in frame 0's picture space,
    stacked from the top in ``atlas``: a pixel of layer ``o`` stands for the point of
    object ``o`` that projects there at the photo's mapping with every other object
    hidden (its texture coordinate is the photo's). ``paint`` gives that point the colour
    a picture shows at its projection where the model at the picture's mapping shows that
    very point (the same object, at its depth); a later picture paints over what an
    earlier one showed. A point of the interior that frame 0 does not show shows its
    layer's colour where the nearest texel is painted, as it was lit then: the model's
    opening already decides how much of the interior shows. Where no picture painted it,
    the model's own colour stands in. Building it renders: it needs GL."""

    def __init__(self, scene: Scene, photo: Photo):
        from fapcodec.render.renderer import Renderer  # see photo_from_frame

        self.scene, self.photo = scene, photo
        model, camera = scene.model, scene.camera
        _, vertex_interior = _interior_objects(model)
        layers = len(INTERIOR_OBJECTS)
        self.atlas = np.zeros((layers * camera.height, camera.width, 4), np.uint8)
        # per texel, the light through the lips' opening (MouthOpening) of the picture
        # that painted it last, NaN where none did: what an encoder judges it by
        self.painted_light = np.full(self.atlas.shape[:2], np.nan, np.float32)
        # per layer: its pixels (flat indices), the corners and barycentrics of their points
        self._layers = []
        with Renderer(model, camera) as renderer:
            for layer in range(layers):
                others = np.flatnonzero(vertex_interior != layer + 1)
                frame = renderer.render(photo.vertex_camera, colour=False, hidden=others)
                pixels = np.flatnonzero(frame.triangle.ravel() >= 0)
                corners = model.basis.triangles[frame.triangle.ravel()[pixels]]
                weights = frame.barycentric.reshape(-1, 3)[pixels].astype(np.float64)
                self._layers.append((pixels, corners, weights))

    def paint(self, picture: np.ndarray, origin, params: np.ndarray, renderer=None) -> int:
        """Paint the points ``picture`` shows (RGB uint8, the part of a frame whose top left
        pixel is ``origin``, (x, y)) with the model at ``params``; drawn by ``renderer``
        (of the scene's model and camera) if given. Returns how many texels it painted."""
        from fapcodec.render.renderer import Renderer  # see photo_from_frame

        scene, camera = self.scene, self.scene.camera
        if renderer is None:
            with Renderer(scene.model, camera) as own:
                return self.paint(picture, origin, params, own)
        light = MouthOpening(scene.model).light(scene.vertices(params))
        height, width = picture.shape[:2]
        x0, y0 = origin
        if x0 < 0 or y0 < 0 or x0 + width > camera.width or y0 + height > camera.height:
            raise ValueError(f"a mouth picture of {width}x{height} at {origin} leaves the picture")
        vertices = scene.vertices(params)
        frame = renderer.render(vertices, colour=False)
        shown = interior_map(scene.model, frame)
        painted = 0
        for layer, (pixels, corners, weights) in enumerate(self._layers):
            points = np.einsum("nc,ncd->nd", weights, vertices[corners])
            at = camera.project(points)
            column, row = np.rint(at).astype(np.int64).T
            inside = (column >= x0) & (column < x0 + width) & (row >= y0) & (row < y0 + height)
            column, row = np.where(inside, column, 0), np.where(inside, row, 0)
            # the very point shows there: its object, at its depth
            sees = inside & (shown[row, column] == layer + 1)
            sees &= np.abs(frame.depth[row, column] - points[:, 2]) < SAME_POINT_MM
            if not sees.any():
                continue
            colour = _bilinear(picture, at[sees] - [x0, y0])
            rows, columns = np.divmod(pixels[sees], camera.width)
            rows = rows + layer * camera.height
            self.atlas[rows, columns, :3] = np.clip(np.rint(colour), 0, 255)
            self.atlas[rows, columns, 3] = 255
            self.painted_light[rows, columns] = light
            painted += int(sees.sum())
        return painted

    def unshown(self, frame, light: float | None = None) -> np.ndarray:
        """(H, W) bool: the pixels of ``frame`` (a render's geometry of the scene) where the
        model shows its mouth's interior and neither frame 0's photo nor a painted texel
        shows that point (the nearest texel of each, as the colour shader decides), so
        that the model's own colour stands in for it. With ``light``, the light through
        the lips' opening at ``frame``, texels painted under less than 1/LIGHTER_REPAINTED
        of it count as unshown too: they show the inside darker than it now is."""
        model, camera = self.scene.model, self.scene.camera
        seen = interior_map(model, frame)
        inside = seen > 0
        corners = model.basis.triangles[frame.triangle[inside]]
        weights = frame.barycentric[inside].astype(np.float64)
        uv = np.einsum("nc,ncd->nd", weights, self.photo.vertex_uv[corners])
        column = np.clip(np.floor(uv[:, 0] * camera.width), 0, camera.width - 1).astype(int)
        row = np.clip(np.floor(uv[:, 1] * camera.height), 0, camera.height - 1).astype(int)
        objects = seen[inside]
        shown = self.photo.seen_interior[row, column] == objects
        layer_row = (objects.astype(int) - 1) * camera.height + row
        painted = self.atlas[layer_row, column, 3] > 0
        if light is not None:
            with np.errstate(invalid="ignore"):
                painted &= ~(self.painted_light[layer_row, column] * LIGHTER_REPAINTED < light)
        shown |= painted
        unshown = np.zeros(seen.shape, bool)
        unshown[inside] = ~shown
        return unshown


def _bilinear(picture: np.ndarray, at: np.ndarray) -> np.ndarray:
    """(n, 3) float64: ``picture`` (H, W, 3) sampled bilinearly at ``at`` ((n, 2) x, y in
    pixels, pixel centres on integers), its nearest edge beyond it."""
    height, width = picture.shape[:2]
    x = np.clip(at[:, 0], 0.0, width - 1.0)
    y = np.clip(at[:, 1], 0.0, height - 1.0)
    x0 = np.floor(x).astype(np.int64)
    y0 = np.floor(y).astype(np.int64)
    x1, y1 = np.minimum(x0 + 1, width - 1), np.minimum(y0 + 1, height - 1)
    fx, fy = (x - x0)[:, None], (y - y0)[:, None]
    p = np.asarray(picture, np.float64)
    top = p[y0, x0] * (1 - fx) + p[y0, x1] * fx
    bottom = p[y1, x0] * (1 - fx) + p[y1, x1] * fx
    return top * (1 - fy) + bottom * fy


def interior_map(model: HeadModel, frame) -> np.ndarray:
    """(H, W) uint8: the mouth's interior object a render (``frame``, of ``model``) shows
    at each pixel (1 + its index), 0 where it shows another or none."""
    return _seen_interior(frame.triangle, _interior_objects(model)[0])


def interior_box(seen: np.ndarray, margin: int) -> tuple[int, int, int, int]:
    """(x, y, width, height) of the pixels of ``seen`` (interior_map) that show the
    interior, grown by ``margin`` pixels, on even pixels (a 4:2:0 picture's chroma pairs)
    and inside the picture; (0, 0, 0, 0) where none does."""
    rows, columns = np.nonzero(seen)
    if not len(rows):
        return 0, 0, 0, 0
    height, width = seen.shape
    x0 = max(int(columns.min()) - margin, 0) // 2 * 2
    y0 = max(int(rows.min()) - margin, 0) // 2 * 2
    x1 = min(-(-(int(columns.max()) + 1 + margin) // 2) * 2, width // 2 * 2)
    y1 = min(-(-(int(rows.max()) + 1 + margin) // 2) * 2, height // 2 * 2)
    return x0, y0, x1 - x0, y1 - y0


def photographed_scene(
    model: HeadModel, camera: Camera, shape: Shape, mapping: np.ndarray, picture: np.ndarray
) -> tuple[Scene, Photo]:
    """The scene of a real video and the person's photo on it: the generic ``model``
    adapted by ``shape``, seen by ``camera``, with ``picture`` (the decoded frame 0) mapped
    on at the parameters ``mapping``. The encoder and the decoder both build it from what
    the stream carries, so both render the same person."""
    scene = Scene(adapt_model(model, shape), camera)
    return scene, photo_from_frame(scene, mapping, picture)


def opening_light(half_width: float, half_height: float, depth: float) -> float:
    """The share of the light from the front that reaches a point ``depth`` behind the
    middle of a rectangular opening (``half_width`` by ``half_height``): the form factor
    from a surface element facing the opening to it, which is the irradiance a diffuse
    light outside gives through it over the irradiance it would give unshadowed."""
    if half_width <= 0.0 or half_height <= 0.0:
        return 0.0
    if depth <= 0.0:
        return 1.0
    a, b = half_width / depth, half_height / depth
    ra, rb = np.hypot(1.0, a), np.hypot(1.0, b)
    # four quarter rectangles, each with a corner on the element's normal
    quarter = (a / ra * np.arctan(b / ra) + b / rb * np.arctan(a / rb)) / (2.0 * np.pi)
    return float(min(4.0 * quarter, 1.0))


class MouthOpening:
    """The light that reaches the mouth's interior at a pose: ``opening_light`` of the
    opening between the inner lips' middles (2.2, 2.3), as wide as the mouth (lip corners
    8.3 to 8.4), seen from the teeth's front, which lies behind the inner lips by what the
    model's neutral surface shows. Lips pressed together (the upper inner lip below the
    lower, along the head's up direction from the mouth to the pupils) let in none. A
    model without teeth or without the lower inner lip's point (2.3) shows its interior
    unshadowed."""

    def __init__(self, model: HeadModel):
        points = model.feature_points
        self._corners = points["8.3"], points["8.4"]
        self._pupils = points["3.5"], points["3.6"]
        teeth = np.isin(model.object_names, ("teeth_upper", "teeth_lower"))[model.rendered_object]
        self.depth = None
        if "2.3" in points and teeth.any():
            self._lips = points["2.2"], points["2.3"]
            neutral = model.neutral_vertices
            front = neutral[np.unique(model.basis.triangles[teeth])][:, 2].max()
            self.depth = float(np.mean(neutral[list(self._lips), 2]) - front)

    def light(self, vertices: np.ndarray) -> float:
        """The share for rendered ``vertices`` (any rigid frame, mm)."""
        if self.depth is None:
            return 1.0
        # the six points only: this runs at every render
        points = (*self._corners, *self._pupils, *self._lips)
        left, right, pupil_l, pupil_r, upper, lower = np.asarray(vertices)[list(points)].astype(
            np.float64
        )
        mouth = (left + right) / 2
        up = (pupil_l + pupil_r) / 2 - mouth
        up /= np.linalg.norm(up)
        gap = float((upper - lower) @ up)
        width = float(np.linalg.norm(left - right))
        return opening_light(width / 2, gap / 2, self.depth)


def _interior_gain(frame, model: HeadModel, image: np.ndarray) -> float:
    """The person's luma over the model's own, each summed over the skin frame 0 shows
    around the mouth (INTERIOR_REFERENCE_MOUTH_WIDTHS); 1 where it shows none."""
    near = _near_the_mouth(frame, model)
    own = float(_light(frame.colour[near]).sum()) if near.any() else 0.0
    if own <= 0.0:
        return 1.0
    return float(_light(image[near].astype(np.float32)).sum()) / own


def _light(rgb: np.ndarray) -> np.ndarray:
    """Luma above black (BT.601 limited range starts at 16): proportional to the light."""
    return rgb_to_luma(rgb[:, None, :])[:, 0] - 16.0


def _near_the_mouth(frame, model: HeadModel) -> np.ndarray:
    """Pixels of frame 0 showing skin within INTERIOR_REFERENCE_MOUTH_WIDTHS of the
    mouth's centre, measured on the neutral surface (so pose and expression do not move
    the region)."""
    triangle = np.maximum(frame.triangle, 0)
    skin = np.isin(model.object_names, ("skin",))[model.rendered_object]
    on_skin = (frame.triangle >= 0) & skin[triangle]
    corners = model.basis.triangles[triangle]  # (H, W, 3)
    point = np.einsum("hwc,hwcd->hwd", frame.barycentric, model.neutral_vertices[corners])
    features = model.feature_positions()  # the lip corners 8.3, 8.4 define the FAPU MW0
    left, right = features["8.3"], features["8.4"]
    centre, width = (left + right) / 2, np.linalg.norm(left - right)
    distance = np.linalg.norm(point - centre, axis=-1)
    return on_skin & (distance < INTERIOR_REFERENCE_MOUTH_WIDTHS * width)
