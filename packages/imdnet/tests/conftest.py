"""Small generated shapes and a tiny dataset for the imdnet tests."""

import numpy as np
import pytest

import icosphere


def blob(seed: int, level: int = 3):
    """A smooth star-shaped blob on icosphere(level) connectivity (closed genus 0)."""
    V, F = icosphere.icosphere(level)
    rng = np.random.default_rng(seed)
    a = rng.normal(size=(3, 3)) * 0.15
    radius = 1.0 + np.einsum("ni,ij,nj->n", V, a, V) + 0.1 * np.sin(3 * V[:, 0] + seed)
    return V * radius[:, None] * [1.3, 1.0, 0.8], F


@pytest.fixture(scope="session")
def tiny_dataset(tmp_path_factory):
    """Four blobs built into a dataset folder at r=2 (session-wide: parametrization is the slow part)."""
    from imdnet.data import build_dataset
    from sphparam.io import save_mesh

    root = tmp_path_factory.mktemp("tiny")
    src = root / "src"
    src.mkdir()
    for k in range(4):
        save_mesh(src / f"blob{k}.ply", *blob(k, level=2))
    out = root / "data"
    rows = build_dataset([src], out, r=2)
    assert all(r["status"] == "built" for r in rows)
    return out
