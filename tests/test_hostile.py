"""Hostile inputs: every command that reads meshes, on every case of tests/data/bad (made by make_bad.py).

Each case must end with exit code 2 and one stderr line naming the problem (or exit 0 where the input is
legitimately fixed: polygons triangulated, unreferenced vertices kept unchanged, inward orientation flipped,
extreme coordinate scales normalised; `imd repair` also fixes holes, components, handles and non-manifold
cases), never a traceback, never a warning (warnings are errors here), and never an output file after a failure.
"""

import re
import shutil
import sys
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from imd_cli.app import app
from imdnet.checkpoint import save_model
from imdnet.models import IMDNet
from sphparam import validate_mesh
from sphparam.io import load_mesh

sys.path.insert(0, str(Path(__file__).parent / "data"))
from make_bad import BAD, EXPECTED, REPAIR_EXPECTED, huge_mesh, icosphere_mesh, obj, obj_variants  # noqa: E402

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
        return ["noise", str(src), "-o", str(out), "--b", "0.2"]
    if command == "repair":
        return ["repair", str(src), "-o", str(out), "--resolution", "32"]
    return ["dataset", "build", str(src), "-o", str(out), "-r", "2"]


def _check(res, code, pattern, out):
    assert "Traceback" not in (res.output + res.stderr)
    assert res.exit_code == code, (res.exit_code, res.output, res.stderr)
    if code == 2:
        lines = res.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("imd: error:"), res.stderr
        assert re.search(pattern, lines[0].lower()), lines[0]
        assert not out.exists() or (out.is_dir() and not list(out.glob("*.npz")))
    else:
        assert out.exists()
        if pattern:
            assert pattern in res.output.lower() + res.stderr.lower()


def test_the_corpus_is_complete():
    assert len(EXPECTED) >= 20
    assert {p.name for p in BAD.iterdir()} == set(EXPECTED) == set(REPAIR_EXPECTED)


@pytest.mark.filterwarnings("error")
@pytest.mark.parametrize("command", COMMANDS)
@pytest.mark.parametrize("case", sorted(EXPECTED))
def test_hostile_case(tmp_path, tiny_model, command, case):
    code, pattern = (REPAIR_EXPECTED if command == "repair" else EXPECTED)[case]
    src = tmp_path / case
    shutil.copy(BAD / case, src)
    before = src.read_bytes()
    out = tmp_path / ("out_dataset" if command == "dataset build" else "out.ply")
    res = runner.invoke(app, _args(command, src, out, tiny_model))
    _check(res, code, pattern, out)
    assert src.read_bytes() == before  # the input is never touched
    if command == "repair" and code == 0:  # what `imd denoise` checks first: closed, manifold, genus 0
        validate_mesh(*load_mesh(out))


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


@pytest.mark.filterwarnings("error")
@pytest.mark.parametrize("case, suffix", [
    ("bom_crlf.obj", ".obj"), ("tabs_comments_vn_vt.obj", ".obj"), ("relative_index.obj", ".obj"),
    ("unreferenced.obj", ".obj"), ("unreferenced_first.obj", ".obj"), ("unreferenced_first.obj", ".ply"),
    ("scale_1e30.ply", ".ply"), ("scale_1e-30.ply", ".obj"), ("cad_skinny.stl", ".stl"), ("cad_skinny.stl", ".ply"),
])
def test_denoise_keeps_the_users_vertices_and_faces(tmp_path, tiny_model, case, suffix):
    """Issue 21, 2: the output has exactly the input's vertex count, order and faces; unreferenced vertices come
    back bit for bit. STL stores no shared vertices: its triangle soup (3 vertices per face) is kept as such, and
    the copies of one corner move together."""
    src = tmp_path / case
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
