"""IMD-Net: the residual "compressed" U-net of gauge-equivariant icosahedral convolutions."""

from __future__ import annotations

from typing import Literal, get_args

import numpy as np
import torch
from torch import nn

import icoconv
import icosphere
from imdnet.errors import ImdnetError

__all__ = ["IMDNet", "Arch", "ARCHS", "PAPER_WIDTHS", "check_architecture"]

#: The architectures (see :class:`IMDNet`); ``ARCHS`` lists them.
Arch = Literal["cunet", "unet", "ae", "convnet"]
ARCHS: tuple[str, ...] = get_args(Arch)
PAPER_WIDTHS = (28, 44, 71, 114)


def check_architecture(r, widths, arch: str) -> tuple[int, ...]:
    """Check the architecture arguments of :class:`IMDNet` (also those of a training run, before it reads
    anything) and return ``widths`` as a tuple of int.

    Raises
    ------
    ImdnetError
        An unknown ``arch``, a width that is not a positive integer, or ``r`` too small for the depth
        (``r - (len(widths) - 1) >= 1`` for the archs that go down a level per block).

    Examples
    --------
    >>> check_architecture(6, [28, 44, 71, 114], "cunet")
    (28, 44, 71, 114)
    """
    if arch not in ARCHS:
        raise ImdnetError(f"arch must be one of {ARCHS}, got {arch!r}")
    if isinstance(widths, (str, bytes)) or not all(isinstance(w, (int, np.integer)) and not isinstance(w, bool)
                                                   for w in widths) or len(widths) < 1 or min(widths) < 1:
        raise ImdnetError(f"widths must be positive integers (the features per level), got {widths!r}")
    widths = tuple(int(w) for w in widths)
    depth = len(widths) - 1
    if isinstance(r, bool) or not isinstance(r, int) or r < 1 or (arch != "convnet" and r - depth < 1):
        raise ImdnetError(f"r={r} is too small for depth {depth} (need r - depth >= 1)")
    return widths


class _Block(nn.Sequential):
    """Equivariant conv + IcoBatchNorm (statistics shared over the 6 orientations) + ReLU (fused into the norm)."""

    def __init__(self, cin, cout, r, in_kind="regular", stride=1, vertex_mode="mean"):
        conv = icoconv.IcoConv(cin, cout, r, in_kind=in_kind, out_kind="regular", kernel_size=3, stride=stride,
                               vertex_mode=vertex_mode, fix_output=False)
        super().__init__(conv, icoconv.IcoBatchNorm(cout, "regular", fuse_relu=True))
        self.r_out = conv.r_out


class IMDNet(nn.Module):
    """The icosahedral mesh denoising network.

    The input is a remeshed noisy mesh: the positions of the ``icosphere(r)`` vertices in atlas order. Each
    mesh is centred (vertex mean) and scaled (bounding-box diagonal = 1) before the network and un-normalised
    after, so the model commutes with translation and uniform scaling of its input. The three coordinates
    are three *scalar* channels of the atlas (the grid rotations act on the sphere domain, not on the
    embedding). The network predicts a displacement; output = input + displacement.

    Architecture (``depth = len(widths) - 1``): an S2R block (3×3 S2R + IcoBatchNorm + ReLU) to ``widths[0]``
    regular features, ``depth`` encoder blocks (3×3 R2R, stride 2 = one level down, + BN + ReLU), then per
    level back up:

    - ``"cunet"`` (the paper's compressed U-net): 1×1 R2R ``widths[k+1] → widths[k]``, hex-linear upsample,
      **add** the encoder features of that level, 3×3 R2R block;
    - ``"unet"``: upsample, **concatenate** the skip, 3×3 R2R block ``widths[k+1] + widths[k] → widths[k]``;
    - ``"ae"``: as ``cunet`` without the skip connections;
    - ``"convnet"``: as ``ae`` with stride 1 and no upsampling (everything at level ``r``).

    The head is an equivariant 1×1 R2S convolution to the 3 displacement channels, initialised to zero (an
    untrained model returns its input); the poles take the mean of their 5 neighbours. Every layer is exactly
    equivariant under the 60 grid rotations. Only the head applies the pentagon policy to its output: every other
    layer's output reaches the head or a padded (3×3) convolution through pointwise layers only, and the padding
    replaces the pentagons (``fix_output=False`` in :class:`icoconv.IcoConv`), so the policy there would be
    overwritten unread.

    Parameters
    ----------
    r : int
        Icosphere level of the input (the paper: 6); needs ``r > depth`` for the pooling archs.
    widths : tuple of int
        Regular features per level (the paper: 28, 44, 71, 114 → 926K parameters).
    arch : {"cunet", "unet", "ae", "convnet"}
    in_channels : int
        3 (positions); more channels (e.g. normals) are appended as further scalar inputs.
    vertex_mode : {"mean", "zero"}
        Value at the 12 pentagon vertices inside the network (``"mean"``: of the 5 neighbours; ``"zero"`` would
        freeze the 10 atlas pentagons).

    Examples
    --------
    >>> import torch, icosphere
    >>> net = IMDNet(r=2, widths=(4, 6))
    >>> V, _ = icosphere.icosphere(2)
    >>> net(torch.tensor(V, dtype=torch.float32)[None]).shape
    torch.Size([1, 162, 3])
    """

    def __init__(self, r: int = 6, widths=PAPER_WIDTHS, arch: str = "cunet", in_channels: int = 3,
                 vertex_mode: str = "mean"):
        super().__init__()
        widths = check_architecture(r, widths, arch)
        depth = len(widths) - 1
        pooling = arch != "convnet"
        if in_channels < 3:
            raise ImdnetError(f"in_channels must be >= 3 (positions first), got {in_channels}")
        self.r, self.widths, self.arch, self.in_channels, self.vertex_mode = r, widths, arch, in_channels, vertex_mode
        stride = 2 if pooling else 1
        levels = [r - k if pooling else r for k in range(depth + 1)]
        self.levels = levels
        self.stem = _Block(in_channels, widths[0], r, in_kind="scalar", vertex_mode=vertex_mode)
        self.down = nn.ModuleList(
            _Block(widths[k - 1], widths[k], levels[k - 1], stride=stride, vertex_mode=vertex_mode)
            for k in range(1, depth + 1))
        self.proj = nn.ModuleList()
        self.up = nn.ModuleList()
        self.dec = nn.ModuleList()
        for k in range(depth - 1, -1, -1):  # decoder level k receives level k + 1
            coarse, fine = levels[k + 1], levels[k]
            if arch == "unet":
                self.proj.append(nn.Identity())
                cin = widths[k + 1] + widths[k]
            else:
                self.proj.append(icoconv.R2R(widths[k + 1], widths[k], coarse, kernel_size=1, vertex_mode=vertex_mode,
                                             fix_output=False))
                cin = widths[k]
            self.up.append(icoconv.IcoUpsample(coarse, "regular", vertex_mode, fix_output=False) if pooling
                           else nn.Identity())
            self.dec.append(_Block(cin, widths[k], fine, vertex_mode=vertex_mode))
        self.head = icoconv.R2S(widths[0], 3, r, kernel_size=1, vertex_mode=vertex_mode)
        with torch.no_grad():  # start as the identity map: the network learns a correction of its input
            self.head.weight.zero_()
            self.head.bias.zero_()
        self.n_vertices = icosphere.n_vertices(r)

    @staticmethod
    def normalization(x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Centre (vertex mean) and scale (bounding-box diagonal) of each mesh: ``(B, 1, 3)``, ``(B, 1, 1)``."""
        centre = x.mean(dim=1, keepdim=True)
        diag = (x.amax(dim=1) - x.amin(dim=1)).norm(dim=-1).clamp_min(torch.finfo(x.dtype).tiny)
        return centre, diag[:, None, None]

    def displacement(self, xn: torch.Tensor, extra: torch.Tensor | None = None) -> torch.Tensor:
        """Network displacement for normalised positions ``xn`` ``(B, N_v, 3)`` (+ optional extra channels)."""
        feats = xn if extra is None else torch.cat([xn, extra], dim=-1)
        a = icoconv.to_atlas(feats.transpose(1, 2).contiguous(), self.r)  # (B, C_in, 1, 5, H, W)
        skips = [self.stem(a)]
        for block in self.down:
            skips.append(block(skips[-1]))
        y = skips.pop()
        for proj, up, dec in zip(self.proj, self.up, self.dec):
            skip = skips.pop()
            y = up(proj(y))
            if self.arch == "cunet":
                y = y + skip
            elif self.arch == "unet":
                y = torch.cat([y, skip], dim=1)
            y = dec(y)
        d = self.head(y)  # (B, 3, 1, 5, H, W)
        return icoconv.from_atlas(d, self.r).transpose(1, 2)  # (B, N_v, 3)

    def forward(self, x: torch.Tensor, extra: torch.Tensor | None = None) -> torch.Tensor:
        """Denoise.

        Parameters
        ----------
        x : (B, N_v, 3) tensor, N_v = 10·4^r + 2
            Remeshed noisy vertex positions in icosphere atlas order.
        extra : (B, N_v, in_channels - 3) tensor, optional
            Further scalar per-vertex inputs.

        Returns
        -------
        y : (B, N_v, 3) tensor
            Denoised positions, same layout.
        """
        if not isinstance(x, torch.Tensor):
            raise TypeError(f"x must be a torch.Tensor, got {type(x).__name__}")
        if x.ndim != 3 or x.shape[1] != self.n_vertices or x.shape[2] != 3:
            raise ImdnetError(f"x must be (B, {self.n_vertices}, 3) positions at r={self.r}, got {tuple(x.shape)}")
        ne = self.in_channels - 3
        if (extra is None) != (ne == 0) or (extra is not None and tuple(extra.shape) != (*x.shape[:2], ne)):
            raise ImdnetError(f"extra must be (B, {self.n_vertices}, {ne}) for in_channels={self.in_channels}")
        centre, scale = self.normalization(x)
        xn = (x - centre) / scale
        return x + scale * self.displacement(xn, extra)

    def config(self) -> dict:
        """The constructor arguments (saved beside the weights)."""
        return {"r": self.r, "widths": list(self.widths), "arch": self.arch, "in_channels": self.in_channels,
                "vertex_mode": self.vertex_mode}

    def n_parameters(self) -> int:
        """Number of trainable parameters."""
        return sum(p.numel() for p in self.parameters() if p.requires_grad)
