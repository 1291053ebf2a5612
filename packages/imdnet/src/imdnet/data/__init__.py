"""Datasets: per-shape parametrizations built once, training pairs made on the fly."""

from .build import PARAMETRIZATION, ShapeBuildError, build_dataset, build_shape, find_meshes
from .samples import DenoisingSamples, random_rotation, split_shapes

__all__ = ["PARAMETRIZATION", "DenoisingSamples", "ShapeBuildError", "build_dataset", "build_shape", "find_meshes",
           "random_rotation", "split_shapes"]
