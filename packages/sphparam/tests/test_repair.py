"""`sphparam.repair`: bad topology in, closed genus-0 out; the digital topology underneath checked directly."""

import itertools

import igl
import numpy as np
import pytest
import scipy.ndimage as ndi

from sphparam import MeshTopologyError, MeshTypeError, check_mesh, hausdorff, repair
from sphparam.repair import (
    _ADJ6,
    _ADJ26,
    _KIND,
    MAX_INPUT_DISTANCE,
    MAX_RESULT_DISTANCE,
    MIN_ACROSS,
    _grow_background,
    _grow_object,
    _is_simple,
    _solid_genus,
    _voxel_surface,
)
from sphparam.testing import igl_icosphere, torus

RES = 32  # voxels along the longest side: coarse, fast, and still enough for every shape below


def _closed_genus0(res):
    check_mesh(res.V, res.F)  # closed, manifold, one component, outward, Euler characteristic 2
    assert res.genus_after == 0
    assert res.V.dtype == np.float64 and res.F.dtype == np.int64
    assert res.V.flags.c_contiguous and res.F.flags.c_contiguous


def _hausdorff_voxels(res):
    return res.hausdorff["hausdorff"] * res.hausdorff["bbox_diagonal"] / res.voxel_size


def _bbox(V):
    return np.asarray(V).min(axis=0), np.asarray(V).max(axis=0)


def _open_cube():
    V = np.array([[x, y, z] for x in (0.0, 1.0) for y in (0.0, 1.0) for z in (0.0, 1.0)])
    F = np.array([[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
                  [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]])
    return V, F[:-2]  # the face z = 1 is missing


def _sphere_with_handle(n=48):
    """Marching cubes of min(sphere, torus) distances: a ball with a ring fused to its side (genus 1)."""
    g = np.linspace(-1.5, 2.9, n)
    X, Y, Z = np.meshgrid(g, g, g, indexing="ij")
    sphere = np.sqrt(X**2 + Y**2 + Z**2) - 1.0
    ring = np.sqrt((np.sqrt((X - 1.6) ** 2 + Y**2) - 0.9) ** 2 + Z**2) - 0.25  # torus in z = 0, centre x = 1.6
    S = np.minimum(sphere, ring)
    GV = np.stack([X, Y, Z], -1).transpose(2, 1, 0, 3).reshape(-1, 3)  # x fastest, as igl expects
    V, F, _ = igl.marching_cubes(np.ascontiguousarray(S.transpose(2, 1, 0).reshape(-1)),
                                 np.ascontiguousarray(GV), n, n, n, 0.0)
    return np.asarray(V, dtype=np.float64), np.asarray(F, dtype=np.int64)


# ---------------------------------------------------------------------------------------------------------
# the acceptance cases


def test_torus_becomes_genus_zero():
    V, F = torus()
    res = repair(V, F, resolution=RES, hausdorff_samples=2000)
    _closed_genus0(res)
    assert (res.genus_before, res.voxel_genus, res.components_before) == (1, 1, 1)
    assert res.problem_before.startswith("[genus]")
    assert any("genus reduced to 0" in n for n in res.notes)
    # one cut through the tube: the rest of the torus is still there, within a couple of voxels
    assert res.hausdorff["a_to_b"] * res.hausdorff["bbox_diagonal"] < 2 * res.voxel_size


def test_open_cube_is_closed_flat():
    V, F = _open_cube()
    res = repair(V, F, resolution=RES, mode="voxel", hausdorff_samples=2000)
    _closed_genus0(res)
    assert res.method == "voxel" and res.vertex_map is None
    assert res.genus_before is None and res.problem_before.startswith("[boundary]")
    # the generalised winding number is 1/2 on the hole: the lid is flat at z = 1, not caved in or bulging
    lo, hi = _bbox(res.V)
    np.testing.assert_allclose(lo, 0.0, atol=2 * res.voxel_size)
    np.testing.assert_allclose(hi, 1.0, atol=2 * res.voxel_size)
    top = res.V[:, 2] > 1.0 - 0.5 * res.voxel_size
    assert top.sum() >= 4  # a lid, not a point


def test_two_spheres_keep_the_larger():
    Va, Fa = igl_icosphere(3)
    Vb, Fb = igl_icosphere(2)
    V = np.concatenate([Va, 0.6 * Vb + [3.0, 0.0, 0.0]])
    F = np.concatenate([Fa, Fb + len(Va)])
    res = repair(V, F, resolution=48, hausdorff_samples=2000)
    _closed_genus0(res)
    assert res.components_before == 2 and res.problem_before.startswith("[components]")
    assert any("dropped 1" in n for n in res.notes)
    lo, hi = _bbox(res.V)
    np.testing.assert_allclose(lo, -1.0, atol=2 * res.voxel_size)  # the unit sphere, not the small one
    np.testing.assert_allclose(hi, 1.0, atol=2 * res.voxel_size)


def test_sphere_with_a_handle():
    V, F = _sphere_with_handle()
    res = repair(V, F, resolution=48, hausdorff_samples=2000)
    _closed_genus0(res)
    assert res.voxel_genus == 1
    assert any("genus reduced to 0" in n for n in res.notes)


def test_valid_mesh_passes_through_unchanged():
    V, F = igl_icosphere(2)
    res = repair(V, F[:, ::-1], resolution=RES)  # inward: flipped, otherwise untouched
    _closed_genus0(res)
    np.testing.assert_array_equal(res.V, V)
    np.testing.assert_array_equal(res.F, F[:, ::-1][:, [0, 2, 1]])
    assert res.problem_before is None and res.genus_before == 0 and res.hausdorff["hausdorff"] < 1e-12
    assert "faces were flipped to point outwards" in res.notes


def test_valid_mesh_forced_through_voxels_stays_close():
    V, F = igl_icosphere(3)
    res = repair(V, F, resolution=RES, force=True, hausdorff_samples=5000)
    _closed_genus0(res)
    assert res.genus_before == 0 and res.voxel_genus == 0
    assert _hausdorff_voxels(res) <= 2.0
    assert abs(len(res.F) - len(F)) <= 0.05 * len(F)  # decimated back to about the input size


def test_target_faces():
    V, F = torus()
    res = repair(V, F, resolution=RES, target_faces=800, hausdorff_samples=1000)
    _closed_genus0(res)
    assert abs(len(res.F) - 800) <= 8


def test_polygon_soup():
    V, F = torus()
    soup_V = V[F].reshape(-1, 3)  # every triangle with its own three vertices, and every one twice
    soup_F = np.arange(len(soup_V)).reshape(-1, 3)
    soup_F = np.concatenate([soup_F, soup_F])
    res = repair(soup_V, soup_F, resolution=RES, hausdorff_samples=1000)
    _closed_genus0(res)
    ref = repair(V, F, resolution=RES, hausdorff_samples=1000)
    assert res.genus_before is None and res.problem_before.startswith("[duplicate_faces]")
    # the winding number is 2 inside instead of 1, so the surface moves a little, within a voxel or two
    np.testing.assert_allclose(_bbox(res.V), _bbox(ref.V), atol=2 * res.voxel_size)


def test_unwelded_closed_sphere_is_just_welded():
    V, F = igl_icosphere(2)
    res = repair(V[F].reshape(-1, 3), np.arange(3 * len(F)).reshape(-1, 3), resolution=RES)
    _closed_genus0(res)
    assert len(res.V) == len(V) and res.hausdorff["hausdorff"] < 1e-12


def test_deterministic():
    V, F = _sphere_with_handle(40)
    a = repair(V, F, resolution=RES, hausdorff_samples=500)
    b = repair(V.copy(), F.copy(), resolution=RES, hausdorff_samples=500)
    np.testing.assert_array_equal(a.V, b.V)
    np.testing.assert_array_equal(a.F, b.F)
    assert a.notes == b.notes


def test_scale_invariant():
    V, F = torus()
    a = repair(V, F, resolution=RES, hausdorff_samples=500)
    b = repair(V * 1e-20 + 5e-20, F, resolution=RES, hausdorff_samples=500)
    np.testing.assert_allclose(b.V, a.V * 1e-20 + 5e-20, rtol=0, atol=1e-26)
    np.testing.assert_array_equal(a.F, b.F)


# ---------------------------------------------------------------------------------------------------------
# thin shapes (issue 21, 4): the voxel follows the thinnest extent, the distance is checked and reported as it is


def _thin_repair(scale):
    V, F = igl_icosphere(2)
    V = V * np.asarray(scale)
    return V, F, repair(V, F, resolution=RES, force=True, hausdorff_samples=2000)


@pytest.fixture(scope="module")
def needle():
    return _thin_repair((100.0, 1.0, 1.0))


@pytest.mark.parametrize("scale", [(100.0, 1.0, 1.0), (1.0, 1.0, 0.05)])  # a needle and a thin disc
def test_a_thin_shape_gets_a_voxel_thinner_than_itself(scale, needle):
    """At resolution 32 the 100:1:1 needle (width 2) got voxels of 6.25 and came back about 4 times too thick; now
    at least MIN_ACROSS voxels span its width, and every extent comes back within a voxel or so."""
    V, F, res = needle if scale[0] == 100.0 else _thin_repair(scale)
    _closed_genus0(res)
    thin = 2 * min(scale)
    assert res.voxel_size <= thin / MIN_ACROSS * (1 + 1e-9) and any("finer than resolution" in n for n in res.notes)
    np.testing.assert_allclose(np.ptp(res.V, axis=0), np.ptp(V, axis=0), rtol=0.03, atol=1.5 * res.voxel_size)
    d = res.distance
    assert d["kept_all"] and d["input_to_result"] < MAX_INPUT_DISTANCE and d["result_to_input"] < MAX_RESULT_DISTANCE
    assert d["extents"][-1] == pytest.approx(thin, rel=0.02)


def test_the_reported_hausdorff_is_the_two_sided_distance_in_the_inputs_units(needle):
    V, F, res = needle
    again = hausdorff(V, F, res.V, res.F, n_samples=2000, seed=0)
    assert res.hausdorff == again and again["hausdorff"] == max(again["a_to_b"], again["b_to_a"])
    assert res.distance["hausdorff"] == pytest.approx(again["hausdorff"] * again["bbox_diagonal"])
    text = next(n for n in res.notes if n.startswith("Hausdorff distance to the input: "))
    assert text.startswith(f"Hausdorff distance to the input: {res.distance['hausdorff']:.3g} (")


def test_a_result_too_far_from_the_input_is_refused(monkeypatch):
    """The voxel of before the fix (resolution 32 along the longest side, wider than the needle): refused."""
    import importlib

    monkeypatch.setattr(importlib.import_module("sphparam.repair"), "MIN_ACROSS", 1e-9)
    V, F = igl_icosphere(2)
    with pytest.raises(MeshTopologyError, match=r"the repaired mesh is too far from the input: a point of the "
                                                r"(input|result) is \S+ of the input's extent from the") as info:
        repair(V * [100.0, 1.0, 1.0], F, resolution=RES, force=True, hausdorff_samples=2000)
    assert info.value.test == "repair" and "with voxels of 6.25 for a thinnest extent of 2" in str(info.value)


def test_dropped_components_and_filled_cavities_are_not_the_results_to_approach():
    """The distance checked leaves out what the repair removes on purpose; the one reported keeps it."""
    Va, Fa = igl_icosphere(3)
    Vb, Fb = igl_icosphere(2)
    hollow = repair(np.concatenate([Va, 0.5 * Vb]), np.concatenate([Fa, Fb[:, ::-1] + len(Va)]), resolution=RES,
                    hausdorff_samples=2000)  # a ball with a spherical cavity: filled
    far = repair(np.concatenate([Va, 0.6 * Vb + [3.0, 0.0, 0.0]]), np.concatenate([Fa, Fb + len(Va)]),
                 resolution=RES, hausdorff_samples=2000)  # two balls: the smaller one dropped
    for res, gone in ((hollow, 0.45), (far, 2.0)):
        _closed_genus0(res)
        assert not res.distance["kept_all"] and res.distance["input_to_result"] < 0.1, res.distance
        assert res.distance["hausdorff"] > gone  # the cavity wall / the dropped ball: reported as they are
    assert any("cavities" in n for n in hollow.notes) and any("dropped 1" in n for n in far.notes)


# ---------------------------------------------------------------------------------------------------------
# bad input: a ValueError naming the problem, never a crash in libigl


def _bad(test, V, F, cls=MeshTopologyError):
    with pytest.raises(cls) as info:
        repair(V, F, resolution=RES)
    assert isinstance(info.value, ValueError)
    if test is not None:
        assert info.value.test == test, str(info.value)
    return str(info.value)


def test_nan_vertex():
    V, F = igl_icosphere(1)
    V[3, 1] = np.nan
    assert "NaN" in _bad("finite", V, F)


def test_index_out_of_range_and_negative():
    V, F = igl_icosphere(1)
    F1 = F.copy()
    F1[2, 1] = len(V) + 5
    assert "indices" in _bad("index", V, F1)
    F1[2, 1] = -1
    _bad("index", V, F1)


def test_empty_and_wrong_shapes():
    _bad("shape", np.zeros((0, 3)), np.zeros((0, 3), dtype=np.int64))
    V, F = igl_icosphere(1)
    _bad("shape", V, F[:, :2])
    _bad("shape", V[:, :2], F)


def test_float_faces_are_a_type_error():
    V, F = igl_icosphere(1)
    _bad("dtype", V, F.astype(float), MeshTypeError)


def test_nothing_enclosed():
    V = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    assert "encloses no volume" in _bad("repair", V, np.array([[0, 1, 2]]))
    assert "coincide" in _bad("repair", np.zeros((3, 3)), np.array([[0, 1, 2]]))


@pytest.mark.parametrize("bad", [8, 1000, 64.0, True])
def test_resolution_range(bad):
    V, F = torus()
    with pytest.raises(ValueError, match="resolution"):
        repair(V, F, resolution=bad)


def test_target_faces_range():
    V, F = torus()
    with pytest.raises(ValueError, match="target_faces"):
        repair(V, F, target_faces=2)


# ---------------------------------------------------------------------------------------------------------
# the digital topology: simple points, growth, surface


def _link_simple(cfg):
    """Slow, independent criterion: x is (6, 26)-simple iff its link in the cubical complex is contractible.

    The link lives on the octahedron of x's six face directions: a vertex per face neighbour in the object,
    an edge per full 2x2 square (two face neighbours and the edge neighbour between them), a triangle per
    full 2x2x2 block. A subcomplex of the sphere is contractible iff it is non-empty, connected and has
    Euler characteristic 1.
    """
    X = cfg.reshape(3, 3, 3)

    def at(*dirs):
        d = [1, 1, 1]
        for axis, sign in dirs:
            d[axis] += sign
        return bool(X[tuple(d)])

    verts = [f for f in itertools.product(range(3), (-1, 1)) if at(f)]
    edges = [(f, g) for f, g in itertools.combinations(verts, 2) if f[0] != g[0] and at(f, g)]
    tris = [t for t in itertools.combinations(verts, 3) if len({f[0] for f in t}) == 3
            and all(at(f, g) for f, g in itertools.combinations(t, 2)) and at(*t)]
    if not verts:
        return False
    root = {v: v for v in verts}

    def find(v):
        while root[v] != v:
            v = root[v]
        return v

    for f, g in edges:
        root[find(f)] = find(g)
    return len({find(v) for v in verts}) == 1 and len(verts) - len(edges) + len(tris) == 1


def test_simple_point_test_matches_the_link_criterion():
    rng = np.random.default_rng(0)
    member, stack, label = np.zeros(27, np.uint8), np.zeros(32, np.int64), np.zeros(27, np.int64)
    agree = simple = 0
    for _ in range(4000):
        cfg = (rng.random(27) < rng.uniform(0.1, 0.95)).astype(np.uint8)
        cfg[13] = 0
        fast = bool(_is_simple(cfg, _KIND, _ADJ6, _ADJ26, member, stack, label))
        agree += fast == _link_simple(cfg)
        simple += fast
    assert agree == 4000 and 500 < simple < 3500  # both outcomes well represented


def _random_blobs(rng, n):
    R = ndi.gaussian_filter(rng.random((n, n, n)), rng.uniform(0.0, 1.2))
    M = R > np.quantile(R, rng.uniform(0.3, 0.7))
    M[[0, 1, -2, -1], :, :] = M[:, [0, 1, -2, -1], :] = M[:, :, [0, 1, -2, -1]] = False
    M = ndi.binary_fill_holes(M, structure=np.ones((3, 3, 3)))
    lab, k = ndi.label(M)
    return lab == (np.argmax(np.bincount(lab.reshape(-1))[1:]) + 1) if k else None


def test_growth_always_gives_a_sphere_on_random_blobs():
    """Noise blobs are full of handles, edge and corner contacts; both growths must end in a sphere."""
    rng = np.random.default_rng(1)
    tested = 0
    for _ in range(40):
        M = _random_blobs(rng, int(rng.integers(8, 16)))
        if M is None:
            continue
        X, Y = _grow_object(M), _grow_background(M)
        assert not (X & ~M).any() and not (M & ~Y).any()  # cutting only removes, plugging only adds
        for S in (X, Y):
            V, F, _ = _voxel_surface(S, np.zeros(3), 1.0)
            check_mesh(V, F)
        tested += 1
    assert tested > 30


def test_solid_genus():
    g = np.zeros((12, 12, 12), bool)
    g[3:9, 3:9, 4:7] = True
    assert _solid_genus(g) == 0
    g[5:7, 5:7, 4:7] = False  # a square hole through the slab
    assert _solid_genus(g) == 1
    g[5:7, 3:5, 4:7] = False  # the ring cut open
    assert _solid_genus(g) == 0
