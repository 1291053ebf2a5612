"""Exceptions of :mod:`icoconv`: :class:`IcoconvError` for bad argument values, and the shared
:class:`~icosphere.errors.InternalError` for a broken invariant (a bug)."""

from __future__ import annotations

from icosphere.errors import InternalError

__all__ = ["IcoconvError", "InternalError"]


class IcoconvError(ValueError):
    """A bad argument value of an :mod:`icoconv` layer or function: a kind, level, channel count, choice or tensor
    shape (the message names the argument and what was expected).

    Wrong argument *types* (a tensor that is no ``torch.Tensor``, an integer dtype, a float level) stay
    ``TypeError``: a programming error of the caller.

    Examples
    --------
    >>> import icoconv
    >>> try:
    ...     icoconv.S2S(1, 1, r=3, kernel_size=2)
    ... except icoconv.IcoconvError as e:
    ...     print(e)
    kernel_size must be one of (3, 1), got 2
    >>> issubclass(icoconv.IcoconvError, ValueError)
    True
    """
