"""Benchmark: icoconv R2R 3×3 against a plain conv2d 3×3 with the same channel counts, in the same run.

For each (r, C) the R2R layer maps C regular features (6C channels) to C regular features at level r; the
baseline is ``F.conv2d`` (3×3, padding 1, bias) on a ``(B·5, 6C, H, W)`` tensor: the same MACs including the
two zero taps, without the seam padding and the kernel expansion. The four timed calls are interleaved and
repeated; the best time of each is printed (robust to other jobs on a shared machine), with the ratio
R2R / conv2d. Also printed: peak memory of one forward+backward beyond inputs and weights (CUDA:
``torch.cuda.max_memory_allocated``; CPU: growth of the resident high-water mark ``VmHWM`` in a fresh subprocess
per case) and the bytes of
the index tables the layer keeps as buffers (kernel-expansion table / all tables).

    python bench/bench_icoconv.py                 # batch 8, CPU, best of 2
    python bench/bench_icoconv.py --quick         # batch 2 (or ICOCONV_BENCH_QUICK=1)
    python bench/bench_icoconv.py --device cuda
"""

from __future__ import annotations

import argparse
import os
import resource
import subprocess
import sys
import time

import torch
import torch.nn.functional as F

from icoconv import R2R

CASES = ((6, 28), (5, 44), (4, 71), (3, 114))


def _sync(device: torch.device) -> None:
    if device.type == "cuda":
        torch.cuda.synchronize()


def _timed(fn, device: torch.device) -> float:
    _sync(device)
    t0 = time.perf_counter()
    fn()
    _sync(device)
    return time.perf_counter() - t0


def _peak_mib(fn, device: torch.device) -> float | None:
    if device.type != "cuda":
        return None
    torch.cuda.reset_peak_memory_stats(device)
    base = torch.cuda.memory_allocated(device)
    fn()
    _sync(device)
    return (torch.cuda.max_memory_allocated(device) - base) / 2**20


def _cpu_peak_child(which: str, r: int, C: int, B: int) -> None:
    """In a fresh process: growth of the resident-set high-water mark during one forward+backward."""
    H, W = 2**r, 2 ** (r + 1)
    if which == "ico":
        layer = R2R(C, C, r)
        x = torch.randn(B, C, 6, 5, H, W, requires_grad=True)

        def fn():
            layer(x).sum().backward()
    else:
        w = torch.randn(6 * C, 6 * C, 3, 3, requires_grad=True)
        b = torch.zeros(6 * C, requires_grad=True)
        z = torch.randn(B * 5, 6 * C, H, W, requires_grad=True)

        def fn():
            F.conv2d(z, w, b, padding=1).sum().backward()
    base = _hwm_kib()
    fn()
    print((_hwm_kib() - base) / 1024)


def _hwm_kib() -> int:
    """Resident-set high-water mark of this process (VmHWM, Linux; ru_maxrss would include the parent's RSS)."""
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmHWM:"):
                return int(line.split()[1])
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss


def _cpu_peak_mib(which: str, r: int, C: int, B: int) -> float | None:
    out = subprocess.run([sys.executable, __file__, "--_peak", which, str(r), str(C), str(B)],
                         capture_output=True, text=True, check=False)
    try:
        return float(out.stdout.strip().splitlines()[-1])
    except (ValueError, IndexError):
        return None


def run_case(r: int, C: int, B: int, repeats: int, device: torch.device, dtype: torch.dtype) -> dict:
    """Time one (r, C) case; returns best times (s), peaks (MiB or None) and table bytes."""
    H, W = 2**r, 2 ** (r + 1)
    layer = R2R(C, C, r).to(device=device, dtype=dtype)
    x = torch.randn(B, C, 6, 5, H, W, device=device, dtype=dtype, requires_grad=True)
    w = torch.randn(6 * C, 6 * C, 3, 3, device=device, dtype=dtype, requires_grad=True)
    b = torch.zeros(6 * C, device=device, dtype=dtype, requires_grad=True)
    z = torch.randn(B * 5, 6 * C, H, W, device=device, dtype=dtype, requires_grad=True)

    def ico_fwd():
        with torch.no_grad():
            layer(x)

    def conv_fwd():
        with torch.no_grad():
            F.conv2d(z, w, b, padding=1)

    def ico_fb():
        layer(x).sum().backward()

    def conv_fb():
        F.conv2d(z, w, b, padding=1).sum().backward()

    fns = {"ico_fwd": ico_fwd, "conv_fwd": conv_fwd, "ico_fb": ico_fb, "conv_fb": conv_fb}
    ico_fb()  # warm-up (also builds the forward primitives)
    conv_fb()
    best = {k: float("inf") for k in fns}
    for _ in range(repeats):
        for k, fn in fns.items():
            best[k] = min(best[k], _timed(fn, device))
    x.grad = z.grad = w.grad = b.grad = None
    layer.zero_grad(set_to_none=True)
    if device.type == "cuda":
        best["peak_ico"], best["peak_conv"] = _peak_mib(ico_fb, device), _peak_mib(conv_fb, device)
    else:
        best["peak_ico"], best["peak_conv"] = _cpu_peak_mib("ico", r, C, B), _cpu_peak_mib("conv", r, C, B)
    best["table_kernel"] = layer.table.numel() * layer.table.element_size()
    best["table_all"] = sum(t.numel() * t.element_size() for t in layer.buffers())
    return best


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", default=bool(os.environ.get("ICOCONV_BENCH_QUICK")))
    ap.add_argument("--batch", type=int, default=None)
    ap.add_argument("--repeats", type=int, default=None)
    ap.add_argument("--device", default="cuda" if os.environ.get("ICOCONV_BENCH_CUDA") else "cpu")
    ap.add_argument("--dtype", default="float32", choices=("float32", "bfloat16", "float16"))
    ap.add_argument("--_peak", nargs=4, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args._peak:
        which, r, C, B = args._peak
        _cpu_peak_child(which, int(r), int(C), int(B))
        return
    device = torch.device(args.device)
    dtype = getattr(torch, args.dtype)
    B = args.batch or (2 if args.quick else 8)
    repeats = args.repeats or 2
    torch.manual_seed(0)
    name = torch.cuda.get_device_name(device) if device.type == "cuda" else f"cpu, {torch.get_num_threads()} threads"
    print(f"icoconv R2R 3x3 (C -> C regular) vs F.conv2d 3x3 (6C -> 6C) on (B*5, 6C, H, W): batch {B}, "
          f"{name}, {args.dtype}, torch {torch.__version__}, best of {repeats} (interleaved)")
    head = (f"{'r':>2} {'C':>4} {'6C':>4} | {'R2R fwd':>9} {'conv fwd':>9} {'ratio':>5} | {'R2R f+b':>9} "
            f"{'conv f+b':>9} {'ratio':>5} | {'peak R2R':>9} {'peak conv':>9} | {'tables (kernel/all)':>19}")
    print(head)
    print("-" * len(head))
    for r, C in CASES:
        t = run_case(r, C, B, repeats, device, dtype)

        def mib(v):
            return f"{v:7.0f}Mi" if v is not None else f"{'n/a':>9}"

        print(f"{r:>2} {C:>4} {6 * C:>4} | {t['ico_fwd'] * 1e3:7.0f}ms {t['conv_fwd'] * 1e3:7.0f}ms "
              f"{t['ico_fwd'] / t['conv_fwd']:5.2f} | {t['ico_fb'] * 1e3:7.0f}ms {t['conv_fb'] * 1e3:7.0f}ms "
              f"{t['ico_fb'] / t['conv_fb']:5.2f} | {mib(t['peak_ico']):>9} {mib(t['peak_conv']):>9} | "
              f"{t['table_kernel'] / 1024:6.1f}KB / {t['table_all'] / 1024:6.1f}KB")
    print("peak: extra memory of one forward+backward beyond the inputs and weights "
          + ("(torch.cuda.max_memory_allocated)" if device.type == "cuda" else
             "(CPU: growth of the resident-set high-water mark in a fresh process)")
          + f"; one (B, C, 6, 5, H, W) activation at r=6 is {B * 5 * 6 * 28 * 64 * 128 * 4 / 2**20:.0f} MiB")


if __name__ == "__main__":
    main()
