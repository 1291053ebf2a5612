"""`imdnet.fidelity`: faces turned over and displacements beyond the noise, on shapes made in code (issue 21, 3)."""

import numpy as np
import pytest

import icosphere
from imdnet.fidelity import FACE_FACTOR, NOISE_FACTOR, THIN_FRACTION, fidelity
from imdnet.models import IMDNet
from imdnet.noise import gaussian_normal_noise
from imdnet.pipeline import denoise_mesh


def _turned_over_loop(V, V_out, F):
    """The definition, one face at a time: output normal more than 90° from the input normal and from the
    area-weighted sum of the input normals of the other faces sharing a vertex with it."""
    def cross(X, f):
        return np.cross(X[f[1]] - X[f[0]], X[f[2]] - X[f[0]])

    count = 0
    for i, f in enumerate(F):
        ring = sum((cross(V, g) for j, g in enumerate(F) if j != i and set(f) & set(g)), np.zeros(3))
        n_in, n_out = cross(V, f), cross(V_out, f)
        count += bool(n_in @ n_out <= 0 and ring @ n_out <= 0)
    return count


def _vertex_through(V, k, factor=-1.0):
    W = V.copy()
    W[k] *= factor
    return W


def test_an_unchanged_or_slightly_moved_mesh_is_trusted():
    V, F = icosphere.icosphere(3)
    for V_out in (V, 1.001 * V):
        r = fidelity(V, V_out, F, 0.0)
        assert r["ok"] and r["problem"] is None and r["flipped"] == r["flipped_input"] == 0
        assert r["max_displacement"] <= 1e-3 + 1e-12 and abs(r["anisotropy"] - 1.0) < 1e-3


def test_turned_over_faces_match_the_loop_and_are_refused():
    V, F = icosphere.icosphere(2)
    noisy = gaussian_normal_noise(V, F, 0.5, seed=3)
    for V_in, V_out in ((V, _vertex_through(V, 0)), (noisy, V), (noisy, _vertex_through(noisy, 7, 0.2))):
        r = fidelity(V_in, V_out, F, 0.0)
        assert r["flipped"] == _turned_over_loop(V_in, V_out, F), r
    bad = fidelity(V, _vertex_through(V, 0), F, 0.0)
    assert not bad["ok"] and bad["flipped"] == 5 and bad["flips_allowed"] == 0
    assert bad["problem"].startswith("5 of 320 faces turned over (at most 0 allowed")


def test_faces_the_noise_turned_and_denoising_turns_back_do_not_count():
    V, F = icosphere.icosphere(3)
    j = next(int(x) for x in F[np.any(F == 0, axis=1)][0] if x != 0)
    folded = V.copy()
    folded[0] = V[0] + 1.5 * (V[j] - V[0])  # vertex 0 slid past its neighbour j: two faces folded over
    cross = lambda X: np.cross(X[F[:, 1]] - X[F[:, 0]], X[F[:, 2]] - X[F[:, 0]])  # noqa: E731
    assert int((np.einsum("ij,ij->i", cross(folded), cross(V)) <= 0).sum()) == 2  # a plain comparison: 2 turned
    back = fidelity(folded, V, F, 0.0)  # the fold undone: nothing turned over
    assert back["flipped_input"] == 2 and back["flipped"] == 0 and back["ok"], back
    made = fidelity(V, folded, F, 0.0)  # the fold made: 2 turned over (at most 1 in 1000 of 1280 allowed)
    assert made["flipped"] == 2 and made["flips_allowed"] == 1 and not made["ok"], made
    noisy = gaussian_normal_noise(V, F, 0.8, seed=0)  # faces against their neighbours, not turned from the clean ones
    r = fidelity(noisy, V, F, 0.8)
    assert r["flipped_input"] > 50 and r["flipped"] == 0 and r["ok"], r


def test_the_displacement_bound_follows_the_noise_the_faces_and_the_thinnest_extent():
    V, F = icosphere.icosphere(3)
    clean = fidelity(V, V, F, 0.0)
    assert clean["displacement_bound"] == pytest.approx(FACE_FACTOR * clean["face_height"])  # b = 0: the faces
    noisy = fidelity(V, V, F, 0.3)
    assert noisy["noise_sigma"] > 0
    assert noisy["displacement_bound"] == pytest.approx(NOISE_FACTOR * noisy["noise_sigma"])
    plate = V * [1.0, 1.0, 0.01]
    thin = fidelity(plate, plate, F, 0.5)
    assert thin["thinnest"] == pytest.approx(0.02, rel=1e-3) and thin["anisotropy"] == pytest.approx(100, rel=1e-3)
    assert thin["displacement_bound"] == pytest.approx(THIN_FRACTION * thin["thinnest"])
    moved = plate.copy()
    moved[:, 2] *= 2.0  # the plate twice as thick: no face turns, the sides move by half its thickness
    r = fidelity(plate, moved, F, 0.5)
    assert not r["ok"] and r["flipped"] == 0 and "a vertex moved 0.01, beyond the bound 0.005" in r["problem"]
    assert "100:1 anisotropic" in r["problem"]
    assert fidelity(plate, plate * [1, 1, 1.2], F, 0.5)["ok"]  # 10 % of its thickness on each side: within


def test_bad_arguments_are_refused():
    V, F = icosphere.icosphere(1)
    with pytest.raises(ValueError, match=r"V_out must have V's shape \(42, 3\), got \(41, 3\)"):
        fidelity(V, V[:-1], F, 0.0)
    for b in (-0.1, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="b must be a finite noise level >= 0"):
            fidelity(V, V, F, b)


def test_run_flags_an_untrustworthy_result_and_returns_it_unchanged(monkeypatch):
    """The library flags (``fidelity``, a note) and returns the result; `imd denoise` is the one that refuses. The
    issue's sphere scaled 1000:1:1 with the "normals" transfer: faces turned over, thin sides moved far."""
    import imdnet.fidelity

    V, F = icosphere.icosphere(2)
    V = V * [1000.0, 1.0, 1.0]
    net = IMDNet(r=2, widths=(2, 2))  # untrained: the identity on the icosphere
    res = denoise_mesh(V, F, net, transfer="normals")
    r = res.fidelity
    assert not r["ok"] and r["flipped"] > r["flips_allowed"] and r["max_displacement"] > r["displacement_bound"], r
    assert r["anisotropy"] > 900 and any(n.startswith("the result is not trustworthy") for n in res.notes)
    real = imdnet.fidelity.fidelity
    monkeypatch.setattr(imdnet.fidelity, "fidelity", lambda *args: {**real(*args), "ok": True, "anisotropy": 1.0})
    unchecked = denoise_mesh(V, F, net, transfer="normals", parametrization=res.parametrization)
    assert np.array_equal(unchecked.vertices, res.vertices) and unchecked.notes == []  # the check only reads
    monkeypatch.undo()
    guided = denoise_mesh(V, F, net, parametrization=res.parametrization)  # the default transfer does it well
    assert guided.fidelity["ok"] and guided.fidelity["flipped"] == 0 and guided.fidelity["b"] == guided.noise_estimate
    assert any("1009:1 anisotropic" in n and "passed the checks" in n for n in guided.notes), guided.notes
