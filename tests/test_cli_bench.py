"""`imd bench`: a tiny end-to-end run (tables, plots, renders), resuming, parallel workers, bad input, ablations."""

import csv
import json

import pytest
from typer.testing import CliRunner

import sphparam
from imd_cli.app import app
from imdnet.checkpoint import save_model
from imdnet.models import IMDNet
from sphparam.io import save_mesh

from .conftest import blob

runner = CliRunner()



@pytest.fixture(scope="module")
def setup(tmp_path_factory):
    root = tmp_path_factory.mktemp("bench")
    src = root / "meshes"
    src.mkdir()
    for k in range(2):
        save_mesh(src / f"blob{k}.ply", *blob(k, level=3))
    model = root / "tiny.safetensors"
    torch_model = IMDNet(r=3, widths=(3, 4))
    save_model(model, torch_model, {"val_shapes": ["blob1"], "train_shapes": ["blob0"]})
    return root, src, model


def _bench(root, src, model, out, *extra):
    return runner.invoke(app, ["bench", str(src), "--noise", "0.1,0.3", "--methods", "imdnet,taubin,bnf",
                               "--model", str(model), "--out", str(out), "--render-meshes", "1", *extra])


def _csv(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def _scores(path):
    return [{k: v for k, v in row.items() if k != "seconds"} for row in _csv(path)]


@pytest.fixture(scope="module")
def first_run(setup):
    root, src, model = setup
    out = root / "out"
    res = _bench(root, src, model, out)
    assert res.exit_code == 0, res.output
    return out, res


def test_writes_every_table_plot_and_render(first_run):
    out, res = first_run
    rows = _csv(out / "results.csv")
    assert len(rows) == 2 * 2 * 4  # meshes x levels x (noisy + 3 methods)
    assert {r["method"] for r in rows} == {"noisy", "imdnet", "taubin", "bnf"}
    md = (out / "results.md").read_text()
    for m in ("noisy", "imdnet", "taubin", "bnf"):
        assert f"| {m} |" in md
    assert "E_θ b=0.1" in md and "imd bench" in md
    for png in ("results.png", "renders.png"):
        assert (out / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # only the first mesh is kept for the render grid, at the middle level (0.3 of two)
    kept = sorted(p.name for p in (out / "meshes").iterdir())
    assert kept == sorted(f"blob0__b0.3__{m}.ply" for m in ("noisy", "imdnet", "taubin", "bnf", "clean"))
    # the smoothing baselines beat the noisy input on these smooth blobs
    for b in ("0.1", "0.3"):
        by = {r["method"]: float(r["E_theta"]) for r in rows if r["b"] == b and r["mesh"] == "blob0"}
        assert by["taubin"] < by["noisy"] and by["bnf"] < by["noisy"]


def test_rerun_skips_finished_cells_and_recomputes_a_missing_one(setup, first_run):
    root, src, model = setup
    out, _ = first_run
    before = _csv(out / "results.csv")
    res = _bench(root, src, model, out)
    assert res.exit_code == 0 and "0 new cells" in res.stderr
    assert _csv(out / "results.csv") == before
    (out / "cells" / "blob1__b0.3__taubin.json").unlink()
    res = _bench(root, src, model, out)
    assert res.exit_code == 0 and "blob1: 1 new cells" in res.stderr
    assert _scores(out / "results.csv") == [{k: v for k, v in row.items() if k != "seconds"} for row in before]


def test_a_rerun_with_other_settings_is_refused(setup, first_run, tmp_path):
    root, src, model = setup
    out, _ = first_run
    res = _bench(root, src, model, out, "--seed", "1")
    assert res.exit_code == 2 and "another seed" in res.stderr
    other = tmp_path / "other.safetensors"
    save_model(other, IMDNet(r=3, widths=(3, 5)))
    res = _bench(root, src, other, out)
    assert res.exit_code == 2 and "another model" in res.stderr


def test_imdnet_transfer_methods_use_the_model_like_imdnet(setup, tmp_path):
    """--methods imdnet-normals alone loads the model, records it in the settings and is listed in the help."""
    root, src, model = setup
    args = ["bench", str(src / "blob0.ply"), "--noise", "0.1", "--methods", "imdnet-normals", "--out",
            str(tmp_path / "o"), "--render-meshes", "0"]
    res = runner.invoke(app, [*args, "--model", str(model)])
    assert res.exit_code == 0, res.output
    assert [r["method"] for r in _csv(tmp_path / "o" / "results.csv")] == ["imdnet-normals", "noisy"]
    assert "| imdnet-normals |" in (tmp_path / "o" / "results.md").read_text()
    other = tmp_path / "other.safetensors"
    save_model(other, IMDNet(r=3, widths=(3, 5)))
    res = runner.invoke(app, [*args, "--model", str(other)])
    assert res.exit_code == 2 and "another model" in res.stderr
    help_text = " ".join(runner.invoke(app, ["bench", "--help"], terminal_width=200).output.split())
    assert "imdnet-normals" in help_text


def test_close_levels_get_their_own_cells_and_a_run_folder_works_as_model(setup, tmp_path):
    root, src, model = setup
    run = tmp_path / "run"
    run.mkdir()
    (run / "model.safetensors").write_bytes(model.read_bytes())
    res = runner.invoke(app, ["bench", str(src / "blob0.ply"), "--noise", "0.1,0.1000001", "--methods", "imdnet",
                              "--model", str(run), "--out", str(tmp_path / "o"), "--render-meshes", "0"])
    assert res.exit_code == 0, res.output
    assert sorted({r["b"] for r in _csv(tmp_path / "o" / "results.csv")}) == ["0.1", "0.1000001"]
    res = runner.invoke(app, ["bench", str(src / "blob0.ply"), "--noise", "0.1", "--methods", "imdnet", "-r", "2",
                              "--model", str(run), "--out", str(tmp_path / "o"), "--render-meshes", "0"])
    assert res.exit_code == 2 and "another -r" in res.stderr


def test_two_workers_give_the_same_results(setup, first_run):
    root, src, model = setup
    out, _ = first_run
    res = _bench(root, src, model, root / "out2", "--workers", "2")
    assert res.exit_code == 0, res.output
    a, b = _csv(out / "results.csv"), _csv(root / "out2" / "results.csv")
    assert [(r["mesh"], r["b"], r["method"]) for r in a] == [(r["mesh"], r["b"], r["method"]) for r in b]
    for ra, rb in zip(a, b):
        if ra["method"] != "imdnet":  # numpy methods: bit-identical; the network may differ by thread count
            assert ra["E_theta"] == rb["E_theta"]
        assert float(ra["E_theta"]) == pytest.approx(float(rb["E_theta"]), rel=1e-5)


def test_split_val_uses_the_models_validation_shapes(setup):
    root, src, model = setup
    res = _bench(root, src, model, root / "out_val", "--split", "val", "--render-meshes", "0")
    assert res.exit_code == 0, res.output
    assert {r["mesh"] for r in _csv(root / "out_val" / "results.csv")} == {"blob1"}


def test_a_bad_mesh_is_reported_and_the_others_are_scored(setup, tmp_path):
    from sphparam.testing import torus

    root, src, model = setup
    mixed = tmp_path / "mixed"
    mixed.mkdir()
    save_mesh(mixed / "blob0.ply", *blob(0, level=3))
    save_mesh(mixed / "ring.ply", *torus())
    res = _bench(root, mixed, model, tmp_path / "out", "--render-meshes", "0")
    assert res.exit_code == 2  # a partial failure, as `imd dataset build`
    assert "ring" in res.stderr and "genus" in res.stderr.lower()
    assert res.stderr.strip().splitlines()[-1].startswith("imd: error: 1 of 2 meshes failed")
    assert {r["mesh"] for r in _csv(tmp_path / "out" / "results.csv")} == {"blob0"}
    assert json.loads((tmp_path / "out" / "bench.json").read_text())["failed"][0]["mesh"] == "ring"


@pytest.mark.parametrize("args, message", [
    (["--methods", "imdnet,magic"], "unknown magic"),
    (["--noise", "0.1,x"], "--noise"),
    (["--workers", "0"], "--workers"),
    (["--split", "test"], "--split"),
    (["--ablation", "colour"], "--ablation"),
])
def test_bad_options_exit_2_with_one_line(setup, tmp_path, args, message):
    root, src, model = setup
    res = runner.invoke(app, ["bench", str(src), "--model", str(model), "--out", str(tmp_path / "o"), *args])
    assert res.exit_code == 2
    assert message in res.stderr and "Traceback" not in res.output
    assert len(res.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "o").exists()  # nothing written


def test_no_meshes_exit_2(tmp_path):
    res = runner.invoke(app, ["bench", str(tmp_path), "--out", str(tmp_path / "o")])
    assert res.exit_code == 2 and "no mesh files" in res.stderr


def test_ablation_subdivision_and_parametrization(setup, tmp_path):
    root, src, model = setup
    res = runner.invoke(app, ["bench", str(src), "--ablation", "subdivision", "--levels", "2,3", "--out",
                              str(tmp_path)])
    assert res.exit_code == 0, res.output
    rows = _csv(tmp_path / "ablation_subdivision.csv")
    assert [(r["mesh"], r["r"]) for r in rows] == [("blob0", "2"), ("blob0", "3"), ("blob1", "2"), ("blob1", "3")]
    assert all(float(a["hausdorff"]) > float(b["hausdorff"]) for a, b in zip(rows[::2], rows[1::2]))
    assert "median Hausdorff/bbox" in (tmp_path / "ablation_subdivision.md").read_text()
    res = runner.invoke(app, ["bench", str(src), "--ablation", "parametrization", "-r", "3", "--out", str(tmp_path)])
    assert res.exit_code == 0, res.output
    assert len(_csv(tmp_path / "ablation_parametrization.csv")) == 2 * len(sphparam.METHODS)


def test_ablation_architecture_trains_every_variant(tmp_path):
    src = tmp_path / "meshes"
    src.mkdir()
    for k in range(5):
        save_mesh(src / f"blob{k}.ply", *blob(k, level=2))
    res = runner.invoke(app, ["bench", str(src), "--ablation", "architecture", "--ablation-r", "3", "--steps", "1",
                              "--out", str(tmp_path / "out")])
    assert res.exit_code == 0, res.output
    rows = _csv(tmp_path / "out" / "ablation_architecture.csv")
    assert [r["arch"] for r in rows] == ["cunet", "unet", "ae", "convnet"]
    params = {r["arch"]: int(r["parameters"]) for r in rows}
    assert params["unet"] > params["cunet"]  # concatenated skips cost more than added ones
    assert all(float(r["E_theta"]) > 0 and float(r["activation_MB"]) > 0 for r in rows)
    # resumable: a second run trains nothing and prints the same table
    again = runner.invoke(app, ["bench", str(src), "--ablation", "architecture", "--ablation-r", "3", "--steps",
                                "1", "--out", str(tmp_path / "out")])
    assert again.exit_code == 0 and [r["E_theta"] for r in _csv(tmp_path / "out" / "ablation_architecture.csv")] \
        == [r["E_theta"] for r in rows]
    # ... but never passes a run of another budget off as this one
    other = runner.invoke(app, ["bench", str(src), "--ablation", "architecture", "--ablation-r", "3", "--steps",
                                "2", "--out", str(tmp_path / "out")])
    assert other.exit_code == 2 and "other settings" in other.stderr


@pytest.mark.slow
def test_ablation_depth_keeps_the_parameter_budget(tmp_path):
    src = tmp_path / "meshes"
    src.mkdir()
    for k in range(5):
        save_mesh(src / f"blob{k}.ply", *blob(k, level=2))
    res = runner.invoke(app, ["bench", str(src), "--ablation", "depth", "--ablation-r", "5", "--steps", "1",
                              "--params", "4000", "--out", str(tmp_path / "out")])
    assert res.exit_code == 0, res.output
    rows = _csv(tmp_path / "out" / "ablation_depth.csv")
    assert [len(json.loads(r["widths"])) - 1 for r in rows] == [1, 2, 3, 4]
    assert all(abs(int(r["parameters"]) - 4000) < 1500 for r in rows)
    res = runner.invoke(app, ["bench", str(src), "--ablation", "depth", "--ablation-r", "4", "--out",
                              str(tmp_path / "out")])
    assert res.exit_code == 2 and "--ablation-r >= 5" in res.stderr
