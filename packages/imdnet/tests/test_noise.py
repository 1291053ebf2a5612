"""Tests of imdnet.noise: amplitudes, directions, determinism, and the input checks."""

from __future__ import annotations

import functools

import numpy as np
import pytest
from scipy import stats

import icosphere
from imdnet.noise import NOISE_LEVELS, gaussian_normal_noise, impulsive_noise, tangential_noise


def ellipsoid(r: int = 5) -> tuple[np.ndarray, np.ndarray]:
    """A non-spherical closed mesh, so vertex normals are not simply the positions."""
    V, F = icosphere.icosphere(r)
    return np.asarray(V) * [1.0, 0.7, 0.4], np.asarray(F)


# slow references -------------------------------------------------------------------------------------------


def ref_mean_edge_length(V: np.ndarray, F: np.ndarray) -> float:
    edges = set()
    for tri in F.tolist():
        for j in range(3):
            a, b = tri[j], tri[(j + 1) % 3]
            edges.add((min(a, b), max(a, b)))
    return sum(float(np.linalg.norm(V[a] - V[b])) for a, b in edges) / len(edges)


def ref_vertex_normals(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    N = np.zeros_like(V)
    for a, b, c in F.tolist():
        n = np.cross(V[b] - V[a], V[c] - V[a])  # length = 2 * area: area weighting
        N[a] += n
        N[b] += n
        N[c] += n
    return N / np.linalg.norm(N, axis=1, keepdims=True)


@functools.lru_cache(maxsize=None)
def ellipsoid_reference(r: int) -> tuple[np.ndarray, float]:
    """Loop-computed vertex normals and mean edge length of ``ellipsoid(r)`` (computed once per level)."""
    V, F = ellipsoid(r)
    return ref_vertex_normals(V, F), ref_mean_edge_length(V, F)


def normal_and_tangent_parts(D: np.ndarray, N: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    x = np.sum(D * N, axis=1)
    return x, D - x[:, None] * N


# ----------------------------------------------------------------------------------------------------------


def test_levels():
    assert NOISE_LEVELS == {"low": 0.1, "medium": 0.2, "high": 0.5}


@pytest.mark.parametrize("level", ["low", "medium", "high"])
def test_gaussian_noise_is_along_normals_with_sigma_b_times_mean_edge(level):
    V, F = ellipsoid(5)  # 10242 vertices: the sample std is within 0.7 % (1 sigma) of the truth
    b = NOISE_LEVELS[level]
    W = gaussian_normal_noise(V, F, level, seed=42)
    assert W.dtype == np.float64 and W.shape == V.shape
    N, le = ellipsoid_reference(5)
    x, tangent = normal_and_tangent_parts(W - V, N)
    assert np.abs(tangent).max() < 1e-15  # parallel to the area-weighted vertex normals
    sigma = b * le  # b scales the standard deviation
    assert np.std(x) == pytest.approx(sigma, rel=0.03)  # 4 sigma of the sample std
    assert abs(np.mean(x)) < 4 * sigma / np.sqrt(x.size)
    assert stats.kstest(x / sigma, "norm").pvalue > 1e-3  # Gaussian shape


def test_gaussian_noise_determinism_and_seeds():
    V, F = ellipsoid(3)
    a = gaussian_normal_noise(V, F, 0.2, seed=7)
    assert np.array_equal(a, gaussian_normal_noise(V, F, 0.2, seed=7))
    assert np.array_equal(a, gaussian_normal_noise(V, F, 0.2, seed=np.random.default_rng(7)))
    assert not np.allclose(a, gaussian_normal_noise(V, F, 0.2, seed=8))
    assert np.array_equal(gaussian_normal_noise(V, F, 0.0, seed=1), V)
    V0 = V.copy()
    gaussian_normal_noise(V, F, 0.5, seed=1)
    assert np.array_equal(V, V0)  # the input is not modified


def test_gaussian_noise_scales_with_the_mesh():
    V, F = ellipsoid(3)
    assert np.allclose(gaussian_normal_noise(3.0 * V, F, 0.2, seed=5), 3.0 * gaussian_normal_noise(V, F, 0.2, seed=5))


def test_unreferenced_vertices_stay_put():
    V, F = ellipsoid(2)
    V = np.concatenate([V, [[5.0, 5.0, 5.0]]])
    for W in (gaussian_normal_noise(V, F, 0.5, seed=0), tangential_noise(V, F, 0.5, seed=0),
              impulsive_noise(V, F, 1.0, 0.5, seed=0)):
        assert np.array_equal(W[-1], V[-1]) and np.all(np.isfinite(W))


def test_impulsive_noise():
    V, F = ellipsoid(4)
    b, fraction = 1.5, 0.1
    W = impulsive_noise(V, F, fraction, b, seed=3)
    D = W - V
    moved = np.linalg.norm(D, axis=1) > 0
    assert moved.sum() == round(fraction * V.shape[0])
    N, le = ellipsoid_reference(4)
    x, tangent = normal_and_tangent_parts(D, N)
    assert np.abs(tangent).max() < 1e-14
    np.testing.assert_allclose(np.abs(x[moved]), b * le, rtol=1e-12)
    signs = np.sign(x[moved])
    assert 0.4 < np.mean(signs > 0) < 0.6  # both directions, about equally often
    assert np.array_equal(W, impulsive_noise(V, F, fraction, b, seed=3))
    assert not np.array_equal(W, impulsive_noise(V, F, fraction, b, seed=4))
    assert np.array_equal(impulsive_noise(V, F, 0.0, b, seed=3), V)


def test_tangential_noise():
    V, F = ellipsoid(5)
    b = 0.2
    W = tangential_noise(V, F, b, seed=11)
    N, le = ellipsoid_reference(5)
    x, tangent = normal_and_tangent_parts(W - V, N)
    assert np.abs(x).max() < 1e-15  # no normal component
    sigma = b * le
    # each of the two tangent directions has std sigma: E|t|^2 = 2 sigma^2
    assert np.sqrt(np.mean(np.sum(tangent**2, axis=1)) / 2.0) == pytest.approx(sigma, rel=0.03)
    u = np.cross(N, [0.3, 0.5, 0.8])  # a tangent direction per vertex
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    assert np.std(np.sum(tangent * u, axis=1)) == pytest.approx(sigma, rel=0.03)
    assert np.array_equal(W, tangential_noise(V, F, b, seed=11))
    assert not np.array_equal(W, tangential_noise(V, F, b, seed=12))


# argument checks ------------------------------------------------------------------------------------------


@pytest.mark.parametrize("fn", [
    lambda V, F, b: gaussian_normal_noise(V, F, b, seed=0),
    lambda V, F, b: tangential_noise(V, F, b, seed=0),
    lambda V, F, b: impulsive_noise(V, F, 0.5, b, seed=0),
])
def test_noise_argument_checks(fn):
    V, F = ellipsoid(1)
    np.testing.assert_array_equal(fn(V.tolist(), F.tolist(), 0.1), fn(V, F, 0.1))  # array_like, as everywhere
    with pytest.raises(TypeError, match="F must be an integer array"):
        fn(V, F.astype(np.float64), 0.1)
    with pytest.raises(TypeError, match="V must be a real"):
        fn(V.astype(np.complex128), F, 0.1)
    with pytest.raises(ValueError, match=r"V must be \(n, 3\)"):
        fn(V[:, :2], F, 0.1)
    with pytest.raises(ValueError, match=r"F must be \(m, 3\)"):
        fn(V, F[:, :2], 0.1)
    with pytest.raises(ValueError, match="finite"):
        fn(np.where(np.arange(V.shape[0])[:, None] == 3, np.nan, V), F, 0.1)
    with pytest.raises(ValueError, match="F must index vertices"):
        fn(V[:-1], F, 0.1)
    with pytest.raises(ValueError, match="F must index vertices"):
        fn(V, np.where(F == 0, -1, F), 0.1)
    with pytest.raises(ValueError, match="b must be finite and >= 0"):
        fn(V, F, -0.1)
    with pytest.raises(ValueError, match="b must be a number or one of"):
        fn(V, F, "extreme")
    with pytest.raises(TypeError, match="b must be a real number"):
        fn(V, F, None)


def test_impulsive_fraction_checks():
    V, F = ellipsoid(1)
    with pytest.raises(ValueError, match="fraction"):
        impulsive_noise(V, F, 1.5, 0.1, seed=0)
    with pytest.raises(TypeError, match="fraction"):
        impulsive_noise(V, F, "half", 0.1, seed=0)
