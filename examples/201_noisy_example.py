"""The bundled example: a CAD-like part made by the project's own generator, with synthetic noise.

Writes OUT_DIR/example_clean.ply and OUT_DIR/example_noisy.ply (Gaussian noise along the vertex normals,
σ = b · mean edge length, b = 0.3 by default) — the input of `make demo`.

Usage: python examples/201_noisy_example.py [OUT_DIR] [--b 0.3] [--seed 0]
"""

from __future__ import annotations

import argparse
from pathlib import Path

from imdnet.metrics import angular_error
from imdnet.noise import gaussian_normal_noise
from imdnet.shapes import example_part
from sphparam.io import save_mesh


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("out_dir", nargs="?", default="demo_out")
    ap.add_argument("--b", type=float, default=0.3)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    out = Path(args.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    V, F = example_part()
    noisy = gaussian_normal_noise(V, F, args.b, seed=args.seed)
    save_mesh(out / "example_clean.ply", V, F)
    save_mesh(out / "example_noisy.ply", noisy, F)
    print(f"example part: {len(V)} vertices, {len(F)} faces; noise b={args.b}: "
          f"E_θ(noisy, clean) = {angular_error(noisy, V, F):.2f}°")
    print(f"wrote {out / 'example_clean.ply'} and {out / 'example_noisy.ply'}")


if __name__ == "__main__":
    main()
