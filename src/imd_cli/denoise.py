"""`imd denoise`: the user's main job."""

from __future__ import annotations

from pathlib import Path

import typer

from ._common import (
    BUG_HINT,
    RENDER_HINT,
    REPAIR_HINT,
    Stages,
    UserError,
    check_device,
    check_distinct_outputs,
    check_output_folder,
    check_output_path,
    choice,
    debugging,
    describe,
    describe_bug,
    fail,
    is_user_error,
    removing_new_folder,
    render_available,
    user_errors,
    worker_signals,
    write_json_atomic,
)
from .dataset import EXECUTOR_HELP, EXECUTORS, SCHEDULER_HELP, check_executor_options

CONNECTIVITIES = ("original", "icosphere")
#: imdnet.pipeline.TRANSFERS (kept here so that --help imports no torch; tests/test_cli.py checks they agree)
TRANSFERS = ("guided", "normals", "displacement")
#: what a failed file of a batch, or a single IN, adds to a topology problem that `imd repair` fixes
_HINT = REPAIR_HINT.replace("fix: ", "fix: pass --repair, or ")


def denoise_command(
    inputs: list[Path] = typer.Argument(..., metavar="IN", help="Noisy closed genus-0 mesh (OBJ, PLY, STL or "
                                        "OFF); several files, folders of them or glob patterns denoise a batch."),
    out: Path = typer.Option(..., "-o", "--output", help="Denoised mesh (format by extension); for a batch (several "
                             "IN, a folder, a glob, or -o an existing folder) the folder for DIR/<IN's name>."),
    model: Path = typer.Option(None, "--model", help="Model file (.safetensors); default: the shipped model."),
    r: int = typer.Option(None, "-r", "--level", help="Icosphere level (default: the model's)."),
    connectivity: str = typer.Option("original", "--connectivity", **choice("--connectivity", CONNECTIVITIES),
                                     help="The result in your connectivity, or on the icosphere."),
    render: Path = typer.Option(None, "--render", help="Write a before/after PNG here."),
    gt: Path = typer.Option(None, "--gt", help="Ground-truth mesh (same connectivity) for errors + heat map."),
    device: str = typer.Option("cpu", "--device", help="cpu|cuda|cuda:N."),
    report: Path = typer.Option(None, "--report", help="Write timings and statistics as JSON."),
    threads: int = typer.Option(None, "--threads", help="torch CPU threads (default: torch's)."),
    seed: int = typer.Option(0, "--seed", help="Parametrization seed."),
    transfer: str = typer.Option("guided", "--transfer", **choice("--transfer", TRANSFERS),
                                 help="Back to the original connectivity: guided (your mesh's own normals filtered, "
                                      "steered by the network) | normals (vertex update of the input towards the "
                                      "network's normals) | displacement (the network's displacements)."),
    refine: int = typer.Option(None, "--refine", help="Vertex-update iterations (default: at most 20 for guided, "
                                                      "3 for normals, 10 for displacement)."),
    strength: str = typer.Option("auto", "--strength",
                                 help="guided: the noise level b to filter for (auto: measured on IN)."),
    sigma_n: float = typer.Option(None, "--sigma-n", help="guided: range width on the normals (overrides "
                                                          "--strength's)."),
    sigma_g: float = typer.Option(None, "--sigma-g", help="guided: range width on the network's field (overrides "
                                                          "--strength's)."),
    sigma_p: float = typer.Option(None, "--sigma-p", help="guided: range width on the patch guidance normals "
                                                          "(overrides --strength's)."),
    normal_iters: int = typer.Option(None, "--normal-iters", help="guided: the most normal filtering iterations "
                                                                  "per round (overrides --strength's)."),
    repair: bool = typer.Option(False, "--repair/--no-repair",
                                help="If IN is not closed genus 0, run `imd repair` on it first (in memory; "
                                     "--connectivity original then means the repaired mesh's)."),
    workers: int = typer.Option(None, "--workers", help="Batch: meshes denoised in parallel (processes; default 1, "
                                "--executor dask without --scheduler: one per CPU core)."),
    executor: str = typer.Option("local", "--executor", **choice("--executor", EXECUTORS),
                                 help="Batch: " + EXECUTOR_HELP),
    scheduler: str = typer.Option(None, "--scheduler", metavar="ADDRESS", help="Batch: " + SCHEDULER_HELP),
) -> None:
    """Denoise IN with IMD-Net and write the result in your own connectivity (or on the icosphere).

    A result in your connectivity that the pipeline could not make well is refused (exit 2, one line saying why,
    nothing written): more faces turned over than the noise had turned in IN (+ 1 in 1000), or a vertex moved
    beyond a bound derived from the noise measured on IN (at most a quarter of IN's thinnest extent); an
    extremely anisotropic shape, e.g. a sphere scaled 1000:1:1, is the usual cause. --report has the numbers.

    A batch (`imd denoise a.ply b.ply scans/ -o OUT_DIR`, glob patterns too) writes OUT_DIR/<IN's name> for each
    input, reports a failed file on stderr and goes on, prints one table at the end and exits 2 if any failed;
    --executor dask runs it on a dask.distributed cluster (docs/scaling.md).
    """
    if _is_batch(inputs, out):
        return _batch(inputs, out, model=model, r=r, connectivity=connectivity, render=render, gt=gt, device=device,
                      report=report, threads=threads, seed=seed, transfer=transfer, refine=refine, strength=strength,
                      sigma_n=sigma_n, sigma_g=sigma_g, sigma_p=sigma_p, normal_iters=normal_iters, repair=repair,
                      workers=workers, executor=executor, scheduler=scheduler)
    inp = inputs[0]
    from rich.console import Console

    console = Console(stderr=True)
    with user_errors(None if repair else _HINT):
        from imdnet.checkpoint import load_model
        from imdnet.pipeline import load_default_model
        from sphparam.io import save_mesh

        if executor != "local" or scheduler is not None:
            raise UserError("--executor and --scheduler run a batch: give several IN, a folder or -o DIR")
        guided = _check_single(inp, out, render=render, report=report, workers=workers, refine=refine, r=r,
                               threads=threads, device=device, options=(transfer, strength, sigma_n, sigma_g, sigma_p,
                                                                        normal_iters))
        stages = Stages()
        V, F, Vgt = _read(inp, gt, stages)
        repaired = _repair_if_needed(V, F, gt, inp, stages, console) if repair else None
        if repaired is not None:
            V, F = repaired.V, repaired.F
        with stages("load model"):
            net, _ = load_model(model, device) if model is not None else load_default_model(device)
        res = _denoise_with_progress(V, F, net, console, r=r, seed=seed, device=device, transfer=transfer,
                                     refine=refine, **guided)
        if connectivity == "original":
            _refuse_untrustworthy(res)  # one line, exit 2, nothing written
        for note in res.notes:
            console.print(f"note: {note}")
        stages.times.update(res.seconds)
        Vout, Fout = (res.vertices, F) if connectivity == "original" else (res.icosphere_vertices, res.icosphere_faces)
        with stages("write"):
            save_mesh(out, Vout, Fout)
        stats = _single_stats(inp, out, V, F, Vgt, res, connectivity, stages, repaired)
        if render is not None:
            with stages("render"):
                stats["render_backend"] = _render_result(render, V, F, Vout, Fout, Vgt, res)
        if report is not None:
            write_json_atomic(report, stats)
    Console().print(_summary_line(inp, out, len(V), res, stats, connectivity, stages), highlight=False)


# ---- the steps of `imd denoise IN -o OUT` ----

def _check_single(inp, out, *, render, report, workers, refine, r, threads, device, options) -> dict:
    """Every option of a single input checked (``--threads`` applied) before the mesh is read; returns the keyword
    arguments of the guided transfer (:func:`_guided_options` of ``options``)."""
    import torch

    from sphparam.io import MESH_SUFFIXES

    if workers is not None and workers < 1:
        raise UserError(f"--workers must be >= 1, got {workers}")
    if refine is not None and refine < 0:
        raise UserError(f"--refine must be >= 0, got {refine}")
    guided = _guided_options(*options)
    check_device(device)
    if r is not None and not 1 <= r <= 8:
        raise UserError(f"-r must be in 1..8, got {r}")
    if threads is not None:
        if threads < 1:
            raise UserError(f"--threads must be >= 1, got {threads}")
        torch.set_num_threads(threads)
    check_output_path(inp, out, MESH_SUFFIXES)
    for extra in (render, report):
        if extra is not None:
            check_output_path(inp, extra)
    check_distinct_outputs(**{"-o": out, "--render": render, "--report": report})
    if render is not None and render.suffix.lower() != ".png":
        raise UserError(f"--render must name a .png file, got {render}")
    if render is not None and not render_available():
        raise UserError(f"--render needs pyvista or matplotlib: {RENDER_HINT}")
    return guided


def _read(inp, gt, stages):
    """``(V, F, Vgt)``: the input mesh and the ground truth's vertices (None without ``--gt``)."""
    import numpy as np

    from sphparam.io import load_mesh

    with stages("read"):
        V, F = load_mesh(inp)
        Vgt = None
        if gt is not None:
            Vgt, Fgt = load_mesh(gt)
            if Vgt.shape != V.shape or not np.array_equal(Fgt, F):
                raise UserError(f"--gt {gt} must have the same vertices count and faces as {inp}")
    return V, F, Vgt


def _denoise_with_progress(V, F, net, console, **kwargs):
    """``imdnet.pipeline.denoise_mesh`` under a spinner, its clock and the current stage (transient, stderr)."""
    from rich.progress import BarColumn, Progress, SpinnerColumn, TextColumn, TimeElapsedColumn

    from imdnet.pipeline import denoise_mesh

    from ._kernels import DENOISE_STAGES, compile_notice, progress_label

    label = progress_label(compile_notice(console, DENOISE_STAGES[kwargs["transfer"]]))  # a cold numba cache
    with Progress(SpinnerColumn(), TextColumn("{task.description}"), BarColumn(), TimeElapsedColumn(),
                  console=console, transient=True) as bar:  # the spinner and the clock tick while numba compiles
        task = bar.add_task(label("denoise"), total=1.0)
        return denoise_mesh(V, F, net, **kwargs,
                            progress=lambda st, fr: bar.update(task, completed=fr, description=label(st)))


def _refuse_untrustworthy(res) -> None:
    """A result in the input's connectivity that failed the pipeline's check is refused (nothing is written)."""
    if not res.fidelity["ok"]:
        hint = "" if res.transfer == "guided" else "; the default --transfer guided may do better"
        raise UserError(f"the denoised mesh is not trustworthy, nothing was written: {res.fidelity['problem']}{hint}")


def _finite(values: dict) -> dict:
    """JSON has no inf / nan: an infinite width (that term off) or no residual is written as null."""
    import numpy as np

    return {k: v if not isinstance(v, float) or np.isfinite(v) else None for k, v in values.items()}


def _single_stats(inp, out, V, F, Vgt, res, connectivity, stages, repaired) -> dict:
    """What ``--report`` writes for one input."""
    stats = {"input": str(inp), "output": str(out), "vertices": int(len(V)), "faces": int(len(F)), "r": res.r,
             "connectivity": connectivity, "transfer": res.transfer, "refine": res.refine,
             "seconds": {k: round(v, 4) for k, v in stages.times.items()}, "seconds_total": round(stages.total, 4)}
    stats["check"] = _finite(res.fidelity)
    if res.transfer == "guided":
        stats["noise_estimate"] = res.noise_estimate
        stats["filter"] = _finite(res.filter)
    if repaired is not None:
        stats["repair_notes"] = repaired.notes
    if Vgt is not None:
        from imdnet.metrics import angular_error, distance_error

        stats["E_theta_noisy"] = float(angular_error(V, Vgt, F))
        stats["E_theta"] = float(angular_error(res.vertices, Vgt, F))
        stats["E_D_noisy"] = float(distance_error(V, Vgt))
        stats["E_D"] = float(distance_error(res.vertices, Vgt))
    return stats


def _render_result(path, V, F, Vout, Fout, Vgt, res) -> str:
    """The before / after PNG (with ``--gt``: the error heat map and the ground truth too); returns the backend."""
    import numpy as np

    from ._render import render as render_png

    panels = [{"title": "input", "V": V, "F": F}, {"title": "denoised (IMD-Net)", "V": Vout, "F": Fout}]
    if Vgt is not None:
        from ._render import error_panel

        err = np.linalg.norm(res.vertices - Vgt, axis=1)  # coloured as % of the ground truth's diagonal
        panels.append(error_panel("error vs ground truth", res.vertices, F, err, Vgt))
        panels.append({"title": "ground truth", "V": Vgt, "F": F})
    return render_png(path, panels)


def _summary_line(inp, out, n_vertices, res, stats, connectivity, stages) -> str:
    """The one stdout line of a single input: what was made, how, and the time of every stage."""
    parts = ", ".join(f"{k} {v:.2f} s" for k, v in stages.times.items())
    how = f"original, {stats['transfer']} transfer, {stats['refine']} iterations" if connectivity == "original" \
        else connectivity
    if connectivity == "original" and res.transfer == "guided":
        p = res.filter
        how = (f"original, guided transfer: noise b ≈ {res.noise_estimate:.3f}, filtered for b = {p['b']:.3f} "
               f"as a {p['content']} surface (σ_n {p['sigma_n']:.2f}, σ_g {p['sigma_g']:.2f}, "
               f"σ_p {p['sigma_p']:.2f}, {p['normal_iters']} normal iterations in at most {p['rounds']} rounds of "
               f"{p['normal_iters_max']}" + (f" and a polish of {p['polish_iters']} (σ_n {p['polish_sigma_n']:.2f})"
                                           if p.get("polish_iters") else "") +
               f", ≤ {res.refine} vertex iterations)")
    line = f"denoised {inp.name}: {n_vertices} vertices, r={res.r} → {out} ({how}); {parts}; total {stages.total:.2f} s"
    if "E_theta" in stats:
        line += f"; E_θ {stats['E_theta_noisy']:.2f}° → {stats['E_theta']:.2f}°"
    return line


def _guided_options(transfer, strength, sigma_n, sigma_g, sigma_p, normal_iters) -> dict:
    """The keyword arguments of ``imdnet.pipeline.denoise_mesh`` for the "guided" options given on the command line."""
    given = {k: v for k, v in (("sigma_n", sigma_n), ("sigma_g", sigma_g), ("sigma_p", sigma_p),
                               ("normal_iters", normal_iters)) if v is not None}
    if strength != "auto":
        try:
            given["strength"] = float(strength)
        except ValueError:
            raise UserError(f"--strength must be auto or a noise level b >= 0, got {strength!r}") from None
        if not (given["strength"] >= 0 and given["strength"] < float("inf")):
            raise UserError(f"--strength must be auto or a noise level b >= 0, got {strength!r}")
    if transfer != "guided" and given:
        flags = ", ".join("--" + k.replace("_", "-") for k in given)
        raise UserError(f"{flags} only apply to --transfer guided, got --transfer {transfer}")
    for key in ("sigma_n", "sigma_g", "sigma_p"):
        if key in given and not (given[key] > 0 and given[key] < float("inf")):
            raise UserError(f"--{key.replace('_', '-')} must be > 0, got {given[key]}")
    if given.get("normal_iters", 0) < 0:
        raise UserError(f"--normal-iters must be >= 0, got {normal_iters}")
    return given


def _repair_if_needed(V, F, gt, inp, stages, console):
    """``sphparam.repair`` of a mesh that fails the closed-genus-0 check (else None); the input file is untouched."""
    import sphparam
    from sphparam.repair import repair

    try:
        sphparam.validate_mesh(V, F, orient=True)
        return None
    except sphparam.MeshTopologyError as e:
        if e.test in ("shape", "dtype", "finite", "index"):
            raise  # unusable arrays: nothing to repair
        problem = str(e)
    if gt is not None:
        raise UserError(f"--gt cannot be used with --repair here: {inp} needs repair ({problem}), and the repaired "
                        "mesh no longer has the ground truth's vertices and faces")
    from ._kernels import compile_notice

    compile_notice(console, ["repair"])
    with stages("repair"):
        res = repair(V, F)
    console.print(f"note: {inp.name} is not a closed genus-0 mesh ({problem}); repaired first: "
                  f"{len(res.V)} vertices, Hausdorff {res.distance['hausdorff']:.3g} "
                  f"({res.hausdorff['hausdorff']:.2e} of the bbox diagonal)",
                  markup=False, highlight=False, soft_wrap=True)
    return res


# ---- batch: `imd denoise IN... -o DIR` ----

_GLOB = frozenset("*?[")


def _is_batch(inputs: list[Path], out: Path) -> bool:
    """Several inputs, a folder, a glob pattern that names no file, or ``-o`` an existing folder (or ending in
    a slash): a batch. One existing (or missing) file with ``-o FILE`` is the single-mesh command of before."""
    if len(inputs) > 1 or str(out).endswith(("/", "\\")) or Path(out).is_dir():
        return True
    one = Path(inputs[0])
    return one.is_dir() or (not one.exists() and bool(_GLOB & set(str(one))))


def _expand(inputs: list[Path], suffixes: tuple[str, ...]) -> list[Path]:
    """The files of a batch: files as given, the mesh files of a folder (sorted, not recursive), the matches of
    a glob pattern (sorted); duplicates once. A missing file stays (it fails alone); an empty folder or a
    pattern that matches nothing is refused."""
    import glob

    files: list[Path] = []
    for item in inputs:
        p = Path(item)
        if p.is_dir():
            found = sorted(q for q in p.iterdir() if q.is_file() and q.suffix.lower() in suffixes)
            if not found:
                raise UserError(f"{p}: no mesh files ({', '.join(suffixes)}) in this folder")
        elif not p.exists() and _GLOB & set(str(p)):
            found = sorted(Path(q) for q in glob.glob(str(p)) if Path(q).is_file() and Path(q).suffix.lower()
                           in suffixes)
            if not found:
                raise UserError(f"{p}: no mesh file matches this pattern")
        else:
            found = [p]
        files.extend(found)
    seen: set = set()
    unique = []
    for f in files:
        key = f.resolve()
        if key not in seen:
            seen.add(key)
            unique.append(f)
    return unique


def _failure(e: BaseException, repair: bool) -> dict:
    """What a batch row records for a failed file: its one-line ``reason``, worded as :func:`user_errors` words a
    single input's error; for a bug (not :func:`is_user_error`) also ``bug`` and the ``traceback`` (printed by
    the parent with --debug, never written to the report)."""
    import traceback

    if is_user_error(e):
        return {"reason": describe(e, None if repair else _HINT)}
    return {"reason": f"bug: {describe_bug(e)}", "bug": True,
            "traceback": "".join(traceback.format_exception(type(e), e, e.__traceback__))}


#: a batch worker's model, loaded once per process: {(model file, device): model}
_MODELS: dict = {}


def _batch_job(job: dict) -> dict:
    """Denoise one file of a batch; returns its row (status "denoised" or "failed" with its reason). Nothing is
    written for a failed file (the write is atomic: no temporary file is left either)."""
    import time

    import numpy as np
    import torch

    from imdnet.checkpoint import load_model
    from imdnet.pipeline import denoise_mesh, load_default_model
    from sphparam.io import load_mesh, save_mesh

    t0 = time.perf_counter()
    row = {"input": job["input"], "output": job["output"], "status": "failed", "notes": []}
    # the paths as given; on a cluster, from the batch's working directory (a worker need not share it)
    inp, out = (Path(job["cwd"], job[k]) for k in ("input", "output"))
    try:
        if job["threads"]:
            torch.set_num_threads(job["threads"])
        model = str(Path(job["cwd"], job["model"])) if job["model"] else None
        key = (model, job["device"])
        if key not in _MODELS:
            _MODELS[key] = (load_model(model, job["device"]) if model else load_default_model(job["device"]))[0]
        V, F = load_mesh(inp)
        n_in = len(V)
        if job["repair"]:
            from rich.console import Console

            repaired = _repair_if_needed(V, F, None, inp, Stages(), Console(stderr=True, quiet=True))
            if repaired is not None:
                V, F = repaired.V, repaired.F
                row["notes"].append(f"not a closed genus-0 mesh: repaired first ({len(V)} vertices)")
        res = denoise_mesh(V, F, _MODELS[key], **job["run"])
        if job["connectivity"] == "original":
            _refuse_untrustworthy(res)
        row["notes"].extend(res.notes)
        if job["connectivity"] == "original":
            save_mesh(out, res.vertices, F)
        else:
            save_mesh(out, res.icosphere_vertices, res.icosphere_faces)
        row.update(status="denoised", vertices=int(n_in), r=res.r, transfer=res.transfer,
                   noise_estimate=None if res.noise_estimate is None else float(res.noise_estimate),
                   seconds_stages={k: round(v, 4) for k, v in res.seconds.items()})
        if res.noise_estimate is not None and not np.isfinite(res.noise_estimate):
            row["noise_estimate"] = None
    except KeyboardInterrupt:
        raise
    except Exception as e:  # noqa: BLE001 - one bad file must not end the batch: it is reported
        row.update(_failure(e, job["repair"]))
    row["seconds"] = round(time.perf_counter() - t0, 3)
    return row


def _batch(inputs, out, *, model, r, connectivity, render, gt, device, report, threads, seed, transfer, refine,
           strength, sigma_n, sigma_g, sigma_p, normal_iters, repair, workers, executor, scheduler) -> None:
    """`imd denoise IN... -o DIR`: every option checked and every output named before the first mesh is read."""
    import os

    from rich.console import Console
    from rich.markup import escape
    from rich.table import Table

    console = Console(stderr=True)
    with user_errors(None if repair else _HINT):
        from imdnet.batch import run_jobs
        from sphparam.io import MESH_SUFFIXES

        if render is not None or gt is not None:
            raise UserError("--render and --gt take one input: give one IN and -o FILE")
        check_executor_options(executor, workers, scheduler)
        if refine is not None and refine < 0:
            raise UserError(f"--refine must be >= 0, got {refine}")
        if r is not None and not 1 <= r <= 8:
            raise UserError(f"-r must be in 1..8, got {r}")
        if threads is not None and threads < 1:
            raise UserError(f"--threads must be >= 1, got {threads}")
        guided = _guided_options(transfer, strength, sigma_n, sigma_g, sigma_p, normal_iters)
        check_device(device)
        if model is not None and not Path(model).is_file():
            raise UserError(f"--model {model}: model file not found")
        out = Path(out)
        if out.suffix.lower() in MESH_SUFFIXES and not out.is_dir():
            raise UserError(f"-o {out}: a batch writes one mesh per input, give a folder (-o DIR)")
        files = _expand(inputs, MESH_SUFFIXES)
        check_output_folder(out, "-o")
        targets: dict = {}
        for f in files:
            name = f.stem + (f.suffix.lower() if f.suffix.lower() in MESH_SUFFIXES else ".ply")
            target = out / name
            if target.resolve() in targets:
                raise UserError(f"{targets[target.resolve()]} and {f} would both be written to {target}: "
                                "denoise them into different folders")
            if f.exists() and target.exists() and os.path.samefile(f, target):
                raise UserError(f"-o {out} holds the input {f}: choose another folder (the input is never "
                                "overwritten)")
            targets[target.resolve()] = f
        if report is not None:
            check_output_path(files[0], report)
            if report.resolve() in targets:
                raise UserError(f"--report {report} is one of the denoised meshes: choose another name")
        cores = os.cpu_count() or 1
        if scheduler is not None:  # a cluster's worker: its own environment decides (one thread under dask worker)
            per_worker = threads
        elif executor == "dask":  # a local cluster's workers share this machine's cores
            per_worker = threads or max(1, cores // (workers or cores))
        else:
            per_worker = threads or (max(1, cores // workers) if workers and workers > 1 else None)
        run_args = {"r": r, "seed": seed, "device": device, "transfer": transfer, "refine": refine, **guided}
        jobs = [{"input": str(f), "output": str(out / t.name), "model": str(model) if model else None,
                 "device": device, "threads": per_worker, "repair": repair, "connectivity": connectivity,
                 "run": run_args, "cwd": os.getcwd() if executor == "dask" else ""} for t, f in targets.items()]
        from ._kernels import DENOISE_STAGES, compile_notice

        compile_notice(console, DENOISE_STAGES[transfer])  # the workers compile them (each its own, in parallel)
        rows: list = []

        def done(row):
            trace = row.pop("traceback", None)
            if trace and debugging():
                console.file.write(trace)
            rows.append(row)
            k, name = len(rows), Path(row["input"]).name
            if row["status"] == "failed":
                line = f"[{k}/{len(jobs)}] FAILED {name}: {row['reason']}"
            else:
                line = f"[{k}/{len(jobs)}] denoised {name} → {row['output']} ({row['seconds']:.1f} s)"
            console.print(line, highlight=False, markup=False, soft_wrap=True)
            for note in row["notes"]:
                console.print(f"note: {name}: {note}", highlight=False, markup=False, soft_wrap=True)

        with removing_new_folder(out):
            out.mkdir(parents=True, exist_ok=True)
            for outcome in run_jobs(_batch_job, jobs, executor=executor, workers=workers, scheduler=scheduler,
                                    initializer=worker_signals, start_method="spawn"):
                job = jobs[outcome.index]
                done(outcome.result if outcome.lost is None else
                     {"input": job["input"], "output": job["output"], "status": "failed", "notes": [],
                      "reason": outcome.lost, "seconds": 0.0})
            if report is not None:
                write_json_atomic(report, {"output": str(out), "files": rows})
    order = {str(f): k for k, f in enumerate(files)}
    rows.sort(key=lambda x: order.get(x["input"], 0))
    table = Table(title=f"imd denoise → {out}")
    for c in ("mesh", "status", "vertices", "noise b", "seconds", "output / reason"):
        table.add_column(c)
    for row in rows:
        ok = row["status"] == "denoised"
        b = row.get("noise_estimate")
        table.add_row(escape(Path(row["input"]).name), row["status"], str(row.get("vertices", "")),
                      f"{b:.3f}" if ok and b is not None else "", f"{row['seconds']:.1f}",
                      escape(row["output"] if ok else row["reason"]))
    stdout = Console()
    stdout.print(table)
    n_failed = sum(x["status"] == "failed" for x in rows)
    stdout.print(f"{len(rows) - n_failed} denoised, {n_failed} failed", highlight=False)
    if n_failed:
        bugs = [x for x in rows if x.get("bug")]
        first = bugs[0] if bugs else next(x for x in rows if x["status"] == "failed")
        line = f"{n_failed} of {len(rows)} meshes failed (nothing written for them); first: " \
               f"{Path(first['input']).name}: {first['reason']}"
        if bugs:  # a bug on one file: exit 1, as a single input's would
            typer.echo(f"imd: bug: {line} ({BUG_HINT})", err=True)
            raise typer.Exit(1)
        fail(line)

