r"""Face-normal loss :math:`L_{nrm}`: a differentiable surrogate of the angular error :math:`E_\Theta`.

Not in the IMD-Net paper (its loss is :math:`L_{pos} + \alpha L_{cur}`); an opt-in extra term of
:func:`~imdnet.losses.total_loss` (``beta``) and of ``imd train --normal-weight``.

For unit face normals :math:`\tilde n_f` (prediction) and :math:`n_f` (target) at angle :math:`\theta_f`,
:math:`\|\tilde n_f - n_f\| = 2 \sin(\theta_f / 2)`, which is :math:`\theta_f` to third order: so

.. math:: L_{nrm} = \frac{1}{N_f} \sum_f \left( \sqrt{\|\tilde n_f - n_f\|^2 + \delta^2} - \delta \right)

is, for :math:`\delta \to 0`, the mean angle in radians up to :math:`O(\theta^3)`, i.e. the metric
:math:`E_\Theta` itself (Eq. 3) rather than a squared error that would ignore small angles. The guard
:math:`\delta` keeps the gradient finite where the normals agree (there the term is quadratic,
:math:`\|\tilde n - n\|^2 / 2\delta`). The normals are the guarded unit normals of :mod:`imdnet.losses.curvature`,
so zero-area faces give finite values and gradients.
"""

from __future__ import annotations

import math
import numbers

import torch

from imdnet.errors import ImdnetError

from .curvature import DEFAULT_EPS, _check_eps, _face_normals, _topology_for
from .position import _check_vertex_pair

__all__ = ["normal_loss"]

#: Default ``delta`` of :func:`normal_loss`: below about 0.06° of normal deviation the loss is quadratic.
DEFAULT_DELTA = 1e-3


def _check_delta(delta: object) -> float:
    if isinstance(delta, bool) or not isinstance(delta, numbers.Real):
        raise TypeError(f"delta must be a real number, got {type(delta).__name__}")
    if not (math.isfinite(delta) and delta > 0):
        raise ImdnetError(f"delta must be finite and > 0, got {delta}")
    return float(delta)


def _normal_term(pred: torch.Tensor, target: torch.Tensor, faces: torch.Tensor, eps: float,
                 delta: float) -> torch.Tensor:
    """:math:`L_{nrm}` of checked ``(B, N_v, 3)`` tensors over ``faces`` (F, 3), a ``()`` tensor."""
    if torch.is_grad_enabled() and pred.requires_grad:
        n_p, _ = _face_normals(pred, faces, eps)  # (B, F, 3)
        with torch.no_grad():
            n_t, _ = _face_normals(target, faces, eps)  # (B, F, 3)
    else:  # both meshes in one pass (each sample is computed independently)
        n = _face_normals(torch.cat([pred, target]), faces, eps)[0]
        n_p, n_t = n[: pred.shape[0]], n[pred.shape[0] :]
    d2 = (n_p - n_t).square().sum(-1)  # (B, F)
    return (torch.sqrt(d2 + delta * delta) - delta).mean()


def normal_loss(pred: torch.Tensor, target: torch.Tensor, faces: object, delta: float = DEFAULT_DELTA,
                eps: float = DEFAULT_EPS) -> torch.Tensor:
    r"""Mean guarded distance between predicted and target unit face normals (≈ mean angle in radians).

    Parameters
    ----------
    pred : (B, N_v, 3) or (N_v, 3) float tensor
        Predicted vertex positions.
    target : (B, N_v, 3) or (N_v, 3) float tensor
        Ground-truth vertex positions, same shape as ``pred`` (no gradient flows into it).
    faces : (F, 3) int tensor or array, or EdgeTopology
        Shared closed manifold triangles.
    delta : float, optional
        Guard ``> 0``: the loss per face is :math:`\sqrt{\|\tilde n - n\|^2 + \delta^2} - \delta`.
    eps : float, optional
        Face-normal normalisation guard, see :func:`~imdnet.losses.edge_mean_curvature`.

    Returns
    -------
    loss : () tensor
        Mean over the batch and the faces; 0 exactly when ``pred`` equals ``target``.

    Raises
    ------
    TypeError
        If ``delta`` is not a real number, or on bad tensors (see :func:`~imdnet.losses.position_loss`).
    ImdnetError
        If ``delta`` is not finite and positive, or on bad shapes / faces.

    Examples
    --------
    >>> import icosphere, math, torch
    >>> from imdnet.losses import normal_loss
    >>> from imdnet.metrics import angular_error
    >>> V, F = icosphere.icosphere(2)
    >>> V = torch.tensor(V)
    >>> float(normal_loss(V, V, F))
    0.0
    >>> W = V + 0.01 * torch.sin(7.0 * V)  # a smooth bump field
    >>> loss, e_theta = float(normal_loss(W, V, F, delta=1e-9)), math.radians(angular_error(W, V, F))
    >>> abs(loss - e_theta) < 1e-3 * e_theta
    True
    """
    delta = _check_delta(delta)
    eps = _check_eps(eps)
    pred, target = _check_vertex_pair(pred, target)  # (B, N_v, 3)
    topo = _topology_for(pred, faces)
    return _normal_term(pred, target, topo.faces, eps, delta)
