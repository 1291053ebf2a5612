"""Conversion between per-vertex values and atlas fields."""

from __future__ import annotations

import torch

from icosphere import atlas_shape, n_vertices, neighbors

from ._checks import check_field, check_level
from .errors import IcoconvError

__all__ = ["to_atlas", "from_atlas"]


def to_atlas(x: torch.Tensor, r: int) -> torch.Tensor:
    """Per-vertex values of the level-``r`` icosphere as a scalar atlas field (the poles are dropped).

    Parameters
    ----------
    x : (B, C, N_v) tensor, N_v = 10·4^r + 2
        In :func:`icosphere.icosphere` vertex order (atlas pixels, then north and south pole).
    r : int
        Subdivision level.

    Returns
    -------
    y : (B, C, 1, 5, H, W) tensor
        A view of ``x`` when ``x`` is contiguous.

    Examples
    --------
    >>> import torch
    >>> to_atlas(torch.zeros(2, 3, 162), 2).shape
    torch.Size([2, 3, 1, 5, 4, 8])
    """
    r = check_level(r, minimum=0)
    if not isinstance(x, torch.Tensor):
        raise TypeError(f"x must be a torch.Tensor, got {type(x).__name__}")
    nv = n_vertices(r)
    if x.ndim != 3 or x.shape[2] != nv:
        raise IcoconvError(f"x must be (B, C, {nv}) per-vertex values at level {r}, got {tuple(x.shape)}")
    C5, H, W = atlas_shape(r)
    return x[:, :, : nv - 2].reshape(x.shape[0], x.shape[1], 1, C5, H, W)


def from_atlas(x: torch.Tensor, r: int) -> torch.Tensor:
    """Per-vertex values from an atlas field; each pole is the mean of its 5 neighbours.

    A regular field is averaged over its 6 orientations first (the invariant part).

    Parameters
    ----------
    x : (B, C, R, 5, H, W) tensor, R = 1 (scalar) or 6 (regular)
    r : int
        Subdivision level of ``x`` (>= 1).

    Returns
    -------
    y : (B, C, N_v) tensor, N_v = 10·4^r + 2

    Examples
    --------
    >>> import torch
    >>> v = torch.randn(1, 3, 42)
    >>> y = from_atlas(to_atlas(v, 1), 1)
    >>> bool(torch.equal(y[..., :40], v[..., :40])), y.shape
    (True, torch.Size([1, 3, 42]))
    """
    r = check_level(r, minimum=1)
    check_field(x, "x", r)
    flat = x.mean(dim=2).reshape(x.shape[0], x.shape[1], -1)  # (B, C, N_pix)
    n_pix = flat.shape[2]
    ring = torch.tensor(neighbors(r)[n_pix:, :5], device=x.device)  # (2, 5) pixel ids
    poles = flat[:, :, ring].mean(dim=3)  # (B, C, 2)
    return torch.cat([flat, poles], dim=2)
