"""Position loss :math:`L_{pos}` (Eq. 1 of the IMD-Net paper)."""

from __future__ import annotations

import torch

from imdnet.errors import ImdnetError

__all__ = ["position_loss"]


def _check_vertices(x: object, name: str) -> torch.Tensor:
    """Return ``x`` as a ``(B, N_v, 3)`` float tensor (at least float32); ``(N_v, 3)`` gets a batch axis of 1.

    Half precision is promoted to float32 (squared face cross products underflow in float16).

    Raises
    ------
    TypeError
        If ``x`` is not a floating-point torch tensor.
    ImdnetError
        If ``x`` is not ``(B, N_v, 3)`` or ``(N_v, 3)`` with ``N_v > 0``.
    """
    if not isinstance(x, torch.Tensor):
        raise TypeError(f"{name} must be a torch.Tensor, got {type(x).__name__}")
    if not torch.is_floating_point(x):
        raise TypeError(f"{name} must be a floating-point tensor, got {x.dtype}")
    if x.ndim not in (2, 3) or x.shape[-1] != 3 or x.shape[-2] == 0:
        raise ImdnetError(f"{name} must be (B, N_v, 3) or (N_v, 3) with N_v > 0, got {tuple(x.shape)}")
    if x.dtype in (torch.float16, torch.bfloat16):
        x = x.float()
    return x.unsqueeze(0) if x.ndim == 2 else x


def _check_vertex_pair(pred: object, target: object) -> tuple[torch.Tensor, torch.Tensor]:
    """Return ``pred, target`` as ``(B, N_v, 3)`` tensors of one float dtype (at least float32).

    Shared by the losses and the metrics; see :func:`_check_vertices`.

    Raises
    ------
    TypeError
        If either argument is not a floating-point torch tensor.
    ImdnetError
        If the shapes or devices differ, or a shape is not ``(B, N_v, 3)`` / ``(N_v, 3)``.
    """
    p = _check_vertices(pred, "pred")
    t = _check_vertices(target, "target")
    if pred.shape != target.shape:
        raise ImdnetError(f"pred and target must have the same shape, got {tuple(pred.shape)} and "
                          f"{tuple(target.shape)}")
    if p.device != t.device:
        raise ImdnetError(f"pred and target must be on the same device, got {p.device} and {t.device}")
    dtype = torch.promote_types(p.dtype, t.dtype)
    return p.to(dtype), t.to(dtype)


def position_loss(pred: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    r"""Mean squared vertex position error :math:`L_{pos}` (Eq. 1), averaged over the batch.

    .. math:: L_{pos}(\tilde v, v) = \frac{1}{3 N_v} \sum_{i=0}^{N_v - 1} \sum_{j \in x,y,z}
              (\tilde v_i^j - v_i^j)^2

    Every sample of a batch has the same ``N_v``, so the batch mean of Eq. 1 equals the mean over all
    ``B · N_v · 3`` squared differences.

    Parameters
    ----------
    pred : (B, N_v, 3) or (N_v, 3) float tensor
        Predicted (denoised) vertex positions.
    target : (B, N_v, 3) or (N_v, 3) float tensor
        Ground-truth vertex positions, same shape as ``pred`` and in one-to-one vertex correspondence.

    Returns
    -------
    loss : () float tensor
        Differentiable with respect to both arguments. float16/bfloat16 inputs are computed in float32.

    Raises
    ------
    TypeError
        If an argument is not a floating-point tensor.
    ImdnetError
        If the shapes differ or are not ``(B, N_v, 3)`` / ``(N_v, 3)``.

    Examples
    --------
    >>> import torch
    >>> from imdnet.losses import position_loss
    >>> target = torch.zeros(2, 4, 3, dtype=torch.float64)
    >>> pred = target + torch.tensor([1.0, 0.0, 0.0], dtype=torch.float64)
    >>> position_loss(pred, target)
    tensor(0.3333, dtype=torch.float64)
    """
    pred, target = _check_vertex_pair(pred, target)  # (B, N_v, 3) each
    return (pred - target).square().mean()
