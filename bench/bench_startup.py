"""Start-up benchmark of the `imd` command line: import times, and the first `imd denoise` cold and warm.

Tables printed:
  1. wall time (best of 3, each in a fresh process) of `imd --help`, `imd noise --help`, `imd remesh --help`,
     `imd repair --help`, `imd denoise --help` and of `imd noise` on a small mesh (a whole command that needs
     no network), and whether each imported torch (target on the 2-core reference machine: < 1.5 s for each
     `--help`; torch only for the commands that run the network);
  2. `imd denoise` of a noisy ~15k-vertex CAD part (`imdnet.shapes.example_part(15000)`, b = 0.2) at the model's
     level, twice with an empty numba cache (NUMBA_CACHE_DIR, a temporary folder): cold (numba compiles the
     kernels) then warm, wall time and whether the compile notice was printed (it must be, cold, and not, warm).

Usage: python bench/bench_startup.py [--repeat 3] [--skip-denoise] [--vertices 15000] [--level R]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

NOTICE = "compiling geometry kernels"

#: report whether torch got imported: `imd ARGS` run in-process, then a look at sys.modules (on stderr)
_PROBE = ("import sys; sys.argv = ['imd'] + sys.argv[1:]\n"
          "from imd_cli.app import app\n"
          "try:\n    app()\nexcept SystemExit:\n    pass\n"
          "print('torch imported:', 'torch' in sys.modules, file=sys.stderr)\n")


def _imd() -> list[str]:
    """The `imd` script of this interpreter's environment (what a user runs), else `python -m imd_cli`."""
    script = Path(sys.executable).with_name("imd")
    return [str(script)] if script.is_file() else [sys.executable, "-m", "imd_cli"]


def _wall(cmd: list[str], env: dict | None = None) -> tuple[float, subprocess.CompletedProcess]:
    t = time.perf_counter()
    res = subprocess.run(cmd, capture_output=True, text=True, env=env)
    return time.perf_counter() - t, res


def startup(repeat: int, workdir: Path) -> None:
    import icosphere
    from sphparam.io import save_mesh

    V, F = icosphere.icosphere(3)
    small = workdir / "small.ply"
    save_mesh(small, V * [1.0, 1.5, 2.0], F)
    cases = [["--help"], ["noise", "--help"], ["remesh", "--help"], ["repair", "--help"], ["denoise", "--help"],
             ["noise", str(small), "-o", str(workdir / "small_noisy.ply"), "-b", "0.2"]]
    print("| command | best of %d (s) | imports torch |" % repeat)
    print("|---|---|---|")
    for args in cases:
        best = float("inf")
        for _ in range(repeat):
            seconds, res = _wall(_imd() + args)
            if res.returncode != 0:
                raise SystemExit(f"imd {' '.join(args)} failed ({res.returncode}): {res.stderr.strip()}")
            best = min(best, seconds)
        probe = subprocess.run([sys.executable, "-c", _PROBE, *args], capture_output=True, text=True)
        torch = "yes" if "torch imported: True" in probe.stderr else "no"
        shown = " ".join(a if not a.endswith(".ply") else Path(a).name for a in args)
        print(f"| imd {shown} | {best:.2f} | {torch} |", flush=True)


def first_denoise(workdir: Path, n_vertices: int, level: int | None) -> None:
    from imdnet.noise import gaussian_normal_noise
    from imdnet.shapes import example_part
    from sphparam.io import save_mesh

    V, F = example_part(n_vertices)
    noisy = workdir / "part_noisy.ply"
    save_mesh(noisy, gaussian_normal_noise(V, F, 0.2, seed=0), F)
    env = {**os.environ, "NUMBA_CACHE_DIR": str(workdir / "numba-cache")}  # empty: the first call compiles
    cmd = _imd() + ["denoise", str(noisy), "-o", str(workdir / "part_denoised.ply")]
    if level is not None:
        cmd += ["-r", str(level)]
    print(f"\n`imd denoise` of a {len(V)}-vertex CAD part (b = 0.2){'' if level is None else f', -r {level}'}, "
          "numba cache in an empty folder:\n")
    print("| run | wall (s) | compile notice printed |")
    print("|---|---|---|")
    for name in ("cold (first)", "warm (second)"):
        seconds, res = _wall(cmd, env)
        if res.returncode != 0:
            raise SystemExit(f"imd denoise failed ({res.returncode}): {res.stderr.strip()}")
        print(f"| {name} | {seconds:.1f} | {'yes' if NOTICE in res.stderr else 'no'} |", flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeat", type=int, default=3, help="Runs per command; the best is shown.")
    ap.add_argument("--skip-denoise", action="store_true", help="Only the start-up table.")
    ap.add_argument("--vertices", type=int, default=15000, help="Vertices of the denoised CAD part.")
    ap.add_argument("--level", type=int, default=None, help="imd denoise -r (default: the model's).")
    args = ap.parse_args()
    print(f"threads: OMP_NUM_THREADS={os.environ.get('OMP_NUM_THREADS', 'unset')}, {os.cpu_count()} CPUs\n")
    with tempfile.TemporaryDirectory(prefix="bench_startup.") as tmp:
        startup(args.repeat, Path(tmp))
        if not args.skip_denoise:
            first_denoise(Path(tmp), args.vertices, args.level)


if __name__ == "__main__":
    main()
