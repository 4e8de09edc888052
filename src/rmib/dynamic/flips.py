"""Local flip repair of a slightly stale extended complex (float64 with an exact fallback).

When the device check flags, the particles have moved a little since the last triangulation. Instead of
triangulating again, `FlipTriangulation.repair(points)` restores the Delaunay property by Lawson flips:

1. one full pass (`scan`, a Warp kernel on the simulation's device) finds every facet that is not locally
   Delaunay at the new positions and every tetrahedron that turned over;
2. turned-over tetrahedra (slivers of four nearly co-circular sheet particles pass through flat quickly)
   are taken out by a 3-2 flip on one of their edges of degree 3 or a 2-3 flip with a neighbour, when all
   new tetrahedra are positive (`_untangle`, flip_kernels.untangle_kernel); if that fails the points are
   moved along the straight path in halved steps, so that the Delaunay flips come before the inversion (a
   Delaunay tetrahedron becomes non-Delaunay before it flattens unless it is exactly co-circular);
3. a queue flips the violated facets (flip_kernels.lawson_kernel, compiled, one CPU thread): 2-3 when the
   two tetrahedra's union is convex across the facet (all three new tetrahedra strictly positive), 3-2 when
   an edge of the facet has degree 3 and both new tetrahedra are positive; each flip queues the faces on
   the boundary of its cavity;
   When the 2-3 flip would make a flat tetrahedron (d, e and an edge uv of the facet coplanar, as in the
   flat, undisturbed part of a floating sheet), a 4-4 flip swaps uv for de if uv has degree 4;
4. a facet that can be none of these (non-convex with degree > 3, or coplanar with uv of degree > 4)
   waits; if it is still violated when the queue has drained, the repair fails ('unflippable' /
   'degenerate') and the caller rebuilds. So do a flip count over budget and a particle outside the hull.

The hull never changes: the finder adds a ring of far points around the sheet (delaunay.far_points), so
the convex hull is the far points alone, which do not move. The complex is closed with one symbolic
vertex INF (a tetrahedron (abc, INF) on each hull facet) only so that every face has two sides; a facet
with INF as apex is never violated, and a violated facet (a, b, INF) (some particle beyond a hull facet)
ends the repair ('hull'). Hull flips are not done: on a nearly flat hull face they are not local (a flip
can fold the face over itself with every local test passing).

Why the result is the Delaunay triangulation: every facet was tested at the target positions (untouched
ones in the first pass, the others from the queue), new tetrahedra are strictly positive, and a flip
replaces tetrahedra by others with the same boundary, so the complex stays a degree-1 cover of the fixed
hull; positive tetrahedra then tile it exactly once, and locally Delaunay everywhere means Delaunay.
`validate` checks all of it independently (tests).

Predicates: orientation and insphere in float64 with a static error bound (Shewchuk's bounds, x50); the
few values within the bound are decided in exact integer arithmetic (`_ints`: float64 inputs are exact
binary fractions); the compiled flip loop asks the host for those (flip_kernels.py). An exact zero is a
tie: a co-spherical facet is not violated (either diagonal is Delaunay), a zero orientation makes a flip
invalid (degenerate).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from fractions import Fraction

import numpy as np
import warp as wp

from . import flip_kernels as fk
from .flip_kernels import INSPHERE_ERR, ORIENT_ERR, _hull_edge, _insphere_w, _orient_w

wp.set_module_options({"enable_backward": False})

FACE_IN = np.array([[3, 2, 1], [2, 3, 0], [3, 1, 0], [1, 2, 0]])
"Face opposite vertex k of a positive tetrahedron, ordered so that orient(face, v_k) > 0."

PARALLEL_SCAN_MIN = 20000
"Tetrahedra from which a full pass on the CPU is split over host threads (FlipTriangulation.scan)."

_POOL = None


def _scan_threads() -> int:
    """Host threads for a CPU pass: the cores this process may use, at most 8."""
    import os

    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    return max(1, min(8, cores))


def _scan_pool():
    global _POOL
    if _POOL is None:
        from concurrent.futures import ThreadPoolExecutor

        _POOL = ThreadPoolExecutor(max_workers=_scan_threads(), thread_name_prefix="rmib-scan")
    return _POOL


# ----------------------------------------------------------------------------------------------
# Predicates (vectorised float64, exact where the float result is within its error bound)


def _ints(points) -> list[list[int]]:
    """The coordinates of some points as integers on a common binary scale: float64 values are
    mantissa * 2^exponent, so x -> x * 2^-E (E the smallest exponent) is an exact integer. Signs of
    determinants are scale-free, so the exact predicates work on these (Python ints: exact, and ~10x
    faster than fractions)."""
    import math

    parts = [[math.frexp(float(v)) for v in p] for p in points]
    e_min = min(e for p in parts for m, e in p if m != 0.0) if any(m != 0.0 for p in parts for m, _ in p) else 0
    return [[int(m * (1 << 53)) << (e - e_min) if m != 0.0 else 0 for m, e in p] for p in parts]


def _orient_exact(a, b, c, d) -> int:
    a, b, c, d = _ints((a, b, c, d))
    u = [b[i] - a[i] for i in range(3)]
    v = [c[i] - a[i] for i in range(3)]
    w = [d[i] - a[i] for i in range(3)]
    det = (u[0] * (v[1] * w[2] - v[2] * w[1]) - u[1] * (v[0] * w[2] - v[2] * w[0])
           + u[2] * (v[0] * w[1] - v[1] * w[0]))
    return (det > 0) - (det < 0)


def _insphere_exact(a, b, c, d, e) -> int:
    a, b, c, d, e = _ints((a, b, c, d, e))
    rows = []
    for p in (a, b, c, d):
        r = [p[i] - e[i] for i in range(3)]
        rows.append(r + [r[0] * r[0] + r[1] * r[1] + r[2] * r[2]])

    def det3(m):
        return (m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1]) - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
                + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0]))

    det = 0
    for i in range(4):  # expansion along the lift column (index 3)
        minor = [rows[j][:3] for j in range(4) if j != i]
        det += (-1) ** (i + 3) * rows[i][3] * det3(minor)
    return (det > 0) - (det < 0)


def orient_sign(pa, pb, pc, pd) -> np.ndarray:
    """Sign of orient(a, b, c, d) = (b-a) x (c-a) . (d-a) for rows of (m, 3) arrays: +1, 0, -1 (exact)."""
    pa, pb, pc, pd = (np.atleast_2d(np.asarray(p, np.float64)) for p in (pa, pb, pc, pd))
    ux, uy, uz = (pb - pa).T
    vx, vy, vz = (pc - pa).T
    wx, wy, wz = (pd - pa).T
    m1, m2, m3 = vy * wz, vz * wy, vx * wz
    m4, m5, m6 = vz * wx, vx * wy, vy * wx
    det = ux * (m1 - m2) - uy * (m3 - m4) + uz * (m5 - m6)
    perm = (np.abs(ux) * (np.abs(m1) + np.abs(m2)) + np.abs(uy) * (np.abs(m3) + np.abs(m4))
            + np.abs(uz) * (np.abs(m5) + np.abs(m6)))
    s = np.sign(det).astype(np.int8)
    for i in np.nonzero(np.abs(det) <= ORIENT_ERR * perm)[0]:
        s[i] = _orient_exact(pa[i], pb[i], pc[i], pd[i])
    return s


def insphere_sign(pa, pb, pc, pd, pe) -> np.ndarray:
    """Sign of the insphere determinant, rows (p - e, |p - e|^2) for p = a, b, c, d (exact). With
    orient(a, b, c, d) > 0, e is strictly inside sphere(abcd) iff the sign is -1 (0: co-spherical)."""
    pa, pb, pc, pd, pe = (np.atleast_2d(np.asarray(p, np.float64)) for p in (pa, pb, pc, pd, pe))
    (ax, ay, az), (bx, by, bz), (cx, cy, cz), (dx, dy, dz) = ((p - pe).T for p in (pa, pb, pc, pd))
    la, lb, lc, ld = (x * x + y * y + z * z for x, y, z in ((ax, ay, az), (bx, by, bz), (cx, cy, cz), (dx, dy, dz)))
    # 2x2 minors of the xy columns, then the 3x3 ones by expansion along z (Shewchuk's scheme)
    pairs = {}
    for (n1, x1, y1), (n2, x2, y2) in ((("a", ax, ay), ("b", bx, by)), (("a", ax, ay), ("c", cx, cy)),
                                       (("a", ax, ay), ("d", dx, dy)), (("b", bx, by), ("c", cx, cy)),
                                       (("b", bx, by), ("d", dx, dy)), (("c", cx, cy), ("d", dx, dy))):
        t1, t2 = x1 * y2, x2 * y1
        pairs[n1 + n2] = (t1 - t2, np.abs(t1) + np.abs(t2))
    z = {"a": az, "b": bz, "c": cz, "d": dz}

    def det3(p, q, r):
        (qr, qr_p), (pr, pr_p), (pq, pq_p) = pairs[q + r], pairs[p + r], pairs[p + q]
        return (z[p] * qr - z[q] * pr + z[r] * pq,
                np.abs(z[p]) * qr_p + np.abs(z[q]) * pr_p + np.abs(z[r]) * pq_p)

    (bcd, bcd_p), (acd, acd_p), (abd, abd_p), (abc, abc_p) = (det3(*t) for t in ("bcd", "acd", "abd", "abc"))
    det = -la * bcd + lb * acd - lc * abd + ld * abc
    perm = la * bcd_p + lb * acd_p + lc * abd_p + ld * abc_p
    s = np.sign(det).astype(np.int8)
    for i in np.nonzero(np.abs(det) <= INSPHERE_ERR * perm)[0]:
        s[i] = _insphere_exact(pa[i], pb[i], pc[i], pd[i], pe[i])
    return s


def orient1(a, b, c, d) -> int:
    """orient_sign for one quadruple of 3-sequences (plain floats: the flip loop's fast path)."""
    u0, u1, u2 = b[0] - a[0], b[1] - a[1], b[2] - a[2]
    v0, v1, v2 = c[0] - a[0], c[1] - a[1], c[2] - a[2]
    w0, w1, w2 = d[0] - a[0], d[1] - a[1], d[2] - a[2]
    det = u0 * (v1 * w2 - v2 * w1) - u1 * (v0 * w2 - v2 * w0) + u2 * (v0 * w1 - v1 * w0)
    perm = (abs(u0) * (abs(v1 * w2) + abs(v2 * w1)) + abs(u1) * (abs(v0 * w2) + abs(v2 * w0))
            + abs(u2) * (abs(v0 * w1) + abs(v1 * w0)))
    if abs(det) > ORIENT_ERR * perm:
        return 1 if det > 0 else -1
    return _orient_exact(a, b, c, d)


def insphere1(a, b, c, d, e) -> int:
    """insphere_sign for one quintuple of 3-sequences (plain floats)."""
    rows = []
    for p in (a, b, c, d):
        x, y, z = p[0] - e[0], p[1] - e[1], p[2] - e[2]
        rows.append((x, y, z, x * x + y * y + z * z))
    det = perm = 0.0
    for i in range(4):
        m = [rows[j] for j in range(4) if j != i]
        (x0, y0, z0, _), (x1, y1, z1, _), (x2, y2, z2, _) = m
        d3 = x0 * (y1 * z2 - z1 * y2) - y0 * (x1 * z2 - z1 * x2) + z0 * (x1 * y2 - y1 * x2)
        p3 = (abs(x0) * (abs(y1 * z2) + abs(z1 * y2)) + abs(y0) * (abs(x1 * z2) + abs(z1 * x2))
              + abs(z0) * (abs(x1 * y2) + abs(y1 * x2)))
        lift = rows[i][3]
        det += (lift * d3) if i % 2 else -(lift * d3)  # (-1)^(i+3)
        perm += lift * p3
    if abs(det) > INSPHERE_ERR * perm:
        return 1 if det > 0 else -1
    return _insphere_exact(a, b, c, d, e)


def _folded(a, b, d, e) -> bool:
    """Coplanar hull facets adb and bea (a held ice edge is a flat face of the hull): True unless d and e
    lie strictly on opposite sides of line ab in their plane (same side: the facets overlap, a fold that
    no local convexity test sees; on the line: degenerate). Exact."""
    F = Fraction
    a, b, d, e = ([F(float(v)) for v in p] for p in (a, b, d, e))
    u = [b[i] - a[i] for i in range(3)]
    v = [d[i] - a[i] for i in range(3)]
    n = [u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0]]
    drop = max(range(3), key=lambda i: abs(n[i]))
    i, j = [k for k in range(3) if k != drop]

    def o2(p):
        return (b[i] - a[i]) * (p[j] - a[j]) - (b[j] - a[j]) * (p[i] - a[i])

    sd, se = o2(d), o2(e)
    return not ((sd > 0 and se < 0) or (sd < 0 and se > 0))


# ----------------------------------------------------------------------------------------------
# The full pass (one thread per tetrahedron, on the simulation's device)


@wp.func
def _listed(d: int, e: int, offsets: wp.array(dtype=wp.int32), index: wp.array(dtype=wp.int32)):
    """1 when e is in d's row of the CSR list (offsets, index), else 0."""
    for k in range(offsets[d], offsets[d + 1]):
        if index[k] == e:
            return 1
    return 0


@wp.kernel
def scan_kernel(ids: wp.array(dtype=wp.int32), tets: wp.array2d(dtype=wp.int32), nbr: wp.array2d(dtype=wp.int32),
                alive: wp.array(dtype=wp.int32), face_in: wp.array2d(dtype=wp.int32),
                p: wp.array(dtype=wp.vec3d), inf: int, n: int, radius: wp.array(dtype=wp.float64),
                store_extra: wp.float64, skip_offsets: wp.array(dtype=wp.int32), skip_index: wp.array(dtype=wp.int32),
                count: wp.array(dtype=wp.int32),
                hit_out: wp.array(dtype=wp.int32), face_out: wp.array2d(dtype=wp.int32),
                tet_out: wp.array(dtype=wp.int32)):
    """Per tetrahedron: a tetrahedron code 0 positive, 1 not, 2 uncertain (finite ones). Per face (once,
    from the lower tetrahedron id): bit 0 violated, bit 1 uncertain (host decides), bit 2 stored facet
    (d, e particles with |x_d - x_e| < r_d + r_e + store_extra, e not in d's row of the skip list; store_extra
    < 0: none). One thread per
    tetrahedron id in `ids` (all of them, or those a flip pass touched). Only the few tetrahedra with a
    code are written, as rows (hit_out, face_out, tet_out) counted by count[0], in no particular order:
    the host reads those rows instead of a code per tetrahedron."""
    t = ids[wp.tid()]
    if alive[t] == 0:
        return
    v0 = tets[t, 0]
    v1 = tets[t, 1]
    v2 = tets[t, 2]
    v3 = tets[t, 3]
    tcode = int(0)
    if v0 != inf and v1 != inf and v2 != inf and v3 != inf:
        o = _orient_w(p[v0], p[v1], p[v2], p[v3])
        if o == 2:
            tcode = 2
        elif o < 0:
            tcode = 1
    codes = wp.vec4i(0, 0, 0, 0)
    for k in range(4):
        nb = nbr[t, k]
        if nb > t:
            d = tets[t, k]
            e = tets[nb, 0] + tets[nb, 1] + tets[nb, 2] + tets[nb, 3] - (v0 + v1 + v2 + v3) + d
            ia = tets[t, face_in[k, 0]]
            ib = tets[t, face_in[k, 1]]
            ic = tets[t, face_in[k, 2]]
            code = int(0)
            if d != inf and e != inf:
                if ia == inf or ib == inf or ic == inf:
                    ab = _hull_edge(ia, ib, ic, inf)  # violated when e is beyond hull facet (a, d, b)
                    o = _orient_w(p[ab[0]], p[d], p[ab[1]], p[e])
                    if o == 2:
                        code = 2
                    elif o > 0:
                        code = 1
                else:
                    s = _insphere_w(p[ia], p[ib], p[ic], p[d], p[e])
                    if s == 2:
                        code = 2
                    elif s < 0:
                        code = 1
                    if store_extra >= wp.float64(0.0) and d < n and e < n:
                        reach = radius[d] + radius[e] + store_extra
                        de = p[d] - p[e]
                        if wp.dot(de, de) < reach * reach and _listed(d, e, skip_offsets, skip_index) == 0:
                            code = code | 4
            codes[k] = code
    if tcode != 0 or codes[0] != 0 or codes[1] != 0 or codes[2] != 0 or codes[3] != 0:
        row = wp.atomic_add(count, 0, 1)
        hit_out[row] = t
        tet_out[row] = tcode
        for k in range(4):
            face_out[row, k] = codes[k]


# ----------------------------------------------------------------------------------------------
# The mutable triangulation


@dataclass
class RepairResult:
    ok: bool
    reason: str = ""
    "Why it failed: 'inverted' (a tetrahedron turned over), 'unflippable', 'budget', 'invalid' (final check)."
    violated: int = 0
    "Facets not locally Delaunay at the start."
    flips: int = 0
    flips23: int = 0
    flips32: int = 0
    flips44: int = 0
    "4-4 flips: the 2-2 flip of four coplanar points (an edge of degree 4), where a 2-3 flip would be flat."
    steps: int = 0
    "Sub-steps along the motion path (1 when nothing turned over on the way)."
    halvings: int = 0
    untangle_flips: int = 0
    "Flips that took out an inverted tetrahedron."
    stored: np.ndarray | None = None
    "Stored check facets at the end (when asked for, see `scan`)."
    wall_s: dict = field(default_factory=dict)


class _PointRows:
    """Rows of a point array as lists of plain floats, converted on first use: the flip loop's scalar
    predicates touch a few hundred of the points, and converting all of them at every repair cost more
    than the flips (16 ms at 19k particles)."""

    __slots__ = ("_points", "_rows")

    def __init__(self, points: np.ndarray):
        self._points = points
        self._rows: dict[int, list[float]] = {}

    def __getitem__(self, i: int) -> list[float]:
        row = self._rows.get(i)
        if row is None:
            row = self._rows[i] = self._points[i].tolist()
        return row


class FlipTriangulation:
    """The extended complex as a closed complex (finite tetrahedra + one INF tetrahedron per hull facet),
    positively oriented, with face adjacency, that can be repaired by flips after the points moved."""

    @property
    def points(self) -> np.ndarray:
        return self._points

    @points.setter
    def points(self, value: np.ndarray) -> None:
        self._points = np.asarray(value, np.float64)
        self._pl = _PointRows(self._points)  # plain floats for the exact predicates
        # the flip kernels' view: float64 rows + a dummy row for INF (its values are never used)
        self._pw = wp.array(np.concatenate([self._points, np.zeros((1, 3))]), dtype=wp.vec3d, device="cpu")

    def __init__(self, points: np.ndarray, tets: np.ndarray, particle_count: int, neighbors: np.ndarray | None = None):
        """neighbors: the tetrahedra's face adjacency (-1 on the hull) when known (a complex has it)."""
        self.points = np.asarray(points, np.float64)
        self.particle_count = int(particle_count)
        self.inf = len(self.points)
        tets = np.asarray(tets, np.int32).copy()
        from .delaunay import face_neighbors

        nb = face_neighbors(tets) if neighbors is None else np.asarray(neighbors, np.int32).copy()
        neg = orient_sign(*(self.points[tets[:, k]] for k in range(4))) < 0
        # TetGen's are positive already; swapping vertices 0 and 1 swaps the faces opposite them
        tets[neg, 0], tets[neg, 1] = tets[neg, 1].copy(), tets[neg, 0].copy()
        nb[neg, 0], nb[neg, 1] = nb[neg, 1].copy(), nb[neg, 0].copy()
        t, k = np.nonzero(nb < 0)
        hull = tets[t[:, None], FACE_IN[k]]  # orient(hull facet, interior vertex) > 0
        # INF tetrahedron (f1, f0, f2, INF): the hull facet reversed, so INF sits on its outer side.
        inf_tets = np.column_stack([hull[:, 1], hull[:, 0], hull[:, 2], np.full(len(hull), self.inf)]).astype(np.int32)
        # Their faces with INF meet each other (a small face sort); the one opposite INF is the hull facet.
        inf_nb = face_neighbors(inf_tets)
        if (inf_nb[:, :3] < 0).any() or (inf_nb[:, 3] >= 0).any():
            raise ValueError("the triangulation's hull is not closed")
        ids = len(tets) + np.arange(len(inf_tets), dtype=np.int32)
        inf_nb[:, :3] += len(tets)
        inf_nb[:, 3] = t
        nb[t, k] = ids
        self.hull_count = len(inf_tets)
        # int32 throughout: the flip kernels work on these arrays in place
        self.nbr = np.concatenate([nb, inf_nb])
        self.tets = np.concatenate([tets, inf_tets])
        self.alive = np.ones(len(self.tets), np.int32)
        "1 for a tetrahedron in the complex, 0 for one a flip replaced (its slot is not reused)."
        self.size = len(self.tets)
        self.edge_log: list[np.ndarray] = []
        """Edges the flips made (+1, i, j) and removed (-1, i, j): (m, 3) int32 rows, in order, one array per
        kernel run (the caller clears it)."""
        self.dirty = True  # changed since the last scan
        self._face_in = None
        self._face_in_cpu = wp.array(FACE_IN.astype(np.int32), dtype=wp.int32, device="cpu")
        # the flip kernels' state, scratch, exact answers, edge log and face queue (flip_kernels.py)
        self._state = np.zeros(fk.STATE_SIZE, np.int32)
        self._work = np.zeros(fk.WORK_SIZE, np.int32)
        self._answers = np.zeros((64, fk.ANSWER_COLUMNS), np.int32)
        self._log = np.zeros((1024, 3), np.int32)
        self._queue = np.zeros((2, 0), np.int32)
        self.device = "cpu"
        """Where `scan`'s kernel runs; the finder sets the simulation's device (on a GPU the pass over every
        tetrahedron costs a few megabytes up and the coded rows down instead of milliseconds of one CPU
        core), or the CPU for an update computed while the GPU steps."""
        self._exact_cache: dict = {}
        self._never_stored = None
        self._skip_cache: dict = {}  # never_stored as the scan kernel's arrays, by device
        self._codes = None
        """(size, ids of the tetrahedra with a code, their face codes, their tet codes, store_extra) of the last
        full scan, for `scan(only_new=True)`."""

    @classmethod
    def from_complex(cls, cx) -> "FlipTriangulation":
        return cls(cx.points, cx.tets, cx.particle_count, cx.neighbors)

    # -- storage -------------------------------------------------------------------------------

    def _grow(self, extra: int) -> None:
        need = self.size + extra
        if need <= len(self.tets):
            return
        cap = max(need, int(1.5 * len(self.tets)) + 16)
        for name, fill in (("tets", 0), ("nbr", -1)):
            old = getattr(self, name)
            new = np.full((cap, 4), fill, np.int32)
            new[:len(old)] = old
            setattr(self, name, new)
        alive = np.zeros(cap, np.int32)
        alive[:len(self.alive)] = self.alive
        self.alive = alive

    def _ext_points(self) -> np.ndarray:
        """Points with a dummy row for INF (so index arrays can include it; its values are never used)."""
        return self._pw.numpy()

    def compact(self) -> None:
        keep = np.nonzero(self.alive[:self.size])[0]
        remap = np.full(self.size, -1, np.int64)
        remap[keep] = np.arange(len(keep))
        self.tets = self.tets[keep]
        nb = self.nbr[keep]
        self.nbr = np.where(nb >= 0, remap[np.maximum(nb, 0)], -1).astype(np.int32)
        self.alive = np.ones(len(keep), np.int32)
        self.size = len(keep)
        self._codes = None  # tetrahedron ids changed

    # -- facets and their test -------------------------------------------------------------------

    def facets(self):
        """Every face once: (t, k, a, b, c, d, e), abc = FACE_IN[k] of t (orient(abc, d) > 0 for finite
        points), d = t's apex, e = the neighbour's apex."""
        live = np.nonzero(self.alive[:self.size])[0]
        t = np.repeat(live, 4)
        k = np.tile(np.arange(4), len(live))
        nb = self.nbr[t, k]
        once = t < nb
        t, k, nb = t[once], k[once], nb[once]
        d = self.tets[t, k]
        e = self.tets[nb].sum(axis=1) - self.tets[t].sum(axis=1) + d
        abc = self.tets[t[:, None], FACE_IN[k]]
        return t, k, abc, d, e

    def violated(self, abc: np.ndarray, d: np.ndarray, e: np.ndarray) -> np.ndarray:
        """Mask of facets that are not locally Delaunay (strictly; ties are not)."""
        inf, P = self.inf, self._ext_points()
        out = np.zeros(len(d), bool)
        hull = (d == inf) | (e == inf)  # apex INF: never violated
        has_inf = (abc == inf).any(axis=1) & ~hull
        fin = ~hull & ~has_inf
        if fin.any():
            i = np.nonzero(fin)[0]
            a, b, c = abc[i, 0], abc[i, 1], abc[i, 2]
            out[i] = insphere_sign(P[a], P[b], P[c], P[d[i]], P[e[i]]) < 0
        if has_inf.any():
            i = np.nonzero(has_inf)[0]
            f = abc[i]
            shift = np.argmax(f == inf, axis=1)  # rotate cyclically so that INF is last: (a, b, INF)
            rot = (np.arange(3)[None, :] + shift[:, None] + 1) % 3
            f = np.take_along_axis(f, rot, axis=1)
            a, b = f[:, 0], f[:, 1]
            # tets (a, b, INF, d) ~ hull facet (a, d, b); violated when e lies beyond it
            o = orient_sign(P[a], P[d[i]], P[b], P[e[i]])
            out[i] = o > 0
            for j in np.nonzero(o == 0)[0]:  # coplanar hull facets: folded onto each other?
                out[i[j]] = _folded(P[a[j]], P[b[j]], P[d[i[j]]], P[e[i[j]]])
        return out

    def inverted(self) -> np.ndarray:
        """Finite tetrahedra that are not strictly positive at the current points (indices)."""
        live = np.nonzero(self.alive[:self.size])[0]
        fin = live[(self.tets[live] != self.inf).all(axis=1)]
        P = self.points
        s = orient_sign(*(P[self.tets[fin, k]] for k in range(4)))
        return fin[s <= 0]

    def scan(self, radius: np.ndarray | None = None, store_extra: float = -1.0, only_new: bool = False):
        """The full pass (a Warp kernel on `device`, exact on the host where float64 cannot decide): (inverted finite
        tetrahedra, violated faces as (t, k) arrays, stored facets (m, 5) int32 or None). Stored facets
        (with radius, store_extra >= 0): interior facets between finite tetrahedra whose apexes d, e are
        particles with |x_d - x_e| < r_d + r_e + store_extra, as rows (a, b, c, d, e).

        only_new: the points have not moved since the last full scan (same radius, store_extra), only flips
        happened: evaluate just the tetrahedra made since then and their neighbours (a face is evaluated
        by its lower id, and the new ones have the highest) and keep the rest of that scan's codes."""
        m = self.size
        dev = self.device
        extra = float(store_extra) if radius is not None else -1.0
        base = self._codes if only_new and self._codes is not None and self._codes[4] == extra else None
        if base is not None:
            new = np.arange(base[0], m)[self.alive[base[0]:m] != 0]
            around = self.nbr[new].ravel()
            ids = np.unique(np.concatenate([new, around[(around >= 0) & (around < base[0])]]))
            ids = ids[self.alive[ids] != 0]
        else:
            ids = np.arange(m)
        on_host = wp.get_device(dev).is_cpu  # the host arrays as they are, else copied to the device
        tets = wp.array(self.tets[:m], dtype=wp.int32, device=dev, copy=not on_host)
        nbr = wp.array(self.nbr[:m], dtype=wp.int32, device=dev, copy=not on_host)
        alive = wp.array(self.alive[:m], dtype=wp.int32, device=dev, copy=not on_host)
        pts = self._pw if on_host else self._pw.to(dev)
        rad = wp.array(np.zeros(1) if radius is None else np.asarray(radius, np.float64), dtype=wp.float64, device=dev)
        if self._face_in is None or self._face_in.device != wp.get_device(dev):  # the finder may move the pass
            self._face_in = wp.array(FACE_IN.astype(np.int32), dtype=wp.int32, device=dev)
        skip = self._skip_arrays(dev, on_host)

        def rows_of(part: np.ndarray):
            """Launch the pass over tetrahedra `part`; its coded rows (hit, face, tet) as host arrays."""
            count = wp.zeros(1, dtype=wp.int32, device=dev)
            n_rows = max(len(part), 1)
            out = (wp.empty(n_rows, dtype=wp.int32, device=dev), wp.empty((n_rows, 4), dtype=wp.int32, device=dev),
                   wp.empty(n_rows, dtype=wp.int32, device=dev))
            if len(part):
                wp.launch(scan_kernel, dim=len(part), device=dev,
                          inputs=[wp.array(part.astype(np.int32), dtype=wp.int32, device=dev), tets, nbr, alive,
                                  self._face_in, pts, self.inf, self.particle_count, rad, wp.float64(extra),
                                  *skip],
                          outputs=[count, *out])
            c = int(count.numpy()[0])
            return tuple(a[:c].numpy() for a in out)  # only the coded rows cross from a GPU

        # On the CPU a Warp launch runs on one core: a large pass is split over host threads (each launch
        # releases the GIL; each part has its own output rows, so no atomic is shared between threads).
        parts = [ids] if not on_host or len(ids) < PARALLEL_SCAN_MIN else np.array_split(ids, _scan_threads())
        found = [rows_of(parts[0])] if len(parts) == 1 else list(_scan_pool().map(rows_of, parts))
        hit, face, tet = (np.concatenate([f[k] for f in found]) for k in range(3))
        order = np.argsort(hit, kind="stable")  # rows come in thread order on the CPU, in any order on a GPU
        hit, face, tet = hit[order].astype(np.int64), face[order], tet[order]
        # Only the few tetrahedra with a code matter, kept as (sorted ids, their codes), so that the
        # passes below, and an only_new scan's merge, touch those rather than all m.
        if base is not None:  # the untouched tetrahedra keep the codes of the full scan (dead ones: none)
            _, hit0, face0, tet0, _ = base
            keep = (self.alive[hit0] != 0) & ~np.isin(hit0, ids)
            order = np.argsort(np.concatenate([hit0[keep], hit]), kind="stable")
            hit = np.concatenate([hit0[keep], hit])[order]
            face = np.concatenate([face0[keep], face])[order]
            tet = np.concatenate([tet0[keep], tet])[order]
        else:
            self._codes = (m, hit, face, tet, extra)
        inv = hit[tet == 1].tolist()
        for t in hit[tet == 2].tolist():
            if not self._positive(self.tets[t].tolist()):
                inv.append(t)
        bt, bk = np.nonzero(face & 1)
        bt = hit[bt]
        ut, uk = np.nonzero(face & 2)
        sure = [(int(t), int(k)) for t, k in zip(hit[ut], uk) if self._facet_violated_cached(int(t), int(k))]
        if sure:
            st, sk = np.array(sure).T
            bt, bk = np.concatenate([bt, st]), np.concatenate([bk, sk])
        stored = None
        if radius is not None:
            ftt, fkk = np.nonzero(face & 4)
            ftt = hit[ftt]
            d = self.tets[ftt, fkk]
            nb = self.nbr[ftt, fkk]
            e = self.tets[nb].sum(axis=1) - self.tets[ftt].sum(axis=1) + d
            abc = self.tets[ftt[:, None], FACE_IN[fkk]]
            stored = np.column_stack([abc, d, e]).astype(np.int32)
        self.dirty = False
        return np.array(sorted(inv), np.int64), (bt, bk), stored

    @property
    def never_stored(self) -> tuple[np.ndarray, np.ndarray] | None:
        """Pairs d-e whose facets `scan` never stores, as a CSR list over the particles (offsets (n + 1,),
        index; int32, each pair in both rows): the finder's pairs that need no check (DelaunayFinder._gate)."""
        return self._never_stored

    @never_stored.setter
    def never_stored(self, lists: tuple[np.ndarray, np.ndarray] | None) -> None:
        if lists is not self._never_stored:
            self._never_stored, self._skip_cache = lists, {}

    def _skip_arrays(self, dev, on_host: bool) -> list:
        """never_stored as the scan kernel's two arrays on `dev` (copied to a GPU once per list)."""
        if str(dev) not in self._skip_cache:
            lists = self._never_stored if self._never_stored is not None else (
                np.zeros(self.particle_count + 1, np.int32), np.zeros(1, np.int32))
            self._skip_cache[str(dev)] = [wp.array(a, dtype=wp.int32, device=dev, copy=not on_host) for a in lists]
        return self._skip_cache[str(dev)]

    def _facet_violated_cached(self, t: int, k: int) -> bool:
        """_facet_violated for a face the float pass could not decide: near-ties recur at every pass where
        the particles do not move (a held ice edge), so the exact result is kept while the five points
        stay where they were."""
        tet = self.tets[t].tolist()
        nb = int(self.nbr[t, k])
        e = sum(self.tets[nb].tolist()) - sum(tet) + tet[k]
        key = (*(tet[i] for i in FACE_IN[k]), tet[k], e)
        P = self._pl
        where = tuple(P[v][c] for v in key if v != self.inf for c in range(3))
        hit = self._exact_cache.get(key)
        if hit is not None and hit[0] == where:
            return hit[1]
        out = self._facet_violated(t, k)
        if len(self._exact_cache) > 100_000:
            self._exact_cache.clear()
        self._exact_cache[key] = (where, out)
        return out

    def _facet_violated(self, t: int, k: int) -> bool:
        """`violated` for one facet (scalar fast path)."""
        inf, P = self.inf, self._pl
        tet = self.tets[t].tolist()
        nb = int(self.nbr[t, k])
        d = tet[k]
        e = sum(self.tets[nb].tolist()) - sum(tet) + d
        if d == inf or e == inf:
            return False
        a, b, c = (tet[i] for i in FACE_IN[k])
        if inf in (a, b, c):
            while c != inf:
                a, b, c = b, c, a
            o = orient1(P[a], P[d], P[b], P[e])
            return o > 0 or (o == 0 and _folded(P[a], P[b], P[d], P[e]))
        return insphere1(P[a], P[b], P[c], P[d], P[e]) < 0

    def _positive(self, tet) -> bool:
        P = self._pl
        return orient1(P[tet[0]], P[tet[1]], P[tet[2]], P[tet[3]]) > 0

    # -- the compiled flip loop (flip_kernels.py) ---------------------------------------------------

    queue_spare = 1024
    "Queue room beyond the faces a flip loop starts from (it grows when the loop asks)."

    def _run_loop(self, kernel, faces: np.ndarray, counters: dict) -> int:
        """Run one of the flip kernels (on the CPU, in place on the host arrays) to its end, deciding the
        predicates it asks about exactly and growing the arrays when it asks; returns its final status.
        faces: the first row of its queue (faces 4 t + k, or tetrahedra for the untangle round);
        counters: state fields to start from (the others start at 0)."""
        if self._queue.shape[1] < len(faces) + self.queue_spare:
            self._queue = np.zeros((2, len(faces) + self.queue_spare), np.int32)
        self._queue[0, :len(faces)] = faces
        st = self._state
        st[:] = 0
        st[fk.S_SIZE], st[fk.S_CAP], st[fk.S_LOG_CAP] = self.size, len(self.tets), len(self._log)
        st[fk.S_QLEN] = len(faces)
        for key, value in counters.items():
            st[key] = value
        size0 = self.size
        while True:
            wp.launch(kernel, dim=1, device="cpu",
                      inputs=[self._wrap(self.tets), self._wrap(self.nbr), self._wrap(self.alive), self._pw,
                              self.inf, self._face_in_cpu, self._wrap(self._answers), self._wrap(st),
                              self._wrap(self._work), self._wrap(self._log), self._wrap(self._queue)])
            status = int(st[fk.S_STATUS])
            if status == fk.ST_NEED_EXACT:
                self._answer(st[fk.S_REQ:fk.S_REQ + 6].tolist())
            elif status == fk.ST_GROW:
                self.size = int(st[fk.S_SIZE])
                self._grow(64)
                if st[fk.S_NLOG] + 2 > len(self._log):
                    self._log = np.concatenate([self._log, np.zeros_like(self._log)])
                if max(st[fk.S_QLEN], st[fk.S_QLEN + 1]) + fk.QUEUE_MARGIN > self._queue.shape[1]:
                    self._queue = np.concatenate([self._queue, np.zeros_like(self._queue)], axis=1)
                st[fk.S_CAP], st[fk.S_LOG_CAP] = len(self.tets), len(self._log)
            else:
                break
            st[fk.S_STATUS] = fk.ST_RUNNING
        self.size = int(st[fk.S_SIZE])
        n_log = int(st[fk.S_NLOG])
        self.edge_log.append(self._log[:n_log].copy())
        if self.size != size0:
            self.dirty = True
        return status

    @staticmethod
    def _wrap(a: np.ndarray) -> wp.array:
        """A host array as a Warp array without a copy (the kernels write into it)."""
        return wp.array(a, dtype=wp.int32, device="cpu", copy=False)

    def _answer(self, request: list[int]) -> None:
        """Decide the kernel's question exactly (Python integers) and add it to its answers."""
        kind, ids = request[0], request[1:]
        P = self._pl
        if kind == fk.Q_ORIENT:
            sign = _orient_exact(*(P[i] for i in ids[:4]))
        elif kind == fk.Q_INSPHERE:
            sign = _insphere_exact(*(P[i] for i in ids))
        else:  # Q_FOLDED: ids a, b, d, e
            sign = int(_folded(*(P[i] for i in ids[:4])))
        n = int(self._state[fk.S_NANSWERS])
        if n == len(self._answers):
            self._answers = np.concatenate([self._answers, np.zeros_like(self._answers)])
        self._answers[n] = [kind, *ids, sign]
        self._state[fk.S_NANSWERS] = n + 1

    def _snapshot(self, res: "RepairResult") -> tuple:
        m = self.size
        return m, self.tets[:m].copy(), self.nbr[:m].copy(), self.alive[:m].copy(), len(self.edge_log), res.untangle_flips

    def _restore(self, snap: tuple, res: "RepairResult") -> None:
        """Back to a `_snapshot` (the slots made since are dropped; slots are never reused, so the
        snapshot's rows are all that changed below its size)."""
        m, tets, nbr, alive, n_log, untangled = snap
        self.tets[:m], self.nbr[:m], self.alive[:m] = tets, nbr, alive
        self.alive[m:self.size] = 0
        self.size = m
        del self.edge_log[n_log:]
        res.untangle_flips = untangled
        self._codes = None
        self.dirty = True

    def _untangle(self, res: "RepairResult", scanned: tuple, radius=None, store_extra: float = -1.0):
        """Remove inverted tetrahedra by flips whose new tetrahedra are all positive (a sliver of four
        nearly co-circular points can pass through flat between two checks: then the 3-2 flip on its edge
        of degree 3, or a 2-3 flip with a neighbour, takes it out). `scanned`: the full scan that found
        them. Returns the scan after the flips when none is left (scan's (inv, bad, stored)), else None."""
        for _ in range(8):
            inv = scanned[0]
            if not len(inv):
                return scanned
            status = self._run_loop(fk.untangle_kernel, inv.astype(np.int32), {})
            made = int(self._state[fk.S_UNTANGLED])
            res.untangle_flips += made
            if status != fk.ST_DONE or not made:
                return None
            scanned = self.scan(radius, store_extra, only_new=True)  # same points: only the flips' tetrahedra
        return None if len(scanned[0]) else scanned

    def repair(self, points: np.ndarray, max_flips: int = 20000, max_halvings: int = 8, max_substeps: int = 32,
               verify: bool = False, radius: np.ndarray | None = None, store_extra: float = -1.0) -> RepairResult:
        """Move the vertices to `points` (same count) and restore the Delaunay property by flips.

        A thin tetrahedron (a sliver of four nearly coplanar sheet particles) can turn over within one
        check interval. Moving the points along the straight path in smaller steps, a Delaunay sliver
        becomes non-Delaunay (its circumsphere swallows a neighbour) before it flattens, so the flips come
        first: when some tetrahedron would be inverted at the end of a step and the untangle flips cannot
        take it out, those flips are undone and the step tried is halved (up to `max_halvings` times in a row),
        then doubled again after each successful step; `max_substeps` bounds the sub-steps of one repair
        (60 synthetic repairs of large motion needed at most 28, the preset's at most 7).
        (Before session 9 the halvings were counted over the whole path and the failed untangle flips
        kept: about one repair in 15 on the sphere_bow preset failed as 'inverted' and rebuilt.)
        On failure (result.ok False) the triangulation is left in an unspecified state: rebuild it.

        radius, store_extra: also return the stored facets of `scan` at the end (result.stored).
        verify: run `validate` at the end (tests). Not needed by construction: every facet was tested at
        the target positions (untouched ones in the first pass, new ones from the queue), new tetrahedra
        are strictly positive, and flips keep the complex a degree-1 cover of the fixed far-point hull
        (they replace tetrahedra by others with the same boundary), so positive tetrahedra tile the hull
        exactly once."""
        t0 = time.perf_counter()
        res = RepairResult(ok=False)
        start = self.points.copy()
        target = np.asarray(points, np.float64)
        s, step, halvings, steps, run = 0.0, 1.0, 0, 0, 0
        while s < 1.0:
            s1 = min(1.0, s + step)
            self.points = target if s1 >= 1.0 else start + s1 * (target - start)
            scanned = self.scan(radius, store_extra)
            if len(scanned[0]):
                # Untangle flips made at s1 that do not clear every inversion are undone: their tetrahedra
                # are positive at s1 but can be inverted at the shorter step tried next.
                before = self._snapshot(res)
                scanned = self._untangle(res, scanned, radius, store_extra)
                if scanned is None:
                    self._restore(before, res)
                    self.points = start + s * (target - start) if s > 0 else start
                    halvings += 1
                    run += 1
                    step = 0.5 * (s1 - s)  # of the step tried: a step clamped at the end would repeat it
                    if run > max_halvings or steps + halvings >= max_substeps:
                        res.reason = "inverted"
                        break
                    continue
            run = 0
            _, bad, stored = scanned
            steps += 1
            why = self._lawson(res, bad, max_flips)
            if why:
                res.reason = why
                break
            s, step = s1, min(1.0, 2.0 * step)
        res.steps, res.halvings = steps, halvings
        res.wall_s["flips"] = time.perf_counter() - t0
        if res.reason:
            return res
        if radius is not None:
            res.stored = stored if not self.dirty else self.scan(radius, store_extra, only_new=True)[2]
        if verify:
            t2 = time.perf_counter()
            problem = self.validate()
            res.wall_s["verify"] = time.perf_counter() - t2
            if problem:
                res.reason = "invalid: " + problem
                return res
        res.ok = True
        return res

    def _lawson(self, res: RepairResult, bad: tuple[np.ndarray, np.ndarray], max_flips: int) -> str:
        """Flip until every facet is locally Delaunay at the current points (all tetrahedra positive),
        starting from the violated faces `bad` of a full pass (flip_kernels.lawson_kernel). Returns '' or
        why it could not."""
        res.violated = max(res.violated, len(bad[0]))
        faces = (4 * np.asarray(bad[0], np.int64) + np.asarray(bad[1], np.int64)).astype(np.int32)
        status = self._run_loop(fk.lawson_kernel, faces,
                                {fk.S_PROGRESS: 1, fk.S_MAX_FLIPS: max_flips,
                                 fk.S_FLIPS: res.flips, fk.S_F23: res.flips23, fk.S_F32: res.flips32,
                                 fk.S_F44: res.flips44})
        st = self._state
        res.flips, res.flips23, res.flips32, res.flips44 = (int(st[i]) for i in (fk.S_FLIPS, fk.S_F23, fk.S_F32, fk.S_F44))
        return "" if status == fk.ST_DONE else fk.STATUS_REASON[status]

    def validate(self) -> str:
        """'' when this is the Delaunay triangulation of its points, else what is wrong."""
        self.compact()
        t = np.arange(self.size)
        back = self.nbr[self.nbr]  # (t, 4, 4): the neighbours' neighbours
        if not (back == t[:, None, None]).any(axis=2).all():
            return "face adjacency not symmetric"
        if len(self.inverted()):
            return "inverted tetrahedron"
        _, _, abc, d, e = self.facets()
        if self.violated(abc, d, e).any():
            return "facet not locally Delaunay"
        # Positive tetrahedra, locally convex hull and closed adjacency still allow a mesh that covers some
        # region twice; then its volume exceeds the convex hull's.
        from scipy.spatial import ConvexHull

        fin = self.tets[(self.tets != self.inf).all(axis=1)]
        p = self.points[fin]
        vol = np.einsum("ij,ij->i", np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), p[:, 3] - p[:, 0]).sum() / 6.0
        hull = ConvexHull(self.points).volume
        if abs(vol - hull) > 1e-9 * hull:
            return f"volume {vol:.9g} != convex hull {hull:.9g}"
        return ""

    # -- output ----------------------------------------------------------------------------------

    def counts(self) -> tuple[int, int]:
        """(finite tetrahedra, INF tetrahedra = hull facets). No flip involves INF, so the hull count is
        the one the complex was made with."""
        return int(self.alive[:self.size].sum()) - self.hull_count, self.hull_count

    def finite(self) -> tuple[np.ndarray, np.ndarray, tuple[np.ndarray, np.ndarray]]:
        """(tets (t, 4) int32, neighbors (t, 4) int32 with -1 on the hull, face_pairs) of the finite part,
        in the conventions of `delaunay.ExtendedComplex`."""
        live = np.nonzero(self.alive[:self.size])[0]
        tets = self.tets[live]
        fin = (tets != self.inf).all(axis=1)
        remap = np.full(self.size, -1, np.int64)
        remap[live[fin]] = np.arange(fin.sum())
        nb = self.nbr[live[fin]]
        nb = remap[nb]  # INF tetrahedra map to -1
        ft = tets[fin].astype(np.int32)
        tt, kk = np.nonzero(nb >= 0)
        other = nb[tt, kk]
        once = tt < other
        tt, kk, other = tt[once], kk[once], other[once]
        ko = np.argmax(nb[other] == tt[:, None], axis=1)
        pairs = (4 * tt + kk, 4 * other + ko)
        return ft, nb.astype(np.int32), pairs


__all__ = ["FlipTriangulation", "RepairResult", "insphere_sign", "orient_sign"]
