"""Calibrate the guided transfer's strength rule (`imdnet.guided.STRENGTH_TABLE`) and noise curve on training shapes.

Only shapes the default model was trained on, never its validation shapes: by default the training shared meshes
max_planck, homer, fish, bumpy_cube and the procedural CAD parts `cad_shape(2001..)` (seeds that no evaluation
uses; `bench/eval_guided.py` scores seeds 1001..). For every shape and noise level b (the noise of `imd bench`),
the noisy copy goes through the network once (`imdnet.denoise.run`, its spherical map cached with --cache); then
`imdnet.guided.guided_filter` runs over a grid of (sigma_g, sigma_n, normal_iters) with the network's face
guidance, and every result is scored by E_θ against the clean mesh.
Prints, per b:
  the median normal offset / tangential edge length that `estimate_noise` maps to b (its `_NOISE_CURVE`), mean
  over the shapes;
  the best grid points by the mean over shapes of E_θ / (the shape's best E_θ at that b), so that CAD parts (a few
  degrees) and scans (tens) weigh the same; the best without the guidance (sigma_g = inf) beside them.

Usage: python bench/calibrate_guided.py [--levels 0.05,0.1,0.2,0.3,0.5,0.7] [--shapes a,b] [--cad 2]
                                        [--cad-vertices 15000] [--cache DIR]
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
from imdnet.guided import face_guidance, guided_filter, offset_ratio
from imdnet.metrics import angular_error
from imdnet.noise import vertex_normals
from imdnet.shapes import cad_shape
from sphparam import validate_mesh
from sphparam.io import load_mesh

SIGMA_G = (0.25, 0.4, np.inf)
SIGMA_N = (0.25, 0.35, 0.5)
ITERS = (2, 4, 8, 15, 30, 50)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--levels", default="0.05,0.1,0.2,0.3,0.5,0.7")
    ap.add_argument("--shapes", default="max_planck,homer,fish,bumpy_cube")
    ap.add_argument("--cad", type=int, default=2, help="procedural CAD parts, seeds 2001..")
    ap.add_argument("--cad-vertices", type=int, default=15000)
    ap.add_argument("--cache", default="")
    args = ap.parse_args()
    cache = Path(args.cache) if args.cache else None
    meshes = []
    if (SHARED / "manifest.json").exists():
        wanted = set(args.shapes.split(",")) if args.shapes else set()
        meshes += [(e["name"], *load_mesh(SHARED / e["file"])) for e in json.loads((SHARED / "manifest.json")
                                                                                  .read_text()) if e["name"] in wanted]
    meshes += [(f"cad{2001 + k}", *cad_shape(2001 + k, n_vertices=args.cad_vertices)) for k in range(args.cad)]
    levels = [float(x) for x in args.levels.split(",")]
    grid = list(itertools.product(SIGMA_G, SIGMA_N, ITERS))
    scores: dict = {b: [] for b in levels}
    ratios: dict = {b: [] for b in levels}
    for name, V, F in meshes:
        V, F, _ = validate_mesh(V, F, orient=True)
        V = normalised(V)
        for b in levels:
            noisy = noisy_copy(V, F, b, 0, name)
            res = run(noisy, F, parametrization=noisy_map(name, noisy, F, b, 0, cache), refine=0)
            field = vertex_normals(res.icosphere_vertices, res.icosphere_faces)
            G = face_guidance(res.parametrization, F, res.r, field)
            e = np.array([angular_error(guided_filter(noisy, F, G, sigma_g=sg, sigma_n=sn, normal_iters=k), V, F)
                          for sg, sn, k in grid])
            scores[b].append(e / e.min())
            ratios[b].append(offset_ratio(noisy, F))
            print(f"{name} b={b:g}: best E_θ {e.min():.2f}° at {grid[int(e.argmin())]}", flush=True)
    print("\n| b | shapes | median offset / edge | best (sigma_g, sigma_n, normal_iters): mean E_θ / shape's best "
          "| best without guidance |")
    print("|---|---|---|---|---|")
    for b in levels:
        mean = np.mean(scores[b], axis=0)
        order = np.argsort(mean)
        top = ", ".join(f"{grid[i]} {mean[i]:.3f}" for i in order[:3])
        off = [i for i in order if grid[i][0] == np.inf][0]
        print(f"| {b:g} | {len(scores[b])} | {np.mean(ratios[b]):.3f} | {top} | {grid[off]} {mean[off]:.3f} |")


if __name__ == "__main__":
    main()
