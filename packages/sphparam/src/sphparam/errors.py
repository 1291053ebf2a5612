"""Exceptions raised by :mod:`sphparam`.

Every error about the caller's input derives from :class:`SphparamError` (a ``ValueError``)::

    SphparamError (ValueError)          a bad argument value: options, a map that is not on the sphere; the base
    ├── MeshTopologyError               malformed mesh arrays, or not a closed, manifold, outward genus-0 mesh
    │   │                               (``.test`` says which check)
    │   └── MeshTypeError (TypeError)   V not real-valued, F not integer
    ├── MeshIOError                     a mesh file that cannot be read or written
    └── ParametrizationError (RuntimeError)  no bijective spherical map could be made for this mesh
    InternalError (RuntimeError)        a broken internal invariant: a bug (the one class of icosphere.errors)

Mesh arrays are checked by :func:`sphparam.mesh.check_arrays` (shape, dtype, finite, index range) wherever they
enter the package, so a float ``F`` given to :func:`sphparam.remesh` is a :class:`MeshTypeError`: both a
``TypeError``, as a wrong type always was, and one of the family.
"""

from __future__ import annotations

from icosphere.errors import InternalError

__all__ = ["InternalError", "MeshIOError", "MeshTopologyError", "MeshTypeError", "ParametrizationError",
           "SphparamError"]


class SphparamError(ValueError):
    """The base of every :mod:`sphparam` error about the caller's input; raised itself for a bad argument value.

    Examples
    --------
    >>> import icosphere, sphparam
    >>> V, F = icosphere.icosphere(1)
    >>> try:
    ...     sphparam.remesh(V, F, V, 1, rule="nearest")
    ... except sphparam.SphparamError as e:
    ...     print(e, isinstance(e, ValueError))
    rule must be one of ('paper', 'barycentric'), got 'nearest' True
    """


class MeshTopologyError(SphparamError):
    """The input is not a single closed, manifold, outward-oriented genus-0 triangle mesh, or not even well-formed
    arrays of a triangle mesh (the tests ``"shape"`` to ``"index"``, raised by :func:`sphparam.mesh.check_arrays`
    for any function that takes ``V``, ``F`` or points).

    Parameters
    ----------
    test : str
        Name of the first failed test, one of ``"shape"``, ``"dtype"``, ``"finite"``, ``"index"``,
        ``"unreferenced"``, ``"degenerate"``, ``"duplicate_faces"``, ``"components"``, ``"boundary"``,
        ``"nonmanifold_edges"``, ``"nonmanifold_vertices"``, ``"winding"``, ``"genus"``, ``"orientation"``
        (and ``"holes"``, ``"repair"`` for what :func:`sphparam.repair` refuses).
    message : str
        Human-readable explanation, including the count (or genus) where one applies.
    count : int, optional
        Number of offending elements (components, boundary edges, genus, ...).

    Examples
    --------
    >>> err = MeshTopologyError("genus", "mesh has genus 1", count=1)
    >>> err.test, err.count, isinstance(err, SphparamError), isinstance(err, ValueError)
    ('genus', 1, True, True)
    """

    def __init__(self, test: str, message: str, count: int | None = None):
        super().__init__(f"[{test}] {message}")
        self.test = test
        self.message = message
        self.count = count

    def __reduce__(self):  # picklable (a worker process's error reaches its parent whole)
        return type(self), (self.test, self.message, self.count)


class MeshTypeError(MeshTopologyError, TypeError):
    """A dtype problem (``V`` not real-valued, ``F`` not integer): both a ``MeshTopologyError`` and a ``TypeError``.

    Examples
    --------
    >>> issubclass(MeshTypeError, TypeError) and issubclass(MeshTypeError, MeshTopologyError)
    True
    """


class MeshIOError(SphparamError):
    """A mesh file that cannot be read or written; the message names the file and the problem.

    Examples
    --------
    >>> import sphparam
    >>> try:
    ...     sphparam.load_mesh("missing.ply")
    ... except sphparam.MeshIOError as e:
    ...     print(e)
    missing.ply: no such file
    """


class ParametrizationError(SphparamError, RuntimeError):
    """The spherical map could not be made bijective; no folded map is ever returned.

    Both a :class:`SphparamError` (the mesh could not be mapped: the input's limit, not a bug) and, as before, a
    ``RuntimeError``.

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

    def __reduce__(self):
        return type(self), (str(self), self.S, self.flips)
