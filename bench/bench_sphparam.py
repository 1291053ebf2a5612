"""Benchmark of sphparam.parametrize on the shared meshes: time, flips and distortion per method.

Usage: python bench/bench_sphparam.py [--max-vertices N] [--names a,b,c]

Prints a markdown table. "conformal" is the raw linear map (sphparam.conformal.conformal_map), so its
flips are reported instead of raising; "t" is wall time and "iso CPU" the process CPU time of the
isometric run (less sensitive to other load on the machine); "E" is the normalised symmetric-Dirichlet energy of
sphparam.distortion (1 = isometric), "logA 5-95%" the 5th and 95th percentiles of log(area ratio).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import trimesh

import sphparam
from sphparam.conformal import conformal_map

MESH_DIR = Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "meshes"


def _run(method, V, F):
    t, c = time.perf_counter(), time.process_time()
    if method == "conformal":
        S = conformal_map(V, F)
    else:
        S = sphparam.parametrize(V, F, method=method)
    dt, dc = time.perf_counter() - t, time.process_time() - c
    return dt, dc, sphparam.distortion(V, F, S)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--max-vertices", type=int, default=None)
    ap.add_argument("--names", type=str, default=None, help="comma-separated subset of mesh names")
    args = ap.parse_args()
    manifest = MESH_DIR / "manifest.json"
    if not manifest.exists():
        print(f"no shared meshes at {MESH_DIR}; nothing to benchmark")
        return
    items = sorted(json.loads(manifest.read_text()), key=lambda m: m["vertices"])
    if args.max_vertices is not None:
        items = [m for m in items if m["vertices"] <= args.max_vertices]
    if args.names:
        keep = set(args.names.split(","))
        items = [m for m in items if m["name"] in keep]
    # compile the numba kernels outside the timings
    from sphparam.testing import igl_icosphere

    sphparam.parametrize(*igl_icosphere(2))
    methods = ("isometric", "dirichlet", "conformal", "authalic")
    cols = "".join(f" {m[:3]} t (s) | {m[:3]} flips | {m[:3]} E | {m[:3]} logA 5–95% |" for m in methods)
    print("| mesh | #V | iso CPU (s) |" + cols + " iso E < con E |")
    print("|---|---:|---:|" + "---:|---:|---:|---|" * len(methods) + "---|")
    total = {m: 0.0 for m in methods}
    cpu = 0.0
    wins = 0
    for item in items:
        mesh = trimesh.load(MESH_DIR / item["file"], process=False)
        V = np.asarray(mesh.vertices, dtype=np.float64).copy()
        F = np.asarray(mesh.faces, dtype=np.int64).copy()
        energy = {}
        row = ""
        for m in methods:
            dt, dc, d = _run(m, V, F)
            total[m] += dt
            energy[m] = d["energy"]
            cpu = dc if m == "isometric" else cpu
            lo, _, hi = d["log_area_ratio"]
            row += f" {dt:.2f} | {d['flips']} | {d['energy']:.3g} | {lo:.2f} … {hi:.2f} |"
        row = f"| {item['name']} | {len(V)} | {cpu:.2f} |" + row
        win = energy["isometric"] < energy["conformal"]
        wins += win
        print(row + (" yes |" if win else " **no** |"), flush=True)
    print()
    print(
        f"{len(items)} meshes; total time: "
        + ", ".join(f"{m} {total[m]:.1f} s" for m in methods)
        + f"; isometric has lower E than conformal on {wins}/{len(items)}"
    )


if __name__ == "__main__":
    main()
