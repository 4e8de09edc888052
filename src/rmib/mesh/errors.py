"""Exception type shared by the meshing module."""


class MeshError(ValueError):
    """Invalid mesh input (outline, spacing, refinement region or triangulation)."""
