"""Is a denoised mesh still the user's surface? Turned-over faces and displacements beyond the noise, measured.

The pipeline cannot denoise every closed genus-0 mesh well: an extremely anisotropic one (a sphere scaled
1000:1:1 is a needle 0.001 thick once normalised to a unit diagonal, thinner than the icosphere samples it) comes
back with faces turned over and thin sides moved by a large part of their width. :func:`fidelity` compares the
result with its input and says whether it may be trusted; it only reads both meshes.
"""

from __future__ import annotations

import numpy as np

from imdnet.errors import ImdnetError

__all__ = ["fidelity", "NOISE_FACTOR", "FACE_FACTOR", "THIN_FRACTION", "FLIP_FRACTION", "ANISOTROPY"]

#: The displacement bound allows this many standard deviations σ = b · (mean edge length) of the estimated noise
#: (denoising moved no vertex more than 4.5 σ on noisy real meshes and CAD parts, b = 0.1 to 0.5).
NOISE_FACTOR = 10.0
#: ... and at least this many median face heights (2 · area / longest edge): the floor for clean meshes, where b
#: is near 0 and the filter still moves vertices by part of a face (at most 2 heights, the "normals" transfer on
#: the 97K-face horse; the "guided" one at most 0.7).
FACE_FACTOR = 3.0
#: ... but never more than this fraction of the thinnest extent of the input (in its principal axes): a thin plate
#: has faces far wider than it is thick (the real meshes moved at most 0.09 of it: the sword at b = 0.3).
THIN_FRACTION = 0.25
#: Faces allowed to turn over beyond those the noise turned over in the input, as a fraction of all faces
#: (rounded down: none below 1000 faces).
FLIP_FRACTION = 1e-3
#: Principal-extent ratio from which the mesh is called anisotropic in the notes (and named as the likely cause
#: when the result is not trusted); the shared real meshes reach 28:1 (the sword).
ANISOTROPY = 50.0


def fidelity(V: np.ndarray, V_out: np.ndarray, F: np.ndarray, b: float) -> dict:
    """Compare a denoised mesh with its input: faces turned over, the largest displacement and its bound.

    A face is *turned over* when its output normal is more than 90° from its input normal and also from the
    input's local mean normal (the area-weighted normals of the input faces sharing a vertex with it): an input
    face that the noise turned against its neighbours, and that denoising turns back, does not count. The input's
    own such faces (input normal more than 90° from that local mean) are counted as ``flipped_input``.

    The result is trusted (``ok``) when at most ``flipped_input + floor(FLIP_FRACTION · m)`` faces turned over and
    no vertex moved more than ``min(max(NOISE_FACTOR · σ, FACE_FACTOR · h), THIN_FRACTION · t)``: σ = b · the mean
    edge length (the noise's standard deviation, :func:`imdnet.noise.gaussian_normal_noise`), h the median face
    height, t the input's thinnest principal extent.

    Parameters
    ----------
    V : (n, 3) float array
        The input's vertices.
    V_out : (n, 3) float array
        The result's vertices (same indexing, same faces).
    F : (m, 3) int array
        Faces of both, consistently oriented.
    b : float
        The input's noise level (:func:`imdnet.guided.estimate_noise`), ``>= 0``.

    Returns
    -------
    report : dict
        ``ok`` (bool), ``problem`` (a sentence saying what failed, None when ok), ``flipped``, ``flipped_input``,
        ``flips_allowed`` (ints), ``max_displacement`` and ``displacement_bound`` (in the units of ``V``),
        ``noise_sigma``, ``face_height``, ``thinnest`` (the bound's three ingredients, same units), ``anisotropy``
        (longest / thinnest principal extent) and ``faces``.

    Examples
    --------
    >>> import icosphere
    >>> V, F = icosphere.icosphere(3)
    >>> fidelity(V, 1.001 * V, F, 0.0)["ok"]
    True
    >>> W = V.copy()
    >>> W[0] *= -1  # one vertex pushed through the sphere to the other side
    >>> bad = fidelity(V, W, F, 0.0)
    >>> bad["ok"], bad["flipped"], round(bad["max_displacement"], 3), round(bad["displacement_bound"], 3)
    (False, 5, 2.0, 0.353)
    >>> bad["problem"].split(" (")[0]
    '5 of 1280 faces turned over'
    """
    from sphparam.mesh import face_adjacency, face_cross, mean_edge_length, per_face_normals

    V = np.asarray(V, dtype=np.float64)
    V_out = np.asarray(V_out, dtype=np.float64)
    F = np.asarray(F, dtype=np.int64)
    if V_out.shape != V.shape:
        raise ImdnetError(f"V_out must have V's shape {V.shape}, got {V_out.shape}")
    if not (np.isfinite(b) and b >= 0):
        raise ImdnetError(f"b must be a finite noise level >= 0, got {b!r}")
    m = len(F)
    N_in = per_face_normals(V, F)  # (m, 3)
    N_out = per_face_normals(V_out, F)
    cross = face_cross(V, F)  # (m, 3) 2 · area · unit normal
    ring = face_adjacency(F, len(V), "vertex") @ cross  # (m, 3) area-weighted local mean direction
    against_ring = np.einsum("ij,ij->i", N_in, ring) <= 0
    turned = (np.einsum("ij,ij->i", N_in, N_out) <= 0) & (np.einsum("ij,ij->i", ring, N_out) <= 0)
    flipped, flipped_input = int(turned.sum()), int(against_ring.sum())
    allowed = flipped_input + int(FLIP_FRACTION * m)

    sigma = float(b) * mean_edge_length(V, F)
    sides = np.stack([np.linalg.norm(V[F[:, (k + 1) % 3]] - V[F[:, k]], axis=1) for k in range(3)], axis=1)
    longest = sides.max(axis=1)
    area2 = np.linalg.norm(cross, axis=1)
    height = float(np.median(np.divide(area2, longest, out=np.zeros_like(area2), where=longest > 0)))
    used = np.unique(F)
    X = V[used] - V[used].mean(axis=0)
    axes = np.linalg.svd(X, full_matrices=False)[2]  # (3, 3) principal directions
    extent = np.ptp(X @ axes.T, axis=0)  # (3,) longest first
    thinnest = float(extent.min())
    anisotropy = float(extent.max() / thinnest) if thinnest > 0 else float("inf")
    bound = min(max(NOISE_FACTOR * sigma, FACE_FACTOR * height), THIN_FRACTION * thinnest)
    moved = float(np.linalg.norm(V_out[used] - V[used], axis=1).max())

    problems = []
    if flipped > allowed:
        problems.append(f"{flipped} of {m} faces turned over (at most {allowed} allowed: {flipped_input} that the "
                        "noise had turned in the input + 1 in 1000)")
    if moved > bound:
        problems.append(f"a vertex moved {moved:.3g}, beyond the bound {bound:.3g} (the larger of "
                        f"{NOISE_FACTOR:g} × the estimated noise σ = {sigma:.3g} and {FACE_FACTOR:g} × the median "
                        f"face height {height:.3g}, at most {THIN_FRACTION:g} × the thinnest extent {thinnest:.3g})")
    problem = None
    if problems:
        problem = "; ".join(problems)
        if anisotropy >= ANISOTROPY:
            problem += (f"; the mesh is {anisotropy:.0f}:1 anisotropic (thinnest extent {thinnest:.3g}, longest "
                        f"{extent.max():.3g}), thinner than the icosphere samples once scaled to a unit diagonal")
    return {"ok": not problems, "problem": problem, "flipped": flipped, "flipped_input": flipped_input,
            "flips_allowed": allowed, "max_displacement": moved, "displacement_bound": bound, "noise_sigma": sigma,
            "face_height": height, "thinnest": thinnest, "anisotropy": anisotropy, "faces": m}
