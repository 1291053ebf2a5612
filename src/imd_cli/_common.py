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
import sys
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


#: the error families of the libraries, (module, base class): what they raise about the user's input
FAMILIES = (("icosphere.errors", "IcosphereError"), ("sphparam.errors", "SphparamError"),
            ("icoconv.errors", "IcoconvError"), ("imdnet.errors", "ImdnetError"))
#: the end of the one line that reports a bug
BUG_HINT = ("this is a bug in imd, not a problem with your input: run again with `imd --debug ...` (or IMD_DEBUG=1) "
            "to see the traceback, and please report it")
_debug = False


def set_debug(on: bool) -> None:
    """``imd --debug``: print the traceback of every error (after it, the one line and the exit code as without)."""
    global _debug
    _debug = bool(on)


def debugging() -> bool:
    """Whether tracebacks are printed: ``imd --debug`` or ``IMD_DEBUG`` set to anything but empty or ``0``."""
    return _debug or os.environ.get("IMD_DEBUG", "") not in ("", "0")


def _out_of_memory(e: BaseException) -> bool:
    if isinstance(e, MemoryError):
        return True
    torch = sys.modules.get("torch")  # torch's own "CUDA out of memory" is a RuntimeError
    return torch is not None and isinstance(e, getattr(torch.cuda, "OutOfMemoryError", ()))


def is_user_error(e: BaseException) -> bool:
    """Whether ``e`` is about the user's input or surroundings (exit 2) rather than a bug (exit 1).

    User-facing: :class:`UserError` (the CLI's own checks), the libraries' error families (:data:`FAMILIES`:
    ``sphparam.MeshTopologyError``, ``sphparam.MeshIOError``, ``imdnet.ModelFileError``, ...), ``OSError`` (a file
    or folder of the user's: missing, unreadable, a full disk) and running out of memory. Anything else, a plain
    ``ValueError`` or ``TypeError`` and the libraries' ``InternalError`` included, is a bug.
    """
    if isinstance(e, (UserError, OSError)) or _out_of_memory(e):
        return True
    for module, name in FAMILIES:  # no import: a library that is not imported raised nothing
        family = getattr(sys.modules.get(module), name, None)
        if family is not None and isinstance(e, family):
            return True
    return False


def describe(e: BaseException, repair_hint: str | None = REPAIR_HINT) -> str:
    """The one line (without ``imd: error:``) that names a user-facing error ``e`` (:func:`is_user_error`).

    A mesh that could not be mapped (``ParametrizationError``) or a training run that diverged (``TrainingError``),
    the user-facing errors that are also RuntimeErrors, are named by their type; a topology problem that
    `imd repair` fixes (:data:`REPAIRABLE`) ends with ``repair_hint`` (None: nothing).
    """
    from icosphere.errors import one_line

    if _out_of_memory(e):
        return "out of memory: the mesh is too large for this machine (decimate it first)"
    message = one_line(e)
    if isinstance(e, RuntimeError) and not isinstance(e, UserError):
        message = f"{type(e).__name__}: {message}"
    if repair_hint and getattr(e, "test", None) in REPAIRABLE:
        message += f"; {repair_hint}"
    return message


def describe_bug(e: BaseException) -> str:
    """``Type: message``, one line, for an exception that is a bug (the batch commands' per-file reason)."""
    text = " ".join(str(e).split())
    return f"{type(e).__name__}: {text}" if text else type(e).__name__


def report(e: BaseException, repair_hint: str | None = REPAIR_HINT) -> None:
    """End the command for the exception ``e``: one line on stderr and exit 2 for a user-facing error, or
    ``imd: bug: ...`` and exit 1 for any other; with :func:`debugging`, the traceback first."""
    import traceback

    if debugging():
        traceback.print_exception(type(e), e, e.__traceback__, file=sys.stderr)
        sys.stderr.flush()
    if is_user_error(e):
        fail(describe(e, repair_hint), 2)
    typer.echo(f"imd: bug: {describe_bug(e)} ({BUG_HINT})", err=True)
    raise typer.Exit(1)


@contextlib.contextmanager
def user_errors(repair_hint: str | None = REPAIR_HINT):
    """Report every error of the block in one stderr line (:func:`report`): exit 2 for a problem of the user's
    input (:func:`is_user_error`), exit 1 and ``imd: bug: ...`` for anything else; Ctrl-C, SIGTERM and SIGHUP as
    one line and exit 128 + the signal's number (:func:`stop_signals` is on within the block).

    A missing optional dependency (an extra, :data:`OPTIONAL`) says how to install it (exit 2). A topology problem
    that `imd repair` fixes (:data:`REPAIRABLE`) ends with ``repair_hint`` (None: nothing). ``imd --debug`` or
    ``IMD_DEBUG=1`` prints the traceback before the line.
    """
    with stop_signals():
        try:
            yield
        except (typer.Exit, typer.Abort):
            raise
        except KeyboardInterrupt as e:  # Ctrl-C, and SIGTERM / SIGHUP as Terminated
            signum = getattr(e, "signum", signal.SIGINT)
            fail(f"interrupted by {signal.Signals(signum).name}", 128 + signum)
        except ModuleNotFoundError as e:  # an optional dependency (an extra) that is not installed: how to get it
            root = (e.name or "").split(".")[0]
            if root not in OPTIONAL:
                report(e)  # any other missing module is a broken installation or a bug
            if debugging():
                import traceback

                traceback.print_exc()
            fail(f"this needs {root}, which is not installed: {OPTIONAL[root]}", 2)
        except Exception as e:  # noqa: BLE001 - every error ends as one line: the user's (2) or a bug (1)
            report(e, repair_hint)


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
