"""icoconv.testing: rotate is the geometric rotation, a group action; the checkers validate input."""

import numpy as np
import pytest
import torch

import icoconv as ic
import icosphere
from icoconv.testing import assert_equivariant, equivariance_error, non_vertex_mask, rotate


@pytest.mark.parametrize("r", [1, 3])
def test_scalar_rotate_is_the_geometric_rotation(r):
    """Rotating the vertex-position field gives R_g applied to the positions: x_g(p) = x(R_g p)."""
    V, _ = icosphere.icosphere(r)
    grp = icosphere.rotation_group(r)
    x = torch.tensor(V[:-2].T.reshape(1, 3, 1, *icosphere.atlas_shape(r)).copy())
    m = non_vertex_mask(r)
    for g in (1, 17, 59):
        y = rotate(x, g, r, "scalar")[0, :, 0]
        ref = torch.tensor((V[:-2] @ grp.matrices[g].T).T.reshape(3, *icosphere.atlas_shape(r)).copy())
        assert torch.allclose(y[:, m], ref[:, m], atol=1e-12)


def test_regular_rotate_is_a_group_action():
    """rotate(rotate(x, a), b) == rotate(x, a∘b) with R_{a∘b} = R_a R_b (pullbacks compose that way)."""
    r = 2
    M = icosphere.rotation_group(r).matrices
    x = torch.randn(1, 2, 6, 5, 4, 8, dtype=torch.float64)
    m = non_vertex_mask(r)
    for a, b in ((3, 11), (20, 45)):
        ab = int(np.argmin([np.abs(M[a] @ M[b] - Q).max() for Q in M]))
        lhs = rotate(rotate(x, a, r, "regular"), b, r, "regular")
        assert torch.allclose(lhs[..., m], rotate(x, ab, r, "regular")[..., m], atol=1e-14)


def test_equivariance_error_leaves_module_alone():
    conv = ic.R2R(2, 2, 2)
    before = conv.weight.detach().clone()
    assert equivariance_error(conv, 2, "regular", "regular", n_rotations=3) < 1e-12
    assert conv.weight.dtype == torch.float32 and torch.equal(conv.weight, before)


def test_float32_tolerance_passes():
    torch.manual_seed(0)
    net = torch.nn.Sequential(ic.S2R(2, 8, 3), torch.nn.ReLU(), ic.R2R(8, 8, 3), ic.R2S(8, 2, 3))
    err = assert_equivariant(net, 3, "scalar", "scalar", dtype=torch.float32, n_rotations=20)
    assert 0 < err < 1e-5


def test_validation():
    x = torch.zeros(1, 1, 6, 5, 4, 8)
    with pytest.raises(ValueError, match="g must be"):
        rotate(x, 60, 2, "regular")
    with pytest.raises(ValueError, match="x must be"):
        rotate(x, 1, 2, "scalar")
    with pytest.raises(ValueError, match="n_rotations"):
        equivariance_error(ic.R2R(1, 1, 2), 2, "regular", "regular", n_rotations=61)
    with pytest.raises(TypeError, match="module"):
        equivariance_error(lambda t: t, 2, "regular", "regular", in_channels=1)
    with pytest.raises(ValueError, match="in_channels"):
        equivariance_error(torch.nn.ReLU(), 2, "regular", "regular")
