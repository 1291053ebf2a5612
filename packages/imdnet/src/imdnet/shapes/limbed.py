"""`limbed_shape`: random creature-like shapes, an ellipsoidal body with thin jointed limbs (manifold3d).

The shared scanned meshes that a model trained on CAD parts and blobs handles worst have thin parts
(a scorpion's legs, pincers and tail): a spherical map squeezes them into a small region of the sphere,
so they are sampled by few icosphere vertices and look like spikes to the network. These shapes give
training data with that feature: a body (an ellipsoid, optionally with a smaller head ellipsoid) and two
to eight limbs, each a chain of two or three capsules (the convex hull of two spheres) that starts inside
the body, leaves it roughly sideways and bends down, with radii 2–8 % of the body length. The union is
isotropically remeshed (creases above 30° kept, there are few) and checked like :func:`cad_shape`: a
candidate whose limbs touch each other (a handle) or that fails the triangle-quality check is rejected and
the next sub-seed is tried.
"""

from __future__ import annotations

import math

import numpy as np

from ._primitives import _manifold3d, _segments
from .csg import _search

__all__ = ["limbed_shape", "LIMBED_VERTEX_RANGE"]

#: Range of vertex counts drawn (log-uniformly) when neither ``n_vertices`` nor ``target_edge`` is given.
LIMBED_VERTEX_RANGE = (3000, 20000)


def _capsule(a: np.ndarray, b: np.ndarray, rad: float, seg_len: float):
    m3 = _manifold3d()

    s = m3.Manifold.sphere(rad, _segments(rad, seg_len))
    return m3.Manifold.batch_hull([s.translate(a.tolist()), s.translate(b.tolist())])


def _ellipsoid(radii: np.ndarray, at: np.ndarray, seg_len: float):
    m3 = _manifold3d()

    return m3.Manifold.sphere(1.0, _segments(float(radii.max()), seg_len)).scale(radii.tolist()).translate(
        at.tolist())


def _draw(rng: np.random.Generator) -> list:
    """A random creature as a list of ("ellipsoid", radii, centre) / ("capsule", a, b, radius) items."""
    body = rng.uniform([0.45, 0.22, 0.15], [0.7, 0.38, 0.28])
    items = [("ellipsoid", body, np.zeros(3))]
    if rng.random() < 0.6:  # a head at the front
        head = body * rng.uniform(0.35, 0.55)
        items.append(("ellipsoid", head, np.array([body[0] + 0.6 * head[0], 0.0, 0.2 * body[2]])))
    n_pairs = int(rng.integers(1, 5))
    for k in range(n_pairs):
        x = body[0] * (0.7 * (2.0 * (k + 0.5) / n_pairs - 1.0))  # spread along the body
        rad = float(rng.uniform(0.02, 0.08)) * body[0] * 2.0
        lengths = rng.uniform(0.25, 0.55, size=int(rng.integers(2, 4))) * body[0]
        out = rng.uniform(-25, 25)  # degrees: forward/backward sweep
        drop = rng.uniform(10, 50)  # degrees of the first segment below horizontal
        for side in (-1.0, 1.0):
            y0 = body[1] * math.sqrt(max(1.0 - (x / body[0]) ** 2, 0.05)) * 0.6
            p = np.array([x, side * y0, 0.0])
            direction = np.array([math.sin(math.radians(out)), side * math.cos(math.radians(out)), 0.0])
            angle = -drop
            for length in lengths:
                d = direction * math.cos(math.radians(angle)) + np.array([0, 0, math.sin(math.radians(angle))])
                q = p + length * d
                items.append(("capsule", p, q, rad))
                p = q
                angle -= float(rng.uniform(25, 55))  # each joint bends further down
                rad *= 0.85
    if rng.random() < 0.5:  # a tail curling up at the back
        p = np.array([-0.9 * body[0], 0.0, 0.0])
        rad = float(rng.uniform(0.04, 0.1)) * body[0] * 2.0
        angle = 20.0
        for length in rng.uniform(0.2, 0.4, size=int(rng.integers(2, 5))) * body[0]:
            q = p + length * np.array([-math.cos(math.radians(angle)), 0.0, math.sin(math.radians(angle))])
            items.append(("capsule", p, q, rad))
            p = q
            angle += float(rng.uniform(20, 40))
            rad *= 0.85
    return items


def _build(items: list, seg_len: float):
    part = None
    for item in items:
        s = _ellipsoid(item[1], item[2], seg_len) if item[0] == "ellipsoid" else \
            _capsule(item[1], item[2], item[3], seg_len)
        part = s if part is None else part + s
    return part


def limbed_shape(seed: int, *, target_edge: float | None = None, n_vertices: int | None = None,
                 max_tries: int = 30) -> tuple[np.ndarray, np.ndarray]:
    """A random creature-like closed genus-0 shape with thin limbs, remeshed; deterministic by ``seed``.

    Parameters
    ----------
    seed : int
        Non-negative seed; the same seed gives identical arrays.
    target_edge : float, optional
        Remeshing edge length (the shape is scaled to bounding-box diagonal 1).
    n_vertices : int, optional
        Approximate vertex count instead of ``target_edge``. With neither, the count is drawn
        log-uniformly from :data:`LIMBED_VERTEX_RANGE` by the seed.
    max_tries : int
        Sub-seeds tried before giving up.

    Returns
    -------
    V : (n, 3) float64 array
        Vertex positions, centred, bounding-box diagonal 1.
    F : (m, 3) int64 array
        Triangles, counter-clockwise seen from outside; a single closed manifold of genus 0 whose
        smallest triangle angle is at least :data:`~imdnet.shapes.MIN_ANGLE`.

    Raises
    ------
    ImdnetError
        On a bad argument, or if no valid shape was found in ``max_tries`` sub-seeds (try another seed).

    Examples
    --------
    >>> V, F = limbed_shape(1, n_vertices=3000)
    >>> len(V) - len(F) // 2  # Euler characteristic 2: genus 0
    2
    """
    return _search(seed, target_edge, n_vertices, max_tries, LIMBED_VERTEX_RANGE, _draw, _build, 0.1, (7,),
                   "limbed shape")
