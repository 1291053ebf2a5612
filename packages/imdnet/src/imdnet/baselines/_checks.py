"""The scalar argument checks of the classical baselines, the guided filter and the pipeline's filter options.

Mesh arrays are checked by :func:`sphparam.mesh.check_arrays`, the one check every package uses."""

from __future__ import annotations

import math
import numbers

from imdnet.errors import ImdnetError

__all__ = ["check_positive", "check_iterations"]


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
