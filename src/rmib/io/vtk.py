"""ParaView output: one ``.vtu`` per frame plus a ``.pvd`` collection, all written atomically.

Layout for ``PvdWriter(out_dir, name="particles")``::

    out_dir/particles.pvd                      # rewritten (atomically) after every frame
    out_dir/particles/particles_00000.vtu
    out_dir/particles/particles_00001.vtu ...

Each ``.vtu`` is one UnstructuredGrid holding two cell blocks: ``vertex`` (one per particle, so
particles render without a glyph filter) followed by ``line`` (one per bond). VTK cell data is
per cell of the whole grid, so every bond array also gets a value for the vertex cells: -1
(a value no real bond state/quantity is expected to take, easy to threshold away in ParaView).

Because the ``.pvd`` is only ever replaced after its frame file is complete, killing the run at
any time leaves a ``.pvd`` that lists exactly the frames that exist on disk.
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Mapping
from xml.sax.saxutils import quoteattr

import meshio
import numpy as np

from .atomic import atomic_path, write_text_atomic

__all__ = ["PvdWriter", "write_vtu", "pvd_text"]

#: fill value for bond (line-cell) arrays on the particle (vertex) cells
CELL_FILL = -1


def _as_points(points) -> np.ndarray:
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] not in (2, 3):
        raise ValueError(f"points must have shape (n, 3) (or (n, 2)), got {p.shape}")
    if p.shape[1] == 2:
        # VTK points are always 3D; pad a 2D sheet with z = 0 rather than let meshio warn.
        p = np.column_stack([p, np.zeros(len(p))])
    return np.ascontiguousarray(p)


def _as_bonds(bonds, n: int) -> np.ndarray:
    if bonds is None:
        return np.zeros((0, 2), dtype=np.int64)
    b = np.asarray(bonds)
    if b.size == 0:
        return np.zeros((0, 2), dtype=np.int64)
    if b.ndim != 2 or b.shape[1] != 2:
        raise ValueError(f"bonds must have shape (b, 2), got {b.shape}")
    if not np.issubdtype(b.dtype, np.integer):
        raise ValueError(f"bonds must be an integer array, got dtype {b.dtype}")
    if b.min() < 0 or b.max() >= n:
        raise ValueError(f"bond indices must lie in [0, {n}), got [{b.min()}, {b.max()}]")
    return np.ascontiguousarray(b, dtype=np.int64)


def _check_len(kind: str, name: str, arr: np.ndarray, length: int, allow_vec: bool) -> np.ndarray:
    a = np.asarray(arr)
    if a.dtype == np.bool_:
        a = a.astype(np.uint8)  # VTK has no bool type
    ok = a.ndim == 1 or (allow_vec and a.ndim == 2)
    if not ok or a.shape[0] != length:
        want = f"({length},) or ({length}, k)" if allow_vec else f"({length},)"
        raise ValueError(f"{kind} {name!r} must have shape {want}, got {a.shape}")
    return np.ascontiguousarray(a)


def build_mesh(points, point_data=None, bonds=None, bond_data=None) -> meshio.Mesh:
    """The meshio Mesh for one frame (vertex block for particles, line block for bonds)."""
    p = _as_points(points)
    n = len(p)
    b = _as_bonds(bonds, n)
    nb = len(b)

    pdata = {k: _check_len("point_data", k, v, n, allow_vec=True) for k, v in (point_data or {}).items()}
    bdata = {k: _check_len("bond_data", k, v, nb, allow_vec=False) for k, v in (bond_data or {}).items()}

    cells = [("vertex", np.arange(n, dtype=np.int64).reshape(-1, 1))]
    if nb:
        # meshio/VTK cannot hold an empty cell block; with no bonds the file is particles only.
        cells.append(("line", b))
    cell_data = {}
    for k, v in bdata.items():
        # Smallest dtype holding both the bond values and -1 (int stays int, uint8 -> int16), so the
        # concatenated VTK DataArray keeps the bond array's type.
        fill = np.full(n, CELL_FILL, dtype=np.promote_types(v.dtype, np.int8))
        cell_data[k] = [fill, v.astype(fill.dtype, copy=False)] if nb else [fill]
    return meshio.Mesh(p, cells, point_data=pdata, cell_data=cell_data)


def write_vtu(path: str | os.PathLike, points, point_data=None, bonds=None, bond_data=None) -> None:
    """Write one frame to ``path`` atomically (meshio writes a temp ``.vtu``, then ``os.replace``)."""
    mesh = build_mesh(points, point_data, bonds, bond_data)
    # Raw binary (base64, uncompressed): fast to write, readable by meshio and ParaView.
    atomic_path(
        path,
        lambda tmp: meshio.write(tmp, mesh, file_format="vtu", binary=True, compression=None),
        suffix=".vtu",
    )


def pvd_text(frames) -> str:
    """The ``.pvd`` collection XML for ``frames`` = [(time, path relative to the .pvd), ...]."""
    lines = [
        '<?xml version="1.0"?>',
        '<VTKFile type="Collection" version="0.1" byte_order="LittleEndian">',
        "  <Collection>",
    ]
    for t, rel in frames:
        # repr(float) round-trips exactly; forward slashes so the file is portable across OSes.
        lines.append(
            f'    <DataSet timestep="{float(t)!r}" group="" part="0" file={quoteattr(Path(rel).as_posix())}/>'
        )
    lines += ["  </Collection>", "</VTKFile>", ""]
    return "\n".join(lines)


class PvdWriter:
    """Time series of particle/bond frames for ParaView.

    >>> w = PvdWriter("out", name="particles")
    >>> w.write_frame(0.0, x, {"v": v}, bonds, {"bond_state": state})
    >>> w.close()

    A new writer starts a fresh collection: an existing ``name.pvd`` in ``out_dir`` is replaced
    at the first frame (old ``.vtu`` files beyond the new frame count are left alone but unlisted).
    """

    def __init__(self, out_dir: str | os.PathLike, name: str = "particles"):
        if not name or Path(name).name != name:
            raise ValueError(f"name must be a plain file stem, got {name!r}")
        self.out_dir = Path(out_dir)
        self.name = name
        self.frame_dir = self.out_dir / name
        self.pvd_path = self.out_dir / f"{name}.pvd"
        self.frames: list[tuple[float, str]] = []
        self._closed = False

    def write_frame(
        self,
        time: float,
        points,
        point_data: Mapping[str, np.ndarray] | None = None,
        bonds=None,
        bond_data: Mapping[str, np.ndarray] | None = None,
    ) -> Path:
        """Write frame ``len(self.frames)``, then the updated ``.pvd``; returns the ``.vtu`` path."""
        if self._closed:
            raise RuntimeError("PvdWriter is closed")
        t = float(time)
        if not math.isfinite(t):
            raise ValueError(f"frame time must be finite, got {time!r}")
        k = len(self.frames)
        rel = f"{self.name}/{self.name}_{k:05d}.vtu"
        path = self.out_dir / rel
        self.frame_dir.mkdir(parents=True, exist_ok=True)
        # Order matters: the frame must be complete on disk before the .pvd points at it.
        write_vtu(path, points, point_data, bonds, bond_data)
        frames = self.frames + [(t, rel)]
        write_text_atomic(self.pvd_path, pvd_text(frames))
        self.frames = frames  # only after both files are in place
        return path

    def close(self) -> None:
        """Finalise. Every frame already left a valid ``.pvd``, so this only blocks further writes;
        safe to call more than once."""
        self._closed = True

    def __enter__(self) -> "PvdWriter":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
