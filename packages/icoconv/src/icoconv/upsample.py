"""Hex-linear (edge-midpoint) upsampling from level r to r + 1."""

from __future__ import annotations

import torch
from torch import nn
from torch.autograd.function import once_differentiable

from ._checks import check_bool, check_choice, check_field, check_kind, check_level
from .pad import IcoPad
from .vertex import VERTEX_MODES, VertexFix

__all__ = ["IcoUpsample"]

#: fine pixel (2h + a, 2w + b) with a + b > 0 averages the coarse pixel and its neighbour at padded (1 + dh, 1 + dw)
_PHASES = ((0, 1, 0, 1), (1, 0, 1, 0), (1, 1, 1, 1))  # (a, b, dh, dw)


class _UpsampleFunction(torch.autograd.Function):
    """Hex-linear upsampling of a padded coarse field ``(B, 5, C, R, H+2, W+2)`` to ``(B, 5, C, R, 2H, 2W)``.

    Writes the four phases of the fine charts in place (no stacking) and computes the adjoint directly in the
    backward: the coarse pixel collects ``g(2h, 2w) + (g(2h, 2w+1) + g(2h+1, 2w) + g(2h+1, 2w+1)) / 2`` and
    each of its three neighbours the half of its phase.
    """

    @staticmethod
    def forward(ctx, P):
        B, C5, C, R, Hp, Wp = P.shape
        H, W = Hp - 2, Wp - 2
        fine = P.new_empty(B, C5, C, R, 2 * H, 2 * W)
        y = fine.view(B, C5, C, R, H, 2, W, 2)  # fine (2h + a, 2w + b) = y[..., h, a, w, b]
        c = P[..., 1 : H + 1, 1 : W + 1]
        y[..., :, 0, :, 0] = c
        for a, b, dh, dw in _PHASES:  # contiguous arithmetic, one strided write per phase
            y[..., :, a, :, b] = torch.add(c, P[..., 1 + dh : 1 + dh + H, 1 + dw : 1 + dw + W]).mul_(0.5)
        return fine

    @staticmethod
    @once_differentiable
    def backward(ctx, gy):
        B, C5, C, R, H2, W2 = gy.shape
        H, W = H2 // 2, W2 // 2
        g = gy.contiguous().view(B, C5, C, R, H, 2, W, 2)
        gP = gy.new_empty(B, C5, C, R, H + 2, W + 2)
        gP[..., 0, :] = 0  # the border: only the row and column after the chart receive (half) contributions
        gP[..., H + 1, :] = 0
        gP[..., 1 : H + 1, 0] = 0
        gP[..., 1 : H + 1, W + 1] = 0
        gc = gP[..., 1 : H + 1, 1 : W + 1]
        torch.add(g[..., :, 0, :, 1], g[..., :, 1, :, 0], out=gc)
        gc.add_(g[..., :, 1, :, 1]).mul_(0.5).add_(g[..., :, 0, :, 0])
        for a, b, dh, dw in _PHASES:
            gP[..., 1 + dh : 1 + dh + H, 1 + dw : 1 + dw + W].add_(g[..., :, a, :, b], alpha=0.5)
        return gP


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
    fix_output : bool
        Apply the pentagon policy to the output (default); ``False``: see :class:`icoconv.IcoConv`.

    Examples
    --------
    >>> import torch
    >>> IcoUpsample(2, "regular")(torch.randn(2, 4, 6, 5, 4, 8)).shape
    torch.Size([2, 4, 6, 5, 8, 16])
    """

    def __init__(self, r: int, kind: str = "regular", vertex_mode: str = "zero", *, fix_output: bool = True):
        super().__init__()
        self.r = check_level(r, minimum=1, maximum=9)
        self.kind = check_kind(kind)
        self.vertex_mode = check_choice(vertex_mode, "vertex_mode", VERTEX_MODES)
        self.fix_output = check_bool(fix_output, "fix_output")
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
        y = _UpsampleFunction.apply(self.pad.padded(x))  # (B, 5, C, R, 2H, 2W)
        y = y.permute(0, 2, 3, 1, 4, 5)
        return self.vertex.fix_(y) if self.fix_output else y

    def extra_repr(self) -> str:
        return (f"r={self.r}, kind={self.kind!r}, vertex_mode={self.vertex_mode!r}"
                + ("" if self.fix_output else ", fix_output=False"))
