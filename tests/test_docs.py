"""The documentation as users meet it: no development-machine paths, the model card's form, the README quick start."""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
WEIGHTS = ROOT / "packages" / "imdnet" / "src" / "imdnet" / "weights" / "default.safetensors"
MODEL_CARD = ROOT / "packages" / "imdnet" / "MODEL_CARD.md"

#: An absolute path under a folder where people keep their own files or data (a run folder, a home, a mount) —
#: never under the system folders (/tmp, /usr, /dev, ...) that docs and tests may name on purpose. Not preceded
#: by a word character, a dot or a slash, so that "../shared/data" and URLs do not count.
MACHINE_PATH = re.compile(r"(?<![\w./:~-])/(?:work|root|home|Users|mnt|media|data|scratch|srv)/[\w.]")


def _tracked_files():
    try:
        out = subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, capture_output=True, check=True).stdout
        names = [n for n in out.decode().split("\0") if n]
    except (OSError, subprocess.CalledProcessError):
        pytest.skip("not a git checkout: the tracked files cannot be listed")
    return [ROOT / n for n in names if (ROOT / n).is_file()]


def _text(path):
    data = path.read_bytes()
    if b"\0" in data[:8192]:
        return None
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError:
        return None


def test_machine_path_pattern():
    slash = "/"  # the samples are built so that this file does not hold a path itself
    assert MACHINE_PATH.search(f"see {slash}work/data/train2/run2 for the run")
    assert MACHINE_PATH.search(f"`{slash}home/alice/meshes/x.ply`")
    assert MACHINE_PATH.search(f"C={slash}root/.cache/x")
    for fine in ("../shared/data/meshes", "https://example.org/home/x", "E_θ / E_D", "2>/tmp/ci-apt.log",
                 "1/1000", "and/or", "GFLOP/s"):
        assert not MACHINE_PATH.search(fine), fine


def test_no_development_machine_path_in_tracked_text_files():
    here = str(ROOT)
    bad = []
    for path in _tracked_files():
        text = _text(path)
        if text is None:
            continue
        for lineno, line in enumerate(text.splitlines(), 1):
            if here in line or MACHINE_PATH.search(line):
                bad.append(f"{path.relative_to(ROOT)}:{lineno}: {line.strip()[:100]}")
    assert not bad, "absolute paths of a machine in tracked files:\n" + "\n".join(bad)


def _strings(obj):
    if isinstance(obj, str):
        yield obj
    elif isinstance(obj, dict):
        for k, v in obj.items():
            yield str(k)
            yield from _strings(v)
    elif isinstance(obj, (list, tuple)):
        for v in obj:
            yield from _strings(v)


def test_shipped_weights_metadata_has_no_absolute_path():
    from safetensors import safe_open

    with safe_open(str(WEIGHTS), "np") as f:
        meta = f.metadata()
    values = []
    for v in meta.values():
        try:
            values.extend(_strings(json.loads(v)))
        except json.JSONDecodeError:
            values.append(v)
    assert len(values) > 10  # the training metadata is there to check
    bad = [s for s in values if os.path.isabs(s) or re.match(r"^[A-Za-z]:[\\/]", s) or MACHINE_PATH.search(s)
           or str(ROOT) in s]
    assert not bad, bad


def test_model_card_is_short_and_in_hub_form():
    data = MODEL_CARD.read_bytes()
    assert len(data) <= 8 * 1024, f"MODEL_CARD.md is {len(data)} bytes (at most 8 KB)"
    text = data.decode("utf-8")
    assert text.startswith("---\n")
    front = text[4:text.index("\n---\n", 4)]
    keys = {line.split(":", 1)[0] for line in front.splitlines() if line and not line.startswith(" ")}
    assert {"license", "library_name", "tags"} <= keys
    headings = set(re.findall(r"^## (.+)$", text, flags=re.M))
    for needed in ("Intended use", "Out of scope", "Training data", "Training procedure", "Evaluation",
                   "Limitations"):
        assert needed in headings, needed


def _quick_start():
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    section = text[text.index("## Quick start"):]
    blocks = re.findall(r"```(\w*)\n(.*?)```", section, flags=re.S)
    commands = [b for lang, b in blocks if lang == "bash"][0]
    expected = [b for lang, b in blocks if lang == ""][0]
    return [c for c in commands.splitlines() if c.strip()], expected


def test_readme_quick_start_reproduces(tmp_path):
    """The three commands of the README's quick start run verbatim and print the E_θ the README shows."""
    commands, expected = _quick_start()
    assert len(commands) == 3 and commands[-1].startswith("imd denoise")
    imd = Path(sys.executable).with_name("imd")
    if not imd.exists() and shutil.which("imd") is None:
        pytest.skip("the imd command is not installed beside this Python")
    env = dict(os.environ, PATH=f"{imd.parent}{os.pathsep}{os.environ.get('PATH', '')}")
    out = ""
    for command in commands:
        proc = subprocess.run(command, shell=True, cwd=tmp_path, env=env, capture_output=True, text=True,
                              timeout=600)
        assert proc.returncode == 0, f"{command}\n{proc.stderr[-2000:]}"
        out = proc.stdout
    flat = " ".join(out.split())
    want = re.search(r"E_θ [\d.]+° → [\d.]+°", expected).group(0)
    assert want in flat, f"README says {want!r}; the command printed: {flat[-300:]}"
    assert (tmp_path / "clean.ply").exists()
