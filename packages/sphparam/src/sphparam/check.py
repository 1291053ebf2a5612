"""`check_mesh`: raise unless the input is a closed, manifold, outward-oriented genus-0 triangle mesh."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from .errors import MeshTopologyError
from .mesh import check_arrays, doublearea, half_edges, signed_volume

__all__ = ["check_mesh"]

#: A face is degenerate when its area is below this fraction of the squared bounding-box diagonal.
DEGENERATE_AREA_TOL = 1e-14


def check_mesh(V, F) -> None:
    """Raise unless ``(V, F)`` is a single closed, manifold, consistently outward-oriented genus-0 mesh.

    The tests run in this order and the first failure is raised; the ``test`` attribute of the
    error names it: ``shape``, ``dtype``, ``finite``, ``index`` (the array rules of
    :func:`sphparam.mesh.check_arrays`), ``unreferenced``, ``degenerate`` (repeated index or
    area below ``1e-14 * bbox_diagonal**2``), ``duplicate_faces``, ``components``, ``boundary``,
    ``nonmanifold_edges``, ``nonmanifold_vertices``, ``winding``, ``genus`` (Euler
    characteristic ≠ 2) and ``orientation`` (negative signed volume; :func:`sphparam.validate_mesh`
    with ``orient=True`` flips it).

    Parameters
    ----------
    V : (n, 3) real array
        Vertex positions.
    F : (m, 3) integer array
        Triangles, counter-clockwise seen from outside.

    Raises
    ------
    MeshTopologyError
        Naming the first failed test, with the number of offending elements (or the genus) in
        ``count``. Dtype problems raise :class:`sphparam.errors.MeshTypeError`, which is both a
        ``MeshTopologyError`` and a ``TypeError``.

    Examples
    --------
    >>> import numpy as np
    >>> V = np.array([[1, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1]], float)
    >>> F = np.array([[0, 1, 2], [0, 3, 1], [0, 2, 3], [1, 3, 2]])
    >>> check_mesh(V, F)
    >>> check_mesh(V, F[:, ::-1])
    Traceback (most recent call last):
    ...
    sphparam.errors.MeshTopologyError: [orientation] faces point inwards (signed volume -2.67); \
pass orient=True to validate_mesh to flip them
    """
    V, F = check_arrays(V, F)
    _check_faces(V, F)


def _check_faces(V: np.ndarray, F: np.ndarray) -> None:
    n, m = V.shape[0], F.shape[0]
    used = np.zeros(n, dtype=bool)
    used[F.reshape(-1)] = True
    unref = int(n - used.sum())
    if unref:
        raise MeshTopologyError(
            "unreferenced", f"{unref} vertices are not used by any face (validate_mesh removes them)", count=unref
        )

    repeated = (F[:, 0] == F[:, 1]) | (F[:, 1] == F[:, 2]) | (F[:, 2] == F[:, 0])
    area = 0.5 * doublearea(V, F)
    bbd2 = float(((V.max(axis=0) - V.min(axis=0)) ** 2).sum())
    degenerate = repeated | (area <= DEGENERATE_AREA_TOL * bbd2)
    count = int(degenerate.sum())
    if count:
        raise MeshTopologyError(
            "degenerate", f"{count} faces are degenerate (repeated vertex or zero area)", count=count
        )

    sortedF = np.sort(F, axis=1)
    _, inv, fcounts = np.unique(sortedF, axis=0, return_inverse=True, return_counts=True)
    dup = int((fcounts[inv.reshape(-1)] > 1).sum())
    if dup:
        raise MeshTopologyError("duplicate_faces", f"{dup} faces share their vertex set with another face", count=dup)

    start, _, order, ks = half_edges(F, n)  # half-edge 3f+j goes F[f, j] -> F[f, j+1]
    uniq, counts = np.unique(ks, return_counts=True)
    a, b = uniq // n, uniq % n
    adj = sp.coo_matrix((np.ones(len(a)), (a, b)), shape=(n, n))
    ncomp, _ = connected_components(adj, directed=False)
    if ncomp != 1:
        raise MeshTopologyError("components", f"mesh has {ncomp} connected components, expected 1", count=ncomp)

    nb = int((counts == 1).sum())
    if nb:
        raise MeshTopologyError("boundary", f"mesh is open: {nb} boundary edges", count=nb)
    nn = int((counts > 2).sum())
    if nn:
        raise MeshTopologyError("nonmanifold_edges", f"{nn} edges are shared by more than two faces", count=nn)

    # every undirected edge now has exactly two half-edges, adjacent in the sorted order
    h1, h2 = order[0::2], order[1::2]
    s1, s2 = start[h1], start[h2]
    f1, j1, f2, j2 = h1 // 3, h1 % 3, h2 // 3, h2 % 3
    nxt1 = 3 * f1 + (j1 + 1) % 3
    nxt2 = 3 * f2 + (j2 + 1) % 3
    same = s2 == s1  # the two faces traverse the edge in the same direction
    corner_s1, corner_t1 = h1, nxt1
    corner_s2 = np.where(same, h2, nxt2)
    corner_t2 = np.where(same, nxt2, h2)
    rows = np.concatenate([corner_s1, corner_t1])
    cols = np.concatenate([corner_s2, corner_t2])
    fan = sp.coo_matrix((np.ones(len(rows)), (rows, cols)), shape=(3 * m, 3 * m))
    _, label = connected_components(fan, directed=False)
    pairs = np.unique(np.stack([F.reshape(-1), label], axis=1), axis=0)
    fans = np.bincount(pairs[:, 0], minlength=n)
    nv = int((fans > 1).sum())
    if nv:
        raise MeshTopologyError(
            "nonmanifold_vertices", f"{nv} vertices join several fans of faces (bow-tie)", count=nv
        )

    bad = int(same.sum())
    if bad:
        raise MeshTopologyError("winding", f"inconsistent winding across {bad} edges", count=bad)

    chi = n - len(uniq) + m
    if chi != 2:
        genus = (2 - chi) // 2
        raise MeshTopologyError(
            "genus", f"Euler characteristic {chi} != 2: the mesh has genus {genus}, expected 0", count=genus
        )

    vol = signed_volume(V, F)
    if vol <= 0:
        raise MeshTopologyError(
            "orientation",
            f"faces point inwards (signed volume {vol:.3g}); pass orient=True to validate_mesh to flip them",
        )
