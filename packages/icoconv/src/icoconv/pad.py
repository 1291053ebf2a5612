"""One-pixel padding of the 5 charts from their neighbours, with the seam gauge shift."""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from ._checks import check_choice, check_field, check_kind, check_level, orientations
from ._tables import pad_tables
from .vertex import VERTEX_MODES, VertexFix

__all__ = ["IcoPad"]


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

    def padded(self, x: torch.Tensor) -> torch.Tensor:
        """Padded field in chart-major layout, ``(B, 5, C, R, H+2, W+2)`` contiguous (no checks)."""
        P = F.pad(x.permute(0, 3, 1, 2, 4, 5), (1, 1, 1, 1))  # (B, 5, C, R, H+2, W+2)
        Pv = P.permute(0, 2, 1, 3, 4, 5)  # (B, C, 5, R, H+2, W+2) view
        # ring pixels from the neighbouring charts, with the orientation shift
        Pv[:, :, self.ord_tc, self.ord_tr, self.ord_th, self.ord_tw] = \
            x[:, :, self.ord_sr, self.ord_sc, self.ord_sh, self.ord_sw]  # (B, C, R, n)
        # pentagons, poles, unused corners
        if self.vertex_mode == "zero":
            Pv[:, :, self.spc_tc, self.spc_tr, self.spc_th, self.spc_tw] = 0
        else:
            v = self.vertex.vertex_values(x)  # (B, C, 12)
            v = torch.cat([v, v.new_zeros(v.shape[0], v.shape[1], 1)], dim=2)[:, :, self.spc_slot]
            Pv[:, :, self.spc_tc, self.spc_tr, self.spc_th, self.spc_tw] = v[:, :, None].expand(
                -1, -1, x.shape[2], -1)
        return P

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
