"""Light-weight array checks for functions that receive an already validated mesh."""

from __future__ import annotations

import numpy as np

from .errors import SphparamError


def as_points(X, name: str, n: int | None = None) -> np.ndarray:
    """Return ``X`` as a C-contiguous float64 ``(n, 3)`` array of finite numbers, or raise."""
    X = np.asarray(X)
    if X.ndim != 2 or X.shape[1] != 3 or (n is not None and len(X) != n):
        want = f"({n}, 3)" if n is not None else "(n, 3)"
        raise SphparamError(f"{name} must be {want}, got {X.shape}")
    if not (np.issubdtype(X.dtype, np.floating) or np.issubdtype(X.dtype, np.integer)):
        raise TypeError(f"{name} must be a float array, got {X.dtype}")
    X = np.ascontiguousarray(X, dtype=np.float64)
    if not np.isfinite(X).all():
        raise SphparamError(f"{name} has NaN or infinite entries")
    return X


def as_faces(F, n_vertices: int, name: str = "F") -> np.ndarray:
    """Return ``F`` as a C-contiguous int64 ``(m, 3)`` array with indices in ``0..n_vertices-1``, or raise.

    The range check comes before any libigl call: libigl crashes the process on a bad index.
    """
    F = np.asarray(F)
    if F.ndim != 2 or F.shape[1] != 3:
        raise SphparamError(f"{name} must be (m, 3) int, got {F.shape}")
    if not np.issubdtype(F.dtype, np.integer):
        raise TypeError(f"{name} must be an integer array, got {F.dtype}")
    F = np.ascontiguousarray(F, dtype=np.int64)
    if len(F) and (F.min() < 0 or F.max() >= n_vertices):
        raise SphparamError(f"{name} has indices outside 0..{n_vertices - 1} (min {F.min()}, max {F.max()})")
    return F


def as_unit_vectors(S, name: str, n: int) -> np.ndarray:
    """Return ``S`` as ``(n, 3)`` float64 unit vectors (norm 1 to 1e-6), or raise."""
    S = as_points(S, name, n)
    norms = np.linalg.norm(S, axis=1)
    err = float(np.abs(norms - 1.0).max()) if len(S) else 0.0
    if err > 1e-6:
        raise SphparamError(f"{name} must hold unit vectors (a spherical map), max | |s| - 1 | = {err:.3g}")
    return S
