"""Argument checks shared by the layers (``check_*`` raise, nothing is coerced)."""

from __future__ import annotations

import numbers

import torch

from .errors import IcoconvError

__all__ = ["KINDS", "check_kind", "check_level", "check_positive_int", "check_choice", "check_bool", "check_field",
           "orientations"]

#: Number of orientation channels ``R`` of each field kind.
KINDS = {"scalar": 1, "regular": 6}


def check_kind(kind: object, name: str = "kind") -> str:
    """Return ``kind`` after checking it is ``"scalar"`` or ``"regular"``."""
    if not isinstance(kind, str):
        raise TypeError(f"{name} must be 'scalar' or 'regular', got {type(kind).__name__}")
    if kind not in KINDS:
        raise IcoconvError(f"{name} must be 'scalar' or 'regular', got {kind!r}")
    return kind


def orientations(kind: str) -> int:
    """Number of orientation channels ``R`` (1 or 6) of a field kind."""
    return KINDS[check_kind(kind)]


def check_positive_int(value: object, name: str, minimum: int = 1) -> int:
    """Return ``value`` as an int after checking it is an integer ``>= minimum`` (bools refused)."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise TypeError(f"{name} must be an int, got {type(value).__name__}")
    if value < minimum:
        raise IcoconvError(f"{name} must be >= {minimum}, got {value}")
    return int(value)


def check_level(r: object, name: str = "r", minimum: int = 1, maximum: int = 10) -> int:
    """Return ``r`` after checking it is a subdivision level in ``minimum..maximum``."""
    if isinstance(r, bool) or not isinstance(r, numbers.Integral):
        raise TypeError(f"{name} must be an int subdivision level, got {type(r).__name__}")
    if not minimum <= r <= maximum:
        raise IcoconvError(f"{name} must be in {minimum}..{maximum} here, got {r}")
    return int(r)


def check_choice(value: object, name: str, choices: tuple) -> object:
    """Return ``value`` after checking it is one of ``choices``."""
    if value not in choices:
        raise IcoconvError(f"{name} must be one of {choices}, got {value!r}")
    return value


def check_bool(value: object, name: str) -> bool:
    """Return ``value`` after checking it is a ``bool`` (a layer's switch; ``0`` / ``1`` are refused)."""
    if not isinstance(value, bool):
        raise TypeError(f"{name} must be a bool, got {type(value).__name__}")
    return value


def check_field(x: object, name: str, r: int | None = None, kind: str | None = None,
                channels: int | None = None) -> torch.Tensor:
    """Check that ``x`` is an atlas field ``(B, C, R, 5, H, W)`` at level ``r`` of the given kind.

    Raises
    ------
    TypeError
        If ``x`` is not a floating-point tensor.
    IcoconvError
        If the shape does not match (the message gives the expected and the actual shape).
    """
    if not isinstance(x, torch.Tensor):
        raise TypeError(f"{name} must be a torch.Tensor, got {type(x).__name__}")
    if not x.is_floating_point():
        raise TypeError(f"{name} must be a floating-point tensor, got {x.dtype}")
    R = None if kind is None else KINDS[kind]
    H = None if r is None else 2**r
    expect = ("B", channels if channels is not None else "C", R if R is not None else "R", 5,
              H if H is not None else "H", 2 * H if H is not None else "W")
    bad = x.ndim != 6
    if not bad:
        B_, C_, R_, five, H_, W_ = x.shape
        bad = (five != 5 or (channels is not None and C_ != channels) or (R is not None and R_ != R)
               or (R is None and R_ not in (1, 6)) or (H is not None and (H_, W_) != (H, 2 * H))
               or (H is None and W_ != 2 * H_))
    if bad:
        shown = "(" + ", ".join(str(e) for e in expect) + ")"
        raise IcoconvError(f"{name} must be a {shown} atlas tensor, got {tuple(x.shape)}")
    return x
