"""IMD-Net losses (§III-C): :func:`position_loss` (Eq. 1), :func:`curvature_loss` (Eq. 2), :func:`total_loss`.

Each loss takes ``pred`` and ``target`` of shape ``(B, N_v, 3)`` or ``(N_v, 3)`` and returns a ``()`` tensor
(the batch mean). The curvature loss uses Hildebrandt–Polthier edge mean curvature vectors
(:func:`edge_mean_curvature`) over the cached edge/face adjacency of :func:`edge_topology`.
:func:`normal_loss` (a surrogate of E_θ, not in the paper) is an optional extra term of :func:`total_loss`.
"""

from .curvature import EdgeTopology, curvature_loss, edge_mean_curvature, edge_topology
from .normal import normal_loss
from .position import position_loss
from .total import LossTerms, total_loss

__all__ = [
    "EdgeTopology",
    "LossTerms",
    "curvature_loss",
    "edge_mean_curvature",
    "edge_topology",
    "normal_loss",
    "position_loss",
    "total_loss",
]
