"""Shared helpers of the classical baselines: input checks, per-face quantities, face adjacency, vertex update.

Everything here is vectorised numpy / scipy.sparse; no Python loop runs over faces or vertices.
"""

from __future__ import annotations

import math
import numbers

import numba as nb
import numpy as np
from scipy import sparse

from imdnet.errors import ImdnetError

__all__ = [
    "validate_mesh",
    "check_positive",
    "check_iterations",
    "per_face_normals",
    "doublearea",
    "face_centroids",
    "face_adjacency",
    "vertex_adjacency",
    "mean_adjacent_distance",
    "vertex_update",
]


def validate_mesh(V: object, F: object) -> tuple[np.ndarray, np.ndarray]:
    """Check a triangle mesh and return a private float64 copy of ``V`` and C-contiguous int64 ``F``.

    Parameters
    ----------
    V : (n, 3) real array_like
        Vertex positions, all finite.
    F : (m, 3) integer array_like
        Triangles indexing ``0..n-1``.

    Returns
    -------
    V : (n, 3) float64 array
        A new C-contiguous array (never a view of the input, so callers may update it in place).
    F : (m, 3) int64 array
        C-contiguous (a copy only when a conversion is needed).

    Raises
    ------
    TypeError
        If ``V`` is not of a real numeric dtype or ``F`` not of an integer dtype (bool, complex, object fail).
    ImdnetError
        On a wrong shape, an empty mesh, non-finite coordinates or face indices outside ``0..n-1``.

    Examples
    --------
    >>> import numpy as np
    >>> V, F = validate_mesh([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, 2]])
    >>> V.dtype, F.dtype
    (dtype('float64'), dtype('int64'))
    >>> validate_mesh(V, np.zeros((120, 4), dtype=int))
    Traceback (most recent call last):
    ...
    imdnet.errors.ImdnetError: F must be (m, 3) int, got (120, 4)
    """
    V_in, F_in = np.asarray(V), np.asarray(F)
    if V_in.dtype.kind not in "fiu":
        raise TypeError(f"V must be (n, 3) float, got dtype {V_in.dtype}")
    if V_in.ndim != 2 or V_in.shape[1] != 3 or V_in.shape[0] == 0:
        raise ImdnetError(f"V must be (n, 3) float with n > 0, got {V_in.shape}")
    if F_in.dtype.kind not in "iu":
        raise TypeError(f"F must be (m, 3) int, got dtype {F_in.dtype}")
    if F_in.ndim != 2 or F_in.shape[1] != 3 or F_in.shape[0] == 0:
        raise ImdnetError(f"F must be (m, 3) int, got {F_in.shape}")
    V_out = np.array(V_in, dtype=np.float64, order="C", copy=True)
    if not np.all(np.isfinite(V_out)):
        raise ImdnetError(f"V must be finite, got {int(np.count_nonzero(~np.isfinite(V_out)))} non-finite coordinates")
    lo, hi = int(F_in.min()), int(F_in.max())
    if lo < 0 or hi >= V_out.shape[0]:
        raise ImdnetError(f"F must index vertices 0..{V_out.shape[0] - 1}, got indices {lo}..{hi}")
    return V_out, np.ascontiguousarray(F_in, dtype=np.int64)


def check_positive(value: object, name: str) -> float:
    """Return ``value`` as a float after checking that it is a finite real number ``> 0``.

    Raises
    ------
    TypeError
        If ``value`` is not a real number (``bool`` is rejected).
    ImdnetError
        If it is not finite or not positive.

    Examples
    --------
    >>> check_positive(0.35, "sigma_s")
    0.35
    >>> check_positive(0, "sigma_s")
    Traceback (most recent call last):
    ...
    imdnet.errors.ImdnetError: sigma_s must be finite and > 0, got 0
    """
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise TypeError(f"{name} must be a real number, got {type(value).__name__}")
    if not (math.isfinite(value) and value > 0):
        raise ImdnetError(f"{name} must be finite and > 0, got {value}")
    return float(value)


def check_iterations(value: object, name: str) -> int:
    """Return ``value`` as an int after checking that it is a non-negative integer.

    Raises
    ------
    TypeError
        If ``value`` is not an integer (``bool`` and ``float`` are rejected).
    ImdnetError
        If it is negative.

    Examples
    --------
    >>> check_iterations(10, "vertex_iters")
    10
    >>> check_iterations(-1, "vertex_iters")
    Traceback (most recent call last):
    ...
    imdnet.errors.ImdnetError: vertex_iters must be >= 0, got -1
    """
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise TypeError(f"{name} must be a non-negative int, got {type(value).__name__}")
    if value < 0:
        raise ImdnetError(f"{name} must be >= 0, got {value}")
    return int(value)


def _face_cross(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    """(m, 3) edge cross products ``(v1 - v0) x (v2 - v0)``: twice the area times the unit normal."""
    return np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])


def per_face_normals(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    """Unit face normals (right-hand rule on the corner order); zero rows for zero-area faces.

    Parameters
    ----------
    V : (n, 3) float64 array
    F : (m, 3) int64 array

    Returns
    -------
    N : (m, 3) float64 array

    Examples
    --------
    >>> import numpy as np
    >>> per_face_normals(np.eye(3), np.array([[0, 1, 2]])).round(4)
    array([[0.5774, 0.5774, 0.5774]])
    """
    c = _face_cross(V, F)  # (m, 3)
    norm = np.linalg.norm(c, axis=1, keepdims=True)  # (m, 1)
    return np.divide(c, norm, out=np.zeros_like(c), where=norm > 0)


def doublearea(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    """(m,) twice the triangle areas (libigl's ``doublearea``).

    Examples
    --------
    >>> import numpy as np
    >>> doublearea(np.eye(3), np.array([[0, 1, 2]])).round(6)
    array([1.732051])
    """
    return np.linalg.norm(_face_cross(V, F), axis=1)


def face_centroids(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    """(m, 3) triangle centroids, the mean of the three corners.

    Examples
    --------
    >>> import numpy as np
    >>> face_centroids(np.eye(3), np.array([[0, 1, 2]])).round(4)
    array([[0.3333, 0.3333, 0.3333]])
    """
    return (V[F[:, 0]] + V[F[:, 1]] + V[F[:, 2]]) / 3.0


def face_adjacency(F: np.ndarray, n_vertices: int, kind: str = "edge") -> sparse.csr_matrix:
    """Face-to-face adjacency as a symmetric sparse 0/1 matrix without diagonal.

    Parameters
    ----------
    F : (m, 3) int64 array
        Triangles (validated: indices in ``0..n_vertices-1``).
    n_vertices : int
        Number of vertices ``n``.
    kind : {"edge", "vertex"}
        ``"edge"``: faces sharing an edge (two vertices); ``"vertex"``: faces sharing at least one vertex (the
        vertex ring of a face, its edge neighbours included).

    Returns
    -------
    A : (m, m) scipy.sparse.csr_matrix of float64
        ``A[i, j] = 1`` iff faces ``i != j`` are adjacent; sorted column indices.

    Examples
    --------
    >>> import icosphere
    >>> V, F = icosphere.icosphere(1)
    >>> E, R = face_adjacency(F, len(V), "edge"), face_adjacency(F, len(V), "vertex")
    >>> int(E.sum(axis=1).max()), int(R.sum(axis=1).min()), int(R.sum(axis=1).max())
    (3, 11, 12)
    """
    if kind not in ("edge", "vertex"):
        raise ImdnetError(f"kind must be 'edge' or 'vertex', got {kind!r}")
    m = F.shape[0]
    M = sparse.csr_matrix((np.ones(3 * m), (np.repeat(np.arange(m), 3), F.ravel())), shape=(m, n_vertices))
    M.sum_duplicates()
    M.data[:] = 1.0  # a face with a repeated corner counts that vertex once
    S = (M @ M.T).tocoo()  # (m, m) number of shared vertices
    keep = S.row != S.col
    if kind == "edge":
        keep &= S.data >= 2
    A = sparse.csr_matrix((np.ones(int(keep.sum())), (S.row[keep], S.col[keep])), shape=(m, m))
    A.sort_indices()
    return A


def vertex_adjacency(F: np.ndarray, n_vertices: int) -> sparse.csr_matrix:
    """Vertex-to-vertex adjacency (the mesh edges) as a symmetric sparse 0/1 matrix without diagonal.

    Parameters
    ----------
    F : (m, 3) int64 array
    n_vertices : int

    Returns
    -------
    A : (n, n) scipy.sparse.csr_matrix of float64

    Examples
    --------
    >>> import icosphere
    >>> V, F = icosphere.icosphere(1)
    >>> int(vertex_adjacency(F, len(V)).sum()) // 2  # edges of a closed triangle mesh: 3 m / 2
    120
    """
    i = np.concatenate([F[:, 0], F[:, 1], F[:, 2], F[:, 1], F[:, 2], F[:, 0]])
    j = np.concatenate([F[:, 1], F[:, 2], F[:, 0], F[:, 0], F[:, 1], F[:, 2]])
    keep = i != j
    A = sparse.csr_matrix((np.ones(int(keep.sum())), (i[keep], j[keep])), shape=(n_vertices, n_vertices))
    A.sum_duplicates()
    A.data[:] = 1.0
    A.sort_indices()
    return A


def mean_adjacent_distance(C: np.ndarray, A: sparse.csr_matrix) -> float:
    """Mean distance ``|c_i - c_j|`` over the nonzero entries of ``A`` (e.g. centroids of edge-adjacent faces).

    Returns ``nan`` if ``A`` has no entry.

    Examples
    --------
    >>> import icosphere
    >>> V, F = icosphere.icosphere(2)
    >>> d = mean_adjacent_distance(face_centroids(V, F), face_adjacency(F, len(V), "edge"))
    >>> bool(0.1 < d < 0.2)
    True
    """
    rows, cols = A.nonzero()
    if rows.size == 0:
        return float("nan")
    return float(np.linalg.norm(C[rows] - C[cols], axis=1).mean())


def vertex_update(V: np.ndarray, F: np.ndarray, N: np.ndarray, iterations: int,
                  movable: np.ndarray | None = None, tol: float | None = None) -> np.ndarray:
    r"""Move the vertices to match target face normals (the iterative update of Sun et al. 2007).

    Each iteration sets, for every vertex :math:`x_i` with incident faces :math:`F(i)`,

    .. math:: x_i \leftarrow x_i + \frac{1}{|F(i)|} \sum_{f \in F(i)} n_f \, \big(n_f \cdot (c_f - x_i)\big)

    with :math:`c_f` the centroid of face ``f`` in the current mesh (Jacobi style: all vertices move at once).
    Vertices in no face stay where they are. X. Sun, P. L. Rosin, R. R. Martin, F. C. Langbein, "Fast and
    effective feature-preserving mesh denoising", IEEE TVCG 13(5), 2007 (Eq. 11 / 12).

    Parameters
    ----------
    V : (n, 3) float64 array
        Vertex positions (not modified).
    F : (m, 3) int64 array
    N : (m, 3) float64 array
        Target unit face normals (zero rows are allowed: such faces exert no pull).
    iterations : int
        Number of updates, ``>= 0``.
    movable : (n,) bool array, optional
        Only these vertices move (default: all).
    tol : float, optional
        Stop early, after the first iteration in which no vertex moved more than ``tol`` × the mean length of
        the faces' edges in ``V`` (``iterations`` is then the cap).

    Returns
    -------
    X : (n, 3) float64 array
        A new array.

    Examples
    --------
    A tent flattened onto the plane z = 0: the target normal is +z for both faces.

    >>> import numpy as np
    >>> V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0.3]])
    >>> F = np.array([[0, 1, 2], [1, 3, 2]])
    >>> X = vertex_update(V, F, np.tile([0.0, 0.0, 1.0], (2, 1)), 200)
    >>> bool(np.ptp(X[:, 2]) < 1e-6), bool(np.allclose(X[:, :2], V[:, :2]))
    (True, True)
    """
    X = np.array(V, dtype=np.float64, copy=True)
    if iterations == 0:
        return X
    n = len(X)
    F = np.ascontiguousarray(F, dtype=np.int64)
    N = np.ascontiguousarray(N, dtype=np.float64)
    deg = np.bincount(F.ravel(), minlength=n).astype(np.float64)  # (n,) faces per vertex, with multiplicity
    inv = np.divide(1.0, deg, out=np.zeros_like(deg), where=deg > 0)
    if movable is not None:
        inv[~np.asarray(movable, dtype=bool)] = 0.0
    limit = -1.0
    if tol is not None and len(F):
        corners = X[F]  # (m, 3, 3); every edge of a closed mesh is met twice: the mean over its unique edges
        limit = (tol * float(np.linalg.norm(corners[:, [1, 2, 0]] - corners, axis=2).mean())) ** 2
    elif tol is not None:
        limit = 0.0
    _vertex_iterations(X, F, N, inv, int(iterations), limit)
    return X


@nb.njit(cache=True)
def _vertex_iterations(X, F, N, inv, iterations, limit):
    """The iterations of :func:`vertex_update` in place on ``X``; ``inv`` is 1 / (faces per vertex), 0 for a
    vertex that stays; stops after an iteration whose largest squared step is ``<= limit`` (never if < 0)."""
    acc = np.empty_like(X)
    for _ in range(iterations):
        acc[:] = 0.0
        for f in range(len(F)):
            a, b, c = F[f, 0], F[f, 1], F[f, 2]
            n0, n1, n2 = N[f, 0], N[f, 1], N[f, 2]
            c0 = (X[a, 0] + X[b, 0] + X[c, 0]) / 3.0
            c1 = (X[a, 1] + X[b, 1] + X[c, 1]) / 3.0
            c2 = (X[a, 2] + X[b, 2] + X[c, 2]) / 3.0
            for v in (a, b, c):
                d = n0 * (c0 - X[v, 0]) + n1 * (c1 - X[v, 1]) + n2 * (c2 - X[v, 2])
                acc[v, 0] += n0 * d
                acc[v, 1] += n1 * d
                acc[v, 2] += n2 * d
        largest = 0.0
        for v in range(len(X)):
            s0, s1, s2 = acc[v, 0] * inv[v], acc[v, 1] * inv[v], acc[v, 2] * inv[v]
            X[v, 0] += s0
            X[v, 1] += s1
            X[v, 2] += s2
            largest = max(largest, s0 * s0 + s1 * s1 + s2 * s2)
        if largest <= limit:
            break
