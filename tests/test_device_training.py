"""experiments/device_data.py and experiments/device_train.sh, end to end on a CPU: a 3-shape dataset is packed into a
bundle, the script rebuilds the dataset from it, checks it bit for bit and trains from the bundle's init model."""

import json
import os
import shutil
import subprocess
import sys
import tarfile
import zipfile
from importlib.metadata import distribution
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
INIT_STEPS = 5


def _device_data():
    """experiments/device_data.py as a module (the repository root is not on sys.path under importlib mode)."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("device_data", ROOT / "experiments" / "device_data.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _installed_wheel(dist: str, keep: tuple, folder: Path) -> None:
    """A stand-in for the wheel of the installed ``dist`` (its files that the bundle keeps), so that `pack` needs
    no package index: ``--wheels`` then finds ``{dist}-{version}-*.whl``."""
    d = distribution(dist)
    with zipfile.ZipFile(folder / f"{dist}-{d.version}-py3-none-any.whl", "w") as z:
        for f in d.files:
            name = f.as_posix()
            if name.startswith(keep) and "__pycache__" not in name:
                z.write(d.locate_file(f), name)


def _run(cmd, env=None):
    proc = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, f"{' '.join(map(str, cmd[:4]))} failed:\n{proc.stdout[-3000:]}\n{proc.stderr[-3000:]}"
    return proc


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("bash") is None, reason="needs bash")
def test_tiny_device_run_rebuilds_the_data_and_continues_from_the_init_model(tmp_path):
    from imdnet.checkpoint import load_model, save_model
    from imdnet.data import build_dataset
    from imdnet.models import IMDNet
    from imdnet.shapes import blob_shape
    from sphparam.io import save_mesh
    from sphparam.testing import capsule

    src, wheels = tmp_path / "src", tmp_path / "wheels"
    src.mkdir()
    wheels.mkdir()
    meshes = {"blob0": blob_shape(0, level=2), "blob1": blob_shape(1, level=2), "capsule": capsule(count=12)}
    for name, (V, F) in meshes.items():
        save_mesh(src / f"{name}.ply", V * 3.0 + 1.0, F)  # off-centre and larger: the build normalises
    rows = build_dataset([src], tmp_path / "ds", r=4, workers=1)
    assert [r["status"] for r in rows] == ["built"] * 3
    save_model(tmp_path / "init.safetensors", IMDNet(r=4, widths=(4, 4)), {"epoch": 1, "steps": INIT_STEPS})
    (tmp_path / "val.txt").write_text("blob1\n")
    for dist, keep in _device_data().SITE_PACKAGES.items():
        _installed_wheel(dist, keep, wheels)

    bundle, out = tmp_path / "bundle", tmp_path / "out"
    _run([sys.executable, "-m", "experiments.device_data", "pack", "--dataset", tmp_path / "ds", "--sources", src,
          "--init", tmp_path / "init.safetensors", "--val-shapes", tmp_path / "val.txt", "--wheels", wheels,
          "--python-version", f"{sys.version_info.major}.{sys.version_info.minor}", "--out", bundle])
    assert json.loads((bundle / "bundle.json").read_text())["val_shapes"] == ["blob1"]

    env = {**os.environ, "DEVICE": "cpu", "TINY": "1", "PYTHON": sys.executable, "BUNDLE": str(bundle),
           "WORK": str(tmp_path / "work"), "OUT": str(out)}
    _run(["bash", "experiments/device_train.sh"], env=env)

    for name in ("best.safetensors", "last.tar", "train.log", "device.log", "data_check.json"):
        assert (out / name).is_file(), f"{name} did not come back: {sorted(p.name for p in out.iterdir())}"
    assert f"igl {tmp_path / 'work' / 'site' / 'igl'}" in (out / "device.log").read_text()  # the bundle's copy loaded
    check = json.loads((out / "data_check.json").read_text())["summary"]
    assert check["shapes"] == 3 and check["all_arrays_identical"] == 3 and not check["problems"]
    snaps = sorted(out.glob("epoch_*.safetensors"))
    assert len(snaps) == 1
    model, info = load_model(snaps[0])
    assert (model.r, tuple(model.widths)) == (4, (4, 4))
    assert info["steps"] > INIT_STEPS  # trained on from the bundle's init model, not from scratch
    with tarfile.open(out / "last.tar") as tar:
        state_member = tar.extractfile("last/state.json")
        assert json.load(state_member)["epoch"] == info["epoch"]
