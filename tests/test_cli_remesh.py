"""`imd remesh`: a round trip on a real mesh and on a generated one; bad input exits 2 with one line."""

import json

import numpy as np
import pytest
import trimesh
from typer.testing import CliRunner

import icosphere
from imd_cli.app import app
from sphparam.io import load_mesh, save_mesh

runner = CliRunner()


def _ellipsoid(path):
    V, F = icosphere.icosphere(3)
    save_mesh(path, V * [1.5, 1.0, 0.7], F)
    return path


def test_remesh_generated_shape(tmp_path):
    src = _ellipsoid(tmp_path / "ell.obj")
    out = tmp_path / "out.ply"
    rep = tmp_path / "rep.json"
    res = runner.invoke(app, ["remesh", str(src), "-o", str(out), "-r", "3", "--report", str(rep)])
    assert res.exit_code == 0, res.output
    V, F = load_mesh(out)
    assert V.shape == (icosphere.n_vertices(3), 3) and len(F) == icosphere.n_faces(3)
    stats = json.loads(rep.read_text())
    assert stats["cells_zero"] + stats["cells_one"] + stats["cells_multi"] == len(V)
    assert stats["hausdorff_bbox"] < 0.05
    assert "Hausdorff" in res.output


def test_remesh_shared_mesh_round_trip(tmp_path, smallest_shared_mesh):
    out = tmp_path / "out.off"
    res = runner.invoke(app, ["remesh", str(smallest_shared_mesh), "-o", str(out), "-r", "4"])
    assert res.exit_code == 0, res.output
    V, F = load_mesh(out)
    np.testing.assert_array_equal(F, icosphere.icosphere(4)[1])
    Vin, _ = load_mesh(smallest_shared_mesh)
    # the remeshing lies within the input's bounding box (it samples the input surface)
    lo, hi = Vin.min(0), Vin.max(0)
    assert (V >= lo - 1e-6).all() and (V <= hi + 1e-6).all()


def _torus(path):
    m = trimesh.creation.torus(major_radius=1.0, minor_radius=0.3)
    save_mesh(path, np.asarray(m.vertices), np.asarray(m.faces))
    return path


@pytest.mark.parametrize("make, match", [
    (lambda p: p.write_bytes(b""), "empty file"),
    (lambda p: p.write_bytes(b"\x00garbage\xff not a mesh"), "no triangles"),
    (_torus, "genus"),
])
def test_bad_input_exits_2_with_one_line_and_no_output(tmp_path, make, match):
    src = tmp_path / "bad.obj"
    make(src)
    out = tmp_path / "out.ply"
    res = runner.invoke(app, ["remesh", str(src), "-o", str(out), "-r", "2"])
    assert res.exit_code == 2, res.output
    err = res.stderr.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("imd: error:") and match in err[0].lower(), res.stderr
    assert "Traceback" not in res.output
    assert not out.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.obj"]


def test_output_equal_to_input_is_refused(tmp_path):
    src = _ellipsoid(tmp_path / "ell.ply")
    before = src.read_bytes()
    res = runner.invoke(app, ["remesh", str(src), "-o", str(src), "-r", "2"])
    assert res.exit_code == 2 and "input" in res.stderr
    assert src.read_bytes() == before


def test_bad_options(tmp_path):
    src = _ellipsoid(tmp_path / "ell.ply")
    for args, match in [(["--method", "magic"], "--method"), (["--rule", "x"], "--rule"), (["-r", "12"], "-r")]:
        res = runner.invoke(app, ["remesh", str(src), "-o", str(tmp_path / "o.ply"), *args])
        assert res.exit_code == 2 and match in res.stderr, res.stderr
