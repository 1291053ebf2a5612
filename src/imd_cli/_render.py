"""Offscreen PNG renders of meshes side by side: pyvista (software EGL) with a matplotlib fallback.

Every panel of a row is seen by the same camera, fitted to the row's meshes (:func:`fit_camera`): a
three-quarter view along the first mesh's smallest principal axis, orthographic, framed so that every vertex
of every mesh of the row is in view. Only numpy is imported at module level (pyvista and matplotlib when
rendering).
"""

from __future__ import annotations

import os
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

#: Degrees the view turns from the smallest principal axis to the right (about the panel's up) and then upwards:
#: a three-quarter view, so that depth reads from the shading.
AZIMUTH = 30.0
ELEVATION = 20.0
#: Fractions of a panel's height kept free above the shape (its title) and below it (a colour bar).
TOP_BAND = 0.09
BOTTOM_BAND = 0.17
#: Heights of every panel's title and of the colour bars' labels and titles, as fractions of the panel's side:
#: the same in every panel and in both backends.
TITLE_SIZE = 0.05
LABEL_SIZE = 0.038
#: What the colour of an error panel measures (its colour-bar title).
ERROR_LABEL = "vertex error, % of bbox diagonal"

_COLOUR = (0.72, 0.78, 0.85)  # the mesh's colour without scalars (#b8c7d9)


@dataclass(frozen=True)
class Camera:
    """An orthographic camera: what :func:`fit_camera` returns and both backends use.

    Attributes
    ----------
    focus : (3,) float64 array
        The point at the centre of the panel.
    forward : (3,) float64 array
        Unit direction the camera looks along.
    up : (3,) float64 array
        Unit direction that is up in the panel (orthogonal to ``forward``).
    half_height : float
        Half of the panel's height in world units (the panels are square: half its width too).
    """

    focus: np.ndarray
    forward: np.ndarray
    up: np.ndarray
    half_height: float

    @property
    def right(self) -> np.ndarray:
        """Unit direction that is right in the panel: ``forward x up``."""
        return np.cross(self.forward, self.up)

    def project(self, P) -> np.ndarray:
        """(n, 3) points → (n, 3): panel coordinates in [-1, 1] (x right, y up) when in view, and depth
        (larger is farther from the camera)."""
        X = np.asarray(P, dtype=np.float64) - self.focus
        return np.stack([X @ self.right / self.half_height, X @ self.up / self.half_height, X @ self.forward], axis=1)


def principal_axes(V, F) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Centre, standard deviations and principal axes of the surface ``(V, F)``, weighted by area.

    Returns
    -------
    centre : (3,) float64 array
        Area-weighted mean of the face centroids.
    sd : (3,) float64 array
        Standard deviations along the axes, largest first.
    axes : (3, 3) float64 array
        Rows: unit axes, largest spread first, signs fixed: each axis has its largest coordinate positive,
        and the third is the cross product of the first two (a right-handed frame).
    """
    from sphparam.mesh import doublearea

    V, F = np.asarray(V, dtype=np.float64), np.asarray(F)
    T = V[F]  # (m, 3, 3)
    area = 0.5 * doublearea(V, F)
    w = area / area.sum() if area.sum() > 0 else np.full(len(T), 1.0 / len(T))
    C = T.mean(axis=1)
    centre = w @ C
    X = C - centre
    lam, E = np.linalg.eigh((X * w[:, None]).T @ X)
    axes = E[:, ::-1].T.copy()
    for k in range(2):
        if axes[k, np.argmax(np.abs(axes[k]))] < 0:
            axes[k] = -axes[k]
    axes[2] = np.cross(axes[0], axes[1])
    return centre, np.sqrt(np.maximum(lam[::-1], 0.0)), axes


def fit_camera(meshes, *, azimuth: float = AZIMUTH, elevation: float = ELEVATION, top: float = TOP_BAND,
               bottom: float = BOTTOM_BAND, margin: float = 0.04) -> Camera:
    """The camera for a row of panels: a three-quarter view fitted to the first mesh, every mesh in view.

    The camera looks along the first mesh's smallest principal axis (its widest silhouette: a figure from the
    front or the back, a bust from the front or the side), turned by ``azimuth`` to the right and by
    ``elevation`` upwards. An axis has two directions, and the principal axes say nothing about which way is
    up; both choices follow the file's own axes, so they are deterministic and right for the usual conventions:
    up in the panel is the file's +y (seen along the view), or +z where y lies within 37 degrees of the viewing
    axis (a shape stored z-up, or lying flat); the camera stands on the side from which +x points right (in
    front of a y-up model facing +z and of a z-up model facing -y), or, where x is nearly the viewing axis, on
    its positive side (a y-up model facing +x). The same shape moved or scaled gets the same picture.

    Parameters
    ----------
    meshes : list of (V, F)
        The panels' meshes; the first one sets the view, all are framed.
    azimuth, elevation : float
        Degrees.
    top, bottom : float
        Fractions of the panel's height left free above and below the shapes (title, colour bar).
    margin : float
        Fraction of the panel left free on each side of the shapes.

    Returns
    -------
    camera : Camera

    Examples
    --------
    >>> import numpy as np
    >>> V = np.array([[0, 0, 0], [4, 0, 0], [0, 1.5, 0], [0, 0, 0.5]], float)
    >>> F = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
    >>> cam = fit_camera([(V, F)], azimuth=0, elevation=0)
    >>> bool(cam.up @ [0, 1, 0] > 0.9), bool(cam.right @ [1, 0, 0] > 0.9)   # y up, the long side across
    (True, True)
    >>> bool(np.abs(cam.project(V)[:, :2]).max() <= 1)
    True
    """
    meshes = [(np.asarray(V, dtype=np.float64), np.asarray(F)) for V, F in meshes]
    if not meshes:
        raise ValueError("fit_camera needs at least one mesh")
    _, _, (_, _, e3) = principal_axes(*meshes[0])
    a, b = np.radians(azimuth), np.radians(elevation)
    file_up = np.array([0.0, 1.0, 0.0]) if abs(e3[1]) < 0.8 else np.array([0.0, 0.0, 1.0])
    e1 = file_up - (file_up @ e3) * e3  # up in the panel at azimuth = elevation = 0
    e1 /= np.linalg.norm(e1)
    back = e3  # from the shape to the camera, before turning
    x_right = np.cross(-back, e1)[0]  # forward x up: how +x points in the panel
    if (x_right < 0) if abs(x_right) > 0.3 else (back[np.argmax(np.abs(back))] < 0):
        back = -back
    side = np.cross(-back, e1)  # right in the panel at azimuth = elevation = 0
    toward = np.cos(b) * (np.cos(a) * back + np.sin(a) * side) + np.sin(b) * e1
    forward = -toward / np.linalg.norm(toward)
    up = e1 - (e1 @ forward) * forward
    up /= np.linalg.norm(up)
    right = np.cross(forward, up)
    P = np.concatenate([V for V, _ in meshes])
    x, y = P @ right, P @ up
    x0, x1, y0, y1 = x.min(), x.max(), y.min(), y.max()
    usable_w, usable_h = 1.0 - 2 * margin, 1.0 - top - bottom - margin
    span = max((x1 - x0) / usable_w, (y1 - y0) / usable_h, 1e-300)  # panel side in world units
    cx = 0.5 * (x0 + x1)
    cy = 0.5 * (y0 + y1) + 0.5 * (top - bottom) * span  # the shapes in the middle of the band between the two
    depth = P @ forward
    focus = cx * right + cy * up + 0.5 * (depth.min() + depth.max()) * forward
    return Camera(focus=focus, forward=forward, up=up, half_height=0.5 * span)


def error_panel(title, V, F, err, reference_V, *, clip: float = 99.0) -> dict:
    """A panel coloured by the per-vertex error ``err``, as a percentage of ``reference_V``'s bbox diagonal.

    The colour range is 0 to the ``clip`` percentile of the error (the few largest values saturate).

    Examples
    --------
    >>> import numpy as np
    >>> V = np.zeros((3, 3)); V[1, 0] = V[2, 1] = 1.0
    >>> p = error_panel("e", V, [[0, 1, 2]], np.array([0.0, 0.01, 0.02]), V)
    >>> p["scalar_title"], [round(float(s), 4) for s in p["scalars"]]
    ('vertex error, % of bbox diagonal', [0.0, 0.7071, 1.4142])
    """
    R = np.asarray(reference_V, dtype=np.float64)
    diag = float(np.linalg.norm(R.max(axis=0) - R.min(axis=0)))
    s = 100.0 * np.asarray(err, dtype=np.float64) / (diag if diag > 0 else 1.0)
    hi = float(np.percentile(s, clip)) if len(s) else 0.0
    return {"title": title, "V": V, "F": F, "scalars": s, "clim": (0.0, hi if hi > 0 else 1.0),
            "scalar_title": ERROR_LABEL}


def _fmt(clim) -> str:
    """A printf format for colour-bar labels that shows the range with two significant digits."""
    hi = max(abs(float(clim[0])), abs(float(clim[1])))
    if hi == 0 or not 1e-3 <= hi < 1e4:
        return "%.1e"
    digits = max(0, 1 - int(np.floor(np.log10(hi))))
    return f"%.{digits}f"


def _pyvista(path: Path, grid, size, cameras):
    os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")  # no X server needed
    import pyvista as pv

    pv.OFF_SCREEN = True
    n_rows, n_cols = len(grid), max(len(row) for row in grid)
    plotter = pv.Plotter(off_screen=True, shape=(n_rows, n_cols), window_size=(size * n_cols, size * n_rows),
                         border=False)
    for i, row in enumerate(grid):
        cam = cameras[i]
        for k, p in enumerate(row):
            plotter.subplot(i, k)
            faces = np.hstack([np.full((len(p["F"]), 1), 3), p["F"]]).astype(np.int64).ravel()
            mesh = pv.PolyData(np.asarray(p["V"], dtype=np.float64), faces)
            kw = {"smooth_shading": False, "color": _COLOUR}
            label_px = max(8, round(LABEL_SIZE * size))  # pixels; pyvista's add_text doubles its font_size
            if p.get("scalars") is not None:
                clim = p.get("clim") or (float(np.min(p["scalars"])), float(np.max(p["scalars"])))
                # a title of its own per panel: pyvista shares one bar between meshes whose bars have one title
                bar_title = f"{p.get('scalar_title', '')}{' ' * (i * n_cols + k)}"
                kw = {"scalars": np.asarray(p["scalars"]), "cmap": "inferno", "clim": clim,
                      "scalar_bar_args": {"title": bar_title, "n_labels": 3, "fmt": _fmt(clim), "color": "black",
                                          "label_font_size": label_px, "title_font_size": label_px,
                                          "unconstrained_font_size": True, "vertical": False,
                                          "position_x": 0.15, "position_y": 0.055, "width": 0.7, "height": 0.035}}
            plotter.add_mesh(mesh, **kw)
            if p.get("scalars") is not None:
                plotter.scalar_bars[bar_title].SetTextPositionToSucceedScalarBar()  # labels below, title above
            title_px = max(8, round(TITLE_SIZE * size))
            plotter.add_text(p["title"], position=(0.03 * size, 0.975 * size - title_px), font_size=title_px / 2,
                             color="black")
            plotter.camera_position = [tuple(cam.focus - 10 * cam.half_height * cam.forward), tuple(cam.focus),
                                       tuple(cam.up)]
            plotter.enable_parallel_projection()
            plotter.camera.parallel_scale = cam.half_height
            plotter.reset_camera_clipping_range()
    plotter.screenshot(str(path))
    plotter.close()


def _matplotlib(path: Path, grid, size, cameras):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.collections import PolyCollection

    from sphparam.mesh import per_face_normals

    n_rows, n_cols = len(grid), max(len(row) for row in grid)
    fig = plt.figure(figsize=(size / 100 * n_cols, size / 100 * n_rows), dpi=100)
    title_pt, label_pt = TITLE_SIZE * size * 0.72, LABEL_SIZE * size * 0.72  # points at 100 dpi
    for i, row in enumerate(grid):
        cam = cameras[i]
        light = cam.up * 0.3 - cam.forward + cam.right * 0.2  # a headlight from above right
        light /= np.linalg.norm(light)
        for k, p in enumerate(row):
            x0, y0 = k / n_cols, 1 - (i + 1) / n_rows  # the panel's lower left corner, figure fractions
            ax = fig.add_axes((x0, y0, 1 / n_cols, 1 / n_rows))
            V, F = np.asarray(p["V"], dtype=np.float64), np.asarray(p["F"])
            Q = cam.project(V)
            shade = 0.3 + 0.7 * np.abs(per_face_normals(V, F) @ light)
            if p.get("scalars") is not None:
                s = np.asarray(p["scalars"], dtype=float)
                s = s[F].mean(axis=1) if len(s) == len(V) else s
                lo_s, hi_s = p.get("clim") or (float(s.min()), float(s.max()))
                colors = plt.get_cmap("inferno")(np.clip((s - lo_s) / max(hi_s - lo_s, 1e-300), 0, 1))
                colors[:, :3] *= (0.55 + 0.45 * shade)[:, None]
            else:
                colors = np.c_[shade[:, None] * np.array(_COLOUR), np.ones(len(F))]
            order = np.argsort(-Q[F, 2].mean(axis=1), kind="stable")  # painter's algorithm: far faces first
            ax.add_collection(PolyCollection(Q[F][order][:, :, :2], facecolors=colors[order], edgecolors="none"))
            ax.set_xlim(-1, 1)
            ax.set_ylim(-1, 1)
            ax.set_aspect("equal")
            ax.set_axis_off()
            ax.text(-0.94, 0.95, p["title"], fontsize=title_pt, va="top", ha="left")
            if p.get("scalars") is not None:
                from matplotlib.cm import ScalarMappable
                from matplotlib.colors import Normalize

                cax = fig.add_axes((x0 + 0.15 / n_cols, y0 + 0.065 / n_rows, 0.7 / n_cols, 0.035 / n_rows))
                bar = fig.colorbar(ScalarMappable(Normalize(lo_s, hi_s), cmap="inferno"), cax=cax,
                                   orientation="horizontal")
                bar.set_ticks(np.linspace(lo_s, hi_s, 3))
                bar.ax.xaxis.set_major_formatter("{x:" + _fmt((lo_s, hi_s))[1:] + "}")  # as pyvista's labels
                bar.ax.tick_params(labelsize=label_pt)
                bar.ax.set_title(p.get("scalar_title", ""), fontsize=label_pt, pad=3)
    fig.savefig(path)
    plt.close(fig)


def render(path, panels, size: int = 420, camera: Camera | None = None) -> str:
    """Render ``panels`` (dicts with ``title``, ``V``, ``F``, optional ``scalars`` / ``clim`` / ``scalar_title``;
    see :func:`error_panel`) side by side in one PNG, all seen by ``camera`` (default: :func:`fit_camera` of
    the panels' meshes).

    Written atomically. Returns the backend used (``"pyvista"`` or ``"matplotlib"``).
    """
    return render_grid(path, [list(panels)], size, cameras=None if camera is None else [camera])


def render_grid(path, rows, size: int = 300, cameras=None) -> str:
    """Render a grid of panels (a list of rows, each a list of panel dicts as for :func:`render`) in one PNG.

    Each row has one camera (``cameras[i]``, default: :func:`fit_camera` of the row's meshes). Written
    atomically. Returns the backend used (``"pyvista"`` or ``"matplotlib"``).
    """
    rows = [list(row) for row in rows]
    if not rows or not all(rows):
        raise ValueError("render_grid needs at least one non-empty row of panels")
    if cameras is None:
        cameras = [fit_camera([(p["V"], p["F"]) for p in row]) for row in rows]
    if len(cameras) != len(rows):
        raise ValueError(f"render_grid needs one camera per row: {len(rows)} rows, {len(cameras)} cameras")
    path = Path(path)
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=".png", dir=path.parent)
    except OSError as e:  # name the user's file, not the temporary one
        raise OSError(e.errno, e.strerror, str(path)) from None
    os.close(fd)
    try:
        try:
            _pyvista(Path(tmp), rows, size, cameras)
            backend = "pyvista"
        except Exception:  # noqa: BLE001 - no pyvista/VTK/EGL here: fall back to matplotlib
            _matplotlib(Path(tmp), rows, size, cameras)
            backend = "matplotlib"
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    finally:
        Path(tmp).unlink(missing_ok=True)
    return backend
