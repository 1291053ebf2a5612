"""`align`: deterministic, pose-invariant canonical rotation of a spherical map."""

from __future__ import annotations

import numpy as np

from ._sphere import face_areas
from .mesh import check_arrays, check_points, face_centroids, face_cross

__all__ = ["align"]


def _principal_frame(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    """Columns: area-weighted principal axes of the surface, largest first, signs by third moments."""
    A = face_areas(V, F)
    C = face_centroids(V, F)
    mu = (A[:, None] * C).sum(axis=0) / A.sum()
    X = C - mu
    cov = (A[:, None] * X).T @ X / A.sum()
    _, vec = np.linalg.eigh(cov)
    P = vec[:, ::-1].copy()
    for j in range(2):
        if (A * (X @ P[:, j]) ** 3).sum() < 0:
            P[:, j] *= -1.0
    P[:, 2] = np.cross(P[:, 0], P[:, 1])
    return P


def _normal_fit(V: np.ndarray, F: np.ndarray, S: np.ndarray) -> np.ndarray:
    """Rotation R minimising sum_f A_f |R s_f - n_f|^2 (Horn / Kabsch, face centres to unit normals)."""
    N = face_cross(V, F)  # length 2A: area-weighted
    s = S[F[:, 0]] + S[F[:, 1]] + S[F[:, 2]]
    s /= np.linalg.norm(s, axis=1, keepdims=True)
    M = N.T @ s  # sum A n s^T
    U, _, Wt = np.linalg.svd(M)
    d = np.sign(np.linalg.det(U @ Wt)) or 1.0
    return U @ np.diag([1.0, 1.0, d]) @ Wt


def align(V, F, S, *, return_rotation: bool = False):
    """Rotate a spherical map into a canonical, pose-invariant orientation.

    Rule: first the rotation ``R`` that best maps the (normalised) face centres of ``S`` to the
    unit normals of the surface faces, area-weighted (Horn's absolute orientation, solved by an
    SVD), so that a sphere direction points where the surface faces; then express the result in
    the surface's principal frame ``P`` (area-weighted covariance of face centres, axes sorted by
    decreasing variance, first two signs chosen so that the third moment along them is positive,
    third axis their cross product). The output is ``S @ R.T @ P``: rotating or translating
    ``V`` leaves it unchanged, up to the symmetries of shapes whose principal variances or third
    moments tie.

    Parameters
    ----------
    V : (n, 3) float64 array
        Surface vertex positions.
    F : (m, 3) int64 array
        Triangles.
    S : (n, 3) float64 array
        Spherical map of ``(V, F)``.
    return_rotation : bool, optional
        Also return the (3, 3) rotation ``Q`` with ``S_aligned = S @ Q.T``.

    Returns
    -------
    S : (n, 3) float64 array
        Rotated map.
    Q : (3, 3) float64 array
        Only with ``return_rotation=True``.

    Raises
    ------
    MeshTopologyError, MeshTypeError
        The rules of :func:`sphparam.mesh.check_arrays` for ``V`` and ``F``, and for ``S`` (``(n, 3)``, real,
        finite).

    Examples
    --------
    >>> import igl
    >>> V, F = igl.icosahedron()
    >>> S = align(V, F, V)
    >>> bool(np.allclose(np.linalg.norm(S, axis=1), 1.0))
    True
    """
    V, F = check_arrays(V, F)
    S = check_points(S, name="S", n=len(V))
    Q = _principal_frame(V, F).T @ _normal_fit(V, F, S)
    out = S @ Q.T
    return (out, Q) if return_rotation else out
