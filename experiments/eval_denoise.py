"""Does `imd denoise` lower E_θ on noisy copies of held-out meshes, in both connectivities?

For every validation shape of the model (its `val_shapes`, else every shared mesh up to --max-vertices) and every
noise level b (Gaussian along normals, σ = b · mean edge length, fixed seed), the noisy copy is denoised with
`imdnet.pipeline.denoise_mesh` and compared with the clean mesh:
  original connectivity: E_θ / E_D of the denoised user vertices vs the clean vertices;
  icosphere: E_θ of the network output vs the clean mesh pushed through the same remesh operator
  (the paper's protocol), against the noisy remeshing's;
  icosphere vs surface: E_θ of the network output's face normals vs the clean mesh's own face normals at the
  corresponding points (`DenoiseResult.surface_normals_of`), against the noisy remeshing's; "aliasing" is the
  clean remeshing's own error by this measure (how far the paper's reference is from the clean surface);
  "clean in": E_θ of the network's output when the clean remeshing itself is fed in (what it changes on a clean
  input), paper's protocol.
  no net: the original-connectivity output of the same pipeline with the identity instead of the network (the
  normals of the noisy remeshing itself): what resampling and the vertex update do without the network.
Prints one row per (mesh, b) and the mean per b. Used for the first release's model choice (docs/experiments.md).

Usage: python -m experiments.eval_denoise [--model M] [-r R] [--levels 0.1,0.2,0.5] [--seed 0] [--max-vertices 60000]
                                          [--transfer normals|displacement] [--refine K] [--cache DIR]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from experiments._shared import SHARED, noisy_map, surface_angle
from imdnet.checkpoint import load_model, model_parametrization
from imdnet.metrics import angular_error, distance_error
from imdnet.models import IMDNet
from imdnet.noise import gaussian_normal_noise
from imdnet.pipeline import DEFAULT_MODEL, DEFAULT_REFINE, denoise_mesh
from sphparam import validate_mesh
from sphparam.io import load_mesh


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--model", default=str(DEFAULT_MODEL))
    ap.add_argument("--levels", default="0.1,0.2,0.5")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--shapes", default="", help="comma-separated mesh names (default: the model's val_shapes)")
    ap.add_argument("-r", type=int, default=None, help="icosphere level to run the model at (default: its own)")
    ap.add_argument("--max-vertices", type=int, default=60_000)
    ap.add_argument("--transfer", default="normals", help="imdnet.pipeline.denoise_mesh's transfer")
    ap.add_argument("--refine", type=int, default=None, help="its vertex-update iterations (default: its default)")
    ap.add_argument("--cache", default="", help="folder for the noisy copies' spherical maps")
    args = ap.parse_args()
    model, info = load_model(args.model)
    if not (SHARED / "manifest.json").exists():
        print(f"skipped: the shared meshes are absent ({SHARED})")
        return
    entries = json.loads((SHARED / "manifest.json").read_text())
    val = set(args.shapes.split(",")) if args.shapes else set(info.get("val_shapes", []))
    chosen = [e for e in entries if (e["name"] in val if val else e["vertices"] <= args.max_vertices)]
    refine = DEFAULT_REFINE[args.transfer] if args.refine is None else args.refine
    identity = IMDNet(r=args.r or model.r, widths=(2, 2)).eval()  # zero output layer: returns its input
    cache = Path(args.cache) if args.cache else None
    print(f"model {args.model}: r={model.r}, widths={model.widths}, run at r={args.r or model.r}; {len(chosen)} "
          f"held-out shared meshes; transfer {args.transfer}, {refine} iterations")
    print("| mesh | vertices | b | E_θ noisy | E_θ denoised | E_θ no net | E_D noisy | E_D denoised | E_θ noisy (ico) "
          "| E_θ denoised (ico) | ico vs surface: noisy | denoised | aliasing | ico, clean in | seconds |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    rows = []
    for e in chosen:
        V, F = load_mesh(SHARED / e["file"])
        V, F, _ = validate_mesh(V, F, orient=True)
        for k, b in enumerate(float(x) for x in args.levels.split(",")):
            noisy = gaussian_normal_noise(V, F, b, seed=args.seed + k)
            S = noisy_map(e["name"], noisy, F, b, args.seed + k, cache, model_parametrization(model)) \
                if cache else None
            t = time.perf_counter()
            res = denoise_mesh(noisy, F, model, r=args.r, transfer=args.transfer, refine=refine, parametrization=S)
            seconds = time.perf_counter() - t
            gt_ico = res.icosphere_of(V)
            gt_n = res.surface_normals_of(V)
            IF = res.icosphere_faces
            clean_in = denoise_mesh(V, F, model, r=args.r, refine=0, parametrization=res.parametrization)
            control = denoise_mesh(noisy, F, identity, transfer=args.transfer, refine=refine,
                          parametrization=S if S is not None else res.parametrization).vertices
            row = (e["name"], len(V), b, angular_error(noisy, V, F), angular_error(res.vertices, V, F),
                   distance_error(noisy, V), distance_error(res.vertices, V),
                   angular_error(res.remeshed, gt_ico, res.icosphere_faces),
                   angular_error(res.icosphere_vertices, gt_ico, res.icosphere_faces), seconds,
                   angular_error(control, V, F), surface_angle(res.remeshed, IF, gt_n),
                   surface_angle(res.icosphere_vertices, IF, gt_n), surface_angle(gt_ico, IF, gt_n),
                   angular_error(clean_in.icosphere_vertices, clean_in.remeshed, IF))
            rows.append(row)
            print(f"| {row[0]} | {row[1]} | {b:g} | {row[3]:.2f} | {row[4]:.2f} | {row[10]:.2f} | {row[5]:.2e} "
                  f"| {row[6]:.2e} | {row[7]:.2f} | {row[8]:.2f} | {row[11]:.2f} | {row[12]:.2f} | {row[13]:.2f} "
                  f"| {row[14]:.2f} | {row[9]:.1f} |", flush=True)
    print("\n| b | meshes | E_θ noisy → denoised (original) | no net (original) | E_θ noisy → denoised (icosphere) "
          "| icosphere vs surface | lowered in the original connectivity and on the icosphere vs surface, every "
          "mesh | lowered in the paper's icosphere protocol, every mesh |")
    print("|---|---|---|---|---|---|---|---|")
    for b in sorted({r[2] for r in rows}):
        sel = [r for r in rows if r[2] == b]
        m = np.mean(np.array([r[3:14] for r in sel], dtype=float), axis=0)
        worse = [(r[0], [c for c, up in (("original", r[4] >= r[3]), ("icosphere vs surface", r[12] >= r[11]))
                         if up]) for r in sel]
        verdict = "yes" if not any(cs for _, cs in worse) else \
            "no: " + ", ".join(f"{n} ({', '.join(cs)})" for n, cs in worse if cs)
        paper = [r[0] for r in sel if r[8] >= r[7]]
        print(f"| {b:g} | {len(sel)} | {m[0]:.2f}° → {m[1]:.2f}° | {m[7]:.2f}° | {m[4]:.2f}° → {m[5]:.2f}° "
              f"| {m[8]:.2f}° → {m[9]:.2f}° | {verdict} | {'yes' if not paper else 'no: ' + ', '.join(paper)} |")


if __name__ == "__main__":
    main()
