"""Datasets: per-shape parametrizations built once (a folder of shape files, or packed into shards), training pairs
made on the fly.

The public names are imported on first use: building a dataset (``imdnet.data.build``, what a cluster's workers
run) does not import torch; :class:`DenoisingSamples` does.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from imdnet._lazy import lazy_names

#: public name -> the submodule that defines it
_SOURCES = {
    "PARAMETRIZATION": "imdnet.data.build",
    "UNRECORDED_PARAMETRIZATION": "imdnet.data.build",
    "ShapeBuildError": "imdnet.data.build",
    "build_dataset": "imdnet.data.build",
    "build_shape": "imdnet.data.build",
    "find_meshes": "imdnet.data.build",
    "stored_parametrization": "imdnet.data.build",
    "pack_dataset": "imdnet.data.shards",
    "read_manifest": "imdnet.data.shards",
    "DenoisingSamples": "imdnet.data.samples",
    "load_shape": "imdnet.data.samples",
    "random_rotation": "imdnet.data.samples",
    "split_shapes": "imdnet.data.samples",
}

__all__ = ["PARAMETRIZATION", "UNRECORDED_PARAMETRIZATION", "DenoisingSamples", "ShapeBuildError", "build_dataset",
           "build_shape", "find_meshes", "load_shape", "pack_dataset", "random_rotation", "read_manifest",
           "split_shapes", "stored_parametrization"]  # the keys of _SOURCES

if TYPE_CHECKING:  # what type checkers and IDEs see: the names as eager imports
    from .build import (
        PARAMETRIZATION,
        UNRECORDED_PARAMETRIZATION,
        ShapeBuildError,
        build_dataset,
        build_shape,
        find_meshes,
        stored_parametrization,
    )
    from .samples import DenoisingSamples, load_shape, random_rotation, split_shapes
    from .shards import pack_dataset, read_manifest


__getattr__, __dir__ = lazy_names("imdnet.data", _SOURCES, globals())
