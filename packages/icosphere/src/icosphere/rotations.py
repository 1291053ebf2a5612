"""The 60 rotations that map the icosphere grid onto itself, as vertex permutations and gauge shifts."""

from __future__ import annotations

from functools import lru_cache
from typing import NamedTuple

import numpy as np

from ._checks import check_level, readonly
from .atlas import LATTICE_DIRECTIONS, atlas_shape, padded_index, vertex_to_pixel
from .errors import InternalError
from .grid import icosphere
from .neighbors import lattice_neighbors, neighbors, pentagon_mask
from .nesting import coarsen_index

__all__ = ["RotationGroup", "rotation_group", "rotation_matrices"]


class RotationGroup(NamedTuple):
    """The icosahedral rotation group acting on the level-``r`` grid.

    Attributes
    ----------
    matrices : (60, 3, 3) float64 array
        Rotation matrices; ``matrices[0]`` is the identity.
    perm : (60, N_v) int64 array
        ``perm[g, i]`` is the vertex at ``matrices[g] @ V[i]``: ``V[perm[g]] == V @ matrices[g].T``.
        A scalar field rotated by ``g`` is ``x_g[i] = x[perm[g, i]]`` (that is ``x_g(p) = x(R_g p)``).
    gauge : (60, N_v) int64 array
        Gauge shift ``Δ`` in 0..5 of every atlas pixel ``p``: ``R_g`` maps the +w lattice neighbour of ``p``
        onto the lattice neighbour number ``Δ`` (direction ``e_Δ``, counter-clockwise from +w) of
        ``q = perm[g, p]`` in ``q``'s own chart. So ``R_g`` carries ``p``'s lattice direction ``e_j`` to
        ``q``'s ``e_(j+Δ) mod 6``. Meaningless (0) at the 12 valence-5 vertices.
    """

    matrices: np.ndarray
    perm: np.ndarray
    gauge: np.ndarray


def _axis_rotation(axis: np.ndarray, angle: float) -> np.ndarray:
    x, y, z = axis / np.linalg.norm(axis)
    c, s = np.cos(angle), np.sin(angle)
    K = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    return c * np.eye(3) + s * K + (1.0 - c) * np.outer((x, y, z), (x, y, z))


@lru_cache(maxsize=1)
def rotation_matrices() -> np.ndarray:
    """The 60 rotations of the grid's own icosahedron, generated from its vertex axes.

    The closure (breadth-first products) of two 72° rotations: about ``z`` (the poles) and about the
    upper-ring vertex ``U(0)`` (atlas pixel ``(0, 0, 0)``). Never a table for another icosahedron
    orientation: these map this grid's vertices onto themselves.

    Returns
    -------
    R : (60, 3, 3) float64 array
        ``R[0]`` is the identity; the order is deterministic (read-only).

    Examples
    --------
    >>> import numpy as np
    >>> R = rotation_matrices()
    >>> R.shape, bool(np.allclose(R[0], np.eye(3)))
    ((60, 3, 3), True)
    """
    V0, _ = icosphere(0)
    gens = [_axis_rotation(V0[10], 2 * np.pi / 5), _axis_rotation(V0[0], 2 * np.pi / 5)]
    group = [np.eye(3)]
    seen = {tuple(np.round(np.eye(3), 8).ravel())}
    frontier = [np.eye(3)]
    while frontier:
        nxt = []
        for M in frontier:
            for G in gens:
                P = G @ M
                key = tuple(np.round(P, 8).ravel())
                if key not in seen:
                    seen.add(key)
                    group.append(P)
                    nxt.append(P)
        frontier = nxt
    R = np.stack(group)
    # re-orthonormalise (polar factor) to remove the rounding of long products
    U, _, Vt = np.linalg.svd(R)
    return readonly(U @ Vt)


_EVEN_TO_DIR = {(1, 0): 2, (0, 1): 0, (1, 1): 1}  # midpoint offset -> lattice direction number


def _geometric_gauge(V: np.ndarray, L: np.ndarray, R: np.ndarray, p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Slow path: gauge of pixels ``p`` (rotation ``R`` each) by comparing 3-D directions."""
    d = np.einsum("kij,kj->ki", R, V[L[p, 0]] - V[p])  # image of the +w edge
    cand = V[L[q]] - V[q][:, None, :]  # (k, 6, 3) lattice edges at the image pixel
    return np.einsum("ki,kji->kj", d, cand).argmax(axis=1)


@lru_cache(maxsize=None)
def _perm_gauge(r: int) -> tuple[np.ndarray, np.ndarray]:
    """Vertex permutation and gauge shift at level r, built level by level from the 12 vertices."""
    Rm = rotation_matrices()
    V, _ = icosphere(r)
    if r == 0:
        RV = np.einsum("gij,nj->gni", Rm, V)  # (60, 12, 3)
        d = np.linalg.norm(RV[:, :, None, :] - V[None, None], axis=-1)
        perm = d.argmin(axis=2)
        if not np.all(np.take_along_axis(d, perm[..., None], 2) < 1e-9):
            raise InternalError("rotation group does not map the icosahedron onto itself")
        return readonly(perm.astype(np.int32)), readonly(np.zeros((60, 12), dtype=np.int8))
    P_c, D_c = _perm_gauge(r - 1)  # int32 / int8 internally: this is memory-bound work
    C, H, W = atlas_shape(r)
    Hc, Wc = H // 2, W // 2
    n_pix_c = C * Hc * Wc
    up = coarsen_index(r).astype(np.int32)
    index_c, _ = padded_index(r - 1)
    index_f, shift_f = padded_index(r)
    index_flat, shift_flat = index_f.ravel().astype(np.int32), shift_f.ravel().astype(np.int8)
    vtp_c = vertex_to_pixel(r - 1)
    perm = np.zeros((60, C * H * W + 2), dtype=np.int32)
    gauge = np.zeros((60, C * H * W + 2), dtype=np.int8)
    perm[:, up] = up[P_c]
    gauge[:, up] = D_c
    pent_c = pentagon_mask(r - 1)[:n_pix_c]
    p = np.flatnonzero(~pent_c)  # ordinary coarse pixels: exact lattice transport
    # flat position of 2·v in the padded fine atlas for every coarse pixel v; offsets of the 6 directions
    q2_of = ((vtp_c[:n_pix_c, 0] * (H + 2) + 2 * vtp_c[:n_pix_c, 1] + 1) * (W + 2)
             + 2 * vtp_c[:n_pix_c, 2] + 1).astype(np.int32)
    q2 = q2_of[P_c[:, p]]  # (60, k); images of ordinary pixels are ordinary pixels
    step = (LATTICE_DIRECTIONS[:, 0] * (W + 2) + LATTICE_DIRECTIONS[:, 1]).astype(np.int32)
    Dp = D_c[:, p]
    fine = np.arange(C * H * W, dtype=np.int64).reshape(C, H, W)
    pc, ph, pw = vtp_c[p, 0], vtp_c[p, 1], vtp_c[p, 2]
    pp = np.flatnonzero(pent_c)
    slow_m, slow_a, slow_b = [], [], []
    for (dh, dw), j0 in _EVEN_TO_DIR.items():
        m = fine[pc, 2 * ph + dh, 2 * pw + dw]  # the new vertex between p and p + (dh, dw)
        flat = q2 + step[(j0 + Dp) % 6]  # its image: seen from q, direction j0 + Δ(p) in q's chart
        perm[:, m] = index_flat[flat]
        gauge[:, m] = (Dp - shift_flat[flat]) % 6
        # midpoints next to a coarse pentagon: resolved geometrically below
        slow_m.append(fine[vtp_c[pp, 0], 2 * vtp_c[pp, 1] + dh, 2 * vtp_c[pp, 2] + dw])
        slow_a.append(pp)
        slow_b.append(index_c[vtp_c[pp, 0], vtp_c[pp, 1] + 1 + dh, vtp_c[pp, 2] + 1 + dw])
    slow_m, slow_a, slow_b = np.concatenate(slow_m), np.concatenate(slow_a), np.concatenate(slow_b)
    # the image of such a midpoint is the midpoint of the image edge: find that edge among fine vertices
    ga, gb = up[P_c[:, slow_a]], up[P_c[:, slow_b]]  # (60, s) fine ids of the image endpoints
    Vm = 0.5 * (V[ga] + V[gb])
    Vm /= np.linalg.norm(Vm, axis=-1, keepdims=True)
    N_f = neighbors(r)
    cand = N_f[ga]  # (60, s, 6): the image midpoint is a neighbour of the image endpoint
    dist = np.linalg.norm(V[np.where(cand >= 0, cand, 0)] - Vm[..., None, :], axis=-1)
    dist = np.where(cand >= 0, dist, np.inf)
    img = np.take_along_axis(cand, dist.argmin(-1)[..., None], -1)[..., 0]
    perm[:, slow_m] = img
    g_idx = np.repeat(np.arange(60), len(slow_m))
    slow_gauge = _geometric_gauge(V, lattice_neighbors(r), Rm[g_idx], np.tile(slow_m, 60), img.ravel())
    gauge[:, slow_m] = slow_gauge.reshape(60, -1)
    gauge[:, pentagon_mask(r)] = 0
    return readonly(perm), readonly(gauge)


@lru_cache(maxsize=None)
def rotation_group(r: int) -> RotationGroup:
    """The 60 grid rotations with their vertex permutations and gauge shifts at level ``r``.

    Built level by level from the 12 icosahedron vertices: a rotation maps the midpoint of a coarse
    edge to the midpoint of the image edge, and carries lattice directions at a pixel ``p`` to those at
    its image rotated by the gauge shift of ``p`` (plus the seam shift of :func:`padded_index` where the
    image lies across a chart seam). Midpoints next to a pentagon are resolved geometrically.

    Parameters
    ----------
    r : int
        Subdivision level.

    Returns
    -------
    group : RotationGroup
        ``(matrices, perm, gauge)``, read-only.

    Examples
    --------
    >>> import numpy as np
    >>> from icosphere import icosphere
    >>> g = rotation_group(2)
    >>> V, _ = icosphere(2)
    >>> bool(np.allclose(V[g.perm[7]], V @ g.matrices[7].T))
    True
    """
    r = check_level(r)
    perm, gauge = _perm_gauge(r)
    return RotationGroup(rotation_matrices(), readonly(perm.astype(np.int64)), readonly(gauge.astype(np.int64)))
