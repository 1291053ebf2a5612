"""sphparam: genus-0 mesh validation and bijective spherical parametrization for IMD-Net."""

from .align import align
from .check import check_mesh
from .distortion import distortion
from .errors import MeshTopologyError, MeshTypeError, ParametrizationError
from .parametrize import METHODS, check_sphere_map, parametrize
from .validate import validate_mesh

__version__ = "0.1.0"

__all__ = [
    "METHODS",
    "MeshTopologyError",
    "MeshTypeError",
    "ParametrizationError",
    "align",
    "check_mesh",
    "check_sphere_map",
    "distortion",
    "parametrize",
    "validate_mesh",
]
