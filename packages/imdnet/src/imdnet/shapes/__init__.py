"""Procedural training shapes: CSG parts, blobs, the fandisk-like part and the demo example.

Every generator returns ``(V, F)``: float64 vertex positions scaled to bounding-box diagonal 1 and int64
counter-clockwise triangles forming a single closed, manifold, outward-oriented genus-0 surface.
Outputs are deterministic by seed.
"""

from .blobs import blob_shape
from .catalog import FANDISK_PLANES, example_part, fandisk_like
from .csg import MIN_ANGLE, VERTEX_RANGE, cad_shape
from .dataset import KINDS, ply_bytes, shape_seed, synth_dataset
from .quality import triangle_angles
from .remesh import feature_edges, isotropic_remesh

__all__ = [
    "FANDISK_PLANES",
    "KINDS",
    "MIN_ANGLE",
    "VERTEX_RANGE",
    "blob_shape",
    "cad_shape",
    "example_part",
    "fandisk_like",
    "feature_edges",
    "isotropic_remesh",
    "ply_bytes",
    "shape_seed",
    "synth_dataset",
    "triangle_angles",
]
