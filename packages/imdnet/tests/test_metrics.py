"""Tests of imdnet.metrics: E_theta (Eq. 3) and E_D (Eq. 4) against loops, analytic cases, torch/numpy kinds."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

import icosphere
from imdnet.metrics import angular_error, distance_error


def bumpy_sphere(r: int = 2, amp: float = 0.08, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    V, F = icosphere.icosphere(r)
    rng = np.random.default_rng(seed)
    return V * (1.0 + amp * rng.standard_normal((V.shape[0], 1))), np.array(F)


def rotation(axis, degrees: float) -> np.ndarray:
    """Rodrigues rotation matrix."""
    k = np.asarray(axis, dtype=np.float64) / np.linalg.norm(axis)
    Kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    t = math.radians(degrees)
    return np.eye(3) + math.sin(t) * Kx + (1 - math.cos(t)) * Kx @ Kx


# slow references -------------------------------------------------------------------------------------------


def ref_angular_error(P: np.ndarray, T: np.ndarray, F: np.ndarray) -> float:
    total = 0.0
    for a, b, c in F.tolist():
        n1 = np.cross(P[b] - P[a], P[c] - P[a])
        n2 = np.cross(T[b] - T[a], T[c] - T[a])
        cos = float(n1 @ n2) / (np.linalg.norm(n1) * np.linalg.norm(n2))
        total += math.degrees(math.acos(max(-1.0, min(1.0, cos))))
    return total / len(F)


def ref_distance_error(P: np.ndarray, T: np.ndarray) -> float:
    return sum(math.dist(p, t) for p, t in zip(P.tolist(), T.tolist())) / len(P)


# against the loops, both kinds, batched and not --------------------------------------------------------------


def test_angular_error_matches_loop():
    V, F = bumpy_sphere(2, seed=1)
    W, _ = bumpy_sphere(2, seed=2)
    ref = ref_angular_error(V, W, F)
    got = angular_error(V, W, F)
    assert isinstance(got, float) and got == pytest.approx(ref, rel=1e-12)
    batch = angular_error(np.stack([V, W]), np.stack([W, W]), F)
    assert isinstance(batch, np.ndarray) and batch.shape == (2,) and batch.dtype == np.float64
    np.testing.assert_allclose(batch, [ref, 0.0], rtol=1e-12, atol=1e-6)
    for dtype, rtol in ((torch.float64, 1e-12), (torch.float32, 1e-5)):
        t = angular_error(torch.tensor(V, dtype=dtype), torch.tensor(W, dtype=dtype), torch.tensor(F))
        assert isinstance(t, torch.Tensor) and t.shape == () and t.dtype == dtype
        assert float(t) == pytest.approx(ref, rel=rtol)
        tb = angular_error(torch.tensor(np.stack([V, W]), dtype=dtype), torch.tensor(np.stack([W, V]), dtype=dtype), F)
        assert tb.shape == (2,)
        np.testing.assert_allclose(tb.numpy(), [ref, ref], rtol=rtol)


def test_distance_error_matches_loop():
    V, _ = bumpy_sphere(2, seed=3)
    W, _ = bumpy_sphere(2, seed=4)
    ref = ref_distance_error(V, W)
    got = distance_error(V, W)
    assert isinstance(got, float) and got == pytest.approx(ref, rel=1e-13)
    batch = distance_error(np.stack([V, W]), np.stack([W, W]))
    assert batch.shape == (2,)
    np.testing.assert_allclose(batch, [ref, 0.0], rtol=1e-13)
    for dtype, rtol in ((torch.float64, 1e-13), (torch.float32, 1e-5)):
        t = distance_error(torch.tensor(V, dtype=dtype), torch.tensor(W, dtype=dtype))
        assert t.shape == () and t.dtype == dtype and float(t) == pytest.approx(ref, rel=rtol)
        assert distance_error(torch.tensor(np.stack([V, W]), dtype=dtype),
                              torch.tensor(np.stack([W, V]), dtype=dtype)).shape == (2,)


# analytic cases -------------------------------------------------------------------------------------------


def test_identical_meshes_have_zero_error():
    V, F = bumpy_sphere(3, seed=5)
    assert angular_error(V, V, F) == 0.0 and distance_error(V, V) == 0.0  # exactly, no arccos rounding floor
    Vt = torch.tensor(V, dtype=torch.float32)
    assert float(angular_error(Vt, Vt, F)) == 0.0 and float(distance_error(Vt, Vt)) == 0.0


def test_flipped_faces_give_180_degrees():
    # a flat 2x2 grid in z = 0 (8 triangles), mirrored x -> -x: every normal flips from +z to -z
    V = np.array([[x, y, 0.0] for y in range(3) for x in range(3)], dtype=np.float64)
    F = np.array([[i, i + 1, i + 4] for i in (0, 1, 3, 4)] + [[i, i + 4, i + 3] for i in (0, 1, 3, 4)])
    mirrored = V * [-1.0, 1.0, 1.0]
    assert angular_error(mirrored, V, F) == 180.0
    assert float(angular_error(torch.tensor(mirrored, dtype=torch.float32), torch.tensor(V, dtype=torch.float32),
                               F)) == 180.0
    assert angular_error(V, V, F[:, ::-1].copy()) == 0.0  # the same faces on both sides: no flip


@pytest.mark.parametrize("degrees", [1.0, 30.0, 90.0, 150.0])
def test_rotated_single_face(degrees):
    V = np.array([[0.2, 0.1, 0.0], [1.3, 0.0, 0.0], [0.4, 0.9, 0.0]])
    F = np.array([[0, 1, 2]])
    R = rotation([1.0, 2.0, 0.0], degrees)  # axis in the face's plane: the normal turns by `degrees`
    assert angular_error(V @ R.T, V, F) == pytest.approx(degrees, abs=1e-10)
    R_normal = rotation([0.0, 0.0, 1.0], degrees)  # about the normal: the normal does not move
    assert angular_error(V @ R_normal.T, V, F) == pytest.approx(0.0, abs=1e-5)


def test_translated_mesh_distance_is_the_translation_length():
    V, F = bumpy_sphere(2, seed=6)
    t = np.array([0.3, -1.2, 2.0])
    assert distance_error(V + t, V) == pytest.approx(np.linalg.norm(t), rel=1e-14)
    assert angular_error(V + t, V, F) == pytest.approx(0.0, abs=1e-5)  # float64 arccos near 1 resolves ~1e-6 deg
    Vt = torch.tensor(V)
    assert float(distance_error(Vt + torch.tensor(t), Vt)) == pytest.approx(np.linalg.norm(t), rel=1e-14)


def test_degenerate_face_scores_90_degrees():
    V = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    collapsed = V.copy()
    collapsed[2] = [0.5, 0.0, 0.0]
    assert angular_error(collapsed, V, np.array([[0, 1, 2]])) == pytest.approx(90.0)
    assert angular_error(V, collapsed, np.array([[0, 1, 2]])) == pytest.approx(90.0)


# argument checks ------------------------------------------------------------------------------------------


def test_metric_argument_checks():
    V, F = bumpy_sphere(1)
    with pytest.raises(TypeError, match="both be numpy arrays or both torch tensors"):
        distance_error(V, torch.tensor(V))
    with pytest.raises(TypeError, match="pred must be a torch.Tensor"):
        distance_error([[0.0, 0.0, 0.0]], [[0.0, 0.0, 0.0]])
    with pytest.raises(TypeError, match="pred"):
        distance_error(V.astype(np.complex128), V.astype(np.complex128))
    with pytest.raises(ValueError, match="same shape"):
        distance_error(V, V[:-1])
    with pytest.raises(ValueError, match=r"\(B, N_v, 3\)"):
        distance_error(V[:, :2], V[:, :2])
    with pytest.raises(ValueError, match="only 41 vertices"):
        angular_error(V[:-1], V[:-1], F)
    with pytest.raises(TypeError, match="faces"):
        angular_error(V, V, F.astype(np.float32))
    with pytest.raises(ValueError, match="faces"):
        angular_error(V, V, F[:, :2])
