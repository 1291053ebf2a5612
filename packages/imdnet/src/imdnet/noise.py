r"""Synthetic mesh noise (§IV-A of the IMD-Net paper, plus two robustness variants).

All three functions scale their amplitude by the mean edge length :math:`l_e` of the input mesh (each
undirected edge counted once) and use area-weighted vertex normals :math:`n_v` (the normalised sum of the
incident faces' edge cross products). They take and return numpy arrays (float64 vertices) and are
deterministic for a given ``seed`` (``numpy.random.default_rng(seed)``; a ``Generator`` is used as is).

The paper writes the Gaussian noise as :math:`x \sim \mathcal{N}(0, b \cdot l_e)`; here ``b`` scales the
**standard deviation**: :math:`\sigma = b \cdot l_e` (not the variance).
"""

from __future__ import annotations

import math
import numbers

import numpy as np

from imdnet.errors import ImdnetError
from sphparam.mesh import check_arrays, mean_edge_length, per_vertex_normals

__all__ = ["NOISE_LEVELS", "gaussian_normal_noise", "impulsive_noise", "tangential_noise"]

#: Noise factors ``b`` of the paper's low / medium / high levels (σ = b · mean edge length).
NOISE_LEVELS = {"low": 0.1, "medium": 0.2, "high": 0.5}


def _validate_b(b: object) -> float:
    """``b`` as a float ``>= 0``; a level name of :data:`NOISE_LEVELS` is accepted too."""
    if isinstance(b, str):
        if b not in NOISE_LEVELS:
            raise ImdnetError(f"b must be a number or one of {tuple(NOISE_LEVELS)}, got {b!r}")
        return NOISE_LEVELS[b]
    if isinstance(b, bool) or not isinstance(b, numbers.Real):
        raise TypeError(f"b must be a real number or a noise level name, got {type(b).__name__}")
    if not (math.isfinite(b) and b >= 0):
        raise ImdnetError(f"b must be finite and >= 0, got {b}")
    return float(b)


def gaussian_normal_noise(V: np.ndarray, F: np.ndarray, b: float | str, seed: object = None) -> np.ndarray:
    r"""Gaussian noise along the vertex normals: :math:`\hat v_i = v_i + x_i n_{v_i}`, :math:`x_i \sim
    \mathcal{N}(0, \sigma^2)`, :math:`\sigma = b \cdot l_e` (the paper's :math:`\mathcal{N}(0, b \cdot l_e)`,
    with ``b`` scaling the standard deviation).

    Parameters
    ----------
    V : (n, 3) float array
        Vertex positions.
    F : (m, 3) int array
        Triangles (consistently oriented, so the area-weighted normals are meaningful).
    b : float or {"low", "medium", "high"}
        Noise factor ``>= 0``; level names map through :data:`NOISE_LEVELS` to 0.1 / 0.2 / 0.5.
    seed : int, numpy.random.Generator or None
        Passed to ``numpy.random.default_rng``; ``None`` draws fresh entropy (not reproducible).

    Returns
    -------
    V_noisy : (n, 3) float64 array
        A new array; vertices in no face (zero normal) are not moved.

    Raises
    ------
    TypeError
        If ``V`` is not of a real dtype or ``F`` not of an integer dtype (``sphparam.MeshTypeError``), or ``b`` is
        not a number or level name.
    ValueError
        On bad arrays (``sphparam.MeshTopologyError``: shape, non-finite ``V``, out-of-range indices; the rules of
        :func:`sphparam.mesh.check_arrays`), or as :class:`~imdnet.ImdnetError` on a negative / unknown ``b``.

    Examples
    --------
    >>> import icosphere, numpy as np
    >>> from imdnet.noise import gaussian_normal_noise
    >>> V, F = icosphere.icosphere(3)
    >>> W = gaussian_normal_noise(V, F, "medium", seed=0)
    >>> W.shape, W.dtype, bool(np.array_equal(W, gaussian_normal_noise(V, F, 0.2, seed=0)))
    ((642, 3), dtype('float64'), True)
    """
    V, F = check_arrays(V, F)
    sigma = _validate_b(b) * mean_edge_length(V, F)
    x = np.random.default_rng(seed).normal(0.0, 1.0, size=V.shape[0]) * sigma  # (n,)
    return V + x[:, None] * per_vertex_normals(V, F)


def impulsive_noise(V: np.ndarray, F: np.ndarray, fraction: float, b: float | str,
                    seed: object = None) -> np.ndarray:
    r"""Impulsive (salt-and-pepper) noise: a random subset of vertices jumps by :math:`\pm b \cdot l_e` along
    its normal.

    Exactly ``round(fraction · n)`` distinct vertices, drawn uniformly without replacement, are moved by
    :math:`s_i \, b \, l_e \, n_{v_i}` with a random sign :math:`s_i = \pm 1` (equal odds); all other vertices
    stay put. The displacement of a chosen vertex therefore has length exactly :math:`b \cdot l_e`.

    Parameters
    ----------
    V : (n, 3) float array
        Vertex positions.
    F : (m, 3) int array
        Triangles.
    fraction : float
        Share of vertices to corrupt, in ``[0, 1]``.
    b : float or {"low", "medium", "high"}
        Amplitude factor ``>= 0`` (impulses are usually larger than Gaussian levels, e.g. ``b = 1``).
    seed : int, numpy.random.Generator or None
        Passed to ``numpy.random.default_rng``.

    Returns
    -------
    V_noisy : (n, 3) float64 array

    Raises
    ------
    TypeError, ValueError
        As :func:`gaussian_normal_noise`, and if ``fraction`` is not a real number in ``[0, 1]``.

    Examples
    --------
    >>> import icosphere, numpy as np
    >>> from imdnet.noise import impulsive_noise
    >>> V, F = icosphere.icosphere(3)
    >>> W = impulsive_noise(V, F, fraction=0.1, b=1.0, seed=0)
    >>> int(np.count_nonzero(np.linalg.norm(W - V, axis=1) > 0))
    64
    """
    V, F = check_arrays(V, F)
    if isinstance(fraction, bool) or not isinstance(fraction, numbers.Real):
        raise TypeError(f"fraction must be a real number, got {type(fraction).__name__}")
    if not 0.0 <= fraction <= 1.0:
        raise ImdnetError(f"fraction must be in [0, 1], got {fraction}")
    amplitude = _validate_b(b) * mean_edge_length(V, F)
    rng = np.random.default_rng(seed)
    n = V.shape[0]
    chosen = rng.choice(n, size=int(round(fraction * n)), replace=False)
    sign = rng.choice(np.array([-1.0, 1.0]), size=chosen.size)
    x = np.zeros(n)
    x[chosen] = sign * amplitude
    return V + x[:, None] * per_vertex_normals(V, F)


def tangential_noise(V: np.ndarray, F: np.ndarray, b: float | str, seed: object = None) -> np.ndarray:
    r"""Gaussian noise in the tangent plane of each vertex (moves vertices within the surface, to first order).

    A 3-D draw :math:`g_i \sim \mathcal{N}(0, \sigma^2 I_3)`, :math:`\sigma = b \cdot l_e`, is projected onto
    the plane orthogonal to :math:`n_{v_i}`: :math:`\hat v_i = v_i + (I - n n^T) g_i`. Each of the two tangent
    components thus has standard deviation :math:`\sigma` (expected squared length :math:`2\sigma^2`), and the
    normal component is zero. Vertices without a normal are not moved.

    Parameters
    ----------
    V : (n, 3) float array
        Vertex positions.
    F : (m, 3) int array
        Triangles.
    b : float or {"low", "medium", "high"}
        Noise factor ``>= 0``.
    seed : int, numpy.random.Generator or None
        Passed to ``numpy.random.default_rng``.

    Returns
    -------
    V_noisy : (n, 3) float64 array

    Raises
    ------
    TypeError, ValueError
        As :func:`gaussian_normal_noise`.

    Examples
    --------
    >>> import icosphere, numpy as np
    >>> from imdnet.noise import tangential_noise
    >>> V, F = icosphere.icosphere(3)
    >>> D = tangential_noise(V, F, 0.2, seed=1) - V
    >>> radial = np.abs(np.sum(D * V, axis=1))  # on the unit sphere the normal is nearly the position
    >>> bool(radial.max() < 0.02 * np.linalg.norm(D, axis=1).max())
    True
    """
    V, F = check_arrays(V, F)
    sigma = _validate_b(b) * mean_edge_length(V, F)
    g = np.random.default_rng(seed).normal(0.0, 1.0, size=V.shape) * sigma  # (n, 3)
    N = per_vertex_normals(V, F)
    has_normal = np.any(N != 0, axis=1, keepdims=True)
    return V + np.where(has_normal, g - np.sum(g * N, axis=1, keepdims=True) * N, 0.0)
