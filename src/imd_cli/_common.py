"""Shared plumbing of the commands: one-line errors, output-path safety, stage timing, progress bars."""

from __future__ import annotations

import contextlib
import json
import os
import time
from pathlib import Path

import typer


class UserError(Exception):
    """A problem with the user's input: reported as one line on stderr, exit code 2."""


def fail(message: str, code: int = 2) -> None:
    """Print one line naming the problem to stderr and exit with ``code`` (no traceback)."""
    typer.echo(f"imd: error: {' '.join(str(message).split())}", err=True)
    raise typer.Exit(code)


#: ``MeshTopologyError.test`` values that `imd repair` fixes (a mesh that encloses a volume, rebuilt closed genus 0)
REPAIRABLE = frozenset({"degenerate", "duplicate_faces", "components", "boundary", "nonmanifold_edges",
                        "nonmanifold_vertices", "winding", "genus"})
#: what the commands that need a closed genus-0 mesh add to a repairable topology error
REPAIR_HINT = "fix: `imd repair IN -o FIXED.ply` rebuilds it as one closed genus-0 mesh"


@contextlib.contextmanager
def user_errors(repair_hint: str | None = REPAIR_HINT):
    """Turn input problems into one stderr line and exit 2; anything else into one line and exit 1.

    A topology problem that `imd repair` fixes (:data:`REPAIRABLE`) ends with ``repair_hint`` (None: nothing).
    Set ``IMD_DEBUG=1`` to see the traceback of an unexpected error.
    """
    try:
        yield
    except typer.Exit:
        raise
    except (UserError, ValueError, TypeError, OSError) as e:  # MeshIOError, MeshTopologyError are ValueErrors
        if os.environ.get("IMD_DEBUG"):
            raise
        message = str(e) or type(e).__name__
        if repair_hint and getattr(e, "test", None) in REPAIRABLE:
            message += f"; {repair_hint}"
        fail(message, 2)
    except RuntimeError as e:  # ParametrizationError and friends: the input could not be processed
        if os.environ.get("IMD_DEBUG"):
            raise
        fail(f"{type(e).__name__}: {e}", 2)
    except MemoryError:
        fail("out of memory: the mesh is too large for this machine (decimate it first)", 2)
    except KeyboardInterrupt:
        fail("interrupted", 130)


def check_device(device: str) -> str:
    """Refuse a ``--device`` other than ``cpu``, ``cuda`` or ``cuda:N`` of this machine, in one line (torch's own
    error lists every device type it knows)."""
    import re

    if not re.fullmatch(r"cpu|cuda(:[0-9]+)?", device):
        raise UserError(f"--device must be cpu, cuda or cuda:N, got {device!r}")
    if device.startswith("cuda"):
        import torch

        if not torch.cuda.is_available():
            raise UserError(f"--device {device} requested but no GPU is available")
        n = torch.cuda.device_count()
        if ":" in device and int(device.split(":")[1]) >= n:
            raise UserError(f"--device {device}: this machine has {n} GPU{'s' if n > 1 else ''} (cuda:0..cuda:{n - 1})")
    return device


def check_output_path(inp: Path, out: Path, allowed_suffixes: tuple[str, ...] | None = None) -> Path:
    """Refuse an output that is the input (or a link to it), a folder, or a file in a missing folder."""
    inp, out = Path(inp), Path(out)
    if out.exists() and inp.exists() and os.path.samefile(inp, out):
        raise UserError(f"output {out} is the input file: refusing to overwrite the input")
    if out.resolve() == inp.resolve():
        raise UserError(f"output {out} is the input file: refusing to overwrite the input")
    if out.is_dir():
        raise UserError(f"output {out} is a directory, expected a file name")
    if not out.parent.resolve().exists():
        raise UserError(f"output folder {out.parent} does not exist")
    if allowed_suffixes is not None and out.suffix.lower() not in allowed_suffixes:
        raise UserError(f"output {out}: unsupported extension {out.suffix or '(none)'}, "
                        f"expected one of {', '.join(allowed_suffixes)}")
    return out


def check_distinct_outputs(**outputs: Path | None) -> None:
    """Refuse two outputs of one command that name the same file (e.g. ``--report`` = ``-o``): one would
    silently replace the other."""
    seen: dict = {}
    for option, path in outputs.items():
        if path is None:
            continue
        key = Path(path).resolve()
        if key in seen:
            raise UserError(f"{option} and {seen[key]} name the same file {path}: choose different names")
        seen[key] = option


class Stages:
    """Wall time per named stage, for the summary table and the JSON report."""

    def __init__(self):
        self.times: dict[str, float] = {}

    @contextlib.contextmanager
    def __call__(self, name: str):
        t = time.perf_counter()
        try:
            yield
        finally:
            self.times[name] = self.times.get(name, 0.0) + time.perf_counter() - t

    @property
    def total(self) -> float:
        return sum(self.times.values())


def write_json_atomic(path: Path, data: dict) -> None:
    """Write a JSON report through a temporary file and a rename."""
    from sphparam.io import atomic_write_bytes

    atomic_write_bytes(Path(path), (json.dumps(data, indent=2, sort_keys=True) + "\n").encode())


def progress_bar(console, description: str):
    """A rich progress bar and a ``callback(stage, fraction)`` that drives it."""
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    bar = Progress(TextColumn("{task.description}"), BarColumn(), TextColumn("{task.percentage:>3.0f}%"),
                   TimeElapsedColumn(), console=console, transient=True)
    task = bar.add_task(description, total=1.0)

    def callback(stage: str, fraction: float) -> None:
        bar.update(task, completed=float(fraction), description=f"{description}: {stage}")

    return bar, callback
