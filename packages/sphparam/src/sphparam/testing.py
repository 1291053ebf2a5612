"""Synthetic test meshes made in code (used by the package's own tests and benchmarks).

Every function returns ``(V, F)``: ``(n, 3)`` float64 and ``(m, 3)`` int64 C-contiguous arrays of a
closed, outward-oriented genus-0 mesh unless its docstring says otherwise.
"""

from __future__ import annotations

import igl
import numpy as np
import trimesh

from ._sphere import face_areas
from .errors import SphparamError

__all__ = [
    "add_normal_noise",
    "assert_bijective",
    "capsule",
    "faces_apart",
    "igl_icosphere",
    "sharp_cube",
    "sliver_sphere",
    "star",
    "tetrahedron",
    "torus",
]


def _pack(V, F):
    return np.ascontiguousarray(V, dtype=np.float64), np.ascontiguousarray(F, dtype=np.int64)


def tetrahedron():
    """The regular 4-vertex tetrahedron.

    Examples
    --------
    >>> V, F = tetrahedron()
    >>> V.shape, F.shape
    ((4, 3), (4, 3))
    """
    V = np.array([[1.0, 1.0, 1.0], [1.0, -1.0, -1.0], [-1.0, 1.0, -1.0], [-1.0, -1.0, 1.0]])
    F = np.array([[0, 1, 2], [0, 3, 1], [0, 2, 3], [1, 3, 2]])
    return _pack(V, F)


def igl_icosphere(level: int = 3):
    """Unit icosphere in libigl's vertex / face order, midpoint-subdivided ``level`` times with re-normalisation
    after each level (not to be confused with :func:`icosphere.icosphere`, IMD-Net's icosphere in atlas order).

    Examples
    --------
    >>> V, F = igl_icosphere(2)
    >>> len(V)
    162
    """
    V, F = igl.icosahedron()
    V = np.asarray(V, dtype=np.float64)
    F = np.asarray(F, dtype=np.int64)
    for _ in range(level):
        V, F = igl.upsample(V, F)
        V = V / np.linalg.norm(V, axis=1, keepdims=True)
    return _pack(V, F)


def star(arms: int = 5, level: int = 4, length: float = 2.5, sharpness: float = 30.0):
    """Radial "starfish": an icosphere pushed out along ``arms`` directions in the xy-plane.

    Examples
    --------
    >>> V, F = star(level=2)
    >>> float(np.linalg.norm(V, axis=1).max()) > 2.0
    True
    """
    V, F = igl_icosphere(level)
    t = 2 * np.pi * np.arange(arms) / arms
    D = np.stack([np.cos(t), np.sin(t), 0.2 * np.ones(arms)], axis=1)
    D /= np.linalg.norm(D, axis=1, keepdims=True)
    r = 1.0 + length * np.exp(-sharpness * (1.0 - V @ D.T)).sum(axis=1)
    return _pack(V * r[:, None], F)


def capsule(length: float = 20.0, radius: float = 0.5, count: int = 32):
    """Long thin capsule (cylinder with hemispherical caps), ``length / radius`` = 40 by default.

    Examples
    --------
    >>> V, F = capsule()
    >>> bool(np.ptp(V[:, 2]) > 10 * np.ptp(V[:, 0]))
    True
    """
    m = trimesh.creation.capsule(height=length, radius=radius, count=[count, count])
    return _pack(m.vertices, m.faces)


def sharp_cube(level: int = 4):
    """Icosphere projected radially onto the cube ``max |x_i| = 1``: sharp edges and corners.

    Examples
    --------
    >>> V, F = sharp_cube(2)
    >>> bool(np.allclose(np.abs(V).max(axis=1), 1.0))
    True
    """
    V, F = igl_icosphere(level)
    return _pack(V / np.abs(V).max(axis=1, keepdims=True), F)


def sliver_sphere(rings: int = 24, segments: int = 160, seed: int = 0):
    """Latitude-longitude sphere with many segments and jittered rings: sliver-rich near the poles.

    Examples
    --------
    >>> V, F = sliver_sphere()
    >>> e = np.stack([np.linalg.norm(V[F[:, (j + 1) % 3]] - V[F[:, j]], axis=1) for j in range(3)], 1)
    >>> aspect = e.max(axis=1) ** 2 / (2 * face_areas(V, F))  # longest edge / its altitude
    >>> bool(np.percentile(aspect, 90) > 15 and aspect.max() > 40)
    True
    """
    m = trimesh.creation.uv_sphere(radius=1.0, count=[rings, segments])
    V = np.asarray(m.vertices, dtype=np.float64).copy()
    rng = np.random.default_rng(seed)
    z = V[:, 2]
    inner = np.abs(z) < 0.999
    V[inner, 2] = np.clip(z[inner] + rng.normal(scale=0.2 / rings, size=int(inner.sum())), -0.998, 0.998)
    return _pack(V, m.faces)


def torus(major: float = 1.0, minor: float = 0.4, nu: int = 24, nv: int = 12):
    """A torus (genus 1): **not** a valid input, used to test the genus check.

    Examples
    --------
    >>> V, F = torus()
    >>> len(V) - 3 * len(F) // 2 + len(F)
    0
    """
    u, v = np.meshgrid(2 * np.pi * np.arange(nu) / nu, 2 * np.pi * np.arange(nv) / nv, indexing="ij")
    V = np.stack(
        [(major + minor * np.cos(v)) * np.cos(u), (major + minor * np.cos(v)) * np.sin(u), minor * np.sin(v)],
        axis=-1,
    ).reshape(-1, 3)
    i, j = np.meshgrid(np.arange(nu), np.arange(nv), indexing="ij")
    a = i * nv + j
    b = ((i + 1) % nu) * nv + j
    c = ((i + 1) % nu) * nv + (j + 1) % nv
    d = i * nv + (j + 1) % nv
    F = np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3), np.stack([a, c, d], -1).reshape(-1, 3)])
    return _pack(V, F)


def add_normal_noise(V, F, scale: float = 0.5, seed: int = 0):
    """Gaussian noise along vertex normals, standard deviation ``scale`` × mean edge length.

    Examples
    --------
    >>> V, F = igl_icosphere(2)
    >>> bool(np.abs(add_normal_noise(V, F) - V).max() > 0)
    True
    """
    V = np.asarray(V, dtype=np.float64)
    F = np.asarray(F, dtype=np.int64)
    N = np.asarray(igl.per_vertex_normals(V, F), dtype=np.float64)
    E = np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]])
    mean_edge = float(np.linalg.norm(V[E[:, 0]] - V[E[:, 1]], axis=1).mean())
    rng = np.random.default_rng(seed)
    out = V + N * rng.normal(scale=scale * mean_edge, size=(len(V), 1))
    if face_areas(out, F).min() <= 0:  # pragma: no cover - vanishingly unlikely
        raise SphparamError("noise produced a zero-area face; use another seed")
    return out


def faces_apart(F, k: int) -> np.ndarray:
    """Indices of ``k`` faces of ``F`` no two of which share a vertex (each one removed is its own 3-edge hole),
    the first such faces in order.

    Examples
    --------
    >>> V, F = igl_icosphere(1)
    >>> gone = faces_apart(F, 3)
    >>> len(set(F[gone].ravel().tolist()))  # 3 faces, 9 distinct vertices
    9
    """
    taken, used = [], set()
    for f, tri in enumerate(np.asarray(F).tolist()):
        if not used & set(tri):
            taken.append(f)
            used |= set(tri)
            if len(taken) == k:
                return np.array(taken, dtype=np.int64)
    raise SphparamError(f"the mesh has fewer than {k} faces that share no vertex")


def assert_bijective(S, F, n: int, tol: float = 1e-8) -> None:
    """Assert that ``S`` is a bijective spherical map of a mesh with ``n`` vertices and faces ``F``.

    Written out independently of :func:`sphparam.check_sphere_map`: unit vectors (to 1e-12),
    ``det[S_a, S_b, S_c] > 0`` for every face and ``|sum of solid angles - 4 pi| < tol``.

    Examples
    --------
    >>> V, F = igl_icosphere(1)
    >>> assert_bijective(V, F, len(V))
    """
    S = np.asarray(S)
    F = np.asarray(F)
    assert S.shape == (n, 3) and S.dtype == np.float64, (S.shape, S.dtype)
    np.testing.assert_allclose(np.linalg.norm(S, axis=1), 1.0, atol=1e-12)
    total = 0.0
    for f in range(0, len(F), 4096):
        a, b, c = (S[F[f : f + 4096, j]] for j in range(3))
        det = np.sum(a * np.cross(b, c), axis=1)
        assert (det > 0).all(), f"{int((det <= 0).sum())} flipped faces"
        den = 1 + np.sum(a * b, 1) + np.sum(b * c, 1) + np.sum(c * a, 1)
        total += float(np.sum(2 * np.arctan2(det, den)))
    assert abs(total - 4 * np.pi) < tol, f"sum of solid angles - 4 pi = {total - 4 * np.pi:.3g}"
