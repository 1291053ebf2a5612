"""Which model makes the better `imd denoise`? Validation measures of the model issue, for several model files.

For every model given (e.g. a run's `epochs/epoch_*.safetensors`, its `best.safetensors` and the shipped default),
on the validation shapes (the shared meshes among the first model's `val_shapes`, and with --real-cad DIR the
validation parts of `imd dataset cad`'s `split.json`), at every noise level b (the noise of `imd bench`,
`imdnet.benchmark.noisy_copy`, seed 0; meshes normalised to a bbox diagonal of 1):
  field       E_θ of the network's icosphere output against the *clean surface* at the corresponding points
              (`DenoiseResult.surface_normals_of`; "field noisy": the noisy remeshing's, what the network got);
  aliasing    the same measure for the *clean* mesh pushed through the same remesh operator: the floor of the
              field at this level (what the icosphere cannot represent of the surface);
  imd E_θ     `imdnet.pipeline.denoise_mesh` with its defaults (guided transfer) in the user's connectivity, and
              its E_D.
The spherical maps of the noisy copies are shared by every model (cached with --cache), so only the network and
the transfer run per model. Prints the mean per (model, group, b), then one line per model with the mean over
groups and levels of each measure's ratio to the first model's (below 1: better than the first).

Every model runs at icosphere level -r (default 6, the level `imd denoise` runs the default model at).

Usage (from the repository root): python -m experiments.eval_checkpoints MODEL [MODEL ...] [--real-cad DIR]
           [--levels 0.1,0.2,0.5] [--cache DIR] [--shapes a,b] [--max-parts N] [-r 6] [--results DIR]
"""

from __future__ import annotations

import argparse
import hashlib
import json
from pathlib import Path

import numpy as np

from experiments._shared import noisy_map, surface_angle
from experiments.eval_guided import normalised, shapes
from imdnet.benchmark import noisy_copy
from imdnet.checkpoint import model_parametrization
from imdnet.metrics import angular_error, distance_error
from imdnet.pipeline import denoise_mesh, from_pretrained
from sphparam import validate_mesh


def label(path: str) -> str:
    p = Path(path)
    return f"{p.parent.name}/{p.name}"


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("models", nargs="+")
    ap.add_argument("--levels", default="0.1,0.2,0.5")
    ap.add_argument("--shapes", default="", help="shared mesh names (default: the first model's val_shapes)")
    ap.add_argument("--real-cad", default="", help="folder made by `imd dataset cad` (its validation parts)")
    ap.add_argument("--max-parts", type=int, default=0, help="at most this many real CAD parts (0: all)")
    ap.add_argument("--cache", default="", help="folder for the noisy copies' spherical maps")
    ap.add_argument("-r", type=int, default=6, help="icosphere level every model runs at (the weights do not "
                                                    "depend on it; 0: each model's own)")
    ap.add_argument("--results", default="", help="folder keeping each model's rows (by file hash and level), so "
                                                  "that a model already scored is not run again")
    args = ap.parse_args()
    levels = [float(x) for x in args.levels.split(",")]
    cache = Path(args.cache) if args.cache else None
    models = [(model, model.info) for model in (from_pretrained(m, r=args.r or None) for m in args.models)]
    methods = {model_parametrization(info) for _, info in models}
    if len(methods) > 1:  # the noisy copies' maps are shared by every model
        raise SystemExit(f"the models were trained with different spherical maps ({', '.join(sorted(methods))}): "
                         "compare them in separate runs")
    method = methods.pop()
    # the validation shapes of experiments.eval_guided, without its procedural parts
    found = shapes(argparse.Namespace(shapes=args.shapes, cad=0, cache=args.cache, cad_vertices=15000,
                                      real_cad=args.real_cad), models[0][1])
    real = [x for x in found if x[0] == "real cad"]
    cases = []
    for group, name, V, F in [x for x in found if x[0] != "real cad"] + real[: args.max_parts or None]:
        V, F, _ = validate_mesh(V, F, orient=True)
        V = normalised(V)
        for b in levels:
            noisy = noisy_copy(V, F, b, 0, name)
            cases.append((group, name, b, V, F, noisy, noisy_map(name, noisy, F, b, 0, cache, method)))
    print(f"{len(cases)} cases: " + ", ".join(f"{g} {sum(c[0] == g for c in cases) // len(levels)}"
                                              for g in ("shared", "real cad")))
    rows = []
    for path, (model, info) in zip(args.models, models):
        key = f"{hashlib.sha256(Path(path).read_bytes()).hexdigest()[:16]}_r{model.r}_{len(cases)}.json"
        kept = Path(args.results) / key if args.results else None
        if kept is not None and kept.exists():
            rows += [{**row, "model": path} for row in json.loads(kept.read_text())]
            print(f"kept {path} ({kept.name})", flush=True)
            continue
        mine = []
        for group, name, b, V, F, noisy, S in cases:
            res = denoise_mesh(noisy, F, model, parametrization=S)
            gt = res.surface_normals_of(V)
            mine.append({"model": path, "group": group, "b": b, "mesh": name,
                         "field_noisy": surface_angle(res.remeshed, res.icosphere_faces, gt),
                         "field": surface_angle(res.icosphere_vertices, res.icosphere_faces, gt),
                         "aliasing": surface_angle(res.icosphere_of(V), res.icosphere_faces, gt),
                         "imd": float(angular_error(res.vertices, V, F)),
                         "E_D": float(distance_error(res.vertices, V)),
                         "noisy": float(angular_error(noisy, V, F))})
        rows += mine
        if kept is not None:
            kept.parent.mkdir(parents=True, exist_ok=True)
            kept.write_text(json.dumps(mine))
        print(f"done {path} at r={model.r} (steps {info.get('steps', '?')}, epoch {info.get('epoch', '?')})",
              flush=True)
    print("\n| model | group | b | meshes | E_θ noisy | field noisy | field | aliasing | imd E_θ | imd E_D |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    means = {}
    for path in args.models:
        for group in ("shared", "real cad"):
            for b in levels:
                sel = [r for r in rows if r["model"] == path and r["group"] == group and r["b"] == b]
                if not sel:
                    continue
                m = {k: float(np.mean([r.get(k, np.nan) for r in sel]))
                     for k in ("noisy", "field_noisy", "field", "aliasing", "imd", "E_D")}
                means[path, group, b] = m
                print(f"| {label(path)} | {group} | {b:g} | {len(sel)} | {m['noisy']:.2f} | "
                      f"{m['field_noisy']:.2f} | {m['field']:.2f} | {m['aliasing']:.2f} | {m['imd']:.2f} | "
                      f"{m['E_D']:.2e} |")
    print("\n| model | field / first's | imd E_θ / first's | imd E_D / first's | field ≥ 30 % below first's, "
          "every cell |\n|---|---|---|---|---|")
    first = args.models[0]
    for path in args.models:
        keys = [k[1:] for k in means if k[0] == path]
        ratio = {q: float(np.mean([means[(path, *k)][q] / means[(first, *k)][q] for k in keys]))
                 for q in ("field", "imd", "E_D")}
        ok = all(means[(path, *k)]["field"] <= 0.7 * means[(first, *k)]["field"] for k in keys)
        print(f"| {label(path)} | {ratio['field']:.3f} | {ratio['imd']:.3f} | {ratio['E_D']:.3f} | "
              f"{'yes' if ok else 'no'} |")


if __name__ == "__main__":
    main()
