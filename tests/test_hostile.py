"""Hostile inputs: every command that reads meshes, on every case of tests/data/bad (made by make_bad.py).

Each case must end with exit code 2 and one stderr line naming the problem (or exit 0 where the input is
legitimately fixed: polygons triangulated, unreferenced vertices kept unchanged, inward orientation flipped,
extreme coordinate scales normalised; `imd repair` also fixes holes, components, handles and non-manifold
cases), never a traceback, never a warning (warnings are errors here), and never an output file after a failure.
Shapes the pipeline cannot do well (issue 21, 3-4: a sphere scaled 1000:1:1, a thin plate) give either a result
within its checks or a refusal, never a broken mesh with exit 0.
Hostile surroundings too (issue 21, 13-15): a stop signal in the middle of a write, an output folder that is
read-only, missing or a file, for every command that writes; and the one rule of stdout, stderr and exit codes.
"""

import json
import os
import re
import shutil
import signal
import sys
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from imd_cli.app import app
from imdnet.checkpoint import save_model
from imdnet.models import IMDNet
from sphparam import validate_mesh
from sphparam.io import load_mesh, save_mesh

from .conftest import blob

sys.path.insert(0, str(Path(__file__).parent / "data"))
from make_bad import (  # noqa: E402
    BAD,
    DENOISE_EXPECTED,
    EXPECTED,
    REPAIR_EXPECTED,
    huge_mesh,
    icosphere_mesh,
    obj,
    obj_variants,
    stl_binary,
)

runner = CliRunner()
COMMANDS = ["remesh", "denoise", "noise", "dataset build", "repair"]


@pytest.fixture(scope="module")
def tiny_model(tmp_path_factory):
    path = tmp_path_factory.mktemp("model") / "tiny.safetensors"
    save_model(path, IMDNet(r=2, widths=(2, 2)))
    return path


def _args(command, src, out, model):
    if command == "remesh":
        return ["remesh", str(src), "-o", str(out), "-r", "2"]
    if command == "denoise":
        return ["denoise", str(src), "-o", str(out), "--model", str(model)]
    if command == "noise":
        return ["noise", str(src), "-o", str(out), "--noise", "0.2"]
    if command == "repair":
        return ["repair", str(src), "-o", str(out), "--resolution", "32"]
    return ["dataset", "build", str(src), "-o", str(out), "-r", "2"]


def _check(res, code, pattern, out):
    assert "Traceback" not in (res.output + res.stderr)
    assert res.exit_code == code, (res.exit_code, res.output, res.stderr)
    if code == 2:  # one error line, the last; above it only a batch command's progress ("[k/n] ...", on stderr)
        lines = res.stderr.strip().splitlines()
        assert lines[-1].startswith("imd: error:") and all(re.match(r"\[\d+/\d+\] ", x) for x in lines[:-1]), res.stderr
        assert re.search(pattern, lines[-1].lower()), lines[-1]
        assert not out.exists() or (out.is_dir() and not list(out.glob("*.npz")))
    else:
        assert out.exists()
        if pattern:
            assert pattern in res.output.lower() + res.stderr.lower()


def test_the_corpus_is_complete():
    assert len(EXPECTED) >= 20
    assert {p.name for p in BAD.iterdir()} == set(EXPECTED) == set(REPAIR_EXPECTED) == set(DENOISE_EXPECTED)


@pytest.mark.filterwarnings("error")
@pytest.mark.parametrize("command", COMMANDS)
@pytest.mark.parametrize("case", sorted(EXPECTED))
def test_hostile_case(tmp_path, tiny_model, command, case):
    code, pattern = {"repair": REPAIR_EXPECTED, "denoise": DENOISE_EXPECTED}.get(command, EXPECTED)[case]
    src = tmp_path / case
    shutil.copy(BAD / case, src)
    before = src.read_bytes()
    out = tmp_path / ("out_dataset" if command == "dataset build" else "out.ply")
    res = runner.invoke(app, _args(command, src, out, tiny_model))
    _check(res, code, pattern, out)
    assert src.read_bytes() == before  # the input is never touched
    if command == "repair" and code == 0:  # what `imd denoise` checks first: closed, manifold, genus 0
        validate_mesh(*load_mesh(out))
    if command == "denoise" and code == 0:  # issue 21, 3: no face turned over (these inputs have no noise)
        V, F = load_mesh(src)
        assert _turned_over(V, load_mesh(out)[0], F) <= len(F) // 1000


@pytest.mark.parametrize("command", COMMANDS)
def test_too_large_mesh_is_refused_before_loading(tmp_path, tiny_model, command):
    src = huge_mesh(tmp_path / "huge.ply")
    out = tmp_path / ("out_dataset" if command == "dataset build" else "out.ply")
    _check(runner.invoke(app, _args(command, src, out, tiny_model)), 2, "above the limit", out)


@pytest.mark.parametrize("command", COMMANDS)
def test_directory_and_missing_paths(tmp_path, tiny_model, command):
    out = tmp_path / ("out_dataset" if command == "dataset build" else "out.ply")
    missing = tmp_path / "missing.obj"
    _check(runner.invoke(app, _args(command, missing, out, tiny_model)), 2, "no such file", out)
    if command != "dataset build":  # a folder is a valid dataset source (of its mesh files)
        folder = tmp_path / "folder.obj"
        folder.mkdir()
        _check(runner.invoke(app, _args(command, folder, out, tiny_model)), 2, "directory", out)


@pytest.mark.parametrize("command", ["remesh", "denoise", "noise", "repair"])
def test_output_equal_to_input_is_refused(tmp_path, tiny_model, command):
    src = tmp_path / "in.obj"
    shutil.copy(BAD / "inward.obj", src)
    before = src.read_bytes()
    res = runner.invoke(app, _args(command, src, src, tiny_model))
    assert res.exit_code == 2 and "input" in res.stderr and "Traceback" not in res.output
    assert src.read_bytes() == before


def test_previous_output_is_untouched_after_a_failure(tmp_path, tiny_model):
    out = tmp_path / "out.ply"
    out.write_bytes(b"previous result")
    src = tmp_path / "torus.obj"
    shutil.copy(BAD / "torus.obj", src)
    res = runner.invoke(app, _args("denoise", src, out, tiny_model))
    assert res.exit_code == 2 and out.read_bytes() == b"previous result"


def _files(folder):
    return sorted(str(q.relative_to(folder)) for q in folder.rglob("*"))


@pytest.mark.filterwarnings("error")
def test_obj_details_read_exactly_as_the_plain_file(tmp_path):
    """Issue 21, 1: a BOM, CRLF, tabs, comments, vn / vt, colours, relative indices change nothing; issue 21, 2:
    unreferenced vertices stay, in the file's order (trimesh dropped them and renumbered the faces)."""
    V, F = icosphere_mesh(2)
    obj(tmp_path / "plain.obj", V, F)
    V0, F0 = load_mesh(tmp_path / "plain.obj")
    assert np.array_equal(V0, V) and np.array_equal(F0, F)
    for name in obj_variants(V, F):
        V1, F1 = load_mesh(BAD / name)
        if name == "unreferenced_first.obj":
            assert np.array_equal(V1[0], [9.0, 9.0, 9.0]) and np.array_equal(V1[1:], V0), name
            assert np.array_equal(F1, F0 + 1), name
        else:
            assert np.array_equal(V1, V0) and np.array_equal(F1, F0), name
    V1, F1 = load_mesh(BAD / "unreferenced.obj")  # the spare vertex last
    assert len(V1) == len(V0) + 1 and np.array_equal(V1[:-1], V0) and np.array_equal(F1, F0)
    V1, F1 = load_mesh(BAD / "quads.obj")  # polygons: fan triangulation, two triangles per quad
    assert len(V1) == 8 and len(F1) == 12 and sorted(map(tuple, np.sort(F1[:2], 1))) == [(0, 1, 3), (0, 2, 3)]


def _turned_over(V, V_out, F):
    """Faces whose normal turned by more than 90° from the input's (the plain count: for inputs without noise)."""
    def cross(X):
        return np.cross(X[F[:, 1]] - X[F[:, 0]], X[F[:, 2]] - X[F[:, 0]])

    return int((np.einsum("ij,ij->i", cross(V), cross(V_out)) <= 0).sum())


@pytest.mark.filterwarnings("error")
@pytest.mark.parametrize("case, suffix", [
    ("bom_crlf.obj", ".obj"), ("tabs_comments_vn_vt.obj", ".obj"), ("relative_index.obj", ".obj"),
    ("unreferenced.obj", ".obj"), ("unreferenced_first.obj", ".obj"), ("unreferenced_first.obj", ".ply"),
    ("scale_1e30.ply", ".ply"), ("scale_1e-30.ply", ".obj"), ("sphere_soup.stl", ".stl"), ("sphere_soup.stl", ".ply"),
])
def test_denoise_keeps_the_users_vertices_and_faces(tmp_path, tiny_model, case, suffix):
    """Issue 21, 2: the output has exactly the input's vertex count, order and faces; unreferenced vertices come
    back bit for bit. STL stores no shared vertices: its triangle soup (3 vertices per face) is kept as such, and
    the copies of one corner move together (the sphere as STL: the corpus' skinny cylinder is refused, issue 21,
    3, with the untrained model used here)."""
    src = tmp_path / case
    if case == "sphere_soup.stl":
        src.write_bytes(stl_binary(*icosphere_mesh(2)))
    else:
        shutil.copy(BAD / case, src)
    before = src.read_bytes()
    out = tmp_path / f"out{suffix}"
    res = runner.invoke(app, ["denoise", str(src), "-o", str(out), "--model", str(tiny_model)])
    assert res.exit_code == 0 and "Traceback" not in res.output, (res.output, res.stderr)
    assert src.read_bytes() == before and _files(tmp_path) == sorted([case, out.name])
    V, F = load_mesh(src)
    V2, F2 = load_mesh(out)
    assert V2.shape == V.shape and np.array_equal(F2, F)
    used = np.zeros(len(V), bool)
    used[F.ravel()] = True
    assert np.array_equal(V2[~used], V[~used])  # exact: PLY doubles, OBJ with 17 digits
    scale = np.linalg.norm(V[used].max(0) - V[used].min(0))
    assert np.linalg.norm(V2 - V, axis=1).max() < 0.1 * scale  # the same vertex order (a renumbering moves far)
    if case.endswith(".stl"):
        corner = np.unique(V, axis=0, return_inverse=True)[1].ravel()
        assert len(np.unique(np.stack([corner, np.unique(V2, axis=0, return_inverse=True)[1].ravel()], 1),
                             axis=0)) == corner.max() + 1
    if case == "bom_crlf.obj":  # and exactly what the plain file gives (the repro)
        V0, F0 = icosphere_mesh(2)
        obj(tmp_path / "plain.obj", V0, F0)
        out0 = tmp_path / f"plain_out{suffix}"
        assert runner.invoke(app, ["denoise", str(tmp_path / "plain.obj"), "-o", str(out0), "--model",
                                   str(tiny_model)]).exit_code == 0
        assert out0.read_bytes() == out.read_bytes()


@pytest.mark.filterwarnings("error")
@pytest.mark.parametrize("command, case", [
    *[(c, m) for c in ("denoise", "remesh") for m in ("torus.obj", "open.obj", "zero_area.obj", "two_components.obj")],
    ("noise", "zero_area.obj"),  # imd noise needs no closed genus-0 mesh, only non-degenerate faces
])
def test_topology_errors_name_the_fix(tmp_path, tiny_model, command, case):
    """Issue 21, 8: a genus / boundary / degenerate error says what fixes it."""
    src = tmp_path / case
    shutil.copy(BAD / case, src)
    res = runner.invoke(app, _args(command, src, tmp_path / "out.ply", tiny_model))
    _check(res, 2, "genus|boundary|degenerate|component", tmp_path / "out.ply")
    fix = "fix: pass --repair, or `imd repair" if command == "denoise" else "fix: `imd repair"
    assert f"{fix} IN -o FIXED.ply` rebuilds it as one closed genus-0 mesh" in res.stderr, res.stderr
    assert _files(tmp_path) == [case]


@pytest.mark.filterwarnings("error")
def test_repair_and_array_errors_get_no_repair_hint(tmp_path, tiny_model):
    """The hint only where `imd repair` helps: not for unreadable arrays, nor with --repair given."""
    for case, extra in (("nan.obj", []), ("index_zero.obj", []), ("torus.obj", ["--repair"])):
        src = tmp_path / case
        shutil.copy(BAD / case, src)
        res = runner.invoke(app, [*_args("denoise", src, tmp_path / "out.ply", tiny_model), *extra])
        assert "imd repair IN" not in res.stderr and "Traceback" not in res.output, res.stderr
        assert res.exit_code == (0 if extra else 2), res.stderr


@pytest.mark.filterwarnings("error")
@pytest.mark.parametrize("command", ["denoise", "train"])
@pytest.mark.parametrize("device", ["tpu", "cuda:x", "gpu0"])
def test_unknown_device_says_the_allowed_values(tmp_path, tiny_model, command, device):
    """Issue 21, 9: one line with cpu / cuda / cuda:N, not torch's list of device types."""
    src = tmp_path / "in.obj"
    shutil.copy(BAD / "inward.obj", src)
    out = tmp_path / ("run" if command == "train" else "out.ply")
    args = _args("denoise", src, out, tiny_model) if command == "denoise" else ["train", str(tmp_path), "-o", str(out)]
    res = runner.invoke(app, [*args, "--device", device])
    _check(res, 2, re.escape(f"--device must be cpu, cuda or cuda:n, got '{device}'"), out)
    assert "xla" not in res.stderr.lower() and _files(tmp_path) == ["in.obj"]


@pytest.fixture
def dataset_folder(tmp_path):
    """A folder that looks like a dataset: every refusal below must come before it is read."""
    data = tmp_path / "data"
    data.mkdir()
    (data / "manifest.json").write_text('{"shapes": ["a", "b"]}')
    return data


@pytest.mark.filterwarnings("error")
@pytest.mark.parametrize("args, message", [
    (["--epochs", "0"], "--epochs must be >= 1, got 0"),
    (["--batch-size", "0"], "--batch-size must be >= 1, got 0"),
    (["--batch-size", "-3"], "--batch-size must be >= 1, got -3"),
    (["--lr", "0"], "--lr must be > 0, got 0.0"),
    (["--lr", "nan"], "--lr must be a finite number, got nan"),
    (["--alpha", "-1"], "--alpha must be >= 0, got -1.0"),
    (["--alpha", "inf"], "--alpha must be a finite number"),
    (["--normal-weight", "-0.1"], "--normal-weight must be >= 0"),
    (["--samples-per-shape", "0"], "--samples-per-shape must be >= 1"),
    (["--max-steps-per-epoch", "-1"], "--max-steps-per-epoch must be >= 0"),
    (["--seed", "-1"], "--seed must be >= 0"),
    (["-r", "0"], "-r must be >= 1, got 0"),
    (["-r", "9"], "-r must be in 1..8, got 9"),
    (["-r", "2"], "r=2 is too small for depth 3"),
    (["--widths", "4,0"], "--widths must be positive integers"),
    (["--widths", "4,x"], "--widths must be comma-separated integers"),
    (["--arch", "transformer"], "--arch must be one of cunet, unet, ae, convnet"),
    (["--noise", "0.1,nan"], "--noise levels must be finite and >= 0"),
    (["--param-source", "dirty"], "--param-source must be clean or noisy"),
    (["--init", "missing.safetensors"], "no such model file"),
])
def test_train_options_are_checked_up_front(tmp_path, dataset_folder, args, message):
    """Issue 21, 10-11: one line, exit 2, before anything is read or made (no run folder left behind)."""
    before = _files(tmp_path)
    out = tmp_path / "runs" / "run"
    res = runner.invoke(app, ["train", str(dataset_folder), "-o", str(out), *args])
    _check(res, 2, re.escape(message.lower()), out)
    assert _files(tmp_path) == before  # neither the run folder nor its parent was made


@pytest.mark.filterwarnings("error")
def test_train_into_an_existing_file_is_one_clear_line(tmp_path, dataset_folder):
    """Issue 21, 12: `-o EXISTING_FILE` is refused in one line (was a raw "[Errno 17] File exists")."""
    out = tmp_path / "taken"
    out.write_bytes(b"not a run")
    res = runner.invoke(app, ["train", str(dataset_folder), "-o", str(out)])
    _check(res, 2, re.escape(f"-o {out} is a file, expected a run folder".lower()), tmp_path / "nothing")
    assert out.read_bytes() == b"not a run"


@pytest.mark.filterwarnings("error")
def test_a_train_run_that_fails_after_starting_leaves_no_empty_folder(tmp_path):
    """Issue 21, 11: a run that fails once it started (here: the dataset's shape files are missing) removes the
    run folder it made, unless it had written a checkpoint."""
    data = tmp_path / "data"
    data.mkdir()
    (data / "manifest.json").write_text('{"shapes": ["a", "b", "c"]}')
    for out in (tmp_path / "run", tmp_path / "new" / "parent" / "run"):
        res = runner.invoke(app, ["train", str(data), "-o", str(out), "-r", "2", "--widths", "4,6", "--epochs", "1"])
        assert res.exit_code == 2 and "Traceback" not in res.output, (res.output, res.stderr)
        assert len(res.stderr.strip().splitlines()) == 1 and "no such file" in res.stderr.lower(), res.stderr
        assert _files(tmp_path) == ["data", "data/manifest.json"]


# ---- issue 21, 13-15: hostile surroundings instead of hostile files, made in code per test: a stop signal in the
# middle of a write, an output folder that is read-only, missing or a file; and the streams / exit codes ----

#: every command that writes files, with its output under test as "{out}" (file outputs end in an extension)
WRITERS = {
    "remesh": ["remesh", "{src}", "-o", "{out}/m.ply", "-r", "2"],
    "remesh --report": ["remesh", "{src}", "-o", "{tmp}/m.ply", "-r", "2", "--report", "{out}/r.json"],
    "denoise": ["denoise", "{src}", "-o", "{out}/m.ply", "--model", "{model}"],
    "denoise --render": ["denoise", "{src}", "-o", "{tmp}/m.ply", "--model", "{model}", "--render", "{out}/r.png"],
    "denoise --report": ["denoise", "{src}", "-o", "{tmp}/m.ply", "--model", "{model}", "--report", "{out}/r.json"],
    "repair": ["repair", "{src}", "-o", "{out}/m.ply", "--resolution", "32"],
    "repair --report": ["repair", "{src}", "-o", "{tmp}/m.ply", "--resolution", "32", "--report", "{out}/r.json"],
    "noise": ["noise", "{src}", "-o", "{out}/m.ply"],
    "dataset build": ["dataset", "build", "{src}", "-o", "{out}/data", "-r", "2"],
    "dataset synth": ["dataset", "synth", "1", "-o", "{out}/synth", "--kinds", "lowpoly"],
    "dataset cad": ["dataset", "cad", "{parts}", "-o", "{out}/cad", "--vertices", "1000"],
    "train": ["train", "{data}", "-o", "{out}/run", "-r", "2", "--widths", "4,6", "--epochs", "1", "--batch-size", "2",
              "--samples-per-shape", "1"],
    "bench": ["bench", "{src}", "--out", "{out}/bench", "--methods", "taubin", "-r", "2", "--noise", "0.2",
              "--render-meshes", "0"],
}


def _writer(name, out, **paths):
    """WRITERS[name] with its placeholders filled; returns (args, the output path under test)."""
    args = [a.format(out=out, **{k: str(v) for k, v in paths.items()}) for a in WRITERS[name]]
    target = next(Path(a) for a in args if a.startswith(str(out)))
    return args, target


def _sphere(folder, name="sphere.obj", inward=False):
    V, F = icosphere_mesh(2)
    obj(folder / name, V, F[:, ::-1] if inward else F)
    return folder / name


@pytest.fixture(scope="module")
def small_dataset(tmp_path_factory):
    """Three blobs built at r=2 (by the library, not the CLI): what `imd train` reads."""
    from imdnet.data import build_dataset

    root = tmp_path_factory.mktemp("small_dataset")
    (root / "src").mkdir()
    for k in range(3):
        save_mesh(root / "src" / f"b{k}.ply", *blob(k))
    build_dataset([root / "src"], root / "data", r=2)
    return root / "data"


#: the progress lines of the batch commands (dataset build / cad, train, bench): stderr, before an error line
PROGRESS = re.compile(r"\[\d+/\d+\] |  epoch \d+ step \d+/\d+ |epoch \d+: train loss |imd bench: \d+ meshes × "
                      r"|  \S+: \d+ new cells$")


def _one_error_line(res, code, pattern):
    """Exit ``code``; no traceback, no warning; the last stderr line, and the only ``imd: error:`` one, matches
    ``pattern``; lines above it may only be progress (:data:`PROGRESS`)."""
    assert "Traceback" not in res.output + res.stderr and "warning" not in res.stderr.lower(), res.stderr
    assert res.exit_code == code, (res.exit_code, res.output, res.stderr)
    lines = [x for x in res.stderr.splitlines() if x.strip()]
    assert lines and lines[-1].startswith("imd: error:") and re.search(pattern, lines[-1]), res.stderr
    assert all(PROGRESS.match(x) for x in lines[:-1]), res.stderr
    return lines[-1]


def _stop_at_the_first_write(monkeypatch, sig):
    """Deliver ``sig`` to this process right after the first fsync of an atomic write: the temporary file is
    complete and not yet renamed, the worst moment. Refuses (AssertionError) rather than kill the test run if
    nothing handles the signal."""
    real, fired = os.fsync, []

    def fsync(fd):
        real(fd)
        if not fired:
            fired.append(sig)
            handler = signal.getsignal(sig)
            assert handler not in (signal.SIG_DFL, signal.SIG_IGN, None), f"{sig.name} is not handled"
            os.kill(os.getpid(), sig)

    monkeypatch.setattr(os, "fsync", fsync)
    return fired


@pytest.mark.filterwarnings("error")
@pytest.mark.parametrize("name, sig", [
    *[(name, signal.SIGTERM) for name in WRITERS if " --" not in name],
    ("remesh", signal.SIGHUP), ("dataset build", signal.SIGHUP), ("remesh", signal.SIGINT),
    ("dataset build", signal.SIGINT),
])
def test_a_stop_signal_in_the_middle_of_a_write_leaves_nothing(tmp_path, tiny_model, small_dataset, monkeypatch,
                                                                name, sig):
    """Issue 21, 13: SIGTERM and SIGHUP stop a command as Ctrl-C does: no hidden .tmp file, no half-written or
    replaced output, the input untouched, a new output folder removed, exit 128 + N, one line."""
    import functools

    import imdnet.shapes

    monkeypatch.setattr(imdnet.shapes, "prepare_cad", functools.partial(imdnet.shapes.prepare_cad, n_val=0))
    src = _sphere(tmp_path)
    parts = tmp_path / "parts"
    parts.mkdir()
    trimesh_box(parts / "block.ply")
    out = tmp_path / "outputs"
    out.mkdir()
    args, target = _writer(name, out, src=src, tmp=tmp_path, model=tiny_model, data=small_dataset, parts=parts)
    if target.suffix:
        target.write_bytes(b"previous result")  # must survive the interrupted run unchanged
    before = {p: p.read_bytes() for p in tmp_path.rglob("*") if p.is_file()}
    fired = _stop_at_the_first_write(monkeypatch, sig)
    res = runner.invoke(app, args)
    assert fired, "the command wrote nothing"
    _one_error_line(res, 128 + sig, f"^imd: error: interrupted by {sig.name}$")
    assert {p: p.read_bytes() for p in tmp_path.rglob("*") if p.is_file()} == before
    assert _files(out) == ([target.name] if target.suffix else [])  # nor a new folder
    assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL and signal.getsignal(signal.SIGHUP) is signal.SIG_DFL


def trimesh_box(path):
    import trimesh

    box = trimesh.creation.box((1.0, 0.6, 0.4))
    save_mesh(path, np.asarray(box.vertices), np.asarray(box.faces))
    return path


@pytest.mark.filterwarnings("error")
def test_sighup_stays_ignored_under_nohup(tmp_path, monkeypatch):
    """`nohup imd ...` ignores SIGHUP: the command must not turn it into an interruption."""
    src = _sphere(tmp_path)
    previous = signal.signal(signal.SIGHUP, signal.SIG_IGN)
    try:
        real = os.fsync
        monkeypatch.setattr(os, "fsync", lambda fd: (real(fd), os.kill(os.getpid(), signal.SIGHUP)))
        res = runner.invoke(app, ["remesh", str(src), "-o", str(tmp_path / "out.ply"), "-r", "2"])
        assert res.exit_code == 0, (res.output, res.stderr)
        assert len(load_mesh(tmp_path / "out.ply")[0]) == 162 and signal.getsignal(signal.SIGHUP) is signal.SIG_IGN
    finally:
        signal.signal(signal.SIGHUP, previous)


def test_a_stop_signal_reaches_the_workers_which_leave_no_temporary_file(tmp_path, monkeypatch):
    """`imd dataset build --workers N` and the other parallel commands: SIGTERM to the command also stops its
    worker processes at once (as Ctrl-C in a terminal reaches the whole group); a worker in the middle of an
    atomic write removes its temporary file."""
    import multiprocessing
    import time

    from imd_cli._common import Terminated, stop_signals
    from sphparam.io import atomic_write_bytes

    monkeypatch.setattr(os, "fsync", lambda fd: time.sleep(60))  # the worker hangs inside its write
    with pytest.raises(Terminated) as stopped:
        with stop_signals():
            child = multiprocessing.get_context("fork").Process(target=atomic_write_bytes,
                                                                args=(tmp_path / "shape.npz", b"x" * 1000))
            child.start()
            for _ in range(1000):
                if list(tmp_path.iterdir()):
                    break
                time.sleep(0.01)
            assert [p.name.endswith(".tmp") for p in tmp_path.iterdir()] == [True]
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(10)  # the handler raises before this ends
    child.join(10)
    assert stopped.value.signum == signal.SIGTERM and child.exitcode == 128 + signal.SIGTERM
    assert list(tmp_path.iterdir()) == []
    assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL


def test_sigterm_stops_a_large_remesh_at_once_and_cleanly(tmp_path):
    """Issue 21, 13, the issue's repro: `imd remesh -r 8` (a 33 MB output) killed by SIGTERM once it is working
    (after its first note): exit 143 within seconds, one line, no output and no hidden .tmp file."""
    import subprocess
    import time

    src = _sphere(tmp_path, "inward.obj", inward=True)  # its note on stderr says the work has begun
    before = src.read_bytes()
    proc = subprocess.Popen([sys.executable, "-m", "imd_cli", "remesh", str(src), "-o", str(tmp_path / "out.ply"),
                             "-r", "8"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env={**os.environ, "OMP_NUM_THREADS": "1"})
    note = proc.stderr.readline()
    assert note.startswith("note: the mesh was oriented inwards"), note + proc.stderr.read()
    t = time.perf_counter()
    proc.send_signal(signal.SIGTERM)
    stdout, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 128 + signal.SIGTERM, (proc.returncode, stdout, stderr)
    assert [x for x in stderr.splitlines() if x.strip()] == ["imd: error: interrupted by SIGTERM"], stderr
    assert stdout == "" and _files(tmp_path) == ["inward.obj"] and src.read_bytes() == before
    assert time.perf_counter() - t < 30  # not after the whole r=8 remesh and Hausdorff sampling


def _unwritable(folder):
    """Make ``folder`` a folder nothing can be created in: no write permission, and where that does not bind (root),
    the immutable attribute (Linux ext4 / xfs / btrfs); skip where neither works."""
    import tempfile

    def writable():
        try:
            with tempfile.TemporaryFile(dir=folder):
                return True
        except OSError:
            return False

    folder.mkdir()
    folder.chmod(0o555)
    if writable():
        try:
            import fcntl
            import struct

            fd = os.open(folder, os.O_RDONLY | os.O_DIRECTORY)
            try:  # FS_IOC_GETFLAGS / FS_IOC_SETFLAGS, FS_IMMUTABLE_FL
                flags = struct.unpack("l", fcntl.ioctl(fd, 0x80086601, struct.pack("l", 0)))[0]
                fcntl.ioctl(fd, 0x40086602, struct.pack("l", flags | 0x10))
            finally:
                os.close(fd)
        except (ImportError, OSError):
            pass
    if writable():
        pytest.skip("cannot make a read-only folder here")


def _writable_again(folder):
    try:
        import fcntl
        import struct

        fd = os.open(folder, os.O_RDONLY | os.O_DIRECTORY)
        try:
            flags = struct.unpack("l", fcntl.ioctl(fd, 0x80086601, struct.pack("l", 0)))[0]
            fcntl.ioctl(fd, 0x40086602, struct.pack("l", flags & ~0x10))
        finally:
            os.close(fd)
    except (ImportError, OSError):
        pass
    folder.chmod(0o755)


def _file_output(name):
    return "." in next(a for a in WRITERS[name] if "{out}" in a).rsplit("/", 1)[1]


@pytest.mark.filterwarnings("error")
@pytest.mark.parametrize("name, kind", [(name, kind) for name in sorted(WRITERS) for kind in ("read-only", "missing",
                                                                                              "a file")
                                        if kind != "missing" or _file_output(name)])  # a missing folder is made
def test_an_unwritable_output_is_refused_before_any_work(tmp_path, tiny_model, name, kind):
    """Issue 21, 14: a read-only or missing output folder (or a file where the folder should be) is found before
    the work: the input is a torus, refused as soon as it is read, so the folder's error proves it came first.
    One line, exit 2, naming the user's path (never a temporary file); nothing written."""
    src = tmp_path / "torus.obj"
    shutil.copy(BAD / "torus.obj", src)
    parts = tmp_path / "parts"
    parts.mkdir()
    shutil.copy(BAD / "torus.obj", parts / "torus.obj")
    data = tmp_path / "data"  # what a dataset looks like before train reads it
    data.mkdir()
    (data / "manifest.json").write_text('{"shapes": ["a", "b"]}')
    out = tmp_path / "place"
    args, target = _writer(name, out, src=src, tmp=tmp_path, model=tiny_model, data=data, parts=parts)
    if kind == "a file":
        out.write_bytes(b"not a folder")
    if kind == "read-only":
        _unwritable(out)
    before = _files(tmp_path)
    try:
        res = runner.invoke(app, args)
    finally:
        if kind == "read-only":
            _writable_again(out)
    fragment = {"read-only": r"cannot write in the folder \S+ \((permission denied|operation not permitted|read-only)",
                "missing": r"the folder \S+ does not exist", "a file": r"\S+ is a file, not a folder"}[kind]
    line = _one_error_line(res, 2, fragment)
    assert f" {target}: " in line and ".tmp" not in line.replace(str(tmp_path), ""), line  # the user's path
    assert "genus" not in line and _files(tmp_path) == before


@pytest.mark.filterwarnings("error")
def test_repair_prints_its_table_on_stdout(tmp_path):
    """Issue 21, 15: results on stdout (the table), diagnostics on stderr (the notes)."""
    src = tmp_path / "torus.obj"
    shutil.copy(BAD / "torus.obj", src)
    res = runner.invoke(app, ["repair", str(src), "-o", str(tmp_path / "fixed.ply"), "--resolution", "32"])
    assert res.exit_code == 0, (res.output, res.stderr)
    assert "imd repair: torus.obj → fixed.ply" in res.stdout and "Hausdorff / bbox diagonal" in res.stdout
    notes = [x for x in res.stderr.splitlines() if x.strip()]
    assert notes and all(x.startswith("note: ") for x in notes) and "genus" in res.stderr, res.stderr
    assert "Hausdorff / bbox" not in res.stderr and "note:" not in res.stdout


@pytest.mark.filterwarnings("error")
@pytest.mark.parametrize("name", ["remesh", "denoise", "repair", "noise", "dataset build", "dataset synth", "train",
                                  "bench"])
def test_results_on_stdout_diagnostics_on_stderr(tmp_path, tiny_model, small_dataset, name):
    """Issue 21, 15, the one rule of every command: stdout holds the results (a table or a summary naming what was
    written), stderr only diagnostics (notes, warnings, progress)."""
    src = _sphere(tmp_path, "inward.obj", inward=True)  # a note on stderr for the commands that read meshes
    args, target = _writer(name, tmp_path / "o", src=src, tmp=tmp_path, model=tiny_model, data=small_dataset)
    (tmp_path / "o").mkdir()
    res = runner.invoke(app, args)
    assert res.exit_code == 0, (res.output, res.stderr)
    assert target.exists() and str(target.name) in res.stdout.replace("\n", ""), res.stdout
    for table_mark in ("┏", "│", "|---", "built,", "done:"):
        assert table_mark not in res.stderr, res.stderr
    for diagnostic in ("note:", "warning", "[1/", " step ", "new cells"):
        assert diagnostic not in res.stdout, res.stdout


@pytest.mark.filterwarnings("error")
def test_a_partial_failure_is_exit_2_for_every_batch_command(tmp_path):
    """Issue 21, 15: some inputs failed, the others were done and kept: `imd dataset build` and `imd bench` both exit
    2 with one error line last on stderr (how many failed, the first reason); the results of the rest on stdout."""
    src = tmp_path / "src"
    src.mkdir()
    save_mesh(src / "good.ply", *blob(0))
    shutil.copy(BAD / "torus.obj", src / "torus.obj")
    build = runner.invoke(app, ["dataset", "build", str(src), "-o", str(tmp_path / "data"), "-r", "2"])
    line = _one_error_line(build, 2, r"^imd: error: 1 of 2 shapes failed \(listed in .*manifest.json\); first: "
                                     r"torus.obj: \[genus\]")
    assert "good" in build.stdout and "1 built, 0 kept, 1 failed" in build.stdout and "[genus]" in build.stdout
    assert json.loads((tmp_path / "data" / "manifest.json").read_text())["shapes"] == ["good"], line
    bench = runner.invoke(app, ["bench", str(src), "--out", str(tmp_path / "bench"), "--methods", "taubin", "-r", "2",
                                "--noise", "0.2", "--render-meshes", "0"])
    assert bench.exit_code == 2 and "Traceback" not in bench.output, (bench.output, bench.stderr)
    lines = [x for x in bench.stderr.splitlines() if x.strip()]
    assert re.match(r"imd: error: 1 of 2 meshes failed \(listed in .*bench.json\); first: torus: MeshTopologyError: "
                    r"\[genus\]", lines[-1]) and sum(x.startswith("imd: error:") for x in lines) == 1, bench.stderr
    assert "| taubin |" in bench.stdout
    assert json.loads((tmp_path / "bench" / "bench.json").read_text())["failed"][0]["mesh"] == "torus"
    assert not [p for p in tmp_path.rglob("*.tmp")]


# ---- issue 21, 3-4: shapes the pipeline cannot do well (the corpus' anisotropic spheres and thin plate) ----


@pytest.mark.filterwarnings("error")
@pytest.mark.parametrize("case, transfer, flipped", [
    ("anisotropic.obj", "normals", 37), ("anisotropic.obj", "displacement", 80),
    ("thin_plate.obj", "normals", 20), ("thin_plate.obj", "displacement", 66),
])
def test_denoise_refuses_a_result_it_cannot_trust(tmp_path, tiny_model, case, transfer, flipped):
    """Issue 21, 3: the sphere scaled 1000:1:1 and the 1 x 1 x 0.01 plate through the transfers that break them
    (faces turned over, thin sides moved by a large part of their width): exit 2, one line with the counts, the
    bound and the cause, nothing written (neither the mesh nor --report nor --render)."""
    src = tmp_path / case
    shutil.copy(BAD / case, src)
    res = runner.invoke(app, ["denoise", str(src), "-o", str(tmp_path / "out.ply"), "--model", str(tiny_model),
                              "--transfer", transfer, "--report", str(tmp_path / "r.json"),
                              "--render", str(tmp_path / "r.png")])
    line = _one_error_line(res, 2, rf"^imd: error: the denoised mesh is not trustworthy, nothing was written: "
                                   rf"{flipped} of \d+ faces turned over \(at most \d+ allowed.*; a vertex moved "
                                   rf"\S+, beyond the bound \S+ \(the larger of 10 × the estimated noise")
    assert line.endswith("the default --transfer guided may do better")
    assert ("1003:1 anisotropic" in line) == (case == "anisotropic.obj") and _files(tmp_path) == [case]


@pytest.mark.filterwarnings("error")
@pytest.mark.parametrize("case", ["anisotropic.obj", "anisotropic_100.obj", "thin_plate.obj"])
def test_denoise_exits_0_only_within_its_bounds(tmp_path, tiny_model, case):
    """Issue 21, 3: where `imd denoise` writes a result (the default guided transfer), the report says it passed
    its check, and the files agree: no face turned over, no vertex moved beyond the reported bound."""
    src = tmp_path / case
    shutil.copy(BAD / case, src)
    out = tmp_path / "out.obj"
    res = runner.invoke(app, ["denoise", str(src), "-o", str(out), "--model", str(tiny_model), "--report",
                              str(tmp_path / "r.json")])
    assert res.exit_code == 0 and "warning" not in res.stderr.lower(), (res.output, res.stderr)
    check = json.loads((tmp_path / "r.json").read_text())["check"]
    assert check["ok"] and check["problem"] is None and check["flipped"] <= check["flips_allowed"]
    V, F = load_mesh(src)
    V2, F2 = load_mesh(out)
    moved = float(np.linalg.norm(V2 - V, axis=1).max())
    assert np.array_equal(F2, F) and _turned_over(V, V2, F) == 0
    assert moved == pytest.approx(check["max_displacement"], rel=1e-6, abs=1e-12)
    assert moved <= check["displacement_bound"]
    assert check["anisotropy"] > 90 and "anisotropic" in res.stderr


@pytest.fixture(scope="module")
def needle_file(tmp_path_factory):
    src = tmp_path_factory.mktemp("needle") / "anisotropic_100.obj"
    shutil.copy(BAD / "anisotropic_100.obj", src)
    return src


@pytest.mark.filterwarnings("error")
def test_repair_force_makes_a_thin_shape_as_thin_as_it_is(tmp_path, needle_file):
    """Issue 21, 4 (at 100:1:1, the corpus' quick case; the issue's 1000:1:1 takes half a minute): `imd repair
    --force` made the needle about 4 times too thick (voxels of 6.25 on a width of 2) and reported a Hausdorff
    distance that looked small as a fraction of the diagonal. Now the voxel follows the thinnest extent, the
    report gives the two-sided distance in the input's units (what sphparam.hausdorff measures), and the
    checked distances along the principal axes."""
    from sphparam import hausdorff

    out = tmp_path / "fixed.ply"
    res = runner.invoke(app, ["repair", str(needle_file), "-o", str(out), "--resolution", "32", "--force",
                              "--report", str(tmp_path / "r.json")])
    assert res.exit_code == 0 and "warning" not in res.stderr.lower(), (res.output, res.stderr)
    V, F = load_mesh(needle_file)
    V2, F2 = load_mesh(out)
    np.testing.assert_allclose(np.ptp(V2, axis=0), np.ptp(V, axis=0), rtol=0.03, atol=0.3)  # width 2, not 8
    stats = json.loads((tmp_path / "r.json").read_text())
    assert stats["voxel_size"] <= 0.25 and "finer than resolution 32 gives (6.25)" in res.stderr
    d = hausdorff(V, F, V2, F2, n_samples=50_000, seed=0)
    assert stats["hausdorff"] == pytest.approx(d["hausdorff"] * d["bbox_diagonal"], rel=1e-9)
    assert stats["distance"]["input_to_result"] < 0.25 and stats["distance"]["result_to_input"] < 0.75
    assert "Hausdorff distance (input units)" in res.stdout and "thinnest extent / voxel" in res.stdout


@pytest.mark.filterwarnings("error")
def test_repair_refuses_a_result_too_far_from_the_input(tmp_path, needle_file, monkeypatch):
    """Issue 21, 4: with the voxel of before the fix (monkeypatched: 32 along the longest side, 6.25, wider than
    the needle) the result is refused: one line, exit 2, nothing written."""
    import importlib

    monkeypatch.setattr(importlib.import_module("sphparam.repair"), "MIN_ACROSS", 1e-9)
    res = runner.invoke(app, ["repair", str(needle_file), "-o", str(tmp_path / "fixed.ply"), "--resolution", "32",
                              "--force", "--report", str(tmp_path / "r.json")])
    _one_error_line(res, 2, r"^imd: error: \[repair\] the repaired mesh is too far from the input: a point of the "
                            r"(input|result) is \S+ of the input's extent from the (result|input) \(along its "
                            r"principal axes; at most 0\.\d+\), with voxels of 6\.25 for a thinnest extent of 2; a "
                            r"higher resolution may help$")
    assert _files(tmp_path) == []
