"""Exceptions raised by :mod:`imdnet` (no torch import: an application can catch them cheaply).

Every error about the caller's input derives from :class:`ImdnetError` (a ``ValueError``)::

    ImdnetError (ValueError)            a bad argument value or option; the base of the family
    ├── ModelFileError                  a model or checkpoint file: missing, truncated, tampered with, not fitting
    ├── ShapeBuildError                 a source shape that cannot enter a dataset
    ├── StaleRunError                   a run folder that holds a run made with other settings
    └── TrainingError (RuntimeError)    training diverged (a non-finite loss): options or data, not a bug
    InternalError (RuntimeError)        a broken internal invariant: a bug (the one class of icosphere.errors)

Errors of the lower libraries pass through unchanged (``sphparam.MeshTopologyError`` for a mesh that is not closed
genus 0, ``sphparam.MeshIOError`` for an unreadable file, ...). Wrong argument *types* of the array and tensor
functions stay ``TypeError``: a programming error of the caller.
"""

from __future__ import annotations

from icosphere.errors import InternalError

__all__ = ["ImdnetError", "InternalError", "ModelFileError", "ShapeBuildError", "StaleRunError", "TrainingError"]


class ImdnetError(ValueError):
    """The base of every :mod:`imdnet` error about the caller's input; raised itself for a bad argument value.

    Examples
    --------
    >>> import numpy as np, icosphere, imdnet
    >>> V, F = icosphere.icosphere(1)
    >>> try:
    ...     imdnet.gaussian_normal_noise(V, F, b="loud")
    ... except imdnet.ImdnetError as e:
    ...     print(e)
    b must be a number or one of ('low', 'medium', 'high'), got 'loud'
    """


class ModelFileError(ImdnetError):
    """A model or checkpoint file that is missing, truncated, tampered with or does not fit the model."""


class ShapeBuildError(ImdnetError):
    """A source shape that cannot enter the dataset (the message says why)."""


class StaleRunError(ImdnetError):
    """A variant folder holds a run made with other settings (steps, seed, data)."""


class TrainingError(ImdnetError, RuntimeError):
    """Training diverged: a non-finite loss. The usual causes are the options (a learning rate too high, loss
    weights too large) or the data; the message names the epoch and step and what to try."""
