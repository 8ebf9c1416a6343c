"""The person's head (issue 19, part 3): feature points moved one by one, carried by the
intra chunk (version 1.3), and fitted to frame 0's face-mesh landmarks."""

from __future__ import annotations

import numpy as np
import pytest
from parameter_helpers import params_with
from stream_helpers import header

from fapcodec.camera import Camera
from fapcodec.coding import read_stream, write_stream
from fapcodec.coding.container import SHAPE_POINTS_MINOR_VERSION
from fapcodec.coding.intra import IntraPicture, pack_intra, pack_shape_points, unpack_intra
from fapcodec.errors import BitstreamError, InputError
from fapcodec.model.shape import Shape, adapt_model
from fapcodec.params import SHAPE_POINT_LIMIT
from fapcodec.pipeline.decoder import decoded_shape
from fapcodec.scene import Scene

# the lips pressed together and the mouth widened, the chin longer: a person the generic
# head is not (moves in mm, the model frame's x to the face's left and y up)
PERSON = (
    ("2.2", 0.0, -0.9),
    ("2.3", 0.0, 0.9),
    ("8.3", 5.0, 0.0),
    ("8.4", -5.0, 0.0),
    ("2.1", 0.0, -8.0),
    ("4.3", 0.0, 5.0),
)


def test_moved_points_move_their_feature_vertices_and_the_rest_follows_smoothly(model):
    adapted = adapt_model(model, Shape(points=PERSON))
    moved = adapted.neutral_vertices - model.neutral_vertices
    for name, dx, dy in PERSON:
        index = model.feature_points[name]
        shift = adapted.control_points[index] - model.control_points[index]
        assert shift == pytest.approx((dx, dy, 0.0), abs=1e-9)  # its control point exactly
        # the feature vertex, the limit of the control point, which its neighbours pull too
        assert np.dot(moved[index, :2], (dx, dy)) > 0.5 * np.hypot(dx, dy) ** 2
    # the back of the head and the feature points far from every move stay where they were
    back = model.control_points[:, 2] < 0.0
    assert np.array_equal(adapted.control_points[back], model.control_points[back])
    assert np.abs(moved[model.feature_points["9.3"]]).max() < 0.3  # the nose tip
    # a rigid part moves as a whole, with the point it sits behind
    for part, name in (("teeth_upper", "2.2"), ("teeth_lower", "2.3")):
        corners = np.unique(
            model.triangles[model.triangle_object == model.object_names.index(part)]
        )
        shift = adapted.control_points[corners] - model.control_points[corners]
        assert np.allclose(shift, shift[0]) and shift[0, 1] == pytest.approx(
            dict((n, dy) for n, _, dy in PERSON)[name], abs=0.05
        )


def test_a_shape_refuses_moves_it_cannot_be(model):
    with pytest.raises(InputError, match="twice"):
        Shape(points=(("2.2", 0.0, 1.0), ("2.2", 0.0, 2.0)))
    with pytest.raises(InputError, match="more than"):
        Shape(points=(("2.2", SHAPE_POINT_LIMIT + 0.5, 0.0),))
    with pytest.raises(InputError, match="not in the model"):
        adapt_model(model, Shape(points=(("11.1", 1.0, 0.0),)))


def test_the_moved_points_travel_in_the_shape_chunk_of_a_version_1_3_stream(model):
    shape = Shape((0.02, 0.0, 1.5, 0.0, 0.0, -1.0), PERSON)
    mapping = params_with(model.layout, tx=2.5)
    intra = IntraPicture.create(shape.values, shape.points, mapping, model.layout, b"picture")
    micro = np.zeros((3, 0), np.int64)
    data = write_stream(header((), 3, model=model), micro, intra).data
    decoded = read_stream(data)
    assert decoded.statistics.minor_version == SHAPE_POINTS_MINOR_VERSION
    assert decoded_shape(decoded.intra) == shape  # hundredths of a mm are exact here
    # a reader of 1.2 does not know the critical SHAP chunk: it refuses the stream
    older = data[:9] + bytes([2]) + data[10:]
    with pytest.raises(BitstreamError, match="unsupported critical chunk 'SHAP'"):
        read_stream(older)
    # damage to the chunk cannot be concealed: the head would not be the person's
    at = data.index(b"SHAP") + 6
    with pytest.raises(BitstreamError, match="damaged"):
        read_stream(data[:at] + bytes([data[at] ^ 1]) + data[at + 1 :])
    # without moved points the stream is a 1.1 stream, as before
    plain = IntraPicture.create(shape.values, (), mapping, model.layout, b"picture")
    plain_data = write_stream(header((), 3, model=model), micro, plain).data
    assert b"SHAP" not in plain_data and read_stream(plain_data).statistics.minor_version == 1


@pytest.mark.parametrize(
    "points, message",
    [
        (((2, 2, 0, 10), (2, 2, 0, 20)), "twice"),
        (((0, 2, 0, 10),), "invalid"),
        (((2, 2, round(SHAPE_POINT_LIMIT * 100) + 1, 0),), "more than"),
    ],
)
def test_the_reader_refuses_bad_moved_points(model, points, message):
    intra = IntraPicture.create((0.0,) * 6, (), model.layout.zeros(), model.layout, b"picture")
    bad = IntraPicture(intra.shape, points, intra.mapping, intra.codec, intra.picture)
    with pytest.raises(BitstreamError, match=message):
        unpack_intra(pack_intra(bad), pack_shape_points(bad))
    with pytest.raises(BitstreamError, match="truncated"):
        unpack_intra(pack_intra(bad), pack_shape_points(bad)[:-1])


@pytest.fixture(scope="module")
def changed_head(model):
    """The generic head changed by PERSON, seen at the neutral placement by the CIF camera."""
    person = adapt_model(model, Shape(points=PERSON))
    return person, Scene(person, Camera.for_size(352, 288))


def _misplacement(model, camera, head, params, truth_pixels, names) -> np.ndarray:
    rows = [model.feature_points[name] for name in names]
    return np.hypot(*(camera.project(Scene(head, camera).vertices(params)[rows]) - truth_pixels).T)


def test_the_fit_puts_the_feature_vertices_on_their_targets(model, changed_head):
    """Targets where the changed head's feature vertices are: the fit recovers the moves."""
    from fapcodec.analysis.feature_shape import fit_feature_points

    _, truth = changed_head
    neutral = model.layout.zeros()
    names = [name for name, *_ in PERSON] + ["9.3", "3.7", "3.8", "8.1", "8.2"]
    pixels = truth.camera.project(truth.vertices(neutral)[[model.feature_points[n] for n in names]])
    fitted = fit_feature_points(
        model, truth.camera, Shape(), neutral, dict(zip(names, pixels, strict=True))
    )
    before = _misplacement(model, truth.camera, model, neutral, pixels, names)
    after = _misplacement(model, truth.camera, adapt_model(model, fitted), neutral, pixels, names)
    assert before.max() > 4.0 and after.max() < 0.05
    assert {name for name, *_ in fitted.points} == set(names)


def test_the_fit_brings_the_head_nearer_a_changed_head_seen_by_the_face_mesh(
    gl, landmark_models, model, changed_head
):
    """End to end: the changed head rendered, its landmarks, their targets, the fit. The mesh
    does not see the rendered head's chin move (it is painted, with no shading edge against
    the neck) and its other points only in part, so this asks for less than the targets'
    test: the lips, lids and brows at least a third nearer the changed head's."""
    from fapcodec.analysis.feature_shape import feature_targets, fit_feature_points
    from fapcodec.landmarks import FaceLandmarker
    from fapcodec.render.renderer import Renderer

    person, truth = changed_head
    neutral = model.layout.zeros()
    with Renderer(person, truth.camera) as renderer:
        picture = renderer.render_colour(truth.vertices(neutral))
    targets = feature_targets(model, truth.camera, FaceLandmarker(landmark_models)(picture))
    fitted = fit_feature_points(model, truth.camera, Shape(), neutral, targets)
    names = [name for name in targets if name[0] in "2348" and name not in ("2.1", "2.10")]
    pixels = truth.camera.project(truth.vertices(neutral)[[model.feature_points[n] for n in names]])
    before = _misplacement(model, truth.camera, model, neutral, pixels, names)
    after = _misplacement(model, truth.camera, adapt_model(model, fitted), neutral, pixels, names)
    assert np.sqrt(np.mean(after**2)) < (2 / 3) * np.sqrt(np.mean(before**2))


def test_the_conformance_stream_carries_the_moved_points(model):
    from pathlib import Path

    path = Path(__file__).parents[2] / "bitstreams" / "person-points.fapc"
    decoded = read_stream(path.read_bytes())
    assert decoded.statistics.minor_version == SHAPE_POINTS_MINOR_VERSION
    shape = decoded_shape(decoded.intra)
    assert len(shape.points) >= 30 and {"2.2", "2.3", "8.3", "8.4", "3.5"} <= {
        name for name, *_ in shape.points
    }
    adapt_model(model, shape)  # every point names one of the model's


def test_landmarks_of_another_face_leave_the_points_where_they_are(model, changed_head):
    """The mesh may find another face than the first-frame fit did: the pupils tell."""
    from fapcodec.analysis.feature_shape import fit_feature_points

    _, truth = changed_head
    neutral = model.layout.zeros()
    names = [name for name, *_ in PERSON] + ["3.5", "3.6"]
    pixels = truth.camera.project(truth.vertices(neutral)[[model.feature_points[n] for n in names]])
    targets = dict(zip(names, pixels, strict=True))
    assert fit_feature_points(model, truth.camera, Shape(), neutral, targets).points
    eye_distance = np.hypot(*(targets["3.5"] - targets["3.6"]))
    shift = np.array([0.4 * eye_distance, 0.0])
    elsewhere = {name: xy + shift for name, xy in targets.items()}
    assert fit_feature_points(model, truth.camera, Shape(), neutral, elsewhere) == Shape()
