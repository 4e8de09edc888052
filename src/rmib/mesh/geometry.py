"""Sheet mesh container and the derived connectivity arrays (bonds, CSR neighbourhoods).

Lengths in metres, areas in square metres.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from .errors import MeshError


@dataclass(frozen=True)
class MeshStats:
    """Summary of a mesh. Lengths [m], area [m^2], angle [deg]."""

    node_count: int
    bond_count: int
    triangle_count: int
    area: float
    min_angle_deg: float
    edge_length_mean: float
    edge_length_min: float
    edge_length_max: float
    edge_length_std: float
    floe_count: int = 1
    floe_diameter_mean: float = 0.0
    "Area-equivalent diameter of the mean floe area [m]."

    def as_dict(self) -> dict:
        return asdict(self)

    def format(self) -> str:
        mean = self.edge_length_mean
        spread = self.edge_length_std / mean if mean > 0 else float("nan")
        return "\n".join(
            [
                f"nodes:        {self.node_count}",
                f"bonds:        {self.bond_count} ({self.bond_count / max(self.node_count, 1):.3f} per node)",
                f"triangles:    {self.triangle_count}",
                f"area:         {self.area:.6g} m^2",
                f"min angle:    {self.min_angle_deg:.2f} deg",
                f"edge length:  mean {mean:.4g} m, min {self.edge_length_min:.4g} m, "
                f"max {self.edge_length_max:.4g} m, std {self.edge_length_std:.4g} m "
                f"(std/mean {spread:.3f})",
            ]
            + ([f"floes:        {self.floe_count} (mean area-equivalent diameter {self.floe_diameter_mean:.4g} m)"]
               if self.floe_count > 1 else [])
        )


@dataclass(frozen=True, eq=False)
class SheetMesh:
    """Triangulated floe with bonds (unique edges) and per-node neighbourhoods.

    points [m], triangles counter-clockwise, bonds (i < j) sorted lexicographically,
    bond_triangle_area = A_T1 + A_T2 of the triangles sharing the bond [m^2],
    particle_area = barycentric node area (1/3 of incident triangle areas) [m^2],
    neighbor_* = CSR over bonded neighbours, ring_* = CSR over incident triangles (LMN).
    """

    points: np.ndarray
    triangles: np.ndarray
    bonds: np.ndarray
    bond_triangle_area: np.ndarray
    bond_is_boundary: np.ndarray
    particle_area: np.ndarray
    node_is_boundary: np.ndarray
    neighbor_offsets: np.ndarray
    neighbor_index: np.ndarray
    neighbor_bond: np.ndarray
    ring_offsets: np.ndarray
    ring_triangles: np.ndarray

    @property
    def node_count(self) -> int:
        return int(self.points.shape[0])

    @property
    def bond_count(self) -> int:
        return int(self.bonds.shape[0])

    @property
    def triangle_count(self) -> int:
        return int(self.triangles.shape[0])

    @property
    def bond_length(self) -> np.ndarray:
        """(b,) bond lengths [m]."""
        d = self.points[self.bonds[:, 1]] - self.points[self.bonds[:, 0]]
        return np.hypot(d[:, 0], d[:, 1])

    def quad_diagonals(self) -> np.ndarray:
        """(q, 2) sorted pairs i < j: the other diagonal of each quad of two triangles sharing a bond (the
        apexes opposite that bond), where it is not a bond itself. A bent flat sheet flips these diagonals
        in and out of its 3D Delaunay triangulation (rmib.dynamic)."""
        tri = np.asarray(self.triangles, np.int64)
        n = np.int64(max(self.node_count, 1))
        edges = np.concatenate([tri[:, [1, 2]], tri[:, [2, 0]], tri[:, [0, 1]]])
        apex = np.concatenate([tri[:, 0], tri[:, 1], tri[:, 2]])
        key = edges.min(axis=1) * n + edges.max(axis=1)
        order = np.argsort(key, kind="stable")
        key, apex = key[order], apex[order]
        twice = np.nonzero(key[1:] == key[:-1])[0]  # an interior bond: its two triangles, next to each other
        pairs = np.sort(np.stack([apex[twice], apex[twice + 1]], axis=1), axis=1)
        bond_key = self.bonds[:, 0].astype(np.int64) * n + self.bonds[:, 1]
        pair_key = pairs[:, 0] * n + pairs[:, 1]
        pairs = pairs[~np.isin(pair_key, bond_key)]
        return np.unique(pairs, axis=0) if len(pairs) else np.zeros((0, 2), np.int64)

    @property
    def triangle_bonds(self) -> np.ndarray:
        """(t, 3) bond id of each triangle's edges: (0, 1), (1, 2), (2, 0)."""
        tri, bonds, n = self.triangles, self.bonds, self.node_count
        key_b = np.minimum(bonds[:, 0], bonds[:, 1]).astype(np.int64) * n + np.maximum(bonds[:, 0], bonds[:, 1])
        order = np.argsort(key_b)
        tb = np.empty((len(tri), 3), np.int64)
        for c, (a, b) in enumerate(((0, 1), (1, 2), (2, 0))):
            key = np.minimum(tri[:, a], tri[:, b]).astype(np.int64) * n + np.maximum(tri[:, a], tri[:, b])
            tb[:, c] = order[np.searchsorted(key_b[order], key)]
        return tb

    @property
    def contact_radius(self) -> np.ndarray:
        """(n,) sphero-disk contact radius [m]: half the mean length of the node's bonds, so a broken bond and
        a general contact start pushing at the same distance (physics.md section 5.1)."""
        n = self.node_count
        length = self.bond_length
        degree = np.maximum(np.bincount(self.bonds.ravel(), minlength=n), 1)
        total = np.bincount(self.bonds[:, 0], length, n) + np.bincount(self.bonds[:, 1], length, n)
        return 0.5 * total / degree

    def floe_labels(self) -> tuple[int, np.ndarray]:
        """(count, (n,) labels): the floes, connected components of all bonds (one for a single sheet)."""
        import scipy.sparse as sp
        from scipy.sparse.csgraph import connected_components

        n = self.node_count
        b = self.bonds
        graph = sp.coo_matrix((np.ones(len(b)), (b[:, 0], b[:, 1])), shape=(n, n))
        return connected_components(graph, directed=False)

    @property
    def triangle_area(self) -> np.ndarray:
        """(t,) triangle areas [m^2]."""
        return triangle_areas(self.points, self.triangles)

    def cell_faces(self) -> tuple[np.ndarray, np.ndarray]:
        """The vertical faces of the particles' barycentric cells, as face vectors (length x unit normal) [m].

        crack (b, 2): the face a bond's failure exposes, the chord of the cell boundary between the bond's two
        ends (edge midpoint to the centroids of its triangles), its normal pointing from bond_i to bond_j.
        outline (b, 2): half the outline edge of a boundary bond, normal pointing out of the ice (each end
        owns one half); zero for an interior bond. Every cell closes: at each particle the sum of its
        entries' crack faces (signed from the particle) and outline halves is zero."""
        pts, tri = self.points, np.asarray(self.triangles, np.int64)
        n = np.int64(max(self.node_count, 1))
        edges = np.concatenate([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [2, 0]]])
        apex = np.concatenate([tri[:, 2], tri[:, 0], tri[:, 1]])  # the vertex opposite each edge
        centroid = np.tile(pts[tri].mean(axis=1), (3, 1))
        lo, hi = edges.min(axis=1), edges.max(axis=1)
        bond_key = self.bonds[:, 0].astype(np.int64) * n + self.bonds[:, 1]
        bond = np.searchsorted(bond_key, lo * n + hi)
        along = pts[hi] - pts[lo]
        segment = centroid - 0.5 * (pts[lo] + pts[hi])  # edge midpoint -> triangle centroid
        normal = np.stack([-segment[:, 1], segment[:, 0]], axis=1)
        normal *= np.sign(np.sum(normal * along, axis=1))[:, None]  # from bond_i's cell into bond_j's
        crack = np.zeros((self.bond_count, 2))
        np.add.at(crack, bond, normal)
        outline = np.zeros((self.bond_count, 2))
        half = 0.5 * np.stack([along[:, 1], -along[:, 0]], axis=1)
        half *= -np.sign(np.sum(half * (pts[apex] - pts[lo]), axis=1))[:, None]  # away from the triangle
        boundary = self.bond_is_boundary[bond]
        outline[bond[boundary]] = half[boundary]
        return crack, outline

    def stats(self) -> MeshStats:
        length = self.bond_length
        area = float(self.triangle_area.sum())
        floes = self.floe_labels()[0]
        return MeshStats(
            node_count=self.node_count,
            bond_count=self.bond_count,
            triangle_count=self.triangle_count,
            area=area,
            min_angle_deg=float(triangle_angles(self.points, self.triangles).min()),
            edge_length_mean=float(length.mean()),
            edge_length_min=float(length.min()),
            edge_length_max=float(length.max()),
            edge_length_std=float(length.std()),
            floe_count=int(floes),
            floe_diameter_mean=float(np.sqrt(4.0 * area / floes / np.pi)),
        )


def triangle_areas(points: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """Signed triangle areas [m^2] (positive for counter-clockwise)."""
    a, b, c = (points[triangles[:, k]] for k in range(3))
    return 0.5 * ((b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0]))


def triangle_angles(points: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """(t, 3) interior angles [deg], angle k at vertex k."""
    p = points[triangles]
    u = np.roll(p, -1, axis=1) - p  # edge to next vertex
    v = np.roll(p, 1, axis=1) - p  # edge to previous vertex
    cross = np.abs(u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0])
    dot = (u * v).sum(axis=-1)
    return np.degrees(np.arctan2(cross, dot))


def _csr(keys: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Stable sort order of `keys` (node ids) and the (n+1,) CSR offsets."""
    order = np.argsort(keys, kind="stable")
    offsets = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(np.bincount(keys, minlength=n), out=offsets[1:])
    return order, offsets.astype(np.int32)


def neighbor_csr(bonds: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Bonded-neighbour CSR of n nodes: (offsets (n+1,), neighbour id, bond id), int32.

    Each bond (i, j) contributes i->j and j->i; a node's entries are ordered by neighbour id."""
    bonds = np.asarray(bonds, dtype=np.int64)
    bond_ids = np.arange(len(bonds))
    src = np.concatenate([bonds[:, 0], bonds[:, 1]])
    dst = np.concatenate([bonds[:, 1], bonds[:, 0]])
    bid = np.concatenate([bond_ids, bond_ids])
    order = np.lexsort((dst, src))
    offsets = np.zeros(n + 1, dtype=np.int32)
    np.cumsum(np.bincount(src, minlength=n), out=offsets[1:])
    return offsets, dst[order].astype(np.int32), bid[order].astype(np.int32)


def mesh_from_arrays(points, triangles) -> SheetMesh:
    """Build a SheetMesh (bonds, areas, boundary flags, CSR arrays) from a triangulation.

    points (n, 2) [m]; triangles (t, 3) node ids in any orientation (made counter-clockwise).
    Every node must belong to a triangle, triangles must be non-degenerate and every edge
    must be shared by at most two triangles.
    """
    pts = np.array(points, dtype=np.float64, copy=True)
    tri = np.array(triangles, dtype=np.int64, copy=True)
    if pts.ndim != 2 or pts.shape[1] != 2 or not np.isfinite(pts).all():
        raise MeshError(f"points must be a finite (n, 2) array, got shape {pts.shape}")
    if tri.ndim != 2 or tri.shape[1] != 3 or len(tri) == 0:
        raise MeshError(f"triangles must be a non-empty (t, 3) array, got shape {tri.shape}")
    n = len(pts)
    if tri.min() < 0 or tri.max() >= n:
        raise MeshError(f"triangle node ids must lie in [0, {n}), got [{tri.min()}, {tri.max()}]")
    used = np.bincount(tri.ravel(), minlength=n) > 0
    if not used.all():
        raise MeshError(f"node {int(np.argmin(used))} is not used by any triangle")

    area = triangle_areas(pts, tri)
    scale = float(np.ptp(pts, axis=0).max()) ** 2
    if (np.abs(area) <= 1e-14 * scale).any():
        k = int(np.argmin(np.abs(area)))
        raise MeshError(f"triangle {k} {tri[k].tolist()} is degenerate (area {area[k]:.3g} m^2)")
    flip = area < 0
    tri[flip] = tri[flip][:, ::-1]
    area = np.abs(area)

    # Unique edges: encode (min, max) as one int64 key so np.unique sorts them lexicographically.
    edges = np.stack([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [2, 0]]], axis=1).reshape(-1, 2)
    edges.sort(axis=1)
    keys, inverse, counts = np.unique(edges[:, 0] * n + edges[:, 1], return_inverse=True, return_counts=True)
    if counts.max() > 2:
        k = int(np.argmax(counts))
        raise MeshError(f"edge {[int(keys[k] // n), int(keys[k] % n)]} is shared by {counts[k]} triangles")
    bonds = np.stack([keys // n, keys % n], axis=1)
    bond_area = np.bincount(inverse.ravel(), weights=np.repeat(area, 3), minlength=len(keys))
    bond_is_boundary = counts == 1

    node_is_boundary = np.zeros(n, dtype=bool)
    node_is_boundary[bonds[bond_is_boundary].ravel()] = True
    particle_area = np.bincount(tri.ravel(), weights=np.repeat(area / 3.0, 3), minlength=n)

    neighbor_offsets, neighbor_index, neighbor_bond = neighbor_csr(bonds, n)
    ring_order, ring_offsets = _csr(tri.ravel(), n)
    ring_triangles = (ring_order // 3).astype(np.int32)

    return SheetMesh(
        points=pts,
        triangles=tri.astype(np.int32),
        bonds=bonds.astype(np.int32),
        bond_triangle_area=bond_area,
        bond_is_boundary=bond_is_boundary,
        particle_area=particle_area,
        node_is_boundary=node_is_boundary,
        neighbor_offsets=neighbor_offsets,
        neighbor_index=neighbor_index,
        neighbor_bond=neighbor_bond,
        ring_offsets=ring_offsets,
        ring_triangles=ring_triangles,
    )


def regular_triangular_lattice(width: float, height: float, spacing: float, origin=(0.0, 0.0)) -> SheetMesh:
    """Regular equilateral triangular lattice of edge `spacing` [m] clipped to a rectangle [m].

    Rows are horizontal, `spacing * sqrt(3)/2` apart, odd rows shifted by spacing/2; only whole
    triangles are kept, so the left/right edges are zig-zag and every bond has length `spacing`.
    """
    if not (spacing > 0 and width >= spacing and height >= spacing * np.sqrt(3) / 2):
        raise MeshError(f"lattice needs spacing > 0 smaller than the rectangle, got {spacing} for {width} x {height}")
    tol = 1e-9 * spacing
    dy = spacing * np.sqrt(3.0) / 2.0
    n_rows = int(np.floor(height / dy + 1e-9)) + 1
    n_cols = int(np.floor(width / spacing + 1e-9)) + 1
    r, k = np.meshgrid(np.arange(n_rows), np.arange(n_cols), indexing="ij")
    x = spacing * (k + 0.5 * (r % 2))
    exists = x <= width + tol
    index = np.full((n_rows, n_cols), -1, dtype=np.int64)
    index[exists] = np.arange(int(exists.sum()))
    pts = np.stack([x[exists] + origin[0], dy * r[exists] + origin[1]], axis=1)

    # Triangles between row r and r+1 (see the row shift): columns k of the lower row.
    rr, kk = np.meshgrid(np.arange(n_rows - 1), np.arange(n_cols - 1), indexing="ij")
    rr, kk = rr.ravel(), kk.ravel()
    even = rr % 2 == 0
    up = np.stack([index[rr, kk], index[rr, kk + 1], index[rr + 1, np.where(even, kk, kk + 1)]], axis=1)
    down = np.stack(
        [index[rr, np.where(even, kk + 1, kk)], index[rr + 1, kk + 1], index[rr + 1, kk]], axis=1
    )
    tri = np.concatenate([up, down])
    tri = tri[(tri >= 0).all(axis=1)]
    # Drop nodes left without a triangle (possible in a corner of a narrow rectangle).
    used = np.zeros(len(pts), dtype=bool)
    used[tri.ravel()] = True
    remap = np.cumsum(used) - 1
    return mesh_from_arrays(pts[used], remap[tri])
