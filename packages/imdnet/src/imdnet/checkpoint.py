"""Model files and resumable training checkpoints (safetensors + JSON; never pickle)."""

from __future__ import annotations

import json
from pathlib import Path

import torch

from imdnet.data.build import stored_parametrization
from imdnet.errors import ModelFileError
from imdnet.io import atomic_write_bytes, load_weights, save_weights
from imdnet.models import IMDNet

__all__ = ["save_model", "load_model", "save_checkpoint", "load_checkpoint", "model_parametrization", "ModelFileError"]

MODEL_FORMAT = "imdnet-model-1"
#: Constructor arguments that were removed from :class:`IMDNet`, with the one value a model file may still hold
#: (older files, the shipped default among them, record it): ``features="laplacian"`` was tried and not kept
#: (docs/experiments.md).
_REMOVED_CONFIG = {"features": "positions"}


def save_model(path, model: IMDNet, info: dict | None = None) -> None:
    """Write a model's weights (buffers included) and constructor config to one safetensors file."""
    meta = {"format": MODEL_FORMAT, "config": model.config(), "info": info or {}}
    save_weights(path, model.state_dict(), meta)


def _model_from(tensors: dict, meta: dict, where: str) -> IMDNet:
    if meta.get("format") != MODEL_FORMAT or not isinstance(meta.get("config"), dict):
        raise ModelFileError(f"{where}: not an imdnet model file (format {meta.get('format')!r})")
    config = dict(meta["config"])
    for key, kept in _REMOVED_CONFIG.items():
        if config.pop(key, kept) != kept:
            raise ModelFileError(f"{where}: the model takes {key}={meta['config'][key]!r}, an option that was "
                                 f"removed (only {key}={kept!r} remains); retrain it")
    try:
        model = IMDNet(**config)
    except (TypeError, ValueError) as e:
        raise ModelFileError(f"{where}: invalid model config {meta['config']} ({e})") from None
    expected = model.state_dict()
    missing = sorted(set(expected) - set(tensors))
    unexpected = sorted(set(tensors) - set(expected))
    if missing or unexpected:
        raise ModelFileError(f"{where}: weights do not fit the model config ({len(missing)} missing, "
                             f"{len(unexpected)} unexpected tensors, e.g. {(missing + unexpected)[:2]})")
    bad = [k for k, v in expected.items() if tuple(v.shape) != tuple(tensors[k].shape)]
    if bad:
        raise ModelFileError(f"{where}: tensor {bad[0]} has shape {tuple(tensors[bad[0]].shape)}, "
                             f"the model expects {tuple(expected[bad[0]].shape)}")
    if any(not torch.isfinite(v).all() for v in tensors.values() if v.is_floating_point()):
        raise ModelFileError(f"{where}: weights contain NaN or infinite values")
    model.load_state_dict(tensors)
    return model


def load_model(path, device: str | torch.device = "cpu") -> tuple[IMDNet, dict]:
    """Load a model written by :func:`save_model` (or the model of a checkpoint folder).

    Returns
    -------
    model : IMDNet
        In eval mode, on ``device``; ``model.info`` is ``info``.
    info : dict
        The metadata stored with it (training data, epochs, metrics, the spherical map it was trained with ...).

    Raises
    ------
    ModelFileError
        Missing, truncated or tampered file, or weights that do not fit the stored config.
    """
    p = Path(path)
    if p.is_dir():
        p = p / "model.safetensors"
    tensors, meta = load_weights(p)
    model = _model_from(tensors, meta, str(p))
    info = meta.get("info", {})
    if not isinstance(info, dict):
        raise ModelFileError(f"{p}: its metadata 'info' is not a dict")
    try:
        stored_parametrization(info)
    except ValueError as e:
        raise ModelFileError(f"{p}: {e}") from None
    model.info = info  # also on the model, so that whatever runs it finds its spherical map
    return model.to(device).eval(), info


def model_parametrization(model) -> str:
    """The spherical map method (``sphparam.parametrize``'s ``method``) a model was trained with, which inference
    must use too: the ``"parametrization"`` of its ``info`` (what :func:`imdnet.training.train` records, the
    stored shapes' map), else ``"dirichlet"`` (:data:`imdnet.data.UNRECORDED_PARAMETRIZATION`: the map of every
    model file that does not record one, the shipped default among them).

    Parameters
    ----------
    model : IMDNet or dict
        A model (its ``.info``, set by :func:`imdnet.pipeline.from_pretrained`; none: ``{}``) or such a dict.

    Examples
    --------
    >>> import imdnet
    >>> model_parametrization(imdnet.from_pretrained()), model_parametrization({"parametrization": "isometric"})
    ('dirichlet', 'isometric')
    """
    info = model if isinstance(model, dict) else getattr(model, "info", None) or {}
    return stored_parametrization(info)


def _flatten_optimizer(opt: torch.optim.Optimizer) -> tuple[dict, dict]:
    sd = opt.state_dict()
    tensors, scalars = {}, {}
    for pid, st in sd["state"].items():
        for k, v in st.items():
            if torch.is_tensor(v):
                tensors[f"{pid}.{k}"] = v
            else:
                scalars[f"{pid}.{k}"] = v
    return tensors, {"param_groups": sd["param_groups"], "scalars": scalars}


def _unflatten_optimizer(tensors: dict, meta: dict) -> dict:
    state: dict = {}
    for key, v in tensors.items():
        pid, k = key.split(".", 1)
        state.setdefault(int(pid), {})[k] = v
    for key, v in meta["scalars"].items():
        pid, k = key.split(".", 1)
        state.setdefault(int(pid), {})[k] = v
    return {"state": state, "param_groups": meta["param_groups"]}


def save_checkpoint(folder, model: IMDNet, optimizer: torch.optim.Optimizer, state: dict) -> None:
    """Write ``model.safetensors``, ``optimizer.safetensors`` and, last, ``state.json`` (the commit mark).

    Each file is atomic; ``state.json`` names the epoch whose files precede it, so a crash between files
    leaves the previous complete checkpoint readable (the files of a half-written one are ignored).
    """
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    epoch = int(state["epoch"])
    save_model(folder / f"model-{epoch}.safetensors", model, {"epoch": epoch})
    t, m = _flatten_optimizer(optimizer)
    save_weights(folder / f"optimizer-{epoch}.safetensors", t, {"format": "imdnet-optimizer-1", **m})
    atomic_write_bytes(folder / "state.json", (json.dumps(state, indent=1, sort_keys=True) + "\n").encode())
    # the stable names users look for; then drop older epochs
    for name in ("model", "optimizer"):
        src = folder / f"{name}-{epoch}.safetensors"
        atomic_write_bytes(folder / f"{name}.safetensors", src.read_bytes())
    for old in folder.glob("*-*.safetensors"):
        if old.stem.rsplit("-", 1)[1] != str(epoch):
            old.unlink(missing_ok=True)


def load_checkpoint(folder, model: IMDNet, optimizer: torch.optim.Optimizer | None = None) -> dict:
    """Restore model (and optimizer) from the last committed epoch of a checkpoint folder; return its state."""
    folder = Path(folder)
    sfile = folder / "state.json"
    if not sfile.is_file():
        raise ModelFileError(f"{folder}: no checkpoint (state.json missing)")
    try:
        state = json.loads(sfile.read_text())
    except json.JSONDecodeError as e:
        raise ModelFileError(f"{sfile}: corrupted checkpoint state ({e})") from None
    epoch = state["epoch"]
    tensors, meta = load_weights(folder / f"model-{epoch}.safetensors")
    restored = _model_from(tensors, meta, str(folder))
    if restored.config() != model.config():
        raise ModelFileError(f"{folder}: checkpoint config {restored.config()} differs from {model.config()}")
    model.load_state_dict(restored.state_dict())
    if optimizer is not None:
        t, m = load_weights(folder / f"optimizer-{epoch}.safetensors")
        optimizer.load_state_dict(_unflatten_optimizer(t, m))
    return state
