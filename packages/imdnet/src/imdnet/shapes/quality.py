"""`triangle_angles`: interior angles of every triangle, the quality measure of the remeshed shapes."""

from __future__ import annotations

import numpy as np

from sphparam.mesh import check_arrays, internal_angles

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
    V, F = check_arrays(V, F)
    return np.degrees(internal_angles(V, F))
