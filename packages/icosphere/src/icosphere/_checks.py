"""Argument checks shared by the public functions."""

from __future__ import annotations

import numbers

from .errors import IcosphereError

MAX_LEVEL = 10


def check_level(r: object, name: str = "r") -> int:
    """Return ``r`` as an int after checking it is a subdivision level in ``0..MAX_LEVEL``.

    Raises
    ------
    TypeError
        If ``r`` is not an integer (bools are refused too).
    IcosphereError
        If ``r`` is negative or larger than ``MAX_LEVEL``.
    """
    if isinstance(r, bool) or not isinstance(r, numbers.Integral):
        raise TypeError(f"{name} must be an int subdivision level, got {type(r).__name__}")
    r = int(r)
    if not 0 <= r <= MAX_LEVEL:
        raise IcosphereError(f"{name} must be in 0..{MAX_LEVEL}, got {r}")
    return r


def readonly(a):
    """Mark a cached array read-only so that callers cannot corrupt the cache."""
    a.setflags(write=False)
    return a
