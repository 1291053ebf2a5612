"""Total loss :math:`L_{tot} = L_{pos} + \\alpha L_{cur}` of the IMD-Net paper (§III-C)."""

from __future__ import annotations

import math
import numbers
from typing import NamedTuple

import torch

from .curvature import DEFAULT_EPS, _check_eps, _curvature_mse, _topology_for
from .position import _check_vertex_pair

__all__ = ["LossTerms", "total_loss"]


class LossTerms(NamedTuple):
    """The total loss and its two parts, each a ``()`` tensor (``total`` is the one to backpropagate)."""

    total: torch.Tensor
    position: torch.Tensor
    curvature: torch.Tensor


def total_loss(pred: torch.Tensor, target: torch.Tensor, faces: object, alpha: float = 10.0,
               eps: float = DEFAULT_EPS) -> LossTerms:
    r"""IMD-Net training loss :math:`L_{tot} = L_{pos} + \alpha \cdot L_{cur}`.

    Parameters
    ----------
    pred : (B, N_v, 3) or (N_v, 3) float tensor
        Predicted vertex positions.
    target : (B, N_v, 3) or (N_v, 3) float tensor
        Ground-truth vertex positions, same shape as ``pred``.
    faces : (F, 3) int tensor or array, or EdgeTopology
        Shared closed manifold triangles (edge topology cached, see :func:`~imdnet.losses.edge_topology`).
    alpha : float, optional
        Weight of the curvature term, ``>= 0`` (paper: 10).
    eps : float, optional
        Face-normal normalisation guard, see :func:`~imdnet.losses.edge_mean_curvature`.

    Returns
    -------
    terms : LossTerms
        Named tuple ``(total, position, curvature)`` of ``()`` tensors with
        ``total == position + alpha * curvature``; the parts keep their graph (detach them for logging).

    Raises
    ------
    TypeError
        If ``alpha`` is not a real number, or on bad tensors (see :func:`~imdnet.losses.position_loss`).
    ValueError
        If ``alpha`` is negative or not finite, or on bad shapes / faces.

    Examples
    --------
    >>> import icosphere, torch
    >>> from imdnet.losses import total_loss
    >>> V, F = icosphere.icosphere(2)
    >>> target = torch.tensor(V)
    >>> pred = (1.1 * target).requires_grad_()
    >>> terms = total_loss(pred, target, F, alpha=10.0)
    >>> bool(torch.isclose(terms.total, terms.position + 10.0 * terms.curvature))
    True
    >>> terms.total.backward()
    >>> pred.grad.shape
    torch.Size([162, 3])
    """
    if isinstance(alpha, bool) or not isinstance(alpha, numbers.Real):
        raise TypeError(f"alpha must be a real number, got {type(alpha).__name__}")
    if not (math.isfinite(alpha) and alpha >= 0):
        raise ValueError(f"alpha must be finite and >= 0, got {alpha}")
    eps = _check_eps(eps)
    pred, target = _check_vertex_pair(pred, target)  # (B, N_v, 3)
    topo = _topology_for(pred, faces)
    l_pos = (pred - target).square().mean()
    l_cur = _curvature_mse(pred, target, topo, eps)
    return LossTerms(l_pos + alpha * l_cur, l_pos, l_cur)
