"""The spline basis of eq. (1): rendered vertices as fixed combinations of control points.

The surface is the limit of Loop subdivision of the control mesh, a triangular box-spline
(C2 at regular vertices, C1 at extraordinary ones, boundaries as cubic B-spline curves).
``levels`` rounds of subdivision followed by the limit stencil give each rendered vertex
``v_j = sum_i N_ji c_i`` on the limit surface, with ``sum_i N_ji = 1`` (every stencil is an
affine combination), so :func:`spline_basis` returns ``N`` once, as a sparse matrix.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp


@dataclass(frozen=True)
class MeshTopology:
    """Edges of a triangle mesh and how they meet, computed once per subdivision level."""

    edges: np.ndarray  # (E, 2) vertex pairs, lower index first
    triangle_edges: np.ndarray  # (T, 3) edge of (v0,v1), (v1,v2), (v2,v0)
    edge_opposite: np.ndarray  # (E, 2) vertex opposite the edge in its triangles, -1 if none
    boundary_edge: np.ndarray  # (E,) bool

    @classmethod
    def of(cls, triangles: np.ndarray) -> MeshTopology:
        tri = np.asarray(triangles, dtype=np.int64)
        pairs = np.stack([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [2, 0]]], axis=1)
        opposite = tri[:, [2, 0, 1]]
        flat = np.sort(pairs.reshape(-1, 2), axis=1)
        edges, inverse, counts = np.unique(flat, axis=0, return_inverse=True, return_counts=True)
        inverse = inverse.reshape(-1)
        if counts.max(initial=0) > 2:
            bad = edges[np.argmax(counts)]
            raise ValueError(f"non-manifold edge {tuple(bad)} shared by {counts.max()} triangles")
        edge_opposite = np.full((len(edges), 2), -1, dtype=np.int64)
        order = np.argsort(inverse, kind="stable")
        sorted_edges = inverse[order]
        first = np.r_[True, sorted_edges[1:] != sorted_edges[:-1]]
        slot = np.where(first, 0, 1)
        edge_opposite[sorted_edges, slot] = opposite.reshape(-1)[order]
        return cls(
            edges=edges,
            triangle_edges=inverse.reshape(-1, 3),
            edge_opposite=edge_opposite,
            boundary_edge=counts == 1,
        )


def _sparse(rows, cols, vals, shape) -> sp.csr_matrix:
    return sp.csr_matrix(
        (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=shape
    )


def _loop_beta(valence: np.ndarray) -> np.ndarray:
    """Loop's weight of each neighbour of an interior vertex of the given valence."""
    n = np.maximum(valence, 3).astype(float)
    return (5.0 / 8.0 - (3.0 / 8.0 + np.cos(2.0 * np.pi / n) / 4.0) ** 2) / n


def _vertex_stencils(topology: MeshTopology, n_vertices: int, interior_weight, boundary_centre):
    """Rows of a vertex rule: interior vertices mix all neighbours with ``interior_weight``
    each; boundary vertices use their two boundary neighbours (cubic B-spline curve rule)."""
    e = topology.edges
    valence = np.bincount(e.ravel(), minlength=n_vertices)
    b_edges = e[topology.boundary_edge]
    b_valence = np.bincount(b_edges.ravel(), minlength=n_vertices)
    on_boundary = b_valence > 0
    if np.any(b_valence[on_boundary] != 2):
        bad = int(np.flatnonzero(on_boundary & (b_valence != 2))[0])
        raise ValueError(f"vertex {bad} has {b_valence[bad]} boundary edges (expected 2)")
    w = interior_weight(valence)
    # interior vertices: (1 - n w) v + w sum(neighbours)
    interior = ~on_boundary
    ie = e[interior[e[:, 0]] | interior[e[:, 1]]]
    rows, cols, vals = [], [], []
    for a, b in ((0, 1), (1, 0)):
        keep = interior[ie[:, a]]
        rows.append(ie[keep, a])
        cols.append(ie[keep, b])
        vals.append(w[ie[keep, a]])
    centre = np.where(interior, 1.0 - valence * w, boundary_centre)
    verts = np.arange(n_vertices)
    rows.append(verts)
    cols.append(verts)
    vals.append(centre)
    side = (1.0 - boundary_centre) / 2.0
    for a, b in ((0, 1), (1, 0)):
        rows.append(b_edges[:, a])
        cols.append(b_edges[:, b])
        vals.append(np.full(len(b_edges), side))
    return _sparse(rows, cols, vals, (n_vertices, n_vertices))


def subdivide(triangles: np.ndarray, n_vertices: int) -> tuple[sp.csr_matrix, np.ndarray]:
    """One round of Loop subdivision.

    Returns ``S`` with new vertex positions ``S @ old`` (old vertices first, keeping their
    indices, then one vertex per edge) and the refined triangles (4 per old triangle, child
    ``4 t + k`` of triangle ``t``; child 3 is the middle one).
    """
    tri = np.asarray(triangles, dtype=np.int64)
    topo = MeshTopology.of(tri)
    even = _vertex_stencils(topo, n_vertices, _loop_beta, boundary_centre=0.75)
    e, opp = topo.edges, topo.edge_opposite
    ids = np.arange(len(e)) + n_vertices
    interior = ~topo.boundary_edge
    ends = np.where(interior, 3.0 / 8.0, 0.5)
    rows = [ids, ids, ids[interior], ids[interior]]
    cols = [e[:, 0], e[:, 1], opp[interior, 0], opp[interior, 1]]
    vals = [ends, ends, np.full(interior.sum(), 1 / 8), np.full(interior.sum(), 1 / 8)]
    odd = _sparse(rows, cols, vals, (n_vertices + len(e), n_vertices))
    S = sp.vstack([even, odd[n_vertices:]]).tocsr()
    m = topo.triangle_edges + n_vertices  # midpoints of (v0v1), (v1v2), (v2v0)
    v0, v1, v2 = tri.T
    children = np.stack(
        [
            np.stack([v0, m[:, 0], m[:, 2]], axis=1),
            np.stack([m[:, 0], v1, m[:, 1]], axis=1),
            np.stack([m[:, 2], m[:, 1], v2], axis=1),
            np.stack([m[:, 0], m[:, 1], m[:, 2]], axis=1),
        ],
        axis=1,
    ).reshape(-1, 3)
    return S, children


def _limit_weight(valence: np.ndarray) -> np.ndarray:
    beta = _loop_beta(valence)
    n = np.maximum(valence, 3).astype(float)
    return 1.0 / (3.0 / (8.0 * beta) + n)


def limit_stencil(triangles: np.ndarray, n_vertices: int) -> sp.csr_matrix:
    """Positions on the limit surface of the current mesh's vertices (Loop's limit masks;
    boundary vertices take the cubic B-spline limit 1/6, 2/3, 1/6)."""
    topo = MeshTopology.of(triangles)
    return _vertex_stencils(topo, n_vertices, _limit_weight, boundary_centre=2.0 / 3.0)


@dataclass(frozen=True)
class SplineBasis:
    """``N`` of eq. (1) with the refined triangles it renders."""

    N: sp.csr_matrix  # (rendered vertices, control points)
    triangles: np.ndarray  # (T, 3) rendered triangles, indices into the rows of N
    patch: np.ndarray  # (T,) control triangle each rendered triangle lies in


def spline_basis(triangles: np.ndarray, n_control: int, levels: int) -> SplineBasis:
    """Loop-subdivide ``levels`` times and project onto the limit surface (eq. 1).

    Control vertex ``i`` stays vertex ``i`` at every level, so rendered vertex ``i`` is the
    limit point of control point ``i`` (feature points use this).
    """
    tri = np.asarray(triangles, dtype=np.int64)
    N = sp.identity(n_control, format="csr")
    patch = np.arange(len(tri))
    n = n_control
    for _ in range(levels):
        S, tri = subdivide(tri, n)
        N = (S @ N).tocsr()
        n = S.shape[0]
        patch = np.repeat(patch, 4)
    N = (limit_stencil(tri, n) @ N).tocsr()
    N.eliminate_zeros()
    return SplineBasis(N=N, triangles=tri, patch=patch)
