"""IcoBatchNorm / IcoLayerNorm / OrientationPool against direct formulas."""

import pytest
import torch

import icoconv as ic
from icoconv.testing import non_vertex_mask


def test_batchnorm_statistics_skip_pentagons_and_share_orientations():
    torch.manual_seed(0)
    bn = ic.IcoBatchNorm(3, "regular", momentum=0.5).double()
    with torch.no_grad():
        bn.weight.uniform_(0.5, 2)
        bn.bias.normal_()
    x = torch.randn(4, 3, 6, 5, 4, 8, dtype=torch.float64) * 3 + 1
    y = bn(x)
    m = non_vertex_mask(2)
    v = x[..., m].transpose(0, 1).reshape(3, -1)  # per feature: batch × orientations × non-pentagon pixels
    mean, var = v.mean(1), v.var(1, unbiased=False)
    ref = (x - mean.view(1, 3, 1, 1, 1, 1)) / torch.sqrt(var.view(1, 3, 1, 1, 1, 1) + bn.eps)
    ref = ref * bn.weight.view(1, 3, 1, 1, 1, 1) + bn.bias.view(1, 3, 1, 1, 1, 1)
    assert torch.allclose(y, ref, atol=1e-12)
    assert torch.allclose(bn.running_mean, 0.5 * mean)
    assert torch.allclose(bn.running_var, 0.5 + 0.5 * v.var(1, unbiased=True))
    assert int(bn.num_batches_tracked) == 1
    bn.eval()
    ref_eval = (x - bn.running_mean.view(1, 3, 1, 1, 1, 1)) / torch.sqrt(bn.running_var.view(1, 3, 1, 1, 1, 1) + bn.eps)
    ref_eval = ref_eval * bn.weight.view(1, 3, 1, 1, 1, 1) + bn.bias.view(1, 3, 1, 1, 1, 1)
    assert torch.allclose(bn(x), ref_eval, atol=1e-12)
    assert sum(p.numel() for p in bn.parameters()) == 6


def _batchnorm_by_autograd(x, weight, bias, eps, relu):
    """Training-mode IcoBatchNorm written out with autograd: the reference for the closed-form backward."""
    m = non_vertex_mask(x.shape[-2].bit_length() - 1)
    v = x[..., m].transpose(0, 1).reshape(x.shape[1], -1)
    mean, var = v.mean(1), v.var(1, unbiased=False)
    shape = (1, -1, 1, 1, 1, 1)
    y = (x - mean.view(shape)) / torch.sqrt(var.view(shape) + eps)
    if weight is not None:
        y = y * weight.view(shape) + bias.view(shape)
    return y.relu() if relu else y


@pytest.mark.parametrize("relu", [False, True])
@pytest.mark.parametrize("affine", [True, False])
@pytest.mark.parametrize("kind", ["regular", "scalar"])
def test_batchnorm_training_backward_equals_autograd(relu, affine, kind):
    """Values and gradients (input, γ, β) against autograd through the formula, pentagons included, float64."""
    torch.manual_seed(0)
    R = 6 if kind == "regular" else 1
    bn = ic.IcoBatchNorm(3, kind, affine=affine, fuse_relu=relu).double()
    if affine:
        with torch.no_grad():
            bn.weight.uniform_(0.5, 2)
            bn.bias.normal_()
    x = (torch.randn(2, 3, R, 5, 4, 8, dtype=torch.float64) * 3 + 1).requires_grad_()
    # the chart-major layout that IcoConv returns, and a plain contiguous one
    for xin in (x, x.permute(0, 3, 1, 2, 4, 5).contiguous().permute(0, 2, 3, 1, 4, 5)):
        g = torch.randn(x.shape, dtype=torch.float64)
        y = bn(xin)
        params = [x] + ([bn.weight, bn.bias] if affine else [])
        got = torch.autograd.grad(y, params, g)
        ref_y = _batchnorm_by_autograd(x, bn.weight, bn.bias, bn.eps, relu)
        ref = torch.autograd.grad(ref_y, params, g)
        torch.testing.assert_close(y, ref_y, rtol=1e-12, atol=1e-12)
        for a, b in zip(got, ref):
            torch.testing.assert_close(a, b, rtol=1e-10, atol=1e-10)


def test_batchnorm_training_gradcheck():
    torch.manual_seed(0)
    bn = ic.IcoBatchNorm(2, "regular", fuse_relu=True).double()
    with torch.no_grad():
        bn.weight.uniform_(0.5, 2)
        bn.bias.normal_()
    x = torch.randn(2, 2, 6, 5, 2, 4, dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(lambda t, w, b: ic.norm._TrainBatchNorm.apply(t, w, b, 1e-5, True)[0],
                                    (x, bn.weight, bn.bias))


def test_fused_relu_in_eval_mode():
    torch.manual_seed(0)
    bn = ic.IcoBatchNorm(3, "regular", fuse_relu=True)
    bn(torch.randn(2, 3, 6, 5, 4, 8))
    plain = ic.IcoBatchNorm(3, "regular")
    plain.load_state_dict(bn.state_dict())
    x = torch.randn(2, 3, 6, 5, 4, 8)
    assert torch.equal(bn.eval()(x), plain.eval()(x).relu())
    assert "fuse_relu=True" in repr(bn)


def test_layernorm_per_pixel():
    torch.manual_seed(0)
    ln = ic.IcoLayerNorm(3, "regular").double()
    x = torch.randn(2, 3, 6, 5, 4, 8, dtype=torch.float64)
    y = ln(x)
    assert torch.allclose(y.mean(dim=(1, 2)), torch.zeros(2, 5, 4, 8, dtype=torch.float64), atol=1e-12)
    assert torch.allclose(y.var(dim=(1, 2), unbiased=False), torch.ones(2, 5, 4, 8, dtype=torch.float64), atol=1e-4)


def test_orientation_pool():
    x = torch.randn(2, 3, 6, 5, 4, 8)
    assert torch.equal(ic.OrientationPool("max")(x), x.amax(2, keepdim=True))
    assert torch.allclose(ic.OrientationPool("mean")(x), x.mean(2, keepdim=True))


def test_validation():
    with pytest.raises(ValueError, match="channels"):
        ic.IcoBatchNorm(0)
    with pytest.raises(ValueError, match="kind"):
        ic.IcoLayerNorm(3, "vector")
    with pytest.raises(TypeError, match="fuse_relu"):
        ic.IcoBatchNorm(3, fuse_relu=1)
    with pytest.raises(ValueError, match="x must be"):
        ic.IcoBatchNorm(3, "regular")(torch.zeros(2, 3, 1, 5, 4, 8))
    with pytest.raises(ValueError, match="x must be"):
        ic.IcoLayerNorm(3, "scalar")(torch.zeros(2, 4, 1, 5, 4, 8))
    with pytest.raises(ValueError, match="reduce"):
        ic.OrientationPool("sum")
    with pytest.raises(ValueError, match="reduce"):
        ic.IcoPool(2, "regular", "sum")
    with pytest.raises(ValueError, match="r must be"):
        ic.IcoPool(1, "regular")
    with pytest.raises(ValueError, match="x must be"):
        ic.IcoUpsample(2, "regular")(torch.zeros(1, 1, 6, 5, 8, 16))
