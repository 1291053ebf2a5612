r"""Network-guided normal filtering: the denoised mesh made at the user's own resolution, steered by the network.

The network sees the mesh resampled on the icosphere; its normal field has the icosphere's resolution. The
``"guided"`` transfer of :func:`imdnet.pipeline.denoise_mesh` therefore does not copy that field onto the user's mesh:
it filters the user's *own* face normals, and the network only decides which neighbours belong to the same smooth
piece (a joint range term on its field, beside the bilateral term on the current normals) and referees the
result (:func:`refereed_filter`). How strongly to filter follows from the noise measured on the input itself
(:func:`estimate_noise`, :func:`strength`), and the filter stops once the vertices have moved about that noise.

Examples
--------
>>> import icosphere
>>> from imdnet.metrics import angular_error
>>> from imdnet.noise import gaussian_normal_noise
>>> V, F = icosphere.icosphere(3)
>>> W = gaussian_normal_noise(V, F, 0.3, seed=0)
>>> b = estimate_noise(W, F)
>>> bool(0.2 < b < 0.4)
True
>>> out = guided_filter(W, F, per_face_normals(V, F), **strength(b), noise=b)  # clean normals as guidance
>>> bool(angular_error(out.vertices, V, F) < 0.2 * angular_error(W, V, F))
True
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba as nb
import numpy as np
from scipy import sparse

from imdnet.baselines._checks import check_iterations, check_positive
from imdnet.baselines.guided import _guidance_normals, _patches
from imdnet.errors import ImdnetError
from sphparam.mesh import (
    check_arrays,
    doublearea,
    face_adjacency,
    face_centroids,
    mean_adjacent_distance,
    normalize_rows,
    per_face_normals,
    per_vertex_normals,
    vertex_adjacency,
    vertex_update,
)

__all__ = ["face_guidance", "estimate_noise", "offset_ratio", "strength", "guided_filter", "refereed_filter",
           "adaptive_filter", "median_dihedral", "Filtered", "STRENGTH_TABLE", "CREASE_ANGLE", "CHECKPOINTS",
           "PATCH_EVERY", "SIGMA_N_MIN", "VERTEX_TOL", "MAX_VERTEX_ITERS"]

#: The rules of :func:`strength`, one table per kind of surface: rows ``(b, sigma_n, decay, sigma_g, sigma_p,
#: normal_iters, rounds, stop, polish_sigma_n, polish_iters)``, interpolated in ``b`` (clamped at both ends; the
#: widths through ``1 / width²`` and ``stop`` through ``1 / stop``, so that a term fades out towards a row where
#: it is ``inf``; the counts rounded); ``stop`` is the stopping rule's ratio (``inf``: no stopping rule).
#: ``"crease"``: piecewise smooth parts with sharp creases (CAD): narrow constant widths at low noise, patch
#: guidance at high noise (with a wide range term on the network's field), then a polish with a constant narrow
#: width. ``"smooth"``: scans and organic shapes: wide widths that narrow, stopped once the vertices have moved
#: about the noise.
#: :func:`adaptive_filter` picks the table from the result. Calibrated with ``experiments/calibrate_guided.py`` on
#: shapes that no evaluation uses (4 shared training meshes, procedural CAD parts, 10 real CAD parts of the
#: training split).
STRENGTH_TABLE = {
    "crease": np.array([
        [0.1, 0.25, 1.0, 0.3, np.inf, 20, 2, 1.0, 0.3, 0],
        [0.2, 0.25, 1.0, 0.3, np.inf, 20, 2, 1.0, 0.3, 0],
        [0.5, np.inf, 1.0, 0.5, 0.25, 20, 2, np.inf, 0.3, 12],
    ]),
    "smooth": np.array([
        [0.1, 0.7, 0.90, 0.25, np.inf, 64, 1, 0.95, np.inf, 0],
        [0.2, 0.5, 0.95, np.inf, np.inf, 32, 2, 0.95, np.inf, 0],
        [0.3, 0.5, 0.95, np.inf, np.inf, 32, 3, 0.90, np.inf, 0],
        [0.5, 0.7, 0.90, np.inf, np.inf, 16, 2, 0.95, np.inf, 0],
    ]),
}
#: :func:`adaptive_filter` treats a mesh as smooth when the median angle between the normals of edge-adjacent
#: faces of its "crease" result exceeds this many degrees (a CAD part's result is flat almost everywhere).
CREASE_ANGLE = 1.8
#: The narrowest range width on the normals that :func:`guided_filter`'s schedule narrows a wider start down to.
SIGMA_N_MIN = 0.3
#: :func:`guided_filter` recomputes its patch guidance (``sigma_p``) every this many normal iterations.
PATCH_EVERY = 4
#: The vertex update stops when no vertex moves more than this fraction of the mean edge length ...
VERTEX_TOL = 1e-4
#: ... or after this many iterations.
MAX_VERTEX_ITERS = 20


def face_guidance(S: np.ndarray, F: np.ndarray, r: int, normals: np.ndarray) -> np.ndarray:
    """The network's normal field over each user face: the mean of the field at four points of its footprint.

    The field (unit normals at the icosphere vertices) is interpolated at the spherical images of the face's
    centroid and of the three points ``(4 v_k + v_0 + v_1 + v_2) / 6`` between it and the corners, and the four
    values are averaged: a face that spans several icosphere cells gets the field over its footprint rather
    than one sample.

    Parameters
    ----------
    S : (n, 3) float array
        Spherical map of the user's vertices (unit vectors).
    F : (m, 3) int array
        The user's faces.
    r : int
        Icosphere level of the field.
    normals : (N_v, 3) float array
        The field at the icosphere vertices (atlas order), e.g. the vertex normals of the network's output.

    Returns
    -------
    G : (m, 3) float64 array
        Unit vectors (a zero row where the field vanishes over the face).

    Examples
    --------
    >>> import icosphere
    >>> V, F = icosphere.icosphere(3)
    >>> C, _ = icosphere.icosphere(2)
    >>> G = face_guidance(V, F, 2, C)  # the sphere's own normals: each face gets its outward direction
    >>> bool(np.all((G * per_face_normals(V, F)).sum(axis=1) > 0.99))
    True
    """
    from sphparam.transfer import transfer_back

    S = np.asarray(S, dtype=np.float64)
    P = S[np.asarray(F)]  # (m, 3, 3)
    total = P.sum(axis=1)
    points = [total / 3.0] + [(4.0 * P[:, k] + total) / 6.0 for k in range(3)]
    G = sum(transfer_back(int(r), normalize_rows(p), normals) for p in points)
    return normalize_rows(G)


def estimate_noise(V: np.ndarray, F: np.ndarray) -> float:
    r"""The noise level ``b`` of a mesh, estimated from the mesh alone (σ = b · mean edge length).

    Each vertex's offset from the mean of its neighbours along its vertex normal has a smooth part (the
    surface's curvature, similar at neighbouring vertices) and the noise (independent from vertex to vertex);
    the offset minus the mean offset of the neighbours keeps mostly the noise. Its median magnitude (robust to
    creases and corners) over the mean edge length (edges projected onto the tangent plane, so that the noise does
    not lengthen them) is mapped to ``b`` by a calibrated monotone curve (:func:`offset_ratio`).

    Parameters
    ----------
    V : (n, 3) float array
    F : (m, 3) int array
        A triangle mesh.

    Returns
    -------
    b : float
        ``>= 0``. Near 0 on a clean, finely tessellated mesh; coarse tessellations of curved surfaces and detail at
        the scale of the edges read as some noise.

    Examples
    --------
    >>> import icosphere
    >>> from imdnet.noise import gaussian_normal_noise
    >>> V, F = icosphere.icosphere(4)
    >>> round(estimate_noise(gaussian_normal_noise(V, F, 0.2, seed=1), F), 1)
    0.2
    """
    return float(np.interp(offset_ratio(V, F), *_NOISE_CURVE))


def offset_ratio(V: np.ndarray, F: np.ndarray) -> float:
    """What :func:`estimate_noise` measures: the median over the vertices of the offset from the neighbours' mean
    along the vertex normal, minus the neighbours' mean of that offset, over the mean tangential edge length
    (0 for a mesh without edges).

    Examples
    --------
    >>> import icosphere
    >>> bool(offset_ratio(*icosphere.icosphere(4)) < 0.01)  # a clean sphere: its curvature cancels
    True
    """
    V, F = check_arrays(V, F)
    A = vertex_adjacency(F, len(V))
    deg = np.asarray(A.sum(axis=1)).ravel()
    used = deg > 0
    if not used.any():
        return 0.0
    inv = np.divide(1.0, deg, out=np.zeros_like(deg), where=used)
    Nv = per_vertex_normals(V, F)
    along = np.einsum("ij,ij->i", V - (A @ V) * inv[:, None], Nv)  # (n,) signed offset along the normal
    noise = np.abs(along - (A @ along) * inv)[used]
    i, j = sparse.triu(A).nonzero()
    e = V[j] - V[i]
    nb = normalize_rows(Nv[i] + Nv[j])
    length = float(np.linalg.norm(e - np.einsum("ij,ij->i", e, nb)[:, None] * nb, axis=1).mean())
    return float(np.median(noise) / length) if length > 0 else 0.0


#: ``estimate_noise``'s curve: :func:`offset_ratio` of noisy copies (first row) at the noise levels of the second
#: row, the mean of two procedural CAD parts (``experiments/calibrate_guided.py``); linear beyond the last point.
_NOISE_CURVE = (np.array([0.0, 0.049, 0.094, 0.183, 0.2615, 0.396, 0.4965, 1.4]),
                np.array([0.0, 0.05, 0.1, 0.2, 0.3, 0.5, 0.7, 2.0]))


def strength(b: float, content: str = "crease") -> dict:
    """The filter parameters for noise level ``b`` and a kind of surface: :data:`STRENGTH_TABLE` interpolated.

    Parameters
    ----------
    b : float
        Noise level (e.g. :func:`estimate_noise` of the input), ``>= 0``.
    content : {"crease", "smooth"}
        Which table (see :data:`STRENGTH_TABLE`).

    Returns
    -------
    params : dict
        ``sigma_n``, ``decay``, ``sigma_g``, ``sigma_p``, ``stop``, ``polish_sigma_n`` (floats),
        ``normal_iters``, ``rounds`` and ``polish_iters`` (ints): keyword arguments of :func:`guided_filter` (give
        ``noise`` with them for the stopping rule).

    Examples
    --------
    >>> sorted(strength(0.1))
    ['decay', 'normal_iters', 'polish_iters', 'polish_sigma_n', 'rounds', 'sigma_g', 'sigma_n', 'sigma_p', 'stop']
    >>> strength(0.5)["sigma_g"], strength(0.5)["sigma_p"]  # at high noise: patch guidance, a wide network term
    (0.5, 0.25)
    """
    if isinstance(b, bool) or not isinstance(b, (int, float, np.integer, np.floating)) or not np.isfinite(b) \
            or b < 0:
        raise ImdnetError(f"b must be a finite number >= 0, got {b!r}")
    if content not in STRENGTH_TABLE:
        raise ImdnetError(f"content must be one of {sorted(STRENGTH_TABLE)}, got {content!r}")
    T = STRENGTH_TABLE[content]

    def inverse(column, power):  # interpolated through 1 / x**power: 0 where the column is inf
        weight = float(np.interp(b, T[:, 0], 1.0 / T[:, column] ** power))
        return float(weight ** (-1.0 / power)) if weight > 0 else np.inf

    def count(column):
        return int(round(float(np.interp(b, T[:, 0], T[:, column]))))

    return {"sigma_n": inverse(1, 2), "decay": float(np.interp(b, T[:, 0], T[:, 2])), "sigma_g": inverse(3, 2),
            "sigma_p": inverse(4, 2), "normal_iters": count(5), "rounds": count(6), "stop": inverse(7, 1),
            "polish_sigma_n": inverse(8, 2), "polish_iters": count(9)}


def median_dihedral(V: np.ndarray, F: np.ndarray) -> float:
    """The median angle in degrees between the normals of edge-adjacent faces (0 for a mesh without such pairs).

    Examples
    --------
    >>> import icosphere
    >>> round(median_dihedral(*icosphere.icosphere(2)), 1)  # 320 faces on a sphere: about 11° apart
    10.6
    """
    V, F = check_arrays(V, F)
    i, j = sparse.triu(face_adjacency(F, len(V), "edge"), k=1).nonzero()
    if i.size == 0:
        return 0.0
    N = per_face_normals(V, F)
    return float(np.degrees(np.median(np.arccos(np.clip(np.einsum("ij,ij->i", N[i], N[j]), -1.0, 1.0)))))


#: Iterations after which :func:`guided_filter` checks its stopping rule (and always after the last).
CHECKPOINTS = (1, 2, 3, 4, 6, 8, 12, 16, 24, 32, 48, 64, 96, 128, 192, 256)


class Filtered(NamedTuple):
    """What :func:`guided_filter` returns."""

    vertices: np.ndarray  #: (n, 3) float64 array, the denoised positions in the input's vertex order
    normal_iters: int  #: normal iterations done over all rounds (fewer when the stopping rule ended the filter)
    residual: float  #: RMS displacement along the input's vertex normals / the noise σ (nan without ``noise``)
    refused: bool = False  #: :func:`refereed_filter` refused the filter's result and kept fewer iterations


def guided_filter(V: np.ndarray, F: np.ndarray, G: np.ndarray, *, sigma_n: float, sigma_g: float,
                  normal_iters: int, sigma_p: float = np.inf, decay: float = 1.0,
                  sigma_n_min: float = SIGMA_N_MIN, rounds: int = 1,
                  noise: float | None = None, stop: float | None = None, vertex_tol: float = VERTEX_TOL,
                  max_vertex_iters: int = MAX_VERTEX_ITERS, polish_sigma_n: float = np.inf,
                  polish_iters: int = 0) -> Filtered:
    r"""Filter the mesh's face normals with a guidance field, then move the vertices to them.

    Normal step, at most ``normal_iters`` times, over the vertex ring :math:`\mathcal R(i)` of each face
    *including the face itself* (centroids :math:`c` and areas :math:`A` of the input mesh, fixed):

    .. math:: n_i \leftarrow \mathrm{normalize}\Big(\sum_{j \in \mathcal R(i)} A_j\,
              e^{-\|c_i - c_j\|^2 / 2\sigma_c^2}\, e^{-\|g_i - g_j\|^2 / 2\sigma_g^2}\,
              e^{-\|n_i - n_j\|^2 / 2\sigma_{n,t}^2}\, n_j\Big)

    with :math:`\sigma_c` the mean centroid distance of edge-adjacent faces and
    :math:`\sigma_{n,t} = \max(\min(\sigma_n, \sigma_{n,\min}), \sigma_n \cdot \mathrm{decay}^t)` at iteration
    ``t``: wide first, to remove the noise, narrowing so that creases sharpen instead of rounding off. The
    guidance term only *separates* neighbours (where the field sees a crease that the noisy normals hide); it
    never pulls the result towards the field, so where the field is wrong or smooths a crease over, the bilateral
    term on the current normals still keeps the pieces apart. A constant guidance and ``decay = 1`` give the
    bilateral normal filter (with the central face). With a finite ``sigma_p`` the weights also get a term
    :math:`e^{-\|p_i - p_j\|^2 / 2\sigma_p^2}` on *patch guidance* normals :math:`p`, recomputed from the current
    normals every :data:`PATCH_EVERY` iterations as the guided normal filter does (Zhang et al. 2015; the
    guidance of :func:`imdnet.baselines.guided_normal_filter`): each face takes the area-weighted mean normal of
    the most consistent patch (vertex ring plus centre) among those of its ring. Strong noise hides creases from
    the bilateral term; the most consistent patch lies on one side of the crease and still sees it. The vertex
    update of Sun et al. 2007
    (:func:`sphparam.mesh.vertex_update`) then moves the vertices to the filtered normals, until no
    vertex moves more than ``vertex_tol`` × the mean edge length, at most ``max_vertex_iters`` times. With
    ``rounds > 1`` the whole filter runs again from the moved mesh (strong noise: the normals of the first
    result are far more consistent than the input's). With ``polish_iters > 0`` a last round follows: that many
    iterations with the constant width ``polish_sigma_n`` on the normals and no patch term, then the vertex
    update. Patch guidance finds the creases under strong noise but leaves each piece's normals a little rough (a
    face takes its best patch's mean, and neighbouring faces pick different patches); on its consistent result a
    narrow bilateral filter smooths the pieces without crossing the creases.

    **Stopping rule** (with ``noise`` and ``stop``): after the iterations of :data:`CHECKPOINTS` the vertices are
    updated and their RMS displacement along the input's vertex normals compared with the noise σ = ``noise`` ×
    the mean edge length; the filter ends at the first checkpoint (or the end of a round) where it reaches
    ``stop`` × σ. A denoiser should remove about the noise and no more (the discrepancy principle): a smooth
    surface with detail reaches it after few iterations, a piecewise-flat part, whose filtered normals converge,
    may never reach it.

    Parameters
    ----------
    V : (n, 3) float array
    F : (m, 3) int array
        A consistently oriented triangle mesh (the noisy input).
    G : (m, 3) float array
        Unit guidance normals, one per face (e.g. :func:`face_guidance`).
    sigma_n, sigma_g : float
        Range widths on the current normals (at the first iteration) and on the guidance, ``> 0`` (``inf``
        switches a term off).
    sigma_p : float
        Range width on the patch guidance normals, ``> 0``; ``inf`` (default) switches the term off.
    normal_iters : int
        The most normal filtering iterations, ``>= 0``.
    decay : float
        Factor of ``sigma_n`` per iteration, in ``(0, 1]``.
    sigma_n_min : float
        The narrowest width the schedule narrows ``sigma_n`` down to, ``> 0`` (a ``sigma_n`` below it stays
        constant).
    rounds : int
        How many times the whole filter (normal iterations, then the vertex update) runs, each round from the
        mesh the previous one made (its normals, centroids and areas; the guidance stays), ``>= 0``.
    noise : float, optional
        The input's noise level b (σ = b × mean edge length), for the stopping rule.
    stop : float, optional
        The stopping rule's ratio, ``> 0`` (both or neither of ``noise`` and ``stop``; ``inf``: the residual is
        reported, the filter never stops early).
    vertex_tol : float
        Convergence tolerance of the vertex update, ``> 0``.
    max_vertex_iters : int
        Its iteration cap, ``>= 0``.
    polish_sigma_n : float
        Range width on the normals of the polish round, ``> 0`` (``inf``: the plain spatial filter).
    polish_iters : int
        Normal iterations of the polish round, ``>= 0`` (0: no polish round).

    Returns
    -------
    Filtered
        ``(vertices, normal_iters, residual, refused)`` (``refused`` is always False here; ``normal_iters``
        counts the polish round's iterations too).

    Raises
    ------
    ValueError, TypeError
        On bad arrays or parameters (the message names the argument).

    Examples
    --------
    >>> import icosphere
    >>> V, F = icosphere.icosphere(2)
    >>> out = guided_filter(V, F, per_face_normals(V, F), sigma_n=0.3, sigma_g=0.3, normal_iters=0)
    >>> bool(np.allclose(out.vertices, V))  # no filtering: the vertex update keeps a mesh at its own normals
    True
    """
    X, F = check_arrays(V, F, copy=True)
    G = np.asarray(G, dtype=np.float64)
    if G.shape != F.shape:
        raise ImdnetError(f"G must be ({len(F)}, 3), one guidance normal per face, got {G.shape}")
    if not np.all(np.isfinite(G)):
        raise ImdnetError("G must be finite")
    sigma_n = np.inf if sigma_n == np.inf else check_positive(sigma_n, "sigma_n")
    sigma_g = np.inf if sigma_g == np.inf else check_positive(sigma_g, "sigma_g")
    sigma_p = np.inf if sigma_p == np.inf else check_positive(sigma_p, "sigma_p")
    sigma_n_min = check_positive(sigma_n_min, "sigma_n_min")
    floor = min(sigma_n, sigma_n_min)  # the schedule narrows down to the floor; a narrower start stays as it is
    decay = check_positive(decay, "decay")
    if decay > 1:
        raise ImdnetError(f"decay must be in (0, 1], got {decay}")
    normal_iters = check_iterations(normal_iters, "normal_iters")
    rounds = check_iterations(rounds, "rounds")
    vertex_tol = check_positive(vertex_tol, "vertex_tol")
    max_vertex_iters = check_iterations(max_vertex_iters, "max_vertex_iters")
    polish_sigma_n = np.inf if polish_sigma_n == np.inf else check_positive(polish_sigma_n, "polish_sigma_n")
    polish_iters = check_iterations(polish_iters, "polish_iters")
    if (noise is None) != (stop is None):
        raise ImdnetError("noise and stop must be given together (the stopping rule needs both)")
    if noise is not None:
        noise, stop = check_positive(noise, "noise"), np.inf if stop == np.inf else check_positive(stop, "stop")
    n = len(X)
    vertex_ring = face_adjacency(F, n, "vertex")
    ring = (vertex_ring + sparse.identity(len(F), format="csr")).tocsr()
    ring.sort_indices()
    cols = ring.indices.astype(np.int64)
    edge = face_adjacency(F, n, "edge")
    guidance = np.ones(len(cols))  # (nnz,)
    if sigma_g != np.inf:
        guidance = _gaussian_weights(ring.indptr, cols, guidance, G, 1.0 / sigma_g**2)
    if noise is not None:
        Nv = per_vertex_normals(X, F)
        i, j = vertex_adjacency(F, n).nonzero()
        sigma = noise * float(np.linalg.norm(X[i] - X[j], axis=1).mean())

    def residual(Y):
        return float(np.sqrt(np.mean(np.einsum("ij,ij->i", Y - X, Nv) ** 2)) / sigma) if noise else float("nan")

    def fixed_weights(Y):  # area × spatial × guidance term of each ring pair on the mesh Y; None: nothing to filter
        C = face_centroids(Y, F)
        sigma_c = mean_adjacent_distance(C, edge)
        if not np.isfinite(sigma_c) or sigma_c <= 0:  # no edge-adjacent faces: nothing to filter against
            return None
        areas = 0.5 * doublearea(Y, F)
        return areas, _gaussian_weights(ring.indptr, cols, areas[cols] * guidance, C, 1.0 / sigma_c**2)

    patches = None if sigma_p == np.inf else _patches(vertex_ring, edge)
    Y, done = X, 0
    for _ in range(rounds):
        N = per_face_normals(Y, F)  # (m, 3)
        terms = fixed_weights(Y)
        if terms is None:
            break
        areas, fixed = terms
        weights = fixed
        for t in range(normal_iters):
            width = sigma_n if sigma_n == np.inf else max(floor, sigma_n * decay**t)
            if patches is not None and t % PATCH_EVERY == 0:
                weights = _gaussian_weights(ring.indptr, cols, fixed, _guidance_normals(N, areas, patches),
                                         1.0 / sigma_p**2)
            N = _normal_step(ring.indptr, cols, weights, N, 0.0 if width == np.inf else 1.0 / width**2)
            done += 1
            if noise is not None and stop != np.inf and t + 1 in CHECKPOINTS and t + 1 < normal_iters:
                Z = vertex_update(Y, F, N, max_vertex_iters, tol=vertex_tol)
                ratio = residual(Z)
                if ratio >= stop:
                    return Filtered(Z, done, ratio)
        Y = vertex_update(Y, F, N, max_vertex_iters, tol=vertex_tol)
        if noise is not None and residual(Y) >= stop:
            return Filtered(Y, done, residual(Y))
    terms = fixed_weights(Y) if polish_iters > 0 else None
    if terms is not None:
        N = per_face_normals(Y, F)
        inv_width2 = 0.0 if polish_sigma_n == np.inf else 1.0 / polish_sigma_n**2
        for _ in range(polish_iters):
            N = _normal_step(ring.indptr, cols, terms[1], N, inv_width2)
        done += polish_iters
        Y = vertex_update(Y, F, N, max_vertex_iters, tol=vertex_tol)
    return Filtered(Y, done, residual(Y))


@nb.njit(cache=True)
def _gaussian_weights(indptr, cols, base, X, inv2):
    """``base_ij · exp(-|x_i - x_j|² · inv2 / 2)`` over the CSR pattern ``(indptr, cols)`` (``inv2 = 1 / σ²``): the
    spatial, guidance and patch terms of :func:`guided_filter`."""
    out = np.zeros_like(base)
    for i in range(len(indptr) - 1):
        for p in range(indptr[i], indptr[i + 1]):
            j = cols[p]
            d0, d1, d2 = X[i, 0] - X[j, 0], X[i, 1] - X[j, 1], X[i, 2] - X[j, 2]
            out[p] = base[p] * math.exp(-0.5 * (d0 * d0 + d1 * d1 + d2 * d2) * inv2)
    return out


@nb.njit(cache=True)
def _normal_step(indptr, cols, fixed, N, inv_width2):
    """One normal iteration: ``n_i <- normalize(sum_j fixed_ij exp((n_i·n_j - 1) / width²) n_j)`` over the CSR
    pattern ``(indptr, cols)`` (``exp(-|n_i - n_j|² / 2 width²)`` for unit normals; ``inv_width2 = 0`` drops
    the term); a face whose sum vanishes keeps its normal."""
    out = np.empty_like(N)
    for i in range(len(indptr) - 1):
        a0, a1, a2 = N[i, 0], N[i, 1], N[i, 2]
        s0 = s1 = s2 = 0.0
        for p in range(indptr[i], indptr[i + 1]):
            j = cols[p]
            b0, b1, b2 = N[j, 0], N[j, 1], N[j, 2]
            w = fixed[p]
            if inv_width2 != 0.0:
                w *= math.exp((a0 * b0 + a1 * b1 + a2 * b2 - 1.0) * inv_width2)
            s0 += w * b0
            s1 += w * b1
            s2 += w * b2
        norm = math.sqrt(s0 * s0 + s1 * s1 + s2 * s2)
        if norm > 0.0:
            out[i, 0], out[i, 1], out[i, 2] = s0 / norm, s1 / norm, s2 / norm
        else:
            out[i, 0], out[i, 1], out[i, 2] = a0, a1, a2
    return out


def _mean_angle(V: np.ndarray, F: np.ndarray, G: np.ndarray) -> float:
    """Mean angle (radians) between the face normals of ``(V, F)`` and ``G``."""
    return float(np.arccos(np.clip(np.einsum("ij,ij->i", per_face_normals(V, F), G), -1.0, 1.0)).mean())


def refereed_filter(V: np.ndarray, F: np.ndarray, G: np.ndarray, **params) -> Filtered:
    """:func:`guided_filter`, with the guidance as referee: a result farther from it than the input is refused.

    If the filtered mesh's face normals are farther from ``G`` on average than the input's, the filter has
    smoothed away more than the network's field allows (a coarse tessellation read as noise, or fine detail):
    of one round with the iterations done halved, quartered, ... down to 0 (the input's own normals), the
    result closest to ``G`` is taken.

    Parameters
    ----------
    V, F, G, **params
        As for :func:`guided_filter`.

    Returns
    -------
    Filtered
        As :func:`guided_filter`'s, with the iterations the referee kept (``refused`` set if it refused).

    Examples
    --------
    >>> import icosphere
    >>> from imdnet.noise import gaussian_normal_noise
    >>> V, F = icosphere.icosphere(3)
    >>> W = gaussian_normal_noise(V, F, 0.3, seed=0)
    >>> refereed_filter(W, F, per_face_normals(V, F), sigma_n=0.5, sigma_g=np.inf, normal_iters=15).normal_iters
    15
    """
    out = guided_filter(V, F, G, **params)
    limit = _mean_angle(np.asarray(V, dtype=np.float64), np.asarray(F), np.asarray(G, dtype=np.float64))
    if _mean_angle(out.vertices, F, G) <= limit:
        return out
    # weaker filters: one round, fewer iterations than the stopping rule chose, no stopping rule
    params = {**params, "noise": None, "stop": None, "rounds": 1, "polish_iters": 0}
    best = guided_filter(V, F, G, **{**params, "normal_iters": 0})
    k = min(out.normal_iters, params["normal_iters"]) // 2
    best_angle = limit
    while k > 0:
        cand = guided_filter(V, F, G, **{**params, "normal_iters": k})
        angle = _mean_angle(cand.vertices, F, G)
        if angle < best_angle:
            best, best_angle = cand, angle
        k //= 2
    return best._replace(refused=True)


def adaptive_filter(V: np.ndarray, F: np.ndarray, G: np.ndarray, b: float, max_vertex_iters: int = MAX_VERTEX_ITERS,
                    **overrides) -> tuple[Filtered, dict]:
    """The guided transfer's filter: the rule of noise level ``b`` for the kind of surface the mesh turns out to be.

    The mesh is filtered (:func:`refereed_filter`) with the ``"crease"`` rule of :func:`strength`; if the result is
    not flat almost everywhere (its :func:`median_dihedral` exceeds :data:`CREASE_ANGLE`: a scan or an organic
    shape, whose true normals turn at every edge), or if the referee refused it, it is filtered again from the
    input with the ``"smooth"`` rule.
    With ``b > 0`` the stopping rule uses ``b`` as the noise level.

    Parameters
    ----------
    V, F, G
        As for :func:`guided_filter`.
    b : float
        The noise level the filter is set for (e.g. :func:`estimate_noise` of the input), ``>= 0``.
    max_vertex_iters : int
        As for :func:`guided_filter`.
    **overrides
        Parameters of :func:`guided_filter` that replace the rule's (both rules').

    Returns
    -------
    filtered : Filtered
        The result kept.
    params : dict
        ``content`` (``"crease"`` or ``"smooth"``), ``crease_angle`` (the median angle of the crease result,
        degrees) and the parameters used.

    Examples
    --------
    >>> import icosphere
    >>> from imdnet.noise import gaussian_normal_noise
    >>> V, F = icosphere.icosphere(3)
    >>> W = gaussian_normal_noise(V, F, 0.2, seed=0)
    >>> adaptive_filter(W, F, per_face_normals(V, F), 0.2)[1]["content"]  # a sphere is smooth everywhere
    'smooth'
    """
    rule = {"noise": b} if b > 0 else {"noise": None, "stop": None}  # no noise measured: no stopping rule
    params = {**strength(b, "crease"), **overrides}
    out = refereed_filter(V, F, G, **{**params, **rule}, max_vertex_iters=max_vertex_iters)
    angle = median_dihedral(out.vertices, F)
    content = "crease"
    if angle > CREASE_ANGLE or out.refused:
        content = "smooth"
        params = {**strength(b, "smooth"), **overrides}
        out = refereed_filter(V, F, G, **{**params, **rule}, max_vertex_iters=max_vertex_iters)
    return out, {"content": content, "crease_angle": angle, **params}
