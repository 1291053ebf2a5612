"""Back to the user's connectivity: with a perfect denoiser (an oracle network) the output must be clean."""

import numpy as np
import pytest
import torch

import icosphere
import sphparam
from imdnet.data import PARAMETRIZATION
from imdnet.metrics import angular_error
from imdnet.models import IMDNet
from imdnet.noise import gaussian_normal_noise
from imdnet.pipeline import TRANSFERS, denoise, denoise_icosphere, denoise_mesh
from sphparam.mesh import vertex_update
from sphparam.remesh import remesh

from .conftest import blob


class Oracle(IMDNet):
    """Returns the clean remeshing of the ground truth through the same operator the pipeline builds."""

    def __init__(self, r, V_clean, F):
        super().__init__(r=r, widths=(2, 2))
        self.V_clean, self.F = V_clean, F

    def forward(self, x):
        # the pipeline normalises to bbox centre 0 / diagonal 1 and parametrizes that; do the same here
        lo, hi = self.V_noisy.min(0), self.V_noisy.max(0)
        c, s = (lo + hi) / 2, np.linalg.norm(hi - lo)
        Vn, Fc, _ = sphparam.validate_mesh((self.V_noisy - c) / s, self.F, orient=True)
        S = sphparam.parametrize(Vn, Fc, method=PARAMETRIZATION)  # the pipeline's map
        clean = remesh(Vn, Fc, S, self.r).apply((self.V_clean - c) / s)
        return torch.as_tensor(clean, dtype=x.dtype)[None]


@pytest.fixture(scope="module")
def noisy_blob():
    V, F = blob(3, level=4)  # 2562 vertices
    return V, F, gaussian_normal_noise(V, F, 0.3, seed=0)


@pytest.mark.parametrize("r", [4, 5])
def test_oracle_network_gives_a_clean_mesh_in_the_original_connectivity(noisy_blob, r):
    V, F, noisy = noisy_blob
    net = Oracle(r, V, F)
    net.V_noisy = noisy
    e_noisy = angular_error(noisy, V, F)
    e_cells = angular_error(denoise_mesh(noisy, F, net, transfer="displacement", refine=0).vertices, V, F)
    e_refined = angular_error(denoise_mesh(noisy, F, net, transfer="displacement", refine=10).vertices, V, F)
    # measured (blob, 2562 vertices, b=0.3): noisy 28.5°; r=4: cells only 5.9°, + normal fitting 0.11°; r=5: exact
    assert e_refined < 0.35 * e_noisy and e_refined <= e_cells + 1e-9, (e_noisy, e_cells, e_refined)
    if r == 5:  # all 2562 vertices are alone in their cell: the displacement alone is exact
        assert e_cells < 1e-3
    # "normals" integrates the oracle's normals from the noisy positions: no exact positions, but the normals
    # approach the clean ones with the iterations (measured r=4: 28.5° → 3 it. 3.9°, 20 it. 0.76°)
    e3 = angular_error(denoise_mesh(noisy, F, net, transfer="normals").vertices, V, F)
    e20 = angular_error(denoise_mesh(noisy, F, net, transfer="normals", refine=20).vertices, V, F)
    assert e20 < e3 < 0.5 * e_noisy, (e_noisy, e3, e20)
    # the default ("guided") filters the input's own normals; the oracle's field only steers it
    res = denoise_mesh(noisy, F, net)
    assert res.transfer == "guided" and abs(res.noise_estimate - 0.3) < 0.075, res.noise_estimate
    assert angular_error(res.vertices, V, F) < 0.35 * e_noisy


def test_refine_zero_returns_the_input_and_bad_options_are_refused(noisy_blob):
    V, F, noisy = noisy_blob
    identity = IMDNet(r=3, widths=(2, 2))  # zero head: identity
    for transfer in TRANSFERS:
        np.testing.assert_allclose(denoise(noisy, F, identity, transfer=transfer, refine=0), noisy, atol=1e-6)
    # the identity's normals are the noisy remeshing's: smoother than the input faces', so the update moves it
    assert not np.allclose(denoise(noisy, F, identity), noisy, atol=1e-6)
    with pytest.raises(ValueError, match="transfer must be one of"):
        denoise_mesh(noisy, F, identity, transfer="splat")
    for bad in (-1, 2.5, True):
        with pytest.raises(ValueError, match="refine must be a non-negative integer"):
            denoise_mesh(noisy, F, identity, refine=bad)
    for kwargs, message in (({"strength": "high"}, "strength must be 'auto' or a noise level"),
                            ({"strength": -0.1}, "strength must be 'auto' or a noise level"),
                            ({"sigma_n": 0}, "sigma_n must be finite and > 0"),
                            ({"normal_iters": -3}, "normal_iters must be >= 0"),
                            ({"transfer": "normals", "sigma_g": 0.3}, "sigma_g only apply to transfer='guided'"),
                            ({"transfer": "displacement", "strength": 0.2}, "strength only apply to")):
        with pytest.raises(ValueError, match=message):
            denoise_mesh(noisy, F, identity, **kwargs)


def test_guided_strength_and_overrides_are_used_and_reported(noisy_blob):
    V, F, noisy = noisy_blob
    identity = IMDNet(r=3, widths=(2, 2))
    auto = denoise_mesh(noisy, F, identity)
    assert auto.filter["b"] == auto.noise_estimate and auto.refine == 20
    fixed = denoise_mesh(noisy, F, identity, strength=0.05, normal_iters=1, parametrization=auto.parametrization)
    assert fixed.filter["b"] == 0.05 and fixed.filter["normal_iters"] == 1
    assert fixed.noise_estimate == auto.noise_estimate  # measured in any case, reported
    # a weaker filter leaves more of the noise
    assert angular_error(fixed.vertices, V, F) > angular_error(auto.vertices, V, F)


def test_denoise_icosphere_returns_the_level_mesh(noisy_blob):
    V, F, noisy = noisy_blob
    Vi, Fi = denoise_icosphere(noisy, F, IMDNet(r=3, widths=(2, 2)))
    assert Vi.shape == (icosphere.n_vertices(3), 3) and np.array_equal(Fi, icosphere.icosphere(3)[1])


def test_vertex_update_recovers_a_plane_and_keeps_clean_meshes():
    V, F = blob(1, level=3)
    n = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    np.testing.assert_allclose(vertex_update(V, F, n, 5), V, atol=1e-12)  # already consistent: a fixed point
    noisy = gaussian_normal_noise(V, F, 0.3, seed=1)
    fitted = vertex_update(noisy, F, n, 20)
    assert angular_error(fitted, V, F) < 0.5 * angular_error(noisy, V, F)
    movable = np.arange(len(V)) % 2 == 0
    part = vertex_update(noisy, F, n, 20, movable=movable)
    assert np.array_equal(part[~movable], noisy[~movable]) and not np.allclose(part[movable], noisy[movable])
    assert np.array_equal(vertex_update(noisy, F, n, 20, movable=np.ones(len(V), bool)), fitted)


def test_unreferenced_vertices_are_returned_unchanged(noisy_blob):
    V, F, noisy = noisy_blob
    extra = np.vstack([noisy, [[5.0, 5.0, 5.0]]])  # an unreferenced vertex: validation drops it
    out = denoise(extra, F, IMDNet(r=3, widths=(2, 2)))
    assert out.shape == extra.shape and np.array_equal(out[-1], [5.0, 5.0, 5.0])


def test_a_returned_parametrization_reproduces_the_run(noisy_blob):
    V, F, noisy = noisy_blob
    net = IMDNet(r=3, widths=(2, 2))
    torch.manual_seed(0)
    for p in net.parameters():  # a non-identity network, so that the transfer matters
        p.data.normal_(0, 0.1)
    first = denoise_mesh(noisy, F, net)
    again = denoise_mesh(noisy, F, net, parametrization=first.parametrization, transfer="displacement")
    assert np.array_equal(denoise_mesh(noisy, F, net, parametrization=first.parametrization).vertices, first.vertices)
    assert np.array_equal(again.icosphere_vertices, first.icosphere_vertices)
    assert not np.allclose(again.vertices, first.vertices)


def _containing_face_slow(S: np.ndarray, F: np.ndarray, d: np.ndarray) -> int:
    """The face whose spherical triangle (cone from the origin) contains direction ``d``, by sign tests."""
    for k, (a, b, c) in enumerate(S[F]):
        if np.dot(np.cross(a, b), d) >= -1e-12 and np.dot(np.cross(b, c), d) >= -1e-12 \
                and np.dot(np.cross(c, a), d) >= -1e-12 and np.dot(a + b + c, d) > 0:
            return k
    raise AssertionError("no face contains the direction")


def test_surface_normals_are_the_clean_faces_at_corresponding_points(noisy_blob):
    V, F, noisy = noisy_blob
    res = denoise_mesh(noisy, F, IMDNet(r=3, widths=(2, 2)))
    normals = res.surface_normals_of(V)
    assert normals.shape == (len(res.icosphere_faces), 3)
    assert np.allclose(np.linalg.norm(normals, axis=1), 1.0)
    # each one is the clean normal of the face the icosphere face's spherical centroid falls in (checked on a
    # sample of faces against a brute-force search)
    S, Fc = res.parametrization, res.validated_faces
    C = icosphere.icosphere(3)[0][res.icosphere_faces].mean(axis=1)
    assert np.array_equal(res.vertex_map, np.arange(len(V)))  # validation kept every vertex in place
    n_clean = np.cross(V[Fc[:, 1]] - V[Fc[:, 0]], V[Fc[:, 2]] - V[Fc[:, 0]])
    n_clean /= np.linalg.norm(n_clean, axis=1, keepdims=True)
    for t in np.random.default_rng(0).choice(len(C), 40, replace=False):
        k = _containing_face_slow(S, Fc, C[t])
        assert np.allclose(normals[t], n_clean[k], atol=1e-12)
    # for a smooth blob the resampled clean mesh is close to the clean surface (little aliasing), much closer
    # than the noisy remeshing
    def mean_angle(X):
        c = np.cross(X[res.icosphere_faces[:, 1]] - X[res.icosphere_faces[:, 0]],
                     X[res.icosphere_faces[:, 2]] - X[res.icosphere_faces[:, 0]])
        c /= np.linalg.norm(c, axis=1, keepdims=True)
        return np.degrees(np.arccos(np.clip((c * normals).sum(axis=1), -1, 1))).mean()

    aliasing, noisy_err = mean_angle(res.icosphere_of(V)), mean_angle(res.icosphere_of(noisy))
    assert aliasing < 0.5 * noisy_err, (aliasing, noisy_err)


# ---- issue 20, Python API: a trimesh.Trimesh in and out, model= as a path, from_pretrained ----


@pytest.fixture(scope="module")
def tiny_model_file(tmp_path_factory):
    from imdnet.checkpoint import save_model

    path = tmp_path_factory.mktemp("model") / "tiny.safetensors"
    save_model(path, IMDNet(r=2, widths=(2, 2)), {"note": "untrained"})
    return path


def test_denoise_takes_a_trimesh_and_returns_one(tiny_model_file):
    """`imdnet.denoise(trimesh.Trimesh(...))` (imdnet.denoise is this function): a mesh in, a mesh out, the same
    numbers as (V, F) in."""
    import trimesh

    V, F = blob(1)
    mesh = trimesh.Trimesh(V, F, process=False)
    out = denoise(mesh, model=tiny_model_file)
    assert isinstance(out, trimesh.Trimesh) and np.array_equal(out.faces, F)
    np.testing.assert_array_equal(out.vertices, denoise(V, F, model=tiny_model_file))
    np.testing.assert_array_equal(denoise(mesh, tiny_model_file).vertices, out.vertices)  # model passed second
    ico = denoise_icosphere(mesh, model=tiny_model_file)
    assert isinstance(ico, trimesh.Trimesh) and ico.faces.shape == icosphere.icosphere(2)[1].shape


def test_model_is_a_path_or_a_loaded_model(tiny_model_file):
    """`imdnet.denoise(V, F, model="path")` (str or Path) is the same as the model loaded first."""
    from imdnet.pipeline import from_pretrained

    V, F = blob(2)
    loaded = from_pretrained(tiny_model_file)
    expected = denoise(V, F, model=loaded)
    np.testing.assert_array_equal(denoise(V, F, model=str(tiny_model_file)), expected)
    np.testing.assert_array_equal(denoise(V, F, model=tiny_model_file), expected)
    res = denoise_mesh(V, F, str(tiny_model_file))
    assert res.to_trimesh().vertices.shape == V.shape and res.to_trimesh("icosphere").vertices.shape == (162, 3)


def test_from_pretrained_carries_its_metadata(tiny_model_file):
    from imdnet.pipeline import DEFAULT_MODEL, from_pretrained, load_default_model

    model = from_pretrained(tiny_model_file)
    assert isinstance(model, IMDNet) and not model.training
    assert model.info == {"note": "untrained"} and model.source == tiny_model_file
    default = from_pretrained(None)
    assert default.source == DEFAULT_MODEL and isinstance(default.info, dict)
    again, info = load_default_model()  # the former loader: the same model and metadata, as a pair
    assert info == default.info and again.config() == default.config()
    other = from_pretrained(None, r=default.r + 1)
    assert default.info["r_trained"] == 5 and default.r == 6  # trained at r=5, stored at r=6 (docs/experiments.md)
    assert other.r == default.r + 1 and other.info["r_trained"] == 5  # the level trained at, not the stored one
    small = from_pretrained(tiny_model_file, r=3)
    assert small.r == 3 and small.info == {"note": "untrained", "r_trained": 2}  # no r_trained stored: its r


@pytest.mark.parametrize("call, error, match", [
    (lambda V, F, m: denoise(V, model=m), TypeError, "F is missing"),
    (lambda V, F, m: denoise(V, F, model=3), TypeError, "model must be None, a model file"),
    (lambda V, F, m: denoise(V, F, model="missing.safetensors"), ValueError, "missing.safetensors"),
    (lambda V, F, m: denoise_mesh(V, F, m).to_trimesh("dual"), ValueError, "connectivity must be"),
])
def test_api_input_checks(tiny_model_file, call, error, match):
    from imdnet.pipeline import from_pretrained

    V, F = blob(0)
    with pytest.raises(error, match=match):
        call(V, F, tiny_model_file)
    with pytest.raises(TypeError, match="path must be a model file"):
        from_pretrained(3)


@pytest.fixture
def maps_used(monkeypatch):
    """The ``method`` of every ``sphparam.parametrize`` call made during the test, in order."""
    seen = []
    real = sphparam.parametrize

    def spy(*args, method="isometric", **kwargs):
        seen.append(method)
        return real(*args, method=method, **kwargs)

    monkeypatch.setattr(sphparam, "parametrize", spy)
    return seen


def test_the_spherical_map_is_the_one_the_model_was_trained_with(tiny_model_file, tmp_path, maps_used):
    """`run` parametrizes with the map in the model file's metadata (`imdnet.training.train` records it), and with
    the Dirichlet map for a model that records none (the shipped default, the tiny model here)."""
    from imdnet.checkpoint import load_model, save_model
    from imdnet.pipeline import from_pretrained

    other = tmp_path / "authalic.safetensors"
    save_model(other, IMDNet(r=2, widths=(2, 2)), {"parametrization": "authalic"})
    V, F = blob(0)
    for model in (tiny_model_file, other, from_pretrained(other), load_model(other)[0]):
        denoise_mesh(V, F, model, transfer="normals", refine=0)
    assert maps_used == ["dirichlet", "authalic", "authalic", "authalic"]


def test_a_loaded_model_run_at_another_level_keeps_its_metadata(tmp_path, maps_used):
    """`denoise_mesh(V, F, model, r=...)` with a loaded model re-instantiates its weights at that level; the copy
    keeps the model's `.info` (so its recorded spherical map is still used) and `.source`, and names the level trained
    at."""
    from imdnet.checkpoint import save_model
    from imdnet.pipeline import _model, from_pretrained

    path = tmp_path / "authalic.safetensors"
    save_model(path, IMDNet(r=2, widths=(2, 2)), {"parametrization": "authalic"})
    loaded = from_pretrained(path)
    copy = _model(loaded, "cpu", 3)
    assert copy is not loaded and copy.r == 3
    assert copy.info == {"parametrization": "authalic", "r_trained": 2} and copy.source == path
    assert _model(copy, "cpu", 4).info["r_trained"] == 2  # a copy of a copy: still the level it was trained at
    assert loaded.info == {"parametrization": "authalic"}  # the caller's model is not changed
    assert _model(loaded, "cpu", 2) is loaded
    assert _model(IMDNet(r=2, widths=(2, 2)), "cpu", 3).info == {"r_trained": 2}  # no metadata: none invented

    V, F = blob(0)
    res = denoise_mesh(V, F, loaded, r=3, transfer="normals", refine=0)
    assert maps_used == ["authalic"] and res.icosphere_vertices.shape == (642, 3)
