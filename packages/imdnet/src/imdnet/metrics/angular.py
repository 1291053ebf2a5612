r"""Mean angular face-normal error :math:`E_\Theta` (Eq. 3 of the IMD-Net paper)."""

from __future__ import annotations

import math

import numpy as np
import torch

from imdnet.errors import ImdnetError
from imdnet.losses.curvature import _validate_faces
from imdnet.losses.position import _check_vertex_pair

__all__ = ["angular_error"]


def _as_tensor_pair(pred: object, target: object) -> tuple[torch.Tensor, torch.Tensor, bool, bool]:
    """Both arguments as tensors; numpy arrays become float64 tensors. Returns ``(p, t, numpy_in, batched)``."""
    is_np = [isinstance(x, np.ndarray) for x in (pred, target)]
    if any(is_np) and not all(is_np):
        raise TypeError(f"pred and target must both be numpy arrays or both torch tensors, got "
                        f"{type(pred).__name__} and {type(target).__name__}")
    if all(is_np):
        for name, x in (("pred", pred), ("target", target)):
            if not (np.issubdtype(x.dtype, np.floating) or np.issubdtype(x.dtype, np.integer)) or x.dtype == np.bool_:
                raise TypeError(f"{name} must be a real numeric array, got dtype {x.dtype}")
        pred = torch.tensor(np.asarray(pred, dtype=np.float64))
        target = torch.tensor(np.asarray(target, dtype=np.float64))
    batched = isinstance(pred, torch.Tensor) and pred.ndim == 3
    p, t = _check_vertex_pair(pred, target)  # (B, N_v, 3)
    return p, t, all(is_np), batched


def _face_cross(V: torch.Tensor, faces: torch.Tensor) -> torch.Tensor:
    """(B, F, 3) edge cross products ``(v1 - v0) x (v2 - v0)`` (twice the area times the unit normal)."""
    a, b, c = (V.index_select(1, faces[:, j]) for j in range(3))
    return torch.linalg.cross(b - a, c - a, dim=-1)


def _normal_cosines(p: torch.Tensor, t: torch.Tensor, faces: torch.Tensor) -> torch.Tensor:
    """(B, F) cosines between face normals, ``c1.c2 / sqrt(|c1|^2 |c2|^2)``; 0 where a face has zero area.

    One division by a correctly rounded square root: identical faces give exactly 1 and flipped faces exactly
    -1 (``sqrt(fl(s*s)) == s``), so E_theta is exactly 0 / 180 there instead of arccos's rounding floor.
    """
    c1, c2 = _face_cross(p, faces), _face_cross(t, faces)
    den = torch.sqrt(c1.square().sum(-1) * c2.square().sum(-1))
    return torch.where(den > 0, (c1 * c2).sum(-1) / torch.where(den > 0, den, 1.0), 0.0)


def _finish(err: torch.Tensor, numpy_in: bool, batched: bool) -> object:
    """(B,) per-sample errors -> float / (B,) float64 array for numpy; (B,) / () tensor for torch."""
    if numpy_in:
        out = err.detach().cpu().numpy()
        return out if batched else float(out[0])
    return err if batched else err[0]


def angular_error(pred: object, target: object, faces: object) -> object:
    r"""Mean angle between predicted and target face normals, in degrees (:math:`E_\Theta`, Eq. 3).

    .. math:: E_\Theta = \frac{180^\circ}{N_f \pi} \sum_i \arccos(\tilde n_i \cdot n_i)

    The cosine is clamped to ``[-1, 1]`` before the arccos. It is computed in float64 whatever the input
    precision (except on MPS), so the arccos's resolution near 0° is about 1e-6° (0.02° in float32), and as
    ``c1·c2 / sqrt(|c1|^2 |c2|^2)`` from the unnormalised face cross products, so identical faces score exactly
    0° and flipped ones exactly 180°. A zero-area face (in either mesh) contributes 90°. Not meant for
    backpropagation (the arccos gradient is infinite where normals agree).

    Parameters
    ----------
    pred : (B, N_v, 3) or (N_v, 3) float tensor or array
        Predicted vertex positions.
    target : (B, N_v, 3) or (N_v, 3) float tensor or array
        Ground-truth vertex positions; same shape and the same kind (torch or numpy) as ``pred``.
    faces : (F, 3) int tensor or array
        Shared triangles (any mesh, closed or not).

    Returns
    -------
    error : float, (B,) float64 array, () tensor or (B,) tensor
        Per-sample mean over faces: numpy in → ``float`` for one mesh, ``(B,)`` float64 array for a batch;
        torch in → a ``()`` tensor for one mesh, ``(B,)`` for a batch (dtype of the inputs, at least float32).

    Raises
    ------
    TypeError
        If the inputs are of mixed kinds or non-numeric dtypes, or ``faces`` is not integer.
    ValueError
        On bad shapes, or if ``faces`` index a vertex that ``pred`` lacks.

    Examples
    --------
    Tilting a triangle by 30° about an axis in its plane tilts its normal by 30°:

    >>> import numpy as np
    >>> from imdnet.metrics import angular_error
    >>> V = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    >>> t = np.radians(30.0)
    >>> R = np.array([[1, 0, 0], [0, np.cos(t), -np.sin(t)], [0, np.sin(t), np.cos(t)]])
    >>> round(angular_error(V @ R.T, V, np.array([[0, 1, 2]])), 6)
    30.0
    """
    p, t, numpy_in, batched = _as_tensor_pair(pred, target)
    faces = _validate_faces(faces).to(p.device)
    if int(faces.max()) >= p.shape[1]:
        raise ImdnetError(f"faces index vertex {int(faces.max())} but pred has only {p.shape[1]} vertices")
    out_dtype = p.dtype
    if p.device.type != "mps":  # float64 so that float32 inputs do not get arccos's 0.02-degree floor
        p, t = p.double(), t.double()
    dot = _normal_cosines(p, t, faces)  # (B, F)
    err = torch.arccos(dot.clamp(-1.0, 1.0)).mean(dim=1) * (180.0 / math.pi)  # (B,)
    return _finish(err.to(out_dtype), numpy_in, batched)
