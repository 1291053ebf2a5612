"""Subdivided icosahedron grids in the 5-chart atlas order of icosahedral CNNs.

Vertex id ``c·H·W + h·W + w`` is atlas pixel ``(c, h, w)`` (``H = 2^r``, ``W = 2^(r+1)``), followed by the
north and the south pole, so per-vertex data and CNN atlas tensors never need reordering.

Examples
--------
>>> import icosphere
>>> V, F = icosphere.icosphere(6)
>>> V.shape, F.shape
((40962, 3), (81920, 3))
"""

from .atlas import (
    LATTICE_DIRECTIONS,
    atlas_shape,
    n_faces,
    n_vertices,
    padded_index,
    pixel_to_vertex,
    vertex_to_pixel,
)
from .dual import DualCells, dual_cells, spherical_triangle_area, vertex_areas
from .edges import edges
from .errors import IcosphereError, InternalError
from .grid import icosphere
from .neighbors import lattice_neighbors, neighbors, pentagon_mask
from .nesting import coarsen_index
from .rotations import RotationGroup, rotation_group, rotation_matrices

__version__ = "0.1.0"

__all__ = [
    "LATTICE_DIRECTIONS",
    "DualCells",
    "IcosphereError",
    "InternalError",
    "RotationGroup",
    "atlas_shape",
    "coarsen_index",
    "dual_cells",
    "edges",
    "icosphere",
    "lattice_neighbors",
    "n_faces",
    "n_vertices",
    "neighbors",
    "padded_index",
    "pentagon_mask",
    "pixel_to_vertex",
    "rotation_group",
    "rotation_matrices",
    "spherical_triangle_area",
    "vertex_areas",
    "vertex_to_pixel",
]
