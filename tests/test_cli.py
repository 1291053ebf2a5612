"""The `imd` command line: help, info, and error handling."""

import re

import pytest
from typer.testing import CliRunner

from imd_cli.app import app

runner = CliRunner()


def test_help_lists_commands():
    res = runner.invoke(app, ["--help"])
    assert res.exit_code == 0
    for command in ("info", "denoise", "remesh", "repair", "noise", "dataset", "train", "eval", "bench"):
        assert command in res.output


@pytest.mark.parametrize("command, extra", [
    ("remesh", ["-r", "2", "--report"]),
    ("repair", ["--report"]),
    ("denoise", ["--report"]),
])
def test_two_outputs_naming_one_file_are_refused(tmp_path, command, extra):
    import icosphere
    from sphparam.io import save_mesh

    src = tmp_path / "in.ply"
    save_mesh(src, *icosphere.icosphere(2))
    out = tmp_path / "o.ply"
    res = runner.invoke(app, [command, str(src), "-o", str(out), *extra, str(out)])
    assert res.exit_code == 2 and "name the same file" in res.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["in.ply"]


def test_info_prints_versions_and_gpu():
    res = runner.invoke(app, ["info"])
    assert res.exit_code == 0, res.output
    for name in ("imd-icosphere", "imd-icoconv", "imd-sphparam", "imdnet", "torch", "GPU", "threads"):
        assert name in res.output
    assert re.search(r"torch\s+│?\s*2\.\d+", res.output)


def test_unknown_command_fails():
    res = runner.invoke(app, ["frobnicate"])
    assert res.exit_code != 0


# ---- issue 20, CLI: choices in --help and refused at parse time, long names, --version ----

#: (command, option, the CLI's own copy of the choices, where the library keeps them)
CHOICES = [
    (["denoise"], "--transfer", "imd_cli.denoise:TRANSFERS", "imdnet.pipeline:TRANSFERS"),
    (["remesh"], "--method", "imd_cli.remesh:METHODS", "sphparam:METHODS"),
    (["remesh"], "--rule", "imd_cli.remesh:RULES", "sphparam.remesh:RULES"),
    (["train"], "--arch", "imd_cli.train:ARCHS", "imdnet.models:ARCHS"),
    (["train"], "--loss-weighting", "imd_cli.train:LOSS_WEIGHTINGS", "imdnet.training:LOSS_WEIGHTINGS"),
    (["train"], "--param-source", "imd_cli.train:PARAM_SOURCES", "imdnet.data.samples:PARAM_SOURCES"),
    (["bench"], "--ablation", "imd_cli.bench:ABLATIONS", None),
]


def _help(command) -> str:
    return runner.invoke(app, [*command, "--help"], env={"COLUMNS": "250"}).output


def _attr(spec):
    import importlib

    module, name = spec.split(":")
    return getattr(importlib.import_module(module), name)


@pytest.mark.parametrize("command, option, ours, library", CHOICES)
def test_choices_match_the_library_and_are_listed_in_help(command, option, ours, library):
    values = _attr(ours)
    if library is not None:
        assert tuple(values) == tuple(_attr(library))
    text = _help(command)
    assert "<" + "|".join(values) + ">" in text, text


@pytest.mark.parametrize("args", [
    ["denoise", "{src}", "-o", "{out}", "--connectivity", "dual"],
    ["remesh", "{src}", "-o", "{out}", "--rule", "x"],
    ["noise", "{src}", "-o", "{out}", "--kind", "pink"],
    ["train", "{tmp}", "-o", "{tmp}/run", "--arch", "transformer"],
    ["eval", "{src}", "{tmp}", "--split", "test"],
    ["bench", "{src}", "-o", "{tmp}/bench", "--split", "test"],
])
def test_a_bad_choice_is_one_line_before_any_work(tmp_path, args):
    """The value is refused while the command line is parsed: the input is never read (it does not exist here),
    nothing is made, one line names the option and its choices."""
    filled = [a.format(src=tmp_path / "missing.ply", out=tmp_path / "o.ply", tmp=tmp_path) for a in args]
    res = runner.invoke(app, filled)
    assert res.exit_code == 2, (res.output, res.stderr)
    lines = res.stderr.strip().splitlines()
    option = args[-2]
    assert len(lines) == 1 and lines[0].startswith(f"imd: error: {option} must be ") and repr(args[-1]) in lines[0]
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("command", [["denoise"], ["remesh"], ["train"], ["bench"], ["dataset", "build"]])
def test_level_has_a_long_name(command):
    text = _help(command)
    assert re.search(r"--level\s+-r", text), text


def test_every_output_option_has_o():
    """`-o` names the output of every command that writes one (`imd dataset synth N -o OUT`, `imd bench -o DIR`)."""
    for command in (["denoise"], ["remesh"], ["repair"], ["noise"], ["dataset", "build"], ["dataset", "synth"],
                    ["dataset", "cad"], ["train"], ["bench"]):
        text = _help(command)
        assert re.search(r"--(output|out)\s+-o", text), (command, text)


def test_noise_b_and_its_former_name(tmp_path):
    import icosphere
    from sphparam.io import save_mesh

    src = tmp_path / "in.ply"
    save_mesh(src, *icosphere.icosphere(2))
    outs = []
    for k, flag in enumerate(("--noise", "-b", "--b")):
        outs.append(tmp_path / f"o{k}.ply")
        res = runner.invoke(app, ["noise", str(src), "-o", str(outs[-1]), flag, "0.3"])
        assert res.exit_code == 0 and "b=0.3" in res.stdout, (res.output, res.stderr)
    assert outs[0].read_bytes() == outs[1].read_bytes() == outs[2].read_bytes()
    text = _help(["noise"])
    assert re.search(r"--noise\s+-b", text) and "--b " not in text  # the former name is hidden
    res = runner.invoke(app, ["noise", str(src), "-o", str(tmp_path / "x.ply"), "--noise", "0.2", "--b", "0.3"])
    assert res.exit_code == 2 and "give one" in res.stderr and not (tmp_path / "x.ply").exists()


def test_version():
    from importlib.metadata import version

    res = runner.invoke(app, ["--version"])
    assert res.exit_code == 0 and res.stdout.startswith(f"imd {version('imd-cli')} (")
    assert f"imdnet {version('imdnet')}" in res.stdout
