"""Shared plumbing of the commands: one-line errors, signals, output-path safety, stage timing, progress bars.

These carry out the conventions of every command (streams and exit codes, `imd_cli.app.CONVENTIONS`, shown by
``imd --help``): :func:`fail` and :func:`user_errors` give the one-line errors and the codes, :func:`stop_signals`
makes SIGTERM / SIGHUP stop a command as Ctrl-C does, :func:`check_output_path` / :func:`check_output_folder`
refuse an unwritable output before any work.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import signal
import tempfile
import threading
import time
from pathlib import Path

import typer


class UserError(Exception):
    """A problem with the user's input: reported as one line on stderr, exit code 2."""


#: signals that stop a command as Ctrl-C does (Python's own SIGINT handler raises KeyboardInterrupt)
STOP_SIGNALS = (signal.SIGTERM, signal.SIGHUP)


class Terminated(KeyboardInterrupt):
    """SIGTERM or SIGHUP, raised in the main thread where the signal found it.

    A KeyboardInterrupt, so every cleanup that Ctrl-C runs runs for them too (temporary files removed, new
    empty folders removed); :func:`user_errors` reports it and exits with 128 + ``signum``.
    """

    def __init__(self, signum: int):
        super().__init__(int(signum))
        self.signum = int(signum)


def _exit_now(signum, frame) -> None:
    """A worker process's handler: remove the temporary files of its writes in progress, end at once."""
    from sphparam.io import remove_temporary_files

    remove_temporary_files()
    os._exit(128 + signum)


def worker_signals() -> None:
    """Initializer of spawned worker processes: SIGTERM and SIGHUP end them at once without leaving temporary
    files (the parent reports the interruption). Forked workers inherit this from :func:`stop_signals`."""
    for s in STOP_SIGNALS:
        if signal.getsignal(s) is signal.SIG_DFL:
            signal.signal(s, _exit_now)


@contextlib.contextmanager
def stop_signals():
    """Within the block, SIGTERM and SIGHUP raise :class:`Terminated` (a KeyboardInterrupt) in this process.

    Only signals left to their default action (which would kill the process in the middle of a write) are
    taken: ``nohup``'s ignored SIGHUP stays ignored. The first signal also goes to this process's worker
    processes (as a terminal's Ctrl-C reaches the whole group), which end at once after removing their
    temporary files; later signals are ignored until the block ends, so that they cannot cut the cleanup short.
    """
    if threading.current_thread() is not threading.main_thread():
        yield  # signal handlers can only be set from the main thread
        return
    owner = os.getpid()
    taken = {s: signal.getsignal(s) for s in STOP_SIGNALS if signal.getsignal(s) is signal.SIG_DFL}

    def handler(signum, frame):
        if os.getpid() != owner:  # a forked worker of this command
            _exit_now(signum, frame)
        import multiprocessing

        for s in taken:
            signal.signal(s, signal.SIG_IGN)
        for child in multiprocessing.active_children():
            with contextlib.suppress(OSError):
                os.kill(child.pid, signum)
        raise Terminated(signum)

    for s in taken:
        signal.signal(s, handler)
    try:
        yield
    finally:
        for s, previous in taken.items():
            signal.signal(s, previous)


def fail(message: str, code: int = 2) -> None:
    """Print one line naming the problem to stderr and exit with ``code`` (no traceback)."""
    typer.echo(f"imd: error: {' '.join(str(message).split())}", err=True)
    raise typer.Exit(code)


def one_of(values) -> str:
    """``"a or b"`` for two values, ``"one of a, b, c"`` for more: the wording of every choice error."""
    values = tuple(values)
    return f"{values[0]} or {values[1]}" if len(values) == 2 else f"one of {', '.join(values)}"


def choice(flag: str, values: tuple[str, ...]) -> dict:
    """``parser=`` and ``metavar=`` of a ``typer.Option`` that takes one of ``values``.

    The values are listed in ``--help`` (``<a|b|c>``) and checked while the command line is parsed, before the
    command runs: a value outside them is one line, exit 2 (``--kind must be one of gaussian, impulsive,
    tangential, got 'pink'``). The option's value is the string itself. The CLI keeps its own copy of each
    library's choices (importing the libraries would slow every ``--help``); tests/test_cli.py checks they agree.

    Examples
    --------
    >>> sorted(choice("--rule", ("paper", "barycentric")))
    ['metavar', 'parser']
    """
    values = tuple(values)

    def parse(value):
        if value is None or value in values:
            return value
        typer.echo(f"imd: error: {flag} must be {one_of(values)}, got {value!r}", err=True)
        raise typer.Exit(2)

    return {"parser": parse, "metavar": "<" + "|".join(values) + ">"}


#: what installs the optional dependencies that some options need: {import name: how to get it}
OPTIONAL = {"manifold3d": "pip install 'imdnet[synth]'", "pyvista": "pip install 'imd-cli[render]'",
            "matplotlib": "pip install 'imd-cli[render]'"}
RENDER_HINT = OPTIONAL["pyvista"]


def render_available() -> bool:
    """Whether a PNG can be rendered here: pyvista or matplotlib (the ``render`` extra) is installed."""
    from importlib.util import find_spec

    return any(find_spec(name) is not None for name in ("pyvista", "matplotlib"))


#: ``MeshTopologyError.test`` values that `imd repair` fixes (a mesh that encloses a volume, rebuilt closed genus 0)
REPAIRABLE = frozenset({"degenerate", "duplicate_faces", "components", "boundary", "nonmanifold_edges",
                        "nonmanifold_vertices", "winding", "genus"})
#: what the commands that need a closed genus-0 mesh add to a repairable topology error
REPAIR_HINT = "fix: `imd repair IN -o FIXED.ply` rebuilds it as one closed genus-0 mesh"


@contextlib.contextmanager
def user_errors(repair_hint: str | None = REPAIR_HINT):
    """Turn input problems into one stderr line and exit 2; Ctrl-C, SIGTERM and SIGHUP into one line and
    exit 128 + the signal's number (:func:`stop_signals` is on within the block).

    A topology problem that `imd repair` fixes (:data:`REPAIRABLE`) ends with ``repair_hint`` (None: nothing).
    Set ``IMD_DEBUG=1`` to see the traceback of an unexpected error.
    """
    with stop_signals():
        try:
            yield
        except typer.Exit:
            raise
        except ModuleNotFoundError as e:  # an optional dependency (an extra) that is not installed: how to get it
            root = (e.name or "").split(".")[0]
            if root not in OPTIONAL or os.environ.get("IMD_DEBUG"):
                raise
            fail(f"this needs {root}, which is not installed: {OPTIONAL[root]}", 2)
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
        except KeyboardInterrupt as e:  # Ctrl-C, and SIGTERM / SIGHUP as Terminated
            signum = getattr(e, "signum", signal.SIGINT)
            fail(f"interrupted by {signal.Signals(signum).name}", 128 + signum)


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
    """Refuse an output that is the input (or a link to it), a folder, or a file in a missing or read-only
    folder: before any work, in one line naming ``out``."""
    inp, out = Path(inp), Path(out)
    if out.exists() and inp.exists() and os.path.samefile(inp, out):
        raise UserError(f"output {out} is the input file: refusing to overwrite the input")
    if out.resolve() == inp.resolve():
        raise UserError(f"output {out} is the input file: refusing to overwrite the input")
    if out.is_dir():
        raise UserError(f"output {out} is a directory, expected a file name")
    if not out.parent.resolve().exists():
        raise UserError(f"output {out}: the folder {out.parent} does not exist")
    if not out.parent.resolve().is_dir():
        raise UserError(f"output {out}: {out.parent} is a file, not a folder")
    if allowed_suffixes is not None and out.suffix.lower() not in allowed_suffixes:
        raise UserError(f"output {out}: unsupported extension {out.suffix or '(none)'}, "
                        f"expected one of {', '.join(allowed_suffixes)}")
    _check_writable(out.parent, f"output {out}")
    return out


def check_output_folder(folder: Path, option: str) -> Path:
    """Refuse an output folder (made if missing) that is a file, lies under a file, or cannot be written (read-only,
    no permission): before any work, in one line naming ``option`` and ``folder``."""
    folder = Path(folder)
    if folder.exists() and not folder.is_dir():
        raise UserError(f"{option} {folder} exists and is not a folder")
    existing = next(q for q in (folder, *folder.parents) if q.exists())  # the folder, or what makes it
    if not existing.is_dir():
        raise UserError(f"{option} {folder}: {existing} is a file, not a folder")
    _check_writable(existing, f"{option} {folder}")
    return folder


def _check_writable(folder: Path, what: str) -> None:
    """Create (and drop) a nameless file in ``folder``: the test that permission bits (root ignores them),
    read-only mounts and immutable folders all answer alike."""
    try:
        with tempfile.TemporaryFile(dir=folder):  # O_TMPFILE where the file system has it: no name ever exists
            pass
    except OSError as e:
        reason = (e.strerror or type(e).__name__).lower()
        raise UserError(f"{what}: cannot write in the folder {folder} ({reason})") from None


@contextlib.contextmanager
def removing_new_folder(folder: Path):
    """Within the block, a failure (Ctrl-C and signals included) removes the folders that the block made for
    ``folder`` (``folder`` and the missing parents above it) if nothing but temporary files was written there."""
    folder = Path(folder)
    made = next((q for q in reversed([folder, *folder.parents]) if not q.exists()), None)
    try:
        yield
    except BaseException:
        if made is not None and made.is_dir() and not any(
                f.is_file() and not f.name.endswith(".tmp") for f in made.rglob("*")):
            shutil.rmtree(made, ignore_errors=True)
        raise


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
    """A rich progress bar and a ``callback(stage, fraction)`` that drives it.

    Its spinner and clock tick (rich redraws from a thread) while a stage makes no progress, e.g. while numba
    compiles the kernels on a first run.
    """
    from rich.progress import BarColumn, Progress, SpinnerColumn, TextColumn, TimeElapsedColumn

    bar = Progress(SpinnerColumn(), TextColumn("{task.description}"), BarColumn(),
                   TextColumn("{task.percentage:>3.0f}%"), TimeElapsedColumn(), console=console, transient=True)
    task = bar.add_task(description, total=1.0)

    def callback(stage: str, fraction: float) -> None:
        bar.update(task, completed=float(fraction), description=f"{description}: {stage}")

    return bar, callback
