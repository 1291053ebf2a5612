"""Deterministic, atomic files: npz archives with fixed timestamps, safetensors model files."""

from __future__ import annotations

import io
import json
import zipfile
from pathlib import Path

import numpy as np

from icosphere.errors import one_line
from imdnet.errors import ModelFileError
from sphparam.io import atomic_write_bytes

__all__ = ["atomic_write_bytes", "save_npz", "load_npz", "ModelFileError", "save_weights", "load_weights"]


def save_npz(path, **arrays) -> None:
    """Write arrays as an uncompressed ``.npz`` whose bytes depend only on the arrays (fixed zip dates).

    ``numpy.savez`` stamps every member with the current time, so two identical builds differ; this
    writer is byte-reproducible and atomic.
    """
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_STORED) as zf:
        for name in sorted(arrays):
            member = io.BytesIO()
            np.lib.format.write_array(member, np.ascontiguousarray(arrays[name]), allow_pickle=False)
            info = zipfile.ZipInfo(f"{name}.npy", date_time=(1980, 1, 1, 0, 0, 0))
            info.external_attr = 0o644 << 16
            zf.writestr(info, member.getvalue())
    atomic_write_bytes(path, buf.getvalue())


def load_npz(path) -> dict:
    """Read an ``.npz`` written by :func:`save_npz` (no pickles)."""
    with np.load(path, allow_pickle=False) as z:
        return {k: z[k] for k in z.files}


def save_weights(path, tensors: dict, metadata: dict) -> None:
    """Write tensors and a JSON-serialisable ``metadata`` dict as one safetensors file, atomically."""
    from safetensors.torch import save

    data = save({k: v.detach().cpu().contiguous() for k, v in tensors.items()},
                metadata={"imdnet": json.dumps(metadata, sort_keys=True)})
    atomic_write_bytes(path, data)


def load_weights(path) -> tuple[dict, dict]:
    """Read a safetensors file written by :func:`save_weights`: ``(tensors, metadata)``.

    Raises
    ------
    ModelFileError
        Missing file, not a safetensors file (truncated or tampered), or no imdnet metadata.
    """
    from safetensors import SafetensorError
    from safetensors.torch import load

    p = Path(path)
    if not p.is_file():
        raise ModelFileError(f"{p}: model file not found")
    raw = p.read_bytes()
    try:
        tensors = load(raw)
        header_len = int.from_bytes(raw[:8], "little")
        header = json.loads(raw[8 : 8 + header_len])
        meta = json.loads(header.get("__metadata__", {}).get("imdnet", "null"))
    except (SafetensorError, ValueError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise ModelFileError(f"{p}: not a valid safetensors model file (truncated or corrupted: "
                             f"{one_line(e)})") from None
    if not isinstance(meta, dict):
        raise ModelFileError(f"{p}: safetensors file without imdnet metadata (not an imdnet model)")
    return tensors, meta
