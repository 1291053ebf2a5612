"""Procedural training shapes: CSG parts, blobs, limbed creatures, the fandisk-like part and the demo example;
the preparation of real CAD parts (`remesh_part`, `prepare_cad`, `cad_split`).

Every generator returns ``(V, F)``: float64 vertex positions scaled to bounding-box diagonal 1 and int64
counter-clockwise triangles forming a single closed, manifold, outward-oriented genus-0 surface.
Outputs are deterministic by seed.
"""

from .blobs import blob_shape
from .cadparts import CAD_N_VAL, CAD_SPLIT_SEED, CAD_VERTEX_RANGE, cad_split, prepare_cad, remesh_part
from .catalog import FANDISK_PLANES, example_part, fandisk_like
from .csg import MIN_ANGLE, N_VERTICES_RANGE, VERTEX_RANGE, cad_shape
from .dataset import DEFAULT_KINDS, KINDS, LOWPOLY_VERTEX_RANGE, ply_bytes, shape_seed, synth_dataset, vertices_range
from .isotropic import feature_edges, isotropic_remesh
from .limbed import LIMBED_VERTEX_RANGE, limbed_shape
from .quality import triangle_angles

__all__ = [
    "CAD_N_VAL",
    "CAD_SPLIT_SEED",
    "CAD_VERTEX_RANGE",
    "DEFAULT_KINDS",
    "FANDISK_PLANES",
    "KINDS",
    "LIMBED_VERTEX_RANGE",
    "LOWPOLY_VERTEX_RANGE",
    "MIN_ANGLE",
    "N_VERTICES_RANGE",
    "VERTEX_RANGE",
    "blob_shape",
    "cad_shape",
    "cad_split",
    "example_part",
    "fandisk_like",
    "feature_edges",
    "isotropic_remesh",
    "limbed_shape",
    "ply_bytes",
    "prepare_cad",
    "remesh_part",
    "shape_seed",
    "synth_dataset",
    "triangle_angles",
    "vertices_range",
]
