"""`imd repair`: any mesh that encloses a volume, rebuilt as one closed, manifold genus-0 mesh."""

from __future__ import annotations

from pathlib import Path

import typer

from ._common import Stages, check_distinct_outputs, check_output_path, user_errors, write_json_atomic


def repair_command(
    inp: Path = typer.Argument(..., metavar="IN", help="Input mesh (OBJ, PLY, STL or OFF), any topology."),
    out: Path = typer.Option(..., "-o", "--output", help="Repaired mesh (format by extension)."),
    resolution: int = typer.Option(128, "--resolution", help="Voxels along the longest bbox side (16..256)."),
    faces: int = typer.Option(None, "--faces", help="Faces of the result (default: the input's, at least 500)."),
    force: bool = typer.Option(False, "--force", help="Rebuild even an input that is already closed genus 0."),
    report: Path = typer.Option(None, "--report", help="Also write what changed as JSON here."),
) -> None:
    """Make IN a single closed, manifold, outward genus-0 mesh (what `imd denoise` needs).

    Winding-number voxelisation (robust to holes and soups), cavities filled, largest component kept,
    handles cut or tunnels plugged by simple-point growth, voxel surface smoothed and decimated back to
    about the input size. An input that is already valid is only cleaned (unless --force). The voxel is finer
    than --resolution gives when IN is thin (8 voxels across its thinnest extent at least); a result too far
    from IN (along its principal axes, relative to its extent along each) is refused: exit 2, nothing written.
    """
    from rich.console import Console
    from rich.table import Table

    console = Console(stderr=True)
    with user_errors(repair_hint=None):
        from sphparam.io import MESH_SUFFIXES, load_mesh, save_mesh
        from sphparam.repair import repair

        check_output_path(inp, out, MESH_SUFFIXES)
        if report is not None:
            check_output_path(inp, report)
        check_distinct_outputs(**{"-o": out, "--report": report})
        if not 16 <= resolution <= 256:
            raise ValueError(f"--resolution must be in 16..256, got {resolution}")
        if faces is not None and faces < 4:
            raise ValueError(f"--faces must be >= 4, got {faces}")
        stages = Stages()
        with stages("read"):
            V, F = load_mesh(inp)
        res = repair(V, F, resolution=resolution, target_faces=faces, force=force)
        stages.times.update(res.seconds)
        with stages("write"):
            save_mesh(out, res.V, res.F)
        h = res.hausdorff
        stats = {"input": str(inp), "output": str(out), "resolution": resolution,
                 "voxel_size": res.voxel_size, "vertices_in": int(len(V)), "faces_in": int(len(F)),
                 "vertices_out": int(len(res.V)), "faces_out": int(len(res.F)),
                 "genus_before": res.genus_before, "problem_before": res.problem_before,
                 "voxel_genus": res.voxel_genus, "genus_after": res.genus_after,
                 "components_before": res.components_before, "hausdorff_bbox": h["hausdorff"],
                 "mean_bbox": h["mean"], "hausdorff": res.distance["hausdorff"], "distance": res.distance,
                 "notes": res.notes,
                 "seconds": {k: round(v, 4) for k, v in stages.times.items()}}
        if report is not None:
            write_json_atomic(report, stats)
    for note in res.notes:
        console.print(f"note: {note}", markup=False, highlight=False, soft_wrap=True)
    table = Table(title=f"imd repair: {inp.name} → {out.name} (resolution {resolution})")
    table.add_column("quantity")
    table.add_column("before", justify="right")
    table.add_column("after", justify="right")
    genus = str(res.genus_before) if res.genus_before is not None else "n/a (not a closed manifold)"
    table.add_row("genus", genus, str(res.genus_after))
    table.add_row("components", str(res.components_before), "1")
    table.add_row("vertices / faces", f"{len(V)} / {len(F)}", f"{len(res.V)} / {len(res.F)}")
    d = res.distance
    table.add_row("Hausdorff distance (input units)", "", f"{d['hausdorff']:.3e}")
    table.add_row("Hausdorff / bbox diagonal", "", f"{h['hausdorff']:.3e}")
    table.add_row("mean distance / bbox diagonal", "", f"{h['mean']:.3e}")
    table.add_row("thinnest extent / voxel", f"{min(d['extents']):.3e}", f"{res.voxel_size:.3e}")
    table.add_row("input → result, result → input / extent", "",
                  f"{d['input_to_result']:.3f}, {d['result_to_input']:.3f} (≤ {d['input_to_result_max']:g}, "
                  f"{d['result_to_input_max']:g})")
    for k, v in stages.times.items():
        table.add_row(f"time: {k}", "", f"{v:.2f} s")
    table.add_row("time: total", "", f"{stages.total:.2f} s")
    Console().print(table)  # the result: stdout (the notes above are diagnostics: stderr)
