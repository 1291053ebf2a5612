"""distortion on known maps, align's pose invariance."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from sphparam import align, distortion, parametrize
from sphparam.testing import igl_icosphere, star


def test_distortion_of_identity_on_fine_sphere():
    V, F = igl_icosphere(4)
    d = distortion(V, F, V)
    assert d["flips"] == 0
    assert d["degree_error"] < 1e-12
    assert 1.0 <= d["energy"] < 1.001
    assert np.abs(d["log_area_ratio"]).max() < 0.05
    assert d["angle_distortion"][2] < 0.5  # degrees


def test_distortion_energy_is_one_for_similar_triangles_and_scale_free():
    V, F = igl_icosphere(2)
    d1 = distortion(V, F, V)
    d2 = distortion(7.0 * V + 3.0, F, V)
    assert d1["energy"] == pytest.approx(d2["energy"], rel=1e-12)


def test_distortion_counts_flips():
    V, F = igl_icosphere(2)
    S = V.copy()
    S[0] = -S[0]
    d = distortion(V, F, S)
    assert d["flips"] == 5  # the five faces around an icosahedron vertex
    assert d["degree_error"] > 0.1


def test_distortion_rejects_bad_shape():
    V, F = igl_icosphere(1)
    with pytest.raises(ValueError, match="S must be"):
        distortion(V, F, V[:-1])


@pytest.fixture(scope="module")
def star_map():
    V, F = star(level=3)
    # break the star's symmetries (ties of principal variances and third moments)
    V = V * np.array([1.3, 1.0, 0.8]) + 0.15 * V[:, [1, 2, 0]] ** 2
    return V, F, parametrize(V, F)


def test_align_is_a_rotation(star_map):
    V, F, S = star_map
    A, Q = align(V, F, S, return_rotation=True)
    np.testing.assert_allclose(Q @ Q.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(Q) == pytest.approx(1.0)
    np.testing.assert_allclose(A, S @ Q.T, atol=1e-14)


def test_align_is_pose_invariant(star_map):
    V, F, S = star_map
    ref = align(V, F, S)
    for seed in range(3):
        R = Rotation.random(random_state=seed).as_matrix()
        moved = V @ R.T + np.array([1.0, -2.0, 0.5])
        np.testing.assert_allclose(align(moved, F, S), ref, atol=1e-9)
        # the same S in any rotation is also mapped to the same place
        np.testing.assert_allclose(align(moved, F, S @ R), ref, atol=1e-9)


def test_align_points_sphere_directions_along_the_surface(star_map):
    V, F, S = star_map
    from sphparam.align import _principal_frame

    A = align(V, F, S)
    # in the canonical frame, the sphere point of the farthest arm tip points along that tip's
    # direction expressed in the surface's principal frame
    X = V - V.mean(axis=0)
    tip = int(np.argmax(np.linalg.norm(X, axis=1)))
    c = _principal_frame(V, F).T @ X[tip]
    assert float(A[tip] @ c / np.linalg.norm(c)) > 0.5


def test_distortion_of_a_collapsed_face_is_infinite_not_nan():
    V, F = igl_icosphere(1)
    S = V.copy()
    a, b, c = F[0]
    S[c] = S[b]  # face 0 has zero spherical area
    d = distortion(V, F, S)
    assert d["energy"] == np.inf
    assert d["area_ratio_range"][0] == 0.0
