"""Mean vertex distance error :math:`E_D` (Eq. 4 of the IMD-Net paper)."""

from __future__ import annotations

from .angular import _as_tensor_pair, _finish

__all__ = ["distance_error"]


def distance_error(pred: object, target: object) -> object:
    r"""Mean Euclidean distance between corresponding vertices (:math:`E_D`, Eq. 4).

    .. math:: E_D = \frac{1}{N_v} \sum_i \|\tilde v_i - v_i\|_2

    Parameters
    ----------
    pred : (B, N_v, 3) or (N_v, 3) float tensor or array
        Predicted vertex positions.
    target : (B, N_v, 3) or (N_v, 3) float tensor or array
        Ground-truth vertex positions; same shape and the same kind (torch or numpy) as ``pred``.

    Returns
    -------
    error : float, (B,) float64 array, () tensor or (B,) tensor
        Per-sample mean over vertices: numpy in → ``float`` for one mesh, ``(B,)`` float64 array for a batch;
        torch in → a ``()`` tensor for one mesh, ``(B,)`` for a batch (dtype of the inputs, at least float32).
        In the units of the inputs (the paper reports it for meshes normalised to the unit bounding box).

    Raises
    ------
    TypeError
        If the inputs are of mixed kinds or non-numeric dtypes.
    ValueError
        If the shapes differ or are not ``(B, N_v, 3)`` / ``(N_v, 3)``.

    Examples
    --------
    >>> import numpy as np
    >>> from imdnet.metrics import distance_error
    >>> V = np.random.default_rng(0).normal(size=(10, 3))
    >>> round(distance_error(V + [3.0, 0.0, 4.0], V), 12)
    5.0
    """
    p, t, numpy_in, batched = _as_tensor_pair(pred, target)
    err = (p - t).norm(dim=-1).mean(dim=1)  # (B,)
    return _finish(err, numpy_in, batched)
