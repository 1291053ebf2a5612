"""Hex-linear (edge-midpoint) upsampling from level r to r + 1."""

from __future__ import annotations

import torch
from torch import nn

from ._checks import check_choice, check_field, check_kind, check_level
from .pad import IcoPad
from .vertex import VERTEX_MODES, VertexFix

__all__ = ["IcoUpsample"]


class IcoUpsample(nn.Module):
    """Upsample by one level with hex-linear interpolation: new vertices are edge midpoints.

    With ``c`` the coarse pixel ``(h, w)`` and its lattice neighbours read through :class:`IcoPad`::

        fine(2h, 2w) = c                 fine(2h+1, 2w) = (c + c[h+1, w]) / 2
        fine(2h, 2w+1) = (c + c[h, w+1]) / 2    fine(2h+1, 2w+1) = (c + c[h+1, w+1]) / 2

    This is zero insertion followed by the fixed isotropic filter (centre 1, ring 1/2), hence equivariant.
    (Bilinear interpolation on the sheared chart is *not*: it averages the non-neighbour pair
    ``(h+1, w)``, ``(h, w+1)`` into the diagonal midpoint.) Fine pentagons get the vertex policy.

    Parameters
    ----------
    r : int
        Input level, >= 1.
    kind : {"scalar", "regular"}
    vertex_mode : {"zero", "mean"}

    Examples
    --------
    >>> import torch
    >>> IcoUpsample(2, "regular")(torch.randn(2, 4, 6, 5, 4, 8)).shape
    torch.Size([2, 4, 6, 5, 8, 16])
    """

    def __init__(self, r: int, kind: str = "regular", vertex_mode: str = "zero"):
        super().__init__()
        self.r = check_level(r, minimum=1, maximum=9)
        self.kind = check_kind(kind)
        self.vertex_mode = check_choice(vertex_mode, "vertex_mode", VERTEX_MODES)
        self.pad = IcoPad(self.r, kind, vertex_mode)
        self.vertex = VertexFix(self.r + 1, vertex_mode)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Upsample.

        Parameters
        ----------
        x : (B, C, R, 5, H, W) tensor, R = 1 (scalar) or 6 (regular)

        Returns
        -------
        y : (B, C, R, 5, 2H, 2W) tensor
        """
        check_field(x, "x", self.r, self.kind)
        H, W = x.shape[-2:]
        P = self.pad.padded(x)  # (B, 5, C, R, H+2, W+2)
        c = P[..., 1 : H + 1, 1 : W + 1]
        even = torch.stack([c, 0.5 * (c + P[..., 1 : H + 1, 2 : W + 2])], dim=-1)  # rows 2h: (.., H, W, 2)
        odd = torch.stack([0.5 * (c + P[..., 2 : H + 2, 1 : W + 1]),
                           0.5 * (c + P[..., 2 : H + 2, 2 : W + 2])], dim=-1)  # rows 2h+1
        y = torch.stack([even, odd], dim=-3).reshape(*P.shape[:4], 2 * H, 2 * W)  # (B, 5, C, R, 2H, 2W)
        return self.vertex.fix_(y.permute(0, 2, 3, 1, 4, 5))

    def extra_repr(self) -> str:
        return f"r={self.r}, kind={self.kind!r}, vertex_mode={self.vertex_mode!r}"
