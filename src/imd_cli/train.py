"""`imd train` and `imd eval`."""

from __future__ import annotations

import math
import warnings
from pathlib import Path

import typer

from ._common import UserError, check_device, check_output_folder, choice, removing_new_folder, user_errors

#: imdnet.models.ARCHS, imdnet.training.LOSS_WEIGHTINGS and imdnet.data.samples.PARAM_SOURCES (kept here so that
#: --help imports no torch; tests/test_cli.py checks they agree)
ARCHS = ("cunet", "unet", "ae", "convnet")
LOSS_WEIGHTINGS = ("none", "relative")
PARAM_SOURCES = ("clean", "noisy")
SPLITS = ("val", "train", "all")
#: The option that sets each TrainConfig field whose name does not give it (``--`` + the name with dashes)
_FLAGS = {"r": "-r", "noise_levels": "--noise"}


def _levels(text: str) -> tuple[float, ...]:
    try:
        levels = tuple(float(x) for x in text.split(","))
    except ValueError:
        raise UserError(f"--noise must be comma-separated numbers, got {text!r}") from None
    if not levels or not all(math.isfinite(b) and b >= 0 for b in levels):
        raise UserError(f"--noise levels must be finite and >= 0, got {text!r}")
    return levels


def _config(**fields):
    """The run's :class:`imdnet.training.TrainConfig`, which checks every value; a refused one is one line naming
    the option (``--epochs must be >= 1, got 0``)."""
    from imdnet.errors import ImdnetError
    from imdnet.training import TrainConfig

    try:
        return TrainConfig(**fields)
    except ImdnetError as e:
        name, _, rest = str(e).partition(" ")
        if name not in fields:
            raise
        raise UserError(f"{_FLAGS.get(name, '--' + name.replace('_', '-'))} {rest}") from None


def train_command(
    data: Path = typer.Argument(..., help="Dataset folder from `imd dataset build`."),
    out: Path = typer.Option(..., "-o", "--out", help="Run folder: checkpoints (last/), best.safetensors."),
    r: int = typer.Option(6, "-r", "--level", help="Icosphere level of the training samples."),
    widths: str = typer.Option("28,44,71,114", "--widths", help="Regular features per level."),
    arch: str = typer.Option("cunet", "--arch", **choice("--arch", ARCHS), help="Architecture."),
    epochs: int = typer.Option(48, "--epochs"),
    batch_size: int = typer.Option(8, "--batch-size"),
    lr: float = typer.Option(4.5e-4, "--lr"),
    alpha: float = typer.Option(10.0, "--alpha", help="Weight of the curvature loss."),
    normal_weight: float = typer.Option(0.0, "--normal-weight", help="Weight β of an extra face-normal loss "
                                        "(≈ mean normal angle in radians; 0: the paper's loss)."),
    loss_weighting: str = typer.Option("none", "--loss-weighting", **choice("--loss-weighting", LOSS_WEIGHTINGS),
                                       help="none (paper) | relative (each sample's loss / its noisy input's: "
                                            "low-noise samples weigh as much as high-noise ones)."),
    noise: str = typer.Option("0.1,0.2,0.5", "--noise", help="Noise levels b (σ = b · mean edge length)."),
    samples_per_shape: int = typer.Option(4, "--samples-per-shape"),
    seed: int = typer.Option(0, "--seed"),
    device: str = typer.Option("cpu", "--device", help="cpu|cuda (or cuda:N)."),
    amp: bool = typer.Option(False, "--amp/--no-amp", help="Mixed precision (CUDA only)."),
    resume: bool = typer.Option(False, "--resume", help="Continue from OUT/last."),
    max_steps: int = typer.Option(0, "--max-steps-per-epoch", help="Cap the steps per epoch (0: all)."),
    param_source: str = typer.Option("clean", "--param-source", **choice("--param-source", PARAM_SOURCES),
                                     help="clean: the stored map; noisy: parametrize every noisy sample (paper)."),
    val_shapes: str = typer.Option("", "--val-shapes", help="Comma-separated validation shapes (default: a hash "
                                   "split of the names, 20 %)."),
    init: Path = typer.Option(None, "--init", help="Start from this model's weights (fine-tuning; same "
                              "architecture and widths, any -r)."),
    snapshot_every: int = typer.Option(0, "--snapshot-every", help="Also keep every K-th epoch's model as "
                                       "OUT/epochs/epoch_NNNN.safetensors (0: never)."),
) -> None:
    """Train IMD-Net (paper defaults); resumable; under torchrun it runs DDP."""
    import os

    from rich.console import Console

    console = Console(stderr=True)  # progress; the result line goes to stdout
    with user_errors():
        from imdnet.training import train

        # every option is checked before anything is read or made: a refused run leaves no folder behind
        try:
            w = tuple(int(x) for x in widths.split(","))
        except ValueError:
            raise UserError(f"--widths must be comma-separated integers, got {widths!r}") from None
        local = int(os.environ.get("LOCAL_RANK", "0"))
        dev = f"cuda:{local}" if device == "cuda" and int(os.environ.get("WORLD_SIZE", "1")) > 1 else device
        cfg = _config(data=str(data), out=str(out), r=r, widths=w, arch=arch, epochs=epochs, batch_size=batch_size,
                      lr=lr, alpha=alpha, normal_weight=normal_weight, loss_weighting=loss_weighting,
                      noise_levels=_levels(noise), samples_per_shape=samples_per_shape, seed=seed, device=dev,
                      amp=amp, max_steps_per_epoch=max_steps, param_source=param_source,
                      init=str(init) if init is not None else "", snapshot_every=snapshot_every,
                      val_shapes=[n for n in val_shapes.split(",") if n])
        check_device(device)
        if out.exists() and not out.is_dir():
            raise UserError(f"-o {out} is a file, expected a run folder (a new one, or a run's to --resume)")
        check_output_folder(out, "-o")
        if init is not None and not init.is_file():
            raise UserError(f"--init {init}: no such model file")
        if (out / "last" / "state.json").exists() and not resume:
            raise UserError(f"{out} already holds a run: pass --resume to continue it, or choose a new --out")

        def progress(ev):
            if "val" in ev:
                v = ev["val"]
                msg = f"epoch {ev['epoch']}: train loss {ev['train_loss']:.4g}"
                if v:
                    msg += f", val loss {v['loss']:.4g}, E_θ {v['E_theta']:.2f}° (noisy {v['E_theta_noisy']:.2f}°), " \
                           f"E_D {v['E_D']:.3g}"
                console.print(msg, highlight=False, soft_wrap=True)
            elif ev["step"] % 10 == 0 or ev["step"] == ev["steps"]:
                console.print(f"  epoch {ev['epoch']} step {ev['step']}/{ev['steps']} loss {ev['loss']:.4g} "
                              f"({ev['samples_per_s']:.2f} samples/s)", highlight=False, soft_wrap=True)

        with removing_new_folder(out), warnings.catch_warnings():  # a failed run leaves no empty run folder
            # a library warning becomes one line on stderr, no source excerpt
            warnings.showwarning = lambda message, *_a, **_k: typer.echo(f"warning: {message}", err=True)
            state = train(cfg, resume=resume, progress=progress)
    best = out / "best.safetensors"
    model_line = f"model: {best}" if best.is_file() else \
        f"no best.safetensors (no validation loss was computed or finite); the last checkpoint is {out / 'last'}"
    Console().print(f"done: {state['epoch'] + 1} epochs, best val loss {state['best_val']:.4g}, "
                    f"{state['seconds']:.0f} s of training; {model_line}")


def eval_command(
    model: Path = typer.Argument(..., metavar="CKPT", help="Model file (.safetensors) or run folder."),
    data: Path = typer.Argument(..., help="Dataset folder."),
    noise: str = typer.Option("0.1,0.2,0.5", "--noise"),
    samples_per_shape: int = typer.Option(3, "--samples-per-shape"),
    seed: int = typer.Option(12345, "--seed"),
    split: str = typer.Option("val", "--split", **choice("--split", SPLITS),
                              help="Shapes of the model's split, or every shape."),
) -> None:
    """Print E_θ / E_D per noise level on a dataset (remeshing domain)."""
    from rich.console import Console
    from rich.table import Table

    with user_errors():
        import icosphere
        from imdnet.checkpoint import load_model
        from imdnet.data import DenoisingSamples, read_manifest
        from imdnet.training import evaluate

        path = model / "best.safetensors" if model.is_dir() else model
        net, info = load_model(path)
        names = read_manifest(data)["shapes"]
        if split != "all":
            key = f"{split}_shapes"
            if key not in info:
                raise UserError(f"the model file does not record its {split} shapes; use --split all")
            names = [n for n in names if n in set(info[key])]
        if not names:
            raise UserError("no shapes to evaluate")
        ds = DenoisingSamples([data / f"{n}.npz" for n in names], net.r, _levels(noise), samples_per_shape, seed,
                              True, fixed=True)
        res = evaluate(net, ds, icosphere.icosphere(net.r)[1], 10.0)
    table = Table(title=f"imd eval {path.name} on {len(names)} shapes ({split}), r={net.r}")
    for c in ("noise b", "samples", "E_θ noisy (°)", "E_θ denoised (°)", "E_D denoised"):
        table.add_column(c, justify="right")
    for b, row in res["per_level"].items():
        table.add_row(b, str(row["n"]), f"{row['E_theta_noisy']:.3f}", f"{row['E_theta']:.3f}", f"{row['E_D']:.3e}")
    table.add_row("all", str(len(ds)), f"{res['E_theta_noisy']:.3f}", f"{res['E_theta']:.3f}", f"{res['E_D']:.3e}")
    Console().print(table)
