"""`repair`: turn holes, soups, several components and handles into one closed, manifold genus-0 mesh.

Two paths (``mode``): ``"holes"`` fills the holes of an otherwise clean open genus-0 surface and keeps every
vertex of the input (:func:`sphparam.holes.fill_holes`); ``"voxel"`` rebuilds anything that encloses a volume;
``"auto"`` (the default) takes the holes path when it applies and the voxel path otherwise.

The voxel pipeline ("simple-point region growing"):

1. generalised winding number of the input at the centres of a voxel grid (robust to holes, soups,
   inverted or duplicated faces): a voxel is inside when ``|w| > 0.5``;
2. fill enclosed cavities, keep the largest 6-connected component;
3. topology control with the digital-topology pair (6, 26) (object 6-connected, background 26-connected):
   the object is grown from its deepest voxel by adding only *simple points*, deepest first, so it is a
   topological ball by construction and every handle is cut where the growth fronts meet last, at its
   thinnest place. The dual growth (the background grown inwards from the grid border) plugs tunnels
   instead; the variant that changes fewer voxels is kept;
4. the surface: the boundary squares of the voxels once a few simple-point flips have made the set
   *well-composed* (no two voxels touching only along an edge or at a corner, with the same for the
   background), so that it is a 2-manifold with the (6, 26) topology of the voxels: a sphere. When the
   flips get stuck, the boundary of the object's cubical complex on a grid twice as fine is used instead
   (a cell per voxel, per face-adjacent pair, per full 2x2 square and per full 2x2x2 block: always
   well-composed, same topology);
5. Taubin smoothing, quadric decimation to about the input size, final :func:`sphparam.validate_mesh`;
6. the distance to the input, both ways, along the input's principal axes as a fraction of its extent along
   each: a result too far is refused.

The voxel is fine enough for the thinnest extent of the input (at least :data:`MIN_ACROSS` voxels across it,
within :data:`MAX_VOXELS`): a voxel wider than the shape makes it several times too thick.
"""

from __future__ import annotations

import time
from contextlib import contextmanager
from dataclasses import dataclass, field

import igl
import numba as nb
import numpy as np
import scipy.ndimage as ndi
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from .errors import InternalError, MeshTopologyError, SphparamError
from .hausdorff import hausdorff
from .holes import MAX_FILL_AREA, fill_holes
from .mesh import check_arrays, taubin_smoothing
from .validate import validate_mesh

__all__ = ["MODES", "RepairResult", "repair"]

#: The values of ``repair(mode=...)``.
MODES = ("auto", "holes", "voxel")

#: Voxels of padding around the input's bounding box (the grid border is always outside).
PAD = 2
#: Smallest output size when ``target_faces`` is not given (tiny inputs such as a tetrahedron would
#: otherwise be decimated into a crude polyhedron).
MIN_FACES = 500
#: Voxels across the thinnest extent of the input (its smallest bounding-box side or principal extent) at
#: least: finer than ``resolution`` gives when the shape is thin (a 1000:1:1 ellipsoid at resolution 128 got
#: a voxel 8 times its width and came back 3.4 times too thick).
MIN_ACROSS = 8
#: Largest grid (voxels, padding included) that a thin shape's finer voxel may make: about what resolution 256
#: gives a cube. A shape too thin for it gets fewer voxels across (noted) and the distance check below decides.
MAX_VOXELS = 256**3
#: Distances are measured along the input's principal axes, each as a fraction of the input's extent along it
#: (both meshes scaled so that those extents are 1): a tip of a 1000:1 needle shortened by a voxel is nothing, a
#: thin side moved by a voxel is a lot. Refused when a point of the input (the part kept: not the components
#: dropped, nor the walls of the cavities filled) is farther from the result than this: a result too thick, or
#: a lost part. The voxel quantisation gives up to 0.16 at resolution 16 (tests/test_repair.py, the corpus).
MAX_INPUT_DISTANCE = 0.25
#: Refused when a point of the result is farther from the input than this (same units). Larger: the lid over a
#: hole and the cap of a cut handle lie away from the input by design (0.49 on the open cube's lid).
MAX_RESULT_DISTANCE = 0.75


@dataclass
class RepairResult:
    """What :func:`repair` made and what it changed.

    Attributes
    ----------
    V : (n, 3) float64 array
        Vertices of the repaired mesh, in the input's coordinates. On the ``"clean"`` and ``"holes"`` paths
        the input's own vertices (``vertex_map``), then, for ``"holes"``, the new vertices of the patches.
    F : (m, 3) int64 array
        Triangles, counter-clockwise seen from outside; ``(V, F)`` passes :func:`sphparam.check_mesh`.
    genus_before : int or None
        Genus of the input when it is a single closed, manifold, consistently wound mesh; ``None``
        otherwise (then ``problem_before`` says why).
    problem_before : str or None
        The first :func:`sphparam.check_mesh` failure of the input (e.g. ``"[boundary] mesh is open: 12
        boundary edges"``); ``None`` when the input already was a closed genus-0 mesh.
    genus_after : int
        Always 0 (checked).
    components_before : int
        Connected components of the input (vertices at identical positions count as shared).
    voxel_genus : int
        Genus of the voxelised shape before the topology control (0 when no handle had to be cut, and on the
        paths without voxels).
    hausdorff : dict
        :func:`sphparam.hausdorff` between the input (A, the normaliser) and the result: ``hausdorff``,
        ``mean``, ``rms`` ... as fractions of the input's bounding-box diagonal (``bbox_diagonal``).
    distance : dict
        What is checked: ``hausdorff`` and ``mean``, the same in the input's units; ``input_to_result`` and
        ``result_to_input``, the one-sided maxima along the input's principal axes, each as a fraction of the
        input's extent along it (``extents``, in the input's units), measured on the part of the input that
        was kept (``kept_all``: False when components were dropped or cavity walls filled); their limits
        ``input_to_result_max`` and ``result_to_input_max`` (:data:`MAX_INPUT_DISTANCE`,
        :data:`MAX_RESULT_DISTANCE`).
    notes : list of str
        Human-readable account of what changed.
    voxel_size : float
        Edge of one voxel, in the input's units (what the voxel path would use, on the other paths).
    seconds : dict
        Wall time per stage.
    method : str
        The path that made the result: ``"clean"`` (the input already was a closed genus-0 mesh: only
        welded, unreferenced vertices dropped, flipped outwards), ``"holes"`` or ``"voxel"``.
    holes : list of int
        Boundary edges of each hole filled (``"holes"`` path; empty otherwise).
    vertex_map : (n_in,) int64 array or None
        Input vertex → its index in ``V`` (-1 when dropped) on the ``"clean"`` and ``"holes"`` paths; ``None``
        on the voxel path, which keeps no input vertex.

    Examples
    --------
    >>> from sphparam.testing import igl_icosphere
    >>> res = repair(*igl_icosphere(2))
    >>> res.notes, res.genus_before, res.hausdorff["hausdorff"] < 1e-12
    (['the input already is a closed genus-0 mesh: nothing to repair'], 0, True)
    >>> V, F = igl_icosphere(2)
    >>> res = repair(V, F[3:])                     # three faces missing: one hole, filled
    >>> res.method, res.holes, bool(np.array_equal(res.V[: len(V)], V))
    ('holes', [5], True)
    """

    V: np.ndarray
    F: np.ndarray
    genus_before: int | None
    problem_before: str | None
    genus_after: int
    components_before: int
    voxel_genus: int
    hausdorff: dict
    notes: list[str] = field(default_factory=list)
    voxel_size: float = 0.0
    seconds: dict = field(default_factory=dict)
    distance: dict = field(default_factory=dict)
    method: str = "voxel"
    holes: list = field(default_factory=list)
    vertex_map: np.ndarray | None = None


def repair(V, F, resolution: int = 128, target_faces: int | None = None, *, mode: str = "auto",
           force: bool = False, max_fill_area: float = MAX_FILL_AREA, smooth_iterations: int = 8,
           hausdorff_samples: int = 50_000, seed: int = 0) -> RepairResult:
    """Make any triangle soup that encloses a volume one closed, manifold, outward genus-0 mesh.

    An input that already passes :func:`sphparam.validate_mesh` (with ``orient=True``) is returned cleaned
    and unchanged otherwise, unless ``force``. An open surface whose only problem is its holes is closed by
    :func:`sphparam.holes.fill_holes` (``mode="holes"`` or ``"auto"``): every input vertex is kept, bit for
    bit and in order, a small patch per hole is appended. Everything else (``mode="voxel"``, or ``"auto"``
    when the holes path does not apply: several components, non-manifold edges, handles, a hole larger than
    ``max_fill_area``) goes through the voxel pipeline of this module's docstring: geometry is quantised to
    the voxel size, details thinner than about one voxel are lost, and handles are cut (or tunnels plugged)
    over about one voxel. The result is deterministic.

    Parameters
    ----------
    V : (n, 3) real array
        Vertex positions (unreferenced vertices are ignored).
    F : (m, 3) integer array
        Triangles: open, unwelded, non-manifold, inconsistently oriented or in several pieces are all fine.
    resolution : int
        Voxels along the longest side of the bounding box (16 to 256), or more when the shape is thin: at
        least :data:`MIN_ACROSS` across its thinnest extent (within :data:`MAX_VOXELS` voxels).
    target_faces : int, optional
        Faces of the rebuilt mesh; default: the input's face count, at least ``MIN_FACES`` (500). Not used
        when a valid input is returned as it is.
    mode : {"auto", "holes", "voxel"}
        Which path: ``"holes"`` refuses (``MeshTopologyError`` with test ``holes``) what hole filling cannot
        fix; ``"auto"`` falls back to the voxel path then, and says why in ``notes``.
    force : bool
        Rebuild through the voxels even when the input is already a closed genus-0 mesh (``mode`` "auto"
        or "voxel").
    max_fill_area : float
        Largest patch of the holes path, as a fraction of the input's surface area
        (:data:`sphparam.holes.MAX_FILL_AREA`, 5 %).
    smooth_iterations : int
        Taubin smoothing passes over the voxel surface before decimation (0 keeps the staircase).
    hausdorff_samples : int
        Random surface samples per side for the reported Hausdorff distance.
    seed : int
        Seed of those samples.

    Returns
    -------
    result : RepairResult
        The mesh and the report (genus before and after, components, Hausdorff, notes, timings).

    Raises
    ------
    MeshTopologyError
        A ``ValueError``: with the failed test ``shape``, ``dtype`` (also a ``TypeError``), ``finite`` or
        ``index`` for unusable arrays (nothing reaches libigl before these checks), ``holes`` when
        ``mode="holes"`` cannot close the input (the message says why: e.g. a hole too large), or ``repair`` when the
        input encloses no volume at this resolution, the result failed the final check, or it is too far from
        the input (:data:`MAX_INPUT_DISTANCE`, :data:`MAX_RESULT_DISTANCE`; the message gives the distances).
    ValueError
        For a ``resolution`` or ``target_faces`` out of range, an unknown ``mode``, or ``force`` with
        ``mode="holes"``.

    Examples
    --------
    >>> from sphparam import check_mesh
    >>> from sphparam.testing import torus
    >>> V, F = torus()
    >>> res = repair(V, F, resolution=32, hausdorff_samples=1000)
    >>> res.genus_before, res.voxel_genus, res.genus_after, res.components_before
    (1, 1, 0, 1)
    >>> check_mesh(res.V, res.F)
    """
    seconds: dict[str, float] = {}
    t0 = time.perf_counter()
    _check_options(resolution, target_faces, mode, force)
    inp = _prepare(V, F, resolution)
    seconds["check"] = time.perf_counter() - t0
    if inp.clean is not None and not force:
        return _clean_result(inp, target_faces, seconds, hausdorff_samples, seed)
    notes: list[str] = [] if inp.problem is None else [f"input: {inp.problem}"]
    if mode != "voxel" and not force:
        res = _holes_path(inp, mode, max_fill_area, notes, seconds, hausdorff_samples, seed)
        if res is not None:
            return res
    return _voxel_path(inp, resolution, target_faces, smooth_iterations, notes, seconds, hausdorff_samples, seed)


@dataclass
class _Input:
    """:func:`repair`'s input, checked and diagnosed: what its three paths share."""

    V: np.ndarray  # (n, 3) float64, the checked arrays
    F: np.ndarray  # (m, 3) int64
    Vu: np.ndarray  # (n', 3) the referenced vertices only, in order
    Fu: np.ndarray  # (m, 3) indexing Vu
    lo: np.ndarray  # (3,) bounding box of Vu
    hi: np.ndarray
    scale: float  # the longest side of that box
    thin: float  # the thinnest extent (_thinnest)
    h: float  # the voxel edge, in units of scale (_voxel)
    genus: int | None  # _diagnose: the genus, the first problem, its test, the cleaned mesh when valid
    problem: str | None
    test: str | None
    clean: tuple | None
    components: int  # connected components (_components)


@contextmanager
def _timed(seconds: dict, stage: str):
    """Record the wall time of the block as ``seconds[stage]`` (not when it raises)."""
    t = time.perf_counter()
    yield
    seconds[stage] = time.perf_counter() - t


def _check_options(resolution, target_faces, mode, force) -> None:
    """Raise :class:`SphparamError` for a ``resolution``, ``target_faces``, ``mode`` or ``force`` that is refused."""
    if isinstance(resolution, bool) or not isinstance(resolution, (int, np.integer)) or not 16 <= resolution <= 256:
        raise SphparamError(f"resolution must be an integer in 16..256, got {resolution!r}")
    if target_faces is not None and (isinstance(target_faces, bool) or not isinstance(target_faces, (int, np.integer))
                                     or target_faces < 4):
        raise SphparamError(f"target_faces must be an integer >= 4 or None, got {target_faces!r}")
    if mode not in MODES:
        raise SphparamError(f"mode must be one of {', '.join(MODES)}, got {mode!r}")
    if force and mode == "holes":
        raise SphparamError("force rebuilds through the voxels: it needs mode='voxel' or 'auto', not 'holes'")


def _prepare(V, F, resolution: int) -> _Input:
    """Check the arrays, drop the unreferenced vertices, choose the voxel and diagnose the input."""
    V, F = check_arrays(V, F)
    used = np.unique(F)
    remap = np.full(len(V), -1, dtype=np.int64)
    remap[used] = np.arange(len(used))
    Vu = np.ascontiguousarray(V[used])
    Fu = np.ascontiguousarray(remap[F])
    lo, hi = Vu.min(axis=0), Vu.max(axis=0)
    scale = float((hi - lo).max())
    if not scale > 0.0:
        raise MeshTopologyError("repair", "all vertices coincide: the input encloses no volume")
    thin = _thinnest(Vu)
    h = _voxel(lo, hi, scale, thin, resolution)  # in units of the longest side
    genus, problem, test, clean = _diagnose(V, F)
    return _Input(V=V, F=F, Vu=Vu, Fu=Fu, lo=lo, hi=hi, scale=scale, thin=thin, h=h, genus=genus, problem=problem,
                  test=test, clean=clean, components=_components(Vu, Fu))


def _clean_result(inp: _Input, target_faces, seconds, samples, seed) -> RepairResult:
    """The :class:`RepairResult` of an input that already is a closed genus-0 mesh: cleaned, otherwise unchanged."""
    Vc, Fc, report = inp.clean
    notes = ["the input already is a closed genus-0 mesh: nothing to repair"]
    if target_faces is not None:
        notes.append("target_faces not used: the mesh is returned as it is (force=True rebuilds it)")
    if report["flipped"]:
        notes.append("faces were flipped to point outwards")
    for key, what in (("merged_vertices", "duplicate vertices merged"),
                      ("removed_unreferenced", "unreferenced vertices removed")):
        if report[key]:
            notes.append(f"{report[key]} {what}")
    with _timed(seconds, "verify"):
        d = hausdorff(inp.Vu, inp.Fu, Vc, Fc, n_samples=samples, seed=seed)
    return RepairResult(V=Vc, F=Fc, genus_before=0, problem_before=None, genus_after=0, components_before=1,
                        voxel_genus=0, hausdorff=d, notes=notes, voxel_size=inp.h * inp.scale, seconds=seconds,
                        distance=_distance(d, inp.Vu, inp.Fu, Vc, Fc, True, samples, seed), method="clean",
                        vertex_map=report["vertex_map"])


def _holes_path(inp: _Input, mode, max_fill_area, notes, seconds, samples, seed) -> RepairResult | None:
    """The holes path (:func:`fill_holes`); None, with a note saying why, when it does not apply and ``mode`` lets
    the voxel path take over."""
    t = time.perf_counter()
    try:
        if inp.test != "boundary":  # holes must be the first problem check_mesh finds, or filling cannot help
            raise MeshTopologyError("holes", f"mode='holes' only fills holes, and the input has another problem: "
                                             f"{inp.problem}; use mode='voxel'")
        Vh, Fh, filled = fill_holes(inp.V, inp.F, max_fill_area=max_fill_area)
    except MeshTopologyError as e:
        if mode == "holes" or e.test != "holes":
            raise
        why = "it only fills holes" if inp.test != "boundary" else _reason(e)
        notes.append(f"rebuilt through voxels: the holes path does not apply ({why})")
        seconds["holes"] = time.perf_counter() - t
        return None
    seconds["holes"] = time.perf_counter() - t
    return _holes_result(inp, Vh, Fh, filled, notes, seconds, samples, seed)


def _voxel_path(inp: _Input, resolution, target_faces, smooth_iterations, notes, seconds, samples,
                seed) -> RepairResult:
    """The voxel path of the module's docstring: voxelize, keep the largest solid, make it a topological ball, its
    surface, decimate, check the result and its distance to the input."""
    _voxel_notes(inp, resolution, notes)
    centre = 0.5 * (inp.lo + inp.hi)
    Vn = np.ascontiguousarray((inp.Vu - centre) / inp.scale)  # longest side 1, centred: scale-free from here on
    with _timed(seconds, "voxelize"):
        origin, occ = _voxelize(Vn, inp.Fu, inp)
    with _timed(seconds, "components"):
        M = _largest_solid(occ, resolution, inp.h * inp.scale, notes)
    with _timed(seconds, "topology"):
        voxel_genus = _solid_genus(M)
        X, topo_note = _genus_zero(M)
        if topo_note:
            notes.append(topo_note)
    with _timed(seconds, "surface"):
        Vs, Fs = _smooth_surface(X, origin, inp.h, smooth_iterations, notes)
    with _timed(seconds, "decimate"):
        target = int(target_faces) if target_faces is not None else max(len(inp.Fu), MIN_FACES)
        Vd, Fd, dnote = _decimate(Vs, Fs, target)
        notes.append(f"voxel surface of {len(Fs)} faces {dnote}")
    with _timed(seconds, "verify"):
        Vout, Fout, d, dist = _verified(inp, np.ascontiguousarray(Vd * inp.scale + centre), Fd, Vn, M, origin,
                                        bool(topo_note), notes, samples, seed)
    _refuse_far(dist, inp.h * inp.scale, inp.thin)
    return RepairResult(V=Vout, F=Fout, genus_before=inp.genus, problem_before=inp.problem, genus_after=0,
                        components_before=inp.components, voxel_genus=voxel_genus, hausdorff=d, notes=notes,
                        voxel_size=inp.h * inp.scale, seconds=seconds, distance=dist)


def _voxel_notes(inp: _Input, resolution: int, notes: list) -> None:
    """Notes on what the voxel path starts from: several components, a voxel finer than ``resolution`` gives."""
    h, scale, thin = inp.h, inp.scale, inp.thin
    if inp.components > 1 and not (inp.problem or "").startswith("[components]"):
        notes.append(f"input has {inp.components} connected components")
    if h < 1.0 / resolution:
        across = thin / (h * scale)
        notes.append(f"voxel {h * scale:.3g}, finer than resolution {resolution} gives ({scale / resolution:.3g}): "
                     f"{across:.3g} voxels across the thinnest extent {thin:.3g}"
                     + (f" (at most {MAX_VOXELS} voxels)" if across < MIN_ACROSS - 1e-9 else ""))


def _voxelize(Vn: np.ndarray, Fu: np.ndarray, inp: _Input) -> tuple[np.ndarray, np.ndarray]:
    """The centre of voxel (0, 0, 0) and the occupancy grid of the normalised input ``(Vn, Fu)``, two layers of
    outside around it."""
    # n voxels per axis centred on the bbox: a bbox side that is a whole number of voxels lies halfway
    # between voxel centres (no centre on an axis-aligned face, where the winding number is 1/2)
    h = inp.h
    shape = _grid_shape(inp.lo, inp.hi, inp.scale, h)
    origin = -0.5 * (np.array(shape) - 1) * h  # centre of voxel (0, 0, 0)
    occ = _occupancy(Vn, Fu, origin, h, shape)
    # two layers of outside around everything (the growth reads 26 neighbours without bounds checks)
    occ[[0, 1, -2, -1], :, :] = occ[:, [0, 1, -2, -1], :] = occ[:, :, [0, 1, -2, -1]] = False
    return origin, occ


def _largest_solid(occ: np.ndarray, resolution: int, voxel: float, notes: list) -> np.ndarray:
    """The occupancy with its enclosed cavities filled, reduced to its largest 6-connected component (noted)."""
    n_occ = int(occ.sum())
    filled = ndi.binary_fill_holes(occ, structure=np.ones((3, 3, 3), dtype=bool))  # 26-connected background
    n_cav = int(filled.sum()) - n_occ
    if n_cav:
        notes.append(f"filled {n_cav} voxels of enclosed cavities")
    labels, nlab = ndi.label(filled)  # default structure: 6-connectivity, the object side of the (6, 26) pair
    if nlab == 0:
        raise MeshTopologyError(
            "repair", f"the input encloses no volume at resolution {resolution} (it is open and flat, or "
                      f"thinner than one voxel of {voxel:.3g}); a higher resolution may help")
    sizes = np.bincount(labels.reshape(-1))[1:]
    keep = int(np.argmax(sizes)) + 1
    if nlab > 1:
        dropped = int(sizes.sum() - sizes[keep - 1])
        notes.append(f"kept the largest of {nlab} voxel components ({int(sizes[keep - 1])} voxels), "
                     f"dropped {nlab - 1} ({dropped} voxels)")
    return labels == keep


def _smooth_surface(X: np.ndarray, origin: np.ndarray, h: float, iterations: int,
                    notes: list) -> tuple[np.ndarray, np.ndarray]:
    """The voxel set's surface (checked to be a sphere), Taubin-smoothed ``iterations`` times."""
    Vs, Fs, surf_note = _voxel_surface(X, origin, h)
    if surf_note:
        notes.append(surf_note)
    _check_sphere(Vs, Fs)
    return taubin_smoothing(Vs, Fs, iterations=iterations), Fs


def _verified(inp: _Input, Vout, Fd, Vn, M, origin, cut: bool, notes, samples, seed):
    """The final :func:`validate_mesh` of the rebuilt mesh (in the input's units), its Hausdorff distance and
    :attr:`RepairResult.distance` to the input, and the note that reports them: ``(V, F, hausdorff, distance)``."""
    try:
        Vout, Fout, report = validate_mesh(Vout, Fd, orient=True)
    except MeshTopologyError as e:
        raise MeshTopologyError("repair", f"the repaired mesh failed the final check: {e}") from None
    if report["flipped"]:  # pragma: no cover - the cuberille is built outward
        notes.append("faces were flipped to point outwards")
    d = hausdorff(inp.Vu, inp.Fu, Vout, Fout, n_samples=samples, seed=seed)
    kept = _kept_faces(Vn, inp.Fu, M, origin, inp.h)
    Vk, Fk = _kept_input(inp.Vu, inp.Fu, kept)
    dist = _distance(d, Vk, Fk, Vout, Fout, bool(kept.all()), samples, seed)
    absolute = d["hausdorff"] * d["bbox_diagonal"]
    notes.append(f"Hausdorff distance to the input: {absolute:.3g} ({d['hausdorff']:.3g} of the bbox diagonal, "
                 f"{absolute / (inp.h * inp.scale):.2f} voxels), mean {d['mean'] * d['bbox_diagonal']:.2g}; along "
                 f"the input's principal axes, as fractions of its extent along each (thinnest {inp.thin:.3g}): "
                 f"{dist['input_to_result']:.3g} from the input{'' if dist['kept_all'] else ' kept'} to the result, "
                 f"{dist['result_to_input']:.3g} back"
                 + ("; its maximum is where the new surface closes a cut or a plug" if cut else ""))
    return Vout, Fout, d, dist


def _kept_input(Vu: np.ndarray, Fu: np.ndarray, kept: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The input less the faces not ``kept`` (:func:`_kept_faces`), renumbered: what the result must approach."""
    if kept.all():
        return Vu, Fu
    used_k = np.unique(Fu[kept])
    renum = np.full(len(Vu), -1, dtype=np.int64)
    renum[used_k] = np.arange(len(used_k))
    return np.ascontiguousarray(Vu[used_k]), np.ascontiguousarray(renum[Fu[kept]])


def _refuse_far(dist: dict, voxel: float, thin: float) -> None:
    """Raise :class:`MeshTopologyError` (test ``repair``) when the result is farther from the input than allowed."""
    for key, what in (("input_to_result", "a point of the input is {:.3g} of the input's extent from the result"),
                      ("result_to_input", "a point of the result is {:.3g} of the input's extent from the input")):
        if dist[key] > dist[key + "_max"]:
            raise MeshTopologyError(
                "repair", f"the repaired mesh is too far from the input: {what.format(dist[key])} (along its "
                          f"principal axes; at most {dist[key + '_max']:.3g}), with voxels of {voxel:.3g} for a "
                          f"thinnest extent of {thin:.3g}; a higher resolution may help")


def _reason(e: MeshTopologyError) -> str:
    """The message of a holes-path refusal without its test tag and its advice (the caller falls back)."""
    return str(e).removeprefix(f"[{e.test}] ").removesuffix("; use mode='voxel'")


def _holes_result(inp: _Input, Vh, Fh, filled, notes, seconds, samples, seed) -> RepairResult:
    """The :class:`RepairResult` of the holes path, with its distance to the input."""
    t = time.perf_counter()
    n = len(filled["holes"])
    kept = "every input vertex kept" if filled["merged_vertices"] + filled["removed_unreferenced"] == 0 else \
        (f"the input's vertices kept ({filled['merged_vertices']} coincident ones merged, "
         f"{filled['removed_unreferenced']} unreferenced dropped)")
    notes.append(f"filled {n} hole{'s' if n > 1 else ''} ({', '.join(map(str, filled['holes']))} boundary edges; "
                 f"{filled['new_vertices']} vertices and {filled['new_faces']} faces added, "
                 f"{100 * filled['fill_area']:.2g}% of the surface area): {kept}")
    if filled["flipped"]:
        notes.append("faces were flipped to point outwards")
    d = hausdorff(inp.Vu, inp.Fu, Vh, Fh, n_samples=samples, seed=seed)
    dist = _distance(d, inp.Vu, inp.Fu, Vh, Fh, True, samples, seed)
    absolute = d["hausdorff"] * d["bbox_diagonal"]
    notes.append(f"Hausdorff distance to the input: {absolute:.3g} ({d['hausdorff']:.3g} of the bbox diagonal): "
                 "how far the patches reach from the rims of their holes")
    seconds["verify"] = time.perf_counter() - t
    return RepairResult(V=Vh, F=Fh, genus_before=inp.genus, problem_before=inp.problem, genus_after=0,
                        components_before=inp.components, voxel_genus=0, hausdorff=d, notes=notes,
                        voxel_size=inp.h * inp.scale, seconds=seconds, distance=dist, method="holes",
                        holes=list(filled["holes"]), vertex_map=filled["vertex_map"])


def _thinnest(V: np.ndarray) -> float:
    """The smallest of the bounding-box sides and the principal extents of the points ``V``."""
    X = V - V.mean(axis=0)
    axes = np.linalg.svd(X, full_matrices=False)[2]  # (3, 3) principal directions
    return float(min(np.ptp(V, axis=0).min(), np.ptp(X @ axes.T, axis=0).min()))


def _grid_shape(lo: np.ndarray, hi: np.ndarray, scale: float, h: float) -> tuple[int, int, int]:
    """Voxels per axis (padding included) for a voxel ``h`` in units of the longest side ``scale``."""
    return tuple(max(int(np.ceil((hi[a] - lo[a]) / scale / h - 1e-9)), 1) + 2 * PAD for a in range(3))


def _voxel(lo: np.ndarray, hi: np.ndarray, scale: float, thin: float, resolution: int) -> float:
    """The voxel edge in units of the longest side: ``1 / resolution``, or finer for :data:`MIN_ACROSS` voxels
    across the thinnest extent ``thin``, but not so fine that the grid outgrows :data:`MAX_VOXELS`."""
    h = 1.0 / resolution
    h_thin = thin / scale / MIN_ACROSS
    if not 0.0 < h_thin < h:  # thick enough, or flat (then nothing encloses a volume: the caller says so)
        return h
    h_fit = max(h_thin, float(np.prod((hi - lo) / scale)) ** (1 / 3) / MAX_VOXELS ** (1 / 3))
    while np.prod(_grid_shape(lo, hi, scale, h_fit), dtype=np.float64) > MAX_VOXELS:
        h_fit *= 1.02
    return min(h, h_fit)


def _kept_faces(Vn: np.ndarray, F: np.ndarray, M: np.ndarray, origin: np.ndarray, h: float) -> np.ndarray:
    """(m,) bool: the faces of the input's connected components that touch the boundary of the voxel object
    ``M`` that was kept (a vertex with voxels of ``M`` and of its outside among its 27 nearest); the others are
    components dropped (far from ``M``) or cavity walls filled (deep inside it)."""
    idx = np.rint((Vn - origin) / h).astype(np.int64)  # (n, 3) nearest voxel centre
    shape = np.array(M.shape)
    inside = np.zeros(len(Vn), dtype=bool)
    outside = np.zeros(len(Vn), dtype=bool)
    for off in np.stack(np.meshgrid(*[(-1, 0, 1)] * 3, indexing="ij"), axis=-1).reshape(-1, 3):
        q = np.clip(idx + off, 0, shape - 1)
        m = M[q[:, 0], q[:, 1], q[:, 2]]
        inside |= m
        outside |= ~m
    _, weld = np.unique(Vn, axis=0, return_inverse=True)  # components as in _components: shared positions join
    G = weld.reshape(-1)[F]
    n = int(G.max()) + 1
    a = np.concatenate([G[:, 0], G[:, 1]])
    b = np.concatenate([G[:, 1], G[:, 2]])
    _, lab = connected_components(sp.coo_matrix((np.ones(len(a)), (a, b)), shape=(n, n)), directed=False)
    keep = np.zeros(int(lab.max()) + 1, dtype=bool)
    keep[lab[weld.reshape(-1)[inside & outside]]] = True
    return keep[lab[G[:, 0]]]


def _distance(d: dict, Vk: np.ndarray, Fk: np.ndarray, Vout: np.ndarray, Fout: np.ndarray, kept_all: bool,
              samples: int, seed: int) -> dict:
    """:attr:`RepairResult.distance`: ``d``, the Hausdorff distance between the input and the result, in the input's
    units, and the one-sided distances between the input kept ``(Vk, Fk)`` and the result along ``Vk``'s principal
    axes, each scaled by ``Vk``'s extent along it."""
    c = Vk.mean(axis=0)
    axes = np.linalg.svd(Vk - c, full_matrices=False)[2]  # (3, 3) principal directions
    extent = np.ptp((Vk - c) @ axes.T, axis=0)
    extent = np.maximum(extent, 1e-12 * extent.max())
    dn = hausdorff(np.ascontiguousarray(((Vk - c) @ axes.T) / extent), Fk,
                   np.ascontiguousarray(((Vout - c) @ axes.T) / extent), Fout, n_samples=samples, seed=seed)
    return {"hausdorff": d["hausdorff"] * d["bbox_diagonal"], "mean": d["mean"] * d["bbox_diagonal"],
            "input_to_result": dn["a_to_b"] * dn["bbox_diagonal"],
            "result_to_input": dn["b_to_a"] * dn["bbox_diagonal"],
            "extents": [float(e) for e in extent], "kept_all": kept_all,
            "input_to_result_max": MAX_INPUT_DISTANCE, "result_to_input_max": MAX_RESULT_DISTANCE}


def _occupancy(V: np.ndarray, F: np.ndarray, origin: np.ndarray, h: float, shape) -> np.ndarray:
    """``|generalised winding number| > 1/2`` at the voxel centres ``origin + h * index``, in slabs."""
    yz = np.stack(np.meshgrid(origin[1] + h * np.arange(shape[1]), origin[2] + h * np.arange(shape[2]),
                              indexing="ij"), axis=-1).reshape(-1, 2)
    occ = np.zeros(shape, dtype=bool)
    step = max(1, 2_000_000 // len(yz))
    for i0 in range(0, shape[0], step):
        xs = origin[0] + h * np.arange(i0, min(i0 + step, shape[0]))
        Q = np.concatenate([np.repeat(xs, len(yz))[:, None], np.tile(yz, (len(xs), 1))], axis=1)
        W = np.asarray(igl.fast_winding_number(V, F, np.ascontiguousarray(Q)))
        occ[i0 : i0 + len(xs)] = (np.abs(W) > 0.5).reshape(len(xs), shape[1], shape[2])
    return occ


def _diagnose(V, F):
    """Genus of the input (None unless one closed, consistently wound manifold), its first problem (None if
    it is valid) and that problem's test name, and, when valid, ``validate_mesh(V, F, orient=True)``."""
    try:
        clean = validate_mesh(V, F, orient=True)
    except MeshTopologyError as e:
        return (int(e.count) if e.test == "genus" else None), str(e), e.test, None
    return 0, None, None, clean


def _components(V: np.ndarray, F: np.ndarray) -> int:
    """Connected components of the faces, vertices at identical positions being one."""
    _, inv = np.unique(V, axis=0, return_inverse=True)
    G = inv.reshape(-1)[F]
    n = int(G.max()) + 1
    a = np.concatenate([G[:, 0], G[:, 1]])
    b = np.concatenate([G[:, 1], G[:, 2]])
    adj = sp.coo_matrix((np.ones(len(a)), (a, b)), shape=(n, n))
    used = np.zeros(n, dtype=bool)
    used[G.reshape(-1)] = True
    _, lab = connected_components(adj, directed=False)
    return len(np.unique(lab[used]))


# ---------------------------------------------------------------------------------------------------------
# (6, 26) simple points on the 3x3x3 neighbourhood, positions p = 9a + 3b + c, the centre is 13


def _neighbourhood_tables():
    P = np.array([[a, b, c] for a in range(3) for b in range(3) for c in range(3)]) - 1
    kind = np.abs(P).sum(axis=1)  # 1 face, 2 edge, 3 corner neighbour, 0 centre
    D = np.abs(P[:, None, :] - P[None, :, :])
    l1, linf = D.sum(axis=2), D.max(axis=2)
    adj6 = np.full((27, 6), -1, dtype=np.int64)
    adj26 = np.full((27, 26), -1, dtype=np.int64)
    for p in range(27):
        q6 = [q for q in range(27) if q != 13 and l1[p, q] == 1]
        q26 = [q for q in range(27) if q != 13 and linf[p, q] == 1]
        adj6[p, : len(q6)] = q6
        adj26[p, : len(q26)] = q26
    return kind.astype(np.int64), adj6, adj26


_KIND, _ADJ6, _ADJ26 = _neighbourhood_tables()


@nb.njit(cache=True)
def _count_components(member, adj, stack, label):
    """Components of the positions with ``member`` set, adjacency ``adj`` restricted to them."""
    for p in range(27):
        label[p] = 0
    n = 0
    for p in range(27):
        if member[p] and label[p] == 0:
            n += 1
            label[p] = n
            stack[0] = p
            top = 1
            while top > 0:
                top -= 1
                u = stack[top]
                for k in range(adj.shape[1]):
                    q = adj[u, k]
                    if q < 0:
                        break
                    if member[q] and label[q] == 0:
                        label[q] = n
                        stack[top] = q
                        top += 1
    return n


@nb.njit(cache=True)
def _is_simple(obj, kind, adj6, adj26, member, stack, label):
    """Bertrand-Malandain test for the (6, 26) pair: T6(x, X) == 1 and T26(x, complement) == 1.

    ``obj`` (27 entries, the centre ignored) says which neighbours of x belong to the 6-connected object.
    T6 counts the 6-components of the object's face neighbours plus its edge neighbours 6-adjacent to one
    of them (geodesic 6-neighbourhood of order 2); T26 the 26-components of the background neighbours.
    """
    nface = 0
    for p in range(27):
        member[p] = 0
        if kind[p] == 1 and obj[p]:
            member[p] = 1
            nface += 1
    if nface == 0:  # x would be a new component
        return False
    for p in range(27):
        if kind[p] == 2 and obj[p]:
            for k in range(6):
                q = adj6[p, k]
                if q < 0:
                    break
                if kind[q] == 1 and obj[q]:
                    member[p] = 1
                    break
    if _count_components(member, adj6, stack, label) != 1:
        return False
    for p in range(27):
        member[p] = 1 if (p != 13 and not obj[p]) else 0
    return _count_components(member, adj26, stack, label) == 1


@nb.njit(cache=True, inline="always")
def _heap_push(heap, size, x):
    i = size
    heap[i] = x
    while i > 0:
        parent = (i - 1) // 2
        if heap[parent] <= heap[i]:
            break
        heap[parent], heap[i] = heap[i], heap[parent]
        i = parent
    return size + 1


@nb.njit(cache=True, inline="always")
def _heap_pop(heap, size):
    size -= 1
    heap[0] = heap[size]
    i = 0
    while True:
        left = 2 * i + 1
        if left >= size:
            break
        c = left
        if left + 1 < size and heap[left + 1] < heap[left]:
            c = left + 1
        if heap[i] <= heap[c]:
            break
        heap[i], heap[c] = heap[c], heap[i]
        i = c
    return size


@nb.njit(cache=True)
def _grow(state, allowed, rank, order, offsets, invert, kind, adj6, adj26):
    """Grow the set ``state == 1`` by simple points of ``allowed``, lowest ``rank`` first; return the count.

    With ``invert = 0`` the set is the (6-connected) object; with ``invert = 1`` it is the 26-connected
    background, and a point joins when it is simple for the object, its complement. A point that is not
    simple now is retried each time one of its 26 neighbours joins. ``allowed`` must exclude the grid's
    outer layer (neighbours are read without bounds checks).
    """
    N = state.shape[0]
    heap = np.zeros(N, dtype=np.int64)
    inheap = np.zeros(N, dtype=np.uint8)
    obj = np.zeros(27, dtype=np.uint8)
    member = np.zeros(27, dtype=np.uint8)
    stack = np.zeros(32, dtype=np.int64)
    label = np.zeros(27, dtype=np.int64)
    size = 0
    for v in range(N):  # initial frontier: allowed voxels 26-adjacent to the set
        if allowed[v] and not state[v]:
            for k in range(26):
                if state[v + offsets[k]]:
                    size = _heap_push(heap, size, rank[v])
                    inheap[v] = 1
                    break
    added = 0
    while size > 0:
        v = order[heap[0]]
        size = _heap_pop(heap, size)
        inheap[v] = 0
        if state[v]:
            continue
        j = 0
        for p in range(27):
            if p == 13:
                obj[p] = 0
                continue
            s = state[v + offsets[j]]
            obj[p] = (1 - s) if invert else s
            j += 1
        if not _is_simple(obj, kind, adj6, adj26, member, stack, label):
            continue
        state[v] = 1
        added += 1
        for k in range(26):
            u = v + offsets[k]
            if allowed[u] and not state[u] and not inheap[u]:
                size = _heap_push(heap, size, rank[u])
                inheap[u] = 1
    return added


@nb.njit(cache=True)
def _well_compose(state, shape, offsets, kind, adj6, adj26, want, max_passes):
    """Remove critical configurations from the object ``state == 1`` by flipping simple points.

    Critical are a 2x2 square whose object is exactly one diagonal pair (or whose background is), and a
    2x2x2 block whose object (or background) is exactly two antipodal voxels. Without them the set is
    well-composed: its boundary squares form a 2-manifold with the topology of the (6, 26) object. Flips
    only touch simple points, so the topology does not change. ``want = 0`` only fills (background voxels
    join the object), ``want = 1`` only carves, so a call cannot oscillate. Returns the number of critical
    blocks left (0: well-composed) and the number of flips.
    """
    nx, ny, nz = shape
    sx, sy = ny * nz, nz
    obj = np.zeros(27, dtype=np.uint8)
    member = np.zeros(27, dtype=np.uint8)
    stack = np.zeros(32, dtype=np.int64)
    label = np.zeros(27, dtype=np.int64)
    blk = np.zeros(8, dtype=np.int64)
    val = np.zeros(8, dtype=np.uint8)
    flips = 0
    left = 0
    for it in range(max_passes + 1):
        left = 0
        changed = 0
        for i in range(1, nx - 2):
            for j in range(1, ny - 2):
                for k in range(1, nz - 2):
                    v0 = i * sx + j * sy + k
                    total = 0
                    for b in range(8):  # b = 4 di + 2 dj + dk
                        blk[b] = v0 + (b >> 2) * sx + ((b >> 1) & 1) * sy + (b & 1)
                        val[b] = state[blk[b]]
                        total += val[b]
                    if total < 2 or total > 6:
                        continue
                    cand = 0  # bit mask of the block voxels whose flip may resolve a critical configuration
                    if total == 2 or total == 6:
                        for b in range(4):
                            if val[b] == val[7 - b] and val[b] == (1 if total == 2 else 0):
                                cand = 255
                    for axis in range(3):  # the block's six faces; in ascending b their voxels are the
                        bit = 4 >> axis  # square's corners (0,0) (0,1) (1,0) (1,1): critical = 1001 or 0110
                        for side in range(2):
                            sq = 0
                            members = 0
                            for b in range(8):
                                if ((b & bit) != 0) == (side == 1):
                                    sq = sq * 2 + val[b]
                                    members |= 1 << b
                            if sq == 9 or sq == 6:
                                cand |= members
                    if cand == 0:
                        continue
                    left += 1
                    if it == max_passes:
                        continue  # the last pass only counts
                    done = False
                    for b in range(8):
                        if done or not (cand >> b) & 1 or val[b] != want:
                            continue
                        v = blk[b]
                        jj = 0
                        for p in range(27):
                            if p == 13:
                                obj[p] = 0
                                continue
                            obj[p] = state[v + offsets[jj]]
                            jj += 1
                        if _is_simple(obj, kind, adj6, adj26, member, stack, label):
                            state[v] = 1 - state[v]
                            done = True
                    if done:
                        changed += 1
                        flips += 1
        if left == 0 or changed == 0:
            break
    return left, flips


def _offsets(shape) -> np.ndarray:
    """Flat-index offsets of the 26 neighbours, in the order of positions 0..26 without the centre."""
    sx, sy = shape[1] * shape[2], shape[2]
    P = [(a, b, c) for a in (-1, 0, 1) for b in (-1, 0, 1) for c in (-1, 0, 1) if (a, b, c) != (0, 0, 0)]
    return np.array([a * sx + b * sy + c for a, b, c in P], dtype=np.int64)


def _ranks(priority: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rank of each voxel by decreasing priority (ties by index) and the voxel of each rank."""
    order = np.lexsort((np.arange(priority.size), -priority.reshape(-1))).astype(np.int64)
    rank = np.zeros(priority.size, dtype=np.int64)
    rank[order] = np.arange(priority.size)
    return rank, order


def _inner(shape) -> np.ndarray:
    inner = np.zeros(shape, dtype=bool)
    inner[1:-1, 1:-1, 1:-1] = True
    return inner


def _grow_object(M: np.ndarray) -> np.ndarray:
    """The object grown from its deepest voxel by simple points of ``M``, deepest first: a topological ball."""
    d = ndi.distance_transform_edt(M)
    rank, order = _ranks(d)
    state = np.zeros(M.size, dtype=np.uint8)
    state[int(np.argmax(d))] = 1
    allowed = (M & _inner(M.shape)).reshape(-1).astype(np.uint8)
    _grow(state, allowed, rank, order, _offsets(M.shape), 0, _KIND, _ADJ6, _ADJ26)
    return state.reshape(M.shape).astype(bool)


def _grow_background(M: np.ndarray) -> np.ndarray:
    """The complement of the background grown inwards from the grid border by simple points outside ``M``."""
    d = ndi.distance_transform_edt(~M)
    rank, order = _ranks(d)
    inner = _inner(M.shape)
    state = (~inner).reshape(-1).astype(np.uint8)
    allowed = (~M & inner).reshape(-1).astype(np.uint8)
    _grow(state, allowed, rank, order, _offsets(M.shape), 1, _KIND, _ADJ6, _ADJ26)
    return ~state.reshape(M.shape).astype(bool)


def _genus_zero(M: np.ndarray) -> tuple[np.ndarray, str]:
    """A (6, 26) ball close to ``M``: handles cut or tunnels plugged, whichever changes fewer voxels."""
    X = _grow_object(M)
    cut = int(M.sum() - X.sum())
    if cut == 0:
        return X, ""
    Y = _grow_background(M)
    plug = int(Y.sum() - M.sum())
    if plug < cut:
        return Y, f"genus reduced to 0 by plugging tunnels: added {plug} voxels (cutting would remove {cut})"
    return X, f"genus reduced to 0 by cutting handles: removed {cut} voxels (plugging would add {plug})"


# ---------------------------------------------------------------------------------------------------------
# voxel surface


def _cubical_complex(X: np.ndarray) -> np.ndarray:
    """The (6, 26) cubical complex of ``X`` on the doubled grid: cell (2i + a, 2j + b, 2k + c), a, b, c in
    {0, 1}, is set when all voxels (i..i+a, j..j+b, k..k+c) are; shape ``2 * X.shape - 1``."""
    n = X.shape
    C = np.zeros(tuple(2 * s - 1 for s in n), dtype=bool)
    for a in (0, 1):
        for b in (0, 1):
            for c in (0, 1):
                cell = np.ones((n[0] - a, n[1] - b, n[2] - c), dtype=bool)
                for da in range(a + 1):
                    for db in range(b + 1):
                        for dc in range(c + 1):
                            cell &= X[da : n[0] - a + da, db : n[1] - b + db, dc : n[2] - c + dc]
                C[a::2, b::2, c::2] = cell
    return C


def _cuberille(X: np.ndarray, origin: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
    """The boundary squares between set and unset voxels (two triangles each, normals out of the set).

    Voxel centres are at ``origin + h * index``. The result is a closed 2-manifold when ``X`` is
    well-composed and does not touch the grid border.
    """
    cshape = np.array(X.shape) + 1  # lattice corners; corner c sits at origin + h * (c - 0.5)
    quads = []
    for a in range(3):
        u, v = (a + 1) % 3, (a + 2) % 3
        lo = [slice(None)] * 3
        hi = [slice(None)] * 3
        lo[a], hi[a] = slice(0, -1), slice(1, None)
        A, B = X[tuple(lo)], X[tuple(hi)]
        du = np.zeros(3, dtype=np.int64)
        dv = np.zeros(3, dtype=np.int64)
        du[u] = 1
        dv[v] = 1
        for outward_plus, mask in ((True, A & ~B), (False, B & ~A)):
            base = np.argwhere(mask)  # the low voxel of the pair; its square lies on corner plane index + 1
            if len(base) == 0:
                continue
            base[:, a] += 1
            corners = np.stack([base, base + du, base + du + dv, base + dv], axis=1)  # normal e_u x e_v = +e_a
            if not outward_plus:
                corners = corners[:, ::-1]
            quads.append(np.ravel_multi_index(corners.reshape(-1, 3).T, cshape).reshape(-1, 4))
    Q = np.concatenate(quads)
    ids, inv = np.unique(Q.reshape(-1), return_inverse=True)
    Q = inv.reshape(-1, 4)
    V = origin + h * (np.stack(np.unravel_index(ids, cshape), axis=1) - 0.5)
    # each square split along its 0-2 diagonal (no two squares share a diagonal)
    F = np.concatenate([Q[:, [0, 1, 2]], Q[:, [0, 2, 3]]])
    return np.ascontiguousarray(V, dtype=np.float64), np.ascontiguousarray(F, dtype=np.int64)


def _voxel_surface(X: np.ndarray, origin: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray, str]:
    """A closed manifold surface with the (6, 26) topology of ``X`` and a note on how it was made.

    Usually the boundary squares of ``X`` after a few simple-point flips made it well-composed; when the
    flips get stuck, the boundary of the cubical complex of ``X`` on the doubled grid (always
    well-composed, four times the faces, a quarter voxel inside: pushed back out along the normals).
    """
    state = X.reshape(-1).astype(np.uint8)
    offsets = _offsets(X.shape)
    flips = 0
    for phase in range(6):  # fill, carve, fill, ...: each phase is monotone
        left, n = _well_compose(state, X.shape, offsets, _KIND, _ADJ6, _ADJ26, phase % 2, 20)
        flips += n
        if left == 0 or (n == 0 and phase > 0):
            break
    if left == 0:
        note = f"{flips} voxels flipped (topology unchanged) to remove edge and corner contacts" if flips else ""
        return (*_cuberille(state.reshape(X.shape).astype(bool), origin, h), note)
    V, F = _cuberille(_cubical_complex(X), origin, 0.5 * h)
    V = V + 0.25 * h * np.asarray(igl.per_vertex_normals(V, F), dtype=np.float64)
    return V, F, f"{left} edge/corner contacts left after {flips} flips: surface taken on the doubled grid"


def _check_sphere(V: np.ndarray, F: np.ndarray) -> None:
    """Cheap check of the raw voxel surface: every edge in exactly two faces, Euler characteristic 2."""
    E = np.sort(np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]]), axis=1)
    key = np.sort(E[:, 0] * len(V) + E[:, 1])
    starts = np.flatnonzero(np.r_[True, key[1:] != key[:-1]])
    counts = np.diff(np.r_[starts, len(key)])
    chi = len(V) - len(starts) + len(F)
    if not (np.all(counts == 2) and chi == 2):  # pragma: no cover - would be a bug in the digital topology
        raise InternalError(f"repair: the voxel surface is not a sphere (Euler characteristic {chi}, "
                            f"{int((counts != 2).sum())} bad edges)")


def _solid_genus(M: np.ndarray) -> int:
    """Genus of the boundary of a (6, 26) voxel object without cavities, from its cubical complex.

    The complex's Euler characteristic is #voxels - #face-adjacent pairs + #full 2x2 squares - #full
    2x2x2 blocks; for one solid without cavities it is 1 - genus.
    """
    C = _cubical_complex(M)
    chi = 0
    for a in (0, 1):
        for b in (0, 1):
            for c in (0, 1):
                chi += (-1) ** (a + b + c) * int(C[a::2, b::2, c::2].sum())
    return max(1 - chi, 0)


def _decimate(V: np.ndarray, F: np.ndarray, target: int) -> tuple[np.ndarray, np.ndarray, str]:
    """Quadric decimation to ``target`` faces, checked; falls back to shortest-edge, then to no decimation."""
    if len(F) <= target:
        return V, F, "kept (at or below the target face count)"
    Vf = np.asfortranarray(V, dtype=np.float64)
    Ff = np.asfortranarray(F, dtype=np.int32)
    for name, fn in (("quadric", igl.qslim), ("shortest-edge", igl.decimate)):
        U, G, _, _ = fn(Vf, Ff, int(target))
        U = np.ascontiguousarray(U, dtype=np.float64)
        G = np.ascontiguousarray(G, dtype=np.int64)
        try:
            U, G, _ = validate_mesh(U, G)
        except MeshTopologyError:
            continue
        return U, G, f"decimated ({name}) to {len(G)}"
    return V, F, "kept: decimation did not give a valid mesh"
