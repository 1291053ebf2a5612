"""IcoUpsample against the hex-linear formula written out per pixel, its gradient, and ``fix_output``."""

import pytest
import torch

import icoconv as ic
from icoconv.testing import non_vertex_mask


def _slow_upsample(P: torch.Tensor) -> torch.Tensor:
    """Fine pixel by fine pixel from the padded coarse charts ``(B, 5, C, R, H+2, W+2)``."""
    H, W = P.shape[-2] - 2, P.shape[-1] - 2
    y = P.new_zeros(*P.shape[:4], 2 * H, 2 * W)
    for h in range(H):
        for w in range(W):
            c = P[..., 1 + h, 1 + w]
            y[..., 2 * h, 2 * w] = c
            y[..., 2 * h, 2 * w + 1] = 0.5 * (c + P[..., 1 + h, 2 + w])
            y[..., 2 * h + 1, 2 * w] = 0.5 * (c + P[..., 2 + h, 1 + w])
            y[..., 2 * h + 1, 2 * w + 1] = 0.5 * (c + P[..., 2 + h, 2 + w])
    return y.permute(0, 2, 3, 1, 4, 5)  # (B, C, R, 5, 2H, 2W)


@pytest.mark.parametrize("vertex_mode", ["zero", "mean"])
@pytest.mark.parametrize("kind", ["regular", "scalar"])
def test_values_equal_the_per_pixel_formula(vertex_mode, kind):
    torch.manual_seed(0)
    R = 6 if kind == "regular" else 1
    up = ic.IcoUpsample(2, kind, vertex_mode)
    x = torch.randn(2, 3, R, 5, 4, 8, dtype=torch.float64)
    ref = _slow_upsample(up.pad.padded(x))
    raw = ic.IcoUpsample(2, kind, vertex_mode, fix_output=False)(x)
    assert torch.equal(raw, ref)  # the same arithmetic: bit for bit
    fixed = up(x)
    keep = non_vertex_mask(3)
    assert torch.equal(fixed[..., keep], ref[..., keep])  # the policy changes only the 10 pentagons
    assert torch.equal(fixed, ic.VertexFix(3, vertex_mode)(ref))


@pytest.mark.parametrize("vertex_mode", ["zero", "mean"])
@pytest.mark.parametrize("fix_output", [True, False])
def test_gradcheck(vertex_mode, fix_output):
    torch.manual_seed(0)
    up = ic.IcoUpsample(1, "regular", vertex_mode, fix_output=fix_output)
    x = torch.randn(1, 2, 6, 5, 2, 4, dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(up, (x,))


def test_fix_output_validation_and_repr():
    with pytest.raises(TypeError, match="fix_output"):
        ic.IcoUpsample(2, "regular", fix_output=1)
    assert "fix_output=False" in repr(ic.IcoUpsample(2, "regular", fix_output=False))
    assert "fix_output" not in repr(ic.IcoUpsample(2, "regular"))
