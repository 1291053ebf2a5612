"""The edges of the icosphere, once each: the ``edge_index`` of graph libraries."""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from ._checks import check_level, readonly
from .grid import icosphere

__all__ = ["edges"]


@lru_cache(maxsize=None)
def edges(r: int) -> np.ndarray:
    """The unique undirected edges of ``icosphere(r)``, as the ``(2, E)`` index array of graph libraries.

    Column ``k`` is one edge ``(i, j)`` with ``i < j``; the columns are sorted by ``i``, then ``j``. Graph
    libraries that want both directions (PyTorch Geometric's ``edge_index`` of an undirected graph) take
    ``np.hstack([E, E[::-1]])``.

    Parameters
    ----------
    r : int
        Subdivision level, ``0..10``.

    Returns
    -------
    E : (2, 30·4^r) int64 array
        Read-only (a cached array: ``E.copy()`` to modify it).

    Examples
    --------
    >>> E = edges(1)
    >>> E.shape
    (2, 120)
    >>> bool((E[0] < E[1]).all())
    True
    """
    F = icosphere(check_level(r))[1]
    pairs = np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]])  # (3·F, 2): every edge twice
    pairs.sort(axis=1)
    unique = np.unique(pairs, axis=0)  # sorted rows
    return readonly(np.ascontiguousarray(unique.T.astype(np.int64)))
