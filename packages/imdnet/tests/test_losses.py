"""Tests of imdnet.losses: Eq. 1 / Eq. 2 against slow loops, discrete-geometry identities, gradients."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

import icosphere
from imdnet.losses import (
    EdgeTopology,
    LossTerms,
    curvature_loss,
    edge_mean_curvature,
    edge_topology,
    normal_loss,
    position_loss,
    total_loss,
)
from imdnet.metrics import angular_error

# ----------------------------------------------------------------------------------------------------------
# fixtures made in code
# ----------------------------------------------------------------------------------------------------------


def bumpy_sphere(r: int = 2, amp: float = 0.08, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Icosphere with radial noise: closed, CCW, with convex and concave edges."""
    V, F = icosphere.icosphere(r)
    rng = np.random.default_rng(seed)
    return V * (1.0 + amp * rng.standard_normal((V.shape[0], 1))), np.array(F)


def cube() -> tuple[np.ndarray, np.ndarray]:
    """Unit cube as 12 CCW triangles (6 flat diagonals, 12 right-angle edges)."""
    V = np.array([[x, y, z] for x in (0.0, 1.0) for y in (0.0, 1.0) for z in (0.0, 1.0)])
    F = np.array([[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
                  [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]])
    return V, F


def octahedron(top: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Octahedron whose top apex sits at height ``top`` (``-1 < top < 0`` dents it: concave edges)."""
    V = np.array([[1.0, 0, 0], [0, 1.0, 0], [-1.0, 0, 0], [0, -1.0, 0], [0, 0, top], [0, 0, -1.0]])
    F = np.array([[0, 1, 4], [1, 2, 4], [2, 3, 4], [3, 0, 4], [1, 0, 5], [2, 1, 5], [3, 2, 5], [0, 3, 5]])
    return V, F


def random_rotation(seed: int) -> np.ndarray:
    q, r = np.linalg.qr(np.random.default_rng(seed).standard_normal((3, 3)))
    q = q * np.sign(np.diag(r))
    return q if np.linalg.det(q) > 0 else -q


# ----------------------------------------------------------------------------------------------------------
# slow, obviously-correct references (per face / per edge Python loops, the paper's formula literally)
# ----------------------------------------------------------------------------------------------------------


def ref_position_loss(P: np.ndarray, T: np.ndarray) -> float:
    per_sample = []
    for p, t in zip(P, T):
        s = 0.0
        for i in range(p.shape[0]):
            for j in range(3):
                s += (p[i, j] - t[i, j]) ** 2
        per_sample.append(s / (3 * p.shape[0]))
    return sum(per_sample) / len(per_sample)


def ref_edges(F: np.ndarray) -> dict:
    """{(min, max): [(face, a, b), ...]} over all half-edges a -> b."""
    edges: dict = {}
    for f, tri in enumerate(F.tolist()):
        for j in range(3):
            a, b = tri[j], tri[(j + 1) % 3]
            edges.setdefault((min(a, b), max(a, b)), []).append((f, a, b))
    return edges


def ref_unit_normal(V: np.ndarray, tri) -> np.ndarray:
    a, b, c = (np.asarray(V[i], dtype=np.float64) for i in tri)
    n = np.cross(b - a, c - a)
    return n / np.linalg.norm(n)


def ref_edge_curvature(V: np.ndarray, F: np.ndarray) -> dict:
    """{(min, max): K} with K = 2|e| cos(theta/2) n_e, theta the interior dihedral angle (flat = pi)."""
    out = {}
    for key, halves in ref_edges(F).items():
        (fk, a, b), (fl, _, _) = halves
        nk, nl = ref_unit_normal(V, F[fk]), ref_unit_normal(V, F[fl])
        phi = math.acos(max(-1.0, min(1.0, float(nk @ nl))))  # angle between the normals
        opposite_l = [v for v in F[fl].tolist() if v not in (a, b)][0]
        convex = float((V[opposite_l] - V[a]) @ nk) < 0.0  # face l bends away behind face k
        theta = math.pi - phi if convex else math.pi + phi
        ne = (nk + nl) / np.linalg.norm(nk + nl)
        out[key] = 2.0 * np.linalg.norm(V[b] - V[a]) * math.cos(theta / 2.0) * ne
    return out


def as_dict(K: torch.Tensor, topo: EdgeTopology) -> dict:
    return {(min(a, b), max(a, b)): k for (a, b), k in zip(topo.edges.tolist(), K.detach().double().numpy())}


def area(V: torch.Tensor, F: torch.Tensor) -> torch.Tensor:
    a, b, c = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
    return 0.5 * torch.linalg.cross(b - a, c - a, dim=-1).norm(dim=-1).sum()


# ----------------------------------------------------------------------------------------------------------
# position loss
# ----------------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("dtype, tol", [(torch.float64, 1e-12), (torch.float32, 1e-5)])
def test_position_loss_matches_loop(dtype, tol):
    rng = np.random.default_rng(1)
    P, T = rng.standard_normal((2, 3, 17, 3))
    got = position_loss(torch.tensor(P, dtype=dtype), torch.tensor(T, dtype=dtype))
    assert got.shape == () and got.dtype == dtype
    assert float(got) == pytest.approx(ref_position_loss(P, T), rel=tol)
    single = position_loss(torch.tensor(P[1], dtype=dtype), torch.tensor(T[1], dtype=dtype))
    assert float(single) == pytest.approx(ref_position_loss(P[1:2], T[1:2]), rel=tol)


def test_position_loss_gradcheck():
    rng = np.random.default_rng(2)
    P = torch.tensor(rng.standard_normal((2, 5, 3)), requires_grad=True)
    T = torch.tensor(rng.standard_normal((2, 5, 3)), requires_grad=True)
    assert torch.autograd.gradcheck(position_loss, (P, T))


def test_half_precision_is_computed_in_float32():
    P = torch.ones(4, 3, dtype=torch.float16)
    assert position_loss(P, P * 0).dtype == torch.float32


# ----------------------------------------------------------------------------------------------------------
# edge topology
# ----------------------------------------------------------------------------------------------------------


def test_edge_topology_matches_loop():
    _, F = icosphere.icosphere(2)
    topo = edge_topology(torch.tensor(F))
    ref = ref_edges(np.asarray(F))
    assert topo.n_edges == len(ref) == 3 * F.shape[0] // 2
    for (a, b), (k, l), h in zip(topo.edges.tolist(), topo.edge_faces.tolist(), topo.edge_halfedges.tolist()):
        halves = ref[(min(a, b), max(a, b))]
        assert sorted((f, x, y) for f, x, y in halves) == sorted([(k, a, b), (l, b, a)])
        assert h // 3 == k and F[k][h % 3] == a and F[k][(h % 3 + 1) % 3] == b


def test_edge_topology_cache():
    _, F = icosphere.icosphere(1)
    Ft = torch.tensor(F)
    topo = edge_topology(Ft)
    assert edge_topology(Ft) is topo
    assert edge_topology(topo) is topo
    assert topo.to("cpu") is topo and "n_edges=120" in repr(topo)
    assert edge_topology(np.array(F)) is edge_topology(np.array(F))  # numpy: keyed by content
    Ft[[0, 1]] = Ft[[1, 0]].clone()  # in-place edit (same mesh, faces swapped): must rebuild
    topo2 = edge_topology(Ft)
    assert topo2 is not topo
    assert torch.equal(topo2.faces, Ft) and not torch.equal(topo.faces, Ft)  # the old one is not aliased


def test_edge_topology_int32_and_numpy_faces_agree():
    V, F = bumpy_sphere(1)
    K64 = edge_mean_curvature(torch.tensor(V), torch.tensor(F))
    K32 = edge_mean_curvature(torch.tensor(V), F.astype(np.int32))
    assert torch.equal(K64, K32)


@pytest.mark.parametrize(
    "make, match",
    [
        (lambda F: F[1:], "boundary edge"),
        (lambda F: np.concatenate([F, F[:1]]), "non-manifold edge"),
        (lambda F: np.concatenate([F[:1, ::-1], F[1:]]), "consistently oriented"),
        (lambda F: np.concatenate([[[0, 0, 1]], F]), "repeat a vertex"),
        (lambda F: np.concatenate([[[0, -1, 2]], F]), "non-negative"),
        (lambda F: F[:, :2], r"faces must be \(m, 3\)"),
    ],
)
def test_edge_topology_rejects_bad_meshes(make, match):
    _, F = icosphere.icosphere(1)
    with pytest.raises(ValueError, match=match):
        edge_topology(np.ascontiguousarray(make(np.array(F))))


@pytest.mark.parametrize("faces", [np.zeros((4, 3)), torch.zeros(4, 3), torch.zeros(4, 3, dtype=torch.bool),
                                   [[0, 1, 2]]])
def test_edge_topology_rejects_bad_types(faces):
    with pytest.raises(TypeError, match="faces"):
        edge_topology(faces)


# ----------------------------------------------------------------------------------------------------------
# edge mean curvature
# ----------------------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "dtype, eps, tol",
    [(torch.float64, 0.0, 1e-12), (torch.float64, 1e-6, 2e-6), (torch.float32, 1e-6, 2e-5)],
)
def test_edge_mean_curvature_matches_paper_formula_loop(dtype, eps, tol):
    V, F = bumpy_sphere(2, amp=0.1)
    topo = edge_topology(F)
    got = as_dict(edge_mean_curvature(torch.tensor(V, dtype=dtype), F, eps=eps), topo)
    ref = ref_edge_curvature(V, F)
    assert got.keys() == ref.keys()
    scale = max(np.linalg.norm(k) for k in ref.values())
    err = max(np.linalg.norm(got[key] - ref[key]) for key in ref)
    assert err < tol * scale
    # the bumpy sphere has edges of both kinds, so the sign convention is exercised
    signs = {np.sign(ref[key] @ (V[key[0]] + V[key[1]])) for key in ref}
    assert signs == {-1.0, 1.0}


def test_flat_edges_vanish_and_right_angles_give_sqrt2():
    V, F = cube()
    topo = edge_topology(F)
    K = edge_mean_curvature(torch.tensor(V), F)
    lengths = (torch.tensor(V)[topo.edges[:, 1]] - torch.tensor(V)[topo.edges[:, 0]]).norm(dim=-1)
    flat = lengths > 1.2  # the face diagonals
    assert int(flat.sum()) == 6
    assert K[flat].abs().max() < 1e-15  # theta = pi: no curvature on a flat edge
    # theta = pi/2: |K| = 2 |e| cos(pi/4) = sqrt(2); convex, so K points away from the centre
    assert torch.allclose(K[~flat].norm(dim=-1), torch.full((12,), math.sqrt(2.0), dtype=torch.float64))
    mid = 0.5 * (torch.tensor(V)[topo.edges[:, 0]] + torch.tensor(V)[topo.edges[:, 1]]) - 0.5
    assert bool(((K[~flat] * mid[~flat]).sum(-1) > 0).all())


def test_concave_edges_point_inwards():
    V, F = octahedron(top=-0.5)  # top apex pushed inside: its four edges become concave
    topo = edge_topology(F)
    K = edge_mean_curvature(torch.tensor(V), F, eps=0.0)
    n = torch.tensor(V).new_tensor(np.stack([ref_unit_normal(V, F[k]) + ref_unit_normal(V, F[l])
                                             for k, l in topo.edge_faces.tolist()]))
    along = (K * n).sum(-1)
    at_top = (topo.edges == 4).any(dim=1)
    assert bool((along[at_top] < 0).all()) and bool((along[~at_top] > 0).all())
    ref = ref_edge_curvature(V, F)
    for key, k in as_dict(K, topo).items():
        np.testing.assert_allclose(k, ref[key], atol=1e-14)


def test_half_sum_over_vertex_edges_is_the_area_gradient():
    """Exact discrete identity: (1/2) sum_{e at v} K(e) = d(area)/dv (the cotangent mean curvature vector)."""
    V, F = bumpy_sphere(2, amp=0.1, seed=3)
    Vt = torch.tensor(V, requires_grad=True)
    (grad,) = torch.autograd.grad(area(Vt, torch.tensor(F)), Vt)
    topo = edge_topology(F)
    K = edge_mean_curvature(Vt.detach(), F, eps=0.0)
    half = torch.zeros_like(grad)
    half.index_add_(0, topo.edges[:, 0], 0.5 * K).index_add_(0, topo.edges[:, 1], 0.5 * K)
    assert torch.allclose(half, grad, rtol=0, atol=1e-13)
    assert K.sum(0).abs().max() < 1e-13  # translation invariance of the area
    mid = 0.5 * (Vt.detach()[topo.edges[:, 0]] + Vt.detach()[topo.edges[:, 1]])
    assert float((K * mid).sum()) == pytest.approx(2.0 * float(area(Vt.detach(), torch.tensor(F))), rel=1e-13)  # Euler


def ref_voronoi_areas(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    """Circumcentric (Voronoi) vertex areas, per face: (|ab|^2 cot C + |ac|^2 cot B) / 8 for corner a."""
    A = np.zeros(V.shape[0])
    for tri in F.tolist():
        for j in range(3):
            a, b, c = tri[j], tri[(j + 1) % 3], tri[(j + 2) % 3]

            def cot(p, q, r):  # cotangent of the angle at p
                u, w = V[q] - V[p], V[r] - V[p]
                return float(u @ w) / np.linalg.norm(np.cross(u, w))

            A[a] += (np.sum((V[b] - V[a]) ** 2) * cot(c, a, b) + np.sum((V[c] - V[a]) ** 2) * cot(b, a, c)) / 8.0
    return A


@pytest.mark.parametrize("rho", [0.5, 2.5])
def test_sphere_mean_curvature(rho):
    """Icosphere of radius rho: h_v = (1/2) sum_{e at v} K(e) is the integrated mean curvature normal 2 H n A_v.

    For a mesh inscribed in a sphere, h_v . n_v = 2 A_voronoi(v) / rho holds exactly (the cotangent form of
    h_v dotted with v gives sum (cot a + cot b) |v - v_j|^2 / 4), so with Voronoi areas the normal part is
    exactly 2H = 2/rho; the tangential part and the barycentric-area estimate are approximations, checked to
    tolerances measured at r = 3 (tangential <= 0.83 %, valence-6 vertices <= 0.44 %, the 12 valence-5
    vertices 14.3 % off with barycentric areas).
    """
    V, F = icosphere.icosphere(3)
    V, F = rho * np.asarray(V), np.asarray(F)
    topo = edge_topology(F)
    K = edge_mean_curvature(torch.tensor(V), F, eps=0.0).numpy()
    h = np.zeros_like(V)
    np.add.at(h, topo.edges[:, 0].numpy(), 0.5 * K)
    np.add.at(h, topo.edges[:, 1].numpy(), 0.5 * K)
    n = V / rho
    H2 = 2.0 / rho
    normal_part = np.sum(h * n, axis=1)  # (n,)
    np.testing.assert_allclose(normal_part / ref_voronoi_areas(V, F), H2, rtol=1e-12)
    face_area = 0.5 * np.linalg.norm(np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]]), axis=1)
    A_bary = np.zeros(V.shape[0])
    for j in range(3):
        np.add.at(A_bary, F[:, j], face_area / 3.0)
    tangential = np.linalg.norm(h - normal_part[:, None] * n, axis=1) / A_bary
    assert tangential.max() < 0.01 * H2
    valence = np.bincount(topo.edges.numpy().ravel(), minlength=V.shape[0])
    est = normal_part / A_bary
    np.testing.assert_allclose(est[valence == 6], H2, rtol=0.006)
    np.testing.assert_allclose(est[valence == 5], H2, rtol=0.16)
    assert np.sum(normal_part) / np.sum(A_bary) == pytest.approx(H2, rel=1e-12)  # Euler: sum h.v = 2 area
    # total: sum_e |K(e)| ~ integral of 2H over the sphere = 8 pi rho (0.2 % low at r = 3)
    assert np.linalg.norm(K, axis=1).sum() == pytest.approx(8.0 * np.pi * rho, rel=3e-3)


def test_scaling():
    V, F = bumpy_sphere(2)
    W, _ = bumpy_sphere(2, seed=5)
    P, T = torch.tensor(V), torch.tensor(W)
    s = 3.0
    assert torch.allclose(edge_mean_curvature(s * P, F), s * edge_mean_curvature(P, F), rtol=1e-9, atol=0)
    assert float(curvature_loss(s * P, s * T, F)) == pytest.approx(s**2 * float(curvature_loss(P, T, F)), rel=1e-9)


@pytest.mark.parametrize("reflect", [False, True])
def test_curvature_loss_rigid_motion_invariance(reflect):
    V, F = bumpy_sphere(2)
    W, _ = bumpy_sphere(2, seed=7)
    R = random_rotation(0) @ (np.diag([-1.0, 1.0, 1.0]) if reflect else np.eye(3))
    t = np.array([0.3, -2.0, 1.5])
    before = curvature_loss(torch.tensor(V), torch.tensor(W), F)
    after = curvature_loss(torch.tensor(V @ R.T + t), torch.tensor(W @ R.T + t), F)
    assert float(after) == pytest.approx(float(before), rel=1e-11)
    K, KR = edge_mean_curvature(torch.tensor(V), F), edge_mean_curvature(torch.tensor(V @ R.T + t), F)
    assert torch.allclose(KR, K @ torch.tensor(R).T, atol=1e-13)  # K is an O(3)-equivariant vector


# ----------------------------------------------------------------------------------------------------------
# curvature / total loss
# ----------------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("dtype, eps, tol", [(torch.float64, 0.0, 1e-11), (torch.float32, 1e-6, 1e-4)])
def test_curvature_loss_matches_loop(dtype, eps, tol):
    V, F = bumpy_sphere(2, seed=1)
    W, _ = bumpy_sphere(2, seed=2)
    kp, kt = ref_edge_curvature(V, F), ref_edge_curvature(W, F)
    ref = sum(((kp[key] - kt[key]) ** 2).sum() for key in kp) / (3 * len(kp))
    P, T = torch.tensor(np.stack([V, W]), dtype=dtype), torch.tensor(np.stack([W, W]), dtype=dtype)
    assert float(curvature_loss(P[0], T[0], F, eps=eps)) == pytest.approx(ref, rel=tol)
    assert float(curvature_loss(P, T, F, eps=eps)) == pytest.approx(ref / 2.0, rel=tol)  # batch mean, second term 0


def test_curvature_and_total_loss_gradcheck():
    V, F = bumpy_sphere(1, seed=4)
    W, _ = bumpy_sphere(1, seed=6)
    P = torch.tensor(np.stack([V, W]), requires_grad=True)
    T = torch.tensor(np.stack([W, V]), requires_grad=True)
    Ft = torch.tensor(F)
    assert torch.autograd.gradcheck(lambda p, t: curvature_loss(p, t, Ft), (P, T))
    assert torch.autograd.gradcheck(lambda p: total_loss(p, T.detach(), Ft, alpha=3.0).total, (P,))
    # irregular valences (3 to 6), flat and concave edges
    rng = np.random.default_rng(0)
    for V, F in (cube(), octahedron(top=-0.5)):
        P = torch.tensor(V + 0.05 * rng.standard_normal(V.shape), requires_grad=True)
        assert torch.autograd.gradcheck(lambda p, F=F, V=V: curvature_loss(p, torch.tensor(V), F), (P,))


@pytest.mark.parametrize("dtype, tol", [(torch.float64, 1e-12), (torch.float32, 1e-4)])
def test_hand_written_backward_matches_autograd(dtype, tol):
    """curvature_loss has a gather-only backward; compare it to autograd through edge_mean_curvature."""
    V, F = bumpy_sphere(2, seed=15)
    W, _ = bumpy_sphere(2, seed=16)
    V = np.concatenate([V, [[9.0, 9.0, 9.0]]])  # a vertex in no face gets a zero gradient
    W = np.concatenate([W, [[8.0, 8.0, 8.0]]])
    P = torch.tensor(np.stack([V, W]), dtype=dtype, requires_grad=True)
    T = torch.tensor(np.stack([W, V]), dtype=dtype, requires_grad=True)
    gp, gt = torch.autograd.grad(curvature_loss(P, T, F), (P, T))
    ref = (edge_mean_curvature(P, F) - edge_mean_curvature(T, F)).square().mean()
    rp, rt = torch.autograd.grad(ref, (P, T))
    scale = rp.abs().max()
    assert (gp - rp).abs().max() < tol * scale and (gt - rt).abs().max() < tol * scale
    assert float(gp[:, -1].abs().max()) == 0.0
    with torch.no_grad():  # the no-grad path computes the same value
        assert float(curvature_loss(P, T, F)) == pytest.approx(float(ref), rel=100 * tol)
    with pytest.raises(RuntimeError):  # first derivatives only
        (g,) = torch.autograd.grad(curvature_loss(P, T, F), P, create_graph=True)
        g.sum().backward()


def degenerate_meshes():
    V, F = icosphere.icosphere(1)
    V = np.array(V)
    a, b, c = F[0]
    sliver = V.copy()
    sliver[c] = 0.5 * (V[a] + V[b])  # face 0 collinear: zero area, edges of positive length
    coincident = V.copy()
    coincident[b] = V[a]  # an edge of length 0, two zero-area faces
    collapsed = V.copy()
    collapsed[[b, c]] = V[a]  # a whole face collapsed to a point
    return np.array(F), {"sliver": sliver, "coincident": coincident, "collapsed": collapsed}


@pytest.mark.parametrize("case", ["sliver", "coincident", "collapsed"])
@pytest.mark.parametrize("dtype", [torch.float64, torch.float32])
def test_finite_values_and_gradients_on_degenerate_faces(case, dtype):
    F, meshes = degenerate_meshes()
    V0, _ = icosphere.icosphere(1)
    P = torch.tensor(meshes[case], dtype=dtype, requires_grad=True)
    T = torch.tensor(np.array(V0), dtype=dtype)
    for loss in (curvature_loss(P, T, F), total_loss(P, T, F).total):
        (g,) = torch.autograd.grad(loss, P)
        assert torch.isfinite(loss) and bool(torch.isfinite(g).all())
    # the degenerate mesh as the target too, and both
    for p, t in ((T.clone().requires_grad_(), P.detach()), (P, P.detach())):
        loss = curvature_loss(p, t, F)
        (g,) = torch.autograd.grad(loss, p)
        assert torch.isfinite(loss) and bool(torch.isfinite(g).all())


def test_float32_agrees_with_float64():
    V, F = bumpy_sphere(3, seed=8)
    W, _ = bumpy_sphere(3, seed=9)
    l64 = total_loss(torch.tensor(V), torch.tensor(W), F)
    l32 = total_loss(torch.tensor(V, dtype=torch.float32), torch.tensor(W, dtype=torch.float32), F)
    for a, b in zip(l64, l32):
        assert float(b) == pytest.approx(float(a), rel=1e-5)


def test_total_loss_parts_and_batch_mean():
    V, F = bumpy_sphere(2, seed=10)
    W, _ = bumpy_sphere(2, seed=11)
    X, _ = bumpy_sphere(2, seed=12)
    P, T = torch.tensor(np.stack([V, X])), torch.tensor(np.stack([W, W]))
    terms = total_loss(P, T, F, alpha=10.0)
    assert isinstance(terms, LossTerms)
    total, pos, cur, nrm = terms
    assert torch.equal(pos, position_loss(P, T)) and torch.equal(cur, curvature_loss(P, T, F))
    assert torch.equal(nrm, normal_loss(P, T, F))
    assert torch.equal(total, pos + 10.0 * cur)  # beta = 0: exactly the paper's loss
    per_sample = [total_loss(P[i], T[i], F, alpha=10.0).total for i in range(2)]
    assert float(total) == pytest.approx(float(sum(per_sample) / 2), rel=1e-13)
    assert torch.equal(total_loss(P, T, F, alpha=0.0).total, pos)
    with_normals = total_loss(P, T, F, alpha=10.0, beta=0.5)
    assert float(with_normals.total) == pytest.approx(float(pos + 10.0 * cur + 0.5 * nrm), rel=1e-15)


# ----------------------------------------------------------------------------------------------------------
# face-normal loss
# ----------------------------------------------------------------------------------------------------------


def _slow_normal_loss(P: np.ndarray, T: np.ndarray, F: np.ndarray, delta: float) -> float:
    """Face by face with numpy unit normals (no eps guard: for meshes without tiny faces)."""
    total = 0.0
    for f in F:
        n = [np.cross(X[f[1]] - X[f[0]], X[f[2]] - X[f[0]]) for X in (P, T)]
        n = [v / np.linalg.norm(v) for v in n]
        total += math.sqrt(float(np.sum((n[0] - n[1]) ** 2)) + delta**2) - delta
    return total / len(F)


@pytest.mark.parametrize("dtype, tol", [(torch.float64, 1e-9), (torch.float32, 1e-4)])
def test_normal_loss_matches_face_loop(dtype, tol):
    V, F = bumpy_sphere(2, seed=20)
    W, _ = bumpy_sphere(2, seed=21)
    for delta in (1e-3, 0.1):
        ref = _slow_normal_loss(V, W, F, delta)
        P, T = torch.tensor(V, dtype=dtype), torch.tensor(W, dtype=dtype)
        got = float(normal_loss(P, T, F, delta=delta, eps=0.0))
        assert got == pytest.approx(ref, rel=tol)


def test_normal_loss_is_the_mean_angle_for_small_rotations():
    """Rotating a mesh by θ turns each face normal by at most θ: the loss ≈ E_θ in radians, to O(θ²) relative."""
    V, F = bumpy_sphere(2, seed=22)
    for theta in (1e-3, 0.02, 0.3):
        c, s = math.cos(theta), math.sin(theta)
        R = np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])
        P, T = torch.tensor(V @ R.T), torch.tensor(V)
        got = float(normal_loss(P, T, F, delta=1e-12, eps=0.0))
        assert 0.0 < got <= 2.0 * math.sin(theta / 2.0)
        assert got == pytest.approx(math.radians(angular_error(P, T, F)), rel=theta**2)


def test_normal_loss_identities():
    V, F = bumpy_sphere(2, seed=23)
    W, _ = bumpy_sphere(2, seed=24)
    P, T = torch.tensor(V), torch.tensor(W)
    assert float(normal_loss(T, T, F)) == 0.0
    base = float(normal_loss(P, T, F))
    assert base > 0.0
    # invariant to a common scale and to translating either mesh (normals only)
    assert float(normal_loss(3.0 * P, 3.0 * T, F)) == pytest.approx(base, rel=1e-12)
    assert float(normal_loss(P + 5.0, T - 2.0, F)) == pytest.approx(base, rel=1e-12)
    # a face whose normal is reversed contributes sqrt(4 + δ²) - δ, the largest possible term
    X = T.clone()
    a, b, c = F[0]
    X[a] = X[b] + X[c] - X[a]  # reflect vertex a through the midpoint of b and c: face 0 turns over
    per_face = _slow_normal_loss(X.numpy(), T.numpy(), F[:1], 1e-3)
    assert per_face == pytest.approx(math.sqrt(4.0 + 1e-6) - 1e-3, rel=1e-9)
    assert float(normal_loss(X, T, F)) <= math.sqrt(4.0 + 1e-6) - 1e-3


def test_normal_loss_gradcheck_and_no_target_gradient():
    V, F = bumpy_sphere(1, seed=25)
    W, _ = bumpy_sphere(1, seed=26)
    P = torch.tensor(V, requires_grad=True)
    T = torch.tensor(W, requires_grad=True)
    assert torch.autograd.gradcheck(lambda p: normal_loss(p, T.detach(), F, delta=0.05), (P,))
    assert torch.autograd.gradcheck(lambda p: total_loss(p, T.detach(), F, alpha=3.0, beta=0.5).total, (P,))
    normal_loss(P, T, F).backward()
    assert T.grad is None and bool(torch.isfinite(P.grad).all())
    # at the target the gradient vanishes (the guard makes the loss quadratic there)
    X = torch.tensor(W, requires_grad=True)
    normal_loss(X, torch.tensor(W), F).backward()
    assert float(X.grad.abs().max()) == 0.0


@pytest.mark.parametrize("case", ["sliver", "coincident", "collapsed"])
def test_normal_loss_finite_on_degenerate_faces(case):
    F, meshes = degenerate_meshes()
    V0, _ = icosphere.icosphere(1)
    P = torch.tensor(meshes[case], requires_grad=True)
    loss = normal_loss(P, torch.tensor(np.array(V0)), F)
    (g,) = torch.autograd.grad(loss, P)
    assert torch.isfinite(loss) and bool(torch.isfinite(g).all())


def test_topology_object_can_replace_faces():
    V, F = bumpy_sphere(2, seed=13)
    W, _ = bumpy_sphere(2, seed=14)
    P, T = torch.tensor(V), torch.tensor(W)
    topo = edge_topology(F)
    assert torch.equal(curvature_loss(P, T, topo), curvature_loss(P, T, torch.tensor(F)))


# ----------------------------------------------------------------------------------------------------------
# argument checks
# ----------------------------------------------------------------------------------------------------------


def test_loss_argument_checks():
    V, F = bumpy_sphere(1)
    P = torch.tensor(V)
    with pytest.raises(TypeError, match="pred"):
        position_loss(V, P)
    with pytest.raises(TypeError, match="target"):
        curvature_loss(P, torch.ones(V.shape, dtype=torch.int64), F)
    with pytest.raises(ValueError, match="same shape"):
        position_loss(P, P[:-1])
    with pytest.raises(ValueError, match=r"pred must be \(B, N_v, 3\)"):
        position_loss(P[:, :2], P[:, :2])
    with pytest.raises(ValueError, match="only 41 vertices"):
        curvature_loss(P[:-1], P[:-1], F)
    with pytest.raises(TypeError, match="faces"):
        curvature_loss(P, P, F.astype(np.float64))
    with pytest.raises(TypeError, match="alpha"):
        total_loss(P, P, F, alpha="10")
    with pytest.raises(ValueError, match="alpha"):
        total_loss(P, P, F, alpha=-1.0)
    with pytest.raises(TypeError, match="beta"):
        total_loss(P, P, F, beta=None)
    with pytest.raises(ValueError, match="beta"):
        total_loss(P, P, F, beta=float("inf"))
    with pytest.raises(ValueError, match="delta"):
        normal_loss(P, P, F, delta=0.0)
    with pytest.raises(TypeError, match="delta"):
        total_loss(P, P, F, delta="1e-3")
    with pytest.raises(ValueError, match="eps"):
        edge_mean_curvature(P, F, eps=-1e-12)
    with pytest.raises(TypeError, match="V must be a torch.Tensor"):
        edge_mean_curvature(V, F)
