"""Training IMD-Net: resumable, deterministic, single process or DDP (torchrun)."""

from __future__ import annotations

import json
import math
import os
import time
import typing
import warnings
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Literal, get_args

import numpy as np
import torch

from imdnet.checkpoint import load_checkpoint, save_checkpoint, save_model
from imdnet.data.samples import DenoisingSamples, ParamSource, split_shapes
from imdnet.errors import ImdnetError, TrainingError
from imdnet.models import Arch, IMDNet, check_architecture

__all__ = ["TrainConfig", "train", "evaluate", "LOSS_WEIGHTINGS", "LossWeighting"]

#: ``TrainConfig.loss_weighting`` (see there); ``LOSS_WEIGHTINGS`` lists the values.
LossWeighting = Literal["none", "relative"]
LOSS_WEIGHTINGS: tuple[str, ...] = get_args(LossWeighting)
#: Values that were tried, not kept and removed (docs/experiments.md says what was learned from them).
_REMOVED = {"loss_weighting": ("sqrt",)}
#: The largest icosphere level of a training run (10·4^8 + 2 = 655,362 vertices per sample).
_MAX_LEVEL = 8


@dataclass
class TrainConfig:
    """Everything a training run depends on (saved in every checkpoint), checked when it is made.

    Defaults are the paper's: Adam, lr 4.5e-4, batch 8, 48 epochs, α = 10, r = 6, widths (28, 44, 71, 114).
    A value of the wrong kind or outside its range raises :class:`imdnet.ImdnetError` naming the field
    (``"epochs must be >= 1, got 0"``); the fields typed ``Literal`` take one of the listed values.

    Examples
    --------
    >>> TrainConfig(data="DATA/ds", out="RUN", widths=[16, 24]).widths
    (16, 24)
    >>> TrainConfig(data="DATA/ds", out="RUN", epochs=0)
    Traceback (most recent call last):
    ...
    imdnet.errors.ImdnetError: epochs must be >= 1, got 0
    """

    data: str
    out: str
    r: int = 6
    widths: tuple[int, ...] = (28, 44, 71, 114)
    arch: Arch = "cunet"
    epochs: int = 48
    batch_size: int = 8
    lr: float = 4.5e-4
    alpha: float = 10.0
    # weight β of the face-normal term (imdnet.losses.normal_loss, ≈ the mean normal angle in radians) added to
    # the paper's L_pos + α L_cur; 0 is the paper's loss
    normal_weight: float = 0.0
    seed: int = 0
    noise_levels: tuple[float, ...] = (0.1, 0.2, 0.5)
    samples_per_shape: int = 4
    val_fraction: float = 0.2
    val_samples_per_shape: int = 3
    rotate: bool = True
    param_source: ParamSource = "clean"  # "noisy": parametrize every noisy sample afresh (the paper's protocol)
    device: str = "cpu"
    amp: bool = False
    max_steps_per_epoch: int = 0  # 0: the whole epoch
    # Adam is invariant to a constant loss factor except through its ε (1e-8): on bbox-normalised meshes the
    # losses are ~1e-4 and most gradients fall below ε, which stalls training. The
    # loss is multiplied by this factor for the backward pass only; every reported loss is unscaled.
    loss_scale: float = 1e4
    # "none": the batch mean of L_tot (paper); "relative": each sample's L_tot divided by that of its noisy input
    # (the identity), so low-noise samples weigh as much as high-noise ones and an output worse than the input
    # costs more than 1 (the shipped model's fine-tuning stage). Validation losses are never weighted.
    loss_weighting: LossWeighting = "none"
    shapes: list[str] = field(default_factory=list)  # empty: every shape of the dataset
    # empty: the hash split of the shape names (`split_shapes` with val_fraction and seed); else exactly these
    # shapes validate and every other one trains (a fixed held-out set when shapes are added to a dataset)
    val_shapes: list[str] = field(default_factory=list)
    init: str = ""  # a model file whose weights start a new run (fine-tuning, e.g. at another r)
    # every this many epochs the model is also kept as out/epochs/epoch_NNNN.safetensors (0: never), so that a
    # checkpoint can be chosen afterwards by measures too slow to run every epoch
    snapshot_every: int = 0

    def __post_init__(self):
        for name in ("data", "out", "init"):
            value = getattr(self, name)
            if not isinstance(value, (str, os.PathLike)):
                raise ImdnetError(f"{name} must be a path (str or Path), got {type(value).__name__}")
            setattr(self, name, os.fspath(value))
        hints = typing.get_type_hints(TrainConfig)
        for f in fields(self):
            if typing.get_origin(hints[f.name]) is Literal:
                _check_choice(f.name, getattr(self, f.name), get_args(hints[f.name]))
        self.r = _integer("r", self.r, 1)
        if self.r > _MAX_LEVEL:
            raise ImdnetError(f"r must be in 1..{_MAX_LEVEL}, got {self.r}")
        self.widths = check_architecture(self.r, self.widths, self.arch)
        for name, low in (("epochs", 1), ("batch_size", 1), ("seed", 0), ("samples_per_shape", 1),
                          ("val_samples_per_shape", 1), ("max_steps_per_epoch", 0), ("snapshot_every", 0)):
            setattr(self, name, _integer(name, getattr(self, name), low))
        self.lr = _real("lr", self.lr, 0.0, strict=True)
        self.loss_scale = _real("loss_scale", self.loss_scale, 0.0, strict=True)
        for name in ("alpha", "normal_weight", "val_fraction"):
            setattr(self, name, _real(name, getattr(self, name), 0.0))
        if self.val_fraction >= 1:
            raise ImdnetError(f"val_fraction must be in [0, 1), got {self.val_fraction}")
        try:
            self.noise_levels = tuple(_real("noise_levels", b, 0.0) for b in self.noise_levels)
        except TypeError:
            raise ImdnetError(f"noise_levels must be numbers, got {self.noise_levels!r}") from None
        if not self.noise_levels:
            raise ImdnetError("noise_levels must hold at least one noise level")
        for name in ("rotate", "amp"):
            if not isinstance(getattr(self, name), bool):
                raise ImdnetError(f"{name} must be True or False, got {getattr(self, name)!r}")
        if not isinstance(self.device, (str, torch.device)):
            raise ImdnetError(f"device must be a str such as 'cpu' or 'cuda:0', got {type(self.device).__name__}")
        self.device = str(self.device)
        for name in ("shapes", "val_shapes"):
            value = getattr(self, name)
            if isinstance(value, (str, bytes)) or not all(isinstance(x, str) for x in value):
                raise ImdnetError(f"{name} must be a list of shape names, got {value!r}")
            setattr(self, name, list(value))

    def model(self) -> IMDNet:
        return IMDNet(r=self.r, widths=self.widths, arch=self.arch)


def _check_choice(name: str, value, choices: tuple) -> None:
    """Raise :class:`ImdnetError` unless ``value`` is one of ``choices`` (saying so when it is a removed value)."""
    if value in choices:
        return
    if value in _REMOVED.get(name, ()):
        raise ImdnetError(f"{name}={value!r} was removed (tried and not kept, see docs/experiments.md); use one of "
                          f"{', '.join(choices)}")
    raise ImdnetError(f"{name} must be one of {', '.join(choices)}, got {value!r}")


def _integer(name: str, value, low: int) -> int:
    """``value`` as an int, checked to be an integer (not a bool) ``>= low``."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise ImdnetError(f"{name} must be an integer, got {value!r}")
    if value < low:
        raise ImdnetError(f"{name} must be >= {low}, got {value}")
    return int(value)


def _real(name: str, value, low: float, strict: bool = False) -> float:
    """``value`` as a float, checked to be a finite number ``>= low`` (``> low`` when ``strict``)."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ImdnetError(f"{name} must be a number, got {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise ImdnetError(f"{name} must be a finite number, got {value}")
    if value < low or (strict and value <= low):
        raise ImdnetError(f"{name} must be {'>' if strict else '>='} {low:g}, got {value}")
    return value


def _dataset_files(cfg: TrainConfig) -> list[Path]:
    """The dataset's shape files that the run uses (``cfg.shapes``, or all of them; at least two)."""
    from imdnet.data.shards import read_manifest

    folder = Path(cfg.data)
    names = read_manifest(folder)["shapes"]
    if cfg.shapes:
        unknown = sorted(set(cfg.shapes) - set(names))
        if unknown:
            raise ImdnetError(f"shapes not in the dataset: {unknown}")
        names = list(cfg.shapes)
    if len(names) < 2:
        raise ImdnetError(f"{folder}: need at least 2 shapes for a train/validation split, found {len(names)}")
    return [folder / f"{n}.npz" for n in names]


def _split(cfg: TrainConfig, names: list) -> tuple[list, list]:
    """(train, validation) shape names: ``cfg.val_shapes`` if given, else the hash split."""
    if not cfg.val_shapes:
        return split_shapes(names, cfg.val_fraction, cfg.seed)
    unknown = sorted(set(cfg.val_shapes) - set(names))
    if unknown:
        raise ImdnetError(f"validation shapes not among the training data's shapes: {unknown}")
    val = sorted(set(cfg.val_shapes))
    train = sorted(set(names) - set(val))
    if not train:
        raise ImdnetError("every shape is a validation shape: nothing left to train on")
    return train, val


def _dist():
    """``(world size, rank)``, joining the process group when started by torchrun with several processes."""
    world = int(os.environ.get("WORLD_SIZE", "1"))
    if world > 1 and not torch.distributed.is_initialized():
        backend = "nccl" if torch.cuda.is_available() and os.environ.get("IMD_DDP_BACKEND") != "gloo" else "gloo"
        torch.distributed.init_process_group(backend=backend)
    rank = torch.distributed.get_rank() if world > 1 else 0
    return world, rank


def _batches(order: np.ndarray, batch_size: int):
    """``order`` cut into consecutive batches of ``batch_size`` (the last one may be shorter)."""
    return [order[i : i + batch_size] for i in range(0, len(order), batch_size)]


def _stack(items):
    """Samples ``[(noisy, clean, b), ...]`` stacked into ``(B, N_v, 3)``, ``(B, N_v, 3)`` and ``(B,)`` tensors."""
    return tuple(torch.stack(column) for column in zip(*items, strict=True))


def _loader_workers(device: torch.device) -> int:
    """Processes that make the samples ahead of a GPU (none on the CPU, whose cores the step itself uses): the
    cores of this node shared by its ranks, one left to each rank, at most 8 per rank."""
    if device.type != "cuda":
        return 0
    ranks_here = int(os.environ.get("LOCAL_WORLD_SIZE", "1"))
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 2)
    return max(1, min(8, cores // max(1, ranks_here) - 1))


class _Sample:
    """``ds[i]`` in a loader process, an exception returned rather than raised: torch re-raises a worker's error
    as a new exception of its type built from the formatted traceback, which loses the error's own fields (and
    fails for errors whose constructor takes other arguments)."""

    def __init__(self, ds: DenoisingSamples):
        self.ds = ds

    def __len__(self) -> int:
        return len(self.ds)

    def __getitem__(self, i: int):
        try:
            return self.ds[i]
        except Exception as e:  # noqa: BLE001 - handed to the main process as it is, raised there by _stack
            return e


def _stack_or_error(items):
    """:func:`_stack` of a loader's samples, or the first error a sample returned (raised by :func:`_stream` in the
    main process: the collate function runs in the loader process)."""
    for item in items:
        if isinstance(item, BaseException):
            return item
    return _stack(items)


def _stream(ds: DenoisingSamples, index_batches, device, workers: int = 0):
    """The batches of sample indices ``index_batches``, in order, as ``(noisy, clean, b)`` on ``device``.

    With ``workers > 0`` they are made ahead by a ``torch.utils.data.DataLoader`` of that many processes; the
    samples depend only on ``(seed, epoch, index)``, so the batches are the same as with ``workers = 0``.
    """
    device = torch.device(device)
    if workers == 0:
        for idx in index_batches:
            noisy, clean, level = _stack([ds[int(i)] for i in idx])
            yield noisy.to(device), clean.to(device), level
        return
    loader = torch.utils.data.DataLoader(_Sample(ds), batch_sampler=[[int(i) for i in idx] for idx in index_batches],
                                         num_workers=workers, collate_fn=_stack_or_error,
                                         pin_memory=device.type == "cuda", prefetch_factor=4)
    batches = iter(loader)
    try:
        for batch in batches:
            if isinstance(batch, BaseException):
                raise batch
            noisy, clean, level = batch
            yield noisy.to(device, non_blocking=True), clean.to(device, non_blocking=True), level
    finally:
        del batches  # the loader's processes end here, also when the consumer stops early (closes the generator)


@torch.no_grad()
def evaluate(model: IMDNet, ds: DenoisingSamples, faces: torch.Tensor, alpha: float = 10.0, batch_size: int = 8,
             device="cpu", beta: float = 0.0) -> dict:
    """Loss (``L_pos + alpha L_cur + beta L_nrm``), E_θ (degrees) and E_D on a sample set, overall and per noise
    level (remeshing domain)."""
    from imdnet.losses import edge_topology, total_loss
    from imdnet.metrics import angular_error, distance_error

    faces = faces.to(device) if torch.is_tensor(faces) else torch.as_tensor(np.array(faces), device=device)
    topo = edge_topology(faces)
    was_training = model.training
    model.eval()
    rows = []
    index_batches = _batches(np.arange(len(ds)), batch_size)
    for idx, (noisy, clean, level) in zip(index_batches, _stream(ds, index_batches, device,
                                                                 _loader_workers(torch.device(device))), strict=True):
        pred = model(noisy)
        loss = total_loss(pred, clean, topo, alpha, beta=beta).total.item()
        ea = torch.as_tensor(angular_error(pred, clean, faces)).reshape(-1).cpu()
        ed = torch.as_tensor(distance_error(pred, clean)).reshape(-1).cpu()
        ea0 = torch.as_tensor(angular_error(noisy, clean, faces)).reshape(-1).cpu()
        for k in range(len(idx)):
            rows.append((float(level[k]), loss, float(ea[k]), float(ed[k]), float(ea0[k])))
    model.train(was_training)
    out = {"loss": float(np.mean([x[1] for x in rows])), "E_theta": float(np.mean([x[2] for x in rows])),
           "E_D": float(np.mean([x[3] for x in rows])), "E_theta_noisy": float(np.mean([x[4] for x in rows])),
           "per_level": {}}
    for b in sorted({x[0] for x in rows}):
        sel = [x for x in rows if x[0] == b]
        out["per_level"][f"{b:g}"] = {"n": len(sel), "E_theta": float(np.mean([x[2] for x in sel])),
                                      "E_D": float(np.mean([x[3] for x in sel])),
                                      "E_theta_noisy": float(np.mean([x[4] for x in sel]))}
    return out


def _weighted_loss(pred, noisy, clean, topo, cfg: TrainConfig) -> torch.Tensor:
    """The training loss of a batch ``(B, N_v, 3)`` under ``cfg.loss_weighting`` (see :class:`TrainConfig`)."""
    from imdnet.losses import total_loss

    if cfg.loss_weighting == "none":
        return total_loss(pred, clean, topo, cfg.alpha, beta=cfg.normal_weight).total
    per = []
    for p, x, c in zip(pred, noisy, clean):
        with torch.no_grad():
            x = x.to(torch.promote_types(x.dtype, torch.float32))  # at least float32 (AMP), float64 kept
            ref = total_loss(x, c, topo, cfg.alpha, beta=cfg.normal_weight).total.clamp_min(
                torch.finfo(torch.float32).tiny)
        per.append(total_loss(p, c, topo, cfg.alpha, beta=cfg.normal_weight).total / ref)
    return torch.stack(per).mean()


def _init_from(model: IMDNet, cfg: TrainConfig) -> tuple[list, int]:
    """Start from another model's weights: same architecture and widths, any level (the weights do not
    depend on r). A resumed run then overwrites them with its checkpoint. Returns that model's validation shapes
    (its ``val_shapes`` metadata; empty when it has none) and the optimizer steps it was trained for (its
    ``steps``; 0 when it does not say)."""
    from imdnet.checkpoint import ModelFileError, load_model

    other, info = load_model(cfg.init)
    if other.arch != model.arch or tuple(other.widths) != tuple(model.widths) or \
            other.in_channels != model.in_channels:
        raise ModelFileError(f"--init {cfg.init}: its model is arch={other.arch}, widths={tuple(other.widths)}; "
                             f"this run needs arch={model.arch}, widths={tuple(model.widths)}")
    model.load_state_dict(other.state_dict())
    return list(info.get("val_shapes", [])), int(info.get("steps", 0))


def _parametrization(*datasets) -> str:
    """The spherical map of the training and validation samples (one for all of them)."""
    maps = {ds.parametrization for ds in datasets if ds is not None}
    if len(maps) > 1:
        raise ImdnetError(f"the dataset's shapes were built with different spherical maps ({', '.join(sorted(maps))})"
                          ": rebuild it with `imd dataset build`")
    return maps.pop()


def train(cfg: TrainConfig, resume: bool = False, progress=None) -> dict:
    """Train (or resume training) and return the final state.

    Every epoch writes ``out/last/`` (model + optimizer + ``state.json``, atomically, ``state.json`` last) and,
    when the validation loss improves, ``out/best.safetensors``. ``resume=True`` continues from
    ``out/last`` with the same data order and samples as an uninterrupted run (all randomness is derived
    from ``(seed, epoch, index)``), after removing the temporary files that a killed run left in ``out``.

    Parameters
    ----------
    cfg : TrainConfig
        Checked when it was made. The spherical map of the dataset's shapes is recorded in every model file
        written (``info["parametrization"]``, what :func:`imdnet.pipeline.denoise_mesh` parametrizes its input with).
    resume : bool
        Continue from ``cfg.out/last`` if it exists.
    progress : callable, optional
        ``progress(event: dict)`` after every step (``{"epoch", "step", "steps", "loss", "samples_per_s"}``)
        and every epoch (``{"epoch", "val": {...}}``).

    Raises
    ------
    TrainingError
        The training loss became non-finite (the run diverged: a learning rate too high, or bad data).
    """
    import icosphere
    from imdnet.losses import edge_topology

    files = _dataset_files(cfg)
    train_names, val_names = _split(cfg, [f.stem for f in files])
    world, rank = _dist()
    device = torch.device(cfg.device)
    out = Path(cfg.out)
    if rank == 0:
        _prepare_out(out, resume)
    train_ds, val_ds = _sample_sets(cfg, files, train_names, val_names)
    meta = {"train_shapes": train_names, "val_shapes": val_names, "parametrization": _parametrization(train_ds, val_ds)}
    torch.manual_seed(cfg.seed)
    model = cfg.model().to(device)
    steps_before = _initial_weights(model, cfg, train_names)  # the optimizer steps of the --init model (and before)
    net = model
    if world > 1:
        net = torch.nn.parallel.DistributedDataParallel(model, device_ids=[device.index] if device.type == "cuda"
                                                        else None)
    opt = torch.optim.Adam(model.parameters(), lr=cfg.lr)
    faces = torch.as_tensor(icosphere.icosphere(cfg.r)[1].copy(), device=device)
    topo = edge_topology(faces)
    state = {"epoch": -1, "step": 0, "best_val": math.inf, "history": [], "config": asdict(cfg),
             "train_shapes": train_names, "val_shapes": val_names, "seconds": 0.0}
    if resume and (out / "last" / "state.json").is_file():
        state = _resumed(out, cfg, val_names, model, opt)
    scaler = torch.amp.GradScaler("cuda") if cfg.amp and device.type == "cuda" else None
    for epoch in range(state["epoch"] + 1, cfg.epochs):
        t0 = time.perf_counter()
        batches = _epoch_batches(train_ds, cfg, epoch, world)
        model.train()
        losses = []
        mine = [idx[rank::world] for idx in batches]
        stream = _stream(train_ds, [m for m in mine if len(m)], device, _loader_workers(device))
        for step, idx in enumerate(batches):
            if len(mine[step]) == 0:
                continue
            ts = time.perf_counter()
            noisy, clean, _ = next(stream)
            losses.append(_step(net, opt, scaler, noisy, clean, topo, cfg, device, epoch, step))
            state["step"] += 1
            if progress and rank == 0:
                progress({"epoch": epoch, "step": step + 1, "steps": len(batches), "loss": losses[-1],
                          "samples_per_s": len(idx) / (time.perf_counter() - ts)})
        stream.close()  # ends a loader's processes before the evaluation starts its own
        val = evaluate(model, val_ds, faces, cfg.alpha, cfg.batch_size, device, cfg.normal_weight) \
            if val_ds is not None else None
        state["epoch"] = epoch
        state["seconds"] += time.perf_counter() - t0
        state["history"].append({"epoch": epoch, "train_loss": float(np.mean(losses)) if losses else None,
                                 "val": val, "seconds": time.perf_counter() - t0})
        if rank == 0:
            _save_epoch(out, model, opt, state, cfg, val, steps_before, meta)
            if progress:
                progress({"epoch": epoch, "val": val, "train_loss": state["history"][-1]["train_loss"]})
    if world > 1:
        torch.distributed.barrier()
    return state


def _prepare_out(out: Path, resume: bool) -> None:
    """Create the run folder; on resume, remove the temporary files (``.NAME.XXXX.tmp``) of a killed run."""
    out.mkdir(parents=True, exist_ok=True)
    if resume:  # a run killed inside an atomic write leaves its temporary file behind
        for stale in out.rglob(".*.tmp"):
            stale.unlink(missing_ok=True)


def _sample_sets(cfg: TrainConfig, files: list, train_names: list, val_names: list):
    """The training samples and the fixed validation samples (None without validation shapes)."""
    by_name = {f.stem: f for f in files}
    train_ds = DenoisingSamples([by_name[n] for n in train_names], cfg.r, cfg.noise_levels, cfg.samples_per_shape,
                                cfg.seed, cfg.rotate, param_source=cfg.param_source)
    val_ds = DenoisingSamples([by_name[n] for n in val_names], cfg.r, cfg.noise_levels, cfg.val_samples_per_shape,
                              cfg.seed + 1_000_003, True, fixed=True, param_source=cfg.param_source) \
        if val_names else None
    return train_ds, val_ds


def _initial_weights(model: IMDNet, cfg: TrainConfig, train_names: list) -> int:
    """Load ``cfg.init``'s weights, if any, warning when its validation shapes train here; returns its steps (or 0)."""
    if not cfg.init:
        return 0
    init_val, steps_before = _init_from(model, cfg)
    held_out = sorted(set(init_val) & set(train_names))
    if held_out and not cfg.val_shapes:
        warnings.warn(f"--init {cfg.init}: {len(held_out)} of its validation shapes are training shapes of "
                      f"this run ({', '.join(held_out[:5])}{', ...' if len(held_out) > 5 else ''}): pass "
                      f"--val-shapes to keep them held out", stacklevel=3)
    return steps_before


def _resumed(out: Path, cfg: TrainConfig, val_names: list, model: IMDNet, opt) -> dict:
    """The state of the run in ``out/last``, its model and optimizer loaded; refused when its settings differ."""
    saved_state = json.loads((out / "last" / "state.json").read_text())
    saved = saved_state["config"]
    if saved.get("features", "positions") != "positions":  # a removed option (docs/experiments.md)
        raise ImdnetError(f"{out}: the checkpoint was trained with features={saved['features']}, an input "
                          "option that was removed (only the positions remain); start a new --out")
    was = (saved.get("r"), list(saved.get("widths", [])))
    if was != (cfg.r, list(cfg.widths)):
        raise ImdnetError(f"{out}: the checkpoint was trained with r={was[0]}, widths={was[1]}; start a new "
                          f"--out or use the same settings")
    if saved_state.get("val_shapes", val_names) != val_names:
        raise ImdnetError(f"{out}: the checkpoint validated on {saved_state['val_shapes']}, this run would on "
                          f"{val_names}; start a new --out or use the same shapes")
    return load_checkpoint(out / "last", model, opt)


def _epoch_batches(ds: DenoisingSamples, cfg: TrainConfig, epoch: int, world: int) -> list:
    """The sample indices of each step of ``epoch`` (all processes together), derived from ``(seed, epoch)``."""
    ds.set_epoch(epoch)
    order = np.random.default_rng([cfg.seed, epoch]).permutation(len(ds))
    batches = _batches(order, cfg.batch_size * world)
    if cfg.max_steps_per_epoch:
        batches = batches[: cfg.max_steps_per_epoch]
    return batches


def _step(net, opt, scaler, noisy, clean, topo, cfg: TrainConfig, device, epoch: int, step: int) -> float:
    """One optimizer step on a batch; returns its training loss (unscaled), raises when it is not finite."""
    opt.zero_grad(set_to_none=True)
    with torch.autocast(device.type, enabled=scaler is not None):
        pred = net(noisy)
    loss = _weighted_loss(pred.float(), noisy, clean, topo, cfg)
    if not torch.isfinite(loss):
        raise TrainingError(f"non-finite training loss at epoch {epoch}, step {step}: the run diverged; "
                            f"lower the learning rate (lr={cfg.lr:g}, --lr) or check the dataset")
    if scaler is not None:
        scaler.scale(loss * cfg.loss_scale).backward()
        scaler.step(opt)
        scaler.update()
    else:
        (loss * cfg.loss_scale).backward()
        opt.step()
    return loss.item()


def _save_epoch(out: Path, model: IMDNet, opt, state: dict, cfg: TrainConfig, val, steps_before: int,
                meta: dict) -> None:
    """Write an epoch's files: ``best.safetensors`` when the validation loss improved, the snapshot when one is
    due, then ``last/`` (``state`` records the best epoch)."""
    epoch = state["epoch"]
    improved = val is not None and val["loss"] < state["best_val"]
    info = {"epoch": epoch, "steps": steps_before + state["step"], "val": val, "config": asdict(cfg), **meta}
    if improved:
        state["best_val"] = val["loss"]
        state["best_epoch"] = epoch
        save_model(out / "best.safetensors", model, info)
    if cfg.snapshot_every and (epoch + 1) % cfg.snapshot_every == 0:
        (out / "epochs").mkdir(exist_ok=True)
        save_model(out / "epochs" / f"epoch_{epoch:04d}.safetensors", model, info)
    save_checkpoint(out / "last", model, opt, state)
