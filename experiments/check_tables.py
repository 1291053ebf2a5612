"""Do the tables in the docs still come out of their commands? Compare a fresh `imd bench` with a doc's table.

`imd bench ... --out DIR` writes `DIR/results.md`, a table with one row per method. This script finds, in a doc
(default `docs/results.md`), the table with the same header and compares every row that both have, cell by cell:
degrees within --tol (default 0.01), every other number as printed (E_D in three significant digits). The
`seconds` column is wall time and is not compared. Exit 0 when every shared row agrees, 1 otherwise (the
differing cells are listed), 2 when no table or no shared row matches.

Usage (from the repository root):
    imd bench ../shared/data/meshes --split val --noise 0.1,0.2,0.5 --methods imdnet --seed 0 --out BENCH
    python -m experiments.check_tables BENCH [--doc docs/results.md] [--tol 0.01]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

SKIP = {"seconds"}


def tables(text: str) -> list[tuple[list[str], dict[str, list[str]]]]:
    """Every markdown table of ``text``: its header cells and its rows by their first cell."""
    found, lines = [], text.splitlines()
    for i, line in enumerate(lines[:-1]):
        if line.startswith("|") and lines[i + 1].startswith("|---"):
            header = cells(line)
            rows = {}
            for row in lines[i + 2:]:
                if not row.startswith("|"):
                    break
                values = cells(row)
                rows[values[0]] = values
            found.append((header, rows))
    return found


def cells(line: str) -> list[str]:
    """The cells of one markdown table row, stripped."""
    return [c.strip() for c in line.strip().strip("|").split("|")]


def differences(header: list[str], fresh: list[str], doc: list[str], tol: float) -> list[str]:
    """The cells of one row that differ: degrees (``E_θ``) by more than ``tol``, the others as printed."""
    out = []
    for name, a, b in zip(header[1:], fresh[1:], doc[1:], strict=True):
        if name in SKIP or a == b:
            continue
        if name.startswith("E_θ"):
            try:
                if abs(float(a) - float(b)) <= tol:
                    continue
            except ValueError:
                pass
        out.append(f"{fresh[0]} / {name}: fresh {a}, doc {b}")
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("bench", type=Path, help="the --out folder of an `imd bench` run")
    ap.add_argument("--doc", type=Path, default=Path("docs/results.md"))
    ap.add_argument("--tol", type=float, default=0.01, help="largest difference of an E_θ cell, degrees")
    args = ap.parse_args(argv)
    fresh = tables((args.bench / "results.md").read_text())
    if not fresh:
        print(f"{args.bench / 'results.md'}: no table", file=sys.stderr)
        return 2
    header, rows = fresh[0]
    doc = [t for t in tables(args.doc.read_text()) if t[0] == header]
    shared = [m for m in rows if doc and m in doc[0][1]]
    if not shared:
        print(f"{args.doc}: no table with the bench's header and a shared row", file=sys.stderr)
        return 2
    bad = [d for m in shared for d in differences(header, rows[m], doc[0][1][m], args.tol)]
    for line in bad:
        print(line)
    print(f"{len(shared)} rows compared ({', '.join(shared)}): "
          f"{'all agree' if not bad else f'{len(bad)} cells differ'} (E_θ within {args.tol}°, seconds not compared)")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
