"""The paper's §V studies on any set of meshes: remeshing level, parametrization, architecture, depth.

Each study returns a list of row dicts (one per mesh × variant, or per model); ``imd bench --ablation NAME``
prints and writes them. The training-based studies (architecture, depth) train every variant for the same
small budget of optimiser steps on a dataset built from the meshes (documented in each row), so they rank the
variants under equal compute; they are not converged models.
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np
import torch

from imdnet.errors import ImdnetError, StaleRunError

__all__ = ["subdivision_study", "parametrization_study", "activation_bytes", "widths_for_parameters",
           "training_study", "StaleRunError"]


def subdivision_study(meshes, levels=(5, 6, 7), n_samples: int = 50_000, seed: int = 0) -> list[dict]:
    """Hausdorff distance and size of the remeshing at each level (the paper's Fig. 9), isometric map.

    Parameters
    ----------
    meshes : iterable of (name, V, F)
        Closed genus-0 meshes (validated by the caller).
    levels : sequence of int
    n_samples : int
        Surface samples per direction of the Hausdorff distance.

    Returns
    -------
    rows : list of dict
        ``mesh, vertices, r, hausdorff`` (relative to the bbox diagonal), ``mean`` (mean distance),
        ``ico_vertices, ico_faces, cells_zero, cells_one, cells_multi, max_per_cell, seconds`` (remesh).

    Examples
    --------
    >>> import icosphere
    >>> V, F = icosphere.icosphere(3)
    >>> rows = subdivision_study([("ball", V * [1, 1, 0.7], F)], levels=(2, 3), n_samples=2000)
    >>> rows[1]["hausdorff"] < rows[0]["hausdorff"]
    True
    """
    import sphparam
    from sphparam.hausdorff import hausdorff
    from sphparam.remesh import Remesher

    remeshers = {int(r): Remesher(int(r)) for r in levels}
    rows = []
    for name, V, F in meshes:
        S = sphparam.parametrize(V, F, seed=seed)
        for r, rm_r in remeshers.items():
            t = time.perf_counter()
            rm = rm_r(V, F, S)
            dt = time.perf_counter() - t
            h = hausdorff(V, F, rm.vertices, rm.faces, n_samples=n_samples, seed=seed)
            s = rm.summary()
            rows.append({"mesh": name, "vertices": len(V), "r": r, "hausdorff": h["hausdorff"], "mean": h["mean"],
                         "ico_vertices": len(rm.vertices), "ico_faces": len(rm.faces),
                         "cells_zero": s["cells_zero"], "cells_one": s["cells_one"], "cells_multi": s["cells_multi"],
                         "max_per_cell": s["max_per_cell"], "seconds": dt})
    return rows


def parametrization_study(meshes, r: int = 6, rotations: int = 2, n_samples: int = 50_000,
                          seed: int = 0) -> list[dict]:
    """Hausdorff distance of the level-``r`` remeshing for each parametrization method (the paper's Fig. 11).

    A method whose map folds (the raw conformal map often does) is remeshed with its folded map, as in the
    paper's comparison, and its row says so. The Hausdorff distance is a maximum, so it is averaged over
    ``rotations`` random rotations of the sphere.

    Returns
    -------
    rows : list of dict
        ``mesh, vertices, method, status`` ("bijective" or "folded: N flips"), ``seconds`` (parametrize),
        ``hausdorff`` (mean over rotations, relative to the bbox diagonal).
    """
    import sphparam
    from imdnet.data import random_rotation
    from sphparam.hausdorff import hausdorff
    from sphparam.remesh import Remesher

    rm_r = Remesher(int(r))
    rng = np.random.default_rng(seed)
    rows = []
    for name, V, F in meshes:
        Qs = [random_rotation(rng) for _ in range(rotations)]  # the same rotations for every method
        for method in sphparam.METHODS:
            t = time.perf_counter()
            S = None
            try:
                S = sphparam.parametrize(V, F, method=method, seed=seed)
                status = "bijective"
            except sphparam.ParametrizationError as e:
                S = getattr(e, "S", None)
                status = f"folded: {e.flips if e.flips is not None else '?'} flips"
            dt = time.perf_counter() - t
            hs = []
            if S is not None:
                for Q in Qs:
                    rm = rm_r(V, F, S @ Q.T)
                    hs.append(hausdorff(V, F, rm.vertices, rm.faces, n_samples=n_samples, seed=seed)["hausdorff"])
            rows.append({"mesh": name, "vertices": len(V), "method": method, "status": status, "seconds": dt,
                         "hausdorff": float(np.mean(hs)) if hs else float("nan")})
    return rows


def activation_bytes(model: torch.nn.Module, batch: int = 1) -> int:
    """Bytes of the tensors one training forward pass saves for the backward pass (activation memory).

    Counted with ``torch.autograd.graph.saved_tensors_hooks`` on a random input of the model's level; tensors
    saved twice (same storage) count once; parameters, buffers and integer (index) tensors are not counted, the
    filters expanded from the weights are (they are batch-independent). This is the memory that grows with
    ``r`` and the batch, the quantity the paper's Table 3 compares; parameters and optimiser state come on top.

    Examples
    --------
    >>> from imdnet.models import IMDNet
    >>> small, wide = IMDNet(r=2, widths=(2, 3)), IMDNet(r=2, widths=(4, 6))
    >>> 0 < activation_bytes(small) < activation_bytes(wide)
    True
    """
    seen: dict = {}
    fixed = {t.untyped_storage().data_ptr() for t in (*model.parameters(), *model.buffers())}

    def pack(t):
        ptr = t.untyped_storage().data_ptr()
        if t.is_floating_point() and ptr not in fixed:  # weights and index tables are saved too: not activations
            seen[ptr] = t.untyped_storage().nbytes()
        return t

    import icosphere

    V = torch.tensor(np.array(icosphere.icosphere(model.r)[0]), dtype=torch.float32)
    x = (V[None] + 0.01 * torch.randn(batch, *V.shape, generator=torch.Generator().manual_seed(0)))
    was = model.training
    model.train()
    try:
        with torch.autograd.graph.saved_tensors_hooks(pack, lambda t: t):
            y = model(x)
        del y
    finally:
        model.train(was)
    return int(sum(seen.values()))


def widths_for_parameters(depth: int, target: int, ratio: float = 1.6, arch: str = "cunet", r: int = 6) -> tuple:
    """Widths ``round(w0 · ratio^k)``, k = 0..depth, with the parameter count closest to ``target``.

    The paper's widths 28/44/71/114 grow by about 1.6 per level; its depth study keeps ~1M parameters.

    Examples
    --------
    >>> w = widths_for_parameters(3, 925_580)
    >>> len(w), w[0] > 0
    (4, True)
    """
    from imdnet.models import IMDNet

    if depth < 0 or target < 1:
        raise ImdnetError(f"depth must be >= 0 and target >= 1, got {depth}, {target}")
    r_model = max(int(r), depth + 1)

    def count(w0):
        widths = tuple(max(1, round(w0 * ratio ** k)) for k in range(depth + 1))
        return IMDNet(r=r_model, widths=widths, arch=arch).n_parameters(), widths

    best = None
    for w0 in range(1, 1025):
        n, widths = count(w0)
        if best is None or abs(n - target) < abs(best[0] - target):
            best = (n, widths)
        if n > target:
            break
    return best[1]


def training_study(dataset: Path, out: Path, variants: dict, steps: int, r: int, seed: int = 0,
                   memory_r: int = 6, progress=None) -> list[dict]:
    """Train every variant for the same number of steps on ``dataset`` and score it on its validation shapes.

    Parameters
    ----------
    dataset : Path
        A dataset folder built at level ``r`` (``imdnet.data.build_dataset``).
    out : Path
        One training run per variant in ``out/<name>`` (resumable: a finished variant is not retrained).
    variants : dict
        ``name -> {"arch": ..., "widths": (...)}``.
    steps : int
        Optimiser steps per variant (batch 8), the equal budget.
    memory_r : int
        Level at which the activation memory is measured (the paper's r = 6).

    Returns
    -------
    rows : list of dict
        ``variant, arch, widths, parameters, activation_MB`` (per sample at ``memory_r``), ``steps, r,
        E_theta, E_theta_noisy, E_D`` (validation, remeshing domain), ``seconds`` (training).
    """
    import json

    from imdnet.data import split_shapes
    from imdnet.models import IMDNet
    from imdnet.training import TrainConfig, _dataset_files, train

    if int(steps) < 1:
        raise ImdnetError(f"steps must be >= 1, got {steps}")
    files = _dataset_files(TrainConfig(data=str(dataset), out=str(out)))
    train_names, val_names = split_shapes([f.stem for f in files], 0.2, seed)
    if not train_names or not val_names:
        raise ImdnetError(f"{dataset}: needs at least 2 shapes (training and validation), got {len(files)}")
    per_shape = max(1, math.ceil(8 * steps / max(len(train_names), 1)))
    rows = []
    for name, spec in variants.items():
        record = {"steps": int(steps), "seed": int(seed), "r": int(r), "arch": spec["arch"],
                  "widths": list(spec["widths"]), "shapes": sorted(f.stem for f in files)}
        spec_file = Path(out) / name / "ablation.json"
        if spec_file.is_file() and json.loads(spec_file.read_text()) != record:
            raise StaleRunError(f"{spec_file.parent} holds a run with other settings (steps, seed, data): use a "
                                "new --out folder")
        spec_file.parent.mkdir(parents=True, exist_ok=True)
        spec_file.write_text(json.dumps(record, sort_keys=True))
        cfg = TrainConfig(data=str(dataset), out=str(Path(out) / name), r=int(r), widths=tuple(spec["widths"]),
                          arch=spec["arch"], epochs=1, samples_per_shape=per_shape, max_steps_per_epoch=int(steps),
                          seed=seed, lr=1e-3, val_samples_per_shape=2)
        state = train(cfg, resume=True, progress=progress)
        val = state["history"][-1]["val"]
        big = IMDNet(r=max(int(memory_r), len(spec["widths"])), widths=tuple(spec["widths"]), arch=spec["arch"])
        rows.append({"variant": name, "arch": spec["arch"], "widths": list(spec["widths"]),
                     "parameters": big.n_parameters(), "activation_MB": activation_bytes(big) / 2**20,
                     "memory_r": big.r, "steps": int(steps), "r": int(r), "E_theta": val["E_theta"],
                     "E_theta_noisy": val["E_theta_noisy"], "E_D": val["E_D"], "seconds": state["seconds"]})
    return rows
