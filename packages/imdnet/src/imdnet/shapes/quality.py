"""`triangle_angles`: interior angles of every triangle, the quality measure of the remeshed shapes."""

from __future__ import annotations

import numpy as np

from imdnet.errors import ImdnetError
from sphparam.mesh import internal_angles

__all__ = ["triangle_angles"]


def triangle_angles(V, F) -> np.ndarray:
    """Interior angles of every triangle, in degrees.

    Parameters
    ----------
    V : (n, 3) float64 array
        Vertex positions.
    F : (m, 3) int64 array
        Triangles.

    Returns
    -------
    A : (m, 3) float64 array
        ``A[f, j]`` is the angle at corner ``F[f, j]``; each row sums to 180.

    Examples
    --------
    >>> import numpy as np
    >>> triangle_angles(np.eye(3), np.array([[0, 1, 2]])).round(6).tolist()
    [[60.0, 60.0, 60.0]]
    """
    V = np.asarray(V, dtype=np.float64)
    F = np.asarray(F)
    if V.ndim != 2 or V.shape[1] != 3:
        raise ImdnetError(f"V must be (n, 3), got {V.shape}")
    if F.ndim != 2 or F.shape[1] != 3 or (F.size and (F.min() < 0 or F.max() >= len(V))):
        raise ImdnetError(f"F must be (m, 3) with indices in [0, {len(V) - 1}], got {F.shape}")
    return np.degrees(internal_angles(V, F))
