"""IMD-Net losses (§III-C): :func:`position_loss` (Eq. 1), :func:`curvature_loss` (Eq. 2), :func:`total_loss`.

Each loss takes ``pred`` and ``target`` of shape ``(B, N_v, 3)`` or ``(N_v, 3)`` and returns a ``()`` tensor
(the batch mean). The curvature loss uses Hildebrandt–Polthier edge mean curvature vectors
(:func:`edge_mean_curvature`) over the cached edge/face adjacency of :func:`edge_topology`.
"""

from .curvature import EdgeTopology, curvature_loss, edge_mean_curvature, edge_topology
from .position import position_loss
from .total import LossTerms, total_loss

__all__ = [
    "EdgeTopology",
    "LossTerms",
    "curvature_loss",
    "edge_mean_curvature",
    "edge_topology",
    "position_loss",
    "total_loss",
]
