"""First contact with the command line: lazy imports (no torch where no network runs) and the first-run notice
while numba compiles the geometry kernels."""

import importlib
import os
import subprocess
import sys
import textwrap

import pytest
from typer.testing import CliRunner

from imd_cli import _kernels
from imd_cli.app import app

from .conftest import blob

runner = CliRunner()

#: run `imd ARGS` in a fresh interpreter, then print whether torch got imported
_PROBE = ("import sys; sys.argv = ['imd'] + sys.argv[1:]\n"
          "from imd_cli.app import app\n"
          "try:\n    app()\nexcept SystemExit:\n    pass\n"
          "print('torch imported:', 'torch' in sys.modules, file=sys.stderr)\n")


def _torch_imported(*args) -> bool:
    res = subprocess.run([sys.executable, "-c", _PROBE, *args], capture_output=True, text=True,
                         env={**os.environ, "OMP_NUM_THREADS": "1"})
    assert "torch imported:" in res.stderr, res.stderr
    return "torch imported: True" in res.stderr


@pytest.mark.parametrize("args", [["--help"], ["noise", "--help"], ["remesh", "--help"], ["repair", "--help"],
                                  ["denoise", "--help"]])
def test_help_does_not_import_torch(args):
    assert not _torch_imported(*args)


def test_noise_runs_without_torch(tmp_path):
    """`imd noise` needs no network: the whole command runs without importing torch."""
    import icosphere
    from sphparam.io import save_mesh

    save_mesh(tmp_path / "in.ply", *icosphere.icosphere(2))
    assert not _torch_imported("noise", str(tmp_path / "in.ply"), "-o", str(tmp_path / "out.ply"))
    assert (tmp_path / "out.ply").is_file()


def test_the_probe_sees_torch_when_a_command_imports_it():
    """Negative control: `imd info` imports torch, and the probe says so."""
    assert _torch_imported("info")


def test_imdnet_public_names_are_lazy_and_all_importable():
    code = textwrap.dedent("""
        import sys
        import imdnet, imdnet.noise, imdnet.shapes
        assert "torch" not in sys.modules, "import imdnet / imdnet.noise / imdnet.shapes imported torch"
        import imdnet.pipeline  # the module of the pipeline; imdnet.denoise is its function
        assert callable(imdnet.denoise) and imdnet.denoise.__module__ == "imdnet.pipeline", imdnet.denoise
        from imdnet import denoise
        assert denoise is imdnet.denoise
        assert sys.modules["imdnet.pipeline"].denoise_mesh
        for name in imdnet.__all__:
            getattr(imdnet, name)
        assert set(imdnet.__all__) == set(imdnet._SOURCES) and set(imdnet.__all__) <= set(dir(imdnet))
        try:
            imdnet.no_such_name
        except AttributeError:
            pass
        else:
            raise AssertionError("imdnet.no_such_name did not raise AttributeError")
        print("ok")
    """)
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         env={**os.environ, "OMP_NUM_THREADS": "1"})
    assert res.returncode == 0 and res.stdout.strip() == "ok", res.stderr


# ---- the compile notice: numba's cache read as numba reads it ----

_KERNEL_MODULE = """
import numba as nb


@nb.njit(cache=True)
def add_one(x):
    return x + 1


@nb.njit(cache=True, inline="always")
def inlined(x):
    return 2 * x
"""


def _compiled(tmp_path, call: bool) -> bool:
    code = (f"import sys; sys.path.insert(0, {str(tmp_path)!r})\n"
            "import kern\nfrom imd_cli._kernels import module_compiled\n"
            + ("kern.add_one(1)\n" if call else "") + "print(module_compiled(kern))\n")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         env={**os.environ, "OMP_NUM_THREADS": "1", "NUMBA_CACHE_DIR": str(tmp_path / "cache")})
    assert res.returncode == 0, res.stderr
    return res.stdout.strip() == "True"


def test_a_kernel_module_is_cold_until_compiled_and_cold_again_when_its_source_changes(tmp_path):
    src = tmp_path / "kern.py"
    src.write_text(_KERNEL_MODULE)
    assert not _compiled(tmp_path, call=False)  # empty cache
    assert _compiled(tmp_path, call=True)  # compiled (and cached) in this process
    assert _compiled(tmp_path, call=False)  # read from the cache by the next process
    src.write_text(_KERNEL_MODULE + "\n# edited\n")  # another size and modification time: numba would recompile
    os.utime(src, (1e9, 1e9))
    assert not _compiled(tmp_path, call=False)


def test_every_stage_names_modules_with_cached_kernels():
    """The table of kernel modules cannot rot: each module exists and holds numba kernels cached on disk."""
    import importlib

    from imdnet.pipeline import TRANSFERS

    for stage, (modules, seconds) in _kernels.STAGES.items():
        assert seconds > 0
        for name in modules:
            assert list(_kernels._dispatchers(importlib.import_module(name))), (stage, name)
    assert set(_kernels.DENOISE_STAGES) == set(TRANSFERS)
    assert all(set(v) <= set(_kernels.STAGES) for v in _kernels.DENOISE_STAGES.values())


@pytest.fixture
def small_mesh(tmp_path):
    from imdnet.noise import gaussian_normal_noise
    from sphparam.io import save_mesh

    V, F = blob(1, level=3)
    save_mesh(tmp_path / "in.ply", gaussian_normal_noise(V, F, 0.2, seed=0), F)
    return tmp_path / "in.ply"


@pytest.fixture
def cache_state(monkeypatch):
    """``set(cold)``: the kernel cache reads as cold (True) or warm (False); records the stages asked about."""
    asked = []

    def use(cold: bool):
        def fake(stages):
            asked.extend(stages)
            return list(stages) if cold else []

        monkeypatch.setattr(_kernels, "cold_stages", fake)
        return asked

    return use


@pytest.mark.parametrize("cold", [True, False])
def test_remesh_prints_the_notice_only_when_the_kernels_are_cold(tmp_path, small_mesh, cache_state, cold):
    asked = cache_state(cold)
    res = runner.invoke(app, ["remesh", str(small_mesh), "-o", str(tmp_path / "out.ply"), "-r", "2"])
    assert res.exit_code == 0, res.stderr
    assert ("compiling geometry kernels (first run only" in res.stderr) == cold, res.stderr
    assert asked == ["parametrization"]


@pytest.mark.parametrize("cold", [True, False])
def test_denoise_prints_the_notice_before_the_pipeline_runs(tmp_path, small_mesh, cache_state, monkeypatch, cold):
    """The notice comes before the (here stopped) pipeline, once, on stderr; never on stdout."""
    asked = cache_state(cold)

    def stop(*args, **kwargs):
        from imdnet.errors import ImdnetError

        raise ImdnetError("stopped by the test")  # a refusal of the input: exit 2

    monkeypatch.setattr(importlib.import_module("imdnet.pipeline"), "denoise_mesh", stop)
    res = runner.invoke(app, ["denoise", str(small_mesh), "-o", str(tmp_path / "out.ply")])
    assert res.exit_code == 2 and "stopped by the test" in res.stderr
    assert res.stderr.count("compiling geometry kernels") == (1 if cold else 0), res.stderr
    assert "compiling" not in res.stdout
    assert asked == ["parametrization", "vertex update", "guided filter"]


def test_compile_notice_estimates_the_cold_stages(monkeypatch):
    from rich.console import Console

    console = Console(record=True, width=200)
    monkeypatch.setattr(_kernels, "cold_stages", lambda stages: ["guided filter"])
    assert _kernels.compile_notice(console, ["parametrization", "guided filter"]) == ["guided filter"]
    assert "~5 s" in console.export_text()
    monkeypatch.setattr(_kernels, "cold_stages", lambda stages: list(stages))
    _kernels.compile_notice(console, _kernels.DENOISE_STAGES["guided"])
    assert "~30 s" in console.export_text()


def test_warmup_has_nothing_to_do_on_a_warm_cache(cache_state):
    cache_state(False)
    res = runner.invoke(app, ["warmup"])
    assert res.exit_code == 0 and "already compiled" in res.stdout and "compiling" not in res.stderr


# ---- optional dependencies (extras): one line saying what to install ----

def test_render_without_pyvista_or_matplotlib_is_one_line_before_any_work(tmp_path, small_mesh, monkeypatch):
    monkeypatch.setattr("imd_cli.denoise.render_available", lambda: False)
    res = runner.invoke(app, ["denoise", str(small_mesh), "-o", str(tmp_path / "out.ply"),
                              "--render", str(tmp_path / "out.png")])
    assert res.exit_code == 2
    assert res.stderr.strip().splitlines() == [
        "imd: error: --render needs pyvista or matplotlib: pip install 'imd-cli[render]'"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["in.ply"]


def test_synth_without_manifold3d_names_the_extra(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "manifold3d", None)  # `import manifold3d` now fails as if not installed
    res = runner.invoke(app, ["dataset", "synth", "1", "-o", str(tmp_path / "shapes"), "--kinds", "cad"])
    assert res.exit_code == 2, res.output
    assert res.stderr.strip().splitlines() == [
        "imd: error: this needs manifold3d, which is not installed: pip install 'imdnet[synth]'"]
    assert not (tmp_path / "shapes").exists()


def test_a_missing_module_that_is_no_extra_stays_a_bug(tmp_path, monkeypatch, capsys):
    """Only the extras' modules get the "pip install" line: any other missing module is a bug (exit 1)."""
    import typer

    from imd_cli._common import user_errors

    monkeypatch.delenv("IMD_DEBUG", raising=False)
    with pytest.raises(typer.Exit) as done:
        with user_errors():
            raise ModuleNotFoundError("No module named 'scipy'", name="scipy")
    assert done.value.exit_code == 1
    assert capsys.readouterr().err.startswith("imd: bug: ModuleNotFoundError: No module named 'scipy'")
