"""The thesis' dynamic bonds (§2): 3D Delaunay triangulation of the extended complex, on the host.

Extended complex = the current particle positions plus two far points, one above and one below the ice
(plus, for the flip repair, a ring of far points around the sheet that makes them the whole hull).
Its 3D Delaunay triangulation (DT), minus the static (initial mesh) edges, minus every edge touching a far
point, is the dynamic bond set. Each rebuild:

1. `extended_complex(x)` triangulates (backend: TetGen, scipy/Qhull or CGAL) and finds face neighbours;
2. `dynamic_bonds` takes the residual edges; the finder keeps those within contact range
   |x_j - x_i| < r_i + r_j + skin (the rule of every finder) plus the static edges whose bond is no
   longer intact, and uploads them with `store_pairs` (tangential springs of persisting pairs survive);
3. the facets that could matter before the next rebuild go to the device, where `check.py` tests the
   local Delaunay property every check and raises the one stale flag the run loop reads;
4. on that flag `DelaunayFinder.update` repairs the complex by flips (flips.py) and selects again; a full
   rebuild only when the repair fails.

Far points: directly above/below the centre of the sheet's bounding box at a height equal to the box's
horizontal half-diagonal (see `far_points`). Farther is worse, not safer: 10x higher, only 81 % of a
rough sheet's particles connect to the top point and the interior fills with thin sheet-only
tetrahedra; 1000x higher, Qhull needs 4x longer and TetGen refuses the input as coplanar.

Degeneracy: a flat sheet at rest is exactly coplanar, its boundary rows are collinear, and a lattice-like
mesh has many co-circular quads (5 co-spherical points with a far point). TetGen and CGAL decide these
with exact predicates and symbolic perturbation; Qhull ('Qbb Qc Qz Q12') also returned no flat
tetrahedron on the exact lattice (tests/test_dynamic.py). So the input goes in unchanged by default.
`jitter` (x mean bond length) adds a deterministic vertical offset to the *triangulation input only*,
for a backend that needs it; it is off because it turns collinear boundary triples into tetrahedra
that are flat at the real positions (308 on a 3.5k-point lattice at 1e-6). Whatever the input, the
device check evaluates the real positions and treats a facet between two near-flat tetrahedra as a tie
(not violated; see check.py), so no zero-volume tetrahedron can raise or hide the flag by round-off.
"""

from __future__ import annotations

import functools
import time
from dataclasses import dataclass, field

import numpy as np
import warp as wp

from ..mesh.geometry import neighbor_csr
from ..sim.model import BOND_INTACT, Model, State
from .candidates import ContactCandidates, SkinFinder, host_positions, pair_bond_ids, store_pairs

MIN_PARTICLES = 8
"Below this many particles the finder takes all pairs (a 3D triangulation of so few may be degenerate)."

MIN_FACET_CAPACITY = 256
"Rows of the checked-facet buffer at least (DelaunayFinder._store_facets); a repair seldom needs more."

RING_POINTS = 8
"Far points on a ring around the sheet when the finder repairs by flips (see far_points)."

BACKENDS = ("tetgen", "scipy", "cgal")
"Triangulation backends, in the order 'auto' tries them (fastest measured first, see docs/dynamic-bonds.md)."


def available_backends() -> list[str]:
    """Backends importable here."""
    out = []
    for name, module in (("tetgen", "tetgen"), ("scipy", "scipy.spatial"), ("cgal", "CGAL.CGAL_Triangulation_3")):
        try:
            __import__(module)
            out.append(name)
        except ImportError:
            pass
    return out


def choose_backend(name: str = "auto") -> str:
    """'auto' -> the first available of BACKENDS (scipy is a core dependency, so always there)."""
    have = available_backends()
    if name == "auto":
        return have[0]
    if name not in BACKENDS:
        raise ValueError(f"Delaunay backend '{name}': allowed 'auto', {', '.join(map(repr, BACKENDS))}")
    if name not in have:
        raise ValueError(f"Delaunay backend '{name}' is not installed here (pip install rmib[delaunay] for "
                         f"TetGen, pip install cgal for CGAL); available: {', '.join(have)}")
    return name


SCIPY_WARN_PARTICLES = 100_000
_warned = []


def _warn_scipy_once(n: int) -> None:
    if not _warned:
        import warnings

        warnings.warn(f"dynamic bonds: triangulating {n} particles with scipy/Qhull, which is slow on a rough "
                      f"sheet at this size (minutes at 1M); pip install 'rmib[delaunay]' for TetGen", stacklevel=3)
        _warned.append(n)


def far_points(x: np.ndarray, ring: int = 0) -> np.ndarray:
    """The far points (2 + ring, 3) [m]: above and below the bounding-box centre, at a height equal to the
    half-diagonal rho of the box (its corners' horizontal distance), then `ring` points on a horizontal
    circle of radius 2 rho around the centre at mid height. The flattest sphere through a far point and a
    particle at horizontal distance rho departs from the particle's tangent plane by L^2 H / (rho^2 + H^2)
    over a bond length L, largest for H = rho: a particle hidden from the far point by vertical noise
    larger than that forms thin sheet-only tetrahedra instead.

    The ring makes the far points the whole convex hull: the ice edge is then inside the complex, so a
    moving, bending edge never changes the hull, and the flip repair (flips.py) needs no hull flips,
    which are not local (a flat hull face, e.g. a held edge, can fold over itself unseen)."""
    lo, hi = x.min(axis=0), x.max(axis=0)
    centre = 0.5 * (lo + hi)
    rho = max(0.5 * float(np.hypot(*(hi[:2] - lo[:2]))), 1.0)
    height = max(rho, float(hi[2] - lo[2]))
    pts = [[centre[0], centre[1], hi[2] + height], [centre[0], centre[1], lo[2] - height]]
    for k in range(ring):
        phi = 2.0 * np.pi * (k + 0.5) / ring
        pts.append([centre[0] + 2.0 * rho * np.cos(phi), centre[1] + 2.0 * rho * np.sin(phi), centre[2]])
    return np.array(pts)


def jitter_offsets(n: int) -> np.ndarray:
    """Deterministic vertical offsets in [-1, 1], shape (n,): the same for every rebuild and platform."""
    i = np.arange(n, dtype=np.uint64)
    h = (i + np.uint64(0x9E3779B97F4A7C15)) * np.uint64(0xBF58476D1CE4E5B9)  # splitmix64 finaliser
    h ^= h >> np.uint64(31)
    h *= np.uint64(0x94D049BB133111EB)
    h ^= h >> np.uint64(29)
    return (h >> np.uint64(11)).astype(np.float64) / float(1 << 52) - 1.0


@dataclass
class ExtendedComplex:
    """3D Delaunay triangulation of the particles plus two far points (host, float64)."""

    points: np.ndarray
    "Triangulation input [m], shape (n+2+ring, 3): jittered particle positions, then the far points (top, bottom, ring)."
    tets: np.ndarray
    "Tetrahedra, shape (t, 4) int32 (ids >= n are the far points)."
    neighbors: np.ndarray
    "neighbors[t, k]: tetrahedron across the face opposite tets[t, k], or -1 on the hull; shape (t, 4) int32."
    particle_count: int
    backend: str
    wall_s: dict = field(default_factory=dict)
    "Seconds spent: 'triangulate', 'neighbors'."
    face_pairs: tuple | None = None
    "The two sides (flat 4 t + k) of each interior face, as found for `neighbors` (reused by interior_facets)."

    @property
    def tet_count(self) -> int:
        return len(self.tets)

    def edges(self) -> np.ndarray:
        """Unique edges between particles (no far point), sorted (e, 2) int64 with i < j."""
        return unique_edges(self.tets, self.particle_count)

    def volumes(self) -> np.ndarray:
        """Signed volume of each tetrahedron of the triangulation input [m^3], shape (t,)."""
        p = self.points[self.tets]
        return np.einsum("ij,ij->i", np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), p[:, 3] - p[:, 0]) / 6.0

    def flat_count(self, rel: float = 1e-12) -> int:
        """Tetrahedra of (near) zero volume: |6V| < rel * (longest edge)^3."""
        p = self.points[self.tets]
        e = np.stack([p[:, a] - p[:, b] for a, b in ((0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3))], axis=1)
        lmax = np.sqrt((e**2).sum(axis=2).max(axis=1))
        return int((np.abs(6.0 * self.volumes()) < rel * lmax**3).sum())

    def far_connected_fraction(self) -> float:
        """Share of the particles that are a vertex of a tetrahedron with a far point."""
        n = self.particle_count
        hit = np.zeros(len(self.points), bool)
        hit[self.tets[(self.tets >= n).any(axis=1)].ravel()] = True
        return float(hit[:n].mean()) if n else 1.0


def triangulate_points(q: np.ndarray, backend: str, faces_out: list | None = None) -> np.ndarray:
    """3D Delaunay tetrahedra (t, 4) of the points q (m, 3) with the given backend (no option guessing).

    faces_out: a list that receives the backend's face adjacency (`face_pairs` form) when it has one."""
    if backend == "tetgen":
        import tetgen

        # TetGen needs a face list; one dummy face of input points is enough ('Q' quiet, 'z' zero-based;
        # 'Qz' alone crashes in tetgen 0.8.4). 'f' + 'nn': every face with its two tetrahedra, which
        # saves the face sort. The wrapper prints to C stdout: muted.
        with _quiet_stdout():
            tg = tetgen.TetGen(np.ascontiguousarray(q, np.float64), np.array([[0, 1, 2]], np.int32))
            nodes, elem, *_ = tg.tetrahedralize(switches="Qzfnn")
        if len(nodes) != len(q):
            raise RuntimeError(f"TetGen added or merged points ({len(q)} in, {len(nodes)} out)")
        tets = np.asarray(elem, np.int32)
        if faces_out is not None:
            tri = np.asarray(tg._tetgen.return_trifaces(), np.int64)
            f2t = np.asarray(tg._tetgen.return_face2tet(), np.int64)
            if len(f2t) == len(tri) and len(tri):
                faces_out.append(_pairs_from_face2tet(tets, tri, f2t))
        return tets
    if backend == "scipy":
        from scipy.spatial import Delaunay, QhullError

        # Qhull's merging of nearly coplanar facets is what makes it slow on a sheet (6 s at 19k points
        # against 0.3 s without, Q0). Without merging, float rounding can leave a few facets not locally
        # Delaunay: exact flips (flips.py) fix those and check the result; only if that fails, merge.
        try:
            tets = _exact_by_flips(q, Delaunay(q, qhull_options="Qbb Qc Qz Q12 Q0").simplices, faces_out)
        except QhullError:
            tets = None
        if tets is None:
            tets = Delaunay(q, qhull_options="Qbb Qc Qz Q12").simplices
        return np.asarray(tets, np.int32)
    if backend == "cgal":
        return _cgal_tets(q)
    raise ValueError(f"unknown Delaunay backend '{backend}'")


def _exact_by_flips(q: np.ndarray, tets: np.ndarray, faces_out: list | None) -> np.ndarray | None:
    """The Delaunay tetrahedra of q by exact predicates, from a triangulation that is nearly Delaunay (flip
    repair in place, then `validate`: positive tetrahedra, locally Delaunay, volume of the convex hull);
    None when that fails."""
    from .flips import FlipTriangulation

    try:
        ft = FlipTriangulation(q, tets, len(q))
    except ValueError:  # not a closed complex
        return None
    if not ft.repair(q, verify=True).ok:
        return None
    out, _, pairs = ft.finite()
    if faces_out is not None:
        faces_out.append(pairs)
    return out


def _pairs_from_face2tet(tets: np.ndarray, tri: np.ndarray, f2t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """`face_pairs` from a face list and its two tetrahedra per face (-1 or out of range on the hull)."""
    t = len(tets)
    inner = (f2t >= 0).all(axis=1) & (f2t < t).all(axis=1)
    tri, f2t = tri[inner], f2t[inner]
    fs = tri.sum(axis=1)
    out = []
    for side in (0, 1):
        tt = f2t[:, side]
        opp = tets[tt].astype(np.int64).sum(axis=1) - fs
        k = np.argmax(tets[tt] == opp[:, None], axis=1)
        out.append(4 * tt + k)
    return out[0], out[1]


class _quiet_stdout:
    """Silence file descriptor 1 (C-level prints of a backend) for the duration of a block."""

    def __enter__(self):
        import os
        import sys

        sys.stdout.flush()
        self.saved, self.null = os.dup(1), os.open(os.devnull, os.O_WRONLY)
        os.dup2(self.null, 1)
        return self

    def __exit__(self, *exc):
        import os

        os.dup2(self.saved, 1)
        os.close(self.saved)
        os.close(self.null)
        return False


def _cgal_tets(q: np.ndarray) -> np.ndarray:
    """CGAL (exact predicates) through its SWIG binding; cells come out through its file format, vertex
    ids are matched back by exact coordinates (the points are unique)."""
    import os
    import tempfile

    from CGAL.CGAL_Kernel import Point_3
    from CGAL.CGAL_Triangulation_3 import Delaunay_triangulation_3

    dt = Delaunay_triangulation_3()
    dt.insert([Point_3(*p) for p in q.tolist()])
    vx = np.array([[v.point().x(), v.point().y(), v.point().z()] for v in dt.finite_vertices()])
    fd, path = tempfile.mkstemp(suffix=".cgal", dir="/dev/shm" if os.path.isdir("/dev/shm") else None)
    os.close(fd)
    try:
        dt.write_to_file(path)
        with open(path) as f:
            f.readline()
            nv = int(f.readline())
            for _ in range(nv):
                f.readline()
            nc = int(f.readline())
            cells = np.loadtxt(f, dtype=np.int64, max_rows=nc, ndmin=2) if nc else np.zeros((0, 4), np.int64)
    finally:
        os.remove(path)
    if nv != len(q):
        raise RuntimeError(f"CGAL merged duplicate points ({len(q)} in, {nv} vertices)")
    file_order, input_order = np.lexsort(vx.T[::-1]), np.lexsort(q.T[::-1])
    to_input = np.empty(nv, np.int64)
    to_input[file_order] = input_order
    finite = (cells > 0).all(axis=1)  # vertex 0 of the file is CGAL's infinite vertex
    return to_input[cells[finite] - 1].astype(np.int32)


FACE_VERTS = np.array([[1, 2, 3], [0, 2, 3], [0, 1, 3], [0, 1, 2]])
"Vertices (positions in a tetrahedron) of the face opposite vertex k."


def face_pairs(tets: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Matched faces: flat indices (4 t + k) of the two sides of every interior face, (f,) each."""
    if len(tets) == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    f = tets[:, FACE_VERTS].astype(np.int64).reshape(-1, 3)
    lo, hi = f.min(axis=1), f.max(axis=1)
    mid = f.sum(axis=1) - lo - hi
    m = np.int64(int(tets.max()) + 1)
    if m < 2**21:
        key = (lo * m + mid) * m + hi
    else:
        _, key = np.unique(np.stack([lo, mid, hi], axis=1), axis=0, return_inverse=True)
    order = np.argsort(key)
    ks = key[order]
    same = np.nonzero(ks[1:] == ks[:-1])[0]
    return order[same], order[same + 1]


def face_neighbors(tets: np.ndarray, pairs: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
    """neighbors[t, k] = tetrahedron sharing the face opposite vertex k of t, or -1; shape (t, 4) int32."""
    out = np.full((len(tets), 4), -1, np.int32)
    a, b = face_pairs(tets) if pairs is None else pairs
    flat = out.reshape(-1)
    flat[a] = b // 4
    flat[b] = a // 4
    return out


def unique_edges(tets: np.ndarray, particle_count: int) -> np.ndarray:
    """Edges of the tetrahedra between particles (ids < particle_count), unique, sorted, i < j."""
    if len(tets) == 0:
        return np.zeros((0, 2), np.int64)
    e = np.concatenate([tets[:, [a, b]] for a, b in ((0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3))]).astype(np.int64)
    e.sort(axis=1)
    e = e[e[:, 1] < particle_count]
    n = np.int64(particle_count)
    key = unique_int(e[:, 0] * n + e[:, 1])
    return np.stack([key // n, key % n], axis=1)


def extended_complex(x: np.ndarray, backend: str = "auto", jitter: float = 0.0, spacing: float | None = None,
                     ring: int = 0, far: np.ndarray | None = None) -> ExtendedComplex:
    """Triangulate the particles x (n, 3) [m] plus the far points (two, plus `ring` around the sheet;
    `far` gives them instead, e.g. those of an earlier build).

    jitter: vertical offset amplitude of the triangulation input, in units of `spacing` (default: the
    mean nearest-pair distance estimated from the bounding box); 0 (default) leaves the input as is."""
    backend = choose_backend(backend)
    n = len(x)
    if backend == "scipy" and n > SCIPY_WARN_PARTICLES:
        _warn_scipy_once(n)
    q = np.empty((n + (2 + ring if far is None else len(far)), 3))
    q[:n] = x
    if jitter > 0 and n:
        if spacing is None:
            span = np.ptp(x[:, :2], axis=0)
            spacing = float(np.sqrt(max(span[0] * span[1], span.max() ** 2 / max(n, 1)) / max(n, 1)))
        q[:n, 2] += jitter * spacing * jitter_offsets(n)
    q[n:] = far_points(q[:n] if n else np.zeros((1, 3)), ring) if far is None else far
    t0 = time.perf_counter()
    faces: list = []
    tets = triangulate_points(q, backend, faces)
    t1 = time.perf_counter()
    pairs = faces[0] if faces else face_pairs(tets)
    nb = face_neighbors(tets, pairs)
    t2 = time.perf_counter()
    return ExtendedComplex(points=q, tets=tets, neighbors=nb, particle_count=n, backend=backend,
                           wall_s={"triangulate": t1 - t0, "neighbors": t2 - t1}, face_pairs=pairs)


def unique_int(a: np.ndarray) -> np.ndarray:
    """Sorted unique values of an integer array (sort-based: faster than np.unique's hash for int64 keys)."""
    a = np.sort(a)
    if len(a) < 2:
        return a
    keep = np.empty(len(a), bool)
    keep[0] = True
    np.not_equal(a[1:], a[:-1], out=keep[1:])
    return a[keep]


def in_sorted(keys: np.ndarray, sorted_ref: np.ndarray) -> np.ndarray:
    """Mask of keys present in the sorted array sorted_ref."""
    if len(sorted_ref) == 0 or len(keys) == 0:
        return np.zeros(len(keys), bool)
    pos = np.clip(np.searchsorted(sorted_ref, keys), 0, len(sorted_ref) - 1)
    return sorted_ref[pos] == keys


def edge_keys(pairs: np.ndarray, n: int) -> np.ndarray:
    lo = np.minimum(pairs[:, 0], pairs[:, 1]).astype(np.int64)
    return lo * np.int64(n) + np.maximum(pairs[:, 0], pairs[:, 1])


def dynamic_bonds(cx: ExtendedComplex, static_bonds: np.ndarray) -> np.ndarray:
    """The thesis' dynamic bond set: DT edges minus static edges minus edges to the far points, (e, 2) i < j."""
    n = cx.particle_count
    edges = cx.edges()
    if len(static_bonds) == 0:
        return edges
    keep = ~in_sorted(edge_keys(edges, n), unique_int(edge_keys(static_bonds, n)))
    return edges[keep]


def within_reach(pairs: np.ndarray, x: np.ndarray, r: np.ndarray, skin: float) -> np.ndarray:
    """Mask of the pairs with |x_j - x_i| < r_i + r_j + skin (the candidate rule)."""
    if len(pairs) == 0:
        return np.zeros(0, bool)
    d2 = ((x[pairs[:, 1]] - x[pairs[:, 0]]) ** 2).sum(axis=1)
    return d2 < (r[pairs[:, 0]] + r[pairs[:, 1]] + skin) ** 2


def in_contact(pairs: np.ndarray, x: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Mask of the pairs that overlap: |x_j - x_i| < r_i + r_j (gap < 0)."""
    return within_reach(pairs, x, r, 0.0)


def interior_facets(cx: ExtendedComplex, keep=None) -> np.ndarray:
    """Each interior facet once, as (f, 5) int32 rows (a, b, c, d, e): facet abc, d and e the opposite
    vertices of its two tetrahedra. keep(d, e) -> bool mask selects facets before they are assembled."""
    a, b = cx.face_pairs if cx.face_pairs is not None else face_pairs(cx.tets)
    flat = cx.tets.reshape(-1)
    if keep is not None:
        sel = keep(flat[a].astype(np.int64), flat[b].astype(np.int64))
        a, b = a[sel], b[sel]
    t1, k1 = a // 4, a % 4
    abc = cx.tets[t1[:, None], FACE_VERTS[k1]]
    return np.concatenate([abc, flat[a][:, None], flat[b][:, None]], axis=1).astype(np.int32)


@functools.lru_cache(maxsize=256)
def _triu(d: int) -> tuple[np.ndarray, np.ndarray]:
    return np.triu_indices(d, 1)


def two_hop_pairs(graph: np.ndarray, seeds: np.ndarray, x: np.ndarray, r: np.ndarray, skin: float, n: int
                  ) -> np.ndarray:
    """Pairs (i, k) within reach joined through a common neighbour j in `graph` ((e, 2) edges), with j a
    seed (bool (n,)): the contacts a Delaunay graph can miss (an overlapping particle in between).

    A particle j inside the pair's diametral sphere is closer to both than they are to each other, so
    an edge longer than max(r_i, r_j) + max r + skin cannot be one of its two hops and is left out: the
    long chords across a bent sheet or under rubble (docs/dynamic-bonds.md) would otherwise make hubs
    of high degree d and d^2 pairs to test (200 ms a repair on the inclined_plane preset)."""
    if len(graph) == 0 or not seeds.any():
        return np.zeros((0, 2), np.int64)
    graph = graph[seeds[graph[:, 0]] | seeds[graph[:, 1]]]
    i, k = graph[:, 0], graph[:, 1]
    hop = np.einsum("ij,ij->i", x[k] - x[i], x[k] - x[i]) < (np.maximum(r[i], r[k]) + float(r.max()) + skin) ** 2
    graph = graph[hop]
    key = unique_int(edge_keys(graph, n))
    graph = np.stack([key // n, key % n], axis=1)
    both = np.concatenate([graph, graph[:, ::-1]])
    both = both[seeds[both[:, 0]]]
    order = np.argsort(both[:, 0], kind="stable")
    both = both[order]
    starts = np.searchsorted(both[:, 0], np.arange(n + 1))
    out = []
    deg = np.diff(starts)
    for d in np.unique(deg[deg > 1]):
        hubs = np.nonzero(deg == d)[0]
        nbrs = both[starts[hubs][:, None] + np.arange(d)[None, :], 1]  # (hubs, d)
        ia, ib = _triu(int(d))
        p = np.stack([nbrs[:, ia].ravel(), nbrs[:, ib].ravel()], axis=1)
        out.append(p)
    if not out:
        return np.zeros((0, 2), np.int64)
    p = np.concatenate(out).astype(np.int64)
    p.sort(axis=1)
    p = p[p[:, 0] != p[:, 1]]
    p = p[within_reach(p, x, r, skin)]
    key = unique_int(p[:, 0] * np.int64(n) + p[:, 1])
    return np.stack([key // n, key % n], axis=1)


# ----------------------------------------------------------------------------------------------
# The finder


GATES = ("known", "static", "range")
"DelaunayFinder gates: which violated facets are left out of the device check (DelaunayFinder._gate)."


@dataclass
class PendingUpdate:
    """A flip repair taken at one state (DelaunayFinder.begin_update) and installed later (finish_update)."""

    x: np.ndarray
    "Positions the repair is made at [m], (n, 3) float64."
    u: wp.array
    "The displacements then, on the device: the displacement check's reference once installed."
    active: np.ndarray
    bond_state: np.ndarray
    overlapped: bool = False
    "The device steps while compute_update runs (its full passes then stay on the CPU)."
    kept: np.ndarray | None = None
    "Edge keys of the candidates then, which stay candidates while in reach (DelaunayFinder.keep_candidates)."
    begin_s: float = 0.0
    host_s: float = 0.0
    "Wall time of begin_update and compute_update [s]."
    flips_s: float = 0.0
    repair: object = None
    "flips.RepairResult"
    pairs: tuple | None = None
    "_select_pairs' result"


class DelaunayFinder(SkinFinder):
    """Contact candidates from the thesis' dynamic bonds.

    Candidates = (Delaunay edges of the extended complex within reach) plus (static edges whose bond is no
    longer intact, within reach), minus intact bonds; `closure` also adds the in-reach pairs two Delaunay
    edges apart around particles where the sheet is broken or piled (a Delaunay graph lacks a contact
    when a third particle sits inside the pair's diametral sphere, e.g. in a pile).

    Staleness (one flag): the device local-Delaunay check (check.py) on the facets whose flip could create
    an edge within reach, plus the displacement check, which the range filter needs (a dynamic bond left
    out as too long may come within reach only after its two particles moved the skin between them)."""

    name = "delaunay"

    def __init__(self, skin: float, backend: str = "auto", jitter: float = 0.0, tolerance: float = 1e-9,
                 closure: bool = True, check: bool = True, all_facets: bool = False, repair: bool = True,
                 max_flips: int = 20000, ring: int | None = None, gate: str = "known", early: float = 1.0,
                 keep_candidates: bool = True, sheet_diagonals: bool = True):
        super().__init__(skin, early)
        self.backend = backend
        self.jitter = float(jitter)
        self.tolerance = float(tolerance)
        self.closure = bool(closure)
        self.check = bool(check)
        self.all_facets = bool(all_facets)
        self.repair = bool(repair)
        "Repair a stale triangulation by flips (flips.py) before falling back to a full rebuild."
        self.max_flips = int(max_flips)
        if gate not in GATES:
            raise ValueError(f"gate = {gate!r}: allowed {', '.join(GATES)}")
        self.gate = gate
        "Which facets the device check leaves out (see _gate): 'known', 'static' or 'range' (none)."
        self._candidate_keys = np.zeros(0, np.int64)  # edge_keys of the candidates of the last selection
        self.sheet_diagonals = bool(sheet_diagonals)
        "The other diagonals of the sheet's bonded quads within reach are candidates (_select_pairs)."
        self.keep_candidates = bool(keep_candidates)
        """A repair keeps the earlier candidates that are still within reach (a superset of candidates misses
        nothing): a pair whose Delaunay edge flipped away and back is then still known to the `known` gate,
        where it would otherwise set off a repair each time (the sheet's diagonals are covered above)."""
        self.ring = (RING_POINTS if self.repair else 0) if ring is None else int(ring)
        "Far points around the sheet (far_points): with them the hull never changes, which the repair needs."
        self._complex: ExtendedComplex | None = None
        self._far = None  # the far points of the complex (fixed between full rebuilds)
        self._dynamic_keys = np.zeros(0, np.int64)  # dynamic bonds (edge_keys), kept through repairs
        self.flipper = None  # flips.FlipTriangulation of the complex, made at the first repair
        self.facet_rows = None  # device (capacity, 5) int32: the checked facets, the first facet_count[0] rows
        self.facet_count = None  # device (1,) int32
        self._facet_n = 0  # host mirror of facet_count
        self.x_ref = None  # device (n + far,) vec3d: reference positions, then the far points
        self.last: dict = {}
        "Counts of the last build: dynamic_count, in_range_count, closure_count, facet_count, tet_count, ..."

    # -- build ------------------------------------------------------------------------------------

    def build(self, model: Model, state: State, cand: ContactCandidates) -> ContactCandidates:
        """Full rebuild: triangulate the current positions (backend), select and upload candidates."""
        t0 = time.perf_counter()
        n = model.particle_count
        x = host_positions(model, state)
        r = np.asarray(model.host["contact_radius"], np.float64)
        active = state.particle_active.numpy() != 0
        bond_state = state.bond_state.numpy()
        spacing = float(np.mean(model.host["L0"])) if model.bond_count else None

        self.flipper = None
        if n < MIN_PARTICLES:  # too few for a 3D triangulation: all pairs, displacement check only
            return self._build_tiny(model, state, cand, x, r, active, bond_state, t0)
        cx = extended_complex(x, self.backend, self.jitter, spacing, self.ring)
        edges = cx.edges()
        dynamic = edges[~in_sorted(edge_keys(edges, n), self._static_keys(model))]
        self._dynamic_keys = edge_keys(dynamic, n)  # sorted, as the edges are
        cand = self._select(model, state, cand, dynamic, x, r, active, bond_state)
        facets = self._prepare_check(model, cx, x, r)
        cand.stats["bytes_moved"] += int(facets.nbytes)
        wall = time.perf_counter() - t0
        self.last.update(tet_count=cx.tet_count, interior_facet_count=int(len(cx.face_pairs[0])),
                         facet_count=int(len(facets)) if self.check else 0, backend=cx.backend,
                         triangulate_s=cx.wall_s["triangulate"], neighbors_s=cx.wall_s["neighbors"], build_s=wall,
                         kind="rebuild")
        cand.stats["last_build"] = self.last
        self._mark_built(state, cand, wall)
        return cand

    @property
    def overlaps(self) -> bool:
        """The update is a flip repair on the host, which can run while the device steps."""
        return self.repair

    def begin_update(self, model: Model, state: State, cand: ContactCandidates,
                     overlapped: bool = False) -> "PendingUpdate | None":
        """The first part of an update (candidates.py): read the state it is made at from the device.
        None when the candidates can only be rebuilt (finish_update then rebuilds at the state then).
        `overlapped`: the device steps while compute_update runs."""
        n = model.particle_count
        if not self.repair or self._far is None or self.jitter > 0 or n < MIN_PARTICLES:
            return None
        t0 = time.perf_counter()
        if overlapped:  # the flip kernels are loaded (compiled at the first run) here, not on the worker
            from . import flip_kernels, flips

            for module in (flip_kernels, flips):
                wp.load_module(module, device="cpu")
        job = PendingUpdate(x=host_positions(model, state), u=wp.clone(state.particle_u),
                            active=state.particle_active.numpy() != 0, bond_state=state.bond_state.numpy(),
                            overlapped=overlapped, kept=self._candidate_keys if self.keep_candidates else None)
        job.begin_s = time.perf_counter() - t0
        return job

    def compute_update(self, model: Model, job: "PendingUpdate | None") -> "PendingUpdate | None":
        """The host part: repair the triangulation of the positions in `job` by local flips (flips.py),
        update the dynamic bonds by the edges the flips made and removed, and select the candidate pairs.
        Touches no device array of the simulation: the flips' full passes run on the CPU (a GPU is busy
        stepping meanwhile)."""
        if job is None:
            return None
        from .flips import FlipTriangulation

        t0 = time.perf_counter()
        if self.flipper is None:  # the complex as triangulated by the backend at the last rebuild
            self.flipper = FlipTriangulation.from_complex(self._complex)
        ft = self.flipper
        ft.never_stored = None if self.gate == "range" else self._never_checked(model)[:2]  # left out by _gate anyway
        ft.device = "cpu" if job.overlapped else model.device  # a GPU stepping meanwhile would queue the pass
        ft.edge_log = []
        r = np.asarray(model.host["contact_radius"], np.float64)
        # The check data by the rule of _prepare_check, from the kernel pass (all_facets: no distance limit).
        extra = (1e300 if self.all_facets else 2.0 * self.skin) if self.check else -1.0
        job.repair = ft.repair(np.concatenate([job.x, self._far]), max_flips=self.max_flips, radius=r,
                               store_extra=extra)
        job.flips_s = time.perf_counter() - t0
        if job.repair.ok:
            self._complex = None  # the flipped complex is made on demand (`complex`)
            self._apply_edge_log(ft.edge_log, model)
            n_key = np.int64(model.particle_count)
            dynamic = np.stack([self._dynamic_keys // n_key, self._dynamic_keys % n_key], axis=1)
            job.pairs = self._select_pairs(model, dynamic, job.x, r, job.active, job.bond_state, job.kept)
        job.host_s = time.perf_counter() - t0
        return job

    def finish_update(self, model: Model, state: State, cand: ContactCandidates,
                      job: "PendingUpdate | None") -> ContactCandidates:
        """Install the update: the pairs with the bond states now (a bond may have broken meanwhile),
        uploaded with the tangential springs now, the checked facets, and the positions the pairs were
        selected at as the displacement check's reference. A failed repair (tangled mesh, unflippable or
        degenerate facet, a particle outside the far points' hull, flip budget; counted by reason in
        cand.stats['fallback_reasons']) or a job of None: a full rebuild at the current state."""
        if job is None:
            return self.build(model, state, cand)
        st = cand.stats
        res = job.repair
        st["flip_count"] += res.flips
        if not res.ok:
            reason = res.reason.split(":")[0]
            st["fallback_count"] += 1
            st["fallback_reasons"][reason] = st["fallback_reasons"].get(reason, 0) + 1
            st["repair_wall_s"] += job.begin_s + job.host_s
            return self.build(model, state, cand)
        t0 = time.perf_counter()
        cand = self._store(model, cand, job.pairs, state.bond_state.numpy())
        facets = self._gate(res.stored, model) if self.check else np.zeros((0, 5), np.int32)
        self._store_facets(model, facets)
        st["bytes_moved"] += int(facets.nbytes)
        wp.copy(cand.build_u, job.u)  # the range filter was applied at these positions
        fin, hull = self.flipper.counts()
        wall = job.begin_s + job.host_s + (time.perf_counter() - t0)  # host time, not the steps in between
        self.last.update(tet_count=fin, interior_facet_count=(4 * fin - hull) // 2, facet_count=int(len(facets)),
                         backend="flips", triangulate_s=job.flips_s, neighbors_s=0.0, build_s=wall, kind="repair",
                         flips=res.flips, flips23=res.flips23, flips32=res.flips32, flips44=res.flips44,
                         untangle_flips=res.untangle_flips, violated=res.violated, repair_steps=res.steps)
        st["last_build"] = self.last
        st["repair_count"] += 1
        st["repair_wall_s"] += wall
        return cand

    def _quad_diagonals(self, model: Model) -> np.ndarray:
        if getattr(self, "_diagonal_cache", None) is None or self._diagonal_cache[0] is not model:
            self._diagonal_cache = (model, model.host["mesh"].quad_diagonals())
        return self._diagonal_cache[1]

    def _static_keys(self, model: Model) -> np.ndarray:
        if getattr(self, "_static_cache", None) is None or self._static_cache[0] is not model:
            static = model.host["mesh"].bonds.astype(np.int64)
            keys = unique_int(edge_keys(static, model.particle_count)) if len(static) else np.zeros(0, np.int64)
            self._static_cache = (model, keys)
        return self._static_cache[1]

    def _apply_edge_log(self, log: list, model: Model) -> None:
        """Dynamic bonds after flips: + the particle edges made, - those removed, static edges never."""
        rows = np.concatenate(log).astype(np.int64) if log else np.zeros((0, 3), np.int64)
        if not len(rows):
            return
        n = np.int64(model.particle_count)
        sign, i, j = rows.T
        sel = (i < n) & (j < n)
        sign, i, j = sign[sel], i[sel], j[sel]
        if not len(sign):
            return
        key = np.minimum(i, j) * n + np.maximum(i, j)
        uniq, inv = np.unique(key, return_inverse=True)
        net = np.bincount(inv, weights=sign)  # an edge made then removed (or back) nets to 0
        added = uniq[net > 0]
        added = added[~in_sorted(added, self._static_keys(model))]
        removed = uniq[net < 0]
        keys = self._dynamic_keys[~in_sorted(self._dynamic_keys, removed)]
        self._dynamic_keys = unique_int(np.concatenate([keys, added]))

    def _select(self, model: Model, state: State, cand: ContactCandidates, dynamic: np.ndarray, x: np.ndarray,
                r: np.ndarray, active: np.ndarray, bond_state: np.ndarray) -> ContactCandidates:
        """Candidates from the dynamic bonds (Delaunay edges that are not static edges, (e, 2) i < j) at
        positions x: range filter, loose static bonds, closure; uploaded. Shared by rebuild and repair."""
        return self._store(model, cand, self._select_pairs(model, dynamic, x, r, active, bond_state), bond_state)

    def _select_pairs(self, model: Model, dynamic: np.ndarray, x: np.ndarray, r: np.ndarray, active: np.ndarray,
                      bond_state: np.ndarray, kept: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """_select's host part: (the pairs, sorted, intact bonds not yet left out; the keys of those that
        are not closure pairs). `kept`: edge keys of earlier candidates, which stay candidates while in
        reach (a repair's hysteresis, see compute_update)."""
        n = model.particle_count

        def in_reach(p: np.ndarray) -> np.ndarray:
            return within_reach(p, x, r, self.skin) & active[p[:, 0]] & active[p[:, 1]]

        static = model.host["mesh"].bonds.astype(np.int64)
        reach_dyn = in_reach(dynamic)
        loose = static[bond_state != BOND_INTACT] if len(static) else np.zeros((0, 2), np.int64)
        loose = np.sort(loose, axis=1)
        found = [dynamic[reach_dyn], loose[in_reach(loose)]]
        if self.sheet_diagonals:
            diag = self._quad_diagonals(model)
            found.append(diag[in_reach(diag)])
        if kept is not None and len(kept):
            old = np.stack([kept // n, kept % n], axis=1)
            found.append(old[in_reach(old)])
        pairs = np.concatenate(found)
        base_keys = unique_int(edge_keys(pairs, n)) if len(pairs) else np.zeros(0, np.int64)
        if self.closure:
            seeds = np.zeros(n, bool)
            seeds[pairs.ravel()] = True  # particles with a dynamic bond in reach or a loose static bond
            # graph = Delaunay edges + static edges = dynamic bonds + static edges
            graph = np.concatenate([dynamic, np.sort(static, axis=1)])
            closure = two_hop_pairs(graph, seeds, x, r, self.skin, n)
            closure = closure[active[closure[:, 0]] & active[closure[:, 1]]]
            pairs = np.concatenate([pairs, closure])
        if len(pairs):
            key = unique_int(edge_keys(pairs, n))
            pairs = np.stack([key // n, key % n], axis=1)
        self.last = {"dynamic_count": int(len(dynamic)), "in_range_count": int(reach_dyn.sum())}
        return pairs, base_keys

    def _store(self, model: Model, cand: ContactCandidates, selected: tuple[np.ndarray, np.ndarray],
               bond_state: np.ndarray) -> ContactCandidates:
        """_select's device part: leave out the pairs of intact bonds (by `bond_state`) and upload."""
        n = model.particle_count
        pairs, base_keys = selected
        pairs, bond = pair_bond_ids(model, pairs, bond_state)
        cand = store_pairs(cand, pairs, bond, n)
        self._candidate_keys = edge_keys(pairs, n) if len(pairs) else np.zeros(0, np.int64)  # sorted, as pairs are
        self.last.update(
            closure_count=int((~in_sorted(self._candidate_keys, base_keys)).sum()) if len(pairs) else 0,
            candidate_count=int(len(pairs)), static_count=int(model.bond_count))
        return cand

    @property
    def complex(self) -> ExtendedComplex | None:
        """The extended complex the candidates come from (after a flip repair: made from the flipped
        tetrahedra on first access)."""
        if self._complex is None and self.flipper is not None and self._far is not None:
            ft = self.flipper
            tets, nb, pairs = ft.finite()
            self._complex = ExtendedComplex(points=ft.points.copy(), tets=tets, neighbors=nb,
                                            particle_count=ft.particle_count, backend="flips", face_pairs=pairs)
        return self._complex

    @complex.setter
    def complex(self, cx: ExtendedComplex | None) -> None:
        self._complex = cx
        self.flipper = None
        self._far = None if cx is None else cx.points[cx.particle_count:].copy()

    def _prepare_check(self, model: Model, cx: ExtendedComplex, x: np.ndarray, r: np.ndarray) -> np.ndarray:
        """Select the facets the device check needs and upload them; keeps the complex on the host."""
        n = model.particle_count
        self.complex = cx
        facets = np.zeros((0, 5), np.int32)
        if self.check:
            def keep(d, e):
                sel = (d < n) & (e < n)
                if not self.all_facets:
                    # Facets whose flip would create an edge d-e beyond reach + skin now can pass the device
                    # range gate only after d and e moved the skin between them, which the displacement check sees.
                    de = np.stack([np.where(sel, d, 0), np.where(sel, e, 0)], axis=1)
                    sel &= within_reach(de, x, r, 2.0 * self.skin)
                return sel

            facets = self._gate(interior_facets(cx, keep), model)
        self._upload_check(model, cx, facets)
        return facets

    def _gate(self, facets: np.ndarray, model: Model) -> np.ndarray:
        """Drop the facets (a, b, c, d, e) whose flip would make an edge d-e that is already known: a static
        bond ('static', 'known') or a current candidate ('known'); 'range' drops none.

        Such a flip cannot change the candidates: intact bonds are never candidates, a broken bond acts
        through the bond law (and once released through the displacement check, candidates.py), and a
        candidate stays one until the next update. A bent, cracked sheet flips the diagonals of its bonded
        quads at nearly every check (on the sphere_bow preset every facet that raised the flag was of this
        kind, and the repairs took half the wall time); piled rubble flips between pairs that are already
        candidates. What the gate gives up is the flips such a flip could set off (edges from d or e to the
        cavity's neighbours) until the next repair, as the range gate does for flips beyond reach; the
        closure and the displacement check cover those (measured with contact.check_missed,
        docs/dynamic-bonds.md)."""
        if self.gate == "range" or not len(facets):
            return facets
        keys = edge_keys(facets[:, 3:5].astype(np.int64), model.particle_count)
        drop = in_sorted(keys, self._never_checked(model)[2])
        if self.gate == "known" and len(self._candidate_keys):
            drop |= in_sorted(keys, self._candidate_keys)
        return facets[~drop]

    def _never_checked(self, model: Model) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The pairs whose flips the gate always leaves out: the static bonds, and with the `known` gate the
        sheet's diagonals (a candidate while within reach, else covered by the displacement check). As a CSR
        list over the particles (offsets, index: FlipTriangulation.never_stored) and as sorted edge keys."""
        key = (model, self.gate, self.sheet_diagonals)
        if getattr(self, "_never_cache", None) is None or self._never_cache[0] != key:
            n = model.particle_count
            pairs = [np.sort(model.host["mesh"].bonds.astype(np.int64), axis=1)]
            if self.gate == "known" and self.sheet_diagonals:
                pairs.append(self._quad_diagonals(model))
            pairs = np.concatenate(pairs)
            keys = unique_int(edge_keys(pairs, n)) if len(pairs) else np.zeros(0, np.int64)
            offsets, index, _ = neighbor_csr(np.stack([keys // max(n, 1), keys % max(n, 1)], axis=1), n)
            self._never_cache = (key, (offsets, index, keys))
        return self._never_cache[1]

    def _build_tiny(self, model, state, cand, x, r, active, bond_state, t0):
        from .candidates import all_pairs_within

        pairs, bond = pair_bond_ids(model, all_pairs_within(x, r, self.skin, active), bond_state)
        cand = store_pairs(cand, pairs, bond, model.particle_count)
        self.complex = None
        self._store_facets(model, np.zeros((0, 5), np.int32))
        self.last = {"dynamic_count": int(len(pairs)), "in_range_count": int(len(pairs)), "closure_count": 0,
                     "candidate_count": int(len(pairs)), "static_count": int(model.bond_count), "tet_count": 0,
                     "interior_facet_count": 0, "facet_count": 0, "backend": "none (too few particles)",
                     "triangulate_s": 0.0, "neighbors_s": 0.0, "build_s": time.perf_counter() - t0}
        cand.stats["last_build"] = self.last
        self._mark_built(state, cand, self.last["build_s"])
        return cand

    def restore(self, model: Model, state: State, cand: ContactCandidates, far: np.ndarray | None = None) -> None:
        """After a checkpoint restore: rebuild the check data from the build-time positions X + build_u and
        the far points of the checkpoint (`far`; after flip repairs they are those of the last full
        rebuild), leaving the restored candidates alone, so the check decides as in the uninterrupted run.
        (After a repair the complex is the Delaunay triangulation of X + build_u and those far points,
        which the backend gives again in general position; with co-spherical ties it may pick the other
        diagonal.)"""
        n = model.particle_count
        if n < MIN_PARTICLES:
            self.complex = None
            self._store_facets(model, np.zeros((0, 5), np.int32))
            return
        x = model.particle_X + cand.build_u.numpy().astype(np.float64)
        pairs = cand.pairs()
        self._candidate_keys = np.sort(edge_keys(pairs, n)) if len(pairs) else np.zeros(0, np.int64)
        spacing = float(np.mean(model.host["L0"])) if model.bond_count else None
        cx = extended_complex(x, self.backend, self.jitter, spacing, self.ring, far)
        edges = cx.edges()
        self._dynamic_keys = edge_keys(edges, n)[~in_sorted(edge_keys(edges, n), self._static_keys(model))]
        self._prepare_check(model, cx, x, np.asarray(model.host["contact_radius"], np.float64))

    def far_points(self) -> np.ndarray | None:
        """The far points of the current complex (for a checkpoint), or None."""
        return None if self._far is None else self._far.copy()

    def _upload_check(self, model: Model, cx: ExtendedComplex, facets: np.ndarray) -> None:
        ref = np.concatenate([model.particle_X, cx.points[model.particle_count:]])
        if self.x_ref is None or self.x_ref.shape[0] != len(ref):
            self.x_ref = wp.array(ref, dtype=wp.vec3d, device=model.device)
        else:  # same far-point count: the same buffer, so a captured graph stays valid
            self.x_ref.assign(ref)
        self._store_facets(model, facets)

    def _store_facets(self, model: Model, facets: np.ndarray) -> None:
        """Write the checked facets into the device buffer; a new, larger buffer only when they do not fit.

        A captured graph holds the buffer's pointer and launch size, so refilling it keeps the graph: a
        flip repair then costs no re-capture (on the CPU a re-capture of a 10-step block cost about as
        much as the repair itself)."""
        rows = np.ascontiguousarray(facets, np.int32).reshape(-1, 5)
        m = len(rows)
        if self.facet_rows is None or m > self.facet_rows.shape[0]:
            capacity = max(MIN_FACET_CAPACITY, int(1.5 * m))
            self.facet_rows = wp.zeros((capacity, 5), dtype=wp.int32, device=model.device)
        if self.facet_count is None:
            self.facet_count = wp.zeros(1, dtype=wp.int32, device=model.device)
        if m:
            self.facet_rows[:m].assign(rows)
        self.facet_count.assign(np.array([m], np.int32))
        self._facet_n = m

    @property
    def facets(self) -> wp.array | None:
        """The checked facets (a view of the first facet_count rows of the buffer), or None before a build."""
        return None if self.facet_rows is None else self.facet_rows[:self._facet_n]

    # -- staleness --------------------------------------------------------------------------------

    def launch_check(self, model: Model, state: State, cand: ContactCandidates) -> None:
        """Launch the Delaunay and displacement checks into cand.stale (no host read)."""
        super().launch_check(model, state, cand)
        if self.check:
            self._launch_facet_check(model, state, cand)

    def delaunay_stale(self, model: Model, state: State, cand: ContactCandidates) -> bool:
        """Only the local Delaunay check (tests, diagnostics)."""
        cand.stale.zero_()
        self._launch_facet_check(model, state, cand)
        return bool(cand.stale.numpy()[0])

    def _launch_facet_check(self, model: Model, state: State, cand: ContactCandidates) -> None:
        from .check import launch_delaunay_check

        if self.x_ref is not None:
            launch_delaunay_check(self.facet_rows, self.facet_count, self.x_ref, state.particle_u,
                                  model.particle_contact_radius, state.particle_active, self.skin, self.tolerance,
                                  cand.stale, model.particle_count, self.early)


__all__ = ["BACKENDS", "DelaunayFinder", "ExtendedComplex", "available_backends", "choose_backend", "dynamic_bonds",
           "extended_complex", "face_neighbors", "face_pairs", "far_points", "in_contact", "interior_facets", "jitter_offsets",
           "triangulate_points", "two_hop_pairs", "unique_edges", "within_reach"]
