"""sphparam: genus-0 mesh validation, bijective spherical parametrization, icosphere remeshing for IMD-Net."""

from .align import align
from .check import check_mesh
from .distortion import distortion
from .errors import InternalError, MeshIOError, MeshTopologyError, MeshTypeError, ParametrizationError, SphparamError
from .hausdorff import hausdorff
from .holes import fill_holes
from .io import load_mesh, save_mesh
from .parametrize import METHODS, check_sphere_map, parametrize
from .raycast import RadialLocator
from .remesh import Remesher, Remeshing, remesh
from .repair import RepairResult, repair
from .transfer import transfer_back
from .validate import validate_mesh

__version__ = "0.1.0"

__all__ = [
    "METHODS",
    "InternalError",
    "MeshIOError",
    "MeshTopologyError",
    "MeshTypeError",
    "ParametrizationError",
    "RadialLocator",
    "Remesher",
    "Remeshing",
    "RepairResult",
    "SphparamError",
    "align",
    "check_mesh",
    "check_sphere_map",
    "distortion",
    "fill_holes",
    "hausdorff",
    "load_mesh",
    "parametrize",
    "remesh",
    "repair",
    "save_mesh",
    "transfer_back",
    "validate_mesh",
]
