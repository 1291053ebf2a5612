"""experiments.check_tables: a fresh `imd bench` table against the doc's, cell by cell (run as documented)."""

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
HEADER = "| method | E_θ b=0.1 | E_D b=0.1 | seconds |\n|---|---|---|---|\n"


def _check(tmp_path, fresh_rows, doc_rows):
    (tmp_path / "bench").mkdir()
    (tmp_path / "bench" / "results.md").write_text("Mean over 6 meshes.\n\n" + HEADER + fresh_rows)
    doc = tmp_path / "results.md"
    doc.write_text("# Results\n\n| other | table |\n|---|---|\n| a | b |\n\n" + HEADER + doc_rows + "\nAfter.\n")
    return subprocess.run([sys.executable, "-m", "experiments.check_tables", str(tmp_path / "bench"), "--doc",
                           str(doc)], cwd=ROOT, capture_output=True, text=True)


def test_rows_within_the_tolerance_agree_and_seconds_are_ignored(tmp_path):
    done = _check(tmp_path, "| imdnet | 7.974 | 1.18e-03 | 5.99 |\n",
                  "| noisy | 13.14 | 1.08e-03 | 0.00 |\n| imdnet | 7.97 | 1.18e-03 | 6.95 |\n")
    assert done.returncode == 0, done.stderr
    assert "1 rows compared (imdnet): all agree" in done.stdout


def test_a_degree_past_the_tolerance_or_another_printed_e_d_differs(tmp_path):
    done = _check(tmp_path, "| imdnet | 7.99 | 1.19e-03 | 5.99 |\n", "| imdnet | 7.97 | 1.18e-03 | 6.95 |\n")
    assert done.returncode == 1
    assert "imdnet / E_θ b=0.1: fresh 7.99, doc 7.97" in done.stdout and "imdnet / E_D b=0.1" in done.stdout


def test_no_shared_row_is_not_a_pass(tmp_path):
    done = _check(tmp_path, "| bnf | 14.16 | 3.12e-03 | 0.55 |\n", "| imdnet | 7.97 | 1.18e-03 | 6.95 |\n")
    assert done.returncode == 2 and "no table" in done.stderr
