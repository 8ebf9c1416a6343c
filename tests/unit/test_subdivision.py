"""The spline basis N of eq. (1): Loop subdivision limit surface properties."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp
from fapcodec._models.build_generic_head import icosphere

from fapcodec.model.subdivision import MeshTopology, spline_basis, subdivide


def icosahedron() -> tuple[np.ndarray, np.ndarray]:
    """The unsubdivided icosphere the model builder makes its eyeballs from."""
    return icosphere(0)


def grid_strip(rows: int = 3, cols: int = 6, seed: int = 0):
    """An open, non-planar triangulated grid: row 0 is a straight line at y = 0, z = 0."""
    rng = np.random.default_rng(seed)
    ys, xs = np.mgrid[0:rows, 0:cols]
    points = np.stack([xs.ravel() * 10.0, ys.ravel() * 10.0, np.zeros(rows * cols)], axis=1)
    points[cols:, 2] = rng.uniform(-4.0, 4.0, (rows - 1) * cols)  # rows above 0 are bumpy
    index = np.arange(rows * cols).reshape(rows, cols)
    triangles = []
    for r in range(rows - 1):
        for c in range(cols - 1):
            a, b, d, e = index[r, c], index[r, c + 1], index[r + 1, c], index[r + 1, c + 1]
            triangles += [(a, b, e), (a, e, d)]
    return points, np.array(triangles), index


def adjacent_triangle_pairs(triangles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Indices (a, b) of triangles sharing an edge (manifold meshes: at most 2 per edge)."""
    t = np.asarray(triangles)
    edges = np.sort(np.concatenate([t[:, [0, 1]], t[:, [1, 2]], t[:, [2, 0]]]), axis=1)
    owner = np.tile(np.arange(len(t)), 3)
    key = edges[:, 0] * (edges.max() + 1) + edges[:, 1]
    order = np.argsort(key, kind="stable")
    k = key[order]
    same = np.flatnonzero(k[1:] == k[:-1])
    return owner[order][same], owner[order][same + 1]


def normal_angles(vertices: np.ndarray, triangles: np.ndarray, a, b) -> np.ndarray:
    """Angle in degrees between the normals of triangles a and b."""
    v = vertices
    n = np.cross(v[triangles[:, 1]] - v[triangles[:, 0]], v[triangles[:, 2]] - v[triangles[:, 0]])
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    return np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", n[a], n[b]), -1.0, 1.0)))


def linear_basis(triangles: np.ndarray, n_control: int, levels: int) -> sp.csr_matrix:
    """Midpoint (faceted) subdivision with the same vertex order as :func:`spline_basis`:
    the control mesh itself, only cut into more triangles."""
    tri = np.asarray(triangles)
    N = sp.identity(n_control, format="csr")
    n = n_control
    for _ in range(levels):
        edges = MeshTopology.of(tri).edges
        midpoint = sp.csr_matrix(
            (
                np.full(2 * len(edges), 0.5),
                (np.repeat(np.arange(len(edges)), 2), edges.reshape(-1)),
            ),
            shape=(len(edges), n),
        )
        S = sp.vstack([sp.identity(n, format="csr"), midpoint]).tocsr()
        _, tri = subdivide(tri, n)
        N = (S @ N).tocsr()
        n = S.shape[0]
    return N


def patch_smoothness(vertices, triangles, patch, keep) -> tuple[float, float]:
    """99th percentiles of normal angles between adjacent kept triangles, across control
    patches and within one patch."""
    a, b = adjacent_triangle_pairs(triangles)
    both = keep[a] & keep[b]
    a, b = a[both], b[both]
    angles = normal_angles(vertices, triangles, a, b)
    across = patch[a] != patch[b]
    return float(np.percentile(angles[across], 99)), float(np.percentile(angles[~across], 99))


def looks_c1(across: float, within: float) -> bool:
    """A C1 surface bends across patch borders as gently as inside patches; a faceted
    mesh is flat inside a patch and folds at its borders."""
    return across < 2.0 * within and across < 30.0


# --- partition of unity ------------------------------------------------------------------


def test_head_basis_rows_sum_to_one(model):
    N = model.basis.N
    assert N.shape == (N.shape[0], len(model.control_points))
    assert N.shape[0] > len(model.control_points)
    np.testing.assert_allclose(np.asarray(N.sum(axis=1)).ravel(), 1.0, rtol=0, atol=1e-12)


@pytest.mark.parametrize("levels", [0, 1, 2, 3])
def test_icosahedron_basis_rows_sum_to_one(levels):
    vertices, faces = icosahedron()
    basis = spline_basis(faces, len(vertices), levels)
    assert basis.N.shape == (10 * 4**levels + 2, 12)
    assert len(basis.triangles) == 20 * 4**levels
    np.testing.assert_allclose(np.asarray(basis.N.sum(axis=1)).ravel(), 1.0, atol=1e-12)
    # and every weight of a closed mesh's Loop stencils is non-negative (convex hull)
    assert basis.N.data.min() >= 0.0


def test_rendered_vertex_i_is_limit_of_control_point_i(model):
    """Control vertex i stays vertex i: its row of N is the Loop limit mask, centred on i."""
    N = model.basis.N
    used = np.unique(model.triangles)
    rows = N[used]
    centre = np.asarray(rows[np.arange(len(used)), used]).ravel()
    assert np.all(centre == np.asarray(rows.max(axis=1).todense()).ravel())


# --- local support -----------------------------------------------------------------------


def test_moving_one_control_point_moves_only_nearby_vertices(model):
    index = model.feature_points["9.3"]  # nose tip, on the skin
    before = model.neutral_vertices
    moved_points = model.control_points.copy()
    moved_points[index] += np.array([0.0, 0.0, 1.0])
    after = model.basis.N @ moved_points
    shift = np.linalg.norm(after - before, axis=1)
    moved = shift > 0
    assert shift[index] > 0.3  # the limit point follows its control point
    assert np.all(shift <= 1.0 + 1e-12)  # convex weights: nobody moves further than 1 mm
    distance = np.linalg.norm(before - before[index], axis=1)
    assert distance[moved].max() < 40.0
    assert (~moved).mean() > 0.9


def test_moving_one_control_point_affects_only_its_two_ring(model):
    """Exact support: the rows of N that use control point i are the vertices of rendered
    triangles in control triangles touching i or its 1-ring neighbours."""
    index = model.feature_points["9.3"]
    tri = model.triangles
    ring1 = np.unique(tri[np.any(tri == index, axis=1)])
    patches = np.flatnonzero(np.isin(tri, ring1).any(axis=1))
    allowed = np.unique(model.basis.triangles[np.isin(model.basis.patch, patches)])
    users = model.basis.N[:, index].nonzero()[0]
    assert len(users) > 0
    assert np.isin(users, allowed).all()


# --- affine invariance -------------------------------------------------------------------


def test_affine_map_commutes_with_the_basis(model):
    rng = np.random.default_rng(7)
    A = rng.normal(size=(3, 3)) + 3.0 * np.eye(3)
    t = rng.normal(scale=50.0, size=3)
    c = model.control_points
    direct = model.basis.N @ (c @ A.T + t)
    mapped = (model.basis.N @ c) @ A.T + t
    np.testing.assert_allclose(direct, mapped, rtol=0, atol=1e-9)


def test_affine_invariance_on_icosahedron():
    vertices, faces = icosahedron()
    basis = spline_basis(faces, 12, 3)
    rng = np.random.default_rng(3)
    A, t = rng.normal(size=(3, 3)), rng.normal(size=3)
    np.testing.assert_allclose(
        basis.N @ (vertices @ A.T + t), (basis.N @ vertices) @ A.T + t, atol=1e-12
    )


# --- smoothness --------------------------------------------------------------------------


def test_icosahedron_dihedral_angle_halves_per_level():
    vertices, faces = icosahedron()
    worst = []
    for levels in range(5):
        basis = spline_basis(faces, 12, levels)
        a, b = adjacent_triangle_pairs(basis.triangles)
        assert len(a) == 3 * len(basis.triangles) // 2  # closed: every edge has two sides
        worst.append(normal_angles(basis.N @ vertices, basis.triangles, a, b).max())
    worst = np.array(worst)
    # level 0 is the icosahedron itself (up to scale): 180 - 138.19 degrees between faces
    assert worst[0] == pytest.approx(180.0 - 138.1897, abs=0.01)
    ratios = worst[1:] / worst[:-1]
    assert np.all((ratios > 0.4) & (ratios < 0.62)), ratios
    assert worst[-1] < 4.0


def test_icosahedron_limit_points_are_symmetric():
    """All 12 control vertices are alike, so their limit points lie on one sphere."""
    vertices, faces = icosahedron()
    basis = spline_basis(faces, 12, 2)
    radius = np.linalg.norm(basis.N[:12] @ vertices, axis=1)
    np.testing.assert_allclose(radius, radius[0], rtol=1e-12)
    assert radius[0] < np.linalg.norm(vertices[0])  # the limit surface shrinks inwards


@pytest.fixture(scope="module")
def skin_triangles(model):
    return model.rendered_object == model.object_names.index("skin")


def test_head_skin_is_smooth_across_patch_borders(model, skin_triangles):
    basis = model.basis
    across, within = patch_smoothness(
        model.neutral_vertices, basis.triangles, basis.patch, skin_triangles
    )
    assert within > 0.0
    assert looks_c1(across, within), (across, within)


def test_faceted_control_mesh_fails_the_smoothness_test(model, skin_triangles):
    """The same measure on the control mesh itself (midpoint-split) must fail: this is what
    the previous test would see if the basis were not a smooth spline."""
    basis = model.basis
    N = linear_basis(model.triangles, len(model.control_points), model.subdivision_levels)
    assert N.shape == basis.N.shape
    faceted = N @ model.control_points
    across, within = patch_smoothness(faceted, basis.triangles, basis.patch, skin_triangles)
    assert within < 1e-4  # flat inside each control triangle
    assert not looks_c1(across, within), (across, within)


# --- boundaries --------------------------------------------------------------------------


@pytest.mark.parametrize("levels", [1, 2, 3])
def test_open_strip_partition_of_unity_and_boundary_curve(levels):
    points, triangles, index = grid_strip()
    basis = spline_basis(triangles, len(points), levels)
    N = basis.N
    np.testing.assert_allclose(np.asarray(N.sum(axis=1)).ravel(), 1.0, atol=1e-12)

    control_topology = MeshTopology.of(triangles)
    control_boundary = np.unique(control_topology.edges[control_topology.boundary_edge])
    interior_control = np.setdiff1d(np.arange(len(points)), control_boundary)
    assert len(interior_control) == 4  # the middle row without its two ends

    topology = MeshTopology.of(basis.triangles)
    boundary = np.unique(topology.edges[topology.boundary_edge])
    assert len(boundary) > len(control_boundary)
    # boundary vertices are a curve of the boundary polygon alone
    assert N[boundary][:, interior_control].nnz == 0
    # and interior vertices do use the interior control points
    inner = np.setdiff1d(np.arange(N.shape[0]), boundary)
    assert N[inner][:, interior_control].nnz > 0

    # the straight bottom row stays on its line whatever the bumpy rows above do
    rendered = N @ points
    bottom_row = index[0]
    on_bottom = boundary[np.asarray(N[boundary][:, bottom_row].sum(axis=1)).ravel() > 1 - 1e-12]
    assert len(on_bottom) >= 2 ** (levels + 1)
    np.testing.assert_allclose(rendered[on_bottom][:, 1:], 0.0, atol=1e-12)
    # interior rendered vertices feel the bumps
    assert np.abs(rendered[inner, 2]).max() > 0.1


def test_non_manifold_mesh_is_refused():
    points, triangles, _ = grid_strip()
    a, _, e = triangles[0]  # the diagonal a-e already has a triangle on either side
    extra = np.vstack([triangles, [a, e, len(points)]])
    with pytest.raises(ValueError, match="non-manifold"):
        spline_basis(extra, len(points) + 1, 1)
