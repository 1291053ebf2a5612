"""Preparing real CAD parts: the fixed split, `remesh_part` on a raw tessellation, `prepare_cad` on a tiny folder."""

import json

import numpy as np
import pytest
import trimesh

import sphparam
from imdnet.shapes import CAD_N_VAL, CAD_SPLIT_SEED, cad_split, prepare_cad, remesh_part, triangle_angles
from sphparam.io import load_mesh, save_mesh

NAMES = [f"part_{i:03d}.ply" for i in range(101)]


def _box():
    """A box as a CAD exporter writes it: 8 vertices, 12 long triangles."""
    box = trimesh.creation.box((1.0, 0.6, 0.4))
    return np.asarray(box.vertices, dtype=np.float64), np.asarray(box.faces, dtype=np.int64)


def test_split_is_fixed_disjoint_and_sized():
    train, val = cad_split(NAMES)
    assert (CAD_SPLIT_SEED, CAD_N_VAL) == (18, 20)
    assert len(val) == 20 and len(train) == 81
    assert set(train).isdisjoint(val) and set(train) | set(val) == set(NAMES)
    assert train == sorted(train) and val == sorted(val)
    # the documented rule, written out
    perm = np.random.default_rng(18).permutation(101)
    assert val == sorted(NAMES[i] for i in perm[:20])
    assert cad_split(NAMES) == (train, val)
    assert cad_split(NAMES, seed=19)[1] != val


def test_split_depends_only_on_the_set_of_names():
    shuffled = list(np.random.default_rng(0).permutation(NAMES))
    assert cad_split(shuffled) == cad_split(NAMES) == cad_split(NAMES + NAMES[:7])
    assert cad_split(NAMES[:10], n_val=3) == cad_split(tuple(reversed(NAMES[:10])), n_val=3)


@pytest.mark.parametrize("n_val", [-1, 3, 2.5, True])
def test_split_rejects_n_val_out_of_range(n_val):
    with pytest.raises(ValueError, match="n_val must be an integer in 0..2"):
        cad_split(["a.ply", "b.ply", "c.ply"], n_val=n_val)


def test_split_rejects_a_single_string():
    with pytest.raises(TypeError, match="names"):
        cad_split("a.ply")


def test_remesh_part_is_regular_closed_genus0_on_the_input_surface():
    V, F = _box()
    W, G = remesh_part(V * 37.0 + 5.0, F, n_vertices=1500)  # source units and offset do not matter
    sphparam.check_mesh(W, G)  # single closed, outward, manifold, genus 0
    assert len(W) - len(G) // 2 == 2
    assert 0.7 * 1500 <= len(W) <= 1.3 * 1500
    assert triangle_angles(W, G).min() > 20  # regular: the input's 12 long triangles are gone
    # on the input surface: the normalised box (centroid 0, diagonal 1); every vertex on one of its faces
    half = np.array([1.0, 0.6, 0.4]) / 2 / np.linalg.norm([1.0, 0.6, 0.4])
    assert np.allclose((np.abs(W) / half).max(axis=1), 1.0, atol=1e-9)
    assert np.all(np.abs(W) <= half + 1e-9)


@pytest.mark.parametrize("n", [999, 200_001, 1500.0, True])
def test_remesh_part_rejects_vertex_counts_out_of_range(n):
    with pytest.raises(ValueError, match=r"n_vertices must be an integer in 1000\.\.200000"):
        remesh_part(*_box(), n_vertices=n)


def test_remesh_part_rejects_bad_arrays_before_remeshing():
    V, F = _box()
    with pytest.raises(ValueError, match="F must index vertices"):
        remesh_part(V, np.where(F == 7, 8, F))  # would crash libigl
    with pytest.raises(TypeError, match="F must be an integer array"):
        remesh_part(V, F.astype(float))
    with pytest.raises(ValueError, match="closed edge-manifold"):
        remesh_part(V, F[1:])


def _parts_folder(tmp_path, manifest=True):
    src = tmp_path / "src"
    src.mkdir()
    V, F = _box()
    save_mesh(src / "block.ply", V, F)
    save_mesh(src / "open.ply", V, F[1:])  # one triangle missing: a hole
    if manifest:
        items = [{"name": "block.ply", "source_repo": "someone/parts", "source_commit": "abc123",
                  "path": "meshes/block.stl", "license": "MIT", "v": 8, "f": 12},
                 {"name": "open.ply", "source_repo": "someone/parts", "source_commit": "abc123",
                  "path": "meshes/open.stl", "license": "MIT", "v": 8, "f": 11}]
        (src / "manifest.json").write_text(json.dumps({"items": items}))
    return src


def test_prepare_cad_records_failures_and_resumes(tmp_path):
    src = _parts_folder(tmp_path)
    out = tmp_path / "out"
    seen = []
    parts = prepare_cad(src, out, n_vertices=(1000,), n_val=1, progress=lambda d, t, row: seen.append((d, t)))
    assert seen == [(1, 2), (2, 2)]
    assert sorted(p.name for p in out.iterdir()) == ["block_1000.ply", "split.json"]
    split = json.loads((out / "split.json").read_text())
    assert split["parts"] == parts and split["vertices"] == [1000]
    assert (split["seed"], split["n_val"]) == (CAD_SPLIT_SEED, 1)
    assert (split["train"], split["val"]) == cad_split(["block.ply", "open.ply"], n_val=1)
    block, broken = parts
    assert block["name"] == "block.ply" and block["status"] == "remeshed" and block["reason"] is None
    assert block["files"] == ["block_1000.ply"] and block["license"] == "MIT"
    assert (block["source_repo"], block["source_commit"], block["path"]) == ("someone/parts", "abc123",
                                                                             "meshes/block.stl")
    W, G = load_mesh(out / "block_1000.ply")
    assert block["vertices_out"] == [len(W)] and block["min_angle"][0] == pytest.approx(triangle_angles(W, G).min(),
                                                                                         abs=1e-3)
    sphparam.check_mesh(W, G)
    assert broken["status"] == "failed" and "closed edge-manifold" in broken["reason"]
    assert broken["files"] == [None] and broken["vertices_out"] == [None] and broken["min_angle"] == [None]
    assert str(tmp_path) not in json.dumps(split)

    stamp = (out / "block_1000.ply").stat().st_mtime_ns
    again = prepare_cad(src, out, n_vertices=(1000,), n_val=1)
    assert (out / "block_1000.ply").stat().st_mtime_ns == stamp  # kept, not rewritten
    assert [p["status"] for p in again] == ["skipped", "failed"]
    assert again[0]["vertices_out"] == block["vertices_out"] and again[0]["min_angle"] == block["min_angle"]


def test_prepare_cad_without_manifest_takes_every_mesh_file(tmp_path):
    src = _parts_folder(tmp_path, manifest=False)
    (src / "notes.txt").write_text("not a mesh")
    parts = prepare_cad(src, tmp_path / "out", n_vertices=1000, n_val=0)
    assert [p["name"] for p in parts] == ["block.ply", "open.ply"]
    assert parts[0]["source_repo"] is None and parts[0]["license"] is None


def test_prepare_cad_checks_arguments_before_writing(tmp_path):
    src = _parts_folder(tmp_path)
    out = tmp_path / "out"
    for kwargs, message in (({"n_vertices": (500,)}, "n_vertices must be an integer in 1000..200000"),
                            ({"n_vertices": (2000, 2000)}, "distinct"),
                            ({"n_vertices": "15000"}, "sequence of integers"),
                            ({"workers": 0}, "workers must be"),
                            ({}, "n_val must be an integer in 0..1")):  # 2 parts cannot give 20 validation parts
        with pytest.raises(ValueError, match=message):
            prepare_cad(src, out, **kwargs)
    with pytest.raises(ValueError, match="no such folder"):
        prepare_cad(tmp_path / "missing", out)
    (src / "manifest.json").write_text(json.dumps({"items": [{"name": "../block.ply"}]}))
    with pytest.raises(ValueError, match="plain file name"):
        prepare_cad(src, out, n_val=0)
    assert not out.exists()
