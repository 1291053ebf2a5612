"""sphparam.mesh: the shared primitives against slow loops, their identities, and the checks they make."""

import math

import numpy as np
import pytest

from sphparam import SphparamError, mesh
from sphparam.testing import igl_icosphere, star, tetrahedron


@pytest.fixture(params=["sphere", "noisy_star"])
def VF(request):
    if request.param == "sphere":
        return igl_icosphere(2)
    V, F = star(level=2)
    return V + 0.02 * np.random.default_rng(0).standard_normal(V.shape), F


def test_face_quantities_match_loops(VF):
    V, F = VF
    N, A2, C, ang = mesh.per_face_normals(V, F), mesh.doublearea(V, F), mesh.face_centroids(V, F), \
        mesh.internal_angles(V, F)
    for f, (a, b, c) in enumerate(F):
        cr = np.cross(V[b] - V[a], V[c] - V[a])
        assert np.allclose(N[f], cr / np.linalg.norm(cr), atol=1e-14)
        assert math.isclose(A2[f], np.linalg.norm(cr), rel_tol=1e-14)
        assert np.allclose(C[f], (V[a] + V[b] + V[c]) / 3, atol=1e-15)
        for j in range(3):
            u, w = V[F[f, (j + 1) % 3]] - V[F[f, j]], V[F[f, (j + 2) % 3]] - V[F[f, j]]
            assert math.isclose(ang[f, j], math.acos(np.dot(u, w) / np.linalg.norm(u) / np.linalg.norm(w)),
                                rel_tol=1e-9)
    assert np.allclose(ang.sum(axis=1), np.pi)
    np.testing.assert_array_equal(mesh.per_face_normals(V, F) * A2[:, None] != 0, mesh.face_cross(V, F) != 0)


def test_vertex_normals_match_loop(VF):
    V, F = VF
    ref = np.zeros_like(V)
    for a, b, c in F:
        cr = np.cross(V[b] - V[a], V[c] - V[a])
        ref[[a, b, c]] += cr
    ref /= np.linalg.norm(ref, axis=1, keepdims=True)
    np.testing.assert_allclose(mesh.per_vertex_normals(V, F), ref, atol=1e-14)


def test_normalize_rows_matches_loop():
    X = np.random.default_rng(1).standard_normal((20, 3))
    X[[3, 7]] = 0.0
    fallback = np.full_like(X, 2.0)
    U, W = mesh.normalize_rows(X), mesh.normalize_rows(X, fallback)
    for i, x in enumerate(X):
        norm = np.linalg.norm(x)
        np.testing.assert_allclose(U[i], x / norm if norm > 0 else np.zeros(3), atol=1e-15)
        np.testing.assert_array_equal(W[i], U[i] if norm > 0 else fallback[i])
    assert not np.shares_memory(U, X)


def test_bbox_normalization_matches_loop_and_normalises(VF):
    V, _ = VF
    V = V * [3.0, 0.5, 1.25] + [10.0, -4.0, 0.3]  # an off-centre box of unequal sides
    centre, scale = mesh.bbox_normalization(V)
    lo = [min(v[k] for v in V) for k in range(3)]
    hi = [max(v[k] for v in V) for k in range(3)]
    np.testing.assert_array_equal(centre, [(a + b) / 2 for a, b in zip(lo, hi)])
    assert math.isclose(scale, math.dist(lo, hi), rel_tol=1e-15)
    Vn = (V - centre) / scale
    np.testing.assert_allclose(Vn.min(axis=0), -Vn.max(axis=0), atol=1e-15)  # bbox centred at the origin
    assert math.isclose(np.linalg.norm(Vn.max(axis=0) - Vn.min(axis=0)), 1.0, rel_tol=1e-15)
    np.testing.assert_allclose(Vn * scale + centre, V, rtol=0, atol=1e-14)
    c8, s8 = mesh.bbox_normalization(V * 8.0)  # a power-of-two scale is exact: the same normalised mesh
    np.testing.assert_array_equal((V * 8.0 - c8) / s8, Vn)
    assert not np.shares_memory(centre, V)


def test_signed_volume_of_a_tetrahedron_and_its_mirror():
    V, F = tetrahedron()  # regular, inscribed in the cube [-1, 1]^3: a third of its volume 8
    assert math.isclose(mesh.signed_volume(V, F), 8 / 3, rel_tol=1e-14)
    assert math.isclose(mesh.signed_volume(V + [10.0, -3.0, 7.0], F), 8 / 3, rel_tol=1e-12)  # any position
    assert math.isclose(mesh.signed_volume(V, F[:, ::-1]), -8 / 3, rel_tol=1e-14)  # faces pointing inwards


def test_edges_and_adjacency_match_loops(VF):
    V, F = VF
    edges = sorted({tuple(sorted((int(f[j]), int(f[(j + 1) % 3])))) for f in F for j in range(3)})
    E = mesh.unique_edges(F)
    assert E.tolist() == [list(e) for e in edges]
    assert len(V) - len(E) + len(F) == 2  # Euler characteristic of a sphere
    assert math.isclose(mesh.mean_edge_length(V, F), np.mean([np.linalg.norm(V[a] - V[b]) for a, b in edges]),
                        rel_tol=1e-12)
    A = mesh.vertex_adjacency(F, len(V))
    assert sorted(zip(*A.nonzero())) == sorted(edges + [(b, a) for a, b in edges])
    Fe, Fv = mesh.face_adjacency(F, len(V), "edge"), mesh.face_adjacency(F, len(V), "vertex")
    sets = [set(f.tolist()) for f in F]
    for i in range(0, len(F), 17):
        assert set(Fe[i].indices) == {j for j in range(len(F)) if j != i and len(sets[i] & sets[j]) == 2}
        assert set(Fv[i].indices) == {j for j in range(len(F)) if j != i and sets[i] & sets[j]}
    U, has = mesh.neighbour_mean_operator(F, len(V))
    assert has.all()
    np.testing.assert_allclose(U @ V, (A @ V) / A.sum(axis=1), atol=1e-15)


def test_taubin_smoothing_keeps_a_sphere_and_moves_no_isolated_vertex():
    V, F = igl_icosphere(2)
    V = np.vstack([V, [[5.0, 5.0, 5.0]]])  # a vertex in no face
    X = mesh.taubin_smoothing(V, F)
    assert X[-1].tolist() == [5.0, 5.0, 5.0]
    assert abs(np.linalg.norm(X[:-1], axis=1) - 1).max() < 0.03  # Taubin: neither shrinks nor inflates much
    np.testing.assert_array_equal(mesh.taubin_smoothing(V, F, iterations=0), V)


def test_checks():
    V, F = igl_icosphere(1)
    with pytest.raises(ValueError, match="F must index vertices"):
        mesh.per_face_normals(V, F + len(V))
    with pytest.raises(ValueError, match="F must index vertices"):
        mesh.per_face_normals(V, F - 1)
    with pytest.raises(ValueError, match="kind must be 'edge' or 'vertex'"):
        mesh.face_adjacency(F, len(V), "corner")
    # shapes libigl would crash on (a flat index list) or misread (quads, 2-D points): refused, in the family
    for bad_V, bad_F in ((V, F.ravel()), (V, np.hstack([F, F[:, :1]])), (V[:, :2], F)):
        with pytest.raises(SphparamError, match=r"V must be \(n, 3\) and F \(m, 3\)"):
            mesh.per_face_normals(bad_V, bad_F)
    assert mesh.per_face_normals(V, F[:0]).shape == (0, 3)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_unique_edges_equals_the_row_unique_of_the_sorted_half_edges(seed):
    """The 1-D key path against the plain definition, on random faces with repeats and degenerate triangles."""
    rng = np.random.default_rng(seed)
    F = rng.integers(0, [5, 40, 100_000][seed], size=(300, 3))
    half = np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]])
    want = np.unique(np.sort(half, axis=1), axis=0)
    got = mesh.unique_edges(F)
    assert got.dtype == np.int64 and np.array_equal(got, want)


def test_unique_edges_of_no_face_is_empty():
    assert mesh.unique_edges(np.zeros((0, 3), dtype=np.int64)).shape == (0, 2)


def test_half_edges_pair_the_two_sides_of_every_edge(VF):
    """Against a loop: half-edge 3f+j runs F[f, j] -> F[f, j+1], and sorted by key the two sides are neighbours."""
    V, F = VF
    start, end, order, keys = mesh.half_edges(F, len(V))
    for f in range(0, len(F), 7):
        for j in range(3):
            assert (start[3 * f + j], end[3 * f + j]) == (F[f, j], F[f, (j + 1) % 3])
    assert np.all(np.diff(keys) >= 0)
    first, second = order[0::2], order[1::2]
    assert np.array_equal(start[first], end[second]) and np.array_equal(end[first], start[second])
    assert np.all(first < second)  # stable: the side seen first comes first
    E = np.stack([keys[0::2] // len(V), keys[0::2] % len(V)], axis=1)
    assert np.array_equal(E, mesh.unique_edges(F))
