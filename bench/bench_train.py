"""Training throughput of IMD-Net against a plain conv2d network of the same shapes, measured in one run.

One training step = forward + loss + backward + Adam step, batch 8 (the paper's), on the icosphere positions
plus noise. For each level r and width set:

* **IMD-Net**: the model as `imd train` builds it (cU-net, vertex_mode "mean", IcoBatchNorm in training mode),
  loss ``L_pos + 10 L_cur`` (`imdnet.losses.total_loss`), scaled by 1e4 as in training;
* **conv2d**: the same network with every ``IcoConv`` replaced by a ``torch.nn.Conv2d`` with the channel counts
  of its dense kernel (``C·R``), the same kernel size and stride (padding 1 instead of the seam padding), the 5
  charts in the batch dimension (``(B·5, C·R, H, W)``, the tensors the IMD convolutions run on),
  ``BatchNorm2d`` + ReLU where IMD-Net has IcoBatchNorm + ReLU, nearest-neighbour upsampling, the same skip
  additions, an MSE loss on its output, Adam.

The two steps alternate (IMD, conv2d, IMD, ...) after one warm-up step each; the table gives the median.
GFLOP/s counts the convolutions only, from the layers' own shapes (a forward hook on every ``IcoConv`` and
``nn.Conv2d``): ``2·MACs`` forward, the same again for the weight gradient and for the input gradient (not for
the first layer, whose input needs none); a 3×3 IMD kernel is counted as the dense 3×3 that ``conv2d``
executes (7 live taps of 9). Both networks have the same count, so the ratio is also the inverse time ratio.

The second table profiles one IMD-Net step (``torch.profiler``, CPU) of the first configuration: every op's
self time, forward ops grouped by the layer that ran them (the innermost of IcoConv / IcoPad / VertexFix /
IcoBatchNorm / ...), backward ops by the layer whose forward op created their autograd node. IMD-Net has no
pooling layer (its stride-2 convolutions go down a level), so that row stays 0.

    python bench/bench_train.py                       # r=5, default and paper widths (about 3 min on 2 cores)
    python bench/bench_train.py --levels 5,6 --steps 3
    python bench/bench_train.py --widths default --threads 1

r=6 is left out by default to keep the run near 3 minutes on the 2-core reference machine (an r=6 paper-width
step is about 4× an r=5 one). The header prints the load average: with other processes on the cores, each of
the many short parallel regions of IMD-Net waits for a descheduled thread, so the ratio drops with load at
2 threads (default widths, r=5, measured: 0.75 - 0.88 near idle, 0.53 - 0.68 with two other busy processes;
``--threads 1``: 0.69 - 0.90). Compare runs at the same load, or the ratio of two runs made back to back.
"""

from __future__ import annotations

import argparse
import bisect
import functools
import os
import statistics
import time
from collections import defaultdict

import torch
from torch import nn

import icoconv
import icosphere
from imdnet.losses import edge_topology, total_loss
from imdnet.models import PAPER_WIDTHS, IMDNet

BATCH = 8


def default_widths() -> tuple[int, ...]:
    """Widths of the shipped default model (its stored config)."""
    from imdnet.checkpoint import load_model
    from imdnet.pipeline import DEFAULT_MODEL

    return tuple(load_model(DEFAULT_MODEL)[0].widths)


class PlainNet(nn.Module):
    """The conv2d counterpart of an :class:`IMDNet`: same topology, tensors ``(B·5, C·R, H, W)``."""

    def __init__(self, net: IMDNet):
        super().__init__()

        def conv(c: icoconv.IcoConv) -> nn.Conv2d:
            return nn.Conv2d(c.in_channels * c.r_in_orient, c.out_channels * c.r_out_orient, c.kernel_size,
                             c.stride, padding=c.kernel_size // 2)

        def block(b: nn.Sequential) -> nn.Sequential:
            c = b[0]
            return nn.Sequential(conv(c), nn.BatchNorm2d(c.out_channels * c.r_out_orient), nn.ReLU())

        self.arch = net.arch
        self.stem = block(net.stem)
        self.down = nn.ModuleList(block(b) for b in net.down)
        self.proj = nn.ModuleList(conv(p) if isinstance(p, icoconv.IcoConv) else nn.Identity() for p in net.proj)
        self.up = nn.ModuleList(nn.Upsample(scale_factor=2.0, mode="nearest")
                                if isinstance(u, icoconv.IcoUpsample) else nn.Identity() for u in net.up)
        self.dec = nn.ModuleList(block(b) for b in net.dec)
        self.head = conv(net.head)

    def forward(self, a: torch.Tensor) -> torch.Tensor:
        skips = [self.stem(a)]
        for block in self.down:
            skips.append(block(skips[-1]))
        y = skips.pop()
        for proj, up, dec in zip(self.proj, self.up, self.dec):
            skip = skips.pop()
            y = up(proj(y))
            y = y + skip if self.arch == "cunet" else torch.cat([y, skip], 1) if self.arch == "unet" else y
            y = dec(y)
        return self.head(y)


def conv_flops(model: nn.Module, *inputs) -> int:
    """Training FLOPs of the convolutions of one step, from the shapes seen by forward hooks on the layers."""
    total = 0

    def hook(m, args, out):
        nonlocal total
        if isinstance(m, icoconv.IcoConv):  # out (B, C_out, R_out, 5, H', W'): B·5 images of C_out·R_out channels
            B, Co, Ro, five, Ho, Wo = out.shape
            macs = B * five * Ho * Wo * Co * Ro * m.in_channels * m.r_in_orient * m.kernel_size**2
        else:  # nn.Conv2d, out (N, C_out, H', W')
            N, Co, Ho, Wo = out.shape
            macs = N * Co * Ho * Wo * (m.in_channels // m.groups) * m.kernel_size[0] * m.kernel_size[1]
        total += 2 * macs * (3 if args[0].requires_grad else 2)

    handles = [m.register_forward_hook(hook) for m in model.modules()
               if isinstance(m, (icoconv.IcoConv, nn.Conv2d))]
    try:
        model(*inputs)
    finally:
        for h in handles:
            h.remove()
    return total


def make_steps(r: int, widths: tuple[int, ...]):
    """The two training steps (closures) and their convolution FLOPs."""
    torch.manual_seed(0)
    net = IMDNet(r=r, widths=widths)
    net.head.reset_parameters()  # a non-zero head, so that every layer gets a non-zero gradient
    net.train()
    V, F = icosphere.icosphere(r)
    topo = edge_topology(torch.as_tensor(F.copy()))
    clean = torch.tensor(V, dtype=torch.float32)[None].repeat(BATCH, 1, 1)
    noisy = clean + 0.005 * torch.randn_like(clean)
    opt = torch.optim.Adam(net.parameters(), lr=4.5e-4)

    def imd_step():
        opt.zero_grad(set_to_none=True)
        pred = net(noisy)
        with torch.profiler.record_function("imd::loss"):
            loss = total_loss(pred, clean, topo, 10.0).total * 1e4
        loss.backward()
        with torch.profiler.record_function("imd::optimizer"):
            opt.step()

    plain = PlainNet(net).train()
    H, W = 2**r, 2 ** (r + 1)
    a = torch.randn(BATCH * 5, net.stem[0].in_channels, H, W)
    target = torch.randn(BATCH * 5, 3, H, W)
    popt = torch.optim.Adam(plain.parameters(), lr=4.5e-4)

    def plain_step():
        popt.zero_grad(set_to_none=True)
        (nn.functional.mse_loss(plain(a), target) * 1e4).backward()
        popt.step()

    flops = conv_flops(net, noisy), conv_flops(plain, a)
    return net, imd_step, plain_step, flops


def _timed(fn) -> float:
    t = time.perf_counter()
    fn()
    return time.perf_counter() - t


# (layer class, method, group): ops run inside the method belong to the group (the innermost one wins)
_LABELS = (
    (icoconv.IcoConv, "forward", "conv (kernel expansion, conv2d, bias)"),
    (icoconv.IcoPad, "padded", "padding / gauge gathers (IcoPad)"),
    (icoconv.VertexFix, "fix_", "pentagon policy (VertexFix)"),
    (icoconv.IcoBatchNorm, "forward", "norms (IcoBatchNorm)"),
    (nn.ReLU, "forward", "activations (ReLU)"),
    (icoconv.IcoPool, "forward", "pooling"),
    (icoconv.OrientationPool, "forward", "pooling"),
    (icoconv.IcoUpsample, "forward", "upsampling (IcoUpsample)"),
)
_GROUPS = tuple(dict.fromkeys(g for _, _, g in _LABELS)) + ("loss (L_pos + α L_cur)", "optimizer (Adam)",
                                                             "other (atlas, normalisation, autograd)")
_REGIONS = {"imd::loss": "loss (L_pos + α L_cur)", "imd::optimizer": "optimizer (Adam)"}


def _label(net: nn.Module) -> None:
    """Wrap the labelled methods of ``net``'s layers (instance attributes) in profiler ranges."""
    def wrap(fn, name):
        @functools.wraps(fn)
        def inner(*args, **kwargs):
            with torch.profiler.record_function(name):
                return fn(*args, **kwargs)
        return inner

    for m in net.modules():
        for cls, method, group in _LABELS:
            if isinstance(m, cls) and hasattr(m, method):
                setattr(m, method, wrap(getattr(m, method), "imd::" + group))
                _REGIONS["imd::" + group] = group


def profile_step(net: nn.Module, step) -> dict:
    """Self CPU seconds of one step per group, split into forward and backward."""
    from torch.profiler import ProfilerActivity, profile

    _label(net)
    step()  # warm the wrapped path
    with profile(activities=[ProfilerActivity.CPU]) as prof:
        step()
    events = prof.events()

    def region(e):
        while e is not None:
            if e.name in _REGIONS:
                return _REGIONS[e.name]
            e = e.cpu_parent
        return None

    def backward_node(e):
        """The innermost autograd node (one with a sequence number) whose backward ran e, or None."""
        chain = []
        while e is not None:
            chain.append(e)
            if e.name.startswith("autograd::engine::evaluate_function"):
                return next(x for x in chain if x.sequence_nr >= 0 or x is e)
            e = e.cpu_parent
        return None

    in_backward = {id(e) for e in events if backward_node(e) is not None}
    group_of_seq = {}
    for e in events:
        if e.sequence_nr >= 0 and id(e) not in in_backward:
            group_of_seq.setdefault(e.sequence_nr, region(e))
    known = sorted(group_of_seq)

    def group_of_node(seq):
        # nodes made by autograd itself (CopySlices of an in-place write into a view, the AsStrided view it
        # regenerates) take a sequence number after the op that caused them: the last forward op before
        i = bisect.bisect_right(known, seq) - 1
        return group_of_seq[known[i]] if i >= 0 else None

    out = defaultdict(lambda: [0.0, 0.0])
    for e in events:
        node = backward_node(e)
        g, part = (region(e), 0) if node is None else (group_of_node(node.sequence_nr) or region(e), 1)
        out[g or _GROUPS[-1]][part] += e.self_cpu_time_total / 1e6
    return dict(out)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--levels", default="5", help="icosphere levels, comma-separated (default 5)")
    ap.add_argument("--widths", default="default,paper",
                    help="'default' (the shipped model's), 'paper' (28,44,71,114) or W1/W2/... , comma-separated")
    ap.add_argument("--steps", type=int, default=3, help="timed steps of each network after one warm-up step")
    ap.add_argument("--threads", type=int, default=torch.get_num_threads(), help="torch CPU threads")
    ap.add_argument("--no-profile", action="store_true", help="skip the per-module profile")
    args = ap.parse_args()
    if args.steps < 1 or args.threads < 1:
        ap.error("--steps and --threads must be >= 1")
    torch.set_num_threads(args.threads)
    named = {"default": None, "paper": tuple(PAPER_WIDTHS)}
    widths = []
    for w in args.widths.split(","):
        if w in named:
            widths.append((w, named[w] if named[w] is not None else default_widths()))
        elif all(x.isdigit() and int(x) > 0 for x in w.split("/")):
            widths.append((w, tuple(int(x) for x in w.split("/"))))
        else:
            ap.error(f"--widths: expected 'default', 'paper' or positive W1/W2/..., got {w!r}")
    if not all(x.isdigit() and int(x) > max(len(w) - 1 for _, w in widths) for x in args.levels.split(",")):
        ap.error(f"--levels: expected levels above the U-net's depth, comma-separated, got {args.levels!r}")
    levels = [int(x) for x in args.levels.split(",")]
    load = ", ".join(f"{v:.1f}" for v in os.getloadavg())
    print(f"## training step, batch {BATCH}, {args.threads} threads of {os.cpu_count()} CPUs (load average {load}), "
          f"torch {torch.__version__}; median of {args.steps} steps after 1 warm-up, IMD-Net and conv2d alternating")
    print("| r | widths | IMD parameters | conv GFLOP/step | IMD-Net step s | IMD GFLOP/s | conv2d step s "
          "| conv2d GFLOP/s | ratio |")
    print("|---|---|---|---|---|---|---|---|---|")
    first = None
    for r in levels:
        for name, w in widths:
            net, imd_step, plain_step, (f_imd, f_plain) = make_steps(r, w)
            if f_imd != f_plain:
                raise RuntimeError(f"FLOP counts differ: IMD-Net {f_imd}, conv2d {f_plain}")
            imd_step()
            plain_step()
            t_imd, t_plain = [], []
            for _ in range(args.steps):
                t_imd.append(_timed(imd_step))
                t_plain.append(_timed(plain_step))
            ti, tp = statistics.median(t_imd), statistics.median(t_plain)
            print(f"| {r} | {name} {'/'.join(map(str, w))} | {net.n_parameters():,} | {f_imd / 1e9:.1f} | {ti:.2f} "
                  f"| {f_imd / ti / 1e9:.1f} | {tp:.2f} | {f_plain / tp / 1e9:.1f} | {tp / ti:.2f} |", flush=True)
            if first is None:
                first = (r, name, w, net, imd_step, ti)
            del net, imd_step, plain_step
    print(f"(load average after: {', '.join(f'{v:.1f}' for v in os.getloadavg())})")
    if args.no_profile:
        return
    r, name, w, net, imd_step, ti = first
    groups = profile_step(net, imd_step)
    total = sum(f + b for f, b in groups.values())
    print(f"\n## profile of one IMD-Net step, r={r}, {name} widths {'/'.join(map(str, w))} (self CPU time under "
          f"torch.profiler, {total:.2f} s; unprofiled step {ti:.2f} s)")
    print("| group | forward s | backward s | total s | share |\n|---|---|---|---|---|")
    for g in _GROUPS:
        f, b = groups.get(g, (0.0, 0.0))
        print(f"| {g} | {f:.3f} | {b:.3f} | {f + b:.3f} | {100 * (f + b) / total:.1f} % |")


if __name__ == "__main__":
    main()
