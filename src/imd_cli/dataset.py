"""`imd dataset build`, `imd dataset pack`, `imd dataset synth` and `imd dataset cad`."""

from __future__ import annotations

import json
from pathlib import Path

import typer

from ._common import UserError, check_output_folder, choice, fail, removing_new_folder, user_errors

dataset_app = typer.Typer(help="Build training datasets.", no_args_is_help=True)

#: imdnet.batch.EXECUTORS (kept here so that --help imports no library; tests check they agree)
EXECUTORS = ("local", "dask")
EXECUTOR_HELP = ("local: processes of this machine; dask: one task per input on a dask.distributed cluster "
                 "(pip install 'imdnet[cluster]'; every worker must see the inputs and the output folder).")
SCHEDULER_HELP = ("--executor dask: address of a running scheduler (tcp://HOST:8786); without it, a local cluster "
                  "of --workers processes.")


def check_executor_options(executor: str, workers: int | None, scheduler: str | None) -> None:
    """The CLI's words for :func:`imdnet.batch.check_executor` (which then refuses dask if it is not installed)."""
    from imdnet.batch import check_executor

    if workers is not None and workers < 1:
        raise UserError(f"--workers must be >= 1, got {workers}")
    if scheduler is not None and executor != "dask":
        raise UserError("--scheduler needs --executor dask")
    if scheduler is not None and workers is not None:
        raise UserError("--workers sizes a local cluster; the cluster of --scheduler has its own workers")
    check_executor(executor, workers, scheduler)


@dataset_app.command("build")
def build_command(
    sources: list[Path] = typer.Argument(..., metavar="SRC...", help="Mesh files and/or folders of mesh files."),
    out: Path = typer.Option(..., "-o", "--out", help="Dataset folder (created; existing shapes are kept)."),
    r: int = typer.Option(6, "-r", "--level", help="Icosphere level of the stored clean remeshing."),
    workers: int = typer.Option(None, "--workers", help="Parallel processes (default 1; --executor dask without "
                                "--scheduler: one per CPU core)."),
    seed: int = typer.Option(0, "--seed", help="Parametrization seed."),
    executor: str = typer.Option("local", "--executor", **choice("--executor", EXECUTORS), help=EXECUTOR_HELP),
    scheduler: str = typer.Option(None, "--scheduler", metavar="ADDRESS", help=SCHEDULER_HELP),
) -> None:
    """Validate, normalise and parametrize every shape once; store S and the remesh operator per shape.

    Resumable: shapes already in OUT are skipped, every file is written atomically. Failures are logged with
    their reason and skipped (exit 2 once the others are built); a shape whose worker died (killed, out of
    memory) is one of them, built by running the command again. `imd dataset pack` packs OUT into shards.
    """
    from rich.console import Console
    from rich.markup import escape
    from rich.table import Table

    console = Console()
    with user_errors():
        from imdnet.data import build_dataset, find_meshes

        from ._kernels import compile_notice

        if not 1 <= r <= 8:
            raise UserError(f"-r must be in 1..8, got {r}")
        check_executor_options(executor, workers, scheduler)
        check_output_folder(out, "--out")
        n = len(find_meshes(sources))
        if n == 0:
            raise UserError("no mesh files (.obj, .ply, .stl, .off) in the sources")
        progress_console = Console(stderr=True)
        compile_notice(progress_console, ["parametrization"])  # the first build compiles the kernels: say so

        def progress(done, total, row):
            mark = {"built": "built", "skipped": "kept", "failed": "FAILED"}[row["status"]]
            extra = f": {row['reason']}" if row["status"] == "failed" else ""
            progress_console.print(f"[{done}/{total}] {mark} {row['name']}{extra}", highlight=False,
                                   markup=False, soft_wrap=True)

        with removing_new_folder(out):
            rows = build_dataset(sources, out, r=r, workers=workers, seed=seed, progress=progress, executor=executor,
                                 scheduler=scheduler)
    table = Table(title=f"imd dataset build → {out}")
    for c in ("shape", "status", "vertices", "multi cells", "seconds / reason"):
        table.add_column(c)
    for row in rows:
        if row["status"] == "failed":
            table.add_row(row["name"], "failed", "", "", escape(row["reason"]))  # "[genus] ..." is no markup
        else:
            table.add_row(row["name"], row["status"], str(row.get("vertices", "")), str(row.get("cells_multi", "")),
                          f"{row['seconds']:.1f}" if "seconds" in row else "")
    console.print(table)
    counts = {s: sum(1 for x in rows if x["status"] == s) for s in ("built", "skipped", "failed")}
    console.print(f"{counts['built']} built, {counts['skipped']} kept, {counts['failed']} failed")
    if counts["failed"]:
        first = next(x for x in rows if x["status"] == "failed")
        where = f"listed in {out / 'manifest.json'}" if (out / "manifest.json").is_file() else "no dataset written"
        fail(f"{counts['failed']} of {len(rows)} shapes failed ({where}); first: {first['reason']}")


@dataset_app.command("pack")
def pack_command(
    src: Path = typer.Argument(..., metavar="SRC", help="Dataset folder (`imd dataset build`), or a packed dataset."),
    out: Path = typer.Option(..., "-o", "--out", help="Packed dataset folder (created; an earlier pack there is "
                             "replaced)."),
    shard_size: int = typer.Option(500, "--shard-size", metavar="K", help="Shapes per shard."),
) -> None:
    """Pack a dataset's shape files into shards of K shapes (uncompressed zip archives, indexed by OUT/manifest.json).

    `imd train` and `imd eval` read a packed dataset as they read the folder, with the same samples; each shape is
    read from its shard directly (random access), by any number of processes at once. Written atomically: a pack
    that was stopped leaves no manifest (OUT is refused as incomplete) and is completed by running it again. A line
    per shard written goes to stderr.
    """
    from rich.console import Console

    with user_errors():
        from imdnet.data import pack_dataset

        if shard_size < 1:
            raise UserError(f"--shard-size must be >= 1, got {shard_size}")
        check_output_folder(out, "--out")
        progress_console = Console(stderr=True)

        def progress(done, total, shard):
            progress_console.print(f"[{done}/{total}] packed {shard}", highlight=False, markup=False, soft_wrap=True)

        with removing_new_folder(out):
            manifest = pack_dataset(src, out, shard_size=shard_size, progress=progress)
    typer.echo(f"{len(manifest['shapes'])} shapes in {len(manifest['shards'])} shards → {out}")


@dataset_app.command("synth")
def synth_command(
    n: int = typer.Argument(..., help="Number of shapes."),
    out: Path = typer.Option(..., "-o", "--out", help="Folder for the generated meshes (binary PLY; created)."),
    seed: int = typer.Option(0, "--seed"),
    kinds: str = typer.Option("cad,blob", "--kinds", help="Comma-separated kinds to cycle through: cad, blob, "
                              "limbed (body with thin limbs), lowpoly (CAD part, 300-1500 vertices)."),
    vertices: str = typer.Option(None, "--vertices", metavar="<int>", help="Approximate vertex count of every shape "
                                 "(default: drawn by the seed, cad 2000-20000): cad and limbed take 100-200000, "
                                 "lowpoly 300-1500, blob none (use --kinds cad, say)."),
) -> None:
    """Generate N procedural shapes (closed genus 0), deterministically: CAD-like parts and smooth blobs by
    default; --vertices sets their density (e.g. CAD parts at a chosen size for benchmarks)."""
    with user_errors():
        from imdnet.shapes import synth_dataset

        if n < 1:
            raise UserError(f"N must be >= 1, got {n}")
        check_output_folder(out, "-o")
        chosen = tuple(k for k in kinds.split(",") if k)
        n_vertices = None
        if vertices is not None:
            try:
                n_vertices = int(vertices.strip())
            except ValueError:
                raise UserError(f"--vertices must be an integer, got {vertices!r}") from None
        with removing_new_folder(out):
            paths = synth_dataset(n, out, seed=seed, kinds=chosen, n_vertices=n_vertices)
    typer.echo(f"{len(paths)} shapes in {out}")


@dataset_app.command("cad")
def cad_command(
    src: Path = typer.Argument(..., metavar="SRC", help="Folder of CAD parts (manifest.json items, else every mesh "
                               "file)."),
    out: Path = typer.Option(..., "-o", "--out", help="Output folder (created; existing outputs are kept)."),
    vertices: str = typer.Option("15000", "--vertices", metavar="N[,N...]", help="Approximate vertex counts of the "
                                 "remeshed parts, comma-separated, each 1000-200000; one file per part and count."),
    workers: int = typer.Option(1, "--workers", help="Parallel processes."),
) -> None:
    """Remesh raw CAD parts into regular isotropic triangulations (OUT/{stem}_{N}.ply) and write the fixed
    train/validation split with each part's provenance to OUT/split.json.

    Resumable: outputs already in OUT are kept, every file is written atomically. Failures are recorded with
    their reason and skipped (exit 2 once the others are remeshed); a part whose worker died (killed, out of
    memory) is one of them, remeshed by running the command again.
    """
    from rich.console import Console

    console = Console()
    with user_errors():
        from imdnet.shapes import CAD_VERTEX_RANGE, prepare_cad

        lo, hi = CAD_VERTEX_RANGE
        try:
            counts = [int(x) for x in vertices.split(",")]
        except ValueError:
            raise UserError(f"--vertices must be comma-separated integers, got {vertices!r}") from None
        bad = [n for n in counts if not lo <= n <= hi]
        if bad:
            raise UserError(f"--vertices must be in {lo}..{hi}, got {bad[0]}")
        if len(set(counts)) != len(counts):
            raise UserError(f"--vertices must be distinct, got {vertices!r}")
        if workers < 1:
            raise UserError(f"--workers must be >= 1, got {workers}")
        check_output_folder(out, "--out")
        progress_console = Console(stderr=True)

        def progress(done, total, row):
            mark = {"remeshed": "remeshed", "skipped": "kept", "failed": "FAILED"}[row["status"]]
            made = ", ".join(f"{nv} vertices, min angle {a:.1f}°"
                             for nv, a in zip(row["vertices_out"], row["min_angle"]) if nv is not None)
            extra = f": {row['reason']}" if row["status"] == "failed" else ""
            progress_console.print(f"[{done}/{total}] {mark} {row['name']}{f' ({made})' if made else ''}{extra}",
                                   highlight=False, markup=False, soft_wrap=True)

        with removing_new_folder(out):
            parts = prepare_cad(src, out, n_vertices=counts, workers=workers, progress=progress)
    split = out / "split.json"
    n = {s: sum(1 for p in parts if p["status"] == s) for s in ("remeshed", "skipped", "failed")}
    angles = [a for p in parts for a in p["min_angle"] if a is not None]
    worst = f"; smallest angle {min(angles):.1f}°" if angles else ""
    console.print(f"{n['remeshed']} remeshed, {n['skipped']} kept, {n['failed']} failed{worst}", highlight=False)
    info = json.loads(split.read_text())
    console.print(f"split (seed {info['seed']}): {len(info['train'])} train, {len(info['val'])} validation → {split}",
                  highlight=False)
    if n["failed"]:
        first = next(p for p in parts if p["status"] == "failed")
        fail(f"{n['failed']} of {len(parts)} parts failed (listed in {split}); first: {first['name']}: "
             f"{first['reason']}")
