"""`isotropic_remesh`: feature-preserving isotropic remeshing (split, collapse, flip, relax, project).

The classic incremental scheme of Botsch & Kobbelt (2004), written from the paper's description:
repeat ``iterations`` times

1. split every edge longer than ``4/3 L``,
2. collapse every edge shorter than ``4/5 L`` (link condition, no normal flips, no new long edges),
3. flip edges that bring the four vertices closer to their target valence (6 inside, 4 on a crease),
4. move every vertex towards the centroid of its neighbours in its tangent plane, then project it back
   onto the *input* surface.

Sharp features are edges whose dihedral angle exceeds ``feature_angle``. They are never flipped;
vertices on a crease only move along the crease and are projected onto the input's crease segments;
crease corners (vertices with one, or three and more, feature edges, or where a crease turns sharply)
never move and are never collapsed (except onto a corner closer than a few percent of ``L``). Crease
chains shorter than ``2 L`` are dropped as sliver noise of boolean output. A final pass of
Delaunay-style flips in flat and smooth regions raises the minimum angle, and a last clean-up collapses
edges shorter than ``L / 2`` that projection onto nearby creases may have created and flips away the
zero-area caps whose apex lies on a crease edge (the surface unchanged: the apex splits the crease).

What it does not guarantee: a minimum angle. Features narrower than about ``L`` (two creases closer
than one triangle) leave slivers; :func:`imdnet.shapes.cad_shape` measures the result and rejects such
parts. Self-intersections are not checked.

Every local operation keeps a closed manifold closed and manifold and keeps its genus (collapses obey
the link condition), so a genus-0 input gives a genus-0 output.
"""

from __future__ import annotations

import math

import numpy as np

from imdnet.errors import ImdnetError
from sphparam.mesh import check_arrays, face_cross, per_face_normals, per_vertex_normals, unique_edges

__all__ = ["isotropic_remesh", "feature_edges"]

#: The final clean-up flips a cap away when twice its area is below this fraction of ``L²``.
CAP_TOL = 1e-8


def _check_closed(V, F) -> tuple[np.ndarray, np.ndarray]:
    """The arrays checked by :func:`sphparam.mesh.check_arrays`, then at least the four faces of a closed surface."""
    V, F = check_arrays(V, F)
    if len(F) < 4:
        raise ImdnetError(f"F must be a closed edge-manifold mesh, which has at least 4 faces, got {len(F)}")
    return V, F


def _edge_faces(F: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The :func:`sphparam.mesh.unique_edges` of a closed, consistently oriented edge-manifold mesh (the same rows in
    the same order) and, for each, its two faces (k, 2); raise if ``F`` is not such a mesh."""
    he = np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]])
    face = np.tile(np.arange(len(F)), 3)
    key = np.sort(he, axis=1)
    order = np.lexsort((key[:, 1], key[:, 0]))
    key, face, he = key[order], face[order], he[order]
    paired = len(key) % 2 == 0 and (key[0::2] == key[1::2]).all() and (key[1:-1:2] != key[2::2]).any(axis=1).all()
    if not paired:
        raise ImdnetError("F must be a closed edge-manifold mesh (every edge in exactly two faces)")
    if (he[0::2] == he[1::2]).all(axis=1).any():
        raise ImdnetError("F must be consistently oriented (an edge is used twice in the same direction)")
    return key[0::2].copy(), np.stack([face[0::2], face[1::2]], axis=1)


def feature_edges(V, F, feature_angle: float = 30.0) -> np.ndarray:
    """Edges whose dihedral angle (angle between the two face normals) exceeds ``feature_angle``.

    Parameters
    ----------
    V : (n, 3) float64 array
        Vertex positions of a closed edge-manifold mesh.
    F : (m, 3) int64 array
        Triangles.
    feature_angle : float
        Threshold in degrees, in (0, 180).

    Returns
    -------
    E : (k, 2) int64 array
        Feature edges, each row sorted.

    Examples
    --------
    >>> import numpy as np
    >>> V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], float)
    >>> F = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
    >>> len(feature_edges(V, F))  # every edge of a tetrahedron is sharp
    6
    """
    V, F = _check_closed(V, F)
    if not 0.0 < feature_angle < 180.0:
        raise ImdnetError(f"feature_angle must be in (0, 180) degrees, got {feature_angle}")
    E, EF = _edge_faces(F)
    N = per_face_normals(V, F)
    cos = np.einsum("ij,ij->i", N[EF[:, 0]], N[EF[:, 1]])
    return E[cos < np.cos(np.radians(feature_angle))]


def _sub(p, q):
    return (p[0] - q[0], p[1] - q[1], p[2] - q[2])


def _cross(u, v):
    return (u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0])


def _dot(u, v):
    return u[0] * v[0] + u[1] * v[1] + u[2] * v[2]


def _norm(u):
    return math.sqrt(u[0] * u[0] + u[1] * u[1] + u[2] * u[2])


def _tri_normal(p, q, r):
    return _cross(_sub(q, p), _sub(r, p))


class _Work:
    """Mutable triangle mesh for local operations: faces as lists, vertex -> face sets, feature edges."""

    def __init__(self, V: np.ndarray, F: np.ndarray, rank: np.ndarray, feat: set):
        self.P = [tuple(p) for p in V.tolist()]
        self.F = [list(map(int, f)) for f in F]
        self.vf = [set() for _ in range(len(V))]
        for i, f in enumerate(self.F):
            for v in f:
                self.vf[v].add(i)
        self.rank = [int(r) for r in rank]
        self.feat = set(feat)
        self.alive = [True] * len(V)

    # -- queries ---------------------------------------------------------------------------------
    def edge_faces(self, a: int, b: int) -> list[int]:
        return [f for f in self.vf[a] if b in self.F[f]]

    def nbrs(self, v: int) -> set:
        s = set()
        for f in self.vf[v]:
            s.update(self.F[f])
        s.discard(v)
        return s

    def normal(self, tri):
        P = self.P
        return _tri_normal(P[tri[0]], P[tri[1]], P[tri[2]])

    # -- operations ------------------------------------------------------------------------------
    def split(self, a: int, b: int) -> int:
        fs = self.edge_faces(a, b)
        m = len(self.P)
        pa, pb = self.P[a], self.P[b]
        self.P.append((0.5 * (pa[0] + pb[0]), 0.5 * (pa[1] + pb[1]), 0.5 * (pa[2] + pb[2])))
        e = (min(a, b), max(a, b))
        isfeat = e in self.feat
        self.rank.append(1 if isfeat else 0)
        self.alive.append(True)
        self.vf.append(set())
        for f in fs:
            tri = self.F[f]
            k = next(i for i in range(3) if tri[i] not in (a, b))
            u, v, c = tri[(k + 1) % 3], tri[(k + 2) % 3], tri[k]
            g = len(self.F)
            self.F[f] = [u, m, c]
            self.F.append([m, v, c])
            self.vf[v].discard(f)
            self.vf[v].add(g)
            self.vf[c].add(g)
            self.vf[m].update((f, g))
        if isfeat:
            self.feat.discard(e)
            self.feat.add((min(a, m), max(a, m)))
            self.feat.add((min(b, m), max(b, m)))
        return m

    def try_collapse(self, a: int, b: int, hi: float, min_dot: float, midpoint: bool = True) -> bool:
        """Collapse b into a (a keeps its identity) if it is safe; return whether it happened.

        Two regular vertices meet at their midpoint when ``midpoint``; otherwise b moves onto a.
        """
        ra, rb = self.rank[a], self.rank[b]
        e = (min(a, b), max(a, b))
        if rb == 2:  # corners only merge with a very close corner (CSG slivers)
            dab = _norm(_sub(self.P[a], self.P[b]))
            if not (ra == 2 and (dab < 0.05 * hi or (e in self.feat and dab < 0.1 * hi))):
                return False
        if rb == 1 and (e not in self.feat or ra < 1):
            return False
        fs = self.edge_faces(a, b)
        if len(fs) != 2:
            return False
        na, nb = self.nbrs(a), self.nbrs(b)
        if len(na & nb) != 2:  # link condition
            return False
        pa, pb = self.P[a], self.P[b]
        if ra == 0 and rb == 0 and midpoint:
            pos = (0.5 * (pa[0] + pb[0]), 0.5 * (pa[1] + pb[1]), 0.5 * (pa[2] + pb[2]))
        else:
            pos = pa
        hi2 = hi * hi
        for x in (na | nb) - {a, b}:
            d = _sub(self.P[x], pos)
            if _dot(d, d) > hi2:
                return False
        fset = set(fs)
        moved = list((self.vf[b] | (self.vf[a] if pos is not pa else set())) - fset)
        for f in moved:
            tri = self.F[f]
            n0 = self.normal(tri)
            pts = [pos if v in (a, b) else self.P[v] for v in tri]
            n1 = _tri_normal(*pts)
            l0, l1 = _norm(n0), _norm(n1)
            if l1 <= 1e-12 * hi * hi or _dot(n0, n1) <= min_dot * l0 * l1:
                return False
        # a feature vertex keeps at most two feature edges (no merging of creases)
        if rb == 1 and ra == 1:
            fb = [x for x in nb if (min(b, x), max(b, x)) in self.feat and x != a]
            if any((min(a, x), max(a, x)) in self.feat for x in fb):
                return False
        # do it
        for f in fs:
            for v in self.F[f]:
                self.vf[v].discard(f)
            self.F[f] = None
        for f in list(self.vf[b]):
            self.F[f] = [a if v == b else v for v in self.F[f]]
            self.vf[a].add(f)
        self.vf[b] = set()
        self.alive[b] = False
        self.P[a] = pos
        for x in nb:
            eb = (min(b, x), max(b, x))
            if eb in self.feat:
                self.feat.discard(eb)
                if x != a:
                    self.feat.add((min(a, x), max(a, x)))
        return True

    def try_flip(self, a: int, b: int, mode: str, min_dot: float) -> bool:
        if (min(a, b), max(a, b)) in self.feat:
            return False
        fs = self.edge_faces(a, b)
        if len(fs) != 2:
            return False
        f1, f2 = fs
        t1 = self.F[f1]
        i = t1.index(a)
        if t1[(i + 1) % 3] != b:
            f1, f2 = f2, f1
            t1 = self.F[f1]
            i = t1.index(a)
        c = t1[(i + 2) % 3]
        t2 = self.F[f2]
        d = next(v for v in t2 if v not in (a, b))
        if c == d or any(d in self.F[f] for f in self.vf[c]):
            return False
        if len(self.vf[a]) <= 3 or len(self.vf[b]) <= 3:
            return False
        P = self.P
        if mode == "valence":
            tgt = {v: (6 if self.rank[v] == 0 else 4) for v in (a, b, c, d)}
            w = {v: (0.0 if self.rank[v] == 2 else 1.0) for v in (a, b, c, d)}
            val = {v: len(self.vf[v]) for v in (a, b, c, d)}
            before = sum(w[v] * abs(val[v] - tgt[v]) for v in (a, b, c, d))
            val[a] -= 1
            val[b] -= 1
            val[c] += 1
            val[d] += 1
            after = sum(w[v] * abs(val[v] - tgt[v]) for v in (a, b, c, d))
            if after >= before:
                return False
        else:  # delaunay: flip when the angles opposite to (a, b) sum to more than pi
            def ang(o, p, q):
                u, v = _sub(P[p], P[o]), _sub(P[q], P[o])
                return math.atan2(_norm(_cross(u, v)), _dot(u, v))

            if ang(c, a, b) + ang(d, b, a) <= math.pi + 1e-9:
                return False
        n1, n2 = self.normal(t1), self.normal(self.F[f2])
        m1, m2 = _tri_normal(P[c], P[a], P[d]), _tri_normal(P[d], P[b], P[c])
        l1, l2 = _norm(m1), _norm(m2)
        k1, k2 = _norm(n1), _norm(n2)
        if min(l1, l2) <= 1e-12 * (k1 + k2) or min(k1, k2) <= 0:
            return False
        nsum = tuple(x / k1 + y / k2 for x, y in zip(n1, n2))
        ks = _norm(nsum)
        if ks <= 1e-300:
            return False
        ns = tuple(x / ks for x in nsum)
        if _dot(m1, ns) <= min_dot * l1 or _dot(m2, ns) <= min_dot * l2 or _dot(m1, m2) <= min_dot * l1 * l2:
            return False
        self._flip(f1, f2, a, b, c, d)
        return True

    def _flip(self, f1: int, f2: int, a: int, b: int, c: int, d: int) -> None:
        """Replace the faces ``f1 = (a, b, c)`` and ``f2 = (b, a, d)`` (any rotation) by ``(c, a, d)`` and
        ``(d, b, c)``: the edge ``(a, b)`` becomes ``(c, d)``."""
        self.F[f1] = [c, a, d]
        self.F[f2] = [d, b, c]
        self.vf[b].discard(f1)
        self.vf[a].discard(f2)
        self.vf[d].add(f1)
        self.vf[c].add(f2)

    def flatten_cap(self, f: int, tol: float) -> bool:
        """Remove the cap ``f`` (twice its area at most ``tol``, its apex inside its longest edge) by flipping
        that edge.

        With the apex ``c`` on the edge ``(a, b)`` and ``(b, a, d)`` the face across it, the two new triangles
        ``(c, a, d)`` and ``(b, c, d)`` cover that face exactly: the surface does not change. A crease along
        ``(a, b)`` goes on through ``c``. Returns whether the flip was done (not when ``(c, d)`` is an edge
        already)."""
        tri = self.F[f]
        P = self.P
        k = max(range(3), key=lambda i: _norm(_sub(P[tri[(i + 2) % 3]], P[tri[(i + 1) % 3]])))
        c, a, b = tri[k], tri[(k + 1) % 3], tri[(k + 2) % 3]  # the apex c, the edge (a, b) in this face's order
        if _norm(_cross(_sub(P[a], P[c]), _sub(P[b], P[c]))) > tol:
            return False
        ab = _sub(P[b], P[a])
        t = _dot(_sub(P[c], P[a]), ab) / max(_dot(ab, ab), 1e-300)
        others = [g for g in self.edge_faces(a, b) if g != f]
        if not 0.0 < t < 1.0 or len(others) != 1:
            return False
        g = others[0]
        d = next(v for v in self.F[g] if v not in (a, b))
        if d == c or d in self.nbrs(c):
            return False
        self._flip(f, g, a, b, c, d)
        e = (min(a, b), max(a, b))
        if e in self.feat:
            self.feat.discard(e)
            self.feat.update(((min(a, c), max(a, c)), (min(b, c), max(b, c))))
            self.rank[c] = max(self.rank[c], 1)
        return True

    def flip_candidates(self, mode: str) -> list:
        """Edges whose flip helps, judged on the current mesh in one vectorised sweep (rechecked one by one)."""
        F = np.array([f for f in self.F if f is not None], dtype=np.int64)
        E, EF = _edge_faces(F)
        c = F[EF[:, 0]].sum(axis=1) - E.sum(axis=1)
        d = F[EF[:, 1]].sum(axis=1) - E.sum(axis=1)
        if mode == "valence":
            rank = np.array(self.rank)
            val = np.bincount(F.reshape(-1), minlength=len(self.P)).astype(np.float64)
            tgt = np.where(rank == 0, 6.0, 4.0)
            w = (rank != 2).astype(np.float64)
            q = np.stack([E[:, 0], E[:, 1], c, d], axis=1)
            dv = np.array([-1.0, -1.0, 1.0, 1.0])
            before = (w[q] * np.abs(val[q] - tgt[q])).sum(axis=1)
            after = (w[q] * np.abs(val[q] + dv - tgt[q])).sum(axis=1)
            keep = after < before
        else:
            P = np.array(self.P, dtype=np.float64)

            def ang(o, p, q):
                u, v = P[p] - P[o], P[q] - P[o]
                return np.arctan2(np.linalg.norm(np.cross(u, v), axis=1), np.einsum("ij,ij->i", u, v))

            keep = ang(c, E[:, 0], E[:, 1]) + ang(d, E[:, 0], E[:, 1]) > np.pi + 1e-9
        return E[keep].tolist()

    def edges(self) -> np.ndarray:
        F = np.array([f for f in self.F if f is not None], dtype=np.int64)
        return unique_edges(F)

    def export(self):
        alive = np.array(self.alive)
        newid = np.cumsum(alive) - 1
        V = np.array(self.P, dtype=np.float64)[alive]
        F = newid[np.array([f for f in self.F if f is not None], dtype=np.int64)]
        rank = np.array(self.rank)[alive]
        feat = {(int(newid[a]), int(newid[b])) for a, b in self.feat}
        feat = {(min(a, b), max(a, b)) for a, b in feat}
        return V, F, rank, feat


def _prune_features(V: np.ndarray, E: np.ndarray, min_length: float) -> np.ndarray:
    """Drop connected chains of feature edges shorter than ``min_length`` (sliver noise of CSG output)."""
    if not len(E):
        return E
    import scipy.sparse as sp
    from scipy.sparse.csgraph import connected_components

    n = len(V)
    A = sp.coo_matrix((np.ones(len(E)), (E[:, 0], E[:, 1])), shape=(n, n))
    _, lab = connected_components(A, directed=False)
    comp = lab[E[:, 0]]
    length = np.bincount(comp, weights=np.linalg.norm(V[E[:, 0]] - V[E[:, 1]], axis=1), minlength=lab.max() + 1)
    return E[length[comp] >= min_length]


def _ranks(n: int, feat: np.ndarray, V: np.ndarray, corner_angle: float) -> np.ndarray:
    """0 regular, 1 on a crease, 2 crease corner (feature-edge count != 2, or a sharp turn)."""
    cnt = np.bincount(feat.reshape(-1), minlength=n) if len(feat) else np.zeros(n, dtype=np.int64)
    rank = np.where(cnt == 0, 0, np.where(cnt == 2, 1, 2))
    if len(feat):
        # turning angle at vertices with two feature edges
        nb = [[] for _ in range(n)]
        for a, b in feat:
            nb[a].append(b)
            nb[b].append(a)
        for v in np.flatnonzero(cnt == 2):
            p, q = nb[v]
            u, w = V[v] - V[p], V[q] - V[v]
            c = np.dot(u, w) / max(np.linalg.norm(u) * np.linalg.norm(w), 1e-300)
            if c < np.cos(np.radians(corner_angle)):
                rank[v] = 2
    return rank


def _relax(V, F, rank, feat, V0, F0, E0, lam=0.5, min_dot=0.5):
    """Tangential smoothing and projection onto the input; moves that flip a face are undone."""
    import igl

    n = len(V)
    E = unique_edges(F)
    A = np.zeros((n, 3))
    deg = np.zeros(n)
    np.add.at(A, E[:, 0], V[E[:, 1]])
    np.add.at(A, E[:, 1], V[E[:, 0]])
    np.add.at(deg, E[:, 0], 1)
    np.add.at(deg, E[:, 1], 1)
    centroid = A / deg[:, None]
    vn = per_vertex_normals(V, F)
    d = centroid - V
    d -= np.einsum("ij,ij->i", d, vn)[:, None] * vn
    Vn = V + lam * d
    # crease vertices: along the crease, towards the mean of their two crease neighbours
    fe = np.array(sorted(feat), dtype=np.int64).reshape(-1, 2)
    on = np.flatnonzero(rank == 1)
    if len(on):
        nb = np.zeros((n, 2), dtype=np.int64) - 1
        fill = np.zeros(n, dtype=np.int64)
        for a, b in fe:
            for x, y in ((a, b), (b, a)):
                if fill[x] < 2:
                    nb[x, fill[x]] = y
                fill[x] += 1
        ok = on[fill[on] == 2]
        p, q = V[nb[ok, 0]], V[nb[ok, 1]]
        t = q - p
        t /= np.maximum(np.linalg.norm(t, axis=1, keepdims=True), 1e-300)
        dd = 0.5 * (p + q) - V[ok]
        Vn[ok] = V[ok] + lam * np.einsum("ij,ij->i", dd, t)[:, None] * t
        bad = on[fill[on] != 2]
        Vn[bad] = V[bad]
        if len(E0):
            _, _, C = igl.point_mesh_squared_distance(Vn[on], V0, E0)
            Vn[on] = C
    reg = np.flatnonzero(rank == 0)
    if len(reg):
        _, _, C = igl.point_mesh_squared_distance(np.ascontiguousarray(Vn[reg]), V0, F0)
        Vn[reg] = C
    Vn[rank == 2] = V[rank == 2]
    # undo moves that fold faces
    n0 = per_face_normals(V, F)
    for _ in range(10):
        n1 = face_cross(Vn, F)
        l1 = np.linalg.norm(n1, axis=1)
        badf = (np.einsum("ij,ij->i", n0, n1) <= min_dot * l1) | (l1 <= 0)
        if not badf.any():
            break
        bv = np.unique(F[badf])
        Vn[bv] = V[bv]
    return Vn


def _flip_edges(w: _Work, mode: str, min_dot: float, rounds: int) -> int:
    """Up to ``rounds`` sweeps of the flips that help (``mode`` as in :meth:`_Work.try_flip`), stopping after a
    sweep that flipped nothing; return how many edges were flipped."""
    total = 0
    for _ in range(rounds):
        done = 0
        for a, b in w.flip_candidates(mode):
            done += w.try_flip(a, b, mode, min_dot)
        total += done
        if not done:
            break
    return total


def _collapse_short(w: _Work, lo: float, hi: float, rounds: int, midpoint: bool) -> int:
    """Collapse edges shorter than ``lo``, shortest first; return how many were collapsed."""
    total = 0
    lo2 = lo * lo
    for _ in range(rounds):
        E = w.edges()
        P = np.array(w.P, dtype=np.float64)
        ln = np.linalg.norm(P[E[:, 0]] - P[E[:, 1]], axis=1)
        cand = E[ln < lo][np.argsort(ln[ln < lo], kind="stable")]
        done = 0
        for a, b in cand.tolist():
            if not (w.alive[a] and w.alive[b]):
                continue
            d = _sub(w.P[a], w.P[b])
            if _dot(d, d) >= lo2:
                continue
            if w.rank[a] < w.rank[b]:
                a, b = b, a
            done += w.try_collapse(a, b, hi, 0.5, midpoint) or (
                w.rank[a] == w.rank[b] and w.try_collapse(b, a, hi, 0.5, midpoint))
        total += done
        if not done:
            break
    return total


def isotropic_remesh(V, F, target_edge: float, *, iterations: int = 6, feature_angle: float = 30.0,
                     corner_angle: float = 40.0):
    """Remesh a closed manifold surface so that every edge is close to ``target_edge``, keeping creases.

    Parameters
    ----------
    V : (n, 3) float64 array
        Vertex positions of a closed, edge-manifold, consistently oriented mesh.
    F : (m, 3) int64 array
        Triangles, counter-clockwise seen from outside.
    target_edge : float
        Target edge length ``L`` (> 0); edges end up roughly in ``[4/5 L, 4/3 L]``.
    iterations : int
        Number of split / collapse / flip / relax rounds (>= 1).
    feature_angle : float
        Dihedral angle in degrees above which an input edge is a crease that is kept sharp.
    corner_angle : float
        A crease vertex where the crease turns by more than this many degrees is pinned.

    Returns
    -------
    W : (p, 3) float64 array
        New vertex positions, on the input surface.
    G : (q, 3) int64 array
        New triangles, same orientation as the input; same genus and number of components.

    Raises
    ------
    ImdnetError
        If an argument is out of range or the mesh is not closed and edge-manifold.
    sphparam.MeshTopologyError, sphparam.MeshTypeError
        If the arrays break a rule of :func:`sphparam.mesh.check_arrays` (checked before anything calls libigl).

    Examples
    --------
    >>> import numpy as np, trimesh
    >>> box = trimesh.creation.box((1.0, 1.0, 1.0))
    >>> W, G = isotropic_remesh(np.asarray(box.vertices), np.asarray(box.faces), 0.25)
    >>> len(W) - len({tuple(e) for e in np.sort(np.r_[G[:, :2], G[:, 1:], G[:, ::2]], axis=1)}) + len(G)
    2
    >>> bool(np.allclose(np.abs(W).max(axis=1), 0.5))  # every vertex stays on the cube's surface
    True
    """
    V, F = _check_closed(V, F)
    if not (np.isfinite(target_edge) and target_edge > 0):
        raise ImdnetError(f"target_edge must be a positive length, got {target_edge}")
    if int(iterations) != iterations or iterations < 1:
        raise ImdnetError(f"iterations must be an integer >= 1, got {iterations}")
    if not 0.0 < corner_angle < 180.0:
        raise ImdnetError(f"corner_angle must be in (0, 180) degrees, got {corner_angle}")
    L = float(target_edge)
    hi, lo = 4.0 / 3.0 * L, 4.0 / 5.0 * L
    E0 = _prune_features(V, feature_edges(V, F, feature_angle), 2.0 * L)
    rank = _ranks(len(V), E0, V, corner_angle)
    feat = {(int(a), int(b)) for a, b in E0}
    V0, F0 = V.copy(), F.copy()
    W, G = V, F
    for it in range(int(iterations)):
        w = _Work(W, G, rank, feat)
        for _ in range(40):  # split until no long edge is left
            E = w.edges()
            P = np.array(w.P, dtype=np.float64)
            ln = np.linalg.norm(P[E[:, 0]] - P[E[:, 1]], axis=1)
            long = np.argsort(-ln[ln > hi], kind="stable")
            cand = E[ln > hi][long]
            if not len(cand):
                break
            for a, b in cand.tolist():
                w.split(a, b)
        _collapse_short(w, lo, hi, rounds=2, midpoint=True)
        _flip_edges(w, "valence", 0.3, rounds=3)
        W, G, rank, feat = w.export()
        for _ in range(2 if it < iterations - 1 else 4):
            W = _relax(W, G, rank, feat, V0, F0, E0)
    w = _Work(W, G, rank, feat)
    _flip_edges(w, "delaunay", 0.9, rounds=5)
    W, G, rank, feat = w.export()
    W = _relax(W, G, rank, feat, V0, F0, E0, lam=0.3)
    # clean-up without further smoothing: projection can pull a vertex onto a nearby crease or corner;
    # collapse such very short edges onto the surviving vertex (which is on the surface) and re-flip
    w = _Work(W, G, rank, feat)
    for _ in range(2):
        n_col = _collapse_short(w, 0.5 * L, hi, rounds=2, midpoint=False)
        n_flip = _flip_edges(w, "delaunay", 0.9, rounds=1)
        if not (n_col or n_flip):
            break
    # caps left with their apex on the opposite edge (zero area; that edge a crease, so no flip took it)
    ids = np.array([f for f, tri in enumerate(w.F) if tri is not None], dtype=np.int64)
    cross = face_cross(np.array(w.P, dtype=np.float64), np.array([w.F[f] for f in ids], dtype=np.int64))
    for f in ids[np.linalg.norm(cross, axis=1) <= CAP_TOL * L * L].tolist():
        w.flatten_cap(f, CAP_TOL * L * L)
    W, G, rank, feat = w.export()
    return np.ascontiguousarray(W, dtype=np.float64), np.ascontiguousarray(G, dtype=np.int64)
