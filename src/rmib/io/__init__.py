"""Output: atomic file writes and ParaView (.vtu/.pvd) frames."""

from .atomic import write_bytes_atomic, write_json_atomic, write_text_atomic
from .vtk import PvdWriter

__all__ = ["PvdWriter", "write_bytes_atomic", "write_json_atomic", "write_text_atomic"]
