r"""Mesh primitives shared by every package: the input checks of ``(V, F)`` arrays, per-face and per-vertex
quantities, edges, adjacency, the vertex update of Sun et al. and Taubin smoothing.

:func:`check_arrays` is the one check of a triangle mesh's arrays (:func:`check_points` and :func:`check_faces`
its halves, :func:`check_unit_vectors` for a spherical map): call it at a public boundary, before anything
reaches libigl, which crashes the process on an out-of-range index. The other functions take arrays that are
already checked (``V`` (n, 3) float64, ``F`` (m, 3) int64 with indices in ``0..n-1``) and never modify them.
Everything is vectorised numpy / scipy.sparse, the vertex update one numba kernel.
"""

from __future__ import annotations

import igl
import numba as nb
import numpy as np
from scipy import sparse

from .errors import MeshTopologyError, MeshTypeError, SphparamError

__all__ = [
    "check_arrays",
    "check_points",
    "check_faces",
    "check_unit_vectors",
    "face_cross",
    "per_face_normals",
    "doublearea",
    "face_centroids",
    "bbox_normalization",
    "normalize_rows",
    "per_vertex_normals",
    "internal_angles",
    "signed_volume",
    "unique_edges",
    "half_edges",
    "mean_edge_length",
    "face_adjacency",
    "vertex_adjacency",
    "mean_adjacent_distance",
    "neighbour_mean_operator",
    "vertex_update",
    "taubin_smoothing",
]

#: Largest deviation ``| |s| - 1 |`` that :func:`check_unit_vectors` accepts.
UNIT_TOL = 1e-6


def check_arrays(V, F, *, name_V: str = "V", name_F: str = "F", copy: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Check the arrays of a triangle mesh and return them as C-contiguous float64 / int64.

    The rules, in this order (the first failure is raised, its ``test`` attribute names it): ``V`` is
    ``(n, 3)`` with ``n > 0`` (``shape``), of a real dtype (``dtype``), finite (``finite``); ``F`` is ``(m, 3)``
    with ``m > 0`` (``shape``), of an integer dtype (``dtype``: a float ``F`` is refused even when its values
    are whole numbers), with every index in ``0..n-1`` (``index``). Nothing about the topology is checked
    (:func:`sphparam.check_mesh` does that).

    Parameters
    ----------
    V : (n, 3) real array_like
        Vertex positions.
    F : (m, 3) integer array_like
        Triangles.
    name_V, name_F : str
        The arguments' names in the error messages (e.g. ``"VA"`` and ``"FA"`` for a function of two meshes).
    copy : bool
        Return a new ``V`` even when the input already is C-contiguous float64 (for callers that update it in
        place or return it); otherwise the input itself is returned when no conversion is needed.

    Returns
    -------
    V : (n, 3) float64 array
        C-contiguous.
    F : (m, 3) int64 array
        C-contiguous (the input itself when no conversion is needed).

    Raises
    ------
    MeshTopologyError
        A ``ValueError`` (a :class:`~sphparam.SphparamError`) naming the argument, the rule (``test``) and, for
        ``finite`` and ``index``, the number of offending rows or indices (``count``).
    MeshTypeError
        If ``V`` is not of a real (float or integer) dtype or ``F`` not of an integer dtype; also a
        ``TypeError``.

    Examples
    --------
    >>> import numpy as np
    >>> V, F = check_arrays([[0, 0, 0], [1, 0, 0], [0, 1, 0]], np.array([[0, 1, 2]], dtype=np.int32))
    >>> V.dtype, F.dtype, V.flags.c_contiguous
    (dtype('float64'), dtype('int64'), True)
    >>> check_arrays(V, [[0, 1, 3]])
    Traceback (most recent call last):
    ...
    sphparam.errors.MeshTopologyError: [index] F must index vertices 0..2, got indices 0..3 (1 out of range)
    """
    V = check_points(V, name=name_V, copy=copy)
    return V, check_faces(F, len(V), name=name_F)


def check_points(X, *, name: str = "V", n: int | None = None, copy: bool = False) -> np.ndarray:
    """Check an array of 3-D points (vertex positions, a spherical map, ...) and return it as C-contiguous float64.

    The vertex half of :func:`check_arrays`, for inputs that come without faces.

    Parameters
    ----------
    X : (k, 3) real array_like
        Points, all finite.
    name : str
        The argument's name in the error messages.
    n : int, optional
        The number of rows ``X`` must have (default: any ``k > 0``).
    copy : bool
        Return a new array even when ``X`` already is C-contiguous float64.

    Returns
    -------
    X : (k, 3) float64 array
        C-contiguous.

    Raises
    ------
    MeshTopologyError
        ``test="shape"`` for a wrong shape or no row, ``test="finite"`` for NaN or inf (``count`` rows).
    MeshTypeError
        ``test="dtype"``: not of a real (float or integer) dtype (bool and complex are refused); also a
        ``TypeError``.

    Examples
    --------
    >>> check_points([[0, 0, 1]], name="S").dtype
    dtype('float64')
    >>> check_points([[0, 0, float("nan")]], name="S")
    Traceback (most recent call last):
    ...
    sphparam.errors.MeshTopologyError: [finite] S must be finite, got NaN or inf in 1 of 1 rows
    """
    X = np.asarray(X)
    if X.ndim != 2 or X.shape[1] != 3 or (len(X) != n if n is not None else len(X) == 0):
        want = f"({n}, 3)" if n is not None else "(n, 3) with n > 0"
        raise MeshTopologyError("shape", f"{name} must be {want}, got {X.shape}")
    if X.dtype.kind not in "fiu":
        raise MeshTypeError("dtype", f"{name} must be a real (float or int) array, got dtype {X.dtype}")
    X = np.array(X, dtype=np.float64, order="C") if copy else np.ascontiguousarray(X, dtype=np.float64)
    bad = int((~np.isfinite(X)).any(axis=1).sum())
    if bad:
        raise MeshTopologyError("finite", f"{name} must be finite, got NaN or inf in {bad} of {len(X)} rows",
                                count=bad)
    return X


def check_faces(F, n: int | None = None, *, name: str = "F") -> np.ndarray:
    """Check an array of triangles and return it as C-contiguous int64.

    The face half of :func:`check_arrays`, for callers that do not hold the vertices (then only negative
    indices are refused).

    Parameters
    ----------
    F : (m, 3) integer array_like
        Triangles.
    n : int, optional
        Number of vertices: every index must lie in ``0..n-1`` (default: only ``>= 0`` is checked).
    name : str
        The argument's name in the error messages.

    Returns
    -------
    F : (m, 3) int64 array
        C-contiguous (the input itself when no conversion is needed).

    Raises
    ------
    MeshTopologyError
        ``test="shape"`` for a wrong shape or no face, ``test="index"`` for an index out of range (``count``
        offending indices).
    MeshTypeError
        ``test="dtype"``: not of an integer dtype (float, even with whole values, and bool are refused); also a
        ``TypeError``.

    Examples
    --------
    >>> check_faces([[0, 1, 2]], 3)
    array([[0, 1, 2]])
    >>> check_faces([[0.0, 1.0, 2.0]], 3)
    Traceback (most recent call last):
    ...
    sphparam.errors.MeshTypeError: [dtype] F must be an integer array, got dtype float64
    """
    F = np.asarray(F)
    if F.ndim != 2 or F.shape[1] != 3 or len(F) == 0:
        raise MeshTopologyError("shape", f"{name} must be (m, 3) with m > 0, got {F.shape}")
    if F.dtype.kind not in "iu":
        raise MeshTypeError("dtype", f"{name} must be an integer array, got dtype {F.dtype}")
    _check_index_range(F, n, name)
    return np.ascontiguousarray(F, dtype=np.int64)


def _check_index_range(F: np.ndarray, n: int | None, name: str) -> None:
    """Raise the ``index`` error of :func:`check_faces` unless every entry of the non-empty ``F`` is in ``0..n-1``."""
    lo, hi = int(F.min()), int(F.max())
    if lo >= 0 and (n is None or hi < n):
        return
    if n is None:
        count = int((F < 0).sum())
        message = f"{name} must have non-negative vertex indices, got indices {lo}..{hi} ({count} negative)"
    else:
        count = int(((F < 0) | (F >= n)).sum())
        message = f"{name} must index vertices 0..{n - 1}, got indices {lo}..{hi} ({count} out of range)"
    raise MeshTopologyError("index", message, count=count)


def check_unit_vectors(S, *, name: str = "S", n: int | None = None) -> np.ndarray:
    """Check a spherical map (one unit vector per row, to ``UNIT_TOL``) and return it as C-contiguous float64.

    Parameters
    ----------
    S : (k, 3) real array_like
        Points on the unit sphere.
    name : str
        The argument's name in the error messages.
    n : int, optional
        The number of rows ``S`` must have (e.g. one per vertex of the mesh it maps).

    Returns
    -------
    S : (k, 3) float64 array
        C-contiguous, not renormalised.

    Raises
    ------
    SphparamError
        If a row's norm differs from 1 by more than ``UNIT_TOL``; the errors of :func:`check_points` otherwise.

    Examples
    --------
    >>> check_unit_vectors([[0.0, 0.0, 2.0]])
    Traceback (most recent call last):
    ...
    sphparam.errors.SphparamError: S must hold unit vectors (a spherical map), max | |s| - 1 | = 1
    """
    S = check_points(S, name=name, n=n)
    err = float(np.abs(np.linalg.norm(S, axis=1) - 1.0).max())
    if err > UNIT_TOL:
        raise SphparamError(f"{name} must hold unit vectors (a spherical map), max | |s| - 1 | = {err:.3g}")
    return S


def face_cross(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    """Edge cross products ``(v1 - v0) x (v2 - v0)`` of every triangle: twice the area times the unit normal.

    Parameters
    ----------
    V : (n, 3) float64 array
        Vertex positions.
    F : (m, 3) int64 array
        Triangles.

    Returns
    -------
    C : (m, 3) float64 array
        ``|C[f]|`` is :func:`doublearea`, ``C[f] / |C[f]|`` the :func:`per_face_normals` (right-hand rule).

    Examples
    --------
    >>> import numpy as np
    >>> face_cross(np.eye(3), np.array([[0, 1, 2]]))
    array([[1., 1., 1.]])
    """
    return np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])


def per_face_normals(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    """Unit face normals (right-hand rule on the corner order); zero rows for zero-area faces.

    Parameters
    ----------
    V : (n, 3) float64 array
        Vertex positions.
    F : (m, 3) int64 array
        Triangles.

    Returns
    -------
    N : (m, 3) float64 array
        Unit normals, counter-clockwise corners seen from the side ``N`` points to.

    Raises
    ------
    MeshTopologyError
        A ``ValueError``: if ``V`` or ``F`` is not of shape ``(·, 3)`` (``test="shape"``) or ``F`` indexes
        outside ``0..n-1`` (``test="index"``, the rule of :func:`check_faces`), checked here because libigl would
        crash the process or return nonsense. An empty ``F`` gives an empty result; nothing else is checked.

    Notes
    -----
    libigl's ``per_face_normals``: the same numbers as ``face_cross(V, F)`` divided by its norm, bit for bit.

    Examples
    --------
    >>> import numpy as np
    >>> per_face_normals(np.eye(3), np.array([[0, 1, 2]])).round(4)
    array([[0.5774, 0.5774, 0.5774]])
    """
    V = np.ascontiguousarray(V, dtype=np.float64)
    F = np.ascontiguousarray(F, dtype=np.int64)
    if V.ndim != 2 or V.shape[1] != 3 or F.ndim != 2 or F.shape[1] != 3:
        raise MeshTopologyError("shape", f"V must be (n, 3) and F (m, 3), got {V.shape} and {F.shape}")
    if len(F) == 0:
        return np.zeros((0, 3))
    _check_index_range(F, len(V), "F")
    return np.ascontiguousarray(igl.per_face_normals(V, F, np.zeros(3)))


def doublearea(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    """Twice the triangle areas (libigl's ``doublearea``).

    Parameters
    ----------
    V : (n, 3) float64 array
        Vertex positions.
    F : (m, 3) int64 array
        Triangles.

    Returns
    -------
    A2 : (m,) float64 array
        ``|(v1 - v0) x (v2 - v0)|``, >= 0.

    Examples
    --------
    >>> import numpy as np
    >>> doublearea(np.eye(3), np.array([[0, 1, 2]])).round(6)
    array([1.732051])
    """
    return np.linalg.norm(face_cross(V, F), axis=1)


def face_centroids(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    """Triangle centroids, the mean of the three corners.

    Parameters
    ----------
    V : (n, 3) float64 array
        Vertex positions.
    F : (m, 3) int64 array
        Triangles.

    Returns
    -------
    C : (m, 3) float64 array

    Examples
    --------
    >>> import numpy as np
    >>> face_centroids(np.eye(3), np.array([[0, 1, 2]])).round(4)
    array([[0.3333, 0.3333, 0.3333]])
    """
    return (V[F[:, 0]] + V[F[:, 1]] + V[F[:, 2]]) / 3.0


def bbox_normalization(V: np.ndarray) -> tuple[np.ndarray, float]:
    """The centre and the diagonal of the axis-aligned bounding box of ``V``: ``(V - centre) / scale`` has its
    bounding box centred at the origin and a bounding-box diagonal of 1 (how every stored and generated shape,
    and the denoising pipeline's input, is normalised; ``V_n * scale + centre`` undoes it).

    Parameters
    ----------
    V : (n, 3) float64 array
        Vertex positions (n > 0).

    Returns
    -------
    centre : (3,) float64 array
        ``(min + max) / 2`` per axis.
    scale : float
        The length of the diagonal, ``|max - min|`` (0 when every vertex is the same point: the caller's case).

    Examples
    --------
    >>> import numpy as np
    >>> V = np.array([[1.0, 2.0, 3.0], [4.0, 6.0, 3.0]])
    >>> centre, scale = bbox_normalization(V)
    >>> centre, float(scale)
    (array([2.5, 4. , 3. ]), 5.0)
    >>> (V - centre) / scale
    array([[-0.3, -0.4,  0. ],
           [ 0.3,  0.4,  0. ]])
    """
    lo, hi = V.min(axis=0), V.max(axis=0)
    return (lo + hi) / 2, np.linalg.norm(hi - lo)


def normalize_rows(X: np.ndarray, fallback: np.ndarray | None = None) -> np.ndarray:
    """The rows of ``X`` scaled to unit length; a row of norm zero (or NaN) becomes zero, or that row of ``fallback``.

    Parameters
    ----------
    X : (k, d) float64 array
        Vectors, one per row (not modified).
    fallback : (k, d) float64 array, optional
        The rows that replace those of ``X`` whose norm is not positive (default: zero rows).

    Returns
    -------
    U : (k, d) float64 array
        A new array.

    Examples
    --------
    >>> import numpy as np
    >>> normalize_rows(np.array([[3.0, 0.0, 4.0], [0.0, 0.0, 0.0]]))
    array([[0.6, 0. , 0.8],
           [0. , 0. , 0. ]])
    """
    norm = np.linalg.norm(X, axis=1, keepdims=True)  # (k, 1)
    U = np.divide(X, norm, out=np.zeros_like(X), where=norm > 0)
    return U if fallback is None else np.where(norm > 0, U, fallback)


def per_vertex_normals(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    """Area-weighted unit vertex normals: the normalised sum of :func:`face_cross` over the incident faces.

    Parameters
    ----------
    V : (n, 3) float64 array
        Vertex positions.
    F : (m, 3) int64 array
        Triangles, consistently oriented (else the sum is meaningless).

    Returns
    -------
    N : (n, 3) float64 array
        Unit normals; zero rows for vertices in no face of non-zero area (or whose face normals cancel).

    Examples
    --------
    >>> import icosphere
    >>> V, F = icosphere.icosphere(2)
    >>> bool(np.all(np.einsum("ij,ij->i", per_vertex_normals(V, F), V) > 0.99))  # radial on a sphere
    True
    """
    c = face_cross(V, F)  # (m, 3), |c| = 2 · area
    N = np.zeros_like(V)
    for j in range(3):
        np.add.at(N, F[:, j], c)
    return normalize_rows(N)


def internal_angles(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    """The corner angles of every triangle (libigl's ``internal_angles``), robust near 0 and 180 degrees.

    Parameters
    ----------
    V : (n, 3) float64 array
        Vertex positions.
    F : (m, 3) int64 array
        Triangles.

    Returns
    -------
    A : (m, 3) float64 array
        ``A[f, j]`` is the angle in radians at corner ``F[f, j]`` (``atan2(|u x w|, u · w)``); each row sums to
        pi, zero-length edges give 0.

    Examples
    --------
    >>> import numpy as np
    >>> np.degrees(internal_angles(np.eye(3), np.array([[0, 1, 2]]))).round(6).tolist()
    [[60.0, 60.0, 60.0]]
    """
    out = np.zeros((F.shape[0], 3))
    for j in range(3):
        u = V[F[:, (j + 1) % 3]] - V[F[:, j]]
        w = V[F[:, (j + 2) % 3]] - V[F[:, j]]
        out[:, j] = np.arctan2(np.linalg.norm(np.cross(u, w), axis=1), np.einsum("ij,ij->i", u, w))
    return out


def signed_volume(V: np.ndarray, F: np.ndarray) -> float:
    """The volume a closed triangle mesh encloses: positive when its faces point outwards, negative when inwards.

    The sum over the faces of the signed volumes of the tetrahedra they span with the mean vertex (any apex gives
    the same value for a closed mesh; the mean keeps the terms small).

    Parameters
    ----------
    V : (n, 3) float64 array
        Vertex positions.
    F : (m, 3) int64 array
        Triangles of a closed mesh (for an open one the value depends on the apex).

    Returns
    -------
    vol : float

    Examples
    --------
    >>> import icosphere, numpy as np
    >>> V, F = icosphere.icosphere(4)
    >>> round(signed_volume(V, F) / (4 * np.pi / 3), 3), signed_volume(V, F[:, ::-1]) < 0  # a unit ball
    (0.998, True)
    """
    c = V.mean(axis=0)
    A, B, C = V[F[:, 0]] - c, V[F[:, 1]] - c, V[F[:, 2]] - c
    return float(np.einsum("ij,ij->i", A, np.cross(B, C)).sum() / 6.0)


def unique_edges(F: np.ndarray) -> np.ndarray:
    """The undirected edges of the triangles, each once.

    Parameters
    ----------
    F : (m, 3) int64 array
        Triangles.

    Returns
    -------
    E : (k, 2) int64 array
        ``E[:, 0] < E[:, 1]`` (for non-degenerate faces), rows sorted lexicographically.

    Examples
    --------
    >>> import numpy as np
    >>> unique_edges(np.array([[0, 1, 2], [2, 1, 3]]))
    array([[0, 1],
           [0, 2],
           [1, 2],
           [1, 3],
           [2, 3]])
    """
    E = np.sort(np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]]), axis=1)  # (3m, 2) half-edges
    if len(E) == 0:
        return E.astype(np.int64)
    base = np.int64(E.max()) + 1  # one int64 key per edge, ordered as the rows: a 1-D unique (much faster)
    keys = np.unique(E[:, 0].astype(np.int64) * base + E[:, 1])
    return np.stack([keys // base, keys % base], axis=1)


def half_edges(F: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The ``3m`` half-edges of the triangles, ordered so that the two sides of every undirected edge are adjacent.

    Half-edge ``h = 3f + j`` runs from ``F[f, j]`` to ``F[f, (j + 1) % 3]``; its undirected key is
    ``min · n + max`` of its ends.

    Parameters
    ----------
    F : (m, 3) int64 array
        Triangles with indices in ``0..n-1``.
    n : int
        Number of vertices (the key's base).

    Returns
    -------
    start, end : (3m,) int64 arrays
        Ends of half-edge ``h``.
    order : (3m,) int64 array
        Half-edges sorted by key (stable: in a closed manifold mesh ``order[0::2]`` and ``order[1::2]`` are the two
        sides of each edge, the first-seen side first).
    keys : (3m,) int64 array
        The keys in that order (``key // n``, ``key % n`` are the edge's ends).

    Examples
    --------
    >>> import numpy as np
    >>> start, end, order, keys = half_edges(np.array([[0, 1, 2], [2, 1, 3]]), 4)
    >>> order.tolist(), keys.tolist()
    ([0, 2, 1, 3, 4, 5], [1, 2, 6, 6, 7, 11])
    """
    start = F.reshape(-1).astype(np.int64)
    end = F[:, [1, 2, 0]].reshape(-1).astype(np.int64)
    key = np.minimum(start, end) * np.int64(n) + np.maximum(start, end)
    order = np.argsort(key, kind="stable")
    return start, end, order, key[order]


def mean_edge_length(V: np.ndarray, F: np.ndarray) -> float:
    """Mean length over the :func:`unique_edges` of ``F`` (the noise scale ``l_e`` of the denoising papers).

    Parameters
    ----------
    V : (n, 3) float64 array
        Vertex positions.
    F : (m, 3) int64 array
        Triangles (at least one).

    Returns
    -------
    l_e : float

    Examples
    --------
    >>> import numpy as np
    >>> mean_edge_length(np.eye(3), np.array([[0, 1, 2]])).__round__(6)
    1.414214
    """
    E = unique_edges(F)
    return float(np.linalg.norm(V[E[:, 1]] - V[E[:, 0]], axis=1).mean())


def face_adjacency(F: np.ndarray, n_vertices: int, kind: str = "edge") -> sparse.csr_matrix:
    """Face-to-face adjacency as a symmetric sparse 0/1 matrix without diagonal.

    Parameters
    ----------
    F : (m, 3) int64 array
        Triangles (indices in ``0..n_vertices-1``).
    n_vertices : int
        Number of vertices ``n``.
    kind : {"edge", "vertex"}
        ``"edge"``: faces sharing an edge (two vertices); ``"vertex"``: faces sharing at least one vertex (the
        vertex ring of a face, its edge neighbours included).

    Returns
    -------
    A : (m, m) scipy.sparse.csr_matrix of float64
        ``A[i, j] = 1`` iff faces ``i != j`` are adjacent; sorted column indices.

    Raises
    ------
    ValueError
        If ``kind`` is neither ``"edge"`` nor ``"vertex"``.

    Examples
    --------
    >>> import icosphere
    >>> V, F = icosphere.icosphere(1)
    >>> E, R = face_adjacency(F, len(V), "edge"), face_adjacency(F, len(V), "vertex")
    >>> int(E.sum(axis=1).max()), int(R.sum(axis=1).min()), int(R.sum(axis=1).max())
    (3, 11, 12)
    """
    if kind not in ("edge", "vertex"):
        raise SphparamError(f"kind must be 'edge' or 'vertex', got {kind!r}")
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
        Triangles (indices in ``0..n_vertices-1``).
    n_vertices : int
        Number of vertices ``n``.

    Returns
    -------
    A : (n, n) scipy.sparse.csr_matrix of float64
        ``A[i, j] = 1`` iff ``i != j`` share an edge; sorted column indices.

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


def neighbour_mean_operator(F: np.ndarray, n_vertices: int) -> tuple[sparse.csr_matrix, np.ndarray]:
    """The uniform neighbour mean (umbrella operator): ``(U @ V)[i]`` is the mean of the edge neighbours of ``i``.

    Parameters
    ----------
    F : (m, 3) int64 array
        Triangles (indices in ``0..n_vertices-1``).
    n_vertices : int
        Number of vertices ``n``.

    Returns
    -------
    U : (n, n) scipy.sparse.csr_matrix of float64
        Row-stochastic on the rows of vertices with neighbours, zero rows for the others.
    has_neighbours : (n,) bool array
        Which vertices have at least one edge neighbour.

    Examples
    --------
    >>> import icosphere, numpy as np
    >>> V, F = icosphere.icosphere(1)
    >>> U, has = neighbour_mean_operator(F, len(V))
    >>> bool(np.allclose(U.sum(axis=1), 1)), bool(has.all())
    (True, True)
    """
    A = vertex_adjacency(F, n_vertices)
    deg = np.asarray(A.sum(axis=1)).ravel()  # (n,)
    inv = np.divide(1.0, deg, out=np.zeros_like(deg), where=deg > 0)
    return (sparse.diags(inv) @ A).tocsr(), deg > 0


def mean_adjacent_distance(C: np.ndarray, A: sparse.csr_matrix) -> float:
    """Mean distance ``|c_i - c_j|`` over the nonzero entries of ``A`` (e.g. centroids of edge-adjacent faces).

    Parameters
    ----------
    C : (k, 3) float64 array
        Points, one per row and column of ``A``.
    A : (k, k) scipy.sparse matrix
        Which pairs count (e.g. :func:`face_adjacency`).

    Returns
    -------
    d : float
        ``nan`` if ``A`` has no entry.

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
        Triangles.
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


def taubin_smoothing(V: np.ndarray, F: np.ndarray, lamb: float = 0.5, mu: float = -0.53,
                     iterations: int = 10) -> np.ndarray:
    r"""Taubin's λ|μ smoothing with the uniform neighbour mean (smooths without the shrinking of Laplacian steps).

    G. Taubin, "A signal processing approach to fair surface design", SIGGRAPH 1995. Each of the ``iterations``
    passes applies :math:`x \leftarrow x + \lambda (\bar x - x)` then :math:`x \leftarrow x + \mu (\bar x - x)`,
    :math:`\bar x_i` the mean of the edge neighbours of vertex ``i``, each neighbour once
    (:func:`neighbour_mean_operator`). Vertices without neighbours never move. The arguments are not checked
    (Taubin's condition is :math:`0 < \lambda < -\mu`); :func:`imdnet.baselines.taubin_smoothing` is the checked
    entry point.

    Parameters
    ----------
    V : (n, 3) float64 array
        Vertex positions (not modified).
    F : (m, 3) int64 array
        Triangles.
    lamb : float
        Shrinking step λ.
    mu : float
        Inflating step μ.
    iterations : int
        Number of λ|μ passes (2 × ``iterations`` steps).

    Returns
    -------
    X : (n, 3) float64 array
        A new array.

    Examples
    --------
    >>> import icosphere, numpy as np
    >>> V, F = icosphere.icosphere(2)
    >>> W = V + 0.01 * np.random.default_rng(0).standard_normal(V.shape)
    >>> roughness = lambda X: float(abs(np.linalg.norm(X, axis=1) - 1).max())
    >>> bool(roughness(taubin_smoothing(W, F)) < 0.6 * roughness(W))
    True
    """
    X = np.array(V, dtype=np.float64, copy=True)
    if iterations <= 0:
        return X
    U, has = neighbour_mean_operator(F, X.shape[0])
    mask = has[:, None]
    for _ in range(iterations):
        X = X + lamb * np.where(mask, U @ X - X, 0.0)
        X = X + mu * np.where(mask, U @ X - X, 0.0)
    return X
