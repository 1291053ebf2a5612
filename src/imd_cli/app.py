"""Typer application: thin commands that call the libraries.

Heavy imports (torch, igl, trimesh) happen inside the commands so that ``imd --help`` is fast.
"""

from __future__ import annotations

import typer

#: the streams and exit codes of every command (also in docs/cli.md; see _common.py)
CONVENTIONS = ("Results (tables, summaries, paths written) go to stdout, diagnostics (progress, notes, warnings, "
               "errors) to stderr; exit 0 when everything was done, 2 for a bad input or option and for a partial "
               "failure (some inputs failed, the others done and kept), 128+N when stopped by signal N (130 Ctrl-C, "
               "143 SIGTERM, 129 SIGHUP; no temporary or half-written file left), 1 for a bug (one line saying so; "
               "imd --debug or IMD_DEBUG=1 prints the traceback of any error).")

app = typer.Typer(
    name="imd",
    help="Icosahedral mesh denoising (IMD-Net) toolkit.",
    epilog=CONVENTIONS,
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)


def _version(value: bool) -> None:
    """``imd --version``: the version of imd-cli and of the four libraries, read from their metadata (no import)."""
    if not value:
        return
    from importlib.metadata import PackageNotFoundError, version

    def of(dist):
        try:
            return version(dist)
        except PackageNotFoundError:
            return "not installed"

    libs = ", ".join(f"{d} {of(d)}" for d in ("imd-icosphere", "imd-sphparam", "imd-icoconv", "imdnet"))
    typer.echo(f"imd {of('imd-cli')} ({libs})")
    raise typer.Exit(0)


@app.callback()
def _root(
    version: bool = typer.Option(False, "--version", callback=_version, is_eager=True,
                                 help="Print the versions of imd and its libraries and exit."),
    debug: bool = typer.Option(False, "--debug", help="Print the traceback of an error before its one line "
                               "(as IMD_DEBUG=1 does); the exit code stays the same."),
) -> None:
    """Icosahedral mesh denoising (IMD-Net) toolkit. Run `imd COMMAND --help` for a command's options."""
    from ._common import set_debug

    set_debug(debug)


@app.command()
def info() -> None:
    """Print versions of the packages and torch, the thread count and whether a GPU is present."""
    from importlib.metadata import PackageNotFoundError, version

    from rich.console import Console
    from rich.table import Table

    table = Table(title="imd toolkit", show_header=True)
    table.add_column("component")
    table.add_column("value")
    for dist in ("imd-cli", "imd-icosphere", "imd-sphparam", "imd-icoconv", "imdnet", "torch", "numpy",
                 "scipy", "libigl", "trimesh"):
        try:
            table.add_row(dist, version(dist))
        except PackageNotFoundError:
            table.add_row(dist, "not installed")
    try:
        import torch

        table.add_row("torch threads", str(torch.get_num_threads()))
        gpu = torch.cuda.is_available()
        table.add_row("GPU", torch.cuda.get_device_name(0) if gpu else "none")
    except ImportError:
        table.add_row("GPU", "unknown (torch not importable)")
    Console().print(table)


# commands register after the app exists (their heavy imports happen when they run)
from .bench import bench_command  # noqa: E402
from .dataset import dataset_app  # noqa: E402
from .denoise import denoise_command  # noqa: E402
from .noise import noise_command  # noqa: E402
from .remesh import remesh_command  # noqa: E402
from .repair import repair_command  # noqa: E402
from .train import eval_command, train_command  # noqa: E402
from .warmup import warmup_command  # noqa: E402

app.command("denoise")(denoise_command)
app.command("remesh")(remesh_command)
app.command("repair")(repair_command)
app.command("noise")(noise_command)
app.add_typer(dataset_app, name="dataset")
app.command("train")(train_command)
app.command("eval")(eval_command)
app.command("bench")(bench_command)
app.command("warmup")(warmup_command)


def main() -> None:
    """Entry point of the ``imd`` script: an error that escapes a command's own reporting is still one line (a bug:
    exit 1; the traceback with ``--debug`` or ``IMD_DEBUG=1``)."""
    try:
        app()
    except Exception as e:  # noqa: BLE001 - outside every command's user_errors: one line, not a traceback
        from ._common import report

        try:
            report(e)
        except typer.Exit as done:
            raise SystemExit(done.exit_code) from None


if __name__ == "__main__":
    main()
