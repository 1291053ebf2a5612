"""Invariants of the icosphere grid, its atlas tables and its nesting."""

import numpy as np
import pytest

import icosphere as ico


def _edges(F):
    E = np.sort(np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]]), axis=1)
    return np.unique(E, axis=0)


@pytest.mark.parametrize("r", range(8))
def test_counts_norms_euler(r):
    V, F = ico.icosphere(r)
    assert V.shape == (10 * 4**r + 2, 3) and V.dtype == np.float64
    assert F.shape == (20 * 4**r, 3) and F.dtype == np.int64
    assert ico.n_vertices(r) == len(V) and ico.n_faces(r) == len(F)
    np.testing.assert_allclose(np.linalg.norm(V, axis=1), 1.0, atol=1e-15)
    assert len(V) - len(_edges(F)) + len(F) == 2
    assert F.min() == 0 and F.max() == len(V) - 1


@pytest.mark.parametrize("r", range(6))
def test_faces_outward_unique_and_valences(r):
    V, F = ico.icosphere(r)
    a, b, c = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
    det = np.einsum("ij,ij->i", a, np.cross(b, c))
    assert det.min() > 0
    assert len(np.unique(np.sort(F, axis=1), axis=0)) == len(F)
    valence = np.bincount(_edges(F).ravel(), minlength=len(V))
    assert (valence == 5).sum() == 12 and set(np.unique(valence)) <= {5, 6} | ({5} if r == 0 else set())
    assert np.array_equal(np.flatnonzero(valence == 5), np.flatnonzero(ico.pentagon_mask(r)))


def test_level0_is_the_icosahedron_with_poles_on_z():
    V, _ = ico.icosphere(0)
    np.testing.assert_allclose(V[10], [0, 0, 1])
    np.testing.assert_allclose(V[11], [0, 0, -1])
    d = np.linalg.norm(V[:, None] - V[None], axis=-1)
    edge = np.sort(d, axis=1)[:, 1]
    np.testing.assert_allclose(edge, edge[0], rtol=1e-12)  # regular icosahedron: one edge length


def test_subdivision_is_midpoint_then_normalise():
    V1, F1 = ico.icosphere(3)
    V2, _ = ico.icosphere(4)
    up = ico.coarsen_index(4)
    np.testing.assert_array_equal(V2[up], V1)  # nesting identity, bit-exact
    # every level-4 vertex that is not a level-3 vertex is the normalised midpoint of a level-3 edge
    E = _edges(F1)
    mid = V1[E[:, 0]] + V1[E[:, 1]]
    mid /= np.linalg.norm(mid, axis=1, keepdims=True)
    new = np.setdiff1d(np.arange(len(V2)), up)
    d = np.linalg.norm(V2[new][:, None] - mid[None], axis=-1).min(axis=1)
    assert d.max() < 1e-14


@pytest.mark.parametrize("r", [0, 1, 3, 5])
def test_pixel_vertex_bijection(r):
    C, H, W = ico.atlas_shape(r)
    assert (C, H, W) == (5, 2**r, 2 ** (r + 1))
    P = ico.pixel_to_vertex(r)
    Q = ico.vertex_to_pixel(r)
    assert P.shape == (C, H, W) and Q.shape == (ico.n_vertices(r), 3)
    assert np.array_equal(np.sort(P.ravel()), np.arange(C * H * W))
    np.testing.assert_array_equal(P[Q[:-2, 0], Q[:-2, 1], Q[:-2, 2]], np.arange(C * H * W))
    np.testing.assert_array_equal(Q[-2:], -1)


def test_chart_c_plus_1_is_chart_c_rotated_72_degrees():
    V, _ = ico.icosphere(3)
    C, H, W = ico.atlas_shape(3)
    ang = 2 * np.pi / 5
    Rz = np.array([[np.cos(ang), -np.sin(ang), 0], [np.sin(ang), np.cos(ang), 0], [0, 0, 1]])
    P = ico.pixel_to_vertex(3)
    np.testing.assert_allclose(V[P[1]].reshape(-1, 3), V[P[0]].reshape(-1, 3) @ Rz.T, atol=1e-14)


@pytest.mark.parametrize("r", [1, 2, 3, 4])
def test_neighbors_ccw_symmetric_and_match_faces(r):
    V, F = ico.icosphere(r)
    N = ico.neighbors(r)
    assert N.shape == (len(V), 6)
    # symmetry: j in N[i] <=> i in N[j]
    rows = np.repeat(np.arange(len(V)), 6)
    cols = N.ravel()
    ok = cols >= 0
    pairs = set(zip(rows[ok].tolist(), cols[ok].tolist()))
    assert all((b, a) in pairs for a, b in pairs)
    assert len(pairs) == 2 * len(_edges(F))
    # CCW: (i, N[i,j], N[i,j+1]) is a face of F with the same orientation
    tri = {tuple(np.roll(f, k)) for f in F.tolist() for k in range(3)}
    for i in range(len(V)):
        ring = [v for v in N[i] if v >= 0]
        for j in range(len(ring)):
            assert (i, ring[j], ring[(j + 1) % len(ring)]) in tri


@pytest.mark.parametrize("r", [1, 2, 3, 4])
def test_neighbors_start_at_plus_w(r):
    C, H, W = ico.atlas_shape(r)
    N = ico.neighbors(r)
    P = ico.pixel_to_vertex(r)
    # ordinary interior pixel (h, w) -> first neighbour is (h, w+1), third is (h+1, w)
    for c, h, w in [(0, 1, 1), (3, H - 2, W - 2), (4, H // 2, H + 1)]:
        if h + 1 < H and w + 1 < W:
            assert N[P[c, h, w], 0] == P[c, h, w + 1]
            assert N[P[c, h, w], 2] == P[c, h + 1, w]
