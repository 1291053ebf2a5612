"""Exact equivariance over the 60 grid rotations: every layer, stacks, negative controls, float32, compile."""

import numpy as np
import pytest
import torch
from torch import nn

import icoconv as ic
import icoconv.testing
from icoconv.testing import assert_equivariant, equivariance_error

KINDS = [("scalar", "scalar"), ("scalar", "regular"), ("regular", "regular"), ("regular", "scalar")]


@pytest.mark.parametrize("r", [1, 2, 3])
@pytest.mark.parametrize("kinds", KINDS)
@pytest.mark.parametrize("k", [3, 1])
@pytest.mark.parametrize("vertex_mode", ["zero", "mean"])
def test_conv_stride1(r, kinds, k, vertex_mode):
    torch.manual_seed(r)
    conv = ic.IcoConv(2, 3, r, *kinds, kernel_size=k, vertex_mode=vertex_mode)
    assert_equivariant(conv, r, *kinds)


@pytest.mark.parametrize("r", [2, 3])
@pytest.mark.parametrize("kinds", KINDS)
@pytest.mark.parametrize("k", [3, 1])
@pytest.mark.parametrize("vertex_mode", ["zero", "mean"])
def test_conv_stride2(r, kinds, k, vertex_mode):
    torch.manual_seed(r)
    conv = ic.IcoConv(2, 3, r, *kinds, kernel_size=k, stride=2, vertex_mode=vertex_mode)
    assert_equivariant(conv, r, *kinds)


@pytest.mark.parametrize("vertex_mode", ["zero", "mean"])
@pytest.mark.parametrize("stride", [1, 2])
def test_conv_r4(vertex_mode, stride):
    torch.manual_seed(4)
    assert_equivariant(ic.R2R(1, 1, 4, stride=stride, vertex_mode=vertex_mode), 4, "regular", "regular", batch_size=1)


@pytest.mark.parametrize("r", [2, 3])
@pytest.mark.parametrize("kind", ["scalar", "regular"])
@pytest.mark.parametrize("vertex_mode", ["zero", "mean"])
def test_pool_upsample_fix(r, kind, vertex_mode):
    for reduce in ("mean", "max"):
        assert_equivariant(ic.IcoPool(r, kind, reduce, vertex_mode), r, kind, kind, in_channels=2)
    assert_equivariant(ic.IcoUpsample(r, kind, vertex_mode), r, kind, kind, in_channels=2)
    assert_equivariant(ic.VertexFix(r, vertex_mode), r, kind, kind, in_channels=2)


@pytest.mark.parametrize("kind", ["scalar", "regular"])
def test_norms_and_orientation_pool(kind):
    r = 2
    bn = ic.IcoBatchNorm(3, kind)
    assert_equivariant(bn, r, kind, kind)  # training-mode statistics
    bn.running_mean.normal_()
    assert_equivariant(bn.eval(), r, kind, kind)
    assert_equivariant(ic.IcoLayerNorm(3, kind), r, kind, kind)
    for reduce in ("mean", "max"):
        assert_equivariant(ic.OrientationPool(reduce), r, kind, "scalar", in_channels=2)


def _stack(r, vertex_mode, c=3, s_in=2):
    """S2R -> R2R ×3 (one strided) -> pool -> upsample -> R2S, with BN, LN and ReLUs."""
    return nn.Sequential(
        ic.S2R(s_in, c, r, vertex_mode=vertex_mode), ic.IcoBatchNorm(c), nn.ReLU(),
        ic.R2R(c, c, r, vertex_mode=vertex_mode), ic.IcoLayerNorm(c), nn.ReLU(),
        ic.R2R(c, c, r, stride=2, vertex_mode=vertex_mode), nn.ReLU(),
        ic.R2R(c, c, r - 1, kernel_size=1, vertex_mode=vertex_mode),
        ic.IcoPool(r - 1, "regular", "max", vertex_mode) if r >= 3 else nn.Identity(),
        ic.IcoUpsample(r - 2, "regular", vertex_mode) if r >= 3 else nn.Identity(),
        ic.IcoUpsample(r - 1, "regular", vertex_mode),
        ic.R2S(c, 2, r, vertex_mode=vertex_mode),
    )


@pytest.mark.parametrize("r", [2, 3, 4])
@pytest.mark.parametrize("vertex_mode", ["zero", "mean"])
def test_stack_float64(r, vertex_mode):
    torch.manual_seed(0)
    net = _stack(r, vertex_mode)
    assert_equivariant(net, r, "scalar", "scalar", n_rotations=60 if r < 4 else 12, batch_size=1)
    assert_equivariant(net[:-1], r, "scalar", "regular", n_rotations=20 if r < 4 else 6, batch_size=1)


@pytest.mark.parametrize("vertex_mode", ["zero", "mean"])
def test_stack_float32(vertex_mode):
    torch.manual_seed(0)
    net = _stack(3, vertex_mode, c=6)
    assert_equivariant(net, 3, "scalar", "scalar", dtype=torch.float32, n_rotations=30, batch_size=1)
    assert_equivariant(net[:-1], 3, "scalar", "regular", dtype=torch.float32, n_rotations=10, batch_size=1)


def test_stack_bfloat16_runs_and_is_roughly_equivariant():
    torch.manual_seed(0)
    err = equivariance_error(_stack(2, "zero"), 2, "scalar", "scalar", dtype=torch.bfloat16, n_rotations=10)
    assert err < 0.1


# ---- negative controls: the checker must be able to fail -----------------------------------------------------
@pytest.mark.parametrize("shift_sign", [0, -1])
def test_broken_padding_is_caught(shift_sign):
    torch.manual_seed(0)
    net = nn.Sequential(ic.S2R(1, 3, 2), ic.R2R(3, 3, 2), ic.R2S(3, 2, 2))
    assert_equivariant(net, 2, "scalar", "scalar")
    for conv in net[1:]:
        conv.pad = ic.IcoPad(2, "regular", _shift_sign=shift_sign)  # no / reversed seam gauge shift
    with pytest.raises(AssertionError, match="not equivariant"):
        assert_equivariant(net, 2, "scalar", "scalar")


class _BilinearUpsample(ic.IcoUpsample):
    """Bilinear on the sheared chart: the diagonal midpoint averages 4 pixels (incl. the non-neighbour pair)."""

    def forward(self, x):
        H, W = x.shape[-2:]
        P = self.pad.padded(x)
        c, right, up, diag = (P[..., 1 + a : H + 1 + a, 1 + b : W + 1 + b] for a, b in ((0, 0), (0, 1), (1, 0), (1, 1)))
        even = torch.stack([c, 0.5 * (c + right)], -1)
        odd = torch.stack([0.5 * (c + up), 0.25 * (c + right + up + diag)], -1)
        y = torch.stack([even, odd], -3).reshape(*P.shape[:4], 2 * H, 2 * W)
        return self.vertex.fix_(y.permute(0, 2, 3, 1, 4, 5))


def test_bilinear_upsampling_is_caught():
    torch.manual_seed(0)
    net = nn.Sequential(ic.S2R(1, 3, 2), ic.IcoUpsample(2, "regular"), ic.R2S(3, 2, 3))
    assert_equivariant(net, 2, "scalar", "scalar")
    net[1] = _BilinearUpsample(2, "regular")
    with pytest.raises(AssertionError, match="not equivariant"):
        assert_equivariant(net, 2, "scalar", "scalar")


class _TakeOrientation0(nn.Module):
    def forward(self, x):
        return x[:, :, :1]


def test_anisotropic_scalar_filter_is_caught():
    """Orientation 0 of S2R alone is the 7-tap anisotropic scalar filter (hrdkjain's S2S): not equivariant."""
    torch.manual_seed(0)
    assert_equivariant(ic.S2S(2, 2, 2), 2, "scalar", "scalar")
    readout = nn.Sequential(ic.S2R(2, 2, 2), _TakeOrientation0())
    with pytest.raises(AssertionError, match="not equivariant"):
        assert_equivariant(readout, 2, "scalar", "scalar", in_channels=2)


class _PerOrientationMeanPad(ic.IcoPad):
    """hrdkjain's corner_mode='average': pentagons = mean over the 5 neighbours per orientation channel."""

    def padded(self, x):
        P = super().padded(x)  # zero policy; then fill the pentagons per orientation
        rc, rh, rw = self.vertex.ring_chw
        v = x[:, :, :, rc, rh, rw].mean(-1)  # (B, C, R, 12): no orientation mean
        v = torch.cat([v, v.new_zeros(*v.shape[:3], 1)], -1)[..., self.spc_slot]
        P.permute(0, 2, 1, 3, 4, 5)[:, :, self.spc_tc, self.spc_tr, self.spc_th, self.spc_tw] = v
        return P


def test_per_orientation_vertex_mean_is_caught():
    torch.manual_seed(0)
    net = nn.Sequential(ic.S2R(1, 3, 2), nn.ReLU(), ic.R2R(3, 3, 2, vertex_mode="mean"), ic.R2S(3, 2, 2))
    assert_equivariant(net, 2, "scalar", "scalar")
    net[2].pad = _PerOrientationMeanPad(2, "regular", "mean")
    with pytest.raises(AssertionError, match="not equivariant"):
        assert_equivariant(net, 2, "scalar", "scalar")


def test_wrong_regular_rotation_sign_is_caught():
    """The regular-field rotation uses (j - Δ); (j + Δ) must fail on an R2R layer."""
    import icoconv.testing as t

    conv = ic.R2R(2, 2, 2)
    good = t.equivariance_error(conv, 2, "regular", "regular")
    orig = t.rotation_group

    def flipped(r):
        g = orig(r)
        return g._replace(gauge=(-g.gauge) % 6)

    t.rotation_group = flipped
    t._rotation_tables.cache_clear()
    try:
        bad = t.equivariance_error(conv, 2, "regular", "regular")
    finally:
        t.rotation_group = orig
        t._rotation_tables.cache_clear()
    assert good < 1e-12 and bad > 1e-2


# ---- acceptance: rotations computed here from vertex positions only -------------------------------------------
def _axis_rotation(axis, angle):
    x, y, z = axis / np.linalg.norm(axis)
    c, s = np.cos(angle), np.sin(angle)
    K = np.array([[0, -z, y], [z, 0, -x], [-y, x, 0]])
    return c * np.eye(3) + s * K + (1 - c) * np.outer((x, y, z), (x, y, z))


def _independent_group(V):
    """Closure of a 72° turn about the north pole and a 120° turn about a face centre of the grid."""
    import icosphere

    F = icosphere.icosphere(0)[1]
    V0 = icosphere.icosphere(0)[0]
    face_centre = V0[F[0]].mean(0)
    gens = [_axis_rotation(V[-2], 2 * np.pi / 5), _axis_rotation(face_centre, 2 * np.pi / 3)]
    group, frontier = [np.eye(3)], [np.eye(3)]
    while frontier:
        new = []
        for M in frontier:
            for G in gens:
                P = G @ M
                if all(np.abs(P - Q).max() > 1e-6 for Q in group):
                    group.append(P)
                    new.append(P)
        frontier = new
    return group


@pytest.mark.parametrize("r", [2, 3])
@pytest.mark.parametrize("vertex_mode", ["zero", "mean"])
def test_acceptance_model_with_independent_rotations(r, vertex_mode):
    """S2R -> R2R -> IcoPool -> R2R -> IcoUpsample -> R2S, scalar in / out, pentagons excluded."""
    import icosphere

    torch.manual_seed(1)
    V, _ = icosphere.icosphere(r)
    n_pix = len(V) - 2
    net = nn.Sequential(ic.S2R(2, 4, r, vertex_mode=vertex_mode), nn.ReLU(), ic.R2R(4, 4, r, vertex_mode=vertex_mode),
                        ic.IcoPool(r, "regular", vertex_mode=vertex_mode), nn.ReLU(),
                        ic.R2R(4, 4, r - 1, vertex_mode=vertex_mode), ic.IcoUpsample(r - 1, "regular", vertex_mode),
                        ic.R2S(4, 3, r, vertex_mode=vertex_mode)).double()
    group = _independent_group(V)
    assert len(group) == 60
    x = torch.randn(2, 2, n_pix, dtype=torch.float64)
    shape = (2, 2, 1, *icosphere.atlas_shape(r))
    keep = torch.ones(n_pix, dtype=torch.bool)
    keep[[c * 2**r * 2 ** (r + 1) + w for c in range(5) for w in (0, 2**r)]] = False  # the 10 pentagons
    srcs = []
    for Rm in group:  # x_g(p) = x(R p): the vertex nearest to R·V[p]
        d = np.linalg.norm((V @ Rm.T)[:, None, :] - V[None, :, :], axis=-1)
        perm = d.argmin(1)
        assert d[np.arange(len(V)), perm].max() < 1e-6
        srcs.append(torch.tensor(perm[:n_pix]))
    with torch.no_grad():
        y = net(x.reshape(shape)).reshape(2, 3, n_pix)
        xg = torch.cat([torch.where(s < n_pix, x[..., s.clamp(max=n_pix - 1)], 0.0) for s in srcs])  # poles: 0
        yg = net(xg.reshape(len(srcs) * 2, *shape[1:])).reshape(len(srcs), 2, 3, n_pix)
        worst = 0.0
        for k, src in enumerate(srcs):
            ok = keep & (src < n_pix)
            worst = max(worst, (yg[k][..., ok] - y[..., src[ok]]).abs().max().item())
        assert worst / y[..., keep].abs().max().item() < 1e-10


def test_torch_compile_small_model():
    """One small model under torch.compile (inductor, fullgraph): same values, still equivariant."""
    from icoconv.testing import rotate

    torch.manual_seed(0)
    net = nn.Sequential(ic.S2R(2, 2, 2, vertex_mode="mean"), nn.ReLU(), ic.R2S(2, 1, 2))
    x = torch.randn(2, 2, 1, 5, 4, 8)
    try:
        compiled = torch.compile(net, fullgraph=True, dynamic=False)
        y = compiled(x)
    except Exception as e:  # no working compiler toolchain: not this package's failure
        pytest.skip(f"torch.compile unavailable here: {type(e).__name__}: {e}"[:200])
    assert torch.allclose(y, net(x), atol=1e-5)
    for g in (7, 31):  # same shapes: no recompilation
        yg = compiled(rotate(x, g, 2, "scalar"))
        d = (yg - rotate(y, g, 2, "scalar"))[..., ic.testing.non_vertex_mask(2)]
        assert d.abs().max() <= 1e-5 * y.abs().max()
