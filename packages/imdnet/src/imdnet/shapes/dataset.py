"""`synth_dataset`: write procedural shapes as binary PLY files, resumably, with a JSON manifest."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

__all__ = ["synth_dataset", "shape_seed", "ply_bytes", "KINDS", "DEFAULT_KINDS", "LOWPOLY_VERTEX_RANGE"]

#: Shape kinds :func:`synth_dataset` knows: ``cad`` (:func:`cad_shape`), ``blob`` (:func:`blob_shape`), ``limbed``
#: (:func:`limbed_shape`) and ``lowpoly`` (:func:`cad_shape` with 300–1500 vertices: large flat facets).
KINDS = ("cad", "blob", "limbed", "lowpoly")

#: The kinds :func:`synth_dataset` cycles through by default (those the default model was trained on).
DEFAULT_KINDS = ("cad", "blob")

#: Vertex-count range (log-uniform) of the ``lowpoly`` kind.
LOWPOLY_VERTEX_RANGE = (300, 1500)


def shape_seed(seed: int, index: int) -> int:
    """The generator seed of shape ``index`` in a dataset made with ``seed`` (independent streams).

    Examples
    --------
    >>> shape_seed(0, 1) == shape_seed(0, 1) != shape_seed(1, 1)
    True
    """
    return int(np.random.SeedSequence([int(seed), int(index)]).generate_state(1)[0])


def ply_bytes(V, F) -> bytes:
    """A binary little-endian PLY file (double coordinates, int32 indices) as bytes.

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
    V = np.asarray(V, dtype="<f8")
    F = np.asarray(F)
    if V.ndim != 2 or V.shape[1] != 3:
        raise ValueError(f"V must be (n, 3), got {V.shape}")
    if F.ndim != 2 or F.shape[1] != 3 or (F.size and (F.min() < 0 or F.max() >= len(V))):
        raise ValueError(f"F must be (m, 3) with indices in [0, {len(V) - 1}], got {F.shape}")
    header = (
        "ply\nformat binary_little_endian 1.0\n"
        f"element vertex {len(V)}\nproperty double x\nproperty double y\nproperty double z\n"
        f"element face {len(F)}\nproperty list uchar int vertex_indices\nend_header\n"
    ).encode("ascii")
    rec = np.zeros(len(F), dtype=[("n", "u1"), ("i", "<i4", (3,))])
    rec["n"] = 3
    rec["i"] = F
    return header + V.tobytes() + rec.tobytes()


def _ply_counts(path: Path) -> tuple[int, int]:
    with open(path, "rb") as f:
        head = f.read(512).split(b"end_header")[0].decode("ascii", "replace").split("\n")
    nv = next(int(x.split()[2]) for x in head if x.startswith("element vertex"))
    nf = next(int(x.split()[2]) for x in head if x.startswith("element face"))
    return nv, nf


def _generate(kind: str, seed: int):
    if kind in ("cad", "lowpoly"):
        from .csg import cad_shape

        if kind == "cad":
            return cad_shape(seed)
        lo, hi = LOWPOLY_VERTEX_RANGE
        u = np.random.default_rng([int(seed), 11]).uniform(np.log(lo), np.log(hi))
        return cad_shape(seed, n_vertices=int(round(np.exp(u))))
    if kind == "limbed":
        from .limbed import limbed_shape

        return limbed_shape(seed)
    from .blobs import blob_shape

    return blob_shape(seed)


def synth_dataset(n: int, out_dir, seed: int = 0, kinds=DEFAULT_KINDS, *, generate=None) -> list[Path]:
    """Write ``n`` procedural meshes to ``out_dir`` as binary PLY; skip those already there (resumable).

    Shape ``i`` has kind ``kinds[i % len(kinds)]``, generator seed :func:`shape_seed` ``(seed, i)`` and
    file name ``{i:05d}_{kind}.ply``. Every file is written to a temporary name and renamed, so a
    killed run leaves only complete files and the next call continues where it stopped.
    ``manifest.json`` (also atomic) lists every file with its kind, seed and size.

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
    generate : callable, optional
        ``generate(kind, seed) -> (V, F)`` replacing the default generators (tests use small meshes).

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
        raise ValueError(f"n must be a non-negative integer, got {n}")
    if int(seed) != seed or seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed}")
    kinds = tuple(kinds)
    if not kinds or any(k not in KINDS for k in kinds):
        raise ValueError(f"kinds must be a non-empty sequence of {KINDS}, got {kinds}")
    gen = _generate if generate is None else generate
    out = Path(out_dir)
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
    atomic_write_bytes(out / "manifest.json", (json.dumps(manifest, indent=1) + "\n").encode())
    return paths
