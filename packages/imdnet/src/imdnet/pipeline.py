"""Denoising a user's mesh: validate, parametrize, remesh, one network pass, back to their vertices."""

from __future__ import annotations

import time
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

from imdnet.errors import ImdnetError

__all__ = ["denoise", "denoise_icosphere", "DenoiseResult", "DEFAULT_MODEL", "from_pretrained", "load_default_model",
           "denoise_mesh", "TRANSFERS", "DEFAULT_REFINE"]

#: The shipped default model (see packages/imdnet/MODEL_CARD.md).
DEFAULT_MODEL = Path(__file__).resolve().parent / "weights" / "default.safetensors"

#: How the network's result goes back to the user's connectivity (see :func:`denoise_mesh`); the first is the
#: default.
TRANSFERS = ("guided", "normals", "displacement")
#: Vertex-update iterations per transfer when ``refine`` is not given. For "guided", the cap of an update that
#: stops early once the vertices barely move (:data:`imdnet.guided.MAX_VERTEX_ITERS`). For "normals", 3:
#: following the network's field further over-smooths at low noise (docs/experiments.md, "How the shipped
#: default model was trained"). "displacement" keeps its 10.
DEFAULT_REFINE = {"guided": 20, "normals": 3, "displacement": 10}


def from_pretrained(path=None, device="cpu", r: int | None = None):
    """Load a model file, or the shipped default model, with its metadata as ``model.info``.

    Parameters
    ----------
    path : str or Path, optional
        A model file written by :func:`imdnet.checkpoint.save_model` (or a checkpoint folder); None: the shipped
        default model (:data:`DEFAULT_MODEL`, described in MODEL_CARD.md).
    device : str
        ``"cpu"`` or ``"cuda"``.
    r : int, optional
        Re-instantiate the same weights at another icosphere level (the convolutions' weights do not depend on
        r); ``model.info["r_trained"]`` then names the level it was trained at (the one its file records, else
        the file's level).

    Returns
    -------
    model : IMDNet
        In eval mode on ``device``; ``model.info`` is the dict stored with the weights (training data, epochs,
        metrics ...) and ``model.source`` the file it came from.

    Raises
    ------
    ModelFileError
        Missing, truncated or tampered file, or weights that do not fit the stored config.

    Examples
    --------
    >>> import imdnet
    >>> model = imdnet.from_pretrained()          # the shipped default
    >>> model.r, isinstance(model.info, dict)
    (6, True)
    """
    from imdnet.checkpoint import ModelFileError, load_model

    if path is None:
        if not DEFAULT_MODEL.is_file():
            raise ModelFileError(f"the default model {DEFAULT_MODEL} is missing from this installation")
        path = DEFAULT_MODEL
    if not isinstance(path, (str, Path)):
        raise TypeError(f"path must be a model file (str or Path) or None, got {type(path).__name__}")
    model, info = _at_level(*load_model(path, device), r)
    model.info, model.source = info, Path(path)
    return model


def load_default_model(device="cpu", r: int | None = None):
    """The shipped default model and its metadata, as a pair: ``(from_pretrained(None), its .info)``.

    Kept for the code that unpacks ``model, info = load_default_model()``; :func:`from_pretrained` is the
    loader to use (any model file, or None for this one; the metadata is ``model.info``).

    Returns
    -------
    model : IMDNet
    info : dict
        ``model.info``.

    Examples
    --------
    >>> model, info = load_default_model()
    >>> info is model.info
    True
    """
    model = from_pretrained(None, device, r)
    return model, model.info


def _model(model, device, r):
    """``denoise_mesh``'s ``model=``: None (the shipped model), a model file (str / Path) or a loaded model."""
    if model is None:
        return load_default_model(device, r)[0]
    if isinstance(model, (str, Path)):
        return from_pretrained(model, device, r)
    if not isinstance(model, torch.nn.Module):
        raise TypeError(f"model must be None, a model file (str or Path) or a loaded IMDNet, got "
                        f"{type(model).__name__}")
    info = getattr(model, "info", None)
    other, other_info = _at_level(model, info if isinstance(info, dict) else {}, r)
    if other is not model:  # a copy at another level keeps the metadata (its spherical map) and the source file
        other.info = other_info
        if hasattr(model, "source"):
            other.source = model.source
    return other


def _mesh(V, F, model):
    """``(V, F)`` or a mesh object with ``.vertices`` and ``.faces`` (a ``trimesh.Trimesh``): the arrays, the model
    (``denoise(mesh, model)`` passes the model second) and whether a mesh object was given."""
    if hasattr(V, "vertices") and hasattr(V, "faces"):
        if F is not None:
            if model is not None:
                raise TypeError("give a mesh object and model=, or V and F: got a mesh, F and model")
            model = F  # denoise(mesh, model)
        return np.asarray(V.vertices, dtype=np.float64), np.asarray(V.faces), model, True
    if F is None:
        raise TypeError(f"F is missing: give V and F, or a mesh with .vertices and .faces (trimesh.Trimesh); "
                        f"got V of type {type(V).__name__}")
    return V, F, model, False


def _trimesh(V, F):
    """``(V, F)`` as an unprocessed ``trimesh.Trimesh`` (vertices and faces exactly as given)."""
    import trimesh

    return trimesh.Trimesh(vertices=np.asarray(V, dtype=np.float64), faces=np.asarray(F, dtype=np.int64),
                           process=False)


def _at_level(model, info, r):
    """The same weights on another icosphere level (the convolutions' weights do not depend on r)."""
    if r is None or r == model.r:
        return model, info
    from imdnet.models import IMDNet

    cfg = {**model.config(), "r": int(r)}
    other = IMDNet(**cfg)
    other.load_state_dict(model.state_dict())
    return other.to(next(model.parameters()).device).eval(), {**info, "r_trained": info.get("r_trained", model.r)}


@dataclass
class DenoiseResult:
    """Everything :func:`denoise_mesh` produced: the result, the intermediate meshes and the report.

    ``n`` is the user's vertex count, ``n'`` that of the validated input (welded, unreferenced vertices dropped),
    ``N_v = 10·4^r + 2`` that of the icosphere ``I_r``.

    Attributes
    ----------
    vertices : (n, 3) float64 array
        Denoised positions of the user's vertices (their own indexing; vertices that validation dropped as
        unreferenced are returned unchanged).
    faces : (m, 3) int64 array
        The user's faces.
    icosphere_vertices : (N_v, 3) float64 array
        The network's output on the icosphere (atlas order), in the user's coordinates.
    icosphere_faces : (20·4^r, 3) int64 array
        The faces of ``I_r`` (:func:`icosphere.icosphere`), the connectivity of ``icosphere_vertices`` and
        ``remeshed``.
    remeshed : (N_v, 3) float64 array
        The noisy remeshing the network saw, in the user's coordinates.
    r : int
        The icosphere level the network ran at (the model's, or the ``r`` given).
    seconds : dict
        Wall time per stage: ``validate`` (the model's loading included), ``parametrize``, ``remesh``,
        ``network``, ``transfer`` and ``check``.
    notes : list of str
        Human-readable account of what was changed or found (an inward orientation flipped, a filter the
        referee weakened, a result that failed the fidelity check ...); empty when there is nothing to say.
    remeshing : sphparam.remesh.Remeshing
        The remesh operator of the validated input onto ``I_r``, in the normalised coordinates
        ``(V - centre) / scale`` (:meth:`icosphere_of` applies it to other positions).
    vertex_map : (n,) int64 array
        The index of each user vertex in the validated input (-1 for a vertex that validation dropped).
    centre : (3,) float64 array
        The centre of the validated input's bounding box.
    scale : float
        The diagonal of that bounding box: the network, the parametrization and the transfer work on
        ``(V - centre) / scale``.
    parametrization : (n', 3) float64 array
        The spherical map of the validated input (pass it back as ``denoise_mesh(..., parametrization=)`` to
        denoise the same input again, e.g. with another transfer, without parametrizing it again).
    transfer : str
        The transfer used (see :func:`denoise_mesh`).
    refine : int
        The vertex-update iterations used (``DEFAULT_REFINE[transfer]`` when none were given; with "guided"
        the cap of an update that stops early).
    validated_faces : (m', 3) int64 array
        The faces of the validated input (indexing ``parametrization``).
    noise_estimate : float or None
        With "guided": the noise level b measured on the input (:func:`imdnet.guided.estimate_noise`); None with
        the other transfers.
    filter : dict or None
        With "guided": the filter parameters (:func:`imdnet.guided.strength`'s for ``b``, the noise level they
        were chosen for, and the overrides; ``content``, the kind of surface they were chosen for, "crease" or
        "smooth", and ``crease_angle``, the median dihedral angle that decided it), ``normal_iters_max``, the
        normal iterations done (``normal_iters``, fewer when the stopping rule or the referee ended the filter),
        ``residual`` (the vertices' RMS displacement along the normals / the estimated noise) and ``refused``
        (the referee kept a weaker filter: one round, ``normal_iters`` iterations, no polish); ``seconds``, the
        filter's own wall time (part of the "transfer" stage, which also holds the noise estimate and the
        guidance). None with the other transfers.
    fidelity : dict
        Whether the result may be trusted (:func:`imdnet.fidelity.fidelity` of the validated input and its result,
        in the input's units, plus ``b``, the noise level the bound was derived from): ``ok``, ``problem``, the
        faces turned over and the largest displacement with their limits. The check only reads the result; when
        it fails, ``notes`` says so and the result is returned as it is (flagged, not refused: ``imd denoise``
        refuses to write it).

    Examples
    --------
    >>> import icosphere
    >>> V, F = icosphere.icosphere(3)
    >>> res = denoise_mesh(V * 1.5, F, r=4)
    >>> res.vertices.shape, res.icosphere_vertices.shape, res.r, res.transfer, sorted(res.seconds)
    ((642, 3), (2562, 3), 4, 'guided', ['check', 'network', 'parametrize', 'remesh', 'transfer', 'validate'])
    >>> bool(np.allclose(res.remeshing.vertices * res.scale + res.centre, res.remeshed))
    True
    """

    vertices: np.ndarray
    faces: np.ndarray
    icosphere_vertices: np.ndarray
    icosphere_faces: np.ndarray
    remeshed: np.ndarray
    r: int
    seconds: dict = field(default_factory=dict)
    notes: list = field(default_factory=list)
    remeshing: object = None
    vertex_map: np.ndarray | None = None
    centre: np.ndarray | None = None
    scale: float = 1.0
    parametrization: np.ndarray | None = None
    transfer: str = "guided"
    refine: int = 0
    validated_faces: np.ndarray | None = None
    noise_estimate: float | None = None
    filter: dict | None = None
    fidelity: dict | None = None

    def to_trimesh(self, connectivity: str = "original"):
        """The result as a ``trimesh.Trimesh`` (not processed: vertices and faces exactly as here).

        Parameters
        ----------
        connectivity : {"original", "icosphere"}
            ``vertices`` with the user's ``faces``, or the network's output on the icosphere.

        Examples
        --------
        >>> import icosphere
        >>> from imdnet.pipeline import denoise_mesh
        >>> V, F = icosphere.icosphere(3)
        >>> res = denoise_mesh(V * 1.5, F, r=4)
        >>> res.to_trimesh().vertices.shape, res.to_trimesh("icosphere").faces.shape
        ((642, 3), (5120, 3))
        """
        if connectivity == "original":
            return _trimesh(self.vertices, self.faces)
        if connectivity == "icosphere":
            return _trimesh(self.icosphere_vertices, self.icosphere_faces)
        raise ImdnetError(f"connectivity must be 'original' or 'icosphere', got {connectivity!r}")

    def _validated(self, V_other) -> np.ndarray:
        """Other positions of the user's vertices, (n, 3), in the validated input's indexing, (n', 3)."""
        V_other = np.asarray(V_other, dtype=np.float64)
        kept = self.vertex_map >= 0
        out = np.zeros((int(self.vertex_map.max()) + 1, 3))
        out[self.vertex_map[kept]] = V_other[kept]
        return out

    def icosphere_of(self, V_other) -> np.ndarray:
        """Push other positions of the user's vertices (e.g. the clean ground truth) through the same remesh
        operator as the noisy input: the paper's protocol for comparing on the remeshing."""
        return self.remeshing.apply((self._validated(V_other) - self.centre) / self.scale) * self.scale + self.centre

    def surface_normals_of(self, V_other) -> np.ndarray:
        """Unit face normals of the user's mesh with other vertex positions (e.g. the clean ground truth) at the
        point corresponding to each icosphere face.

        The correspondence is the result's spherical map: icosphere face ``t`` corresponds to the input face whose
        spherical image contains the spherical centroid of ``t``'s three icosphere vertices, and gets that face's
        normal under ``V_other``. Unlike :meth:`icosphere_of` (the paper's protocol) this compares with the
        surface itself, not with its resampling, which aliases parts the icosphere samples coarsely (thin limbs
        squeezed by the map): ``angle(normals of icosphere_of(V), surface_normals_of(V))`` is that aliasing.

        Parameters
        ----------
        V_other : (n, 3) float array
            Positions of the user's vertices.

        Returns
        -------
        normals : (20·4^r, 3) float64 array
            Unit normals (zero rows for zero-area faces), one per row of ``icosphere_faces``.
        """
        import icosphere
        from sphparam import RadialLocator
        from sphparam.mesh import per_face_normals

        C = icosphere.icosphere(self.r)[0][self.icosphere_faces].mean(axis=1)  # (T, 3) spherical centroids
        face, _ = RadialLocator(self.parametrization, self.validated_faces).locate(C)
        return per_face_normals(self._validated(V_other), self.validated_faces[face])


def denoise_mesh(V, F=None, model=None, *, r: int | None = None, seed: int = 0, device="cpu",
                 transfer: str = "guided", refine: int | None = None, strength="auto", sigma_n: float | None = None,
                 sigma_g: float | None = None, sigma_p: float | None = None, normal_iters: int | None = None,
                 progress=None, parametrization: np.ndarray | None = None) -> DenoiseResult:
    """Denoise a closed genus-0 mesh and return everything the pipeline made (:class:`DenoiseResult`).

    The stages: validate the mesh (an inward orientation is flipped), normalise it to bounding-box centre 0 and
    diagonal 1, map it onto the unit sphere (the spherical map the model was trained with), remesh it onto the
    icosphere ``I_r``, one network pass, back to the user's connectivity, check the result. :func:`denoise` and
    :func:`denoise_icosphere` return parts of this result.

    Back to the original connectivity (``transfer``), all through the *denoised normal field*: the network
    output's vertex normals on the icosphere, read at each input face's spherical image.

    ``"guided"`` (default)
        The input's own face normals are filtered at its own resolution, with the network's field (averaged
        over each face's footprint, :func:`imdnet.guided.face_guidance`) as a joint range term beside the
        bilateral one (:func:`imdnet.guided.guided_filter`); then the vertex update moves the vertices to them.
        The strength (range widths, iteration cap, rounds) follows the noise level measured on the input
        (:func:`imdnet.guided.estimate_noise`, :func:`imdnet.guided.strength`), or the ``strength`` given, and
        the kind of surface: the rule for CAD-like parts first (narrow widths; patch guidance at high noise),
        the rule for smooth surfaces instead when that result is not flat almost everywhere
        (:func:`imdnet.guided.adaptive_filter`). At low noise the filter stops once the vertices have moved
        about that noise. A result whose normals end farther from the network's field than the input's is
        refused and the filter weakened (:func:`imdnet.guided.refereed_filter`; ``notes`` says so).
    ``"normals"``
        ``refine`` iterations of the normal-integration vertex update (:func:`sphparam.mesh.vertex_update`) of
        every input vertex, **from its noisy position**, towards the field itself (the iteration count is the
        fidelity control: more iterations follow the field further, also where it is smoother than the true
        surface).
    ``"displacement"``
        Every input vertex falls in exactly one icosphere cell and is moved by the network's displacement of
        that cell (exact for one-vertex cells, whose sample *is* the vertex; the vertices of a multi-vertex cell
        move together by the displacement of their mean), then ``refine`` iterations of the vertex update of
        the vertices in multi-vertex cells only. Exact with a perfect network on fine enough grids, but it
        carries the network's whole error at every vertex.

    The result is then checked, read only (:func:`imdnet.fidelity.fidelity`, in ``fidelity``): faces turned over
    relative to the input beyond those its noise had turned (+ 1 in 1000), or a vertex moved beyond a bound derived
    from the noise measured on the input, mean a result the pipeline could not make well (typically an extremely
    anisotropic shape, such as a sphere scaled 1000:1:1, with the "normals" or "displacement" transfer). It is
    *flagged*, not refused: ``fidelity["ok"]`` is False and ``notes`` says why, and the result is returned as it
    is, so that a benchmark still measures it; ``imd denoise`` refuses to write such a result (exit 2, one line).
    A result that passes on a mesh at least :data:`imdnet.fidelity.ANISOTROPY`:1 anisotropic gets a note too.

    Parameters
    ----------
    V : (n, 3) float array, or a mesh with ``.vertices`` and ``.faces`` (``trimesh.Trimesh``)
    F : (m, 3) int array
        A closed genus-0 triangle mesh (validated here; an inward orientation is fixed). Omitted when ``V`` is
        a mesh (then ``denoise_mesh(mesh, model)`` passes the model second).
    model : IMDNet, str or Path, optional
        A loaded model or a model file (:func:`from_pretrained`); defaults to the shipped model.
    r : int, optional
        Run the model at another icosphere level than the one it was trained at.
    seed : int
        Parametrization seed (the result is deterministic).
    device : str
        ``"cpu"`` or ``"cuda"``.
    transfer : {"guided", "normals", "displacement"}
        See above.
    refine : int, optional
        Vertex-update iterations (default :data:`DEFAULT_REFINE` of ``transfer``; with "guided" the cap of an
        update that stops early; 0: with "guided" / "normals" the input comes back unchanged, with
        "displacement" only the cell displacements are applied).
    strength : "auto" or float
        With "guided": the noise level b the filter is set for; ``"auto"`` measures it on the input.
    sigma_n, sigma_g, sigma_p : float, optional
    normal_iters : int, optional
        With "guided": override the parameters that ``strength`` chose (see :func:`imdnet.guided.guided_filter`).
    progress : callable, optional
        ``progress(stage, fraction)``.
    parametrization : (n', 3) float array, optional
        A spherical map of the *validated* mesh (``sphparam.validate_mesh(V, F, orient=True)``'s vertices,
        e.g. shared between several methods by a benchmark); skips the parametrization stage. It is checked
        for shape and unit norm, not for bijectivity.

    Returns
    -------
    result : DenoiseResult
        The denoised vertices in the user's indexing (``result.vertices``, for the user's ``faces``), the
        network's output on the icosphere, the intermediate meshes, the notes and the fidelity check.

    Raises
    ------
    ImdnetError
        An unknown ``transfer``, a bad ``refine``, ``strength`` or filter override (or one given to a transfer
        other than "guided"), or a ``parametrization`` of the wrong shape.
    sphparam.MeshTopologyError
        The mesh is not a single closed manifold of genus 0 (the message says which test failed).
    ModelFileError
        A model file that is missing or cannot be read.

    Examples
    --------
    >>> import icosphere
    >>> V, F = icosphere.icosphere(3)
    >>> res = denoise_mesh(V * 2.0, F, r=4, transfer="normals")
    >>> res.vertices.shape, res.refine, res.fidelity["ok"]
    ((642, 3), 3, True)
    >>> again = denoise_mesh(V * 2.0, F, r=4, parametrization=res.parametrization)  # no second parametrization
    >>> again.transfer, again.noise_estimate is not None
    ('guided', True)
    """
    from sphparam.mesh import bbox_normalization
    from sphparam.remesh import remesh

    V, F, model, _ = _mesh(V, F, model)
    refine, guided = _check_options(transfer, refine, strength, sigma_n, sigma_g, sigma_p, normal_iters)
    times: dict = {}
    notes: list = []
    report = progress or (lambda stage, frac: None)
    with _stage(times, "validate", report):
        V_in, F_in = np.asarray(V, dtype=np.float64), np.asarray(F)
        Vc, Fc, fixes = _validated(V_in, F_in, notes)
        model = _model(model, device, r).to(device).eval()
    with _stage(times, "parametrize"):
        centre, scale = bbox_normalization(Vc)
        Vn = (Vc - centre) / scale
        S = _spherical_map(Vn, Fc, model, seed, parametrization, report)
    with _stage(times, "remesh", report):
        rm = remesh(Vn, Fc, S, model.r)
    with _stage(times, "network", report):
        y = _network(model, rm.vertices, device)
    with _stage(times, "transfer", report):
        if transfer == "guided":
            out_clean, noise, params = _guided_transfer(Vn, Fc, S, rm, y, refine, guided, notes)
        else:
            out_clean, noise, params = _field_transfer(Vn, Fc, S, rm, y, transfer, refine), None, None
        vmap = fixes["vertex_map"]
        out = _to_user(V_in, out_clean, vmap, centre, scale)
    with _stage(times, "check"):
        trust = _fidelity(Vc, out_clean * scale + centre, Fc, Vn, noise, notes)
    return DenoiseResult(vertices=out, faces=F_in.astype(np.int64), icosphere_vertices=y * scale + centre,
                         icosphere_faces=rm.faces, remeshed=rm.vertices * scale + centre, r=model.r, seconds=times,
                         notes=notes, remeshing=rm, vertex_map=vmap, centre=centre, scale=float(scale),
                         parametrization=S, transfer=transfer, refine=int(refine),
                         validated_faces=np.asarray(Fc, dtype=np.int64), noise_estimate=noise, filter=params,
                         fidelity=trust)


@contextmanager
def _stage(times: dict, name: str, report=None):
    """Time one stage of :func:`denoise_mesh` into ``times[name]``; then ``report(name, 1.0)`` if given."""
    t = time.perf_counter()
    yield
    times[name] = time.perf_counter() - t
    if report is not None:
        report(name, 1.0)


def _check_options(transfer, refine, strength, sigma_n, sigma_g, sigma_p, normal_iters) -> tuple[int, dict]:
    """Check :func:`denoise_mesh`'s options before the slow stages: the refine count used and the guided settings."""
    if transfer not in TRANSFERS:
        raise ImdnetError(f"transfer must be one of {', '.join(TRANSFERS)}, got {transfer!r}")
    refine = DEFAULT_REFINE[transfer] if refine is None else refine
    if isinstance(refine, bool) or not isinstance(refine, (int, np.integer)) or refine < 0:
        raise ImdnetError(f"refine must be a non-negative integer, got {refine!r}")
    return refine, _guided_settings(transfer, strength, sigma_n, sigma_g, sigma_p, normal_iters)


def _validated(V_in: np.ndarray, F_in: np.ndarray, notes: list) -> tuple[np.ndarray, np.ndarray, dict]:
    """``sphparam.validate_mesh(V, F, orient=True)`` of the user's mesh, with a note when it was flipped."""
    import sphparam

    Vc, Fc, fixes = sphparam.validate_mesh(V_in, F_in, orient=True)
    if fixes.get("flipped"):
        notes.append("the mesh was oriented inwards; it was processed with flipped faces")
    return Vc, Fc, fixes


def _spherical_map(Vn, Fc, model, seed, parametrization, report) -> np.ndarray:
    """The spherical map of the normalised input: the one given (checked for shape and unit norm), else the map
    the model was trained with (its metadata)."""
    if parametrization is None:
        import sphparam
        from imdnet.checkpoint import model_parametrization

        return sphparam.parametrize(Vn, Fc, method=model_parametrization(model), seed=seed,
                                    progress=lambda st, fr: report(f"parametrize ({st})", fr))
    S = np.asarray(parametrization, dtype=np.float64)
    if S.shape != Vn.shape or not np.all(np.abs(np.linalg.norm(S, axis=1) - 1.0) < 1e-6):
        raise ImdnetError(f"parametrization must be ({len(Vn)}, 3) unit vectors (one per validated vertex), "
                          f"got shape {S.shape}")
    return S


def _network(model, X: np.ndarray, device) -> np.ndarray:
    """One network pass on the remeshed positions ``X``, (N_v, 3), in float32: its output, (N_v, 3) float64."""
    with torch.no_grad():
        x = torch.as_tensor(X, dtype=torch.float32, device=device)[None]
        return model(x)[0].double().cpu().numpy()


def _guided_transfer(Vn, Fc, S, rm, y, refine, guided, notes) -> tuple[np.ndarray, float, dict]:
    """The "guided" transfer: the input's normals filtered with the network's field as guidance, the vertices moved
    to them; returns the vertices, the noise level measured on the input and the filter's parameters."""
    from imdnet.guided import adaptive_filter, estimate_noise, face_guidance
    from sphparam.mesh import per_vertex_normals

    noise = estimate_noise(Vn, Fc)
    b = noise if guided["strength"] == "auto" else guided["strength"]
    G = face_guidance(S, Fc, rm.r, per_vertex_normals(y, rm.faces))
    t_filter = time.perf_counter()
    filtered, params = adaptive_filter(Vn, Fc, G, b, max_vertex_iters=refine, **guided["overrides"])
    t_filter = time.perf_counter() - t_filter
    if filtered.refused:
        notes.append(f"the filter set for b = {b:.3f} moved the normals away from the network's field; "
                     f"{filtered.normal_iters} normal iterations kept (a coarse tessellation or fine detail "
                     "reads as noise: check the result)")
    elif b > 0 and filtered.residual > 1.5 * min(params["stop"], 1.0):
        notes.append(f"the filter moved the vertices {filtered.residual:.2f}× the estimated noise (b = {b:.3f}); "
                     "check the result")
    params = {"b": float(b), **params, "normal_iters_max": params["normal_iters"],
              "normal_iters": filtered.normal_iters, "residual": filtered.residual, "refused": filtered.refused,
              "seconds": t_filter}
    return filtered.vertices, noise, params


def _field_transfer(Vn, Fc, S, rm, y, transfer, refine) -> np.ndarray:
    """The "normals" and "displacement" transfers: the input's vertices (moved by their cells' displacements for
    "displacement"), then ``refine`` vertex-update iterations towards the network's normal field."""
    out = Vn.copy() if transfer == "normals" else Vn + (y - rm.vertices)[rm.cell_of]
    if refine == 0:
        return out
    from sphparam.mesh import per_vertex_normals, vertex_update
    from sphparam.transfer import transfer_back

    centroids = S[Fc].mean(axis=1)
    centroids /= np.linalg.norm(centroids, axis=1, keepdims=True)
    target = transfer_back(rm, centroids, per_vertex_normals(y, rm.faces))
    target /= np.maximum(np.linalg.norm(target, axis=1, keepdims=True), 1e-300)
    # "displacement": vertices alone in their cell already sit exactly where the network put their sample
    movable = None if transfer == "normals" else rm.cell_count[rm.cell_of] > 1
    return vertex_update(out, Fc, target, refine, movable=movable)


def _to_user(V_in, out_clean, vmap, centre, scale) -> np.ndarray:
    """The user's vertices, (n, 3): those validation kept at their denoised positions (back in the user's
    coordinates), the others unchanged."""
    out = V_in.copy()
    kept = vmap >= 0
    out[kept] = out_clean[vmap[kept]] * scale + centre
    return out


def _fidelity(Vc, V_out, Fc, Vn, noise, notes) -> dict:
    """:func:`imdnet.fidelity.fidelity` of a result, with the noise level the guided transfer measured (or, for the
    other transfers, measured here) as ``b``; a note when it fails, or when it passes on an anisotropic mesh."""
    from imdnet.fidelity import ANISOTROPY, fidelity

    if noise is None:
        from imdnet.guided import estimate_noise

        noise = estimate_noise(Vn, Fc)
    trust = {**fidelity(Vc, V_out, Fc, noise), "b": float(noise)}
    if not trust["ok"]:
        notes.append(f"the result is not trustworthy: {trust['problem']}")
    elif trust["anisotropy"] >= ANISOTROPY:
        notes.append(f"the mesh is {trust['anisotropy']:.0f}:1 anisotropic (thinnest extent {trust['thinnest']:.3g}); "
                     f"the result passed the checks: {trust['flipped']} faces turned over, the largest displacement "
                     f"{trust['max_displacement']:.3g} within the bound {trust['displacement_bound']:.3g}")
    return trust


def _guided_settings(transfer, strength, sigma_n, sigma_g, sigma_p, normal_iters) -> dict:
    """Check the "guided" transfer's options (before the slow stages); raise if they are given to another."""
    from imdnet.baselines._checks import check_iterations, check_positive

    overrides = {k: v for k, v in (("sigma_n", sigma_n), ("sigma_g", sigma_g), ("sigma_p", sigma_p),
                                   ("normal_iters", normal_iters)) if v is not None}
    if transfer != "guided":
        if overrides or not (isinstance(strength, str) and strength == "auto"):
            given = ", ".join([*overrides, *([] if isinstance(strength, str) and strength == "auto"
                                             else ["strength"])])
            raise ImdnetError(f"{given} only apply to transfer='guided', got transfer={transfer!r}")
        return {}
    if isinstance(strength, str):
        if strength != "auto":
            raise ImdnetError(f"strength must be 'auto' or a noise level b >= 0, got {strength!r}")
    elif isinstance(strength, bool) or not isinstance(strength, (int, float, np.integer, np.floating)) \
            or not np.isfinite(strength) or strength < 0:
        raise ImdnetError(f"strength must be 'auto' or a noise level b >= 0, got {strength!r}")
    else:
        strength = float(strength)
    for key in ("sigma_n", "sigma_g", "sigma_p"):
        if key in overrides:
            overrides[key] = check_positive(overrides[key], key)
    if "normal_iters" in overrides:
        overrides["normal_iters"] = check_iterations(overrides["normal_iters"], "normal_iters")
    return {"strength": strength, "overrides": overrides}


def denoise(V, F=None, model=None, **kwargs):
    """Denoise a closed genus-0 mesh and return its vertices in the user's own connectivity.

    See :func:`denoise_mesh` for the pipeline and the keyword arguments (:func:`denoise_mesh` returns everything,
    with ``DenoiseResult.to_trimesh()``).

    Parameters
    ----------
    V : (n, 3) float array, or a mesh with ``.vertices`` and ``.faces`` (``trimesh.Trimesh``)
    F : (m, 3) int array
        Omitted when ``V`` is a mesh.
    model : IMDNet, str or Path, optional
        A loaded model or a model file; defaults to the shipped model.

    Returns
    -------
    V_out : (n, 3) float64 array, or a trimesh.Trimesh when a mesh was given
        Same indexing as ``V``; use with the same ``F`` (the mesh: a new one with the same faces).

    Examples
    --------
    >>> import icosphere, trimesh
    >>> from imdnet.pipeline import denoise      # also imdnet.denoise
    >>> V, F = icosphere.icosphere(3)
    >>> denoise(V * 2.0, F, r=4).shape
    (642, 3)
    >>> denoise(trimesh.Trimesh(V * 2.0, F), r=4).faces.shape
    (1280, 3)
    """
    V, F, model, is_mesh = _mesh(V, F, model)
    res = denoise_mesh(V, F, model, **kwargs)
    return res.to_trimesh() if is_mesh else res.vertices


def denoise_icosphere(V, F=None, model=None, **kwargs):
    """Denoise and return the network's output mesh on the icosphere ``I_r``: ``(V_ico, F_ico)``, or a
    ``trimesh.Trimesh`` when a mesh was given (``V``, ``F`` and ``model`` as in :func:`denoise`).

    Examples
    --------
    >>> import icosphere
    >>> V, F = icosphere.icosphere(3)
    >>> [a.shape for a in denoise_icosphere(V, F, r=4)]
    [(2562, 3), (5120, 3)]
    """
    V, F, model, is_mesh = _mesh(V, F, model)
    res = denoise_mesh(V, F, model, **kwargs)
    return res.to_trimesh("icosphere") if is_mesh else (res.icosphere_vertices, res.icosphere_faces)
