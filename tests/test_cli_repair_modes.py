"""`imd repair --mode holes|voxel|auto`: holes filled keeping the input's vertices, or the voxel rebuild; the
report names the path and the Hausdorff distance to the input."""

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from imd_cli.app import app
from sphparam import check_mesh
from sphparam.io import load_mesh, save_mesh
from sphparam.testing import faces_apart, igl_icosphere

runner = CliRunner()


@pytest.fixture
def holey(tmp_path):
    """A closed sphere with 3 faces removed (three 3-edge holes), vertices scaled to awkward float64 values."""
    V, F = igl_icosphere(3)
    V = V * [1.3, 0.9, 0.7] + np.pi
    path = tmp_path / "holey.ply"
    save_mesh(path, V, np.delete(F, faces_apart(F, 3), axis=0))
    return path, V


@pytest.fixture
def open_bowl(tmp_path):
    """A sphere with most of a hemisphere cut away: one hole far too large to fill."""
    V, F = igl_icosphere(3)
    c = V[F].mean(axis=1)
    path = tmp_path / "bowl.obj"
    save_mesh(path, V, F[c[:, 2] < 0.2])
    return path


def _repair(src, out, *extra):
    return runner.invoke(app, ["repair", str(src), "-o", str(out), *extra])


def test_auto_fills_small_holes_keeping_every_vertex_bit_exact(tmp_path, holey):
    src, V = holey
    before = src.read_bytes()
    out, rep = tmp_path / "closed.ply", tmp_path / "rep.json"
    res = _repair(src, out, "--report", str(rep))
    assert res.exit_code == 0, res.output + res.stderr
    assert src.read_bytes() == before
    W, G = load_mesh(out)
    check_mesh(W, G)  # closed, manifold, one component, genus 0, outward
    assert W.shape == V.shape and np.array_equal(W, V)  # every input vertex, same order, every bit
    stats = json.loads(rep.read_text())
    assert (stats["mode"], stats["path"], stats["holes"], stats["input_vertices_kept"]) == ("auto", "holes",
                                                                                             [3, 3, 3], True)
    assert stats["genus_after"] == 0 and stats["voxel_size"] is None
    assert 0 < stats["hausdorff"] and stats["hausdorff_bbox"] == pytest.approx(
        stats["hausdorff"] / np.linalg.norm(np.ptp(V, axis=0)))
    assert "holes filled, input vertices kept" in res.stdout  # the table's title names the path
    assert "holes (--mode auto)" in res.stdout and "Hausdorff distance (input" in res.stdout
    assert "note: filled 3 holes" in res.stderr


def test_mode_voxel_rebuilds_the_same_input(tmp_path, holey):
    src, V = holey
    rep = tmp_path / "rep.json"
    res = _repair(src, tmp_path / "vox.ply", "--mode", "voxel", "--resolution", "32", "--report", str(rep))
    assert res.exit_code == 0, res.output + res.stderr
    stats = json.loads(rep.read_text())
    assert stats["path"] == "voxel" and stats["input_vertices_kept"] is False and stats["voxel_size"] > 0
    assert "voxel rebuild, resolution 32" in res.stdout


def test_auto_falls_back_to_voxels_for_a_huge_hole(tmp_path, open_bowl):
    rep = tmp_path / "rep.json"
    out = tmp_path / "closed.ply"
    res = _repair(open_bowl, out, "--resolution", "32", "--report", str(rep))
    assert res.exit_code == 0, res.output + res.stderr
    check_mesh(*load_mesh(out))
    stats = json.loads(rep.read_text())
    assert stats["path"] == "voxel" and stats["mode"] == "auto"
    note = next(n for n in stats["notes"] if n.startswith("rebuilt through voxels"))
    assert "is too large for --mode holes" in note and "mode='" not in note  # in the command line's words
    assert "voxel rebuild" in res.stdout


def test_mode_holes_refuses_a_huge_hole_in_one_line(tmp_path, open_bowl):
    before = open_bowl.read_bytes()
    out = tmp_path / "closed.ply"
    res = _repair(open_bowl, out, "--mode", "holes", "--report", str(tmp_path / "rep.json"))
    assert res.exit_code == 2 and "Traceback" not in res.output + res.stderr
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1, res.stderr
    assert lines[0].startswith("imd: error: [holes] hole with ") and "boundary edges is too large for --mode holes" \
        in lines[0] and lines[0].endswith("; use --mode voxel")
    assert not out.exists() and not (tmp_path / "rep.json").exists()
    assert open_bowl.read_bytes() == before


def test_mode_holes_refuses_what_only_voxels_fix(tmp_path):
    from sphparam.testing import torus

    src = tmp_path / "torus.ply"
    save_mesh(src, *torus())
    res = _repair(src, tmp_path / "o.ply", "--mode", "holes")
    lines = res.stderr.strip().splitlines()
    assert res.exit_code == 2 and len(lines) == 1 and "only fills holes" in lines[0] and "[genus]" in lines[0]
    assert lines[0].endswith("use --mode voxel") and not (tmp_path / "o.ply").exists()


def test_bad_mode_and_force_with_holes(tmp_path, holey):
    src, _ = holey
    res = _repair(src, tmp_path / "o.ply", "--mode", "fill")
    assert res.exit_code == 2 and "fill" in res.output + res.stderr
    res = _repair(src, tmp_path / "o.ply", "--mode", "holes", "--force")
    lines = res.stderr.strip().splitlines()
    assert res.exit_code == 2 and len(lines) == 1 and "--force" in lines[0] and "--mode holes" in lines[0]
    assert not (tmp_path / "o.ply").exists()
    assert _repair(src, tmp_path / "o.ply", "--mode", "HOLES").exit_code == 0  # case-insensitive


def test_help_lists_the_modes():
    res = runner.invoke(app, ["repair", "--help"])
    assert res.exit_code == 0
    text = " ".join(res.output.split())
    assert "--mode" in text and "auto" in text and "holes" in text and "voxel" in text
