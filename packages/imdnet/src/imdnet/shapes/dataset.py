"""`synth_dataset`: write procedural shapes as binary PLY files, resumably, with a JSON manifest."""

from __future__ import annotations

import functools
import json
from pathlib import Path

import numpy as np

from imdnet.errors import ImdnetError
from sphparam.io import ply_bytes as _ply_bytes
from sphparam.mesh import check_arrays

__all__ = ["synth_dataset", "shape_seed", "ply_bytes", "KINDS", "DEFAULT_KINDS", "LOWPOLY_VERTEX_RANGE",
           "vertices_range"]

#: Shape kinds :func:`synth_dataset` knows: ``cad`` (:func:`cad_shape`), ``blob`` (:func:`blob_shape`), ``limbed``
#: (:func:`limbed_shape`) and ``lowpoly`` (:func:`cad_shape` with 300–1500 vertices: large flat facets).
KINDS = ("cad", "blob", "limbed", "lowpoly")

#: The kinds :func:`synth_dataset` cycles through by default (those the default model was trained on).
DEFAULT_KINDS = ("cad", "blob")

#: Vertex-count range (log-uniform) of the ``lowpoly`` kind.
LOWPOLY_VERTEX_RANGE = (300, 1500)


def vertices_range(kind: str) -> tuple[int, int] | None:
    """The allowed (inclusive) range of an explicit vertex count for ``kind``, or None if it takes none.

    ``cad`` and ``limbed`` take the range of their generators (:data:`~imdnet.shapes.csg.N_VERTICES_RANGE`),
    ``lowpoly`` its own :data:`LOWPOLY_VERTEX_RANGE` (beyond it the part is just a ``cad`` part); ``blob`` has
    icosphere connectivity (10·4^level + 2 vertices) and takes none.

    Examples
    --------
    >>> vertices_range("lowpoly"), vertices_range("blob")
    ((300, 1500), None)
    """
    from .csg import N_VERTICES_RANGE

    if kind not in KINDS:
        raise ImdnetError(f"kind must be one of {KINDS}, got {kind!r}")
    return {"cad": N_VERTICES_RANGE, "limbed": N_VERTICES_RANGE, "lowpoly": LOWPOLY_VERTEX_RANGE}.get(kind)


def _check_vertices(n_vertices, kinds) -> int | None:
    if n_vertices is None:
        return None
    if isinstance(n_vertices, bool) or not isinstance(n_vertices, (int, np.integer)):
        raise ImdnetError(f"n_vertices must be an integer, got {n_vertices!r}")
    for kind in dict.fromkeys(kinds):
        rng = vertices_range(kind)
        if rng is None:
            raise ImdnetError(f"kind {kind!r} cannot take a vertex count (its connectivity is an icosphere's, "
                              "10·4^level + 2 vertices): leave it out of the kinds or give no vertex count")
        if not rng[0] <= n_vertices <= rng[1]:
            raise ImdnetError(f"vertex count {n_vertices} is outside the range of kind {kind!r}: "
                              f"{rng[0]}..{rng[1]}")
    return int(n_vertices)


def shape_seed(seed: int, index: int) -> int:
    """The generator seed of shape ``index`` in a dataset made with ``seed`` (independent streams).

    Examples
    --------
    >>> shape_seed(0, 1) == shape_seed(0, 1) != shape_seed(1, 1)
    True
    """
    return int(np.random.SeedSequence([int(seed), int(index)]).generate_state(1)[0])


def ply_bytes(V, F) -> bytes:
    """A binary little-endian PLY file (double coordinates, int32 indices) as bytes, after checking the arrays.

    The bytes of :func:`sphparam.save_mesh` for ``.ply`` (:func:`sphparam.io.ply_bytes`).

    Parameters
    ----------
    V : (n, 3) float array
        Vertex positions.
    F : (m, 3) int array
        Triangles.

    Returns
    -------
    data : bytes
        The file content; identical arrays give identical bytes.

    Examples
    --------
    >>> ply_bytes(np.eye(3), np.array([[0, 1, 2]]))[:15]
    b'ply\\nformat bina'
    """
    V, F = check_arrays(V, F)
    return _ply_bytes(V, F)


def _ply_counts(path: Path) -> tuple[int, int]:
    with open(path, "rb") as f:
        head = f.read(512).split(b"end_header")[0].decode("ascii", "replace").split("\n")
    nv = next(int(x.split()[2]) for x in head if x.startswith("element vertex"))
    nf = next(int(x.split()[2]) for x in head if x.startswith("element face"))
    return nv, nf


def _generate(kind: str, seed: int, n_vertices: int | None = None):
    if n_vertices is not None and vertices_range(kind) is None:
        raise ImdnetError(f"kind {kind!r} cannot take a vertex count")
    if kind in ("cad", "lowpoly"):
        from .csg import cad_shape

        if kind == "cad" or n_vertices is not None:
            return cad_shape(seed, n_vertices=n_vertices)
        lo, hi = LOWPOLY_VERTEX_RANGE
        u = np.random.default_rng([int(seed), 11]).uniform(np.log(lo), np.log(hi))
        return cad_shape(seed, n_vertices=int(round(np.exp(u))))
    if kind == "limbed":
        from .limbed import limbed_shape

        return limbed_shape(seed, n_vertices=n_vertices)
    from .blobs import blob_shape

    return blob_shape(seed)


def synth_dataset(n: int, out_dir, seed: int = 0, kinds=DEFAULT_KINDS, *, n_vertices: int | None = None,
                  generate=None) -> list[Path]:
    """Write ``n`` procedural meshes to ``out_dir`` as binary PLY; skip those already there (resumable).

    Shape ``i`` has kind ``kinds[i % len(kinds)]``, generator seed :func:`shape_seed` ``(seed, i)`` and
    file name ``{i:05d}_{kind}.ply``. Every file is written to a temporary name and renamed, so a
    killed run leaves only complete files and the next call continues where it stopped.
    ``manifest.json`` (also atomic) lists every file with its kind, seed and size (and, as
    ``target_vertices``, the ``n_vertices`` asked for when one was given: a folder made with another one, or
    with none, is refused rather than mixed).

    Parameters
    ----------
    n : int
        Number of shapes (>= 0).
    out_dir : str or Path
        Output folder, created if missing.
    seed : int
        Dataset seed (>= 0); the same seed gives byte-identical files.
    kinds : sequence of str
        Kinds to cycle through, each one of :data:`KINDS` (default :data:`DEFAULT_KINDS`).
    n_vertices : int, optional
        Approximate vertex count of every shape, passed to the generators' ``n_vertices`` (the remeshing
        lands near it, typically within 10 %); every kind must take one, in its range
        (:func:`vertices_range`: ``blob`` takes none). Default: each kind draws its count by the seed
        (``cad``: 2k–20k).
    generate : callable, optional
        ``generate(kind, seed) -> (V, F)`` replacing the default generators (tests use small meshes); called
        as ``generate(kind, seed, n_vertices=n_vertices)`` when ``n_vertices`` is given.

    Returns
    -------
    paths : list of Path
        The ``n`` files, in index order.

    Examples
    --------
    >>> import tempfile
    >>> from imdnet.shapes import blob_shape
    >>> d = tempfile.mkdtemp()
    >>> [p.name for p in synth_dataset(2, d, kinds=("blob",), generate=lambda k, s: blob_shape(s, level=1))]
    ['00000_blob.ply', '00001_blob.ply']
    """
    from sphparam.io import atomic_write_bytes

    if int(n) != n or n < 0:
        raise ImdnetError(f"n must be a non-negative integer, got {n}")
    if int(seed) != seed or seed < 0:
        raise ImdnetError(f"seed must be a non-negative integer, got {seed}")
    kinds = tuple(kinds)
    if not kinds or any(k not in KINDS for k in kinds):
        raise ImdnetError(f"kinds must be a non-empty sequence of {KINDS}, got {kinds}")
    n_vertices = _check_vertices(n_vertices, kinds)
    gen = _generate if generate is None else generate
    if n_vertices is not None:
        gen = functools.partial(gen, n_vertices=n_vertices)
    out = Path(out_dir)
    old = out / "manifest.json"
    if old.is_file():
        try:
            made_with = json.loads(old.read_text()).get("target_vertices")
        except (ValueError, AttributeError):
            made_with = None
        if made_with != n_vertices:
            def say(v):
                return "no vertex count" if v is None else f"vertex count {v}"

            raise ImdnetError(f"{out} holds shapes made with {say(made_with)}, not {say(n_vertices)}: use another "
                              "folder (or delete it)")
    out.mkdir(parents=True, exist_ok=True)
    paths, entries = [], []
    for i in range(int(n)):
        kind = kinds[i % len(kinds)]
        s = shape_seed(seed, i)
        p = out / f"{i:05d}_{kind}.ply"
        if not p.exists():
            V, F = gen(kind, s)
            atomic_write_bytes(p, ply_bytes(V, F))
        nv, nf = _ply_counts(p)
        paths.append(p)
        entries.append({"file": p.name, "kind": kind, "seed": s, "n_vertices": nv, "n_faces": nf})
    manifest = {"dataset_seed": int(seed), "kinds": list(kinds), "shapes": entries}
    if n_vertices is not None:  # absent otherwise: the manifest of a run without it is unchanged
        manifest = {"dataset_seed": int(seed), "kinds": list(kinds), "target_vertices": n_vertices,
                    "shapes": entries}
    atomic_write_bytes(out / "manifest.json", (json.dumps(manifest, indent=1) + "\n").encode())
    return paths
