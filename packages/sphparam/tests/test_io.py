"""Mesh files: round trips, clear errors for bad files, atomic writes."""

import os

import numpy as np
import pytest

import icosphere
from sphparam.io import MESH_SUFFIXES, MeshIOError, atomic_write_bytes, load_mesh, save_mesh


@pytest.mark.parametrize("suffix", MESH_SUFFIXES)
def test_round_trip(tmp_path, suffix):
    V, F = icosphere.icosphere(2)
    p = tmp_path / f"m{suffix}"
    save_mesh(p, V, F)
    V2, F2 = load_mesh(p)
    assert V2.dtype == np.float64 and F2.dtype == np.int64 and V2.flags.c_contiguous
    assert len(F2) == len(F)
    if suffix == ".stl":  # STL stores triangle soups: same corner positions, face by face
        np.testing.assert_allclose(V2[F2], V[F], atol=1e-6)
    else:
        np.testing.assert_array_equal(F2, F)
        np.testing.assert_allclose(V2, V, atol=1e-6)  # PLY/STL store float32
    assert [q.name for q in tmp_path.iterdir()] == [p.name]  # no temp file left behind


@pytest.mark.parametrize("content, suffix, match", [
    (b"", ".obj", "empty file"),
    (b"\x00\x01garbage that is no mesh", ".obj", "no triangles"),
    (b"\x00\x01garbage that is no mesh", ".ply", "cannot parse PLY"),
    (b"\x00\x01garbage that is no mesh", ".stl", "no triangles|cannot parse"),
    (b"ply\nformat binary_little_endian 1.0\nelement vertex 100\nproperty float x\nproperty float y\n"
     b"property float z\nend_header\n\x00\x00", ".ply", "cannot parse|no triangles"),
    (b"v 0 0 0\nv 1 0 0\nv 0 1 0\n", ".obj", "no triangles"),
    (b"v 0 0 0\nf 1 1 1\n", ".xyz", "unsupported extension"),
])
def test_bad_files_give_one_clear_error(tmp_path, content, suffix, match):
    p = tmp_path / f"bad{suffix}"
    p.write_bytes(content)
    with pytest.raises(MeshIOError, match=match) as err:
        load_mesh(p)
    assert "\n" not in str(err.value) and str(p) in str(err.value)


def test_paths_that_are_not_files(tmp_path):
    with pytest.raises(MeshIOError, match="no such file"):
        load_mesh(tmp_path / "missing.obj")
    with pytest.raises(MeshIOError, match="is a directory"):
        load_mesh(tmp_path)


@pytest.mark.skipif(os.geteuid() == 0, reason="root reads every file")
def test_unreadable_file(tmp_path):
    p = tmp_path / "locked.obj"
    p.write_text("v 0 0 0\n")
    p.chmod(0)
    with pytest.raises(MeshIOError, match="permission denied"):
        load_mesh(p)


def test_face_limit(tmp_path):
    V, F = icosphere.icosphere(2)
    p = tmp_path / "m.ply"
    save_mesh(p, V, F)
    with pytest.raises(MeshIOError, match="above the limit"):
        load_mesh(p, max_faces=100)


def test_nan_vertices_are_kept_for_validation(tmp_path):
    p = tmp_path / "nan.obj"
    p.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nv nan 0 0\nf 1 2 3\nf 1 2 4\n")
    V, F = load_mesh(p)
    assert np.isnan(V).any()  # trimesh's processing would silently drop it


def test_atomic_write_keeps_the_old_file_on_failure(tmp_path, monkeypatch):
    p = tmp_path / "out.bin"
    p.write_bytes(b"old")

    def boom(*a, **k):
        raise OSError("disk full")

    monkeypatch.setattr(os, "replace", boom)
    with pytest.raises(OSError, match="disk full"):
        atomic_write_bytes(p, b"new content")
    assert p.read_bytes() == b"old"
    assert sorted(q.name for q in tmp_path.iterdir()) == ["out.bin"]


def test_save_refuses_unknown_extension(tmp_path):
    V, F = icosphere.icosphere(1)
    with pytest.raises(MeshIOError, match="unsupported extension"):
        save_mesh(tmp_path / "m.xyz", V, F)
