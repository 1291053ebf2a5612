"""Package metadata of the five distributions: licence file, classifiers, Python range, extras, install order.

The wheels themselves are built and installed one by one from a fresh venv by .ci/fresh_install.sh (CI), which
also checks that each installed wheel carries its LICENSE.
"""

from pathlib import Path

import pytest

tomllib = pytest.importorskip("tomllib")  # Python 3.11+

ROOT = Path(__file__).resolve().parents[1]
#: the documented install order: each needs only those before it (and the index's packages)
ORDER = ["packages/icosphere", "packages/sphparam", "packages/icoconv", "packages/imdnet", "."]
LOCAL = {"imd-icosphere", "imd-sphparam", "imd-icoconv", "imdnet", "imd-cli"}


def _project(folder: str) -> dict:
    return tomllib.loads((ROOT / folder / "pyproject.toml").read_text())


def _name(requirement: str) -> str:
    import re

    return re.split(r"[<>=!~\[; ]", requirement, maxsplit=1)[0].strip().lower()


@pytest.mark.parametrize("folder", ORDER)
def test_metadata_carries_the_licence_and_classifiers(folder):
    data = _project(folder)
    project = data["project"]
    assert project["license"] == "MIT"
    assert project["license-files"] == ["LICENSE"]
    licence = ROOT / folder / "LICENSE"
    assert licence.is_file() and licence.read_bytes() == (ROOT / "LICENSE").read_bytes(), \
        f"{licence} must be a copy of the root LICENSE"
    assert project["requires-python"] == ">=3.10"
    classifiers = project["classifiers"]
    assert "Programming Language :: Python :: 3 :: Only" in classifiers and len(set(classifiers)) == len(classifiers)
    assert not [c for c in classifiers if c.startswith("License ::")], "PEP 639: `license`, not a classifier"
    assert any(r.startswith("hatchling>=1.27") for r in data["build-system"]["requires"])  # license-files


def test_each_package_needs_only_those_before_it_in_the_install_order():
    seen: set = set()
    for folder in ORDER:
        project = _project(folder)["project"]
        local = {_name(r) for r in project["dependencies"]} & LOCAL
        assert local <= seen, f"{folder} needs {sorted(local - seen)}, installed after it"
        seen.add(project["name"])


def test_extras_hold_the_optional_dependencies():
    imdnet = _project("packages/imdnet")["project"]
    assert "manifold3d" not in {_name(r) for r in imdnet["dependencies"]}
    assert {_name(r) for r in imdnet["optional-dependencies"]["synth"]} == {"manifold3d"}
    assert "dask" not in {_name(r) for r in imdnet["dependencies"]}
    assert [r.split(">")[0] for r in imdnet["optional-dependencies"]["cluster"]] == ["dask[distributed]"]
    cli = _project(".")["project"]
    assert not {"pyvista", "matplotlib"} & {_name(r) for r in cli["dependencies"]}
    assert {_name(r) for r in cli["optional-dependencies"]["render"]} == {"pyvista", "matplotlib"}
    dev = (ROOT / "requirements-dev.txt").read_text().split()
    assert "./packages/imdnet[synth,cluster]" in dev and ".[render]" in dev, "requirements-dev.txt installs every extra"


def test_the_fresh_install_check_installs_in_the_documented_order():
    script = (ROOT / ".ci" / "fresh_install.sh").read_text()
    positions = [script.index(f"pip_install {'.' if f == '.' else './' + f}\n") for f in ORDER]
    assert positions == sorted(positions)
    installs = [line for line in script.splitlines() if line.startswith("pip_install ")]
    assert installs and not [line for line in installs if " -e" in line or "--no-deps" in line]
    assert ".ci/fresh_install.sh" in (ROOT / ".ci" / "run").read_text()


#: import name of each distribution whose names differ
IMPORT_NAME = {"libigl": "igl", "pillow": "PIL", "imd-icosphere": "icosphere", "imd-sphparam": "sphparam",
               "imd-icoconv": "icoconv", "manifold3d": "manifold3d"}
#: where each distribution's code is
SOURCES = {"packages/icosphere": "packages/icosphere/src", "packages/sphparam": "packages/sphparam/src",
           "packages/icoconv": "packages/icoconv/src", "packages/imdnet": "packages/imdnet/src", ".": "src"}


@pytest.mark.parametrize("folder", ORDER)
def test_every_declared_dependency_is_imported(folder):
    """A dependency nothing imports is dropped (issue 19: networkx and pillow were declared by sphparam). Imported
    means an import statement, or the name as a string (``importlib.import_module("icoconv.errors")``, a version
    lookup of ``"imd-icoconv"``)."""
    import re

    project = _project(folder)["project"]
    declared = [_name(r) for r in project["dependencies"]]
    declared += [_name(r) for extra in project.get("optional-dependencies", {}).values() for r in extra]
    code = "\n".join(p.read_text() for p in (ROOT / SOURCES[folder]).rglob("*.py"))

    def used(dist: str) -> bool:
        name = re.escape(IMPORT_NAME.get(dist, dist))
        return bool(re.search(rf"^\s*(import|from)\s+{name}\b", code, re.M)
                    or re.search(rf"[\"']({name}|{re.escape(dist)})[.\"']", code))

    unused = [d for d in declared if not used(d)]
    assert not unused, f"{folder} declares {unused} but nothing in {SOURCES[folder]} imports them"

