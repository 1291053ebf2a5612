"""The padded gather table: true geometric neighbours, and a seam shift that matches the geometry."""

import numpy as np
import pytest

import icosphere as ico


def _spacing(r):
    V, F = ico.icosphere(r)
    e = np.linalg.norm(V[F[:, 0]] - V[F[:, 1]], axis=1)
    return e.min(), e.max()


@pytest.mark.parametrize("r", [1, 2, 3, 4])
def test_padded_pixels_are_geometric_neighbours(r):
    """Every padded pixel that is a lattice neighbour of a non-vertex pixel holds that neighbour."""
    V, _ = ico.icosphere(r)
    C, H, W = ico.atlas_shape(r)
    index, shift = ico.padded_index(r)
    assert index.shape == shift.shape == (C, H + 2, W + 2)
    assert set(np.unique(shift)) <= {-1, 0, 1}
    lo, hi = _spacing(r)
    pent = ico.pentagon_mask(r)
    n_checked = 0
    for c in range(C):
        for h in range(-1, H + 1):
            for w in range(-1, W + 1):
                v = index[c, h + 1, w + 1]
                if 0 <= h < H and 0 <= w < W:
                    assert v == ico.pixel_to_vertex(r)[c, h, w]
                    continue
                corner = (h, w) in {(-1, -1), (-1, W), (H, -1)}
                assert (v < 0) == corner
                if corner:
                    continue
                # every stored in-chart lattice neighbour of (h, w) is at grid distance from v
                for dh, dw in ico.LATTICE_DIRECTIONS:
                    hh, ww = h + dh, w + dw
                    if 0 <= hh < H and 0 <= ww < W:
                        u = ico.pixel_to_vertex(r)[c, hh, ww]
                        if pent[u]:
                            continue
                        d = np.linalg.norm(V[u] - V[v])
                        assert lo * 0.99 < d < hi * 1.01, (c, h, w, dh, dw)
                        n_checked += 1
    assert n_checked > 0


@pytest.mark.parametrize("r", [2, 3, 4])
def test_seam_shift_matches_geometry(r):
    """Source direction e_j at the stored pixel is this chart's e_(j+k) at the padded pixel."""
    V, _ = ico.icosphere(r)
    C, H, W = ico.atlas_shape(r)
    index, shift = ico.padded_index(r)
    L = ico.lattice_neighbors(r)
    pent = ico.pentagon_mask(r)
    checked = 0
    for c in range(C):
        for h in range(-1, H + 1):
            for w in range(-1, W + 1):
                if 0 <= h < H and 0 <= w < W:
                    continue
                v = index[c, h + 1, w + 1]
                if v < 0 or pent[v]:
                    continue
                k = shift[c, h + 1, w + 1]
                # target-frame directions e_m from (h, w) that land inside chart c
                for m, (dh, dw) in enumerate(ico.LATTICE_DIRECTIONS):
                    hh, ww = h + dh, w + dw
                    if not (0 <= hh < H and 0 <= ww < W):
                        continue
                    u = ico.pixel_to_vertex(r)[c, hh, ww]
                    assert L[v, (m - k) % 6] == u, (c, h, w, m, k)
                    checked += 1
    assert checked > 0


def test_poles_in_padding():
    r = 2
    C, H, W = ico.atlas_shape(r)
    index, _ = ico.padded_index(r)
    np.testing.assert_array_equal(index[:, H + 1, 1], C * H * W)  # (H, 0) is the north pole
    np.testing.assert_array_equal(index[:, 1, W + 1], C * H * W + 1)  # (0, 2H) is the south pole


@pytest.mark.parametrize("r", [1, 2, 3])
def test_faces_come_from_the_padding_table(r):
    """Faces are the two triangles of each pixel read through the padded table."""
    _, F = ico.icosphere(r)
    index, _ = ico.padded_index(r)
    C, H, W = ico.atlas_shape(r)
    c, h, w = 2, H - 1, W - 1
    p = ico.pixel_to_vertex(r)[c, h, w]
    at = lambda dh, dw: index[c, h + 1 + dh, w + 1 + dw]  # noqa: E731
    np.testing.assert_array_equal(F[2 * p], [at(0, 0), at(0, 1), at(1, 1)])
    np.testing.assert_array_equal(F[2 * p + 1], [at(0, 0), at(1, 1), at(1, 0)])
