"""The subdivided icosahedron ``I_r`` in atlas vertex order."""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from ._checks import check_level, readonly
from .atlas import atlas_shape, padded_index

__all__ = ["icosphere"]


def _level0_vertices() -> np.ndarray:
    """The 12 icosahedron vertices: U(c) (pixel (c,0,0)), L(c) (pixel (c,0,1)), N, S."""
    lat = np.arctan(0.5)
    V = np.zeros((12, 3))
    for c in range(5):
        for k, (az, la) in enumerate(((np.deg2rad(72.0 * c), lat), (np.deg2rad(36.0 + 72.0 * c), -lat))):
            V[2 * c + k] = (np.cos(la) * np.cos(az), np.cos(la) * np.sin(az), np.sin(la))
    V[10] = (0.0, 0.0, 1.0)
    V[11] = (0.0, 0.0, -1.0)
    return V


@lru_cache(maxsize=None)
def _vertices(r: int) -> np.ndarray:
    if r == 0:
        return readonly(_level0_vertices())
    coarse = _vertices(r - 1)
    index, _ = padded_index(r - 1)  # (5, Hc+2, Wc+2), poles included
    C, H, W = atlas_shape(r)
    Hc, Wc = H // 2, W // 2
    Pc = coarse[index]  # (5, Hc+2, Wc+2, 3); corners read vertex -1 but are never used below
    fine = np.zeros((C, H, W, 3))
    base = Pc[:, 1 : Hc + 1, 1 : Wc + 1]  # coarse (h, w)
    for (dh, dw), other in (((1, 0), Pc[:, 2 : Hc + 2, 1 : Wc + 1]),  # midpoint with (h+1, w)
                            ((0, 1), Pc[:, 1 : Hc + 1, 2 : Wc + 2]),  # midpoint with (h, w+1)
                            ((1, 1), Pc[:, 2 : Hc + 2, 2 : Wc + 2])):  # midpoint with (h+1, w+1)
        mid = base + other
        fine[:, dh::2, dw::2] = mid / np.linalg.norm(mid, axis=-1, keepdims=True)
    fine[:, 0::2, 0::2] = base  # old vertices are kept bit-exactly (nesting identity)
    return readonly(np.concatenate([fine.reshape(-1, 3), coarse[-2:]], axis=0))


@lru_cache(maxsize=None)
def _faces(r: int) -> np.ndarray:
    index, _ = padded_index(r)
    C, H, W = atlas_shape(r)
    p00 = index[:, 1 : H + 1, 1 : W + 1]
    p01 = index[:, 1 : H + 1, 2 : W + 2]
    p11 = index[:, 2 : H + 2, 2 : W + 2]
    p10 = index[:, 2 : H + 2, 1 : W + 1]
    F = np.stack([np.stack([p00, p01, p11], -1), np.stack([p00, p11, p10], -1)], axis=3)  # (5,H,W,2,3)
    return readonly(np.ascontiguousarray(F.reshape(-1, 3)))


def icosphere(r: int) -> tuple[np.ndarray, np.ndarray]:
    """The level-``r`` subdivided icosahedron on the unit sphere, in atlas vertex order.

    Built from the icosahedron (poles on ±z, upper ring at azimuth 72°·c) by ``r`` rounds of midpoint
    subdivision, each followed by re-normalisation onto the sphere. Results are cached and read-only.

    Parameters
    ----------
    r : int
        Subdivision level, 0..10.

    Returns
    -------
    V : (10·4^r + 2, 3) float64 array
        Unit vectors. Vertex id ``c·H·W + h·W + w`` is atlas pixel ``(c, h, w)`` (``H = 2^r``,
        ``W = 2^(r+1)``); the last two are the north and the south pole.
    F : (20·4^r, 3) int64 array
        Triangles, counter-clockwise seen from outside. Pixel ``(c, h, w)`` owns faces ``2·p`` and
        ``2·p + 1`` (``p`` its vertex id): ``[(h,w), (h,w+1), (h+1,w+1)]`` and ``[(h,w), (h+1,w+1), (h+1,w)]``.

    Examples
    --------
    >>> V, F = icosphere(6)
    >>> V.shape, F.shape
    ((40962, 3), (81920, 3))
    """
    r = check_level(r)
    V, F = _vertices(r), _faces(r)
    return V, F
