"""sphparam.mesh.check_arrays, the one check of (V, F) arrays: one pytest.raises per rule, and the coercions."""

import numpy as np
import pytest

from sphparam import MeshTopologyError, MeshTypeError, SphparamError
from sphparam.mesh import check_arrays, check_faces, check_points, check_unit_vectors
from sphparam.testing import igl_icosphere, tetrahedron


def _raises(test, V, F, error=MeshTopologyError, **names):
    with pytest.raises(error) as info:
        check_arrays(V, F, **names)
    assert info.value.test == test, str(info.value)
    assert isinstance(info.value, SphparamError) and isinstance(info.value, ValueError)
    return info.value


@pytest.mark.parametrize("bad_V", [np.zeros((4, 2)), np.zeros((4, 3, 1)), np.zeros(12), np.zeros((0, 3))])
def test_wrong_V_shape(bad_V):
    _, F = tetrahedron()
    err = _raises("shape", bad_V, F)
    assert str(err) == f"[shape] V must be (n, 3) with n > 0, got {bad_V.shape}"


@pytest.mark.parametrize("bad_F", [np.zeros((4, 4), int), np.zeros(12, int), np.zeros((0, 3), int)])
def test_wrong_F_shape(bad_F):
    V, _ = tetrahedron()
    err = _raises("shape", V, bad_F)
    assert str(err) == f"[shape] F must be (m, 3) with m > 0, got {bad_F.shape}"


@pytest.mark.parametrize("value", [np.nan, np.inf, -np.inf])
def test_non_finite_V(value):
    V, F = tetrahedron()
    V[1, 2] = value
    V[3, 0] = value
    err = _raises("finite", V, F)
    assert err.count == 2 and "V must be finite" in str(err)


@pytest.mark.parametrize("bad_V", [np.ones((4, 3), bool), np.ones((4, 3), complex), np.full((4, 3), "1")])
def test_V_of_no_real_dtype_is_a_type_error(bad_V):
    _, F = tetrahedron()
    err = _raises("dtype", bad_V, F, MeshTypeError)
    assert isinstance(err, TypeError) and "V must be a real" in str(err)


@pytest.mark.parametrize("bad_F", [
    tetrahedron()[1] + 0.5,  # fractional values
    tetrahedron()[1].astype(np.float64),  # whole values: refused all the same, F is indices
    tetrahedron()[1].astype(bool),
])
def test_F_of_no_integer_dtype_is_a_type_error(bad_F):
    V, _ = tetrahedron()
    err = _raises("dtype", V, bad_F, MeshTypeError)
    assert isinstance(err, TypeError)
    assert str(err) == f"[dtype] F must be an integer array, got dtype {bad_F.dtype}"


@pytest.mark.parametrize(("index", "lo", "hi"), [(-1, -1, 3), (4, 0, 4), (10**12, 0, 10**12)])
def test_indices_out_of_range(index, lo, hi):
    V, F = tetrahedron()  # indices 0..3: libigl would crash the process on the bad ones
    F[2, 1] = index
    err = _raises("index", V, F)
    assert err.count == 1
    assert str(err) == f"[index] F must index vertices 0..3, got indices {lo}..{hi} (1 out of range)"


def test_unsigned_indices_past_int64_are_out_of_range():
    V, F = tetrahedron()
    F = F.astype(np.uint64)
    F[0, 0] = np.iinfo(np.uint64).max  # would wrap to -1 as int64
    assert _raises("index", V, F).count == 1


def test_the_message_names_the_argument():
    V, F = tetrahedron()
    F[0, 0] = 7
    err = _raises("index", V, F, name_V="VA", name_F="FA")
    assert str(err).startswith("[index] FA must index vertices 0..3")
    assert "VB must be" in str(_raises("shape", V[:, :2], F, name_V="VB"))


def test_int32_non_contiguous_input_is_converted():
    V, F = igl_icosphere(1)
    V32 = np.asfortranarray(V.astype(np.float32))
    F32 = np.asfortranarray(F.astype(np.int32))
    Fs = np.repeat(F.astype(np.int32), 2, axis=0)[::2]  # a strided view
    assert not (V32.flags.c_contiguous or F32.flags.c_contiguous or Fs.flags.c_contiguous)
    for Fin in (F32, Fs):
        V2, F2 = check_arrays(V32, Fin)
        assert V2.dtype == np.float64 and F2.dtype == np.int64
        assert V2.flags.c_contiguous and F2.flags.c_contiguous
        np.testing.assert_array_equal(V2, V.astype(np.float32))
        np.testing.assert_array_equal(F2, F)
    V2, F2 = check_arrays(V.astype(np.int16), F.astype(np.uint8))  # integer vertex positions are real numbers
    assert V2.dtype == np.float64 and F2.dtype == np.int64


def test_lists_are_accepted():
    V, F = check_arrays([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, 2]])
    assert V.shape == (3, 3) and F.tolist() == [[0, 1, 2]]


def test_no_copy_unless_asked():
    V, F = tetrahedron()
    V2, F2 = check_arrays(V, F)
    assert V2 is V and F2 is F  # already float64 / int64 and C-contiguous
    V3, _ = check_arrays(V, F, copy=True)
    assert V3 is not V and not np.shares_memory(V3, V)
    np.testing.assert_array_equal(V3, V)


def test_check_points_row_count():
    V, _ = tetrahedron()
    with pytest.raises(MeshTopologyError, match=r"S must be \(5, 3\), got \(4, 3\)"):
        check_points(V, name="S", n=5)
    assert check_points(V, n=4) is V


def test_check_faces_without_vertices_refuses_only_negative_indices():
    _, F = tetrahedron()
    far = (F + 100).astype(np.int32)  # indices past any vertex count: accepted when none is given
    out = check_faces(far)
    np.testing.assert_array_equal(out, far)
    assert out.dtype == np.int64
    with pytest.raises(MeshTopologyError, match="faces must have non-negative vertex indices") as info:
        check_faces(F - 1, name="faces")
    assert info.value.test == "index" and info.value.count == int((F == 0).sum())


def test_check_unit_vectors():
    V, _ = igl_icosphere(1)
    np.testing.assert_array_equal(check_unit_vectors(V, n=len(V)), V)
    with pytest.raises(SphparamError, match="S must hold unit vectors"):
        check_unit_vectors(V * (1 + 1e-5))
    with pytest.raises(MeshTopologyError, match="S must be"):
        check_unit_vectors(V, n=len(V) + 1)
