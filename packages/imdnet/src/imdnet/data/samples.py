"""Training pairs made on the fly from the stored shapes: noise and rotation through the remesh operator."""

from __future__ import annotations

import hashlib
import json
import zipfile
from pathlib import Path
from typing import Literal, get_args

import numpy as np
import torch

from icosphere.errors import one_line
from imdnet.errors import ImdnetError

__all__ = ["DenoisingSamples", "random_rotation", "split_shapes", "load_shape", "PARAM_SOURCES", "ParamSource"]

#: Where the spherical map of a training sample comes from (see :class:`DenoisingSamples`).
ParamSource = Literal["clean", "noisy"]
PARAM_SOURCES: tuple[str, ...] = get_args(ParamSource)


def random_rotation(rng: np.random.Generator) -> np.ndarray:
    """A uniformly random rotation matrix (unit quaternion with Gaussian entries).

    Examples
    --------
    >>> import numpy as np
    >>> Q = random_rotation(np.random.default_rng(0))
    >>> bool(np.allclose(Q @ Q.T, np.eye(3))), bool(np.isclose(np.linalg.det(Q), 1))
    (True, True)
    """
    a, b, c, d = (q := rng.standard_normal(4)) / np.linalg.norm(q)
    return np.array([[a * a + b * b - c * c - d * d, 2 * (b * c - a * d), 2 * (b * d + a * c)],
                     [2 * (b * c + a * d), a * a - b * b + c * c - d * d, 2 * (c * d - a * b)],
                     [2 * (b * d - a * c), 2 * (c * d + a * b), a * a - b * b - c * c + d * d]])


def split_shapes(names, val_fraction: float = 0.2, seed: int = 0) -> tuple[list[str], list[str]]:
    """Split shape names (never samples) into train / validation, deterministically.

    Names are ranked by a hash of ``(seed, name)`` and the first ``round(val_fraction · n)`` (at least one, at
    most ``n - 1``) go to validation, so the split does not depend on the order of ``names``.

    Examples
    --------
    >>> train, val = split_shapes([f"s{i}" for i in range(10)])
    >>> len(train), len(val), sorted(train + val) == sorted(f"s{i}" for i in range(10))
    (8, 2, True)
    """
    names = sorted(set(names))
    if not 0.0 <= val_fraction < 1.0:
        raise ImdnetError(f"val_fraction must be in [0, 1), got {val_fraction}")
    ranked = sorted(names, key=lambda n: hashlib.sha256(f"{seed}:{n}".encode()).hexdigest())
    n_val = int(round(val_fraction * len(names)))
    if len(names) >= 2 and val_fraction > 0:
        n_val = min(max(n_val, 1), len(names) - 1)
    val = sorted(ranked[:n_val])
    return sorted(set(names) - set(val)), val


def load_shape(path) -> dict:
    """Load the stored shape ``FOLDER/NAME.npz`` (see :func:`imdnet.data.build_shape`) of a dataset folder or of a
    packed one (:func:`imdnet.data.pack_dataset`: read from its shard).

    Raises
    ------
    ImdnetError
        If the file is missing, damaged or not a shape file (the message says to rebuild it).
    """
    return _read_shape(path, lambda z: {**{k: z[k] for k in z.files}, "meta": json.loads(z["meta"].tobytes())})


def _load_meta(path) -> dict:
    """The metadata of a stored shape (only that member is read)."""
    return _read_shape(path, lambda z: json.loads(z["meta"].tobytes()))


def _read_shape(path, read):
    """``read(npz)`` of a stored shape, its failures as one :class:`ImdnetError` naming the file."""
    from .shards import shape_file

    source = shape_file(path)
    try:
        with np.load(source, allow_pickle=False) as z:
            return read(z)
    except FileNotFoundError:
        raise ImdnetError(f"{path}: no such file (a shape of the dataset); rebuild it with `imd dataset build` "
                          "(a rerun builds the missing ones)") from None
    except (OSError, EOFError, ValueError, KeyError, zipfile.BadZipFile) as e:  # JSONDecodeError is a ValueError
        raise ImdnetError(f"{path}: not a readable shape file ({one_line(e)[:200]}); rebuild it with "
                          "`imd dataset build` (a rerun rebuilds the missing ones)") from None
    finally:
        if hasattr(source, "close"):
            source.close()


class DenoisingSamples(torch.utils.data.Dataset):
    """Noisy / clean remeshing pairs of stored shapes, generated on the fly and reproducibly.

    Sample ``i`` of epoch ``e`` uses shape ``i // samples_per_shape`` and a generator seeded with
    ``(seed, e, i)``: a noise level drawn from ``noise_levels``, Gaussian noise along the vertex normals of
    the *input* mesh (σ = b · mean edge length), and, with ``rotate``, a uniformly random rotation of the
    spherical map before remeshing (so the icosphere samples the surface differently every time). Noisy and
    clean copies go through the *same* sparse remesh operator, so they correspond exactly.

    Parameters
    ----------
    files : list of Path
        Stored shapes ``FOLDER/NAME.npz`` (:func:`imdnet.data.build_dataset`; in a packed dataset,
        :func:`imdnet.data.pack_dataset`, the same paths name the shapes in its shards).
    r : int
        Icosphere level of the samples.
    noise_levels : tuple of float
        Noise factors ``b``.
    samples_per_shape : int
        Samples per shape and epoch.
    seed : int
    rotate : bool
        Random rotation of the spherical map.
    fixed : bool
        Ignore the epoch (a validation set: the same samples every time).
    param_source : {"clean", "noisy"}
        ``"clean"`` (default): the stored map of the clean shape. ``"noisy"``: parametrize every noisy copy
        afresh with the stored shape's spherical map method, as the paper does (seconds per sample instead of
        milliseconds).

    Returns (per item)
    ------------------
    noisy, clean : (N_v, 3) float32 tensors
    b : float tensor, the noise level
    """

    def __init__(self, files, r: int, noise_levels=(0.1, 0.2, 0.5), samples_per_shape: int = 1, seed: int = 0,
                 rotate: bool = True, fixed: bool = False, param_source: str = "clean"):
        if param_source not in PARAM_SOURCES:
            raise ImdnetError(f"param_source must be 'clean' or 'noisy', got {param_source!r}")
        self.param_source = param_source
        self.files = [Path(f) for f in files]
        if not self.files:
            raise ImdnetError("DenoisingSamples needs at least one stored shape")
        self.r = int(r)
        self.noise_levels = tuple(float(b) for b in noise_levels)
        self.samples_per_shape = int(samples_per_shape)
        self.seed, self.rotate, self.fixed = int(seed), bool(rotate), bool(fixed)
        self.epoch = 0
        self._shapes: dict[int, dict] = {}
        self._remesher = None

    def set_epoch(self, epoch: int) -> None:
        """Select the epoch (a new draw of noise and rotations unless ``fixed``)."""
        self.epoch = int(epoch)

    def __len__(self) -> int:
        return len(self.files) * self.samples_per_shape

    def _shape(self, k: int) -> dict:
        if k not in self._shapes:
            self._shapes[k] = load_shape(self.files[k])
        return self._shapes[k]

    @property
    def parametrization(self) -> str:
        """The spherical map method (:func:`sphparam.parametrize`'s ``method``) the shapes were built with (reads
        the metadata of every shape, not its arrays).

        Raises
        ------
        ImdnetError
            If the shapes were built with different maps.
        """
        from .build import stored_parametrization

        maps = {stored_parametrization(self._shapes[k]["meta"] if k in self._shapes else _load_meta(f))
                for k, f in enumerate(self.files)}
        if len(maps) > 1:
            raise ImdnetError(f"the stored shapes were built with different spherical maps ({', '.join(sorted(maps))})"
                             ": rebuild them with `imd dataset build`")
        return maps.pop()

    def sample(self, i: int) -> tuple[np.ndarray, np.ndarray, float]:
        """Sample ``i`` as float64 numpy arrays ``(noisy, clean, b)``."""
        from imdnet.noise import gaussian_normal_noise
        from sphparam.remesh import Remesher

        if not 0 <= i < len(self):
            raise IndexError(f"sample {i} out of range 0..{len(self) - 1}")
        sh = self._shape(i // self.samples_per_shape)
        rng = np.random.default_rng([self.seed, 0 if self.fixed else self.epoch, i])
        b = float(self.noise_levels[rng.integers(len(self.noise_levels))])
        noisy_V = gaussian_normal_noise(sh["V"], sh["F"], b, int(rng.integers(2**31)))
        S = sh["S"]
        if self.param_source == "noisy":
            import sphparam

            from .build import stored_parametrization

            S = sphparam.parametrize(noisy_V, sh["F"], method=stored_parametrization(sh["meta"]), seed=self.seed)
        S = S @ random_rotation(rng).T if self.rotate else S
        if self._remesher is None or self._remesher.r != self.r:
            self._remesher = Remesher(self.r)
        rm = self._remesher(sh["V"], sh["F"], S)
        return rm.apply(noisy_V), rm.vertices, b

    def __getitem__(self, i: int):
        noisy, clean, b = self.sample(i)
        return (torch.from_numpy(noisy.astype(np.float32)), torch.from_numpy(clean.astype(np.float32)),
                torch.tensor(b, dtype=torch.float32))
