"""Dataset building (deterministic, resumable, failures recorded) and on-the-fly training pairs."""

import json

import numpy as np
import pytest
import trimesh

from imdnet.data import DenoisingSamples, build_dataset, split_shapes
from imdnet.data.samples import load_shape
from sphparam.io import save_mesh

from .conftest import blob


def test_stored_shape_contents(tiny_dataset):
    sh = load_shape(tiny_dataset / "blob0.npz")
    V, S = sh["V"], sh["S"]
    assert sh["F"].shape[1] == 3 and sh["F"].dtype == np.int64
    np.testing.assert_allclose(np.linalg.norm(S, axis=1), 1.0, atol=1e-12)
    assert abs(np.linalg.norm(V.max(0) - V.min(0)) - 1.0) < 1e-12  # bbox diagonal normalised
    np.testing.assert_allclose((V.max(0) + V.min(0)) / 2, 0.0, atol=1e-12)
    import scipy.sparse as sp

    W = sp.csr_matrix((sh["W_data"], sh["W_indices"], sh["W_indptr"]), shape=tuple(sh["W_shape"]))
    np.testing.assert_allclose(W @ V, sh["clean"], atol=1e-15)
    assert sh["meta"]["r"] == 2 and sh["meta"]["source"] == "blob0.ply"
    manifest = json.loads((tiny_dataset / "manifest.json").read_text())
    assert manifest["shapes"] == ["blob0", "blob1", "blob2", "blob3"]


def test_build_is_deterministic_resumable_and_records_failures(tmp_path, tiny_dataset):
    src = tmp_path / "src"
    src.mkdir()
    for k in range(2):
        save_mesh(src / f"blob{k}.ply", *blob(k, level=2))
    torus = trimesh.creation.torus(major_radius=1.0, minor_radius=0.3)
    save_mesh(src / "torus.ply", np.asarray(torus.vertices), np.asarray(torus.faces))
    out = tmp_path / "data"
    rows = build_dataset([src], out, r=2)
    status = {r["name"]: r["status"] for r in rows}
    assert status == {"blob0": "built", "blob1": "built", "torus": "failed"}
    reason = next(r["reason"] for r in rows if r["name"] == "torus")
    assert "genus" in reason.lower()
    # byte-identical to the session dataset built from the same meshes
    for k in range(2):
        assert (out / f"blob{k}.npz").read_bytes() == (tiny_dataset / f"blob{k}.npz").read_bytes()
    # a second run keeps everything; a corrupted file is rebuilt identically
    good = (out / "blob1.npz").read_bytes()
    (out / "blob1.npz").write_bytes(good[: len(good) // 2])
    rows = build_dataset([src], out, r=2)
    status = {r["name"]: r["status"] for r in rows}
    assert status == {"blob0": "skipped", "blob1": "built", "torus": "failed"}
    assert (out / "blob1.npz").read_bytes() == good
    assert json.loads((out / "manifest.json").read_text())["failed"][0]["name"] == "torus"


@pytest.mark.parametrize("error", ["unreadable", "unmappable", "internal", "bug"])
def test_only_the_inputs_fault_is_a_failed_shape(tmp_path, monkeypatch, error):
    """A file that cannot be read or a mesh that cannot be mapped is recorded as a failed shape (ShapeBuildError);
    a broken invariant (InternalError) or a programming error stops the build instead of being blamed on the shape."""
    import sphparam
    from imdnet.data import ShapeBuildError, build_shape
    from imdnet.errors import InternalError

    path = tmp_path / "blob0.ply"
    save_mesh(path, *blob(0, level=2))
    raised = {"unmappable": sphparam.ParametrizationError("map folds: 3 faces with det <= 0", flips=3),
              "internal": InternalError("refinement did not restore the connectivity"),
              "bug": TypeError("unsupported operand")}
    if error == "unreadable":
        path.write_bytes(b"ply\nnot a mesh")
    else:
        def parametrize(*args, **kwargs):
            raise raised[error]

        monkeypatch.setattr(sphparam, "parametrize", parametrize)
    if error in ("unreadable", "unmappable"):
        with pytest.raises(ShapeBuildError, match="blob0.ply: "):
            build_shape(path, tmp_path / "out.npz", r=2)
        rows = build_dataset([path], tmp_path / "data", r=2)
        assert [r["status"] for r in rows] == ["failed"]
    else:
        with pytest.raises(type(raised[error])) as info:
            build_shape(path, tmp_path / "out.npz", r=2)
        assert not isinstance(info.value, ShapeBuildError)
        with pytest.raises(type(raised[error])):
            build_dataset([path], tmp_path / "data", r=2)
    assert not (tmp_path / "out.npz").exists()


def test_a_shape_stored_with_another_spherical_map_is_rebuilt(tmp_path, monkeypatch):
    import imdnet.data.build as build

    src = tmp_path / "src"
    src.mkdir()
    save_mesh(src / "blob0.ply", *blob(0, level=2))
    out = tmp_path / "data"
    build_dataset([src], out, r=2)
    assert load_shape(out / "blob0.npz")["meta"]["parametrization"] == build.PARAMETRIZATION
    assert build_dataset([src], out, r=2)[0]["status"] == "skipped"
    monkeypatch.setattr(build, "PARAMETRIZATION", "isometric")
    assert build_dataset([src], out, r=2)[0]["status"] == "built"
    assert load_shape(out / "blob0.npz")["meta"]["parametrization"] == "isometric"


def test_split_is_by_shape_and_stable():
    names = [f"shape{i}" for i in range(20)]
    train, val = split_shapes(names, 0.2, seed=3)
    assert len(val) == 4 and not set(train) & set(val) and sorted(train + val) == sorted(names)
    # independent of the order of the names; another seed gives another split
    assert split_shapes(names[::-1], 0.2, seed=3) == (train, val)
    assert split_shapes(names, 0.2, seed=4)[1] != val


def test_samples_are_reproducible_and_corresponding(tiny_dataset):
    files = sorted(tiny_dataset.glob("*.npz"))
    ds = DenoisingSamples(files, r=2, noise_levels=(0.2,), samples_per_shape=2, seed=5)
    assert len(ds) == 8
    a = ds.sample(3)
    b = ds.sample(3)
    np.testing.assert_array_equal(a[0], b[0])
    ds.set_epoch(1)
    c = ds.sample(3)
    assert not np.array_equal(a[1], c[1])  # new rotation of the spherical map: a different sampling
    noisy, clean, level = a
    assert noisy.shape == clean.shape == (162, 3) and level == 0.2
    d = np.linalg.norm(noisy - clean, axis=1)
    assert 0 < d.mean() < 0.05  # noise of 0.2 mean edge lengths on a unit-diagonal shape
    fixed = DenoisingSamples(files, r=2, seed=5, fixed=True)
    x = fixed.sample(1)
    fixed.set_epoch(7)
    np.testing.assert_array_equal(fixed.sample(1)[0], x[0])
    t_noisy, t_clean, t_b = ds[0]
    assert t_noisy.dtype.is_floating_point and t_noisy.shape == (162, 3)
    with pytest.raises(IndexError):
        ds.sample(8)


def test_noisy_parametrization_source(tiny_dataset):
    """The paper's protocol: the noisy copy is parametrized itself; clean and noisy still correspond."""
    files = sorted(tiny_dataset.glob("*.npz"))[:1]
    ds = DenoisingSamples(files, r=2, noise_levels=(0.1,), seed=2, param_source="noisy")
    noisy, clean, _ = ds.sample(0)
    ref = DenoisingSamples(files, r=2, noise_levels=(0.1,), seed=2)
    noisy_ref, _, _ = ref.sample(0)
    assert noisy.shape == clean.shape and not np.array_equal(noisy, noisy_ref)  # another map: another sampling
    assert np.linalg.norm(noisy - clean, axis=1).mean() < 0.05
    with pytest.raises(ValueError, match="param_source"):
        DenoisingSamples(files, r=2, param_source="both")


@pytest.mark.parametrize("content", [None, b"", b"not a shape file", b"PK\x03\x04 truncated zip"])
def test_an_unreadable_shape_file_is_one_line_naming_it(tmp_path, content):
    from imdnet.errors import ImdnetError

    path = tmp_path / "broken.npz"
    if content is not None:
        path.write_bytes(content)
    want = "no such file" if content is None else "not a readable shape file .*rebuild it"
    with pytest.raises(ImdnetError, match=rf"broken\.npz: {want}") as info:
        load_shape(path)
    assert "\n" not in str(info.value)


def test_a_shape_file_without_its_metadata_is_refused(tmp_path):
    from imdnet.errors import ImdnetError

    np.savez(tmp_path / "nometa.npz", V=np.zeros((3, 3)))
    with pytest.raises(ImdnetError, match="nometa.npz: not a readable shape file"):
        load_shape(tmp_path / "nometa.npz")
