"""Benchmark cells: one mesh × one noise level × several denoising methods, scored like the paper's Table 1.

For a clean mesh and a noise level b the noisy copy is made once (Gaussian noise along the vertex normals,
σ = b · mean edge length, a seed derived from ``(seed, b)``), parametrized once, and remeshed once at level
``r``; every method then denoises the same noisy copy and is scored

- in the **original connectivity**: E_θ (mean face-normal angle, degrees) and E_D (mean vertex distance) of
  its output against the clean vertices;
- on the **remeshing** (the paper's protocol): its output pushed through the *same* remesh operator as the
  noisy input (the network's icosphere output for IMD-Net), against the clean mesh pushed through it too.

IMD-Net is scored once per transfer back to the original connectivity (:data:`imdnet.pipeline.TRANSFERS`):
``"imdnet"`` is ``imd denoise``'s default (the guided transfer), ``"imdnet-normals"`` and
``"imdnet-displacement"`` the other two. All of them share the noisy copy's parametrization; their *ico*
scores are those of the same network output (they differ only in the original connectivity), and their
seconds include the parametrization.

Meshes are centred and scaled to a bounding-box diagonal of 1 first, so E_D is relative to the diagonal.
The pseudo-method ``"noisy"`` (the input itself) is always scored: it is the row every method must beat.
"""

from __future__ import annotations

import time
import zlib
from dataclasses import asdict, dataclass

import numpy as np

from imdnet.errors import ImdnetError

__all__ = ["METHODS", "IMDNET_METHODS", "CellResult", "bench_mesh", "common_cells", "noisy_copy", "summarize"]

#: The IMD-Net methods and the transfer of :func:`imdnet.pipeline.denoise_mesh` each uses: ``"imdnet"`` is
#: ``imd denoise``'s default (the guided transfer).
IMDNET_METHODS = {"imdnet": "guided", "imdnet-normals": "normals", "imdnet-displacement": "displacement"}

#: Method names ``bench_mesh`` understands (``"noisy"`` is always added).
METHODS = ("imdnet", "imdnet-normals", "imdnet-displacement", "bnf", "gnf", "taubin", "laplacian")


@dataclass
class CellResult:
    """The scores of one method on one noisy copy of one mesh (one row of ``results.csv``).

    Examples
    --------
    >>> CellResult("ball", 642, 0.2, 0, "bnf", 1.5, 1e-3, 1.4, 1e-3, 0.1).to_dict()["E_theta"]
    1.5
    """

    mesh: str
    vertices: int
    b: float
    seed: int
    method: str
    E_theta: float
    E_D: float
    E_theta_ico: float
    E_D_ico: float
    seconds: float

    def to_dict(self) -> dict:
        return asdict(self)


def _check_methods(methods) -> list[str]:
    methods = [str(m) for m in methods]
    unknown = [m for m in methods if m not in METHODS and m != "noisy"]
    if unknown:
        raise ImdnetError(f"unknown method(s) {', '.join(unknown)}; expected some of {', '.join(METHODS)}")
    if len(set(methods)) != len(methods):
        raise ImdnetError(f"methods must not repeat, got {methods}")
    return methods


def _noise_seed(seed: int, b: float, name: str) -> list[int]:
    """A seed for the noise of one (mesh, level): independent of the order and set of the other cells."""
    return [int(seed), int(round(b * 1e6)), zlib.crc32(name.encode())]


def noisy_copy(V: np.ndarray, F: np.ndarray, b: float, seed: int, name: str = "") -> np.ndarray:
    """The benchmark's noisy copy of a (normalised) clean mesh: what every method is given.

    Parameters
    ----------
    V : (n, 3) float array
    F : (m, 3) int array
        The clean mesh.
    b : float
        Noise level (σ = b · mean edge length, along the vertex normals).
    seed : int
    name : str
        The mesh's name: part of the seed, so every mesh gets its own noise.

    Returns
    -------
    V_noisy : (n, 3) float64 array
        Depends only on ``(V, F, b, seed, name)``, not on the other cells of a benchmark.

    Examples
    --------
    >>> import icosphere
    >>> V, F = icosphere.icosphere(2)
    >>> bool(np.array_equal(noisy_copy(V, F, 0.2, 0, "s"), noisy_copy(V, F, 0.2, 0, "s")))
    True
    """
    from imdnet.noise import gaussian_normal_noise

    return gaussian_normal_noise(V, F, b, seed=_noise_seed(seed, b, name))


def _normalised(V: np.ndarray) -> np.ndarray:
    """``V`` with its bounding box centred at 0 and a bounding-box diagonal of 1."""
    from sphparam.mesh import bbox_normalization

    centre, scale = bbox_normalization(V)
    return (V - centre) / scale


def bench_mesh(name: str, V, F, levels=(0.1, 0.2, 0.5), methods=("imdnet", "bnf", "gnf", "taubin"), *,
               model=None, r: int | None = None, seed: int = 0, skip=None, outputs=None) -> list[CellResult]:
    """Score ``methods`` on noisy copies of one clean mesh at every noise level.

    Parameters
    ----------
    name : str
        Mesh name (part of the noise seed and of every row).
    V : (n, 3) float array
    F : (m, 3) int array
        The clean closed genus-0 mesh (validated here; an inward orientation is fixed).
    levels : sequence of float
        Noise levels b.
    methods : sequence of str
        Names from :data:`METHODS`; ``"noisy"`` is scored in any case. ``"imdnet"`` is ``imd denoise``'s
        default (the guided transfer); ``"imdnet-normals"`` / ``"imdnet-displacement"`` run the same pipeline
        with ``transfer="normals"`` / ``"displacement"`` (:data:`IMDNET_METHODS`).
    model : IMDNet, optional
        For the ``"imdnet*"`` methods; defaults to the shipped model.
    r : int, optional
        Remeshing level of the paper-protocol scores (default: the model's).
    seed : int
        Noise and parametrization seed.
    skip : callable, optional
        ``skip(b, method) -> bool``: cells already done (a resumed run); a level whose cells are all skipped is
        not even parametrized.
    outputs : dict, optional
        If given, filled with ``outputs[(b, method)] = V_out`` (and ``outputs[(b, "clean")]``), for renders.

    Returns
    -------
    rows : list of CellResult
        One per (level, method) not skipped, in that order.

    Examples
    --------
    >>> import icosphere
    >>> from imdnet.models import IMDNet
    >>> V, F = icosphere.icosphere(3)
    >>> rows = bench_mesh("ball", V, F, levels=(0.2,), methods=("taubin",), model=IMDNet(r=2, widths=(2,)))
    >>> [row.method for row in rows]
    ['noisy', 'taubin']
    >>> rows[1].E_theta < rows[0].E_theta
    True
    """
    import sphparam
    from imdnet.checkpoint import model_parametrization
    from imdnet.data import PARAMETRIZATION
    from imdnet.metrics import angular_error, distance_error
    from sphparam.remesh import remesh

    methods = _check_methods(methods)
    methods = ["noisy"] + [m for m in methods if m != "noisy"]
    skip = skip or (lambda b, method: False)
    V, F, _ = sphparam.validate_mesh(np.asarray(V), np.asarray(F), orient=True)
    V = _normalised(V)
    if any(m in IMDNET_METHODS for m in methods) or r is None:
        if model is None:
            from imdnet.pipeline import load_default_model

            model, _ = load_default_model()
        r = model.r if r is None else int(r)
    # the map the model was trained with (the pipeline's, shared by every method)
    method_map = PARAMETRIZATION if model is None else model_parametrization(model)
    baselines = {}
    if any(m != "noisy" and m not in IMDNET_METHODS for m in methods):
        from imdnet.baselines import BASELINES

        baselines = BASELINES
    rows = []
    for b in (float(x) for x in levels):
        todo = [m for m in methods if not skip(b, m)]
        if not todo:
            continue
        noisy = noisy_copy(V, F, b, seed, name)
        t = time.perf_counter()
        S = sphparam.parametrize(noisy, F, method=method_map, seed=seed)
        t_param = time.perf_counter() - t
        rm = remesh(noisy, F, S, r)
        clean_ico = rm.apply(V)
        if outputs is not None:
            outputs[(b, "clean")] = V
        for method in todo:
            t = time.perf_counter()
            if method == "noisy":
                out, ico = noisy, rm.vertices
            elif method in IMDNET_METHODS:
                from imdnet.pipeline import denoise_mesh

                res = denoise_mesh(noisy, F, model, r=r, seed=seed, parametrization=S, transfer=IMDNET_METHODS[method])
                out, ico = res.vertices, res.icosphere_vertices
            else:
                out = baselines[method](noisy, F)
                ico = rm.apply(out)
            seconds = time.perf_counter() - t + (t_param if method in IMDNET_METHODS else 0.0)
            if outputs is not None:
                outputs[(b, method)] = out
            rows.append(CellResult(mesh=name, vertices=len(V), b=b, seed=int(seed), method=method,
                                   E_theta=float(angular_error(out, V, F)), E_D=float(distance_error(out, V)),
                                   E_theta_ico=float(angular_error(ico, clean_ico, rm.faces)),
                                   E_D_ico=float(distance_error(ico, clean_ico)),
                                   seconds=0.0 if method == "noisy" else seconds))
    return rows


def common_cells(rows, methods) -> list:
    """The rows of the (mesh, b) pairs that every one of ``methods`` scored, in their order: a table of means then
    compares the methods on the same noisy copies (a resumed or partly failed benchmark may lack some cells).

    Parameters
    ----------
    rows : sequence of CellResult or of dicts with their fields
    methods : sequence of str
        The methods every kept (mesh, b) pair must have a row of (``"noisy"`` included if it is to count).

    Returns
    -------
    rows : list
        The rows of ``rows`` (the same objects) whose (mesh, b) pair is complete.

    Examples
    --------
    >>> rows = [CellResult("a", 10, 0.1, 0, "noisy", 2.0, 0.1, 1.0, 0.1, 0.0),
    ...         CellResult("a", 10, 0.1, 0, "bnf", 1.0, 0.1, 1.0, 0.1, 0.2),
    ...         CellResult("b", 10, 0.1, 0, "noisy", 4.0, 0.3, 3.0, 0.1, 0.0)]
    >>> [(r.mesh, r.method) for r in common_cells(rows, ["noisy", "bnf"])]
    [('a', 'noisy'), ('a', 'bnf')]
    """
    def key(row):
        return (row["mesh"], row["b"]) if isinstance(row, dict) else (row.mesh, row.b)

    have: dict = {}
    for row in rows:
        have.setdefault(key(row), set()).add(row["method"] if isinstance(row, dict) else row.method)
    complete = {k for k, v in have.items() if v >= set(methods)}
    return [row for row in rows if key(row) in complete]


def summarize(rows) -> list[dict]:
    """Mean scores per (method, b) over meshes, as the paper's Table 1: a list of dicts sorted by method order.

    Examples
    --------
    >>> rows = [CellResult("a", 10, 0.1, 0, "noisy", 2.0, 0.1, 1.0, 0.1, 0.0),
    ...         CellResult("b", 10, 0.1, 0, "noisy", 4.0, 0.3, 3.0, 0.1, 0.0)]
    >>> summarize(rows)[0]["E_theta"]
    3.0
    """
    rows = [r if isinstance(r, CellResult) else CellResult(**r) for r in rows]
    order = {m: k for k, m in enumerate(("noisy",) + METHODS)}
    keys = sorted({(r.method, r.b) for r in rows}, key=lambda k: (order.get(k[0], 99), k[0], k[1]))
    table = []
    for method, b in keys:
        sel = [r for r in rows if r.method == method and r.b == b]
        table.append({"method": method, "b": b, "meshes": len(sel),
                      **{f: float(np.mean([getattr(r, f) for r in sel]))
                         for f in ("E_theta", "E_D", "E_theta_ico", "E_D_ico", "seconds")}})
    return table
