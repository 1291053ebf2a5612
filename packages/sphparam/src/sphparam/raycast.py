"""Radial ray casting onto a star-shaped chordal mesh (vertices on the unit sphere).

For a bijective spherical map every chord triangle ``(S_a, S_b, S_c)`` has ``det > 0``, so the chordal
polyhedron is star-shaped about the origin and every ray from the origin hits exactly one triangle.
"""

from __future__ import annotations

import igl
import numpy as np

__all__ = ["RadialLocator"]


class RadialLocator:
    """Locate directions in a chordal mesh whose vertices lie on the unit sphere.

    Parameters
    ----------
    S : (n, 3) float64 array
        Unit vectors; the triangles ``F`` must be positively oriented about the origin.
    F : (m, 3) int64 array
        Triangles with indices already checked to be in ``0..n-1``.

    Examples
    --------
    The spherical centroids of an icosphere's faces lie in those faces:

    >>> import icosphere, numpy as np
    >>> S, F = icosphere.icosphere(1)
    >>> face, bary = RadialLocator(S, F).locate(S[F].mean(axis=1))
    >>> bool(np.array_equal(face, np.arange(len(F)))), bool(np.allclose(bary, 1 / 3))
    (True, True)
    """

    def __init__(self, S: np.ndarray, F: np.ndarray):
        self.S = np.ascontiguousarray(S, dtype=np.float64)
        self.F = np.ascontiguousarray(F, dtype=np.int64)
        self.tree = igl.AABB()
        self.tree.init(self.S, self.F)

    def locate(self, D: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Triangle and barycentric coordinates of the chord point under each direction.

        Parameters
        ----------
        D : (k, 3) float64 array
            Directions (need not be unit).

        Returns
        -------
        face : (k,) int64 array
            Index into ``F`` of the triangle hit by the ray from the origin along ``D[i]``.
        bary : (k, 3) float64 array
            Barycentric coordinates in that triangle (rows sum to 1, entries in [0, 1]).
        """
        D = np.ascontiguousarray(D, dtype=np.float64)
        k = len(D)
        if k == 0:
            return np.zeros(0, dtype=np.int64), np.zeros((0, 3))
        face = np.asarray(self.tree.intersect_ray_first(self.S, self.F, np.zeros_like(D), D)[0], dtype=np.int64)
        # A ray exactly through a chord vertex or edge (nested grids make that common) can slip between the
        # triangles in floating point: retry those with a tiny deterministic jitter; the triangle found is
        # then one of the triangles touching the true hit point.
        rng = np.random.default_rng(0)
        for attempt in range(1, 6):
            miss = np.flatnonzero(face < 0)
            if len(miss) == 0:
                break
            Dj = D[miss] + (1e-11 * 10**attempt) * np.linalg.norm(D[miss], axis=1, keepdims=True) \
                * rng.standard_normal((len(miss), 3))
            Dj = np.ascontiguousarray(Dj)
            face[miss] = np.asarray(self.tree.intersect_ray_first(self.S, self.F, np.zeros_like(Dj), Dj)[0])
        miss = np.flatnonzero(face < 0)
        if len(miss):  # only possible on a map with gaps: take the closest chord triangle
            P = np.ascontiguousarray(D[miss] / np.linalg.norm(D[miss], axis=1, keepdims=True))
            face[miss] = np.asarray(igl.point_mesh_squared_distance(P, self.S, self.F)[1], dtype=np.int64)
        # exact gnomonic barycentrics: solve [A B C] b = d, normalise so that b sums to 1
        M = np.stack([self.S[self.F[face, j]] for j in range(3)], axis=-1)  # (k, 3, 3), columns A, B, C
        b = np.linalg.solve(M, D[..., None])[..., 0]
        b = np.clip(b / b.sum(axis=1, keepdims=True), 0.0, 1.0)  # jittered hits may be a few ulp outside
        return face, b / b.sum(axis=1, keepdims=True)
