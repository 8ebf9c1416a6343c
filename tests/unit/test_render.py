"""The camera of eqs. (2)-(3) and the headless renderer's colour and geometry output."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from fapcodec.camera import Camera, Placement
from fapcodec.errors import RenderError
from fapcodec.render.appearance import INTERIOR_OBJECTS, MouthOpening, opening_light
from fapcodec.render.context import gl_context
from fapcodec.scene import Scene
from fapcodec.synthesis import table1
from fapcodec.video import rgb_to_luma

# --- camera (no GL) ----------------------------------------------------------------------


def test_projection_is_eq_2_by_hand():
    camera = Camera(width=352, height=288, fx=800.0, fy=760.0, X0=175.5, Y0=143.5)
    points = np.array([[0.0, 0.0, 1000.0], [10.0, -20.0, 500.0], [-35.0, 42.0, 700.0]])
    pixels = camera.project(points)
    for (x, y, z), (column, row) in zip(points, pixels, strict=True):
        assert column == pytest.approx(175.5 - 800.0 * x / z)
        assert row == pytest.approx(143.5 - 760.0 * y / z)
    # a point up and to the camera's +x lands above and left of the centre
    assert pixels[2, 0] > camera.X0 > pixels[1, 0]
    assert pixels[2, 1] < camera.Y0 < pixels[1, 1]
    # broadcasting over leading dimensions
    assert camera.project(points.reshape(3, 1, 3)).shape == (3, 1, 2)


def test_normalised_coordinates_are_eq_3():
    camera = Camera(width=352, height=288, fx=800.0, fy=760.0, X0=175.5, Y0=143.5)
    pixels = np.array([[0.0, 0.0], [175.5, 143.5], [351.0, 287.0]])
    n = camera.normalised(pixels)
    np.testing.assert_allclose(n[:, 0], (pixels[:, 0] - 175.5) / 800.0)
    np.testing.assert_allclose(n[:, 1], (pixels[:, 1] - 143.5) / 760.0)
    # eq. (3) of eq. (2) is (-x/z, -y/z)
    point = np.array([12.0, -7.0, 900.0])
    np.testing.assert_allclose(camera.normalised(camera.project(point)), [-12 / 900, 7 / 900])


@pytest.mark.parametrize("size", [(352, 288), (176, 144), (640, 480)])
def test_default_camera_has_25_degree_horizontal_view(size):
    camera = Camera.for_size(*size)
    width, height = size
    # rays through the outer edges of the first and last pixel columns
    left = camera.normalised(np.array([-0.5, camera.Y0]))[0]
    right = camera.normalised(np.array([width - 0.5, camera.Y0]))[0]
    angle = math.degrees(math.atan(right) - math.atan(left))
    assert angle == pytest.approx(25.0, abs=1e-9)
    assert camera.fx == camera.fy
    centre = camera.X0, camera.Y0
    assert centre == ((width - 1) / 2, (height - 1) / 2)


def test_neutral_placement_faces_the_camera(model):
    placement = Placement.neutral()
    np.testing.assert_allclose(placement.rotation @ placement.rotation.T, np.eye(3))
    assert np.linalg.det(placement.rotation) == pytest.approx(1.0)
    fp = model.feature_positions()
    nose, pupil_l = placement.to_camera(np.stack([fp["9.3"], fp["3.5"]]))
    assert nose[2] < pupil_l[2]  # the nose tip is nearer the camera than the eyes
    assert 500 < nose[2] < 2000
    camera = Camera.for_size(352, 288)
    X, _ = camera.project(pupil_l)
    assert X > camera.X0  # the face's left eye appears on the image's right


# --- renderer ----------------------------------------------------------------------------


@pytest.fixture(scope="module")
def neutral_vertices(scene):
    return scene.vertices(scene.layout.zeros())


@pytest.fixture(scope="module")
def neutral_frame(renderer, neutral_vertices):
    return renderer.render(neutral_vertices)


def test_colour_is_antialiased_an_edge_moving_a_tenth_of_a_pixel_moves_a_fraction(
    gl_checked, renderer, neutral_vertices
):
    """A pixel on the silhouette changes with the part of it the head covers, not all at
    once: a tenth of a pixel of motion changes no pixel by a quarter of the contrast
    across the edges (it crosses about 2 of the 16 samples, 4 where edges meet), where an
    aliased render flips whole pixels."""
    camera = renderer.camera
    depth = float(np.median(neutral_vertices[:, 2]))
    shift = np.array([0.1 * depth / camera.fx, 0.0, 0.0])  # mm for 0.1 px across
    before = rgb_to_luma(renderer.render(neutral_vertices).colour)
    after = rgb_to_luma(renderer.render(neutral_vertices + shift).colour)
    change = np.abs(after - before)
    contrast = np.ptp(before)
    assert change.max() > 1.0  # the edges did move
    assert change.max() < 0.25 * contrast, (change.max(), contrast)


def test_render_output_shapes_and_background(gl_checked, renderer, neutral_frame):
    f = neutral_frame
    h, w = renderer.camera.height, renderer.camera.width
    assert f.colour.shape == (h, w, 3) and f.colour.dtype == np.float32
    assert f.depth.shape == (h, w) and f.triangle.shape == (h, w)
    assert f.barycentric.shape == (h, w, 3)
    sil = f.silhouette
    assert 0.1 < sil.mean() < 0.7  # a head and shoulders, not an empty or full frame
    assert np.all(f.triangle[~sil] == -1)
    assert np.all(f.depth[~sil] == 0.0)
    assert f.triangle.max() < len(renderer.triangles)
    assert np.all(f.depth[sil] > 0.0)
    assert f.colour.min() >= 0.0 and f.colour.max() <= 255.0
    background = np.array(renderer.background, np.float32) * 255.0
    # antialiased: pixels next to the silhouette blend the head in, the rest are background
    near = cv2.dilate(sil.astype(np.uint8), np.ones((3, 3), np.uint8)) > 0
    away = ~near
    # (within half a level: the colour is drawn 8 bits a sample)
    np.testing.assert_allclose(
        f.colour[away], np.broadcast_to(background, f.colour[away].shape), atol=0.5
    )
    blended = np.abs(f.colour[near & ~sil] - background).max(axis=1) > 1.0
    assert 0.2 < blended.mean() < 1.0  # the samples the head covers, not whole pixels
    # corner pixels of a head-and-shoulders framing are background at the top
    assert not sil[0, 0] and not sil[0, -1]


def test_barycentrics_rebuild_the_pixel_rays(gl_checked, renderer, neutral_frame, scene):
    """Each covered pixel's triangle and barycentrics give a 3D point (eq. 6) that projects
    back onto the pixel centre (eq. 2) and whose z is the depth image (eq. 9)."""
    f = neutral_frame
    vertices = scene.vertices(scene.layout.zeros())
    rows, cols = np.nonzero(f.silhouette)
    rng = np.random.default_rng(42)
    pick = rng.choice(len(rows), size=2000, replace=False)
    rows, cols = rows[pick], cols[pick]
    bary = f.barycentric[rows, cols].astype(np.float64)
    assert np.all(bary >= -1e-3) and np.all(bary <= 1 + 1e-3)
    np.testing.assert_allclose(bary.sum(axis=1), 1.0, atol=1e-5)
    corners = vertices[renderer.triangles[f.triangle[rows, cols]]]  # (n, 3, 3)
    points = np.einsum("nk,nkd->nd", bary, corners)
    pixels = scene.camera.project(points)
    error = np.abs(pixels - np.stack([cols, rows], axis=1))
    assert error.max() < 0.05, error.max()
    assert np.abs(points[:, 2] - f.depth[rows, cols]).max() < 0.01


def test_nose_tip_is_visible_at_its_projection(gl_checked, renderer, neutral_frame, scene):
    model = scene.model
    nose = scene.vertices(scene.layout.zeros())[model.feature_points["9.3"]]
    X, Y = scene.camera.project(nose)
    col, row = int(np.rint(X)), int(np.rint(Y))
    f = neutral_frame
    assert f.silhouette[row, col]
    assert model.rendered_object[f.triangle[row, col]] == model.object_names.index("skin")
    assert f.depth[row, col] == pytest.approx(nose[2], abs=1.0)
    # the nose tip is the nearest part of the face
    face = f.depth[row - 20 : row + 20, col - 20 : col + 20]
    assert face[face > 0].min() >= nose[2] - 1.0


def test_render_is_deterministic(gl_checked, renderer, neutral_vertices, neutral_frame):
    again = renderer.render(neutral_vertices)
    np.testing.assert_array_equal(again.colour, neutral_frame.colour)
    np.testing.assert_array_equal(again.depth, neutral_frame.depth)
    np.testing.assert_array_equal(again.triangle, neutral_frame.triangle)
    np.testing.assert_array_equal(again.barycentric, neutral_frame.barycentric)


def test_table1_frame_differs_from_neutral(gl_checked, renderer, scene, neutral_frame):
    values = table1(scene.layout)
    assert not values[0].any()
    first = renderer.render(scene.vertices(values[0]))
    np.testing.assert_array_equal(first.colour, neutral_frame.colour)
    second = renderer.render(scene.vertices(values[1]))
    changed = np.abs(second.colour - neutral_frame.colour).max(axis=2) > 10.0
    assert changed.mean() > 0.01
    assert np.any(second.triangle != neutral_frame.triangle)
    # the render after table1 is not left in a dirty state
    np.testing.assert_array_equal(
        renderer.render(scene.vertices(values[0])).colour, neutral_frame.colour
    )


@pytest.fixture(scope="module")
def face_box(neutral_frame):
    cascade = cv2.CascadeClassifier(cv2.data.haarcascades + "haarcascade_frontalface_default.xml")
    assert not cascade.empty()
    grey = cv2.cvtColor(neutral_frame.colour_uint8(), cv2.COLOR_RGB2GRAY)
    return cascade.detectMultiScale(grey, scaleFactor=1.1, minNeighbors=5)


def test_haar_cascade_finds_one_face_around_the_nose(gl_checked, face_box, scene):
    assert len(face_box) == 1
    x, y, w, h = face_box[0]
    nose = scene.vertices(scene.layout.zeros())[scene.model.feature_points["9.3"]]
    X, Y = scene.camera.project(nose)
    assert x <= X <= x + w and y <= Y <= y + h
    assert 60 <= w <= 250  # a head filling a good part of a CIF frame


def test_texture_has_gradients_all_over_the_face(gl_checked, neutral_frame, face_box, model):
    """No flat patches the analysis could not track (eq. 8 needs image gradients)."""
    luma = rgb_to_luma(neutral_frame.colour_uint8()).astype(np.float32)
    gx = cv2.Sobel(luma, cv2.CV_32F, 1, 0, ksize=3)
    gy = cv2.Sobel(luma, cv2.CV_32F, 0, 1, ksize=3)
    magnitude = np.hypot(gx, gy)
    f = neutral_frame
    skin = f.silhouette & (
        model.rendered_object[np.maximum(f.triangle, 0)] == model.object_names.index("skin")
    )
    (x, y, w, h) = face_box[0]
    box = np.zeros_like(skin)
    box[y : y + h, x : x + w] = True
    face = skin & box
    assert face.sum() > 5000
    assert (magnitude[face] > 0).mean() > 0.95
    assert (skin.sum() - face.sum()) > 0  # the face box does not cover all of the skin
    assert (magnitude[skin] > 0).mean() > 0.95


# --- missing GL --------------------------------------------------------------------------


@pytest.mark.parametrize(
    "reason", ["cannot open libEGL", "cannot open libEGL\nsecond line of detail"]
)
def test_missing_gl_is_a_one_line_render_error_with_the_debian_hint(monkeypatch, reason):
    import moderngl

    def no_egl(*args, **kwargs):
        raise Exception(reason)  # what glcontext raises

    monkeypatch.setattr(moderngl, "create_standalone_context", no_egl)
    # the undecorated function: the cached session context is left alone
    with pytest.raises(RenderError) as info:
        gl_context.__wrapped__()
    message = str(info.value)
    assert "libegl1" in message
    assert "\n" not in message
    assert "cannot open libEGL" in message


def test_failed_context_creation_leaves_the_shared_context(monkeypatch, gl):
    import moderngl

    def no_egl(*args, **kwargs):
        raise Exception("cannot open libEGL")

    monkeypatch.setattr(moderngl, "create_standalone_context", no_egl)
    with pytest.raises(RenderError):
        gl_context.__wrapped__()
    assert gl_context() is gl
    assert gl.error == "GL_NO_ERROR"


def test_colour_only_render_equals_the_full_render(gl_checked, model, scene, renderer):
    from fapcodec.synthesis import table1

    for params in table1(model.layout):
        vertices = scene.vertices(params)
        full = renderer.render(vertices).colour_uint8()
        assert np.array_equal(renderer.render_colour(vertices), full)


def test_a_region_drawn_alone_is_that_part_of_the_whole_picture(gl_checked, model, scene, renderer):
    from fapcodec.synthesis import table1

    before, after = table1(model.layout)
    whole = renderer.render_colour(scene.vertices(after))
    height, width = whole.shape[:2]
    for region in ((0, 0, width, height), (150, 95, 207, 131), (0, 250, 37, height)):
        x0, y0, x1, y1 = region
        part = renderer.render_colour_region(scene.vertices(after), region)
        assert np.array_equal(part, whole[y0:y1, x0:x1]), region
        # and nothing of the region's draw stays behind: the next picture is whole
        assert np.array_equal(renderer.render_colour(scene.vertices(after)), whole)
    frame = renderer.render(scene.vertices(before))
    assert np.array_equal(frame.colour_uint8(), renderer.render_colour(scene.vertices(before)))
    for outside in ((0, 0, width + 1, height), (10, 10, 10, 20)):
        with pytest.raises(ValueError):
            renderer.render_colour_region(scene.vertices(after), outside)


def _gl_objects(value) -> list:
    """The moderngl objects among ``value``'s attributes, in dicts and lists too, but for
    the shared context."""
    import moderngl

    found, todo = [], list(vars(value).values())
    while todo:
        item = todo.pop()
        if isinstance(item, dict):
            todo += item.values()
        elif isinstance(item, list | tuple):
            todo += item
        elif isinstance(item, moderngl.Framebuffer):
            found += [item, *item.color_attachments]
            found += [item.depth_attachment] if item.depth_attachment else []
        elif isinstance(item, moderngl.Context):
            continue
        elif type(item).__module__.startswith("moderngl") and hasattr(item, "mglo"):
            found.append(item)
    return found


def test_a_released_renderer_frees_every_gl_object(gl_checked, model, scene):
    from fapcodec.render.renderer import Renderer

    with Renderer(model, scene.camera) as renderer:
        renderer.render(scene.vertices(model.layout.zeros()))
        owned = _gl_objects(renderer)
        assert len(owned) >= 10 and all(type(o.mglo).__name__ != "InvalidObject" for o in owned)
    assert all(type(o.mglo).__name__ == "InvalidObject" for o in owned)
    with Renderer(model, scene.camera) as again:  # the context works on after a release
        again.render(scene.vertices(model.layout.zeros()))


# --- the person's photo: the mouth's interior and the lids ----------------------------------
# The synthetic head photographed: frame 0 is the generic head's own render, mapped onto it
# at the parameters of that frame, as a real video's intra picture is. Rendering the model
# itself at the same parameters is then the truth the photographed head should show.

DARK = 64  # luma: a quarter of the range; the cavity's albedo is about 0.1, the lips' 0.45


def _params(layout, **values):
    params = layout.zeros()
    for column, value in values.items():
        params[layout.index(column)] = value
    return params


def _photographed(model, scene, renderer, mapping, picture=None):
    """A renderer of the head photographed at ``mapping`` (``picture``: frame 0, default the
    model's own render there) and its photo."""
    from fapcodec.render.appearance import photo_from_frame
    from fapcodec.render.renderer import Renderer

    if picture is None:
        picture = renderer.render_colour(scene.vertices(mapping))
    photo = photo_from_frame(scene, mapping, picture)
    return Renderer(model, scene.camera, photo=photo, backdrop=picture), photo


def _object_pixels(model, frame, names, erode=True) -> np.ndarray:
    """Pixels showing the objects ``names``, eroded by a pixel (their edges blend), unless
    ``erode`` is false."""
    wanted = [k for k, name in enumerate(model.object_names) if name in names]
    shown = np.isin(model.rendered_object[np.maximum(frame.triangle, 0)], wanted)
    shown &= frame.triangle >= 0
    if not erode:
        return shown
    return cv2.erode(shown.astype(np.uint8), np.ones((3, 3), np.uint8)) > 0


def test_an_opening_mouth_shows_dark_interior_where_the_truth_has_it(
    gl_checked, model, scene, renderer
):
    """Frame 0 shows the mouth closed, so the photo at the cavity's projection is the
    lips: the opened mouth must show the model's dark cavity and its teeth there, not the
    lips' texture stretched over them."""
    from fapcodec.render.renderer import INTERIOR_BLUR_PIXELS

    neutral = model.layout.zeros()
    photographed, _ = _photographed(model, scene, renderer, neutral)
    with photographed:
        opened = scene.vertices(_params(model.layout, fap3=0.6))
        truth = renderer.render(opened)
        shown = photographed.render(opened)
    cavity = _object_pixels(model, truth, ("mouth_cavity",))
    dark = cavity & (rgb_to_luma(truth.colour) < DARK)
    assert dark.sum() > 200  # the mouth is open
    assert np.mean(rgb_to_luma(shown.colour)[dark] < DARK) > 0.95
    # the model's own colour, the person's being the model's, lit by the share of the
    # light the opening lets in: single- against multisampled texture filtering is all
    # else that differs
    light = MouthOpening(model).light(opened)
    assert 0.6 < light < 0.9
    assert np.abs(shown.colour[dark] - light * truth.colour[dark]).mean() < 4.0
    # the teeth, bands a pixel or two high, so not eroded: their bright pixels as bright as
    # in the truth times that light, smoothed as the interior is (the lips there would be
    # some 80 levels darker)
    teeth = _object_pixels(model, truth, ("teeth_upper", "teeth_lower"), erode=False)
    teeth &= rgb_to_luma(truth.colour) > 150
    assert teeth.sum() > 20
    lit_truth = rgb_to_luma(truth.colour)
    interior = _object_pixels(model, truth, INTERIOR_OBJECTS, erode=False)
    lit_truth[interior] = 16.0 + light * (lit_truth[interior] - 16.0)
    lit_truth = cv2.GaussianBlur(lit_truth, (0, 0), INTERIOR_BLUR_PIXELS)
    difference = np.abs(rgb_to_luma(shown.colour) - lit_truth)[teeth]
    assert np.median(difference) < 10.0


def test_the_interiors_own_colour_is_smoothed_and_nothing_else():
    """A stepped one-pixel black line drawn in the interior's own colour comes out soft
    (no pixel of it as dark as drawn, its neighbours darker than the teeth around it);
    the photo two pixels away is untouched, and the uncovered background (black in the
    drawn colour) darkens nothing."""
    from fapcodec.render.renderer import INTERIOR_ALPHA, _smoothed_interior

    colour = np.full((40, 60, 3), 200.0, np.float32)
    alpha = np.ones((40, 60), np.float32)
    alpha[:, :5] = 0.0  # uncovered
    colour[:, :5] = 0.0
    alpha[10:30, 5:40] = INTERIOR_ALPHA["own"]
    line = np.zeros((40, 60), bool)
    for x in range(5, 40):
        line[15 + x // 8, x] = True  # stepped, as a single-sampled edge
    colour[line] = 0.0
    smoothed = _smoothed_interior(colour, alpha)
    assert smoothed[line].min() > 40.0
    assert np.all(smoothed[14:26, 10:35][~line[14:26, 10:35]].min() < 200.0)
    assert np.array_equal(smoothed[:, 42:], colour[:, 42:])  # two pixels beyond
    assert np.array_equal(smoothed[:8], colour[:8])
    assert np.allclose(smoothed[20:28, 5:7], 200.0, atol=1.0)  # beside the uncovered
    assert np.array_equal(_smoothed_interior(colour, np.ones_like(alpha)), colour)
    # painted by a mouth picture: its inside as painted, its outline against the lips soft
    painted = np.ones_like(alpha)
    painted[10:30, 10:40] = INTERIOR_ALPHA["painted"]
    lips = np.full_like(colour, 60.0)
    lips[10:30, 10:40] = 220.0
    smoothed = _smoothed_interior(lips, painted)
    assert np.array_equal(smoothed[12:28, 12:38], lips[12:28, 12:38])
    assert 60.0 < smoothed[20, 10, 0] < 220.0 and 60.0 < smoothed[20, 9, 0] < 220.0
    assert np.array_equal(smoothed[:8], lips[:8])


def test_a_slit_between_the_lips_shows_the_teeth_in_shadow(gl_checked, model, scene, renderer):
    """Lips parted by a slit let little light in: the teeth the truth (the model's own
    colour, lit as if bare) shows bright there are dark, a line like closed lips', not a
    white one."""
    # frame 0 with the lips pressed together: it shows none of the interior
    pressed = _params(model.layout, fap4=0.2, fap5=0.2)
    photographed, photo = _photographed(model, scene, renderer, pressed)
    assert not photo.seen_interior.any()
    with photographed:
        slit = scene.vertices(_params(model.layout, fap3=0.1))
        truth = renderer.render(slit)
        shown = photographed.render(slit)
    teeth = _object_pixels(model, truth, ("teeth_upper", "teeth_lower"), erode=False)
    teeth &= rgb_to_luma(truth.colour) > 150
    assert teeth.sum() > 10
    assert np.mean(rgb_to_luma(shown.colour)[teeth] < DARK) > 0.9


def test_the_opening_lets_in_its_form_factor():
    """The light through a rectangular opening is the form factor from a point facing it
    on its axis: checked against the integral of cos^2 / (pi r^2) over the rectangle, and
    its limits (closed: none; much wider and taller than deep: all)."""
    for a, b, d in [(1.0, 1.0, 1.0), (24.6, 0.85, 10.2), (24.6, 12.5, 10.2), (3.0, 0.5, 2.0)]:
        n = 800
        x = (np.arange(n) + 0.5) / n * 2 * a - a
        y = (np.arange(n) + 0.5) / n * 2 * b - b
        r2 = x[:, None] ** 2 + y[None, :] ** 2 + d**2
        integral = (d**2 / (np.pi * r2**2)).sum() * (2 * a / n) * (2 * b / n)
        assert opening_light(a, b, d) == pytest.approx(integral, rel=1e-3)
    assert opening_light(1.0, 1.0, 1.0) == pytest.approx(0.5541, abs=1e-4)
    assert opening_light(20.0, 0.0, 10.0) == 0.0
    assert opening_light(20.0, -1.0, 10.0) == 0.0
    assert opening_light(1e6, 1e6, 1.0) == pytest.approx(1.0, abs=1e-6)


def test_the_interior_frame_0_showed_keeps_the_photo(gl_checked, model, scene, renderer):
    """A frame 0 with the mouth open shows the person's own teeth and cavity: there the
    photo is the better colour, and rendering at frame 0's parameters reproduces it, here
    a person who looks nothing like the model (the negative of its render)."""
    opened = _params(model.layout, fap3=0.6)
    picture = 255 - renderer.render_colour(scene.vertices(opened))
    photographed, photo = _photographed(model, scene, renderer, opened, picture)
    with photographed:
        again = photographed.render(scene.vertices(opened))
    interior = _object_pixels(model, again, ("teeth_upper", "teeth_lower", "mouth_cavity"))
    assert interior.sum() > 200 and photo.seen_interior[interior].all()
    assert np.abs(again.colour[interior] - picture[interior]).mean() < 2.0


def test_the_unseen_interior_takes_the_persons_light(gl_checked, model, scene, renderer):
    """A person lit half as brightly as the model (frame 0 at half its colour): the opened
    mouth's teeth and cavity, which frame 0 did not show, are half as bright too."""
    neutral = model.layout.zeros()
    picture = (renderer.render_colour(scene.vertices(neutral)) // 2).astype(np.uint8)
    photographed, photo = _photographed(model, scene, renderer, neutral, picture)
    assert photo.interior_gain == pytest.approx(0.5, abs=0.01)
    with photographed:
        opened = scene.vertices(_params(model.layout, fap3=0.6))
        truth = renderer.render(opened)
        shown = photographed.render(opened)
    interior = _object_pixels(model, truth, ("teeth_upper", "teeth_lower", "mouth_cavity"))
    assert interior.sum() > 200
    light = MouthOpening(model).light(opened)
    assert np.abs(shown.colour[interior] - 0.5 * light * truth.colour[interior]).mean() < 6.0


def test_closing_lids_show_lid_skin(gl_checked, model, scene, renderer):
    """Where frame 0 showed the eyeballs, closed lids show the lids' skin, as the model
    itself does, not the eyes the photo has there."""
    neutral = model.layout.zeros()
    photographed, _ = _photographed(model, scene, renderer, neutral)
    closed = scene.vertices(_params(model.layout, fap19=1.0, fap20=1.0, fap21=1.0, fap22=1.0))
    with photographed:
        shown = photographed.render(closed)
    eyes = _object_pixels(
        model, renderer.render(scene.vertices(neutral)), ("eyeball_l", "eyeball_r")
    )
    truth = renderer.render(closed)
    assert eyes.sum() > 100 and np.all(_object_pixels(model, truth, ("skin",))[eyes])
    open_eyes = rgb_to_luma(renderer.render(scene.vertices(neutral)).colour)[eyes]
    shown_luma, truth_luma = rgb_to_luma(shown.colour)[eyes], rgb_to_luma(truth.colour)[eyes]
    # the lids differ from the eyes by several times what they differ from the truth
    assert np.abs(shown_luma - truth_luma).mean() < 8.0 < np.abs(shown_luma - open_eyes).mean()


def test_beyond_frame_0s_edge_the_photo_is_mirrored(gl_checked, model, scene, renderer):
    """Frame 0 with the head's crown beyond the picture's top; the head then lower: the
    crown shows the picture mirrored about its top row (as the surround does), not the
    top row repeated. The picture brightens row by row, so the two differ."""
    raised = _params(model.layout, ty=60.0)
    height, width = scene.camera.height, scene.camera.width
    rows = np.arange(height, dtype=np.float64)[:, None, None]
    picture = np.broadcast_to(40.0 + 0.5 * rows, (height, width, 3)).astype(np.uint8)
    photographed, photo = _photographed(model, scene, renderer, raised, picture)
    with photographed:
        lowered = photographed.render(scene.vertices(model.layout.zeros()))
    on_head = lowered.triangle >= 0
    corners = model.basis.triangles[lowered.triangle[on_head]]
    uv = np.einsum("nc,ncd->nd", lowered.barycentric[on_head], photo.vertex_uv[corners])
    row = uv[:, 1] * height - 0.5  # frame 0's row the point was at
    beyond = row < -4.0  # well beyond the top: the two rules differ by more than 2 levels
    assert beyond.sum() > 100
    shown = lowered.colour[on_head][beyond, 1]
    mirrored = 40.0 + 0.5 * np.abs(row[beyond])
    assert np.abs(shown - mirrored).mean() < 1.5
    assert np.abs(shown - 40.0).mean() > 3.0  # the top row repeated


def test_the_photos_colour_and_geometry_drawn_together_are_those_drawn_apart(
    gl_checked, model, scene, renderer
):
    """Over a backdrop, one draw gives the colour and the geometry: the same pixels as the
    colour pass and the geometry pass each drawn alone, an opening mouth's interior too,
    and a released renderer frees the draw's objects as well."""
    mapping = _params(model.layout, fap3=0.3)
    photographed, photo = _photographed(model, scene, renderer, mapping)
    height, width = photo.image.shape[:2]
    painted = np.random.default_rng(2).integers(0, 256, (len(INTERIOR_OBJECTS) * height, width, 4))
    painted[..., 3] = 255
    opened = _params(model.layout, fap3=0.5, ty=4.0, fap49=0.05)
    shown = {}
    with photographed:
        assert photographed._drawn_together
        # then with a picture of the open mouth shown, which both programs take
        for atlas in (None, painted.astype(np.uint8)):
            if atlas is not None:
                photographed.show_mouth(atlas)
            for params in (mapping, opened):
                vertices = scene.vertices(params)
                together = photographed.render(vertices)
                geometry = photographed.render(vertices, colour=False)
                photographed._follow_vertices(vertices)
                photographed._upload(vertices)
                assert np.array_equal(together.colour, photographed._read_colour())
                for name in ("depth", "triangle", "barycentric"):
                    assert np.array_equal(getattr(together, name), getattr(geometry, name))
            shown[atlas is not None] = together.colour
        owned = _gl_objects(photographed)
    assert not np.array_equal(shown[False], shown[True])  # the picture shows in the mouth
    assert all(type(o.mglo).__name__ == "InvalidObject" for o in owned)


# --- the quantiser's sensitivities, each probe drawn where it changes the picture -----------


def test_a_probe_changes_the_picture_only_within_its_region(gl_checked, model):
    """The sensitivity draws each probe in the box its moved triangles cover: the whole
    pictures before and after differ nowhere outside it, for the head's yaw, the jaw, a lid
    and a lip, with the head in the picture and with it half out (the box clipped at the
    picture's edge)."""
    from fapcodec.pipeline.sensitivity import _changed_region
    from fapcodec.render.renderer import Renderer

    scene = Scene(model, Camera.for_size(176, 144))
    layout, triangles = model.layout, model.basis.triangles
    for shifted in (0.0, 200.0):  # mm sideways: the head's centre near the picture's edge
        pose = layout.zeros()
        pose[layout.index("tx")] = shifted
        with Renderer(model, scene.camera) as renderer:
            before = scene.vertices(pose)
            base = renderer.render_colour(before).astype(int)
            background = tuple(base[0, base.shape[1] // 2])  # above the head
            if shifted:
                edges = base[:, [0, -1]]
                assert (edges != background).any(axis=2).any(), "the head is not cut"
            for column, step in (("fap49", 0.01), ("fap3", 0.05), ("fap19", 0.1), ("fap52", 0.1)):
                probe = pose.copy()
                probe[layout.index(column)] += step
                after = scene.vertices(probe)
                region = _changed_region(scene.camera, triangles, before, after)
                changed = renderer.render_colour(after).astype(int) != base
                # the shifted head's lid or lip may be out of the picture: no change there
                assert changed.any() or (shifted and column != "fap49"), column
                if region is None:
                    assert not changed.any(), column
                    continue
                x0, y0, x1, y1 = region
                changed[y0:y1, x0:x1] = False
                assert not changed.any(), (column, shifted, region)
                if column != "fap49":  # the yaw moves the head; the others a part of it
                    assert (x1 - x0) * (y1 - y0) < 0.25 * base.shape[0] * base.shape[1]
                if shifted and column == "fap49":
                    # clipped at the picture's edge
                    assert x0 == 0 or x1 == base.shape[1], region
    nothing = _changed_region(scene.camera, triangles, before, before)
    assert nothing is None


def test_the_sensitivities_are_those_of_whole_pictures_to_the_bit(gl_checked, model, monkeypatch):
    """Drawn in their regions, the probes give the sensitivities that whole renders give."""
    from fapcodec.pipeline import sensitivity
    from fapcodec.render.renderer import Renderer

    scene = Scene(model, Camera.for_size(176, 144))
    layout = model.layout
    values = np.zeros((3, len(layout)))
    values[:, layout.fap_index(3)] = [0.0, 0.2, 0.1]
    values[:, layout.index("ty")] = [0.0, 3.0, -2.0]
    wanted = np.zeros(len(layout), bool)
    for column in ("ty", "fap3", "fap19", "fap49", "fap52"):
        wanted[layout.index(column)] = True
    regions = sensitivity.image_sensitivity(scene, values, wanted=wanted)

    def whole_then_cut(self, vertices, region):
        x0, y0, x1, y1 = region
        return self.render_colour(vertices)[y0:y1, x0:x1]

    monkeypatch.setattr(Renderer, "render_colour_region", whole_then_cut)
    whole = sensitivity.image_sensitivity(scene, values, wanted=wanted)
    assert np.all(regions[wanted] > 0) and np.array_equal(regions, whole)
