"""How many vertex-update iterations should `imd denoise` use to go back to the user's connectivity?

Chooses `imdnet.pipeline.DEFAULT_REFINE["normals"]` on meshes that are neither the model's validation meshes (which
`experiments/eval_denoise.py` reports on) nor, ideally, its training shapes (on those the network is better than on
new shapes, which favours following it further): give mesh files or folders (e.g. fresh procedural shapes,
`imd dataset synth 20 -o DIR --seed 7`), else the model's training shared meshes are used. For every mesh and noise
level b (Gaussian along normals, σ = b · mean edge length, noise seed = level index), the noisy copy is
parametrized once (cached with --cache) and denoised with `imdnet.pipeline.denoise_mesh` for each transfer:
  normals k   the vertex update from the noisy positions towards the network's normal field, k iterations;
  displ. 10   the cell displacements, then 10 iterations on multi-vertex cells (the previous default);
  no net k    the "normals" transfer with the identity instead of the network (the normals of the noisy
              remeshing itself): what the resampling and the vertex update do without the network.
Prints, per b and transfer, the mean E_θ (original connectivity, vs the clean mesh) and on how many meshes it is
below the noisy input's.

Usage: python -m experiments.tune_transfer [MESHES...] [--model M] [--iterations 1,2,3,5,10]
                                           [--levels 0.1,0.2,0.5] [--max-vertices 20000] [--cache DIR] [--shapes a,b]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from experiments._shared import SHARED, noisy_map
from imdnet.checkpoint import load_model, model_parametrization
from imdnet.data.build import find_meshes
from imdnet.metrics import angular_error
from imdnet.models import IMDNet
from imdnet.noise import gaussian_normal_noise
from imdnet.pipeline import DEFAULT_MODEL, denoise_mesh
from sphparam import validate_mesh
from sphparam.io import load_mesh


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("meshes", nargs="*", help="mesh files or folders (default: the model's training shared meshes)")
    ap.add_argument("--model", default=str(DEFAULT_MODEL))
    ap.add_argument("--iterations", default="1,2,3,5,10")
    ap.add_argument("--levels", default="0.1,0.2,0.5")
    ap.add_argument("--shapes", default="", help="comma-separated mesh names (default: the model's train_shapes)")
    ap.add_argument("--max-vertices", type=int, default=20_000)
    ap.add_argument("--cache", default="", help="folder for the noisy copies' spherical maps")
    ap.add_argument("-r", type=int, default=None, help="icosphere level to run the model at (default: its own)")
    args = ap.parse_args()
    model, info = load_model(args.model)
    r = args.r or model.r
    identity = IMDNet(r=r, widths=(2, 2)).eval()  # zero output layer: returns its input
    iterations = [int(x) for x in args.iterations.split(",")]
    levels = [float(x) for x in args.levels.split(",")]
    if args.meshes:
        files = find_meshes(args.meshes)
        if args.shapes:
            files = [f for f in files if f.stem in set(args.shapes.split(","))]
        what = "given meshes"
    elif (SHARED / "manifest.json").exists():
        names = set(args.shapes.split(",")) if args.shapes else set(info.get("train_shapes", []))
        files = [SHARED / e["file"] for e in json.loads((SHARED / "manifest.json").read_text()) if e["name"] in names]
        what = "training shared meshes"
    else:
        print(f"skipped: no meshes given and the shared meshes are absent ({SHARED})")
        return
    cache = Path(args.cache) if args.cache else None
    methods = ([(f"normals {k}", model, "normals", k) for k in iterations] + [("displ. 10", model, "displacement", 10)]
               + [(f"no net {k}", identity, "normals", k) for k in iterations])
    meshes = []
    for f in files:
        V, F = load_mesh(f)
        V, F, _ = validate_mesh(V, F, orient=True)
        if len(V) <= args.max_vertices:
            meshes.append((f.stem, V, F))
    print(f"model {args.model} run at r={r}; {len(meshes)} {what} (≤ {args.max_vertices} vertices)")
    print("| mesh | b | noisy | " + " | ".join(m[0] for m in methods) + " |")
    print("|---|---|---|" + "---|" * len(methods))
    rows = []
    for name, V, F in meshes:
        for k, b in enumerate(levels):
            noisy = gaussian_normal_noise(V, F, b, seed=k)
            S = noisy_map(name, noisy, F, b, k, cache, model_parametrization(model))
            errs = [angular_error(denoise_mesh(noisy, F, net, r=r, transfer=tr, refine=it, parametrization=S).vertices,
                                  V, F) for _, net, tr, it in methods]
            rows.append((b, angular_error(noisy, V, F), errs))
            print(f"| {name} | {b:g} | {rows[-1][1]:.2f} | " + " | ".join(f"{x:.2f}" for x in errs) + " |",
                  flush=True)
    print("\n| b | meshes | noisy | " + " | ".join(m[0] for m in methods) + " |")
    print("|---|---|---|" + "---|" * len(methods))
    for b in levels:
        sel = [row for row in rows if row[0] == b]
        noisy = np.array([row[1] for row in sel])
        errs = np.array([row[2] for row in sel])
        cells = [f"{errs[:, j].mean():.2f} ({int((errs[:, j] < noisy).sum())})" for j in range(len(methods))]
        print(f"| {b:g} | {len(sel)} | {noisy.mean():.2f} | " + " | ".join(cells) + " |")
    print("\n(mean E_θ in degrees; in brackets: on how many meshes it is below the noisy input's)")


if __name__ == "__main__":
    main()
