"""Normalisation layers whose statistics are shared by the orientations of a feature."""

from __future__ import annotations

import torch
from torch import nn

from ._checks import check_field, check_kind, check_positive_int, orientations

__all__ = ["IcoBatchNorm", "IcoLayerNorm"]


def _vertex_part(t: torch.Tensor) -> torch.Tensor:
    """The 10 atlas pentagon pixels ``(c, 0, 0)`` and ``(c, 0, H)`` of a ``(B, C, R, 5, H, W)`` tensor."""
    H = t.shape[-2]
    return t[..., 0, ::H]  # (B, C, R, 5, 2): columns 0 and H


class IcoBatchNorm(nn.Module):
    """Batch normalisation per feature over the batch, the R orientations and the pixels.

    Statistics skip the 10 atlas pentagon pixels (their value is set by the vertex policy, and which
    pentagons are stored changes under rotation), so training-mode outputs are exactly equivariant. One
    affine ``(γ, β)`` per feature: ``2·C`` parameters. Running statistics as in ``nn.BatchNorm3d``.

    Parameters
    ----------
    channels : int
        Number of features ``C``.
    kind : {"scalar", "regular"}
    eps, momentum : float
    affine, track_running_stats : bool

    Examples
    --------
    >>> import torch
    >>> bn = IcoBatchNorm(4, "regular")
    >>> y = bn(torch.randn(3, 4, 6, 5, 4, 8))
    >>> y.shape, sum(p.numel() for p in bn.parameters())
    (torch.Size([3, 4, 6, 5, 4, 8]), 8)
    """

    def __init__(self, channels: int, kind: str = "regular", eps: float = 1e-5, momentum: float = 0.1,
                 affine: bool = True, track_running_stats: bool = True):
        super().__init__()
        self.channels = check_positive_int(channels, "channels")
        self.kind = check_kind(kind)
        self.eps, self.momentum = float(eps), float(momentum)
        self.weight = nn.Parameter(torch.ones(channels)) if affine else None
        self.bias = nn.Parameter(torch.zeros(channels)) if affine else None
        self.track_running_stats = track_running_stats
        if track_running_stats:
            self.register_buffer("running_mean", torch.zeros(channels))
            self.register_buffer("running_var", torch.ones(channels))
            self.register_buffer("num_batches_tracked", torch.tensor(0, dtype=torch.long))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Normalise.

        Parameters
        ----------
        x : (B, C, R, 5, H, W) tensor, R = 1 (scalar) or 6 (regular)

        Returns
        -------
        y : (B, C, R, 5, H, W) tensor
        """
        check_field(x, "x", kind=self.kind, channels=self.channels)
        shape = (1, -1, 1, 1, 1, 1)
        dims = (0, 2, 3, 4, 5)
        if self.training or not self.track_running_stats:
            B, _, R, _, H, W = x.shape
            n = B * R * (5 * H * W - 10)
            mean = (x.sum(dims) - _vertex_part(x).sum((0, 2, 3, 4))) / n
            d = x - mean.view(shape)
            d2 = d * d
            var = (d2.sum(dims) - _vertex_part(d2).sum((0, 2, 3, 4))) / n
            if self.training and self.track_running_stats:
                with torch.no_grad():
                    self.num_batches_tracked += 1
                    unbiased = var * (n / max(n - 1, 1))
                    self.running_mean.lerp_(mean.to(self.running_mean.dtype), self.momentum)
                    self.running_var.lerp_(unbiased.to(self.running_var.dtype), self.momentum)
        else:
            mean, var = self.running_mean.to(x.dtype), self.running_var.to(x.dtype)
            d = x - mean.view(shape)
        scale = torch.rsqrt(var + self.eps)
        if self.weight is not None:
            scale = scale * self.weight
        y = d * scale.view(shape)
        return y + self.bias.view(shape) if self.bias is not None else y

    def extra_repr(self) -> str:
        return f"{self.channels}, kind={self.kind!r}, eps={self.eps}, momentum={self.momentum}"


class IcoLayerNorm(nn.Module):
    """Layer normalisation per pixel over all features and orientations, affine per feature.

    Parameters
    ----------
    channels : int
        Number of features ``C``.
    kind : {"scalar", "regular"}
    eps : float
    affine : bool
        Learn ``(γ, β)`` per feature (``2·C`` parameters, shared by the orientations).

    Examples
    --------
    >>> import torch
    >>> ln = IcoLayerNorm(4, "regular")
    >>> y = ln(torch.randn(2, 4, 6, 5, 4, 8))
    >>> bool(y.mean(dim=(1, 2)).abs().max() < 1e-5)
    True
    """

    def __init__(self, channels: int, kind: str = "regular", eps: float = 1e-5, affine: bool = True):
        super().__init__()
        self.channels = check_positive_int(channels, "channels")
        self.kind = check_kind(kind)
        self.r_orient = orientations(kind)
        self.eps = float(eps)
        self.weight = nn.Parameter(torch.ones(channels)) if affine else None
        self.bias = nn.Parameter(torch.zeros(channels)) if affine else None

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Normalise.

        Parameters
        ----------
        x : (B, C, R, 5, H, W) tensor, R = 1 (scalar) or 6 (regular)

        Returns
        -------
        y : (B, C, R, 5, H, W) tensor
        """
        check_field(x, "x", kind=self.kind, channels=self.channels)
        var, mean = torch.var_mean(x, dim=(1, 2), keepdim=True, correction=0)
        y = (x - mean) * torch.rsqrt(var + self.eps)
        if self.weight is not None:
            y = y * self.weight.view(1, -1, 1, 1, 1, 1) + self.bias.view(1, -1, 1, 1, 1, 1)
        return y

    def extra_repr(self) -> str:
        return f"{self.channels}, kind={self.kind!r}, eps={self.eps}"
