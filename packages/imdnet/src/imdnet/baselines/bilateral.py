r"""Bilateral normal filtering (BNF) of Zheng et al. 2011, local iterative scheme.

Y. Zheng, H. Fu, O. K.-C. Au, C.-L. Tai, "Bilateral normal filtering for mesh denoising", IEEE TVCG 17(10),
1521-1530, 2011. Parameter names and defaults follow the authors' comparison code released with Zhang et al.
2015 (``bldeng/GuidedDenoising``, ``BilateralNormalFilteringForMeshDenoising::initParameters``):
σ_s = 0.35, σ_c = 1 × the mean centroid distance of edge-adjacent faces, 20 normal and 10 vertex iterations,
vertex-ring ("common vertices") neighbourhood.
"""

from __future__ import annotations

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

__all__ = ["bilateral_normal_filter"]


def _rows(A: sparse.csr_matrix) -> np.ndarray:
    """(nnz,) row index of every stored entry of a CSR matrix, in the order of ``A.indices``."""
    return np.repeat(np.arange(A.shape[0]), np.diff(A.indptr))


def _bnf_step(N: np.ndarray, nbr: sparse.csr_matrix, spatial: np.ndarray, sigma_s: float) -> np.ndarray:
    r"""One BNF normal iteration: :math:`n_i \leftarrow \mathrm{normalize}\big(\sum_{j \in N(i)} w_{ij}\,
    e^{-\|n_i - n_j\|^2 / 2\sigma_s^2} n_j\big)`.

    Parameters
    ----------
    N : (m, 3) float64 array
        Current unit face normals.
    nbr : (m, m) scipy.sparse.csr_matrix
        Neighbourhood pattern (only its ``indptr`` / ``indices`` are used).
    spatial : (nnz,) float64 array
        Fixed per-entry weights ``A_j exp(-|c_i - c_j|^2 / 2 σ_c^2)`` in the order of ``nbr.indices``.
    sigma_s : float
        Range standard deviation.

    Returns
    -------
    N_new : (m, 3) float64 array
        Faces whose weights all vanish keep their normal.
    """
    rows, cols = _rows(nbr), nbr.indices
    d2 = np.sum((N[rows] - N[cols]) ** 2, axis=1)  # (nnz,)
    W = sparse.csr_matrix((spatial * np.exp(-0.5 * d2 / sigma_s**2), cols, nbr.indptr), shape=nbr.shape)
    return normalize_rows(W @ N, N)


def bilateral_normal_filter(V: np.ndarray, F: np.ndarray, sigma_s: float = 0.35, normal_iters: int = 20,
                            vertex_iters: int = 10, sigma_c: float | None = None) -> np.ndarray:
    r"""Denoise a mesh by bilateral filtering of its face normals, then fitting the vertices to them (BNF).

    Normal step (Zheng et al. 2011, local iterative scheme, Eq. 5 / 6), repeated ``normal_iters`` times:

    .. math:: n_i \leftarrow \mathrm{normalize}\Big(\sum_{f_j \in \mathcal N(i)} A_j\,
              W_c(\|c_i - c_j\|)\, W_s(\|n_i - n_j\|)\, n_j\Big), \qquad W_\sigma(x) = e^{-x^2 / 2\sigma^2}

    with :math:`\mathcal N(i)` the **vertex ring** of face :math:`f_i` (every face sharing at least one vertex
    with it, :math:`f_i` itself excluded), :math:`A_j` the face areas and :math:`c_j` the centroids of the
    *input* mesh (fixed during the normal iterations; only the normals evolve). Then ``vertex_iters`` iterations
    of the vertex update of Sun et al. 2007 (:func:`sphparam.mesh.vertex_update`) match the vertices to
    the filtered normals.

    The vertex-ring neighbourhood is the default ("common vertices") of the comparison implementation released
    by Zhang et al. 2015; ``face_adjacency(F, n, "edge")`` would give the edge-neighbour variant. Unlike that
    implementation, which keeps boundary vertices fixed in the final vertex update, every vertex moves here
    (the benchmark meshes are closed).

    Parameters
    ----------
    V : (n, 3) float array
        Vertex positions of a triangle mesh (any genus, boundaries allowed).
    F : (m, 3) int array
        Triangles, consistently oriented.
    sigma_s : float
        Range standard deviation :math:`\sigma_s` on :math:`\|n_i - n_j\|`, ``> 0``.
    normal_iters : int
        Normal filtering iterations, ``>= 0``.
    vertex_iters : int
        Vertex update iterations, ``>= 0``.
    sigma_c : float or None
        Spatial standard deviation :math:`\sigma_c` in the units of ``V``, ``> 0``; ``None`` (default) uses the
        mean distance between the centroids of edge-adjacent faces, which makes the filter scale-invariant.

    Returns
    -------
    V_denoised : (n, 3) float64 array
        A new array, same vertex order as ``V``; ``V`` itself is never modified.

    Raises
    ------
    TypeError
        If ``V`` / ``F`` are not real / integer arrays, or a parameter has the wrong type.
    ValueError
        On bad shapes, non-finite ``V``, out-of-range indices, non-positive sigmas or negative iteration counts.

    Examples
    --------
    >>> import icosphere, numpy as np
    >>> from imdnet.baselines import bilateral_normal_filter
    >>> from imdnet.metrics import angular_error
    >>> from imdnet.noise import gaussian_normal_noise
    >>> V, F = icosphere.icosphere(3)
    >>> W = gaussian_normal_noise(V, F, 0.3, seed=0)
    >>> X = bilateral_normal_filter(W, F)
    >>> bool(angular_error(X, V, F) < 0.5 * angular_error(W, V, F))
    True
    """
    X, F = check_arrays(V, F, copy=True)
    sigma_s = check_positive(sigma_s, "sigma_s")
    normal_iters = check_iterations(normal_iters, "normal_iters")
    vertex_iters = check_iterations(vertex_iters, "vertex_iters")
    if sigma_c is not None:
        sigma_c = check_positive(sigma_c, "sigma_c")
    if normal_iters == 0 and vertex_iters == 0:
        return X
    n = X.shape[0]
    N = per_face_normals(X, F)  # (m, 3)
    areas = 0.5 * doublearea(X, F)  # (m,)
    C = face_centroids(X, F)  # (m, 3)
    if sigma_c is None:
        sigma_c = mean_adjacent_distance(C, face_adjacency(F, n, "edge"))
        if not np.isfinite(sigma_c) or sigma_c <= 0:  # no edge-adjacent faces: nothing to filter against
            sigma_c = 1.0
    nbr = face_adjacency(F, n, "vertex")
    rows, cols = _rows(nbr), nbr.indices
    d2 = np.sum((C[rows] - C[cols]) ** 2, axis=1)  # (nnz,)
    spatial = areas[cols] * np.exp(-0.5 * d2 / sigma_c**2)  # (nnz,)
    for _ in range(normal_iters):
        N = _bnf_step(N, nbr, spatial, sigma_s)
    return vertex_update(X, F, N, vertex_iters)
