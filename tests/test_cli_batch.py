"""`imd denoise IN... -o DIR` (issue 20): several files, folders and globs; one table; failures reported, exit 2."""

import json

import pytest
from typer.testing import CliRunner

from imd_cli.app import app
from imdnet.checkpoint import save_model
from imdnet.models import IMDNet
from sphparam.io import load_mesh, save_mesh

from .conftest import blob

runner = CliRunner()


@pytest.fixture(scope="module")
def batch(tmp_path_factory):
    """Two good blobs, an open mesh (a single triangle) and a tiny untrained model."""
    root = tmp_path_factory.mktemp("batch")
    src = root / "src"
    src.mkdir()
    save_mesh(src / "a.ply", *blob(0))
    save_mesh(src / "b.ply", *blob(1))
    (src / "bad.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    model = root / "tiny.safetensors"
    save_model(model, IMDNet(r=2, widths=(2, 2)))
    return src, model


def _files(folder):
    return sorted(p.name for p in folder.rglob("*"))


def test_batch_writes_the_good_reports_the_bad_and_exits_2(batch, tmp_path):
    src, model = batch
    out = tmp_path / "out"
    res = runner.invoke(app, ["denoise", str(src / "a.ply"), str(src / "b.ply"), str(src / "bad.obj"), "-o",
                              str(out), "--model", str(model), "--report", str(tmp_path / "r.json")])
    assert res.exit_code == 2, (res.output, res.stderr)
    assert _files(out) == ["a.ply", "b.ply"]  # no temporary file, nothing for bad.obj
    for name in ("a.ply", "b.ply"):
        V, F = load_mesh(out / name)
        assert V.shape == blob(0)[0].shape
    lines = res.stderr.strip().splitlines()
    assert lines[-1].startswith("imd: error: 1 of 3 meshes failed") and "bad.obj" in lines[-1]
    assert "imd repair" in lines[-1] and "--repair" in lines[-1]  # an open mesh: the fix is named
    assert any(x.startswith("[") and "FAILED bad.obj" in x for x in lines)
    assert "2 denoised, 1 failed" in res.stdout and "┏" in res.stdout and "┏" not in res.stderr  # one table, stdout
    rows = json.loads((tmp_path / "r.json").read_text())["files"]
    assert sorted(r["status"] for r in rows) == ["denoised", "denoised", "failed"]


def test_a_folder_and_a_glob_with_workers(batch, tmp_path):
    src, model = batch
    res = runner.invoke(app, ["denoise", str(src / "*.ply"), "-o", str(tmp_path / "g"), "--model", str(model),
                              "--workers", "2"])
    assert res.exit_code == 0, (res.output, res.stderr)
    assert _files(tmp_path / "g") == ["a.ply", "b.ply"]
    one = runner.invoke(app, ["denoise", str(src), "-o", str(tmp_path / "f"), "--model", str(model)])
    assert one.exit_code == 2 and _files(tmp_path / "f") == ["a.ply", "b.ply"]  # bad.obj failed
    for name in ("a.ply", "b.ply"):  # the same result whichever way the batch ran
        assert (tmp_path / "g" / name).read_bytes() == (tmp_path / "f" / name).read_bytes()


def test_a_batch_on_a_dask_cluster_writes_the_same_files(batch, tmp_path):
    """`--executor dask` (a local cluster of one worker here): the same files, the same table and exit code."""
    pytest.importorskip("dask.distributed")
    src, model = batch
    args = [str(src / "a.ply"), str(src / "b.ply"), str(src / "bad.obj"), "--model", str(model)]
    local = runner.invoke(app, ["denoise", *args, "-o", str(tmp_path / "local")])
    res = runner.invoke(app, ["denoise", *args, "-o", str(tmp_path / "dask"), "--executor", "dask", "--workers", "1"])
    assert res.exit_code == local.exit_code == 2, (res.output, res.stderr)
    assert _files(tmp_path / "dask") == _files(tmp_path / "local") == ["a.ply", "b.ply"]
    for name in ("a.ply", "b.ply"):
        assert (tmp_path / "dask" / name).read_bytes() == (tmp_path / "local" / name).read_bytes()
    assert res.stderr.strip().splitlines()[-1] == local.stderr.strip().splitlines()[-1]  # bad.obj: the same reason
    assert "2 denoised, 1 failed" in res.stdout


def test_a_single_file_is_the_command_of_before(batch, tmp_path):
    """`IN -o OUT.ply` writes that file and prints its one summary line (no table); into a folder, a batch of one."""
    src, model = batch
    res = runner.invoke(app, ["denoise", str(src / "a.ply"), "-o", str(tmp_path / "x.ply"), "--model", str(model)])
    assert res.exit_code == 0 and res.stdout.startswith("denoised a.ply:") and "┏" not in res.stdout
    (tmp_path / "d").mkdir()
    res = runner.invoke(app, ["denoise", str(src / "a.ply"), "-o", str(tmp_path / "d"), "--model", str(model)])
    assert res.exit_code == 0 and _files(tmp_path / "d") == ["a.ply"]
    assert (tmp_path / "d" / "a.ply").read_bytes() == (tmp_path / "x.ply").read_bytes()


@pytest.mark.parametrize("args, message", [
    (["{src}/a.ply", "{src}/b.ply", "-o", "{tmp}/o.ply"], "give a folder"),
    (["{src}/a.ply", "{src}/b.ply", "-o", "{tmp}/o", "--render", "{tmp}/r.png"], "--render and --gt take one"),
    (["{src}/*.stl", "-o", "{tmp}/o"], "no mesh file matches"),
    (["{src}/a.ply", "{src}/b.ply", "-o", "{src}"], "holds the input"),
    (["{src}/a.ply", "{other}/a.ply", "-o", "{tmp}/o"], "would both be written"),
    (["{src}/a.ply", "{src}/b.ply", "-o", "{tmp}/o", "--workers", "0"], "--workers must be >= 1"),
    (["{src}/a.ply", "{src}/b.ply", "-o", "{tmp}/o", "--scheduler", "tcp://127.0.0.1:8786"],
     "--scheduler needs --executor dask"),
    (["{src}/a.ply", "-o", "{tmp}/o.ply", "--executor", "dask"], "--executor and --scheduler run a batch"),
])
def test_a_bad_batch_is_refused_before_any_work(batch, tmp_path, args, message):
    src, model = batch
    other = tmp_path / "other"
    other.mkdir()
    save_mesh(other / "a.ply", *blob(2))
    before = _files(tmp_path), _files(src)
    filled = [a.format(src=src, tmp=tmp_path, other=other) for a in args]
    res = runner.invoke(app, ["denoise", *filled, "--model", str(model)])
    assert res.exit_code == 2, (res.output, res.stderr)
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("imd: error:") and message in lines[0], res.stderr
    assert (_files(tmp_path), _files(src)) == before
