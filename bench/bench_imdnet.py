"""IMD-Net benchmarks: one training step (paper model, batch 8) and end-to-end `imd denoise`.

Tables printed:
  1. training step (forward + backward + Adam) time and peak RSS at r=5 and r=6, batch 8, paper widths;
  2. `imdnet.pipeline.denoise_mesh` on a ~15k-vertex shared mesh at the default model's r, at the level it was trained
     at and at r=6 (each once), and on a noisy procedural CAD part (`cad_shape(1001)`, ~15k vertices, b = 0.1
     and 0.5: the guided transfer's two slow cases, the crease rule to its iteration cap and with patch
     guidance) at the model's r: time and peak RSS per stage, and the normal filter's own time (targets on the
     2-core reference machine: <= 5 s end to end at r=6, the filter <= 1 s).

Usage: python bench/bench_imdnet.py [--levels 5,6] [--batch 8] [--skip-train] [--skip-denoise]
"""

from __future__ import annotations

import argparse
import resource
import subprocess
import sys
import time
from pathlib import Path

SHARED = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "meshes"


def _rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def train_step(r: int, batch: int) -> None:
    """Runs in a fresh process so that its peak RSS is its own."""
    import torch

    import icosphere
    from imdnet.losses import edge_topology, total_loss
    from imdnet.models import IMDNet

    torch.manual_seed(0)
    net = IMDNet(r=r)
    opt = torch.optim.Adam(net.parameters(), lr=4.5e-4)
    V, F = icosphere.icosphere(r)
    topo = edge_topology(torch.as_tensor(F.copy()))
    x = torch.tensor(V, dtype=torch.float32)[None].repeat(batch, 1, 1)
    noisy = x + 0.005 * torch.randn_like(x)
    times = []
    for _ in range(2):  # the first step warms up allocators and kernels
        t = time.perf_counter()
        opt.zero_grad()
        total_loss(net(noisy), x, topo, 10.0).total.backward()
        opt.step()
        times.append(time.perf_counter() - t)
    print(f"| {r} | {icosphere.n_vertices(r)} | {batch} | {net.n_parameters()} | {times[0]:.2f} | {times[1]:.2f} "
          f"| {_rss_mb():.0f} |", flush=True)


def denoise_run(mesh: str, r: int | None) -> None:
    from imdnet.pipeline import denoise_mesh, load_default_model
    from sphparam.io import load_mesh

    V, F = load_mesh(mesh)
    rss = {}
    model, _ = load_default_model("cpu", r)
    t = time.perf_counter()
    res = denoise_mesh(V, F, model, progress=lambda stage, frac: rss.__setitem__(stage.split(" ")[0], _rss_mb()))
    total = time.perf_counter() - t
    parts = " ".join(f"{k} {v:.2f}s" + (f"/{rss[k]:.0f}MB" if k in rss else "") for k, v in res.seconds.items())
    filt = f"{res.filter['seconds']:.2f}" if res.filter else "-"
    print(f"| {Path(mesh).stem} | {len(V)} | {res.r} | {total:.2f} | {parts} | {filt} | {_rss_mb():.0f} |",
          flush=True)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--levels", default="5,6")
    ap.add_argument("--batch", type=int, default=8)
    ap.add_argument("--skip-train", action="store_true")
    ap.add_argument("--skip-denoise", action="store_true")
    ap.add_argument("--_train-step", nargs=2, type=int, help=argparse.SUPPRESS)
    ap.add_argument("--_denoise", nargs=2, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args._train_step:
        return train_step(*args._train_step)
    if args._denoise:
        return denoise_run(args._denoise[0], None if args._denoise[1] == "default" else int(args._denoise[1]))
    me = [sys.executable, __file__]
    if not args.skip_train:
        print("\n## training step, paper model (cU-net 28/44/71/114), Adam, L_pos + 10·L_cur")
        print("| r | vertices | batch | parameters | first step s | step s | peak RSS MB |")
        print("|---|---|---|---|---|---|---|")
        for r in (int(x) for x in args.levels.split(",")):
            subprocess.run([*me, "--_train-step", str(r), str(args.batch)], check=True)
    if not args.skip_denoise:
        import json

        from imdnet.pipeline import DEFAULT_MODEL

        if not DEFAULT_MODEL.is_file():
            print(f"\nskipped denoise: no default model at {DEFAULT_MODEL}")
            return
        if not (SHARED / "manifest.json").exists():
            print(f"\nskipped denoise: the shared meshes are absent ({SHARED})")
            return
        entries = json.loads((SHARED / "manifest.json").read_text())
        mesh = min(entries, key=lambda e: abs(e["vertices"] - 15_000))
        print("\n## imd denoise end to end (fresh process each; stage: seconds / peak RSS after it)")
        print("| mesh | vertices | r | total s | stages | filter s (in transfer) | peak RSS MB |\n"
              "|---|---|---|---|---|---|---|")
        from imdnet.checkpoint import load_model

        model, info = load_model(DEFAULT_MODEL)
        # the model's own level, the level it was trained at (if it was re-instantiated) and r=6, once each
        for r in sorted({model.r, int(info.get("r_trained", model.r)), 6}):
            subprocess.run([*me, "--_denoise", str(SHARED / mesh["file"]), str(r)], check=True)
        import tempfile

        from imdnet.noise import gaussian_normal_noise
        from imdnet.shapes import cad_shape
        from sphparam.io import save_mesh

        V, F = cad_shape(1001, n_vertices=15_000)
        with tempfile.TemporaryDirectory() as tmp:
            for b in (0.1, 0.5):
                part = Path(tmp) / f"cad1001_b{b}.ply"
                save_mesh(part, gaussian_normal_noise(V, F, b, seed=0), F)
                subprocess.run([*me, "--_denoise", str(part), str(model.r)], check=True)


if __name__ == "__main__":
    main()
