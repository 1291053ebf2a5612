"""Private helpers shared by the shape generators: manifold3d solids, mesh extraction, normalisation, remeshing."""

from __future__ import annotations

import math

import numpy as np

from imdnet.errors import ImdnetError
from sphparam.mesh import bbox_normalization, doublearea

from .isotropic import isotropic_remesh


def _segments(radius: float, seg_len: float) -> int:
    """Circle resolution so that facets are narrower than half the remeshing edge (a multiple of 4)."""
    n = int(math.ceil(2 * math.pi * radius / (0.5 * seg_len)))
    return int(min(max(4 * math.ceil(n / 4), 32), 720))


def _manifold3d():
    """The manifold3d module, which the procedural shapes need: the ``synth`` extra of imdnet.

    Raises
    ------
    ModuleNotFoundError
        If it is not installed (the message says how to install it).
    """
    try:
        import manifold3d
    except ModuleNotFoundError as e:
        raise ModuleNotFoundError("the procedural shapes of imdnet.shapes need manifold3d: "
                                  "pip install 'imdnet[synth]'", name="manifold3d") from e
    return manifold3d


def _solid(kind: str, p: dict, seg_len: float):
    m3 = _manifold3d()

    M = m3.Manifold
    if kind == "box":
        return M.cube(p["size"], True)
    if kind == "rbox":  # box ⊕ ball: the hull of eight spheres
        r = p["r"]
        h = np.asarray(p["size"]) / 2 - r
        s = M.sphere(r, _segments(r, seg_len))
        return M.batch_hull([s.translate([sx * h[0], sy * h[1], sz * h[2]])
                             for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
    if kind == "cbox":  # chamfered box: hull of three boxes each shrunk along two axes
        c = 2 * p["r"]
        X, Y, Z = p["size"]
        return M.batch_hull([M.cube([X, Y - c, Z - c], True), M.cube([X - c, Y, Z - c], True),
                             M.cube([X - c, Y - c, Z], True)])
    if kind == "cyl":
        return M.cylinder(p["h"], p["rad"], -1.0, _segments(p["rad"], seg_len), True)
    if kind == "cone":
        return M.cylinder(p["h"], p["rad"], p["rad2"], _segments(p["rad"], seg_len), True)
    if kind == "sphere":
        return M.sphere(p["rad"], _segments(p["rad"], seg_len))
    if kind == "rcyl":  # cylinder ⊕ ball: hull of two tori
        r, R = p["r"], p["rad"]
        n = _segments(R, seg_len)
        ring = M.revolve(m3.CrossSection.circle(r, _segments(r, seg_len)).translate([R - r, 0]), n)
        z = p["h"] / 2 - r
        return M.batch_hull([ring.translate([0, 0, -z]), ring.translate([0, 0, z])])
    raise ImdnetError(f"kind must be a known solid, got {kind!r}")


def _place(solid, p: dict):
    s = solid
    if p.get("axis", 2) != 2:  # cylinders along x or y
        s = s.rotate([0, 90, 0] if p["axis"] == 0 else [90, 0, 0])
    if p.get("tilt", 0.0):
        s = s.rotate([0, 0, p["tilt"]])
    return s.translate(p["at"])


def _build_ops(ops: list, seg_len: float):
    part = None
    for op, kind, p in ops:
        s = _place(_solid(kind, p, seg_len), p)
        if op == "base":
            part = s
        elif op == "add":
            part = part + s
        else:
            part = part - s
    return part


def _to_arrays(part) -> tuple[np.ndarray, np.ndarray]:
    mesh = part.to_mesh()
    V = np.ascontiguousarray(np.asarray(mesh.vert_properties)[:, :3], dtype=np.float64)
    F = np.ascontiguousarray(np.asarray(mesh.tri_verts), dtype=np.int64)
    return V, F


def _normalize(V: np.ndarray) -> np.ndarray:
    """Centre the bounding box at the origin and scale its diagonal to 1 (:func:`sphparam.mesh.bbox_normalization`)."""
    centre, scale = bbox_normalization(V)
    return np.ascontiguousarray((V - centre) / scale)


def _edge_for(area: float, n_vertices: int) -> float:
    """Edge length of an equilateral triangulation of ``area`` with about ``n_vertices`` vertices."""
    return math.sqrt(2.0 * area / (math.sqrt(3.0) * n_vertices))


def _remesh_solid(part, target_edge: float | None, n_vertices: int | None) -> tuple[np.ndarray, np.ndarray]:
    """A manifold3d solid's mesh, normalised (:func:`_normalize`) and isotropically remeshed (5 iterations) at
    ``target_edge``, or, when that is None, at the edge length that gives about ``n_vertices`` vertices."""
    V, F = _to_arrays(part)
    V = _normalize(V)
    if target_edge is None:
        target_edge = _edge_for(float(0.5 * doublearea(V, F).sum()), n_vertices)
    return isotropic_remesh(V, F, float(target_edge), iterations=5)
