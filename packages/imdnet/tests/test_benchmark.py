"""Benchmark cells and ablation studies: the scores are the metrics of the right meshes, skipping resumes."""

import numpy as np
import pytest

import icosphere
import sphparam
from imdnet import ablations
from imdnet.benchmark import CellResult, bench_mesh, noisy_copy, summarize
from imdnet.data import PARAMETRIZATION
from imdnet.metrics import angular_error, distance_error
from imdnet.models import IMDNet
from sphparam.remesh import remesh

from .conftest import blob


def _normalised(V):
    lo, hi = V.min(axis=0), V.max(axis=0)
    return (V - (lo + hi) / 2) / np.linalg.norm(hi - lo)


@pytest.fixture(scope="module")
def cells():
    V, F = blob(0, level=3)
    model = IMDNet(r=3, widths=(2, 3))  # zero-initialised head: the network returns its input
    return V, F, model, bench_mesh("blob", V, F, (0.1, 0.3), ("imdnet", "taubin"), model=model, seed=0)


def test_one_row_per_level_and_method(cells):
    *_, rows = cells
    assert [(r.b, r.method) for r in rows] == [(b, m) for b in (0.1, 0.3) for m in ("noisy", "imdnet", "taubin")]
    assert all(isinstance(r, CellResult) and r.vertices == 642 and r.mesh == "blob" for r in rows)


def test_scores_are_the_metrics_of_the_right_meshes(cells):
    """Recompute the noisy and the Taubin rows from scratch: the paper protocol uses the noisy remesh operator."""
    from imdnet.baselines import BASELINES

    V, F, model, rows = cells
    Vn = _normalised(V)
    for b in (0.1, 0.3):
        noisy = noisy_copy(Vn, F, b, 0, "blob")
        rm = remesh(noisy, F, sphparam.parametrize(noisy, F, method=PARAMETRIZATION, seed=0), 3)
        got = {r.method: r for r in rows if r.b == b}
        assert got["noisy"].E_theta == pytest.approx(angular_error(noisy, Vn, F), rel=1e-12)
        assert got["noisy"].E_D == pytest.approx(distance_error(noisy, Vn), rel=1e-12)
        assert got["noisy"].E_theta_ico == pytest.approx(angular_error(rm.vertices, rm.apply(Vn), rm.faces),
                                                         rel=1e-12)
        out = BASELINES["taubin"](noisy, F)
        assert got["taubin"].E_theta == pytest.approx(angular_error(out, Vn, F), rel=1e-12)
        assert got["taubin"].E_theta_ico == pytest.approx(angular_error(rm.apply(out), rm.apply(Vn), rm.faces),
                                                          rel=1e-12)
        assert got["taubin"].E_theta < got["noisy"].E_theta
        # the identity network leaves the remeshing as it is: same score as the noisy remeshing
        assert got["imdnet"].E_theta_ico == pytest.approx(got["noisy"].E_theta_ico, rel=1e-6)


def test_imdnet_transfers_are_run_with_that_transfer_on_the_same_noisy_copy():
    """"imdnet-normals" is ``denoise_mesh(..., transfer="normals")`` on the benchmark's noisy copy and parametrization;
    "imdnet" is the default (guided) transfer; the icosphere scores are those of the same network output."""
    from imdnet.benchmark import METHODS
    from imdnet.pipeline import denoise_mesh

    assert METHODS[:3] == ("imdnet", "imdnet-normals", "imdnet-displacement")
    V, F = blob(1, level=3)
    model = IMDNet(r=2, widths=(2,))
    outputs = {}
    rows = bench_mesh("blob", V, F, (0.3,), ("imdnet", "imdnet-normals", "imdnet-displacement"), model=model,
                      seed=0, outputs=outputs)
    got = {r.method: r for r in rows}
    assert list(got) == ["noisy", "imdnet", "imdnet-normals", "imdnet-displacement"]
    Vv, Fv, _ = sphparam.validate_mesh(V, F, orient=True)
    Vn = _normalised(Vv)
    noisy = noisy_copy(Vn, Fv, 0.3, 0, "blob")
    S = sphparam.parametrize(noisy, Fv, method=PARAMETRIZATION, seed=0)
    for method, transfer in (("imdnet", "guided"), ("imdnet-normals", "normals")):
        res = denoise_mesh(noisy, Fv, model, r=2, seed=0, parametrization=S, transfer=transfer)
        np.testing.assert_allclose(outputs[(0.3, method)], res.vertices, rtol=0, atol=1e-12)
        assert got[method].E_theta == pytest.approx(angular_error(res.vertices, Vn, Fv), rel=1e-9)
    assert not np.allclose(outputs[(0.3, "imdnet-normals")], outputs[(0.3, "imdnet")])
    assert got["imdnet-normals"].E_theta != got["imdnet"].E_theta
    for method in ("imdnet-normals", "imdnet-displacement"):
        assert got[method].E_theta_ico == pytest.approx(got["imdnet"].E_theta_ico, rel=1e-9)
        assert got[method].seconds > 0
    assert [t["method"] for t in summarize(rows[::-1])] == ["noisy", "imdnet", "imdnet-normals",
                                                            "imdnet-displacement"]


def test_noise_grows_with_b_and_does_not_depend_on_the_other_cells(cells):
    V, F, model, rows = cells
    noisy = {r.b: r.E_theta for r in rows if r.method == "noisy"}
    assert noisy[0.1] < noisy[0.3]
    alone = bench_mesh("blob", V, F, (0.3,), ("taubin",), model=model, seed=0)
    assert alone[0].E_theta == next(r.E_theta for r in rows if r.method == "noisy" and r.b == 0.3)
    other = bench_mesh("blob", V, F, (0.3,), ("taubin",), model=model, seed=1)
    assert other[0].E_theta != alone[0].E_theta


def test_skip_resumes_only_the_missing_cells(cells):
    V, F, model, rows = cells
    done = {(r.b, r.method) for r in rows if r.method != "taubin"}
    again = bench_mesh("blob", V, F, (0.1, 0.3), ("imdnet", "taubin"), model=model, seed=0,
                       skip=lambda b, m: (b, m) in done)
    assert [(r.b, r.method) for r in again] == [(0.1, "taubin"), (0.3, "taubin")]
    assert [r.E_theta for r in again] == [r.E_theta for r in rows if r.method == "taubin"]
    assert bench_mesh("blob", V, F, (0.1,), ("taubin",), model=model, skip=lambda b, m: True) == []


def test_outputs_are_kept_for_renders(cells):
    V, F, model, _ = cells
    outputs = {}
    bench_mesh("blob", V, F, (0.1,), ("taubin",), model=model, outputs=outputs)
    assert set(outputs) == {(0.1, "clean"), (0.1, "noisy"), (0.1, "taubin")}
    assert outputs[(0.1, "clean")].shape == V.shape


def test_bad_methods_are_refused(cells):
    V, F, model, _ = cells
    with pytest.raises(ValueError, match="unknown method"):
        bench_mesh("blob", V, F, (0.1,), ("bnf", "magic"), model=model)
    with pytest.raises(ValueError, match="repeat"):
        bench_mesh("blob", V, F, (0.1,), ("bnf", "bnf"), model=model)


def test_summarize_means_per_method_and_level():
    rows = [CellResult("a", 1, 0.1, 0, "bnf", 1.0, 1.0, 1.0, 1.0, 1.0),
            CellResult("b", 1, 0.1, 0, "bnf", 3.0, 2.0, 5.0, 1.0, 3.0),
            CellResult("a", 1, 0.1, 0, "noisy", 9.0, 1.0, 1.0, 1.0, 0.0)]
    table = summarize([r.to_dict() for r in rows])
    assert [(t["method"], t["meshes"]) for t in table] == [("noisy", 1), ("bnf", 2)]
    assert table[1]["E_theta"] == 2.0 and table[1]["E_theta_ico"] == 3.0 and table[1]["seconds"] == 2.0


def test_activation_bytes_scale_with_batch_and_level():
    net = IMDNet(r=3, widths=(3, 4))
    one, two, four = (ablations.activation_bytes(net, b) for b in (1, 2, 4))
    assert four - two == pytest.approx(2 * (two - one), rel=1e-3)  # linear in the batch
    assert two - one > 0.8 * one  # mostly per-sample activations, little batch-independent memory
    big = IMDNet(r=4, widths=(3, 4))
    assert 3.0 < ablations.activation_bytes(big) / one < 5.0  # 4x the vertices


def test_widths_for_parameters_is_the_closest_geometric_choice():
    target = 50_000
    for depth in (1, 2, 3):
        w = ablations.widths_for_parameters(depth, target)
        n = IMDNet(r=4, widths=w).n_parameters()
        for w0 in (w[0] - 1, w[0] + 1):
            other = tuple(max(1, round(w0 * 1.6 ** k)) for k in range(depth + 1))
            assert abs(n - target) <= abs(IMDNet(r=4, widths=other).n_parameters() - target)
    with pytest.raises(ValueError):
        ablations.widths_for_parameters(-1, 10)


def test_subdivision_study_hausdorff_shrinks_with_r():
    V, F = blob(0, level=4)
    rows = ablations.subdivision_study([("blob", V, F)], levels=(2, 3, 4), n_samples=5000)
    h = [row["hausdorff"] for row in rows]
    assert h[0] > h[1] > h[2]
    assert [row["ico_vertices"] for row in rows] == [icosphere.n_vertices(r) for r in (2, 3, 4)]
    assert all(row["cells_zero"] + row["cells_one"] + row["cells_multi"] == row["ico_vertices"] for row in rows)


def test_parametrization_study_reports_every_method():
    V, F = blob(0, level=3)
    rows = ablations.parametrization_study([("blob", V, F)], r=3, rotations=1, n_samples=3000)
    assert [row["method"] for row in rows] == list(sphparam.METHODS)
    for row in rows:
        assert row["status"] == "bijective" or row["status"].startswith("folded")
        assert np.isfinite(row["hausdorff"]) and 0 < row["hausdorff"] < 0.2
