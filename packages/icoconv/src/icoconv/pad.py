"""One-pixel padding of the 5 charts from their neighbours, with the seam gauge shift."""

from __future__ import annotations

import torch
from torch import nn
from torch.autograd.function import once_differentiable

from ._checks import check_choice, check_field, check_kind, check_level, orientations
from ._tables import pad_tables
from .vertex import VERTEX_MODES, VertexFix

__all__ = ["IcoPad"]


def _chart_major(x: torch.Tensor) -> torch.Tensor:
    """``x`` (B, C, R, 5, H, W) as a C-contiguous (B, 5, C, R, H, W) tensor (a view when it already is one)."""
    return x.permute(0, 3, 1, 2, 4, 5).contiguous()


def _vertex_means(xf: torch.Tensor, ring: torch.Tensor, C: int, R: int) -> torch.Tensor:
    """Mean over the 5 neighbours and the R orientations at the 12 pentagons, ``(B, C, 12)``."""
    return xf.index_select(1, ring).view(xf.shape[0], C, R, 12, 5).mean(dim=(2, 4))  # (B, C, 12)


def _pad_forward(x: torch.Tensor, mean: bool, o: dict) -> torch.Tensor:
    B, C, R, _, H, W = x.shape
    xm = _chart_major(x)  # (B, 5, C, R, H, W)
    # every border entry is written below (ring or vertex value), so no zero fill of the whole tensor
    P = x.new_empty(B, 5, C, R, H + 2, W + 2)
    P[..., 1 : H + 1, 1 : W + 1] = xm
    xf, Pf = xm.view(B, 5 * C * R * H * W), P.view(B, 5 * C * R * (H + 2) * (W + 2))
    # ring pixels from the neighbouring charts, with the orientation shift
    Pf.index_copy_(1, o["ord_tgt"], xf.index_select(1, o["ord_src"]))
    # pentagons, poles, unused corners
    if not mean:
        Pf.index_fill_(1, o["spc_tgt"], 0)
    else:
        v = _vertex_means(xf, o["ring"], C, R)
        v = torch.cat([v, v.new_zeros(B, C, 1)], dim=2)[:, :, o["spc_slot"]]  # (B, C, n_spc)
        Pf.index_copy_(1, o["spc_tgt"], v[:, :, None].expand(-1, -1, R, -1).reshape(B, o["spc_tgt"].numel()))
    return P


class _PadFunction(torch.autograd.Function):
    @staticmethod
    def forward(ctx, x, mean, offsets):
        ctx.mean, ctx.shape, ctx.offsets = mean, x.shape, offsets
        return _pad_forward(x, mean, offsets)

    @staticmethod
    @once_differentiable
    def backward(ctx, gP):
        B, C, R, _, H, W = ctx.shape
        o = ctx.offsets
        gPf = gP.contiguous().view(B, 5 * C * R * (H + 2) * (W + 2))
        gx = gP[..., 1 : H + 1, 1 : W + 1].clone(memory_format=torch.contiguous_format)  # (B, 5, C, R, H, W)
        gxf = gx.view(B, 5 * C * R * H * W)
        gxf.index_fill_(1, o["pent"], 0)  # stored pentagons were replaced by the policy value
        gxf.index_add_(1, o["ord_src"], gPf.index_select(1, o["ord_tgt"]))
        if ctx.mean:
            g = gPf.index_select(1, o["spc_tgt"]).view(B, C, R, o["spc_slot"].numel()).sum(2)  # (B, C, n_spc)
            g12 = g.new_zeros(B, C, 13).index_add_(2, o["spc_slot"], g)[:, :, :12] / (5 * R)
            gxf.index_add_(1, o["ring"], g12[:, :, None, :, None].expand(B, C, R, 12, 5).reshape(B, C * R * 60))
        return gx.permute(0, 2, 3, 1, 4, 5), None, None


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
        W = 2 ** (self.r + 1)
        # pixel offsets within a chart (source: H×W, padded target: (H+2)×(W+2)), for the flat offsets
        self.register_buffer("ord_shw", self.ord_sh * W + self.ord_sw, persistent=False)
        self.register_buffer("ord_thw", self.ord_th * (W + 2) + self.ord_tw, persistent=False)
        self.register_buffer("spc_thw", self.spc_th * (W + 2) + self.spc_tw, persistent=False)
        self._offsets: dict = {}  # (channels, device) -> offsets(channels), outside torch.compile

    def offsets(self, channels: int) -> dict[str, torch.Tensor]:
        """The tables as flat offsets into one batch item of the chart-major layout, for ``channels`` features.

        Source ``x`` is ``(5, C, R, H, W)`` and target ``P`` is ``(5, C, R, H+2, W+2)``, both C-contiguous, so
        every table is one gather / scatter along a single axis (``index_select``, ``index_copy_``,
        ``index_add_``) instead of a 4-index advanced indexing. Computed from the small buffers (a few elementwise
        ops on ``C·R·n`` offsets, n ~ 6·2^r border pixels per chart) and cached per channel count and device
        (5 MB for 28 features at r = 6; recomputed at every call under ``torch.compile``):

        * ``ord_src``, ``ord_tgt`` (C·R·n_ord,): the ring entries with an ordinary source (``ord_*`` tables);
        * ``spc_tgt`` (C·R·n_spc,): the entries holding a vertex value, ``spc_slot`` (n_spc,) their pentagon;
        * ``pent`` (C·R·10,): the 10 atlas pentagons in ``x``; ``ring`` (C·R·60,): the 5 neighbours of each of
          the 12 pentagons in ``x`` (:class:`icoconv.VertexFix` tables).
        """
        key = (channels, self.ord_sc.device)
        if key in self._offsets and not torch.compiler.is_compiling():
            return self._offsets[key]
        C, R = channels, orientations(self.kind)
        H, W = 2**self.r, 2 ** (self.r + 1)
        f = torch.arange(C, device=self.ord_sc.device).view(C, 1, 1)

        def flat(chart, orient, pixel, size):  # ((chart·C + feature)·R + orientation)·size + pixel
            return (((chart * C + f) * R + orient) * size + pixel).reshape(-1)

        j = torch.arange(R, device=f.device).view(R, 1)
        pc, ph, pw = self.vertex.pent_chw
        rc, rh, rw = self.vertex.ring_chw
        out = {
            "ord_src": flat(self.ord_sc, self.ord_sr, self.ord_shw, H * W),
            "ord_tgt": flat(self.ord_tc, self.ord_tr, self.ord_thw, (H + 2) * (W + 2)),
            "spc_tgt": flat(self.spc_tc, self.spc_tr, self.spc_thw, (H + 2) * (W + 2)),
            "spc_slot": self.spc_slot,
            "pent": flat(pc, j, ph * W + pw, H * W),
            "ring": flat(rc.reshape(1, 60), j, (rh * W + rw).reshape(1, 60), H * W),
        }
        if not torch.compiler.is_compiling():
            self._offsets[key] = out
        return out

    def padded(self, x: torch.Tensor) -> torch.Tensor:
        """Padded field in chart-major layout, ``(B, 5, C, R, H+2, W+2)`` contiguous (no checks).

        A custom autograd function: the forward copies the interior once and fills the border by one gather and
        one scatter along the flattened chart-major axis (:meth:`offsets`); the backward copies the gradient of
        the interior once and scatter-adds the few ring entries, instead of the full copies that autograd makes
        for in-place writes.
        """
        return _PadFunction.apply(x, self.vertex_mode == "mean", self.offsets(x.shape[1]))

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
