"""Reading and writing triangle meshes (OBJ, PLY, STL, OFF) with clear errors and atomic writes."""

from __future__ import annotations

import contextlib
import os
import secrets
from collections.abc import Iterator
from pathlib import Path
from typing import BinaryIO

import numpy as np

from icosphere.errors import one_line

from .errors import MeshIOError

__all__ = ["MeshIOError", "load_mesh", "save_mesh", "ply_bytes", "atomic_write_bytes", "atomic_writer",
           "remove_temporary_files", "MESH_SUFFIXES", "MAX_FACES", "MAX_COORDINATE", "MIN_EXTENT"]

MESH_SUFFIXES = (".obj", ".ply", ".stl", ".off")
#: Largest input accepted (faces). Parametrizing more is possible but memory- and time-hungry on a laptop;
#: decimate first. The limit keeps a 2M-face scan from exhausting memory.
MAX_FACES = 1_500_000
#: Largest coordinate accepted (absolute value). Squared lengths, areas and volumes of larger coordinates
#: overflow float64 (1.8e308) in the checks and the geometry, so such files are refused with one line.
MAX_COORDINATE = 1e50
#: Smallest extent accepted (the longest side of the bounding box): below it squared lengths underflow.
MIN_EXTENT = 1e-50
#: (process id, temporary file) of the atomic writes in progress, for :func:`remove_temporary_files`
_IN_PROGRESS: set[tuple[int, str]] = set()


def _check_suffix(p: Path) -> None:
    if p.suffix.lower() not in MESH_SUFFIXES:
        expected = ", ".join(MESH_SUFFIXES)
        raise MeshIOError(f"{p}: unsupported extension {p.suffix or '(none)'}, expected one of {expected}")


def _declared_faces(p: Path) -> int | None:
    """Face count announced by a file's header (PLY, binary STL, OFF), read without loading the mesh."""
    suffix = p.suffix.lower()
    with open(p, "rb") as f:
        head = f.read(4096)
    if suffix == ".ply" and head.startswith(b"ply"):
        for line in head.split(b"\n"):
            parts = line.split()
            if len(parts) == 3 and parts[:2] == [b"element", b"face"] and parts[2].isdigit():
                return int(parts[2])
    elif suffix == ".stl" and not head.lstrip().lower().startswith(b"solid") and len(head) >= 84:
        n = int.from_bytes(head[80:84], "little")
        size = p.stat().st_size
        if size < 84 + 50 * n:
            raise MeshIOError(f"{p}: truncated or corrupted binary STL (header declares {n} triangles, the file "
                              f"holds {max(size - 84, 0) // 50})")
        return n
    elif suffix == ".off":
        rows = [r.split() for r in head.split(b"\n") if r.strip() and not r.startswith(b"#")]
        if rows and rows[0][0].endswith(b"OFF"):
            counts = rows[0][1:] if len(rows[0]) > 1 else (rows[1] if len(rows) > 1 else [])
            if len(counts) >= 2 and counts[1].isdigit():
                return int(counts[1])
    return None


def load_mesh(path, max_faces: int = MAX_FACES,
              max_coordinate: float = MAX_COORDINATE) -> tuple[np.ndarray, np.ndarray]:
    """Read a triangle mesh without any processing and check it is a usable array pair.

    OBJ is read by our own parser, the other formats by trimesh. Every vertex is kept as stored, in the
    file's order (NaN, duplicates and unreferenced vertices included) so that :func:`sphparam.validate_mesh`
    can report them and a result can be written back in the user's own indexing; polygons are fan-
    triangulated. STL stores no shared vertices: its ``V`` has three rows per triangle (a soup).

    Parameters
    ----------
    path : str or Path
        An ``.obj``, ``.ply``, ``.stl`` or ``.off`` file.
    max_faces : int
        Refuse meshes with more triangles than this (see :data:`MAX_FACES`).
    max_coordinate : float
        Refuse meshes with a larger finite coordinate (absolute value, see :data:`MAX_COORDINATE`).

    Returns
    -------
    V : (n, 3) float64 array
    F : (m, 3) int64 array

    Raises
    ------
    MeshIOError
        Missing, unreadable or empty file, unknown extension, unparsable content (with the line, for OBJ),
        a face index outside the vertices (OBJ: in the file's 1-based numbering), a PLY file that holds fewer
        elements than its header says, no triangles, too many faces, coordinates too large, a mesh smaller
        than :data:`MIN_EXTENT`.

    Examples
    --------
    >>> import tempfile
    >>> path = Path(tempfile.mkdtemp()) / "quad.obj"
    >>> text = "\\ufeffv 0 0 0\\r\\nv 9 9 9  # unused\\r\\nv 1 0 0\\r\\nv 1 1 0\\r\\nv 0 1 0\\r\\nf 1 -3 -2 -1\\r\\n"
    >>> _ = path.write_text(text, encoding="utf-8", newline="")
    >>> V, F = load_mesh(path)  # the BOM, CRLF, the comment and the unused vertex 2 change nothing
    >>> len(V), F.tolist()
    (5, [[0, 2, 3], [0, 3, 4]])
    """
    p = Path(path)
    suffix = p.suffix.lower()
    if not p.exists():
        raise MeshIOError(f"{p}: no such file")
    if p.is_dir():
        raise MeshIOError(f"{p}: is a directory, expected a mesh file")
    _check_suffix(p)
    if not os.access(p, os.R_OK):
        raise MeshIOError(f"{p}: permission denied")
    if p.stat().st_size == 0:
        raise MeshIOError(f"{p}: empty file")
    declared = _declared_faces(p)
    if declared is not None and declared > max_faces:
        raise MeshIOError(f"{p}: {declared} faces is above the limit of {max_faces}; decimate the mesh first")
    if suffix == ".obj":
        V, F = _read_obj(p, max_faces)
    else:
        if suffix == ".ply":
            _check_ply_size(p)
        V, F = _read_trimesh(p, suffix)
    if V.ndim != 2 or V.shape[1] != 3 or F.ndim != 2 or F.shape[1] != 3 or len(V) == 0 or len(F) == 0:
        raise MeshIOError(f"{p}: no triangles found (not a {suffix[1:].upper()} mesh, or one without faces)")
    if len(F) > max_faces:
        raise MeshIOError(f"{p}: {len(F)} faces is above the limit of {max_faces}; decimate the mesh first")
    V = np.ascontiguousarray(V, dtype=np.float64)
    F = np.ascontiguousarray(F, dtype=np.int64)
    if suffix != ".obj":  # the OBJ reader checks its indices itself, with the file's line numbers
        bad = (F < 0) | (F >= len(V))
        if bad.any():
            face = int(np.flatnonzero(bad.any(axis=1))[0])
            raise MeshIOError(f"{p}: face {face} (0-based) has vertex index {int(F[bad][0])}, outside the file's "
                              f"{len(V)} vertices (0..{len(V) - 1}); {int(bad.sum())} such indices")
    ok = np.isfinite(V).all(axis=1)  # NaN / inf are left to sphparam.validate_mesh, which names them
    if ok.any():
        largest = float(np.abs(V[ok]).max())
        if largest > max_coordinate:
            raise MeshIOError(f"{p}: coordinates too large (largest |coordinate| {largest:.3g}, the limit is "
                              f"{max_coordinate:.0e}): scale the mesh down first")
        with np.errstate(over="ignore"):  # max - min of ±1e308 is inf: large, not small
            extent = float((V[ok].max(axis=0) - V[ok].min(axis=0)).max())
        if 0 < extent < MIN_EXTENT:  # squared lengths and areas would underflow to 0: every face "degenerate"
            raise MeshIOError(f"{p}: coordinates too small (the mesh spans {extent:.3g}, the limit is "
                              f"{MIN_EXTENT:.0e}): scale the mesh up first")
    return V, F


def _read_trimesh(p: Path, suffix: str) -> tuple[np.ndarray, np.ndarray]:
    """PLY, STL, OFF through trimesh without processing (all vertices kept, STL as a triangle soup)."""
    import trimesh  # heavy import, only when reading

    try:
        mesh = trimesh.load(str(p), file_type=suffix[1:], force="mesh", process=False)
    except Exception as e:  # noqa: BLE001 - any parser failure becomes one clear line
        raise MeshIOError(f"{p}: cannot parse {suffix[1:].upper()} file ({one_line(e)})") from None
    V = np.asarray(getattr(mesh, "vertices", np.zeros((0, 3))))
    F = np.asarray(getattr(mesh, "faces", np.zeros((0, 3), dtype=np.int64)))
    return V, F


def _read_obj(p: Path, max_faces: int) -> tuple[np.ndarray, np.ndarray]:
    """Our own OBJ reader: every ``v`` kept in the file's order (unreferenced ones included), polygons fan-
    triangulated, negative (relative) indices resolved; errors name the file's line and its 1-based index.

    A UTF-8 BOM, CRLF or CR line ends, tabs, comments (also after data), ``\\`` line continuations, ``vt`` /
    ``vn`` / ``vp`` / ``l`` / ``g`` / ``usemtl`` and other statements, texture / normal indices (``f 1/2/3``)
    and extra vertex fields (``v x y z w`` or ``v x y z r g b``) change nothing.
    """
    data = p.read_bytes()
    if data.startswith((b"\xff\xfe", b"\xfe\xff")):
        raise MeshIOError(f"{p}: cannot parse OBJ file (UTF-16 text; save it as UTF-8 or ASCII)")
    if data.startswith(b"\xef\xbb\xbf"):
        data = data[3:]
    lines = data.splitlines()
    if sum(1 for line in lines if line[:2] in (b"f ", b"f\t")) > max_faces:  # each one is one triangle or more
        raise MeshIOError(f"{p}: more than {max_faces} faces is above the limit; decimate the mesh first")
    coords: list[float] = []
    corners: list[int] = []  # the indices as written, every face's in turn
    sizes: list[int] = []  # corners per face
    line_of: list[int] = []  # 1-based line number of every face
    defined: list[int] = []  # vertices defined before every face (what a negative index counts back from)
    pending, continued = b"", b"\\" in data
    for number, line in enumerate(lines, 1):
        if b"#" in line:
            line = line.split(b"#", 1)[0]
        if continued:
            if line.rstrip().endswith(b"\\"):  # continues on the next line
                pending += line.rstrip()[:-1] + b" "
                continue
            if pending:
                line, pending = pending + line, b""
        parts = line.split()
        if not parts:
            continue
        key = parts[0]
        if key == b"v":
            if len(parts) < 4:
                raise MeshIOError(f"{p}: line {number}: a vertex needs 3 coordinates, got {len(parts) - 1}")
            try:
                coords += (float(parts[1]), float(parts[2]), float(parts[3]))
            except ValueError:
                raise MeshIOError(f"{p}: line {number}: cannot read the vertex "
                                  f"{b' '.join(parts[1:4]).decode(errors='replace')!r}") from None
        elif key == b"f":
            if len(parts) < 4:
                raise MeshIOError(f"{p}: line {number}: a face needs at least 3 vertices, got {len(parts) - 1}")
            try:
                corners += [int(t.split(b"/", 1)[0]) for t in parts[1:]] if b"/" in line else map(int, parts[1:])
            except ValueError:
                raise MeshIOError(f"{p}: line {number}: cannot read the face "
                                  f"{b' '.join(parts[1:]).decode(errors='replace')[:60]!r}") from None
            sizes.append(len(parts) - 1)
            line_of.append(number)
            defined.append(len(coords) // 3)
    V = np.array(coords, dtype=np.float64).reshape(-1, 3)
    if not sizes:
        return V, np.zeros((0, 3), dtype=np.int64)
    idx = np.array(corners, dtype=np.int64)
    size = np.array(sizes, dtype=np.int64)
    face_of = np.repeat(np.arange(len(size)), size)  # the face of every corner
    n = len(V)
    resolved = np.where(idx < 0, np.repeat(np.array(defined, dtype=np.int64), size) + idx, idx - 1)
    for bad, why in ((idx == 0, "is invalid: OBJ indices start at 1"),
                     ((idx < 0) & (resolved < 0), "reaches back before the first vertex"),
                     (idx > n, f"is out of range: the file has {n} vertices (1..{n})")):
        if bad.any():
            k = int(np.flatnonzero(bad)[0])
            more = int(bad.sum()) - 1
            raise MeshIOError(f"{p}: line {line_of[face_of[k]]}: face index {int(idx[k])} {why}"
                              + (f" ({more} more like it)" if more else ""))
    start = np.cumsum(size) - size
    tri_face = np.repeat(np.arange(len(size)), size - 2)  # a fan of size - 2 triangles per polygon
    j = np.arange(len(tri_face)) - np.repeat(np.cumsum(size - 2) - (size - 2), size - 2) + 1
    s = start[tri_face]
    F = np.stack([resolved[s], resolved[s + j], resolved[s + j + 1]], axis=1)
    return V, F


def _check_ply_size(p: Path) -> None:
    """Refuse a PLY file that holds fewer elements than its header announces (trimesh reads what is there)."""
    with open(p, "rb") as f:
        head = f.read(65536)
    end = head.find(b"end_header")
    if not head.startswith(b"ply") or end < 0:
        return  # not a PLY header: left to the parser's error
    body_start = head.find(b"\n", end)
    if body_start < 0:
        return
    header = head[:end].decode("ascii", errors="replace").split("\n")
    fmt = next((row.split()[1] for row in header if row.startswith("format") and len(row.split()) > 1), "")
    elements: list[list] = []  # [name, count, [property sizes or None for lists], list element sizes]
    sizes = {"char": 1, "uchar": 1, "int8": 1, "uint8": 1, "short": 2, "ushort": 2, "int16": 2, "uint16": 2,
             "int": 4, "uint": 4, "int32": 4, "uint32": 4, "float": 4, "float32": 4, "double": 8, "float64": 8}
    for row in header:
        words = row.split()
        if len(words) == 3 and words[0] == "element" and words[2].isdigit():
            elements.append([words[1], int(words[2]), 0])
        elif words[:1] == ["property"] and elements:
            if len(words) >= 5 and words[1] == "list":  # a list: its count, then (for faces) at least 3 items
                items = 3 if elements[-1][0] == "face" else 0
                elements[-1][2] += sizes.get(words[2], 1) + items * sizes.get(words[3], 1)
            elif len(words) >= 3:
                elements[-1][2] += sizes.get(words[1], 1)
    plural = {"vertex": "vertices", "face": "faces"}
    if fmt == "ascii":  # one row per element
        with open(p, "rb") as f:
            f.seek(body_start + 1)
            left = sum(1 for row in f if row.strip())
        for name, count, _ in elements:
            if left < count:
                raise MeshIOError(f"{p}: truncated PLY file: the header says {count} {plural.get(name, name)}, "
                                  f"the file has {left}")
            left -= count
    elif fmt.startswith("binary"):
        need = sum(count * size for _, count, size in elements)
        have = p.stat().st_size - body_start - 1
        if have < need:
            what = " and ".join(f"{count} {plural[name]}" for name, count, _ in elements if name in plural)
            raise MeshIOError(f"{p}: truncated PLY file: the header says {what} (at least {need} bytes of data), "
                              f"the file has {have} bytes")


def atomic_write_bytes(path, data: bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file in the same folder and an atomic rename
    (:func:`atomic_writer` with one write).

    A crash leaves either the old file or the new one, never a half-written file.

    Raises
    ------
    MeshIOError, OSError
        As :func:`atomic_writer`.

    Examples
    --------
    >>> import tempfile
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     atomic_write_bytes(Path(tmp) / "a.txt", b"hello")
    ...     [q.name for q in Path(tmp).iterdir()], (Path(tmp) / "a.txt").read_bytes()
    (['a.txt'], b'hello')
    """
    with atomic_writer(path) as f:
        f.write(data)


@contextlib.contextmanager
def atomic_writer(path) -> Iterator[BinaryIO]:
    """A binary file to write ``path`` with, streamed: what the block wrote replaces ``path`` when it ends.

    The bytes go to a temporary file in the same folder (``.NAME.XXXXXXXX.tmp``), which is flushed to disk and
    renamed onto ``path`` atomically once the block ends without an exception: a crash leaves either the old file
    or the new one, never a half-written file. The temporary file is removed on any exception, KeyboardInterrupt
    included; a process that a signal handler ends at once removes its own with :func:`remove_temporary_files`
    (only SIGKILL or a power loss can leave one behind).

    Raises
    ------
    MeshIOError
        ``path`` is a folder, or its folder does not exist.
    OSError
        The file cannot be written (permission, read-only or full file system): the message names ``path``,
        not the temporary file.

    Examples
    --------
    >>> import tempfile
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     with atomic_writer(Path(tmp) / "a.txt") as f:
    ...         _ = f.write(b"hel")
    ...         _ = f.write(b"lo")
    ...         [q.name for q in Path(tmp).iterdir()][0].endswith(".tmp")  # nothing at a.txt yet
    ...     [q.name for q in Path(tmp).iterdir()], (Path(tmp) / "a.txt").read_bytes()
    True
    (['a.txt'], b'hello')
    """
    p = Path(path)
    if p.is_dir():
        raise MeshIOError(f"{p}: is a directory")
    if not p.parent.exists():
        raise MeshIOError(f"{p.parent}: output folder does not exist")
    entry = None
    try:
        while True:
            # registered before it exists, so that a signal handler ending the process at once finds it
            entry = (os.getpid(), str(p.parent / f".{p.name}.{secrets.token_hex(4)}.tmp"))
            _IN_PROGRESS.add(entry)
            try:  # O_EXCL: never another file's name; mode 0o666 less the umask, as for any new file
                fd = os.open(entry[1], os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_CLOEXEC, 0o666)
                break
            except FileExistsError:  # someone else's file: never removed
                _IN_PROGRESS.discard(entry)
                entry = None
        with os.fdopen(fd, "wb") as f:
            yield f
            f.flush()
            os.fsync(f.fileno())
        os.replace(entry[1], p)
    except BaseException as e:
        if entry is not None:
            Path(entry[1]).unlink(missing_ok=True)
        if isinstance(e, OSError) and e.errno is not None and e.filename in (None, entry and entry[1]):
            raise OSError(e.errno, e.strerror, str(p)) from None  # name the user's file, not the temporary one
        raise
    finally:
        _IN_PROGRESS.discard(entry)


def remove_temporary_files() -> int:
    """Delete the temporary files of this process's :func:`atomic_writer` (and :func:`atomic_write_bytes`) calls
    still in progress.

    For a signal handler that ends the process at once (``os._exit``): an exception already removes them.

    Returns
    -------
    n : int
        Files removed.

    Examples
    --------
    >>> remove_temporary_files()  # no write in progress
    0
    """
    pid, n = os.getpid(), 0
    for owner, tmp in list(_IN_PROGRESS):
        if owner == pid:
            try:
                os.unlink(tmp)
                n += 1
            except OSError:
                pass
    return n


def save_mesh(path, V, F, vertex_colors=None) -> None:
    """Write a triangle mesh atomically; the format follows the extension (binary PLY for ``.ply``).

    Every vertex is written, in order (unreferenced ones included). PLY (binary, ``double``), OBJ and OFF
    keep the exact float64 coordinates (OBJ / OFF with the 17 significant digits that read back as the same
    number); STL stores float32 triangles by its format.

    Parameters
    ----------
    path : str or Path
        Output file, ``.ply`` (binary), ``.obj``, ``.stl`` or ``.off``.
    V : (n, 3) float array
    F : (m, 3) int array
    vertex_colors : (n, 3) or (n, 4) uint8 array, optional
        Written where the format supports it (PLY, OBJ).

    Raises
    ------
    MeshIOError
        Unknown extension; for STL, a coordinate beyond float32's range (3.4e38).

    Examples
    --------
    >>> import tempfile
    >>> V = np.array([[1e-30, 0, 0], [0, 1 / 3, 0], [0, 0, 1e30], [7, 7, 7]])
    >>> path = Path(tempfile.mkdtemp()) / "m.obj"
    >>> save_mesh(path, V, np.array([[0, 1, 2]]))
    >>> V2, F2 = load_mesh(path)
    >>> bool((V2 == V).all()), F2.tolist()
    (True, [[0, 1, 2]])
    """
    p = Path(path)
    suffix = p.suffix.lower()
    _check_suffix(p)
    V = np.asarray(V, dtype=np.float64).reshape(-1, 3)
    F = np.asarray(F, dtype=np.int64).reshape(-1, 3)
    if suffix == ".obj":
        data = _obj_bytes(V, F, vertex_colors)
    elif suffix == ".off":
        data = _off_bytes(V, F)
    elif suffix == ".ply":
        data = ply_bytes(V, F, vertex_colors)
    else:
        finite = np.abs(V[np.isfinite(V)])
        if finite.size and finite.max() > np.finfo(np.float32).max:
            raise MeshIOError(f"{p}: STL stores float32 coordinates, this mesh has one of {finite.max():.3g}: "
                              "write .ply, .obj or .off instead")
        import trimesh

        data = trimesh.Trimesh(V, F, process=False).export(file_type="stl")
    atomic_write_bytes(p, data if isinstance(data, bytes) else data.encode())


def _obj_bytes(V: np.ndarray, F: np.ndarray, vertex_colors=None) -> bytes:
    """An OBJ file of ``V`` (exact float64 digits; colours as ``v x y z r g b`` in 0..1) and ``F`` (1-based)."""
    if vertex_colors is not None:
        rgb = np.asarray(vertex_colors, dtype=np.float64).reshape(len(V), -1)[:, :3] / 255.0
        rows = [f"v {x!r} {y!r} {z!r} {r:.4f} {g:.4f} {b:.4f}"
                for (x, y, z), (r, g, b) in zip(V.tolist(), rgb.tolist())]
    else:
        rows = [f"v {x!r} {y!r} {z!r}" for x, y, z in V.tolist()]
    rows += ["f %d %d %d" % tuple(f) for f in (F + 1).tolist()]
    return ("\n".join(rows) + "\n").encode()


def _off_bytes(V: np.ndarray, F: np.ndarray) -> bytes:
    """An OFF file of ``V`` (exact float64 digits) and ``F``."""
    rows = ["OFF", f"{len(V)} {len(F)} 0"] + [f"{x!r} {y!r} {z!r}" for x, y, z in V.tolist()]
    rows += ["3 %d %d %d" % tuple(f) for f in F.tolist()]
    return ("\n".join(rows) + "\n").encode()


def ply_bytes(V: np.ndarray, F: np.ndarray, vertex_colors=None) -> bytes:
    """The bytes :func:`save_mesh` writes for ``.ply``: binary little-endian, ``double`` x y z (and ``uchar`` red
    green blue alpha), ``int`` faces; identical arrays give identical bytes. Nothing is checked.

    Parameters
    ----------
    V : (n, 3) float64 array
    F : (m, 3) int64 array
    vertex_colors : (n, 3) or (n, 4) uint8 array, optional

    Returns
    -------
    data : bytes

    Examples
    --------
    >>> ply_bytes(np.eye(3), np.array([[0, 1, 2]]))[:15]
    b'ply\\nformat bina'
    """
    fields = [("xyz", "<f8", 3)]
    props = "property double x\nproperty double y\nproperty double z\n"
    if vertex_colors is not None:
        fields.append(("rgba", "u1", 4))
        props += "property uchar red\nproperty uchar green\nproperty uchar blue\nproperty uchar alpha\n"
    vert = np.zeros(len(V), dtype=fields)
    vert["xyz"] = V
    if vertex_colors is not None:
        c = np.asarray(vertex_colors, dtype=np.uint8).reshape(len(V), -1)
        vert["rgba"] = np.concatenate([c[:, :4], np.full((len(V), 4 - min(c.shape[1], 4)), 255, np.uint8)], 1)
    face = np.zeros(len(F), dtype=[("n", "u1"), ("i", "<i4", 3)])
    face["n"], face["i"] = 3, F
    head = (f"ply\nformat binary_little_endian 1.0\nelement vertex {len(V)}\n{props}element face {len(F)}\n"
            "property list uchar int vertex_indices\nend_header\n")
    return head.encode() + vert.tobytes() + face.tobytes()
