"""Floe meshing: outlines, quality triangulation with Lloyd smoothing, bonded-lattice arrays."""

from .errors import MeshError
from .geometry import MeshStats, SheetMesh, mesh_from_arrays, regular_triangular_lattice
from .outline import Outline, rectangle_outline, segments_cross, validate_outline
from .triangulate import RefineRegion, generate_mesh

__all__ = [
    "MeshError",
    "MeshStats",
    "Outline",
    "RefineRegion",
    "SheetMesh",
    "generate_mesh",
    "mesh_from_arrays",
    "rectangle_outline",
    "regular_triangular_lattice",
    "segments_cross",
    "validate_outline",
]
