"""The numba kernels of the pipeline: whether they are compiled yet (the first-run notice) and `imd warmup`.

numba compiles a kernel on its first call (about 30 s for all of `imd denoise`'s on 2 cores) and, with
``cache=True``, keeps the machine code on disk: one index file (``.nbi``) per kernel and data files, next to the
module (``__pycache__``) or under ``NUMBA_CACHE_DIR``. A kernel module counts as compiled when at least one of its
kernels has an index that numba would use now, judged by numba's own test (written by this numba version for the
module's current source file: modification time and size). So a fresh install, a reinstalled or upgraded package,
a new numba and an empty ``NUMBA_CACHE_DIR`` all read as cold, with no marker file of ours that could disagree
with numba. "At least one kernel" rather than "all": some kernels run only on some inputs (e.g. the patch
guidance of the guided filter at high noise) and would otherwise read as cold forever.
"""

from __future__ import annotations

import importlib

#: stage -> (the modules holding its numba kernels, about how long their first compilation takes in seconds on
#: 2 CPU cores: measured with an empty NUMBA_CACHE_DIR, `python bench/bench_startup.py`)
STAGES = {
    "parametrization": (("sphparam._kernels",), 25),  # every method but "conformal"
    "vertex update": (("sphparam.mesh",), 2),  # every transfer back to the user's connectivity
    "guided filter": (("imdnet.guided",), 3),  # the "guided" transfer
    "repair": (("sphparam.repair",), 5),
}

#: the stages that `imd denoise` runs with each --transfer
DENOISE_STAGES = {
    "guided": ("parametrization", "vertex update", "guided filter"),
    "normals": ("parametrization", "vertex update"),
    "displacement": ("parametrization", "vertex update"),
}

NOTICE = "note: compiling geometry kernels (first run only, ~{seconds} s)…"


def _dispatchers(module):
    """The numba functions of ``module`` that numba caches on their own (``cache=True``, not inlined)."""
    from numba.core.registry import CPUDispatcher

    for value in vars(module).values():
        if (isinstance(value, CPUDispatcher) and value.__module__ == module.__name__
                and value.targetoptions.get("inline", "never") == "never" and hasattr(value, "_cache")):
            yield value


def _cached(dispatcher) -> bool:
    """Whether numba holds compiled code for ``dispatcher`` that it would load now (not stale)."""
    cache = dispatcher._cache
    try:
        return bool(cache._cache_file._load_index())  # {} when missing, of another numba, or for an older source
    except AttributeError:  # numba's private layout changed: fall back to the index file being there
        import os

        return os.path.isfile(cache._cache_file._index_path) if hasattr(cache, "_cache_file") else True


def module_compiled(module) -> bool:
    """Whether at least one of the cached numba kernels of ``module`` (a module or its name) is compiled.

    A module without such kernels counts as compiled (nothing to wait for).
    """
    if isinstance(module, str):
        module = importlib.import_module(module)
    kernels = list(_dispatchers(module))
    return not kernels or any(_cached(k) for k in kernels)


def cold_stages(stages) -> list[str]:
    """The ``stages`` (keys of :data:`STAGES`) whose kernels numba would compile now.

    Never raises: a module that cannot be inspected counts as compiled (the notice is a courtesy, not a check).

    Examples
    --------
    >>> cold_stages([]) == []
    True
    """
    cold = []
    for stage in stages:
        modules, _ = STAGES[stage]
        try:
            if not all(module_compiled(m) for m in modules):
                cold.append(stage)
        except Exception:  # noqa: BLE001 - an unexpected numba layout must not stop a command
            continue
    return cold


def compile_notice(console, stages) -> list[str]:
    """Print the first-run notice on ``console`` (stderr) if any of ``stages`` must be compiled; return those.

    Examples
    --------
    >>> from rich.console import Console
    >>> compile_notice(Console(), [])
    []
    """
    cold = cold_stages(stages)
    if cold:
        seconds = sum(STAGES[s][1] for s in cold)
        seconds = max(5, 5 * round(seconds / 5))
        console.print(NOTICE.format(seconds=seconds), markup=False, highlight=False)
    return cold


def progress_label(cold: list[str]):
    """``label(stage) -> str`` for a progress bar: while kernels are compiled, each stage says so."""
    suffix = " (first run: compiling kernels)" if cold else ""
    return lambda stage: f"{stage}{suffix}"
