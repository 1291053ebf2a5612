"""SIGKILL at random points, then rerun: `imd dataset build` and `imd train` finish like an uninterrupted run."""

import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

import icosphere
from sphparam.io import save_mesh

IMD = [sys.executable, "-m", "imd_cli"]


def _blobs(folder, n=3):
    folder.mkdir()
    for k in range(n):
        V, F = icosphere.icosphere(2)
        rng = np.random.default_rng(k)
        radius = 1.0 + 0.2 * np.einsum("ni,ij,nj->n", V, rng.normal(size=(3, 3)), V)
        save_mesh(folder / f"b{k}.ply", V * radius[:, None], F)
    return folder


def _run_and_kill(cmd, delay):
    """Start ``cmd``, SIGKILL it after ``delay`` seconds (if still running); return True if it was killed."""
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env={**os.environ,
                                                                                            "OMP_NUM_THREADS": "1"})
    time.sleep(delay)
    if proc.poll() is None:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        return True
    return False


def _files(folder):
    return {p.relative_to(folder).as_posix(): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


@pytest.mark.slow
def test_dataset_build_survives_sigkill(tmp_path):
    src = _blobs(tmp_path / "src")
    ref = tmp_path / "ref"
    subprocess.run([*IMD, "dataset", "build", str(src), "-o", str(ref), "-r", "2"], check=True, capture_output=True)
    rng = np.random.default_rng(0)
    killed = 0
    for trial in range(3):
        out = tmp_path / f"out{trial}"
        killed += _run_and_kill([*IMD, "dataset", "build", str(src), "-o", str(out), "-r", "2"],
                                float(rng.uniform(0.5, 3.0)))
        subprocess.run([*IMD, "dataset", "build", str(src), "-o", str(out), "-r", "2"], check=True,
                       capture_output=True)
        assert _files(out) == _files(ref)  # byte-identical, and no temporary file left behind
    assert killed >= 1  # at least one run was really interrupted


@pytest.mark.slow
def test_training_resumes_after_sigkill(tmp_path):
    src = _blobs(tmp_path / "src", n=4)
    data = tmp_path / "data"
    subprocess.run([*IMD, "dataset", "build", str(src), "-o", str(data), "-r", "2"], check=True, capture_output=True)
    args = ["-r", "2", "--widths", "4,6", "--epochs", "4", "--batch-size", "2", "--samples-per-shape", "2"]
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    t = time.perf_counter()
    subprocess.run([*IMD, "train", str(data), "-o", str(tmp_path / "ref"), *args], check=True, capture_output=True,
                   env=env)
    # kill times relative to an uninterrupted run: with fixed 3-8 s a fast machine finished before the kill
    whole = time.perf_counter() - t
    run = tmp_path / "run"
    rng = np.random.default_rng(1)
    killed = 0
    for _ in range(3):
        resume = ["--resume"] if (run / "last" / "state.json").exists() else []
        killed += _run_and_kill([*IMD, "train", str(data), "-o", str(run), *args, *resume],
                                float(rng.uniform(0.4, 0.9)) * whole)
    assert killed >= 1
    resume = ["--resume"] if (run / "last" / "state.json").exists() else []
    subprocess.run([*IMD, "train", str(data), "-o", str(run), *args, *resume], check=True, capture_output=True,
                   env=env)
    import json

    from imdnet.checkpoint import load_model

    assert json.loads((run / "last" / "state.json").read_text())["epoch"] == 3
    a, _ = load_model(tmp_path / "ref" / "last")
    b, _ = load_model(run / "last")
    for (k, x), (_, y) in zip(a.state_dict().items(), b.state_dict().items()):
        assert (x == y).all(), k
    assert not list(run.rglob("*.tmp"))
