"""parametrize on the shared real meshes (../shared/data/meshes), clean and noisy."""

import json
from pathlib import Path

import numpy as np
import pytest

from sphparam import check_mesh, distortion, parametrize
from sphparam.conformal import conformal_map
from sphparam.testing import add_normal_noise, assert_bijective

MESH_DIR = Path(__file__).resolve().parents[3] / ".." / "shared" / "data" / "meshes"
FAST_MAX = 3000  # meshes up to this many vertices run un-marked; larger ones are marked slow
TEST_MAX = 20000


def _meshes():
    manifest = MESH_DIR / "manifest.json"
    if not manifest.exists():
        return [pytest.param("missing", marks=pytest.mark.skip(reason=f"no shared meshes at {MESH_DIR}"))]
    items = sorted(json.loads(manifest.read_text()), key=lambda m: m["vertices"])
    return [
        pytest.param(m["name"], marks=() if m["vertices"] <= FAST_MAX else pytest.mark.slow)
        for m in items
        if m["vertices"] <= TEST_MAX
    ]


def _load(name):
    import trimesh

    path = MESH_DIR / f"{name}.ply"
    if not path.exists():
        pytest.skip(f"shared mesh {path} not available")
    mesh = trimesh.load(path, process=False)
    return np.asarray(mesh.vertices, dtype=np.float64).copy(), np.asarray(mesh.faces, dtype=np.int64).copy()


MESHES = _meshes()


def test_enough_meshes_run_unmarked():
    fast = [p for p in MESHES if not p.marks]
    if len(MESHES) == 1 and MESHES[0].values == ("missing",):
        pytest.skip(f"no shared meshes at {MESH_DIR}")
    assert len(fast) >= 6


@pytest.mark.parametrize("name", MESHES)
def test_real_mesh_bijective_and_better_than_conformal(name):
    V, F = _load(name)
    check_mesh(V, F)
    S = parametrize(V, F)
    assert_bijective(S, F, len(V))
    iso = distortion(V, F, S)["energy"]
    # acceptance: the isometric map beats the linear conformal map (folded or not) on distortion
    con = distortion(V, F, conformal_map(V, F))["energy"]
    assert iso < con, (iso, con)


@pytest.mark.parametrize("name", MESHES)
def test_real_mesh_noisy_bijective(name):
    V, F = _load(name)
    Vn = add_normal_noise(V, F, scale=0.5, seed=0)
    S = parametrize(Vn, F)
    assert_bijective(S, F, len(V))


@pytest.mark.parametrize("name", [p for p in MESHES if not p.marks][:4])
def test_real_mesh_deterministic(name):
    V, F = _load(name)
    assert np.array_equal(parametrize(V, F, seed=7), parametrize(V, F, seed=7))
