"""`distortion`: remesh-independent distortion measures of a spherical map."""

from __future__ import annotations

import math

import numpy as np

from ._sphere import face_areas, face_det, solid_angles
from .mesh import check_arrays, check_points, internal_angles

__all__ = ["distortion"]


def _wpercentile(x: np.ndarray, w: np.ndarray, q) -> np.ndarray:
    order = np.argsort(x)
    cw = np.cumsum(w[order])
    cw /= cw[-1]
    idx = np.searchsorted(cw, np.asarray(q) / 100.0).clip(0, len(x) - 1)
    return x[order][idx]


def _corner_angles_sphere(S: np.ndarray, F: np.ndarray) -> np.ndarray:
    out = np.zeros((F.shape[0], 3))
    for j in range(3):
        a, b, c = S[F[:, j]], S[F[:, (j + 1) % 3]], S[F[:, (j + 2) % 3]]
        tb = b - np.einsum("ij,ij->i", a, b)[:, None] * a
        tc = c - np.einsum("ij,ij->i", a, c)[:, None] * a
        out[:, j] = np.arctan2(np.linalg.norm(np.cross(tb, tc), axis=1), np.einsum("ij,ij->i", tb, tc))
    return out


def distortion(V, F, S) -> dict:
    """Distortion of a spherical map ``S`` of the surface ``(V, F)``, independent of any remeshing.

    The surface is scaled to total area 4π first. Per face, ``sigma = |Omega| / A`` is the ratio of
    spherical to (scaled) surface area and ``J`` the linear map from the surface triangle to the
    chord triangle of ``S`` rescaled to the spherical area ``|Omega|`` (same shape), so that
    ``||J||^2 (1 + 1 / sigma^2) >= 4`` with equality exactly for a similarity of ratio 1.
    Percentiles are weighted by surface area.

    Parameters
    ----------
    V : (n, 3) float64 array
        Surface vertex positions.
    F : (m, 3) int64 array
        Triangles.
    S : (n, 3) float64 array
        Spherical map (unit vectors).

    Returns
    -------
    report : dict
        ``flips`` (int): faces with ``det[S_a, S_b, S_c] <= 0``;
        ``degree_error`` (float): ``|sum Omega / 4 pi - 1|``;
        ``energy`` (float): symmetric Dirichlet energy ``sum A ||J||^2 (1 + 1 / sigma^2) / (4 sum A)``,
        1 for an isometry (inf if a face has zero spherical area);
        ``log_area_ratio`` ((3,) float64): 5 / 50 / 95 % of ``log(sigma)`` (0 = area preserving);
        ``angle_distortion`` ((3,) float64): 5 / 50 / 95 % of ``|spherical corner angle - surface corner
        angle|`` in degrees (0 = conformal);
        ``area_ratio_range`` ((2,) float64): min and max of ``sigma``.

    Raises
    ------
    MeshTopologyError, MeshTypeError
        The rules of :func:`sphparam.mesh.check_arrays` for ``V`` and ``F``, and for ``S`` (``(n, 3)``, real,
        finite).

    Examples
    --------
    >>> import igl
    >>> V, F = igl.icosahedron()
    >>> d = distortion(V, F, V / np.linalg.norm(V, axis=1, keepdims=True))
    >>> d["flips"], round(d["degree_error"], 12)
    (0, 0.0)
    """
    V, F = check_arrays(V, F)
    S = check_points(S, name="S", n=len(V))
    A = face_areas(V, F)
    k = 4.0 * math.pi / A.sum()
    A = A * k
    Vs = V * math.sqrt(k)
    om = solid_angles(S, F)
    flips = int((face_det(S, F) <= 0).sum())
    sigma = np.abs(om) / A
    # ||J||_F^2 = sum_i cot(theta_i) |e_i'|^2 / (2A) with rest angles theta_i and image edges e_i'
    ang = internal_angles(Vs, F)
    T = np.zeros(len(A))
    for j in range(3):
        e = S[F[:, (j + 2) % 3]] - S[F[:, (j + 1) % 3]]
        T += np.einsum("ij,ij->i", e, e) / np.tan(ang[:, j])
    T /= 2.0 * A
    # rescale the chord triangle to the spherical area (same shape): an isometry then gives exactly 1
    chord = face_areas(S, F)
    T *= np.abs(om) / np.where(chord > 0, chord, np.inf)
    with np.errstate(divide="ignore", invalid="ignore"):
        term = np.where(sigma > 0, A * T * (1.0 + 1.0 / sigma**2), np.inf)
        energy = float(term.sum() / (4.0 * A.sum()))
        logs = np.log(sigma)
    angd = np.degrees(np.abs(_corner_angles_sphere(S, F) - ang)).reshape(-1)
    return {
        "flips": flips,
        "degree_error": abs(float(om.sum()) / (4.0 * math.pi) - 1.0),
        "energy": energy,
        "log_area_ratio": _wpercentile(logs, A, [5, 50, 95]),
        "angle_distortion": _wpercentile(angd, np.repeat(A, 3), [5, 50, 95]),
        "area_ratio_range": np.array([sigma.min(), sigma.max()]),
    }
