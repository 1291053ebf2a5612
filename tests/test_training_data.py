"""experiments/training_data.py: the validation list names the remeshed files of the validation parts."""

import importlib
import json
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture
def td(monkeypatch):
    """experiments.training_data, imported as `python -m` from the repository root imports it."""
    monkeypatch.syspath_prepend(str(ROOT))
    return importlib.import_module("experiments.training_data")


def _cad_folder(tmp_path):
    src = tmp_path / "cad"
    src.mkdir()
    parts = []
    for name, files in (("a.ply", ["a_5000.ply", "a_30000.ply"]), ("b.ply", ["b_5000.ply"]),
                        ("c.ply", ["c_5000.ply", None])):
        parts.append({"name": name, "files": files})
        for f in files:
            if f is not None:  # None: a density that failed
                (src / f).write_bytes(b"ply")
    split = {"seed": 18, "train": ["a.ply", "c.ply"], "val": ["b.ply"], "parts": parts}
    (src / "split.json").write_text(json.dumps(split))
    return src


def test_validation_shapes_are_stems_of_validation_files_and_the_scans(tmp_path, td):
    assert td.validation_shapes(_cad_folder(tmp_path)) == ["b_5000", *td.VAL_SCANS]
