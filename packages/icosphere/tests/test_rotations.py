"""The 60 grid rotations: a group, orthogonal, mapping the grid onto itself; gauge shifts from geometry."""

import numpy as np
import pytest

import icosphere as ico


def test_sixty_distinct_proper_rotations_forming_a_group():
    R = ico.rotation_matrices()
    assert R.shape == (60, 3, 3)
    np.testing.assert_allclose(R[0], np.eye(3), atol=1e-15)
    np.testing.assert_allclose(np.einsum("gji,gjk->gik", R, R), np.broadcast_to(np.eye(3), R.shape), atol=1e-13)
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-13)
    flat = R.reshape(60, 9)
    d = np.linalg.norm(flat[:, None] - flat[None], axis=-1)
    assert (d + np.eye(60) * 10).min() > 0.1  # distinct
    # closure: every product is in the group
    prod = np.einsum("aij,bjk->abik", R, R).reshape(-1, 9)
    nearest = np.linalg.norm(prod[:, None] - flat[None], axis=-1).min(axis=1)
    assert nearest.max() < 1e-12


@pytest.mark.parametrize("r", [0, 1, 2, 3, 5])
def test_permutations_map_the_grid_onto_itself(r):
    V, _ = ico.icosphere(r)
    g = ico.rotation_group(r)
    assert g.perm.shape == (60, len(V)) and g.gauge.shape == (60, len(V))
    for k in range(60):
        assert np.array_equal(np.sort(g.perm[k]), np.arange(len(V)))
        np.testing.assert_allclose(V[g.perm[k]], V @ g.matrices[k].T, atol=1e-12)


@pytest.mark.parametrize("r", [2, 3])
def test_permutations_match_nearest_neighbour_search(r):
    """Slow reference: nearest neighbour of R·v among the grid vertices."""
    V, _ = ico.icosphere(r)
    g = ico.rotation_group(r)
    for k in (1, 7, 23, 59):
        RV = V @ g.matrices[k].T
        nn = np.linalg.norm(RV[:, None] - V[None], axis=-1).argmin(axis=1)
        np.testing.assert_array_equal(nn, g.perm[k])


@pytest.mark.parametrize("r", [1, 2, 3, 4])
def test_gauge_shift_from_geometry(r):
    """R maps p's +w edge onto the lattice edge number Δ at the image pixel (slow 3-D reference)."""
    V, _ = ico.icosphere(r)
    g = ico.rotation_group(r)
    L = ico.lattice_neighbors(r)
    pent = ico.pentagon_mask(r)[: len(L)]
    p = np.flatnonzero(~pent)
    for k in range(60):
        q = g.perm[k, p]
        d = (V[L[p, 0]] - V[p]) @ g.matrices[k].T
        cand = V[L[q]] - V[q][:, None]
        cos = np.einsum("ni,nji->nj", d, cand) / np.linalg.norm(d, axis=1)[:, None] / np.linalg.norm(cand, axis=2)
        ref = cos.argmax(axis=1)
        assert cos.max(axis=1).min() > 0.999  # the image edge IS a lattice edge there
        np.testing.assert_array_equal(g.gauge[k, p], ref)
    assert g.gauge.min() >= 0 and g.gauge.max() <= 5


def test_z_rotation_has_zero_gauge_and_permutes_charts():
    r = 3
    g = ico.rotation_group(r)
    ang = 2 * np.pi / 5
    Rz = np.array([[np.cos(ang), -np.sin(ang), 0], [np.sin(ang), np.cos(ang), 0], [0, 0, 1]])
    k = int(np.argmin(np.linalg.norm(g.matrices - Rz, axis=(1, 2))))
    assert np.allclose(g.matrices[k], Rz)
    assert not g.gauge[k].any()
    P = ico.pixel_to_vertex(r)
    np.testing.assert_array_equal(g.perm[k, P[0].ravel()], P[1].ravel())


def test_group_action_is_a_homomorphism():
    """perm of a product is the composition of perms."""
    r = 2
    g = ico.rotation_group(r)
    flat = g.matrices.reshape(60, 9)
    for a, b in [(3, 11), (17, 42), (59, 1)]:
        ab = np.argmin(np.linalg.norm(flat - (g.matrices[a] @ g.matrices[b]).ravel(), axis=1))
        # V[perm[ab]] = V Rb^T Ra^T  => perm[ab] = perm[a][perm[b]]
        np.testing.assert_array_equal(g.perm[ab], g.perm[a][g.perm[b]])
