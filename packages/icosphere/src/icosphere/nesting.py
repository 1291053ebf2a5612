"""Nesting of the levels: the coarse grid is a subset of the fine one."""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from ._checks import check_level, readonly
from .atlas import atlas_shape, pixel_to_vertex
from .errors import IcosphereError

__all__ = ["coarsen_index"]


@lru_cache(maxsize=None)
def coarsen_index(r: int) -> np.ndarray:
    """Level-``r`` id of every level-``(r-1)`` vertex.

    Coarse pixel ``(c, h, w)`` is fine pixel ``(c, 2h, 2w)``; the poles map to the poles. The positions
    agree exactly: ``icosphere(r)[0][coarsen_index(r)] == icosphere(r - 1)[0]``.

    Parameters
    ----------
    r : int
        Fine level, 1..10.

    Returns
    -------
    idx : (10·4^(r-1) + 2,) int64 array
        Read-only.

    Examples
    --------
    >>> coarsen_index(1).tolist()
    [0, 2, 8, 10, 16, 18, 24, 26, 32, 34, 40, 41]
    """
    r = check_level(r)
    if r == 0:
        raise IcosphereError("coarsen_index needs a fine level r >= 1, got 0")
    C, H, W = atlas_shape(r)
    fine_pix = pixel_to_vertex(r)[:, ::2, ::2].ravel()
    poles = np.array([C * H * W, C * H * W + 1], dtype=np.int64)
    return readonly(np.concatenate([fine_pix, poles]))
