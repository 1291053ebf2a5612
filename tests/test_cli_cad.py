"""`imd dataset cad`: bad options are one line and exit 2 before anything is written; a tiny folder end to end."""

import functools
import json

import numpy as np
import pytest
import trimesh
from typer.testing import CliRunner

import imdnet.shapes
from imd_cli.app import app
from sphparam.io import save_mesh

runner = CliRunner()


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
