"""Where on the icosphere does the network's error sit, and is its displacement too large?

For every named held-out mesh and noise level b (the noisy copies of `experiments/eval_denoise.py`: Gaussian along the
normals, σ = b · mean edge length, noise seed = the level's index in --levels), the model's icosphere output and
the noisy remeshing are compared with the clean mesh pushed through the same remesh operator (the paper's
protocol), per class of icosphere face: the largest angle between the reference normal of the face and those of
its three edge neighbours ("crease"), in bins of --bins degrees. Flat faces sit inside one facet of the reference,
crease faces next to one of its sharp edges. With --scales, also E_θ of ``remeshed + t · (output − remeshed)``:
the network's displacement scaled by t (t < 1 helping means the network moves the input too far).

Usage: python -m experiments.icosphere_errors [--model M] [--shapes knight] [--levels 0.1,0.2,0.5] [--b 0.1]
                                              [--bins 0,1,10,30,180] [--scales 0.5,0.75] [--cache DIR] [-r R]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from experiments._shared import SHARED, angles, noisy_map
from imdnet.checkpoint import load_model, model_parametrization
from imdnet.metrics import angular_error
from imdnet.noise import gaussian_normal_noise
from imdnet.pipeline import DEFAULT_MODEL, denoise_mesh
from sphparam import validate_mesh
from sphparam.io import load_mesh
from sphparam.mesh import face_adjacency, per_face_normals


def crease(normals: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(T,) the largest angle (degrees) between each face's normal and those of its edge neighbours."""
    A = face_adjacency(faces, int(faces.max()) + 1, "edge").tocoo()
    out = np.zeros(len(faces))
    np.maximum.at(out, A.row, angles(normals[A.row], normals[A.col]))
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--model", default=str(DEFAULT_MODEL))
    ap.add_argument("--shapes", default="knight")
    ap.add_argument("--levels", default="0.1,0.2,0.5", help="the noise levels of eval_denoise (seed = index)")
    ap.add_argument("--b", default="0.1", help="comma-separated levels to report, among --levels")
    ap.add_argument("--bins", default="0,1,10,30,180")
    ap.add_argument("--scales", default="0.5,0.75")
    ap.add_argument("--cache", default="")
    ap.add_argument("-r", type=int, default=None)
    args = ap.parse_args()
    if not (SHARED / "manifest.json").exists():
        print(f"skipped: the shared meshes are absent ({SHARED})")
        return
    model, _ = load_model(args.model)
    entries = {e["name"]: e for e in json.loads((SHARED / "manifest.json").read_text())}
    levels = [float(x) for x in args.levels.split(",")]
    bins = [float(x) for x in args.bins.split(",")]
    scales = [float(x) for x in args.scales.split(",") if x]
    cache = Path(args.cache) if args.cache else None
    print(f"model {args.model}, run at r={args.r or model.r}; paper's protocol, mean E_θ (°) per face class")
    head = " | ".join(f"crease [{lo:g}, {hi:g})° share / noisy / denoised" for lo, hi in zip(bins, bins[1:]))
    print(f"| mesh | b | {head} | all noisy / denoised | " + " | ".join(f"displacement × {t:g}" for t in scales) + " |")
    print("|---|---|" + "---|" * (len(bins) - 1) + "---|" + "---|" * len(scales))
    for name in args.shapes.split(","):
        V, F = load_mesh(SHARED / entries[name]["file"])
        V, F, _ = validate_mesh(V, F, orient=True)
        for b in (float(x) for x in args.b.split(",")):
            k = levels.index(b)
            noisy = gaussian_normal_noise(V, F, b, seed=k)
            S = noisy_map(name, noisy, F, b, k, cache, model_parametrization(model)) if cache else None
            res = denoise_mesh(noisy, F, model, r=args.r, parametrization=S)
            IF, X0, X = res.icosphere_faces, res.remeshed, res.icosphere_vertices
            gt = res.icosphere_of(V)
            ref = per_face_normals(gt, IF)
            err0, err = angles(per_face_normals(X0, IF), ref), angles(per_face_normals(X, IF), ref)
            c = crease(ref, IF)
            cells = []
            for lo, hi in zip(bins, bins[1:]):
                m = (c >= lo) & ((c < hi) if hi < bins[-1] else (c <= hi))
                cells.append(f"{100 * m.mean():.1f} % / {err0[m].mean():.2f} / {err[m].mean():.2f}" if m.any()
                             else "0 %")
            scaled = [f"{angular_error(X0 + t * (X - X0), gt, IF):.2f}" for t in scales]
            print(f"| {name} | {b:g} | {' | '.join(cells)} | {err0.mean():.2f} / {err.mean():.2f} | "
                  + " | ".join(scaled) + " |", flush=True)


if __name__ == "__main__":
    main()
