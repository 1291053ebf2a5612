"""Normalisation layers whose statistics are shared by the orientations of a feature."""

from __future__ import annotations

import torch
from torch import nn
from torch.autograd.function import once_differentiable

from ._checks import check_bool, check_field, check_kind, check_positive_int, orientations

__all__ = ["IcoBatchNorm", "IcoLayerNorm"]


def _vertex_part(t: torch.Tensor) -> torch.Tensor:
    """The 10 atlas pentagon pixels ``(c, 0, 0)`` and ``(c, 0, H)`` of a ``(B, C, R, 5, H, W)`` tensor."""
    H = t.shape[-2]
    return t[..., 0, ::H]  # (B, C, R, 5, 2): columns 0 and H


_DIMS = (0, 2, 3, 4, 5)  # every axis of (B, C, R, 5, H, W) but the features


def _per_feature(v: torch.Tensor) -> torch.Tensor:
    return v.view(1, -1, 1, 1, 1, 1)


def _batch_statistics(x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, int]:
    """Mean and biased variance ``(C,)`` over the batch, the orientations and the non-pentagon pixels, and n."""
    B, _, R, _, H, W = x.shape
    n = B * R * (5 * H * W - 10)
    mean = (x.sum(_DIMS) - _vertex_part(x).sum((0, 2, 3, 4))) / n
    d2 = (x - _per_feature(mean)).square_()
    var = (d2.sum(_DIMS) - _vertex_part(d2).sum((0, 2, 3, 4))) / n
    return mean, var, n


class _TrainBatchNorm(torch.autograd.Function):
    """Training-mode IcoBatchNorm (+ ReLU) as one autograd node, the backward by its closed form.

    With ``S`` the non-pentagon pixels (``n`` values per feature), ``x̂ = (x - μ) ρ``, ``ρ = (σ² + ε)^-1/2``,
    ``y = γ x̂ + β`` at every pixel and ``g = dL/dy`` (zero where the ReLU cut): ``dL/dx_i = γ ρ g_i`` at the
    pentagons and ``γ ρ (g_i - (Σ g + x̂_i Σ g x̂) / n)`` on ``S``, the sums over every pixel (the pentagons'
    outputs depend on the statistics too); ``dL/dγ = Σ g x̂``, ``dL/dβ = Σ g``.
    """

    @staticmethod
    def forward(ctx, x, weight, bias, eps, relu):
        mean, var, n = _batch_statistics(x)
        rho = torch.rsqrt(var + eps)
        scale = rho if weight is None else rho * weight
        shift = -mean * scale if bias is None else bias - mean * scale
        y = torch.addcmul(_per_feature(shift), x, _per_feature(scale))
        if relu:
            y.relu_()
        ctx.n, ctx.relu, ctx.affine = n, relu, (weight is not None, bias is not None)
        ctx.save_for_backward(x, y if relu else None, mean, rho, weight)
        ctx.mark_non_differentiable(mean, var)
        return y, mean, var

    @staticmethod
    @once_differentiable
    def backward(ctx, gy, _gmean, _gvar):
        x, y, mean, rho, weight = ctx.saved_tensors
        g = torch.ops.aten.threshold_backward(gy, y, 0) if ctx.relu else gy
        s1 = g.sum(_DIMS)  # Σ g
        gx = g * x  # the buffer of dL/dx, holding g x first
        s2 = rho * (gx.sum(_DIMS) - mean * s1)  # Σ g x̂
        k1 = rho if weight is None else rho * weight  # γ ρ
        k2 = k1 * rho * s2 / -ctx.n
        k3 = (k1 / -ctx.n) * (s1 - rho * mean * s2)
        if ctx.needs_input_grad[0]:
            torch.addcmul(_per_feature(k3), x, _per_feature(k2), out=gx).addcmul_(g, _per_feature(k1))  # on S
            _vertex_part(gx).copy_(_vertex_part(g) * _per_feature(k1)[..., 0])  # pentagons: γ ρ g
        else:
            gx = None
        gw = s2 if ctx.affine[0] and ctx.needs_input_grad[1] else None
        gb = s1 if ctx.affine[1] and ctx.needs_input_grad[2] else None
        return gx, gw, gb, None, None


class IcoBatchNorm(nn.Module):
    """Batch normalisation per feature over the batch, the R orientations and the pixels.

    Statistics skip the 10 atlas pentagon pixels (their value is set by the vertex policy, and which
    pentagons are stored changes under rotation), so training-mode outputs are exactly equivariant. One
    affine ``(γ, β)`` per feature: ``2·C`` parameters. Running statistics as in ``nn.BatchNorm3d``.
    In training mode the normalisation (and the ReLU) is one autograd node with a closed-form backward.

    Parameters
    ----------
    channels : int
        Number of features ``C``.
    kind : {"scalar", "regular"}
    eps, momentum : float
    affine, track_running_stats : bool
    fuse_relu : bool
        Apply a ReLU to the output (``relu(bn(x))`` in one pass and one autograd node).

    Examples
    --------
    >>> import torch
    >>> bn = IcoBatchNorm(4, "regular")
    >>> y = bn(torch.randn(3, 4, 6, 5, 4, 8))
    >>> y.shape, sum(p.numel() for p in bn.parameters())
    (torch.Size([3, 4, 6, 5, 4, 8]), 8)
    >>> bool((IcoBatchNorm(4, "regular", fuse_relu=True)(torch.randn(3, 4, 6, 5, 4, 8)) >= 0).all())
    True
    """

    def __init__(self, channels: int, kind: str = "regular", eps: float = 1e-5, momentum: float = 0.1,
                 affine: bool = True, track_running_stats: bool = True, *, fuse_relu: bool = False):
        super().__init__()
        self.channels = check_positive_int(channels, "channels")
        self.kind = check_kind(kind)
        self.eps, self.momentum = float(eps), float(momentum)
        self.fuse_relu = check_bool(fuse_relu, "fuse_relu")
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
            In the memory layout of ``x`` (e.g. the chart-major view that :class:`icoconv.IcoConv` returns).
        """
        check_field(x, "x", kind=self.kind, channels=self.channels)
        if self.training or not self.track_running_stats:
            y, mean, var = _TrainBatchNorm.apply(x, self.weight, self.bias, self.eps, self.fuse_relu)
            if self.training and self.track_running_stats:
                with torch.no_grad():
                    B, _, R, _, H, W = x.shape
                    n = B * R * (5 * H * W - 10)
                    self.num_batches_tracked += 1
                    unbiased = var * (n / max(n - 1, 1))
                    self.running_mean.lerp_(mean.to(self.running_mean.dtype), self.momentum)
                    self.running_var.lerp_(unbiased.to(self.running_var.dtype), self.momentum)
            return y
        mean, var = self.running_mean.to(x.dtype), self.running_var.to(x.dtype)
        scale = torch.rsqrt(var + self.eps)
        if self.weight is not None:
            scale = scale * self.weight
        y = (x - _per_feature(mean)) * _per_feature(scale)
        y = y + _per_feature(self.bias) if self.bias is not None else y
        return y.relu() if self.fuse_relu else y

    def extra_repr(self) -> str:
        return (f"{self.channels}, kind={self.kind!r}, eps={self.eps}, momentum={self.momentum}"
                + (", fuse_relu=True" if self.fuse_relu else ""))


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
