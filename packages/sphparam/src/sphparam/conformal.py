"""`conformal_map`: FLASH-style linear spherical conformal map with Möbius centring (ablation baseline)."""

from __future__ import annotations

import igl
import numpy as np
from scipy.sparse.linalg import splu

from ._sphere import face_areas, face_det
from .check import check_mesh
from .mesh import check_arrays

__all__ = ["conformal_map", "mobius_centre"]


def conformal_map(V, F, *, centre: bool = True) -> np.ndarray:
    """Spherical conformal map of a genus-0 mesh (north-pole step of FLASH, Choi–Lam–Lui 2015).

    The most regular face is removed and pinned, with its own shape, as a big triangle in the
    plane; the rest of the mesh is mapped harmonically (cotangent weights, one sparse symmetric
    solve) into it; inverse stereographic projection puts the big triangle around the north pole;
    then :func:`mobius_centre` moves the area-weighted centroid of the vertices to the origin.
    Cotangent weights may be negative, so **the result may fold**: it is returned as is (for
    ablations, measure it with :func:`sphparam.distortion`), and
    :func:`sphparam.parametrize` with ``method="conformal"`` raises instead of returning it.

    Parameters
    ----------
    V : (n, 3) float64 array
        Vertex positions of a closed genus-0 mesh.
    F : (m, 3) int64 array
        Triangles, counter-clockwise seen from outside.
    centre : bool, optional
        Apply the Möbius centring.

    Returns
    -------
    S : (n, 3) float64 array
        Unit vectors (possibly folded).

    Examples
    --------
    >>> V, F = igl.icosahedron()
    >>> S = conformal_map(V, F)
    >>> int((face_det(S, F) <= 0).sum())
    0
    """
    V, F = check_arrays(V, F)
    check_mesh(V, F)
    n = V.shape[0]
    A = face_areas(V, F)
    e = [np.linalg.norm(V[F[:, (j + 2) % 3]] - V[F[:, (j + 1) % 3]], axis=1) for j in range(3)]
    quality = 4.0 * np.sqrt(3.0) * A / (e[0] ** 2 + e[1] ** 2 + e[2] ** 2)
    f0 = int(np.argmax(quality))
    p, q, r = F[f0]
    lpq = np.linalg.norm(V[q] - V[p])
    lpr = np.linalg.norm(V[r] - V[p])
    u, w = V[q] - V[p], V[r] - V[p]
    theta = np.arctan2(np.linalg.norm(np.cross(u, w)), np.dot(u, w))
    # p -> q -> r clockwise in the plane so that the complement disk keeps its orientation
    zb = np.array([0.0, lpq, lpr * np.exp(-1j * theta)])
    zb -= zb.mean()
    zb /= np.abs(zb).max()
    L = igl.cotmatrix(V, F).tocsr()
    fixed = np.array([p, q, r])
    free = np.setdiff1d(np.arange(n), fixed)
    Lii = (-L[free][:, free]).tocsc()
    Lib = -L[free][:, fixed]
    lu = splu(Lii, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0, options={"SymmetricMode": True})
    rhs = -(Lib @ np.stack([zb.real, zb.imag], axis=1))
    sol = lu.solve(np.ascontiguousarray(rhs))
    z = np.zeros(n, dtype=complex)
    z[fixed] = zb
    z[free] = sol[:, 0] + 1j * sol[:, 1]
    # scale so that the vertices are balanced between inside and outside the unit circle
    z /= np.median(np.abs(z[free])) if free.size else 1.0
    r2 = np.abs(z) ** 2
    S = np.stack([2 * z.real, 2 * z.imag, r2 - 1.0], axis=1) / (1.0 + r2)[:, None]
    if face_det(S, F).sum() < 0:
        S[:, 0] *= -1.0
    if centre:
        S = mobius_centre(S, np.bincount(F.reshape(-1), weights=np.repeat(A / 3.0, 3), minlength=n))
    return S


def mobius_centre(S, weights, *, iters: int = 200, tol: float = 1e-10) -> np.ndarray:
    """Apply Möbius automorphisms of the ball until the weighted centroid of ``S`` is at the origin.

    Iterates ``S <- phi_a(S)`` with ``a`` half the current centroid, where
    ``phi_a(x) = ((1 - |a|^2) (x - a) - |x - a|^2 a) / |x - a|^2`` is the Möbius map of the unit
    ball sending ``a`` to 0 (conformal on the sphere).

    Parameters
    ----------
    S : (n, 3) float64 array
        Unit vectors.
    weights : (n,) float64 array
        Non-negative vertex weights (e.g. surface vertex areas).
    iters : int, optional
        Maximum number of iterations.
    tol : float, optional
        Stop when the centroid norm is below this.

    Returns
    -------
    S : (n, 3) float64 array
        Centred unit vectors.

    Examples
    --------
    >>> S = np.array([[1.0, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1.0]])
    >>> bool(np.allclose(mobius_centre(S, np.ones(6)), S))
    True
    """
    S = np.array(S, dtype=np.float64)
    w = np.asarray(weights, dtype=np.float64)
    w = w / w.sum()
    for _ in range(iters):
        mu = w @ S
        if np.linalg.norm(mu) < tol:
            break
        a = 0.5 * mu
        d = S - a
        d2 = np.einsum("ij,ij->i", d, d)
        S = ((1.0 - a @ a) * d - d2[:, None] * a) / d2[:, None]
        S /= np.linalg.norm(S, axis=1, keepdims=True)
    return S
