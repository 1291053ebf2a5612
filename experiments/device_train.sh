#!/usr/bin/env bash
# Train IMD-Net in one command on a remote GPU machine without network (the repository and the bundle uploaded), from
# the bundle that `python -m experiments.device_data pack` wrote (experiments/README.md, "Training on a remote GPU"):
# unpack it under WORK, rebuild the dataset with `imd dataset build` on every core, check it against the bundle, run
# `imd train` with the CPU run's settings until the next epoch would end past BUDGET_S, and leave in OUT (the folder
# whose files come back):
#   best.safetensors        the best validation loss of this run
#   epoch_NNNN.safetensors  the last finished epoch's model (what `imd train --init` takes)
#   last.tar                the checkpoint of that epoch (last/: state.json, model and optimizer) for --resume
#   train.log               the output of `imd train`, with the GPU's utilisation every 30 s
#   device.log              this script's whole output (versions, dataset build, check, timings)
#   data_check.json         the rebuilt shapes against the bundle (python -m experiments.device_data check)
#
#   OUT=RESULTS bash experiments/device_train.sh                                # there, from the repository root
#   DEVICE=cpu TINY=1 BUNDLE=B WORK=W OUT=O bash experiments/device_train.sh    # the same steps, tiny, on a CPU
#
# Environment [default]:
#   BUNDLE [.device_data]  OUT [required: the output folder]  WORK [/tmp/imd_device, emptied]  PYTHON [python3]
#   DEVICE [cuda]     cuda trains on cuda:0; cpu for the tiny run
#   WIDTHS [the init model's]  paper: imdnet.models.PAPER_WIDTHS, starting from the bundle's init_paper.safetensors
#                     if it has one, else from scratch; N,N,...: from the bundle's init model of these widths, if any
#   LR [1e-4 from an init model, as the CPU run; 4.5e-4 from scratch, the paper's]   EPOCHS [400; TINY: 2]
#   BUDGET_S [540]    seconds for the whole script (below the machine's limit for one command); training stops
#                     after the last epoch that ends in time
#   RANKS [1]         >1: that many DDP processes (gloo) share the GPU and each makes batch 8 / RANKS of every
#                     batch's samples (the global batch stays 8; batch norm sees 8 / RANKS samples per process)
#   TINY [0]          1: r=4, 8 samples per shape, 2 steps per epoch (tests/test_device_training.py)
#   TRAIN_EXTRA []    further `imd train` options, e.g. --amp
set -euo pipefail

BUNDLE=${BUNDLE:-.device_data}
WORK=${WORK:-/tmp/imd_device}
PYTHON=${PYTHON:-python3}
DEVICE=${DEVICE:-cuda}
EPOCHS=${EPOCHS:-}
BUDGET_S=${BUDGET_S:-540}
RANKS=${RANKS:-1}
TINY=${TINY:-0}
WIDTHS=${WIDTHS:-}
LR=${LR:-}
TRAIN_EXTRA=${TRAIN_EXTRA:-}
: "${OUT:?OUT must name the folder for the results}"
T0=$(date +%s)
COLLECT_S=20  # kept back at the end for copying the results

log() { echo "[device_train $(( $(date +%s) - T0 ))s] $*"; }

collect() {
    local run=$WORK/run epoch snap
    if [ -f "$run/best.safetensors" ]; then cp "$run/best.safetensors" "$OUT/"; fi
    snap=$(ls "$run"/epochs/epoch_*.safetensors 2>/dev/null | tail -n 1 || true)
    if [ -n "$snap" ]; then cp "$snap" "$OUT/"; fi
    if [ -f "$run/last/state.json" ]; then
        epoch=$("$PYTHON" -c 'import json, sys; print(json.load(open(sys.argv[1]))["epoch"])' "$run/last/state.json")
        tar -cf "$OUT/last.tar" -C "$run" last/state.json "last/model-$epoch.safetensors" \
            "last/optimizer-$epoch.safetensors"
    fi
    log "results in $OUT:"
    ls -l "$OUT"
}

main() {
    [ -f "$BUNDLE/bundle.json" ] || { echo "no bundle at $BUNDLE (python -m experiments.device_data pack)"; exit 2; }
    local r=6 sps=4 tiny_args=() cores
    if [ "$TINY" = 1 ]; then r=4; sps=8; EPOCHS=${EPOCHS:-2}; tiny_args=(--max-steps-per-epoch 2); fi
    EPOCHS=${EPOCHS:-400}
    cores=$(env -u OMP_NUM_THREADS -u OMP_THREAD_LIMIT nproc)  # nproc obeys those variables
    rm -rf "$WORK"
    mkdir -p "$WORK/meshes" "$WORK/site"
    trap collect EXIT

    log "unpacking $BUNDLE into $WORK"
    for part in site meshes; do  # Python's tarfile: the machine need not have the xz program
        "$PYTHON" -c 'import sys, tarfile; tarfile.open(sys.argv[1]).extractall(sys.argv[2], filter="data")' \
            "$BUNDLE/$part.tar.xz" "$WORK/$part"
    done
    export PYTHONPATH="$WORK/site:packages/icosphere/src:packages/sphparam/src:packages/icoconv/src:packages/imdnet/src:src${PYTHONPATH:+:$PYTHONPATH}"
    export PYTHONUNBUFFERED=1

    # the settings, checked before any work: widths, init model, learning rate, DDP ranks
    local settings
    settings=$(BUNDLE=$BUNDLE WIDTHS=$WIDTHS LR=$LR RANKS=$RANKS SPS=$sps DEVICE=$DEVICE "$PYTHON" - <<'PY'
import json, os, sys
from pathlib import Path

import torch

import igl, trimesh  # noqa: F401  - the bundle's packages load
import imd_cli.app, imdnet.training  # noqa: F401
from imdnet.models import PAPER_WIDTHS

b = Path(os.environ["BUNDLE"])
bundle = json.loads((b / "bundle.json").read_text())
w = os.environ["WIDTHS"]
if w == "paper":
    widths, init = tuple(PAPER_WIDTHS), "init_paper.safetensors" if bundle.get("init_paper") else ""
elif w:  # from whichever init model has these widths
    widths = tuple(int(x) for x in w.split(","))
    fits = [e["file"] for e in (bundle["init"], bundle.get("init_paper")) if e and tuple(e["widths"]) == widths]
    init = fits[0] if fits else ""
else:
    widths, init = tuple(bundle["init"]["widths"]), "init.safetensors"
lr = os.environ["LR"] or ("1e-4" if init else "4.5e-4")
ranks, sps = int(os.environ["RANKS"]), int(os.environ["SPS"])
n = (len(bundle["shapes"]) - len(bundle["val_shapes"])) * sps  # training samples per epoch
last = n % 8 or 8
if ranks < 1 or 8 % ranks or last % ranks:
    sys.exit(f"RANKS={ranks}: every rank must get an equal share of each batch of 8 (and of the last one, {last})")
if os.environ["DEVICE"] == "cuda" and not torch.cuda.is_available():
    sys.exit("DEVICE=cuda but torch sees no GPU")
print(",".join(map(str, widths)), str(b / init) if init else "", lr, sep="|")
print(f"python {sys.version.split()[0]}, torch {torch.__version__}, cuda {torch.cuda.is_available()}"
      f"{' ' + torch.cuda.get_device_name(0) if torch.cuda.is_available() else ''}, igl {igl.__file__}", file=sys.stderr)
PY
)
    local widths init lr
    IFS='|' read -r widths init lr <<<"$settings"
    log "widths $widths, init ${init:-none (from scratch)}, lr $lr, ranks $RANKS, $cores cores"
    if command -v nvidia-smi >/dev/null; then nvidia-smi -L; fi

    log "building the dataset (r=$r) from $(ls "$WORK/meshes" | wc -l) meshes on $cores processes"
    OMP_NUM_THREADS=1 NUMBA_NUM_THREADS=1 IGL_NUM_THREADS=1 \
        "$PYTHON" -m imd_cli dataset build "$WORK/meshes" -o "$WORK/ds" -r "$r" --workers "$cores"
    log "dataset built"
    "$PYTHON" -m experiments.device_data check --dataset "$WORK/ds" --bundle "$BUNDLE" --report "$OUT/data_check.json"

    local dev=cpu
    if [ "$DEVICE" = cuda ]; then dev=cuda:0; fi
    local args=(train "$WORK/ds" -o "$WORK/run" -r "$r" --widths "$widths" --epochs "$EPOCHS" --lr "$lr"
                --loss-weighting relative --samples-per-shape "$sps" --val-shapes "$(cat "$BUNDLE/val_shapes.txt")"
                --snapshot-every 1 --device "$dev" "${tiny_args[@]}")
    if [ -n "$init" ]; then args+=(--init "$init"); fi
    # shellcheck disable=SC2206  # TRAIN_EXTRA is a list of options
    args+=($TRAIN_EXTRA)
    log "training until $(( BUDGET_S - COLLECT_S ))s"
    DEADLINE=$(( T0 + BUDGET_S - COLLECT_S )) RUN=$WORK/run TRAIN_LOG=$OUT/train.log RANKS=$RANKS CORES=$cores \
        "$PYTHON" - "${args[@]}" <<'PY'
"""Run `imd train` (under torchrun with RANKS > 1), stop it after the last epoch that ends before DEADLINE, log the
GPU's utilisation; a DDP run that dies before its first epoch is run again as one process."""
import json, os, shutil, signal, subprocess, sys, time
from pathlib import Path

deadline, run, ranks = float(os.environ["DEADLINE"]), Path(os.environ["RUN"]), int(os.environ["RANKS"])
cores = int(os.environ["CORES"])
log = open(os.environ["TRAIN_LOG"], "a", buffering=1)
smi = shutil.which("nvidia-smi")


def note(msg):
    line = f"[watch {time.strftime('%H:%M:%S')}] {msg}"
    print(line, flush=True)
    log.write(line + "\n")


def launch(ranks):
    env = dict(os.environ)
    args = [*sys.argv[1:], "--batch-size", str(8 // ranks)]
    if ranks == 1:
        cmd = [sys.executable, "-m", "imd_cli", *args]
    else:
        cmd = [sys.executable, "-m", "torch.distributed.run", "--standalone", f"--nproc-per-node={ranks}",
               "-m", "imd_cli", *args]
        env.update(IMD_DDP_BACKEND="gloo", OMP_NUM_THREADS=str(max(1, cores // ranks)))
    note(f"{ranks} process{'es' if ranks > 1 else ''}: {' '.join(cmd[:8])} ...")
    return subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, env=env, start_new_session=True)


def stop(proc, why):
    note(f"stopping: {why}")
    os.killpg(proc.pid, signal.SIGTERM)
    try:
        proc.wait(30)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()


def epochs_done():
    try:
        return json.loads((run / "last" / "state.json").read_text())
    except (OSError, ValueError):
        return None


def watch(proc):
    seen, next_smi = -1, 0.0
    while proc.poll() is None:
        time.sleep(2)
        now = time.time()
        if smi and now >= next_smi:
            q = subprocess.run([smi, "--query-gpu=utilization.gpu,memory.used", "--format=csv,noheader"],
                               capture_output=True, text=True)
            log.write(f"[gpu {time.strftime('%H:%M:%S')}] {q.stdout.strip()}\n")
            next_smi = now + 30
        state = epochs_done()
        if state and state["epoch"] > seen:
            seen, took = state["epoch"], state["history"][-1]["seconds"]
            note(f"epoch {seen} done in {took:.0f} s, {deadline - now:.0f} s left")
            if now + 1.1 * took > deadline:
                stop(proc, "the next epoch would end past the budget")
                return
        if now > deadline:
            stop(proc, "budget spent (the last finished epoch is kept)")
            return
    note(f"imd train exited with {proc.returncode}")


proc = launch(ranks)
watch(proc)
if epochs_done() is None and ranks > 1 and proc.returncode not in (0, None) and deadline - time.time() > 120:
    note("the DDP run ended before its first epoch: again as one process")
    shutil.rmtree(run, ignore_errors=True)
    proc = launch(1)
    watch(proc)
state = epochs_done()
if state is None:
    sys.exit("no epoch finished")
hist = state["history"]
for h in hist:
    v = h["val"] or {}
    note(f"epoch {h['epoch']}: {h['seconds']:.0f} s, train loss {h['train_loss']:.4g}, val loss {v.get('loss', 0):.4g}, "
         f"E_theta {v.get('E_theta', 0):.2f} (noisy {v.get('E_theta_noisy', 0):.2f}), E_D {v.get('E_D', 0):.3g}")
note(f"{len(hist)} epochs, best epoch {state.get('best_epoch')}, best val loss {state['best_val']:.4g}")
PY
}

mkdir -p "$OUT"
main 2>&1 | tee "$OUT/device.log"
