r"""Linear smoothing baselines: explicit Laplacian smoothing (uniform or cotangent weights) and Taubin's λ|μ.

Both move every vertex towards a weighted mean of its edge neighbours,
:math:`x_i \leftarrow x_i + \lambda \big(\sum_j w_{ij} x_j - x_i\big)` with :math:`\sum_j w_{ij} = 1`, as sparse
matrix products. Vertices without neighbours (in no face) never move.
"""

from __future__ import annotations

import math
import numbers

import igl
import numpy as np
from scipy import sparse

from imdnet.errors import ImdnetError
from sphparam import mesh

from ._checks import check_iterations, check_positive

__all__ = ["laplacian_smoothing", "taubin_smoothing"]

WEIGHTS = ("cotangent", "uniform")


def _cotangent_operator(X: np.ndarray, F: np.ndarray, U: sparse.csr_matrix) -> sparse.csr_matrix:
    """(n, n) row-normalised clamped cotangent weights; rows whose weights all vanish use ``U`` instead."""
    L = igl.cotmatrix(X, F).tocsr()  # off-diagonal (cot a + cot b) / 2, diagonal minus the row sum
    L.setdiag(0.0)
    L.eliminate_zeros()
    L.data = np.where(np.isfinite(L.data), np.maximum(L.data, 0.0), 0.0)  # clamp obtuse (negative) weights
    s = np.asarray(L.sum(axis=1)).ravel()  # (n,)
    ok = s > 0
    inv = np.divide(1.0, s, out=np.zeros_like(s), where=ok)
    return (sparse.diags(inv) @ L + sparse.diags((~ok).astype(np.float64)) @ U).tocsr()


def laplacian_smoothing(V: np.ndarray, F: np.ndarray, iterations: int = 10, lamb: float = 0.5,
                        weights: str = "cotangent") -> np.ndarray:
    r"""Explicit Laplacian smoothing: ``iterations`` steps :math:`x_i \leftarrow x_i + \lambda (\bar x_i - x_i)`.

    :math:`\bar x_i = \sum_j w_{ij} x_j / \sum_j w_{ij}` over the edge neighbours of vertex ``i``:

    - ``"uniform"``: :math:`w_{ij} = 1` (the umbrella operator; with ``lamb = 1`` one step replaces every vertex
      by the mean of its neighbours);
    - ``"cotangent"``: :math:`w_{ij} = \max(0, (\cot\alpha_{ij} + \cot\beta_{ij}) / 2)` from ``igl.cotmatrix``
      of the *current* mesh (recomputed every step, so this is the normalised explicit curvature flow of Desbrun
      et al. 1999). Cotangent weights are negative across edges opposite obtuse angles; they are **clamped to
      zero** so that :math:`\bar x_i` stays a convex combination of the neighbours. A vertex whose weights all
      vanish (or are not finite, e.g. around zero-area faces) falls back to uniform weights.

    Parameters
    ----------
    V : (n, 3) float array
        Vertex positions.
    F : (m, 3) int array
        Triangles.
    iterations : int
        Number of steps, ``>= 0``.
    lamb : float
        Step size λ, ``> 0`` (``<= 1`` keeps each step a convex combination).
    weights : {"cotangent", "uniform"}
        Edge weights.

    Returns
    -------
    V_smooth : (n, 3) float64 array
        A new array; ``V`` is never modified.

    Raises
    ------
    TypeError
        On non-numeric ``V`` / ``F`` or parameters of the wrong type.
    ValueError
        On bad arrays (``sphparam.MeshTopologyError``), ``lamb <= 0``, negative ``iterations``, unknown ``weights``.

    Examples
    --------
    >>> import icosphere, numpy as np
    >>> from imdnet.baselines import laplacian_smoothing
    >>> V, F = icosphere.icosphere(2)
    >>> X = laplacian_smoothing(V, F, iterations=5)
    >>> r = np.linalg.norm(X, axis=1)
    >>> bool(r.max() < 1.0)  # a sphere shrinks under Laplacian smoothing
    True
    """
    X, F = mesh.check_arrays(V, F, copy=True)
    iterations = check_iterations(iterations, "iterations")
    lamb = check_positive(lamb, "lamb")
    if not isinstance(weights, str):
        raise TypeError(f"weights must be one of {WEIGHTS}, got {type(weights).__name__}")
    if weights not in WEIGHTS:
        raise ImdnetError(f"weights must be one of {WEIGHTS}, got {weights!r}")
    if iterations == 0:
        return X
    U, has = mesh.neighbour_mean_operator(F, X.shape[0])
    for _ in range(iterations):
        M = _cotangent_operator(X, F, U) if weights == "cotangent" else U
        X = X + lamb * np.where(has[:, None], M @ X - X, 0.0)
    return X


def taubin_smoothing(V: np.ndarray, F: np.ndarray, lamb: float = 0.5, mu: float = -0.53,
                     iterations: int = 10) -> np.ndarray:
    r"""Taubin's λ|μ smoothing: alternate a shrinking step (λ > 0) and an inflating step (μ < -λ).

    G. Taubin, "A signal processing approach to fair surface design", SIGGRAPH 1995. Each of the ``iterations``
    passes applies :math:`x \leftarrow x + \lambda (\bar x - x)` then :math:`x \leftarrow x + \mu (\bar x - x)`
    with the uniform neighbour mean :math:`\bar x_i` (Taubin's umbrella weights :math:`w_{ij} = 1 / |N(i)|`).
    The transfer function :math:`(1 - \lambda k)(1 - \mu k)` passes low frequencies below
    :math:`k_{PB} = 1/\lambda + 1/\mu` (0.113 for the defaults) with little shrinkage. The arguments are
    checked here, then :func:`sphparam.mesh.taubin_smoothing` smooths.

    Parameters
    ----------
    V : (n, 3) float array
        Vertex positions.
    F : (m, 3) int array
        Triangles.
    lamb : float
        Shrinking step λ, ``> 0``.
    mu : float
        Inflating step μ, ``< -lamb`` (Taubin's condition :math:`0 < \lambda < -\mu`).
    iterations : int
        Number of λ|μ passes (2 × ``iterations`` steps), ``>= 0``.

    Returns
    -------
    V_smooth : (n, 3) float64 array
        A new array; ``V`` is never modified.

    Raises
    ------
    TypeError
        On non-numeric ``V`` / ``F`` or parameters of the wrong type.
    ValueError
        On bad arrays (``sphparam.MeshTopologyError``), ``lamb <= 0``, ``mu >= -lamb`` or negative ``iterations``.

    Examples
    --------
    >>> import icosphere, numpy as np
    >>> from imdnet.baselines import laplacian_smoothing, taubin_smoothing
    >>> V, F = icosphere.icosphere(2)
    >>> shrink = lambda X: 1 - np.linalg.norm(X, axis=1).mean()
    >>> bool(shrink(taubin_smoothing(V, F)) < 0.1 * shrink(laplacian_smoothing(V, F, weights="uniform")))
    True
    """
    X, F = mesh.check_arrays(V, F, copy=True)
    lamb = check_positive(lamb, "lamb")
    if isinstance(mu, bool) or not isinstance(mu, numbers.Real):
        raise TypeError(f"mu must be a real number, got {type(mu).__name__}")
    if not (math.isfinite(mu) and mu < -lamb):
        raise ImdnetError(f"mu must be finite and < -lamb = {-lamb} (0 < lamb < -mu), got {mu}")
    iterations = check_iterations(iterations, "iterations")
    return mesh.taubin_smoothing(X, F, lamb, mu, iterations)
