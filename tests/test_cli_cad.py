"""`imd dataset cad`: bad options are one line and exit 2 before anything is written; a tiny folder end to end; a
worker that dies loses its own part only."""

import functools
import json
import multiprocessing
import os
from pathlib import Path

import numpy as np
import pytest
import trimesh
from typer.testing import CliRunner

import imdnet.shapes
import imdnet.shapes.cadparts
from imd_cli.app import app
from imdnet.batch import WORKER_LOST
from sphparam.io import atomic_writer, save_mesh

runner = CliRunner()
_prepare_part = imdnet.shapes.cadparts._prepare_part  # the real job (a test replaces the module's)


@pytest.fixture
def parts(tmp_path):
    src = tmp_path / "src"
    src.mkdir()
    box = trimesh.creation.box((1.0, 0.6, 0.4))
    save_mesh(src / "block.ply", np.asarray(box.vertices), np.asarray(box.faces))
    return src


def _one_line_error(res, message):
    """Exit 2 and one error line, the last on stderr; above it only the progress lines ``[k/n] ...``."""
    assert "Traceback" not in res.output + res.stderr
    assert res.exit_code == 2, (res.output, res.stderr)
    lines = res.stderr.strip().splitlines()
    assert lines[-1].startswith("imd: error:") and message in lines[-1], res.stderr
    assert all(x.startswith("[") for x in lines[:-1]), res.stderr


@pytest.mark.parametrize("value, message", [("15k", "--vertices must be comma-separated integers, got '15k'"),
                                            ("15000,", "--vertices must be comma-separated integers"),
                                            ("500", "--vertices must be in 1000..200000, got 500"),
                                            ("15000,300000", "got 300000"),
                                            ("2000,2000", "--vertices must be distinct")])
def test_bad_vertices_is_one_line_and_exit_2(parts, tmp_path, value, message):
    out = tmp_path / "out"
    _one_line_error(runner.invoke(app, ["dataset", "cad", str(parts), "-o", str(out), "--vertices", value]), message)
    assert not out.exists()


def test_too_few_parts_for_the_fixed_split(parts, tmp_path):
    out = tmp_path / "out"
    _one_line_error(runner.invoke(app, ["dataset", "cad", str(parts), "-o", str(out), "--vertices", "1000"]),
                    "n_val must be an integer in 0..0")
    assert not out.exists()


def test_tiny_folder_end_to_end(parts, tmp_path, monkeypatch):
    monkeypatch.setattr(imdnet.shapes, "prepare_cad", functools.partial(imdnet.shapes.prepare_cad, n_val=0))
    out = tmp_path / "out"
    res = runner.invoke(app, ["dataset", "cad", str(parts), "-o", str(out), "--vertices", "1000"])
    assert res.exit_code == 0, (res.output, res.stderr)
    assert "[1/1] remeshed block.ply (" in res.stderr and "1 remeshed, 0 kept, 0 failed" in res.stdout
    assert json.loads((out / "split.json").read_text())["train"] == ["block.ply"]
    box = trimesh.creation.box((1.0, 0.6, 0.4))
    save_mesh(parts / "open.ply", np.asarray(box.vertices), np.asarray(box.faces)[1:])
    res = runner.invoke(app, ["dataset", "cad", str(parts), "-o", str(out), "--vertices", "1000"])
    assert "[1/2] kept block.ply" in res.stderr and "FAILED open.ply" in res.stderr  # progress: stderr
    _one_line_error(res, "1 of 2 parts failed")


def _prepare_or_die(job):
    """A worker's job: part ``dies`` kills its process while writing its output (as the OOM killer would)."""
    src, out, densities = job
    if Path(src).stem == "dies":
        with atomic_writer(Path(out) / f"dies_{densities[0]}.ply") as f:
            f.write(b"ply\n")
            f.flush()
            os._exit(9)
    return _prepare_part(job)


def _lines(res) -> list[str]:
    """The progress lines ``[k/n] ...`` without their counts, sorted; the counts run 1..n in order."""
    lines = [x for x in res.stderr.splitlines() if x.startswith("[")]
    n = len(lines)
    assert [x.split("] ", 1)[0] for x in lines] == [f"[{k}/{n}" for k in range(1, n + 1)], res.stderr
    return sorted(x.split("] ", 1)[1] for x in lines)


@pytest.mark.skipif(multiprocessing.get_all_start_methods()[0] != "fork",
                    reason="the dying job is patched in: it reaches forked workers only")
def test_a_dead_worker_loses_its_own_part_only(tmp_path, monkeypatch):
    """3 parts on 2 workers, one part's process dies mid-write: that part alone is failed (exit 2), the others are
    remeshed with the bytes of a run in this process; running again remeshes it and leaves no temporary file."""
    src = tmp_path / "src"
    src.mkdir()
    for name, size in (("a", (1.0, 0.6, 0.4)), ("dies", (0.5, 0.5, 1.0)), ("c", (0.3, 1.0, 0.7))):
        box = trimesh.creation.box(size)
        save_mesh(src / f"{name}.ply", np.asarray(box.vertices), np.asarray(box.faces))
    ref = tmp_path / "ref"
    expected = {p["name"]: p for p in imdnet.shapes.prepare_cad(src, ref, n_vertices=1000, n_val=0)}

    def line(mark, name):
        made = f"{expected[name]['vertices_out'][0]} vertices, min angle {expected[name]['min_angle'][0]:.1f}°"
        return f"{mark} {name} ({made})"

    monkeypatch.setattr(imdnet.shapes, "prepare_cad", functools.partial(imdnet.shapes.prepare_cad, n_val=0))
    monkeypatch.setattr(imdnet.shapes.cadparts, "_prepare_part", _prepare_or_die)
    out = tmp_path / "out"
    args = ["dataset", "cad", str(src), "-o", str(out), "--vertices", "1000", "--workers", "2"]
    res = runner.invoke(app, args)
    _one_line_error(res, f"1 of 3 parts failed (listed in {out / 'split.json'}); first: dies.ply: {WORKER_LOST}")
    assert _lines(res) == [f"FAILED dies.ply: {WORKER_LOST}", line("remeshed", "a.ply"), line("remeshed", "c.ply")]
    assert "2 remeshed, 0 kept, 1 failed" in res.stdout
    parts = {p["name"]: p for p in json.loads((out / "split.json").read_text())["parts"]}
    assert parts["dies.ply"] == {**expected["dies.ply"], "files": [None], "vertices_out": [None],
                                 "min_angle": [None], "status": "failed", "reason": WORKER_LOST}
    assert parts["a.ply"] == expected["a.ply"] and parts["c.ply"] == expected["c.ply"]
    for name in ("a_1000.ply", "c_1000.ply"):
        assert (out / name).read_bytes() == (ref / name).read_bytes()
    assert [p.name[:len(".dies_1000.ply.")] for p in out.glob(".*.tmp")] == [".dies_1000.ply."]  # killed mid-write
    assert not [c for c in multiprocessing.active_children() if c.name == "imdnet-batch-worker"]

    monkeypatch.setattr(imdnet.shapes.cadparts, "_prepare_part", _prepare_part)
    res = runner.invoke(app, args)
    assert res.exit_code == 0, (res.output, res.stderr)
    assert _lines(res) == [line("kept", "a.ply"), line("kept", "c.ply"), line("remeshed", "dies.ply")]
    assert sorted(p.name for p in out.iterdir()) == sorted(p.name for p in ref.iterdir())  # no temporary file
    for p in ref.glob("*.ply"):
        assert (out / p.name).read_bytes() == p.read_bytes()
    split = json.loads((out / "split.json").read_text())
    assert {p["name"]: p["status"] for p in split["parts"]} == {"a.ply": "skipped", "c.ply": "skipped",
                                                                "dies.ply": "remeshed"}
    reference = json.loads((ref / "split.json").read_text())
    assert [{**p, "status": "remeshed"} for p in split["parts"]] == reference["parts"]
    assert {k: v for k, v in split.items() if k != "parts"} == {k: v for k, v in reference.items() if k != "parts"}
