"""`validate_mesh`: coerce, clean (duplicate / unreferenced vertices) and check a genus-0 mesh."""

from __future__ import annotations

import numpy as np

from .check import check_mesh
from .mesh import check_arrays, signed_volume

__all__ = ["validate_mesh"]


def validate_mesh(V, F, *, orient: bool = False, merge_tol: float = 0.0):
    """Return cleaned float64 / int64 C-contiguous copies of a mesh and a report of what changed.

    Steps: check and coerce the arrays (:func:`sphparam.mesh.check_arrays`); merge duplicate vertices
    (identical positions, or closer than ``merge_tol``); drop faces that the merge made
    degenerate (a repeated index); remove unreferenced vertices; with ``orient=True`` flip all
    faces if the mesh points inwards; finally :func:`sphparam.check_mesh` on the result.

    Parameters
    ----------
    V : (n, 3) real array
        Vertex positions.
    F : (m, 3) integer array
        Triangles.
    orient : bool, optional
        Flip every face when the signed volume is negative instead of raising.
    merge_tol : float, optional
        Vertices closer than this (after snapping to a grid of this size) are merged; 0 merges
        exactly equal positions only.

    Returns
    -------
    V : (k, 3) float64 array
        Cleaned vertex positions (C-contiguous copy).
    F : (l, 3) int64 array
        Faces re-indexed into the cleaned vertices (C-contiguous copy).
    report : dict
        ``merged_vertices`` (int), ``removed_unreferenced`` (int), ``removed_faces`` (int),
        ``flipped`` (bool), ``vertex_map`` ((n,) int64 array: old index → new index, -1 if removed)
        and ``face_map`` ((m,) int64 array: old face → new face, -1 if removed).

    Raises
    ------
    MeshTopologyError
        If the cleaned mesh still fails :func:`sphparam.check_mesh`.

    Examples
    --------
    >>> import numpy as np
    >>> V = np.array([[1, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1], [9, 9, 9]], float)
    >>> F = np.array([[0, 1, 2], [0, 3, 1], [0, 2, 3], [1, 3, 2]])
    >>> V2, F2, report = validate_mesh(V, F)
    >>> V2.shape, report["removed_unreferenced"]
    ((4, 3), 1)
    """
    V, F = check_arrays(V, F)
    n, m = V.shape[0], F.shape[0]
    key = np.round(V / merge_tol) if merge_tol > 0 else V
    _, first, inv = np.unique(key, axis=0, return_index=True, return_inverse=True)
    inv = inv.reshape(-1)
    merged = n - len(first)
    # representative = lowest original index of each group, keeps the original order
    rep = np.full(len(first), n, dtype=np.int64)
    np.minimum.at(rep, inv, np.arange(n))
    F = rep[inv][F]
    keep_face = (F[:, 0] != F[:, 1]) & (F[:, 1] != F[:, 2]) & (F[:, 2] != F[:, 0])
    face_map = np.full(m, -1, dtype=np.int64)
    face_map[keep_face] = np.arange(int(keep_face.sum()))
    F = F[keep_face]
    used = np.zeros(n, dtype=bool)
    used[F.reshape(-1)] = True
    new_index = np.full(n, -1, dtype=np.int64)
    new_index[used] = np.arange(int(used.sum()))
    vertex_map = new_index[rep[inv]]
    V = np.ascontiguousarray(V[used])
    F = np.ascontiguousarray(new_index[F], dtype=np.int64)
    flipped = False
    if orient and F.shape[0] > 0:
        if signed_volume(V, F) < 0:
            F = np.ascontiguousarray(F[:, [0, 2, 1]])
            flipped = True
    check_mesh(V, F)
    report = {
        "merged_vertices": int(merged),
        "removed_unreferenced": int(n - merged - V.shape[0]),
        "removed_faces": int(m - F.shape[0]),
        "flipped": flipped,
        "vertex_map": vertex_map,
        "face_map": face_map,
    }
    return V, F, report
