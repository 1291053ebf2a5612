"""Shared by the denoising benchmarks: the pipeline's spherical map of a noisy copy, optionally cached on disk."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from imdnet.data import PARAMETRIZATION
from sphparam import parametrize


def noisy_map(name: str, noisy: np.ndarray, F: np.ndarray, b: float, seed: int, cache: Path | None) -> np.ndarray:
    """The map `imdnet.denoise.run` computes for ``noisy`` (bbox-normalised, ``PARAMETRIZATION``, seed 0).

    Cached as ``cache/{name}_b{b}_seed{seed}_{PARAMETRIZATION}.npy`` when ``cache`` is given (the noisy copy is
    determined by the mesh, b and the noise seed).
    """
    path = cache / f"{name}_b{b:g}_seed{seed}_{PARAMETRIZATION}.npy" if cache else None
    if path is not None and path.exists():
        S = np.load(path)
        if S.shape == noisy.shape:
            return S
    lo, hi = noisy.min(axis=0), noisy.max(axis=0)
    S = parametrize((noisy - (lo + hi) / 2) / np.linalg.norm(hi - lo), F, method=PARAMETRIZATION, seed=0)
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(".tmp.npy")
        np.save(tmp, S)
        tmp.replace(path)
    return S
