"""Construction time of every icosphere table at r = 6 and r = 7 (cold caches).

Usage: python bench/bench_icosphere.py [r ...]
"""

from __future__ import annotations

import importlib
import sys
import time

import icosphere as ico

atlas, dual, grid, neighbors, nesting, rotations = (
    importlib.import_module(f"icosphere.{m}") for m in ("atlas", "dual", "grid", "neighbors", "nesting", "rotations")
)

CACHED = [atlas.pixel_to_vertex, atlas.vertex_to_pixel, atlas.padded_index, grid._vertices, grid._faces,
          neighbors.lattice_neighbors, neighbors.neighbors, neighbors.pentagon_mask, nesting.coarsen_index,
          dual.dual_cells, dual.vertex_areas, rotations.rotation_matrices, rotations._perm_gauge,
          rotations.rotation_group]

TABLES = [
    ("icosphere (V, F)", ico.icosphere),
    ("padded_index", ico.padded_index),
    ("pixel_to_vertex", ico.pixel_to_vertex),
    ("vertex_to_pixel", ico.vertex_to_pixel),
    ("neighbors", ico.neighbors),
    ("coarsen_index", ico.coarsen_index),
    ("dual_cells", ico.dual_cells),
    ("vertex_areas", ico.vertex_areas),
    ("rotation_group", ico.rotation_group),
]


def run(r: int) -> list[tuple[str, float]]:
    for f in CACHED:
        f.cache_clear()
    rows = []
    for name, f in TABLES:  # in dependency order: each row is the extra (cold) time of that table
        t = time.perf_counter()
        f(r)
        rows.append((name, time.perf_counter() - t))
    return rows


def main(levels: list[int]) -> None:
    results = {r: run(r) for r in levels}
    print("icosphere table construction, cold caches, seconds (each row: time added by that table)")
    print("| table | " + " | ".join(f"r={r} (N_v={ico.n_vertices(r)})" for r in levels) + " |")
    print("|---|" + "---|" * len(levels))
    for i, (name, _) in enumerate(TABLES):
        print(f"| {name} | " + " | ".join(f"{results[r][i][1]:.3f}" for r in levels) + " |")
    print("| **all tables** | " + " | ".join(f"**{sum(t for _, t in results[r]):.3f}**" for r in levels) + " |")
    print("\nVoronoi cell areas (vertex_areas): sum - 4π and max/min ratio per level")
    print("| r | sum - 4π | max/min |\n|---|---|---|")
    for r in range(0, max(levels) + 1):
        a = ico.vertex_areas(r)
        print(f"| {r} | {a.sum() - 4 * 3.141592653589793:.1e} | {a.max() / a.min():.4f} |")


if __name__ == "__main__":
    main([int(a) for a in sys.argv[1:]] or [6, 7])
