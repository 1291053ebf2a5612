"""One error family per library, and the CLI's mapping (issue 19, 2): an error that is the user's (a library's
family, an OSError on the user's path, the CLI's UserError) is one line and exit 2; anything else is a bug: one
line that says so and how to see the traceback, exit 1; `imd --debug` / IMD_DEBUG=1 print the traceback."""

import importlib
import sys

import pytest
from typer.testing import CliRunner

import icoconv
import icosphere
import imdnet
import sphparam
from imd_cli import _common
from imd_cli.app import app, main
from sphparam.io import save_mesh

from .conftest import blob

runner = CliRunner()


# ---- the classes ----

@pytest.mark.parametrize(("base", "members"), [
    (icosphere.IcosphereError, []),
    (sphparam.SphparamError, [sphparam.MeshTopologyError, sphparam.MeshTypeError, sphparam.MeshIOError,
                              sphparam.ParametrizationError]),
    (icoconv.IcoconvError, []),
    (imdnet.ImdnetError, [imdnet.ModelFileError, imdnet.ShapeBuildError, imdnet.StaleRunError,
                          imdnet.TrainingError]),
])
def test_each_library_has_one_base_that_its_errors_derive_from(base, members):
    assert issubclass(base, ValueError)  # `except ValueError` callers keep working
    assert not issubclass(base, icosphere.InternalError)
    for cls in members:
        assert issubclass(cls, base), cls
    bases = {icosphere.IcosphereError, sphparam.SphparamError, icoconv.IcoconvError, imdnet.ImdnetError}
    assert all(not issubclass(base, other) for other in bases - {base})  # four separate families


def test_the_errors_keep_their_former_types_and_homes():
    assert issubclass(sphparam.MeshTypeError, TypeError)
    assert issubclass(sphparam.ParametrizationError, RuntimeError)
    assert issubclass(imdnet.TrainingError, RuntimeError)  # a non-finite loss was a RuntimeError
    def module(name):
        return importlib.import_module(name)

    assert module("sphparam.io").MeshIOError is sphparam.MeshIOError
    assert module("imdnet.io").ModelFileError is imdnet.ModelFileError
    assert module("imdnet.data").ShapeBuildError is imdnet.ShapeBuildError
    assert module("imdnet.ablations").StaleRunError is imdnet.StaleRunError
    for cls in (sphparam.MeshIOError, sphparam.MeshTopologyError, sphparam.ParametrizationError,
                sphparam.SphparamError):
        assert cls.__module__ == "sphparam.errors"
    for cls in (imdnet.ImdnetError, imdnet.ModelFileError, imdnet.ShapeBuildError, imdnet.StaleRunError,
                imdnet.TrainingError):
        assert cls.__module__ == "imdnet.errors"


def test_internal_error_is_one_class_and_no_user_error():
    assert icosphere.InternalError is sphparam.InternalError is icoconv.InternalError is imdnet.InternalError
    assert issubclass(icosphere.InternalError, RuntimeError)
    assert not issubclass(icosphere.InternalError, ValueError)
    assert not _common.is_user_error(icosphere.InternalError("an invariant broke"))


def test_the_libraries_raise_their_family_for_bad_arguments():
    V, F = icosphere.icosphere(1)
    with pytest.raises(icosphere.IcosphereError, match="r must be in 0..10"):
        icosphere.icosphere(11)
    with pytest.raises(TypeError):  # a wrong type stays a TypeError (the caller's programming error)
        icosphere.icosphere(1.5)
    with pytest.raises(sphparam.SphparamError, match="rule must be one of"):
        sphparam.remesh(V, F, V, 1, rule="nearest")
    with pytest.raises(sphparam.SphparamError, match="unit vectors"):
        sphparam.remesh(V, F, 2 * V, 1)
    with pytest.raises(icoconv.IcoconvError, match="kernel_size"):
        icoconv.S2S(1, 1, r=3, kernel_size=2)
    with pytest.raises(imdnet.ImdnetError, match="b must be finite"):
        imdnet.gaussian_normal_noise(V, F, -1.0)
    from imdnet.checkpoint import load_model

    with pytest.raises(imdnet.ModelFileError, match="not found"):
        load_model("missing.safetensors")


def test_a_topology_error_survives_a_worker_process():
    import pickle

    e = pickle.loads(pickle.dumps(sphparam.MeshTopologyError("genus", "mesh has genus 1", count=1)))
    assert (type(e), str(e), e.test, e.count) == (sphparam.MeshTopologyError, "[genus] mesh has genus 1", "genus", 1)
    e = pickle.loads(pickle.dumps(sphparam.ParametrizationError("map folds", flips=3)))
    assert (str(e), e.flips) == ("map folds", 3)


# ---- the CLI's mapping: every case through `imd noise`, whose mesh reading raises the exception under test ----

@pytest.fixture
def noise_with(tmp_path, monkeypatch):
    """``run(exc, *options)``: `imd noise IN -o OUT` where reading IN raises ``exc``; returns (result, OUT)."""
    src, out = tmp_path / "in.ply", tmp_path / "out.ply"
    save_mesh(src, *blob(0))
    monkeypatch.delenv("IMD_DEBUG", raising=False)

    def run(exc, *options, env=None):
        def load_mesh(path, *a, **k):
            raise exc

        monkeypatch.setattr("sphparam.io.load_mesh", load_mesh)
        res = runner.invoke(app, [*options, "noise", str(src), "-o", str(out)], env=env)
        _common.set_debug(False)
        return res, out

    return run


def _one_line(res, code, start):
    assert res.exit_code == code, (res.exit_code, res.output, res.stderr)
    assert "Traceback" not in res.output + res.stderr
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(start), res.stderr
    return lines[0]


@pytest.mark.parametrize("exc", [
    icosphere.IcosphereError("r must be in 0..10, got 11"),
    sphparam.MeshIOError("in.ply: truncated PLY file"),
    sphparam.MeshTopologyError("genus", "mesh has genus 1", count=1),
    sphparam.SphparamError("S must be (12, 3), got (11, 3)"),
    icoconv.IcoconvError("kind must be 'scalar' or 'regular', got 'vector'"),
    imdnet.ImdnetError("b must be finite and >= 0, got -1.0"),
    imdnet.ModelFileError("m.safetensors: weights contain NaN or infinite values"),
    _common.UserError("--noise must be a number"),
], ids=lambda e: type(e).__name__)
def test_a_user_facing_family_is_one_line_and_exit_2(noise_with, exc):
    res, out = noise_with(exc)
    line = _one_line(res, 2, "imd: error: ")
    assert str(exc).split("] ")[-1] in line and "bug" not in line
    assert not out.exists()


def test_a_repairable_topology_error_names_the_fix(noise_with):
    res, _ = noise_with(sphparam.MeshTopologyError("genus", "mesh has genus 1", count=1))
    assert "imd repair" in _one_line(res, 2, "imd: error: [genus] mesh has genus 1")


def test_a_mesh_that_could_not_be_mapped_or_a_diverged_training_is_named(noise_with):
    res, _ = noise_with(sphparam.ParametrizationError("map folds: 3 faces with det <= 0", flips=3))
    _one_line(res, 2, "imd: error: ParametrizationError: map folds")
    res, _ = noise_with(imdnet.TrainingError("non-finite training loss at epoch 0, step 3; lower --lr"))
    _one_line(res, 2, "imd: error: TrainingError: non-finite training loss")


@pytest.mark.parametrize("exc", [
    PermissionError(13, "Permission denied", "in.ply"),
    FileNotFoundError(2, "No such file or directory", "in.ply"),
    OSError(28, "No space left on device", "out.ply"),
], ids=lambda e: type(e).__name__)
def test_an_os_error_on_the_users_path_is_one_line_and_exit_2(noise_with, exc):
    res, _ = noise_with(exc)
    line = _one_line(res, 2, "imd: error: ")
    assert exc.strerror in line and exc.filename in line


@pytest.mark.parametrize("exc", [
    TypeError("unsupported operand type(s) for +: 'int' and 'NoneType'"),
    ValueError("operands could not be broadcast together with shapes (3,) (4,)"),  # no family: a bug
    RuntimeError("non-finite training loss at epoch 0, step 3"),
    KeyError("vertices"),
    icosphere.InternalError("repair: the voxel surface is not a sphere"),
], ids=lambda e: type(e).__name__)
def test_any_other_exception_is_a_bug_exit_1_with_the_way_to_the_traceback(noise_with, exc):
    res, out = noise_with(exc)
    line = _one_line(res, 1, f"imd: bug: {type(exc).__name__}: ")
    assert "not a problem with your input" in line and "--debug" in line and "IMD_DEBUG=1" in line
    assert not out.exists()


@pytest.mark.parametrize("how", ["--debug", "IMD_DEBUG=1"])
@pytest.mark.parametrize(("exc", "code", "start"), [
    (TypeError("unsupported operand"), 1, "imd: bug: TypeError: unsupported operand"),
    (sphparam.MeshIOError("in.ply: empty file"), 2, "imd: error: in.ply: empty file"),
], ids=["bug", "user"])
def test_debug_prints_the_traceback_and_keeps_the_line_and_the_code(noise_with, how, exc, code, start):
    res, _ = noise_with(exc, *(["--debug"] if how == "--debug" else []),
                        env={"IMD_DEBUG": "1"} if how != "--debug" else None)
    assert res.exit_code == code, (res.output, res.stderr)
    assert res.stderr.startswith("Traceback (most recent call last):"), res.stderr
    assert "in load_mesh" in res.stderr  # the frame that raised
    assert res.stderr.strip().splitlines()[-1].startswith(start)


def test_debug_is_off_again_on_the_next_command(noise_with):
    noise_with(TypeError("x"), "--debug")
    res, _ = noise_with(TypeError("x"))
    _one_line(res, 1, "imd: bug: TypeError: x")
    res, _ = noise_with(TypeError("x"), env={"IMD_DEBUG": "0"})
    _one_line(res, 1, "imd: bug: TypeError: x")


def test_the_clis_own_option_checks_are_user_errors(tmp_path):
    src = tmp_path / "in.ply"
    save_mesh(src, *blob(0))
    res = runner.invoke(app, ["noise", str(src), "-o", str(tmp_path / "o.ply"), "--noise", "loud"])
    _one_line(res, 2, "imd: error: --noise must be a number or one of low, medium, high, got 'loud'")
    res = runner.invoke(app, ["remesh", str(src), "-o", str(tmp_path / "o.ply"), "-r", "9"])
    _one_line(res, 2, "imd: error: -r must be in 1..8, got 9")


def test_a_missing_module_that_is_no_extra_is_a_bug(noise_with):
    res, _ = noise_with(ModuleNotFoundError("No module named 'scipy'", name="scipy"))
    _one_line(res, 1, "imd: bug: ModuleNotFoundError: No module named 'scipy'")


def test_an_error_outside_a_commands_reporting_is_still_one_line(tmp_path, monkeypatch, capsys):
    """`imd` (main) reports what escapes a command before its user_errors block: a bug, exit 1, no traceback."""
    def broken(inputs, out):
        raise AttributeError("'PosixPath' object has no attribute 'suffixes_'")

    monkeypatch.setattr("imd_cli.denoise._is_batch", broken)
    monkeypatch.setattr(sys, "argv", ["imd", "denoise", str(tmp_path / "a.ply"), "-o", str(tmp_path / "b.ply")])
    monkeypatch.delenv("IMD_DEBUG", raising=False)
    with pytest.raises(SystemExit) as done:
        main()
    assert done.value.code == 1
    err = capsys.readouterr().err
    assert err.strip().splitlines() == [f"imd: bug: AttributeError: 'PosixPath' object has no attribute 'suffixes_' "
                                        f"({_common.BUG_HINT})"]


# ---- batches: a file that fails for a bug makes the batch a bug (exit 1); the user's failures stay exit 2 ----

def test_a_bug_in_one_file_of_a_batch_is_exit_1(tmp_path, monkeypatch):
    from imdnet.checkpoint import save_model
    from imdnet.models import IMDNet

    src = tmp_path / "src"
    src.mkdir()
    save_mesh(src / "a.ply", *blob(0))
    save_mesh(src / "b.ply", *blob(1))
    model = tmp_path / "tiny.safetensors"
    save_model(model, IMDNet(r=2, widths=(2, 2)))

    def buggy(V, F, net, **kwargs):
        raise TypeError("unsupported operand")

    monkeypatch.setattr(importlib.import_module("imdnet.pipeline"), "denoise_mesh", buggy)
    monkeypatch.delenv("IMD_DEBUG", raising=False)
    res = runner.invoke(app, ["denoise", str(src), "-o", str(tmp_path / "out"), "--model", str(model)])
    assert res.exit_code == 1, (res.output, res.stderr)
    assert "Traceback" not in res.stderr
    lines = res.stderr.strip().splitlines()
    assert any("FAILED a.ply: bug: TypeError: unsupported operand" in x for x in lines), lines
    assert lines[-1].startswith("imd: bug: 2 of 2 meshes failed") and "--debug" in lines[-1]
    assert not list((tmp_path / "out").iterdir())  # nothing written for a failed file

    res = runner.invoke(app, ["--debug", "denoise", str(src), "-o", str(tmp_path / "out"), "--model", str(model)])
    _common.set_debug(False)
    assert res.exit_code == 1 and res.stderr.count("Traceback (most recent call last):") == 2, res.stderr


# ---- a training run that diverges: the user's options or data (a learning rate too high), not a bug ----

def test_a_non_finite_training_loss_is_a_training_error_exit_2(tmp_path, monkeypatch):
    import torch

    src = tmp_path / "src"
    src.mkdir()
    for k in range(2):
        save_mesh(src / f"b{k}.ply", *blob(k))
    res = runner.invoke(app, ["dataset", "build", str(src), "-o", str(tmp_path / "data"), "-r", "2"])
    assert res.exit_code == 0, res.output

    def diverged(pred, *args, **kwargs):
        return (pred * float("nan")).sum()

    monkeypatch.setattr(importlib.import_module("imdnet.training"), "_weighted_loss", diverged)
    monkeypatch.delenv("IMD_DEBUG", raising=False)
    torch.manual_seed(0)
    out = tmp_path / "run"
    res = runner.invoke(app, ["train", str(tmp_path / "data"), "-o", str(out), "-r", "2", "--widths", "4,6",
                              "--epochs", "1", "--batch-size", "2", "--samples-per-shape", "1"])
    line = _one_line(res, 2, "imd: error: TrainingError: non-finite training loss")
    assert "lr" in line  # the hint: what to change
    assert not out.exists()  # nothing half written
