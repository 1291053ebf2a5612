"""Exceptions raised by :mod:`sphparam`."""

from __future__ import annotations

__all__ = ["MeshTopologyError", "MeshTypeError", "ParametrizationError"]


class MeshTopologyError(ValueError):
    """The input is not a single closed, manifold, outward-oriented genus-0 triangle mesh.

    Parameters
    ----------
    test : str
        Name of the first failed test, one of ``"shape"``, ``"dtype"``, ``"finite"``, ``"index"``,
        ``"unreferenced"``, ``"degenerate"``, ``"duplicate_faces"``, ``"components"``, ``"boundary"``,
        ``"nonmanifold_edges"``, ``"nonmanifold_vertices"``, ``"winding"``, ``"genus"``, ``"orientation"``.
    message : str
        Human-readable explanation, including the count (or genus) where one applies.
    count : int, optional
        Number of offending elements (components, boundary edges, genus, ...).

    Examples
    --------
    >>> err = MeshTopologyError("genus", "mesh has genus 1", count=1)
    >>> err.test, err.count, isinstance(err, ValueError)
    ('genus', 1, True)
    """

    def __init__(self, test: str, message: str, count: int | None = None):
        super().__init__(f"[{test}] {message}")
        self.test = test
        self.count = count


class MeshTypeError(MeshTopologyError, TypeError):
    """A dtype problem (``V`` not real-valued, ``F`` not integer): both a ``MeshTopologyError`` and a ``TypeError``.

    Examples
    --------
    >>> issubclass(MeshTypeError, TypeError) and issubclass(MeshTypeError, MeshTopologyError)
    True
    """


class ParametrizationError(RuntimeError):
    """The spherical map could not be made bijective; no folded map is ever returned.

    Parameters
    ----------
    message : str
        What failed.
    S : (n, 3) float64 array, optional
        The offending map (for ablations that want to measure it, e.g. a folded conformal map).
    flips : int, optional
        Number of faces with ``det[S_a, S_b, S_c] <= 0``.

    Examples
    --------
    >>> ParametrizationError("3 flipped faces", flips=3).flips
    3
    """

    def __init__(self, message: str, S=None, flips: int | None = None):
        super().__init__(message)
        self.S = S
        self.flips = flips
