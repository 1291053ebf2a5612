"""Remeshing onto I_r, transfer back to the input vertices, and the surface Hausdorff distance."""

import igl
import numpy as np
import pytest
import scipy.sparse as sp

import icosphere
from sphparam.hausdorff import hausdorff
from sphparam.remesh import CELL_MULTI, CELL_ONE, CELL_ZERO, Remesher, remesh
from sphparam.transfer import transfer_back


def _ellipsoid(level=4, noise=0.0, seed=0):
    """A (noisy) ellipsoid on icosphere(level) connectivity; the radial projection is its spherical map."""
    S, F = icosphere.icosphere(level)
    rng = np.random.default_rng(seed)
    radius = 1.0 + noise * rng.standard_normal(len(S))[:, None]
    return S * radius * [2.0, 1.0, 0.6], F, S


def _surface_distance(P, V, F):
    d2, _, _ = igl.point_mesh_squared_distance(np.ascontiguousarray(P), V, F)
    return np.sqrt(d2)


@pytest.mark.parametrize("rule", ["paper", "barycentric"])
@pytest.mark.parametrize("r", [2, 3, 4])
def test_weights_reproduce_vertices_and_rows_sum_to_one(rule, r):
    V, F, S = _ellipsoid(4, noise=0.02)
    out = remesh(V, F, S, r, rule=rule)
    N = icosphere.n_vertices(r)
    assert sp.issparse(out.weights) and out.weights.shape == (N, len(V))
    np.testing.assert_array_equal(out.vertices, out.weights @ V)
    np.testing.assert_allclose(np.asarray(out.weights.sum(axis=1)).ravel(), 1.0, atol=1e-12)
    assert out.weights.min() >= 0
    np.testing.assert_array_equal(out.faces, icosphere.icosphere(r)[1])
    # apply() on other positions with the same connectivity is the same operator
    V2 = V + 0.1
    np.testing.assert_allclose(out.apply(V2), out.weights @ V2)
    np.testing.assert_allclose(out.apply(V2), out.vertices + 0.1, atol=1e-12)


def test_cell_kinds_follow_counts_and_the_paper_rule():
    V, F, S = _ellipsoid(4, noise=0.02)
    out = remesh(V, F, S, 4)
    assert out.cell_count.sum() == len(V)
    assert np.array_equal(out.cell_kind == CELL_ZERO, out.cell_count == 0)
    assert np.array_equal(out.cell_kind == CELL_ONE, out.cell_count == 1)
    assert np.array_equal(out.cell_kind == CELL_MULTI, out.cell_count >= 2)
    C, _ = icosphere.icosphere(4)
    # every input vertex is in the cell of its nearest icosphere vertex (spherical Voronoi cell)
    nearest = np.linalg.norm(S[:, None] - C[None], axis=-1).argmin(axis=1)
    np.testing.assert_array_equal(out.cell_of, nearest)
    # one-vertex cells are exactly that vertex, multi-vertex cells the mean of theirs
    for i in np.flatnonzero(out.cell_kind == CELL_ONE)[:50]:
        np.testing.assert_array_equal(out.vertices[i], V[out.cell_of == i][0])
    for i in np.flatnonzero(out.cell_kind == CELL_MULTI)[:50]:
        np.testing.assert_allclose(out.vertices[i], V[out.cell_of == i].mean(axis=0), atol=1e-14)


@pytest.mark.parametrize("rule", ["paper", "barycentric"])
def test_ray_sampled_vertices_lie_on_the_surface(rule):
    V, F, S = _ellipsoid(3, noise=0.03)
    out = remesh(V, F, S, 5, rule=rule)  # finer than the input: many zero-vertex cells
    on_surface = out.cell_kind != CELL_MULTI if rule == "paper" else np.ones(len(out.vertices), bool)
    assert (out.cell_kind == CELL_ZERO).sum() > 1000
    diag = np.linalg.norm(V.max(0) - V.min(0))
    assert _surface_distance(out.vertices[on_surface], V, F).max() < 1e-9 * diag
    # and the ray sample sits radially under the cell centre (same direction on the chord mesh)
    C, _ = icosphere.icosphere(5)
    z = np.flatnonzero(out.cell_kind == CELL_ZERO)
    chord = out.weights[z] @ S
    chord /= np.linalg.norm(chord, axis=1, keepdims=True)
    assert np.abs(chord - C[z]).max() < 1e-9


def test_identity_case_icosphere_onto_itself():
    for r in (1, 3):
        V, F = icosphere.icosphere(r)
        out = remesh(V, F, V, r)
        np.testing.assert_array_equal(out.vertices, V)
        assert (out.cell_kind == CELL_ONE).all()


def test_hausdorff_shrinks_with_r():
    V, F, S = _ellipsoid(6)
    h = [hausdorff(V, F, *(lambda o: (o.vertices, o.faces))(remesh(V, F, S, r)), n_samples=20000)["hausdorff"]
         for r in (2, 3, 4, 5)]
    ratios = [h[i] / h[i + 1] for i in range(3)]
    # measured: 3.7, 3.8, 3.1 (second-order sampling error: ~4 per level)
    assert all(q > 2.5 for q in ratios), (h, ratios)


def test_remesher_reuse_matches_one_off():
    V, F, S = _ellipsoid(3, noise=0.02)
    rm = Remesher(3)
    a, b = rm(V, F, S), remesh(V, F, S, 3)
    np.testing.assert_array_equal(a.vertices, b.vertices)
    c = rm(V * 2.0, F, S)  # a second mesh through the same cached object
    np.testing.assert_allclose(c.vertices, 2.0 * a.vertices)


def test_transfer_back_is_exact_for_affine_values():
    r = 3
    C, _ = icosphere.icosphere(r)
    V, F, S = _ellipsoid(4, noise=0.02)
    out = remesh(V, F, S, r)
    chord = transfer_back(out, S, C)  # the chord point under each S_j
    np.testing.assert_allclose(np.cross(chord, S), 0.0, atol=1e-12)  # radially under S_j
    assert (np.linalg.norm(chord, axis=1) <= 1 + 1e-12).all()
    A = np.array([[1.0, 2.0, -1.0], [0.5, 0.0, 3.0]])
    b = np.array([0.3, -2.0])
    vals = C @ A.T + b
    np.testing.assert_allclose(transfer_back(out, S, vals), chord @ A.T + b, atol=1e-12)
    np.testing.assert_allclose(transfer_back(r, S, np.ones(len(C))), 1.0, atol=1e-13)


def test_transfer_back_reproduces_vertices_within_the_remesh_error():
    V, F, S = _ellipsoid(5)
    diag = np.linalg.norm(V.max(0) - V.min(0))
    for rule in ("paper", "barycentric"):
        out = remesh(V, F, S, 4, rule=rule)
        h = hausdorff(V, F, out.vertices, out.faces, n_samples=20000)["hausdorff"]
        back = transfer_back(out, S, out.vertices)
        # the transferred points lie on the input surface up to the remesh error
        assert _surface_distance(back, V, F).max() / diag <= 1.05 * h
        if rule == "barycentric":  # and with barycentric sampling they are the original vertices
            assert np.linalg.norm(back - V, axis=1).max() / diag <= 1.1 * h


def test_hausdorff_against_analytic_offsets():
    V, F = icosphere.icosphere(4)
    diag = np.linalg.norm(V.max(0) - V.min(0))
    d = hausdorff(V, F, V * 1.02, F, n_samples=5000)
    assert abs(d["hausdorff"] * diag - 0.02) < 1e-9 and abs(d["mean"] * diag - 0.02) < 2e-3
    d0 = hausdorff(V, F, V, F, n_samples=5000)
    assert d0["hausdorff"] < 1e-12
    # a bump the vertices of A never see: vertex-only Hausdorff would miss the face-interior part
    Vb = V.copy()
    Vb[0] *= 1.5
    d1 = hausdorff(V, F, Vb, F, n_samples=5000)
    assert abs(d1["b_to_a"] * diag - 0.5) < 0.05  # the bump's tip is 0.5 above the sphere
    assert d1["a_to_b"] < 0.2 * d1["b_to_a"]  # seen from A, the bump is only a small dent (measured 0.11×)


@pytest.mark.parametrize("bad, match", [
    (lambda V, F, S: (V[:, :2], F, S), "V must be"),
    (lambda V, F, S: (V, F + len(V), S), "F must index vertices"),
    (lambda V, F, S: (V, -F, S), "F must index vertices"),
    (lambda V, F, S: (V, F.astype(float), S), "integer"),
    (lambda V, F, S: (V, F, S * 2.0), "unit vectors"),
    (lambda V, F, S: (V, F, S[:-1]), "S must be"),
    (lambda V, F, S: (np.where(np.arange(len(V))[:, None] == 3, np.nan, V), F, S), "NaN"),
])
def test_remesh_rejects_bad_input(bad, match):
    V, F, S = _ellipsoid(2)
    with pytest.raises((ValueError, TypeError), match=match):
        remesh(*bad(V, F, S), 2)


def test_bad_rule_and_bad_values():
    V, F, S = _ellipsoid(2)
    with pytest.raises(ValueError, match="rule"):
        remesh(V, F, S, 2, rule="nearest")
    out = remesh(V, F, S, 2)
    with pytest.raises(ValueError, match="rows"):
        out.apply(V[:-1])
    with pytest.raises(ValueError, match="one per icosphere vertex"):
        transfer_back(out, S, np.zeros((5, 3)))
