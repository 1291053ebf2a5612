"""Typer application: thin commands that call the libraries.

Heavy imports (torch, igl, trimesh) happen inside the commands so that ``imd --help`` is fast.
"""

from __future__ import annotations

import typer

app = typer.Typer(
    name="imd",
    help="Icosahedral mesh denoising (IMD-Net) toolkit.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)


@app.callback()
def _root() -> None:
    """Icosahedral mesh denoising (IMD-Net) toolkit. Run `imd COMMAND --help` for a command's options."""


class UserError(Exception):
    """A problem with the user's input: reported as one line on stderr, exit code 2."""


def fail(message: str, code: int = 2) -> None:
    """Print one line naming the problem to stderr and exit with ``code`` (no traceback)."""
    typer.echo(f"imd: error: {message}", err=True)
    raise typer.Exit(code)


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


def main() -> None:
    """Entry point of the ``imd`` script."""
    app()


if __name__ == "__main__":
    main()
