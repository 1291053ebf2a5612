"""Training end to end on a tiny dataset: the loss decreases, resume = uninterrupted, DDP on CPU, files."""

import json
import os
import subprocess
import sys
import warnings
from pathlib import Path

import pytest
import torch

import icosphere
from imdnet.checkpoint import ModelFileError, load_model, save_model
from imdnet.models import IMDNet
from imdnet.training import TrainConfig, train


def _cfg(data, out, **kw):
    base = dict(data=str(data), out=str(out), r=2, widths=(4, 6), epochs=4, batch_size=2, lr=3e-3,
                samples_per_shape=2, val_samples_per_shape=2, noise_levels=(0.5,), seed=0, val_fraction=0.25)
    base.update(kw)
    return TrainConfig(**base)


def test_training_reduces_the_loss_and_writes_checkpoints(tiny_dataset, tmp_path):
    state = train(_cfg(tiny_dataset, tmp_path / "run", epochs=5))
    losses = [h["train_loss"] for h in state["history"]]
    assert len(losses) == 5 and losses[-1] < losses[0], losses
    val = state["history"][-1]["val"]
    assert set(val["per_level"]) == {"0.5"} and val["E_theta"] > 0
    assert (tmp_path / "run" / "best.safetensors").is_file()
    saved = json.loads((tmp_path / "run" / "last" / "state.json").read_text())
    assert saved["epoch"] == 4 and saved["train_shapes"] and saved["val_shapes"]
    assert not set(saved["train_shapes"]) & set(saved["val_shapes"])
    model, info = load_model(tmp_path / "run" / "best.safetensors")
    assert info["epoch"] == state["best_epoch"] and model.r == 2


def test_resume_continues_exactly_like_an_uninterrupted_run(tiny_dataset, tmp_path):
    full = train(_cfg(tiny_dataset, tmp_path / "full", epochs=3))
    train(_cfg(tiny_dataset, tmp_path / "part", epochs=2))
    resumed = train(_cfg(tiny_dataset, tmp_path / "part", epochs=3), resume=True)
    assert resumed["epoch"] == 2 and resumed["step"] == full["step"]
    a, _ = load_model(tmp_path / "full" / "last")
    b, _ = load_model(tmp_path / "part" / "last")
    for (k, x), (_, y) in zip(a.state_dict().items(), b.state_dict().items()):
        torch.testing.assert_close(x, y, rtol=0, atol=0, msg=k)
    assert [h["train_loss"] for h in full["history"]] == [h["train_loss"] for h in resumed["history"]]


def test_normal_weight_enters_the_training_and_validation_loss(tiny_dataset, tmp_path):
    from imdnet.data.samples import DenoisingSamples
    from imdnet.losses import normal_loss, total_loss
    from imdnet.training import evaluate

    state = train(_cfg(tiny_dataset, tmp_path / "run", epochs=3, normal_weight=0.01))
    losses = [h["train_loss"] for h in state["history"]]
    assert state["config"]["normal_weight"] == 0.01 and losses[-1] < losses[0], losses
    model, _ = load_model(tmp_path / "run" / "last")
    ds = DenoisingSamples(sorted(Path(tiny_dataset).glob("*.npz"))[:2], 2, (0.5,), 1, 0, False, fixed=True)
    faces = torch.as_tensor(icosphere.icosphere(2)[1].copy())
    noisy, clean = torch.stack([ds[i][0] for i in range(len(ds))]), torch.stack([ds[i][1] for i in range(len(ds))])
    with torch.no_grad():
        pred = model(noisy)
        want = float(total_loss(pred, clean, faces).total + 0.01 * normal_loss(pred, clean, faces))
    got = evaluate(model, ds, faces, batch_size=len(ds), beta=0.01)["loss"]
    assert got == pytest.approx(want, rel=1e-5) and got > evaluate(model, ds, faces, batch_size=len(ds))["loss"]
    with pytest.raises(ValueError, match="normal_weight"):
        train(_cfg(tiny_dataset, tmp_path / "bad", normal_weight=-1.0))
    assert not (tmp_path / "bad").exists()


def test_relative_loss_weighting_is_each_samples_loss_over_its_inputs():
    from imdnet.losses import edge_topology, total_loss
    from imdnet.training import _weighted_loss

    V, F = icosphere.icosphere(2)
    faces = torch.as_tensor(F.copy())
    topo = edge_topology(faces)
    g = torch.Generator().manual_seed(0)
    scale = torch.tensor([1.0, 0.8, 1.2], dtype=torch.float64).view(3, 1, 1)
    clean = torch.as_tensor(V.copy(), dtype=torch.float64).expand(3, -1, -1) * scale
    noisy = clean + torch.tensor([1e-3, 1e-2, 1e-1]).view(3, 1, 1) * torch.randn(clean.shape, generator=g,
                                                                                    dtype=torch.float64)
    pred = clean + 0.5 * (noisy - clean) + 1e-3 * torch.randn(clean.shape, generator=g, dtype=torch.float64)
    relative = TrainConfig(data="", out="", loss_weighting="relative")
    want = sum(float(total_loss(p, c, faces).total / total_loss(x, c, faces).total)
               for p, x, c in zip(pred, noisy, clean)) / 3
    assert float(_weighted_loss(pred, noisy, clean, topo, relative)) == pytest.approx(want, rel=1e-12)
    # the identity scores exactly 1 whatever the noise magnitudes (a 1e-3 sample weighs as much as a 1e-1 one)
    assert float(_weighted_loss(noisy, noisy, clean, topo, relative)) == pytest.approx(1.0, rel=1e-12)
    paper = TrainConfig(data="", out="")
    assert float(_weighted_loss(pred, noisy, clean, topo, paper)) == pytest.approx(
        float(total_loss(pred, clean, faces).total), rel=1e-12)
    # the noisy input is the reference only: no gradient flows through it
    x = noisy.clone().requires_grad_(True)
    p = pred.clone().requires_grad_(True)
    _weighted_loss(p, x, clean, topo, relative).backward()
    assert x.grad is None and p.grad is not None and torch.isfinite(p.grad).all()


@pytest.mark.parametrize("field, value, message", [
    ("r", 0, "r must be >= 1, got 0"),
    ("r", 9, "r must be in 1..8, got 9"),
    ("r", 2.0, "r must be an integer"),
    ("widths", (4, 0), "widths must be positive integers"),
    ("widths", "4,6", "widths must be positive integers"),
    ("arch", "transformer", "arch must be one of cunet, unet, ae, convnet, got 'transformer'"),
    ("epochs", 0, "epochs must be >= 1, got 0"),
    ("batch_size", True, "batch_size must be an integer"),
    ("lr", 0.0, "lr must be > 0, got 0.0"),
    ("lr", float("nan"), "lr must be a finite number, got nan"),
    ("alpha", -1.0, "alpha must be >= 0, got -1.0"),
    ("normal_weight", float("inf"), "normal_weight must be a finite number"),
    ("seed", -1, "seed must be >= 0"),
    ("noise_levels", (0.1, -0.2), "noise_levels must be >= 0, got -0.2"),
    ("noise_levels", (), "noise_levels must hold at least one"),
    ("val_fraction", 1.0, "val_fraction must be in [0, 1)"),
    ("param_source", "dirty", "param_source must be one of clean, noisy, got 'dirty'"),
    ("loss_weighting", "foo", "loss_weighting must be one of none, relative, got 'foo'"),
    ("loss_weighting", "sqrt", "loss_weighting='sqrt' was removed"),
    ("max_steps_per_epoch", -1, "max_steps_per_epoch must be >= 0"),
    ("snapshot_every", 1.5, "snapshot_every must be an integer"),
    ("rotate", 1, "rotate must be True or False"),
    ("val_shapes", "b0,b1", "val_shapes must be a list of shape names"),
    ("data", None, "data must be a path"),
])
def test_config_is_checked_when_it_is_made(field, value, message):
    """One validation, naming the field: the CLI turns the name into its option (tests/test_hostile.py)."""
    from imdnet.errors import ImdnetError

    with pytest.raises(ImdnetError) as err:
        TrainConfig(**{"data": "DATA", "out": "RUN", field: value})
    assert str(err.value).startswith(message), str(err.value)


def test_config_types_list_the_valid_values():
    """The Literal types are the lists of valid values (the CLI's choices, tests/test_cli.py)."""
    import typing

    from imdnet.models import ARCHS
    from imdnet.training import LOSS_WEIGHTINGS

    hints = typing.get_type_hints(TrainConfig)
    assert typing.get_args(hints["arch"]) == ARCHS and typing.get_args(hints["loss_weighting"]) == LOSS_WEIGHTINGS
    assert LOSS_WEIGHTINGS == ("none", "relative")
    cfg = TrainConfig(data=Path("DATA"), out=Path("RUN"), widths=[16, 24], noise_levels=[0, 1])
    assert (cfg.data, cfg.widths, cfg.noise_levels) == ("DATA", (16, 24), (0.0, 1.0))
    assert "features" not in json.dumps(vars(cfg)) and "workers" not in vars(cfg)


def test_model_files_record_the_spherical_map(tiny_dataset, tmp_path):
    """Every model file written by a run records its data's map, what inference parametrizes with."""
    from imdnet.checkpoint import model_parametrization
    from imdnet.data import PARAMETRIZATION

    train(_cfg(tiny_dataset, tmp_path / "run", epochs=1, snapshot_every=1))
    for path in (tmp_path / "run" / "best.safetensors", tmp_path / "run" / "epochs" / "epoch_0000.safetensors"):
        model, info = load_model(path)
        assert info["parametrization"] == PARAMETRIZATION and model.info is info
        assert model_parametrization(model) == PARAMETRIZATION
    # a model file without the key (the shipped default's form) was made with the Dirichlet map
    save_model(tmp_path / "old.safetensors", IMDNet(r=2, widths=(4, 6)), {"epoch": 3})
    assert model_parametrization(load_model(tmp_path / "old.safetensors")[0]) == "dirichlet"
    assert model_parametrization(IMDNet(r=2, widths=(4, 6))) == "dirichlet"  # no metadata at all
    save_model(tmp_path / "bad.safetensors", IMDNet(r=2, widths=(4, 6)), {"parametrization": "tutte"})
    with pytest.raises(ModelFileError, match="unknown spherical map 'tutte'"):
        load_model(tmp_path / "bad.safetensors")


def _with_old_config(path: Path, **config) -> None:
    """Rewrite a model file's stored constructor config as a file written before an option was removed."""
    from imdnet.io import load_weights, save_weights

    tensors, meta = load_weights(path)
    save_weights(path, tensors, {**meta, "config": {**meta["config"], **config}})


@pytest.mark.parametrize("features", ["positions", "laplacian"])
def test_a_model_file_from_before_features_was_removed(tmp_path, features):
    """The shipped default records ``features="positions"`` and loads; a ``"laplacian"`` model cannot."""
    path = tmp_path / "m.safetensors"
    save_model(path, IMDNet(r=2, widths=(4, 6)))
    _with_old_config(path, features=features)
    if features == "positions":
        model, _ = load_model(path)
        assert model.config() == IMDNet(r=2, widths=(4, 6)).config()
    else:
        with pytest.raises(ModelFileError, match="features='laplacian', an option that was removed"):
            load_model(path)


def test_a_run_started_before_options_were_removed_resumes(tiny_dataset, tmp_path):
    """A run's state.json and checkpoint from before ``features`` / ``workers`` were removed (its config holds
    them) resumes like any other; one trained with ``features="laplacian"`` is refused in one line."""
    run = tmp_path / "run"
    train(_cfg(tiny_dataset, run, epochs=1, loss_weighting="relative"))
    state_file = run / "last" / "state.json"
    state = json.loads(state_file.read_text())
    state["config"].update(features="positions", workers=0)
    state_file.write_text(json.dumps(state))
    for model_file in (run / "last").glob("model*.safetensors"):
        _with_old_config(model_file, features="positions")
    resumed = train(_cfg(tiny_dataset, run, epochs=2, loss_weighting="relative"), resume=True)
    assert resumed["epoch"] == 1 and len(resumed["history"]) == 2
    state["config"]["features"] = "laplacian"
    state_file.write_text(json.dumps(resumed | {"config": state["config"]}))
    with pytest.raises(ValueError, match="features=laplacian, an input option that was removed"):
        train(_cfg(tiny_dataset, run, epochs=3, loss_weighting="relative"), resume=True)


def test_resume_with_other_settings_is_refused(tiny_dataset, tmp_path):
    train(_cfg(tiny_dataset, tmp_path / "run", epochs=1))
    with pytest.raises(ValueError, match="widths"):
        train(_cfg(tiny_dataset, tmp_path / "run", epochs=2, widths=(4, 8)), resume=True)


def test_init_starts_from_another_models_weights_at_another_level(tiny_dataset, tmp_path):
    torch.manual_seed(5)
    source = IMDNet(r=3, widths=(4, 6))
    with torch.no_grad():
        for p in source.parameters():
            p.normal_()
    save_model(tmp_path / "source.safetensors", source)
    # Adam moves each weight by about lr: 1e-30 leaves these N(0, 1) weights exactly as they were
    train(_cfg(tiny_dataset, tmp_path / "run", epochs=1, lr=1e-30, init=str(tmp_path / "source.safetensors")))
    tuned, _ = load_model(tmp_path / "run" / "last")
    assert tuned.r == 2
    for (k, x), (_, y) in zip(source.named_parameters(), tuned.named_parameters()):
        torch.testing.assert_close(x, y, rtol=0, atol=0, msg=k)  # the run started from the initial weights
    save_model(tmp_path / "other.safetensors", IMDNet(r=3, widths=(4, 8)))
    with pytest.raises(ModelFileError, match="widths"):
        train(_cfg(tiny_dataset, tmp_path / "run2", epochs=1, init=str(tmp_path / "other.safetensors")))


def test_snapshots_and_steps_counted_over_every_stage(tiny_dataset, tmp_path):
    state = train(_cfg(tiny_dataset, tmp_path / "a", epochs=3, snapshot_every=2))
    snaps = sorted(p.name for p in (tmp_path / "a" / "epochs").iterdir())
    assert snaps == ["epoch_0001.safetensors"]  # epochs 0, 1, 2: only the 2nd is a multiple of 2
    per_epoch = state["step"] // 3
    assert per_epoch > 0 and state["step"] == 3 * per_epoch
    _, info = load_model(tmp_path / "a" / "epochs" / snaps[0])
    assert info["epoch"] == 1 and info["steps"] == 2 * per_epoch
    # a run started from that model counts its steps on top of the model's own
    train(_cfg(tiny_dataset, tmp_path / "b", epochs=1, init=str(tmp_path / "a" / "epochs" / snaps[0])))
    _, info = load_model(tmp_path / "b" / "best.safetensors")
    assert info["steps"] == 3 * per_epoch
    with pytest.raises(ValueError, match="snapshot_every"):
        train(_cfg(tiny_dataset, tmp_path / "c", epochs=1, snapshot_every=-1))


def test_init_warns_when_its_validation_shapes_would_train(tiny_dataset, tmp_path):
    names = sorted(f.stem for f in Path(tiny_dataset).glob("*.npz"))
    save_model(tmp_path / "source.safetensors", IMDNet(r=2, widths=(4, 6)), {"val_shapes": names})
    with pytest.warns(UserWarning, match=r"validation shapes are training shapes of this run .*--val-shapes"):
        state = train(_cfg(tiny_dataset, tmp_path / "run", epochs=1, init=str(tmp_path / "source.safetensors")))
    assert state["train_shapes"] and set(state["train_shapes"]) <= set(names)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # an explicit held-out set: no warning
        train(_cfg(tiny_dataset, tmp_path / "run2", epochs=1, init=str(tmp_path / "source.safetensors"),
                   val_shapes=names[:1]))


def test_ddp_two_cpu_processes(tiny_dataset, tmp_path):
    """Two ranks (gloo) on one machine, as `torchrun --nnodes N` runs them on N; they read a packed dataset."""
    from imdnet.data import pack_dataset

    data = tmp_path / "packed"
    pack_dataset(tiny_dataset, data, shard_size=3)
    out = tmp_path / "ddp"
    env = {**os.environ, "OMP_NUM_THREADS": "1", "IMD_DDP_BACKEND": "gloo"}
    cmd = [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc-per-node", "2",
           "-m", "imd_cli", "train", str(data), "-o", str(out), "-r", "2", "--widths", "4,6",
           "--epochs", "1", "--batch-size", "1", "--samples-per-shape", "2", "--noise", "0.2"]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=600, env=env)
    assert proc.returncode == 0, proc.stderr[-3000:]
    state = json.loads((out / "last" / "state.json").read_text())
    assert state["epoch"] == 0 and state["step"] > 0


def test_model_file_errors(tmp_path):
    net = IMDNet(r=2, widths=(4, 6))
    p = tmp_path / "m.safetensors"
    save_model(p, net, {"note": "test"})
    model, info = load_model(p)
    assert info == {"note": "test"}
    raw = p.read_bytes()
    (tmp_path / "trunc.safetensors").write_bytes(raw[: len(raw) // 2])
    with pytest.raises(ModelFileError, match="truncated or corrupted"):
        load_model(tmp_path / "trunc.safetensors")
    (tmp_path / "junk.safetensors").write_bytes(b"\x00" * 64)
    with pytest.raises(ModelFileError):
        load_model(tmp_path / "junk.safetensors")
    with pytest.raises(ModelFileError, match="not found"):
        load_model(tmp_path / "missing.safetensors")
    # weights of another architecture under this config
    other = tmp_path / "other.safetensors"
    from imdnet.io import save_weights

    save_weights(other, IMDNet(r=2, widths=(4, 8)).state_dict(), {"format": "imdnet-model-1",
                                                                 "config": net.config(), "info": {}})
    with pytest.raises(ModelFileError, match="shape"):
        load_model(other)
    # a pickle is never loaded
    torch.save(net.state_dict(), tmp_path / "pickle.pt")
    with pytest.raises(ModelFileError):
        load_model(Path(tmp_path / "pickle.pt"))


def test_batches_made_ahead_by_loader_processes_equal_the_in_process_ones(tiny_dataset):
    """What a GPU run uses (`_loader_workers` > 0 on cuda): the same tensors, in the same order, as on the CPU."""
    from imdnet.data import DenoisingSamples
    from imdnet.training import _loader_workers, _stream

    ds = DenoisingSamples(sorted(Path(tiny_dataset).glob("*.npz")), 2, (0.1, 0.5), 3, seed=5)
    ds.set_epoch(2)
    batches = [[0, 7, 3], [11], [4, 5]]
    here = list(_stream(ds, batches, "cpu", 0))
    ahead = list(_stream(ds, batches, "cpu", 2))
    assert len(here) == len(ahead) == 3 and [len(b[0]) for b in ahead] == [3, 1, 2]
    for a, b in zip(here, ahead, strict=True):
        assert all(torch.equal(x, y) for x, y in zip(a, b, strict=True))
    assert _loader_workers(torch.device("cpu")) == 0


def test_an_error_in_a_loader_process_reaches_the_trainer_as_it_was_raised(tiny_dataset, tmp_path):
    """A bad shape file met by a loader process: the same exception type and message as in-process, not torch's
    re-raised copy of the worker's traceback."""
    from imdnet.data import DenoisingSamples
    from imdnet.training import _stream

    broken = tmp_path / "broken.npz"
    broken.write_bytes(b"not a shape file")
    ds = DenoisingSamples([broken, *sorted(Path(tiny_dataset).glob("*.npz"))], 2, (0.2,), 1)
    errors = []
    for workers in (0, 1):
        with pytest.raises(Exception) as info:
            list(_stream(ds, [[1], [0]], "cpu", workers))
        errors.append((type(info.value), str(info.value)))
    assert errors[0] == errors[1], errors
