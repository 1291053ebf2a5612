"""`imd dataset build --executor dask` and `imd dataset pack` (issue 22): the options refused in one line before
any work, dask refused without the cluster extra, a packed dataset that `imd eval` reads like the folder."""

import json
import re
import sys

import pytest
from typer.testing import CliRunner

from imd_cli import dataset
from imd_cli.app import app
from imdnet.checkpoint import save_model
from imdnet.models import IMDNet
from sphparam.io import save_mesh

from .conftest import blob

runner = CliRunner()


@pytest.fixture(scope="module")
def src(tmp_path_factory):
    folder = tmp_path_factory.mktemp("meshes") / "src"
    folder.mkdir()
    for k in range(3):
        save_mesh(folder / f"b{k}.ply", *blob(k))
    return folder


def _files(folder):
    return sorted(p.relative_to(folder).as_posix() for p in folder.rglob("*"))


def _one_line(res, message):
    assert res.exit_code == 2, (res.output, res.stderr)
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("imd: error:") and message in lines[0], res.stderr


def test_the_cli_lists_the_library_executors():
    from imdnet.batch import EXECUTORS

    assert dataset.EXECUTORS == EXECUTORS
    text = runner.invoke(app, ["dataset", "build", "--help"], terminal_width=200).stdout
    assert "<local|dask>" in text and "--scheduler" in text


@pytest.mark.parametrize("args, message", [
    (["--executor", "spark"], "--executor must be local or dask, got 'spark'"),
    (["--workers", "0"], "--workers must be >= 1, got 0"),
    (["--scheduler", "tcp://127.0.0.1:8786"], "--scheduler needs --executor dask"),
    (["--executor", "dask", "--scheduler", "tcp://127.0.0.1:8786", "--workers", "2"],
     "the cluster of --scheduler has its own workers"),
])
def test_bad_executor_options_are_one_line_before_any_work(src, tmp_path, args, message):
    res = runner.invoke(app, ["dataset", "build", str(src), "-o", str(tmp_path / "data"), "-r", "2", *args])
    _one_line(res, message)
    assert _files(tmp_path) == []


def test_dask_without_the_cluster_extra_is_refused_in_one_line(src, tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "dask", None)  # as if dask were not installed
    for command in (["dataset", "build", str(src), "-o", str(tmp_path / "data"), "-r", "2"],
                    ["denoise", str(src), "-o", str(tmp_path / "out")]):
        res = runner.invoke(app, [*command, "--executor", "dask"])
        _one_line(res, "executor 'dask' needs dask.distributed, which is not installed: pip install 'imdnet[cluster]'")
    assert _files(tmp_path) == []


def test_an_unreachable_scheduler_is_one_line_and_leaves_nothing(src, tmp_path):
    pytest.importorskip("dask.distributed")  # before dask.config.set, which would forget the defaults it loads
    import dask

    with dask.config.set({"distributed.comm.timeouts.connect": "1s"}):
        res = runner.invoke(app, ["dataset", "build", str(src), "-o", str(tmp_path / "data"), "-r", "2",
                                  "--executor", "dask", "--scheduler", "tcp://127.0.0.1:1"])
    _one_line(res, "scheduler tcp://127.0.0.1:1: cannot connect (Timed out")
    assert _files(tmp_path) == []


def test_pack_then_eval_reads_the_shards_like_the_folder(src, tmp_path):
    data, packed = tmp_path / "data", tmp_path / "packed"
    assert runner.invoke(app, ["dataset", "build", str(src), "-o", str(data), "-r", "2"]).exit_code == 0
    res = runner.invoke(app, ["dataset", "pack", str(data), "-o", str(packed), "--shard-size", "2"])
    assert res.exit_code == 0, (res.output, res.stderr)
    assert res.stdout.strip() == f"3 shapes in 2 shards → {packed}"
    assert res.stderr.splitlines() == [f"[1/2] packed {packed / 'shards' / '00000.zip'}",  # a line per shard
                                       f"[2/2] packed {packed / 'shards' / '00001.zip'}"]
    assert _files(packed) == ["manifest.json", "shards", "shards/00000.zip", "shards/00001.zip"]
    assert json.loads((packed / "manifest.json").read_text())["shapes"] == ["b0", "b1", "b2"]
    model = tmp_path / "m.safetensors"
    save_model(model, IMDNet(r=2, widths=(2, 2)))
    tables = [runner.invoke(app, ["eval", str(model), str(d), "--split", "all"]) for d in (data, packed)]
    assert tables[0].exit_code == 0 and tables[1].exit_code == 0, (tables[1].output, tables[1].stderr)
    strip = [re.sub(r"imd eval .*? on", "on", t.stdout) for t in tables]
    assert strip[0] == strip[1] and "3 shapes" in strip[0]  # the same numbers from either format


@pytest.mark.parametrize("args, message", [
    (["--shard-size", "0"], "--shard-size must be >= 1, got 0"),
    (["-o", "{data}"], "must go to another folder than its source"),
    (["-o", "{src}"], "holds other files than a packed dataset"),
])
def test_bad_packs_are_one_line(src, tmp_path, args, message):
    data = tmp_path / "data"
    data.mkdir()
    (data / "manifest.json").write_text('{"shapes": ["b0"]}')
    filled = [a.format(data=data, src=src) for a in args]
    if "-o" not in filled:
        filled += ["-o", str(tmp_path / "packed")]
    before = _files(tmp_path), _files(src)
    _one_line(runner.invoke(app, ["dataset", "pack", str(data), *filled]), message)
    assert (_files(tmp_path), _files(src)) == before


@pytest.mark.parametrize("damage", ["corrupt shard", "invalid manifest", "stopped pack"])
def test_a_damaged_or_incomplete_pack_is_one_line_naming_the_file(src, tmp_path, damage):
    """`imd eval` and `imd dataset pack` on a pack whose shard or manifest is damaged, or whose pack was stopped."""
    data, packed = tmp_path / "data", tmp_path / "packed"
    assert runner.invoke(app, ["dataset", "build", str(src), "-o", str(data), "-r", "2"]).exit_code == 0
    assert runner.invoke(app, ["dataset", "pack", str(data), "-o", str(packed), "--shard-size", "2"]).exit_code == 0
    if damage == "corrupt shard":
        (packed / "shards" / "00000.zip").write_bytes(b"\0" * 100)
        message = f"{packed / 'shards' / '00000.zip'}: damaged shard"
    elif damage == "invalid manifest":
        (packed / "manifest.json").write_text("{not json")
        message = f"{packed / 'manifest.json'}: unreadable manifest"
    else:
        (packed / "manifest.json").unlink()
        message = f"{packed}: not a complete packed dataset"
    model = tmp_path / "m.safetensors"
    save_model(model, IMDNet(r=2, widths=(2, 2)))
    _one_line(runner.invoke(app, ["eval", str(model), str(packed), "--split", "all"]), message)
    _one_line(runner.invoke(app, ["dataset", "pack", str(packed), "-o", str(tmp_path / "again")]), message)
