"""Total loss :math:`L_{tot} = L_{pos} + \\alpha L_{cur}` of the IMD-Net paper (§III-C), optionally
:math:`+ \\beta L_{nrm}` (:func:`~imdnet.losses.normal_loss`, not in the paper)."""

from __future__ import annotations

import math
import numbers
from typing import NamedTuple

import torch

from imdnet.errors import ImdnetError

from .curvature import DEFAULT_EPS, _check_eps, _curvature_mse, _topology_for
from .normal import DEFAULT_DELTA, _check_delta, _normal_term
from .position import _check_vertex_pair

__all__ = ["LossTerms", "total_loss"]


class LossTerms(NamedTuple):
    """The total loss and its parts, each a ``()`` tensor (``total`` is the one to backpropagate)."""

    total: torch.Tensor
    position: torch.Tensor
    curvature: torch.Tensor
    normal: torch.Tensor


def total_loss(pred: torch.Tensor, target: torch.Tensor, faces: object, alpha: float = 10.0,
               eps: float = DEFAULT_EPS, beta: float = 0.0, delta: float = DEFAULT_DELTA) -> LossTerms:
    r"""IMD-Net training loss :math:`L_{tot} = L_{pos} + \alpha \cdot L_{cur} + \beta \cdot L_{nrm}`.

    With ``beta = 0`` (the default) this is the paper's loss.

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
    beta : float, optional
        Weight of the face-normal term :func:`~imdnet.losses.normal_loss`, ``>= 0`` (not in the paper).
    delta : float, optional
        Guard of the face-normal term, ``> 0``.

    Returns
    -------
    terms : LossTerms
        Named tuple ``(total, position, curvature, normal)`` of ``()`` tensors with
        ``total == position + alpha * curvature + beta * normal`` (exactly ``position + alpha * curvature``
        when ``beta == 0``; ``normal`` is computed and reported either way, without a graph when
        ``beta == 0``); the other parts keep their graph (detach them for logging).

    Raises
    ------
    TypeError
        If ``alpha``, ``beta`` or ``delta`` is not a real number, or on bad tensors (see
        :func:`~imdnet.losses.position_loss`).
    ImdnetError
        If ``alpha`` or ``beta`` is negative or not finite, ``delta`` not positive, or on bad shapes / faces.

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
    for name, w in (("alpha", alpha), ("beta", beta)):
        if isinstance(w, bool) or not isinstance(w, numbers.Real):
            raise TypeError(f"{name} must be a real number, got {type(w).__name__}")
        if not (math.isfinite(w) and w >= 0):
            raise ImdnetError(f"{name} must be finite and >= 0, got {w}")
    eps = _check_eps(eps)
    delta = _check_delta(delta)
    pred, target = _check_vertex_pair(pred, target)  # (B, N_v, 3)
    topo = _topology_for(pred, faces)
    l_pos = (pred - target).square().mean()
    l_cur = _curvature_mse(pred, target, topo, eps)
    total = l_pos + alpha * l_cur
    if beta > 0:
        l_nrm = _normal_term(pred, target, topo.faces, eps, delta)
        total = total + beta * l_nrm
    else:  # reported only: no autograd graph on the paper's loss (every training step)
        with torch.no_grad():
            l_nrm = _normal_term(pred, target, topo.faces, eps, delta)
    return LossTerms(total, l_pos, l_cur, l_nrm)
