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
import shutil
import zipfile
from collections import OrderedDict
from pathlib import Path

from icosphere.errors import one_line
from imdnet.errors import ImdnetError
from sphparam.io import atomic_write_bytes, atomic_writer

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
        If ``folder`` has no readable ``manifest.json`` listing its shapes (a packed one: and its shards and index),
        or holds the shards of a pack that was stopped before its manifest was written.
    """
    path = Path(folder) / "manifest.json"
    try:
        manifest = json.loads(path.read_text())
    except FileNotFoundError:
        if (Path(folder) / _SHARDS).is_dir():
            raise ImdnetError(_incomplete(folder)) from None
        raise ImdnetError(f"{folder}: not a dataset folder (manifest.json missing; run `imd dataset build`)") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise ImdnetError(f"{path}: unreadable manifest ({one_line(e)})") from None
    if not isinstance(manifest, dict) or not isinstance(manifest.get("shapes"), list):
        raise ImdnetError(f"{path}: not a dataset manifest (no list of shapes)")
    if manifest.get("storage", STORAGE) != STORAGE:
        raise ImdnetError(f"{path}: storage {manifest['storage']!r} is not one this version reads ({STORAGE!r})")
    shards = manifest.get("shards")
    if "storage" in manifest and not (isinstance(shards, list) and all(isinstance(x, str) for x in shards)
                                      and isinstance(manifest.get("index"), dict)):
        raise ImdnetError(f"{path}: a packed dataset's manifest without its list of shards and its index: "
                          "pack the dataset again")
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
        ``progress(done, total, shard)`` after each shard written (``shard``: its path).

    Returns
    -------
    manifest : dict
        What ``dst/manifest.json`` holds. An earlier pack's manifest is removed before the first shard is written
        and the new one is written last, atomically: a pack that was stopped leaves no manifest (the readers say
        the folder is an incomplete pack), and running it again completes it. The same source packs to the same
        bytes.

    Raises
    ------
    ImdnetError
        ``shard_size`` < 1, ``src`` not a dataset or holding no shape, ``dst`` the same folder as ``src`` or holding
        other files.

    Examples
    --------
    >>> import tempfile, numpy as np
    >>> from imdnet.io import save_npz, load_npz
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     root = Path(tmp)
    ...     (root / "data").mkdir()
    ...     for name in ("a", "b", "c"):
    ...         save_npz(root / "data" / f"{name}.npz", x=np.arange(3.0))
    ...     _ = (root / "data" / "manifest.json").write_text('{"shapes": ["a", "b", "c"]}')
    ...     print(pack_dataset(root / "data", root / "packed", shard_size=2)["shards"])
    ...     print(load_npz(shape_file(root / "packed" / "c.npz"))["x"])
    ['shards/00000.zip', 'shards/00001.zip']
    [0. 1. 2.]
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
    reader = _packed(src)
    (dst / _SHARDS).mkdir(parents=True, exist_ok=True)
    # an earlier pack's manifest goes first: stopped after a shard, it would point into the new shards
    (dst / "manifest.json").unlink(missing_ok=True)
    for stale in [*dst.glob(".*.tmp"), *(dst / _SHARDS).glob(".*.tmp")]:  # of a pack that was killed
        stale.unlink(missing_ok=True)
    chunks = [names[k : k + shard_size] for k in range(0, len(names), shard_size)]
    shards, index = [], {}
    for k, chunk in enumerate(chunks):
        rel = f"{_SHARDS}/{k:05d}.zip"
        _write_shard(dst / rel, [(f"{name}.npz", _opener(src, reader, name)) for name in chunk])
        shards.append(rel)
        index.update({name: [k, f"{name}.npz"] for name in chunk})
        if progress:
            progress(k + 1, len(chunks), dst / rel)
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

    Raises
    ------
    ImdnetError
        The folder is a damaged pack (its manifest unreadable or without its index, a shard missing or not a zip
        archive, a member not where the index says) or one that was stopped before its manifest was written: the
        message names the file.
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
            shard, info = self._locate(name)
            if info.compress_type != zipfile.ZIP_STORED:
                raise ImdnetError(f"{shard}: member {info.filename} is compressed (not made by pack_dataset)")
            fd = _descriptor(shard, self.stamp)
            header = os.pread(fd, 30, info.header_offset)  # the local header: its name and extra field lengths
            if len(header) < 30 or header[:4] != b"PK\x03\x04":
                raise ImdnetError(f"{shard}: damaged shard (member {info.filename}: no local header where its "
                                  "directory says): pack the dataset again")
            start = info.header_offset + 30 + int.from_bytes(header[26:28], "little") + \
                int.from_bytes(header[28:30], "little")
            self._spans[name] = shard, start, info.file_size
        shard, start, size = self._spans[name]
        return io.BufferedReader(_Span(_descriptor(shard, self.stamp), start, size))

    def open(self, name: str):
        shard, info = self._locate(name)
        return _archive(shard, self.stamp).open(info)

    def _locate(self, name: str) -> tuple[Path, zipfile.ZipInfo]:
        """The shard of shape ``name`` and its member's entry, as the index says."""
        entry = self.index[name]
        if not (isinstance(entry, list) and len(entry) == 2 and type(entry[0]) is int
                and 0 <= entry[0] < len(self.shards) and isinstance(entry[1], str)):
            raise ImdnetError(f"{self.folder / 'manifest.json'}: damaged index (shape {name}: {entry!r} is not "
                              "[shard number, member name]): pack the dataset again")
        shard = self.shards[entry[0]]
        try:
            return shard, _archive(shard, self.stamp).getinfo(entry[1])
        except KeyError:
            raise ImdnetError(f"{shard}: no member {entry[1]} (the shard does not match "
                              f"{self.folder / 'manifest.json'}): pack the dataset again") from None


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
    except FileNotFoundError:
        if (folder / _SHARDS).is_dir():
            raise ImdnetError(_incomplete(folder)) from None
        return None
    except OSError:
        return None
    key, stamp = (os.getpid(), str(folder.resolve())), (st.st_mtime_ns, st.st_size)
    cached = _READERS.get(key)
    if cached is None or cached[0] != stamp:
        manifest = read_manifest(folder)  # a damaged one is refused, naming it
        reader = _Packed(folder, manifest, stamp) if manifest.get("storage") == STORAGE else None
        _READERS[key] = cached = (stamp, reader)
    return cached[1]


def _incomplete(folder) -> str:
    return (f"{folder}: not a complete packed dataset (shards without manifest.json: a pack was stopped); run "
            "`imd dataset pack` again")


def _archive(path: Path, stamp: tuple) -> zipfile.ZipFile:
    """The open archive ``path`` of the pack whose manifest has ``stamp`` (a new pack: opened anew)."""
    return _cached(_ARCHIVES, (os.getpid(), str(path), stamp), lambda: _shard(zipfile.ZipFile, path),
                   lambda zf: zf.close())


def _descriptor(path: Path, stamp: tuple) -> int:
    return _cached(_DESCRIPTORS, (os.getpid(), str(path), stamp),
                   lambda: _shard(os.open, path, os.O_RDONLY | os.O_CLOEXEC), os.close)


def _shard(opener, path: Path, *args):
    """``opener(path, *args)``; a missing or damaged shard is an :class:`ImdnetError` naming it."""
    try:
        return opener(path, *args)
    except FileNotFoundError:
        raise ImdnetError(f"{path}: shard missing (listed in {path.parent.parent / 'manifest.json'}): pack the "
                          "dataset again") from None
    except (zipfile.BadZipFile, OSError) as e:
        raise ImdnetError(f"{path}: damaged shard ({one_line(e)}): pack the dataset again") from None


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
    """Write an uncompressed zip of ``(member name, opener)`` atomically (:func:`sphparam.io.atomic_writer`)."""
    with atomic_writer(path) as f, zipfile.ZipFile(f, "w", compression=zipfile.ZIP_STORED) as zf:
        for member, opener in members:
            info = zipfile.ZipInfo(member, date_time=_DATE)
            info.external_attr = 0o644 << 16
            with opener() as source, zf.open(info, "w") as target:
                shutil.copyfileobj(source, target, 1 << 20)
