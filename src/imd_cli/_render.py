"""Offscreen PNG renders of meshes side by side: pyvista (software EGL) with a matplotlib fallback."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import numpy as np


def _pyvista(path: Path, grid, size):
    os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")  # no X server needed
    import pyvista as pv

    pv.OFF_SCREEN = True
    n_rows, n_cols = len(grid), max(len(row) for row in grid)
    plotter = pv.Plotter(off_screen=True, shape=(n_rows, n_cols), window_size=(size * n_cols, size * n_rows),
                         border=False)
    for i, row in enumerate(grid):
        for k, p in enumerate(row):
            plotter.subplot(i, k)
            faces = np.hstack([np.full((len(p["F"]), 1), 3), p["F"]]).astype(np.int64).ravel()
            mesh = pv.PolyData(np.asarray(p["V"], dtype=np.float64), faces)
            kw = {"smooth_shading": False, "color": "#b8c7d9"}
            if p.get("scalars") is not None:
                kw = {"scalars": np.asarray(p["scalars"]), "cmap": "inferno", "clim": p.get("clim"),
                      "scalar_bar_args": {"title": p.get("scalar_title", ""), "n_labels": 3, "fmt": "%.1e",
                                          "position_x": 0.2, "position_y": 0.04, "width": 0.6}}
            plotter.add_mesh(mesh, **kw)
            plotter.add_text(p["title"], font_size=10)
            plotter.camera_position = "iso"
    plotter.link_views()
    plotter.screenshot(str(path))
    plotter.close()


def _matplotlib(path: Path, grid, size):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    n_rows, n_cols = len(grid), max(len(row) for row in grid)
    fig = plt.figure(figsize=(size / 100 * n_cols, size / 100 * n_rows), dpi=100)
    light = np.array([0.4, 0.3, 1.0]) / np.linalg.norm([0.4, 0.3, 1.0])
    for i, row in enumerate(grid):
        V0 = np.asarray(row[0]["V"])
        lo, hi = V0.min(axis=0), V0.max(axis=0)
        c, half = (lo + hi) / 2, (hi - lo).max() / 2
        for k, p in enumerate(row):
            ax = fig.add_subplot(n_rows, n_cols, i * n_cols + k + 1, projection="3d")
            V, F = np.asarray(p["V"]), np.asarray(p["F"])
            tri = V[F]
            n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
            n /= np.linalg.norm(n, axis=1, keepdims=True) + 1e-30
            if p.get("scalars") is not None:
                s = np.asarray(p["scalars"], dtype=float)
                s = s[F].mean(axis=1) if len(s) == len(V) else s
                lo_s, hi_s = p.get("clim") or (s.min(), s.max())
                colors = plt.get_cmap("inferno")(np.clip((s - lo_s) / max(hi_s - lo_s, 1e-30), 0, 1))
            else:
                shade = 0.35 + 0.65 * np.abs(n @ light)
                colors = np.c_[shade * 0.72, shade * 0.78, shade * 0.85, np.ones(len(F))]
            ax.add_collection3d(Poly3DCollection(tri, facecolors=colors, linewidths=0))
            for setter, j in ((ax.set_xlim, 0), (ax.set_ylim, 1), (ax.set_zlim, 2)):
                setter(c[j] - half, c[j] + half)
            ax.set_axis_off()
            ax.set_title(p["title"], fontsize=9)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def render(path, panels, size: int = 420) -> str:
    """Render ``panels`` (dicts with ``title``, ``V``, ``F``, optional ``scalars``/``clim``) side by side in one PNG.

    Written atomically. Returns the backend used (``"pyvista"`` or ``"matplotlib"``).
    """
    return render_grid(path, [list(panels)], size)


def render_grid(path, rows, size: int = 300) -> str:
    """Render a grid of panels (a list of rows, each a list of panel dicts as for :func:`render`) in one PNG.

    Written atomically. Returns the backend used (``"pyvista"`` or ``"matplotlib"``).
    """
    rows = [list(row) for row in rows]
    if not rows or not all(rows):
        raise ValueError("render_grid needs at least one non-empty row of panels")
    path = Path(path)
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=".png", dir=path.parent)
    except OSError as e:  # name the user's file, not the temporary one
        raise OSError(e.errno, e.strerror, str(path)) from None
    os.close(fd)
    try:
        try:
            _pyvista(Path(tmp), rows, size)
            backend = "pyvista"
        except Exception:  # noqa: BLE001 - no pyvista/VTK/EGL here: fall back to matplotlib
            _matplotlib(Path(tmp), rows, size)
            backend = "matplotlib"
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    finally:
        Path(tmp).unlink(missing_ok=True)
    return backend
