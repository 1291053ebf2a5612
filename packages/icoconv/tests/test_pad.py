"""IcoPad against the geometry: padded entries are the true neighbours, seams shift orientations."""

import numpy as np
import pytest
import torch

import icosphere
from icoconv import IcoPad, VertexFix
from icoconv.testing import non_vertex_mask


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


@pytest.mark.parametrize("vertex_mode", ["zero", "mean"])
@pytest.mark.parametrize("kind", ["regular", "scalar"])
def test_gradcheck(vertex_mode, kind):
    """The hand-written backward (interior copy, ring scatter-add, pentagon means) against finite differences."""
    torch.manual_seed(0)
    R = 6 if kind == "regular" else 1
    x = torch.randn(1, 2, R, 5, 2, 4, dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(IcoPad(1, kind, vertex_mode), (x,))


@pytest.mark.parametrize("layout", ["standard", "chart-major"])
def test_offset_tables_match_the_advanced_indexing_tables(layout):
    """The flat offsets that padded() uses read and write the entries that the (c, r, h, w) tables name."""
    r, C = 2, 3
    pad = IcoPad(r, "regular", "mean")
    x = torch.randn(2, C, 6, 5, 4, 8, dtype=torch.float64)
    if layout == "chart-major":
        x = x.permute(0, 3, 1, 2, 4, 5).contiguous().permute(0, 2, 3, 1, 4, 5)
    P = pad.padded(x).permute(0, 2, 1, 3, 4, 5)  # (B, C, 5, R, H+2, W+2)
    t = {n: getattr(pad, n) for n in ("ord_tc", "ord_tr", "ord_th", "ord_tw", "ord_sr", "ord_sc", "ord_sh", "ord_sw")}
    assert torch.equal(P[:, :, t["ord_tc"], t["ord_tr"], t["ord_th"], t["ord_tw"]],
                       x[:, :, t["ord_sr"], t["ord_sc"], t["ord_sh"], t["ord_sw"]])
    v = VertexFix(r, "mean").vertex_values(x)  # (B, C, 12)
    v = torch.cat([v, v.new_zeros(2, C, 1)], dim=2)[:, :, pad.spc_slot]
    assert torch.equal(P[:, :, pad.spc_tc, pad.spc_tr, pad.spc_th, pad.spc_tw], v[:, :, None].expand(-1, -1, 6, -1))
    interior = P[..., 1:-1, 1:-1].permute(0, 1, 3, 2, 4, 5)  # (B, C, R, 5, H, W)
    keep = non_vertex_mask(r)
    assert torch.equal(interior[..., keep], x[..., keep])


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
