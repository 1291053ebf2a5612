"""One-ring neighbours of every icosphere vertex."""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from ._checks import check_level, readonly
from .atlas import LATTICE_DIRECTIONS, atlas_shape, padded_index

__all__ = ["neighbors", "lattice_neighbors", "pentagon_mask"]


@lru_cache(maxsize=None)
def lattice_neighbors(r: int) -> np.ndarray:
    """The vertex at each of the six lattice directions of every atlas pixel.

    Entry ``[p, j]`` is the vertex at ``(h, w) + e_j`` of pixel ``p = (c, h, w)`` in chart ``c``'s own
    frame (``e_j`` = :data:`icosphere.atlas.LATTICE_DIRECTIONS`), read through :func:`padded_index`. At the
    10 atlas pentagon pixels one direction is a padding corner (``-1``) or repeats the next one.

    Returns
    -------
    L : (10·4^r, 6) int64 array
        Read-only.

    Examples
    --------
    >>> lattice_neighbors(1)[5].tolist()   # pixel (0, 1, 1): an ordinary valence-6 vertex
    [6, 8, 12, 4, 0, 1]
    """
    C, H, W = atlas_shape(check_level(r))
    index, _ = padded_index(r)
    c, h, w = np.meshgrid(np.arange(C), np.arange(H), np.arange(W), indexing="ij")
    cols = [index[c, h + 1 + dh, w + 1 + dw].ravel() for dh, dw in LATTICE_DIRECTIONS]
    return readonly(np.stack(cols, axis=1))


@lru_cache(maxsize=None)
def neighbors(r: int) -> np.ndarray:
    """Counter-clockwise one-ring of every vertex.

    For atlas pixels the ring starts at the chart's +w neighbour (lattice direction ``e0``) and runs
    counter-clockwise seen from outside. The 12 valence-5 vertices (10 atlas pentagons, 2 poles) have
    ``-1`` in the last column. The north pole's ring is ``(c, H-1, 0)`` for ``c = 0..4``; the south pole's
    is ``(c, 0, W-1)`` for ``c = 4..0``.

    Returns
    -------
    N : (10·4^r + 2, 6) int64 array
        Read-only.

    Examples
    --------
    >>> N = neighbors(2)
    >>> int((N[:, 5] < 0).sum())
    12
    """
    C, H, W = atlas_shape(check_level(r))
    L = lattice_neighbors(r).copy()
    # pentagon pixels: drop the padding corner (-1) or the repeated neighbour, keep the CCW order
    for p in np.flatnonzero((L < 0).any(axis=1) | (L == np.roll(L, -1, axis=1)).any(axis=1)):
        ring = [v for j, v in enumerate(L[p]) if v >= 0 and v != L[p, (j + 1) % 6]]
        L[p] = ring + [-1] * (6 - len(ring))
    poles = np.full((2, 6), -1, dtype=np.int64)
    c = np.arange(C)
    poles[0, :5] = c * H * W + (H - 1) * W
    poles[1, :5] = (c * H * W + W - 1)[::-1]
    return readonly(np.concatenate([L, poles], axis=0))


@lru_cache(maxsize=None)
def pentagon_mask(r: int) -> np.ndarray:
    """True at the 12 valence-5 vertices (10 atlas pixels ``(c, 0, 0)``, ``(c, 0, H)`` and the poles).

    Returns
    -------
    mask : (10·4^r + 2,) bool array
        Read-only.

    Examples
    --------
    >>> import numpy as np
    >>> np.flatnonzero(pentagon_mask(0)).tolist() == list(range(12))
    True
    """
    return readonly(neighbors(r)[:, 5] < 0)
