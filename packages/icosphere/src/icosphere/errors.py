"""Exceptions of :mod:`icosphere`, and the one :class:`InternalError` of the four libraries.

Each library has one base class for the errors that are about the caller's input (``IcosphereError``,
``sphparam.SphparamError``, ``icoconv.IcoconvError``, ``imdnet.ImdnetError``, each a ``ValueError``), so that
an application can tell "the input was refused" from "the library broke". A broken internal invariant is
:class:`InternalError`, defined once here (the lowest package) and re-exported by the others: it is never the
caller's fault, and it is not a ``ValueError``, so no ``except ValueError`` meant for bad input swallows it.
"""

from __future__ import annotations

__all__ = ["IcosphereError", "InternalError", "one_line"]


class IcosphereError(ValueError):
    """A bad argument value of an :mod:`icosphere` function (the message names the argument).

    Wrong argument *types* (e.g. a float level) stay ``TypeError``: a programming error of the caller.

    Examples
    --------
    >>> import icosphere
    >>> try:
    ...     icosphere.icosphere(11)
    ... except icosphere.IcosphereError as e:
    ...     print(e)
    r must be in 0..10, got 11
    >>> issubclass(icosphere.IcosphereError, ValueError)
    True
    """


class InternalError(RuntimeError):
    """An internal invariant of icosphere, sphparam, icoconv or imdnet broke: a bug, not a problem of the input.

    The same class is ``icosphere.InternalError``, ``sphparam.InternalError``, ``icoconv.InternalError`` and
    ``imdnet.InternalError``. Report it with the input that triggered it.

    Examples
    --------
    >>> issubclass(InternalError, ValueError), issubclass(InternalError, IcosphereError)
    (False, False)
    """


def one_line(e: BaseException) -> str:
    """The message of ``e`` on one line (runs of white space, newlines included, as one space), or its type's name
    when it has none: how the four libraries and the CLI quote an exception inside their own messages.

    Examples
    --------
    >>> one_line(OSError("disk\\n  full")), one_line(KeyError())
    ('disk full', 'KeyError')
    """
    return " ".join(str(e).split()) or type(e).__name__
