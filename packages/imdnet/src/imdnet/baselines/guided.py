r"""Guided mesh normal filtering (GNF) of Zhang et al. 2015, local scheme.

W. Zhang, B. Deng, J. Zhang, S. Bouaziz, L. Liu, "Guided mesh normal filtering", Computer Graphics Forum 34(7)
(Pacific Graphics 2015), 23-34. Definitions and defaults follow the paper and the authors' code
(``bldeng/GuidedDenoising``, ``GuidedMeshNormalFiltering.cpp``): geometric neighbourhood of radius
2 × the mean centroid distance of edge-adjacent faces, central face included; σ_s = 1 × that mean distance;
σ_r = 0.35; 20 outer iterations, each followed at once by 10 vertex-update iterations; ε = 1e-9 in the
relative edge saliency.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba as nb
import numpy as np
from scipy import sparse

from sphparam.mesh import (
    check_arrays,
    doublearea,
    face_adjacency,
    face_centroids,
    mean_adjacent_distance,
    normalize_rows,
    per_face_normals,
    vertex_update,
)

from ._checks import check_iterations, check_positive
from .bilateral import _rows

__all__ = ["guided_normal_filter"]

#: ε of the relative edge saliency R(P) = max φ / (ε + Σ φ) (value of the authors' code).
SALIENCY_EPS = 1e-9


def _pattern(rows: np.ndarray, cols: np.ndarray, m: int) -> sparse.csr_matrix:
    A = sparse.csr_matrix((np.ones(rows.size), (rows, cols)), shape=(m, m))
    A.sum_duplicates()
    A.data[:] = 1.0
    A.sort_indices()
    return A


def _radius_neighbourhood(C: np.ndarray, ring: sparse.csr_matrix, radius: float) -> sparse.csr_matrix:
    """Geometric neighbourhood of every face, as a CSR pattern with the diagonal included.

    Row ``i`` holds the faces reachable from face ``i`` through vertex-adjacent faces whose centroids all lie
    within ``radius`` of ``c_i`` (a breadth-first search restricted to the ball, as the authors' code does),
    grown here for all faces at once by repeated sparse products until nothing is added.
    """
    m = C.shape[0]
    step = (ring + sparse.identity(m, format="csr")).tocsr()
    S = sparse.identity(m, format="csr")
    while True:
        T = (S @ step).tocoo()
        keep = np.linalg.norm(C[T.row] - C[T.col], axis=1) <= radius
        T = _pattern(T.row[keep], T.col[keep], m)
        if T.nnz == S.nnz:  # S is a subset of T (the step contains the identity)
            return T
        S = T


class _Patches(NamedTuple):
    """The candidate patches of the guidance: ``P_k`` = the vertex ring of face ``k`` plus ``k`` (row ``k`` of
    ``indptr`` / ``indices``, sorted), and every face's edge-adjacent faces (``eptr`` / ``eidx``)."""

    indptr: np.ndarray
    indices: np.ndarray
    eptr: np.ndarray
    eidx: np.ndarray


def _patches(ring: sparse.csr_matrix, edge: sparse.csr_matrix) -> _Patches:
    """:class:`_Patches` from the vertex-ring and edge adjacency of the faces (CSR, any diagonal)."""
    P = (ring + sparse.identity(ring.shape[0], format="csr")).tocsr()
    P.sort_indices()
    E = edge.tocsr()
    return _Patches(P.indptr.astype(np.int64), P.indices.astype(np.int64), E.indptr.astype(np.int64),
                   E.indices.astype(np.int64))


def _guidance_normals(N: np.ndarray, areas: np.ndarray, patches: _Patches) -> np.ndarray:
    r"""(m, 3) guidance normals: the area-weighted mean normal of the most consistent patch containing each face.

    Patch :math:`P_k` has the consistency :math:`H(P_k) = D(P_k)\, R(P_k)`: :math:`D` is the largest normal
    difference :math:`\|n_a - n_b\|` over its faces, :math:`R = \max_e \varphi(e) / (\varepsilon + \sum_e
    \varphi(e))` over its inner edges ``e`` (both incident faces in the patch), :math:`\varphi(e) =
    \|n_{e_1} - n_{e_2}\|` (``R = 0`` without inner edges). The candidates of face ``i`` are the patches of
    ``i`` and of the faces of its vertex ring; the smallest :math:`H` wins, ties going to the smallest face
    index. A patch whose weighted normals sum to zero gives a zero row.
    """
    return _guidance_kernel(patches.indptr, patches.indices, patches.eptr, patches.eidx,
                            np.ascontiguousarray(N, dtype=np.float64), np.ascontiguousarray(areas, dtype=np.float64),
                            SALIENCY_EPS)


@nb.njit(cache=True)
def _guidance_kernel(indptr, indices, eptr, eidx, N, areas, eps):
    m = len(indptr) - 1
    H = np.zeros(m)
    mean = np.zeros((m, 3))
    for k in range(m):
        s, e = indptr[k], indptr[k + 1]
        D2 = 0.0  # the largest squared normal difference (sqrt is monotone: one sqrt per patch)
        phi_max = 0.0
        phi_sum = 0.0
        for p in range(s, e):
            a = indices[p]
            for q in range(p + 1, e):
                b = indices[q]
                d0, d1, d2 = N[a, 0] - N[b, 0], N[a, 1] - N[b, 1], N[a, 2] - N[b, 2]
                D2 = max(D2, d0 * d0 + d1 * d1 + d2 * d2)
            for q in range(eptr[a], eptr[a + 1]):  # inner edges (a, b), a < b, both in the patch
                b = eidx[q]
                if b <= a:
                    continue
                lo, hi = s, e  # binary search of b in the sorted row
                while lo < hi:
                    mid = (lo + hi) // 2
                    if indices[mid] < b:
                        lo = mid + 1
                    else:
                        hi = mid
                if lo < e and indices[lo] == b:
                    d0, d1, d2 = N[a, 0] - N[b, 0], N[a, 1] - N[b, 1], N[a, 2] - N[b, 2]
                    d = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
                    phi_sum += d
                    phi_max = max(phi_max, d)
        H[k] = math.sqrt(D2) * phi_max / (phi_sum + eps)
        s0 = s1 = s2 = 0.0
        for p in range(s, e):
            j = indices[p]
            s0 += areas[j] * N[j, 0]
            s1 += areas[j] * N[j, 1]
            s2 += areas[j] * N[j, 2]
        norm = math.sqrt(s0 * s0 + s1 * s1 + s2 * s2)
        if norm > 0.0:
            mean[k, 0], mean[k, 1], mean[k, 2] = s0 / norm, s1 / norm, s2 / norm
    out = np.zeros((m, 3))
    for i in range(m):
        best, kbest = np.inf, i
        for p in range(indptr[i], indptr[i + 1]):  # sorted: the first of equal H has the smallest index
            k = indices[p]
            if H[k] < best:
                best, kbest = H[k], k
        out[i, 0], out[i, 1], out[i, 2] = mean[kbest, 0], mean[kbest, 1], mean[kbest, 2]
    return out


def _joint_bilateral_step(N: np.ndarray, G: np.ndarray, areas: np.ndarray, C: np.ndarray,
                          nbr: sparse.csr_matrix, sigma_s: float, sigma_r: float) -> np.ndarray:
    r""":math:`n_i \leftarrow \mathrm{normalize}\big(\sum_{j \in \Omega_i} A_j K_s(\|c_i - c_j\|)
    K_r(\|g_i - g_j\|)\, n_j\big)` with Gaussian kernels; faces whose weights vanish keep their normal."""
    rows, cols = _rows(nbr), nbr.indices
    ds2 = np.sum((C[rows] - C[cols]) ** 2, axis=1)
    dr2 = np.sum((G[rows] - G[cols]) ** 2, axis=1)
    w = areas[cols] * np.exp(-0.5 * ds2 / sigma_s**2) * np.exp(-0.5 * dr2 / sigma_r**2)
    W = sparse.csr_matrix((w, cols, nbr.indptr), shape=nbr.shape)
    return normalize_rows(W @ N, N)


def guided_normal_filter(V: np.ndarray, F: np.ndarray, radius: float = 2.0, sigma_r: float = 0.35,
                         normal_iters: int = 20, vertex_iters: int = 10) -> np.ndarray:
    r"""Denoise a mesh by joint bilateral filtering of its face normals with patch-based guidance normals (GNF).

    Each of the ``normal_iters`` outer iterations, on the current mesh (normals :math:`n`, areas :math:`A`,
    centroids :math:`c`):

    1. **Guidance.** Every face :math:`f_k` defines a patch :math:`P_k` = its vertex ring plus itself, with the
       consistency :math:`H(P_k) = D(P_k) \cdot R(P_k)`: :math:`D` = the largest normal difference
       :math:`\max_{a,b \in P_k} \|n_a - n_b\|`, :math:`R` = the relative edge saliency
       :math:`\max_e \varphi(e) / (\varepsilon + \sum_e \varphi(e))` over the inner edges of the patch,
       :math:`\varphi(e)` the normal difference across ``e``, ε = 1e-9. The guidance :math:`g_i` of face
       :math:`f_i` is the normalised area-weighted mean normal of the candidate patch with the smallest
       :math:`H` among the patches of :math:`f_i` and its vertex-ring faces (ties: smallest face index).
    2. **Joint bilateral filter** (one step): :math:`n_i \leftarrow \mathrm{normalize}\big(\sum_{f_j \in
       \Omega_i} A_j K_s(\|c_i - c_j\|) K_r(\|g_i - g_j\|) n_j\big)`, Gaussian kernels
       :math:`K_\sigma(x) = e^{-x^2 / 2\sigma^2}` with :math:`\sigma_s = l_c` and :math:`\sigma_r` =
       ``sigma_r``. :math:`\Omega_i` (fixed, from the input mesh) holds :math:`f_i` and the faces connected to
       it through vertex-adjacent faces with centroids within :math:`r` = ``radius`` × :math:`l_c^{(0)}` of
       :math:`c_i`; :math:`l_c` is the mean centroid distance of edge-adjacent faces (of the input mesh for
       :math:`r`, of the current mesh for :math:`\sigma_s`).
    3. **Vertex update**: ``vertex_iters`` iterations of Sun et al. 2007
       (:func:`sphparam.mesh.vertex_update`) towards the filtered normals, before the next outer
       iteration recomputes the normals from the moved vertices.

    Parameters
    ----------
    V : (n, 3) float array
        Vertex positions of a triangle mesh.
    F : (m, 3) int array
        Triangles, consistently oriented.
    radius : float
        Neighbourhood radius as a multiple of the mean centroid distance of edge-adjacent faces, ``> 0``.
    sigma_r : float
        Range standard deviation on the guidance normals, ``> 0``.
    normal_iters : int
        Outer iterations (guidance + filter + vertex update), ``>= 0``; 0 returns a copy of ``V``.
    vertex_iters : int
        Vertex update iterations after each normal step, ``>= 0``; 0 returns a copy of ``V`` (the filtered
        normals would never reach the vertices).

    Returns
    -------
    V_denoised : (n, 3) float64 array
        A new array, same vertex order as ``V``; ``V`` itself is never modified.

    Raises
    ------
    TypeError
        If ``V`` / ``F`` are not real / integer arrays, or a parameter has the wrong type.
    ValueError
        On bad shapes, non-finite ``V``, out-of-range indices, non-positive ``radius`` / ``sigma_r`` or
        negative iteration counts.

    Examples
    --------
    >>> import icosphere, numpy as np
    >>> from imdnet.baselines import guided_normal_filter
    >>> from imdnet.metrics import angular_error
    >>> from imdnet.noise import gaussian_normal_noise
    >>> V, F = icosphere.icosphere(3)
    >>> W = gaussian_normal_noise(V, F, 0.3, seed=0)
    >>> X = guided_normal_filter(W, F, normal_iters=5)
    >>> bool(angular_error(X, V, F) < 0.5 * angular_error(W, V, F))
    True
    """
    X, F = check_arrays(V, F, copy=True)
    radius = check_positive(radius, "radius")
    sigma_r = check_positive(sigma_r, "sigma_r")
    normal_iters = check_iterations(normal_iters, "normal_iters")
    vertex_iters = check_iterations(vertex_iters, "vertex_iters")
    if normal_iters == 0 or vertex_iters == 0:  # the filtered normals would never reach the vertices
        return X
    n = X.shape[0]
    ring = face_adjacency(F, n, "vertex")
    edge = face_adjacency(F, n, "edge")
    C = face_centroids(X, F)
    l_c = mean_adjacent_distance(C, edge)
    if not np.isfinite(l_c) or l_c <= 0:  # no edge-adjacent faces: nothing to filter against
        return X
    nbr = _radius_neighbourhood(C, ring, radius * l_c)
    pat = _patches(ring, edge)
    for _ in range(normal_iters):
        N = per_face_normals(X, F)
        areas = 0.5 * doublearea(X, F)
        C = face_centroids(X, F)
        sigma_s = mean_adjacent_distance(C, edge)
        if not sigma_s > 0:  # the mesh has collapsed to a point
            break
        G = _guidance_normals(N, areas, pat)
        N = _joint_bilateral_step(N, G, areas, C, nbr, sigma_s, sigma_r)
        X = vertex_update(X, F, N, vertex_iters)
    return X
