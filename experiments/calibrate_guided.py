"""Calibrate the guided transfer's rules (`imdnet.guided.STRENGTH_TABLE`, `imdnet.guided.CREASE_ANGLE`).

Only shapes that no evaluation uses: the default model's training shared meshes max_planck, homer, fish,
bumpy_cube; procedural CAD parts `cad_shape(2001..)` (`experiments/eval_guided.py` scores seeds 1001..); and, with
--real-cad DIR (a folder made by `imd dataset cad`), the real CAD parts of `CALIBRATION_PARTS`, all on the
*training* side of its split. For every shape and noise level b (the noise of `imd bench`) the noisy copy goes
through the network (the shipped default model, or --model) once (`imdnet.pipeline.denoise_mesh`, its
spherical map cached with --cache); then
`imdnet.guided.guided_filter` runs with the network's face guidance for
  crease family: constant widths on the normals (`SIGMA_N`, decay 1) and on the guidance (`SIGMA_G`), 1 or 2
                 rounds, each round stopped after each count of `ITERS`;
  patch family:  patch guidance only (`SIGMA_P`), 1 to 3 rounds of each count of `ITERS`;
  polish family: the patch rule of the table's row at b = 0.5 (σ_p 0.25, 20 iterations) for 1 or 2 rounds, then a
                 polish of each count of `POLISH_ITERS` at each constant width of `POLISH_SIGMA_N`, with the
                 network's range term at each width of `POLISH_SIGMA_G` in both;
  smooth rule:   `imdnet.guided.strength(b, "smooth")` with its stopping rule (the rows kept from the previous
                 calibration, docs/experiments.md);
each result scored by E_θ against the clean mesh, with its residual (RMS displacement along the normals / the
estimated noise) and its `median_dihedral`; beside them the project's BNF and GNF. Records go to --records
(resumable).

Prints per b, with each group's ratio mean E_θ / mean E_θ of the better classical filter (shared meshes,
procedural CAD, real CAD):
  the best crease rules for the two CAD groups (smallest of the larger of their ratios); a crease-family rule
  stops at the first count of ITERS whose residual reaches its ratio `stop` (else at the cap): an approximation of
  the filter's stopping rule, which checks at `imdnet.guided.CHECKPOINTS`;
  the best rules for the shared meshes;
  the switch of `imdnet.guided.adaptive_filter` between the table's crease and smooth rules (the table's rows
  at b) for thresholds on the median angle of the crease result.

Usage (from the repository root): python -m experiments.calibrate_guided --records FILE [--levels 0.1,0.2,0.5]
           [--shapes a,b] [--cad 4] [--cad-vertices 15000] [--real-cad DIR] [--cache DIR] [--model FILE]
(the records hold one model's cells: give each model its own FILE)
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
from pathlib import Path

import numpy as np

from experiments._shared import SHARED, noisy_map
from experiments.eval_guided import normalised
from imdnet.baselines import bilateral_normal_filter, guided_normal_filter
from imdnet.benchmark import noisy_copy
from imdnet.checkpoint import load_model, model_parametrization
from imdnet.guided import (
    STRENGTH_TABLE,
    estimate_noise,
    face_guidance,
    guided_filter,
    median_dihedral,
    strength,
)
from imdnet.metrics import angular_error
from imdnet.pipeline import DEFAULT_MODEL, denoise_mesh
from imdnet.shapes import cad_shape
from sphparam import validate_mesh
from sphparam.io import load_mesh
from sphparam.mesh import mean_edge_length, per_vertex_normals

SIGMA_N = (0.15, 0.2, 0.25, 0.35)
SIGMA_G = (0.15, 0.3, np.inf)
SIGMA_P = (0.2, 0.25, 0.35)
ITERS = (5, 10, 20, 40)
STOPS = (0.8, 0.9, 1.0, 1.1, np.inf)
THRESHOLDS = (1.0, 1.5, 1.8, 2.0, 2.5, 3.0)
POLISH_SIGMA_N = (0.25, 0.3, 0.35, 0.4)
POLISH_ITERS = (12, 16, 24)
POLISH_SIGMA_G = (0.3, 0.5, np.inf)  # the guidance term in the patch and polish rounds
#: Real CAD parts of the calibration (stems of `imd dataset cad` outputs; training side of the split), a spread
#: over the source collections.
CALIBRATION_PARTS = (
    "abb_abb_irb4400_support__meshes__irb4400l_30_243__visual__link_6",
    "abbexp_abb_irb52_support__meshes__irb52_7_145__visual__link_2",
    "abbexp_abb_irb6650s_support__meshes__irb6650s_125_350__visual__link_4",
    "abbexp_abb_irb6700_support__meshes__irb6700_200_260__visual__link_2",
    "exrobotdata_robots__allegro_hand_description__meshes__link_12.0_right",
    "exrobotdata_robots__bolt_description__meshes__stl__bolt_upper_leg_left_side",
    "exrobotdata_robots__pr2_description__meshes__base_v0__caster",
    "exrobotdata_robots__tiago_description__meshes__torso__torso_lift_without_arm",
    "kortex_kortex_description__arms__gen3_lite__6dof__meshes__arm_link",
    "kuka_kuka_kr10_support__meshes__kr10r1420__visual__link_6",
)
TARGET = {"shared": 1.0, "cad": 0.8, "real cad": 0.8}


def records(noisy, F, V, G, b):
    """{key: (E_θ, residual, median angle)} for every rule of the families (see the module docstring)."""
    Nv = per_vertex_normals(noisy, F)
    sigma = b * mean_edge_length(noisy, F)

    def score(Y):
        residual = float(np.sqrt(np.mean(np.einsum("ij,ij->i", Y - noisy, Nv) ** 2)) / sigma)
        return float(angular_error(Y, V, F)), residual, median_dihedral(Y, F)

    out = {}
    for sg, sn in itertools.product(SIGMA_G, SIGMA_N):
        common = {"sigma_n": sn, "sigma_n_min": sn, "sigma_g": sg, "decay": 1.0}
        for k in ITERS:
            one = guided_filter(noisy, F, G, normal_iters=k, **common).vertices
            out[f"n,{sn},{sg},{k},1"] = score(one)
            out[f"n,{sn},{sg},{k},2"] = score(guided_filter(one, F, G, normal_iters=k, **common).vertices)
    for sp, k in itertools.product(SIGMA_P, ITERS):
        Y = noisy
        for rounds in (1, 2, 3):
            Y = guided_filter(Y, F, G, sigma_n=np.inf, sigma_g=np.inf, sigma_p=sp, normal_iters=k).vertices
            out[f"p,{sp},{k},{rounds}"] = score(Y)
    out["smooth"] = score(guided_filter(noisy, F, G, **strength(b, "smooth"), noise=b).vertices)
    for sg in POLISH_SIGMA_G:
        Y = noisy
        for rounds in (1, 2):
            Y = guided_filter(Y, F, G, sigma_n=np.inf, sigma_g=sg, sigma_p=0.25, normal_iters=20).vertices
            for sn, k in itertools.product(POLISH_SIGMA_N, POLISH_ITERS):
                out[f"polish,{sg},{rounds},{sn},{k}"] = score(
                    guided_filter(Y, F, G, sigma_n=sn, sigma_n_min=sn, sigma_g=sg, normal_iters=k).vertices)
    return out


def crease_rules():
    """{name: function(cell) -> (E_θ, median angle)} of the crease and patch families."""
    rules = {}
    for sn, sg, rounds, stop, cap in itertools.product(SIGMA_N, SIGMA_G, (1, 2), STOPS, ITERS):
        def rule(cell, a=(sn, sg, rounds, stop, cap)):
            for k in ITERS:
                if k > a[4]:
                    break
                e, residual, angle = cell[f"n,{a[0]},{a[1]},{k},{a[2]}"]
                if residual >= a[3]:
                    break
            return e, angle
        rules[f"sigma_n {sn:g}, sigma_g {sg:g}, rounds {rounds}, stop {stop:g}, cap {cap}"] = rule
    for sp, k, rounds in itertools.product(SIGMA_P, ITERS, (1, 2, 3)):
        rules[f"sigma_p {sp:g}, iters {k}, rounds {rounds}"] = lambda cell, key=f"p,{sp},{k},{rounds}": cell[key][::2]
    rules["smooth"] = lambda cell: cell["smooth"][::2]
    for sg, rounds, sn, k in itertools.product(POLISH_SIGMA_G, (1, 2), POLISH_SIGMA_N, POLISH_ITERS):
        rules[f"sigma_p 0.25, sigma_g {sg:g}, iters 20, rounds {rounds}, polish {sn:g} x {k}"] = \
            lambda cell, key=f"polish,{sg},{rounds},{sn},{k}": cell[key][::2]
    return rules


def _rule_name(p) -> str:
    """The name in `crease_rules` of the rule with parameters ``p`` (a row of the table); "smooth" for a
    narrowing schedule (decay < 1)."""
    if p["decay"] < 1.0:
        return "smooth"
    if np.isfinite(p["sigma_p"]) and p["polish_iters"] > 0:
        return (f"sigma_p {p['sigma_p']:g}, sigma_g {p['sigma_g']:g}, iters {p['normal_iters']}, rounds {p['rounds']}, "
                f"polish {p['polish_sigma_n']:g} x {p['polish_iters']}")
    if np.isfinite(p["sigma_p"]):
        return f"sigma_p {p['sigma_p']:g}, iters {p['normal_iters']}, rounds {p['rounds']}"
    return (f"sigma_n {p['sigma_n']:g}, sigma_g {p['sigma_g']:g}, rounds {p['rounds']}, stop {p['stop']:g}, "
            f"cap {p['normal_iters']}")


def meshes(args):
    out = []
    if (SHARED / "manifest.json").exists():
        wanted = set(args.shapes.split(",")) if args.shapes else set()
        out += [("shared", e["name"], lambda e=e: load_mesh(SHARED / e["file"]))
                for e in json.loads((SHARED / "manifest.json").read_text()) if e["name"] in wanted]
    out += [("cad", f"cad{2001 + k}", lambda k=k: cad_shape(2001 + k, n_vertices=args.cad_vertices))
            for k in range(args.cad)]
    if args.real_cad:
        root = Path(args.real_cad)
        split = json.loads((root / "split.json").read_text())
        train = {Path(p).stem for p in split["train"]}
        for stem in CALIBRATION_PARTS:
            if stem not in train:
                raise SystemExit(f"{stem} is not a training part of {root / 'split.json'}")
            out.append(("real cad", stem, lambda p=root / f"{stem}_{args.cad_vertices}.ply": load_mesh(p)))
    return out


def ratios(cells, f):
    """{group: mean E_θ of f / mean E_θ of the better classical filter}."""
    groups = sorted({g for g, _ in cells})
    return {g: float(np.mean([f(c) for h, c in cells if h == g])
                     / np.mean([min(c["bnf"], c["gnf"]) for h, c in cells if h == g])) for g in groups}


def shown(ratio):
    return ", ".join(f"{g} {r:.3f}" for g, r in ratio.items())


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--records", required=True, help="JSON file of the records (resumable)")
    ap.add_argument("--levels", default="0.1,0.2,0.5")
    ap.add_argument("--shapes", default="max_planck,homer,fish,bumpy_cube")
    ap.add_argument("--cad", type=int, default=4, help="procedural CAD parts, seeds 2001..")
    ap.add_argument("--cad-vertices", type=int, default=15000)
    ap.add_argument("--real-cad", default="", help="folder made by `imd dataset cad`")
    ap.add_argument("--cache", default="")
    ap.add_argument("--model", default=str(DEFAULT_MODEL), help="model file whose field guides the filter")
    args = ap.parse_args()
    model, info = load_model(args.model)
    method = model_parametrization(info)  # the map `imd denoise` would make for this model
    cache = Path(args.cache) if args.cache else None
    path = Path(args.records)
    store = json.loads(path.read_text()) if path.exists() else {}
    levels = [float(x) for x in args.levels.split(",")]
    groups = {}
    for group, name, load in meshes(args):
        groups[name] = group
        todo = [b for b in levels if f"{name},{b:g}" not in store]
        if not todo:
            continue
        V, F, _ = validate_mesh(*load(), orient=True)
        V = normalised(V)
        for b in todo:
            noisy = noisy_copy(V, F, b, 0, name)
            res = denoise_mesh(noisy, F, model, parametrization=noisy_map(name, noisy, F, b, 0, cache, method),
                               refine=0)
            G = face_guidance(res.parametrization, F, res.r, per_vertex_normals(res.icosphere_vertices,
                                                                            res.icosphere_faces))
            cell = records(noisy, F, V, G, estimate_noise(noisy, F))
            cell["bnf"] = float(angular_error(bilateral_normal_filter(noisy, F), V, F))
            cell["gnf"] = float(angular_error(guided_normal_filter(noisy, F), V, F))
            store[f"{name},{b:g}"] = cell
            tmp = path.with_suffix(".tmp")
            tmp.write_text(json.dumps(store))
            os.replace(tmp, path)
            print(f"{name} b={b:g}: BNF {cell['bnf']:.2f}°, GNF {cell['gnf']:.2f}°", flush=True)
    rules = crease_rules()
    for b in levels:
        cells = [(groups[k.rsplit(",", 1)[0]], c) for k, c in store.items()
                 if k.rsplit(",", 1)[0] in groups and float(k.rsplit(",", 1)[1]) == b]
        if not cells:
            continue
        print(f"\n## b = {b:g}: {len(cells)} cells")
        scored = {name: ratios(cells, lambda c, f=f: f(c)[0]) for name, f in rules.items()}
        cad = [g for g in ("cad", "real cad") if any(h == g for h, _ in cells)]
        if cad:
            print("best crease rules (CAD groups):")
            for name in sorted(scored, key=lambda n: max(scored[n][g] for g in cad))[:4]:
                print(f"  {name}: {shown(scored[name])}")
        if any(h == "shared" for h, _ in cells):
            print("best rules for the shared meshes:")
            for name in sorted(scored, key=lambda n: scored[n]["shared"])[:3]:
                print(f"  {name}: {shown(scored[name])}")
        key, smooth = _rule_name(strength(b, "crease")), _rule_name(strength(b, "smooth"))
        if key not in rules or smooth not in rules or b not in STRENGTH_TABLE["smooth"][:, 0]:
            print(f"(the table's rules at b = {b:g} are not in the families: no switch table)")
            continue
        print(f"switch: crease rule ({key}) unless its median angle exceeds T, then the smooth rule ({smooth}):")
        for T in THRESHOLDS:
            def switched(c, T=T, key=key, smooth=smooth):
                e, angle = rules[key](c)
                return e if angle <= T else rules[smooth](c)[0]
            ratio = ratios(cells, switched)
            ok = all(r <= TARGET[g] for g, r in ratio.items())
            print(f"  T = {T:g}°: {shown(ratio)}{'  (meets every target)' if ok else ''}")


if __name__ == "__main__":
    main()
