"""Pooling: hexagonal 7-pixel windows from level r to r - 1, and pooling over the orientations."""

from __future__ import annotations

import torch
from torch import nn

from icosphere import LATTICE_DIRECTIONS

from ._checks import check_choice, check_field, check_kind, check_level
from .pad import IcoPad
from .vertex import VERTEX_MODES, VertexFix

__all__ = ["IcoPool", "OrientationPool"]

_WINDOW = ((0, 0), *(tuple(int(v) for v in d) for d in LATTICE_DIRECTIONS))


class IcoPool(nn.Module):
    """Mean or max over the hexagonal 7-window, level ``r`` to ``r - 1``.

    Coarse pixel ``(c, h, w)`` pools fine pixel ``(c, 2h, 2w)`` and its 6 lattice neighbours (read through
    :class:`IcoPad`, so the window is gauge-correct across seams). Coarse and fine charts share their
    frames, so no orientation shift is needed; each orientation channel is pooled separately.
    Equivariant for both reductions; the coarse pentagons get the vertex policy.

    Parameters
    ----------
    r : int
        Input level, >= 2.
    kind : {"scalar", "regular"}
    reduce : {"mean", "max"}
    vertex_mode : {"zero", "mean"}

    Examples
    --------
    >>> import torch
    >>> IcoPool(3, "regular")(torch.randn(2, 4, 6, 5, 8, 16)).shape
    torch.Size([2, 4, 6, 5, 4, 8])
    """

    def __init__(self, r: int, kind: str = "regular", reduce: str = "mean", vertex_mode: str = "zero"):
        super().__init__()
        self.r = check_level(r, minimum=2)
        self.kind = check_kind(kind)
        self.reduce = check_choice(reduce, "reduce", ("mean", "max"))
        self.vertex_mode = check_choice(vertex_mode, "vertex_mode", VERTEX_MODES)
        self.pad = IcoPad(self.r, kind, vertex_mode)
        self.vertex = VertexFix(self.r - 1, vertex_mode)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Pool.

        Parameters
        ----------
        x : (B, C, R, 5, H, W) tensor, R = 1 (scalar) or 6 (regular)

        Returns
        -------
        y : (B, C, R, 5, H/2, W/2) tensor
        """
        check_field(x, "x", self.r, self.kind)
        H, W = x.shape[-2:]
        P = self.pad.padded(x)  # (B, 5, C, R, H+2, W+2)
        taps = [P[..., 1 + dh : 1 + dh + H : 2, 1 + dw : 1 + dw + W : 2] for dh, dw in _WINDOW]
        if self.reduce == "mean":
            y = torch.stack(taps, dim=-1).mean(dim=-1)
        else:
            y = torch.stack(taps, dim=-1).amax(dim=-1)
        return self.vertex.fix_(y.permute(0, 2, 3, 1, 4, 5))  # (B, C, R, 5, H/2, W/2)

    def extra_repr(self) -> str:
        return f"r={self.r}, kind={self.kind!r}, reduce={self.reduce!r}, vertex_mode={self.vertex_mode!r}"


class OrientationPool(nn.Module):
    """Regular -> scalar by the mean or max over the 6 orientations (escnn ``GroupPooling``); invariant.

    Parameters
    ----------
    reduce : {"mean", "max"}

    Examples
    --------
    >>> import torch
    >>> OrientationPool("max")(torch.randn(2, 4, 6, 5, 4, 8)).shape
    torch.Size([2, 4, 1, 5, 4, 8])
    """

    def __init__(self, reduce: str = "mean"):
        super().__init__()
        self.reduce = check_choice(reduce, "reduce", ("mean", "max"))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Pool the orientations.

        Parameters
        ----------
        x : (B, C, R, 5, H, W) tensor, R = 1 (scalar) or 6 (regular)

        Returns
        -------
        y : (B, C, 1, 5, H, W) tensor
        """
        check_field(x, "x")
        return x.mean(dim=2, keepdim=True) if self.reduce == "mean" else x.amax(dim=2, keepdim=True)

    def extra_repr(self) -> str:
        return f"reduce={self.reduce!r}"
