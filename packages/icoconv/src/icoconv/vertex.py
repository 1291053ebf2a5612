"""The pentagon ("vertex") policy: orientation-invariant values at the 12 valence-5 vertices.

A pentagon has no consistent lattice frame, so no layer output there is equivariant. Every layer therefore
overwrites the 10 atlas pentagon pixels (and, when padding, the two implicit poles) with an
orientation-invariant value:

* ``"zero"``: 0 (Cohen et al. 2019; icoCNN ``CleanVertices``);
* ``"mean"``: the mean over the 5 neighbours *and* over the R orientations, the same value broadcast to every
  orientation (icoCNN ``SmoothVertices``). Averaging each orientation separately is *not* equivariant.
"""

from __future__ import annotations

import torch
from torch import nn

from ._checks import check_choice, check_field, check_level
from ._tables import vertex_tables

__all__ = ["VertexFix", "VERTEX_MODES"]

#: The accepted values of ``vertex_mode``.
VERTEX_MODES = ("zero", "mean")


class VertexFix(nn.Module):
    """Set the 10 atlas pentagon pixels of a level-``r`` field by the vertex policy.

    Parameters
    ----------
    r : int
        Subdivision level, >= 1.
    vertex_mode : {"zero", "mean"}
        ``"zero"``: 0; ``"mean"``: mean over the 5 neighbours and over the orientations.

    Examples
    --------
    >>> import torch
    >>> fix = VertexFix(2, "zero")
    >>> y = fix(torch.ones(1, 1, 6, 5, 4, 8))
    >>> float(y[0, 0, 0, 0, 0, 0]), float(y[0, 0, 0, 0, 0, 4]), float(y[0, 0, 0, 0, 1, 1])
    (0.0, 0.0, 1.0)
    """

    def __init__(self, r: int, vertex_mode: str = "zero"):
        super().__init__()
        self.r = check_level(r)
        self.vertex_mode = check_choice(vertex_mode, "vertex_mode", VERTEX_MODES)
        t = vertex_tables(self.r)
        for name in ("pent_chw", "ring_chw"):
            self.register_buffer(name, torch.tensor(t[name]), persistent=False)

    def vertex_values(self, x: torch.Tensor) -> torch.Tensor:
        """Policy value at the 12 pentagons (10 atlas pentagons, N, S): ``(B, C, 12)`` tensor."""
        B, C = x.shape[:2]
        if self.vertex_mode == "zero":
            return x.new_zeros(B, C, 12)
        rc, rh, rw = self.ring_chw
        return x[:, :, :, rc, rh, rw].mean(dim=(2, 4))  # (B, C, R, 12, 5) -> (B, C, 12)

    def fix_(self, x: torch.Tensor) -> torch.Tensor:
        """In-place version on a tensor that autograd allows to modify (e.g. a fresh layer output)."""
        pc, ph, pw = self.pent_chw
        if self.vertex_mode == "zero":
            x[:, :, :, pc, ph, pw] = 0
        else:
            v = self.vertex_values(x)[:, :, None, :10]  # (B, C, 1, 10)
            x[:, :, :, pc, ph, pw] = v.expand(-1, -1, x.shape[2], -1)
        return x

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Apply the policy to a copy of ``x``.

        Parameters
        ----------
        x : (B, C, R, 5, H, W) tensor, R = 1 (scalar) or 6 (regular)

        Returns
        -------
        y : (B, C, R, 5, H, W) tensor
            ``x`` with the 10 atlas pentagon pixels replaced (``x`` itself is not modified).
        """
        check_field(x, "x", self.r)
        return self.fix_(x.clone())

    def extra_repr(self) -> str:
        return f"r={self.r}, vertex_mode={self.vertex_mode!r}"
