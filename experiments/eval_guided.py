"""Does the default `imd denoise` beat the classical filters in the user's own connectivity?

The acceptance table of the guided transfer: on the model's validation shared meshes (its `val_shapes` that are in
`../shared/data/meshes`), on procedural CAD parts (`imdnet.shapes.cad_shape`, isotropically remeshed to about
15k vertices, seeds 1001.. which no training set of the project uses) and, with --real-cad DIR, on the
validation parts of the real CAD parts that `imd dataset cad` prepared in DIR (its `split.json`), at every noise
level b (Gaussian along the normals, σ = b · mean edge length, the noise of `imd bench`:
`imdnet.benchmark.noisy_copy`, seed 0), compare
  noisy       the input;
  imd         `imdnet.pipeline.denoise_mesh` with its defaults (the "guided" transfer, strength measured on the input);
  normals     the previous default transfer ("normals", 3 iterations), same network pass;
  bnf, gnf    the project's bilateral and guided normal filters with their published defaults;
scored against the clean mesh: E_θ (mean face-normal angle, degrees), E_D (mean vertex distance) and the
two-sided Hausdorff distance (`sphparam.hausdorff`, surface-sampled), both relative to the bounding-box
diagonal. Meshes are normalised (bbox diagonal 1) first. Prints one row per (mesh, b), then the means per group
and b with the verdicts of the acceptance: mean E_θ of imd ≤ BNF and ≤ GNF; on the CAD parts (procedural and
real) ≤ 0.8 × the better of the two; never above the noisy input on any mesh; mean E_D at most 10 % above the
better classical filter's.

Usage (from the repository root): python -m experiments.eval_guided [--levels 0.1,0.2,0.5] [--cad 10]
           [--cad-vertices 15000] [--shapes a,b] [--real-cad DIR] [--cache DIR]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from experiments._shared import SHARED, noisy_map
from imdnet.baselines import bilateral_normal_filter, guided_normal_filter
from imdnet.benchmark import noisy_copy
from imdnet.checkpoint import load_model, model_parametrization
from imdnet.metrics import angular_error, distance_error
from imdnet.pipeline import DEFAULT_MODEL, denoise_mesh
from imdnet.shapes import cad_shape
from sphparam import hausdorff, validate_mesh
from sphparam.io import load_mesh, save_mesh
from sphparam.mesh import bbox_normalization

METHODS = ("noisy", "imd", "normals", "bnf", "gnf")


def normalised(V: np.ndarray) -> np.ndarray:
    """``V`` with its bounding box centred at 0 and a bounding-box diagonal of 1."""
    centre, scale = bbox_normalization(V)
    return (V - centre) / scale


def shapes(args, info) -> list[tuple[str, str, np.ndarray, np.ndarray]]:
    """(group, name, V, F): the validation shared meshes, then the procedural CAD parts (cached as PLY)."""
    out = []
    if (SHARED / "manifest.json").exists():
        val = set(args.shapes.split(",")) if args.shapes else set(info.get("val_shapes", []))
        for e in json.loads((SHARED / "manifest.json").read_text()):
            if e["name"] in val:
                V, F = load_mesh(SHARED / e["file"])
                out.append(("shared", e["name"], V, F))
    else:
        print(f"note: the shared meshes are absent ({SHARED}); CAD parts only")
    for k in range(args.cad):
        name = f"cad{1001 + k}"
        path = Path(args.cache) / f"{name}_{args.cad_vertices}.ply" if args.cache else None
        if path is not None and path.exists():
            V, F = load_mesh(path)
        else:
            V, F = cad_shape(1001 + k, n_vertices=args.cad_vertices)
            if path is not None:
                path.parent.mkdir(parents=True, exist_ok=True)
                save_mesh(path, V, F)
        out.append(("cad", name, V, F))
    if args.real_cad:
        root = Path(args.real_cad)
        split = json.loads((root / "split.json").read_text())
        n = args.cad_vertices if args.cad_vertices in split["vertices"] else split["vertices"][0]
        for part in split["val"]:
            path = root / f"{Path(part).stem}_{n}.ply"
            if path.exists():
                out.append(("real cad", Path(part).stem, *load_mesh(path)))
            else:
                print(f"note: {path.name} is missing (its remeshing failed?): skipped")
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--model", default=str(DEFAULT_MODEL))
    ap.add_argument("--levels", default="0.1,0.2,0.5")
    ap.add_argument("--cad", type=int, default=10, help="number of procedural CAD parts")
    ap.add_argument("--cad-vertices", type=int, default=15000)
    ap.add_argument("--shapes", default="", help="comma-separated shared mesh names (default: the model's "
                                                 "val_shapes)")
    ap.add_argument("--real-cad", default="", help="folder made by `imd dataset cad` (its validation parts)")
    ap.add_argument("--cache", default="", help="folder for the CAD parts and the noisy copies' spherical maps")
    args = ap.parse_args()
    model, info = load_model(args.model)
    method = model_parametrization(info)  # the map `imd denoise` would make for this model
    cache = Path(args.cache) if args.cache else None
    levels = [float(x) for x in args.levels.split(",")]
    print("| group | mesh | vertices | b | b estimated | " + " | ".join(f"E_θ {m}" for m in METHODS) + " | "
          + " | ".join(f"E_D {m}" for m in METHODS[1:]) + " | Hausdorff imd | Hausdorff best classical | "
          "seconds imd |")
    print("|" + "---|" * (7 + 2 * len(METHODS)))
    rows = []
    for group, name, V, F in shapes(args, info):
        V, F, _ = validate_mesh(V, F, orient=True)
        V = normalised(V)
        for b in levels:
            noisy = noisy_copy(V, F, b, 0, name)
            S = noisy_map(name, noisy, F, b, 0, cache, method)
            t = time.perf_counter()
            res = denoise_mesh(noisy, F, model, parametrization=S)
            seconds = time.perf_counter() - t
            out = {"noisy": noisy, "imd": res.vertices,
                   "normals": denoise_mesh(noisy, F, model, transfer="normals", parametrization=S).vertices,
                   "bnf": bilateral_normal_filter(noisy, F), "gnf": guided_normal_filter(noisy, F)}
            et = {m: float(angular_error(X, V, F)) for m, X in out.items()}
            ed = {m: float(distance_error(X, V)) for m, X in out.items()}
            best = min(("bnf", "gnf"), key=lambda m: et[m])
            hd = {m: hausdorff(V, F, out[m], F, n_samples=50_000)["hausdorff"] for m in ("imd", best)}
            row = {"group": group, "mesh": name, "b": b, "E_theta": et, "E_D": ed, "H_imd": hd["imd"],
                   "H_best": hd[best], "b_est": res.noise_estimate}
            rows.append(row)
            print(f"| {group} | {name} | {len(V)} | {b:g} | {res.noise_estimate:.3f} | "
                  + " | ".join(f"{et[m]:.2f}" for m in METHODS) + " | "
                  + " | ".join(f"{ed[m]:.2e}" for m in METHODS[1:]) + f" | {hd['imd']:.2e} | {hd[best]:.2e} "
                  f"| {seconds:.1f} |", flush=True)
    print("\n| group | b | meshes | " + " | ".join(f"E_θ {m}" for m in METHODS) + " | "
          + " | ".join(f"E_D {m}" for m in METHODS[1:]) + " | Hausdorff imd / best classical | imd ≤ BNF, GNF "
          "| imd ≤ 0.8 × better (CAD) | imd below noisy, every mesh | E_D imd ≤ 1.1 × better classical |")
    print("|" + "---|" * (9 + 2 * len(METHODS)))
    for group in ("shared", "cad", "real cad", "all"):
        for b in levels:
            sel = [r for r in rows if r["b"] == b and group in ("all", r["group"])]
            if not sel:
                continue
            et = {m: float(np.mean([r["E_theta"][m] for r in sel])) for m in METHODS}
            ed = {m: float(np.mean([r["E_D"][m] for r in sel])) for m in METHODS}
            better = min(et["bnf"], et["gnf"])
            ed_better = ed["bnf"] if et["bnf"] <= et["gnf"] else ed["gnf"]
            up = [r["mesh"] for r in sel if r["E_theta"]["imd"] >= r["E_theta"]["noisy"]]
            ratio = f"{et['imd'] / better:.2f}× ({'yes' if et['imd'] <= 0.8 * better else 'no'})" \
                if group in ("cad", "real cad") else "—"
            print(f"| {group} | {b:g} | {len(sel)} | " + " | ".join(f"{et[m]:.2f}" for m in METHODS) + " | "
                  + " | ".join(f"{ed[m]:.2e}" for m in METHODS[1:])
                  + f" | {np.mean([r['H_imd'] for r in sel]):.2e} / {np.mean([r['H_best'] for r in sel]):.2e} "
                  f"| {'yes' if et['imd'] <= min(et['bnf'], et['gnf']) else 'no'} | {ratio} "
                  f"| {'yes' if not up else 'no: ' + ', '.join(up)} "
                  f"| {ed['imd'] / ed_better:.2f}× ({'yes' if ed['imd'] <= 1.1 * ed_better else 'no'}) |")


if __name__ == "__main__":
    main()
