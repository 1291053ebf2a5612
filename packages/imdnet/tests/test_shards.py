"""Packed datasets (imdnet.data.pack_dataset): the shapes in shards read back as the folder's, training from them
gives the very same batches, a pack is reproducible and can be run again."""

import json
import zipfile

import numpy as np
import pytest
import torch

from imdnet.checkpoint import load_model
from imdnet.data import DenoisingSamples, load_shape, pack_dataset, read_manifest
from imdnet.errors import ImdnetError
from imdnet.training import TrainConfig, train


@pytest.fixture(scope="module")
def packed(tiny_dataset, tmp_path_factory):
    """The four-shape session dataset in two shards (3 + 1 shapes)."""
    out = tmp_path_factory.mktemp("packed") / "data"
    pack_dataset(tiny_dataset, out, shard_size=3)
    return out


def _files(folder):
    return {p.relative_to(folder).as_posix(): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def test_the_shards_hold_the_shape_files_byte_for_byte(tiny_dataset, packed):
    manifest = read_manifest(packed)
    names = read_manifest(tiny_dataset)["shapes"]
    assert manifest["shapes"] == names and manifest["shards"] == ["shards/00000.zip", "shards/00001.zip"]
    assert sorted(_files(packed)) == ["manifest.json", "shards/00000.zip", "shards/00001.zip"]
    for k, rel in enumerate(manifest["shards"]):
        with zipfile.ZipFile(packed / rel) as zf:
            members = zf.infolist()
            assert [m.filename for m in members] == [f"{n}.npz" for n in names[3 * k : 3 * k + 3]]
            assert {m.compress_type for m in members} == {zipfile.ZIP_STORED}  # random access, no inflating
            for m in members:
                assert zf.read(m) == (tiny_dataset / m.filename).read_bytes()
                assert manifest["index"][m.filename[:-4]] == [k, m.filename]
    for name in names:  # the same path names the shape in either format
        a, b = load_shape(tiny_dataset / f"{name}.npz"), load_shape(packed / f"{name}.npz")
        assert a["meta"] == b["meta"] and a.keys() == b.keys()
        for key in a:
            if key != "meta":
                np.testing.assert_array_equal(a[key], b[key])
    with pytest.raises(ImdnetError, match="no_such_shape.npz: no such file"):
        load_shape(packed / "no_such_shape.npz")


def test_a_pack_is_reproducible_repackable_and_completes_when_run_again(tiny_dataset, packed, tmp_path):
    again = tmp_path / "again"
    pack_dataset(tiny_dataset, again, shard_size=3)
    assert _files(again) == _files(packed)
    # a killed pack left a temporary file, and an earlier pack there had more shards: both go
    pack_dataset(tiny_dataset, again, shard_size=1)
    (again / "shards" / ".00000.zip.0badf00d.tmp").write_bytes(b"half")
    assert len(pack_dataset(tiny_dataset, again, shard_size=3)["shards"]) == 2
    assert _files(again) == _files(packed)
    # a packed dataset packs again, into other shards, with the same members
    single = tmp_path / "single"
    pack_dataset(packed, single, shard_size=10)
    with zipfile.ZipFile(single / "shards" / "00000.zip") as zf:
        assert {m.filename: zf.read(m) for m in zf.infolist()} == \
            {f"{n}.npz": (tiny_dataset / f"{n}.npz").read_bytes() for n in read_manifest(tiny_dataset)["shapes"]}


def test_a_repack_stopped_after_its_first_shard_is_refused_until_run_again(tiny_dataset, packed, tmp_path,
                                                                          monkeypatch):
    """Packing again into smaller shards rewrites 00000.zip first: the earlier pack's manifest, which would point
    into it, must be gone by then."""
    import imdnet.data.shards as shards

    out = tmp_path / "out"
    pack_dataset(tiny_dataset, out, shard_size=3)  # the earlier pack: 3 + 1 shapes
    real, written = shards._write_shard, []

    def interrupted():
        raise KeyboardInterrupt

    def stopped(path, members):
        if written:  # Ctrl-C as the second shard's first member is read
            members = [(members[0][0], interrupted)]
        real(path, members)
        written.append(path.name)

    monkeypatch.setattr(shards, "_write_shard", stopped)
    with pytest.raises(KeyboardInterrupt):
        pack_dataset(tiny_dataset, out, shard_size=1)
    monkeypatch.setattr(shards, "_write_shard", real)
    assert written == ["00000.zip"] and not (out / "manifest.json").exists()
    assert sorted(p.name for p in (out / "shards").iterdir()) == ["00000.zip", "00001.zip"]  # no temporary file
    names = read_manifest(tiny_dataset)["shapes"]
    for read in (lambda: read_manifest(out), lambda: load_shape(out / f"{names[1]}.npz")):  # names[1]: was in 00000
        with pytest.raises(ImdnetError, match=r"not a complete packed dataset .*run `imd dataset pack` again"):
            read()
    assert pack_dataset(tiny_dataset, out, shard_size=1)["shards"] == [f"shards/{k:05d}.zip" for k in range(4)]
    for name in names:
        assert load_shape(out / f"{name}.npz")["meta"] == load_shape(tiny_dataset / f"{name}.npz")["meta"]


def _damage(folder, case, names):
    """Damage the copy ``folder`` of the two-shard pack (3 + 1 shapes) as ``case`` says."""
    manifest_file = folder / "manifest.json"
    manifest = json.loads(manifest_file.read_text())
    if case == "corrupt shard":
        (folder / "shards" / "00001.zip").write_bytes(b"not a zip archive")
    elif case == "missing shard":
        (folder / "shards" / "00001.zip").unlink()
    elif case == "other shard":  # a shard of another pack where this one's should be
        (folder / "shards" / "00001.zip").write_bytes((folder / "shards" / "00000.zip").read_bytes())
    elif case == "invalid json":
        manifest_file.write_text(manifest_file.read_text()[:-10])
    elif case in ("no shards", "no index"):
        del manifest[case.split()[1]]
        manifest_file.write_text(json.dumps(manifest))
    elif case == "bad index entry":
        manifest["index"][names[3]] = [7, f"{names[3]}.npz"]
        manifest_file.write_text(json.dumps(manifest))


@pytest.mark.parametrize("case, where, message", [
    ("corrupt shard", "shards/00001.zip", "damaged shard"),
    ("missing shard", "shards/00001.zip", "shard missing"),
    ("other shard", "shards/00001.zip", "no member .* does not match"),
    ("invalid json", "manifest.json", "unreadable manifest"),
    ("no shards", "manifest.json", "without its list of shards and its index"),
    ("no index", "manifest.json", "without its list of shards and its index"),
    ("bad index entry", "manifest.json", r"damaged index .*not \[shard number, member name\]"),
])
def test_a_damaged_pack_is_refused_naming_the_file(tiny_dataset, packed, tmp_path, case, where, message):
    import re
    import shutil

    names = read_manifest(tiny_dataset)["shapes"]
    folder = tmp_path / "copy"
    shutil.copytree(packed, folder)
    _damage(folder, case, names)
    with pytest.raises(ImdnetError, match=re.escape(str(folder / where)) + ": .*" + message):
        load_shape(folder / f"{names[3]}.npz")  # the shape of the second shard
    with pytest.raises(ImdnetError, match=re.escape(str(folder / where))):
        pack_dataset(folder, tmp_path / "again", shard_size=4)  # packing it again reads every shape


@pytest.mark.parametrize("case, message", [
    ("size", "shard_size must be an integer >= 1, got 0"),
    ("same", "must go to another folder than its source"),
    ("taken", "holds other files than a packed dataset"),
    ("nodata", "not a dataset folder"),
])
def test_bad_packs_are_refused(tiny_dataset, tmp_path, case, message):
    src, dst, size = tiny_dataset, tmp_path / "dst", 2
    if case == "size":
        size = 0
    elif case == "same":
        dst = tiny_dataset
    elif case == "taken":
        dst.mkdir()
        (dst / "notes.txt").write_text("mine")
    else:
        src = tmp_path
    with pytest.raises(ImdnetError, match=message):
        pack_dataset(src, dst, shard_size=size)
    assert case != "taken" or sorted(p.name for p in dst.iterdir()) == ["notes.txt"]


def test_training_from_shards_sees_the_same_batches(tiny_dataset, packed, tmp_path):
    names = read_manifest(tiny_dataset)["shapes"]
    folder = DenoisingSamples([tiny_dataset / f"{n}.npz" for n in names], r=2, samples_per_shape=2, seed=3)
    shards = DenoisingSamples([packed / f"{n}.npz" for n in names], r=2, samples_per_shape=2, seed=3)
    for i in range(len(folder)):  # every sample of the first epoch, exactly
        for a, b in zip(folder[i], shards[i]):
            assert torch.equal(a, b)
    runs = {}
    for kind, data in (("folder", tiny_dataset), ("shards", packed)):
        events = []
        cfg = TrainConfig(data=str(data), out=str(tmp_path / kind), r=2, widths=(4, 6), epochs=1, batch_size=2,
                          samples_per_shape=2, val_samples_per_shape=1, noise_levels=(0.5,), seed=0,
                          val_fraction=0.25)
        runs[kind] = train(cfg, progress=events.append), events
    (s1, events1), (s2, events2) = runs["folder"], runs["shards"]
    assert s1["train_shapes"] == s2["train_shapes"] and s1["val_shapes"] == s2["val_shapes"]
    losses = [[e.get("loss", e.get("val")) for e in events] for events in (events1, events2)]
    assert losses[0] == losses[1] and len(losses[0]) >= 3  # every step's loss and the validation, bit for bit
    a, _ = load_model(tmp_path / "folder" / "last")
    b, _ = load_model(tmp_path / "shards" / "last")
    for (k, x), (_, y) in zip(a.state_dict().items(), b.state_dict().items()):
        torch.testing.assert_close(x, y, rtol=0, atol=0, msg=k)
    assert json.loads((tmp_path / "shards" / "last" / "state.json").read_text())["config"]["data"] == str(packed)


def _digest(path):
    import hashlib

    sh = load_shape(path)
    arrays = b"".join(np.ascontiguousarray(sh[k]).tobytes() for k in sorted(sh) if k != "meta")
    return hashlib.sha256(arrays).hexdigest()


def test_several_processes_read_one_packed_dataset_at_once(tiny_dataset, packed):
    """As DDP ranks and data loader workers do: forked after the parent opened the shards, each reads on its own."""
    import multiprocessing

    names = read_manifest(packed)["shapes"]
    expected = [_digest(tiny_dataset / f"{n}.npz") for n in names]
    assert [_digest(packed / f"{n}.npz") for n in names] == expected  # the parent has the shards open now
    with multiprocessing.get_context("fork").Pool(2) as pool:
        got = pool.map(_digest, [packed / f"{n}.npz" for n in names * 4], chunksize=1)
    assert got == expected * 4
    from imdnet.data.samples import _load_meta

    assert [_load_meta(packed / f"{n}.npz") for n in names] == [load_shape(tiny_dataset / f"{n}.npz")["meta"]
                                                                 for n in names]
