"""IcoPad against the geometry: padded entries are the true neighbours, seams shift orientations."""

import numpy as np
import pytest
import torch

import icosphere
from icoconv import IcoPad, VertexFix


def _padded_reference(r):
    index, shift = icosphere.padded_index(r)
    pm = icosphere.pentagon_mask(r)
    ordinary = (index >= 0) & ~pm[np.maximum(index, 0)]
    return index, shift, ordinary


@pytest.mark.parametrize("r", [1, 2, 3])
def test_scalar_padding_reads_the_lattice_neighbours_in_3d(r):
    """Pad the vertex positions: every ordinary padded entry is the vertex at that lattice position."""
    V, _ = icosphere.icosphere(r)
    C, H, W = icosphere.atlas_shape(r)
    x = torch.tensor(V[:-2].T.reshape(1, 3, 1, C, H, W).copy())
    P = IcoPad(r, "scalar")(x)[0, :, 0].numpy()  # (3, 5, H+2, W+2)
    index, _, ordinary = _padded_reference(r)
    assert np.array_equal(P[:, ordinary], V[index[ordinary]].T)
    assert np.all(P[:, ~ordinary] == 0)  # zero policy at pentagons, poles and unused corners
    # geometric check, independent of padded_index: interior neighbours are one grid step away
    step = np.linalg.norm(V[icosphere.neighbors(r)[0, 0]] - V[0])
    centre = P[:, :, 1:-1, 1:-1]
    for dh, dw in icosphere.LATTICE_DIRECTIONS:
        nb = P[:, :, 1 + dh : 1 + dh + H, 1 + dw : 1 + dw + W]
        ok = np.all(nb != 0, axis=0) & np.all(centre != 0, axis=0)
        d = np.linalg.norm(nb - centre, axis=0)[ok]
        assert d.max() < 1.6 * step and d.min() > 0.5 * step


@pytest.mark.parametrize("r", [1, 2])
def test_regular_padding_applies_the_seam_shift(r):
    """Channel j of a regular feature encodes (vertex id, j): the padded copy must read orientation j + k."""
    C, H, W = icosphere.atlas_shape(r)
    n = C * H * W
    ids = torch.arange(n, dtype=torch.float64).reshape(1, 1, 1, C, H, W)
    x = ids * 8 + torch.arange(6, dtype=torch.float64).view(1, 1, 6, 1, 1, 1) + 1
    P = IcoPad(r, "regular")(x)[0, 0].numpy()  # (6, 5, H+2, W+2)
    index, shift, ordinary = _padded_reference(r)
    for j in range(6):
        expect = index * 8 + (j + shift) % 6 + 1
        assert np.array_equal(P[j][ordinary], expect[ordinary])


def test_mean_policy_values():
    r = 2
    x = torch.randn(2, 3, 6, 5, 4, 8, dtype=torch.float64)
    P = IcoPad(r, "regular", "mean")(x)
    ring = icosphere.neighbors(r)[:, :5]
    flat = x.mean(2).reshape(2, 3, -1)
    pole_n = flat[:, :, torch.tensor(ring[160])].mean(-1)
    # the north pole sits at padded (H, 0) of every chart, broadcast over the orientations
    for c in range(5):
        assert torch.allclose(P[:, :, :, c, 5, 1], pole_n[:, :, None].expand(-1, -1, 6))
    # atlas pentagon (0, 0, 4) = L(0): mean over its neighbours and orientations
    v = flat[:, :, torch.tensor(ring[4])].mean(-1)
    assert torch.allclose(P[:, :, :, 0, 1, 5], v[:, :, None].expand(-1, -1, 6))
    y = VertexFix(r, "mean")(x)
    assert torch.allclose(y[:, :, :, 0, 0, 4], v[:, :, None].expand(-1, -1, 6))


def test_validation():
    with pytest.raises(ValueError, match="kind"):
        IcoPad(2, "vector")
    with pytest.raises(TypeError, match="kind"):
        IcoPad(2, 6)
    with pytest.raises(ValueError, match="vertex_mode"):
        IcoPad(2, "scalar", "average")
    with pytest.raises(ValueError, match="r must be"):
        IcoPad(0, "scalar")
    with pytest.raises(ValueError, match="x must be"):
        IcoPad(2, "regular")(torch.zeros(1, 1, 1, 5, 4, 8))
    with pytest.raises(ValueError, match="vertex_mode"):
        VertexFix(2, "average")
