"""parametrize on synthetic hard cases: bijectivity, determinism, methods, errors."""

import importlib

import numpy as np
import pytest

from sphparam import (
    MeshTopologyError,
    ParametrizationError,
    check_sphere_map,
    distortion,
    parametrize,
)
from sphparam.testing import (
    assert_bijective,
    capsule,
    igl_icosphere,
    sharp_cube,
    sliver_sphere,
    star,
    tetrahedron,
    torus,
)

CASES = {
    "tetrahedron": tetrahedron,
    "icosphere": lambda: igl_icosphere(3),
    "capsule": capsule,
    "star5": star,
    "sharp_cube": sharp_cube,
    "slivers": sliver_sphere,
}


@pytest.mark.parametrize("method", ["isometric", "authalic", "dirichlet"])
@pytest.mark.parametrize("case", list(CASES))
def test_synthetic_bijective(case, method):
    V, F = CASES[case]()
    S = parametrize(V, F, method=method)
    assert_bijective(S, F, len(V))


@pytest.mark.parametrize("case", ["star5", "slivers"])
def test_deterministic(case):
    V, F = CASES[case]()
    S1 = parametrize(V, F, seed=3)
    S2 = parametrize(V, F, seed=3)
    assert np.array_equal(S1, S2)


def test_other_seed_and_high_effort_also_bijective():
    V, F = star(level=3)
    S1 = parametrize(V, F, seed=0)
    S2 = parametrize(V, F, seed=1, effort="high")
    assert_bijective(S2, F, len(V))
    assert not np.array_equal(S1, S2)
    assert distortion(V, F, S2)["energy"] <= distortion(V, F, S1)["energy"] * 1.05


def test_icosphere_maps_to_itself_up_to_rotation():
    V, F = igl_icosphere(3)
    S = parametrize(V, F)
    U, _, Wt = np.linalg.svd(V.T @ S)  # best rotation R with S @ R.T ~ V
    R = U @ Wt
    assert np.linalg.det(R) > 0
    assert np.abs(S @ R.T - V).max() < 1e-2
    assert distortion(V, F, S)["energy"] < 1.001


def test_isometric_beats_conformal_on_star():
    V, F = star()
    iso = distortion(V, F, parametrize(V, F))
    con = distortion(V, F, parametrize(V, F, method="conformal"))
    assert con["flips"] == 0
    assert iso["energy"] < 0.1 * con["energy"]
    # conformal shrinks the arms' tips exponentially, isometric keeps areas within a factor ~4
    assert iso["log_area_ratio"][0] > -1.5 > con["log_area_ratio"][0]
    # authalic keeps areas best
    aut = distortion(V, F, parametrize(V, F, method="authalic"))
    assert np.ptp(aut["log_area_ratio"]) < np.ptp(iso["log_area_ratio"])


def test_conformal_icosphere_and_centring():
    V, F = igl_icosphere(3)
    S = parametrize(V, F, method="conformal")
    assert_bijective(S, F, len(V))
    assert np.linalg.norm(S.mean(axis=0)) < 1e-3


def test_conformal_fold_raises_with_the_map():
    V, F = sliver_sphere()
    with pytest.raises(ParametrizationError) as info:
        parametrize(V, F, method="conformal")
    err = info.value
    assert err.flips > 0
    assert distortion(V, F, err.S)["flips"] == err.flips


def test_progress_callback():
    seen = []
    V, F = star(level=2)
    parametrize(V, F, progress=lambda stage, frac: seen.append((stage, frac)))
    assert seen[-1] == ("done", 1.0)
    assert {s for s, _ in seen} >= {"decimate", "refine", "optimize"}
    assert all(0.0 <= f <= 1.0 for _, f in seen)
    refine = [f for s, f in seen if s == "refine"]
    assert refine == sorted(refine)


def test_bad_arguments():
    V, F = tetrahedron()
    with pytest.raises(ValueError, match="method"):
        parametrize(V, F, method="harmonic")
    with pytest.raises(ValueError, match="effort"):
        parametrize(V, F, effort="max")
    with pytest.raises(MeshTopologyError, match="genus"):
        parametrize(*torus())


def test_check_sphere_map_rejects_folds_and_nan():
    V, F = igl_icosphere(2)
    S = V.copy()
    S[0] = -S[0]
    with pytest.raises(ParametrizationError, match="folds"):
        check_sphere_map(S, F)
    S = V.copy()
    S[3, 1] = np.nan
    with pytest.raises(ParametrizationError, match="finite"):
        check_sphere_map(S, F)


def test_check_sphere_map_rejects_double_cover():
    # every face of an octahedron positive, but the map covers the sphere twice: z -> z^2 style
    V, F = igl_icosphere(0)
    S = V.copy()
    S[:] = V
    check_sphere_map(S, F)
    # a degree-2 configuration: two copies of the tetrahedron glued as a branched cover are hard
    # to build by hand; instead test the degree criterion on a map with all det > 0 but sum != 4 pi
    Vt, Ft = tetrahedron()
    St = Vt / np.linalg.norm(Vt, axis=1, keepdims=True)
    F2 = np.concatenate([Ft, Ft])  # each face listed twice: all positive, sum of angles 8 pi
    with pytest.raises(ParametrizationError, match="degree"):
        check_sphere_map(St, F2)


def test_stuck_insertion_is_retried_with_high_effort(monkeypatch):
    mod = importlib.import_module("sphparam.parametrize")
    calls = []
    original = mod._hierarchical

    def flaky(V, F, wsd, warea, kpow, seed, eff, progress):
        calls.append(eff)
        if len(calls) == 1:
            raise ParametrizationError("could not place vertex 0 in the wedge of its parent")
        return original(V, F, wsd, warea, kpow, seed, eff, progress)

    monkeypatch.setattr(mod, "_hierarchical", flaky)
    V, F = star(level=2)
    assert_bijective(parametrize(V, F), F, len(V))
    assert calls == [mod._EFFORT["normal"], mod._EFFORT["high"]]

    def stuck(V, F, wsd, warea, kpow, seed, eff, progress):
        calls.append(eff)
        raise ParametrizationError("could not place vertex 0 in the wedge of its parent")

    monkeypatch.setattr(mod, "_hierarchical", stuck)
    calls.clear()
    with pytest.raises(ParametrizationError, match="wedge"):
        parametrize(V, F)
    assert len(calls) == 2
    calls.clear()
    with pytest.raises(ParametrizationError, match="wedge"):
        parametrize(V, F, effort="high")
    assert len(calls) == 1


def test_curvature_weights_sphere_capsule_and_flat():
    from sphparam.parametrize import _CURV_CAP, _stretch_weights

    V, F = igl_icosphere(3)  # constant curvature: all weights 1
    np.testing.assert_allclose(_stretch_weights(V, F, 1.0), 1.0, atol=1e-3)
    V, F = capsule()
    assert np.array_equal(_stretch_weights(V, F, 0.0), np.ones(len(V)))
    w = _stretch_weights(V, F, 1.0)
    assert w.min() >= 1 / _CURV_CAP and w.max() <= _CURV_CAP
    # the hemispherical caps (kappa = sqrt(2)/rho) weigh more than the cylinder rims (kappa ~ 1/rho)
    z = np.abs(V[:, 2] - V[:, 2].mean())
    cap = w[z > z.max() - 0.25]
    assert np.median(cap) > 1.0
    # a cube's flat faces: curvature only along the edges and corners, weights spread over [1/cap, cap]
    V, F = sharp_cube()
    w = _stretch_weights(V, F, 1.0)
    assert w.min() == pytest.approx(1 / _CURV_CAP) and w.max() > 1.0


def test_isometric_remesh_is_closer_than_the_dirichlet_one_on_a_capsule():
    """The stretch + curvature energy samples the long capsule better than the symmetric Dirichlet one."""
    from sphparam.hausdorff import hausdorff
    from sphparam.remesh import remesh

    V, F = capsule()
    h = {}
    for method in ("isometric", "dirichlet"):
        rm = remesh(V, F, parametrize(V, F, method=method), 4)
        h[method] = hausdorff(V, F, rm.vertices, rm.faces, n_samples=20000)["hausdorff"]
    assert h["isometric"] < 0.9 * h["dirichlet"], h
