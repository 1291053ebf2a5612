"""Transfer values on the icosphere back to the vertices of the user's own mesh."""

from __future__ import annotations

from functools import lru_cache

import numpy as np

import icosphere

from .errors import SphparamError
from .mesh import check_unit_vectors
from .raycast import RadialLocator

__all__ = ["transfer_back"]


@lru_cache(maxsize=4)
def _icosphere_locator(r: int) -> RadialLocator:
    V, F = icosphere.icosphere(r)
    return RadialLocator(V, F)


def transfer_back(remeshing, S, values) -> np.ndarray:
    """Interpolate per-icosphere-vertex values at the original vertices.

    Each ``S[j]`` is located in the icosphere's chordal triangulation (the ray from the origin through
    ``S[j]``) and the values of that triangle's three vertices are blended with its barycentric
    coordinates. The interpolation is exact for values that are affine in the chordal position: with
    ``values = A @ icosphere_vertices + b`` it returns ``A @ x_j + b`` at the chord point ``x_j`` under ``S[j]``.

    Parameters
    ----------
    remeshing : Remeshing or int
        The remeshing the values live on (only its level ``r`` is used), or the level itself.
    S : (n, 3) float64 array
        Spherical map of the original vertices (the one the remeshing was made from).
    values : (N_v, k) or (N_v,) float array
        Values at the icosphere vertices, in atlas order.

    Returns
    -------
    out : (n, k) or (n,) float64 array

    Examples
    --------
    >>> import numpy as np, icosphere
    >>> V, F = icosphere.icosphere(3)
    >>> C, _ = icosphere.icosphere(2)
    >>> out = transfer_back(2, V, np.ones(len(C)))     # constants are reproduced
    >>> bool(np.allclose(out, 1.0))
    True
    """
    r = remeshing if isinstance(remeshing, (int, np.integer)) else remeshing.r
    n_ico = icosphere.n_vertices(r)
    values = np.asarray(values, dtype=np.float64)
    if values.shape[:1] != (n_ico,):
        raise SphparamError(f"values must have {n_ico} rows (one per icosphere vertex at r={r}), got {values.shape}")
    S = check_unit_vectors(S)
    loc = _icosphere_locator(int(r))
    face, bary = loc.locate(S)
    tri = loc.F[face]  # (n, 3)
    if values.ndim == 1:
        return np.einsum("nk,nk->n", bary, values[tri])
    return np.einsum("nk,nkc->nc", bary, values[tri])
