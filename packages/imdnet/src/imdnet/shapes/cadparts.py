"""Real CAD parts: `remesh_part` (raw CAD tessellation → regular isotropic triangulation), `cad_split` and
`prepare_cad` (a folder of parts → remeshed binary PLY files and a fixed train/validation split).

Raw CAD tessellations (robot links, machine parts) are made of long skinny triangles fanning out from
crease vertices. :func:`remesh_part` normalises a part (vertex centroid at the origin, bounding-box diagonal
1) and remeshes it with :func:`imdnet.shapes.isotropic_remesh` (creases above 30° kept sharp) to about the
asked number of vertices; :func:`prepare_cad` does that for every part of a folder, resumably, and records
the split and each part's provenance in ``split.json``.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from icosphere.errors import one_line
from imdnet.errors import ImdnetError
from sphparam.mesh import check_arrays

from ._primitives import _edge_for
from .isotropic import isotropic_remesh
from .quality import triangle_angles

__all__ = ["cad_split", "remesh_part", "prepare_cad", "CAD_SPLIT_SEED", "CAD_N_VAL", "CAD_VERTEX_RANGE"]

#: Seed of the permutation that picks the validation parts of :func:`cad_split`. Fixed: models trained on the
#: prepared parts and their evaluations rely on the same parts being held out.
CAD_SPLIT_SEED = 18

#: Number of validation parts of :func:`cad_split` (of the 101 shared parts: 81 train, 20 validation).
CAD_N_VAL = 20

#: Allowed range (inclusive) of the vertex count asked of :func:`remesh_part`.
CAD_VERTEX_RANGE = (1000, 200_000)

_PROVENANCE = ("source_repo", "source_commit", "path", "license")


def cad_split(names, seed: int = CAD_SPLIT_SEED, n_val: int = CAD_N_VAL) -> tuple[list[str], list[str]]:
    """The fixed train/validation split of a set of part names.

    The rule (kept as is: prepared data and trained models depend on it): ``names = sorted(set(names))``,
    ``perm = np.random.default_rng(seed).permutation(len(names))``; the validation parts are
    ``names[perm[:n_val]]``, the others are the training parts. It depends only on the *set* of names.

    Parameters
    ----------
    names : iterable of str
        Part names (the source file names); duplicates count once.
    seed : int
        Permutation seed (default :data:`CAD_SPLIT_SEED`).
    n_val : int
        Number of validation parts, 0..len(set(names)) - 1 (default :data:`CAD_N_VAL`).

    Returns
    -------
    train : list of str
        Training part names, sorted.
    val : list of str
        Validation part names, sorted; disjoint from ``train``.

    Raises
    ------
    ImdnetError
        If ``n_val`` would leave no training part or is negative.

    Examples
    --------
    >>> train, val = cad_split([f"part{i}.ply" for i in range(5)], n_val=2)
    >>> len(train), len(val), set(train).isdisjoint(val)
    (3, 2, True)
    >>> cad_split(["b.ply", "a.ply"], n_val=1) == cad_split(["a.ply", "b.ply", "a.ply"], n_val=1)
    True
    """
    if isinstance(names, (str, bytes)):
        raise TypeError(f"names must be an iterable of names, got the single string {names!r}")
    names = sorted(set(names))
    if isinstance(n_val, bool) or int(n_val) != n_val or not 0 <= n_val <= len(names) - 1:
        raise ImdnetError(f"n_val must be an integer in 0..{len(names) - 1} (leaving at least one of the "
                          f"{len(names)} parts for training), got {n_val!r}")
    perm = np.random.default_rng(seed).permutation(len(names))
    val = sorted(names[i] for i in perm[: int(n_val)])
    chosen = set(val)
    return [x for x in names if x not in chosen], val


def _check_n_vertices(n_vertices) -> int:
    lo, hi = CAD_VERTEX_RANGE
    if isinstance(n_vertices, bool) or not isinstance(n_vertices, (int, np.integer)) or not lo <= n_vertices <= hi:
        raise ImdnetError(f"n_vertices must be an integer in {lo}..{hi}, got {n_vertices!r}")
    return int(n_vertices)


def remesh_part(V, F, n_vertices: int = 15000):
    """Normalise a raw CAD tessellation and remesh it isotropically to about ``n_vertices`` vertices.

    The part is translated so that its vertex centroid is at the origin and scaled to bounding-box diagonal 1,
    then remeshed by :func:`imdnet.shapes.isotropic_remesh` with a target edge length for which an
    equilateral triangulation of its area has ``n_vertices`` vertices (5 iterations, creases above 30°
    kept). The result is checked with :func:`sphparam.check_mesh`.

    Parameters
    ----------
    V : (n, 3) float64 array
        Vertex positions of a closed, edge-manifold, consistently outward-oriented genus-0 mesh, any units.
    F : (m, 3) int64 array
        Triangles, counter-clockwise seen from outside.
    n_vertices : int
        Approximate vertex count of the result, in :data:`CAD_VERTEX_RANGE` (typically within 10 %).

    Returns
    -------
    W : (p, 3) float64 array
        Vertex positions on the normalised input surface.
    G : (q, 3) int64 array
        Triangles, counter-clockwise seen from outside; a single closed manifold of genus 0.

    Raises
    ------
    ImdnetError
        If ``n_vertices`` is out of range, the arrays are malformed (``TypeError`` for a non-integer ``F``) or the
        mesh is not closed and edge-manifold.
    MeshTopologyError
        If the remeshed part is not a single closed, outward-oriented genus-0 manifold (the message names the
        failed test), e.g. because the input had a handle or several components.

    Examples
    --------
    >>> import trimesh
    >>> box = trimesh.creation.box((1.0, 0.6, 0.4))  # 12 long triangles, like a CAD export
    >>> W, G = remesh_part(box.vertices, box.faces, n_vertices=1000)
    >>> 900 < len(W) < 1100, len(W) - len(G) // 2  # Euler characteristic 2
    (True, 2)
    >>> bool(triangle_angles(W, G).min() > 20)
    True
    """
    import igl

    import sphparam

    n_vertices = _check_n_vertices(n_vertices)
    V, F = check_arrays(V, F)  # shapes, dtypes, finiteness and index range: before anything calls igl
    V = V - V.mean(axis=0)
    V = V / np.linalg.norm(V.max(axis=0) - V.min(axis=0))
    area = igl.doublearea(V, F).sum() / 2
    W, G = isotropic_remesh(V, F, _edge_for(area, n_vertices), iterations=5)
    sphparam.check_mesh(W, G)  # raises MeshTopologyError naming the failed test
    return W, G


def _one_line(e: BaseException, src: Path) -> str:
    """One line naming the problem, without the source folder (``split.json`` names the part already)."""
    return one_line(e).replace(str(src), src.name)


def _sources(src: Path) -> list[dict]:
    """The parts of ``src``: the items of ``manifest.json`` if present, else every mesh file (sorted)."""
    from sphparam.io import MESH_SUFFIXES

    if not src.is_dir():
        raise ImdnetError(f"{src}: no such folder" if not src.exists() else f"{src}: is not a folder")
    manifest = src / "manifest.json"
    if manifest.is_file():
        try:
            items = json.loads(manifest.read_text())["items"]
            if not isinstance(items, list) or not all(isinstance(x, dict) and isinstance(x["name"], str)
                                                      for x in items):
                raise TypeError("items must be a list of objects with a name")
        except (ValueError, KeyError, TypeError) as e:
            raise ImdnetError(f"{manifest}: not a parts manifest (an \"items\" list of objects with a \"name\"): "
                              f"{type(e).__name__}: {e}") from None
    else:
        items = [{"name": p.name} for p in sorted(src.iterdir()) if p.suffix.lower() in MESH_SUFFIXES and p.is_file()]
    if not items:
        raise ImdnetError(f"{src}: no parts (no manifest.json items and no .ply, .obj, .stl or .off files)")
    names, stems = set(), set()
    for item in items:
        name = item["name"]
        if Path(name).name != name or name in ("", ".", ".."):
            raise ImdnetError(f"{manifest}: part name {name!r} must be a plain file name in {src}")
        if Path(name).suffix.lower() not in MESH_SUFFIXES:
            raise ImdnetError(f"{manifest}: part {name!r} is not a mesh file (.ply, .obj, .stl or .off)")
        if name in names or Path(name).stem in stems:
            raise ImdnetError(f"{src}: two parts named {Path(name).stem!r}: their outputs would collide")
        names.add(name)
        stems.add(Path(name).stem)
    return sorted(items, key=lambda x: x["name"])


def _existing(path: Path):
    """(vertex count, minimum angle) of an output already written, or None if it cannot be read."""
    from sphparam.io import MeshIOError, load_mesh

    if not path.is_file():
        return None
    try:
        W, G = load_mesh(path)
    except MeshIOError:
        return None
    return len(W), float(triangle_angles(W, G).min())


def _target(src: Path, out: Path, n: int) -> Path:
    return out / f"{src.stem}_{n}.ply"


def _row(src: Path) -> dict:
    return {"name": src.name, "files": [], "vertices_out": [], "min_angle": [], "status": "skipped", "reason": None}


def _add_output(row: dict, target: Path, done) -> None:
    """Append one density's output (``done``: its vertex count and minimum angle, or None) to ``row``."""
    row["files"].append(target.name if done else None)
    row["vertices_out"].append(done[0] if done else None)
    row["min_angle"].append(round(done[1], 3) if done else None)


def _prepare_part(job) -> dict:
    """Remesh one part at every density not yet in ``out``; the part's row of ``split.json`` (no provenance)."""
    from sphparam.errors import SphparamError
    from sphparam.io import load_mesh, save_mesh

    src, out, densities = job
    src, out = Path(src), Path(out)
    row = _row(src)
    mesh, failed = None, []
    for n in densities:
        target = _target(src, out, n)
        done = _existing(target)
        if done is None:
            try:
                if mesh is None:
                    mesh = load_mesh(src)
                W, G = remesh_part(*mesh, n_vertices=n)
                save_mesh(target, W, G)  # binary PLY, temporary file then rename
                done = len(W), float(triangle_angles(W, G).min())
                row["status"] = "remeshed"
            except (ImdnetError, SphparamError) as e:  # a failed part is recorded, the run goes on (a bug ends it)
                failed.append((n, _one_line(e, src.parent)))
        _add_output(row, target, done)
    if failed:
        same = len(failed) == len(densities) and len({m for _, m in failed}) == 1
        row["status"] = "failed"
        row["reason"] = failed[0][1] if same else "; ".join(f"at {n} vertices: {m}" for n, m in failed)
    return row


def _lost_part(job, reason: str) -> dict:
    """The row of a part whose worker process died: failed with ``reason``, listing the outputs it left complete."""
    src, out, densities = job
    src, out = Path(src), Path(out)
    row = _row(src)
    for n in densities:
        target = _target(src, out, n)
        _add_output(row, target, _existing(target))
    row["status"], row["reason"] = "failed", reason
    return row


def prepare_cad(src_dir, out_dir, n_vertices=(15000,), workers: int = 1, progress=None, *,
                seed: int = CAD_SPLIT_SEED, n_val: int = CAD_N_VAL) -> list[dict]:
    """Remesh every CAD part of a folder at the given densities and write the fixed train/validation split.

    The parts are the items of ``src_dir/manifest.json`` (an ``"items"`` list of objects with the file
    ``"name"`` and, copied into the split, ``"source_repo"``, ``"source_commit"``, ``"path"``, ``"license"``) or,
    without a manifest, every ``.ply``, ``.obj``, ``.stl`` and ``.off`` file in ``src_dir``. Part ``a.stl`` at
    ``n`` vertices becomes ``out_dir/a_{n}.ply`` (:func:`remesh_part`, binary PLY written to a temporary file and
    renamed). Resumable: outputs already there are kept, so a killed run is continued by running it again (the
    temporary files that a killed process left for this run's outputs are removed first: one run per folder at a
    time). A part that fails (unreadable, not closed, not genus 0 after remeshing, ...) is recorded with its reason
    and the run goes on; so is a part whose worker process died (killed, out of memory), with the reason
    :data:`imdnet.batch.WORKER_LOST`: running it again remeshes it.

    ``out_dir/split.json`` (atomic) holds ``seed``, ``n_val``, ``train`` and ``val`` (:func:`cad_split` of all the
    source file names: a failed part keeps its place in the split, without a file), ``vertices`` (the densities)
    and ``parts``: per part ``name``, the provenance, ``files``, ``vertices_out`` and ``min_angle`` (degrees;
    lists aligned with ``vertices``, ``None`` where that density failed), ``status`` (``remeshed``, ``skipped``
    when every output was already there, or ``failed``) and ``reason`` (``None`` unless failed).

    Parameters
    ----------
    src_dir : str or Path
        Folder of the source parts.
    out_dir : str or Path
        Output folder (created).
    n_vertices : int or sequence of int
        Approximate vertex counts, each in :data:`CAD_VERTEX_RANGE`, distinct.
    workers : int
        Parallel processes of this machine, each remeshing one part at a time (:func:`imdnet.batch.run_jobs`); 1:
        in this process.
    progress : callable, optional
        ``progress(done, total, row)`` after each part, in the order they finish, with the part's row of
        ``parts``.
    seed, n_val : int
        Split parameters of :func:`cad_split` (defaults :data:`CAD_SPLIT_SEED`, :data:`CAD_N_VAL`).

    Returns
    -------
    parts : list of dict
        The ``parts`` of ``split.json``, sorted by name.

    Raises
    ------
    ImdnetError
        If an argument is out of range (checked before anything is written), ``src_dir`` holds no parts or its
        manifest is malformed.

    Examples
    --------
    >>> import tempfile, trimesh
    >>> from pathlib import Path
    >>> src, out = Path(tempfile.mkdtemp()), Path(tempfile.mkdtemp())
    >>> _ = trimesh.creation.box((1.0, 0.6, 0.4)).export(src / "block.ply")
    >>> [(p["files"], p["status"]) for p in prepare_cad(src, out, n_vertices=1000, n_val=0)]
    [(['block_1000.ply'], 'remeshed')]
    >>> [p["status"] for p in prepare_cad(src, out, n_vertices=1000, n_val=0)]  # second run: kept
    ['skipped']
    """
    from imdnet.batch import run_jobs
    from sphparam.io import atomic_write_bytes

    if isinstance(n_vertices, (str, bytes)):
        raise ImdnetError(f"n_vertices must be an integer or a sequence of integers, got {n_vertices!r}")
    densities = list(n_vertices) if np.iterable(n_vertices) else [n_vertices]
    densities = [_check_n_vertices(n) for n in densities]
    if not densities or len(set(densities)) != len(densities):
        raise ImdnetError(f"n_vertices must be one or more distinct vertex counts, got {n_vertices!r}")
    if isinstance(workers, bool) or int(workers) != workers or workers < 1:
        raise ImdnetError(f"workers must be an integer >= 1, got {workers!r}")
    src, out = Path(src_dir), Path(out_dir)
    if out.exists() and not out.is_dir():
        raise ImdnetError(f"{out}: exists and is not a folder")
    items = _sources(src)
    train, val = cad_split([x["name"] for x in items], seed=seed, n_val=n_val)
    out.mkdir(parents=True, exist_ok=True)
    jobs = [(str(src / x["name"]), str(out), densities) for x in items]
    targets = {_target(src / x["name"], out, n).name for x in items for n in densities}
    for p in out.iterdir():  # .NAME.XXXXXXXX.tmp, left by a process killed inside an atomic write (out of memory)
        if p.name.startswith(".") and p.name.endswith(".tmp") and p.name[1:-4].rpartition(".")[0] in targets:
            p.unlink(missing_ok=True)
    rows = []
    for outcome in run_jobs(_prepare_part, jobs, workers=int(workers)):
        rows.append(outcome.result if outcome.lost is None else _lost_part(jobs[outcome.index], outcome.lost))
        if progress:
            progress(len(rows), len(jobs), rows[-1])
    by_name = {row["name"]: row for row in rows}
    parts = []
    for item in items:
        row = by_name[item["name"]]
        parts.append({"name": row["name"], **{k: item.get(k) for k in _PROVENANCE},
                      **{k: v for k, v in row.items() if k != "name"}})
    split = {"seed": int(seed), "n_val": int(n_val), "train": train, "val": val, "vertices": densities,
             "parts": parts}
    atomic_write_bytes(out / "split.json", (json.dumps(split, indent=1) + "\n").encode())
    return parts
