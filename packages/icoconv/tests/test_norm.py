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
