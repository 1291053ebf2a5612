"""Surface-sampled Hausdorff and mean distances between two meshes."""

from __future__ import annotations

import igl
import numpy as np

from .errors import SphparamError
from .mesh import check_arrays

__all__ = ["hausdorff"]


def _one_way(VA, FA, VB, FB, n_samples, seed) -> np.ndarray:
    """Distances from samples of surface A (random points + all vertices) to surface B."""
    if n_samples > 0:
        _, _, X = igl.random_points_on_mesh(int(n_samples), VA, FA, int(seed))
        P = np.ascontiguousarray(np.concatenate([np.asarray(X), VA]))
    else:
        P = VA
    d2, _, _ = igl.point_mesh_squared_distance(P, VB, FB)
    return np.sqrt(np.maximum(np.asarray(d2), 0.0))


def hausdorff(VA, FA, VB, FB, n_samples: int = 200_000, seed: int = 0) -> dict:
    """Symmetric surface distance between meshes A and B, normalised by A's bounding-box diagonal.

    Both surfaces are sampled (``n_samples`` uniform random points by area, plus every vertex) and each
    sample's exact distance to the other *surface* (not its vertices) is taken; ``igl.hausdorff`` is not used
    because it only measures vertices.

    Parameters
    ----------
    VA, VB : (n, 3) float64 arrays
        Vertex positions.
    FA, FB : (m, 3) int64 arrays
        Triangles.
    n_samples : int
        Random samples per surface.
    seed : int
        Seed of the sampler (B is sampled with ``seed + 1``).

    Returns
    -------
    d : dict
        ``hausdorff`` (max over both directions), ``mean`` and ``rms`` (over the samples of both directions),
        ``a_to_b`` and ``b_to_a`` (one-sided maxima), ``bbox_diagonal`` (of A, the normaliser).

    Examples
    --------
    >>> import numpy as np, icosphere
    >>> V, F = icosphere.icosphere(3)
    >>> d = hausdorff(V, F, 1.01 * V, F, n_samples=1000)
    >>> bool(0.0028 < d["hausdorff"] < 0.0030)   # 0.01 / the bbox diagonal 2·sqrt(3)
    True
    """
    VA, FA = check_arrays(VA, FA, name_V="VA", name_F="FA")
    VB, FB = check_arrays(VB, FB, name_V="VB", name_F="FB")
    diag = float(np.linalg.norm(VA.max(axis=0) - VA.min(axis=0)))
    if diag == 0.0:
        raise SphparamError("mesh A has a zero bounding box")
    dab = _one_way(VA, FA, VB, FB, n_samples, seed)
    dba = _one_way(VB, FB, VA, FA, n_samples, seed + 1)
    both = np.concatenate([dab, dba])
    return {
        "hausdorff": float(both.max()) / diag,
        "mean": float(both.mean()) / diag,
        "rms": float(np.sqrt(np.mean(both**2))) / diag,
        "a_to_b": float(dab.max()) / diag,
        "b_to_a": float(dba.max()) / diag,
        "bbox_diagonal": diag,
    }
