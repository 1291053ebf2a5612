"""Resampling a spherically parametrized mesh as the icosphere ``I_r`` through mapping cells."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
from scipy.spatial import cKDTree

import icosphere

from .errors import SphparamError
from .mesh import check_arrays, check_unit_vectors
from .raycast import RadialLocator

__all__ = ["Remeshing", "Remesher", "remesh", "RULES", "CELL_ZERO", "CELL_ONE", "CELL_MULTI"]

RULES = ("paper", "barycentric")
CELL_ZERO, CELL_ONE, CELL_MULTI = 0, 1, 2


@dataclass(frozen=True)
class Remeshing:
    """A mesh resampled as ``icosphere(r)``: the sparse operator and the cell statistics.

    Attributes
    ----------
    r : int
        Icosphere level.
    rule : str
        ``"paper"`` or ``"barycentric"`` (see :func:`remesh`).
    vertices : (N_v, 3) float64 array
        Positions on the input surface, in icosphere atlas order (``== weights @ V``).
    faces : (20·4^r, 3) int64 array
        ``icosphere.icosphere(r)[1]``.
    weights : (N_v, n) scipy.sparse.csr_matrix
        Rows sum to 1; ``weights @ V2`` resamples any positions ``V2`` on the same connectivity.
    cell_kind : (N_v,) int8 array
        0: zero-vertex cell, 1: one-vertex cell, 2: multi-vertex cell.
    cell_count : (N_v,) int64 array
        Number of input vertices whose spherical image falls in each cell.
    cell_of : (n,) int64 array
        Icosphere cell (vertex id) of every input vertex.
    """

    r: int
    rule: str
    vertices: np.ndarray
    faces: np.ndarray
    weights: sp.csr_matrix
    cell_kind: np.ndarray
    cell_count: np.ndarray
    cell_of: np.ndarray = field(repr=False)

    def apply(self, V2) -> np.ndarray:
        """Resample other positions on the same input connectivity: ``weights @ V2``.

        Parameters
        ----------
        V2 : (n, k) float array
            Per-input-vertex values (for example the clean or a noisy copy of the mesh).

        Returns
        -------
        X : (N_v, k) float64 array
        """
        V2 = np.asarray(V2, dtype=np.float64)
        if V2.ndim not in (1, 2) or V2.shape[0] != self.weights.shape[1]:
            raise SphparamError(f"V2 must have {self.weights.shape[1]} rows (one per input vertex), got {V2.shape}")
        return np.asarray(self.weights @ V2)

    def summary(self) -> dict:
        """Cell statistics: counts by kind and the largest number of vertices in one cell."""
        return {
            "r": self.r,
            "rule": self.rule,
            "cells_zero": int((self.cell_kind == CELL_ZERO).sum()),
            "cells_one": int((self.cell_kind == CELL_ONE).sum()),
            "cells_multi": int((self.cell_kind == CELL_MULTI).sum()),
            "max_per_cell": int(self.cell_count.max()) if len(self.cell_count) else 0,
        }


class Remesher:
    """Repeated remeshing at one level ``r``: caches the icosphere and its KD-tree.

    Parameters
    ----------
    r : int
        Icosphere level (the paper uses 6).

    Examples
    --------
    >>> import numpy as np, icosphere
    >>> V, F = icosphere.icosphere(3)
    >>> out = Remesher(2)(V * [2.0, 1.0, 1.0], F, V)   # an ellipsoid, parametrized radially
    >>> out.vertices.shape, bool(np.allclose(out.weights.sum(axis=1), 1))
    ((162, 3), True)
    """

    def __init__(self, r: int):
        self.r = r
        self.sphere_vertices, self.faces = icosphere.icosphere(r)
        self.tree = cKDTree(self.sphere_vertices)

    def __call__(self, V, F, S, rule: str = "paper") -> Remeshing:
        """Remesh ``(V, F)`` with spherical map ``S``; see :func:`remesh`."""
        if rule not in RULES:
            raise SphparamError(f"rule must be one of {RULES}, got {rule!r}")
        V, F = check_arrays(V, F)
        n = len(V)
        S = check_unit_vectors(S, n=n)
        C = self.sphere_vertices
        N = len(C)
        # spherical Voronoi cell of each input vertex = nearest icosphere vertex
        _, cell_of = self.tree.query(S)
        cell_of = np.asarray(cell_of, dtype=np.int64)
        count = np.bincount(cell_of, minlength=N)
        kind = np.where(count == 0, CELL_ZERO, np.where(count == 1, CELL_ONE, CELL_MULTI)).astype(np.int8)
        if rule == "paper":
            # one-/multi-vertex cells: the mean of their vertices; zero-vertex cells: the surface point under
            # the cell centre (radial ray onto the chordal parametrization mesh, barycentric on the surface)
            rows_v = cell_of
            cols_v = np.arange(n)
            vals_v = 1.0 / count[cell_of]
            ray_cells = np.flatnonzero(count == 0)
        else:
            rows_v = cols_v = np.zeros(0, dtype=np.int64)
            vals_v = np.zeros(0)
            ray_cells = np.arange(N)
        if len(ray_cells):
            face, bary = RadialLocator(S, F).locate(C[ray_cells])
            rows_r = np.repeat(ray_cells, 3)
            cols_r = F[face].ravel()
            vals_r = bary.ravel()
        else:
            rows_r = cols_r = np.zeros(0, dtype=np.int64)
            vals_r = np.zeros(0)
        W = sp.csr_matrix((np.concatenate([vals_v, vals_r]),
                           (np.concatenate([rows_v, rows_r]), np.concatenate([cols_v, cols_r]))), shape=(N, n))
        W.sum_duplicates()
        return Remeshing(r=self.r, rule=rule, vertices=np.asarray(W @ V), faces=self.faces, weights=W,
                         cell_kind=kind, cell_count=count.astype(np.int64), cell_of=cell_of)


def remesh(V, F, S, r: int, rule: str = "paper") -> Remeshing:
    """Resample a closed genus-0 mesh as ``icosphere(r)`` through its spherical parametrization.

    Every icosphere vertex ``c_i`` owns its spherical Voronoi cell (see ``icosphere.dual_cells``); input
    vertex ``j`` falls in the cell of the icosphere vertex nearest to ``S[j]``. The paper's rule: a
    one-vertex cell takes that vertex, a multi-vertex cell the mean of its vertices, a zero-vertex cell the
    point of the input surface under ``c_i`` (the ray from the origin through ``c_i`` hits one chord
    triangle of ``(S, F)``; its barycentric coordinates are applied to ``V``). ``rule="barycentric"`` uses
    that surface point for every icosphere vertex (smoother sampling).

    Parameters
    ----------
    V : (n, 3) float64 array
        Vertex positions of the input mesh.
    F : (m, 3) int64 array
        Triangles (indices are range-checked here; run ``check_mesh`` first for topology).
    S : (n, 3) float64 array
        A bijective spherical map of ``V`` (from :func:`parametrize`).
    r : int
        Icosphere level.
    rule : {"paper", "barycentric"}
        Sampling rule, see above.

    Returns
    -------
    remeshing : Remeshing
        ``vertices`` in atlas order, ``faces``, the sparse ``weights`` (``vertices == weights @ V``) and
        the cell statistics.

    Examples
    --------
    >>> import numpy as np, icosphere
    >>> V, F = icosphere.icosphere(2)
    >>> out = remesh(V, F, V, 2)          # the identity case
    >>> bool(np.allclose(out.vertices, V))
    True
    """
    return Remesher(r)(V, F, S, rule=rule)
