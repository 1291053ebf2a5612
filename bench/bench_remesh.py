"""Remeshing benchmarks and the paper's two remeshing ablations on the shared meshes.

Tables printed:
  1. speed: remesh (given S) and transfer_back at r=6 for every mesh of 15k-50k vertices;
  2. ablation, subdivision level (paper Fig. 9): Hausdorff/bbox, cells by kind, time for r = 4..7;
  3. ablation, parametrization (paper Fig. 11): Hausdorff/bbox at r=6 for isometric / conformal / authalic,
     mean over a few random rotations of the sphere.

  4. (--oracle) the r=6 remesh against an isotropic remesh of the surface with the same vertex budget
     (40,962): how far the icosphere sampling is from a uniform sampling of the surface.

Usage: python bench/bench_remesh.py [--meshes N | --all] [--rotations K] [--samples S] [--methods a,b]
       [--speed-only | --oracle]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

import sphparam
from sphparam.hausdorff import hausdorff
from sphparam.io import load_mesh
from sphparam.mesh import doublearea
from sphparam.remesh import Remesher
from sphparam.transfer import transfer_back

SHARED = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "meshes"


def _meshes(limit):
    entries = sorted(json.loads((SHARED / "manifest.json").read_text()), key=lambda e: e["vertices"])
    if limit is not None:  # an even spread over sizes
        idx = np.unique(np.linspace(0, len(entries) - 1, limit).round().astype(int))
        entries = [entries[i] for i in idx]
    for e in entries:
        V, F = load_mesh(SHARED / e["file"])
        V, F, _ = sphparam.validate_mesh(V, F, orient=True)
        yield e["name"], V, F


def _random_rotation(rng):
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    a, b, c, d = q
    return np.array([[a*a + b*b - c*c - d*d, 2*(b*c - a*d), 2*(b*d + a*c)],
                     [2*(b*c + a*d), a*a - b*b + c*c - d*d, 2*(c*d - a*b)],
                     [2*(b*d - a*c), 2*(c*d + a*b), a*a - b*b - c*c + d*d]])


def speed_only():
    rm6 = Remesher(6)
    print("## remesh speed at r=6, given S (targets: remesh <= 0.5 s, transfer_back <= 0.3 s)")
    print("| mesh | vertices | remesh s | transfer_back s |\n|---|---|---|---|")
    entries = json.loads((SHARED / "manifest.json").read_text())
    for e in sorted(entries, key=lambda e: e["vertices"]):
        if not 15_000 <= e["vertices"] <= 50_000:
            continue
        V, F = load_mesh(SHARED / e["file"])
        V, F, _ = sphparam.validate_mesh(V, F, orient=True)
        S = sphparam.parametrize(V, F)
        rm6(V, F, S)  # warm-up
        t = time.perf_counter()
        rm = rm6(V, F, S)
        a = time.perf_counter() - t
        transfer_back(rm, S[:8], rm.vertices)
        t = time.perf_counter()
        transfer_back(rm, S, rm.vertices)
        print(f"| {e['name']} | {len(V)} | {a:.3f} | {time.perf_counter() - t:.3f} |", flush=True)


def oracle(limit, samples):
    from imdnet.shapes.isotropic import isotropic_remesh

    rm6 = Remesher(6)
    print("## r=6 remesh vs a uniform (isotropic) remesh with the same vertex budget, Hausdorff/bbox")
    print("| mesh | vertices | icosphere, isometric | icosphere, authalic | isotropic remesh (vertices) |")
    print("|---|---|---|---|---|")
    rows = []
    for name, V, F in _meshes(limit):
        V = (V - V.mean(axis=0)) / np.linalg.norm(V.max(axis=0) - V.min(axis=0))
        h = []
        for method in ("isometric", "authalic"):
            rm = rm6(V, F, sphparam.parametrize(V, F, method=method))
            h.append(hausdorff(V, F, rm.vertices, rm.faces, n_samples=samples)["hausdorff"])
        area = 0.5 * doublearea(V, F).sum()
        edge = np.sqrt(area / (2 * 40962) * 4 / np.sqrt(3))  # equilateral faces, two per vertex
        W, G = isotropic_remesh(V, F, edge, iterations=5)
        h.append(hausdorff(V, F, W, G, n_samples=samples)["hausdorff"])
        rows.append(h)
        print(f"| {name} | {len(V)} | {h[0]:.2e} | {h[1]:.2e} | {h[2]:.2e} ({len(W)}) |", flush=True)
    med = np.median(np.array(rows), axis=0)
    print(f"| median | | {med[0]:.2e} | {med[1]:.2e} | {med[2]:.2e} |")


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--meshes", type=int, default=8, help="number of shared meshes (spread over sizes)")
    ap.add_argument("--all", action="store_true", help="every shared mesh")
    ap.add_argument("--rotations", type=int, default=3)
    ap.add_argument("--samples", type=int, default=50_000, help="Hausdorff surface samples per direction")
    ap.add_argument("--speed-only", action="store_true", help="only the speed table, on every 15k-50k mesh")
    ap.add_argument("--oracle", action="store_true", help="only the icosphere vs isotropic-remesh table")
    ap.add_argument("--methods", default=",".join(sphparam.METHODS),
                    help="parametrizations of the parametrization ablation (comma-separated; isometric is needed)")
    args = ap.parse_args()
    if not (SHARED / "manifest.json").exists():
        print(f"skipped: the shared meshes are absent ({SHARED})")
        return
    if args.speed_only:
        return speed_only()
    if args.oracle:
        return oracle(None if args.all else args.meshes, args.samples)
    chosen = tuple(args.methods.split(","))
    if "isometric" not in chosen or not set(chosen) <= set(sphparam.METHODS):
        ap.error(f"--methods must include isometric and name only {', '.join(sphparam.METHODS)}")
    remeshers = {r: Remesher(r) for r in (4, 5, 6, 7)}
    rng = np.random.default_rng(0)
    speed, levels, methods = [], [], []
    for name, V, F in _meshes(None if args.all else args.meshes):
        S = {}
        for m in chosen:
            t = time.perf_counter()
            try:
                S[m] = sphparam.parametrize(V, F, method=m)
                status = "bijective"
            except sphparam.ParametrizationError as e:
                # the paper's ablation remeshes with whatever map the method gives: keep the folded one
                if getattr(e, "S", None) is not None:
                    S[m] = e.S
                status = f"folded: {e.flips if e.flips is not None else '?'} flips"
            tp = time.perf_counter() - t
            hs = []
            if m in S:
                for _ in range(args.rotations):
                    Q = _random_rotation(rng)
                    rm = remeshers[6](V, F, S[m] @ Q.T)
                    hs.append(hausdorff(V, F, rm.vertices, rm.faces, n_samples=args.samples)["hausdorff"])
            methods.append((name, len(V), m, tp, status, float(np.mean(hs)) if hs else float("nan")))
        Siso = S["isometric"]
        for r, rmr in remeshers.items():
            t = time.perf_counter()
            rm = rmr(V, F, Siso)
            dt = time.perf_counter() - t
            h = hausdorff(V, F, rm.vertices, rm.faces, n_samples=args.samples)["hausdorff"]
            levels.append((name, len(V), r, h, rm.summary(), dt))
            if r == 6 and 15_000 <= len(V) <= 50_000:
                transfer_back(rm, Siso[:8], rm.vertices)  # warm the icosphere locator cache
                t = time.perf_counter()
                transfer_back(rm, Siso, rm.vertices)
                speed.append((name, len(V), dt, time.perf_counter() - t))

    print("\n## remesh speed at r=6, given S (targets: remesh <= 0.5 s, transfer_back <= 0.3 s)")
    print("| mesh | vertices | remesh s | transfer_back s |\n|---|---|---|---|")
    for name, n, a, b in speed:
        print(f"| {name} | {n} | {a:.3f} | {b:.3f} |")
    print("\n## ablation: subdivision level (isometric parametrization, paper rule)")
    print("| mesh | vertices | r | Hausdorff/bbox | zero / one / multi cells | max per cell | remesh s |")
    print("|---|---|---|---|---|---|---|")
    for name, n, r, h, s, dt in levels:
        print(f"| {name} | {n} | {r} | {h:.2e} | {s['cells_zero']} / {s['cells_one']} / {s['cells_multi']} "
              f"| {s['max_per_cell']} | {dt:.3f} |")
    print("\n| r | median Hausdorff/bbox over meshes |\n|---|---|")
    for r in remeshers:
        print(f"| {r} | {np.median([h for _, _, rr, h, _, _ in levels if rr == r]):.2e} |")
    print(f"\n## ablation: parametrization (r=6, Hausdorff/bbox, mean of {args.rotations} random sphere rotations)")
    print("| mesh | vertices | method | parametrize s | status | Hausdorff/bbox |\n|---|---|---|---|---|---|")
    for name, n, m, tp, status, h in methods:
        print(f"| {name} | {n} | {m} | {tp:.2f} | {status} | {h:.2e} |")
    print("\n| method | median Hausdorff/bbox | meshes where isometric is lower |\n|---|---|---|")
    by = {m: {name: h for name, _, mm, _, _, h in methods if mm == m} for m in chosen}
    for m in chosen:
        vals = [h for h in by[m].values() if np.isfinite(h)]
        wins = sum(1 for k, h in by[m].items() if not np.isfinite(h) or by["isometric"][k] <= h)
        print(f"| {m} | {np.median(vals) if vals else float('nan'):.2e} | {wins}/{len(by[m])} |")


if __name__ == "__main__":
    main()
