r"""IMD-Net evaluation metrics (§IV-B): :func:`angular_error` :math:`E_\Theta` (Eq. 3, degrees) and
:func:`distance_error` :math:`E_D` (Eq. 4).

Both take torch tensors or numpy arrays of shape ``(B, N_v, 3)`` or ``(N_v, 3)`` and return the per-sample
mean: a ``float`` / ``(B,)`` float64 array for numpy, a ``()`` / ``(B,)`` tensor for torch.
"""

from .angular import angular_error
from .distance import distance_error

__all__ = ["angular_error", "distance_error"]
