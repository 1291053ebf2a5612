"""Compact index tables (numpy, cached): hex kernel expansion, padding, vertex neighbourhoods.

Everything here is a few KB and is turned into non-persistent buffers by the layers.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from icosphere import LATTICE_DIRECTIONS, atlas_shape, neighbors, padded_index, pentagon_mask, vertex_to_pixel

from .errors import IcoconvError

#: 3×3 tap index ``p = 3·(dh+1) + (dw+1)`` of lattice direction ``e_d`` (counter-clockwise from +w).
RING_TAPS = tuple(int(3 * (dh + 1) + (dw + 1)) for dh, dw in LATTICE_DIRECTIONS)  # (5, 8, 7, 3, 0, 1)
CENTRE_TAP = 4
ZERO_TAPS = (2, 6)  # offsets (-1, +1) and (+1, -1): not lattice neighbours


def _readonly(a: np.ndarray) -> np.ndarray:
    a.setflags(write=False)
    return a


@lru_cache(maxsize=None)
def kernel_table(in_kind: str, out_kind: str, kernel_size: int) -> tuple[np.ndarray, int]:
    """Expansion table from compact weights to the dense conv2d kernel.

    Returns ``(T, n)``: ``T`` of shape ``(R_out, R_in, kernel_size**2)`` indexes the last axis of the weight
    ``W[o, i, :]`` of length ``n``, padded with one zero slot (index ``n``). The dense kernel is
    ``K[(o, j), (i, s), p] = W_pad[o, i, T[j, s, p]]``.

    Ring weight ``1 + d`` (orientation 0) is the tap in lattice direction ``e_d``; output orientation ``j``
    holds the filter rotated by -60°·j, which reads ring weight ``(d + j) mod 6`` at direction ``e_d`` and
    input orientation ``s`` from the weight block ``(s - j) mod 6``.
    """
    Ri = 1 if in_kind == "scalar" else 6
    Ro = 1 if out_kind == "scalar" else 6
    if kernel_size == 1:
        if in_kind == out_kind == "regular":
            n = 6
            T = np.array([[[(s - j) % 6] for s in range(6)] for j in range(6)], dtype=np.int64)
        else:  # S2S, S2R, R2S: one weight per pair (R2S sums the orientations)
            n = 1
            T = np.zeros((Ro, Ri, 1), dtype=np.int64)
        return _readonly(T), n
    kinds = (in_kind, out_kind)
    n = {("scalar", "scalar"): 2, ("scalar", "regular"): 7, ("regular", "regular"): 42,
         ("regular", "scalar"): 7}[kinds]
    T = np.full((Ro, Ri, 9), n, dtype=np.int64)  # zero slot everywhere, the zero taps keep it
    for j in range(Ro):
        for s in range(Ri):
            if kinds == ("scalar", "scalar"):  # isotropic: centre + one ring weight
                T[j, s, CENTRE_TAP] = 0
                T[j, s, list(RING_TAPS)] = 1
            elif kinds == ("scalar", "regular"):
                T[j, s, CENTRE_TAP] = 0
                for d, p in enumerate(RING_TAPS):
                    T[j, s, p] = 1 + (d + j) % 6
            elif kinds == ("regular", "regular"):
                block = 7 * ((s - j) % 6)
                T[j, s, CENTRE_TAP] = block
                for d, p in enumerate(RING_TAPS):
                    T[j, s, p] = block + 1 + (d + j) % 6
            else:  # regular -> scalar: ring weight depends on d + s only, centre shared (invariant)
                T[j, s, CENTRE_TAP] = 0
                for d, p in enumerate(RING_TAPS):
                    T[j, s, p] = 1 + (d + s) % 6
    return _readonly(T), n


@lru_cache(maxsize=None)
def vertex_tables(r: int) -> dict[str, np.ndarray]:
    """Pixel coordinates of the 10 atlas pentagons and of the 5 neighbours of all 12 pentagons.

    Returns a dict with ``pent_chw`` (3, 10) and ``ring_chw`` (3, 12, 5) int64 arrays; the 12 rows of the
    ring are the 10 atlas pentagons (in vertex-id order) followed by the north and the south pole.
    """
    vtp = vertex_to_pixel(r)
    pent = np.flatnonzero(pentagon_mask(r))  # 10 pixels then N, S
    ring = neighbors(r)[pent, :5]
    if (ring < 0).any() or pentagon_mask(r)[ring].any():
        raise IcoconvError(f"level {r} is too coarse: pentagon neighbours must be ordinary pixels (r >= 1)")
    return {
        "pent_chw": _readonly(np.ascontiguousarray(vtp[pent[:10]].T)),
        "ring_chw": _readonly(np.ascontiguousarray(np.moveaxis(vtp[ring], -1, 0))),
    }


@lru_cache(maxsize=None)
def pad_tables(r: int, R: int, shift_sign: int = 1) -> dict[str, np.ndarray]:
    """Fill-in tables of the one-pixel padding at level ``r`` for fields with ``R`` orientations.

    The interior of the padded chart is a plain copy; these tables describe the rest:

    * ``ord_*``: ring positions whose source is an ordinary pixel. Target ``(c, hp, wp)`` of shape ``(1, n)``,
      target orientation ``ord_tr`` (R, 1), source ``(ord_sr, ord_sc, ord_sh, ord_sw)`` (R, n) / (1, n) with
      ``ord_sr[j] = (j + shift_sign·k) mod R`` (the seam gauge shift).
    * ``spc_*``: positions holding a vertex value: interior pentagons, ring entries that are a pentagon or a
      pole, and the three unused corners. ``spc_slot`` (n,) in 0..12: pentagon number (10 atlas pentagons, N,
      S) or 12 for a constant zero.

    ``shift_sign`` other than 1 gives deliberately wrong tables (negative controls in the tests).
    """
    C, H, W = atlas_shape(r)
    index, shift = padded_index(r)
    n_pix = C * H * W
    pent = np.flatnonzero(pentagon_mask(r))
    slot_of = np.full(n_pix + 2, -1, dtype=np.int64)
    slot_of[pent] = np.arange(12)
    c, hp, wp = np.meshgrid(np.arange(C), np.arange(H + 2), np.arange(W + 2), indexing="ij")
    c, hp, wp, v, k = c.ravel(), hp.ravel(), wp.ravel(), index.ravel(), shift.ravel()
    interior = (hp >= 1) & (hp <= H) & (wp >= 1) & (wp <= W)
    special = (v < 0) | ((v >= 0) & (slot_of[np.maximum(v, 0)] >= 0))
    ordinary = ~interior & ~special
    vtp = vertex_to_pixel(r)
    src = vtp[v[ordinary]]
    j = np.arange(R)[:, None]
    t = {
        "ord_tc": c[ordinary][None], "ord_th": hp[ordinary][None], "ord_tw": wp[ordinary][None],
        "ord_tr": j.copy(),
        "ord_sr": (j + shift_sign * k[ordinary][None]) % R,
        "ord_sc": src[:, 0][None], "ord_sh": src[:, 1][None], "ord_sw": src[:, 2][None],
        "spc_tc": c[special][None], "spc_th": hp[special][None], "spc_tw": wp[special][None],
        "spc_tr": j.copy(),
        "spc_slot": np.where(v[special] < 0, 12, slot_of[np.maximum(v[special], 0)]),
    }
    return {key: _readonly(np.ascontiguousarray(a, dtype=np.int64)) for key, a in t.items()}
