"""The decoded picture around the face (issue 20): frame 0 moves with the head, the far
background stays, no second face, a blended seam, the same picture in the encoder's
analysis and in the decoder of a stream at the default reach; how far out frame 0
follows (the SURR chunk, version 1.6) and the encoder's measure of it."""

from __future__ import annotations

import struct

import cv2
import numpy as np
import pytest
from stream_helpers import header, join, split

from fapcodec.camera import Camera
from fapcodec.coding import read_stream, write_stream
from fapcodec.coding.container import SURROUND_MINOR_VERSION
from fapcodec.coding.intra import IntraPicture
from fapcodec.coding.statistics import stream_statistics
from fapcodec.coding.stream import with_surround_reach
from fapcodec.coding.surround_chunk import pack_reach, unpack_reach
from fapcodec.errors import BitstreamError
from fapcodec.model.shape import Shape
from fapcodec.render.surround import (
    DEFAULT_REACH,
    SEAM_BLEND_PIXELS,
    Reach,
    Surround,
    rigid_vertices,
    seam_weight,
)
from fapcodec.scene import Scene

CIF = (352, 288)


def textured(height: int, width: int, seed: int = 0) -> np.ndarray:
    """A smooth random texture: phase correlation finds its shifts to a fraction of a pixel."""
    noise = np.random.default_rng(seed).uniform(0, 255, (height // 4, width // 4, 3))
    return cv2.resize(noise.astype(np.float32), (width, height), interpolation=cv2.INTER_CUBIC)


def shifted(picture: np.ndarray, motion: np.ndarray) -> np.ndarray:
    """``picture`` moved by ``motion`` (x, y) pixels."""
    height, width = picture.shape[:2]
    translation = np.array([[1.0, 0.0, motion[0]], [0.0, 1.0, motion[1]]])
    return cv2.warpAffine(picture.astype(np.float32), translation, (width, height))


# --- the warp on its own (no GL) -------------------------------------------------------------


@pytest.fixture(scope="module")
def head_ball():
    """Anchors: points on a ball of 90 mm radius 1 m in front of the CIF camera, on its
    axis, and the camera."""
    rng = np.random.default_rng(1)
    directions = rng.normal(size=(4000, 3))
    ball = 90.0 * directions / np.linalg.norm(directions, axis=1, keepdims=True)
    ball -= ball.mean(axis=0)  # centred exactly: turning it in place keeps its centroid
    return ball + np.array([0.0, 0.0, 1000.0]), Camera.for_size(*CIF)


def surround_of(backdrop, ball, camera, reach=DEFAULT_REACH):
    return Surround(backdrop, camera, np.arange(len(ball)), ball, camera.project(ball), reach)


def test_the_surround_moves_with_the_head_and_the_far_background_stays(head_ball):
    ball, camera = head_ball
    backdrop = textured(288, 352)
    surround = surround_of(backdrop, ball, camera)
    np.testing.assert_array_equal(surround.picture(ball), backdrop)
    # moved 6 pixels right and 3 up (x_camera to the picture's left, y up)
    moved = surround.picture(
        ball + np.array([-6.0 * 1000.0 / camera.fx, 3.0 * 1000.0 / camera.fy, 0])
    )
    # the head and what is next to it (hair: a third of the head's radius out) follow fully
    np.testing.assert_allclose(moved[121:161, 162:202], backdrop[124:164, 156:196], atol=1.0)
    # three head radii away nothing moves
    for corner in (np.s_[:20, :20], np.s_[:20, -20:], np.s_[-20:, :20], np.s_[-20:, -20:]):
        np.testing.assert_array_equal(moved[corner], backdrop[corner])
    # in between, the following falls off smoothly: no pixel is torn from its neighbours
    assert np.abs(np.diff(moved, axis=1)).max() <= np.abs(np.diff(backdrop, axis=1)).max() * 1.5


def test_a_head_turning_in_place_leaves_its_outline_and_hair_where_they_are(head_ball):
    """A turn slides the face across the head; the outline, and the hair beside it, stay."""
    ball, camera = head_ball
    backdrop = textured(288, 352)
    surround = surround_of(backdrop, ball, camera)
    angle = np.radians(15.0)
    turn = np.array(
        [[np.cos(angle), 0, np.sin(angle)], [0, 1, 0], [-np.sin(angle), 0, np.cos(angle)]]
    )
    centre = np.array([0.0, 0.0, 1000.0])
    turned = (ball - centre) @ turn.T + centre
    assert np.abs(camera.project(turned) - camera.project(ball)).max() > 10  # the face slides
    # the outline's motion: a few tenths of a pixel across the head and its hair (the
    # perspective's slant of the turned points reads as a tenth of a degree of roll)
    near = np.array([[x, y, 1] for x in (76, 276) for y in (40, 240)])
    assert np.abs(near @ (surround.motion(turned) - np.eye(2, 3)).T).max() < 0.5
    # a roll turns it, about the projected centre
    roll = np.array(
        [[np.cos(angle), -np.sin(angle), 0], [np.sin(angle), np.cos(angle), 0], [0, 0, 1]]
    )
    rolled = surround.motion((ball - centre) @ roll.T + centre)
    assert np.degrees(abs(np.arctan2(rolled[1, 0], rolled[0, 0]))) == pytest.approx(15.0, abs=0.1)


def test_a_short_reach_leaves_no_second_face_where_the_head_was(head_ball):
    """Frame 0's head (red 255 within its ellipse, the room red 100) moved by its radius to
    the right under a reach that falls off right outside it: with ``clears_frame0_head``
    (every reach a stream carries) no pixel the head left shows it unmoved; without, the
    pixels whose source lies beyond the falloff do."""
    ball, camera = head_ball
    room = np.full((288, 352, 3), 100.0, np.float32)
    projected = camera.project(ball)
    centre, radius = projected.mean(axis=0), 2.0 * projected.std(axis=0).mean()
    rows, columns = np.mgrid[0:288, 0:352]
    head = np.hypot(columns - centre[0], rows - centre[1]) < radius
    room[head, 0] = 255.0
    moved = ball + np.array([-radius * 1000.0 / camera.fx, 0, 0])
    now = np.hypot(columns - centre[0] - radius, rows - centre[1]) < radius + 1.0
    left = head & ~now  # where the head was and is no more
    assert left.sum() > 1000
    for clears, below in ((True, 0.0), (True, 2.0), (False, 0.0)):
        short = Reach(1.0, 0.5, below, clears_frame0_head=clears)
        shown = surround_of(room, ball, camera, short).picture(moved)
        ghost = (shown[left, 0] > 200).mean()
        if clears:  # shortened below the head or not: frame 0's face follows fully, but
            # for its edge's pixels, where the field is interpolated from every 8th
            assert ghost < 0.005
        else:
            assert ghost > 0.2
    # the far room stays either way
    shown = surround_of(room, ball, camera, Reach(1.0, 0.5, clears_frame0_head=True)).picture(moved)
    np.testing.assert_array_equal(shown[:20, :20], room[:20, :20])


def test_the_reach_sets_how_far_out_frame_0_follows(head_ball):
    """A point 1.8 head radii out follows fully at a reach of 2 and stays at a reach of 1
    falling off over half a radius, and below the head at the reach of 2 shortened there."""
    ball, camera = head_ball
    backdrop = textured(288, 352)
    moved = ball + np.array([-6.0 * 1000.0 / camera.fx, 0, 0])
    projected = camera.project(ball)
    centre, spread = projected.mean(axis=0), 2.0 * projected.std(axis=0)
    x, y = np.rint(centre + np.array([1.8 * spread[0], 0])).astype(int)
    far = surround_of(backdrop, ball, camera, Reach(2.0, 1.0, clears_frame0_head=True)).picture(
        moved
    )
    near = surround_of(backdrop, ball, camera, Reach(1.0, 0.5, clears_frame0_head=True)).picture(
        moved
    )
    np.testing.assert_allclose(
        far[y - 3 : y + 3, x - 3 : x + 3], backdrop[y - 3 : y + 3, x - 9 : x - 3], atol=3.0
    )
    np.testing.assert_array_equal(
        near[y - 3 : y + 3, x - 3 : x + 3], backdrop[y - 3 : y + 3, x - 3 : x + 3]
    )
    # straight below the head, 1.4 radii out: followed fully out to 1.6, but not with the
    # reach shortened three times there
    x, y = np.rint(centre + np.array([0, 1.4 * spread[1]])).astype(int)
    patch, left_of = np.s_[y - 3 : y + 3, x - 3 : x + 3], np.s_[y - 3 : y + 3, x - 9 : x - 3]
    shortened = Reach(1.6, 0.5, below=2.0, clears_frame0_head=True)
    below = surround_of(backdrop, ball, camera, shortened).picture(moved)
    np.testing.assert_array_equal(below[patch], backdrop[patch])
    beside = surround_of(backdrop, ball, camera, Reach(1.6, 0.5, clears_frame0_head=True)).picture(
        moved
    )
    np.testing.assert_allclose(beside[patch], backdrop[left_of], atol=3.0)


def test_the_seam_blends_only_pixels_the_analysis_does_not_trust():
    covered = np.zeros((60, 80), bool)
    covered[10:50, 20:60] = True
    weight = seam_weight(covered)
    assert (weight[~covered] == 0).all()
    assert 0 < weight[30, 20] < weight[30, 21] < 1
    inner = covered.copy()
    reach = int(SEAM_BLEND_PIXELS)
    inner[:, :] = False
    inner[10 + reach : 50 - reach, 20 + reach : 60 - reach] = True
    assert (weight[inner] == 1).all()
    # the analysis' core (fapcodec.analysis.system.EDGE_MARGIN) is never blended
    from fapcodec.analysis.system import EDGE_MARGIN

    core = cv2.erode(covered.astype(np.uint8), np.ones((2 * EDGE_MARGIN + 1,) * 2, np.uint8)) > 0
    assert (weight[core] == 1).all()


# --- on the head model (GL) -------------------------------------------------------------------


@pytest.fixture(scope="module")
def person(gl, model):
    """Frame 0 of a 'person': the generic head, tinted red, in front of a textured room,
    mapped onto the model at the neutral parameters."""
    from fapcodec.render.appearance import photographed_scene
    from fapcodec.render.renderer import Renderer

    camera = Camera.for_size(*CIF)
    neutral = model.layout.zeros()
    plain = Renderer(model, camera)
    head = plain.render(Scene(model, camera).vertices(neutral))
    picture = textured(288, 352) * np.float32(0.5)  # the room: red at most 128
    picture[head.silhouette] = head.colour[head.silhouette]
    picture[head.silhouette, 0] = 255.0  # the person's face: red 255
    plain.release()
    picture = np.rint(picture).astype(np.uint8)
    scene, photo = photographed_scene(model, camera, Shape(), neutral, picture)
    skin = np.nonzero(model.rendered_object == model.object_names.index("skin"))[0]
    return scene, photo, picture, np.isin(head.triangle, skin)


def moved_head(model, tx: float):
    params = model.layout.zeros()
    params[model.layout.index("tx")] = tx
    return params


def test_no_second_face_where_the_head_was(model, person):
    from fapcodec.render.renderer import Renderer

    scene, photo, picture, skin_at_0 = person
    with Renderer(model, scene.camera, photo=photo, backdrop=picture) as renderer:
        shown = renderer.render(scene.vertices(moved_head(model, 15.0)))
    left = skin_at_0 & ~shown.silhouette
    assert left.sum() > 300  # the head moved well off where it was
    # frame 0's face (red 255) shows nowhere outside today's head, give or take the seam
    outside = ~cv2.dilate(shown.silhouette.astype(np.uint8), np.ones((5, 5), np.uint8)).astype(bool)
    assert (shown.colour[outside & left, 0] > 200).mean() < 0.02


def test_hair_follows_the_head_and_the_corners_stay(model, person):
    from fapcodec.render.renderer import Renderer

    scene, photo, picture, _ = person
    params = moved_head(model, 10.0)
    anchors = rigid_vertices(scene.model)
    head_motion = np.mean(
        scene.camera.project(scene.vertices(params)[anchors])
        - scene.camera.project(scene.vertices(model.layout.zeros())[anchors]),
        axis=0,
    )
    assert np.abs(head_motion[0]) > 5
    with Renderer(model, scene.camera, photo=photo, backdrop=picture) as renderer:
        shown = renderer.render(scene.vertices(params)).colour
    # beside the temples, left of where the head was (it moves right): the hair's place
    at_0 = scene_silhouette(model, scene, model.layout.zeros())
    temple_rows = slice(60, 110)
    left_edge = np.nonzero(at_0[temple_rows].any(axis=0))[0].min()
    beside = np.s_[temple_rows, left_edge - 18 : left_edge - 2]
    # the temples' surround is frame 0 moved as the head moved, not frame 0 where it was
    moved = shifted(picture, head_motion)
    assert np.abs(shown[beside] - moved[beside]).mean() < 3.0
    assert np.abs(shown[beside] - picture[beside]).mean() > 20.0
    # the room's top corners (the model's shoulders reach the bottom ones)
    for corner in (np.s_[:20, :20], np.s_[:20, -20:]):
        np.testing.assert_array_equal(shown[corner], picture[corner])


def scene_silhouette(model, scene, params):
    from fapcodec.render.renderer import Renderer

    with Renderer(model, scene.camera) as renderer:
        return renderer.render(scene.vertices(params)).silhouette


def test_the_analysis_sees_what_the_decoder_shows(model, person):
    from fapcodec.analysis.synthetic import SyntheticFrames
    from fapcodec.analysis.timing import StageTimer
    from fapcodec.pipeline.decoder import DecodedScene

    scene, photo, picture, _ = person
    params = moved_head(model, 12.0)
    params[model.layout.index("fap3")] = 0.3
    vertices = scene.vertices(params)
    analysis = SyntheticFrames(scene, 3, photo, picture, False, StageTimer())
    with DecodedScene(scene, photo, picture).renderer() as decoder:
        shown = decoder.render(vertices).colour_uint8()
    frame, _ = analysis.level(0, params, vertices)
    np.testing.assert_array_equal(frame.colour_uint8(), shown)
    # a stream with its own reach: the same inside the silhouette, off the seam, where the
    # analysis' rows lie; another picture around it
    reach = Reach(1.0, 0.5, 1.0, clears_frame0_head=True)
    with DecodedScene(scene, photo, picture, surround_reach=reach).renderer() as decoder:
        at_reach = decoder.render(vertices)
    core = seam_weight(at_reach.silhouette) == 1.0
    assert core.sum() > 5000
    np.testing.assert_array_equal(frame.colour_uint8()[core], at_reach.colour_uint8()[core])
    assert (
        frame.colour_uint8()[~at_reach.silhouette] != at_reach.colour_uint8()[~at_reach.silhouette]
    ).any()
    for renderer in analysis.renderers:
        renderer.release()


# --- the SURR chunk (no GL) ------------------------------------------------------------------


def _stream_with_reach(model, surround_reach, frames: int = 4, **kw):
    intra = IntraPicture.create((0.0,) * 6, (), model.layout.zeros(), model.layout, b"picture")
    coded = header((), frames, size=CIF, model=model)
    micro = np.zeros((frames, 0), np.int64)
    return write_stream(coded, micro, intra, surround_reach=surround_reach, **kw)


def test_the_reach_travels_in_version_1_6_streams_and_damage_is_concealed(model):
    data = _stream_with_reach(model, (1150, 750, 500)).data
    decoded = read_stream(data)
    assert decoded.statistics.minor_version == SURROUND_MINOR_VERSION
    assert decoded.surround_reach == (1150, 750, 500) and not decoded.surround_damaged
    # a reader of 1.5 does not know the critical chunk: it would show another picture
    older = data[:9] + bytes([5]) + data[10:]
    with pytest.raises(BitstreamError, match="unsupported critical chunk 'SURR'"):
        read_stream(older)
    # a damaged chunk: the default reach, the parameters untouched
    at = data.index(b"SURR") + 5
    damaged = read_stream(data[:at] + bytes([data[at] ^ 1]) + data[at + 1 :])
    assert damaged.surround_reach is None and damaged.surround_damaged
    assert np.array_equal(damaged.micro, decoded.micro) and not damaged.damage
    # without a reach a stream keeps its version
    assert read_stream(_stream_with_reach(model, None).data).statistics.minor_version == 1


def test_a_reach_added_to_a_written_stream_keeps_its_other_chunks(model):
    """The encoder adds the reach it measured to the stream it wrote: the packets, the
    preset, the mouth pictures and the statistics (but the file's size) stay."""
    from fapcodec.coding.mouth import MouthPicture
    from fapcodec.coding.stream import EncodedStream

    mapping = model.layout.zeros()
    mouth = MouthPicture.create(2, mapping, model.layout, (170, 190, 24, 12), b"mouth")
    written = _stream_with_reach(model, None, frames=6, preset="medium", mouths=[mouth])
    added = with_surround_reach(written, (1000, 500, 1000))
    again = read_stream(added.data)
    assert again.surround_reach == added.surround_reach == (1000, 500, 1000)
    assert np.array_equal(again.micro, written.micro)
    assert again.preset == "medium" and again.mouths == (mouth,)
    kept = [c for c in split(written.data)]
    assert [c for c in split(added.data) if c[0] != b"SURR"] == kept
    before, after = stream_statistics(written), stream_statistics(added)
    changed = {"version", "bytes", "total_kbit_per_s", "header_bytes", "surround_reach"}
    assert {k for k in before if before[k] != after[k]} == changed
    assert after == stream_statistics(again)
    assert after["bytes"] == len(written.data) + 12 + 6  # the chunk and its framing
    # a stream with chunks this encoder does not write is not rewritten
    foreign = EncodedStream(
        again.header, again.micro, again.statistics, again.intra, data=added.data[:-4]
    )
    with pytest.raises(BitstreamError):
        with_surround_reach(foreign, (1000, 500, 0))


@pytest.mark.parametrize(
    "data, message",
    [
        (b"\x03\xe8\x01\xf4", "4 bytes, not 6"),
        (pack_reach((1000, 500, 0)) + b"\x00", "7 bytes, not 6"),
        (struct.pack(">HHH", 999, 500, 0), "followed radius 999"),
        (struct.pack(">HHH", 3001, 500, 0), "followed radius 3001"),
        (struct.pack(">HHH", 1000, 499, 0), "falloff 499"),
        (struct.pack(">HHH", 1000, 3001, 0), "falloff 3001"),
        (struct.pack(">HHH", 1000, 500, 2001), "shortening below 2001"),
    ],
)
def test_the_reader_refuses_bad_surround_chunks(data, message):
    with pytest.raises(BitstreamError, match=message):
        unpack_reach(data)


def test_the_writer_refuses_a_reach_it_cannot_carry(model):
    with pytest.raises(ValueError, match="falloff 250"):
        pack_reach((1000, 250, 0))
    with pytest.raises(ValueError, match="intra picture"):
        micro = np.zeros((4, 0), np.int64)
        write_stream(header((), 4, model=model), micro, surround_reach=(1000, 500, 0))


def test_a_surround_chunk_needs_the_person_and_comes_once(model):
    chunks = split(_stream_with_reach(model, (1000, 500, 0)).data)
    surround = [c for c in chunks if c[0] == b"SURR"]
    assert len(surround) == 1
    at = chunks.index(surround[0])
    version = (1, SURROUND_MINOR_VERSION)
    with pytest.raises(BitstreamError, match="must follow the one 'INTR' chunk, once"):
        read_stream(join([*chunks[: at + 1], surround[0], *chunks[at + 1 :]], version))
    without_intra = [c for c in chunks if c[0] != b"INTR"]
    with pytest.raises(BitstreamError, match="must follow the one 'INTR' chunk, once"):
        read_stream(join(without_intra, version))


# --- the encoder's measure of the reach (GL) ---------------------------------------------------


def test_the_reach_the_encoder_measures_is_the_one_that_made_the_clip(model, person):
    """Frames shown at one reach, shortened below the head, the head moving right and down
    and back: of the candidates, the encoder's measure finds that one, and its pictures
    are the decoder's."""
    from fapcodec.pipeline.decoder import DecodedScene
    from fapcodec.pipeline.surround_reach import CANDIDATES, measured_frames, reach_mse
    from fapcodec.render.renderer import Renderer
    from fapcodec.video.colour import rgb_to_luma

    scene, photo, picture, _ = person
    values = np.stack([moved_head(model, tx) for tx in (0.0, 6.0, 12.0, 18.0, 12.0, 6.0, 3.0)])
    values[:, model.layout.index("ty")] = -0.5 * values[:, model.layout.index("tx")]
    truth = Reach(1.6, 0.75, below=1.0, clears_frame0_head=True)
    assert truth in CANDIDATES and truth != DEFAULT_REACH
    with Renderer(
        model, scene.camera, photo=photo, backdrop=picture, surround_reach=truth
    ) as renderer:
        frames = [rgb_to_luma(renderer.render_colour(scene.vertices(v))) for v in values]
    shown = DecodedScene(scene, photo, picture)
    light = np.tile([1.0, 0.0], (len(values), 1))
    measured = measured_frames(shown, values, light, frames)
    assert len(measured) == 3  # frames 1, 3 and 5
    # the measure's picture is the decoder's, but for the decoder's rounding to 8 bits
    assert reach_mse(shown, measured, [truth])[0] < 0.25
    errors = reach_mse(shown, measured, CANDIDATES)
    assert CANDIDATES[int(np.argmin(errors))] == truth
    assert errors.max() > 10 * errors.min()  # the other reaches show another picture
    # within the face's region alone too
    region = np.zeros(frames[0].shape, bool)
    region[60:220, 100:260] = True
    assert CANDIDATES[int(np.argmin(reach_mse(shown, measured, CANDIDATES, region)))] == truth


def test_the_measure_takes_at_most_its_frames_spread_over_the_clip():
    from fapcodec.pipeline.surround_reach import MEASURED_FRAMES, measured_frame_numbers

    assert measured_frame_numbers(1).tolist() == []
    assert measured_frame_numbers(2).tolist() == [1]
    assert measured_frame_numbers(8).tolist() == [1, 3, 5, 7]
    long = measured_frame_numbers(10_000)
    assert len(long) == MEASURED_FRAMES and long[0] == 1 and long[-1] == 9999
    assert np.all(np.diff(long) > 0) and np.all(long % 2 == 1)


def test_the_decoder_shows_a_stream_at_its_reach(gl, model):
    """person-surround.fapc carries one, which its decoded scene shows; a stream of
    version 1.5 shows the default."""
    from pathlib import Path

    from fapcodec.pipeline.decoder import decoded_reach, decoded_scene

    streams = Path(__file__).resolve().parents[2] / "bitstreams"
    carrying = read_stream((streams / "person-surround.fapc").read_bytes())
    reach = decoded_reach(carrying)
    assert reach.clears_frame0_head and reach != DEFAULT_REACH
    assert decoded_scene(carrying, model).surround_reach == reach
    older = read_stream((streams / "person-mouth.fapc").read_bytes())
    assert older.surround_reach is None and decoded_reach(older) == DEFAULT_REACH
