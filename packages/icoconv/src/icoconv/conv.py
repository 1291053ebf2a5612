"""Gauge-equivariant hexagonal convolution on the icosahedral atlas."""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn

from ._checks import (
    check_bool,
    check_choice,
    check_field,
    check_kind,
    check_level,
    check_positive_int,
    orientations,
)
from ._tables import kernel_table
from .pad import IcoPad
from .vertex import VERTEX_MODES, VertexFix

__all__ = ["IcoConv", "S2S", "S2R", "R2R", "R2S"]


class IcoConv(nn.Module):
    """Exactly rotation-equivariant hexagonal convolution between scalar and regular icosahedral fields.

    The 5 padded charts go into the batch dimension, ``(B·5, C·R_in, H+2, W+2)``, and one ``conv2d`` with
    padding 0 computes all ``5·H·W`` outputs (no wasted pixels). The dense ``3×3`` kernel is expanded at every
    call from the compact weight by a small index table (``R_out × R_in × 9`` entries)::

        K[(o, j), (i, s), p] = W[o, i, (s - j) mod 6, m_j(p)]      (regular -> regular)

    Output orientation ``j`` holds the filter rotated by -60°·j; ``m_j`` reads ring weight ``(d + j) mod 6`` at
    lattice direction ``e_d``; the two non-neighbour taps of the ``3×3`` window are zero. Weights per
    (input, output) feature pair: S2S 2 (isotropic: centre + ring, the only equivariant scalar filter), S2R 7,
    R2R 42, R2S 7 (ring weight depends on ``d + s`` only, so the output is invariant); with
    ``kernel_size=1``: 1, 1, 6, 1. Bias: one per output feature (shared by its orientations).

    Parameters
    ----------
    in_channels, out_channels : int
        Number of input / output features ``C`` (a regular feature has 6 orientation channels).
    r : int
        Subdivision level of the input, >= 1 (>= 2 for ``stride=2``).
    in_kind, out_kind : {"scalar", "regular"}
        Field kinds.
    kernel_size : {3, 1}
        Hexagonal 7-tap kernel (3) or pointwise (1).
    stride : {1, 2}
        2 maps level ``r`` to ``r - 1``: coarse pixel ``(h, w)`` is fine pixel ``(2h, 2w)``.
    bias : bool
        Learn a bias per output feature.
    vertex_mode : {"zero", "mean"}
        Pentagon policy applied to the padded input and to the output (:class:`icoconv.VertexFix`).
    fix_output : bool
        Apply the pentagon policy to the output (default). ``False`` leaves the 10 atlas pentagon pixels of the
        output as the convolution computes them (not equivariant there) and saves that pass with its backward:
        for an output whose pentagons nothing reads. :class:`IcoPad` (so every 3×3 IcoConv, IcoPool and
        IcoUpsample) replaces the pentagons of its input and the statistics of :class:`icoconv.IcoBatchNorm`
        skip them, so pointwise layers (norms, activations, sums, 1×1 convolutions without the fix) in between
        keep them unread up to the next such layer or the next layer that fixes its output.

    Examples
    --------
    >>> import torch
    >>> conv = IcoConv(3, 8, r=3, in_kind="scalar", out_kind="regular")
    >>> y = conv(torch.randn(2, 3, 1, 5, 8, 16))
    >>> y.shape, sum(p.numel() for p in conv.parameters())   # 7·3·8 weights + 8 biases
    (torch.Size([2, 8, 6, 5, 8, 16]), 176)
    """

    def __init__(self, in_channels: int, out_channels: int, r: int, in_kind: str = "regular",
                 out_kind: str = "regular", kernel_size: int = 3, stride: int = 1, bias: bool = True,
                 vertex_mode: str = "zero", *, fix_output: bool = True):
        super().__init__()
        self.in_channels = check_positive_int(in_channels, "in_channels")
        self.out_channels = check_positive_int(out_channels, "out_channels")
        self.in_kind = check_kind(in_kind, "in_kind")
        self.out_kind = check_kind(out_kind, "out_kind")
        self.kernel_size = check_choice(kernel_size, "kernel_size", (3, 1))
        self.stride = check_choice(stride, "stride", (1, 2))
        self.r = check_level(r, "r", minimum=2 if stride == 2 else 1)
        self.r_out = self.r - 1 if stride == 2 else self.r
        check_bool(bias, "bias")
        self.vertex_mode = check_choice(vertex_mode, "vertex_mode", VERTEX_MODES)
        self.fix_output = check_bool(fix_output, "fix_output")
        self.r_in_orient, self.r_out_orient = orientations(in_kind), orientations(out_kind)
        table, n = kernel_table(in_kind, out_kind, kernel_size)
        self.register_buffer("table", torch.tensor(table.reshape(-1)), persistent=False)
        self.weight = nn.Parameter(torch.zeros(out_channels, in_channels, n))
        self.bias = nn.Parameter(torch.zeros(out_channels)) if bias else None
        self.pad = IcoPad(self.r, in_kind, vertex_mode) if kernel_size == 3 else None
        self.vertex = VertexFix(self.r_out, vertex_mode)
        self.reset_parameters()

    @property
    def fan_in(self) -> int:
        """Live inputs per output value: ``in_channels · R_in · (7 or 1)``."""
        return self.in_channels * self.r_in_orient * (7 if self.kernel_size == 3 else 1)

    def reset_parameters(self) -> None:
        """He initialisation on the live fan-in (zero taps not counted); bias uniform ±1/√fan_in."""
        with torch.no_grad():
            self.weight.normal_(0.0, math.sqrt(2.0 / self.fan_in))
            if self.bias is not None:
                bound = 1.0 / math.sqrt(self.fan_in)
                self.bias.uniform_(-bound, bound)

    def kernel(self) -> torch.Tensor:
        """The dense conv2d kernel ``(C_out·R_out, C_in·R_in, k, k)`` expanded from ``weight``."""
        O, I = self.out_channels, self.in_channels
        Ro, Ri, k = self.r_out_orient, self.r_in_orient, self.kernel_size
        Wp = F.pad(self.weight, (0, 1))  # zero slot for the two dead taps
        K = Wp.index_select(2, self.table).view(O, I, Ro, Ri, k * k)
        return K.permute(0, 2, 1, 3, 4).reshape(O * Ro, I * Ri, k, k)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Convolve.

        Parameters
        ----------
        x : (B, C_in, R_in, 5, H, W) tensor, R = 1 (scalar) or 6 (regular), H = 2^r, W = 2^(r+1)

        Returns
        -------
        y : (B, C_out, R_out, 5, H', W') tensor
            ``H' = H / stride``. A chart-major strided view (call ``.contiguous()`` if you need one).
        """
        check_field(x, "x", self.r, self.in_kind, self.in_channels)
        B = x.shape[0]
        K = self.kernel()
        b = None if self.bias is None else self.bias.repeat_interleave(self.r_out_orient)
        if self.kernel_size == 3:
            P = self.pad.padded(x)  # (B, 5, C, R, H+2, W+2)
            z = F.conv2d(P.view(B * 5, K.shape[1], P.shape[-2], P.shape[-1]), K, b, stride=self.stride)
        else:
            xt = x.permute(0, 3, 1, 2, 4, 5)  # (B, 5, C, R, H, W)
            if self.stride == 2:
                xt = xt[..., ::2, ::2]
            z = F.conv2d(xt.reshape(B * 5, K.shape[1], xt.shape[-2], xt.shape[-1]), K, b)
        y = z.view(B, 5, self.out_channels, self.r_out_orient, z.shape[-2], z.shape[-1]).permute(0, 2, 3, 1, 4, 5)
        return self.vertex.fix_(y) if self.fix_output else y

    def extra_repr(self) -> str:
        return (f"{self.in_channels}, {self.out_channels}, r={self.r}, in_kind={self.in_kind!r}, "
                f"out_kind={self.out_kind!r}, kernel_size={self.kernel_size}, stride={self.stride}, "
                f"bias={self.bias is not None}, vertex_mode={self.vertex_mode!r}"
                + ("" if self.fix_output else ", fix_output=False"))


def _alias(name: str, in_kind: str, out_kind: str, doc: str) -> type:
    def __init__(self, in_channels: int, out_channels: int, r: int, kernel_size: int = 3, stride: int = 1,
                 bias: bool = True, vertex_mode: str = "zero", *, fix_output: bool = True):
        IcoConv.__init__(self, in_channels, out_channels, r, in_kind, out_kind, kernel_size, stride, bias,
                         vertex_mode, fix_output=fix_output)

    return type(name, (IcoConv,), {"__init__": __init__, "__doc__": doc, "__module__": __name__})


S2S = _alias("S2S", "scalar", "scalar", """:class:`IcoConv` scalar -> scalar (isotropic: 2 weights per pair).

    Examples
    --------
    >>> import torch
    >>> S2S(4, 2, r=2)(torch.randn(1, 4, 1, 5, 4, 8)).shape
    torch.Size([1, 2, 1, 5, 4, 8])
    """)
S2R = _alias("S2R", "scalar", "regular", """:class:`IcoConv` scalar -> regular (7 weights per pair).

    Examples
    --------
    >>> import torch
    >>> S2R(3, 4, r=2)(torch.randn(1, 3, 1, 5, 4, 8)).shape
    torch.Size([1, 4, 6, 5, 4, 8])
    """)
R2R = _alias("R2R", "regular", "regular", """:class:`IcoConv` regular -> regular (42 weights per pair, 6 for 1×1).

    Examples
    --------
    >>> import torch
    >>> R2R(4, 2, r=3, stride=2)(torch.randn(1, 4, 6, 5, 8, 16)).shape
    torch.Size([1, 2, 6, 5, 4, 8])
    """)
R2S = _alias("R2S", "regular", "scalar", """:class:`IcoConv` regular -> scalar (7 weights per pair, invariant).

    Examples
    --------
    >>> import torch
    >>> R2S(4, 3, r=2)(torch.randn(1, 4, 6, 5, 4, 8)).shape
    torch.Size([1, 3, 1, 5, 4, 8])
    """)
