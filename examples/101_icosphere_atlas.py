"""The icosphere atlas: build I_r, check its invariants, write it as a PLY coloured by chart.

Usage: python examples/101_icosphere_atlas.py [OUT_DIR] [-r R]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

import icosphere as ico


def write_ply(path: Path, V: np.ndarray, F: np.ndarray, colors: np.ndarray) -> None:
    """Write an ASCII PLY with per-vertex colours (atomic: temp file + rename)."""
    tmp = path.with_suffix(path.suffix + ".tmp")
    with open(tmp, "w") as f:
        f.write(f"ply\nformat ascii 1.0\nelement vertex {len(V)}\n")
        f.write("property float x\nproperty float y\nproperty float z\n")
        f.write("property uchar red\nproperty uchar green\nproperty uchar blue\n")
        f.write(f"element face {len(F)}\nproperty list uchar int vertex_indices\nend_header\n")
        for v, c in zip(V, colors):
            f.write(f"{v[0]:.9g} {v[1]:.9g} {v[2]:.9g} {c[0]} {c[1]} {c[2]}\n")
        for t in F:
            f.write(f"3 {t[0]} {t[1]} {t[2]}\n")
    tmp.replace(path)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("out_dir", nargs="?", default="demo_out")
    ap.add_argument("-r", type=int, default=3)
    args = ap.parse_args()
    r = args.r
    V, F = ico.icosphere(r)
    C, H, W = ico.atlas_shape(r)
    areas = ico.vertex_areas(r)
    print(f"I_{r}: {len(V)} vertices, {len(F)} faces, atlas {C}x{H}x{W} + 2 poles")
    print(f"Voronoi areas: sum = {areas.sum():.12f} (4π = {4 * np.pi:.12f}), max/min = {areas.max() / areas.min():.4f}")
    print(f"rotation group: {len(ico.rotation_group(r).matrices)} rotations")
    palette = np.array([[230, 25, 75], [60, 180, 75], [255, 225, 25], [0, 130, 200], [245, 130, 48],
                        [40, 40, 40]], dtype=np.uint8)
    chart = ico.vertex_to_pixel(r)[:, 0]
    colors = palette[np.where(chart >= 0, chart, 5)]
    out = Path(args.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    path = out / f"icosphere_r{r}_charts.ply"
    write_ply(path, V, F, colors)
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
