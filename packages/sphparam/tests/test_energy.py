"""The energy kernels: analytic gradient vs finite differences, totals vs a slow numpy reference."""

import math

import numpy as np
import pytest

from sphparam import _kernels as K
from sphparam.testing import igl_icosphere, star

SD = np.array([1.0, 1.0])  # the symmetric Dirichlet weights


def _unit(x):
    return x / np.linalg.norm(x)


def _random_face(rng, big=False):
    # a positively oriented, not nearly degenerate spherical triangle and a random rest triangle
    while True:
        pts, rest = _random_face_once(rng, big)
        if abs(np.dot(pts[0], np.cross(pts[1], pts[2]))) > 0.02:
            return pts, rest


def _random_face_once(rng, big):
    c0 = _unit(rng.normal(size=3))
    t1 = _unit(np.cross(c0, rng.normal(size=3)))
    t2 = np.cross(c0, t1)
    ang = np.sort(rng.uniform(0, 2 * np.pi, 3))
    rad = rng.uniform(1.0, 30.0, 3) if big else rng.uniform(0.05, 0.5, 3)
    pts = [_unit(c0 + r * (math.cos(a) * t1 + math.sin(a) * t2)) for r, a in zip(rad, ang, strict=True)]
    if np.dot(pts[0], np.cross(pts[1], pts[2])) < 0:
        pts = [pts[0], pts[2], pts[1]]
    V = rng.normal(size=(3, 3))
    rest = np.zeros((1, 5))
    K.face_rest(V, np.array([[0, 1, 2]]), 0, rest, rng.uniform(0.1, 10.0, 3))  # random curvature weights
    return pts, rest[0]


def _reference_energy(a, b, c, rest, wsd, warea, k2):
    """Written from the formula: E = A (wsd0 |J|^2 + st wsd1 |J^-1|^2 + warea k2 (r + 1/r)),
    r = (k2 A / Omega)^2, |J|^2 = T, |J^-1|^2 = T r."""
    A, wa, wb, wc, st = rest
    det = np.dot(a, np.cross(b, c))
    om = 2 * math.atan2(det, 1 + a @ b + b @ c + c @ a)
    T = wa * np.sum((c - b) ** 2) + wb * np.sum((a - c) ** 2) + wc * np.sum((b - a) ** 2)
    r = (k2 * A / om) ** 2
    u = T * r  # |J^-1|^2
    E = A * (wsd[0] * T + st * wsd[1] * u + warea * k2 * (r + 1 / r))
    return E + A * K.BETA * _reference_barrier(a, b, c, om)


def _reference_barrier(a, b, c, om):
    """Edges longer than 120 degrees and spherical areas above 1.5 pi are penalised."""
    E = 0.0
    for x in (a @ b, b @ c, c @ a):
        if x < -0.5:
            E += (-0.5 - x) ** 2 / (1 + x)
    if om > 1.5 * np.pi:
        E += (om - 1.5 * np.pi) ** 2 / (2 * np.pi - om)
    return E


@pytest.mark.parametrize("big", [False, True], ids=["small", "big"])
@pytest.mark.parametrize("weights", [((1.0, 1.0), 0.0), ((0.1, 0.1), 1.0), ((0.0, 0.0), 1.0), ((0.05, 1.0), 0.0)])
def test_gradient_matches_finite_differences(weights, big):
    wsd, warea = np.array(weights[0]), weights[1]
    rng = np.random.default_rng(0)
    nbarrier = 0
    for _ in range(50):
        (a, b, c), rest = _random_face(rng, big)
        om = 2 * math.atan2(np.dot(a, np.cross(b, c)), 1 + a @ b + b @ c + c @ a)
        nbarrier += _reference_barrier(a, b, c, om) > 0
        k2 = rng.uniform(0.5, 2.0)
        g = np.zeros(3)
        E = K._face_energy_grad_a(a, b, c, rest[0], rest[1], rest[2], rest[3], rest[4], wsd, warea, k2, g)
        assert E == pytest.approx(_reference_energy(a, b, c, rest, wsd, warea, k2), rel=1e-12)
        fd = np.zeros(3)
        h = 1e-6
        for i in range(3):
            e = np.zeros(3)
            e[i] = h
            ep = _reference_energy(a + e, b, c, rest, wsd, warea, k2)
            em = _reference_energy(a - e, b, c, rest, wsd, warea, k2)
            fd[i] = (ep - em) / (2 * h)
        # the formula is a function on R^3 (with unit-vector Omega); compare in full 3-D
        np.testing.assert_allclose(g, fd, rtol=1e-5, atol=1e-6 * np.abs(fd).max())
    assert (nbarrier > 5) if big else (nbarrier == 0), nbarrier  # big faces exercise the height barrier


def test_rest_data_is_isometric_reference():
    # T = ||J||_F^2 = 2 for a copy of the rest triangle
    rng = np.random.default_rng(1)
    V = rng.normal(size=(3, 3))
    rest = np.zeros((1, 5))
    A = K.face_rest(V, np.array([[0, 1, 2]]), 0, rest, np.array([1.0, 2.0, 6.0]))
    assert A == pytest.approx(0.5 * np.linalg.norm(np.cross(V[1] - V[0], V[2] - V[0])))
    _, wa, wb, wc, st = rest[0]
    assert st == pytest.approx(3.0)  # the mean of the vertex weights
    T = wa * np.sum((V[2] - V[1]) ** 2) + wb * np.sum((V[0] - V[2]) ** 2) + wc * np.sum((V[1] - V[0]) ** 2)
    assert T == pytest.approx(2.0, rel=1e-12)


def _setup(V, F, S):
    n, m = len(V), len(F)
    vf = np.full((n, 32), -1, dtype=np.int64)
    nvf = np.zeros(n, dtype=np.int64)
    for f in range(m):
        for v in F[f]:
            vf[v, nvf[v]] = f
            nvf[v] += 1
    rest = np.zeros((m, 5))
    K.rest_all(V, F, np.ones(m, dtype=bool), rest, np.ones(n))
    return vf, nvf, rest


def test_total_energy_matches_reference_and_ring_energies():
    V, F = star(level=2)
    S = np.ascontiguousarray(V / np.linalg.norm(V, axis=1, keepdims=True))
    vf, nvf, rest = _setup(V, F, S)
    alive = np.ones(len(F), dtype=bool)
    total = K.total_energy(S, F, alive, rest, SD, 0.0, 1.3)
    ref = sum(_reference_energy(S[a], S[b], S[c], rest[f], SD, 0.0, 1.3) for f, (a, b, c) in enumerate(F))
    assert total == pytest.approx(ref, rel=1e-12)
    # every face has three corners: the ring energies sum to 3 x the total
    rings = sum(K._ring_energy(v, *S[v], S, F, vf, nvf, rest, SD, 0.0, 1.3) for v in range(len(V)))
    assert rings == pytest.approx(3 * total, rel=1e-12)


@pytest.mark.parametrize("step", ["newton sweeps", "gradient steps"])
def test_vertex_steps_decrease_energy_and_never_fold(step):
    """The projected-Newton sweeps of the optimisation, and the gradient step that places inserted vertices (and
    that a Newton step falls back to)."""
    V, F = star(level=2)
    S = np.ascontiguousarray(V / np.linalg.norm(V, axis=1, keepdims=True))
    vf, nvf, rest = _setup(V, F, S)
    alive = np.ones(len(F), dtype=bool)
    E0 = K.total_energy(S, F, alive, rest, SD, 0.0, 1.0)
    tau = np.full(len(V), 0.05)
    if step == "newton sweeps":
        K.sweeps(5, S, F, vf, nvf, np.ones(len(V), dtype=bool), rest, SD, 0.0, 1.0, tau, 0.0)
    else:
        g = np.zeros(3)
        for _ in range(5):
            for v in range(len(V)):
                K.step_vertex(v, S, F, vf, nvf, rest, SD, 0.0, 1.0, tau, g)
    E1 = K.total_energy(S, F, alive, rest, SD, 0.0, 1.0)
    assert E1 < 0.9 * E0
    det = np.einsum("ij,ij->i", S[F[:, 0]], np.cross(S[F[:, 1]], S[F[:, 2]]))
    assert det.min() > 0
    np.testing.assert_allclose(np.linalg.norm(S, axis=1), 1.0, atol=1e-14)


def test_energy_is_infinite_for_a_flipped_face():
    V, F = igl_icosphere(1)
    rest = np.zeros((len(F), 5))
    K.rest_all(V, F, np.ones(len(F), dtype=bool), rest, np.ones(len(V)))
    a, b, c = V[F[0]]
    assert K._face_energy(*a, *c, *b, *rest[0], SD, 0.0, 1.0) == np.inf
