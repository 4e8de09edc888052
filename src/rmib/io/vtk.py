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

__all__ = ["PvdWriter", "SurfacePvdWriter", "VtkHdfSeriesWriter", "merge_surfaces", "pvd_text", "read_frame",
           "read_pvd", "read_surface", "read_vtkhdf", "run_pvd_text", "series_text", "tessellate_rectangle",
           "tessellate_sphere", "write_surface_vtu", "write_vtkhdf", "write_vtu"]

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


def _frame_arrays(points, point_data, bonds, bond_data):
    """Checked arrays of one frame: points (n, 3), bonds (b, 2), point data and bond data by name."""
    p = _as_points(points)
    n = len(p)
    b = _as_bonds(bonds, n)
    pdata = {k: _check_len("point_data", k, v, n, allow_vec=True) for k, v in (point_data or {}).items()}
    bdata = {k: _check_len("bond_data", k, v, len(b), allow_vec=False) for k, v in (bond_data or {}).items()}
    return p, b, pdata, bdata


def build_mesh(points, point_data=None, bonds=None, bond_data=None) -> meshio.Mesh:
    """The meshio Mesh for one frame (vertex block for particles, line block for bonds)."""
    p, b, pdata, bdata = _frame_arrays(points, point_data, bonds, bond_data)
    n, nb = len(p), len(b)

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


# ----------------------------------------------------------------------------------------------
# Structures' surfaces, the combined run.pvd, VTKHDF frames


def tessellate_sphere(center, radius: float, n_lat: int = 12, n_lon: int = 24) -> tuple[np.ndarray, np.ndarray]:
    """Triangulated sphere: (points (p, 3) [m], triangles (t, 3)), outward counter-clockwise faces.

    A UV sphere with a single vertex at each pole; ``n_lat`` latitude bands, ``n_lon`` meridians."""
    if not (radius > 0 and math.isfinite(radius)):
        raise ValueError(f"sphere radius must be positive, got {radius!r}")
    if n_lat < 2 or n_lon < 3:
        raise ValueError(f"need n_lat >= 2 and n_lon >= 3, got {n_lat}, {n_lon}")
    c = np.asarray(center, dtype=np.float64).reshape(3)
    theta = np.linspace(0.0, np.pi, n_lat + 1)[1:-1]  # interior latitudes
    phi = np.linspace(0.0, 2 * np.pi, n_lon, endpoint=False)
    st, ct = np.sin(theta)[:, None], np.cos(theta)[:, None]
    ring = np.stack([st * np.cos(phi), st * np.sin(phi), np.broadcast_to(ct, (len(theta), n_lon))], axis=-1)
    pts = np.concatenate([[[0.0, 0.0, 1.0]], ring.reshape(-1, 3), [[0.0, 0.0, -1.0]]]) * radius + c
    top, bottom = 0, len(pts) - 1
    idx = lambda i, j: 1 + i * n_lon + (j % n_lon)  # noqa: E731
    tris = []
    for j in range(n_lon):
        tris.append((top, idx(0, j), idx(0, j + 1)))
        tris.append((bottom, idx(n_lat - 2, j + 1), idx(n_lat - 2, j)))
    for i in range(n_lat - 2):
        for j in range(n_lon):
            a, b, c2, d = idx(i, j), idx(i, j + 1), idx(i + 1, j), idx(i + 1, j + 1)
            tris += [(a, c2, d), (a, d, b)]
    return pts, np.asarray(tris, dtype=np.int64)


def tessellate_frustum(axis_point, bottom_radius: float, top_radius: float, z_bottom: float, z_top: float,
                       n_around: int = 48) -> tuple[np.ndarray, np.ndarray]:
    """Triangulated closed frustum of a vertical cone, or a cylinder when the radii are equal: (points
    (2 n + 2, 3) [m], triangles (4 n, 3)), outward faces.

    The wall from radius ``bottom_radius`` at ``z_bottom`` to ``top_radius`` at ``z_top`` around the vertical
    axis through ``axis_point`` (its x, y), and a fan on each end."""
    for name, r in (("bottom_radius", bottom_radius), ("top_radius", top_radius)):
        if not (r > 0 and math.isfinite(r)):
            raise ValueError(f"frustum {name} must be positive, got {r!r}")
    if not z_top > z_bottom:
        raise ValueError(f"frustum top {z_top!r} must be above its bottom {z_bottom!r}")
    if n_around < 3:
        raise ValueError(f"need n_around >= 3, got {n_around}")
    c = np.asarray(axis_point, dtype=np.float64).reshape(3)
    phi = np.linspace(0.0, 2 * np.pi, n_around, endpoint=False)
    ring = np.stack([np.cos(phi), np.sin(phi)], axis=1)
    pts = np.concatenate([np.column_stack([c[:2] + bottom_radius * ring, np.full(n_around, z_bottom)]),
                          np.column_stack([c[:2] + top_radius * ring, np.full(n_around, z_top)]),
                          [[c[0], c[1], z_bottom], [c[0], c[1], z_top]]])
    bottom, top = 2 * n_around, 2 * n_around + 1
    tris = []
    for j in range(n_around):
        k = (j + 1) % n_around
        tris += [(j, k, n_around + k), (j, n_around + k, n_around + j), (bottom, k, j), (top, n_around + j, n_around + k)]
    return pts, np.asarray(tris, dtype=np.int64)


def tessellate_rectangle(center, axis_u, axis_v, extent_u: float, extent_v: float,
                         n_u: int = 1, n_v: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """Triangulated finite plane: the rectangle center + s u + t v, |s| <= extent_u/2, |t| <= extent_v/2
    (``axis_u``, ``axis_v`` in-plane directions, normalised here; extents are full side lengths [m]).
    Faces are counter-clockwise about u x v. Returns (points ((n_u+1)(n_v+1), 3), triangles (2 n_u n_v, 3))."""
    u = np.asarray(axis_u, dtype=np.float64).reshape(3)
    v = np.asarray(axis_v, dtype=np.float64).reshape(3)
    if np.linalg.norm(u) == 0 or np.linalg.norm(v) == 0 or np.linalg.norm(np.cross(u, v)) < 1e-12 * np.linalg.norm(u) * np.linalg.norm(v):
        raise ValueError("rectangle axes must be non-zero and not parallel")
    if not (extent_u > 0 and extent_v > 0):
        raise ValueError(f"rectangle extents must be positive, got {extent_u!r}, {extent_v!r}")
    u, v = u / np.linalg.norm(u), v / np.linalg.norm(v)
    s = np.linspace(-0.5, 0.5, n_u + 1) * extent_u
    t = np.linspace(-0.5, 0.5, n_v + 1) * extent_v
    S, T = np.meshgrid(s, t, indexing="ij")
    pts = np.asarray(center, dtype=np.float64).reshape(3) + S.reshape(-1, 1) * u + T.reshape(-1, 1) * v
    k = lambda i, j: i * (n_v + 1) + j  # noqa: E731
    tris = []
    for i in range(n_u):
        for j in range(n_v):
            tris += [(k(i, j), k(i + 1, j), k(i + 1, j + 1)), (k(i, j), k(i + 1, j + 1), k(i, j + 1))]
    return pts, np.asarray(tris, dtype=np.int64)


def merge_surfaces(surfaces) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """[(name, points, triangles), ...] -> (points, triangles, structure id per triangle)."""
    pts, tris, ids, base = [], [], [], 0
    for k, (_, p, t) in enumerate(surfaces):
        p = _as_points(p)
        t = np.asarray(t, dtype=np.int64).reshape(-1, 3)
        pts.append(p)
        tris.append(t + base)
        ids.append(np.full(len(t), k, dtype=np.int32))
        base += len(p)
    if not pts:
        return np.zeros((0, 3)), np.zeros((0, 3), np.int64), np.zeros(0, np.int32)
    return np.concatenate(pts), np.concatenate(tris), np.concatenate(ids)


def write_surface_vtu(path, points, triangles, cell_data: Mapping[str, np.ndarray] | None = None,
                      point_data: Mapping[str, np.ndarray] | None = None) -> None:
    """One triangulated surface (several structures merged) as a ``.vtu``, atomically."""
    p = _as_points(points)
    t = np.asarray(triangles, dtype=np.int64).reshape(-1, 3)
    if len(t) and (t.min() < 0 or t.max() >= len(p)):
        raise ValueError(f"triangle indices must lie in [0, {len(p)})")
    cdata = {k: [_check_len("cell_data", k, v, len(t), allow_vec=True)] for k, v in (cell_data or {}).items()}
    pdata = {k: _check_len("point_data", k, v, len(p), allow_vec=True) for k, v in (point_data or {}).items()}
    mesh = meshio.Mesh(p, [("triangle", t)], point_data=pdata, cell_data=cdata)
    atomic_path(path, lambda tmp: meshio.write(tmp, mesh, file_format="vtu", binary=True, compression=None),
                suffix=".vtu")


class SurfacePvdWriter:
    """Time series of structure surfaces (``structures.pvd`` + ``structures/structures_<k>.vtu``).

    Each frame merges all structures into one triangle grid with cell data ``structure`` (index
    into ``names``, which is written as the field ``structure_names`` of the collection's first frame)."""

    def __init__(self, out_dir, name: str = "structures"):
        self.out_dir = Path(out_dir)
        self.name = name
        self.pvd_path = self.out_dir / f"{name}.pvd"
        self.frames: list[tuple[float, str]] = []

    def write_frame(self, time: float, surfaces) -> Path | None:
        """``surfaces`` = [(name, points, triangles), ...]; nothing is written when it is empty."""
        if not surfaces:
            return None
        pts, tris, ids = merge_surfaces(surfaces)
        rel = f"{self.name}/{self.name}_{len(self.frames):05d}.vtu"
        write_surface_vtu(self.out_dir / rel, pts, tris, cell_data={"structure": ids})
        frames = self.frames + [(float(time), rel)]
        write_text_atomic(self.pvd_path, pvd_text(frames))
        self.frames = frames
        return self.out_dir / rel


def run_pvd_text(parts: Mapping[str, list[tuple[float, str]]]) -> str:
    """One collection listing several datasets per timestep (``part=0`` particles, ``part=1``
    structures, ...), so ParaView opens the whole run from one file. ``parts`` keeps its order."""
    lines = ['<?xml version="1.0"?>', '<VTKFile type="Collection" version="0.1" byte_order="LittleEndian">',
             "  <Collection>"]
    for k, (name, frames) in enumerate(parts.items()):
        for t, rel in frames:
            lines.append(f'    <DataSet timestep="{float(t)!r}" group={quoteattr(name)} part="{k}" '
                         f'file={quoteattr(Path(rel).as_posix())}/>')
    lines += ["  </Collection>", "</VTKFile>", ""]
    return "\n".join(lines)


def read_pvd(path) -> list[tuple[float, str, int]]:
    """[(time, file relative to the .pvd, part), ...] of a ``.pvd`` collection."""
    import xml.etree.ElementTree as ET

    root = ET.parse(path).getroot()
    return [(float(d.get("timestep", 0.0)), d.get("file"), int(d.get("part", 0) or 0))
            for d in root.iter("DataSet")]


# VTKHDF (https://docs.vtk.org/en/latest/design_documents/VTKFileFormats.html#vtkhdf-file-format):
# one UnstructuredGrid per frame file; ParaView (>= 5.11) opens the time series through a
# ``.vtkhdf.series`` JSON file. Cell types: VTK_VERTEX = 1, VTK_LINE = 3.

VTK_VERTEX, VTK_LINE = 1, 3


def write_vtkhdf(path, points, point_data=None, bonds=None, bond_data=None) -> None:
    """The same frame as `write_vtu` (vertex cells then line cells) in the VTKHDF UnstructuredGrid
    layout, atomically."""
    import h5py

    p, b, pdata, bdata = _frame_arrays(points, point_data, bonds, bond_data)
    n, nb = len(p), len(b)
    conn = np.concatenate([np.arange(n, dtype=np.int64), b.reshape(-1)])
    offsets = np.concatenate([np.arange(n + 1, dtype=np.int64), n + 2 * np.arange(1, nb + 1, dtype=np.int64)])
    types = np.concatenate([np.full(n, VTK_VERTEX, np.uint8), np.full(nb, VTK_LINE, np.uint8)])

    def _write(tmp):
        with h5py.File(tmp, "w") as h:
            g = h.create_group("VTKHDF")
            g.attrs["Version"] = np.array([2, 1], dtype=np.int64)
            t = "UnstructuredGrid".encode("ascii")
            g.attrs.create("Type", t, dtype=h5py.string_dtype("ascii", len(t)))
            g["NumberOfPoints"] = np.array([n], np.int64)
            g["NumberOfCells"] = np.array([n + nb], np.int64)
            g["NumberOfConnectivityIds"] = np.array([len(conn)], np.int64)
            g["Points"] = p
            g["Connectivity"], g["Offsets"], g["Types"] = conn, offsets, types
            pd = g.create_group("PointData")
            for k, v in pdata.items():
                pd[k] = v
            cd = g.create_group("CellData")
            for k, v in bdata.items():
                fill = np.full(n, CELL_FILL, dtype=np.promote_types(v.dtype, np.int8))
                cd[k] = np.concatenate([fill, v.astype(fill.dtype, copy=False)])

    atomic_path(path, _write, suffix=".vtkhdf")


def read_vtkhdf(path) -> dict:
    """{'points', 'point_data': {...}, 'bonds', 'bond_data': {...}} of a file written by `write_vtkhdf`."""
    import h5py

    with h5py.File(path, "r") as h:
        g = h["VTKHDF"]
        pts = g["Points"][()]
        types = g["Types"][()]
        conn, off = g["Connectivity"][()], g["Offsets"][()]
        lines = np.nonzero(types == VTK_LINE)[0]
        bonds = np.stack([conn[off[lines]], conn[off[lines] + 1]], axis=1) if len(lines) else np.zeros((0, 2), np.int64)
        pdata = {k: d[()] for k, d in g["PointData"].items()}
        bdata = {k: d[()][lines] for k, d in g["CellData"].items()}
    return {"points": pts, "point_data": pdata, "bonds": bonds, "bond_data": bdata}


def series_text(frames) -> str:
    """ParaView file-series JSON for [(time, relative path), ...]."""
    import json

    return json.dumps({"file-series-version": "1.0",
                       "files": [{"name": Path(rel).as_posix(), "time": float(t)} for t, rel in frames]}, indent=1)


class VtkHdfSeriesWriter(PvdWriter):
    """Like `PvdWriter` but each frame is a ``.vtkhdf`` file, listed in ``<name>.vtkhdf.series``."""

    def __init__(self, out_dir, name: str = "particles"):
        super().__init__(out_dir, name)
        self.pvd_path = self.out_dir / f"{name}.vtkhdf.series"

    def write_frame(self, time, points, point_data=None, bonds=None, bond_data=None) -> Path:
        if self._closed:
            raise RuntimeError("writer is closed")
        t = float(time)
        if not math.isfinite(t):
            raise ValueError(f"frame time must be finite, got {time!r}")
        rel = f"{self.name}/{self.name}_{len(self.frames):05d}.vtkhdf"
        self.frame_dir.mkdir(parents=True, exist_ok=True)
        write_vtkhdf(self.out_dir / rel, points, point_data, bonds, bond_data)
        frames = self.frames + [(t, rel)]
        write_text_atomic(self.pvd_path, series_text(frames))
        self.frames = frames
        return self.out_dir / rel


def read_frame(path) -> dict:
    """A particle frame (``.vtu`` or ``.vtkhdf``) as {'points', 'point_data', 'bonds', 'bond_data'}."""
    path = Path(path)
    if path.suffix == ".vtkhdf":
        return read_vtkhdf(path)
    m = meshio.read(path)
    blocks = [c.type for c in m.cells]
    pdata = dict(m.point_data)
    if "line" not in blocks:
        return {"points": m.points, "point_data": pdata, "bonds": np.zeros((0, 2), np.int64), "bond_data": {}}
    k = blocks.index("line")
    bdata = {name: arrs[k] for name, arrs in m.cell_data.items()}
    return {"points": m.points, "point_data": pdata, "bonds": m.cells[k].data, "bond_data": bdata}


def read_surface(path) -> dict:
    """A structures frame as {'points', 'triangles', 'structure'}."""
    m = meshio.read(path)
    tri = [c for c in m.cells if c.type == "triangle"]
    t = tri[0].data if tri else np.zeros((0, 3), np.int64)
    ids = m.cell_data.get("structure", [np.zeros(len(t), np.int32)])[0]
    return {"points": m.points, "triangles": t, "structure": ids}
