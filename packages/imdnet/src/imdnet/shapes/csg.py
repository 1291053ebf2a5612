"""`cad_shape`: random CAD-like parts from CSG of boxes, cylinders, cones and spheres (manifold3d).

A part is a base solid (box, rounded box, chamfered box, cylinder or rounded cylinder) with one to
three bosses added (boxes, cylinders, cones, spheres) and zero to three pockets cut (boxes,
cylinders, spheres). Positions snap to the base's faces and most solids are axis-aligned, so the
result reads as a machined part: flat faces, cylinders and sharp 90° creases.

What "fillet" and "chamfer" mean here: *convex* edges of the base and of boxes can be rounded by
building the solid as the convex hull of spheres (a box ⊕ ball Minkowski sum, i.e. a constant-radius
fillet) or of two tori (a rounded cylinder), and chamfered as the hull of three shrunken boxes.
Concave junctions created by unions and pockets stay sharp: there is no blend surface between two
solids.

The boolean result (long skinny triangles) goes through :func:`imdnet.shapes.isotropic_remesh` with
creases above 30° kept sharp, then through :func:`sphparam.check_mesh`. A candidate that is not a
single closed genus-0 manifold (a pocket that cut through makes a handle; a boss that floats makes
two components) or whose triangles are poor is rejected and the next sub-seed is tried.
"""

from __future__ import annotations

import math

import numpy as np

from imdnet.errors import ImdnetError

from ._primitives import _build_ops, _edge_for, _normalize, _remesh_solid
from .quality import triangle_angles

__all__ = ["cad_shape", "MIN_ANGLE", "VERTEX_RANGE", "N_VERTICES_RANGE"]

#: Remeshed candidates whose smallest triangle angle (degrees) is below this are rejected.
MIN_ANGLE = 12.0

#: Range of vertex counts drawn (log-uniformly) when neither ``n_vertices`` nor ``target_edge`` is given.
VERTEX_RANGE = (2000, 20000)

#: Allowed range (inclusive) of an explicit ``n_vertices`` of :func:`cad_shape` and :func:`limbed_shape`.
N_VERTICES_RANGE = (100, 200_000)


def _draw_part(rng: np.random.Generator) -> list:
    """A random part as a list of (op, kind, params); sizes are in a box of about 2 units."""
    ops = []
    size = rng.uniform([1.2, 0.8, 0.5], [2.0, 1.6, 1.2])
    base = rng.choice(["box", "rbox", "cbox", "cyl", "rcyl"], p=[0.3, 0.2, 0.15, 0.2, 0.15])
    r = float(rng.uniform(0.08, 0.2)) * float(min(size))
    if base in ("cyl", "rcyl"):
        rad = float(size[:2].mean() / 2)
        size = np.array([2 * rad, 2 * rad, size[2]])
        ops.append(("base", str(base), {"rad": rad, "h": float(size[2]), "r": r, "at": [0.0, 0.0, 0.0]}))
    else:
        ops.append(("base", str(base), {"size": size.tolist(), "r": r, "at": [0.0, 0.0, 0.0]}))
    half = size / 2

    def on_face(depth, reach):
        """A point on one of the base's faces (not the bottom), pushed in or out by ``depth``.

        A solid of footprint radius ``reach`` placed there keeps a margin of 0.1 from the face's edges,
        so that no sliver strip (two creases closer than a triangle) is created.
        """
        ax = int(rng.choice([0, 1, 2], p=[0.25, 0.25, 0.5]))
        sign = 1.0 if ax == 2 else float(rng.choice([-1.0, 1.0]))
        room = np.maximum(half - reach - 0.1, 0.0)
        at = rng.uniform(-1.0, 1.0, size=3) * room
        at[ax] = sign * (half[ax] + depth)
        return ax, at

    for _ in range(int(rng.integers(1, 4))):
        kind = str(rng.choice(["box", "cyl", "cone", "sphere"], p=[0.35, 0.35, 0.15, 0.15]))
        dim = float(rng.uniform(0.18, 0.45)) * float(min(size[:2]) + 0.3)
        ax, at = on_face(0.0, 0.75 * dim)
        p = {"axis": ax, "at": at.tolist(), "tilt": float(rng.choice([0.0, 0.0, rng.uniform(-45, 45)]))}
        if kind == "box":
            p["size"] = (rng.uniform(0.5, 1.0, 3) * dim * np.array([1.0, 1.0, 1.2])).tolist()
            if ax != 2:
                p["tilt"] = 0.0
        elif kind in ("cyl", "cone"):
            p.update(rad=dim / 2, h=float(rng.uniform(0.6, 1.4)) * dim, rad2=dim / 2 * float(rng.uniform(0.3, 0.8)))
        else:
            p["rad"] = dim / 2
        ops.append(("add", kind, p))
    for _ in range(int(rng.integers(0, 4))):
        kind = str(rng.choice(["box", "cyl", "sphere"], p=[0.4, 0.4, 0.2]))
        dim = float(rng.uniform(0.15, 0.35)) * float(min(size) + 0.3)
        ax, at = on_face(0.0, 0.75 * dim)
        p = {"axis": ax, "at": at.tolist(), "tilt": 0.0}
        if kind == "box":
            p["size"] = (rng.uniform(0.6, 1.0, 3) * dim).tolist()
        elif kind == "cyl":
            p.update(rad=dim / 2, h=float(rng.uniform(0.6, 1.2)) * dim)
        else:
            p["rad"] = dim / 2
        ops.append(("cut", kind, p))
    return ops


def _finish(part, target_edge, n_vertices):
    """Normalise (bbox diagonal 1, centred), remesh, check; return (V, F) or None when rejected."""
    import sphparam

    if part is None or part.is_empty() or part.genus() != 0 or len(part.decompose()) != 1:
        return None
    W, G = _remesh_solid(part, target_edge, n_vertices)
    try:
        sphparam.check_mesh(W, G)
    except sphparam.MeshTopologyError:
        return None
    if triangle_angles(W, G).min() < MIN_ANGLE:
        return None
    return _normalize(W), G


def _check_density(target_edge, n_vertices):
    if target_edge is not None and n_vertices is not None:
        raise ImdnetError("give at most one of target_edge and n_vertices")
    if target_edge is not None and not (np.isfinite(target_edge) and 0.003 <= target_edge <= 0.2):
        raise ImdnetError(f"target_edge must be in [0.003, 0.2] (bbox diagonal is 1), got {target_edge}")
    lo, hi = N_VERTICES_RANGE
    if n_vertices is not None and (int(n_vertices) != n_vertices or not lo <= n_vertices <= hi):
        raise ImdnetError(f"n_vertices must be an integer in [{lo}, {hi}], got {n_vertices}")


def cad_shape(seed: int, *, target_edge: float | None = None, n_vertices: int | None = None,
              max_tries: int = 30) -> tuple[np.ndarray, np.ndarray]:
    """A random CAD-like closed genus-0 part, isotropically remeshed; deterministic by ``seed``.

    Parameters
    ----------
    seed : int
        Non-negative seed; the same seed gives identical arrays.
    target_edge : float, optional
        Remeshing edge length (the part is scaled to bounding-box diagonal 1).
    n_vertices : int, optional
        Approximate vertex count instead of ``target_edge``. With neither, the count is drawn
        log-uniformly from :data:`VERTEX_RANGE` (2k–20k) by the seed.
    max_tries : int
        Sub-seeds tried before giving up.

    Returns
    -------
    V : (n, 3) float64 array
        Vertex positions, centred, bounding-box diagonal 1.
    F : (m, 3) int64 array
        Triangles, counter-clockwise seen from outside; a single closed manifold of genus 0 whose
        smallest triangle angle is at least :data:`MIN_ANGLE`.

    Raises
    ------
    ImdnetError
        On a bad argument, or if no valid part was found in ``max_tries`` sub-seeds (try another seed).

    Examples
    --------
    >>> V, F = cad_shape(3, n_vertices=800)
    >>> len(V) - len(F) // 2  # Euler characteristic of a closed triangle mesh: V - E + F = V - F/2
    2
    """
    return _search(seed, target_edge, n_vertices, max_tries, VERTEX_RANGE, _draw_part, _build_ops, 0.2, (), "part")


def _search(seed, target_edge, n_vertices, max_tries, vertex_range, draw, build, coarse_seg, salt, what):
    """The first sub-seed whose drawn solid is a valid remeshed genus-0 shape (shared by the generators).

    Sub-seed ``sub`` draws with ``np.random.default_rng([seed, sub, *salt])``: the vertex count (log-uniform in
    ``vertex_range`` unless given), then ``spec = draw(rng)``; ``build(spec, seg_len)`` makes the manifold3d solid,
    first coarse (``coarse_seg``) to reject handles and fragments cheaply and to measure the area, then at the
    remeshing edge length for :func:`_finish`.
    """
    if int(seed) != seed or seed < 0:
        raise ImdnetError(f"seed must be a non-negative integer, got {seed}")
    if int(max_tries) != max_tries or max_tries < 1:
        raise ImdnetError(f"max_tries must be an integer >= 1, got {max_tries}")
    _check_density(target_edge, n_vertices)
    for sub in range(int(max_tries)):
        rng = np.random.default_rng([int(seed), sub, *salt])
        nv = n_vertices
        if nv is None and target_edge is None:
            lo, hi = vertex_range
            nv = int(round(math.exp(rng.uniform(math.log(lo), math.log(hi)))))
        spec = draw(rng)
        coarse = build(spec, coarse_seg)
        if coarse.genus() != 0 or len(coarse.decompose()) != 1:
            continue
        diag = float(np.linalg.norm(np.subtract(*[np.asarray(b) for b in _bbox(coarse)])))
        area = coarse.surface_area() / diag**2
        L = float(target_edge) if target_edge is not None else _edge_for(area, nv)
        out = _finish(build(spec, L * diag), L, None)
        if out is not None:
            return out
    raise ImdnetError(f"no valid genus-0 {what} for seed {seed} in {max_tries} tries: try another seed")


def _bbox(part):
    b = part.bounding_box()
    return b[3:], b[:3]
