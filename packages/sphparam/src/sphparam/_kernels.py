"""Numba kernels of the hierarchical spherical parametrization (private).

Data layout shared by all kernels:

* ``F`` (m, 3) int64, modified in place by decimation and restored by refinement;
* ``alive_f`` (m,) bool and ``alive_v`` (n,) bool;
* ``vf`` (n, cap) int64 incident faces of each vertex, ``nvf`` (n,) their count;
* ``rest`` (m, 5) float64 per face ``[A, wa, wb, wc, st]``: rest area and ``cot(theta_i) / (2 A)``, so that
  the squared Frobenius norm of the rest-to-sphere Jacobian is ``T = sum_i w_i |e_i|^2`` with ``e_i`` the image
  of the edge opposite corner ``i``, and the stretch weight ``st`` (mean of the vertex weights ``vw``);
* ``S`` (n, 3) float64 unit vectors.

Per-face energy with ``r = k2^2 A^2 / Omega^2`` (squared inverse area ratio, ``k2 = 4 pi / A_level``),
``u = T r`` (``= |J^-1|^2``, the stretch of the sphere-to-surface map) and ``st`` the face's curvature weight
(``rest[f, 4]``)::

    E = A * (wsd[0] * T + st * u * wsd[1] + warea * k2 * (r + 1 / r))

``wsd = (1, 1), st = 1, warea = 0`` is the symmetric Dirichlet energy with the spherical area ``Omega``;
``wsd = (0.05, 1)`` with curvature weights the sampling-aware "isometric" energy; a small ``wsd`` plus
``warea = 1`` the area-dominated (authalic) variant. ``E = inf`` when
``det[a, b, c] <= DET_MIN``, plus barriers against edges near 180 degrees and
``Omega`` near 2 pi (see ``_barrier``).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

_CACHE = True

DET_MIN = 1e-15
#: Barriers against the degenerate configurations with ``det > 0`` that the area term cannot see:
#: an edge approaching 180 degrees (``a.b -> -1``) and a triangle approaching a hemisphere
#: (``Omega -> 2 pi``, three points on a great circle). Each is ``A * BETA * (t0 - t)^2 / (t - t_min)``
#: beyond a threshold ``t0`` (edges longer than 120 degrees, ``Omega > 1.5 pi``) and 0 otherwise, so a
#: regular tetrahedron (edges 109.5 degrees, ``Omega = pi``), slivers and fine triangles are not affected.
EDGE_COS0 = -0.5
AREA_OM0 = 1.5 * math.pi
BETA = 1.0


@nb.njit(cache=_CACHE, inline="always")
def _psi_edge(x):
    if x >= EDGE_COS0:
        return 0.0
    return (EDGE_COS0 - x) ** 2 / (1.0 + x)


@nb.njit(cache=_CACHE, inline="always")
def _dpsi_edge(x):
    if x >= EDGE_COS0:
        return 0.0
    d = EDGE_COS0 - x
    return (-2.0 * d * (1.0 + x) - d * d) / (1.0 + x) ** 2


@nb.njit(cache=_CACHE, inline="always")
def _dpsi_area(om):
    if om <= AREA_OM0:
        return 0.0
    d = om - AREA_OM0
    q = 2.0 * math.pi - om
    return (2.0 * d * q + d * d) / (q * q)


@nb.njit(cache=_CACHE, inline="always")
def _barrier(ab, bc, ca, om):
    E = _psi_edge(ab) + _psi_edge(bc) + _psi_edge(ca)
    if om > AREA_OM0:
        E += (om - AREA_OM0) ** 2 / (2.0 * math.pi - om)
    return E



@nb.njit(cache=_CACHE, inline="always")
def _corner(F, f, v):
    if F[f, 0] == v:
        return 0
    if F[f, 1] == v:
        return 1
    return 2


@nb.njit(cache=_CACHE, inline="always")
def _ring_face(F, vf, v, i):
    """The ``i``-th face ``f`` around ``v``, the corner ``j`` of ``v`` in it and the two corners that follow."""
    f = vf[v, i]
    j = _corner(F, f, v)
    return f, j, (j + 1) % 3, (j + 2) % 3


@nb.njit(cache=_CACHE)
def _vf_remove(vf, nvf, v, f):
    k = nvf[v]
    for i in range(k):
        if vf[v, i] == f:
            vf[v, i] = vf[v, k - 1]
            nvf[v] = k - 1
            return


@nb.njit(cache=_CACHE)
def _vf_add(vf, nvf, v, f):
    vf[v, nvf[v]] = f
    nvf[v] += 1


# --------------------------------------------------------------------------------------------------
# energy


@nb.njit(cache=_CACHE, inline="always")
def _distortion(ax, ay, az, bx, by, bz, cx, cy, cz, det, A, wa, wb, wc, st, wsd, warea, k2):
    """The energy of a positive face (``det > DET_MIN``) without its barriers, and the quantities its gradient
    reuses: ``(E, den, om, r, u)``."""
    den = 1.0 + ax * bx + ay * by + az * bz + bx * cx + by * cy + bz * cz + cx * ax + cy * ay + cz * az
    om = 2.0 * math.atan2(det, den)
    r = (k2 * A / om) ** 2
    ea = (cx - bx) ** 2 + (cy - by) ** 2 + (cz - bz) ** 2
    eb = (ax - cx) ** 2 + (ay - cy) ** 2 + (az - cz) ** 2
    ec = (bx - ax) ** 2 + (by - ay) ** 2 + (bz - az) ** 2
    T = wa * ea + wb * eb + wc * ec
    u = T * r
    return A * (T * wsd[0] + st * u * wsd[1] + warea * k2 * (r + 1.0 / r)), den, om, r, u


@nb.njit(cache=_CACHE)
def _face_energy(ax, ay, az, bx, by, bz, cx, cy, cz, A, wa, wb, wc, st, wsd, warea, k2):
    det = ax * (by * cz - bz * cy) + ay * (bz * cx - bx * cz) + az * (bx * cy - by * cx)
    if det <= DET_MIN:
        return np.inf
    E, _, om, _, _ = _distortion(ax, ay, az, bx, by, bz, cx, cy, cz, det, A, wa, wb, wc, st, wsd, warea, k2)
    return E + A * BETA * _barrier(ax * bx + ay * by + az * bz, bx * cx + by * cy + bz * cz,
                                   cx * ax + cy * ay + cz * az, om)


@nb.njit(cache=_CACHE)
def _face_energy_grad_a(a, b, c, A, wa, wb, wc, st, wsd, warea, k2, g):
    """Energy of face (a, b, c) and its gradient w.r.t. ``a`` (added into ``g``)."""
    ax, ay, az = a[0], a[1], a[2]
    bx, by, bz = b[0], b[1], b[2]
    cx, cy, cz = c[0], c[1], c[2]
    bcx = by * cz - bz * cy
    bcy = bz * cx - bx * cz
    bcz = bx * cy - by * cx
    det = ax * bcx + ay * bcy + az * bcz
    if det <= DET_MIN:
        return np.inf
    E, den, om, r, u = _distortion(ax, ay, az, bx, by, bz, cx, cy, cz, det, A, wa, wb, wc, st, wsd, warea, k2)
    # dE/du = A st wsd1; du/dT = r, du/dom = T dr/dom = -2 u / om
    dE_du = A * st * wsd[1]
    dE_dom = dE_du * (-2.0 * u / om) + A * warea * k2 * (-2.0 * r / om + 2.0 / (r * om))
    q = 2.0 / (det * det + den * den)
    sx, sy, sz = bx + cx, by + cy, bz + cz
    dox = q * (den * bcx - det * sx)
    doy = q * (den * bcy - det * sy)
    doz = q * (den * bcz - det * sz)
    fT = (A * wsd[0] + dE_du * r) * 2.0
    g[0] += fT * (wb * (ax - cx) + wc * (ax - bx)) + dE_dom * dox
    g[1] += fT * (wb * (ay - cy) + wc * (ay - by)) + dE_dom * doy
    g[2] += fT * (wb * (az - cz) + wc * (az - bz)) + dE_dom * doz
    ab = ax * bx + ay * by + az * bz
    ca = cx * ax + cy * ay + cz * az
    bc = bx * cx + by * cy + bz * cz
    E += A * BETA * _barrier(ab, bc, ca, om)
    dab = A * BETA * _dpsi_edge(ab)
    dca = A * BETA * _dpsi_edge(ca)
    dom = A * BETA * _dpsi_area(om)
    g[0] += dab * bx + dca * cx + dom * dox
    g[1] += dab * by + dca * cy + dom * doy
    g[2] += dab * bz + dca * cz + dom * doz
    return E


@nb.njit(cache=_CACHE)
def _ring_energy(v, px, py, pz, S, F, vf, nvf, rest, wsd, warea, k2):
    """Energy of the faces around ``v`` with ``v`` placed at ``p``; inf if any is not positive."""
    E = 0.0
    for i in range(nvf[v]):
        f, j, jb, jc = _ring_face(F, vf, v, i)
        b = F[f, jb]
        c = F[f, jc]
        e = _face_energy(
            px, py, pz, S[b, 0], S[b, 1], S[b, 2], S[c, 0], S[c, 1], S[c, 2],
            rest[f, 0], rest[f, 1 + j], rest[f, 1 + jb], rest[f, 1 + jc], rest[f, 4], wsd, warea, k2,
        )
        if e == np.inf:
            return np.inf
        E += e
    return E


@nb.njit(cache=_CACHE)
def _ring_grad(v, S, F, vf, nvf, rest, wsd, warea, k2, g):
    g[0] = 0.0
    g[1] = 0.0
    g[2] = 0.0
    E = 0.0
    for i in range(nvf[v]):
        f, j, jb, jc = _ring_face(F, vf, v, i)
        E += _face_energy_grad_a(
            S[v], S[F[f, jb]], S[F[f, jc]], rest[f, 0], rest[f, 1 + j], rest[f, 1 + jb], rest[f, 1 + jc],
            rest[f, 4], wsd, warea, k2, g,
        )
    return E


@nb.njit(cache=_CACHE)
def total_energy(S, F, alive_f, rest, wsd, warea, k2):
    """Sum of face energies over the alive faces (inf if any face is not positive)."""
    E = 0.0
    for f in range(F.shape[0]):
        if not alive_f[f]:
            continue
        a, b, c = F[f, 0], F[f, 1], F[f, 2]
        E += _face_energy(
            S[a, 0], S[a, 1], S[a, 2], S[b, 0], S[b, 1], S[b, 2], S[c, 0], S[c, 1], S[c, 2],
            rest[f, 0], rest[f, 1], rest[f, 2], rest[f, 3], rest[f, 4], wsd, warea, k2,
        )
    return E


@nb.njit(cache=_CACHE)
def face_rest(V, F, f, rest, vw):
    """Rest data ``[A, wa, wb, wc, st]`` of face ``f`` from the 3-D positions of its current vertices and the
    stretch weights ``vw`` of those vertices (``st`` = their mean)."""
    a, b, c = F[f, 0], F[f, 1], F[f, 2]
    abx, aby, abz = V[b, 0] - V[a, 0], V[b, 1] - V[a, 1], V[b, 2] - V[a, 2]
    acx, acy, acz = V[c, 0] - V[a, 0], V[c, 1] - V[a, 1], V[c, 2] - V[a, 2]
    bcx, bcy, bcz = V[c, 0] - V[b, 0], V[c, 1] - V[b, 1], V[c, 2] - V[b, 2]
    nx = aby * acz - abz * acy
    ny = abz * acx - abx * acz
    nz = abx * acy - aby * acx
    A2 = nx * nx + ny * ny + nz * nz  # (2A)^2
    A = 0.5 * math.sqrt(A2)
    q = 1.0 / A2  # cot(theta) / (2A) = dot / (2A)^2
    rest[f, 0] = A
    rest[f, 1] = (abx * acx + aby * acy + abz * acz) * q
    rest[f, 2] = (-abx * bcx - aby * bcy - abz * bcz) * q
    rest[f, 3] = (acx * bcx + acy * bcy + acz * bcz) * q
    rest[f, 4] = (vw[a] + vw[b] + vw[c]) / 3.0
    return A


# --------------------------------------------------------------------------------------------------
# one coloured / Gauss-Seidel step


@nb.njit(cache=_CACHE)
def step_vertex(v, S, F, vf, nvf, rest, wsd, warea, k2, tau, g):
    """One Armijo step of ``v`` along the negative Riemannian gradient; return the distance moved."""
    E0 = _ring_grad(v, S, F, vf, nvf, rest, wsd, warea, k2, g)
    sx, sy, sz = S[v, 0], S[v, 1], S[v, 2]
    gs = g[0] * sx + g[1] * sy + g[2] * sz
    gx, gy, gz = g[0] - gs * sx, g[1] - gs * sy, g[2] - gs * sz
    gn = math.sqrt(gx * gx + gy * gy + gz * gz)
    if not gn > 1e-300 or E0 == np.inf:
        return 0.0
    dx, dy, dz = -gx / gn, -gy / gn, -gz / gn
    t = tau[v]
    for _ in range(4):
        px, py, pz = sx + t * dx, sy + t * dy, sz + t * dz
        nrm = math.sqrt(px * px + py * py + pz * pz)
        px, py, pz = px / nrm, py / nrm, pz / nrm
        E1 = _ring_energy(v, px, py, pz, S, F, vf, nvf, rest, wsd, warea, k2)
        if E1 <= E0 - 1e-4 * t * gn:
            S[v, 0], S[v, 1], S[v, 2] = px, py, pz
            tau[v] = min(2.0 * t, 0.5)
            return t
        t *= 0.25
    tau[v] = max(t, 1e-12)
    return 0.0


@nb.njit(cache=_CACHE)
def sweeps(nsweep, S, F, vf, nvf, alive_v, rest, wsd, warea, k2, tau, tol):
    """Up to ``nsweep`` Gauss-Seidel sweeps of projected-Newton steps (:func:`newton_vertex`) with an active set;
    return the number of sweeps done."""
    n = S.shape[0]
    g = np.zeros(3)
    active = alive_v.copy()
    nxt = np.zeros(n, dtype=np.bool_)
    done = 0
    for _ in range(nsweep):
        nmoved = 0
        for v in range(n):
            if not active[v]:
                continue
            moved = newton_vertex(v, S, F, vf, nvf, rest, wsd, warea, k2, tau, g)
            if moved > tol:
                nmoved += 1
                nxt[v] = True
                for i in range(nvf[v]):
                    f = vf[v, i]
                    nxt[F[f, 0]] = True
                    nxt[F[f, 1]] = True
                    nxt[F[f, 2]] = True
        done += 1
        if nmoved == 0:
            break
        for v in range(n):
            active[v] = nxt[v] and alive_v[v]
            nxt[v] = False
    return done


# --------------------------------------------------------------------------------------------------
# decimation


@nb.njit(cache=_CACHE)
def _best_collapse(u, V, F, vf, nvf, Q, alive_v, cap, strict, area_tol, stamp, mark, out):
    """Cheapest valid half-edge collapse u -> w; write (w, fl, fr, l, r) into ``out``, return cost."""
    best = np.inf
    out[0] = -1
    du = nvf[u]
    stamp[0] += 1
    st = stamp[0]
    for i in range(du):
        f = vf[u, i]
        j = _corner(F, f, u)
        mark[F[f, (j + 1) % 3]] = st
    for i in range(du):
        fl = vf[u, i]
        j = _corner(F, fl, u)
        w = F[fl, (j + 1) % 3]
        l = F[fl, (j + 2) % 3]
        # the other face on edge (u, w): the one where w precedes u
        fr = -1
        r = -1
        for i2 in range(du):
            f2 = vf[u, i2]
            j2 = _corner(F, f2, u)
            if F[f2, (j2 + 2) % 3] == w:
                fr = f2
                r = F[f2, (j2 + 1) % 3]
                break
        if fr < 0:
            continue
        dw = nvf[w]
        if nvf[l] < 4 or nvf[r] < 4 or du + dw < 7 or du + dw - 4 > cap:
            continue
        # link condition: common neighbours of u and w are exactly l and r
        common = 0
        for k in range(dw):
            f3 = vf[w, k]
            j3 = _corner(F, f3, w)
            x = F[f3, (j3 + 1) % 3]
            if mark[x] == st:
                common += 1
        if common != 2:
            continue
        # 3-D fold / degeneracy check of the faces that move with u
        ok = True
        for k in range(du):
            f4 = vf[u, k]
            if f4 == fl or f4 == fr:
                continue
            j4 = _corner(F, f4, u)
            b = F[f4, (j4 + 1) % 3]
            c = F[f4, (j4 + 2) % 3]
            e1x, e1y, e1z = V[b, 0] - V[u, 0], V[b, 1] - V[u, 1], V[b, 2] - V[u, 2]
            e2x, e2y, e2z = V[c, 0] - V[u, 0], V[c, 1] - V[u, 1], V[c, 2] - V[u, 2]
            ox = e1y * e2z - e1z * e2y
            oy = e1z * e2x - e1x * e2z
            oz = e1x * e2y - e1y * e2x
            e1x, e1y, e1z = V[b, 0] - V[w, 0], V[b, 1] - V[w, 1], V[b, 2] - V[w, 2]
            e2x, e2y, e2z = V[c, 0] - V[w, 0], V[c, 1] - V[w, 1], V[c, 2] - V[w, 2]
            nx = e1y * e2z - e1z * e2y
            ny = e1z * e2x - e1x * e2z
            nz = e1x * e2y - e1y * e2x
            ln = math.sqrt(nx * nx + ny * ny + nz * nz)
            if ln <= area_tol:
                ok = False
                break
            if strict:
                lo = math.sqrt(ox * ox + oy * oy + oz * oz)
                if ox * nx + oy * ny + oz * nz <= 0.2 * lo * ln:
                    ok = False
                    break
        if not ok:
            continue
        p0, p1, p2 = V[w, 0], V[w, 1], V[w, 2]
        cost = 0.0
        for a in range(4):
            pa = p0 if a == 0 else (p1 if a == 1 else (p2 if a == 2 else 1.0))
            for b2 in range(4):
                pb = p0 if b2 == 0 else (p1 if b2 == 1 else (p2 if b2 == 2 else 1.0))
                cost += pa * pb * (Q[u, a, b2] + Q[w, a, b2])
        if cost < best:
            best = cost
            out[0] = w
            out[1] = fl
            out[2] = fr
            out[3] = l
            out[4] = r
    return best


@nb.njit(cache=_CACHE)
def decimate(V, F, vf, nvf, Q, order0, cap, area_tol, rec, rec_start, mod_face, mod_corner, round_end):
    """Half-edge collapses in rounds of independent vertices down to 4 vertices.

    Returns ``(status, nrec, nround)``; status 0 = reached a tetrahedron, 1 = stuck (no valid
    collapse even with folds allowed), 2 = record buffer too small.
    """
    n = V.shape[0]
    alive_v = np.ones(n, dtype=np.bool_)
    nalive = n
    cost = np.full(n, np.inf)
    blocked = np.zeros(n, dtype=np.bool_)
    mark = np.zeros(n, dtype=np.int64)
    stamp = np.zeros(1, dtype=np.int64)
    out = np.zeros(5, dtype=np.int64)
    nrec = 0
    nmod = 0
    nround = 0
    strict = True
    rec_start[0] = 0
    while nalive > 4:
        for u in range(n):
            cost[u] = np.inf
            blocked[u] = False
            if alive_v[u]:
                cost[u] = _best_collapse(u, V, F, vf, nvf, Q, alive_v, cap, strict, area_tol, stamp, mark, out)
        c0 = cost[order0]
        order = order0[np.argsort(c0, kind="mergesort")]
        ncol = 0
        for u in order:
            if cost[u] == np.inf:
                break
            if blocked[u] or not alive_v[u]:
                continue
            c = _best_collapse(u, V, F, vf, nvf, Q, alive_v, cap, strict, area_tol, stamp, mark, out)
            if c == np.inf:
                continue
            w, fl, fr, l, r = out[0], out[1], out[2], out[3], out[4]
            if nmod + nvf[u] > mod_face.shape[0] or nrec >= rec.shape[0]:
                return 2, nrec, nround
            for i in range(nvf[u]):
                f = vf[u, i]
                blocked[F[f, 0]] = True
                blocked[F[f, 1]] = True
                blocked[F[f, 2]] = True
            rec[nrec, 0] = u
            rec[nrec, 1] = w
            rec[nrec, 2] = fl
            rec[nrec, 3] = fr
            _vf_remove(vf, nvf, w, fl)
            _vf_remove(vf, nvf, l, fl)
            _vf_remove(vf, nvf, w, fr)
            _vf_remove(vf, nvf, r, fr)
            for i in range(nvf[u]):
                f = vf[u, i]
                if f == fl or f == fr:
                    continue
                j = _corner(F, f, u)
                F[f, j] = w
                mod_face[nmod] = f
                mod_corner[nmod] = j
                nmod += 1
                _vf_add(vf, nvf, w, f)
            nvf[u] = 0
            alive_v[u] = False
            nalive -= 1
            for a in range(4):
                for b in range(4):
                    Q[w, a, b] += Q[u, a, b]
            nrec += 1
            rec_start[nrec] = nmod
            ncol += 1
            if nalive == 4:
                break
        if ncol == 0:
            if not strict:
                return 1, nrec, nround
            strict = False
            continue
        strict = True
        round_end[nround] = nrec
        nround += 1
    return 0, nrec, nround


# --------------------------------------------------------------------------------------------------
# refinement


@nb.njit(cache=_CACHE)
def insert_range(k_hi, k_lo, V, S, F, vf, nvf, alive_f, alive_v, rest, rec, rec_start, mod_face, mod_corner,
                 wsd, warea, k2, tau, area_level, nlocal, vw):
    """Undo records ``k_hi - 1`` down to ``k_lo``, placing each new vertex in its wedge.

    Returns -1 on success, else the index of the record whose vertex could not be placed.
    """
    g = np.zeros(3)
    ndir = 16
    for k in range(k_hi - 1, k_lo - 1, -1):
        u, w, fl, fr = rec[k, 0], rec[k, 1], rec[k, 2], rec[k, 3]
        for i in range(rec_start[k], rec_start[k + 1]):
            f = mod_face[i]
            area_level[0] -= rest[f, 0]
            F[f, mod_corner[i]] = u
            _vf_remove(vf, nvf, w, f)
            _vf_add(vf, nvf, u, f)
            area_level[0] += face_rest(V, F, f, rest, vw)
        l = F[fl, 0] + F[fl, 1] + F[fl, 2] - u - w
        r = F[fr, 0] + F[fr, 1] + F[fr, 2] - u - w
        alive_f[fl] = True
        alive_f[fr] = True
        _vf_add(vf, nvf, u, fl)
        _vf_add(vf, nvf, w, fl)
        _vf_add(vf, nvf, l, fl)
        _vf_add(vf, nvf, u, fr)
        _vf_add(vf, nvf, w, fr)
        _vf_add(vf, nvf, r, fr)
        area_level[0] += face_rest(V, F, fl, rest, vw) + face_rest(V, F, fr, rest, vw)
        alive_v[u] = True
        # tangent frame at w
        sw = S[w]
        tl = S[l] - np.dot(S[l], sw) * sw
        tl /= math.sqrt(np.dot(tl, tl))
        tr = S[r] - np.dot(S[r], sw) * sw
        tr /= math.sqrt(np.dot(tr, tr))
        bis = tl + tr
        nb_ = math.sqrt(np.dot(bis, bis))
        if nb_ < 1e-8:
            bis = np.cross(sw, tl)
            nb_ = math.sqrt(np.dot(bis, bis))
        bis /= nb_
        perp = np.cross(sw, bis)
        dmin = np.inf
        for i in range(nvf[u]):
            f = vf[u, i]
            for jj in range(3):
                x = F[f, jj]
                if x != u and x != w:
                    d = S[x] - sw
                    dmin = min(dmin, math.sqrt(np.dot(d, d)))
        best = np.inf
        bx, by, bz = 0.0, 0.0, 0.0
        eps = 0.5 * dmin
        for lev in range(80):
            for q in range(ndir):
                th = 2.0 * math.pi * q / ndir
                ct, stt = math.cos(th), math.sin(th)
                px = sw[0] + eps * (ct * bis[0] + stt * perp[0])
                py = sw[1] + eps * (ct * bis[1] + stt * perp[1])
                pz = sw[2] + eps * (ct * bis[2] + stt * perp[2])
                nrm = math.sqrt(px * px + py * py + pz * pz)
                px, py, pz = px / nrm, py / nrm, pz / nrm
                E = _ring_energy(u, px, py, pz, S, F, vf, nvf, rest, wsd, warea, k2)
                if E < best:
                    best = E
                    bx, by, bz = px, py, pz
            if best < np.inf and lev >= 1:
                break
            eps *= 0.5
        if best == np.inf:
            return k
        S[u, 0], S[u, 1], S[u, 2] = bx, by, bz
        tau[u] = 0.25 * dmin
        for _ in range(nlocal):
            step_vertex(u, S, F, vf, nvf, rest, wsd, warea, k2, tau, g)
        step_vertex(w, S, F, vf, nvf, rest, wsd, warea, k2, tau, g)
    return -1


@nb.njit(cache=_CACHE)
def rest_all(V, F, alive_f, rest, vw):
    """Fill ``rest`` for every alive face; return the total rest area."""
    total = 0.0
    for f in range(F.shape[0]):
        if alive_f[f]:
            total += face_rest(V, F, f, rest, vw)
    return total


@nb.njit(cache=_CACHE)
def _ring_grad_at(v, px, py, pz, S, F, vf, nvf, rest, wsd, warea, k2, g):
    """Gradient of the ring energy of ``v`` with ``v`` temporarily at ``p``."""
    ox, oy, oz = S[v, 0], S[v, 1], S[v, 2]
    S[v, 0], S[v, 1], S[v, 2] = px, py, pz
    E = _ring_grad(v, S, F, vf, nvf, rest, wsd, warea, k2, g)
    S[v, 0], S[v, 1], S[v, 2] = ox, oy, oz
    return E


@nb.njit(cache=_CACHE)
def newton_vertex(v, S, F, vf, nvf, rest, wsd, warea, k2, tau, g):
    """One projected-Newton step of ``v`` in its tangent plane (2x2 Hessian by finite differences of
    the analytic gradient, eigenvalues clamped positive), backtracking until the energy decreases
    (Armijo) and every incident face stays positive. Returns the distance moved."""
    E0 = _ring_grad(v, S, F, vf, nvf, rest, wsd, warea, k2, g)
    if E0 == np.inf:
        return 0.0
    sx, sy, sz = S[v, 0], S[v, 1], S[v, 2]
    # tangent basis
    if abs(sx) < 0.9:
        ax, ay, az = 1.0, 0.0, 0.0
    else:
        ax, ay, az = 0.0, 1.0, 0.0
    d = ax * sx + ay * sy + az * sz
    t1x, t1y, t1z = ax - d * sx, ay - d * sy, az - d * sz
    nrm = math.sqrt(t1x * t1x + t1y * t1y + t1z * t1z)
    t1x, t1y, t1z = t1x / nrm, t1y / nrm, t1z / nrm
    t2x, t2y, t2z = sy * t1z - sz * t1y, sz * t1x - sx * t1z, sx * t1y - sy * t1x
    g1 = g[0] * t1x + g[1] * t1y + g[2] * t1z
    g2 = g[0] * t2x + g[1] * t2y + g[2] * t2z
    gn = math.sqrt(g1 * g1 + g2 * g2)
    if not gn > 1e-300:
        return 0.0
    # local length scale: nearest ring vertex
    ell = np.inf
    for i in range(nvf[v]):
        f = vf[v, i]
        for jj in range(3):
            x = F[f, jj]
            if x != v:
                dx, dy, dz = S[x, 0] - sx, S[x, 1] - sy, S[x, 2] - sz
                ell = min(ell, math.sqrt(dx * dx + dy * dy + dz * dz))
    h = 1e-6 * ell
    H = np.zeros((2, 2))
    gh = np.zeros(3)
    for k in range(2):
        tx, ty, tz = (t1x, t1y, t1z) if k == 0 else (t2x, t2y, t2z)
        px, py, pz = sx + h * tx, sy + h * ty, sz + h * tz
        nrm = math.sqrt(px * px + py * py + pz * pz)
        Eh = _ring_grad_at(v, px / nrm, py / nrm, pz / nrm, S, F, vf, nvf, rest, wsd, warea, k2, gh)
        if Eh == np.inf:
            return step_vertex(v, S, F, vf, nvf, rest, wsd, warea, k2, tau, g)
        H[0, k] = (gh[0] * t1x + gh[1] * t1y + gh[2] * t1z - g1) / h
        H[1, k] = (gh[0] * t2x + gh[1] * t2y + gh[2] * t2z - g2) / h
    a = H[0, 0]
    b = 0.5 * (H[0, 1] + H[1, 0])
    c = H[1, 1]
    # eigen-decomposition of the symmetric 2x2 [[a, b], [b, c]]
    tr = 0.5 * (a + c)
    disc = math.sqrt(0.25 * (a - c) ** 2 + b * b)
    l1, l2 = tr + disc, tr - disc
    if disc > 1e-300:
        # eigenvector of l1: (l1 - c, b) or (b, l1 - a), whichever is longer
        e1x, e1y = l1 - c, b
        f1x, f1y = b, l1 - a
        if f1x * f1x + f1y * f1y > e1x * e1x + e1y * e1y:
            e1x, e1y = f1x, f1y
    else:
        e1x, e1y = 1.0, 0.0
    ne = math.sqrt(e1x * e1x + e1y * e1y)
    e1x, e1y = e1x / ne, e1y / ne
    e2x, e2y = -e1y, e1x
    lmin = 1e-6 * max(abs(l1), abs(l2), 1e-300)
    l1 = max(abs(l1), lmin)
    l2 = max(abs(l2), lmin)
    q1 = (e1x * g1 + e1y * g2) / l1
    q2 = (e2x * g1 + e2y * g2) / l2
    p1 = -(q1 * e1x + q2 * e2x)
    p2 = -(q1 * e1y + q2 * e2y)
    pn = math.sqrt(p1 * p1 + p2 * p2)
    if pn > ell:
        p1 *= ell / pn
        p2 *= ell / pn
    slope = g1 * p1 + g2 * p2
    if slope >= 0:
        return step_vertex(v, S, F, vf, nvf, rest, wsd, warea, k2, tau, g)
    dx = p1 * t1x + p2 * t2x
    dy = p1 * t1y + p2 * t2y
    dz = p1 * t1z + p2 * t2z
    t = 1.0
    for _ in range(12):
        px, py, pz = sx + t * dx, sy + t * dy, sz + t * dz
        nrm = math.sqrt(px * px + py * py + pz * pz)
        px, py, pz = px / nrm, py / nrm, pz / nrm
        E1 = _ring_energy(v, px, py, pz, S, F, vf, nvf, rest, wsd, warea, k2)
        if E1 <= E0 + 1e-4 * t * slope:
            S[v, 0], S[v, 1], S[v, 2] = px, py, pz
            return t * math.sqrt(dx * dx + dy * dy + dz * dz)
        t *= 0.5
    return 0.0
