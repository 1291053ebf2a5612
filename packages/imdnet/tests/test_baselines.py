"""Tests of imdnet.baselines: loop references, invariants, denoising quality, the fandisk reference numbers and
the input checks."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import icosphere
from imdnet.baselines import (
    BASELINES,
    bilateral_normal_filter,
    guided_normal_filter,
    laplacian_smoothing,
    taubin_smoothing,
)
from imdnet.baselines.guided import _guidance_normals, _patches, _radius_neighbourhood
from imdnet.metrics import angular_error
from imdnet.noise import gaussian_normal_noise
from sphparam.mesh import (
    doublearea,
    face_adjacency,
    face_centroids,
    mean_adjacent_distance,
    per_face_normals,
    vertex_update,
)

ALL = [bilateral_normal_filter, guided_normal_filter, taubin_smoothing, laplacian_smoothing]
IDS = ["bnf", "gnf", "taubin", "laplacian"]


# small meshes -----------------------------------------------------------------------------------------------


def noisy_sphere(level: int = 2, b: float = 0.3, seed: int = 0):
    V, F = icosphere.icosphere(level)
    V, F = np.asarray(V, dtype=np.float64), np.asarray(F, dtype=np.int64)
    return gaussian_normal_noise(V, F, b, seed=seed), F, V


def open_noisy_cap(seed: int = 3):
    """A noisy icosphere(2) with the faces below z = -0.3 removed: a boundary and unused vertices."""
    W, F, _ = noisy_sphere(2, 0.3, seed)
    keep = (W[F].mean(axis=1)[:, 2] > -0.3)
    return W, F[keep]


def jittered_plane(k: int = 12, seed: int = 0):
    """A k x k grid in the plane z = 0, jittered within the plane (irregular triangles, all normals +z)."""
    x, y = np.meshgrid(np.arange(k, dtype=float), np.arange(k, dtype=float), indexing="ij")
    V = np.stack([x.ravel(), y.ravel(), np.zeros(k * k)], axis=1)
    inside = (x.ravel() % (k - 1) != 0) & (y.ravel() % (k - 1) != 0)
    V[inside, :2] += np.random.default_rng(seed).uniform(-0.25, 0.25, size=(int(inside.sum()), 2))
    idx = np.arange(k * k).reshape(k, k)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    F = np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])
    return V, F


def subdivided_cube(levels: int = 4, height: float = 2.0):
    """The box [-1, 1]^2 x [-height/2, height/2], each side split into 2 triangles then midpoint-subdivided
    ``levels`` times."""
    import trimesh

    m = trimesh.creation.box(extents=(2.0, 2.0, height))
    for _ in range(levels):
        m = m.subdivide()
    return np.asarray(m.vertices, dtype=np.float64), np.asarray(m.faces, dtype=np.int64)


def volume(V, F) -> float:
    return float(np.einsum("ij,ij->i", V[F[:, 0]], np.cross(V[F[:, 1]], V[F[:, 2]])).sum() / 6.0)


# slow loop references -------------------------------------------------------------------------------------


def ref_normal_area_centroid(V, F):
    N, A, C = [], [], []
    for a, b, c in F.tolist():
        x = np.cross(V[b] - V[a], V[c] - V[a])
        N.append(x / np.linalg.norm(x))
        A.append(0.5 * np.linalg.norm(x))
        C.append((V[a] + V[b] + V[c]) / 3.0)
    return np.array(N), np.array(A), np.array(C)


def ref_rings(F):
    """Vertex ring (faces sharing a vertex, the face excluded) and edge neighbours of every face."""
    faces_of = {}
    for f, tri in enumerate(F.tolist()):
        for v in tri:
            faces_of.setdefault(v, []).append(f)
    ring, edge = [], []
    for f, tri in enumerate(F.tolist()):
        r = sorted({g for v in tri for g in faces_of[v]} - {f})
        ring.append(r)
        edge.append([g for g in r if len(set(tri) & set(F[g].tolist())) == 2])
    return ring, edge, faces_of


def ref_mean_edge_centroid_distance(C, edge):
    d = [np.linalg.norm(C[f] - C[g]) for f in range(len(C)) for g in edge[f]]
    return sum(d) / len(d)


def ref_vertex_update(V, F, N, iterations):
    X = V.copy()
    _, _, faces_of = ref_rings(F)
    for _ in range(iterations):
        C = np.array([X[tri].mean(axis=0) for tri in F.tolist()])
        Y = X.copy()
        for v, fs in faces_of.items():
            s = np.zeros(3)
            for f in fs:
                s += N[f] * np.dot(N[f], C[f] - X[v])
            Y[v] = X[v] + s / len(fs)
        X = Y
    return X


def ref_bnf(V, F, sigma_s=0.35, normal_iters=20, vertex_iters=10):
    N, A, C = ref_normal_area_centroid(V, F)
    ring, edge, _ = ref_rings(F)
    sigma_c = ref_mean_edge_centroid_distance(C, edge)
    for _ in range(normal_iters):
        M = np.zeros_like(N)
        for i in range(len(F)):
            s = np.zeros(3)
            for j in ring[i]:
                ws = math.exp(-np.sum((C[i] - C[j]) ** 2) / (2 * sigma_c**2))
                wr = math.exp(-np.sum((N[i] - N[j]) ** 2) / (2 * sigma_s**2))
                s += A[j] * ws * wr * N[j]
            M[i] = s / np.linalg.norm(s)
        N = M
    return ref_vertex_update(V, F, N, vertex_iters)


def ref_guidance(V, F):
    """Guidance normals of GNF by the definitions, face by face."""
    N, A, _ = ref_normal_area_centroid(V, F)
    ring, _, _ = ref_rings(F)
    edge_faces = {}
    for f, tri in enumerate(F.tolist()):
        for j in range(3):
            key = tuple(sorted((tri[j], tri[(j + 1) % 3])))
            edge_faces.setdefault(key, []).append(f)
    m = len(F)
    H, mean = np.zeros(m), np.zeros((m, 3))
    for k in range(m):
        patch = set(ring[k]) | {k}
        D = max((np.linalg.norm(N[a] - N[b]) for a in patch for b in patch), default=0.0)
        phi = [np.linalg.norm(N[fs[0]] - N[fs[1]]) for fs in edge_faces.values()
               if len(fs) == 2 and fs[0] in patch and fs[1] in patch]
        R = max(phi) / (1e-9 + sum(phi)) if phi else 0.0  # the authors' ε
        H[k] = D * R
        s = sum(A[j] * N[j] for j in patch)
        mean[k] = s / np.linalg.norm(s)
    G = np.zeros((m, 3))
    for i in range(m):
        best = min(sorted(set(ring[i]) | {i}), key=lambda k: (H[k], k))
        G[i] = mean[best]
    return G


def ref_radius_neighbours(C, ring, radius):
    """Breadth-first search over vertex-adjacent faces, restricted to the ball of ``radius`` around each face."""
    out = []
    for i in range(len(C)):
        seen, queue, found = {i}, [i], []
        while queue:
            f = queue.pop(0)
            found.append(f)
            for g in ring[f]:
                if g not in seen:
                    seen.add(g)
                    if np.linalg.norm(C[i] - C[g]) <= radius:
                        queue.append(g)
        out.append(found)
    return out


def ref_gnf(V, F, radius=2.0, sigma_r=0.35, normal_iters=20, vertex_iters=10):
    X = V.copy()
    ring, edge, _ = ref_rings(F)
    _, _, C0 = ref_normal_area_centroid(X, F)
    nbrs = ref_radius_neighbours(C0, ring, radius * ref_mean_edge_centroid_distance(C0, edge))
    for _ in range(normal_iters):
        N, A, C = ref_normal_area_centroid(X, F)
        sigma_s = ref_mean_edge_centroid_distance(C, edge)
        G = ref_guidance(X, F)
        M = np.zeros_like(N)
        for i in range(len(F)):
            s = np.zeros(3)
            for j in nbrs[i]:
                ws = math.exp(-np.sum((C[i] - C[j]) ** 2) / (2 * sigma_s**2))
                wr = math.exp(-np.sum((G[i] - G[j]) ** 2) / (2 * sigma_r**2))
                s += A[j] * ws * wr * N[j]
            M[i] = s / np.linalg.norm(s)
        X = ref_vertex_update(X, F, M, vertex_iters)
    return X


def ref_cot_step(V, F, lamb):
    """One explicit Laplacian step with cotangent weights clamped at 0 and normalised per vertex."""
    n = len(V)
    W = np.zeros((n, n))
    for tri in F.tolist():
        for j in range(3):
            o, a, b = tri[j], tri[(j + 1) % 3], tri[(j + 2) % 3]  # the angle at o faces the edge (a, b)
            u, v = V[a] - V[o], V[b] - V[o]
            cot = np.dot(u, v) / np.linalg.norm(np.cross(u, v))
            W[a, b] += 0.5 * cot
            W[b, a] += 0.5 * cot
    negative = int(np.count_nonzero(W < 0))
    W = np.maximum(W, 0.0)
    X = V.copy()
    for i in range(n):
        X[i] = V[i] + lamb * (W[i] @ V / W[i].sum() - V[i])
    return X, negative


# loop references vs the vectorised code -------------------------------------------------------------------


@pytest.mark.parametrize("mesh", ["sphere", "open"])
def test_vertex_update_matches_loop(mesh):
    V, F = (noisy_sphere()[:2]) if mesh == "sphere" else open_noisy_cap()
    N = np.random.default_rng(1).normal(size=(len(F), 3))
    N /= np.linalg.norm(N, axis=1, keepdims=True)
    X = vertex_update(V, F, N, 3)
    np.testing.assert_allclose(X, ref_vertex_update(V, F, N, 3), rtol=0, atol=1e-12)
    assert np.abs(X - V).max() > 0.01  # the update did move the vertices


@pytest.mark.parametrize("mesh", ["sphere", "open"])
def test_bnf_matches_loop(mesh):
    V, F = (noisy_sphere()[:2]) if mesh == "sphere" else open_noisy_cap()
    for ni, vi in [(1, 1), (2, 3)]:
        X = bilateral_normal_filter(V, F, normal_iters=ni, vertex_iters=vi)
        np.testing.assert_allclose(X, ref_bnf(V, F, 0.35, ni, vi), rtol=0, atol=1e-12)


@pytest.mark.parametrize("mesh", ["sphere", "open"])
def test_gnf_guidance_matches_loop(mesh):
    V, F = (noisy_sphere()[:2]) if mesh == "sphere" else open_noisy_cap()
    n = len(V)
    N, A = per_face_normals(V, F), 0.5 * doublearea(V, F)
    G = _guidance_normals(N, A, _patches(face_adjacency(F, n, "vertex"), face_adjacency(F, n, "edge")))
    G_ref = ref_guidance(V, F)
    np.testing.assert_allclose(G, G_ref, rtol=0, atol=1e-12)
    # the guidance is not just the mean of the face's own patch: some faces pick a neighbour's patch
    assert np.count_nonzero(np.abs(G - N).max(axis=1) > 1e-3) > 0.5 * len(F)


def test_radius_neighbourhood_is_connected_within_the_ball():
    V, F = subdivided_cube(3, height=0.1)  # a thin plate: the ball around a face reaches the other side
    n = len(V)
    ring, edge = face_adjacency(F, n, "vertex"), face_adjacency(F, n, "edge")
    C = face_centroids(V, F)
    r = 2.0 * mean_adjacent_distance(C, edge)
    got = _radius_neighbourhood(C, ring, r)
    ref = ref_radius_neighbours(C, ref_rings(F)[0], r)
    assert [sorted(got.indices[got.indptr[i]:got.indptr[i + 1]].tolist()) for i in range(len(F))] == \
        [sorted(x) for x in ref]
    in_ball = np.linalg.norm(C[:, None] - C[None], axis=2) <= r
    assert got.nnz < np.count_nonzero(in_ball)  # faces across the plate are in the ball but not reached


@pytest.mark.parametrize("mesh", ["sphere", "open"])
def test_gnf_matches_loop(mesh):
    V, F = (noisy_sphere()[:2]) if mesh == "sphere" else open_noisy_cap()
    X = guided_normal_filter(V, F, normal_iters=2, vertex_iters=2)
    np.testing.assert_allclose(X, ref_gnf(V, F, 2.0, 0.35, 2, 2), rtol=0, atol=1e-12)


def test_uniform_laplacian_step_is_neighbour_mean():
    V, F = open_noisy_cap()
    X = laplacian_smoothing(V, F, iterations=1, lamb=1.0, weights="uniform")
    nbrs = {}
    for tri in F.tolist():
        for j in range(3):
            nbrs.setdefault(tri[j], set()).update((tri[(j + 1) % 3], tri[(j + 2) % 3]))
    expected = V.copy()  # vertices in no face stay put
    for v, s in nbrs.items():
        expected[v] = V[sorted(s)].mean(axis=0)
    np.testing.assert_allclose(X, expected, rtol=0, atol=1e-14)


def test_cotangent_step_matches_loop_with_clamping():
    V, F, _ = noisy_sphere(2, b=0.6, seed=2)
    X = laplacian_smoothing(V, F, iterations=1, lamb=0.5, weights="cotangent")
    X_ref, negative = ref_cot_step(V, F, 0.5)
    assert negative > 0  # obtuse triangles: the clamping is exercised
    np.testing.assert_allclose(X, X_ref, rtol=0, atol=1e-12)


# invariants -----------------------------------------------------------------------------------------------


@pytest.mark.parametrize("fn", ALL, ids=IDS)
def test_plane_stays_flat(fn):
    V, F = jittered_plane()
    X = fn(V, F)
    assert np.abs(X[:, 2]).max() < 1e-12
    if fn in (bilateral_normal_filter, guided_normal_filter):  # all normals agree: nothing moves
        np.testing.assert_allclose(X, V, rtol=0, atol=1e-12)


@pytest.mark.parametrize("fn", [bilateral_normal_filter, guided_normal_filter], ids=["bnf", "gnf"])
def test_cube_faces_stay_flat(fn):
    V, F = subdivided_cube(4)  # edge length 0.125
    X = fn(V, F)
    axis = np.argmax(np.abs(V), axis=1)
    inner = np.sort(np.abs(V), axis=1)[:, 1] < 0.5  # at least 4 edge lengths away from the cube's edges
    deviation = np.abs(np.abs(X[np.arange(len(V)), axis]) - 1.0)[inner]  # measured: 4e-5 (bnf), 2.4e-4 (gnf)
    assert deviation.max() < 1e-3


@pytest.mark.parametrize("fn", ALL, ids=IDS)
def test_noise_free_sphere_changes_little(fn):
    V, F = icosphere.icosphere(4)
    X = fn(V, F)
    edge = float(np.linalg.norm(V[F[:, 0]] - V[F[:, 1]], axis=1).mean())
    assert angular_error(X, V, F) < 0.5  # measured: 0.18 (bnf), 0.23 (gnf), 0.18 (taubin), 0.36 (laplacian)
    if fn in (bilateral_normal_filter, guided_normal_filter, taubin_smoothing):
        assert np.abs(X - V).max() < 0.1 * edge  # laplacian shrinks the sphere by design (0.2 edge lengths)


@pytest.mark.parametrize("fn", ALL, ids=IDS)
def test_rigid_motion_equivariance(fn):
    V, F, _ = noisy_sphere(3, seed=4)
    R = Rotation.random(random_state=7).as_matrix()
    t = np.array([0.3, -0.2, 0.5])
    np.testing.assert_allclose(fn(V @ R.T + t, F), fn(V, F) @ R.T + t, rtol=0, atol=1e-10)


@pytest.mark.parametrize("fn", ALL, ids=IDS)
def test_scale_equivariance(fn):
    V, F, _ = noisy_sphere(2, seed=5)
    np.testing.assert_allclose(fn(2.5 * V, F), 2.5 * fn(V, F), rtol=0, atol=1e-10)


@pytest.mark.parametrize(("fn", "kwargs"), [
    (bilateral_normal_filter, {"normal_iters": 0, "vertex_iters": 0}),
    (bilateral_normal_filter, {"normal_iters": 0}),  # the unfiltered normals are already matched
    (guided_normal_filter, {"normal_iters": 0}),
    (guided_normal_filter, {"vertex_iters": 0}),
    (taubin_smoothing, {"iterations": 0}),
    (laplacian_smoothing, {"iterations": 0}),
])
def test_zero_iterations_return_a_copy(fn, kwargs):
    V, F, _ = noisy_sphere()
    X = fn(V, F, **kwargs)
    np.testing.assert_allclose(X, V, rtol=0, atol=1e-14)
    assert not np.shares_memory(X, V)
    X[:] = 0.0
    assert np.abs(V).max() > 0


@pytest.mark.parametrize("fn", ALL, ids=IDS)
def test_inputs_not_modified(fn):
    V, F, _ = noisy_sphere()
    V0, F0 = V.copy(), F.copy()
    V.setflags(write=False)
    F.setflags(write=False)
    X = fn(V, F)
    assert X.dtype == np.float64 and X.shape == V.shape and X.flags.writeable
    np.testing.assert_array_equal(V, V0)
    np.testing.assert_array_equal(F, F0)


@pytest.mark.parametrize("fn", ALL, ids=IDS)
def test_other_dtypes_are_coerced(fn):
    V, F, _ = noisy_sphere()
    np.testing.assert_allclose(fn(V.astype(np.float32), F.astype(np.int32)), fn(V.astype(np.float32).astype(
        np.float64), F), rtol=0, atol=1e-12)


def test_baselines_registry():
    assert BASELINES == {"bnf": bilateral_normal_filter, "gnf": guided_normal_filter, "taubin": taubin_smoothing,
                         "laplacian": laplacian_smoothing}


# denoising quality ----------------------------------------------------------------------------------------


@pytest.mark.parametrize(("fn", "factor"), [
    (bilateral_normal_filter, 0.1), (guided_normal_filter, 0.1), (taubin_smoothing, 0.35), (laplacian_smoothing, 0.1),
])
def test_denoises_noisy_sphere(fn, factor):
    W, F, V = noisy_sphere(4, b=0.3, seed=1)
    before = angular_error(W, V, F)  # about 27 degrees
    # measured after: bnf 1.57, gnf 1.40, taubin 6.15, laplacian 1.76
    assert angular_error(fn(W, F), V, F) < factor * before


def test_taubin_shrinks_much_less_than_laplacian():
    W, F, _ = noisy_sphere(3, b=0.3, seed=1)
    v0 = volume(W, F)
    taubin, laplace = volume(taubin_smoothing(W, F), F) - v0, volume(laplacian_smoothing(W, F), F) - v0
    assert laplace < -0.1 * v0  # measured: -15.6 % (cotangent), -0.9 % change for taubin
    assert abs(taubin) < 0.1 * abs(laplace)
    uniform = volume(laplacian_smoothing(W, F, weights="uniform"), F) - v0
    assert abs(taubin) < 0.1 * abs(uniform)


# the reference numbers of the issue -----------------------------------------------------------------------


@pytest.fixture(scope="module")
def fandisk():
    """``fandisk_like(6000)``: 6094 vertices (the classic fandisk has 6475), Gaussian noise b = 0.3, seed 0."""
    from imdnet.shapes import fandisk_like

    V, F = fandisk_like(6000)
    return gaussian_normal_noise(V, F, 0.3, seed=0), F, V


@pytest.mark.slow
def test_fandisk_reference_errors(fandisk):
    # Reference C++ results (the GNF authors' code) on the classic fandisk with b = 0.3: BNF 3.4-3.5 degrees,
    # GNF 2.5-2.9 degrees mean face-normal error. Our shape is fandisk-like, not the real fandisk. Measured here,
    # published defaults, seed 0: noisy 26.95, BNF 3.545, GNF 3.043 (seeds 0-4: BNF 3.21-3.55, GNF 2.77-3.07;
    # fandisk_like(6500), 6981 vertices: BNF 3.20, GNF 2.68). Every value lies within 0.2 degrees of the
    # reference intervals, so the windows below are the intervals widened by 0.25 (the goal was 0.5).
    W, F, V = fandisk
    noisy = angular_error(W, V, F)
    e_bnf = angular_error(bilateral_normal_filter(W, F), V, F)
    e_gnf = angular_error(guided_normal_filter(W, F), V, F)
    assert 3.4 - 0.25 <= e_bnf <= 3.5 + 0.25, e_bnf
    assert 2.5 - 0.25 <= e_gnf <= 2.9 + 0.25, e_gnf
    assert e_gnf < e_bnf - 0.2  # guidance helps at the creases
    assert e_gnf < 0.15 * noisy


# input checks: one pytest.raises per validator --------------------------------------------------------------


@pytest.mark.parametrize("fn", ALL, ids=IDS)
def test_rejects_non_numeric_V(fn):
    V, F, _ = noisy_sphere()
    with pytest.raises(TypeError, match="V must be"):
        fn(V.astype(bool), F)
    with pytest.raises(TypeError, match="V must be"):
        fn(V.astype(complex), F)


@pytest.mark.parametrize("fn", ALL, ids=IDS)
def test_rejects_bad_V_shape(fn):
    V, F, _ = noisy_sphere()
    with pytest.raises(ValueError, match=r"V must be \(n, 3\) with n > 0, got \(162, 2\)"):
        fn(V[:, :2], F)
    with pytest.raises(ValueError, match="V must be"):
        fn(np.zeros((0, 3)), F)


@pytest.mark.parametrize("fn", ALL, ids=IDS)
def test_rejects_non_finite_V(fn):
    V, F, _ = noisy_sphere()
    V[5, 1] = np.nan
    with pytest.raises(ValueError, match="V must be finite, got NaN or inf in 1 of 162 rows"):
        fn(V, F)


@pytest.mark.parametrize("fn", ALL, ids=IDS)
def test_rejects_non_integer_F(fn):
    V, F, _ = noisy_sphere()
    with pytest.raises(TypeError, match="F must be"):
        fn(V, F.astype(np.float64))


@pytest.mark.parametrize("fn", ALL, ids=IDS)
def test_rejects_bad_F_shape(fn):
    V, _, _ = noisy_sphere()
    with pytest.raises(ValueError, match=r"F must be \(m, 3\) with m > 0, got \(120, 4\)"):
        fn(V, np.zeros((120, 4), dtype=np.int64))


@pytest.mark.parametrize("fn", ALL, ids=IDS)
@pytest.mark.parametrize("bad", [-1, 162])
def test_rejects_out_of_range_F(fn, bad):
    V, F, _ = noisy_sphere()
    F = F.copy()
    F[3, 1] = bad  # igl would crash the process on these
    with pytest.raises(ValueError, match="F must index vertices 0..161"):
        fn(V, F)


@pytest.mark.parametrize(("fn", "name"), [
    (bilateral_normal_filter, "sigma_s"), (bilateral_normal_filter, "sigma_c"),
    (guided_normal_filter, "radius"), (guided_normal_filter, "sigma_r"),
    (taubin_smoothing, "lamb"), (laplacian_smoothing, "lamb"),
])
@pytest.mark.parametrize(("value", "error"), [(0.0, ValueError), (-0.3, ValueError), (math.inf, ValueError),
                                              ("0.3", TypeError), (True, TypeError)])
def test_rejects_bad_positive_parameter(fn, name, value, error):
    V, F, _ = noisy_sphere()
    with pytest.raises(error, match=name):
        fn(V, F, **{name: value})


@pytest.mark.parametrize(("fn", "name"), [
    (bilateral_normal_filter, "normal_iters"), (bilateral_normal_filter, "vertex_iters"),
    (guided_normal_filter, "normal_iters"), (guided_normal_filter, "vertex_iters"),
    (taubin_smoothing, "iterations"), (laplacian_smoothing, "iterations"),
])
@pytest.mark.parametrize(("value", "error"), [(-1, ValueError), (2.0, TypeError), (False, TypeError)])
def test_rejects_bad_iteration_count(fn, name, value, error):
    V, F, _ = noisy_sphere()
    with pytest.raises(error, match=name):
        fn(V, F, **{name: value})


@pytest.mark.parametrize(("mu", "error"), [(-0.5, ValueError), (0.3, ValueError), (math.nan, ValueError),
                                           ("-0.53", TypeError), (False, TypeError)])
def test_taubin_rejects_bad_mu(mu, error):
    V, F, _ = noisy_sphere()
    with pytest.raises(error, match="mu must be"):
        taubin_smoothing(V, F, lamb=0.5, mu=mu)


@pytest.mark.parametrize(("weights", "error"), [("cot", ValueError), (None, TypeError)])
def test_laplacian_rejects_bad_weights(weights, error):
    V, F, _ = noisy_sphere()
    with pytest.raises(error, match="weights must be one of"):
        laplacian_smoothing(V, F, weights=weights)
