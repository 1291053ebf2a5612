"""`imd dataset build`: validate, normalise and parametrize every shape once; store it as an npz."""

from __future__ import annotations

import hashlib
import json
import time
from pathlib import Path

import numpy as np

from icosphere.errors import one_line
from imdnet.errors import ImdnetError, ShapeBuildError
from imdnet.io import atomic_write_bytes, save_npz

__all__ = ["build_dataset", "build_shape", "find_meshes", "ShapeBuildError", "FORMAT", "PARAMETRIZATION",
           "UNRECORDED_PARAMETRIZATION", "stored_parametrization"]

FORMAT = "imdnet-shape-1"

#: The spherical parametrization new datasets are built with (recorded in every stored shape, then in the model
#: files trained on them, used by :func:`imdnet.pipeline.denoise_mesh` for that model): the plain symmetric-Dirichlet
#: map. ``sphparam``'s default ``"isometric"`` map weights its stretch by the surface curvature, which on a
#: *noisy* input follows the noise (docs/experiments.md); it is the better choice for remeshing clean meshes
#: (``imd remesh``), this one for denoising.
PARAMETRIZATION = "dirichlet"
#: The map of the stored shapes and model files that do not record one: all of them were made with the
#: Dirichlet map (the shipped default model among them).
UNRECORDED_PARAMETRIZATION = "dirichlet"


def stored_parametrization(meta: dict) -> str:
    """The spherical map method recorded in a stored shape's or a model file's metadata.

    Examples
    --------
    >>> stored_parametrization({"parametrization": "isometric"}), stored_parametrization({})
    ('isometric', 'dirichlet')
    """
    from sphparam import METHODS

    method = meta.get("parametrization", UNRECORDED_PARAMETRIZATION)
    if method not in METHODS:
        raise ImdnetError(f"unknown spherical map {method!r} in the metadata (expected one of {', '.join(METHODS)})")
    return method


def find_meshes(sources) -> list[Path]:
    """Mesh files named directly or found (non-recursively, sorted) in the given folders."""
    from sphparam.io import MESH_SUFFIXES

    out = []
    for s in sources:
        p = Path(s)
        if p.is_dir():
            out.extend(sorted(q for q in p.iterdir() if q.suffix.lower() in MESH_SUFFIXES and q.is_file()))
        elif p.exists():
            out.append(p)
        else:
            raise ShapeBuildError(f"{p}: no such file or folder")
    return out


def _shape_name(path: Path, taken: set) -> str:
    name = path.stem
    if name in taken:
        name = f"{path.stem}-{hashlib.sha1(str(path.resolve()).encode()).hexdigest()[:8]}"
    taken.add(name)
    return name


def build_shape(path, out_file, r: int = 6, seed: int = 0) -> dict:
    """Validate, normalise (bbox centre at 0, bbox diagonal 1), parametrize and remesh one shape.

    Writes ``out_file`` (npz, atomic) with ``V`` (n, 3), ``F`` (m, 3), ``S`` (n, 3) the spherical map made with
    :data:`PARAMETRIZATION` (``"dirichlet"``, recorded in ``meta["parametrization"]``), ``clean``
    (N_v, 3) the remeshing at ``r`` and the sparse remesh operator ``W_data/W_indices/W_indptr`` (CSR, shape
    ``(N_v, n)``), plus ``meta`` (JSON bytes). The normalisation is :func:`sphparam.mesh.bbox_normalization`.
    Deterministic: the same input gives identical bytes.

    Raises
    ------
    ShapeBuildError
        If the mesh cannot be read, is not closed genus 0, or cannot be parametrized.
    """
    import sphparam
    from sphparam.io import load_mesh
    from sphparam.mesh import bbox_normalization
    from sphparam.remesh import remesh

    path = Path(path)
    try:
        V, F = load_mesh(path)
        V, F, fixes = sphparam.validate_mesh(V, F, orient=True)
        centre, scale = bbox_normalization(V)
        V = (V - centre) / scale
        S = sphparam.parametrize(V, F, method=PARAMETRIZATION, seed=seed)
    except sphparam.SphparamError as e:  # MeshIOError, MeshTopologyError, ParametrizationError: the input's
        # fault, recorded as a failed shape; anything else (InternalError, a bug, an OSError) stops the build
        raise ShapeBuildError(f"{path.name}: {one_line(e)}") from None
    rm = remesh(V, F, S, r)
    W = rm.weights.tocsr()
    meta = {"format": FORMAT, "source": path.name, "r": r, "seed": seed, "parametrization": PARAMETRIZATION,
            "vertices": len(V), "faces": len(F),
            "flipped": bool(fixes.get("flipped")), **rm.summary()}
    save_npz(out_file, V=V, F=F, S=S, clean=rm.vertices, W_data=W.data, W_indices=W.indices.astype(np.int64),
             W_indptr=W.indptr.astype(np.int64), W_shape=np.array(W.shape, dtype=np.int64),
             meta=np.frombuffer(json.dumps(meta, sort_keys=True).encode(), dtype=np.uint8))
    return meta


def _is_complete(path: Path, r: int) -> bool:
    """A stored shape is reused only if it loads and was built at this level with this spherical map (files from
    before the map was recorded were made with the Dirichlet map)."""
    try:
        with np.load(path, allow_pickle=False) as z:  # reads only the small meta member, not the arrays
            meta = json.loads(z["meta"].tobytes())
        return meta.get("format") == FORMAT and meta.get("r") == r and \
            meta.get("parametrization", UNRECORDED_PARAMETRIZATION) == PARAMETRIZATION
    except Exception:  # noqa: BLE001 - any unreadable file is rebuilt
        return False


def _job(args):
    src, out_file, r, seed = args
    t = time.perf_counter()
    try:
        meta = build_shape(src, out_file, r, seed)
        return {"name": Path(out_file).stem, "status": "built", "seconds": time.perf_counter() - t, **meta}
    except ShapeBuildError as e:
        return {"name": Path(out_file).stem, "status": "failed", "reason": str(e), "source": Path(src).name}


def build_dataset(sources, out_dir, r: int = 6, workers: int | None = None, seed: int = 0, progress=None,
                  executor: str = "local", scheduler: str | None = None) -> list[dict]:
    """Build (or complete) a dataset folder from mesh files and folders of mesh files.

    Every shape is one task (parametrize, check, write its file atomically), run in this process, in local
    processes or on a ``dask.distributed`` cluster (:func:`imdnet.batch.run_jobs`); the files are the same bytes
    whichever way they were made. Shapes already present (loadable and built at this ``r``) are skipped, so a
    stopped build, or one whose worker died, is completed by running it again (the temporary files a killed
    process left are removed first: one build per folder at a time). Failures are recorded with their reason in
    ``manifest.json`` and skipped.

    Parameters
    ----------
    sources : list of str or Path
        Mesh files and/or folders.
    out_dir : str or Path
        Dataset folder (created). With a cluster: a path every worker sees, the same for all.
    r : int
        Icosphere level of the stored clean remeshing (training may remesh at another level).
    workers : int, optional
        Parallel processes of this machine (default: 1; with ``executor="dask"`` and no ``scheduler``, one per
        CPU core).
    seed : int
        Parametrization seed.
    progress : callable, optional
        ``progress(done, total, row)`` after each shape, in the order they finish.
    executor : {"local", "dask"}
        Where the shapes are built (``"dask"`` needs ``pip install 'imdnet[cluster]'``).
    scheduler : str, optional
        Address of a running ``dask.distributed`` scheduler (``"tcp://host:8786"``); without one, ``"dask"``
        starts a ``LocalCluster``.

    Returns
    -------
    rows : list of dict
        One row per source shape: name, status (built / skipped / failed), reason or statistics.

    Raises
    ------
    ImdnetError
        A bad ``executor`` / ``workers`` / ``scheduler`` (before any work), or a scheduler that cannot be reached.
    """
    from imdnet.batch import check_executor, run_jobs

    check_executor(executor, workers, scheduler)
    out = Path(out_dir)
    files = find_meshes(sources)
    out.mkdir(parents=True, exist_ok=True)
    for stale in out.glob(".*.tmp"):  # left by a process killed inside an atomic write
        stale.unlink(missing_ok=True)
    taken: set = set()
    jobs, rows = [], []
    for f in files:
        target = out / f"{_shape_name(f, taken)}.npz"
        if _is_complete(target, r):
            rows.append({"name": target.stem, "status": "skipped", "source": f.name})
        else:  # absolute paths: a worker of a cluster need not share this process's working directory
            jobs.append((str(f.resolve()), str(target.resolve()), r, seed))
    total = len(files)
    if progress:
        for row in rows:
            progress(len(rows), total, row)
    for outcome in run_jobs(_job, jobs, executor=executor, workers=workers, scheduler=scheduler):
        src, target = Path(jobs[outcome.index][0]), Path(jobs[outcome.index][1])
        row = outcome.result if outcome.lost is None else \
            {"name": target.stem, "status": "failed", "reason": f"{src.name}: {outcome.lost}", "source": src.name}
        rows.append(row)
        if progress:
            progress(len(rows), total, row)
    rows.sort(key=lambda row: row["name"])
    if not any(x["status"] != "failed" for x in rows) and not (out / "manifest.json").exists():
        if not any(out.iterdir()):
            out.rmdir()  # nothing usable was made: leave no empty dataset behind
        return rows
    manifest = {"format": FORMAT, "r": r, "seed": seed,
                "shapes": sorted(p.stem for p in out.glob("*.npz") if _is_complete(p, r)),
                "failed": [{"name": x["name"], "reason": x["reason"]} for x in rows if x["status"] == "failed"]}
    atomic_write_bytes(out / "manifest.json", (json.dumps(manifest, indent=1, sort_keys=True) + "\n").encode())
    return rows
