"""`sphparam.holes.fill_holes` and the holes path of `sphparam.repair`: the input's vertices kept, genus 0 out."""

import numpy as np
import pytest

from sphparam import MeshTopologyError, check_mesh, repair
from sphparam.holes import MAX_FILL_AREA, _boundary_loops, fill_holes
from sphparam.testing import faces_apart, igl_icosphere, torus


def _cap(V, F, degrees, axis=(0.0, 0.0, 1.0)):
    """F without the faces whose centroid lies within ``degrees`` of ``axis``, and the mask of those removed."""
    c = V[F].mean(axis=1)
    c /= np.linalg.norm(c, axis=1, keepdims=True)
    gone = c @ np.asarray(axis) > np.cos(np.radians(degrees))
    return F[~gone], gone


def _euler(V, F):
    E = np.unique(np.sort(np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]]), axis=1), axis=0)
    return len(np.unique(F)) - len(E) + len(F)


def test_three_faces_removed_is_three_holes_filled_keeping_every_vertex_bit_exact():
    V, F = igl_icosphere(3)
    gone = faces_apart(F, 3)
    Fo = np.delete(F, gone, axis=0)
    res = repair(V, Fo)
    check_mesh(res.V, res.F)
    assert res.method == "holes" and res.holes == [3, 3, 3] and res.genus_after == 0
    assert res.V.shape == V.shape and np.array_equal(res.V, V)  # same positions, same order, not a bit moved
    assert np.array_equal(res.F[: len(Fo)], Fo)  # the input's faces first, untouched
    np.testing.assert_array_equal(res.vertex_map, np.arange(len(V)))
    assert _euler(res.V, res.F) == 2
    assert res.problem_before.startswith("[boundary]") and res.genus_before is None
    # the patches are the missing triangles: no point of theirs is farther than an inradius from the rims
    T = V[F[gone]]
    a, b, c = (np.linalg.norm(T[:, i] - T[:, (i + 1) % 3], axis=1) for i in range(3))
    area = 0.5 * np.linalg.norm(np.cross(T[:, 1] - T[:, 0], T[:, 2] - T[:, 0]), axis=1)
    inradius = 2 * area / (a + b + c)
    assert 0.8 * inradius.max() < res.distance["hausdorff"] <= inradius.max() * (1 + 1e-9)
    assert res.hausdorff["a_to_b"] < 1e-12  # the input lies on the result
    assert any(n.startswith("filled 3 holes (3, 3, 3 boundary edges") for n in res.notes)


def test_a_non_planar_hole_gets_a_patch_that_continues_the_sphere():
    """A 25-degree cap removed (about 50 boundary edges on a loop that is not planar in the mesh's own
    coordinates): the new vertices are appended, and the faired patch bulges like the sphere (the flat lid
    over the cap would be 1 - cos 25° = 0.094 inside it)."""
    V, F = igl_icosphere(4)
    Fo, _ = _cap(V, F, 25.0, axis=np.array([1.0, 2.0, 3.0]) / np.sqrt(14.0))
    W, G, report = fill_holes(V, Fo)
    check_mesh(W, G)
    used = np.unique(Fo)
    np.testing.assert_array_equal(W[: len(used)], V[used])  # the interior of the cap was unreferenced: dropped
    assert report["removed_unreferenced"] == len(V) - len(used) and report["merged_vertices"] == 0
    new = W[len(used):]
    assert len(new) == report["new_vertices"] > 20  # rings, not one fan over 50 edges
    assert np.abs(np.linalg.norm(new, axis=1) - 1.0).max() < 0.03
    assert 0.03 < report["fill_area"] < MAX_FILL_AREA


def test_the_patch_is_the_same_for_the_mesh_rotated_and_scaled():
    V, F = igl_icosphere(3)
    Fo, _ = _cap(V, F, 20.0)
    R = np.linalg.qr(np.random.default_rng(1).normal(size=(3, 3)))[0]
    W, G, _ = fill_holes(V, Fo)
    W2, G2, _ = fill_holes(1e-6 * V @ R.T + 3e-6, Fo)
    np.testing.assert_array_equal(G, G2)
    np.testing.assert_allclose(W2, 1e-6 * W @ R.T + 3e-6, atol=1e-17)


def test_an_inward_open_mesh_is_filled_and_flipped():
    V, F = igl_icosphere(2)
    Fo = np.delete(F, faces_apart(F, 2), axis=0)[:, ::-1]
    W, G, report = fill_holes(V, Fo)
    check_mesh(W, G)
    assert report["flipped"] and np.array_equal(W, V)


def test_coincident_vertices_are_merged_into_the_first():
    V, F = igl_icosphere(2)
    Fo = np.delete(F, faces_apart(F, 1), axis=0)
    V2 = np.concatenate([V, V[:5]])  # five copies at the end, used by some faces instead of the originals
    F2 = Fo.copy()
    F2[:10][F2[:10] < 5] += len(V)
    W, G, report = fill_holes(V2, F2)
    check_mesh(W, G)
    assert report["merged_vertices"] == 5 and np.array_equal(W, V)
    np.testing.assert_array_equal(report["vertex_map"], np.r_[np.arange(len(V)), np.arange(5)])


def test_a_huge_hole_is_refused_by_mode_holes_and_falls_back_to_voxels_in_auto():
    V, F = igl_icosphere(3)
    Fo, _ = _cap(V, F, 80.0)  # nearly a hemisphere missing
    with pytest.raises(MeshTopologyError, match=r"^\[holes\] hole with \d+ boundary edges is too large for "
                                                r"mode='holes' \(its fill would be \d+(\.\d+)?% of the surface "
                                                r"area, at most 5%\); use mode='voxel'$") as info:
        repair(V, Fo, mode="holes")
    assert info.value.test == "holes" and info.value.count == len(_boundary_loops(Fo, len(V))[0])
    res = repair(V, Fo, mode="auto", resolution=32, hausdorff_samples=2000)
    check_mesh(res.V, res.F)
    assert res.method == "voxel" and res.vertex_map is None
    assert any(n.startswith("rebuilt through voxels: the holes path does not apply (hole with ") for n in res.notes)


def test_the_limit_is_a_parameter():
    V, F = igl_icosphere(3)
    Fo, _ = _cap(V, F, 80.0)
    assert repair(V, Fo, mode="holes", max_fill_area=1.0).method == "holes"
    with pytest.raises(ValueError, match="max_fill_area"):
        fill_holes(V, Fo, max_fill_area=0.0)


@pytest.mark.parametrize("what", ["torus", "two components", "closed genus 1 with a hole"])
def test_what_hole_filling_cannot_fix(what):
    if what == "torus":
        V, F = torus()
        match = r"only fills holes, and the input has another problem: \[genus\]"
    elif what == "two components":
        Va, Fa = igl_icosphere(2)
        V = np.concatenate([Va, Va + 3.0])
        F = np.concatenate([np.delete(Fa, [0], axis=0), Fa + len(Va)])
        match = r"another problem: \[components\] mesh has 2 connected components"
    else:
        V, F = torus()
        F = F[1:]
        match = r"the filled mesh is not a closed genus-0 mesh: \[genus\]"
    with pytest.raises(MeshTopologyError, match=match) as info:
        repair(V, F, mode="holes")
    assert info.value.test == "holes" and "\n" not in str(info.value)
    res = repair(V, F, resolution=32, hausdorff_samples=1000)  # auto: the voxel path
    check_mesh(res.V, res.F)
    assert res.method == "voxel"


def test_non_manifold_boundaries_are_refused():
    V, F = igl_icosphere(2)
    # two holes touching at one vertex: two faces of one vertex's fan, not next to each other
    v = 0
    fan = np.flatnonzero((F == v).any(axis=1))
    a = fan[0]
    b = next(f for f in fan[1:] if len(set(F[a]) & set(F[f])) == 1)
    with pytest.raises(MeshTopologyError, match="on the boundary more than once"):
        fill_holes(V, np.delete(F, [a, b], axis=0))
    Fd = np.concatenate([np.delete(F, [0], axis=0), F[1:2]])  # a face twice
    with pytest.raises(MeshTopologyError, match="directed edges are used twice"):
        fill_holes(V, Fd)
    with pytest.raises(MeshTopologyError, match="no hole"):
        fill_holes(V, F)


def test_mode_and_force_are_checked():
    V, F = igl_icosphere(1)
    with pytest.raises(ValueError, match="mode must be one of auto, holes, voxel"):
        repair(V, F, mode="fill")
    with pytest.raises(ValueError, match="force"):
        repair(V, F, mode="holes", force=True)


def test_a_valid_mesh_is_the_clean_path_in_every_mode():
    V, F = igl_icosphere(2)
    for mode in ("auto", "holes", "voxel"):
        res = repair(V, F, mode=mode)
        assert res.method == "clean" and np.array_equal(res.V, V)
        np.testing.assert_array_equal(res.vertex_map, np.arange(len(V)))


def test_a_hole_around_a_cube_corner_is_closed_inside_the_cube():
    """A loop over three faces of a cube (far from planar): the patch stays about within the cube, at its corner."""
    from sphparam.testing import sharp_cube

    V, F = sharp_cube(4)
    corner = np.ones(3)
    Fo = F[np.linalg.norm(V[F].mean(axis=1) - corner, axis=1) > 0.35]
    W, G, report = fill_holes(V, Fo)
    check_mesh(W, G)
    (k,) = report["holes"]
    rim = W[np.unique(_boundary_loops(Fo, len(V))[0])]
    assert np.ptp(rim @ (corner / np.sqrt(3)), axis=0) > 0.05  # the rim is not in one plane normal to the diagonal
    new = W[len(W) - report["new_vertices"]:]
    # a smooth patch rounds the corner off: it may pass the faces' planes by a little (1 % of the side), no more
    assert len(new) > 0 and new.max() <= 1.02 and new.min() > 0.5
    assert np.linalg.norm(new - corner, axis=1).max() < 0.45
