"""The `imd` command line: help, info, and error handling."""

import re

from typer.testing import CliRunner

from imd_cli.app import app

runner = CliRunner()


def test_help_lists_commands():
    res = runner.invoke(app, ["--help"])
    assert res.exit_code == 0
    assert "info" in res.output


def test_info_prints_versions_and_gpu():
    res = runner.invoke(app, ["info"])
    assert res.exit_code == 0, res.output
    for name in ("imd-icosphere", "imd-icoconv", "imd-sphparam", "imdnet", "torch", "GPU", "threads"):
        assert name in res.output
    assert re.search(r"torch\s+│?\s*2\.\d+", res.output)


def test_unknown_command_fails():
    res = runner.invoke(app, ["frobnicate"])
    assert res.exit_code != 0
