"""`fill_holes`: close the holes of an open genus-0 mesh, keeping every vertex it has.

Each boundary loop gets a patch: one triangle for a 3-edge loop; otherwise concentric rings of new vertices
(about one edge length apart, about one edge length between neighbours on a ring), zipped together and closed
by a fan around one centre vertex. Only the new vertices then move, to the positions that minimise the
thin-plate energy ``sum_i |(L x)_i|^2`` of the uniform graph Laplacian ``L`` of the filled mesh, so each patch
continues the surface around its rim smoothly whether the loop is planar or not. Nothing else moves: the
input's vertices come first, in their order, bit for bit; the new ones are appended.

A patch is a guess made from its rim alone. Missing faces and scanner drop-outs give patches far below
:data:`MAX_FILL_AREA` of the surface each; a larger opening (an open base, a missing side) is refused.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from ._sphere import face_areas
from .check import check_mesh
from .errors import MeshTopologyError, SphparamError
from .mesh import check_arrays, signed_volume

__all__ = ["MAX_FILL_AREA", "fill_holes"]

#: Largest patch, as a fraction of the input's surface area, that one hole may get. A few missing faces or a
#: scanner drop-out are well below 1 % (three faces of an 1280-face sphere: 0.08 % each); 5 % of a sphere is a
#: cap 26 degrees across, the size of a missing hand on a scanned figure: beyond that the rim alone does not
#: say what the surface was, and a fill that keeps the input's vertices is no longer the point.
MAX_FILL_AREA = 0.05


def fill_holes(V, F, *, max_fill_area: float = MAX_FILL_AREA):
    """Fill every hole of an open, edge-manifold, consistently wound mesh; the result must be genus 0.

    The input's vertices are kept: exact duplicates are merged into the first of them and unreferenced
    vertices dropped (``vertex_map`` says where each went); the others stay in their order with their
    coordinates unchanged, and the new vertices of the patches are appended after them. When the input has
    no duplicate or unreferenced vertex, ``V_out[:len(V)] == V`` exactly and ``F_out[:len(F)] == F`` (up to
    the one global flip that makes the faces point outwards).

    Parameters
    ----------
    V : (n, 3) real array
        Vertex positions.
    F : (m, 3) integer array
        Triangles: one connected, edge-manifold, consistently wound surface with holes.
    max_fill_area : float
        Refuse a hole whose patch would be more than this fraction of the input's surface area.

    Returns
    -------
    V : (k, 3) float64 array
        The input's vertices, then the new ones (``k >= n`` when nothing was merged or dropped).
    F : (l, 3) int64 array
        The input's faces (re-indexed by ``vertex_map``), then the patches'; counter-clockwise seen from
        outside, passes :func:`sphparam.check_mesh`.
    report : dict
        ``holes`` (list of int: boundary edges of each hole filled, largest first), ``new_vertices`` (int),
        ``new_faces`` (int), ``fill_area`` (float: the patches' area as a fraction of the input's),
        ``flipped`` (bool: every face turned to point outwards), ``merged_vertices`` and
        ``removed_unreferenced`` (int) and ``vertex_map`` ((n,) int64 array: input vertex → output vertex,
        -1 if dropped).

    Raises
    ------
    MeshTopologyError
        With test ``shape``, ``dtype``, ``finite`` or ``index`` for unusable arrays, and test ``holes`` when
        the mesh has no hole, is not an edge-manifold consistently wound surface with simple boundary loops,
        a hole is too large (``count``: its boundary edges), or the filled mesh is not a closed genus-0 mesh
        (one component, no handle).

    Examples
    --------
    >>> import numpy as np
    >>> from sphparam.testing import igl_icosphere
    >>> V, F = igl_icosphere(2)
    >>> W, G, report = fill_holes(V, F[3:])          # three faces missing
    >>> report["holes"], bool(np.array_equal(W[: len(V)], V))
    ([5], True)
    """
    if not 0.0 < max_fill_area <= 1.0:
        raise SphparamError(f"max_fill_area must be in (0, 1], got {max_fill_area!r}")
    V, F = check_arrays(V, F)
    V0, F0, vertex_map, merged, dropped = _weld(V, F)
    n = len(V0)
    loops = _boundary_loops(F0, n)
    if not loops:
        raise MeshTopologyError("holes", "the mesh has no hole to fill")
    area_in = float(face_areas(V0, F0).sum())
    if not area_in > 0.0:
        raise MeshTopologyError("holes", "the mesh has zero surface area")
    patches = []
    new_points = []
    next_id = n
    for loop in sorted(loops, key=len, reverse=True):
        faces, points = _patch(V0, loop, next_id)
        patches.append((loop, faces))
        new_points.append(points)
        next_id += len(points)
    W = np.concatenate([V0, *new_points]) if new_points else V0
    G = np.concatenate([F0, *[f for _, f in patches]])
    if next_id > n:
        W = _fair(W, G, n)
    holes = []
    fill_area = 0.0
    for loop, faces in patches:  # largest first: the first one too large is the one named
        a = float(face_areas(W, faces).sum()) / area_in
        if a > max_fill_area:
            raise MeshTopologyError(
                "holes", f"hole with {len(loop)} boundary edges is too large for mode='holes' (its fill would be "
                         f"{100 * a:.3g}% of the surface area, at most {100 * max_fill_area:.3g}%); use mode='voxel'",
                count=len(loop))
        holes.append(len(loop))
        fill_area += a
    flipped = False
    if signed_volume(W, G) < 0:
        G = np.ascontiguousarray(G[:, [0, 2, 1]])
        flipped = True
    W = np.ascontiguousarray(W, dtype=np.float64)
    G = np.ascontiguousarray(G, dtype=np.int64)
    try:
        check_mesh(W, G)
    except MeshTopologyError as e:
        raise MeshTopologyError("holes", f"the filled mesh is not a closed genus-0 mesh: {e}; use mode='voxel'",
                                count=e.count) from None
    report = {"holes": holes, "new_vertices": int(len(W) - n), "new_faces": int(len(G) - len(F0)),
              "fill_area": fill_area, "flipped": flipped, "merged_vertices": merged,
              "removed_unreferenced": dropped, "vertex_map": vertex_map}
    return W, G, report


def _weld(V: np.ndarray, F: np.ndarray):
    """Merge exactly coincident vertices into the first of them, drop unreferenced ones; keep the order."""
    n = len(V)
    _, inv = np.unique(V, axis=0, return_inverse=True)
    inv = inv.reshape(-1)
    rep = np.full(int(inv.max()) + 1, n, dtype=np.int64)
    np.minimum.at(rep, inv, np.arange(n))
    first = rep[inv]  # (n,) the lowest index at each vertex's position
    G = first[F]
    if ((G[:, 0] == G[:, 1]) | (G[:, 1] == G[:, 2]) | (G[:, 2] == G[:, 0])).any():
        raise MeshTopologyError("holes", "faces with a repeated vertex (after merging coincident vertices): "
                                         "not a clean surface with holes; use mode='voxel'")
    used = np.zeros(n, dtype=bool)
    used[G.reshape(-1)] = True
    new = np.full(n, -1, dtype=np.int64)
    new[used] = np.arange(int(used.sum()))
    vertex_map = new[first]
    merged = int(n - len(rep))
    dropped = int(n - merged - used.sum())
    return np.ascontiguousarray(V[used]), np.ascontiguousarray(new[G]), vertex_map, merged, dropped


def _boundary_loops(F: np.ndarray, n: int) -> list[np.ndarray]:
    """The boundary loops, each (k,) vertex ids in the direction of the faces' half-edges along it.

    Refuses (test ``holes``) a directed edge used twice (an edge in more than two faces, a duplicate face or an
    inconsistent winding) and a vertex on the boundary more than once (two holes touching, a bow-tie).
    """
    start = F.reshape(-1)
    end = F[:, [1, 2, 0]].reshape(-1)
    key = start * n + end
    sk = np.sort(key)
    dup = int((sk[1:] == sk[:-1]).sum())
    if dup:
        raise MeshTopologyError("holes", f"{dup} directed edges are used twice (an edge in more than two faces, a "
                                         "duplicate face or inconsistent winding); use mode='voxel'", count=dup)
    boundary = ~np.isin(end * n + start, sk, assume_unique=True)
    a, b = start[boundary], end[boundary]
    if len(a) == 0:
        return []
    if len(np.unique(a)) != len(a):
        bad = int(len(a) - len(np.unique(a)))
        raise MeshTopologyError("holes", f"{bad} vertices lie on the boundary more than once (holes touching at a "
                                         "vertex); use mode='voxel'", count=bad)
    nxt = dict(zip(a.tolist(), b.tolist()))
    loops = []
    seen = set()
    for s in a.tolist():
        if s in seen:
            continue
        loop = [s]
        seen.add(s)
        v = nxt[s]
        while v != s:
            loop.append(v)
            seen.add(v)
            v = nxt[v]
        loops.append(np.array(loop, dtype=np.int64))
    return loops


def _patch(V: np.ndarray, loop: np.ndarray, first_id: int) -> tuple[np.ndarray, np.ndarray]:
    """Faces closing ``loop`` (opposite to its direction) and the initial positions of its new vertices.

    Rings ``j = 1..m`` of new vertices at ``t = j / (m + 1)`` of the way from the loop to its centroid, each
    with about ``k (1 - t)`` vertices, zipped by their arc-length parameter, then a fan around the centroid.
    """
    k = len(loop)
    if k == 3:
        return np.array([[loop[0], loop[2], loop[1]]], dtype=np.int64), np.zeros((0, 3))
    P = V[loop]
    seg = np.linalg.norm(np.roll(P, -1, axis=0) - P, axis=1)
    total = float(seg.sum())
    s_loop = np.concatenate([[0.0], np.cumsum(seg)[:-1]]) / total if total > 0 else np.arange(k) / k
    centre = P.mean(axis=0)
    m = max(0, int(round(k / (2 * np.pi))) - 1)
    rings = [(loop, s_loop)]
    points = []
    next_id = first_id
    for j in range(1, m + 1):
        t = j / (m + 1)
        count = max(3, int(round(k * (1 - t))))
        s = np.arange(count) / count
        ids = np.arange(next_id, next_id + count, dtype=np.int64)
        next_id += count
        points.append((1 - t) * _along(P, s_loop, s) + t * centre)
        rings.append((ids, s))
    faces = []
    for (outer, so), (inner, si) in zip(rings[:-1], rings[1:]):
        faces.extend(_zip(outer, so, inner, si))
    last, _ = rings[-1]
    c = next_id
    points.append(centre[None, :])
    faces.extend([last[(i + 1) % len(last)], last[i], c] for i in range(len(last)))
    return np.array(faces, dtype=np.int64), np.concatenate(points)


def _along(P: np.ndarray, s_loop: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Points of the closed polyline ``P`` (vertex ``i`` at arc-length fraction ``s_loop[i]``) at fractions ``s``."""
    sl = np.concatenate([s_loop, [1.0]])
    Q = np.concatenate([P, P[:1]])
    i = np.clip(np.searchsorted(sl, s, side="right") - 1, 0, len(P) - 1)
    w = (s - sl[i]) / np.maximum(sl[i + 1] - sl[i], 1e-300)
    return (1 - w)[:, None] * Q[i] + w[:, None] * Q[i + 1]


def _zip(outer, so, inner, si) -> list[list[int]]:
    """Triangulate the strip between two closed rings in the same direction, by their parameters in [0, 1).

    The faces traverse ``outer`` against its direction (``outer[i + 1] -> outer[i]``) and ``inner`` along it,
    so the strip is wound as the ring inside it and opposite to the faces outside ``outer``.
    """
    a, b = len(outer), len(inner)
    so = np.concatenate([so, [1.0]])
    si = np.concatenate([si, [1.0]])
    faces = []
    i = j = 0
    while i < a or j < b:
        if j == b or (i < a and so[i + 1] <= si[j + 1]):
            faces.append([outer[(i + 1) % a], outer[i % a], inner[j % b]])
            i += 1
        else:
            faces.append([outer[i % a], inner[j % b], inner[(j + 1) % b]])
            j += 1
    return faces


def _fair(V: np.ndarray, F: np.ndarray, n_fixed: int) -> np.ndarray:
    """Move the vertices ``n_fixed..`` to minimise ``sum_i |(L V)_i|^2`` (uniform Laplacian), the others fixed.

    Should the system be singular (it is not for the rings of :func:`_patch`), the initial positions stay.
    """
    N = len(V)
    i = np.concatenate([F[:, 0], F[:, 1], F[:, 2], F[:, 1], F[:, 2], F[:, 0]])
    j = np.concatenate([F[:, 1], F[:, 2], F[:, 0], F[:, 0], F[:, 1], F[:, 2]])
    A = sp.coo_matrix((np.ones(len(i)), (i, j)), shape=(N, N)).tocsr()
    A.data[:] = 1.0  # each neighbour once
    L = (sp.diags(1.0 / np.asarray(A.sum(axis=1)).reshape(-1)) @ A - sp.identity(N)).tocsc()
    Lf, Lx = L[:, n_fixed:], L[:, :n_fixed]
    rhs = -(Lf.T @ (Lx @ V[:n_fixed]))
    try:
        X = spla.splu((Lf.T @ Lf).tocsc()).solve(np.ascontiguousarray(rhs))
    except RuntimeError:  # pragma: no cover - "factor is exactly singular"
        return V
    if not np.isfinite(X).all():  # pragma: no cover
        return V
    out = V.copy()
    out[n_fixed:] = X
    return out
