"""Spherical-triangle helpers shared by the public modules (private)."""

from __future__ import annotations

import numpy as np

from .mesh import doublearea


def face_det(S: np.ndarray, F: np.ndarray) -> np.ndarray:
    """``det[S_a, S_b, S_c]`` per face, (m,) float64; positive iff the spherical triangle is counter-clockwise."""
    a, b, c = S[F[:, 0]], S[F[:, 1]], S[F[:, 2]]
    return np.einsum("ij,ij->i", a, np.cross(b, c))


def solid_angles(S: np.ndarray, F: np.ndarray) -> np.ndarray:
    """Signed solid angle (spherical area) of each face, (m,) float64 (Van Oosterom–Strackee)."""
    a, b, c = S[F[:, 0]], S[F[:, 1]], S[F[:, 2]]
    det = face_det(S, F)
    den = 1.0 + np.einsum("ij,ij->i", a, b) + np.einsum("ij,ij->i", b, c) + np.einsum("ij,ij->i", c, a)
    return 2.0 * np.arctan2(det, den)


def face_areas(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    """Area of each 3-D triangle, (m,) float64."""
    return 0.5 * doublearea(V, F)
