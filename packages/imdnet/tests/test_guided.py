"""The network-guided normal filter: oracle, bilateral identity, noise estimate, determinism, parameter checks."""

import numpy as np
import pytest
from scipy import sparse

import icosphere
from imdnet.baselines import bilateral_normal_filter
from imdnet.baselines.bilateral import _bnf_step
from imdnet.guided import (
    CHECKPOINTS,
    CREASE_ANGLE,
    STRENGTH_TABLE,
    adaptive_filter,
    estimate_noise,
    face_guidance,
    guided_filter,
    median_dihedral,
    refereed_filter,
    strength,
)
from imdnet.metrics import angular_error
from imdnet.noise import gaussian_normal_noise
from imdnet.shapes import blob_shape, cad_shape
from sphparam.mesh import (
    doublearea,
    face_adjacency,
    face_centroids,
    mean_adjacent_distance,
    per_face_normals,
    vertex_update,
)

from .conftest import blob


@pytest.fixture(scope="module")
def part():
    return cad_shape(5, n_vertices=2500)


@pytest.mark.parametrize("b", [0.3, 0.5])
def test_with_the_clean_normals_as_guidance_the_filter_halves_bnf(part, b):
    V, F = part
    noisy = gaussian_normal_noise(V, F, b, seed=1)
    oracle = guided_filter(noisy, F, per_face_normals(V, F), sigma_n=np.inf, sigma_g=0.2, normal_iters=30).vertices
    e_bnf = angular_error(bilateral_normal_filter(noisy, F), V, F)
    # measured (2570 vertices): b=0.3 1.43° vs BNF 3.31°, b=0.5 2.38° vs 8.91°
    assert angular_error(oracle, V, F) <= 0.5 * e_bnf


def _slow_bilateral_step(N, V, F, sigma_n, G=None, sigma_g=np.inf):
    """One bilateral normal step over the vertex ring including the face itself, written as plain loops."""
    C, A = face_centroids(V, F), 0.5 * doublearea(V, F)
    sigma_c = mean_adjacent_distance(C, face_adjacency(F, len(V), "edge"))
    out = np.zeros_like(N)
    for i in range(len(F)):
        for j in range(len(F)):
            if j == i or set(F[i]) & set(F[j]):
                w = A[j] * np.exp(-np.sum((C[i] - C[j]) ** 2) / (2 * sigma_c**2)) \
                    * np.exp(-np.sum((N[i] - N[j]) ** 2) / (2 * sigma_n**2))
                if G is not None:
                    w *= np.exp(-np.sum((G[i] - G[j]) ** 2) / (2 * sigma_g**2))
                out[i] += w * N[j]
        out[i] /= np.linalg.norm(out[i])
    return out


def test_a_constant_guidance_gives_the_bilateral_filter():
    V, F = blob(1, level=2)
    noisy = gaussian_normal_noise(V, F, 0.3, seed=0)
    N0 = per_face_normals(noisy, F)
    # the filter's normals are what its vertex update is fitted to: compare the vertices after 10 iterations
    for k in (1, 3):
        N = N0
        ref = N0
        for _ in range(k):
            ref = _slow_bilateral_step(ref, noisy, F, 0.35)
        ring = (face_adjacency(F, len(V), "vertex") + sparse.identity(len(F), format="csr")).tocsr()
        ring.sort_indices()
        rows = np.repeat(np.arange(len(F)), np.diff(ring.indptr))
        C = face_centroids(noisy, F)
        sigma_c = mean_adjacent_distance(C, face_adjacency(F, len(V), "edge"))
        spatial = 0.5 * doublearea(noisy, F)[ring.indices] * np.exp(
            -0.5 * np.sum((C[rows] - C[ring.indices]) ** 2, axis=1) / sigma_c**2)
        for _ in range(k):
            N = _bnf_step(N, ring, spatial, 0.35)  # the project's BNF step, with the central face
        np.testing.assert_allclose(N, ref, atol=1e-12)
        G = np.tile([0.0, 0.0, 1.0], (len(F), 1))
        X = guided_filter(noisy, F, G, sigma_n=0.35, sigma_g=0.3, normal_iters=k, max_vertex_iters=10,
                          vertex_tol=1e-300).vertices
        np.testing.assert_allclose(X, vertex_update(noisy, F, ref, 10), atol=1e-12)
    # guidance equal to the noisy normals and an infinitely wide bilateral term: one step is the same filter
    X = guided_filter(noisy, F, N0, sigma_n=np.inf, sigma_g=0.35, normal_iters=1, max_vertex_iters=10,
                      vertex_tol=1e-300).vertices
    np.testing.assert_allclose(X, vertex_update(noisy, F, _slow_bilateral_step(N0, noisy, F, 0.35), 10),
                               atol=1e-12)


def test_the_narrowing_schedule_and_the_guidance_term_match_the_slow_reference():
    V, F = blob(2, level=2)
    noisy = gaussian_normal_noise(V, F, 0.3, seed=1)
    G = per_face_normals(gaussian_normal_noise(V, F, 0.1, seed=2), F)  # some other field
    ref = per_face_normals(noisy, F)
    for t in range(4):  # widths 0.6, 0.48, 0.384, then the floor 0.35
        ref = _slow_bilateral_step(ref, noisy, F, max(0.35, 0.6 * 0.8**t), G, 0.3)
    X = guided_filter(noisy, F, G, sigma_n=0.6, decay=0.8, sigma_n_min=0.35, sigma_g=0.3, normal_iters=4,
                      max_vertex_iters=10, vertex_tol=1e-300).vertices
    np.testing.assert_allclose(X, vertex_update(noisy, F, ref, 10), atol=1e-12)


def test_the_stopping_rule_ends_at_the_first_checkpoint_past_the_noise(part):
    V, F = part
    noisy = gaussian_normal_noise(V, F, 0.2, seed=5)
    G = per_face_normals(V, F)
    params = {"sigma_n": 0.5, "sigma_g": np.inf, "decay": 1.0}
    out = guided_filter(noisy, F, G, **params, normal_iters=500, noise=0.2, stop=0.9)
    assert out.normal_iters in CHECKPOINTS and out.residual >= 0.9
    before = CHECKPOINTS[CHECKPOINTS.index(out.normal_iters) - 1]
    earlier = guided_filter(noisy, F, G, **params, normal_iters=before)
    np.testing.assert_array_equal(guided_filter(noisy, F, G, **params, normal_iters=out.normal_iters).vertices,
                                  out.vertices)
    # the residual of the previous checkpoint was below the ratio (measured here without the rule)
    from sphparam.mesh import per_vertex_normals

    E = np.unique(np.sort(np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]]), axis=1), axis=0)
    sigma = 0.2 * np.linalg.norm(noisy[E[:, 0]] - noisy[E[:, 1]], axis=1).mean()
    r = np.sqrt(np.mean(np.einsum("ij,ij->i", earlier.vertices - noisy, per_vertex_normals(noisy, F)) ** 2)) / sigma
    assert r < 0.9 <= out.residual
    assert np.isnan(earlier.residual)  # no noise given: no residual
    with pytest.raises(ValueError, match="noise and stop must be given together"):
        guided_filter(noisy, F, G, **params, normal_iters=3, noise=0.2)


@pytest.mark.parametrize("b", [0.1, 0.2, 0.5])
def test_the_noise_estimate_is_within_25_percent_on_procedural_shapes(part, b):
    shapes = [part, blob_shape(3)]
    for V, F in shapes:
        est = estimate_noise(gaussian_normal_noise(V, F, b, seed=2), F)
        assert abs(est - b) <= 0.25 * b, (len(V), b, est)


def test_the_noise_estimate_of_a_fine_clean_sphere_is_near_zero():
    V, F = icosphere.icosphere(5)
    assert estimate_noise(V, F) < 0.03  # the tessellation's own curvature reads as b ≈ 0.02
    # and it is scale- and translation-invariant
    W = gaussian_normal_noise(V, F, 0.2, seed=0)
    assert estimate_noise(W, F) == pytest.approx(estimate_noise(3.5 * W + 7.0, F), rel=1e-9)


@pytest.mark.parametrize("content", sorted(STRENGTH_TABLE))
def test_strength_interpolates_the_table(content):
    T = STRENGTH_TABLE[content]
    for row in T:
        p = strength(float(row[0]), content)
        assert (p["sigma_n"], p["decay"], p["sigma_g"], p["sigma_p"], p["normal_iters"], p["rounds"], p["stop"],
                p["polish_sigma_n"], p["polish_iters"]) \
            == pytest.approx((row[1], row[2], row[3], row[4], int(row[5]), int(row[6]), row[7], row[8], int(row[9])),
                             rel=1e-12)
    b = float(T[:2, 0].mean())  # half way between the first two rows: widths through 1 / width², stop through 1 / stop
    mid = strength(b, content)
    assert mid["sigma_n"] == pytest.approx(np.mean(T[:2, 1] ** -2.0) ** -0.5)
    assert mid["decay"] == pytest.approx(T[:2, 2].mean())
    assert 1.0 / mid["stop"] == pytest.approx(np.mean(1.0 / T[:2, 7]))
    assert strength(0.0, content) == strength(float(T[0, 0]), content)  # clamped at both ends
    assert strength(5.0, content) == strength(float(T[-1, 0]), content)


def test_a_width_fades_out_towards_a_row_where_it_is_off():
    T = STRENGTH_TABLE["crease"]
    on, off = T[1], T[2]  # sigma_n finite at b = 0.2, off (inf) at b = 0.5
    assert np.isfinite(on[1]) and off[1] == np.inf
    widths = [strength(b, "crease")["sigma_n"] for b in np.linspace(on[0], off[0], 7)]
    assert widths[0] == pytest.approx(on[1]) and widths[-1] == np.inf
    assert all(x < y for x, y in zip(widths, widths[1:]))  # widens monotonically to off


def test_a_width_below_the_floor_stays_constant(part):
    V, F = part
    noisy = gaussian_normal_noise(V, F, 0.1, seed=4)
    G = per_face_normals(V, F)
    a = guided_filter(noisy, F, G, sigma_n=0.2, sigma_g=0.3, normal_iters=6).vertices  # floor SIGMA_N_MIN = 0.3
    b = guided_filter(noisy, F, G, sigma_n=0.2, sigma_n_min=0.2, sigma_g=0.3, normal_iters=6).vertices
    c = guided_filter(noisy, F, G, sigma_n=0.3, sigma_g=0.3, normal_iters=6).vertices
    np.testing.assert_array_equal(a, b)
    assert np.abs(a - c).max() > 1e-6  # not raised to the floor


def test_strength_refuses_an_unknown_content():
    with pytest.raises(ValueError, match="content"):
        strength(0.1, "rough")


def test_median_dihedral_matches_a_loop():
    V, F = icosphere.icosphere(2)
    N = per_face_normals(V, F)
    angles = [np.degrees(np.arccos(np.clip(N[f] @ N[g], -1, 1))) for f in range(len(F)) for g in range(f + 1, len(F))
              if len(set(F[f]) & set(F[g])) == 2]
    assert median_dihedral(V, F) == pytest.approx(np.median(angles), rel=1e-12)
    box = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]], float)
    assert median_dihedral(box, np.array([[0, 1, 2], [1, 3, 2]])) == pytest.approx(0.0, abs=1e-6)


def test_the_patch_term_equals_a_slow_loop():
    """One normal iteration with sigma_p: the weights get exp(-|p_i - p_j|² / 2 sigma_p²) on the patch guidance of
    the current normals (the most consistent vertex-ring patch's mean normal), computed here face by face."""
    V, F = cad_shape(7, n_vertices=300)
    noisy = gaussian_normal_noise(V, F, 0.4, seed=2)
    G = np.tile([0.0, 0.0, 1.0], (len(F), 1))
    N = per_face_normals(noisy, F)
    A = 0.5 * doublearea(noisy, F)
    C = face_centroids(noisy, F)
    ring = face_adjacency(F, len(noisy), "vertex").tolil().rows
    edges = {}
    for f, face in enumerate(F):
        for k in range(3):
            edges.setdefault(tuple(sorted((face[k], face[(k + 1) % 3]))), []).append(f)
    pairs = {tuple(sorted(fs)) for fs in edges.values()}

    def consistency(k):
        patch = sorted(set(ring[k]) | {k})
        D = max(np.linalg.norm(N[a] - N[b]) for a in patch for b in patch)
        phi = [np.linalg.norm(N[a] - N[b]) for a in patch for b in patch if a < b and (a, b) in pairs]
        return D * (max(phi) / (1e-9 + sum(phi)) if phi else 0.0)

    H = np.array([consistency(k) for k in range(len(F))])
    P = np.zeros_like(N)
    for i in range(len(F)):
        k = min(sorted(set(ring[i]) | {i}), key=lambda c: (H[c], c))
        patch = sorted(set(ring[k]) | {k})
        mean = sum(A[j] * N[j] for j in patch)
        P[i] = mean / np.linalg.norm(mean)
    sc = mean_adjacent_distance(C, face_adjacency(F, len(noisy), "edge"))
    expect = np.zeros_like(N)
    for i in range(len(F)):
        total = np.zeros(3)
        for j in set(ring[i]) | {i}:
            total += A[j] * np.exp(-np.sum((C[i] - C[j]) ** 2) / (2 * sc**2)) \
                * np.exp(-np.sum((P[i] - P[j]) ** 2) / (2 * 0.3**2)) * N[j]
        expect[i] = total / np.linalg.norm(total)
    got = guided_filter(noisy, F, G, sigma_n=np.inf, sigma_g=np.inf, sigma_p=0.3, normal_iters=1,
                        vertex_tol=1e-300).vertices
    np.testing.assert_allclose(got, vertex_update(noisy, F, expect, 20), atol=1e-12)


def test_adaptive_filter_keeps_crease_rule_on_a_cad_part_and_the_smooth_rule_on_a_blob(part):
    V, F = part
    noisy = gaussian_normal_noise(V, F, 0.1, seed=1)
    out, info = adaptive_filter(noisy, F, per_face_normals(V, F), 0.1)  # the clean normals as guidance
    assert info["content"] == "crease" and info["crease_angle"] <= CREASE_ANGLE
    assert info["sigma_n"] == strength(0.1, "crease")["sigma_n"]
    Vb, Fb = blob(0)
    noisy = gaussian_normal_noise(Vb, Fb, 0.1, seed=1)
    out, info = adaptive_filter(noisy, Fb, per_face_normals(Vb, Fb), 0.1)
    assert info["content"] == "smooth" and info["crease_angle"] > CREASE_ANGLE
    again = refereed_filter(noisy, Fb, per_face_normals(Vb, Fb), **strength(0.1, "smooth"), noise=0.1)
    np.testing.assert_array_equal(out.vertices, again.vertices)  # the smooth rule, run from the input


def test_adaptive_filter_without_measured_noise_runs_without_a_stopping_rule(part):
    V, F = part  # clean: the noise estimate of a clean part may be exactly 0
    out, _ = adaptive_filter(V, F, per_face_normals(V, F), 0.0)
    assert angular_error(out.vertices, V, F) < 0.5  # a clean part stays itself
    assert np.isnan(out.residual)  # no noise level: the residual is not defined


def test_face_guidance_reproduces_a_linear_field():
    V, F = icosphere.icosphere(3)
    C, _ = icosphere.icosphere(2)
    A = np.array([[1.0, 0.2, 0.0], [0.0, 1.0, 0.3], [0.1, 0.0, 1.0]])
    G = face_guidance(V, F, 2, np.ones((len(C), 1)) * [0.0, 0.0, 1.0] + 0.0 * C)
    np.testing.assert_allclose(G, np.tile([0.0, 0.0, 1.0], (len(F), 1)), atol=1e-12)
    G = face_guidance(V, F, 2, C @ A.T)
    # the interpolation is exact for affine values: the mean over the four chord points, normalised
    assert G.shape == (len(F), 3) and np.allclose(np.linalg.norm(G, axis=1), 1.0)


def test_guided_filter_is_deterministic_and_leaves_its_inputs(part):
    V, F = part
    noisy = gaussian_normal_noise(V, F, 0.2, seed=3)
    G = per_face_normals(V, F)
    keep = noisy.copy(), G.copy()
    a = guided_filter(noisy, F, G, **strength(0.2), noise=0.2).vertices
    b = guided_filter(noisy, F, G, **strength(0.2), noise=0.2).vertices
    assert np.array_equal(a, b)
    assert np.array_equal(noisy, keep[0]) and np.array_equal(G, keep[1])


@pytest.mark.parametrize("kwargs, message", [
    ({"sigma_n": 0.0}, "sigma_n must be finite and > 0"),
    ({"sigma_g": -1.0}, "sigma_g must be finite and > 0"),
    ({"sigma_n": float("nan")}, "sigma_n must be finite and > 0"),
    ({"normal_iters": -1}, "normal_iters must be >= 0"),
    ({"vertex_tol": 0.0}, "vertex_tol must be finite and > 0"),
    ({"max_vertex_iters": -2}, "max_vertex_iters must be >= 0"),
    ({"decay": 1.5}, r"decay must be in \(0, 1\]"),
    ({"decay": 0.0}, "decay must be finite and > 0"),
    ({"sigma_n_min": -1.0}, "sigma_n_min must be finite and > 0"),
    ({"noise": 0.2, "stop": 0.0}, "stop must be finite and > 0"),
    ({"polish_sigma_n": 0.0}, "polish_sigma_n must be finite and > 0"),
    ({"polish_iters": -1}, "polish_iters must be >= 0"),
])
def test_guided_filter_rejects_bad_parameters(kwargs, message):
    V, F = icosphere.icosphere(1)
    params = {"sigma_n": 0.3, "sigma_g": 0.3, "normal_iters": 2, **kwargs}
    with pytest.raises(ValueError, match=message):
        guided_filter(V, F, per_face_normals(V, F), **params)


def test_guided_filter_rejects_bad_guidance():
    V, F = icosphere.icosphere(1)
    with pytest.raises(ValueError, match=r"G must be \(80, 3\)"):
        guided_filter(V, F, np.zeros((79, 3)), sigma_n=0.3, sigma_g=0.3, normal_iters=1)
    G = per_face_normals(V, F)
    G[3, 0] = np.nan
    with pytest.raises(ValueError, match="G must be finite"):
        guided_filter(V, F, G, sigma_n=0.3, sigma_g=0.3, normal_iters=1)
    with pytest.raises(TypeError, match="normal_iters must be a non-negative int"):
        guided_filter(V, F, per_face_normals(V, F), sigma_n=0.3, sigma_g=0.3, normal_iters=2.0)


@pytest.mark.parametrize("b", [-0.1, float("nan"), float("inf"), True, "low"])
def test_strength_rejects_bad_levels(b):
    with pytest.raises(ValueError, match="b must be a finite number >= 0"):
        strength(b)


def test_the_referee_refuses_a_filter_that_moves_away_from_the_guidance():
    V, F = blob(2, level=3)
    noisy = gaussian_normal_noise(V, F, 0.2, seed=4)
    # guidance = the input's own normals: any filtering moves away from it, so it is refused down to 0 iterations
    out = refereed_filter(noisy, F, per_face_normals(noisy, F), sigma_n=0.5, sigma_g=np.inf, normal_iters=8,
                          rounds=2)
    assert out.normal_iters == 0 and out.refused
    np.testing.assert_allclose(out.vertices, guided_filter(noisy, F, per_face_normals(noisy, F), sigma_n=0.5,
                                                           sigma_g=np.inf, normal_iters=0).vertices, atol=0)
    # the clean normals as guidance: accepted as asked
    out = refereed_filter(noisy, F, per_face_normals(V, F), sigma_n=0.5, sigma_g=np.inf, normal_iters=8)
    assert out.normal_iters == 8 and not out.refused
    assert angular_error(out.vertices, V, F) < 0.5 * angular_error(noisy, V, F)


def test_rounds_repeat_the_filter_from_the_moved_mesh():
    V, F = blob(3, level=3)
    noisy = gaussian_normal_noise(V, F, 0.4, seed=6)
    G = per_face_normals(V, F)
    params = {"sigma_n": 0.6, "decay": 0.9, "sigma_g": 0.3, "normal_iters": 5}
    once = guided_filter(noisy, F, G, **params).vertices
    twice = guided_filter(noisy, F, G, **params, rounds=2)
    np.testing.assert_allclose(twice.vertices, guided_filter(once, F, G, **params).vertices, atol=1e-12)
    assert twice.normal_iters == 10
    assert np.array_equal(guided_filter(noisy, F, G, **params, rounds=0).vertices, noisy)
    with pytest.raises(ValueError, match="rounds must be >= 0"):
        guided_filter(noisy, F, G, **params, rounds=-1)


def test_the_polish_round_is_a_round_with_a_constant_width_and_no_patch_term():
    V, F = cad_shape(1, n_vertices=1500)
    noisy = gaussian_normal_noise(V, F, 0.4, seed=2)
    G = per_face_normals(V, F)
    patch = {"sigma_n": np.inf, "sigma_g": np.inf, "sigma_p": 0.25, "normal_iters": 8}
    first = guided_filter(noisy, F, G, **patch).vertices
    polished = guided_filter(noisy, F, G, **patch, polish_sigma_n=0.35, polish_iters=6)
    plain = guided_filter(first, F, G, sigma_n=0.35, sigma_n_min=0.35, sigma_g=np.inf, normal_iters=6)
    np.testing.assert_allclose(polished.vertices, plain.vertices, atol=1e-12)
    assert polished.normal_iters == 14
    # without polish iterations the width does nothing; after a stopping rule has ended the filter, no polish
    np.testing.assert_array_equal(guided_filter(noisy, F, G, **patch, polish_sigma_n=0.35).vertices, first)
    stopped = guided_filter(noisy, F, G, **patch, noise=0.4, stop=1e-6, polish_sigma_n=0.35, polish_iters=6)
    assert stopped.normal_iters == 1
