"""The training data of a run, packed small enough to travel to a remote GPU machine without network, and the check
of what the machine rebuilt from it (`experiments/device_train.sh` runs the rebuild and the check there;
experiments/README.md says how).

`pack` writes a bundle folder (one that git ignores, uploaded with the working tree; at most --max-mib):
  meshes.tar.xz    the source mesh file of every shape of the dataset; each is checked first: loading, validating
                   and normalising it as `imdnet.data.build_shape` does gives the stored V and F bit for bit. The
                   machine rebuilds every shape file from them with `imd dataset build` (the spherical map S, the
                   remesh operator W and the clean remeshing: everything not cheap to carry).
  expected.json    per shape: the SHA-256 of every stored array and the stored metadata.
  s_sample.npz     every 64th row of each stored S: how far a rebuilt S lies from the stored one when it differs.
  site.tar.xz      the Python packages the machine lacks, at the versions installed here: libigl's core module
                   (`igl/__init__.py` and `pyigl_core`, what `import igl` loads) and trimesh (the PLY reader).
  init.safetensors the model the run starts from (`--init`); init_paper.safetensors (`--paper-init`) for the
                   variant with `imdnet.models.PAPER_WIDTHS`.
  val_shapes.txt   the validation shapes of the bundled ones, comma-separated as `imd train --val-shapes` takes them.
  bundle.json      what the bundle was made from.
A bundle larger than --max-mib is refused (and not written).

`check` compares a rebuilt dataset folder with a bundle's expected.json and writes a JSON report: per shape, which
arrays are identical, and the largest difference of S on the sampled rows where S is not. It fails (exit 1) when a
shape is missing or its V or F differ (the sources were not the dataset's); a different S (another machine's
floating point in the parametrization) is reported, not refused.

Usage (from the repository root):
  python -m experiments.device_data pack --dataset DATA/ds6 --sources DIR [DIR ...] --init MODEL
         --val-shapes FILE [--paper-init MODEL] [--shapes a,b,c] [--out .device_data] [--wheels DIR]
         [--python-version 3.12] [--max-mib 60]
  python -m experiments.device_data check --dataset DIR --bundle DIR --report FILE
"""

from __future__ import annotations

import argparse
import hashlib
import io
import json
import shutil
import subprocess
import sys
import tarfile
import tempfile
import zipfile
from importlib.metadata import version
from pathlib import Path

import numpy as np

#: Every this many rows of each stored S travel exactly (s_sample.npz).
S_STRIDE = 64
#: The packages the GPU machine lacks, with the wheel members that are kept (``igl``'s other modules: embree,
#: CGAL, triangle ... and a static library make up most of its wheel, and nothing here imports them).
SITE_PACKAGES = {"libigl": ("igl/__init__.py", "igl/pyigl_core.", "libigl-"),
                 "trimesh": ("trimesh/", "trimesh-")}
BUNDLE_FORMAT = "imd-device-bundle-1"


def array_digest(a: np.ndarray) -> str:
    """SHA-256 of an array's dtype, shape and bytes (C order)."""
    a = np.ascontiguousarray(a)
    h = hashlib.sha256(f"{a.dtype.str}{a.shape}".encode())
    h.update(a.tobytes())
    return h.hexdigest()


def _resolve_model(path: Path) -> Path:
    """A model file; for a checkpoint folder its ``model.safetensors``, for a run folder its newest epoch snapshot
    (which, unlike ``last/model.safetensors``, records the steps and validation shapes)."""
    if path.is_file():
        return path
    snapshots = sorted((path / "epochs").glob("epoch_*.safetensors"))
    if snapshots:
        return snapshots[-1]
    if (path / "model.safetensors").is_file():
        return path / "model.safetensors"
    raise SystemExit(f"{path}: not a model file, a checkpoint folder or a run folder with epoch snapshots")


def _model_entry(path: Path, out: Path, name: str, widths: tuple | None = None) -> dict:
    from imdnet.checkpoint import load_model

    path = _resolve_model(path)
    model, info = load_model(path)
    if widths is not None and tuple(model.widths) != tuple(widths):
        raise SystemExit(f"{path}: widths {tuple(model.widths)}, expected {tuple(widths)}")
    shutil.copyfile(path, out / name)
    return {"file": name, "from": path.name, "widths": list(model.widths), "r": model.r, "arch": model.arch,
            "epoch": info.get("epoch"), "steps": info.get("steps")}


def _sources(folders) -> dict:
    """Mesh file name -> path over the source folders (non-recursive); a name in two folders is refused."""
    from sphparam.io import MESH_SUFFIXES

    found: dict = {}
    for folder in map(Path, folders):
        if not folder.is_dir():
            raise SystemExit(f"--sources {folder}: no such folder")
        for p in sorted(folder.iterdir()):
            if p.is_file() and p.suffix.lower() in MESH_SUFFIXES:
                if p.name in found:
                    raise SystemExit(f"{p.name} is in both {found[p.name].parent} and {folder}: keep one")
                found[p.name] = p
    return found


def _check_source(name: str, source: Path, shape: dict) -> None:
    """Refuse a source whose loaded, validated and normalised mesh is not the stored V, F (as build_shape makes
    them)."""
    import sphparam
    from sphparam.io import load_mesh
    from sphparam.mesh import bbox_normalization

    V, F = load_mesh(source)
    V, F, _ = sphparam.validate_mesh(V, F, orient=True)
    centre, scale = bbox_normalization(V)
    V = (V - centre) / scale
    if not (np.array_equal(F, shape["F"]) and V.shape == shape["V"].shape and
            np.array_equal(V.view(np.int64), shape["V"].view(np.int64))):
        raise SystemExit(f"{name}: its source {source} does not give the stored V and F (rebuilt or edited since "
                         "the dataset was made?)")


def _tar_xz(path: Path, members) -> None:
    """A reproducible .tar.xz of ``(arcname, bytes)`` pairs (no dates, owners or modes from this machine)."""
    with tarfile.open(path, "w:xz", preset=9) as tar:
        for arcname, data in members:
            info = tarfile.TarInfo(arcname)
            info.size, info.mode, info.mtime = len(data), 0o644, 0
            tar.addfile(info, io.BytesIO(data))


def _wheels(folder: Path | None, python_version: str, tmp: Path) -> dict:
    """Package -> wheel file of the version installed here, from ``folder`` or downloaded with pip."""
    out = {}
    for dist in SITE_PACKAGES:
        v = version(dist)
        pattern = f"{dist}-{v}-*.whl"
        have = sorted(folder.glob(pattern)) if folder else []
        if not have:
            cmd = [sys.executable, "-m", "pip", "download", "-q", "--no-deps", "--only-binary=:all:",
                   "--python-version", python_version, "--implementation", "cp", "-d", str(tmp)]
            for plat in ("manylinux_2_28_x86_64", "manylinux_2_27_x86_64", "manylinux_2_17_x86_64",
                         "manylinux2014_x86_64"):
                cmd += ["--platform", plat]
            subprocess.run([*cmd, f"{dist}=={v}"], check=True)
            have = sorted(tmp.glob(pattern))
        if not have:
            raise SystemExit(f"no wheel {pattern} for Python {python_version} found")
        out[dist] = have[-1]
    return out


def _site_members(wheels: dict):
    for dist, wheel in wheels.items():
        keep = SITE_PACKAGES[dist]
        with zipfile.ZipFile(wheel) as z:
            for name in sorted(z.namelist()):
                if name.startswith(keep) and not name.endswith(("/", "/RECORD")):  # files only; no stale RECORD
                    yield name, z.read(name)


def pack(args) -> None:
    from imdnet.data import load_shape, read_manifest
    from imdnet.models import PAPER_WIDTHS

    dataset, out = Path(args.dataset), Path(args.out)
    manifest = read_manifest(dataset)
    names = list(manifest["shapes"])
    if args.shapes:
        wanted = [n for n in args.shapes.split(",") if n]
        unknown = sorted(set(wanted) - set(names))
        if unknown:
            raise SystemExit(f"--shapes: not in {dataset}: {', '.join(unknown)}")
        names = wanted
    val_text = Path(args.val_shapes).read_text().replace("\n", ",")
    val = [n for n in (x.strip() for x in val_text.split(",")) if n in set(names)]
    if not val or len(val) == len(names):
        raise SystemExit(f"the bundle needs validation and training shapes: {len(val)} of its {len(names)} shapes "
                         f"are in {args.val_shapes}")
    _refuse_tracked(out)
    sources = _sources(args.sources)
    tmp_out = out.with_name(out.name + ".tmp")
    shutil.rmtree(tmp_out, ignore_errors=True)
    tmp_out.mkdir(parents=True)
    expected, sample, files = {}, {}, {}
    for k, name in enumerate(names):
        shape = load_shape(dataset / f"{name}.npz")
        source = sources.get(shape["meta"]["source"])
        if source is None:
            raise SystemExit(f"{name}: its source {shape['meta']['source']} is in none of --sources")
        _check_source(name, source, shape)
        expected[name] = {"meta": shape["meta"],
                          "arrays": {key: array_digest(a) for key, a in sorted(shape.items()) if key != "meta"}}
        sample[name] = shape["S"][::S_STRIDE]
        files[name] = source
        print(f"[{k + 1}/{len(names)}] {name}: {len(shape['V'])} vertices", flush=True)
    print("compressing the meshes ...", flush=True)
    _tar_xz(tmp_out / "meshes.tar.xz", ((p.name, p.read_bytes()) for p in files.values()))
    (tmp_out / "expected.json").write_text(json.dumps({"stride": S_STRIDE, "shapes": expected}, indent=1,
                                                      sort_keys=True) + "\n")
    np.savez_compressed(tmp_out / "s_sample.npz", **sample)
    with tempfile.TemporaryDirectory() as tmp:
        wheels = _wheels(Path(args.wheels) if args.wheels else None, args.python_version, Path(tmp))
        _tar_xz(tmp_out / "site.tar.xz", _site_members(wheels))
    init = _model_entry(Path(args.init), tmp_out, "init.safetensors")
    paper = _model_entry(Path(args.paper_init), tmp_out, "init_paper.safetensors", PAPER_WIDTHS) \
        if args.paper_init else None
    (tmp_out / "val_shapes.txt").write_text(",".join(val) + "\n")
    bundle = {"format": BUNDLE_FORMAT, "dataset": {"name": dataset.name, "r": manifest.get("r"),
                                                   "seed": manifest.get("seed")},
              "shapes": names, "val_shapes": val, "sources": {n: p.name for n, p in files.items()},
              "init": init, "init_paper": paper, "python": args.python_version,
              "packages": {dist: w.name for dist, w in wheels.items()}}
    (tmp_out / "bundle.json").write_text(json.dumps(bundle, indent=1) + "\n")
    sizes = {p.name: p.stat().st_size for p in sorted(tmp_out.iterdir())}
    for name, size in sizes.items():
        print(f"  {name:24s} {size / 2**20:8.2f} MiB")
    total = sum(sizes.values()) / 2**20
    print(f"  {'total':24s} {total:8.2f} MiB ({len(names)} shapes, {len(val)} for validation)")
    if total > args.max_mib:
        shutil.rmtree(tmp_out)
        raise SystemExit(f"the bundle would be {total:.1f} MiB, over --max-mib {args.max_mib:g}: not written")
    shutil.rmtree(out, ignore_errors=True)
    tmp_out.rename(out)
    print(f"bundle: {out}")


def _refuse_tracked(out: Path) -> None:
    """Refuse a bundle folder inside a git checkout that git would not ignore (it would be committed)."""
    try:
        top = subprocess.run(["git", "rev-parse", "--show-toplevel"], cwd=out.resolve().parent, capture_output=True,
                             text=True)
    except (FileNotFoundError, OSError):
        return
    if top.returncode != 0:
        return
    root = Path(top.stdout.strip())
    probe = subprocess.run(["git", "check-ignore", "-q", str(out.resolve() / "bundle.json")], cwd=root)
    if probe.returncode != 0:
        rel = out.resolve().relative_to(root.resolve()).as_posix()
        raise SystemExit(f"--out {out}: git does not ignore it; add a line '/{rel}/' to .git/info/exclude")


def check(args) -> int:
    from imdnet.data import load_shape

    bundle, dataset = Path(args.bundle), Path(args.dataset)
    expected = json.loads((bundle / "expected.json").read_text())
    sample = np.load(bundle / "s_sample.npz")
    stride = int(expected["stride"])
    rows, problems = {}, []
    for name, want in sorted(expected["shapes"].items()):
        path = dataset / f"{name}.npz"
        if not path.is_file():
            problems.append(f"{name}: missing")
            continue
        shape = load_shape(path)
        same = {key: key in shape and array_digest(shape[key]) == digest for key, digest in want["arrays"].items()}
        row = {"identical": sorted(k for k, v in same.items() if v),
               "different": sorted(k for k, v in same.items() if not v),
               "meta_identical": shape["meta"] == want["meta"]}
        if not (same.get("V") and same.get("F")):
            problems.append(f"{name}: V or F differ from the bundle's dataset")
        if not same.get("S"):
            row["S_max_abs_diff_sampled"] = float(np.abs(shape["S"][::stride] - sample[name]).max())
        rows[name] = row
    n = len(expected["shapes"])
    summary = {"shapes": n, "missing": sum(p.endswith("missing") for p in problems),
               "V_F_identical": sum({"V", "F"} <= set(r["identical"]) for r in rows.values()),
               "S_identical": sum("S" in r["identical"] for r in rows.values()),
               "all_arrays_identical": sum(not r["different"] for r in rows.values()),
               "S_max_abs_diff_sampled": max((r.get("S_max_abs_diff_sampled", 0.0) for r in rows.values()),
                                             default=0.0),
               "problems": problems}
    Path(args.report).write_text(json.dumps({"summary": summary, "shapes": rows}, indent=1) + "\n")
    print(f"rebuilt dataset vs bundle: {n} shapes, {summary['missing']} missing, V/F identical "
          f"{summary['V_F_identical']}, S identical {summary['S_identical']}, all arrays identical "
          f"{summary['all_arrays_identical']}, largest |ΔS| on sampled rows {summary['S_max_abs_diff_sampled']:.3g}")
    for p in problems:
        print(f"  {p}")
    return 1 if problems else 0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="command", required=True)
    p = sub.add_parser("pack", help="write the bundle")
    p.add_argument("--dataset", required=True, help="dataset folder (`imd dataset build`)")
    p.add_argument("--sources", nargs="+", required=True, help="folders holding the dataset's source meshes")
    p.add_argument("--init", required=True, help="model file, checkpoint folder or run folder to start from")
    p.add_argument("--paper-init", default="", help="model file with the paper's widths (the WIDTHS=paper variant)")
    p.add_argument("--val-shapes", required=True, help="file of validation shape names (comma or newline separated)")
    p.add_argument("--shapes", default="", help="comma-separated subset of the dataset's shapes (default: all)")
    p.add_argument("--out", default=".device_data", help="bundle folder (replaced)")
    p.add_argument("--wheels", default="", help="folder holding the libigl and trimesh wheels (default: pip download)")
    p.add_argument("--python-version", default="3.12", help="Python of the GPU machine (its wheels)")
    p.add_argument("--max-mib", type=float, default=60.0, help="refuse a larger bundle")
    c = sub.add_parser("check", help="compare a rebuilt dataset with a bundle")
    c.add_argument("--dataset", required=True)
    c.add_argument("--bundle", required=True)
    c.add_argument("--report", required=True, help="JSON report to write")
    args = ap.parse_args()
    if args.command == "pack":
        pack(args)
        return 0
    return check(args)


if __name__ == "__main__":
    sys.exit(main())
