"""Local flip repair of a slightly stale extended complex (host, float64 with an exact fallback).

When the device check flags, the particles have moved a little since the last triangulation. Instead of
triangulating again, `FlipTriangulation.repair(points)` restores the Delaunay property by Lawson flips:

1. one full pass (`scan`, a Warp kernel on the simulation's device) finds every facet that is not locally Delaunay at the
   new positions and every tetrahedron that turned over;
2. turned-over tetrahedra (slivers of four nearly co-circular sheet particles pass through flat quickly)
   are taken out by a 3-2 flip on one of their edges of degree 3 or a 2-3 flip with a neighbour, when all
   new tetrahedra are positive (`_untangle`); if that fails the points are moved along the straight path
   in halved steps, so that the Delaunay flips come before the inversion (a Delaunay tetrahedron becomes
   non-Delaunay before it flattens unless it is exactly co-circular);
3. a queue flips the violated facets: 2-3 when the two tetrahedra's union is convex across the facet
   (all three new tetrahedra strictly positive), 3-2 when an edge of the facet has degree 3 and both new
   tetrahedra are positive; each flip queues the faces on the boundary of its cavity;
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
binary fractions). An exact zero is a tie: a co-spherical facet is not violated (either diagonal is
Delaunay), a zero orientation makes a flip invalid (degenerate).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from fractions import Fraction

import numpy as np
import warp as wp

wp.set_module_options({"enable_backward": False})

FACE_IN = np.array([[3, 2, 1], [2, 3, 0], [3, 1, 0], [1, 2, 0]])
"Face opposite vertex k of a positive tetrahedron, ordered so that orient(face, v_k) > 0."

ORIENT_ERR = 1e-13
"Relative error bound of the float64 orientation, times its permanent (Shewchuk's ~1.6e-15, x60)."
INSPHERE_ERR = 2e-13
"Relative error bound of the float64 insphere determinant, times its permanent (Shewchuk's ~3.6e-15, x55)."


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
# The full pass as a (CPU) Warp kernel: compiled, ~10x faster than the numpy version


@wp.func
def _orient_w(a: wp.vec3d, b: wp.vec3d, c: wp.vec3d, d: wp.vec3d):
    """+1 / -1, or 2 when within the float64 error bound (the host decides exactly)."""
    u = b - a
    v = c - a
    w = d - a
    m1 = v[1] * w[2]
    m2 = v[2] * w[1]
    m3 = v[0] * w[2]
    m4 = v[2] * w[0]
    m5 = v[0] * w[1]
    m6 = v[1] * w[0]
    det = u[0] * (m1 - m2) - u[1] * (m3 - m4) + u[2] * (m5 - m6)
    perm = (wp.abs(u[0]) * (wp.abs(m1) + wp.abs(m2)) + wp.abs(u[1]) * (wp.abs(m3) + wp.abs(m4))
            + wp.abs(u[2]) * (wp.abs(m5) + wp.abs(m6)))
    if wp.abs(det) <= wp.float64(ORIENT_ERR) * perm:
        return 2
    if det > wp.float64(0.0):
        return 1
    return -1


@wp.func
def _det3p(p: wp.vec3d, q: wp.vec3d, r: wp.vec3d):
    """(det [p; q; r], its permanent of absolute values)."""
    qr = q[0] * r[1] - r[0] * q[1]
    pr = p[0] * r[1] - r[0] * p[1]
    pq = p[0] * q[1] - q[0] * p[1]
    qr_p = wp.abs(q[0] * r[1]) + wp.abs(r[0] * q[1])
    pr_p = wp.abs(p[0] * r[1]) + wp.abs(r[0] * p[1])
    pq_p = wp.abs(p[0] * q[1]) + wp.abs(q[0] * p[1])
    return wp.vec2d(p[2] * qr - q[2] * pr + r[2] * pq, wp.abs(p[2]) * qr_p + wp.abs(q[2]) * pr_p + wp.abs(r[2]) * pq_p)


@wp.func
def _insphere_w(a: wp.vec3d, b: wp.vec3d, c: wp.vec3d, d: wp.vec3d, e: wp.vec3d):
    """Sign of the insphere determinant (as insphere_sign), or 2 within the error bound."""
    va = a - e
    vb = b - e
    vc = c - e
    vd = d - e
    la = wp.dot(va, va)
    lb = wp.dot(vb, vb)
    lc = wp.dot(vc, vc)
    ld = wp.dot(vd, vd)
    bcd = _det3p(vb, vc, vd)
    acd = _det3p(va, vc, vd)
    abd = _det3p(va, vb, vd)
    abc = _det3p(va, vb, vc)
    det = -la * bcd[0] + lb * acd[0] - lc * abd[0] + ld * abc[0]
    perm = la * bcd[1] + lb * acd[1] + lc * abd[1] + ld * abc[1]
    if wp.abs(det) <= wp.float64(INSPHERE_ERR) * perm:
        return 2
    if det > wp.float64(0.0):
        return 1
    return -1


@wp.kernel
def scan_kernel(ids: wp.array(dtype=wp.int32), tets: wp.array2d(dtype=wp.int32), nbr: wp.array2d(dtype=wp.int32),
                alive: wp.array(dtype=wp.int32), face_in: wp.array2d(dtype=wp.int32),
                p: wp.array(dtype=wp.vec3d), inf: int, n: int, radius: wp.array(dtype=wp.float64),
                store_extra: wp.float64,
                face_out: wp.array2d(dtype=wp.int32), tet_out: wp.array(dtype=wp.int32)):
    """Per tetrahedron: tet_out = 0 positive, 1 not, 2 uncertain (finite ones). Per face (once, from the
    lower tetrahedron id): face_out bit 0 violated, bit 1 uncertain (host decides), bit 2 stored facet
    (d, e particles with |x_d - x_e| < r_d + r_e + store_extra; store_extra < 0: none). One thread per
    tetrahedron id in `ids` (all of them, or those a flip pass touched)."""
    t = ids[wp.tid()]
    if alive[t] == 0:
        return
    v0 = tets[t, 0]
    v1 = tets[t, 1]
    v2 = tets[t, 2]
    v3 = tets[t, 3]
    if v0 != inf and v1 != inf and v2 != inf and v3 != inf:
        o = _orient_w(p[v0], p[v1], p[v2], p[v3])
        if o == 2:
            tet_out[t] = 2
        elif o < 0:
            tet_out[t] = 1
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
                    # rotate so that INF is last: (a, b, INF); violated when e is beyond hull facet (a, d, b)
                    a = ia
                    b = ib
                    if ia == inf:
                        a = ib
                        b = ic
                    elif ib == inf:
                        a = ic
                        b = ia
                    o = _orient_w(p[a], p[d], p[b], p[e])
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
                        if wp.dot(de, de) < reach * reach:
                            code = code | 4
            face_out[t, k] = code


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
        self._pl = _PointRows(self._points)  # plain floats for the scalar predicates of the flip loop

    def __init__(self, points: np.ndarray, tets: np.ndarray, particle_count: int):
        self.points = np.asarray(points, np.float64)
        self.particle_count = int(particle_count)
        self.inf = len(self.points)
        tets = np.asarray(tets, np.int64).copy()
        neg = orient_sign(*(self.points[tets[:, k]] for k in range(4))) < 0
        tets[neg, 0], tets[neg, 1] = tets[neg, 1].copy(), tets[neg, 0].copy()  # TetGen's are positive already
        from .delaunay import face_neighbors

        nb = face_neighbors(tets.astype(np.int32)).astype(np.int64)
        t, k = np.nonzero(nb < 0)
        hull = tets[t[:, None], FACE_IN[k]]  # orient(hull facet, interior vertex) > 0
        # INF tetrahedron (f1, f0, f2, INF): the hull facet reversed, so INF sits on its outer side.
        inf_tets = np.column_stack([hull[:, 1], hull[:, 0], hull[:, 2], np.full(len(hull), self.inf)])
        all_tets = np.concatenate([tets, inf_tets])
        self.hull_count = len(inf_tets)
        self.nbr = face_neighbors(all_tets.astype(np.int32)).astype(np.int64)
        if (self.nbr < 0).any():
            raise ValueError("the triangulation's hull is not closed")
        self.tets = all_tets
        self.alive = np.ones(len(all_tets), bool)
        self.size = len(all_tets)
        self.edge_log: list[tuple[int, int, int]] = []
        "Edges the flips made (+1, i, j) and removed (-1, i, j), in order (the caller clears it)."
        self.last_outer: list[tuple[int, int]] = []
        self.dirty = True  # changed since the last scan
        self._face_in = None
        self.device = "cpu"
        """Where `scan`'s kernel runs; the finder sets the simulation's device (on a GPU the pass over every
        tetrahedron costs a few megabytes each way instead of milliseconds of one CPU core)."""
        self._exact_cache: dict = {}
        self._codes = None
        "(size, ids of the tetrahedra with a code, their face codes, their tet codes, store_extra) of the last\n        full scan, for `scan(only_new=True)`."

    @classmethod
    def from_complex(cls, cx) -> "FlipTriangulation":
        return cls(cx.points, cx.tets, cx.particle_count)

    # -- storage -------------------------------------------------------------------------------

    def _grow(self, extra: int) -> None:
        need = self.size + extra
        if need <= len(self.tets):
            return
        cap = max(need, int(1.5 * len(self.tets)) + 16)
        for name, fill in (("tets", 0), ("nbr", -1)):
            old = getattr(self, name)
            new = np.full((cap, 4), fill, np.int64)
            new[:len(old)] = old
            setattr(self, name, new)
        alive = np.zeros(cap, bool)
        alive[:len(self.alive)] = self.alive
        self.alive = alive

    def _ext_points(self) -> np.ndarray:
        """Points with a dummy row for INF (so index arrays can include it; its values are never used)."""
        return np.concatenate([self.points, np.zeros((1, 3))])

    def compact(self) -> None:
        keep = np.nonzero(self.alive[:self.size])[0]
        remap = np.full(self.size, -1, np.int64)
        remap[keep] = np.arange(len(keep))
        self.tets = self.tets[keep]
        nb = self.nbr[keep]
        self.nbr = np.where(nb >= 0, remap[np.maximum(nb, 0)], -1)
        self.alive = np.ones(len(keep), bool)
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
            new = np.arange(base[0], m)[self.alive[base[0]:m]]
            around = self.nbr[new].ravel()
            ids = np.unique(np.concatenate([new, around[(around >= 0) & (around < base[0])]]))
            ids = ids[self.alive[ids]]
        else:
            ids = np.arange(m)
        tets = wp.array(self.tets[:m].astype(np.int32), dtype=wp.int32, device=dev)
        nbr = wp.array(self.nbr[:m].astype(np.int32), dtype=wp.int32, device=dev)
        alive = wp.array(self.alive[:m].astype(np.int32), dtype=wp.int32, device=dev)
        pts = wp.array(np.concatenate([self._points, np.zeros((1, 3))]), dtype=wp.vec3d, device=dev)
        rad = np.zeros(1) if radius is None else np.asarray(radius, np.float64)
        face = wp.zeros((m, 4), dtype=wp.int32, device=dev)
        tet = wp.zeros(m, dtype=wp.int32, device=dev)
        if self._face_in is None:
            self._face_in = wp.array(FACE_IN.astype(np.int32), dtype=wp.int32, device=dev)
        if len(ids):
            wp.launch(scan_kernel, dim=len(ids), device=dev,
                      inputs=[wp.array(ids.astype(np.int32), dtype=wp.int32, device=dev), tets, nbr, alive,
                              self._face_in, pts, self.inf, self.particle_count,
                              wp.array(rad, dtype=wp.float64, device=dev), wp.float64(extra)], outputs=[face, tet])
        face, tet = face.numpy(), tet.numpy()
        # Only the few tetrahedra with a code matter: keep them as (sorted ids, their codes), so that the
        # passes below, and an only_new scan's merge, touch those rather than all m.
        if base is not None:  # the untouched tetrahedra keep the codes of the full scan (dead ones: none)
            _, hit0, face0, tet0, _ = base
            keep = self.alive[hit0] & ~np.isin(hit0, ids)
            coded = ids[(tet[ids] != 0) | face[ids].any(axis=1)]
            hit = np.concatenate([hit0[keep], coded])
            order = np.argsort(hit, kind="stable")
            hit = hit[order]
            face = np.concatenate([face0[keep], face[coded]])[order]
            tet = np.concatenate([tet0[keep], tet[coded]])[order]
        else:
            hit = np.flatnonzero((tet != 0) | face.any(axis=1))
            face, tet = face[hit], tet[hit]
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
            ft, fk = np.nonzero(face & 4)
            ft = hit[ft]
            d = self.tets[ft, fk]
            nb = self.nbr[ft, fk]
            e = self.tets[nb].sum(axis=1) - self.tets[ft].sum(axis=1) + d
            abc = self.tets[ft[:, None], FACE_IN[fk]]
            stored = np.column_stack([abc, d, e]).astype(np.int32)
        self.dirty = False
        return np.array(sorted(inv), np.int64), (bt, bk), stored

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

    def _replace(self, old: list[int], new: list[tuple]) -> list[int]:
        """Replace tetrahedra `old` by `new` (vertex tuples covering the same region) and relink faces;
        [] (nothing changed) when the new faces do not close up with the old boundary."""
        olds = set(old)
        outer = {}
        for t in old:
            row = self.tets[t].tolist()
            for k in range(4):
                nb = int(self.nbr[t, k])
                if nb not in olds:
                    outer[tuple(sorted(row[i] for i in FACE_IN[k]))] = nb
        links, inner = [], {}
        for j, tet in enumerate(new):
            for k in range(4):
                key = tuple(sorted(tet[i] for i in FACE_IN[k]))
                if key in outer:
                    links.append((j, k, outer.pop(key)))
                elif key in inner:
                    links.append((j, k, inner.pop(key)))
                else:
                    inner[key] = (j, k)
        if outer or inner:
            return []  # e.g. a 2-3 flip next to an edge of degree 3: it would duplicate a tetrahedron
        self._grow(len(new))
        ids = list(range(self.size, self.size + len(new)))
        self.size += len(new)
        self.dirty = True
        self.alive[old] = False
        for tid, tet in zip(ids, new):
            self.tets[tid] = tet
            self.alive[tid] = True
        self.last_outer = []  # faces of the new tetrahedra on the cavity's boundary: the ones to test next
        for j, k, other in links:
            tid = ids[j]
            if isinstance(other, tuple):  # a face between two new tetrahedra
                jo, ko = other
                self.nbr[tid, k] = ids[jo]
                self.nbr[ids[jo], ko] = tid
            else:
                self.last_outer.append((tid, k))
                self.nbr[tid, k] = other
                key = set(new[j][i] for i in FACE_IN[k])
                kk = next(i for i, w in enumerate(self.tets[other].tolist()) if w not in key)
                self.nbr[other, kk] = tid
        return ids

    def _edge_star(self, t: int, u: int, v: int, limit: int = 4) -> list[int]:
        """Tetrahedra around edge uv, starting at t (which contains it), in order; [] beyond `limit`."""
        tet = [int(w) for w in self.tets[t]]
        p, q = (w for w in tet if w != u and w != v)
        star, cur = [t], t
        while True:
            nxt = int(self.nbr[cur, tet.index(p)])
            if nxt == t:
                return star
            if len(star) >= limit:
                return []
            star.append(nxt)
            tet = [int(w) for w in self.tets[nxt]]
            r = next(w for w in tet if w not in (u, v, q))
            p, q, cur = q, r, nxt

    def _flip23(self, t: int, k: int) -> list[int]:
        """2-3 flip of facet k of t if every new finite tetrahedron is positive: new ids, or []."""
        nb = int(self.nbr[t, k])
        tet_t = [int(v) for v in self.tets[t]]
        d = tet_t[k]
        e = int(self.tets[nb].sum() - self.tets[t].sum() + d)
        if self.inf in tet_t or self.inf == e:
            return []  # no flips with INF (the hull stays as the far points make it)
        # Replace each facet vertex of t by e in turn (keeps the orientation of the faces it keeps).
        new = [tuple(e if q == w else q for q in tet_t) for w in tet_t if w != d]
        if all(self._positive(n) for n in new):
            ids = self._replace([t, nb], new)
            if ids:
                self.edge_log.append((1, d, e))
            return ids
        return []

    def _flip32(self, t: int, u: int, v: int) -> list[int]:
        """3-2 flip removing edge uv of t if it has degree 3 and both new tetrahedra are valid: ids, or []."""
        star = self._edge_star(t, u, v, limit=3)
        if len(star) != 3:
            return []
        tet_t = [int(w) for w in self.tets[t]]
        link = set()
        for x in star:
            link.update(int(w) for w in self.tets[x] if w != u and w != v)
        r = next(w for w in link if w not in tet_t)
        if self.inf in link or self.inf in (u, v):
            return []  # no flips with INF (the hull stays as the far points make it)
        new = [tuple(r if q == u else q for q in tet_t), tuple(r if q == v else q for q in tet_t)]
        if all(self._positive(n) for n in new):
            ids = self._replace(star, new)
            if ids:
                self.edge_log.append((-1, u, v))
            return ids
        return []

    def _try_flip(self, t: int, k: int) -> tuple[str, list[int]]:
        """Flip the violated facet k of t if possible: ('23' | '32', new ids) or ('hull' | 'stuck' |
        'degenerate', [])."""
        nb = int(self.nbr[t, k])
        tet_t = [int(v) for v in self.tets[t]]
        d = tet_t[k]
        e = int(self.tets[nb].sum() - self.tets[t].sum() + d)
        face = [v for v in tet_t if v != d]
        if self.inf in face:
            # The hull is not convex any more: some particle left the far points' hull. Hull flips are
            # not local (a nearly flat hull face can fold over itself unseen), so: rebuild.
            return "hull", []
        # An edge of the facet with degree 3 (third tetrahedron uvde): the 2-3 flip would duplicate that
        # tetrahedron, the 3-2 flip removing the edge is the move.
        deg3 = []
        for u, v in ((face[0], face[1]), (face[1], face[2]), (face[2], face[0])):
            star = self._edge_star(t, u, v, limit=3)
            if len(star) == 3 and nb in star:
                deg3.append((u, v))
        if not deg3:
            ids = self._flip23(t, k)
            if ids:
                return "23", ids
        for u, v in deg3:
            ids = self._flip32(t, u, v)
            if ids:
                return "32", ids
        new = [tuple(e if q == w else q for q in tet_t) for w in face]
        flat = [w for w, n in zip(face, new) if self._orient0(n)]
        for w in flat:
            ids = self._flip44(t, d, e, [q for q in face if q != w])
            if ids:
                return "44", ids
        return ("degenerate" if flat else "stuck"), []

    def _flip44(self, t: int, d: int, e: int, uv: list[int]) -> list[int]:
        """4-4 flip: d, e and the facet's edge uv are coplanar, so the 2-3 flip of the facet would make the
        flat tetrahedron uvde. When uv has degree 4 (ring d, c, e, z), its four tetrahedra are replaced by
        the four around de: the 2-2 flip of the planar quad u-d-v-e, with c and z off the plane. The new
        ones are those of t and of the other tetrahedron of the ring that holds d, with u, then v, replaced
        by e (each keeps a face and its side); all must be positive. Ids, or []."""
        u, v = uv
        star = self._edge_star(t, u, v, limit=4)
        if len(star) != 4:
            return []
        link = set()
        for x in star:
            link.update(int(w) for w in self.tets[x] if w != u and w != v)
        if self.inf in link or len(link) != 4:
            return []
        other = [x for x in star if x != t and d in self.tets[x].tolist()]
        if len(other) != 1:
            return []
        new = [tuple(e if q == w else q for q in [int(y) for y in self.tets[x]]) for x in (t, other[0]) for w in (u, v)]
        if not all(self._positive(n) for n in new):
            return []
        ids = self._replace(star, new)
        if ids:
            self.edge_log += [(1, d, e), (-1, u, v)]
            # Unlike a 2-3 or 3-2 flip, the faces between the new tetrahedra need not be Delaunay: test them too.
            self.last_outer += [(i, k) for i in ids for k in range(4) if int(self.nbr[i, k]) in ids]
        return ids

    def _untangle(self, res: "RepairResult", scanned: tuple, radius=None, store_extra: float = -1.0):
        """Remove inverted tetrahedra by flips whose new tetrahedra are all positive (a sliver of four
        nearly co-circular points can pass through flat between two checks: then the 3-2 flip on its edge
        of degree 3, or a 2-3 flip with a neighbour, takes it out). `scanned`: the full scan that found
        them. Returns the scan after the flips when none is left (scan's (inv, bad, stored)), else None."""
        for _ in range(8):
            inv = scanned[0]
            if not len(inv):
                return scanned
            progress = False
            for t in inv.tolist():
                if not self.alive[t] or self._positive(self.tets[t].tolist()):
                    continue
                tet = [int(w) for w in self.tets[t]]
                ids = []
                for i in range(4):
                    for j in range(i + 1, 4):
                        ids = self._flip32(t, tet[i], tet[j])
                        if ids:
                            break
                    if ids:
                        break
                for k in range(4) if not ids else ():
                    ids = self._flip23(t, k)
                    if ids:
                        break
                if ids:
                    progress = True
                    res.untangle_flips += 1
            if not progress:
                return None
            scanned = self.scan(radius, store_extra)
        return None if len(scanned[0]) else scanned

    def _orient0(self, tet) -> bool:
        P = self._pl
        return orient1(P[tet[0]], P[tet[1]], P[tet[2]], P[tet[3]]) == 0

    # -- repair ----------------------------------------------------------------------------------

    def repair(self, points: np.ndarray, max_flips: int = 20000, max_halvings: int = 8,
               verify: bool = False, radius: np.ndarray | None = None, store_extra: float = -1.0) -> RepairResult:
        """Move the vertices to `points` (same count) and restore the Delaunay property by flips.

        A thin tetrahedron (a sliver of four nearly coplanar sheet particles) can turn over within one
        check interval. Moving the points along the straight path in smaller steps, a Delaunay sliver
        becomes non-Delaunay (its circumsphere swallows a neighbour) before it flattens, so the flips come
        first: when some tetrahedron would be inverted at the target, the step is halved (up to
        `max_halvings` times), then doubled again after each successful step.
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
        s, step, halvings, steps = 0.0, 1.0, 0, 0
        while s < 1.0:
            s1 = min(1.0, s + step)
            self.points = target if s1 >= 1.0 else start + s1 * (target - start)
            scanned = self.scan(radius, store_extra)
            if len(scanned[0]):
                scanned = self._untangle(res, scanned, radius, store_extra)
                if scanned is None:
                    self.points = start + s * (target - start) if s > 0 else start
                    halvings += 1
                    step *= 0.5
                    if halvings > max_halvings:
                        res.reason = "inverted"
                        break
                    continue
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
        starting from the violated faces `bad` of a full pass. Returns '' or why it could not."""
        res.violated = max(res.violated, len(bad[0]))
        queue = list(zip(bad[0].tolist(), bad[1].tolist()))
        waiting: list[tuple[int, int]] = []
        progress = True
        why_stuck = "unflippable"
        while queue or (waiting and progress):
            if not queue:  # retry the facets that could not flip, now that others did
                queue, waiting, progress = waiting, [], False
            ti, ki = queue.pop()
            if not self.alive[ti] or not self._facet_violated(ti, ki):
                continue
            kind, ids = self._try_flip(ti, ki)
            if kind == "hull":
                return "hull"
            if not ids:
                waiting.append((ti, ki))
                if kind == "degenerate":
                    why_stuck = "degenerate"
                continue
            progress = True
            res.flips += 1
            res.flips23 += kind == "23"
            res.flips32 += kind == "32"
            res.flips44 += kind == "44"
            if res.flips > max_flips:
                return "budget"
            # The faces between new tetrahedra are Delaunay (of five points in convex position exactly one
            # of the two triangulations is, and the old one was not); test the cavity's boundary.
            queue.extend(self.last_outer)
        if any(self.alive[ti] and self._facet_violated(ti, ki) for ti, ki in waiting):
            return why_stuck
        return ""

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
