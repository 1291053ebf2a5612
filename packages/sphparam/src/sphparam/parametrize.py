"""`parametrize`: bijective spherical parametrization of a closed genus-0 mesh."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from . import _kernels as K
from ._sphere import face_areas, face_det, solid_angles
from .check import check_mesh
from .errors import InternalError, ParametrizationError, SphparamError
from .mesh import check_arrays, face_cross

__all__ = ["DEGREE_TOL", "METHODS", "check_sphere_map", "parametrize"]

#: The accepted values of ``method``.
METHODS = ("isometric", "conformal", "authalic", "dirichlet")

# per method: (wsd, warea, kpow). Face energy A·(wsd[0]·‖J‖² + wsd[1]·w_f·‖J⁻¹‖² + warea·area term), with
# w_f = the curvature weight of the face (``_stretch_weights``, exponent kpow; kpow = 0: w_f = 1)
_WEIGHTS = {
    "isometric": (np.array([0.05, 1.0]), 0.0, 1.0),
    "dirichlet": (np.array([1.0, 1.0]), 0.0, 0.0),
    "authalic": (np.array([0.1, 0.1]), 1.0, 0.0),
}
#: cap of the curvature weight: w in [1/cap, cap]
_CURV_CAP = 10.0

# ratio: global sweeps whenever #V grows by this factor; mid / final: sweeps per level / at the end;
# coarse_sweeps: sweeps per level while #V <= coarse (cheap, and coarse levels must be well converged:
# a crushed coarse region cannot be undone by single-vertex moves later); nlocal: steps of each
# newly inserted vertex
_EFFORT = {
    "normal": {"ratio": 1.3, "mid": 3, "final": 25, "nlocal": 3, "coarse": 1000, "coarse_sweeps": 20},
    "high": {"ratio": 1.15, "mid": 8, "final": 150, "nlocal": 5, "coarse": 3000, "coarse_sweeps": 50},
}

_TETRA = np.array([[1.0, 1.0, 1.0], [1.0, -1.0, -1.0], [-1.0, 1.0, -1.0], [-1.0, -1.0, 1.0]]) / math.sqrt(3.0)

#: Tolerance on ``|sum of solid angles - 4 pi|`` accepted by the final check.
DEGREE_TOL = 1e-8


def parametrize(
    V,
    F,
    method: str = "isometric",
    *,
    seed: int = 0,
    effort: str = "normal",
    progress: Callable[[str, float], None] | None = None,
) -> np.ndarray:
    """Map a closed genus-0 mesh bijectively onto the unit sphere.

    ``"isometric"`` (default), ``"dirichlet"`` and ``"authalic"`` use a coarse-to-fine hierarchy:
    half-edge collapses (QEM order, rounds of independent vertices, link condition, 3-D fold check)
    down to a tetrahedron, which is put on the sphere; the collapses are undone one at a time, each
    new vertex placed inside the wedge of its parent (always feasible) and improved by a few
    line-search steps; whenever the vertex count has grown by 1.3× (``effort="high"``: 1.15×) all
    vertices take Gauss-Seidel sweeps of per-vertex projected-Newton steps in the tangent plane.
    Each move is accepted only if every incident face keeps ``det[S_a, S_b, S_c] > 1e-15``; as
    ``det`` is affine along the move, no face ever folds and the degree stays 1. The energies, per
    face of rest area ``A``, with ``J`` the surface-to-sphere Jacobian measured with the spherical
    (not chordal) triangle area and both surfaces rescaled to area 4π per level, plus barriers
    against edges near 180° and triangles near a hemisphere:

    - ``"dirichlet"``: the symmetric Dirichlet energy ``A (‖J‖² + ‖J⁻¹‖²)`` (quasi-isometric, AHSP-like);
    - ``"isometric"``: a sampling-aware quasi-isometric energy ``A (0.05 ‖J‖² + w ‖J⁻¹‖²)``: mostly the
      stretch ``‖J⁻¹‖²`` of the sphere-to-surface map (Praun–Hoppe's L2 stretch, which bounds how far
      apart a uniform sphere sampling lands on the surface), weighted by the surface's curvature
      ``w = clip(κ / mean κ, 0.1, 10)`` (``κ = sqrt(κ1² + κ2²)``), so curved parts get more sphere area
      than flat ones — the error of a linear resampling is ``~ h² κ``, so a remeshing through this map is
      closer to the surface than one through the Dirichlet map (``bench/bench_remesh.py`` measures it);
    - ``"authalic"``: a symmetric area term plus 0.1 × the Dirichlet energy.

    If an insertion gets stuck (never seen on the test meshes), the whole hierarchy is redone once
    with ``effort="high"``.
    ``"conformal"`` is the FLASH-style linear conformal map with Möbius centring
    (:func:`sphparam.conformal.conformal_map`); it has no bijectivity guarantee, so it raises when
    it folds.

    Parameters
    ----------
    V : (n, 3) float64 array
        Vertex positions of a closed genus-0 mesh.
    F : (m, 3) int64 array
        Triangles, counter-clockwise seen from outside.
    method : {"isometric", "conformal", "authalic", "dirichlet"}, optional
        Which distortion to minimise.
    seed : int, optional
        Breaks ties in the decimation order; the same seed gives an identical ``S``.
    effort : {"normal", "high"}, optional
        ``"high"`` uses a finer level spacing and about 4 × more sweeps.
    progress : callable, optional
        Called as ``progress(stage, fraction)`` with ``stage`` in ``{"decimate", "refine",
        "optimize", "done"}`` and ``fraction`` in [0, 1].

    Returns
    -------
    S : (n, 3) float64 array
        Unit vectors: the image of each vertex on the sphere. Every face has
        ``det[S_a, S_b, S_c] > 0`` and the solid angles sum to 4π (checked before returning).

    Raises
    ------
    MeshTopologyError
        If the mesh is not a single closed manifold of genus 0 (see :func:`sphparam.check_mesh`).
    ParametrizationError
        If no foldover-free map was found (for the hierarchical methods: a new vertex could not be
        placed even after a retry with ``effort="high"``, never seen on the test meshes;
        ``"conformal"``: the linear map folds, the folded map is in ``err.S``).
    SphparamError
        For an unknown ``method`` or ``effort`` (a ``ValueError``).
    InternalError
        If an internal invariant of the hierarchy breaks (a bug; never seen).

    Examples
    --------
    >>> import igl
    >>> V, F = igl.icosahedron()
    >>> S = parametrize(V, F)
    >>> bool(np.allclose(np.linalg.norm(S, axis=1), 1.0))
    True
    """
    if method not in METHODS:
        raise SphparamError(f"method must be one of {METHODS}, got {method!r}")
    if effort not in _EFFORT:
        raise SphparamError(f"effort must be one of {tuple(_EFFORT)}, got {effort!r}")
    V, F = check_arrays(V, F)
    check_mesh(V, F)
    if method == "conformal":
        from .conformal import conformal_map

        S = conformal_map(V, F)
    else:
        wsd, warea, kpow = _WEIGHTS[method]
        try:
            S = _hierarchical(V, F, wsd, warea, kpow, seed, _EFFORT[effort], progress)
        except ParametrizationError:
            if effort == "high":
                raise
            # a stuck insertion comes from an under-converged coarse level: redo it more carefully
            S = _hierarchical(V, F, wsd, warea, kpow, seed, _EFFORT["high"], progress)
    S = check_sphere_map(S, F)
    if progress is not None:
        progress("done", 1.0)
    return S


def check_sphere_map(S, F) -> np.ndarray:
    """Return ``S`` renormalised after checking that it is a bijective map onto the sphere.

    Parameters
    ----------
    S : (n, 3) float64 array
        Candidate map.
    F : (m, 3) int64 array
        Triangles.

    Returns
    -------
    S : (n, 3) float64 array
        Unit-norm copy of the input.

    Raises
    ------
    ParametrizationError
        If a coordinate is not finite, a face has ``det <= 0`` or the solid angles do not sum to
        4π within ``DEGREE_TOL`` (a branched covering).

    Examples
    --------
    >>> import igl
    >>> V, F = igl.icosahedron()
    >>> S = check_sphere_map(V, F)
    """
    S = np.array(S, dtype=np.float64, order="C")
    F = np.asarray(F, dtype=np.int64)
    if not np.isfinite(S).all():
        raise ParametrizationError("map has non-finite coordinates", S=S)
    S /= np.linalg.norm(S, axis=1, keepdims=True)
    flips = int((face_det(S, F) <= 0).sum())
    if flips:
        raise ParametrizationError(f"map folds: {flips} faces with det <= 0", S=S, flips=flips)
    err = abs(float(solid_angles(S, F).sum()) - 4.0 * math.pi)
    if err >= DEGREE_TOL:
        raise ParametrizationError(f"map is not of degree 1: |sum of solid angles - 4 pi| = {err:.3g}", S=S, flips=0)
    return S


def _vertex_faces(F: np.ndarray, n: int, cap: int):
    flat = F.reshape(-1)
    order = np.argsort(flat, kind="stable")
    counts = np.bincount(flat, minlength=n)
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    slot = np.arange(flat.size) - np.repeat(starts, counts)
    vf = np.full((n, cap), -1, dtype=np.int64)
    vf[flat[order], slot] = order // 3
    return vf, counts.astype(np.int64)


def _quadrics(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    nrm = face_cross(V, F)
    dbl = np.linalg.norm(nrm, axis=1)
    nrm = nrm / dbl[:, None]
    plane = np.concatenate([nrm, -np.einsum("ij,ij->i", nrm, V[F[:, 0]])[:, None]], axis=1)
    Kf = 0.5 * dbl[:, None, None] * plane[:, :, None] * plane[:, None, :]
    Q = np.zeros((V.shape[0], 4, 4))
    for j in range(3):
        np.add.at(Q, F[:, j], Kf)
    return Q


def _decimate(V, F, seed):
    """Run the decimation, growing the buffers when needed. Returns the hierarchy state."""
    n = V.shape[0]
    maxdeg = int(np.bincount(F.reshape(-1), minlength=n).max())
    cap = max(48, maxdeg + 24)
    nmod = 8 * n + 64
    order0 = np.random.default_rng(seed).permutation(n).astype(np.int64)
    area_tol = 1e-12 * float(face_areas(V, F).sum())
    while True:
        Fw = F.copy()
        vf, nvf = _vertex_faces(F, n, cap)
        Q = _quadrics(V, F)
        rec = np.zeros((n, 4), dtype=np.int64)
        rec_start = np.zeros(n + 1, dtype=np.int64)
        mod_face = np.zeros(nmod, dtype=np.int64)
        mod_corner = np.zeros(nmod, dtype=np.int64)
        round_end = np.zeros(n, dtype=np.int64)
        status, nrec, _ = K.decimate(
            V, Fw, vf, nvf, Q, order0, cap, area_tol, rec, rec_start, mod_face, mod_corner, round_end
        )
        if status == 0:
            return Fw, vf, nvf, rec[:nrec], rec_start[: nrec + 1], mod_face, mod_corner
        if status == 2:
            nmod *= 2
        elif cap < 1024:
            cap *= 2  # stuck: maybe only because of the valence cap
        else:
            raise ParametrizationError(f"decimation got stuck at {n - nrec} vertices")


def _hierarchical(V, F, wsd, warea, kpow, seed, eff, progress):
    n, m = V.shape[0], F.shape[0]
    A = face_areas(V, F)
    Vn = np.ascontiguousarray((V - V.mean(axis=0)) * math.sqrt(4.0 * math.pi / A.sum()))
    if progress is not None:
        progress("decimate", 0.0)
    Fw, vf, nvf, rec, rec_start, mod_face, mod_corner = _decimate(Vn, F, seed)
    nrec = rec.shape[0]
    alive_f = np.ones(m, dtype=bool)
    alive_f[rec[:, 2]] = False
    alive_f[rec[:, 3]] = False
    alive_v = nvf > 0
    base = np.flatnonzero(alive_v)
    S = np.zeros((n, 3))
    S[base] = _TETRA
    f0 = int(np.flatnonzero(alive_f)[0])
    if face_det(S, Fw[f0 : f0 + 1])[0] < 0:
        S[base[[0, 1]]] = S[base[[1, 0]]]
    rest = np.zeros((m, 5))
    vw = _stretch_weights(Vn, F, kpow)
    area_level = np.array([K.rest_all(Vn, Fw, alive_f, rest, vw)])
    tau = np.full(n, 0.25)
    if progress is not None:
        progress("refine", 0.0)
    k_hi = nrec
    nv = 4
    while k_hi > 0:
        target = max(nv + 1, int(math.ceil(nv * eff["ratio"])))
        k_lo = max(0, k_hi - (target - nv))
        k2 = 4.0 * math.pi / area_level[0]
        bad = K.insert_range(
            k_hi, k_lo, Vn, S, Fw, vf, nvf, alive_f, alive_v, rest, rec, rec_start, mod_face, mod_corner,
            wsd, warea, k2, tau, area_level, eff["nlocal"], vw,
        )
        if bad >= 0:
            raise ParametrizationError(f"could not place vertex {int(rec[bad, 0])} in the wedge of its parent")
        nv += k_hi - k_lo
        k_hi = k_lo
        k2 = 4.0 * math.pi / area_level[0]
        nsweep = eff["mid"] if nv > eff["coarse"] else eff["coarse_sweeps"]
        K.sweeps(nsweep, S, Fw, vf, nvf, alive_v, rest, wsd, warea, k2, tau, _tol(nv))
        if progress is not None:
            progress("refine", 1.0 - k_hi / max(nrec, 1))
    if progress is not None:
        progress("optimize", 0.0)
    k2 = 4.0 * math.pi / area_level[0]
    K.sweeps(eff["final"], S, Fw, vf, nvf, alive_v, rest, wsd, warea, k2, tau, _tol(n))
    if progress is not None:
        progress("optimize", 1.0)
    if not np.array_equal(Fw, F):  # pragma: no cover - internal invariant
        raise InternalError("sphparam.parametrize: refinement did not restore the connectivity")
    return S


def _stretch_weights(V, F, power: float) -> np.ndarray:
    """Per-vertex weight of the stretch term, ``clip((κ / mean κ)^power, 1/cap, cap)``.

    ``κ = sqrt(κ1² + κ2²) = sqrt(4H² − 2K)`` (cotangent mean curvature, angle-defect Gaussian curvature, both
    per Voronoi area), averaged over each vertex and its one-ring; ``mean κ`` is area-weighted. All ones when
    ``power == 0`` or the surface is flat.
    """
    p = float(power)
    n = len(V)
    if p == 0.0:
        return np.ones(n)
    import igl
    import scipy.sparse as sp

    L = igl.cotmatrix(V, F)
    M = igl.massmatrix(V, F, igl.MASSMATRIX_TYPE_VORONOI)
    m = np.maximum(M.diagonal(), 1e-300)
    Hn = (L @ V) / m[:, None]
    H2 = 0.25 * (Hn**2).sum(axis=1)
    K = np.asarray(igl.gaussian_curvature(V, F)) / m
    kap = np.sqrt(np.maximum(4.0 * H2 - 2.0 * K, 0.0))
    kap = np.nan_to_num(kap, nan=0.0, posinf=0.0)
    # one ring average, to tame single-vertex spikes
    A = sp.coo_matrix((np.ones(3 * len(F)), (F.ravel(), np.roll(F, 1, axis=1).ravel())), shape=(n, n)).tocsr()
    A = A + A.T + sp.identity(n)
    kap = (A @ kap) / np.asarray(A.sum(axis=1)).ravel()
    med = float((kap * m).sum() / m.sum())  # area-weighted mean
    if not med > 0:
        return np.ones(n)
    return np.clip((kap / med) ** p, 1.0 / _CURV_CAP, _CURV_CAP)


def _tol(nv: int) -> float:
    """Active-set threshold: 1e-3 of the mean edge of an equilateral mesh of the sphere with nv vertices."""
    m = max(2 * nv - 4, 4)
    return 1e-3 * math.sqrt(16.0 * math.pi / (math.sqrt(3.0) * m))
