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


@pytest.mark.parametrize("weights", [WEIGHTS, *sorted((ROOT / "experiments" / "weights").glob("*.safetensors"))],
                         ids=lambda p: p.name)
def test_tracked_weights_metadata_has_no_absolute_path(weights):
    from safetensors import safe_open

    with safe_open(str(weights), "np") as f:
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


# ---- the package READMEs list their public API (issue 19): every name of __all__, and no name that is gone ----

PACKAGES = ("icosphere", "sphparam", "icoconv", "imdnet")


def _public_api(package: str) -> str:
    """The "## Public API" section of a package's README (up to the next "## " heading)."""
    text = (ROOT / "packages" / package / "README.md").read_text(encoding="utf-8")
    match = re.search(r"^## Public API\n(.*?)(?=^## |\Z)", text, flags=re.M | re.S)
    assert match, f"packages/{package}/README.md has no '## Public API' section"
    return match.group(1)


def _lists(section: str, name: str) -> bool:
    """Whether ``name`` starts a code span of ``section`` (`name`, `name(...)`, `name.attr`)."""
    return re.search(r"`" + re.escape(name) + r"(?![\w])", section) is not None


def _first_column_names(section: str) -> list[list[str]]:
    """Per table row: the dotted names that start the code spans of its first column (``\\|`` is not a cell break)."""
    rows = []
    for line in section.splitlines():
        cells = re.split(r"(?<!\\)\|", line)
        if len(cells) < 3 or set(cells[1].strip()) <= set("-"):
            continue
        rows.append(re.findall(r"`([A-Za-z_][\w.]*)", cells[1]))
    return rows[1:]  # less the header row


def _resolve(name: str, context):
    """The object ``name`` names: a dotted path from the top (``imdnet.pipeline.denoise_mesh``) or an attribute of
    ``context``, the module the row named last."""
    import importlib

    if "." not in name:
        return getattr(context, name)
    try:
        return importlib.import_module(name)
    except ImportError:
        parent, attr = name.rsplit(".", 1)
        return getattr(importlib.import_module(parent), attr)


def test_public_api_matchers():
    """Negative controls: a longer name is not its prefix, a name only in prose is not listed, a gone name fails."""
    import types

    section = "| name | does |\n|---|---|\n| `edges_of(r)`, `icosphere(r)` | x; see edges |\n"
    assert _lists(section, "icosphere") and _lists(section, "edges_of")
    assert not _lists(section, "edges") and not _lists(section, "edges_o")
    assert _first_column_names(section) == [["edges_of", "icosphere"]]
    with pytest.raises(AttributeError):
        _resolve("run", types.ModuleType("pipeline"))


@pytest.mark.parametrize("package", PACKAGES)
def test_package_readme_lists_every_public_name(package):
    """Every name of the package's ``__all__`` is in its README's Public API section."""
    import importlib

    section = _public_api(package)
    missing = [name for name in importlib.import_module(package).__all__ if not _lists(section, name)]
    assert not missing, f"packages/{package}/README.md, Public API: add {', '.join(missing)}"


@pytest.mark.parametrize("package", PACKAGES)
def test_package_readme_lists_only_names_that_exist(package):
    """Every name in the first column of the Public API table exists (a renamed or deleted name fails here)."""
    import importlib
    import types

    gone = []
    for names in _first_column_names(_public_api(package)):
        context = importlib.import_module(package)
        for name in names:
            try:
                obj = _resolve(name, context)
            except (AttributeError, ImportError):
                gone.append(name)
                continue
            if "." in name:
                context = obj if isinstance(obj, types.ModuleType) else importlib.import_module(name.rsplit(".", 1)[0])
    assert not gone, f"packages/{package}/README.md, Public API: no such name {', '.join(gone)}"
