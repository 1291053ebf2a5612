"""`blob_shape`: smooth star-shaped blobs, an icosphere displaced radially by a low-order random field."""

from __future__ import annotations

import itertools

import numpy as np

from imdnet.errors import ImdnetError

from ._primitives import _normalize

__all__ = ["blob_shape"]


def _monomials(degree: int) -> list[tuple[int, int, int]]:
    """Exponents (i, j, k) with 1 <= i + j + k <= degree: on the sphere they span the harmonics up to ``degree``."""
    return [e for e in itertools.product(range(degree + 1), repeat=3) if 1 <= sum(e) <= degree]


def blob_shape(seed: int, *, level: int | None = None, degree: int = 4, amplitude: float = 0.35):
    """A smooth closed genus-0 blob; deterministic by ``seed``.

    The unit icosphere's vertices ``u`` are moved to ``exp(f(u)) * A u`` where ``f`` is a random
    polynomial of degree ``degree`` in ``(x, y, z)`` (on the sphere: a random combination of
    spherical harmonics up to that degree, higher degrees damped) scaled to ``amplitude``, and ``A``
    a random anisotropic scaling and rotation. The radius stays positive, so the surface is star-shaped
    around the origin and embedded (no self-intersection) and keeps the icosphere's connectivity.

    Parameters
    ----------
    seed : int
        Non-negative seed; the same seed gives identical arrays.
    level : int, optional
        Icosphere subdivision level (10·4^level + 2 vertices), 1..7; drawn from {4, 5} by the seed if not given.
    degree : int
        Highest polynomial degree of the field, 1..8.
    amplitude : float
        Standard deviation of ``f`` over the sphere, in [0, 1].

    Returns
    -------
    V : (n, 3) float64 array
        Vertex positions, centred, bounding-box diagonal 1.
    F : (m, 3) int64 array
        Triangles, counter-clockwise seen from outside.

    Examples
    --------
    >>> V, F = blob_shape(0, level=2)
    >>> V.shape, F.shape
    ((162, 3), (320, 3))
    """
    import icosphere

    if int(seed) != seed or seed < 0:
        raise ImdnetError(f"seed must be a non-negative integer, got {seed}")
    if level is not None and (int(level) != level or not 1 <= level <= 7):
        raise ImdnetError(f"level must be an integer in 1..7, got {level}")
    if int(degree) != degree or not 1 <= degree <= 8:
        raise ImdnetError(f"degree must be an integer in 1..8, got {degree}")
    if not (np.isfinite(amplitude) and 0.0 <= amplitude <= 1.0):
        raise ImdnetError(f"amplitude must be in [0, 1], got {amplitude}")
    rng = np.random.default_rng([int(seed), 7])
    r = int(rng.choice([4, 5])) if level is None else int(level)
    U, F = icosphere.icosphere(r)
    U = np.array(U, dtype=np.float64)
    F = np.array(F, dtype=np.int64)
    exps = _monomials(int(degree))
    coef = rng.normal(size=len(exps)) / np.array([1.0 + sum(e) for e in exps]) ** 1.5
    field = np.zeros(len(U))
    for c, (i, j, k) in zip(coef, exps):
        field += c * U[:, 0] ** i * U[:, 1] ** j * U[:, 2] ** k
    field -= field.mean()
    sd = float(field.std())
    if sd > 0:
        field *= amplitude / sd
    Q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    A = Q @ np.diag(rng.uniform(0.7, 1.3, 3))
    V = (np.exp(field)[:, None] * U) @ A.T
    if np.linalg.det(A) < 0:  # a reflection would turn the faces inside out
        V[:, 0] = -V[:, 0]
    return _normalize(V), np.ascontiguousarray(F)
