"""Build the model issue's training data in one command, from ``../shared/data`` and the project's generators.

    python -m experiments.training_data DATA [--workers 2]

Every step is an `imd` command that keeps what is already in its output folder, so the command resumes where a
previous run stopped and a second run over complete data only checks it. Into ``DATA``:

* ``cad15k/``: the 101 CAD parts of ``../shared/data/cad`` remeshed at 15,000 vertices (`imd dataset cad`), with
  the fixed by-part split (seed 18) in its ``split.json``;
* ``synth/``: 32 procedural shapes (`imd dataset synth 32 --seed 0 --kinds cad,limbed,lowpoly,blob`);
* ``ds{r}/``: both and the shared meshes built at level r (`imd dataset build`, r = 6 by default): the data that
  ``experiments/weights/r6_finetune.safetensors`` was trained on;
* ``val_shapes.txt``: the validation shapes for `imd train --val-shapes "$(cat DATA/val_shapes.txt)"`: the
  remeshed validation parts of ``cad15k`` and the shared meshes in :data:`VAL_SCANS`.

A step whose command records failed shapes (exit 2: the few parts that do not remesh into a valid mesh) goes on
with the others; any other failure stops the command with that step's exit status.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

from experiments._shared import SHARED

#: The CAD parts of the model issue (``../shared/data/cad`` beside the checkout).
CAD = SHARED.parent / "cad"
#: The shared meshes kept for validation (those of the shipped default model's split).
VAL_SCANS = ("armadillo", "falconstatue", "hammer", "human_woman", "knight", "scorpion")
#: ``imd dataset synth`` arguments of the procedural shapes.
SYNTH = ("32", "--seed", "0", "--kinds", "cad,limbed,lowpoly,blob")


def _imd(*args: str) -> None:
    """Run ``imd ARGS`` with this interpreter; exit 2 (some shapes failed, recorded) is accepted."""
    cmd = [sys.executable, "-m", "imd_cli", *args]
    print("$ imd " + " ".join(args), flush=True)
    rc = subprocess.call(cmd)
    if rc not in (0, 2):
        sys.exit(rc)


def _split(folder: Path) -> dict:
    with open(folder / "split.json", encoding="utf-8") as f:
        return json.load(f)


def validation_shapes(cad: Path) -> list[str]:
    """The stems of the remeshed validation parts of ``cad`` (an `imd dataset cad` folder) and :data:`VAL_SCANS`."""
    split = _split(cad)
    val = set(split["val"])
    parts = [Path(name).stem for part in split["parts"] if part["name"] in val for name in part["files"]
             if name and (cad / name).exists()]
    return sorted(parts) + list(VAL_SCANS)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("data", type=Path, help="data folder (created)")
    ap.add_argument("--workers", type=int, default=2, help="processes of the remeshing and build steps")
    ap.add_argument("--level", "-r", type=int, default=6, help="icosphere level of the built dataset")
    args = ap.parse_args(argv)
    for folder in (CAD, SHARED):
        if not folder.is_dir():
            sys.exit(f"training_data: no {folder} (the shared data beside the checkout)")
    data, w = args.data, str(args.workers)
    data.mkdir(parents=True, exist_ok=True)
    _imd("dataset", "cad", str(CAD), "-o", str(data / "cad15k"), "--vertices", "15000", "--workers", w)
    _imd("dataset", "synth", *SYNTH, "-o", str(data / "synth"))
    _imd("dataset", "build", str(data / "cad15k"), str(SHARED), str(data / "synth"),
         "-o", str(data / f"ds{args.level}"), "-r", str(args.level), "--workers", w)
    val = validation_shapes(data / "cad15k")
    (data / "val_shapes.txt").write_text(",".join(val) + "\n", encoding="utf-8")
    print(f"{len(val)} validation shapes in {data / 'val_shapes.txt'}", flush=True)


if __name__ == "__main__":
    main()
