"""Each MeshTopologyError branch of check_mesh with a hand-made bad mesh, and validate_mesh."""

import numpy as np
import pytest

from sphparam import MeshTopologyError, MeshTypeError, check_mesh, validate_mesh
from sphparam.testing import igl_icosphere, tetrahedron, torus


def _cube_tris():
    V = np.array([[x, y, z] for x in (0.0, 1.0) for y in (0.0, 1.0) for z in (0.0, 1.0)])
    F = np.array([
        [0, 1, 3], [0, 3, 2],  # x = 0
        [4, 6, 7], [4, 7, 5],  # x = 1
        [0, 4, 5], [0, 5, 1],  # y = 0
        [2, 3, 7], [2, 7, 6],  # y = 1
        [0, 2, 6], [0, 6, 4],  # z = 0
        [1, 5, 7], [1, 7, 3],  # z = 1
    ])
    return V, F


def _raises(test, V, F):
    with pytest.raises(MeshTopologyError) as info:
        check_mesh(V, F)
    assert info.value.test == test, str(info.value)
    return info.value


def test_valid_meshes_pass():
    check_mesh(*tetrahedron())
    check_mesh(*igl_icosphere(2))
    check_mesh(*_cube_tris())


def test_shape_V():
    V, F = tetrahedron()
    _raises("shape", V[:, :2], F)


def test_shape_F():
    V, F = tetrahedron()
    _raises("shape", V, np.concatenate([F, F[:, :1]], axis=1))


def test_empty():
    V, _ = tetrahedron()
    _raises("shape", V, np.zeros((0, 3), dtype=np.int64))


def test_dtype_F_float_is_type_error():
    V, F = tetrahedron()
    with pytest.raises(TypeError):
        check_mesh(V, F.astype(float))
    with pytest.raises(MeshTypeError):
        check_mesh(V, F.astype(float))


def test_dtype_V_complex():
    V, F = tetrahedron()
    err = _raises("dtype", V.astype(complex), F)
    assert isinstance(err, TypeError)


def test_nan():
    V, F = tetrahedron()
    V[2, 1] = np.nan
    assert _raises("finite", V, F).count == 1


def test_inf():
    V, F = tetrahedron()
    V[0, 0] = np.inf
    _raises("finite", V, F)


def test_index_out_of_range():
    V, F = tetrahedron()
    F[1, 2] = 4
    assert _raises("index", V, F).count == 1


def test_index_negative():
    V, F = tetrahedron()
    F[0, 0] = -1
    _raises("index", V, F)


def test_unreferenced_vertex():
    V, F = tetrahedron()
    _raises("unreferenced", np.concatenate([V, [[5.0, 5.0, 5.0]]]), F)


def test_zero_area_face():
    V, F = tetrahedron()
    V[3] = 0.5 * (V[0] + V[1])  # faces (0, 3, 1) become collinear
    _raises("degenerate", V, F)


def test_repeated_index_face():
    V, F = tetrahedron()
    F[0] = [0, 0, 2]
    _raises("degenerate", V, F)


def test_duplicate_faces():
    V, F = tetrahedron()
    assert _raises("duplicate_faces", V, np.concatenate([F, F[:1, ::-1]])).count == 2


def test_two_spheres_two_components():
    V, F = tetrahedron()
    V2 = np.concatenate([V, V + 5.0])
    F2 = np.concatenate([F, F + 4])
    assert _raises("components", V2, F2).count == 2


def test_open_cube_boundary():
    V, F = _cube_tris()
    assert _raises("boundary", V, F[2:]).count == 4


def test_nonmanifold_edge():
    # two tetrahedra glued along the edge (0, 1): that edge has four faces
    V, F = tetrahedron()
    V2 = np.concatenate([V, [[3.0, 3.0, 1.0], [3.0, 1.0, 3.0]]])
    # second tetrahedron (0, 1, 4, 5), outward winding from its own centroid
    T = np.array([[0, 1, 4], [0, 5, 1], [0, 4, 5], [1, 5, 4]])
    err = _raises("nonmanifold_edges", V2, np.concatenate([F, T]))
    assert err.count == 1


def test_bowtie_vertex():
    V, F = tetrahedron()
    V2 = np.concatenate([V, V[1:] * -1.0 + 2.0 * V[0]])  # mirror through vertex 0
    T = F.copy()
    T[T > 0] += 3
    T = T[:, ::-1]  # the mirror reverses orientation
    err = _raises("nonmanifold_vertices", V2, np.concatenate([F, T]))
    assert err.count == 1


def test_inconsistent_winding():
    V, F = igl_icosphere(1)
    F[5] = F[5, ::-1]
    assert _raises("winding", V, F).count == 3


def test_torus_genus_one():
    V, F = torus()
    err = _raises("genus", V, F)
    assert err.count == 1
    assert "genus 1" in str(err)


def test_inward_orientation_and_orient_fix():
    V, F = igl_icosphere(1)
    _raises("orientation", V, F[:, ::-1])
    V2, F2, report = validate_mesh(V, F[:, ::-1], orient=True)
    assert report["flipped"]
    check_mesh(V2, F2)
    assert np.array_equal(F2, F[:, ::-1][:, [0, 2, 1]])


def test_validate_mesh_coerces_and_cleans():
    V, F = igl_icosphere(1)
    n = len(V)
    # a duplicate of vertex 7 used by face 0, and an unreferenced vertex
    V3 = np.concatenate([V, V[7:8], [[9.0, 9.0, 9.0]]]).astype(np.float32)
    F3 = F.copy()
    f = int(np.flatnonzero((F3 == 7).any(axis=1))[0])
    F3[f][F3[f] == 7] = n
    F3 = np.asfortranarray(F3.astype(np.int32))
    V2, F2, report = validate_mesh(V3, F3)
    assert V2.dtype == np.float64 and F2.dtype == np.int64
    assert V2.flags.c_contiguous and F2.flags.c_contiguous
    assert report["merged_vertices"] == 1
    assert report["removed_unreferenced"] == 1
    assert report["removed_faces"] == 0
    assert V2.shape == (n, 3)
    assert report["vertex_map"][n] == report["vertex_map"][7] == 7
    assert report["vertex_map"][n + 1] == -1
    np.testing.assert_allclose(V2, V.astype(np.float32), rtol=0, atol=0)
    check_mesh(V2, F2)


def test_validate_mesh_raises_on_bad_topology():
    with pytest.raises(MeshTopologyError, match="genus"):
        validate_mesh(*torus())


def test_validate_mesh_returns_copies():
    V, F = tetrahedron()
    V2, F2, _ = validate_mesh(V, F)
    V2[0] = 0.0
    F2[0] = 0
    assert V[0, 0] == 1.0 and F[0, 1] == 1
