"""Datasets: per-shape parametrizations built once, training pairs made on the fly."""

from .build import (
    PARAMETRIZATION,
    UNRECORDED_PARAMETRIZATION,
    ShapeBuildError,
    build_dataset,
    build_shape,
    find_meshes,
    stored_parametrization,
)
from .samples import DenoisingSamples, random_rotation, split_shapes

__all__ = ["PARAMETRIZATION", "UNRECORDED_PARAMETRIZATION", "DenoisingSamples", "ShapeBuildError", "build_dataset",
           "build_shape", "find_meshes", "random_rotation", "split_shapes", "stored_parametrization"]
