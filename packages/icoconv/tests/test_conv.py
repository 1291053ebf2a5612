"""IcoConv: kernel expansion against a slow loop from the rotation definition, counts, init, gradients."""

import math

import numpy as np
import pytest
import torch

from icoconv import R2R, R2S, S2R, S2S, IcoConv, VertexFix
from icoconv.testing import non_vertex_mask

KINDS = [("scalar", "scalar"), ("scalar", "regular"), ("regular", "regular"), ("regular", "scalar")]


# ---- slow reference: build every dense filter by rotating planar tap positions -----------------------------
def _tap_positions():
    """Planar position (x, y) of each 3×3 tap p = 3(dh+1) + (dw+1), h up: x = dw - dh/2, y = √3/2·dh."""
    return {3 * (dh + 1) + (dw + 1): np.array([dw - dh / 2, math.sqrt(3) / 2 * dh])
            for dh in (-1, 0, 1) for dw in (-1, 0, 1)}


def _rotate_filter(K, steps):
    """Rotate a 3×3 hex filter (9 taps) by -60°·steps: K'(x) = K(R(+60°·steps) x)."""
    pos = _tap_positions()
    a = math.radians(60 * steps)
    Rm = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
    out = np.zeros(9)
    for p, x in pos.items():
        if abs(K[p]) == 0 and np.linalg.norm(x) > 1.5:
            continue
        y = Rm @ x
        src = [q for q, z in pos.items() if np.linalg.norm(z - y) < 1e-9]
        if np.linalg.norm(x) < 1.01:  # live taps (centre and ring) map onto live taps
            assert len(src) == 1
            out[p] = K[src[0]]
    return out


def _base_filter(w7):
    """Orientation-0 filter: w7[0] at the centre, w7[1 + d] at the tap at angle 60°·d (counter-clockwise)."""
    K = np.zeros(9)
    for p, x in _tap_positions().items():
        n = np.linalg.norm(x)
        if n < 1e-9:
            K[p] = w7[0]
        elif abs(n - 1) < 1e-9:
            d = round(math.degrees(math.atan2(x[1], x[0])) / 60) % 6
            K[p] = w7[1 + d]
    return K


def _slow_kernel(conv):
    W = conv.weight.detach().double().numpy()
    O, I = W.shape[:2]
    k3 = conv.kernel_size == 3
    kinds = (conv.in_kind, conv.out_kind)
    Ri, Ro = conv.r_in_orient, conv.r_out_orient
    K = np.zeros((O, Ro, I, Ri, 9 if k3 else 1))
    for o in range(O):
        for i in range(I):
            w = W[o, i]
            for j in range(Ro):
                for s in range(Ri):
                    if not k3:
                        K[o, j, i, s, 0] = w[(s - j) % 6] if kinds == ("regular", "regular") else w[0]
                    elif kinds == ("scalar", "scalar"):
                        K[o, j, i, s] = _base_filter([w[0]] + [w[1]] * 6)
                    elif kinds == ("scalar", "regular"):
                        K[o, j, i, s] = _rotate_filter(_base_filter(w), j)
                    elif kinds == ("regular", "regular"):  # rotate the filter and cycle its input orientations
                        blk = w[7 * ((s - j) % 6) : 7 * ((s - j) % 6) + 7]
                        K[o, j, i, s] = _rotate_filter(_base_filter(blk), j)
                    else:  # regular -> scalar: K(s) = rot^s K(0), i.e. invariant under rotate-and-cycle
                        K[o, j, i, s] = _rotate_filter(_base_filter(w), s)
    k = 3 if k3 else 1
    return K.reshape(O * Ro, I * Ri, k, k)


@pytest.mark.parametrize("kinds", KINDS)
@pytest.mark.parametrize("k", [3, 1])
def test_kernel_expansion_equals_slow_loop(kinds, k):
    torch.manual_seed(0)
    conv = IcoConv(3, 2, 2, *kinds, kernel_size=k).double()
    assert np.array_equal(conv.kernel().detach().numpy(), _slow_kernel(conv))


def test_r2r_kernel_is_rotate_and_cycle_invariant():
    """Orientation j+1 is orientation j rotated by -60° with the input orientations cycled by one."""
    conv = R2R(2, 2, 1).double()
    K = conv.kernel().detach().numpy().reshape(2, 6, 2, 6, 9)
    for j in range(5):
        for s in range(6):
            rot = np.stack([_rotate_filter(K[o, j, i, s], 1) for o in range(2) for i in range(2)]).reshape(2, 2, 9)
            assert np.array_equal(K[:, j + 1, :, (s + 1) % 6], rot)


def test_zero_taps_and_isotropic_s2s():
    K = S2S(2, 2, 1).kernel().detach().reshape(2, 2, 9)
    assert torch.all(K[..., [2, 6]] == 0)
    ring = K[..., [5, 8, 7, 3, 0, 1]]
    assert torch.equal(ring, ring[..., :1].expand_as(ring))


@pytest.mark.parametrize(("cls", "k", "per_pair"), [(S2R, 3, 7), (R2R, 3, 42), (R2R, 1, 6), (R2S, 3, 7),
                                                   (S2S, 3, 2), (S2R, 1, 1), (R2S, 1, 1)])
def test_parameter_counts(cls, k, per_pair):
    a, b = 5, 4
    n = sum(p.numel() for p in cls(a, b, 2, kernel_size=k).parameters())
    assert n == per_pair * a * b + b
    assert sum(p.numel() for p in cls(a, b, 2, kernel_size=k, bias=False).parameters()) == per_pair * a * b


def test_imdnet_encoder_count():
    """§10 of the design notes: S2R 3->28 and stride-2 R2R 28->44->71->114 = 523,488 weights."""
    layers = [S2R(3, 28, 6, bias=False), R2R(28, 44, 6, stride=2, bias=False),
              R2R(44, 71, 5, stride=2, bias=False), R2R(71, 114, 4, stride=2, bias=False)]
    assert sum(p.numel() for m in layers for p in m.parameters()) == 523_488


def test_tables_are_small_nonpersistent_buffers_and_follow_to():
    conv = R2R(114, 114, 3)
    assert conv.state_dict().keys() == {"weight", "bias"}
    assert conv.table.numel() == 6 * 6 * 9
    assert sum(b.numel() * b.element_size() for b in conv.buffers()) < 64 * 1024
    assert all(b.dtype == torch.int64 for b in conv.buffers())
    conv.to(torch.float64)
    assert all(b.dtype == torch.int64 for b in conv.buffers())  # index tables keep their dtype


def test_he_initialisation_on_live_fan_in():
    torch.manual_seed(0)
    conv = R2R(32, 32, 3)
    assert conv.fan_in == 32 * 6 * 7
    assert abs(conv.weight.std().item() / math.sqrt(2 / conv.fan_in) - 1) < 0.02
    # the response has E[y^2] ≈ 2 E[x^2] (He scaling) away from the zeroed pentagons
    x = torch.randn(2, 32, 6, 5, 8, 16)
    with torch.no_grad():
        y = conv(x) - conv.bias.view(1, -1, 1, 1, 1, 1)
    far = torch.ones(5, 8, 16, dtype=torch.bool)
    far[:, :2, :2] = far[:, :2, 7:10] = far[:, -2:, :2] = far[:, :2, -2:] = False
    assert 1.8 < y[..., far].pow(2).mean().item() < 2.2


@pytest.mark.parametrize("vertex_mode", ["zero", "mean"])
@pytest.mark.parametrize(("kinds", "stride", "k"), [(("scalar", "regular"), 1, 3), (("regular", "regular"), 2, 3),
                                                    (("regular", "scalar"), 1, 3), (("regular", "regular"), 1, 1)])
def test_gradcheck(kinds, stride, k, vertex_mode):
    torch.manual_seed(0)
    r = 2 if stride == 2 else 1
    conv = IcoConv(2, 1, r, *kinds, kernel_size=k, stride=stride, vertex_mode=vertex_mode).double()
    R = 1 if kinds[0] == "scalar" else 6
    x = torch.randn(1, 2, R, 5, 2**r, 2 ** (r + 1), dtype=torch.float64, requires_grad=True)
    def f(x, w, b):
        return torch.func.functional_call(conv, {"weight": w, "bias": b}, (x,))

    assert torch.autograd.gradcheck(f, (x, conv.weight, conv.bias), fast_mode=True)


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64, torch.bfloat16])
def test_dtypes_forward(dtype):
    net = torch.nn.Sequential(S2R(2, 3, 2), R2R(3, 3, 2, stride=2), R2S(3, 1, 1)).to(dtype)
    y = net(torch.randn(2, 2, 1, 5, 4, 8, dtype=dtype))
    assert y.dtype == dtype and y.shape == (2, 1, 1, 5, 2, 4)
    ref = net.double()(torch.zeros(0, 2, 1, 5, 4, 8, dtype=torch.float64))
    assert ref.shape == (0, 1, 1, 5, 2, 4)


@pytest.mark.skipif(not torch.cuda.is_available(), reason="CUDA not available")
def test_cuda_matches_cpu():
    net = torch.nn.Sequential(S2R(2, 3, 3, vertex_mode="mean"), R2R(3, 3, 3, stride=2), R2S(3, 1, 2)).double()
    x = torch.randn(2, 2, 1, 5, 8, 16, dtype=torch.float64)
    y = net(x)
    net.cuda()
    assert all(b.is_cuda for b in net.buffers())
    assert torch.allclose(net(x.cuda()).cpu(), y, atol=1e-12)


def test_validation():
    with pytest.raises(ValueError, match="kernel_size"):
        R2R(2, 2, 2, kernel_size=5)
    with pytest.raises(ValueError, match="stride"):
        R2R(2, 2, 2, stride=3)
    with pytest.raises(ValueError, match="r must be"):
        R2R(2, 2, 1, stride=2)
    with pytest.raises(TypeError, match="in_channels"):
        R2R(2.0, 2, 2)
    with pytest.raises(ValueError, match="out_channels"):
        R2R(2, 0, 2)
    with pytest.raises(ValueError, match="in_kind"):
        IcoConv(2, 2, 2, "vector", "regular")
    with pytest.raises(ValueError, match="vertex_mode"):
        R2R(2, 2, 2, vertex_mode="average")
    with pytest.raises(TypeError, match="bias"):
        R2R(2, 2, 2, bias=1)
    with pytest.raises(TypeError, match="fix_output"):
        R2R(2, 2, 2, fix_output=0)
    conv = R2R(2, 3, 2)
    with pytest.raises(ValueError, match=r"x must be a \(B, 2, 6, 5, 4, 8\)"):
        conv(torch.zeros(1, 2, 1, 5, 4, 8))
    with pytest.raises(ValueError, match="x must be"):
        conv(torch.zeros(1, 3, 6, 5, 4, 8))
    with pytest.raises(ValueError, match="x must be"):
        conv(torch.zeros(1, 2, 6, 5, 8, 16))
    with pytest.raises(TypeError, match="x must be a torch.Tensor"):
        conv(np.zeros((1, 2, 6, 5, 4, 8)))
    with pytest.raises(TypeError, match="floating-point"):
        conv(torch.zeros(1, 2, 6, 5, 4, 8, dtype=torch.int64))


@pytest.mark.parametrize("vertex_mode", ["zero", "mean"])
def test_fix_output_false_skips_only_the_output_policy(vertex_mode):
    """Same weights: the outputs agree off the 10 pentagons, and VertexFix of the raw output is the default."""
    torch.manual_seed(0)
    conv = R2R(2, 3, 2, vertex_mode=vertex_mode).double()
    raw = R2R(2, 3, 2, vertex_mode=vertex_mode, fix_output=False).double()
    raw.load_state_dict(conv.state_dict())
    x = torch.randn(2, 2, 6, 5, 4, 8, dtype=torch.float64)
    y, z = conv(x), raw(x)
    keep = non_vertex_mask(2)
    assert torch.equal(y[..., keep], z[..., keep]) and not torch.equal(y, z)
    assert torch.equal(y, VertexFix(2, vertex_mode)(z))
    assert "fix_output=False" in repr(raw) and "fix_output" not in repr(conv)


def test_gradcheck_full_jacobian_small():
    torch.manual_seed(0)
    conv = S2R(1, 1, 1, vertex_mode="mean").double()
    x = torch.randn(1, 1, 1, 5, 2, 4, dtype=torch.float64, requires_grad=True)

    def f(x, w, b):
        return torch.func.functional_call(conv, {"weight": w, "bias": b}, (x,))

    assert torch.autograd.gradcheck(f, (x, conv.weight, conv.bias))
