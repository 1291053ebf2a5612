"""Packed datasets: the shape files of a dataset packed into a few uncompressed zip archives (shards), read with
random access.

A packed dataset folder holds ``shards/00000.zip``, ``shards/00001.zip``, ... and a ``manifest.json`` that is the
dataset folder's manifest (``shapes``, ``r``, ``seed``, ``failed``) plus ``storage`` (``"imdnet-shards-1"``),
``shards`` (the archives, relative to the folder) and ``index`` (shape name → ``[shard number, member name]``).
Each member is the shape's ``.npz`` file, byte for byte, so a shape reads the same from either format. The
readers take the path ``FOLDER/NAME.npz`` in both (:func:`imdnet.data.load_shape`, hence
:class:`imdnet.data.DenoisingSamples` and training): where no such file exists and the folder's manifest is a
packed one, the shape is read from its shard member. Each process opens the archives itself, so any number of
processes (DDP ranks, data loader workers) read one packed dataset at once without coordinating.
"""

from __future__ import annotations

import io
import json
import os
import secrets
import shutil
import zipfile
from collections import OrderedDict
from pathlib import Path

from imdnet.errors import ImdnetError
from imdnet.io import atomic_write_bytes

__all__ = ["STORAGE", "pack_dataset", "read_manifest", "shape_file"]

#: ``manifest["storage"]`` of a packed dataset.
STORAGE = "imdnet-shards-1"
_SHARDS = "shards"
#: archives a process keeps open (least recently used closed first)
_MAX_OPEN = 32
_DATE = (1980, 1, 1, 0, 0, 0)  # every member's zip date: the same input packs to the same bytes


def read_manifest(folder) -> dict:
    """The manifest of a dataset folder (:func:`imdnet.data.build_dataset`) or of a packed one (:func:`pack_dataset`).

    Raises
    ------
    ImdnetError
        If ``folder`` has no readable ``manifest.json`` listing its shapes.
    """
    path = Path(folder) / "manifest.json"
    try:
        manifest = json.loads(path.read_text())
    except FileNotFoundError:
        raise ImdnetError(f"{folder}: not a dataset folder (manifest.json missing; run `imd dataset build`)") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise ImdnetError(f"{path}: unreadable manifest ({' '.join(str(e).split())})") from None
    if not isinstance(manifest, dict) or not isinstance(manifest.get("shapes"), list):
        raise ImdnetError(f"{path}: not a dataset manifest (no list of shapes)")
    return manifest


def pack_dataset(src, dst, shard_size: int = 500, progress=None) -> dict:
    """Pack the shapes of a dataset into shards of ``shard_size`` shapes each (the last one may hold fewer).

    Parameters
    ----------
    src : str or Path
        A dataset folder, or a packed dataset (to pack it again with another shard size).
    dst : str or Path
        The packed dataset's folder (created); it may hold an earlier pack (replaced), nothing else.
    shard_size : int
        Shapes per shard.
    progress : callable, optional
        ``progress(done, total)`` after each shard written.

    Returns
    -------
    manifest : dict
        What ``dst/manifest.json`` holds (written last, atomically: a pack that was stopped leaves no manifest,
        and running it again completes it). The same source packs to the same bytes.

    Raises
    ------
    ImdnetError
        ``shard_size`` < 1, ``src`` not a dataset or holding no shape, ``dst`` the same folder as ``src`` or holding
        other files.

    Examples
    --------
    >>> import tempfile, numpy as np
    >>> from imdnet.io import save_npz, load_npz
    >>> root = Path(tempfile.mkdtemp())
    >>> (root / "data").mkdir()
    >>> for name in ("a", "b", "c"):
    ...     save_npz(root / "data" / f"{name}.npz", x=np.arange(3.0))
    >>> _ = (root / "data" / "manifest.json").write_text('{"shapes": ["a", "b", "c"]}')
    >>> pack_dataset(root / "data", root / "packed", shard_size=2)["shards"]
    ['shards/00000.zip', 'shards/00001.zip']
    >>> load_npz(shape_file(root / "packed" / "c.npz"))["x"]
    array([0., 1., 2.])
    """
    if isinstance(shard_size, bool) or not isinstance(shard_size, int) or shard_size < 1:
        raise ImdnetError(f"shard_size must be an integer >= 1, got {shard_size!r}")
    src, dst = Path(src), Path(dst)
    manifest = read_manifest(src)
    names = list(manifest["shapes"])
    if not names:
        raise ImdnetError(f"{src}: the dataset holds no shape")
    if dst.exists() and dst.resolve() == src.resolve():
        raise ImdnetError(f"{dst}: the packed dataset must go to another folder than its source")
    if dst.exists() and not dst.is_dir():
        raise ImdnetError(f"{dst} exists and is not a folder")
    if dst.is_dir():
        other = sorted(q.name for q in dst.iterdir() if q.name not in ("manifest.json", _SHARDS)
                       and not q.name.endswith(".tmp"))
        if other:
            raise ImdnetError(f"{dst} holds other files than a packed dataset ({', '.join(other[:3])}): choose a new "
                              "or empty folder")
    (dst / _SHARDS).mkdir(parents=True, exist_ok=True)
    for stale in [*dst.glob(".*.tmp"), *(dst / _SHARDS).glob(".*.tmp")]:  # of a pack that was killed
        stale.unlink(missing_ok=True)
    reader = _packed(src)
    chunks = [names[k : k + shard_size] for k in range(0, len(names), shard_size)]
    shards, index = [], {}
    for k, chunk in enumerate(chunks):
        rel = f"{_SHARDS}/{k:05d}.zip"
        _write_shard(dst / rel, [(f"{name}.npz", _opener(src, reader, name)) for name in chunk])
        shards.append(rel)
        index.update({name: [k, f"{name}.npz"] for name in chunk})
        if progress:
            progress(k + 1, len(chunks))
    packed = {key: manifest[key] for key in ("format", "r", "seed", "failed") if key in manifest}
    packed.update(storage=STORAGE, shapes=names, shards=shards, index=index)
    text = json.dumps(packed, sort_keys=True, separators=(",", ":"))  # one line: the index of a million shapes
    atomic_write_bytes(dst / "manifest.json", (text + "\n").encode())
    for old in (dst / _SHARDS).glob("*.zip"):  # of an earlier pack into more shards
        if f"{_SHARDS}/{old.name}" not in shards:
            old.unlink()
    return packed


def shape_file(path):
    """What ``numpy.load`` reads for the stored shape ``FOLDER/NAME.npz``: the file itself if it exists, else, in a
    packed dataset (:func:`pack_dataset`), a read-only seekable view of its shard member (nothing read yet, so
    ``numpy.load(...)["meta"]`` reads only the metadata).

    A path that is neither comes back unchanged, for ``numpy.load`` to report the missing file.
    """
    p = Path(path)
    if p.is_file():
        return p
    reader = _packed(p.parent)
    if reader is None or p.stem not in reader.index:
        return p
    return reader.member(p.stem)


class _Packed:
    """The shards of one packed dataset as one process reads them (archives opened on first use)."""

    def __init__(self, folder: Path, manifest: dict, stamp: tuple):
        self.folder, self.stamp = folder, stamp
        self.shards = [folder / rel for rel in manifest["shards"]]
        self.index = manifest["index"]
        self._spans: dict = {}  # shape name -> (shard, start, size) of its member's bytes

    def member(self, name: str) -> io.BufferedReader:
        if name not in self._spans:
            k, member = self.index[name]
            info = _archive(self.shards[k], self.stamp).getinfo(member)
            if info.compress_type != zipfile.ZIP_STORED:
                raise ImdnetError(f"{self.shards[k]}: member {member} is compressed (not made by pack_dataset)")
            fd = _descriptor(self.shards[k], self.stamp)
            header = os.pread(fd, 30, info.header_offset)  # the local header: its name and extra field lengths
            start = info.header_offset + 30 + int.from_bytes(header[26:28], "little") + \
                int.from_bytes(header[28:30], "little")
            self._spans[name] = self.shards[k], start, info.file_size
        shard, start, size = self._spans[name]
        return io.BufferedReader(_Span(_descriptor(shard, self.stamp), start, size))

    def open(self, name: str):
        k, member = self.index[name]
        return _archive(self.shards[k], self.stamp).open(member)


class _Span(io.RawIOBase):
    """Bytes ``start .. start + size`` of an open file, read with ``pread`` (no shared file offset: any number of
    readers, threads or forked processes at once) through its own duplicate of ``fd`` (closed with the span)."""

    def __init__(self, fd: int, start: int, size: int):
        self._fd, self._start, self._size, self._pos = os.dup(fd), start, size, 0

    def close(self) -> None:
        if not self.closed:
            os.close(self._fd)
        super().close()

    def readable(self) -> bool:
        return True

    def seekable(self) -> bool:
        return True

    def tell(self) -> int:
        return self._pos

    def seek(self, offset: int, whence: int = io.SEEK_SET) -> int:
        base = {io.SEEK_SET: 0, io.SEEK_CUR: self._pos, io.SEEK_END: self._size}[whence]
        self._pos = max(0, base + offset)
        return self._pos

    def readinto(self, buffer) -> int:
        n = max(0, min(len(buffer), self._size - self._pos))
        data = os.pread(self._fd, n, self._start + self._pos) if n else b""
        buffer[: len(data)] = data
        self._pos += len(data)
        return len(data)


#: per process: {(pid, folder): ((manifest mtime, size), _Packed or None)} and the open archives and file descriptors
#: {(pid, path, stamp): ...}; the pid keeps a forked child from using its parent's (a ZipFile shares its offset)
_READERS: dict = {}
_ARCHIVES: OrderedDict = OrderedDict()
_DESCRIPTORS: OrderedDict = OrderedDict()


def _packed(folder: Path) -> _Packed | None:
    """The reader of a packed dataset in ``folder``, or None (a folder dataset, or no dataset)."""
    folder = Path(folder)
    try:
        st = (folder / "manifest.json").stat()
    except OSError:
        return None
    key, stamp = (os.getpid(), str(folder.resolve())), (st.st_mtime_ns, st.st_size)
    cached = _READERS.get(key)
    if cached is None or cached[0] != stamp:
        try:
            manifest = read_manifest(folder)
        except ImdnetError:
            manifest = {}
        reader = _Packed(folder, manifest, stamp) if manifest.get("storage") == STORAGE else None
        _READERS[key] = cached = (stamp, reader)
    return cached[1]


def _archive(path: Path, stamp: tuple) -> zipfile.ZipFile:
    """The open archive ``path`` of the pack whose manifest has ``stamp`` (a new pack: opened anew)."""
    return _cached(_ARCHIVES, (os.getpid(), str(path), stamp), lambda: zipfile.ZipFile(path), lambda zf: zf.close())


def _descriptor(path: Path, stamp: tuple) -> int:
    return _cached(_DESCRIPTORS, (os.getpid(), str(path), stamp), lambda: os.open(path, os.O_RDONLY | os.O_CLOEXEC),
                   os.close)


def _cached(cache: OrderedDict, key: tuple, make, close):
    """``cache[key]``, made on first use; the least recently used beyond :data:`_MAX_OPEN` are closed (this
    process's; a forked child's copies of its parent's are only forgotten)."""
    value = cache.get(key)
    if value is None:
        value = cache[key] = make()
        while len(cache) > _MAX_OPEN:
            (owner, *_), oldest = cache.popitem(last=False)
            if owner == os.getpid():
                close(oldest)
    cache.move_to_end(key)
    return value


def _opener(src: Path, reader: _Packed | None, name: str):
    if reader is None:
        return lambda: open(src / f"{name}.npz", "rb")
    return lambda: reader.open(name)


def _write_shard(path: Path, members: list) -> None:
    """Write an uncompressed zip of ``(member name, opener)`` through a temporary file and an atomic rename."""
    tmp = path.parent / f".{path.name}.{secrets.token_hex(4)}.tmp"
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_CLOEXEC, 0o666)
    try:
        with os.fdopen(fd, "wb") as f:
            with zipfile.ZipFile(f, "w", compression=zipfile.ZIP_STORED) as zf:
                for member, opener in members:
                    info = zipfile.ZipInfo(member, date_time=_DATE)
                    info.external_attr = 0o644 << 16
                    with opener() as source, zf.open(info, "w") as target:
                        shutil.copyfileobj(source, target, 1 << 20)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
