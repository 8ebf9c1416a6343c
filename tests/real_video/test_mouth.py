"""The pictures of the open mouth (issue 20, part 2): the MOUT chunk (version 1.5), the
decoded mouth that shows the person's interior from it, and the encoder's choice of
when to send one."""

from __future__ import annotations

import dataclasses
from fractions import Fraction
from types import SimpleNamespace

import cv2
import numpy as np
import pytest
from parameter_helpers import params_with
from stream_helpers import header, join, split

from fapcodec.camera import Camera
from fapcodec.coding import read_stream, write_stream
from fapcodec.coding.container import MOUTH_MINOR_VERSION
from fapcodec.coding.intra import IntraPicture
from fapcodec.coding.mouth import MouthPicture, pack_mouth, unpack_mouth
from fapcodec.errors import BitstreamError
from fapcodec.model.shape import Shape
from fapcodec.scene import Scene

CIF = (352, 288)
FRAMES = 8


def _stream_with(model, mouths, frames: int = FRAMES) -> bytes:
    intra = IntraPicture.create((0.0,) * 6, (), model.layout.zeros(), model.layout, b"picture")
    micro = np.zeros((frames, 0), np.int64)
    coded = header((), frames, size=CIF, model=model)
    return write_stream(coded, micro, intra, mouths=mouths).data


def _mouth(model, frame: int, picture: bytes = b"mouth", box=(170, 190, 24, 12)):
    mapping = params_with(model.layout, fap3=0.5, tz=12.5)
    return MouthPicture.create(frame, mapping, model.layout, box, picture)


# --- the chunk (no GL) -------------------------------------------------------------------------


def test_mouth_pictures_travel_in_version_1_5_streams_and_damage_is_concealed(model):
    mouths = [_mouth(model, 2, b"first"), _mouth(model, 5, b"second")]
    data = _stream_with(model, mouths)
    decoded = read_stream(data)
    assert decoded.statistics.minor_version == MOUTH_MINOR_VERSION
    assert decoded.mouths == tuple(mouths) and decoded.mouths_damaged == 0
    mapping = decoded.mouths[0].mapping_values(model.layout)
    assert np.array_equal(mapping, params_with(model.layout, fap3=0.5, tz=12.5))
    # a reader of 1.4 does not know the critical chunk: it could not show the mouth
    older = data[:9] + bytes([4]) + data[10:]
    with pytest.raises(BitstreamError, match="unsupported critical chunk 'MOUT'"):
        read_stream(older)
    # a damaged picture is left out, the other kept; the parameters are untouched
    at = data.index(b"second")
    damaged = read_stream(data[:at] + b"x" + data[at + 1 :])
    assert damaged.mouths == (mouths[0],) and damaged.mouths_damaged == 1
    assert np.array_equal(damaged.micro, decoded.micro) and not damaged.damage
    # without a mouth picture a stream keeps its version
    assert read_stream(_stream_with(model, [])).statistics.minor_version == 1


def test_the_writer_refuses_mouth_pictures_it_cannot_order(model):
    with pytest.raises(ValueError, match="increasing"):
        _stream_with(model, [_mouth(model, 5), _mouth(model, 3)])
    with pytest.raises(ValueError, match="increasing"):
        _stream_with(model, [_mouth(model, FRAMES)])
    micro = np.zeros((FRAMES, 0), np.int64)
    with pytest.raises(ValueError, match="intra picture"):
        write_stream(header((), FRAMES, model=model), micro, mouths=[_mouth(model, 2)])


@pytest.mark.parametrize(
    "change, message",
    [
        (dict(frame=0), "frames 1-7"),
        (dict(frame=FRAMES), "frames 1-7"),
        (dict(x=171), "not even"),
        (dict(width=0), "not even"),
        (dict(x=340), "inside"),
        (dict(height=5), "not even"),
        (dict(y=280), "inside"),
        (dict(codec=2), "not AV1"),
        (dict(picture=b""), "no picture"),
        (dict(mapping=((71, 10),)), "unknown"),  # the light is never mapped
        (dict(mapping=((5, 10), (5, 11))), "repeated"),
        (dict(mapping=((5, 8193),)), "too large"),  # a FAP's reach is one range
        (dict(mapping=((2, 3 * 8192),)), "too large"),  # tz reaches 2.5 ranges
    ],
)
def test_the_reader_refuses_bad_mouth_chunks(model, change, message):
    values = {**vars(_mouth(model, 2)), **change}
    data = pack_mouth(MouthPicture(**values))
    with pytest.raises(BitstreamError, match=message):
        unpack_mouth(data, FRAMES, *CIF)


def test_the_reader_refuses_a_truncated_mouth_chunk_and_frames_out_of_order(model):
    data = pack_mouth(_mouth(model, 2))
    with pytest.raises(BitstreamError, match="truncated"):
        unpack_mouth(data[:10], FRAMES, *CIF)
    # chunks in the wrong order, as a writer of this fapcodec never puts them
    chunks = split(_stream_with(model, [_mouth(model, 2, b"a"), _mouth(model, 5, b"b")]))
    mouths = [c for c in chunks if c[0] == b"MOUT"]
    others = [c for c in chunks if c[0] != b"MOUT"]
    swapped = [*others[:-1], *reversed(mouths), others[-1]]
    with pytest.raises(BitstreamError, match="do not increase"):
        read_stream(join(swapped, (1, MOUTH_MINOR_VERSION)))
    # a mouth picture needs the person it is shown on
    plain = split(
        write_stream(header((), FRAMES, size=CIF, model=model), np.zeros((FRAMES, 0))).data
    )
    with pytest.raises(BitstreamError, match="must follow the 'INTR'"):
        read_stream(join([plain[0], mouths[0], *plain[1:]], (1, MOUTH_MINOR_VERSION)))


# --- the decoded mouth (GL) --------------------------------------------------------------------


@pytest.fixture(scope="module")
def person(gl, model):
    """The generic head seen by the CIF camera, its own render with the lips pressed
    together as frame 0 (none of the interior shows; the neutral head shows its teeth
    through a slit), and a renderer of that photo with the model's own colours."""
    from fapcodec.render.appearance import photographed_scene
    from fapcodec.render.renderer import Renderer

    camera = Camera.for_size(*CIF)
    own = Renderer(model, camera)
    plain = Scene(model, camera)

    def truth(params):
        return own.render_colour(plain.vertices(params))

    pressed = params_with(model.layout, fap4=0.2, fap5=0.2)
    frame0 = truth(pressed)
    scene, photo = photographed_scene(model, camera, Shape(), pressed, frame0)
    return SimpleNamespace(scene=scene, photo=photo, frame0=frame0, truth=truth)


def _interior_pixels(model, frame) -> np.ndarray:
    from fapcodec.render.appearance import interior_map

    inside = interior_map(model, frame) > 0
    return cv2.erode(inside.astype(np.uint8), np.ones((3, 3), np.uint8)) > 0


def test_an_opened_mouth_shows_the_picture_of_it_where_the_model_shows_its_interior(model, person):
    from fapcodec.render.appearance import InteriorTexture, interior_box, interior_map
    from fapcodec.render.renderer import Renderer

    opened = params_with(model.layout, fap3=0.6)
    truth = person.truth(opened)
    renderer = Renderer(model, person.scene.camera, photo=person.photo, backdrop=person.frame0)
    before = renderer.render(person.scene.vertices(opened))
    inside = _interior_pixels(model, before)
    assert inside.sum() > 50
    # without the picture the interior is the model's own, dimmed by the light the
    # opening lets in: far from what the truth shows there
    error_before = np.abs(before.colour[inside] - truth[inside]).mean()
    assert error_before > 10.0
    x, y, w, h = interior_box(interior_map(model, before), 2)
    crop = np.ascontiguousarray(truth[y : y + h, x : x + w])
    interior = InteriorTexture(person.scene, person.photo)
    assert interior.unshown(before).sum() >= inside.sum()
    assert interior.paint(crop, (x, y), opened) > inside.sum() // 2
    assert interior.unshown(before).sum() < 0.1 * inside.sum()
    renderer.show_mouth(interior.atlas)
    after = renderer.render(person.scene.vertices(opened))
    # resampled twice (into the interior's layers, out again), as a photo's texture is once
    error_after = np.abs(after.colour[inside] - truth[inside]).mean()
    assert error_after < min(6.0, 0.4 * error_before)
    # the rest of the picture is as before
    outside = ~cv2.dilate(inside.astype(np.uint8), np.ones((9, 9), np.uint8)).astype(bool)
    assert np.array_equal(after.colour_uint8()[outside], before.colour_uint8()[outside])
    # a mouth half as open shows the part of the picture it still sees
    half = params_with(model.layout, fap3=0.3)
    shown = renderer.render(person.scene.vertices(half))
    half_inside = _interior_pixels(model, shown)
    assert half_inside.sum() > 10
    assert np.abs(shown.colour[half_inside] - person.truth(half)[half_inside]).mean() < 12.0
    renderer.release()


@pytest.mark.parametrize("kept", [False, True], ids=["own render", "analysis' render"])
def test_the_encoder_sends_the_mouth_once_where_its_opening_stops_growing(model, person, kept):
    """Whether the watch renders the geometry itself or takes the analysis' kept render
    of the same parameters, it sends the same picture."""
    from fapcodec.pipeline.mouth import MouthWatch
    from fapcodec.render.renderer import Renderer
    from fapcodec.video import ArrayVideo

    jaw = [0.0, 0.0, 0.3, 0.6, 0.6, 0.2, 0.0, 0.6, 0.6, 0.0]
    params = [params_with(model.layout, fap3=value) for value in jaw]
    frames = [person.truth(p) for p in params]
    video = ArrayVideo.of(frames, Fraction(25, 2), "opening mouth")
    shown = []
    analysis = Renderer(model, person.scene.camera, photo=person.photo, backdrop=person.frame0)
    estimator = SimpleNamespace(
        show_mouth=lambda atlas: shown.append(atlas.copy()),
        kept_render=lambda p: analysis.render(person.scene.vertices(p)) if kept else None,
    )
    with MouthWatch(person.scene, person.photo, video, crf=40) as watch, analysis:
        after_frame = watch.watching(estimator)
        for k, p in enumerate(params[1:]):
            after_frame(k, p)
    # taken at frame 3, the widest, known at frame 4 (no wider), shown from frame 5; the
    # same opening again at frames 7-8 shows nothing new
    assert [m.frame for m in watch.pictures] == [5] and len(shown) == 1
    (picture,) = watch.pictures
    assert (picture.x, picture.y) == interior_origin(model, person, params[3])
    mapping = picture.mapping_values(model.layout)
    assert mapping[model.layout.fap_index(3)] == pytest.approx(0.6, abs=1 / 8192)


def test_texels_painted_in_a_slits_shadow_count_as_unshown_in_a_wide_mouth(model, person):
    """A picture of a slit paints the inside it shows as dim as the slit lets it be; the
    mouth then wide open, those texels stand for an inside several times brighter: judged
    with the frame's light through the opening, they count as unshown (sent again), and
    judged without it, as shown."""
    from fapcodec.render.appearance import (
        LIGHTER_REPAINTED,
        InteriorTexture,
        MouthOpening,
        interior_box,
        interior_map,
    )
    from fapcodec.render.renderer import Renderer

    slit, wide = (params_with(model.layout, fap3=value) for value in (0.15, 0.6))
    opening = MouthOpening(model)
    light_slit = opening.light(person.scene.vertices(slit))
    light_wide = opening.light(person.scene.vertices(wide))
    assert light_wide > LIGHTER_REPAINTED * light_slit
    interior = InteriorTexture(person.scene, person.photo)
    with Renderer(model, person.scene.camera) as renderer:
        at_slit = renderer.render(person.scene.vertices(slit), colour=False)
        x, y, w, h = interior_box(interior_map(model, at_slit), 2)
        crop = np.ascontiguousarray(person.truth(slit)[y : y + h, x : x + w])
        assert interior.paint(crop, (x, y), slit, renderer) > 0
        at_wide = renderer.render(person.scene.vertices(wide), colour=False)
    painted = interior.painted_light[~np.isnan(interior.painted_light)]
    assert painted == pytest.approx(light_slit)
    # the texels the slit painted that the wide mouth shows
    unjudged = interior.unshown(at_wide).sum()
    judged = interior.unshown(at_wide, light_wide).sum()
    assert judged > unjudged + 20
    # under the slit's own light they are shown, as without a light
    assert interior.unshown(at_wide, light_slit).sum() == unjudged


def _watched(model, person, jaw, monkeypatch=None, **constants):
    """The pictures MouthWatch sends for the generic head's jaw at ``jaw`` frame by frame,
    with ``constants`` of fapcodec.pipeline.mouth replaced."""
    from fapcodec.pipeline import mouth
    from fapcodec.video import ArrayVideo

    for name, value in constants.items():
        monkeypatch.setattr(mouth, name, value)
    params = [params_with(model.layout, fap3=value) for value in jaw]
    video = ArrayVideo.of([person.truth(p) for p in params], Fraction(25, 2), "mouth")
    estimator = SimpleNamespace(show_mouth=lambda atlas: None, kept_render=lambda _p: None)
    with mouth.MouthWatch(person.scene, person.photo, video, crf=40) as watch:
        after_frame = watch.watching(estimator)
        for k, p in enumerate(params[1:]):
            after_frame(k, p)
    return watch.pictures


def test_no_picture_is_sent_behind_a_slit(model, person, monkeypatch):
    """A slit that shows enough of the interior unshown, but lets in less light than
    MIN_OPENING_LIGHT: sent without the rule, not with it."""
    from fapcodec.pipeline.mouth import MIN_OPENING_LIGHT
    from fapcodec.render.appearance import MouthOpening

    jaw = [0.0, 0.06, 0.06, 0.06, 0.0]
    slit = person.scene.vertices(params_with(model.layout, fap3=jaw[1]))
    assert MouthOpening(model).light(slit) < MIN_OPENING_LIGHT
    assert _watched(model, person, jaw) == []
    assert len(_watched(model, person, jaw, monkeypatch, MIN_OPENING_LIGHT=0.0)) == 1


def test_a_wide_mouth_whose_estimate_creeps_is_sent(model, person, monkeypatch):
    """Held wide open to the clip's end, the estimate's lips creep open by a few per cent
    of the interior a frame: the opening has stopped growing, and the mouth is sent;
    taken for growth, it would never be."""
    jaw = [0.0, 0.3, 0.6, 0.61, 0.62, 0.63, 0.64, 0.65]
    assert len(_watched(model, person, jaw)) == 1
    assert _watched(model, person, jaw, monkeypatch, STILL_GROWING=0.0) == []


def interior_origin(model, person, params) -> tuple[int, int]:
    """The top left pixel of the box a picture of the mouth at ``params`` takes."""
    from fapcodec.pipeline.mouth import MARGIN
    from fapcodec.render.appearance import interior_box, interior_map
    from fapcodec.render.renderer import Renderer

    with Renderer(model, person.scene.camera) as renderer:
        frame = renderer.render(person.scene.vertices(params), colour=False)
    x, y, _, _ = interior_box(interior_map(model, frame), MARGIN)
    return x, y


def test_the_analysis_shows_what_the_decoder_paints_picture_by_picture(model, person, monkeypatch):
    """Two pictures, the second of a wider opening painting over the first: after each,
    the atlas the analysis was given is the decoder's, built from the stream alone."""
    from fapcodec.pipeline import mouth
    from fapcodec.pipeline.decoder import painted_interiors
    from fapcodec.video import ArrayVideo

    jaw = [0.0, 0.3, 0.3, 0.0, 0.0, 0.6, 0.6, 0.0]
    params = [params_with(model.layout, fap3=value) for value in jaw]
    video = ArrayVideo.of([person.truth(p) for p in params], Fraction(25, 2), "opening mouth")
    shown = []
    estimator = SimpleNamespace(
        show_mouth=lambda atlas: shown.append(atlas.copy()), kept_render=lambda _p: None
    )
    monkeypatch.setattr(mouth, "BUCKET_KBIT", 40.0)  # room for both
    with mouth.MouthWatch(person.scene, person.photo, video, crf=40) as watch:
        after_frame = watch.watching(estimator)
        for k, p in enumerate(params[1:]):
            after_frame(k, p)
    assert [m.frame for m in watch.pictures] == [3, 7]
    stream = read_stream(_stream_with(model, watch.pictures, len(jaw)))
    decoded = painted_interiors(person.scene, person.photo, stream, model)
    assert sorted(decoded) == [3, 7]
    assert np.array_equal(decoded[3], shown[0]) and np.array_equal(decoded[7], shown[1])
    # the second painted more, and over some of what the first painted
    first, second = (a[..., 3] > 0 for a in shown)
    assert second.sum() > first.sum() and (first & second).any()
    assert not np.array_equal(shown[0][first & second], shown[1][first & second])


def test_the_pictures_keep_to_their_rate(model, person, monkeypatch):
    """A bucket too small for a picture sends none; the one a picture fits sends it and
    then nothing until it has filled again."""
    from fapcodec.pipeline import mouth
    from fapcodec.video import ArrayVideo

    jaw = [0.0, 0.3, 0.3, 0.0, 0.0, 0.6, 0.6, 0.0]  # a mouth that opens, then wider
    params = [params_with(model.layout, fap3=value) for value in jaw]
    video = ArrayVideo.of([person.truth(p) for p in params], Fraction(25, 2), "opening mouth")
    estimator = SimpleNamespace(show_mouth=lambda atlas: None, kept_render=lambda _p: None)

    def sent(bucket_kbit: float, rate_kbit_per_s: float) -> list:
        monkeypatch.setattr(mouth, "BUCKET_KBIT", bucket_kbit)
        monkeypatch.setattr(mouth, "RATE_KBIT_PER_S", rate_kbit_per_s)
        with mouth.MouthWatch(person.scene, person.photo, video, crf=40) as watch:
            after_frame = watch.watching(estimator)
            for k, p in enumerate(params[1:]):
                after_frame(k, p)
        return watch.pictures

    both = sent(8.0, 0.25)
    assert [m.frame for m in both] == [3, 7]  # each opening where it stops growing
    assert sent(0.1, 0.25) == []
    # room for the first only: the wider opening waits for a bucket that does not fill
    first_bits = 8 * (len(mouth.pack_mouth(both[0])) + mouth.CHUNK_OVERHEAD)
    assert [m.frame for m in sent(first_bits / 1000, 0.0)] == [3]


def test_the_conformance_stream_decodes_the_persons_open_mouth(model, person):
    """bitstreams/person-mouth.fapc (the generic head coded as a person whose jaw opens to
    0.7, stays open and closes): from the chunk's frame on the decoded interior is the
    person's, closer to the truth than the model's own interior shown without it."""
    import dataclasses
    from pathlib import Path

    from fapcodec.pipeline.decoder import decoded_pictures, decoded_scene
    from fapcodec.render.renderer import Renderer

    path = Path(__file__).resolve().parents[2] / "bitstreams" / "person-mouth.fapc"
    stream = read_stream(path.read_bytes())
    assert stream.statistics.minor_version == MOUTH_MINOR_VERSION and len(stream.mouths) == 1
    (sent,) = stream.mouths  # the chunk's fields, as written
    assert (sent.frame, sent.x, sent.y, sent.width, sent.height) == (6, 154, 150, 44, 30)
    assert (len(sent.mapping), len(sent.picture)) == (28, 323)
    k = sent.frame  # the first frame that shows it, the mouth still open
    jaw = (0.0, 0.2, 0.5, 0.7, 0.7, 0.6, 0.6, 0.6, 0.3, 0.0)  # regenerate.py, OPENING_JAW
    assert jaw[k] >= 0.6
    opened = params_with(model.layout, fap3=jaw[k])
    truth = person.truth(opened).astype(float)
    with_mouth = list(decoded_pictures(stream, model))[k].rgb
    without = list(decoded_pictures(dataclasses.replace(stream, mouths=()), model))[k].rgb
    # where the decoded head and the truth both show the interior
    scene = decoded_scene(stream, model).scene
    with Renderer(model, scene.camera) as renderer:
        decoded = renderer.render(scene.vertices(stream.values(model.layout)[k]), colour=False)
    with Renderer(model, scene.camera) as renderer:
        plain = Scene(model, Camera.for_size(*CIF))
        true = renderer.render(plain.vertices(opened), colour=False)
    inside = _interior_pixels(model, decoded) & _interior_pixels(model, true)
    assert inside.sum() > 100
    error_with = np.abs(with_mouth[inside] - truth[inside]).mean()
    error_without = np.abs(without[inside] - truth[inside]).mean()
    # the person is the generic head here, so the model's own interior, at the light the
    # opening lets in and smoothed as the decoder shows it, is already close; the picture
    # is closer still
    assert error_with < 0.75 * error_without


@pytest.mark.slow
def test_an_encode_sends_the_open_mouth_unless_told_not_to(model, person):
    """The generic head coded as a person (the real-video path) whose jaw opens wide:
    version 1.5 with a picture of the mouth, or without it version 1.3 or below, the
    analysis alike up to the frame the picture shows from."""
    from fapcodec.pipeline.encoder import EncodeOptions, encode_video
    from fapcodec.video import ArrayVideo

    jaw = [0.0, 0.4, 0.7, 0.7, 0.7, 0.7]
    frames = [person.truth(params_with(model.layout, fap3=value)) for value in jaw]
    video = ArrayVideo.of(frames, Fraction(25, 2), "opening mouth")
    options = EncodeOptions(
        texture="video", shape="proportions", max_payload_kbit_per_s=0, surround_reach=False
    )
    sent = encode_video(model, video, options)
    mouths = sent.stream.mouths
    assert sent.stream.statistics.minor_version == MOUTH_MINOR_VERSION and len(mouths) == 1
    plain = encode_video(model, video, dataclasses.replace(options, mouth_picture=False))
    assert b"MOUT" not in plain.stream.data and plain.stream.statistics.minor_version <= 3
    # the analysis is the same up to the frame that first shows the picture
    shown_from = mouths[0].frame
    assert np.array_equal(plain.values[:shown_from], sent.values[:shown_from])


def test_a_picture_of_more_than_8_bits_is_refused():
    """The format's pictures are 8-bit 4:2:0; a 10-bit AV1 frame of the right size is not
    one, whatever the decoder could make of it."""
    import av

    from fapcodec.video.still import decode_picture

    context = av.CodecContext.create("libsvtav1", "w")
    context.width, context.height = 44, 30
    context.pix_fmt, context.time_base = "yuv420p10le", Fraction(1, 25)
    frame = av.VideoFrame.from_ndarray(np.zeros((30, 44, 3), np.uint8), format="rgb24")
    frame = frame.reformat(format="yuv420p10le")
    data = b"".join(bytes(p) for p in [*context.encode(frame), *context.encode(None)])
    with pytest.raises(BitstreamError, match="not an 8-bit 4:2:0 picture"):
        decode_picture(data, 44, 30, "mouth picture")
