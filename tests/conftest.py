"""Shared fixtures of the root tests: the real meshes in ../shared (skipped when absent)."""

import json
from pathlib import Path

import pytest

SHARED_MESHES = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "meshes"


def shared_meshes(max_vertices: int | None = None) -> list[Path]:
    """Paths of the shared meshes (smallest first), optionally only those up to ``max_vertices``."""
    manifest = SHARED_MESHES / "manifest.json"
    if not manifest.exists():
        return []
    entries = sorted(json.loads(manifest.read_text()), key=lambda e: e["vertices"])
    return [SHARED_MESHES / e["file"] for e in entries if max_vertices is None or e["vertices"] <= max_vertices]


@pytest.fixture
def smallest_shared_mesh() -> Path:
    meshes = shared_meshes()
    if not meshes:
        pytest.skip(f"the shared meshes are absent ({SHARED_MESHES})")
    return meshes[0]
