"""The render's camera: fitted to the mesh's principal axes, everything in view, one camera for a row of panels;
the error panel's colours and label as a fraction of the bounding-box diagonal."""

import numpy as np
import pytest

import icosphere
from imd_cli import _render
from imd_cli._render import BOTTOM_BAND, ERROR_LABEL, TOP_BAND, error_panel, fit_camera, principal_axes


def _ellipsoid(scale, level=3):
    V, F = icosphere.icosphere(level)
    return np.asarray(V) * np.asarray(scale, dtype=float), np.asarray(F)


def _band(cam, V):
    """Panel coordinates of V as fractions of the panel (0 = left / bottom, 1 = right / top)."""
    Q = cam.project(V)
    return 0.5 * (Q[:, 0] + 1), 0.5 * (Q[:, 1] + 1)


def test_principal_axes_of_an_ellipsoid_are_its_axes_largest_first():
    V, F = _ellipsoid((4.0, 1.5, 1.0))
    c, sd, axes = principal_axes(V + [1.0, 2.0, 3.0], F)
    np.testing.assert_allclose(c, [1.0, 2.0, 3.0], atol=1e-12)
    assert sd[0] > sd[1] > sd[2] > 0
    np.testing.assert_allclose(np.abs(axes), np.eye(3), atol=1e-4)  # the icosphere is not quite symmetric
    assert np.linalg.det(axes) == pytest.approx(1.0)  # a right-handed frame, signs fixed


def test_an_ellipsoid_lying_along_x_is_seen_with_its_long_axis_across_the_panel():
    V, F = _ellipsoid((4.0, 1.5, 1.0))
    cam = fit_camera([(V, F)])
    assert cam.right @ [1.0, 0.0, 0.0] > 0.85  # the long axis runs across, little foreshortened (30° azimuth)
    assert cam.up @ [0.0, 1.0, 0.0] > 0.9  # the file's up is up
    assert -cam.forward @ [0.0, 0.0, 1.0] > 0.7  # from the front: along the smallest axis, turned by 30° and 20°
    x, y = _band(cam, V)
    assert np.ptp(x) > 2.0 * np.ptp(y)  # the long axis is the picture's long side
    # every vertex in view, clear of the title band above and the colour-bar band below, and the shape fills
    # the panel's width (the limit here)
    assert x.min() > 0 and x.max() < 1 and y.min() >= BOTTOM_BAND - 1e-12 and y.max() <= 1 - TOP_BAND + 1e-12
    assert np.ptp(x) > 0.9


@pytest.mark.parametrize("scale, up, toward", [
    ((1.0, 3.0, 0.5), (0, 1, 0), (0, 0, 1)),  # y-up, thin along z: seen from +z, +x to the right
    ((3.0, 0.5, 1.0), (0, 0, 1), (0, -1, 0)),  # thin along y: z is up, seen from -y (+x to the right)
    ((0.5, 3.0, 1.0), (0, 1, 0), (1, 0, 0)),  # y-up, thin along x: x cannot point right, seen from +x
])
def test_the_signs_follow_the_files_axes(scale, up, toward):
    V, F = _ellipsoid(scale)
    cam = fit_camera([(V, F)])
    assert cam.up @ up > 0.9 and -cam.forward @ toward > 0.7
    # a copy with its coordinates negated (the same file axes, the shape turned round) is seen the same way
    cam2 = fit_camera([(-V, F[:, ::-1])])
    assert cam2.up @ up > 0.9 and -cam2.forward @ toward > 0.7


def test_moved_and_scaled_shapes_get_the_same_picture():
    V, F = _ellipsoid((2.0, 1.2, 0.7))
    R = np.linalg.qr(np.random.default_rng(0).normal(size=(3, 3)))[0]
    V = V @ R.T  # not axis-aligned
    a = fit_camera([(V, F)])
    b = fit_camera([(1e-3 * V + [5.0, -2.0, 7.0], F)])
    np.testing.assert_allclose(a.project(V)[:, :2], b.project(1e-3 * V + [5.0, -2.0, 7.0])[:, :2], atol=1e-9)


def test_one_camera_frames_every_mesh_of_the_row():
    V, F = _ellipsoid((2.0, 1.0, 1.0))
    big = 1.5 * V + [0.5, 0.0, 0.0]
    cam = fit_camera([(V, F), (big, F)])
    for W in (V, big):
        x, y = _band(cam, W)
        assert x.min() > 0 and x.max() < 1 and y.min() >= BOTTOM_BAND - 1e-12 and y.max() <= 1 - TOP_BAND + 1e-12


def test_render_uses_one_camera_per_row_for_every_panel(tmp_path, monkeypatch):
    seen = {}

    def capture(path, grid, size, cameras):
        seen["cameras"] = cameras
        raise RuntimeError("no EGL here")  # and let the fallback draw the picture

    monkeypatch.setattr(_render, "_pyvista", capture)
    V, F = _ellipsoid((3.0, 1.0, 0.5), level=2)
    rows = [[{"title": "", "V": V, "F": F}, {"title": "", "V": V, "F": F}], [{"title": "x", "V": 2 * V, "F": F}]]
    out = tmp_path / "g.png"
    assert _render.render_grid(out, rows, size=120) == "matplotlib"
    cams = seen["cameras"]
    assert len(cams) == 2 and cams[1].half_height == pytest.approx(2 * cams[0].half_height)
    import matplotlib.image as mpimg

    img = mpimg.imread(out)[:120]  # the first row: the same mesh under the same camera, pixel for pixel
    assert np.ptp(img[..., :3]) > 0.2
    np.testing.assert_array_equal(img[:, :120], img[:, 120:240])
    with pytest.raises(ValueError, match="one camera per row"):
        _render.render_grid(out, rows, cameras=cams[:1])


def test_pyvista_panels_under_one_camera_look_alike(tmp_path):
    pytest.importorskip("pyvista")
    V, F = _ellipsoid((3.0, 1.0, 0.5), level=2)
    out = tmp_path / "p.png"
    if _render.render(out, [{"title": "", "V": V, "F": F}, {"title": "", "V": V, "F": F}], size=160) != "pyvista":
        pytest.skip("pyvista cannot render here")
    import matplotlib.image as mpimg

    img = mpimg.imread(out)
    left, right = img[:, :160, :3], img[:, 160:320, :3]
    assert np.ptp(left) > 0.2 and np.abs(left - right).mean() < 0.01


def test_the_error_panel_is_a_percentage_of_the_bbox_diagonal_and_says_so():
    V, F = _ellipsoid((3.0, 4.0, 12.0), level=1)
    diag = np.linalg.norm(V.max(axis=0) - V.min(axis=0))
    err = np.linspace(0.0, 0.26, len(V))
    p = error_panel("error vs ground truth", V + 0.1, F, err, V)  # the reference's diagonal, not the panel's
    assert p["scalar_title"] == ERROR_LABEL == "vertex error, % of bbox diagonal"
    np.testing.assert_allclose(p["scalars"], 100 * err / diag)
    assert p["clim"][0] == 0 and p["clim"][1] == pytest.approx(np.percentile(100 * err / diag, 99))
    assert error_panel("e", V, F, np.zeros(len(V)), V)["clim"] == (0.0, 1.0)  # no error: still a range


@pytest.mark.parametrize("hi, fmt", [(0.68, "%.2f"), (3.2, "%.1f"), (45.0, "%.0f"), (1e-5, "%.1e"), (0.0, "%.1e")])
def test_colour_bar_labels_have_two_significant_digits(hi, fmt):
    assert _render._fmt((0.0, hi)) == fmt
