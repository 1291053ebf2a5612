"""One-pixel padding of the 5 charts from their neighbours, with the seam gauge shift."""

from __future__ import annotations

import torch
from torch import nn
from torch.autograd.function import once_differentiable

from ._checks import check_choice, check_field, check_kind, check_level, orientations
from ._tables import pad_tables
from .vertex import VERTEX_MODES, VertexFix

__all__ = ["IcoPad"]

_TABLE_NAMES = ("ord_tc", "ord_tr", "ord_th", "ord_tw", "ord_sr", "ord_sc", "ord_sh", "ord_sw",
                "spc_tc", "spc_tr", "spc_th", "spc_tw", "spc_slot")


def _pad_forward(x, mean, ord_tc, ord_tr, ord_th, ord_tw, ord_sr, ord_sc, ord_sh, ord_sw,
                 spc_tc, spc_tr, spc_th, spc_tw, spc_slot, ring_chw, pent_chw):
    B, C, R, _, H, W = x.shape
    # every border entry is written below (ring or vertex value), so no zero fill of the whole tensor
    P = x.new_empty(B, 5, C, R, H + 2, W + 2)
    P[..., 1 : H + 1, 1 : W + 1] = x.permute(0, 3, 1, 2, 4, 5)
    Pv = P.permute(0, 2, 1, 3, 4, 5)  # (B, C, 5, R, H+2, W+2) view
    # ring pixels from the neighbouring charts, with the orientation shift
    Pv[:, :, ord_tc, ord_tr, ord_th, ord_tw] = x[:, :, ord_sr, ord_sc, ord_sh, ord_sw]  # (B, C, R, n)
    # pentagons, poles, unused corners
    if not mean:
        Pv[:, :, spc_tc, spc_tr, spc_th, spc_tw] = 0
    else:
        rc, rh, rw = ring_chw
        v = x[:, :, :, rc, rh, rw].mean(dim=(2, 4))  # (B, C, 12): neighbours and orientations
        v = torch.cat([v, v.new_zeros(v.shape[0], v.shape[1], 1)], dim=2)[:, :, spc_slot]
        Pv[:, :, spc_tc, spc_tr, spc_th, spc_tw] = v[:, :, None].expand(-1, -1, x.shape[2], -1)
    return P


class _PadFunction(torch.autograd.Function):
    @staticmethod
    def forward(ctx, x, mean, *tables):
        ctx.mean, ctx.shape = mean, x.shape
        ctx.save_for_backward(*tables)
        return _pad_forward(x, mean, *tables)

    @staticmethod
    @once_differentiable
    def backward(ctx, gP):
        (ord_tc, ord_tr, ord_th, ord_tw, ord_sr, ord_sc, ord_sh, ord_sw,
         spc_tc, spc_tr, spc_th, spc_tw, spc_slot, ring_chw, pent_chw) = ctx.saved_tensors
        B, C, R, _, H, W = ctx.shape
        gPv = gP.permute(0, 2, 1, 3, 4, 5)  # (B, C, 5, R, H+2, W+2)
        gx = gP[..., 1 : H + 1, 1 : W + 1].clone().permute(0, 2, 3, 1, 4, 5)  # (B, C, R, 5, H, W) view
        pc, ph, pw = pent_chw
        gx[:, :, :, pc, ph, pw] = 0  # stored pentagons were replaced by the policy value
        torch.ops.aten.index_put_(gx, [None, None, ord_sr, ord_sc, ord_sh, ord_sw],
                                  gPv[:, :, ord_tc, ord_tr, ord_th, ord_tw], True)
        if ctx.mean:
            g = gPv[:, :, spc_tc, spc_tr, spc_th, spc_tw].sum(2)  # (B, C, n)
            g12 = g.new_zeros(B, C, 13).index_add_(2, spc_slot, g)[:, :, :12] / (5 * R)
            rc, rh, rw = ring_chw
            r_idx = torch.arange(R, device=gP.device).view(R, 1, 1)
            torch.ops.aten.index_put_(gx, [None, None, r_idx, rc, rh, rw],
                                      g12[:, :, None, :, None].expand(B, C, R, 12, 5), True)
        return (gx, None) + (None,) * 15


class IcoPad(nn.Module):
    """Pad every chart by one pixel with the values of its neighbouring charts and the poles.

    Padded pixel ``[c, h + 1, w + 1]`` holds the value at lattice position ``(h, w)`` of chart ``c``,
    ``h`` in ``-1..H``, ``w`` in ``-1..W`` (:func:`icosphere.padded_index`). A regular feature taken across a
    seam where the source chart's lattice direction ``e_j`` is this chart's ``e_(j+k)`` is re-indexed
    ``out[j] = in[(j + k) mod 6]`` (orientation channel ``j`` holds the filter rotated by -60°·j).
    The 10 atlas pentagons, the two poles and the three unused corners of each chart get the vertex policy
    value (``"zero"``: 0, corners always 0).

    Parameters
    ----------
    r : int
        Subdivision level, >= 1.
    kind : {"scalar", "regular"}
        Field kind (R = 1 or 6).
    vertex_mode : {"zero", "mean"}
        Pentagon policy (see :class:`icoconv.VertexFix`).

    Examples
    --------
    >>> import torch
    >>> pad = IcoPad(2, "regular")
    >>> pad(torch.randn(2, 3, 6, 5, 4, 8)).shape
    torch.Size([2, 3, 6, 5, 6, 10])
    """

    def __init__(self, r: int, kind: str = "scalar", vertex_mode: str = "zero", *, _shift_sign: int = 1):
        super().__init__()
        self.r = check_level(r)
        self.kind = check_kind(kind)
        self.vertex_mode = check_choice(vertex_mode, "vertex_mode", VERTEX_MODES)
        self.vertex = VertexFix(self.r, vertex_mode)
        for name, a in pad_tables(self.r, orientations(kind), _shift_sign).items():
            self.register_buffer(name, torch.tensor(a), persistent=False)

    def _tables(self) -> tuple[torch.Tensor, ...]:
        return tuple(getattr(self, n) for n in _TABLE_NAMES) + (self.vertex.ring_chw, self.vertex.pent_chw)

    def padded(self, x: torch.Tensor) -> torch.Tensor:
        """Padded field in chart-major layout, ``(B, 5, C, R, H+2, W+2)`` contiguous (no checks).

        A custom autograd function: the backward pass copies the gradient of the interior once and
        scatter-adds the few ring entries, instead of the full copies that autograd makes for in-place writes.
        """
        return _PadFunction.apply(x, self.vertex_mode == "mean", *self._tables())

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Pad ``x``.

        Parameters
        ----------
        x : (B, C, R, 5, H, W) tensor, R = 1 (scalar) or 6 (regular)

        Returns
        -------
        y : (B, C, R, 5, H+2, W+2) tensor
        """
        check_field(x, "x", self.r, self.kind)
        return self.padded(x).permute(0, 2, 3, 1, 4, 5)

    def extra_repr(self) -> str:
        return f"r={self.r}, kind={self.kind!r}, vertex_mode={self.vertex_mode!r}"
