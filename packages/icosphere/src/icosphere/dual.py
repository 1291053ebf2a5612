"""Spherical Voronoi (dual) cells of the icosphere vertices and their areas."""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from ._checks import check_level, readonly
from .grid import icosphere
from .neighbors import neighbors

__all__ = ["DualCells", "dual_cells", "vertex_areas", "spherical_triangle_area"]


@dataclass(frozen=True)
class DualCells:
    """Dual cells of the level-``r`` icosphere.

    Attributes
    ----------
    corners : (20·4^r, 3) float64 array
        Normalised circumcentre of every face (the Voronoi vertices on the sphere).
    cell_faces : (N_v, 6) int64 array
        Faces around each vertex, counter-clockwise seen from outside; ``-1`` in the last column of the 12
        valence-5 vertices. Cell ``i`` is the spherical polygon ``corners[cell_faces[i]]``. Face
        ``cell_faces[i, j]`` is the triangle ``(i, neighbors[i, j], neighbors[i, j+1])``.
    """

    corners: np.ndarray
    cell_faces: np.ndarray


def spherical_triangle_area(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Signed area of spherical triangles with unit-vector corners (Van Oosterom–Strackee).

    Parameters
    ----------
    a, b, c : (..., 3) float64 arrays
        Unit vectors; counter-clockwise seen from outside gives a positive area.

    Returns
    -------
    area : (...,) float64 array
        Solid angle in steradians, in ``(-2π, 2π)``.

    Examples
    --------
    >>> import numpy as np
    >>> x, y, z = np.eye(3)
    >>> bool(np.isclose(spherical_triangle_area(x, y, z), np.pi / 2))
    True
    """
    num = np.einsum("...i,...i->...", a, np.cross(b, c))
    den = 1.0 + np.einsum("...i,...i->...", a, b) + np.einsum("...i,...i->...", b, c) \
        + np.einsum("...i,...i->...", c, a)
    return 2.0 * np.arctan2(num, den)


@lru_cache(maxsize=None)
def dual_cells(r: int) -> DualCells:
    """The spherical Voronoi cell of every vertex of ``icosphere(r)``.

    Cell corners are the normalised circumcentres of the faces incident to the vertex, in
    counter-clockwise order (the dual of the icosphere triangulation).

    Returns
    -------
    cells : DualCells
        Read-only arrays ``corners`` and ``cell_faces``.

    Examples
    --------
    >>> cells = dual_cells(1)
    >>> cells.cell_faces.shape, int((cells.cell_faces < 0).sum())
    ((42, 6), 12)
    """
    r = check_level(r)
    V, F = icosphere(r)
    A, B, C = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
    cc = np.cross(B - A, C - A)  # circumcentre direction of a spherical triangle: normal of its plane
    corners = cc / np.linalg.norm(cc, axis=1, keepdims=True)
    # face of each directed edge (a -> b), looked up by key a * n + b
    n = len(V)
    keys = np.concatenate([F[:, 0] * n + F[:, 1], F[:, 1] * n + F[:, 2], F[:, 2] * n + F[:, 0]])
    face_of = np.tile(np.arange(len(F), dtype=np.int64), 3)
    order = np.argsort(keys)
    keys, face_of = keys[order], face_of[order]
    N = neighbors(r)
    valid = N >= 0
    q = np.arange(n)[:, None] * n + np.where(valid, N, 0)
    cell_faces = np.where(valid, face_of[np.searchsorted(keys, q)], -1)
    return DualCells(readonly(corners), readonly(cell_faces))


@lru_cache(maxsize=None)
def vertex_areas(r: int) -> np.ndarray:
    """Spherical area of every dual cell; the areas sum to ``4π``.

    Returns
    -------
    area : (10·4^r + 2,) float64 array
        Read-only.

    Examples
    --------
    >>> import numpy as np
    >>> bool(np.isclose(vertex_areas(3).sum(), 4 * np.pi))
    True
    """
    r = check_level(r)
    V, _ = icosphere(r)
    cells = dual_cells(r)
    cf = cells.cell_faces
    nxt = np.roll(cf, -1, axis=1)
    # valence-5 cells: the wrap-around from the last valid column is to column 0
    nxt[:, 4] = np.where(cf[:, 5] < 0, cf[:, 0], nxt[:, 4])
    valid = cf >= 0
    a = cells.corners[np.where(valid, cf, 0)]
    b = cells.corners[np.where(valid, nxt, 0)]
    tri = spherical_triangle_area(np.broadcast_to(V[:, None], a.shape), a, b)
    return readonly(np.where(valid, tri, 0.0).sum(axis=1))
