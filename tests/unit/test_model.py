"""The generic head model: contents, FAPUs, FAP tables (eq. 5) and validation."""

from __future__ import annotations

import hashlib
import importlib.resources
import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from fapcodec.errors import ModelError
from fapcodec.model import Deformer, load_model, model_directory
from fapcodec.model.assets import DEFAULT_MODEL, MODEL_ENV, REQUIRED_FEATURE_POINTS
from fapcodec.params import DIRECTION_VECTORS, FAPS, HEAD_ROTATION_FAPS

# The feature point each translation-like FAP names (MPEG-4 FBA, Annex C).
FAP_FEATURE_POINT = {
    3: "2.1",
    4: "2.2",
    5: "2.3",
    6: "2.4",
    7: "2.5",
    8: "2.6",
    9: "2.7",
    10: "2.8",
    11: "2.9",
    12: "2.4",
    13: "2.5",
    14: "2.1",
    15: "2.1",
    16: "2.3",
    17: "2.2",
    18: "2.10",
    19: "3.1",
    20: "3.2",
    21: "3.3",
    22: "3.4",
    31: "4.1",
    32: "4.2",
    33: "4.3",
    34: "4.4",
    35: "4.5",
    36: "4.6",
    37: "4.1",
    38: "4.2",
    39: "5.1",
    40: "5.2",
    41: "5.3",
    42: "5.4",
    51: "8.1",
    52: "8.2",
    53: "8.3",
    54: "8.4",
    55: "8.5",
    56: "8.6",
    57: "8.7",
    58: "8.8",
    59: "8.3",
    60: "8.4",
    61: "9.1",
    62: "9.2",
    63: "9.3",
    64: "9.3",
}
EYEBALL_FAPS = {23: "3.5", 24: "3.6", 25: "3.5", 26: "3.6"}  # yaw l/r, pitch l/r
JAW_FAPS = (3, 14, 15)  # the whole jaw moves rigidly: a large region, tested separately
UNITS = 20.0  # FAP units applied in the per-FAP tests


@pytest.fixture(scope="module")
def deformer(model):
    return Deformer(model)


def params_with(model, **values):
    """A parameter vector with ``fapN=value`` (normalised) and/or tx/ty/tz set."""
    p = model.layout.zeros()
    for column, value in values.items():
        p[model.layout.index(column)] = value
    return p


def vertices_for_units(model, deformer, fap: int, units: float = UNITS) -> np.ndarray:
    return deformer.vertices(params_with(model, **{f"fap{fap}": units / FAPS[fap].range}))


# --- contents ----------------------------------------------------------------------------


def test_model_loads_with_plausible_contents(model):
    assert 200 <= len(model.control_points) <= 1000
    assert model.control_points.shape[1] == 3
    assert np.all(np.isfinite(model.control_points))
    names = set(model.object_names)
    assert "skin" in names
    assert {"teeth_upper", "teeth_lower", "mouth_cavity"} <= names
    assert len([n for n in names if n.startswith("eyeball")]) == 2
    assert set(REQUIRED_FEATURE_POINTS) <= set(model.feature_points)
    assert model.texture.ndim == 3 and model.texture.dtype == np.uint8
    assert model.texture_coordinates.shape == (len(model.control_points), 2)
    assert len(model.fingerprint) == 64
    assert set(HEAD_ROTATION_FAPS) <= set(model.layout.faps)


def test_model_is_a_face_in_the_documented_frame(model):
    """x = face's left, y up, z out of the face, millimetres."""
    fp = model.feature_positions()
    assert fp["3.5"][0] > 0 > fp["3.6"][0]  # left pupil on +x
    assert fp["4.1"][1] > fp["3.5"][1] > fp["9.3"][1] > fp["2.2"][1] > fp["2.1"][1]
    assert fp["9.3"][2] > fp["3.5"][2]  # the nose tip sticks out towards +z
    head_height = np.ptp(model.neutral_vertices[:, 1])
    assert 150 < head_height < 600  # mm: a head (and shoulders), not metres or inches


def test_fapus_are_positive_and_plausible(model):
    f = model.fapus
    assert all(v > 0 for v in f.values())
    assert 8 <= f["IRISD"] * 1024 <= 14
    assert 55 <= f["ES"] * 1024 <= 75
    assert 30 <= f["ENS"] * 1024 <= 55
    assert 12 <= f["MNS"] * 1024 <= 30
    assert 40 <= f["MW"] * 1024 <= 60
    assert f["AU"] == 1e-5


def test_fapus_match_feature_point_distances(model):
    """Independent re-computation of the FAPU definitions from the surface points."""
    fp = model.feature_positions()
    f = model.fapus
    assert f["ES"] * 1024 == pytest.approx(fp["3.5"][0] - fp["3.6"][0])
    assert f["IRISD"] * 1024 == pytest.approx(fp["3.1"][1] - fp["3.3"][1])
    assert f["MW"] * 1024 == pytest.approx(fp["8.3"][0] - fp["8.4"][0])


def test_every_implemented_fap_is_tested(model):
    covered = set(FAP_FEATURE_POINT) | set(EYEBALL_FAPS) | set(HEAD_ROTATION_FAPS)
    assert set(model.layout.faps) <= covered
    assert set(FAP_FEATURE_POINT) <= set(model.layout.faps)


# --- one FAP at a time -------------------------------------------------------------------


@pytest.mark.parametrize("fap", sorted(FAP_FEATURE_POINT))
def test_fap_moves_its_feature_point_by_its_units(model, deformer, fap):
    spec = FAPS[fap]
    index = model.feature_points[FAP_FEATURE_POINT[fap]]
    moved = vertices_for_units(model, deformer, fap)
    displacement = moved[index] - model.neutral_vertices[index]
    direction = np.array(DIRECTION_VECTORS[spec.direction])
    expected = UNITS * model.fapus[spec.unit]
    assert displacement @ direction == pytest.approx(expected, rel=0.05)


@pytest.mark.parametrize("fap", sorted(set(FAP_FEATURE_POINT) - set(JAW_FAPS)))
def test_fap_leaves_far_vertices_alone(model, deformer, fap):
    """Only vertices near the feature point move.

    The spline spreads a control point's motion over two rings of (large) control
    triangles, so a few vertices just beyond 70 mm may follow weakly; beyond 110 mm
    nothing may move at all.
    """
    v0 = model.neutral_vertices
    index = model.feature_points[FAP_FEATURE_POINT[fap]]
    shift = np.linalg.norm(vertices_for_units(model, deformer, fap) - v0, axis=1)
    distance = np.linalg.norm(v0 - v0[index], axis=1)
    assert shift[index] > 0
    assert np.all(shift[distance > 110.0] == 0.0)
    far = distance > 70.0
    assert (shift[far] > 0).mean() < 0.05
    assert shift[far].max() < 0.15 * shift[index]


@pytest.mark.parametrize("fap", sorted(FAP_FEATURE_POINT))
def test_fap_moves_only_vertices_in_the_support_of_its_control_points(model, deformer, fap):
    """Exact locality: a rendered vertex moves only if its basis row uses a moved point."""
    p = params_with(model, **{f"fap{fap}": UNITS / FAPS[fap].range})
    control = deformer.control_points(p)
    moved_control = np.flatnonzero(np.any(control != model.control_points, axis=1))
    assert len(moved_control) > 0
    uses = np.asarray(model.basis.N[:, moved_control].getnnz(axis=1)).ravel() > 0
    shift = np.abs(model.basis.N @ control - model.neutral_vertices).max(axis=1)
    assert np.all(shift[~uses] == 0.0)


def test_fap_effects_are_linear_in_translation_tables(model, deformer):
    """Translations-only FAPs (eq. 5) superpose: two FAPs together = the sum of each."""
    a = params_with(model, fap4=0.3)
    b = params_with(model, fap31=-0.4)
    v0 = model.neutral_vertices
    both = deformer.vertices(a + b) - v0
    np.testing.assert_allclose(
        both, (deformer.vertices(a) - v0) + (deformer.vertices(b) - v0), atol=1e-9
    )


# --- jaw ---------------------------------------------------------------------------------


def test_open_jaw_moves_lower_teeth_and_chin_down_not_upper_teeth(
    model, deformer, rendered_vertex_object
):
    v0 = model.neutral_vertices
    v = deformer.vertices(params_with(model, fap3=0.5))
    dy = v[:, 1] - v0[:, 1]
    lower = rendered_vertex_object == model.object_names.index("teeth_lower")
    upper = rendered_vertex_object == model.object_names.index("teeth_upper")
    mns = model.fapus["MNS"]
    opening = 0.5 * FAPS[3].range * mns  # the chin's downward motion, mm
    assert np.all(dy[lower] < -0.5 * opening)
    # a rotation, so at 512 units the chin's drop is a little less than linear
    assert -1.05 * opening < dy[model.feature_points["2.1"]] < -0.75 * opening
    assert np.all(v[upper] == v0[upper])
    # lips part: the lower inner lip goes down more than the upper one
    assert dy[model.feature_points["2.3"]] < dy[model.feature_points["2.2"]] - 0.5 * opening


@pytest.mark.parametrize("fap", JAW_FAPS)
def test_jaw_faps_leave_the_upper_face_alone(model, deformer, fap):
    v0 = model.neutral_vertices
    shift = np.linalg.norm(vertices_for_units(model, deformer, fap) - v0, axis=1)
    eye_level = model.feature_positions()["3.5"][1]
    assert shift[model.feature_points["2.1"]] > 0
    assert np.all(shift[v0[:, 1] > eye_level] == 0.0)


@pytest.mark.parametrize("fap", JAW_FAPS)
def test_jaw_faps_leave_the_neck_and_shoulders_alone(model, deformer, rendered_vertex_object, fap):
    v0 = model.neutral_vertices
    shift = np.linalg.norm(vertices_for_units(model, deformer, fap) - v0, axis=1)
    chin = v0[model.feature_points["2.1"]]
    neck = rendered_vertex_object == model.object_names.index("neck")
    low = neck & (v0[:, 1] < chin[1] - 70.0)  # well below the chin: the lower neck, shoulders
    assert low.sum() > 50
    assert shift[low].max() == 0.0, f"moves {shift[low].max():.3f} mm, chin {shift.max():.3f}"


# --- eyes --------------------------------------------------------------------------------


@pytest.mark.parametrize("fap", sorted(EYEBALL_FAPS))
def test_eyeball_rotation_moves_the_pupil(model, deformer, fap, rendered_vertex_object):
    spec = FAPS[fap]
    pupil = model.feature_points[EYEBALL_FAPS[fap]]
    v0 = model.neutral_vertices
    v = vertices_for_units(model, deformer, fap)
    displacement = v[pupil] - v0[pupil]
    direction = np.array(DIRECTION_VECTORS[spec.direction])
    expected_direction = {"left": [1, 0, 0], "down": [0, -1, 0]}[spec.direction]
    np.testing.assert_array_equal(direction, expected_direction)
    (rotation,) = model.fap_tables[fap].rotations
    radius = np.linalg.norm(np.cross(v0[pupil] - rotation.pivot, rotation.axis))
    angle = UNITS * model.fapus["AU"]
    assert displacement @ direction == pytest.approx(angle * radius, rel=0.05)
    # the eyeball turns rigidly about its centre
    side = "eyeball_l" if EYEBALL_FAPS[fap] == "3.5" else "eyeball_r"
    eye = rendered_vertex_object == model.object_names.index(side)
    np.testing.assert_allclose(
        np.linalg.norm(v[eye] - rotation.pivot, axis=1),
        np.linalg.norm(v0[eye] - rotation.pivot, axis=1),
        atol=1e-9,
    )
    # the other eye does not move
    other = rendered_vertex_object == model.object_names.index(
        "eyeball_r" if side == "eyeball_l" else "eyeball_l"
    )
    assert np.all(v[other] == v0[other])


def test_eyelid_closes_fully(model, deformer):
    v = deformer.vertices(params_with(model, fap19=1.0))
    fp = model.feature_points
    v0 = model.neutral_vertices
    assert np.linalg.norm(v0[fp["3.1"]] - v0[fp["3.3"]]) > 8.0  # open at neutral
    assert np.linalg.norm(v[fp["3.1"]] - v[fp["3.3"]]) < 1.5
    # the right eye stays open
    assert np.linalg.norm(v[fp["3.2"]] - v[fp["3.4"]]) > 8.0


def ray_hit_distance(origin, directions, vertices, triangles):
    """Distance along each unit ray from ``origin`` to the nearest triangle (Moller-Trumbore)."""
    p0, p1, p2 = (vertices[triangles[:, k]] for k in range(3))
    e1, e2 = p1 - p0, p2 - p0
    h = np.cross(directions[:, None, :], e2[None])
    a = np.einsum("tk,ntk->nt", e1, h)
    with np.errstate(divide="ignore", invalid="ignore"):
        f = 1.0 / a
    s = origin - p0
    u = f * np.einsum("tk,ntk->nt", s, h)
    q = np.cross(s, e1)
    v = f * (directions @ q.T)
    t = f * np.einsum("tk,tk->t", q, e2)[None, :]
    hit = (u >= -1e-9) & (v >= -1e-9) & (u + v <= 1 + 1e-9) & (t > 0)
    return np.where(hit, t, np.inf).min(axis=1)


@pytest.mark.parametrize("value", [0.25, 0.5, 0.75])
def test_closing_upper_lid_stays_outside_the_eyeball(
    model, deformer, rendered_vertex_object, value
):
    v0 = model.neutral_vertices
    v = deformer.vertices(params_with(model, fap19=value))
    lid = np.flatnonzero(np.any(v != v0, axis=1) & (rendered_vertex_object == 0))
    assert len(lid) > 20
    (rotation,) = model.fap_tables[19].rotations
    centre = rotation.pivot
    eye_triangles = model.basis.triangles[
        model.rendered_object == model.object_names.index("eyeball_l")
    ]
    eye_vertices = np.unique(eye_triangles)
    # the eyeball is a ball about the lid's pivot
    radii = np.linalg.norm(v0[eye_vertices] - centre, axis=1)
    assert np.ptp(radii) < 0.05 * radii.mean()
    rays = v[lid] - centre
    distance = np.linalg.norm(rays, axis=1)
    surface = ray_hit_distance(centre, rays / distance[:, None], v, eye_triangles)
    assert np.all(np.isfinite(surface))
    assert np.all(distance >= surface), (distance - surface).min()


# --- head rotation -----------------------------------------------------------------------


@pytest.fixture(scope="module")
def head_top(model, rendered_vertex_object):
    skin = rendered_vertex_object == model.object_names.index("skin")
    y = np.where(skin, model.neutral_vertices[:, 1], -np.inf)
    return int(np.argmax(y))


@pytest.mark.parametrize(
    ("fap", "point", "axis", "sign"),
    [(48, "9.3", 1, -1), (49, "9.3", 0, +1), (50, "top", 0, -1)],
    ids=["pitch-down", "yaw-left", "roll-right"],
)
def test_head_rotation_direction(model, deformer, head_top, fap, point, axis, sign):
    index = head_top if point == "top" else model.feature_points[point]
    v0 = model.neutral_vertices
    v = deformer.vertices(params_with(model, **{f"fap{fap}": 0.1}))
    assert sign * (v[index, axis] - v0[index, axis]) > 1.0  # mm, for 3000 AU = 1.7 degrees
    pivot = model.feature_points["7.1"]
    np.testing.assert_array_equal(v[pivot], v0[pivot])


@pytest.mark.parametrize("fap", HEAD_ROTATION_FAPS)
def test_head_rotation_is_rigid(model, deformer, head_top, fap):
    v0 = model.neutral_vertices
    v = deformer.vertices(params_with(model, **{f"fap{fap}": 0.6}))
    fp = model.feature_points
    points = [fp["9.3"], fp["3.5"], fp["4.1"], head_top]
    for i in points:
        for j in points:
            assert np.linalg.norm(v[i] - v[j]) == pytest.approx(
                np.linalg.norm(v0[i] - v0[j]), abs=1e-9
            )
    # the nose tip turns by the FAP's angle about the neck pivot
    (rotation,) = model.fap_tables[fap].rotations
    a = v0[fp["9.3"]] - rotation.pivot
    b = v[fp["9.3"]] - rotation.pivot
    a_perp = a - (a @ rotation.axis) * rotation.axis
    b_perp = b - (b @ rotation.axis) * rotation.axis
    cos = a_perp @ b_perp / (np.linalg.norm(a_perp) * np.linalg.norm(b_perp))
    assert np.arccos(np.clip(cos, -1, 1)) == pytest.approx(0.6 * FAPS[fap].range * 1e-5, rel=1e-3)


def test_head_translation_moves_everything(model, deformer):
    v = deformer.vertices(params_with(model, tx=5.0, ty=-2.0, tz=3.0))
    np.testing.assert_allclose(v - model.neutral_vertices - [5.0, -2.0, 3.0], 0.0, atol=1e-9)


# --- validation --------------------------------------------------------------------------


@pytest.fixture
def model_copy(tmp_path) -> Path:
    target = tmp_path / "model"
    shutil.copytree(packaged_directory(), target)
    return target


def packaged_directory() -> Path:
    return Path(str(importlib.resources.files("fapcodec._models") / DEFAULT_MODEL))


def edit_document(directory: Path, change) -> None:
    path = directory / "head.json"
    doc = json.loads(path.read_text())
    change(doc)
    path.write_text(json.dumps(doc))


def test_copied_model_loads(model_copy):
    copy = load_model(model_copy)
    assert copy.directory == model_copy.resolve()
    digest = hashlib.sha256((model_copy / "head.json").read_bytes())
    digest.update((model_copy / "texture.png").read_bytes())
    assert copy.fingerprint == digest.hexdigest()
    doc = json.loads((model_copy / "head.json").read_text())
    np.testing.assert_array_equal(copy.control_points, doc["control_points"])


def _set_version(doc):
    doc["version"] = 2


def _index_out_of_range(doc):
    doc["objects"][0]["triangles"][0][0] = len(doc["control_points"]) + 10


def _drop_pupil(doc):
    del doc["feature_points"]["3.5"]


def _nan_coordinate(doc):
    doc["control_points"][5][1] = float("nan")


def _infinite_coordinate(doc):
    doc["control_points"][5][1] = float("inf")


def _non_manifold(doc):
    triangles = doc["objects"][0]["triangles"]
    a, b, _ = triangles[0]  # this edge already has triangles on both sides (closed skin)
    far = next(i for t in triangles[200:] for i in t if i not in (a, b))
    triangles.append([a, b, far])


def _bad_feature_index(doc):
    doc["feature_points"]["9.3"] = -1


def _wrong_format(doc):
    doc["format"] = "something-else"


def _remove_texture_file(directory: Path):
    (directory / "texture.png").unlink()


CORRUPTIONS = {
    "version": (_set_version, "version 2 is not supported"),
    "index": (_index_out_of_range, "indexes past the points"),
    "feature": (_drop_pupil, "3.5"),
    "nan": (_nan_coordinate, "non-finite"),
    "inf": (_infinite_coordinate, "non-finite"),
    "manifold": (_non_manifold, "manifold"),
    "feature-index": (_bad_feature_index, "feature point 9.3"),
    "format": (_wrong_format, "format"),
}


@pytest.mark.parametrize("name", sorted(CORRUPTIONS))
def test_corrupt_model_is_refused_with_one_line(model_copy, name):
    change, expected = CORRUPTIONS[name]
    edit_document(model_copy, change)
    with pytest.raises(ModelError) as info:
        load_model(model_copy)
    message = str(info.value)
    assert "\n" not in message
    assert expected in message
    assert "head.json" in message


def test_missing_texture_is_refused(model_copy):
    _remove_texture_file(model_copy)
    with pytest.raises(ModelError, match="texture") as info:
        load_model(model_copy)
    assert "\n" not in str(info.value)
    assert "texture.png" in str(info.value)


def test_missing_document_and_invalid_json(tmp_path, model_copy):
    with pytest.raises(ModelError, match="no head model"):
        load_model(tmp_path / "nowhere")
    (model_copy / "head.json").write_text("{not json")
    with pytest.raises(ModelError, match="not valid JSON") as info:
        load_model(model_copy)
    assert "\n" not in str(info.value)


def test_model_dir_environment_variable_is_honoured(monkeypatch, model_copy):
    monkeypatch.setenv(MODEL_ENV, str(model_copy))
    assert model_directory() == model_copy
    assert load_model().directory == model_copy.resolve()
    # an explicit path still wins over the environment
    assert model_directory("/elsewhere") == Path("/elsewhere")
    # and it is really the environment's model that is read (a fresh directory: the
    # first one is cached)
    other = model_copy.parent / "model2"
    shutil.copytree(model_copy, other)
    edit_document(other, _set_version)
    monkeypatch.setenv(MODEL_ENV, str(other))
    with pytest.raises(ModelError, match="version"):
        load_model()


def test_packaged_default_model(monkeypatch):
    monkeypatch.delenv(MODEL_ENV, raising=False)
    directory = model_directory()
    assert (directory / "head.json").is_file()
    assert directory.resolve() == packaged_directory().resolve()
    assert load_model().directory == directory.resolve()
