"""Mesh files: round trips, clear errors for bad files, atomic writes."""

import os

import numpy as np
import pytest

import icosphere
from sphparam.io import (
    MESH_SUFFIXES,
    MeshIOError,
    atomic_write_bytes,
    load_mesh,
    remove_temporary_files,
    save_mesh,
)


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
     b"property float z\nend_header\n\x00\x00", ".ply", "truncated PLY file: the header says 100 vertices"),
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


def test_atomic_write_errors_name_the_target_not_the_temporary_file(tmp_path, monkeypatch):
    p = tmp_path / "out.bin"

    def full(fd):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "fsync", full)
    with pytest.raises(OSError, match="No space left on device") as e:
        atomic_write_bytes(p, b"new content")
    assert e.value.filename == str(p) and ".tmp" not in str(e.value)
    assert list(tmp_path.iterdir()) == []


def test_remove_temporary_files_removes_the_writes_in_progress(tmp_path, monkeypatch):
    """What a signal handler that ends a process at once calls: the hidden file of the write it interrupts goes."""
    seen = []

    def interrupted(fd):
        seen.append(sorted(q.name for q in tmp_path.iterdir()))
        assert remove_temporary_files() == 1
        raise KeyboardInterrupt

    monkeypatch.setattr(os, "fsync", interrupted)
    with pytest.raises(KeyboardInterrupt):
        atomic_write_bytes(tmp_path / "out.bin", b"new content")
    assert len(seen[0]) == 1 and seen[0][0].startswith(".out.bin.") and seen[0][0].endswith(".tmp")
    assert list(tmp_path.iterdir()) == [] and remove_temporary_files() == 0


def test_save_refuses_unknown_extension(tmp_path):
    V, F = icosphere.icosphere(1)
    with pytest.raises(MeshIOError, match="unsupported extension"):
        save_mesh(tmp_path / "m.xyz", V, F)


@pytest.mark.parametrize("text, match", [
    (b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 0 1 2\n", "line 4: face index 0 is invalid: OBJ indices start at 1"),
    (b"v 0 0 0\nv 1 0 0\nv 0 1 0\n\nf 1 2 3\nf 1 2 4\n", r"line 6: face index 4 is out of range: the file has 3 "
                                                         r"vertices \(1\.\.3\)"),
    (b"v 0 0 0\nf -1 -2 -3\nv 1 0 0\nv 0 1 0\n", "line 2: face index -2 reaches back before the first vertex"),
    (b"v 0 0\nf 1 2 3\n", "line 1: a vertex needs 3 coordinates, got 2"),
    (b"v 0 0 0\nv 0 x 0\nf 1 2 1\n", "line 2: cannot read the vertex '0 x 0'"),
    (b"v 0 0 0\nf 1 2\n", "line 2: a face needs at least 3 vertices, got 2"),
    (b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 a\n", "line 4: cannot read the face '1 2 a'"),
    ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n".encode("utf-16"), "UTF-16"),
])
def test_obj_errors_name_the_line_and_the_files_own_index(tmp_path, text, match):
    p = tmp_path / "bad.obj"
    p.write_bytes(text)
    with pytest.raises(MeshIOError, match=match) as err:
        load_mesh(p)
    assert "\n" not in str(err.value) and str(p) in str(err.value)


def test_obj_reader_keeps_every_vertex_and_reads_every_dialect(tmp_path):
    plain = b"v 0 0 0\nv 9 9 9\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 3 4 5\n"
    V0, F0 = load_mesh(_write(tmp_path / "plain.obj", plain))
    assert len(V0) == 5 and F0.tolist() == [[0, 2, 3], [0, 3, 4]]  # the unused vertex 2 stays, in place
    dialects = [
        b"\xef\xbb\xbf" + plain.replace(b"\n", b"\r\n"),
        plain.replace(b"\n", b"\r"),
        b"# header\n" + plain.replace(b" ", b"\t").replace(b"\n", b"   # note\n"),
        plain.replace(b"v 9 9 9", b"v 9 9 9 0.5 0.5 0.5")
             .replace(b"f 1 3 4 5", b"vn 0 0 1\nvt 0 0\nf 1/1/1 3//1 4/2 5"),
        b"v 0 0 0\nv 9 9 9\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf -5 -3 \\\n -2 -1\n",
    ]
    for k, text in enumerate(dialects):
        V, F = load_mesh(_write(tmp_path / f"d{k}.obj", text))
        np.testing.assert_array_equal(V, V0, err_msg=str(k))
        np.testing.assert_array_equal(F, F0, err_msg=str(k))


def _write(path, data: bytes):
    path.write_bytes(data)
    return path


def test_truncated_ascii_ply_says_what_the_header_promised(tmp_path):
    V, F = icosphere.icosphere(1)
    head = (f"ply\nformat ascii 1.0\nelement vertex {len(V)}\nproperty double x\nproperty double y\n"
            f"property double z\nelement face {len(F)}\nproperty list uchar int vertex_indices\nend_header\n")
    rows = [" ".join(map(repr, v)) for v in V.tolist()] + ["3 %d %d %d" % tuple(f) for f in F.tolist()]
    assert len(load_mesh(_write(tmp_path / "whole.ply", (head + "\n".join(rows) + "\n").encode()))[1]) == len(F)
    with pytest.raises(MeshIOError, match=f"truncated PLY file: the header says {len(F)} faces, the file has 70"):
        load_mesh(_write(tmp_path / "cut.ply", (head + "\n".join(rows[:len(V) + 70])).encode()))
    with pytest.raises(MeshIOError, match=f"the header says {len(V)} vertices, the file has 20"):
        load_mesh(_write(tmp_path / "cut2.ply", (head + "\n".join(rows[:20])).encode()))


@pytest.mark.parametrize("scale, match", [(1e200, "coordinates too large"), (-1e60, "coordinates too large"),
                                          (1e-200, "coordinates too small")])
def test_coordinates_beyond_what_float64_geometry_survives_are_refused(tmp_path, scale, match):
    V, F = icosphere.icosphere(1)
    p = tmp_path / "m.ply"
    save_mesh(p, V * scale, F)
    with pytest.raises(MeshIOError, match=match):
        load_mesh(p)
    if abs(scale) > 1:
        assert len(load_mesh(p, max_coordinate=np.inf)[0]) == len(V)  # the limit is a parameter


@pytest.mark.parametrize("suffix", [".ply", ".obj", ".off"])
def test_writers_keep_every_vertex_and_every_bit(tmp_path, suffix):
    V = np.array([[1e-30, 1 / 3, 0], [0, 1e30, 2 / 7], [0, 0, np.pi], [7, 7, 7]])  # vertex 3 is unreferenced
    F = np.array([[0, 1, 2]])
    save_mesh(tmp_path / f"m{suffix}", V, F)
    V2, F2 = load_mesh(tmp_path / f"m{suffix}")
    assert np.array_equal(V2, V) and np.array_equal(F2, F)


def test_stl_refuses_coordinates_float32_cannot_hold(tmp_path):
    V, F = icosphere.icosphere(1)
    with pytest.raises(MeshIOError, match="STL stores float32"):
        save_mesh(tmp_path / "m.stl", V * 1e40, F)
    assert not list(tmp_path.iterdir())
