"""`imd remesh`: a closed genus-0 mesh resampled as the icosphere I_r."""

from __future__ import annotations

from pathlib import Path

import typer

from ._common import (
    Stages,
    UserError,
    check_distinct_outputs,
    check_output_path,
    choice,
    progress_bar,
    user_errors,
    write_json_atomic,
)

#: sphparam.METHODS and sphparam.remesh.RULES (kept here so that --help imports neither)
METHODS = ("isometric", "conformal", "authalic", "dirichlet")
RULES = ("paper", "barycentric")


def remesh_command(
    inp: Path = typer.Argument(..., metavar="IN", help="Input mesh (OBJ, PLY, STL or OFF)."),
    out: Path = typer.Option(
        ..., "-o", "--output", help="Output mesh (binary PLY unless its extension says otherwise)."),
    r: int = typer.Option(6, "-r", "--level", help="Icosphere level: 10·4^r+2 vertices (the paper uses 6)."),
    method: str = typer.Option("isometric", "--method", **choice("--method", METHODS), help="Parametrization."),
    rule: str = typer.Option("paper", "--rule", **choice("--rule", RULES), help="Cell sampling rule."),
    report: Path = typer.Option(None, "--report", help="Also write the statistics as JSON here."),
    seed: int = typer.Option(0, "--seed", help="Seed of the parametrization (deterministic)."),
) -> None:
    """Remesh IN onto the level-r icosphere through a bijective spherical parametrization."""
    from rich.console import Console
    from rich.table import Table

    console = Console(stderr=True)
    with user_errors():
        import sphparam
        from sphparam.hausdorff import hausdorff
        from sphparam.io import MESH_SUFFIXES, load_mesh, save_mesh
        from sphparam.remesh import remesh

        if not 1 <= r <= 8:
            raise UserError(f"-r must be in 1..8, got {r}")
        check_output_path(inp, out, MESH_SUFFIXES)
        if report is not None:
            check_output_path(inp, report)
        check_distinct_outputs(**{"-o": out, "--report": report})
        stages = Stages()
        with stages("read + validate"):
            V, F = load_mesh(inp)
            V, F, fixes = sphparam.validate_mesh(V, F, orient=True)
        if fixes.get("flipped"):
            console.print("note: the mesh was oriented inwards; its faces were flipped")
        from ._kernels import compile_notice, progress_label

        label = progress_label(compile_notice(console, [] if method == "conformal" else ["parametrization"]))
        bar, callback = progress_bar(console, label("parametrize"))
        with stages("parametrize"), bar:
            S = sphparam.parametrize(V, F, method=method, seed=seed, progress=callback)
        with stages("remesh"):
            rm = remesh(V, F, S, r, rule=rule)
        with stages("hausdorff"):
            h = hausdorff(V, F, rm.vertices, rm.faces, n_samples=100_000, seed=seed)
        with stages("write"):
            save_mesh(out, rm.vertices, rm.faces)
        stats = {"input": str(inp), "output": str(out), "vertices_in": int(len(V)), "faces_in": int(len(F)),
                 "method": method, **rm.summary(), "hausdorff_bbox": h["hausdorff"], "mean_bbox": h["mean"],
                 "seconds": {k: round(v, 4) for k, v in stages.times.items()},
                 "fixes": {k: v for k, v in fixes.items() if not k.endswith("_map")}}
        if report is not None:
            write_json_atomic(report, stats)
    table = Table(title=f"imd remesh: {inp.name} → {out.name} (r={r}, {method}, rule={rule})")
    table.add_column("quantity")
    table.add_column("value", justify="right")
    table.add_row("input vertices / faces", f"{len(V)} / {len(F)}")
    table.add_row("icosphere vertices", str(len(rm.vertices)))
    s = rm.summary()
    table.add_row("cells: zero / one / multi", f"{s['cells_zero']} / {s['cells_one']} / {s['cells_multi']}")
    table.add_row("max vertices per cell", str(s["max_per_cell"]))
    table.add_row("Hausdorff / bbox diagonal", f"{h['hausdorff']:.3e}")
    table.add_row("mean distance / bbox diagonal", f"{h['mean']:.3e}")
    for k, v in stages.times.items():
        table.add_row(f"time: {k}", f"{v:.2f} s")
    table.add_row("time: total", f"{stages.total:.2f} s")
    Console().print(table)
