"""to_atlas / from_atlas: round trips, pole rule, validation."""

import pytest
import torch

import icosphere
from icoconv import from_atlas, to_atlas


@pytest.mark.parametrize("r", [1, 2, 3])
def test_round_trip_scalar_keeps_pixels_and_rebuilds_poles(r):
    nv = icosphere.n_vertices(r)
    v = torch.randn(2, 3, nv, dtype=torch.float64)
    a = to_atlas(v, r)
    assert a.shape == (2, 3, 1, *icosphere.atlas_shape(r))
    back = from_atlas(a, r)
    assert torch.equal(back[..., :-2], v[..., :-2])
    ring = icosphere.neighbors(r)[-2:, :5]
    assert torch.allclose(back[..., -2:], v[..., torch.tensor(ring)].mean(-1))
    # an exact identity once the poles already obey the rule
    assert torch.equal(from_atlas(to_atlas(back, r), r), back)


def test_to_atlas_is_vertex_order():
    V, _ = icosphere.icosphere(2)
    a = to_atlas(torch.tensor(V.T[None].copy()), 2)  # (1, 3, 1, 5, 4, 8)
    P = icosphere.pixel_to_vertex(2)
    assert torch.equal(a[0, :, 0], torch.tensor(V[P].transpose(3, 0, 1, 2).copy()))


def test_from_atlas_regular_takes_orientation_mean_first():
    x = torch.randn(1, 2, 6, 5, 4, 8, dtype=torch.float64)
    assert torch.allclose(from_atlas(x, 2), from_atlas(x.mean(2, keepdim=True), 2))


def test_validation():
    with pytest.raises(ValueError, match="x must be"):
        to_atlas(torch.zeros(1, 3, 161), 2)
    with pytest.raises(ValueError, match="x must be"):
        to_atlas(torch.zeros(3, 162), 2)
    with pytest.raises(TypeError, match="x must be a torch.Tensor"):
        to_atlas([0.0] * 162, 2)
    with pytest.raises(ValueError, match="x must be"):
        from_atlas(torch.zeros(1, 3, 1, 5, 4, 8), 3)
    with pytest.raises(ValueError, match="x must be"):
        from_atlas(torch.zeros(1, 3, 2, 5, 4, 8), 2)
    with pytest.raises(TypeError, match="x must be a floating-point"):
        from_atlas(torch.zeros(1, 3, 1, 5, 4, 8, dtype=torch.long), 2)
    with pytest.raises(TypeError, match="r must be an int"):
        to_atlas(torch.zeros(1, 3, 162), 2.0)
