"""`imd denoise`: the user's main job."""

from __future__ import annotations

from pathlib import Path

import typer

from ._common import (
    REPAIR_HINT,
    Stages,
    UserError,
    check_device,
    check_distinct_outputs,
    check_output_path,
    user_errors,
    write_json_atomic,
)


def denoise_command(
    inp: Path = typer.Argument(..., metavar="IN", help="Noisy closed genus-0 mesh (OBJ, PLY, STL or OFF)."),
    out: Path = typer.Option(..., "-o", "--output", help="Denoised mesh (format by extension)."),
    model: Path = typer.Option(None, "--model", help="Model file (.safetensors); default: the shipped model."),
    r: int = typer.Option(None, "-r", help="Icosphere level (default: the model's)."),
    connectivity: str = typer.Option("original", "--connectivity", help="original|icosphere."),
    render: Path = typer.Option(None, "--render", help="Write a before/after PNG here."),
    gt: Path = typer.Option(None, "--gt", help="Ground-truth mesh (same connectivity) for errors + heat map."),
    device: str = typer.Option("cpu", "--device", help="cpu|cuda|cuda:N."),
    report: Path = typer.Option(None, "--report", help="Write timings and statistics as JSON."),
    threads: int = typer.Option(None, "--threads", help="torch CPU threads (default: torch's)."),
    seed: int = typer.Option(0, "--seed", help="Parametrization seed."),
    transfer: str = typer.Option("guided", "--transfer",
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
) -> None:
    """Denoise IN with IMD-Net and write the result in your own connectivity (or on the icosphere).

    A result in your connectivity that the pipeline could not make well is refused (exit 2, one line saying why,
    nothing written): more faces turned over than the noise had turned in IN (+ 1 in 1000), or a vertex moved
    beyond a bound derived from the noise measured on IN (at most a quarter of IN's thinnest extent); an
    extremely anisotropic shape, e.g. a sphere scaled 1000:1:1, is the usual cause. --report has the numbers.
    """
    from rich.console import Console

    console = Console(stderr=True)
    with user_errors(None if repair else REPAIR_HINT.replace("fix: ", "fix: pass --repair, or ")):
        import numpy as np
        import torch

        from imdnet.checkpoint import load_model
        from imdnet.denoise import TRANSFERS, load_default_model, run
        from sphparam.io import MESH_SUFFIXES, load_mesh, save_mesh

        if connectivity not in ("original", "icosphere"):
            raise ValueError(f"--connectivity must be original or icosphere, got {connectivity!r}")
        if transfer not in TRANSFERS:
            raise ValueError(f"--transfer must be one of {', '.join(TRANSFERS)}, got {transfer!r}")
        if refine is not None and refine < 0:
            raise ValueError(f"--refine must be >= 0, got {refine}")
        guided = _guided_options(transfer, strength, sigma_n, sigma_g, sigma_p, normal_iters)
        check_device(device)
        if r is not None and not 1 <= r <= 8:
            raise ValueError(f"-r must be in 1..8, got {r}")
        if threads is not None:
            if threads < 1:
                raise ValueError(f"--threads must be >= 1, got {threads}")
            torch.set_num_threads(threads)
        check_output_path(inp, out, MESH_SUFFIXES)
        for extra in (render, report):
            if extra is not None:
                check_output_path(inp, extra)
        check_distinct_outputs(**{"-o": out, "--render": render, "--report": report})
        if render is not None and render.suffix.lower() != ".png":
            raise ValueError(f"--render must name a .png file, got {render}")
        stages = Stages()
        with stages("read"):
            V, F = load_mesh(inp)
            Vgt = None
            if gt is not None:
                Vgt, Fgt = load_mesh(gt)
                if Vgt.shape != V.shape or not np.array_equal(Fgt, F):
                    raise ValueError(f"--gt {gt} must have the same vertices count and faces as {inp}")
        repaired = None
        if repair:
            repaired = _repair_if_needed(V, F, gt, inp, stages, console)
            if repaired is not None:
                V, F = repaired.V, repaired.F
        with stages("load model"):
            net, info = load_model(model, device) if model is not None else load_default_model(device)
        from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

        with Progress(TextColumn("{task.description}"), BarColumn(), TimeElapsedColumn(), console=console,
                      transient=True) as bar:
            task = bar.add_task("denoise", total=1.0)
            res = run(V, F, net, r=r, seed=seed, device=device, transfer=transfer, refine=refine, **guided,
                      progress=lambda st, fr: bar.update(task, completed=fr, description=st))
        trust = res.fidelity
        if connectivity == "original" and not trust["ok"]:  # refused: one line, exit 2, nothing written
            hint = "" if res.transfer == "guided" else "; the default --transfer guided may do better"
            raise UserError(f"the denoised mesh is not trustworthy, nothing was written: {trust['problem']}{hint}")
        for note in res.notes:
            console.print(f"note: {note}")
        stages.times.update(res.seconds)
        with stages("write"):
            if connectivity == "original":
                Vout, Fout = res.vertices, F
            else:
                Vout, Fout = res.icosphere_vertices, res.icosphere_faces
            save_mesh(out, Vout, Fout)
        stats = {"input": str(inp), "output": str(out), "vertices": int(len(V)), "faces": int(len(F)), "r": res.r,
                 "connectivity": connectivity, "transfer": res.transfer, "refine": res.refine,
                 "seconds": {k: round(v, 4) for k, v in stages.times.items()}, "seconds_total": round(stages.total, 4)}
        stats["check"] = {k: v if not isinstance(v, float) or np.isfinite(v) else None for k, v in trust.items()}
        if res.transfer == "guided":
            stats["noise_estimate"] = res.noise_estimate
            # JSON has no inf / nan: an infinite width (that term off) or no residual is written as null
            stats["filter"] = {k: v if not isinstance(v, float) or np.isfinite(v) else None
                               for k, v in res.filter.items()}
        if repaired is not None:
            stats["repair_notes"] = repaired.notes
        if Vgt is not None:
            from imdnet.metrics import angular_error, distance_error

            stats["E_theta_noisy"] = float(angular_error(V, Vgt, F))
            stats["E_theta"] = float(angular_error(res.vertices, Vgt, F))
            stats["E_D_noisy"] = float(distance_error(V, Vgt))
            stats["E_D"] = float(distance_error(res.vertices, Vgt))
        if render is not None:
            with stages("render"):
                from ._render import render as render_png

                panels = [{"title": "input", "V": V, "F": F}, {"title": "denoised (IMD-Net)", "V": Vout, "F": Fout}]
                if Vgt is not None:
                    err = np.linalg.norm(res.vertices - Vgt, axis=1)
                    panels.append({"title": "error: distance to ground truth", "V": res.vertices, "F": F,
                                   "scalars": err,
                                   "clim": (0.0, float(np.percentile(err, 99)) or 1.0), "scalar_title": "distance"})
                    panels.append({"title": "ground truth", "V": Vgt, "F": F})
                stats["render_backend"] = render_png(render, panels)
        if report is not None:
            write_json_atomic(report, stats)
    parts = ", ".join(f"{k} {v:.2f} s" for k, v in stages.times.items())
    how = f"original, {stats['transfer']} transfer, {stats['refine']} iterations" if connectivity == "original" \
        else connectivity
    if connectivity == "original" and res.transfer == "guided":
        p = res.filter
        how = (f"original, guided transfer: noise b ≈ {res.noise_estimate:.3f}, filtered for b = {p['b']:.3f} "
               f"as a {p['content']} surface (σ_n {p['sigma_n']:.2f}, σ_g {p['sigma_g']:.2f}, "
               f"σ_p {p['sigma_p']:.2f}, {p['normal_iters']} normal iterations in at most {p['rounds']} rounds of "
               f"{p['normal_iters_max']}, "
               f"≤ {res.refine} vertex iterations)")
    line = f"denoised {inp.name}: {len(V)} vertices, r={res.r} → {out} ({how}); {parts}; total {stages.total:.2f} s"
    if Vgt is not None:
        line += f"; E_θ {stats['E_theta_noisy']:.2f}° → {stats['E_theta']:.2f}°"
    Console().print(line, highlight=False)


def _guided_options(transfer, strength, sigma_n, sigma_g, sigma_p, normal_iters) -> dict:
    """The keyword arguments of ``imdnet.denoise.run`` for the "guided" options given on the command line."""
    given = {k: v for k, v in (("sigma_n", sigma_n), ("sigma_g", sigma_g), ("sigma_p", sigma_p),
                               ("normal_iters", normal_iters)) if v is not None}
    if strength != "auto":
        try:
            given["strength"] = float(strength)
        except ValueError:
            raise ValueError(f"--strength must be auto or a noise level b >= 0, got {strength!r}") from None
        if not (given["strength"] >= 0 and given["strength"] < float("inf")):
            raise ValueError(f"--strength must be auto or a noise level b >= 0, got {strength!r}")
    if transfer != "guided" and given:
        flags = ", ".join("--" + k.replace("_", "-") for k in given)
        raise ValueError(f"{flags} only apply to --transfer guided, got --transfer {transfer}")
    for key in ("sigma_n", "sigma_g", "sigma_p"):
        if key in given and not (given[key] > 0 and given[key] < float("inf")):
            raise ValueError(f"--{key.replace('_', '-')} must be > 0, got {given[key]}")
    if given.get("normal_iters", 0) < 0:
        raise ValueError(f"--normal-iters must be >= 0, got {normal_iters}")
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
        raise ValueError(f"--gt cannot be used with --repair here: {inp} needs repair ({problem}), and the repaired "
                         "mesh no longer has the ground truth's vertices and faces")
    with stages("repair"):
        res = repair(V, F)
    console.print(f"note: {inp.name} is not a closed genus-0 mesh ({problem}); repaired first: "
                  f"{len(res.V)} vertices, Hausdorff {res.distance['hausdorff']:.3g} "
                  f"({res.hausdorff['hausdorff']:.2e} of the bbox diagonal)",
                  markup=False, highlight=False, soft_wrap=True)
    return res
