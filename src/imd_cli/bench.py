"""`imd bench`: IMD-Net against the classical baselines on noisy copies of meshes, and the paper's ablations.

Layout of ``--out``::

    cells/<mesh>__b<b>__<method>.json   one scored cell each (written atomically; a rerun skips them)
    meshes/<mesh>__b<b>__<method>.ply    outputs kept for the render grid (first --render-meshes meshes)
    results.csv  results.md  results.png  renders.png
"""

from __future__ import annotations

import csv
import io
import json
import os
from pathlib import Path

import typer

from ._common import (
    BUG_HINT,
    RENDER_HINT,
    UserError,
    check_output_folder,
    choice,
    debugging,
    describe_bug,
    fail,
    is_user_error,
    removing_new_folder,
    render_available,
    user_errors,
    worker_signals,
    write_json_atomic,
)
from .bench_ablation import ABLATIONS

SPLITS = ("all", "val", "train")

_FIELDS = ("mesh", "vertices", "b", "seed", "method", "E_theta", "E_D", "E_theta_ico", "E_D_ico", "seconds")


def _cell_name(mesh: str, b: float, method: str) -> str:
    """The file name (without suffix) of one cell: mesh, noise level and method."""
    return f"{mesh}__b{float(b)!r}__{method}"  # repr: distinct levels never share a file


def _parse_levels(text: str) -> list[float]:
    """The noise levels of ``--noise`` (comma-separated, distinct, in [0, 10])."""
    try:
        levels = [float(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise UserError(f"--noise must be comma-separated numbers, got {text!r}") from None
    if not levels or any(not (0 <= b <= 10) for b in levels) or len(set(levels)) != len(levels):
        raise UserError(f"--noise must list distinct levels in [0, 10], got {text!r}")
    return levels


def _mesh_job(job: dict) -> dict:
    """Worker: every missing cell of one mesh; returns {"mesh", "done", "error"}."""
    import numpy as np
    import torch

    from imdnet.benchmark import IMDNET_METHODS, bench_mesh
    from imdnet.checkpoint import load_model
    from imdnet.pipeline import load_default_model
    from sphparam.io import atomic_write_bytes, load_mesh, save_mesh

    torch.set_num_threads(job["threads"])
    out = Path(job["out"])
    name = job["mesh"]
    try:
        V, F = load_mesh(job["path"])
        model = None
        if any(m in IMDNET_METHODS for m in job["methods"]) or job["r"] is None:
            model, _ = load_model(job["model"]) if job["model"] else load_default_model()

        def done(b, method):
            return (out / "cells" / f"{_cell_name(name, b, method)}.json").is_file()

        count = 0
        for b in job["levels"]:  # one level at a time: every finished level is on disk
            outputs = {} if job["keep"] and b == job["render_b"] else None
            rows = bench_mesh(name, V, F, (b,), job["methods"], model=model, r=job["r"], seed=job["seed"],
                              skip=done, outputs=outputs)
            if outputs:
                from sphparam import validate_mesh

                _, Fv, _ = validate_mesh(np.asarray(V), np.asarray(F), orient=True)
                for (bb, method), Vo in outputs.items():
                    save_mesh(out / "meshes" / f"{_cell_name(name, bb, method)}.ply", Vo, Fv)
            for row in rows:
                atomic_write_bytes(out / "cells" / f"{_cell_name(name, row.b, row.method)}.json",
                                   (json.dumps(row.to_dict(), sort_keys=True) + "\n").encode())
                count += 1
        return {"mesh": name, "done": count, "error": None}
    except Exception as e:  # noqa: BLE001 - one bad mesh must not end the benchmark: it is reported
        if is_user_error(e):
            return {"mesh": name, "done": 0, "error": describe_bug(e)}  # "Type: message": the type says which stage
        import traceback

        return {"mesh": name, "done": 0, "error": f"bug: {describe_bug(e)}", "bug": True,
                "traceback": "".join(traceback.format_exception(type(e), e, e.__traceback__))}


def _read_cells(out: Path, meshes: set, levels: list, methods: list) -> list[dict]:
    """The cells of ``out/cells`` for these meshes, levels and methods, of the (mesh, b) pairs every method scored."""
    from imdnet.benchmark import common_cells

    rows = []
    for p in sorted((out / "cells").glob("*.json")):
        try:
            row = json.loads(p.read_text())
            if row["mesh"] in meshes and row["b"] in levels and row["method"] in methods:
                rows.append({k: row[k] for k in _FIELDS})
        except (ValueError, KeyError, TypeError) as e:
            raise UserError(f"{p}: not a cell of imd bench ({type(e).__name__}: {e}); remove it") from None
    return common_cells(rows, methods)  # the table compares methods on the same noisy copies


def _write_tables(out: Path, rows: list[dict], command: str) -> str:
    """Write results.csv, results.md (the mean per method and level) and results.png; returns results.md's text."""
    from imdnet.benchmark import summarize
    from sphparam.io import atomic_write_bytes

    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=_FIELDS, lineterminator="\n")
    w.writeheader()
    for row in sorted(rows, key=lambda r: (r["mesh"], r["b"], r["method"])):
        w.writerow({k: row[k] for k in _FIELDS})
    atomic_write_bytes(out / "results.csv", buf.getvalue().encode())
    table = summarize(rows)
    levels = sorted({t["b"] for t in table})
    methods = list(dict.fromkeys(t["method"] for t in table))
    get = {(t["method"], t["b"]): t for t in table}
    n_meshes = len({r["mesh"] for r in rows})
    lines = [f"Mean over {n_meshes} meshes (`{command}`; only noisy copies scored by every method). E_θ in "
             "degrees; E_D relative to the bounding-box diagonal; *original*: the method's output in the mesh's "
             "own connectivity; *ico*: pushed through the noisy input's remesh operator (the paper's protocol); "
             "seconds per mesh and noise level (the imdnet methods' include the parametrization; imdnet is "
             "`imd denoise`'s default, the guided transfer).", ""]
    head = "| method | " + " | ".join(f"E_θ b={b:g}" for b in levels) + " | " + \
        " | ".join(f"E_D b={b:g}" for b in levels) + " | " + " | ".join(f"E_θ ico b={b:g}" for b in levels) + \
        " | seconds |"
    lines += [head, "|---" * (3 * len(levels) + 2) + "|"]
    for m in methods:
        cells = [get.get((m, b)) for b in levels]
        fmt = [f"{c['E_theta']:.2f}" if c else "–" for c in cells] + \
            [f"{c['E_D']:.2e}" if c else "–" for c in cells] + [f"{c['E_theta_ico']:.2f}" if c else "–" for c in cells]
        secs = [c["seconds"] for c in cells if c]
        lines.append(f"| {m} | " + " | ".join(fmt) + f" | {sum(secs) / max(len(secs), 1):.2f} |")
    text = "\n".join(lines) + "\n"
    atomic_write_bytes(out / "results.md", text.encode())
    _bar_plot(out / "results.png", table, levels, methods)
    return text


def _bar_plot(path: Path, table: list[dict], levels: list, methods: list) -> None:
    """results.png: E_θ per method and noise level; skipped without matplotlib (the ``render`` extra)."""
    from importlib.util import find_spec

    if find_spec("matplotlib") is None:
        return
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from sphparam.io import atomic_write_bytes

    get = {(t["method"], t["b"]): t for t in table}
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6))
    width = 0.8 / max(len(methods), 1)
    for ax, key, title in ((axes[0], "E_theta", "E_θ, original connectivity"),
                           (axes[1], "E_theta_ico", "E_θ, on the remeshing")):
        for k, m in enumerate(methods):
            vals = [get[(m, b)][key] if (m, b) in get else np.nan for b in levels]
            ax.bar(np.arange(len(levels)) + (k - (len(methods) - 1) / 2) * width, vals, width, label=m)
        ax.set_xticks(np.arange(len(levels)), [f"b={b:g}" for b in levels])
        ax.set_ylabel("degrees")
        ax.set_title(title)
    axes[0].legend(fontsize=8)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    plt.close(fig)
    atomic_write_bytes(path, buf.getvalue())


def _render_grid(out: Path, meshes: list, b: float, methods: list) -> str | None:
    """renders.png: the kept outputs of ``meshes`` at noise level ``b``, one row per mesh (None: nothing kept)."""
    from sphparam.io import load_mesh

    from ._render import render_grid

    grid = []
    for name in meshes:
        row = []
        for method in ["noisy"] + [m for m in methods if m != "noisy"] + ["clean"]:
            p = out / "meshes" / f"{_cell_name(name, b, method)}.ply"
            if p.is_file():
                V, F = load_mesh(p)
                row.append({"title": f"{name}: {method}", "V": V, "F": F})
        if row:
            grid.append(row)
    if not grid:
        return None
    return render_grid(out / "renders.png", grid, size=260)


def bench_command(
    data: list[Path] = typer.Argument(None, metavar="DATA...", help="Clean meshes or folders of them."),
    noise: str = typer.Option("0.1,0.2,0.5", "--noise", help="Comma-separated noise levels b."),
    methods: str = typer.Option("imdnet,bnf,gnf,taubin", "--methods", help="Comma-separated: imdnet,"
                                "imdnet-normals,imdnet-displacement,bnf,gnf,taubin,laplacian (imdnet: `imd "
                                "denoise`'s default, the guided transfer; imdnet-normals / imdnet-displacement: "
                                "the same pipeline with --transfer normals / displacement)."),
    seed: int = typer.Option(0, "--seed", help="Noise and parametrization seed."),
    out: Path = typer.Option(Path("bench_out"), "-o", "--out", help="Output folder (created; reruns resume)."),
    model: Path = typer.Option(None, "--model", help="Model for the imdnet methods (default: the shipped "
                               "model)."),
    r: int = typer.Option(None, "-r", "--level", help="Remeshing level (default: the model's)."),
    split: str = typer.Option("all", "--split", **choice("--split", SPLITS), help="Only the model's validation "
                              "(or training) shapes, matched by file name."),
    max_vertices: int = typer.Option(0, "--max-vertices", help="Skip meshes with more vertices (0: no limit)."),
    workers: int = typer.Option(1, "--workers", help="Meshes benchmarked in parallel."),
    render_meshes: int = typer.Option(3, "--render-meshes", help="Meshes in the render grid (0: none)."),
    render_noise: float = typer.Option(None, "--render-noise", help="Noise level of the render grid "
                                       "(default: the middle one)."),
    ablation: str = typer.Option(None, "--ablation", **choice("--ablation", ABLATIONS),
                                 help="An ablation instead of the method comparison."),
    levels: str = typer.Option("5,6,7", "--levels", help="--ablation subdivision: the levels r."),
    steps: int = typer.Option(60, "--steps", help="Training-based ablations: optimiser steps per model."),
    ablation_r: int = typer.Option(4, "--ablation-r", help="Training-based ablations: icosphere level."),
    params: int = typer.Option(1_000_000, "--params", help="--ablation depth: parameter count of every depth."),
) -> None:
    """Score IMD-Net and the classical baselines on noisy copies of DATA (results.csv, results.md, plots).

    imdnet is `imd denoise`'s default (the guided transfer); imdnet-normals and imdnet-displacement score the
    other transfers on the same noisy copies and parametrization. A mesh that fails is reported and skipped
    (exit 2 once the others are scored).
    """
    from rich.console import Console

    console = Console(stderr=True)
    with user_errors():
        paths = _mesh_files(data, out, workers)
        if ablation is not None:
            _ablation(ablation, paths, out, console, levels=levels, steps=steps, r=ablation_r, seed=seed,
                      max_vertices=max_vertices, params=params, remesh_r=r)
            return
        noise_levels = _parse_levels(noise)
        chosen = _parse_methods(methods)
        model = _model_file(model)
        if split != "all":
            paths = _of_split(paths, model, split)
        paths, pre_errors = _at_most(paths, max_vertices)
        names = [p.stem for p in paths]
        if len(set(names)) != len(names):
            raise UserError("two meshes share a file name (stem); names identify results")
        render_b = render_noise if render_noise is not None else noise_levels[len(noise_levels) // 2]
        if render_meshes and render_b not in noise_levels:
            raise UserError(f"--render-noise {render_b:g} is not one of --noise {noise}")
        from imdnet.benchmark import IMDNET_METHODS
        from imdnet.pipeline import DEFAULT_MODEL

        with removing_new_folder(out):  # a run stopped before writing a result leaves no folder
            uses_model = any(m in IMDNET_METHODS for m in chosen)
            _check_settings(out, (model or DEFAULT_MODEL) if uses_model or r is None else None, r, seed, paths)
            (out / "meshes").mkdir(exist_ok=True)
            jobs = [{"mesh": p.stem, "path": str(p), "levels": noise_levels, "methods": chosen, "seed": seed,
                     "model": str(model) if model else None, "r": r, "out": str(out),
                     "threads": max(1, (os.cpu_count() or 1) // workers), "keep": k < render_meshes,
                     "render_b": render_b} for k, p in enumerate(paths)]
            errors = []
            for res in pre_errors:
                _report(console, res, errors)
            console.print(f"imd bench: {len(jobs)} meshes × {len(noise_levels)} noise levels × "
                          f"{len(chosen)} methods (+ noisy), {workers} worker(s) → {out}")
            _run_jobs(jobs, workers, console, errors)
            rows = _read_cells(out, set(names), noise_levels, ["noisy"] + chosen)
            if not rows:
                raise UserError(f"no mesh could be benchmarked ({len(errors)} failed; see the lines above)")
            command = "imd bench " + " ".join(str(d) for d in data) + f" --noise {noise} --methods {methods} " \
                f"--seed {seed}" + (f" --split {split}" if split != "all" else "") + \
                (f" --model {model}" if model is not None else "") + (f" -r {r}" if r is not None else "") + \
                (f" --max-vertices {max_vertices}" if max_vertices else "")
            text = _write_tables(out, rows, command)
            if render_meshes and not render_available():
                console.print(f"note: no renders.png (no pyvista or matplotlib here: {RENDER_HINT})")
            elif render_meshes:
                _render_grid(out, names[:render_meshes], render_b, chosen)
            write_json_atomic(out / "bench.json", {"command": command, "meshes": names, "failed": errors})
            typer.echo(text)
        if errors:
            _partial_failure(errors, len(jobs) + len(pre_errors), out)


def _mesh_files(data: list[Path] | None, out: Path, workers: int) -> list[Path]:
    """The mesh files of DATA, after the checks every mode shares (DATA, --workers, --out)."""
    from imdnet.data.build import find_meshes

    if not data:
        raise UserError("give at least one mesh file or folder (DATA...)")
    paths = find_meshes(data)
    if not paths:
        raise UserError(f"no mesh files (OBJ, PLY, STL, OFF) in {', '.join(str(d) for d in data)}")
    if workers < 1:
        raise UserError(f"--workers must be >= 1, got {workers}")
    check_output_folder(out, "--out")
    if any(out.resolve() == p.resolve().parent for p in paths):
        raise UserError(f"--out {out} is an input folder: choose a separate output folder")
    return paths


def _ablation(ablation: str, paths: list[Path], out: Path, console, *, steps: int, params: int, **options) -> None:
    """``--ablation``: one of the paper's ablations instead of the method comparison."""
    from .bench_ablation import run_ablation

    if steps < 1 or params < 1:
        raise UserError(f"--steps and --params must be >= 1, got {steps} and {params}")
    with removing_new_folder(out):
        out.mkdir(parents=True, exist_ok=True)
        run_ablation(ablation, paths, out, console, steps=steps, params=params, **options)


def _parse_methods(text: str) -> list[str]:
    """The methods of ``--methods`` (comma-separated names of :data:`imdnet.benchmark.METHODS`)."""
    from imdnet.benchmark import METHODS

    chosen = [m.strip() for m in text.split(",") if m.strip()]
    bad = [m for m in chosen if m not in METHODS]
    if not chosen or bad:
        raise UserError(f"--methods: unknown {', '.join(bad) or '(none given)'}; choose from {', '.join(METHODS)}")
    return chosen


def _model_file(model: Path | None) -> Path | None:
    """``--model`` checked: a model file, or a run's folder (its ``model.safetensors``); None: the default model."""
    if model is not None and not model.exists():
        raise UserError(f"--model {model}: no such file")
    if model is not None and model.is_dir():
        model = model / "model.safetensors"  # a run's checkpoint folder, as load_model reads it
        if not model.is_file():
            raise UserError(f"--model {model.parent}: a folder without model.safetensors")
    return model


def _of_split(paths: list[Path], model: Path | None, split: str) -> list[Path]:
    """The meshes among the model's recorded ``split`` ("val" or "train") shapes, matched by file name."""
    from imdnet.checkpoint import load_model
    from imdnet.pipeline import load_default_model

    _, info = load_model(model) if model else load_default_model()
    names = set(info.get(f"{split}_shapes", []))
    if not names:
        raise UserError(f"the model has no recorded {split} shapes: use --split all")
    paths = [p for p in paths if p.stem in names]
    if not paths:
        raise UserError(f"none of the meshes is among the model's {split} shapes")
    return paths


def _at_most(paths: list[Path], max_vertices: int) -> tuple[list[Path], list[dict]]:
    """The meshes with at most ``max_vertices`` vertices (0: all), and the failures of those that did not load."""
    if not max_vertices:
        return paths, []
    from sphparam.io import MeshIOError, load_mesh

    kept, errors = [], []
    for p in paths:
        try:
            if len(load_mesh(p)[0]) <= max_vertices:
                kept.append(p)
        except MeshIOError as e:  # reported with the other failed meshes
            errors.append({"mesh": p.stem, "done": 0, "error": f"MeshIOError: {e}"})
    return kept, errors


def _run_jobs(jobs: list[dict], workers: int, console, errors: list) -> None:
    """Every mesh's missing cells (:func:`_mesh_job`), in this process or in ``workers`` worker processes
    (:func:`imdnet.batch.run_jobs`); each mesh's outcome reported as it ends, the failures added to ``errors``."""
    from imdnet.batch import run_jobs

    from ._kernels import DENOISE_STAGES, compile_notice

    compile_notice(console, DENOISE_STAGES["guided"])
    # worker_signals: the SIGTERM that ends the workers on Ctrl-C or an error ends each at once, leaving no
    # temporary file
    for outcome in run_jobs(_mesh_job, jobs, workers=workers, initializer=worker_signals, start_method="spawn"):
        res = outcome.result if outcome.lost is None else \
            {"mesh": jobs[outcome.index]["mesh"], "done": 0, "error": outcome.lost}
        _report(console, res, errors)


def _partial_failure(errors: list[dict], n_meshes: int, out: Path) -> None:
    """A partial failure: exit 2, as `imd dataset build`; exit 1 if one failed for a bug."""
    bugs = [e for e in errors if e.get("bug")]
    first = (bugs or errors)[0]
    line = f"{len(errors)} of {n_meshes} meshes failed (listed in {out / 'bench.json'}); " \
           f"first: {first['mesh']}: {first['error']}"
    if bugs:
        typer.echo(f"imd: bug: {line} ({BUG_HINT})", err=True)
        raise typer.Exit(1)
    fail(line)


def _check_settings(out: Path, model: Path | None, r: int | None, seed: int, paths) -> None:
    """Cells are reused only under the same model (None: no model used), level, seed and mesh files: record
    them in ``out/settings.json`` and refuse a mismatch."""
    import hashlib

    def digest(p: Path) -> str:
        return hashlib.sha256(Path(p).read_bytes()).hexdigest()

    settings = {"model_sha256": digest(model) if model is not None else None, "r": r, "seed": seed,
                "meshes_sha256": {p.stem: digest(p) for p in paths}}
    path = out / "settings.json"
    if path.is_file():
        old = json.loads(path.read_text())
        changed = [label for k, label in (("model_sha256", "model"), ("r", "-r"), ("seed", "seed"))
                   if old.get(k) != settings[k]]
        changed += [f"mesh {name}" for name, h in settings["meshes_sha256"].items()
                     if old.get("meshes_sha256", {}).get(name, h) != h]
        if changed:
            raise UserError(f"--out {out} holds results made with another {', '.join(changed)}: "
                            "use a new --out folder (or delete it) to rerun")
        settings["meshes_sha256"] = {**old.get("meshes_sha256", {}), **settings["meshes_sha256"]}
    (out / "cells").mkdir(parents=True, exist_ok=True)
    write_json_atomic(path, settings)


def _report(console, res: dict, errors: list) -> None:
    """Print one mesh's outcome (its traceback too under --debug); a failure is added to ``errors``."""
    trace = res.pop("traceback", None)
    if trace and debugging():
        console.file.write(trace)
    if res["error"]:
        errors.append(res)
        console.print(f"imd bench: {res['mesh']}: {res['error']}", style="red", markup=False, highlight=False,
                      soft_wrap=True)
    else:
        console.print(f"  {res['mesh']}: {res['done']} new cells")
