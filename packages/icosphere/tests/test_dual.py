"""Dual (Voronoi) cells and their areas."""

import numpy as np
import pytest

import icosphere as ico


@pytest.mark.parametrize("r", range(7))
def test_vertex_areas_sum_to_4pi_and_are_bounded(r):
    a = ico.vertex_areas(r)
    assert a.shape == (ico.n_vertices(r),)
    assert abs(a.sum() - 4 * np.pi) < 1e-11
    assert a.min() > 0
    # measured: max/min = 1.0 (r=0) rising to 1.3618 (r=7); the bound documents it
    assert a.max() / a.min() < 1.37


@pytest.mark.parametrize("r", [1, 2, 3])
def test_cell_corners_are_circumcentres(r):
    V, F = ico.icosphere(r)
    cells = ico.dual_cells(r)
    c = cells.corners
    np.testing.assert_allclose(np.linalg.norm(c, axis=1), 1.0, atol=1e-14)
    d = np.linalg.norm(V[F] - c[:, None], axis=-1)  # equidistant from the 3 face corners
    np.testing.assert_allclose(d, d[:, :1].repeat(3, axis=1), rtol=1e-12)
    # each cell lists exactly the faces incident to its vertex, in CCW order matching neighbors()
    N = ico.neighbors(r)
    for i in [0, 5, len(V) - 1, len(V) - 2]:
        faces = [f for f in cells.cell_faces[i] if f >= 0]
        ring = [v for v in N[i] if v >= 0]
        assert sorted(faces) == sorted(np.flatnonzero((F == i).any(axis=1)).tolist())
        for j, f in enumerate(faces):
            assert set(F[f]) == {i, ring[j], ring[(j + 1) % len(ring)]}


def test_nearest_vertex_lies_in_own_cell():
    """Random points: the nearest grid vertex's cell (spherical polygon) contains the point."""
    r = 2
    V, _ = ico.icosphere(r)
    cells = ico.dual_cells(r)
    rng = np.random.default_rng(0)
    X = rng.normal(size=(200, 3))
    X /= np.linalg.norm(X, axis=1, keepdims=True)
    near = np.linalg.norm(X[:, None] - V[None], axis=-1).argmin(axis=1)
    for x, i in zip(X, near):
        poly = cells.corners[[f for f in cells.cell_faces[i] if f >= 0]]
        # inside a convex spherical polygon <=> on the left of every CCW edge
        s = np.einsum("ij,j->i", np.cross(poly, np.roll(poly, -1, axis=0)), x)
        assert s.min() > -1e-12


def test_spherical_triangle_area_octant():
    x, y, z = np.eye(3)
    assert np.isclose(ico.spherical_triangle_area(x, y, z), np.pi / 2)
    assert np.isclose(ico.spherical_triangle_area(x, z, y), -np.pi / 2)
