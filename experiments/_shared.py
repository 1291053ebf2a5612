"""What the experiment scripts share: where the shared meshes are, the pipeline's spherical map of a noisy copy
(cached on disk) and the angle between normals."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from imdnet.data import PARAMETRIZATION
from sphparam import parametrize
from sphparam.mesh import bbox_normalization

#: The project's shared meshes (``../shared/data/meshes`` beside the checkout, with its manifest.json).
SHARED = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "meshes"


def noisy_map(name: str, noisy: np.ndarray, F: np.ndarray, b: float, seed: int, cache: Path | None,
              method: str = PARAMETRIZATION) -> np.ndarray:
    """The map `imdnet.pipeline.denoise_mesh` computes for ``noisy`` with a model trained on ``method`` maps
    (bbox-normalised, seed 0; ``imdnet.checkpoint.model_parametrization(model)`` gives a model's).

    Cached as ``cache/{name}_b{b}_seed{seed}_{method}.npy`` when ``cache`` is given (the noisy copy is
    determined by the mesh, b and the noise seed).
    """
    path = cache / f"{name}_b{b:g}_seed{seed}_{method}.npy" if cache else None
    if path is not None and path.exists():
        S = np.load(path)
        if S.shape == noisy.shape:
            return S
    centre, scale = bbox_normalization(noisy)
    S = parametrize((noisy - centre) / scale, F, method=method, seed=0)
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(".tmp.npy")
        np.save(tmp, S)
        tmp.replace(path)
    return S


def angles(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Per-row angle in degrees between unit (or zero) vectors; a zero row counts 90°, as in
    `imdnet.metrics.angular_error`."""
    return np.degrees(np.arccos(np.clip((a * b).sum(axis=1), -1.0, 1.0)))


def surface_angle(X: np.ndarray, faces: np.ndarray, normals: np.ndarray) -> float:
    """Mean angle (degrees) between the face normals of ``(X, faces)`` and unit ``normals`` (F, 3); a zero-area
    face or a zero target normal counts 90°."""
    from sphparam.mesh import per_face_normals

    return float(angles(per_face_normals(X, faces), normals).mean())
