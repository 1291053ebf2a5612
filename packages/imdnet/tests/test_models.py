"""IMD-Net: parameter counts of the paper, exact equivariance, translation/scale invariance, shapes."""

import pytest
import torch

import icosphere
from imdnet.models import IMDNet


def test_paper_parameter_counts():
    # notes §10: 924,150 conv weights + 543 biases + 800 BN + 87 (equivariant 1×1 R2S head) = 925,580 ≈ 926K
    cunet = IMDNet(r=6).n_parameters()
    unet = IMDNet(r=6, arch="unet").n_parameters()
    assert abs(cunet - 926_000) / 926_000 < 0.01 and cunet == 925_580
    assert abs(unet - 1_370_000) / 1_370_000 < 0.01 and unet == 1_373_637
    # the compressed U-net saves about a third of the U-net's parameters (paper: "about 33 %")
    assert 0.30 < 1 - cunet / unet < 0.36


@pytest.mark.parametrize("arch", ["cunet", "unet", "ae", "convnet"])
def test_shapes_and_identity_at_init(arch):
    net = IMDNet(r=3, widths=(4, 6, 8), arch=arch)
    V, _ = icosphere.icosphere(3)
    x = torch.tensor(V)[None].float().repeat(2, 1, 1) + 0.01 * torch.randn(2, len(V), 3)
    y = net(x)
    assert y.shape == x.shape
    torch.testing.assert_close(y, x)  # zero-initialised head: the untrained model is the identity
    assert net.config()["arch"] == arch


def _randomised(net, seed=0):
    g = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for p in net.parameters():
            p.copy_(torch.randn(p.shape, generator=g, dtype=p.dtype) * 0.3)
        for m in net.modules():
            if hasattr(m, "running_mean") and m.running_mean is not None:
                m.running_mean.copy_(torch.randn(m.running_mean.shape, generator=g, dtype=m.running_mean.dtype) * .1)
                m.running_var.copy_(torch.rand(m.running_var.shape, generator=g, dtype=m.running_var.dtype) + .5)
    return net


@pytest.mark.parametrize("arch", ["cunet", "unet"])
@pytest.mark.parametrize("train_mode", [False, True])
def test_whole_network_is_equivariant_under_the_60_grid_rotations(arch, train_mode):
    """Rotating the sphere domain (a vertex permutation) permutes the output the same way, float64."""
    r = 3
    net = _randomised(IMDNet(r=r, widths=(4, 5, 6), arch=arch).double()).train(train_mode)
    group = icosphere.rotation_group(r)
    V, _ = icosphere.icosphere(r)
    g = torch.Generator().manual_seed(1)
    x = torch.tensor(V)[None] * (1 + 0.1 * torch.randn(1, len(V), 1, generator=g, dtype=torch.float64))
    y = net(x)
    assert (y - x).abs().max() > 1e-3  # the network does something
    perm = torch.as_tensor(group.perm)  # (60, N_v)
    # one batch of all 60 rotated inputs: train-mode batch statistics of permuted copies equal those of one
    worst = (net(x[0][perm]) - y[0][perm]).abs().max().item()
    assert worst < 1e-10 * y.abs().max().item(), worst


@pytest.mark.parametrize("arch", ["cunet", "unet", "convnet"])
@pytest.mark.parametrize("train_mode", [False, True])
def test_skipped_pentagon_policies_change_nothing(arch, train_mode):
    """Only the head fixes its output pentagons: the same outputs and gradients as with every layer fixing its own."""
    import icoconv

    r = 3
    net = _randomised(IMDNet(r=r, widths=(4, 5, 6), arch=arch).double()).train(train_mode)
    skipped = [m for m in net.modules() if isinstance(m, (icoconv.IcoConv, icoconv.IcoUpsample)) and not m.fix_output]
    assert len(skipped) > 0 and net.head.fix_output
    V, _ = icosphere.icosphere(r)
    x = torch.tensor(V)[None].repeat(2, 1, 1) * (1 + 0.1 * torch.randn(2, len(V), 1, dtype=torch.float64))
    outs = []
    for fix in (False, True):
        for m in skipped:
            m.fix_output = fix
        net.zero_grad()
        y = net(x)
        y.square().sum().backward()
        outs.append((y.detach(), [p.grad.clone() for p in net.parameters()]))
    (y0, g0), (y1, g1) = outs
    torch.testing.assert_close(y0, y1, rtol=1e-12, atol=1e-12)
    scale = max(g.abs().max().item() for g in g1)  # conv biases before a norm have a zero gradient: rounding
    for a, b in zip(g0, g1):
        torch.testing.assert_close(a, b, rtol=1e-9, atol=1e-12 * scale)
    for m in skipped + [net.head]:  # negative control: without the head's policy the pentagons change
        m.fix_output = False
    assert (net(x) - y1).abs().max() > 1e-9


def test_invariant_to_translation_and_uniform_scale():
    r = 2
    net = _randomised(IMDNet(r=r, widths=(4, 6)).double()).eval()
    V, _ = icosphere.icosphere(r)
    x = torch.tensor(V)[None] * torch.tensor([1.5, 1.0, 0.7], dtype=torch.float64)
    y = net(x)
    t = torch.tensor([3.0, -2.0, 10.0], dtype=torch.float64)
    for s in (0.001, 1.0, 250.0):
        torch.testing.assert_close(net(s * x + t), s * y + t, rtol=1e-10, atol=1e-10 * s)


def test_float32_equivariance_loose():
    r = 3
    net = _randomised(IMDNet(r=r, widths=(4, 6))).eval()
    group = icosphere.rotation_group(r)
    V, _ = icosphere.icosphere(r)
    x = torch.tensor(V, dtype=torch.float32)[None] * 1.3
    y = net(x)
    p = torch.as_tensor(group.perm[17])
    torch.testing.assert_close(net(x[:, p]), y[:, p], rtol=1e-5, atol=1e-5 * y.abs().max().item())


@pytest.mark.parametrize("kwargs, match", [
    ({"arch": "resnet"}, "arch"),
    ({"r": 2, "widths": (4, 5, 6, 7)}, "too small"),
    ({"widths": (4, 0)}, "positive"),
    ({"widths": (4, 2.5)}, "positive integers"),
    ({"widths": "4,6"}, "positive integers"),
    ({"in_channels": 2}, "in_channels"),
])
def test_bad_configs(kwargs, match):
    args = {"r": 3, "widths": (4, 6), **kwargs}
    with pytest.raises(ValueError, match=match):
        IMDNet(**args)


def test_the_removed_features_option_is_no_argument():
    """``features="laplacian"`` was tried and removed (docs/experiments.md); model files that record
    ``features="positions"`` still load (imdnet.checkpoint; test_training.py)."""
    with pytest.raises(TypeError, match="features"):
        IMDNet(r=2, widths=(4, 6), features="positions")
    assert "features" not in IMDNet(r=2, widths=(4, 6)).config()


def test_bad_input_shape():
    net = IMDNet(r=2, widths=(4, 6))
    with pytest.raises(ValueError, match=r"\(B, 162, 3\)"):
        net(torch.zeros(1, 160, 3))
    with pytest.raises(TypeError):
        net([[0.0, 0.0, 0.0]])
