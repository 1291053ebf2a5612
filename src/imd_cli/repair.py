"""`imd repair`: any mesh that encloses a volume made one closed, manifold genus-0 mesh: holes filled, or rebuilt."""

from __future__ import annotations

import enum
from pathlib import Path

import typer

from ._common import Stages, UserError, check_distinct_outputs, check_output_path, user_errors, write_json_atomic


class Mode(str, enum.Enum):
    """``--mode``: the values of ``sphparam.repair(mode=...)``."""

    auto = "auto"
    holes = "holes"
    voxel = "voxel"


#: how each path reads in the table's title
_PATH = {"clean": "already valid: cleaned only", "holes": "holes filled, input vertices kept"}


def _cli_words(message: str) -> str:
    """A library message in the command line's words (``mode='voxel'`` → ``--mode voxel``)."""
    for m in Mode:
        message = message.replace(f"mode='{m.value}'", f"--mode {m.value}")
    return message


def repair_command(
    inp: Path = typer.Argument(..., metavar="IN", help="Input mesh (OBJ, PLY, STL or OFF), any topology."),
    out: Path = typer.Option(..., "-o", "--output", help="Repaired mesh (format by extension)."),
    mode: Mode = typer.Option(Mode.auto, "--mode", case_sensitive=False,
                              help="holes: fill small holes, keeping every input vertex (refused when that cannot "
                                   "give a closed genus-0 mesh); voxel: rebuild through voxels; auto: holes when "
                                   "it applies, else voxel."),
    resolution: int = typer.Option(128, "--resolution", help="Voxels along the longest bbox side (16..256)."),
    faces: int = typer.Option(None, "--faces", help="Faces of the result (default: the input's, at least 500)."),
    force: bool = typer.Option(False, "--force", help="Rebuild through voxels even an input that is already closed "
                                                      "genus 0 (not with --mode holes)."),
    report: Path = typer.Option(None, "--report", help="Also write what changed as JSON here."),
) -> None:
    """Make IN a single closed, manifold, outward genus-0 mesh (what `imd denoise` needs).

    --mode holes: fill the holes of an otherwise clean genus-0 surface with
    small smooth patches. Every input vertex is kept (same coordinates, same
    order); the patches' vertices are appended. Refused (exit 2) for a hole
    whose patch would be over 5% of the surface area, or for other defects.

    --mode voxel: rebuild through voxels (every vertex new): winding-number
    voxelisation (robust to holes and soups), cavities filled, largest
    component kept, handles cut or tunnels plugged, surface smoothed and
    decimated back to about the input size. The voxel is finer than
    --resolution gives when IN is thin (8 voxels across its thinnest extent
    at least); a result too far from IN is refused: exit 2, nothing written.

    --mode auto (default): holes when that applies, voxel otherwise. An input
    that is already valid is only cleaned (unless --force). The report gives
    the path taken and the Hausdorff distance to IN.
    """
    from rich.console import Console
    from rich.table import Table

    console = Console(stderr=True)
    with user_errors(repair_hint=None):
        import numpy as np

        from sphparam.io import MESH_SUFFIXES, load_mesh, save_mesh
        from sphparam.repair import repair

        check_output_path(inp, out, MESH_SUFFIXES)
        if report is not None:
            check_output_path(inp, report)
        check_distinct_outputs(**{"-o": out, "--report": report})
        if not 16 <= resolution <= 256:
            raise UserError(f"--resolution must be in 16..256, got {resolution}")
        if faces is not None and faces < 4:
            raise UserError(f"--faces must be >= 4, got {faces}")
        if force and mode is Mode.holes:
            raise UserError("--force rebuilds through voxels: use it with --mode voxel or auto, not --mode holes")
        stages = Stages()
        with stages("read"):
            V, F = load_mesh(inp)
        from ._kernels import compile_notice

        compile_notice(console, ["repair"])  # a cold numba cache: say so before the work
        try:
            res = repair(V, F, resolution=resolution, target_faces=faces, mode=mode.value, force=force)
        except ValueError as e:
            if getattr(e, "test", None) == "holes":
                raise UserError(_cli_words(str(e))) from None
            raise
        stages.times.update(res.seconds)
        with stages("write"):
            save_mesh(out, res.V, res.F)
        h = res.hausdorff
        voxel = res.method == "voxel"
        kept = res.vertex_map is not None and bool(np.array_equal(res.vertex_map, np.arange(len(V))))
        stats = {"input": str(inp), "output": str(out), "mode": mode.value, "path": res.method,
                 "holes": res.holes, "input_vertices_kept": kept, "resolution": resolution,
                 "voxel_size": res.voxel_size if voxel else None, "vertices_in": int(len(V)), "faces_in": int(len(F)),
                 "vertices_out": int(len(res.V)), "faces_out": int(len(res.F)),
                 "genus_before": res.genus_before, "problem_before": res.problem_before,
                 "voxel_genus": res.voxel_genus, "genus_after": res.genus_after,
                 "components_before": res.components_before, "hausdorff_bbox": h["hausdorff"],
                 "mean_bbox": h["mean"], "hausdorff": res.distance["hausdorff"], "distance": res.distance,
                 "notes": [_cli_words(n) for n in res.notes],
                 "seconds": {k: round(v, 4) for k, v in stages.times.items()}}
        if report is not None:
            write_json_atomic(report, stats)
    for note in stats["notes"]:
        console.print(f"note: {note}", markup=False, highlight=False, soft_wrap=True)
    how = f"voxel rebuild, resolution {resolution}" if voxel else _PATH[res.method]
    table = Table(title=f"imd repair: {inp.name} → {out.name} ({how})")
    table.add_column("quantity")
    table.add_column("before", justify="right")
    table.add_column("after", justify="right")
    table.add_row("path", "", f"{res.method} (--mode {mode.value})")
    genus = str(res.genus_before) if res.genus_before is not None else "n/a (not a closed manifold)"
    table.add_row("genus", genus, str(res.genus_after))
    table.add_row("components", str(res.components_before), "1")
    table.add_row("vertices / faces", f"{len(V)} / {len(F)}", f"{len(res.V)} / {len(res.F)}")
    if res.method == "holes":
        table.add_row("holes filled (boundary edges)", "", ", ".join(map(str, res.holes)))
    if res.method != "voxel":
        table.add_row("input vertices kept", "", "all, same order" if kept else
                      "all used ones, in order (duplicates merged, unused dropped)")
    d = res.distance
    table.add_row("Hausdorff distance (input units)", "", f"{d['hausdorff']:.3e}")
    table.add_row("Hausdorff / bbox diagonal", "", f"{h['hausdorff']:.3e}")
    table.add_row("mean distance / bbox diagonal", "", f"{h['mean']:.3e}")
    if voxel:
        table.add_row("thinnest extent / voxel", f"{min(d['extents']):.3e}", f"{res.voxel_size:.3e}")
        table.add_row("input → result, result → input / extent", "",
                      f"{d['input_to_result']:.3f}, {d['result_to_input']:.3f} (≤ {d['input_to_result_max']:g}, "
                      f"{d['result_to_input_max']:g})")
    for k, v in stages.times.items():
        table.add_row(f"time: {k}", "", f"{v:.2f} s")
    table.add_row("time: total", "", f"{stages.total:.2f} s")
    Console().print(table)  # the result: stdout (the notes above are diagnostics: stderr)
