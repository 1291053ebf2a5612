"""Reading and writing triangle meshes (OBJ, PLY, STL, OFF) with clear errors and atomic writes."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import numpy as np

__all__ = ["MeshIOError", "load_mesh", "save_mesh", "atomic_write_bytes", "MESH_SUFFIXES", "MAX_FACES"]

MESH_SUFFIXES = (".obj", ".ply", ".stl", ".off")
#: Largest input accepted (faces). Parametrizing more is possible but memory- and time-hungry on a laptop;
#: decimate first. The limit keeps a 2M-face scan from exhausting memory.
MAX_FACES = 1_500_000


class MeshIOError(ValueError):
    """A mesh file that cannot be read or written; the message names the file and the problem."""


def _one_line(e: BaseException) -> str:
    return " ".join(str(e).split()) or type(e).__name__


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


def load_mesh(path, max_faces: int = MAX_FACES) -> tuple[np.ndarray, np.ndarray]:
    """Read a triangle mesh with trimesh, without any processing, and check it is a usable array pair.

    Polygons are triangulated by the reader (fan triangulation); vertices are kept as stored (NaN and
    duplicates included) so that :func:`sphparam.validate_mesh` can report them.

    Parameters
    ----------
    path : str or Path
        An ``.obj``, ``.ply``, ``.stl`` or ``.off`` file.
    max_faces : int
        Refuse meshes with more triangles than this (see :data:`MAX_FACES`).

    Returns
    -------
    V : (n, 3) float64 array
    F : (m, 3) int64 array

    Raises
    ------
    MeshIOError
        Missing, unreadable or empty file, unknown extension, unparsable content, no triangles, too large.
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
    import trimesh  # heavy import, only when reading

    try:
        mesh = trimesh.load(str(p), file_type=suffix[1:], force="mesh", process=False)
    except Exception as e:  # noqa: BLE001 - any parser failure becomes one clear line
        raise MeshIOError(f"{p}: cannot parse {suffix[1:].upper()} file ({_one_line(e)})") from None
    V = np.asarray(getattr(mesh, "vertices", np.zeros((0, 3))))
    F = np.asarray(getattr(mesh, "faces", np.zeros((0, 3), dtype=np.int64)))
    if V.ndim != 2 or V.shape[1] != 3 or F.ndim != 2 or F.shape[1] != 3 or len(V) == 0 or len(F) == 0:
        raise MeshIOError(f"{p}: no triangles found (not a {suffix[1:].upper()} mesh, or one without faces)")
    if len(F) > max_faces:
        raise MeshIOError(f"{p}: {len(F)} faces is above the limit of {max_faces}; decimate the mesh first")
    return np.ascontiguousarray(V, dtype=np.float64), np.ascontiguousarray(F, dtype=np.int64)


def atomic_write_bytes(path, data: bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file in the same folder and an atomic rename.

    A crash leaves either the old file or the new one, never a half-written file.
    """
    p = Path(path)
    if p.is_dir():
        raise MeshIOError(f"{p}: is a directory")
    if not p.parent.exists():
        raise MeshIOError(f"{p.parent}: output folder does not exist")
    fd, tmp = tempfile.mkstemp(prefix=f".{p.name}.", suffix=".tmp", dir=p.parent)
    try:
        umask = os.umask(0)
        os.umask(umask)
        os.fchmod(fd, 0o666 & ~umask)  # mkstemp creates 0600; give the file the usual permissions
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, p)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def save_mesh(path, V, F, vertex_colors=None) -> None:
    """Write a triangle mesh atomically; the format follows the extension (binary PLY for ``.ply``).

    Parameters
    ----------
    path : str or Path
        Output file, ``.ply`` (binary), ``.obj``, ``.stl`` or ``.off``.
    V : (n, 3) float array
    F : (m, 3) int array
    vertex_colors : (n, 3) or (n, 4) uint8 array, optional
        Written where the format supports it (PLY, OBJ).
    """
    p = Path(path)
    suffix = p.suffix.lower()
    _check_suffix(p)
    import trimesh

    mesh = trimesh.Trimesh(np.asarray(V, dtype=np.float64), np.asarray(F, dtype=np.int64), process=False,
                           vertex_colors=vertex_colors)
    kwargs = {"encoding": "binary"} if suffix == ".ply" else {}
    data = mesh.export(file_type=suffix[1:], **kwargs)
    atomic_write_bytes(p, data if isinstance(data, bytes) else data.encode())
