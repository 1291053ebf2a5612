"""`imd repair` and `imd denoise --repair`: bad topology in, a mesh `imd denoise` accepts out."""

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

import sphparam
from imd_cli.app import app
from imdnet.checkpoint import save_model
from imdnet.models import IMDNet
from sphparam.io import load_mesh, save_mesh
from sphparam.testing import igl_icosphere, torus

runner = CliRunner()
BAD = Path(__file__).parent / "data" / "bad"


@pytest.fixture(scope="module")
def tiny_model(tmp_path_factory):
    path = tmp_path_factory.mktemp("model") / "tiny.safetensors"
    save_model(path, IMDNet(r=2, widths=(2, 2)))
    return path


@pytest.fixture
def torus_file(tmp_path):
    path = tmp_path / "torus.obj"
    save_mesh(path, *torus())
    return path


def _denoise(src, out, model, *extra):
    return runner.invoke(app, ["denoise", str(src), "-o", str(out), "--model", str(model), "-r", "2", *extra])


def test_repair_then_denoise_accepts_it(tmp_path, torus_file, tiny_model):
    before = torus_file.read_bytes()
    rep = tmp_path / "rep.json"
    out = tmp_path / "fixed.ply"
    res = runner.invoke(app, ["repair", str(torus_file), "-o", str(out), "--resolution", "32", "--faces", "600",
                              "--report", str(rep)])
    assert res.exit_code == 0, res.output
    assert torus_file.read_bytes() == before
    V, F = load_mesh(out)
    sphparam.validate_mesh(V, F)  # closed, manifold, genus 0, outward
    assert abs(len(F) - 600) <= 6
    stats = json.loads(rep.read_text())
    assert (stats["genus_before"], stats["genus_after"], stats["voxel_genus"]) == (1, 0, 1)
    assert stats["faces_out"] == len(F) and 0 < stats["hausdorff_bbox"] < 0.2
    assert "genus" in res.stdout and "Hausdorff" in res.stdout  # the summary table: a result, on stdout
    # before the repair denoise refuses the torus; after it, it accepts the result
    assert _denoise(torus_file, tmp_path / "no.ply", tiny_model).exit_code == 2
    den = _denoise(out, tmp_path / "den.ply", tiny_model)
    assert den.exit_code == 0, den.output + den.stderr
    Vd, Fd = load_mesh(tmp_path / "den.ply")
    np.testing.assert_array_equal(Fd, F)


def test_denoise_repair_end_to_end(tmp_path, torus_file, tiny_model):
    out = tmp_path / "den.obj"
    rep = tmp_path / "rep.json"
    res = _denoise(torus_file, out, tiny_model, "--repair", "--report", str(rep))
    assert res.exit_code == 0, res.output + res.stderr
    assert "repaired first" in res.stderr
    V, F = load_mesh(out)
    sphparam.validate_mesh(V, F)
    assert any("genus reduced" in n for n in json.loads(rep.read_text())["repair_notes"])


def test_denoise_repair_leaves_valid_input_alone(tmp_path, tiny_model):
    src = tmp_path / "ico.ply"
    V, F = igl_icosphere(2)
    save_mesh(src, V, F)
    out = tmp_path / "den.ply"
    res = _denoise(src, out, tiny_model, "--repair")
    assert res.exit_code == 0, res.output + res.stderr
    assert "repaired" not in res.stderr
    np.testing.assert_array_equal(load_mesh(out)[1], F)


def test_denoise_repair_refuses_gt(tmp_path, torus_file, tiny_model):
    out = tmp_path / "den.ply"
    res = _denoise(torus_file, out, tiny_model, "--repair", "--gt", str(torus_file))
    assert res.exit_code == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and "--gt cannot be used with --repair" in lines[0]
    assert not out.exists()


@pytest.mark.parametrize("case, match", [
    ("empty.obj", "empty"), ("garbage.ply", "cannot parse"), ("nan.obj", "nan"),
    ("index_out_of_range.off", "index|range"),
])
def test_bad_files_exit_2(tmp_path, case, match):
    src = tmp_path / case
    shutil.copy(BAD / case, src)
    out = tmp_path / "out.ply"
    res = runner.invoke(app, ["repair", str(src), "-o", str(out), "--resolution", "32"])
    assert res.exit_code == 2 and "Traceback" not in res.output + res.stderr
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("imd: error:")
    assert any(m in lines[0].lower() for m in match.split("|"))
    assert not out.exists()


def test_output_equal_to_input_is_refused(torus_file):
    before = torus_file.read_bytes()
    res = runner.invoke(app, ["repair", str(torus_file), "-o", str(torus_file)])
    assert res.exit_code == 2 and "input" in res.stderr
    assert torus_file.read_bytes() == before


@pytest.mark.parametrize("args, match", [(["--resolution", "8"], "--resolution"), (["--faces", "2"], "--faces")])
def test_bad_options(tmp_path, torus_file, args, match):
    res = runner.invoke(app, ["repair", str(torus_file), "-o", str(tmp_path / "o.ply"), *args])
    assert res.exit_code == 2 and match in res.stderr
