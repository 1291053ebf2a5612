"""The input checks of the classical baselines and the guided filter (the mesh primitives they share with the
other packages live in :mod:`sphparam.mesh`)."""

from __future__ import annotations

import math
import numbers

import numpy as np

from imdnet.errors import ImdnetError

__all__ = [
    "validate_mesh",
    "check_positive",
    "check_iterations",
]


def validate_mesh(V: object, F: object) -> tuple[np.ndarray, np.ndarray]:
    """Check a triangle mesh and return a private float64 copy of ``V`` and C-contiguous int64 ``F``.

    Parameters
    ----------
    V : (n, 3) real array_like
        Vertex positions, all finite.
    F : (m, 3) integer array_like
        Triangles indexing ``0..n-1``.

    Returns
    -------
    V : (n, 3) float64 array
        A new C-contiguous array (never a view of the input, so callers may update it in place).
    F : (m, 3) int64 array
        C-contiguous (a copy only when a conversion is needed).

    Raises
    ------
    TypeError
        If ``V`` is not of a real numeric dtype or ``F`` not of an integer dtype (bool, complex, object fail).
    ImdnetError
        On a wrong shape, an empty mesh, non-finite coordinates or face indices outside ``0..n-1``.

    Examples
    --------
    >>> import numpy as np
    >>> V, F = validate_mesh([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, 2]])
    >>> V.dtype, F.dtype
    (dtype('float64'), dtype('int64'))
    >>> validate_mesh(V, np.zeros((120, 4), dtype=int))
    Traceback (most recent call last):
    ...
    imdnet.errors.ImdnetError: F must be (m, 3) int, got (120, 4)
    """
    V_in, F_in = np.asarray(V), np.asarray(F)
    if V_in.dtype.kind not in "fiu":
        raise TypeError(f"V must be (n, 3) float, got dtype {V_in.dtype}")
    if V_in.ndim != 2 or V_in.shape[1] != 3 or V_in.shape[0] == 0:
        raise ImdnetError(f"V must be (n, 3) float with n > 0, got {V_in.shape}")
    if F_in.dtype.kind not in "iu":
        raise TypeError(f"F must be (m, 3) int, got dtype {F_in.dtype}")
    if F_in.ndim != 2 or F_in.shape[1] != 3 or F_in.shape[0] == 0:
        raise ImdnetError(f"F must be (m, 3) int, got {F_in.shape}")
    V_out = np.array(V_in, dtype=np.float64, order="C", copy=True)
    if not np.all(np.isfinite(V_out)):
        raise ImdnetError(f"V must be finite, got {int(np.count_nonzero(~np.isfinite(V_out)))} non-finite coordinates")
    lo, hi = int(F_in.min()), int(F_in.max())
    if lo < 0 or hi >= V_out.shape[0]:
        raise ImdnetError(f"F must index vertices 0..{V_out.shape[0] - 1}, got indices {lo}..{hi}")
    return V_out, np.ascontiguousarray(F_in, dtype=np.int64)


def check_positive(value: object, name: str) -> float:
    """Return ``value`` as a float after checking that it is a finite real number ``> 0``.

    Raises
    ------
    TypeError
        If ``value`` is not a real number (``bool`` is rejected).
    ImdnetError
        If it is not finite or not positive.

    Examples
    --------
    >>> check_positive(0.35, "sigma_s")
    0.35
    >>> check_positive(0, "sigma_s")
    Traceback (most recent call last):
    ...
    imdnet.errors.ImdnetError: sigma_s must be finite and > 0, got 0
    """
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise TypeError(f"{name} must be a real number, got {type(value).__name__}")
    if not (math.isfinite(value) and value > 0):
        raise ImdnetError(f"{name} must be finite and > 0, got {value}")
    return float(value)


def check_iterations(value: object, name: str) -> int:
    """Return ``value`` as an int after checking that it is a non-negative integer.

    Raises
    ------
    TypeError
        If ``value`` is not an integer (``bool`` and ``float`` are rejected).
    ImdnetError
        If it is negative.

    Examples
    --------
    >>> check_iterations(10, "vertex_iters")
    10
    >>> check_iterations(-1, "vertex_iters")
    Traceback (most recent call last):
    ...
    imdnet.errors.ImdnetError: vertex_iters must be >= 0, got -1
    """
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise TypeError(f"{name} must be a non-negative int, got {type(value).__name__}")
    if value < 0:
        raise ImdnetError(f"{name} must be >= 0, got {value}")
    return int(value)
