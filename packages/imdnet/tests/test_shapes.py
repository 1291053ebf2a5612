"""Procedural shapes: topology, determinism, triangle quality, creases, resumable dataset writing."""

from __future__ import annotations

import json

import numpy as np
import pytest
import trimesh

import sphparam
from imdnet.shapes import (
    DEFAULT_KINDS,
    FANDISK_PLANES,
    KINDS,
    LOWPOLY_VERTEX_RANGE,
    MIN_ANGLE,
    N_VERTICES_RANGE,
    blob_shape,
    cad_shape,
    example_part,
    fandisk_like,
    feature_edges,
    isotropic_remesh,
    limbed_shape,
    ply_bytes,
    synth_dataset,
    triangle_angles,
    vertices_range,
)
from imdnet.shapes.csg import _finish
from imdnet.shapes.dataset import _generate


def _independent_topology(V, F):
    """A second, deliberately naive topology check (loops and dicts, no sphparam)."""
    directed = {}
    for f in F.tolist():
        for j in range(3):
            e = (f[j], f[(j + 1) % 3])
            assert e not in directed, "a directed edge used twice: inconsistent winding or non-manifold"
            directed[e] = True
    for a, b in directed:
        assert (b, a) in directed, "boundary edge"
    n_edges = len(directed) // 2
    assert len(V) - n_edges + len(F) == 2, "Euler characteristic is not 2"
    nbr = {v: set() for v in range(len(V))}
    for a, b in directed:
        nbr[a].add(b)
    seen, stack = {0}, [0]
    while stack:
        for w in nbr[stack.pop()]:
            if w not in seen:
                seen.add(w)
                stack.append(w)
    assert len(seen) == len(V), "more than one component"
    vol = np.einsum("ij,ij->i", V[F[:, 0]], np.cross(V[F[:, 1]], V[F[:, 2]])).sum() / 6
    assert vol > 0, "faces point inwards"
    area = 0.5 * np.linalg.norm(np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]]), axis=1)
    assert area.min() > 1e-6 * area.mean(), "near-zero-area face"


@pytest.fixture(scope="module")
def shapes():
    return {
        "cad0": cad_shape(0, n_vertices=1000),
        "cad1": cad_shape(1, n_vertices=1000),
        "blob": blob_shape(0, level=3),
        "fandisk": fandisk_like(2500),
        "example": example_part(1500),
        "limbed": limbed_shape(0, n_vertices=2500),
    }


@pytest.mark.parametrize("name", ["cad0", "cad1", "blob", "fandisk", "example", "limbed"])
def test_closed_genus0_outward(shapes, name):
    V, F = shapes[name]
    assert V.dtype == np.float64 and F.dtype == np.int64
    sphparam.check_mesh(V, F)
    _independent_topology(V, F)
    assert abs(np.linalg.norm(V.max(axis=0) - V.min(axis=0)) - 1) < 1e-9  # bbox diagonal 1


def test_triangle_quality(shapes):
    # measured at these sizes (per-face smallest angle): minimum 20.3-28.5 deg, 1st percentile 24.7-39.5 deg,
    # median 51.6-54.1 deg; blob minimum 35.4 deg
    for name in ("cad0", "cad1", "fandisk", "example", "limbed"):
        A = triangle_angles(*shapes[name]).min(axis=1)
        assert A.min() >= MIN_ANGLE, name
        assert np.percentile(A, 1) >= 22.0, name
        assert np.median(A) >= 45.0, name
    assert triangle_angles(*shapes["blob"]).min() >= 25.0


def test_density_follows_request():
    V, _ = cad_shape(2, n_vertices=600)
    W, _ = cad_shape(2, n_vertices=1800)
    assert 350 < len(V) < 900 and 1200 < len(W) < 2600


def test_deterministic_and_seed_dependent(shapes):
    V, F = cad_shape(0, n_vertices=1000)
    assert np.array_equal(V, shapes["cad0"][0]) and np.array_equal(F, shapes["cad0"][1])
    assert len(V) != len(shapes["cad1"][0]) or not np.array_equal(V, shapes["cad1"][0])
    B, G = blob_shape(0, level=3)
    assert np.array_equal(B, shapes["blob"][0]) and np.array_equal(G, shapes["blob"][1])
    assert not np.allclose(blob_shape(1, level=3)[0], B)


def test_limbed_shapes_have_thin_parts_and_are_deterministic(shapes):
    """Limbs stick out of the body: the volume is a small fraction of the convex hull's (a blob or a CAD box
    fills it: 0.87-1.0 measured), and many vertices lie on thin parts (an opposite-facing surface within a few
    edge lengths)."""
    V, F = shapes["limbed"]
    m = trimesh.Trimesh(V, F, process=False)
    assert m.volume / m.convex_hull.volume < 0.6
    for other in ("blob", "cad0"):
        o = trimesh.Trimesh(*shapes[other], process=False)
        assert o.volume / o.convex_hull.volume > 0.8
    # thin parts: vertices with an opposite-facing surface point (normals < -0.5 apart) within 6 edge lengths
    from scipy.spatial import cKDTree

    def thin_fraction(mesh):
        edge = float(np.mean(mesh.edges_unique_length))
        N = np.asarray(mesh.vertex_normals)
        near = cKDTree(mesh.vertices).query_ball_point(mesh.vertices, 6 * edge)
        return np.mean([bool(np.any(N[j] @ N[i] < -0.5)) for i, j in enumerate(near)])

    assert thin_fraction(m) > 0.15
    assert thin_fraction(trimesh.Trimesh(*shapes["blob"], process=False)) == 0.0
    W, G = limbed_shape(0, n_vertices=2500)
    assert np.array_equal(W, V) and np.array_equal(G, F)
    assert not np.array_equal(limbed_shape(1, n_vertices=2500)[0][:10], V[:10])


def test_synth_kinds_default_and_lowpoly_density(tmp_path):
    assert DEFAULT_KINDS == ("cad", "blob") and set(DEFAULT_KINDS) < set(KINDS)
    V, F = _generate("lowpoly", 4)
    lo, hi = LOWPOLY_VERTEX_RANGE
    assert 0.5 * lo < len(V) < 1.5 * hi
    sphparam.check_mesh(V, F)
    paths = synth_dataset(2, tmp_path, seed=1, generate=lambda k, s: blob_shape(s, level=1))
    assert [p.name for p in paths] == ["00000_cad.ply", "00001_blob.ply"]  # the default cycle is unchanged


def test_handles_and_fragments_are_rejected():
    import manifold3d as m3

    M = m3.Manifold
    box = M.cube([1.0, 1.0, 0.4], True)
    through = M.cylinder(1.0, 0.2, -1.0, 64, True)
    assert _finish(box - through, 0.08, None) is None  # genus 1
    assert _finish(box + M.cube([0.2, 0.2, 0.2], True).translate([2.0, 0, 0]), 0.08, None) is None  # 2 parts
    V, F = _finish(box - through.translate([0, 0, 0.5]), 0.08, None)  # blind pocket: genus 0, kept
    sphparam.check_mesh(V, F)


def test_remesh_stays_on_surface_and_keeps_cube_edges():
    box = trimesh.creation.box((1.0, 1.0, 1.0))
    W, G = isotropic_remesh(np.asarray(box.vertices), np.asarray(box.faces), 0.1)
    sphparam.check_mesh(W, G)
    assert np.allclose(np.abs(W).max(axis=1), 0.5, atol=1e-12)  # on the cube
    E = feature_edges(W, G, 30.0)
    on_edge = (np.isclose(np.abs(W[E]), 0.5, atol=1e-9).sum(axis=2) >= 2).all(axis=1)
    assert on_edge.all()  # every sharp edge lies on a cube edge ...
    assert np.isclose(np.linalg.norm(W[E[:, 0]] - W[E[:, 1]], axis=1).sum(), 12.0)  # ... and they cover all 12
    lengths = np.linalg.norm(W[G] - W[np.roll(G, 1, axis=1)], axis=2)
    assert 0.7 * 0.1 < np.median(lengths) < 1.3 * 0.1


def test_remesh_cylinder_is_close_to_input():
    import igl
    import manifold3d as m3

    mesh = m3.Manifold.cylinder(1.0, 0.4, -1.0, 128, True).to_mesh()
    V = np.ascontiguousarray(mesh.vert_properties[:, :3], dtype=np.float64)
    F = np.ascontiguousarray(mesh.tri_verts, dtype=np.int64)
    W, G = isotropic_remesh(V, F, 0.08)
    sphparam.check_mesh(W, G)
    d2, _, _ = igl.point_mesh_squared_distance(W, V, F)
    assert np.sqrt(d2.max()) < 1e-9
    rim = np.isclose(np.abs(W[:, 2]), 0.5) & np.isclose(np.hypot(W[:, 0], W[:, 1]), 0.4, atol=1e-3)
    assert rim.sum() >= 2 * int(2 * np.pi * 0.4 / (4 / 3 * 0.08))  # both rims stay sharp and sampled


def test_fandisk_creases_and_flats(shapes):
    from imdnet.shapes.isotropic import _edge_faces

    V, F = shapes["fandisk"]
    N = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    N /= np.linalg.norm(N, axis=1, keepdims=True)
    off_plane = np.degrees(np.arccos(np.clip((N @ FANDISK_PLANES.T).max(axis=1), -1, 1)))
    # measured at 2500 vertices: 78 % of faces within 0.01 deg of a plane normal (exactly flat), 15 % curved (> 2 deg)
    assert (off_plane < 0.01).mean() > 0.7
    assert (off_plane > 2.0).mean() > 0.08
    E, EF = _edge_faces(F)
    dihedral = np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", N[EF[:, 0]], N[EF[:, 1]]), -1, 1)))
    assert ((dihedral > 85) & (dihedral < 95)).sum() > 150  # measured 267: the 90 deg creases survive remeshing
    assert ((dihedral > 35) & (dihedral < 50)).sum() > 20  # the 41 deg roof crease too
    # no crease was blurred into a ramp of medium angles
    assert ((dihedral > 20) & (dihedral < 35)).sum() < 0.01 * len(E)


def test_edge_faces_lists_the_unique_edges_and_their_two_faces(shapes):
    from imdnet.shapes.isotropic import _edge_faces
    from sphparam.mesh import unique_edges

    _, F = shapes["fandisk"]
    E, EF = _edge_faces(F)
    np.testing.assert_array_equal(E, unique_edges(F))  # the same rows, in the same order
    for (a, b), (f, g) in zip(E.tolist(), EF.tolist()):
        assert f != g and {a, b} <= set(F[f].tolist()) and {a, b} <= set(F[g].tolist())


def _with_cap():
    """An icosphere with one cap: vertex c at the midpoint of edge (a, b) splits only one face of that edge, and
    the zero-area face (a, b, c) closes the hole (the configuration the remesher's last clean-up removes)."""
    import icosphere

    V, F = icosphere.icosphere(1)
    F = F.tolist()
    a, b, x = F[0]  # face (a, b, x): the edge a -> b; its neighbour across (a, b) traverses b -> a
    c = len(V)
    V = np.vstack([V, 0.5 * (V[a] + V[b])])
    F[0] = [a, c, x]
    F += [[c, b, x], [a, b, c]]
    return V, np.array(F), (a, b, c), len(F) - 1


@pytest.mark.parametrize("crease", [False, True])
def test_flatten_cap_removes_a_zero_area_face_without_changing_the_surface(crease):
    import igl

    from imdnet.shapes.isotropic import _Work

    V, F, (a, b, c), cap = _with_cap()
    with pytest.raises(sphparam.MeshTopologyError, match="degenerate"):
        sphparam.check_mesh(V, F)
    rank = np.zeros(len(V), dtype=np.int64)
    feat = {(min(a, b), max(a, b))} if crease else set()
    if crease:
        rank[[a, b]] = 1
    w = _Work(V, F, rank, feat)
    assert w.flatten_cap(cap, 1e-12)
    assert not w.flatten_cap(0, 1e-12)  # a face with area: untouched
    W, G, rank2, feat2 = w.export()
    sphparam.check_mesh(W, G)  # closed, manifold, outward, genus 0, nothing degenerate
    np.testing.assert_array_equal(W, V)
    assert igl.doublearea(W, G).sum() == pytest.approx(igl.doublearea(V, F).sum(), rel=1e-12)
    if crease:  # the crease goes on through c
        assert feat2 == {(min(a, c), max(a, c)), (min(b, c), max(b, c))} and rank2[c] == 1
    else:
        assert feat2 == set() and rank2[c] == 0


def test_synth_dataset_resumable(tmp_path):
    calls = []

    def gen(kind, s):
        calls.append((kind, s))
        return cad_shape(s, n_vertices=400) if kind == "cad" else blob_shape(s, level=2)

    paths = synth_dataset(3, tmp_path, seed=5, kinds=("cad", "blob"), generate=gen)
    assert [p.name for p in paths] == ["00000_cad.ply", "00001_blob.ply", "00002_cad.ply"]
    assert len(calls) == 3
    stamps = {p: p.stat().st_mtime_ns for p in paths}
    first = {p: p.read_bytes() for p in paths}
    assert synth_dataset(3, tmp_path, seed=5, kinds=("cad", "blob"), generate=gen) == paths
    assert len(calls) == 3 and all(p.stat().st_mtime_ns == stamps[p] for p in paths)  # nothing rewritten
    paths[1].unlink()
    synth_dataset(3, tmp_path, seed=5, kinds=("cad", "blob"), generate=gen)
    assert len(calls) == 4 and paths[1].read_bytes() == first[paths[1]]  # regenerated identically
    manifest = json.loads((tmp_path / "manifest.json").read_text())
    assert [e["file"] for e in manifest["shapes"]] == [p.name for p in paths]
    assert not list(tmp_path.glob("*.tmp"))
    m = trimesh.load(paths[0], process=False)
    V, F = gen("cad", manifest["shapes"][0]["seed"])
    assert np.array_equal(np.asarray(m.vertices), V) and np.array_equal(np.asarray(m.faces), F)


def test_synth_dataset_vertex_count_reaches_the_generators_and_is_checked(tmp_path):
    calls = []

    def gen(kind, s, n_vertices=None):
        calls.append((kind, n_vertices))
        return blob_shape(s, level=1)

    synth_dataset(2, tmp_path / "a", seed=3, kinds=("cad", "limbed"), n_vertices=800, generate=gen)
    assert calls == [("cad", 800), ("limbed", 800)]
    manifest = json.loads((tmp_path / "a" / "manifest.json").read_text())
    assert manifest["target_vertices"] == 800
    synth_dataset(2, tmp_path / "a", seed=3, kinds=("cad", "limbed"), n_vertices=800, generate=gen)
    assert len(calls) == 2  # resumed: nothing regenerated
    with pytest.raises(ValueError, match="vertex count 800, not no vertex count"):
        synth_dataset(3, tmp_path / "a", seed=3, kinds=("cad", "limbed"), generate=gen)
    synth_dataset(1, tmp_path / "b", seed=3, generate=gen)  # no vertex count: called as before, no new key
    assert calls[-1] == ("cad", None) and "target_vertices" not in json.loads((tmp_path / "b" / "manifest.json")
                                                                              .read_text())
    with pytest.raises(ValueError, match="with no vertex count, not vertex count 800"):
        synth_dataset(1, tmp_path / "b", seed=3, kinds=("cad",), n_vertices=800, generate=gen)
    for kinds, n_vertices, match in ((("cad", "blob"), 800, "'blob' cannot take"), (("cad",), 50, "'cad'"),
                                     (("lowpoly",), 2000, "'lowpoly': 300..1500"), (("cad",), 800.5, "integer"),
                                     (("cad",), True, "integer")):
        with pytest.raises(ValueError, match=match):
            synth_dataset(1, tmp_path / "c", kinds=kinds, n_vertices=n_vertices, generate=gen)
    assert not (tmp_path / "c").exists() and len(calls) == 3
    assert vertices_range("cad") == vertices_range("limbed") == N_VERTICES_RANGE
    assert vertices_range("lowpoly") == LOWPOLY_VERTEX_RANGE and vertices_range("blob") is None


def test_ply_bytes_roundtrip(tmp_path):
    V, F = blob_shape(3, level=1)
    (tmp_path / "b.ply").write_bytes(ply_bytes(V, F))
    m = trimesh.load(tmp_path / "b.ply", process=False)
    assert np.array_equal(np.asarray(m.vertices), V) and np.array_equal(np.asarray(m.faces), F)


@pytest.mark.parametrize(
    "call, match",
    [
        (lambda: cad_shape(-1), "seed"),
        (lambda: cad_shape(0, target_edge=0.05, n_vertices=1000), "at most one"),
        (lambda: cad_shape(0, target_edge=5.0), "target_edge"),
        (lambda: cad_shape(0, n_vertices=10), "n_vertices"),
        (lambda: cad_shape(0, max_tries=0), "max_tries"),
        (lambda: limbed_shape(-2), "seed"),
        (lambda: limbed_shape(0, max_tries=0), "max_tries"),
        (lambda: limbed_shape(0, n_vertices=50), "n_vertices"),
        (lambda: blob_shape(0, level=9), "level"),
        (lambda: blob_shape(0, amplitude=-1), "amplitude"),
        (lambda: blob_shape(0, degree=0), "degree"),
        (lambda: fandisk_like(10), "n_vertices"),
        (lambda: example_part(10**6), "n_vertices"),
        (lambda: isotropic_remesh(np.zeros((8, 3)), np.zeros((8, 3), int), -1.0), "target_edge"),
        (lambda: isotropic_remesh(np.zeros((8, 2)), np.zeros((8, 3), int), 0.1), "V must be"),
        (lambda: isotropic_remesh(np.zeros((8, 3)), np.full((8, 3), 9), 0.1), "F must index vertices"),
        (lambda: isotropic_remesh(np.eye(4, 3), np.array([[0, 1, 2]] * 4), 0.1), "closed edge-manifold"),
        (lambda: feature_edges(np.eye(4, 3), np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]]), 0.0),
         "feature_angle"),
        (lambda: synth_dataset(1, "/tmp/unused", kinds=("teapot",)), "kinds"),
        (lambda: synth_dataset(-1, "/tmp/unused"), "n must"),
        (lambda: ply_bytes(np.zeros((3, 3)), np.array([[0, 1, 3]])), "F must"),
        (lambda: triangle_angles(np.zeros((3, 2)), np.array([[0, 1, 2]])), "V must"),
    ],
)
def test_input_checks(call, match):
    with pytest.raises(ValueError, match=match):
        call()


def test_dtype_check():
    with pytest.raises(TypeError, match="integer"):
        isotropic_remesh(np.zeros((8, 3)), np.zeros((8, 3)), 0.1)
