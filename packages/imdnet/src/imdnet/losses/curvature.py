r"""Edge-based mean curvature loss :math:`L_{cur}` (Eq. 2 of the IMD-Net paper).

Convention
----------
For an interior edge :math:`e = (a \to b)` shared by faces :math:`k` (which contains :math:`a \to b` in its
counter-clockwise order) and :math:`l` (which contains :math:`b \to a`), with unit face normals
:math:`n_k, n_l`, Hildebrandt and Polthier's edge mean curvature vector is

.. math:: K(e) = 2 |e| \cos(\theta_e / 2)\, n_e, \qquad n_e = \frac{n_k + n_l}{\|n_k + n_l\|},

where :math:`\theta_e \in (0, 2\pi)` is the **interior dihedral angle**, measured through the solid between the
two triangles: a flat configuration has :math:`\theta_e = \pi` and so :math:`K(e) = 0` (a plane has no mean
curvature), a convex edge has :math:`\theta_e < \pi` and :math:`K` along :math:`+n_e` (outwards), a concave
edge :math:`\theta_e > \pi` and :math:`K` along :math:`-n_e`.

With :math:`\varphi_e = \pi - \theta_e` the (signed) angle between the face normals,
:math:`\cos(\theta_e/2) = \sin(\varphi_e/2)`, and for unit normals :math:`\|n_k - n_l\| = 2|\sin(\varphi_e/2)|`
while :math:`\|n_k + n_l\| = 2\cos(\varphi_e/2)`. (The latter is :math:`2\cos(\theta/2)` only if
:math:`\theta` denotes the angle between the *normals*; that convention would give a flat edge the non-zero
value :math:`2|e| n_e`, a first-order normal term rather than a curvature, so it is not used here.)
The vector :math:`e \times (n_k - n_l)` is orthogonal to :math:`e` and to :math:`n_k - n_l`, hence parallel to
:math:`n_k + n_l`, has length :math:`|e|\,\|n_k - n_l\| = 2|e||\sin(\varphi_e/2)|`, and points outwards exactly
for convex edges. Therefore

.. math:: K(e) = e \times (n_k - n_l),

which is what is computed: no arccos, no cotangent, no division by :math:`\|n_k + n_l\|` (which vanishes for a
folded edge) and no edge-length square root. The only normalisation is that of the face normals,
:math:`n = c / \sqrt{\|c\|^2 + \varepsilon \langle \|c\|^2 \rangle}` with :math:`c` the face's edge cross
product and :math:`\langle \|c\|^2 \rangle` its mean over the mesh's faces (so the guard is scale-free and
:math:`K` scales exactly linearly), so values and gradients stay finite on zero-area faces and coincident
vertices; a typical face's normal is shortened by a relative :math:`\varepsilon / 2`.

Summing half of :math:`K` over the edges of a vertex gives exactly the gradient of the surface area with
respect to that vertex (the cotangent mean curvature vector, :math:`\approx 2 H n A_v`), without ever forming
a cotangent.
"""

from __future__ import annotations

import hashlib
import numbers
import weakref
from collections import OrderedDict

import numpy as np
import torch
from torch.autograd.function import once_differentiable

from imdnet.errors import ImdnetError

from .position import _check_vertex_pair, _check_vertices

__all__ = ["EdgeTopology", "curvature_loss", "edge_mean_curvature", "edge_topology"]

#: Default ``eps`` of the face-normal normalisation, relative to the mean squared double face area.
DEFAULT_EPS = 1e-6

_CACHE_SIZE = 8
_cache: OrderedDict = OrderedDict()


class EdgeTopology:
    """Interior edges of a closed, consistently oriented manifold triangle mesh and their two faces.

    Build it with :func:`edge_topology`; the losses accept it in place of ``faces``.

    Attributes
    ----------
    faces : (F, 3) int64 tensor
        The triangles.
    edges : (E, 2) int64 tensor
        ``(a, b)`` per edge, ``E = 3F/2``, oriented as in its first face (``a -> b`` in that face's order);
        sorted by ``(min(a, b), max(a, b))``.
    edge_faces : (E, 2) int64 tensor
        ``(k, l)``: face ``k`` contains ``a -> b``, face ``l`` contains ``b -> a``.
    edge_halfedges : (E,) int64 tensor
        ``3·k + c`` where ``c`` is the corner of face ``k`` at which the edge starts.
    min_vertices : int
        ``faces.max() + 1``, the fewest vertices a mesh with these faces can have.
    """

    def __init__(self, faces: torch.Tensor, edges: torch.Tensor, edge_faces: torch.Tensor,
                 edge_halfedges: torch.Tensor, min_vertices: int, aux: dict[str, torch.Tensor]):
        self.faces = faces
        self.edges = edges
        self.edge_faces = edge_faces
        self.edge_halfedges = edge_halfedges
        self.min_vertices = int(min_vertices)
        self._aux = aux  # gather tables of the hand-written backward of the curvature loss
        self._on_device: dict[torch.device, EdgeTopology] = {faces.device: self}

    @property
    def n_edges(self) -> int:
        """Number of edges ``E``."""
        return int(self.edges.shape[0])

    def to(self, device: torch.device | str) -> EdgeTopology:
        """This topology with its tensors on ``device`` (memoised, so repeated calls are free)."""
        device = torch.device(device)
        if device.type == "cuda" and device.index is None:
            device = torch.device("cuda", torch.cuda.current_device())
        out = self._on_device.get(device)
        if out is None:
            out = EdgeTopology(self.faces.to(device), self.edges.to(device), self.edge_faces.to(device),
                               self.edge_halfedges.to(device), self.min_vertices,
                               {k: v.to(device) for k, v in self._aux.items()})
            out._on_device = self._on_device
            self._on_device[device] = out
        return out

    def __repr__(self) -> str:
        return f"EdgeTopology(n_faces={self.faces.shape[0]}, n_edges={self.n_edges}, device={self.faces.device})"


def _validate_faces(faces: object) -> torch.Tensor:
    """Return ``faces`` as a new ``(F, 3)`` int64 tensor on its device, after the rules of
    :func:`sphparam.mesh.check_faces` (the callers, which know the number of vertices, check the upper bound).

    Raises
    ------
    TypeError
        If ``faces`` is neither a tensor nor an array, or (``sphparam.MeshTypeError``) its dtype is not an integer
        type.
    sphparam.MeshTopologyError
        A ``ValueError``: if the shape is not ``(F, 3)`` with ``F > 0`` or an index is negative.
    """
    from sphparam.mesh import check_faces  # here: it loads libigl and numba, which the losses need not

    if isinstance(faces, torch.Tensor):
        device = faces.device
        faces = faces.detach().cpu().numpy()
    elif isinstance(faces, np.ndarray):
        device = torch.device("cpu")
    else:
        raise TypeError(f"faces must be a torch.Tensor or numpy array, got {type(faces).__name__}")
    return torch.tensor(check_faces(faces, name="faces"), device=device)  # a copy: arrays may be read-only


def _build_topology(faces: torch.Tensor) -> EdgeTopology:
    """Sort the ``3F`` half-edges by undirected key; every key must occur exactly twice, once per direction."""
    from sphparam.mesh import half_edges  # here, as check_faces above

    faces = faces.clone()  # the cache must not alias a tensor the caller may edit in place
    f = faces.cpu().numpy()  # (F, 3)
    if np.any((f[:, 0] == f[:, 1]) | (f[:, 1] == f[:, 2]) | (f[:, 2] == f[:, 0])):
        bad = int(np.flatnonzero((f[:, 0] == f[:, 1]) | (f[:, 1] == f[:, 2]) | (f[:, 2] == f[:, 0]))[0])
        raise ImdnetError(f"faces must not repeat a vertex within a face, face {bad} is {f[bad].tolist()}")
    n = int(f.max()) + 1
    src, dst, order, ks = half_edges(f, n)  # half-edge h = 3·face + corner runs src[h] -> dst[h]
    paired = ks.size % 2 == 0 and bool(np.all(ks[0::2] == ks[1::2])) and bool(np.all(ks[1:-1:2] != ks[2::2]))
    if not paired:
        uniq, counts = np.unique(ks, return_counts=True)
        i = int(np.flatnonzero(counts != 2)[0])
        a, b = divmod(int(uniq[i]), n)
        kind = "a boundary edge" if counts[i] == 1 else "a non-manifold edge"
        raise ImdnetError(f"faces must describe a closed manifold mesh (every edge in exactly 2 faces); "
                          f"edge ({a}, {b}) is {kind} in {counts[i]} face(s)")
    first, second = order[0::2], order[1::2]
    if np.any(src[first] == src[second]):
        i = int(np.flatnonzero(src[first] == src[second])[0])
        raise ImdnetError(f"faces must be consistently oriented; faces {first[i] // 3} and {second[i] // 3} both "
                          f"traverse edge ({src[first[i]]}, {dst[first[i]]}) in the same direction")
    edges = np.stack([src[first], dst[first]], axis=1)
    edge_faces = np.stack([first // 3, second // 3], axis=1)
    n_half, n_edges = src.size, first.size
    # backward gather tables: per half-edge its edge and sign (+1 in face k, -1 in face l), the edge of each
    # canonical half-edge (n_edges, a zero row, elsewhere), and the corners (half-edge starts) of each vertex
    halfedge_edge = np.zeros(n_half, dtype=np.int64)
    halfedge_edge[first] = np.arange(n_edges)
    halfedge_edge[second] = np.arange(n_edges)
    halfedge_sign = np.ones(n_half)
    halfedge_sign[second] = -1.0
    canonical_edge = np.full(n_half, n_edges, dtype=np.int64)
    canonical_edge[first] = np.arange(n_edges)
    by_vertex = np.argsort(src, kind="stable")
    valence = np.bincount(src, minlength=n)
    start = np.concatenate([[0], np.cumsum(valence)[:-1]])
    slot = np.arange(n_half) - np.repeat(start, valence)
    vertex_corners = np.full((n, max(int(valence.max()), 1)), n_half, dtype=np.int64)  # n_half: a zero row
    vertex_corners[src[by_vertex], slot] = by_vertex
    device = faces.device
    aux = {name: torch.from_numpy(np.ascontiguousarray(a)).to(device) for name, a in (
        ("halfedge_edge", halfedge_edge.reshape(-1, 3).T),  # (3, F): corner-major
        ("halfedge_sign", halfedge_sign.reshape(-1, 3).T[:, :, None]),  # (3, F, 1)
        ("canonical_edge", canonical_edge),  # (3F,)
        ("vertex_corners", vertex_corners.T))}  # (max valence, N_min): slot-major
    return EdgeTopology(faces, torch.from_numpy(edges).to(device), torch.from_numpy(edge_faces).to(device),
                        torch.from_numpy(first.astype(np.int64)).to(device), n, aux)


def _cache_get(key: tuple, owner: object | None) -> EdgeTopology | None:
    hit = _cache.get(key)
    if hit is None:
        return None
    ref, topo = hit
    if ref is not None and ref() is not owner:  # a different tensor now lives at that address
        return None
    _cache.move_to_end(key)
    return topo


def _cache_put(key: tuple, owner: object | None, topo: EdgeTopology) -> None:
    _cache[key] = (None if owner is None else weakref.ref(owner), topo)
    _cache.move_to_end(key)
    while len(_cache) > _CACHE_SIZE:
        _cache.popitem(last=False)


def edge_topology(faces: object) -> EdgeTopology:
    """Unique edges of a closed manifold mesh with their two adjacent faces (cached).

    The result is cached: a torch ``faces`` tensor by identity (data pointer, shape, strides, device and
    version counter, plus a weak reference, so in-place edits or a new tensor at the same address rebuild it);
    a numpy array by content hash. Keep the returned object and pass it to the losses to skip even the lookup.

    Parameters
    ----------
    faces : (F, 3) int tensor or array, or EdgeTopology
        Triangles of a closed, consistently oriented (e.g. counter-clockwise seen from outside) manifold mesh.
        An :class:`EdgeTopology` is returned unchanged.

    Returns
    -------
    topology : EdgeTopology
        On the device of ``faces`` (CPU for numpy); ``E = 3F / 2`` edges.

    Raises
    ------
    TypeError
        If ``faces`` is not an integer tensor or array.
    ValueError
        If ``faces`` is not ``(F, 3)`` or has a negative index (``sphparam.MeshTopologyError``, the rules of
        :func:`sphparam.mesh.check_faces`), or (:class:`~imdnet.ImdnetError`) has a face repeating a vertex, a
        boundary or non-manifold edge, or is not consistently oriented.

    Examples
    --------
    >>> import numpy as np
    >>> from imdnet.losses import edge_topology
    >>> tetra = np.array([[0, 2, 1], [0, 1, 3], [1, 2, 3], [0, 3, 2]])
    >>> topo = edge_topology(tetra)
    >>> topo.n_edges, tuple(topo.edge_faces.shape)
    (6, (6, 2))
    >>> edge_topology(tetra) is topo
    True
    """
    if isinstance(faces, EdgeTopology):
        return faces
    if isinstance(faces, torch.Tensor):
        key = ("torch", faces.data_ptr(), tuple(faces.shape), faces.stride(), str(faces.device), faces.dtype,
               faces._version)
        owner = faces
    elif isinstance(faces, np.ndarray):
        from sphparam.mesh import check_faces  # here: it loads libigl and numba, which the losses need not

        data = check_faces(faces, name="faces")
        key = ("numpy", data.shape, hashlib.blake2b(data.tobytes(), digest_size=16).hexdigest())
        owner = None
    else:
        raise TypeError(f"faces must be a torch.Tensor or numpy array, got {type(faces).__name__}")
    topo = _cache_get(key, owner)
    if topo is None:
        topo = _build_topology(_validate_faces(faces))
        _cache_put(key, owner, topo)
    return topo


def _check_eps(eps: object) -> float:
    if isinstance(eps, bool) or not isinstance(eps, numbers.Real):
        raise TypeError(f"eps must be a real number, got {type(eps).__name__}")
    if not (eps >= 0 and np.isfinite(eps)):
        raise ImdnetError(f"eps must be finite and >= 0, got {eps}")
    return float(eps)


def _topology_for(V: torch.Tensor, faces: object, name: str = "pred") -> EdgeTopology:
    topo = edge_topology(faces).to(V.device)
    if V.shape[1] < topo.min_vertices:
        raise ImdnetError(f"faces index vertex {topo.min_vertices - 1} but {name} has only {V.shape[1]} vertices")
    return topo


def _face_normals(V: torch.Tensor, faces: torch.Tensor, eps: float) -> tuple[torch.Tensor, torch.Tensor]:
    """Safe unit face normals and half-edge vectors of a batch of meshes.

    Returns ``n`` (B, F, 3), ``c / sqrt(|c|^2 + eps·mean_f |c_f|^2 + tiny)`` with ``c = (v1 - v0) x (v2 - v0)``
    (the mean over the sample's faces, differentiated through), and the half-edge
    vectors ``d`` (B, 3F, 3), ``d[:, 3f + j] = v_{j+1} - v_j`` of face ``f`` (corners mod 3).
    """
    B, F = V.shape[0], faces.shape[0]
    P = V.index_select(1, faces.reshape(-1)).view(B, F, 3, 3)  # (B, F, corner, xyz)
    d = P.roll(-1, dims=2) - P  # (B, F, 3, 3): v1-v0, v2-v1, v0-v2
    c = torch.linalg.cross(d[:, :, 0], -d[:, :, 2], dim=-1)  # (B, F, 3): (v1-v0) x (v2-v0)
    sq = c.square().sum(-1, keepdim=True)  # (B, F, 1)
    guard = eps * sq.mean(dim=1, keepdim=True) + torch.finfo(c.dtype).tiny  # (B, 1, 1), scale-relative
    n = c * torch.rsqrt(sq + guard)
    return n, d.reshape(B, 3 * F, 3)


def _edge_curvature(V: torch.Tensor, topo: EdgeTopology, eps: float) -> torch.Tensor:
    """K(e) = e x (n_k - n_l) for a batch ``V`` (B, N_v, 3) -> (B, E, 3), differentiable by autograd.

    Used by :func:`edge_mean_curvature`; the losses use :class:`_CurvatureMSE` (same values, own backward).
    """
    n, d = _face_normals(V, topo.faces, eps)  # (B, F, 3), (B, 3F, 3)
    e = d.index_select(1, topo.edge_halfedges)  # (B, E, 3): b - a, a -> b in face k
    dn = n.index_select(1, topo.edge_faces[:, 0]) - n.index_select(1, topo.edge_faces[:, 1])  # (B, E, 3)
    return torch.linalg.cross(e, dn, dim=-1)


def _cross(a: torch.Tensor, b: torch.Tensor, out: torch.Tensor | None = None) -> torch.Tensor:
    """Cross product over the last axis (of size 3), without autograd (component-wise, ~1.5x linalg.cross)."""
    if out is None:
        out = torch.empty(torch.broadcast_shapes(a.shape, b.shape), dtype=a.dtype, device=a.device)
    ax, ay, az = a.unbind(-1)
    bx, by, bz = b.unbind(-1)
    torch.mul(ay, bz, out=out[..., 0]).addcmul_(az, by, value=-1.0)
    torch.mul(az, bx, out=out[..., 1]).addcmul_(ax, bz, value=-1.0)
    torch.mul(ax, by, out=out[..., 2]).addcmul_(ay, bx, value=-1.0)
    return out


def _curvature_forward(V: torch.Tensor, topo: EdgeTopology, eps: float) -> tuple[torch.Tensor, tuple]:
    """K (B, E, 3) of ``V`` (B, N_v, 3) without autograd, and what :func:`_curvature_backward` needs."""
    B, F = V.shape[0], topo.faces.shape[0]
    P = V.index_select(1, topo.faces.reshape(-1)).view(B, F, 3, 3)  # (B, F, corner, xyz)
    d = P.roll(-1, dims=2) - P  # (B, F, 3, 3): half-edge vectors v1-v0, v2-v1, v0-v2
    u, w = d[:, :, 0], -d[:, :, 2]  # (B, F, 3): v1-v0, v2-v0
    c = _cross(u, w)  # (B, F, 3)
    sq = c.square().sum(-1, keepdim=True)  # (B, F, 1)
    guard = eps * sq.mean(dim=1, keepdim=True) + torch.finfo(c.dtype).tiny  # (B, 1, 1)
    r = torch.rsqrt(sq + guard)  # (B, F, 1)
    n = c * r
    e = d.reshape(B, 3 * F, 3).index_select(1, topo.edge_halfedges)  # (B, E, 3)
    dn = n.index_select(1, topo.edge_faces[:, 0]) - n.index_select(1, topo.edge_faces[:, 1])  # (B, E, 3)
    return _cross(e, dn), (u, w, c, r, e, dn)


def _curvature_backward(saved: tuple, G: torch.Tensor, topo: EdgeTopology, eps: float, n_vertices: int) -> torch.Tensor:
    """dL/dV (B, N_v, 3) from G = dL/dK (B, E, 3); gathers only (no scatter-add), see the derivation inline."""
    u, w, c, r, e, dn = saved
    B, F, E = c.shape[0], c.shape[1], G.shape[1]
    aux = topo._aux
    gdn = G.new_zeros(B, E + 1, 3)  # last row stays zero: the padding target of the gathers
    _cross(G, e, out=gdn[:, :E])  # K = e x dn: dL/d(dn) = G x e
    # dn = n_k - n_l: each face collects +gdn from the edges where it is k, -gdn where it is l
    g = gdn.index_select(1, aux["halfedge_edge"].reshape(-1)).view(B, 3, F, 3)  # (B, corner, F, 3)
    gn = (g * aux["halfedge_sign"].to(G.dtype)).sum(1)  # (B, F, 3)
    # n = c r, r = (|c|^2 + eps mean|c|^2 + tiny)^(-1/2):
    # dL/dc_f = r_f gn_f - (gn_f . c_f) r_f^3 c_f - (eps / F) (sum_f' (gn_f' . c_f') r_f'^3) c_f
    a = (gn * c).sum(-1, keepdim=True) * r.pow(3)  # (B, F, 1)
    gc = r * gn - (a + (eps / F) * a.sum(dim=1, keepdim=True)) * c
    gu, gw = _cross(w, gc), _cross(gc, u)  # c = u x w
    # corner gradients: u = v1 - v0, w = v2 - v0, and e = the canonical half-edge vector of its edge
    ge = G.new_zeros(B, E + 1, 3)
    _cross(dn, G, out=ge[:, :E])  # dL/de = dn x G
    gd = ge.index_select(1, aux["canonical_edge"]).view(B, F, 3, 3)  # (B, F, half-edge, 3)
    gP = G.new_zeros(B, 3 * F + 1, 3)  # (B, 3F + 1, 3), last row zero for the padding
    gPf = gP[:, : 3 * F].view(B, F, 3, 3)  # half-edge j runs corner j -> j+1
    torch.sub(gd.roll(1, dims=2), gd, out=gPf)
    gPf[:, :, 0] -= gu + gw
    gPf[:, :, 1] += gu
    gPf[:, :, 2] += gw
    corners = aux["vertex_corners"]  # (max valence, N_min)
    gV = gP.index_select(1, corners.reshape(-1)).view(B, corners.shape[0], corners.shape[1], 3).sum(1)
    if n_vertices > corners.shape[1]:  # vertices in no face
        gV = torch.cat([gV, gV.new_zeros(B, n_vertices - corners.shape[1], 3)], dim=1)
    return gV


class _CurvatureMSE(torch.autograd.Function):
    """mean |K(pred) - K(target)|^2 with a hand-written backward.

    The backward uses gathers only (no scatter-add), so it is deterministic on CUDA (no atomics); on CPU the
    forward + backward takes about 15 % less time than autograd through :func:`_edge_curvature` (which the tests
    use as the reference for these gradients).
    """

    @staticmethod
    def forward(ctx, pred, target, topo, eps):
        B = pred.shape[0]
        # one pass over both meshes (half the ops of two calls; each sample is computed independently)
        K, saved = _curvature_forward(torch.cat([pred, target]), topo, eps)
        saved_p, saved_t = tuple(t[:B] for t in saved), tuple(t[B:] for t in saved)
        diff = K[:B] - K[B:]
        ctx.topo, ctx.eps, ctx.n_vertices = topo, eps, pred.shape[1]
        ctx.saved = (saved_p if ctx.needs_input_grad[0] else None, saved_t if ctx.needs_input_grad[1] else None)
        ctx.save_for_backward(diff)
        return diff.square().mean()

    @staticmethod
    @once_differentiable
    def backward(ctx, grad_out):
        (diff,) = ctx.saved_tensors
        G = diff * (grad_out * 2.0 / diff.numel())
        saved_p, saved_t = ctx.saved
        gp = None if saved_p is None else _curvature_backward(saved_p, G, ctx.topo, ctx.eps, ctx.n_vertices)
        gt = None if saved_t is None else _curvature_backward(saved_t, -G, ctx.topo, ctx.eps, ctx.n_vertices)
        return gp, gt, None, None


def _curvature_mse(pred: torch.Tensor, target: torch.Tensor, topo: EdgeTopology, eps: float) -> torch.Tensor:
    """L_cur of checked (B, N_v, 3) tensors; first derivatives only (double backward raises)."""
    if torch.is_grad_enabled() and (pred.requires_grad or target.requires_grad):
        return _CurvatureMSE.apply(pred, target, topo, eps)
    with torch.no_grad():
        K = _curvature_forward(torch.cat([pred, target]), topo, eps)[0]
        return (K[: pred.shape[0]] - K[pred.shape[0] :]).square().mean()


def edge_mean_curvature(V: torch.Tensor, faces: object, eps: float = DEFAULT_EPS) -> torch.Tensor:
    r"""Hildebrandt–Polthier edge mean curvature vectors :math:`K(e) = 2|e|\cos(\theta_e/2)\, n_e`.

    :math:`\theta_e` is the interior dihedral angle (flat: :math:`\pi`, so :math:`K = 0`; convex edges point
    outwards); computed as :math:`e \times (n_k - n_l)`, see the module docstring for the derivation.
    Half the sum of :math:`K` over the edges at a vertex equals the gradient of the mesh area at that vertex
    (:math:`\approx 2 H n A_v`).

    Parameters
    ----------
    V : (B, N_v, 3) or (N_v, 3) float tensor
        Vertex positions.
    faces : (F, 3) int tensor or array, or EdgeTopology
        Closed, consistently oriented manifold triangles (see :func:`edge_topology`).
    eps : float, optional
        Guard of the face-normal normalisation ``c / sqrt(|c|^2 + eps·mean|c|^2)``, relative to the mean
        squared double face area of each mesh, so scale-free. Keeps values and gradients finite on zero-area
        faces (the gradient there is bounded by about ``1 / (sqrt(eps) · typical |c|)``) at the cost of
        shortening the normal of a face whose ``|c|^2`` is a fraction ``q`` of the mean by ``eps / (2q)``.
        ``eps = 0`` is exact for non-degenerate meshes.

    Returns
    -------
    K : (B, E, 3) or (E, 3) float tensor
        One vector per edge in the order of ``edge_topology(faces).edges``; batched like ``V``.

    Raises
    ------
    TypeError, ImdnetError
        On bad ``V``, ``faces`` or ``eps`` (see :func:`edge_topology`), or if ``faces`` index a vertex that
        ``V`` lacks.

    Examples
    --------
    A unit cube split into 12 triangles: face diagonals are flat, cube edges have
    :math:`\theta = \pi/2`, so :math:`|K| = 2 \cos(\pi/4) = \sqrt{2}`.

    >>> import torch
    >>> from imdnet.losses import edge_mean_curvature
    >>> V = torch.tensor([[x, y, z] for x in (0., 1.) for y in (0., 1.) for z in (0., 1.)], dtype=torch.float64)
    >>> F = torch.tensor([[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
    ...                   [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]])
    >>> K = edge_mean_curvature(V, F)
    >>> sorted(set(K.norm(dim=-1).round(decimals=4).tolist()))
    [0.0, 1.4142]
    """
    eps = _check_eps(eps)
    batched = isinstance(V, torch.Tensor) and V.ndim == 3
    V = _check_vertices(V, "V")
    K = _edge_curvature(V, _topology_for(V, faces, "V"), eps)
    return K if batched else K[0]


def curvature_loss(pred: torch.Tensor, target: torch.Tensor, faces: object, eps: float = DEFAULT_EPS) -> torch.Tensor:
    r"""Mean squared difference of edge mean curvature vectors :math:`L_{cur}` (Eq. 2), averaged over the batch.

    .. math:: L_{cur} = \frac{1}{3 N_e} \sum_{i=0}^{N_e - 1} \sum_{j \in x,y,z} (K^j(\tilde e_i) - K^j(e_i))^2

    with :math:`K` from :func:`edge_mean_curvature`. Invariant under rigid motions (and reflections) applied to
    both meshes; scales with the square of a common scale factor.

    Parameters
    ----------
    pred : (B, N_v, 3) or (N_v, 3) float tensor
        Predicted vertex positions.
    target : (B, N_v, 3) or (N_v, 3) float tensor
        Ground-truth vertex positions, same shape as ``pred``.
    faces : (F, 3) int tensor or array, or EdgeTopology
        Triangles shared by both meshes; closed, consistently oriented manifold. Its edge topology is built
        once and cached (see :func:`edge_topology`).
    eps : float, optional
        Face-normal normalisation guard, see :func:`edge_mean_curvature`.

    Returns
    -------
    loss : () float tensor
        Finite, with finite gradients, also for zero-area faces and coincident vertices.

    Raises
    ------
    TypeError, ImdnetError
        On bad inputs (see :func:`position_loss` and :func:`edge_topology`).

    Examples
    --------
    >>> import icosphere, torch
    >>> from imdnet.losses import curvature_loss
    >>> V, F = icosphere.icosphere(2)
    >>> target = torch.tensor(V)
    >>> float(curvature_loss(target, target, F))
    0.0
    >>> bool(curvature_loss(2.0 * target, target, F) > 0)
    True
    """
    eps = _check_eps(eps)
    pred, target = _check_vertex_pair(pred, target)  # (B, N_v, 3)
    topo = _topology_for(pred, faces)
    return _curvature_mse(pred, target, topo, eps)
