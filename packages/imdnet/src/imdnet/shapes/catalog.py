"""Fixed parts made by the project's own code: `fandisk_like` (baselines) and `example_part` (``make demo``)."""

from __future__ import annotations

import numpy as np

from imdnet.errors import ImdnetError

from ._primitives import _manifold3d, _normalize, _remesh_solid, _segments, _solid

__all__ = ["fandisk_like", "example_part", "FANDISK_PLANES"]

#: Unit normals of the flat faces of :func:`fandisk_like` (before normalisation, which only translates and scales).
FANDISK_PLANES = np.array(
    [[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1], [0.7 / 1.0630146, 0, 0.8 / 1.0630146]],
    dtype=np.float64,
)


def _check_count(n_vertices) -> int:
    """``n_vertices`` as an int after checking it is an integer in 1000..50000."""
    if int(n_vertices) != n_vertices or not 1000 <= n_vertices <= 50000:
        raise ImdnetError(f"n_vertices must be an integer in 1000..50000, got {n_vertices}")
    return int(n_vertices)


def _remeshed(part, n_vertices: int):
    import sphparam

    W, G = _remesh_solid(part, None, n_vertices)
    sphparam.check_mesh(W, G)  # raises MeshTopologyError naming the failed test
    return _normalize(W), G


def fandisk_like(n_vertices: int = 8000):
    """A deterministic part in the spirit of the classic *fandisk*: flat faces, sharp creases, one smooth region.

    A prism whose profile has a slanted roof, with a cylindrical groove cut along the roof (the smooth
    concave region, meeting the flats in sharp creases) and a half-cylinder ridge on the top face.
    The flat faces' normals are :data:`FANDISK_PLANES`.

    Parameters
    ----------
    n_vertices : int
        Approximate vertex count, 1000..50000.

    Returns
    -------
    V : (n, 3) float64 array
        Vertex positions, centred, bounding-box diagonal 1.
    F : (m, 3) int64 array
        Triangles, counter-clockwise seen from outside; closed genus 0.

    Examples
    --------
    >>> V, F = fandisk_like(1000)
    >>> 800 < len(V) < 1300
    True
    """
    m3 = _manifold3d()

    n_vertices = _check_count(n_vertices)
    M = m3.Manifold
    L = 1.2 / np.sqrt(n_vertices)  # segment length guess for facet resolution (units before normalisation)
    # profile in (x, z), extruded along y; slanted roof from (0.2, 0.9) down to (1.0, 0.2): normal (0.7, 0, 0.8),
    # 41 deg from the top face, so that crease is sharp too
    prof = m3.CrossSection([[(-1.0, 0.0), (1.0, 0.0), (1.0, 0.2), (0.2, 0.9), (-1.0, 0.9)]])
    body = M.extrude(prof, 1.2).rotate([90, 0, 0]).translate([0, 0.6, 0])
    cut = _solid("cyl", {"rad": 0.35, "h": 1.6}, L).rotate([90, 0, 0]).translate([0.85, 0.0, 0.55])
    ridge = _solid("cyl", {"rad": 0.22, "h": 0.9}, L).rotate([90, 0, 0]).translate([-0.45, 0.0, 0.88])
    part = (body - cut) + ridge
    return _remeshed(part, n_vertices)


def example_part(n_vertices: int = 6000):
    """The bundled example part of ``make demo``: a filleted plate with a boss, a pocket and a chamfered block.

    Parameters
    ----------
    n_vertices : int
        Approximate vertex count, 1000..50000.

    Returns
    -------
    V : (n, 3) float64 array
        Vertex positions, centred, bounding-box diagonal 1.
    F : (m, 3) int64 array
        Triangles, counter-clockwise seen from outside; closed genus 0.

    Examples
    --------
    >>> V, F = example_part(1500)
    >>> bool(abs(np.linalg.norm(V.max(axis=0) - V.min(axis=0)) - 1) < 1e-9)
    True
    """
    m3 = _manifold3d()

    n_vertices = _check_count(n_vertices)
    M = m3.Manifold
    L = 2.0 / np.sqrt(n_vertices)
    plate = _solid("rbox", {"size": [2.0, 1.2, 0.35], "r": 0.08}, L)
    boss = M.cylinder(0.45, 0.3, -1.0, _segments(0.3, L), True).translate([0.45, 0.0, 0.35])
    cone = M.cylinder(0.25, 0.22, 0.1, _segments(0.22, L), True).translate([0.45, 0.0, 0.68])
    block = _solid("cbox", {"size": [0.5, 0.9, 0.5], "r": 0.06}, L).translate([-0.7, 0.0, 0.35])
    pocket = M.cube([0.3, 0.5, 0.3], True).translate([-0.05, 0.0, 0.25])
    dimple = M.sphere(0.12, _segments(0.12, L)).translate([-0.7, 0.0, 0.62])
    part = plate + boss + cone + block - pocket - dimple
    return _remeshed(part, n_vertices)
