"""The training pipeline through the CLI: dataset build → train → eval → denoise, with bad-input cases."""

import json

import numpy as np
import pytest
from typer.testing import CliRunner

import icosphere
from imd_cli.app import app
from imdnet.checkpoint import load_model, save_model
from imdnet.models import IMDNet
from imdnet.pipeline import DEFAULT_REFINE, denoise
from sphparam.io import load_mesh, save_mesh

from .conftest import blob

runner = CliRunner()



def test_dataset_synth_kinds(tmp_path):
    res = runner.invoke(app, ["dataset", "synth", "1", "-o", str(tmp_path / "s"), "--seed", "2", "--kinds", "lowpoly"])
    assert res.exit_code == 0, res.output
    manifest = json.loads((tmp_path / "s" / "manifest.json").read_text())
    assert manifest["kinds"] == ["lowpoly"] and manifest["shapes"][0]["file"] == "00000_lowpoly.ply"
    V, F = load_mesh(tmp_path / "s" / "00000_lowpoly.ply")
    assert len(V) - len(F) // 2 == 2 and len(V) < 2500
    res = runner.invoke(app, ["dataset", "synth", "1", "-o", str(tmp_path / "t"), "--kinds", "cad,teapot"])
    assert res.exit_code == 2 and "teapot" in res.stderr and len(res.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "t").exists()


def test_dataset_synth_vertices(tmp_path):
    res = runner.invoke(app, ["dataset", "synth", "2", "-o", str(tmp_path / "s"), "--kinds", "cad", "--vertices",
                              "800"])
    assert res.exit_code == 0, res.output
    manifest = json.loads((tmp_path / "s" / "manifest.json").read_text())
    assert manifest["target_vertices"] == 800
    for entry in manifest["shapes"]:
        V, F = load_mesh(tmp_path / "s" / entry["file"])
        assert len(V) == entry["n_vertices"] and 0.7 * 800 <= len(V) <= 1.3 * 800
        assert len(V) - len(F) // 2 == 2
    assert "--vertices" in " ".join(runner.invoke(app, ["dataset", "synth", "--help"], terminal_width=200)
                                    .output.split())
    for extra, message in ((["--vertices", "8e2"], "--vertices must be an integer"),
                           (["--vertices", "50"], "vertex count 50 is outside the range of kind 'cad': 100..200000"),
                           (["--vertices", "800", "--kinds", "cad,blob"], "kind 'blob'"),
                           (["--vertices", "2000", "--kinds", "lowpoly"], "300..1500")):
        res = runner.invoke(app, ["dataset", "synth", "1", "-o", str(tmp_path / "t"), *extra])
        assert res.exit_code == 2 and message in res.stderr, res.output
        assert len(res.stderr.strip().splitlines()) == 1 and "Traceback" not in res.output
        assert not (tmp_path / "t").exists()
    res = runner.invoke(app, ["dataset", "synth", "3", "-o", str(tmp_path / "s"), "--kinds", "cad"])  # no mixing
    assert res.exit_code == 2 and "vertex count 800" in res.stderr


@pytest.fixture(scope="module")
def pipeline(tmp_path_factory):
    root = tmp_path_factory.mktemp("cli")
    src = root / "src"
    src.mkdir()
    for k in range(3):
        save_mesh(src / f"b{k}.ply", *blob(k))
    res = runner.invoke(app, ["dataset", "build", str(src), "-o", str(root / "data"), "-r", "2"])
    assert res.exit_code == 0, res.output
    res = runner.invoke(app, ["train", str(root / "data"), "-o", str(root / "run"), "-r", "2", "--widths", "4,6",
                              "--epochs", "2", "--batch-size", "2", "--samples-per-shape", "1"])
    assert res.exit_code == 0, res.output
    return root


def test_build_train_eval(pipeline):
    assert json.loads((pipeline / "data" / "manifest.json").read_text())["shapes"] == ["b0", "b1", "b2"]
    assert (pipeline / "run" / "best.safetensors").is_file()
    res = runner.invoke(app, ["eval", str(pipeline / "run"), str(pipeline / "data"), "--noise", "0.2"])
    assert res.exit_code == 0, res.output
    assert "E_θ" in res.output and "0.2" in res.output


def test_train_refuses_to_clobber_a_run(pipeline):
    res = runner.invoke(app, ["train", str(pipeline / "data"), "-o", str(pipeline / "run"), "-r", "2",
                              "--widths", "4,6", "--epochs", "3"])
    assert res.exit_code == 2 and "--resume" in res.stderr


def test_train_resume_finishes_the_remaining_epochs(pipeline):
    res = runner.invoke(app, ["train", str(pipeline / "data"), "-o", str(pipeline / "run"), "-r", "2", "--widths",
                              "4,6", "--epochs", "3", "--batch-size", "2", "--samples-per-shape", "1", "--resume"])
    assert res.exit_code == 0, res.output
    assert json.loads((pipeline / "run" / "last" / "state.json").read_text())["epoch"] == 2


@pytest.mark.parametrize("option, value", [("--loss-weighting", "sqrt"), ("--loss-weighting", "foo"),
                                           ("--normal-weight", "-0.5"),
                                           ("--val-shapes", "b0,nosuch"), ("--val-shapes", "b0,b1,b2")])
def test_train_bad_option_exit_2_and_no_run_folder(pipeline, tmp_path, option, value):
    res = runner.invoke(app, ["train", str(pipeline / "data"), "-o", str(tmp_path / "run"), "-r", "2",
                              "--widths", "4,6", "--epochs", "1", option, value])
    word = {"b0,nosuch": "nosuch", "b0,b1,b2": "nothing left to train on"}.get(value, value)
    assert res.exit_code == 2 and word in res.stderr and len(res.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "run").exists()


def test_train_with_explicit_validation_shapes(pipeline, tmp_path):
    args = ["train", str(pipeline / "data"), "-o", str(tmp_path / "run"), "-r", "2", "--widths", "4,6",
            "--batch-size", "2", "--samples-per-shape", "1"]
    res = runner.invoke(app, [*args, "--epochs", "1", "--val-shapes", "b2,b0"])
    assert res.exit_code == 0, res.output
    state = json.loads((tmp_path / "run" / "last" / "state.json").read_text())
    assert state["val_shapes"] == ["b0", "b2"] and state["train_shapes"] == ["b1"]
    # the hash split of the same names differs, so resuming without the option is refused
    res = runner.invoke(app, [*args, "--epochs", "2", "--resume"])
    assert res.exit_code == 2 and "validated on ['b0', 'b2']" in res.stderr, res.stderr
    res = runner.invoke(app, [*args, "--epochs", "2", "--resume", "--val-shapes", "b0,b2"])
    assert res.exit_code == 0 and json.loads((tmp_path / "run" / "last" / "state.json").read_text())["epoch"] == 1


def test_train_init_warns_in_one_line_when_its_held_out_shapes_would_train(pipeline, tmp_path):
    from imdnet.checkpoint import save_model
    from imdnet.models import IMDNet

    save_model(tmp_path / "m.safetensors", IMDNet(r=2, widths=(4, 6)), {"val_shapes": ["b0", "b1", "b2"]})
    args = ["train", str(pipeline / "data"), "-o", str(tmp_path / "run"), "-r", "2", "--widths", "4,6",
            "--batch-size", "2", "--samples-per-shape", "1", "--epochs", "1", "--init", str(tmp_path / "m.safetensors")]
    res = runner.invoke(app, args)
    assert res.exit_code == 0, res.output
    lines = [x for x in res.stderr.splitlines() if x.strip() and "epoch " not in x]  # less the progress lines
    assert len(lines) == 1 and lines[0].startswith("warning: --init") and "--val-shapes" in lines[0], res.stderr
    res = runner.invoke(app, [*args[:3], str(tmp_path / "run2"), *args[4:], "--val-shapes", "b0"])
    assert res.exit_code == 0 and "warning" not in res.stderr, res.stderr


def test_train_with_relative_loss_records_its_map_and_resumes(pipeline, tmp_path):
    from imdnet.checkpoint import load_model
    from imdnet.data import PARAMETRIZATION

    args = ["train", str(pipeline / "data"), "-o", str(tmp_path / "run"), "-r", "2", "--widths", "4,6",
            "--batch-size", "2", "--samples-per-shape", "1", "--loss-weighting", "relative"]
    res = runner.invoke(app, [*args, "--epochs", "1"])
    assert res.exit_code == 0, res.output
    state = json.loads((tmp_path / "run" / "last" / "state.json").read_text())
    assert state["config"]["loss_weighting"] == "relative" and "features" not in state["config"]
    assert np.isfinite(state["history"][0]["train_loss"])
    _, info = load_model(tmp_path / "run" / "best.safetensors")
    assert info["parametrization"] == PARAMETRIZATION  # what `imd denoise` parametrizes with for this model
    res = runner.invoke(app, [*args, "--epochs", "2", "--resume"])
    assert res.exit_code == 0 and json.loads((tmp_path / "run" / "last" / "state.json").read_text())["epoch"] == 1
    res = runner.invoke(app, [*args, "--epochs", "3", "--resume", "--features", "positions"])
    assert res.exit_code == 2 and "--features" in res.stderr  # the option is gone


def test_denoise_both_connectivities_and_report(tmp_path, pipeline):
    V, F = blob(7, level=3)
    rng = np.random.default_rng(0)
    noisy = V + 0.01 * rng.standard_normal(V.shape)
    src = tmp_path / "noisy.obj"
    save_mesh(src, noisy, F)
    save_mesh(tmp_path / "gt.obj", V, F)
    model = pipeline / "run" / "best.safetensors"
    out = tmp_path / "out.ply"
    rep = tmp_path / "rep.json"
    res = runner.invoke(app, ["denoise", str(src), "-o", str(out), "--model", str(model), "--report", str(rep),
                              "--gt", str(tmp_path / "gt.obj")])
    assert res.exit_code == 0, res.output
    Vo, Fo = load_mesh(out)
    np.testing.assert_array_equal(Fo, F)  # the user's own connectivity
    assert Vo.shape == V.shape
    stats = json.loads(rep.read_text())
    assert stats["r"] == 2 and stats["E_theta_noisy"] > 0 and "network" in stats["seconds"]
    k = DEFAULT_REFINE["guided"]
    assert stats["transfer"] == "guided" and stats["refine"] == k and stats["filter"]["b"] == stats["noise_estimate"]
    line = " ".join(res.stdout.split())  # the summary line (may wrap)
    assert f"guided transfer: noise b ≈ {stats['noise_estimate']:.3f}" in line and f"≤ {k} vertex iterations" in line
    net, _ = load_model(model)
    read = load_mesh(src)[0]
    np.testing.assert_allclose(Vo, denoise(read, F, net), atol=1e-6)
    # the guided options reach the Python API
    out4 = tmp_path / "weak.ply"
    res = runner.invoke(app, ["denoise", str(src), "-o", str(out4), "--model", str(model), "--strength", "0.05",
                              "--normal-iters", "1", "--sigma-g", "0.3"])
    assert res.exit_code == 0, res.output
    np.testing.assert_allclose(load_mesh(out4)[0], denoise(read, F, net, strength=0.05, normal_iters=1,
                                                           sigma_g=0.3), atol=1e-6)
    # the other transfer, through the CLI, is the Python API's
    out3 = tmp_path / "displ.ply"
    res = runner.invoke(app, ["denoise", str(src), "-o", str(out3), "--model", str(model), "--transfer",
                              "displacement", "--refine", "0"])
    assert res.exit_code == 0, res.output
    expected = denoise(read, F, net, transfer="displacement", refine=0)
    np.testing.assert_allclose(load_mesh(out3)[0], expected, atol=1e-6)
    assert not np.allclose(load_mesh(out3)[0], Vo, atol=1e-6)
    out2 = tmp_path / "ico.off"
    res = runner.invoke(app, ["denoise", str(src), "-o", str(out2), "--model", str(model), "--connectivity",
                              "icosphere", "-r", "3"])
    assert res.exit_code == 0, res.output
    Vi, Fi = load_mesh(out2)
    assert len(Vi) == icosphere.n_vertices(3)  # the same weights run at another level


def test_denoise_is_deterministic(tmp_path, pipeline):
    """Bit-identical for a fixed thread count; across thread counts torch's float32 convolution sums in
    another order, so the documented tolerance is 1e-6 of the bounding-box diagonal."""
    V, F = blob(3, level=3)
    src = tmp_path / "in.ply"
    save_mesh(src, V + 0.01 * np.random.default_rng(1).standard_normal(V.shape), F)
    model = str(pipeline / "run" / "best.safetensors")
    outs = []
    for k, extra in enumerate([[], [], ["--threads", "1"]]):
        out = tmp_path / f"o{k}.ply"
        assert runner.invoke(app, ["denoise", str(src), "-o", str(out), "--model", model, *extra]).exit_code == 0
        outs.append(out)
    assert outs[0].read_bytes() == outs[1].read_bytes()
    a, b = load_mesh(outs[0])[0], load_mesh(outs[2])[0]
    assert np.abs(a - b).max() <= 1e-6 * np.linalg.norm(V.max(0) - V.min(0))


@pytest.mark.parametrize("args, match", [
    (["--connectivity", "dual"], "--connectivity"),
    (["--model", "missing.safetensors"], "not found"),
    (["--device", "cuda"], "no GPU"),
    (["--render", "x.jpg"], ".png"),
    (["--transfer", "splat"], "--transfer"),
    (["--refine", "-1"], "--refine"),
    (["--strength", "strong"], "--strength"),
    (["--strength", "-1"], "--strength"),
    (["--sigma-n", "0"], "--sigma-n"),
    (["--sigma-p", "-0.2"], "--sigma-p"),
    (["--normal-iters", "-1"], "--normal-iters"),
    (["--transfer", "normals", "--sigma-g", "0.3"], "--sigma-g only apply to --transfer guided"),
])
def test_denoise_bad_options(tmp_path, args, match, pipeline):
    V, F = blob(1)
    src = tmp_path / "in.ply"
    save_mesh(src, V, F)
    if "--device" in args:
        import torch

        if torch.cuda.is_available():
            pytest.skip("a GPU is present")
    args = [a if a != "missing.safetensors" else str(tmp_path / a) for a in args]
    res = runner.invoke(app, ["denoise", str(src), "-o", str(tmp_path / "o.ply"), *args,
                              *([] if "--model" in args else ["--model", str(pipeline / "run" / "best.safetensors")])])
    assert res.exit_code == 2 and match in res.stderr, res.stderr
    assert not (tmp_path / "o.ply").exists()


def test_model_file_garbage_is_a_clear_error(tmp_path):
    V, F = blob(1)
    src = tmp_path / "in.ply"
    save_mesh(src, V, F)
    bad = tmp_path / "bad.safetensors"
    save_model(bad, IMDNet(r=2, widths=(4, 6)))
    bad.write_bytes(bad.read_bytes()[:100])
    res = runner.invoke(app, ["denoise", str(src), "-o", str(tmp_path / "o.ply"), "--model", str(bad)])
    assert res.exit_code == 2 and "truncated" in res.stderr and "Traceback" not in res.output


def test_denoise_help_states_the_default_iterations():
    res = runner.invoke(app, ["denoise", "--help"], terminal_width=200)
    text = " ".join(res.stdout.replace("│", " ").split())
    assert res.exit_code == 0
    assert (f"default: at most {DEFAULT_REFINE['guided']} for guided, {DEFAULT_REFINE['normals']} for normals, "
            f"{DEFAULT_REFINE['displacement']} for displacement" in text), text
