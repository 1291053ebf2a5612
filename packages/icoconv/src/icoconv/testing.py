"""Equivariance test helpers: rotate atlas fields by the 60 grid rotations and measure the error.

A rotation ``g`` of the grid (:func:`icosphere.rotation_group`) acts on a scalar field by
``x_g(p) = x(R_g p)``, i.e. ``x_g[p] = x[q]`` with ``q = perm[g, p]``, and on a regular field by the same
permutation plus the gauge shift ``Δ`` of ``p`` (``R_g`` carries ``p``'s lattice direction ``e_j`` to
``q``'s ``e_(j+Δ)``)::

    x_g[p][j] = x[q][(j - Δ) mod 6]

(orientation channel ``j`` holds the filter rotated by -60°·j). A layer ``f`` is equivariant if
``f(x_g) == f(x)_g`` at every pixel except the 10 atlas pentagons, whose values are set by the vertex policy.
"""

from __future__ import annotations

import copy
import math
import numbers
from functools import lru_cache

import numpy as np
import torch
from torch import nn

from icosphere import atlas_shape, pentagon_mask, rotation_group

from ._checks import check_field, check_kind, check_level, check_positive_int, orientations
from ._tables import vertex_tables
from .errors import IcoconvError

__all__ = ["rotate", "equivariance_error", "assert_equivariant", "non_vertex_mask", "DEFAULT_TOLERANCE"]

#: Relative tolerance (to ``max |f(x)|``) of :func:`assert_equivariant` per dtype.
DEFAULT_TOLERANCE = {torch.float64: 1e-10, torch.float32: 1e-5, torch.bfloat16: 5e-2, torch.float16: 1e-2}


def non_vertex_mask(r: int) -> torch.Tensor:
    """``(5, H, W)`` bool tensor, False at the 10 atlas pentagon pixels.

    Examples
    --------
    >>> int((~non_vertex_mask(2)).sum())
    10
    """
    C, H, W = atlas_shape(check_level(r, minimum=0))
    return torch.tensor(~pentagon_mask(r)[: C * H * W].reshape(C, H, W))


def rotate(x: torch.Tensor, g: int, r: int, kind: str) -> torch.Tensor:
    """Rotate an atlas field by grid rotation ``g`` (0..59).

    Scalar: ``x_g[p] = x[perm[g, p]]``; regular: ``x_g[p][j] = x[perm[g, p]][(j - Δ_g(p)) mod 6]``.
    The 10 atlas pentagon pixels have no gauge; they get the orientation mean of their source (a pole as
    source: the mean over its 5 neighbours and the orientations), broadcast to every orientation.

    Parameters
    ----------
    x : (B, C, R, 5, H, W) tensor, R = 1 (scalar) or 6 (regular)
    g : int
        Index into :func:`icosphere.rotation_group` (0 is the identity).
    r : int
        Level of ``x``.
    kind : {"scalar", "regular"}

    Returns
    -------
    x_g : (B, C, R, 5, H, W) tensor

    Examples
    --------
    >>> import torch
    >>> x = torch.randn(1, 2, 6, 5, 4, 8, dtype=torch.float64)
    >>> m = non_vertex_mask(2)
    >>> bool(torch.equal(rotate(x, 0, 2, "regular")[..., m], x[..., m]))   # identity off the pentagons
    True
    """
    r = check_level(r, minimum=1)
    kind = check_kind(kind)
    check_field(x, "x", r, kind)
    if isinstance(g, bool) or not isinstance(g, numbers.Integral) or not 0 <= g < 60:
        raise IcoconvError(f"g must be an int in 0..59, got {g!r}")
    B, C, R = x.shape[:3]
    n_pix = x.shape[3] * x.shape[4] * x.shape[5]
    gather, pent_tgt, pent_src = (torch.tensor(a, device=x.device) for a in _rotation_tables(r, int(g), R))
    flat = x.reshape(B, C, R * n_pix)
    y = flat.index_select(2, gather).view(B, C, R, n_pix)  # ordinary pixels: permutation + gauge shift
    # pentagon pixels: orientation mean of the source (a stored pentagon or a pole), broadcast
    t = vertex_tables(r)
    pc, ph, pw = torch.tensor(t["pent_chw"], device=x.device)
    rc, rh, rw = torch.tensor(t["ring_chw"][:, 10:], device=x.device)
    v12 = torch.cat([x[:, :, :, pc, ph, pw].mean(2), x[:, :, :, rc, rh, rw].mean(dim=(2, 4))], dim=2)
    y[:, :, :, pent_tgt] = v12[:, :, None, pent_src].expand(-1, -1, R, -1)
    return y.view(x.shape)


@lru_cache(maxsize=None)
def _rotation_tables(r: int, g: int, R: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Flat gather index ``(R·n_pix,)`` into ``(R, n_pix)``, and the pentagon targets / source slots."""
    grp = rotation_group(r)
    C5, H, W = atlas_shape(r)
    n_pix = C5 * H * W
    q = grp.perm[g, :n_pix]
    j = np.arange(R)[:, None]
    gather = ((j - grp.gauge[g, :n_pix][None]) % R) * n_pix + np.minimum(q, n_pix - 1)[None]
    pent_ids = np.flatnonzero(pentagon_mask(r))  # 10 atlas pixels, N, S
    slot = np.full(n_pix + 2, -1, dtype=np.int64)
    slot[pent_ids] = np.arange(12)
    return gather.ravel(), pent_ids[:10].copy(), slot[q[pent_ids[:10]]]


def _infer_in_channels(module: nn.Module) -> int:
    for m in [module, *module.modules()]:
        c = getattr(m, "in_channels", None)
        if isinstance(c, int):
            return c
        c = getattr(m, "channels", None)
        if isinstance(c, int):
            return c
    raise IcoconvError("cannot infer the input channels of module: pass in_channels=")


def equivariance_error(module: nn.Module, r: int, in_kind: str, out_kind: str, dtype: torch.dtype = torch.float64,
                       n_rotations: int = 60, *, in_channels: int | None = None, batch_size: int = 2,
                       seed: int = 0, chunk: int = 12) -> float:
    """Largest equivariance error of ``module`` over grid rotations, relative to ``max |f(x)|``.

    ``max_g max_p |f(x_g)[p] - f(x)_g[p]| / max_p |f(x)[p]|`` over a random ``x`` and every pixel ``p``
    that is not an atlas pentagon. The module is deep-copied and cast to ``dtype`` (the original is left
    alone); rotated inputs are evaluated in batches of ``chunk`` rotations.

    Parameters
    ----------
    module : nn.Module
        Maps ``(B, C, R_in, 5, H, W)`` at level ``r`` to ``(B, C', R_out, 5, H', W')`` at any level.
    r : int
        Input level.
    in_kind, out_kind : {"scalar", "regular"}
    dtype : torch.dtype
        Compute dtype.
    n_rotations : int
        How many of the 60 rotations to check (the non-identity ones first; 60 = the whole group).
    in_channels : int, optional
        Input features; by default the first ``in_channels`` (or ``channels``) attribute found in the module.
    batch_size, seed, chunk : int
        Random input batch, its seed, rotations per forward call.

    Returns
    -------
    err : float

    Examples
    --------
    >>> from icoconv import R2R
    >>> equivariance_error(R2R(2, 2, r=2), 2, "regular", "regular") < 1e-12
    True
    """
    r = check_level(r, minimum=1)
    in_kind, out_kind = check_kind(in_kind, "in_kind"), check_kind(out_kind, "out_kind")
    n_rotations = check_positive_int(n_rotations, "n_rotations")
    if n_rotations > 60:
        raise IcoconvError(f"n_rotations must be in 1..60, got {n_rotations}")
    if not isinstance(module, nn.Module):
        raise TypeError(f"module must be an nn.Module, got {type(module).__name__}")
    cin = _infer_in_channels(module) if in_channels is None else check_positive_int(in_channels, "in_channels")
    m = copy.deepcopy(module).to(dtype)
    device = next((t.device for t in [*m.parameters(), *m.buffers()]), torch.device("cpu"))
    gen = torch.Generator().manual_seed(seed)
    C5, H, W = atlas_shape(r)
    x = torch.randn(batch_size, cin, orientations(in_kind), C5, H, W, generator=gen, dtype=torch.float64)
    x = x.to(device=device, dtype=dtype)
    gs = [*range(1, 60), 0][:n_rotations]
    with torch.no_grad():
        y = m(x)
        r_out = int(round(math.log2(y.shape[-2])))
        mask = non_vertex_mask(r_out).to(device)
        scale = y[..., mask].abs().max().double().item()
        err = 0.0
        for start in range(0, len(gs), chunk):
            part = gs[start : start + chunk]
            yg = m(torch.cat([rotate(x, g, r, in_kind) for g in part]))
            for k, g in enumerate(part):
                ref = rotate(y, g, r_out, out_kind)
                d = (yg[k * batch_size : (k + 1) * batch_size] - ref)[..., mask]
                err = max(err, d.abs().max().double().item())
    return err / scale if scale > 0 else err


def assert_equivariant(module: nn.Module, r: int, in_kind: str, out_kind: str, dtype: torch.dtype = torch.float64,
                       n_rotations: int = 60, *, tol: float | None = None, **kwargs) -> float:
    """Raise ``AssertionError`` unless :func:`equivariance_error` is within ``tol``.

    ``tol`` defaults to :data:`DEFAULT_TOLERANCE` (1e-10 for float64, 1e-5 relative for float32). Extra
    keyword arguments go to :func:`equivariance_error`. Returns the error.

    Examples
    --------
    >>> from icoconv import S2R
    >>> assert_equivariant(S2R(1, 2, r=1), 1, "scalar", "regular") < 1e-10
    True
    """
    tol = DEFAULT_TOLERANCE.get(dtype, 1e-5) if tol is None else tol
    err = equivariance_error(module, r, in_kind, out_kind, dtype, n_rotations, **kwargs)
    if not err <= tol:
        raise AssertionError(f"{type(module).__name__} is not equivariant: relative error {err:.3g} > tolerance "
                             f"{tol:.3g} ({dtype}, r={r}, {in_kind}->{out_kind}, {n_rotations} rotations)")
    return err
