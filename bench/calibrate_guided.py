"""Calibrate the guided transfer's strength rule (`imdnet.guided.STRENGTH_TABLE`) and noise curve.

Only shapes the default model was trained on, never its validation shapes: by default the training shared meshes
max_planck, homer, fish, bumpy_cube and the procedural CAD parts `cad_shape(2001..)` (seeds that no evaluation
uses; `bench/eval_guided.py` scores seeds 1001..). For every shape and noise level b (the noise of `imd bench`),
the noisy copy goes through the network once (`imdnet.denoise.run`, its spherical map cached with --cache); then
`imdnet.guided.guided_filter` runs, with the network's face guidance, for every grid point (sigma_g, sigma_n,
decay, rounds) and every iteration count per round of `imdnet.guided.CHECKPOINTS` up to --max-iters; each
result is scored by E_θ against the clean mesh, and its residual (RMS displacement along the normals / the
estimated noise) is recorded.
A rule (grid point, stopping ratio, iteration cap) picks, per cell, the first checkpoint whose residual reaches
the ratio (else the cap).
Prints, per b:
  the mean `offset_ratio` of the noisy copies (what `estimate_noise` maps to b through its `_NOISE_CURVE`);
  the best rules by the mean of E_θ / (the cell's best E_θ over all grid points and checkpoints), the CAD parts
  and the shared meshes weighing half each, so that CAD parts (a few degrees) and scans (tens) count the same.

Usage: python bench/calibrate_guided.py [--levels 0.1,0.2,0.3,0.5] [--shapes a,b] [--cad 8]
                                        [--cad-vertices 15000] [--max-iters 64] [--cache DIR]
"""

from __future__ import annotations

import argparse
import itertools
import json
from pathlib import Path

import numpy as np
from _noisy import noisy_map
from eval_guided import SHARED, normalised

from imdnet.benchmark import noisy_copy
from imdnet.denoise import run
from imdnet.guided import CHECKPOINTS, estimate_noise, face_guidance, guided_filter, offset_ratio
from imdnet.metrics import angular_error
from imdnet.noise import _mean_edge_length, vertex_normals
from imdnet.shapes import cad_shape
from sphparam import validate_mesh
from sphparam.io import load_mesh

SIGMA_G = (0.25, np.inf)
SIGMA_N = (0.35, 0.5, 0.7)
DECAY = (0.9, 0.95, 1.0)
ROUNDS = (1, 2, 3)
STOPS = (0.8, 0.85, 0.9, 0.95, 1.0, 1.1, np.inf)
CAPS = (16, 32, 64)


def records(noisy, F, V, G, max_iters):
    """{(sigma_g, sigma_n, decay, rounds): [(k, residual, E_θ), ...]}, k normal iterations per round at the
    checkpoints up to ``max_iters``."""
    b = estimate_noise(noisy, F)
    sigma = b * _mean_edge_length(noisy, F)
    Nv = vertex_normals(noisy, F)
    out = {}
    for sg, sn, decay, rounds in itertools.product(SIGMA_G, SIGMA_N, DECAY, ROUNDS):
        rec = []
        for k in (c for c in CHECKPOINTS if c <= max_iters):
            X = guided_filter(noisy, F, G, sigma_n=sn, sigma_g=sg, decay=decay, normal_iters=k,
                              rounds=rounds).vertices
            residual = float(np.sqrt(np.mean(np.einsum("ij,ij->i", X - noisy, Nv) ** 2)) / sigma) if sigma else 0.0
            rec.append((k, residual, float(angular_error(X, V, F))))
        out[(sg, sn, decay)] = rec
    return out


def chosen(rec, stop, cap):
    """E_θ of the rule (stopping ratio, cap) on one record."""
    last = rec[0]
    for k, residual, e in rec:
        if k > cap:
            break
        last = (k, residual, e)
        if residual >= stop:
            break
    return last[2]


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--levels", default="0.1,0.2,0.3,0.5")
    ap.add_argument("--shapes", default="max_planck,homer,fish,bumpy_cube")
    ap.add_argument("--cad", type=int, default=8, help="procedural CAD parts, seeds 2001..")
    ap.add_argument("--cad-vertices", type=int, default=15000)
    ap.add_argument("--max-iters", type=int, default=64)
    ap.add_argument("--cache", default="")
    args = ap.parse_args()
    cache = Path(args.cache) if args.cache else None
    meshes = []
    if (SHARED / "manifest.json").exists():
        wanted = set(args.shapes.split(",")) if args.shapes else set()
        meshes += [("shared", e["name"], *load_mesh(SHARED / e["file"]))
                   for e in json.loads((SHARED / "manifest.json").read_text()) if e["name"] in wanted]
    meshes += [("cad", f"cad{2001 + k}", *cad_shape(2001 + k, n_vertices=args.cad_vertices)) for k in range(args.cad)]
    levels = [float(x) for x in args.levels.split(",")]
    cells: dict = {b: [] for b in levels}
    for group, name, V, F in meshes:
        V, F, _ = validate_mesh(V, F, orient=True)
        V = normalised(V)
        for b in levels:
            noisy = noisy_copy(V, F, b, 0, name)
            res = run(noisy, F, parametrization=noisy_map(name, noisy, F, b, 0, cache), refine=0)
            field = vertex_normals(res.icosphere_vertices, res.icosphere_faces)
            G = face_guidance(res.parametrization, F, res.r, field)
            rec = records(noisy, F, V, G, args.max_iters)
            cells[b].append((group, offset_ratio(noisy, F), rec))
            best = min(e for r in rec.values() for _, _, e in r)
            print(f"{name} b={b:g}: best E_θ {best:.2f}°", flush=True)
    print("\n| b | cells | offset ratio | best rules: (sigma_g, sigma_n, decay, rounds), stop, cap: score (CAD, "
          "shared) |")
    print("|---|---|---|---|")
    for b in levels:
        scores = []
        for point, stop, cap in itertools.product(next(iter(cells[b]))[2], STOPS, CAPS):
            per = {"cad": [], "shared": []}
            for group, _, rec in cells[b]:
                best = min(e for r in rec.values() for _, _, e in r)
                per[group].append(chosen(rec[point], stop, cap) / best)
            means = [np.mean(v) for v in per.values() if v]
            scores.append((float(np.mean(means)), point, stop, cap, per))
        scores.sort(key=lambda t: t[0])
        top = "; ".join(f"{p}, {s:g}, {c}: {v:.3f} ({np.mean(per['cad']) if per['cad'] else np.nan:.3f}, "
                        f"{np.mean(per['shared']) if per['shared'] else np.nan:.3f})"
                        for v, p, s, c, per in scores[:3])
        ratio = np.mean([r for _, r, _ in cells[b]])
        print(f"| {b:g} | {len(cells[b])} | {ratio:.3f} | {top} |")


if __name__ == "__main__":
    main()
