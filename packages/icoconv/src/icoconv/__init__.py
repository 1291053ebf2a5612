"""Exact gauge-equivariant icosahedral CNN layers for PyTorch.

Fields live on the 5-chart atlas of :mod:`icosphere` as ``(B, C, R, 5, H, W)`` tensors, ``R = 1`` (scalar)
or ``6`` (regular), ``H = 2^r``, ``W = 2^(r+1)``; the two poles are not stored.

Examples
--------
>>> import torch, icoconv
>>> net = torch.nn.Sequential(icoconv.S2R(3, 8, r=3), torch.nn.ReLU(), icoconv.R2S(8, 1, r=3))
>>> net(torch.randn(2, 3, 1, 5, 8, 16)).shape
torch.Size([2, 1, 1, 5, 8, 16])
"""

from .atlas import from_atlas, to_atlas
from .conv import R2R, R2S, S2R, S2S, IcoConv
from .errors import IcoconvError, InternalError
from .norm import IcoBatchNorm, IcoLayerNorm
from .pad import IcoPad
from .pool import IcoPool, OrientationPool
from .upsample import IcoUpsample
from .vertex import VERTEX_MODES, VertexFix

__version__ = "0.1.0"

__all__ = [
    "IcoBatchNorm",
    "IcoConv",
    "IcoLayerNorm",
    "IcoPad",
    "IcoPool",
    "IcoUpsample",
    "IcoconvError",
    "InternalError",
    "OrientationPool",
    "R2R",
    "R2S",
    "S2R",
    "S2S",
    "VERTEX_MODES",
    "VertexFix",
    "from_atlas",
    "to_atlas",
]
