"""Floe outlines: polygon container, orientation normalisation and validation.

All coordinates are in metres.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import MeshError

# Relative tolerance for "zero" in orientation / area tests, scaled by the outline size.
_REL_TOL = 1e-12
# Upper bound on segment pairs tested at once (memory of the O(n^2) crossing test).
_PAIR_CHUNK = 4_000_000


def signed_area(ring: np.ndarray) -> float:
    """Shoelace signed area [m^2] of a closed polygon (positive = counter-clockwise)."""
    x, y = ring[:, 0], ring[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))


def _as_ring(values, name: str) -> np.ndarray:
    ring = np.array(values, dtype=np.float64, copy=True)
    if ring.ndim != 2 or ring.shape[1] != 2:
        raise MeshError(f"{name} must be an (n, 2) array of vertices, got shape {ring.shape}")
    # Accept explicitly closed polygons (last vertex repeating the first).
    if len(ring) > 3 and np.array_equal(ring[0], ring[-1]):
        ring = ring[:-1]
    return ring


def _oriented(ring: np.ndarray, ccw: bool) -> np.ndarray:
    area = signed_area(ring) if len(ring) >= 3 and np.isfinite(ring).all() else 0.0
    if area != 0.0 and (area > 0.0) != ccw:
        ring = ring[::-1].copy()
    ring.setflags(write=False)
    return ring


@dataclass(frozen=True, eq=False)
class Outline:
    """Floe outline: an exterior polygon with optional polygonal holes [m].

    Vertices are normalised on construction: a repeated closing vertex is dropped,
    the exterior is made counter-clockwise and holes clockwise.
    """

    exterior: np.ndarray
    holes: tuple[np.ndarray, ...] = ()

    def __post_init__(self) -> None:
        object.__setattr__(self, "exterior", _oriented(_as_ring(self.exterior, "exterior"), ccw=True))
        holes = tuple(
            _oriented(_as_ring(h, f"hole {k}"), ccw=False) for k, h in enumerate(self.holes)
        )
        object.__setattr__(self, "holes", holes)

    @property
    def rings(self) -> tuple[np.ndarray, ...]:
        """Exterior followed by the holes."""
        return (self.exterior, *self.holes)

    @property
    def area(self) -> float:
        """Floe area [m^2]: exterior area minus hole areas."""
        return abs(signed_area(self.exterior)) - sum(abs(signed_area(h)) for h in self.holes)


def rectangle_outline(width: float, height: float, origin=(0.0, 0.0)) -> Outline:
    """Axis-aligned rectangle of `width` x `height` [m] with its lower-left corner at `origin` [m]."""
    x0, y0 = float(origin[0]), float(origin[1])
    return Outline(
        np.array([[x0, y0], [x0 + width, y0], [x0 + width, y0 + height], [x0, y0 + height]])
    )


# --------------------------------------------------------------------------- geometry tests


def _cross(o: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """z-component of (a - o) x (b - o), broadcasting over leading axes."""
    return (a[..., 0] - o[..., 0]) * (b[..., 1] - o[..., 1]) - (a[..., 1] - o[..., 1]) * (
        b[..., 0] - o[..., 0]
    )


def segments_cross(a0, a1, b0, b1) -> np.ndarray:
    """Proper crossing of segments a0a1 and b0b1: each one's ends strictly on either side of the other's line
    (touching does not count), broadcasting over leading axes."""
    return ((np.sign(_cross(b0, b1, a0)) * np.sign(_cross(b0, b1, a1)) < 0)
            & (np.sign(_cross(a0, a1, b0)) * np.sign(_cross(a0, a1, b1)) < 0))


def _on_segment(p, a, b, tol) -> np.ndarray:
    """p lies within the bounding box of segment ab (used once p is known to be collinear)."""
    lo, hi = np.minimum(a, b) - tol, np.maximum(a, b) + tol
    return ((p >= lo) & (p <= hi)).all(axis=-1)


def _segments_touch(a0, a1, b0, b1, tol_area, tol_len) -> np.ndarray:
    """Closed-segment intersection test (touching counts), broadcasting over leading axes."""
    d1 = _cross(b0, b1, a0)
    d2 = _cross(b0, b1, a1)
    d3 = _cross(a0, a1, b0)
    d4 = _cross(a0, a1, b1)
    s1, s2, s3, s4 = (np.where(np.abs(d) <= tol_area, 0, np.sign(d)) for d in (d1, d2, d3, d4))
    proper = (s1 * s2 < 0) & (s3 * s4 < 0)
    touch = (
        ((s1 == 0) & _on_segment(a0, b0, b1, tol_len))
        | ((s2 == 0) & _on_segment(a1, b0, b1, tol_len))
        | ((s3 == 0) & _on_segment(b0, a0, a1, tol_len))
        | ((s4 == 0) & _on_segment(b1, a0, a1, tol_len))
    )
    return proper | touch


def _first_crossing(ring_a, ring_b, same_ring: bool, tol_area, tol_len):
    """First pair (i, j) of edges of ring_a and ring_b that intersect, or None.

    For a ring against itself, edges sharing a vertex are skipped here (they are checked
    for back-tracking separately).
    """
    a0, a1 = ring_a, np.roll(ring_a, -1, axis=0)
    b0, b1 = ring_b, np.roll(ring_b, -1, axis=0)
    na, nb = len(a0), len(b0)
    rows = max(1, _PAIR_CHUNK // max(nb, 1))
    for start in range(0, na, rows):
        i = np.arange(start, min(na, start + rows))[:, None]
        j = np.arange(nb)[None, :]
        hit = _segments_touch(a0[i], a1[i], b0[j], b1[j], tol_area, tol_len)
        if same_ring:
            adjacent = (np.abs(i - j) <= 1) | (np.abs(i - j) == na - 1)
            hit &= (j > i) & ~adjacent
        if hit.any():
            ii, jj = np.argwhere(hit)[0]
            return int(i[ii, 0]), int(jj)
    return None


def _point_in_polygon(points: np.ndarray, ring: np.ndarray) -> np.ndarray:
    """Even-odd ray-casting point-in-polygon test for (m, 2) points."""
    x, y = points[:, 0:1], points[:, 1:2]
    a, b = ring[None, :, :], np.roll(ring, -1, axis=0)[None, :, :]
    straddle = (a[..., 1] > y) != (b[..., 1] > y)
    with np.errstate(divide="ignore", invalid="ignore"):
        x_cross = a[..., 0] + (y - a[..., 1]) * (b[..., 0] - a[..., 0]) / (b[..., 1] - a[..., 1])
    return (straddle & (x < x_cross)).sum(axis=1) % 2 == 1


def _fmt(p) -> str:
    return "(" + ", ".join(f"{v:.6g}" for v in np.asarray(p, dtype=float)) + ")"


def _edge(ring, i) -> str:
    return f"edge {i} {_fmt(ring[i])}->{_fmt(ring[(i + 1) % len(ring)])}"


def _check_ring(ring: np.ndarray, name: str, tol_area: float, tol_len: float) -> None:
    if len(ring) < 3:
        raise MeshError(f"{name} has fewer than 3 vertices ({len(ring)})")
    bad = ~np.isfinite(ring).all(axis=1)
    if bad.any():
        k = int(np.argmax(bad))
        raise MeshError(f"{name} has a non-finite vertex {k}: {_fmt(ring[k])}")
    edge = np.roll(ring, -1, axis=0) - ring
    length = np.hypot(edge[:, 0], edge[:, 1])
    if (length <= tol_len).any():
        k = int(np.argmax(length <= tol_len))
        raise MeshError(f"{name} has a zero-length {_edge(ring, k)} (repeated vertex)")
    hit = _first_crossing(ring, ring, True, tol_area, tol_len)
    if hit is not None:
        i, j = hit
        raise MeshError(f"{name} is self-intersecting: {_edge(ring, i)} crosses {_edge(ring, j)}")
    # After the crossing test: a symmetric bow-tie has zero signed area but is reported as crossing.
    area = signed_area(ring)
    if abs(area) <= tol_area:
        raise MeshError(f"{name} has zero area ({area:.6g} m^2)")
    # Consecutive edges that are collinear and point back on each other overlap (a spike).
    nxt = np.roll(edge, -1, axis=0)
    cross = edge[:, 0] * nxt[:, 1] - edge[:, 1] * nxt[:, 0]
    dot = (edge * nxt).sum(axis=1)
    spike = (np.abs(cross) <= tol_area) & (dot < 0)
    if spike.any():
        k = int(np.argmax(spike))
        raise MeshError(
            f"{name} is self-intersecting: {_edge(ring, k)} folds back onto the next edge"
        )


def validate_outline(outline: Outline) -> None:
    """Raise MeshError (one-line message) if the outline cannot be meshed.

    Checks: at least 3 vertices, finite coordinates, non-zero area, no self-intersection of
    the exterior or any hole, every hole strictly inside the exterior, holes not overlapping.
    """
    if not isinstance(outline, Outline):
        raise MeshError(f"expected an Outline, got {type(outline).__name__}")
    rings = outline.rings
    finite = [r for r in rings if len(r) and np.isfinite(r).all()]
    extent = max((float(np.ptp(r, axis=0).max()) for r in finite), default=1.0) or 1.0
    tol_len = _REL_TOL * extent
    tol_area = _REL_TOL * extent**2
    names = ["exterior"] + [f"hole {k}" for k in range(len(outline.holes))]
    for ring, name in zip(rings, names):
        _check_ring(ring, name, tol_area, tol_len)

    ext = outline.exterior
    for k, hole in enumerate(outline.holes):
        hit = _first_crossing(hole, ext, False, tol_area, tol_len)
        if hit is not None:
            raise MeshError(
                f"hole {k} is not strictly inside the exterior: its {_edge(hole, hit[0])} "
                f"touches exterior {_edge(ext, hit[1])}"
            )
        if not _point_in_polygon(hole[:1], ext)[0]:
            raise MeshError(
                f"hole {k} is not strictly inside the exterior: vertex {_fmt(hole[0])} is outside"
            )
    for k, hole_a in enumerate(outline.holes):
        for m in range(k + 1, len(outline.holes)):
            hole_b = outline.holes[m]
            hit = _first_crossing(hole_a, hole_b, False, tol_area, tol_len)
            inside = _point_in_polygon(hole_a[:1], hole_b)[0] or _point_in_polygon(hole_b[:1], hole_a)[0]
            if hit is not None or inside:
                where = (
                    f"hole {k} {_edge(hole_a, hit[0])} touches hole {m} {_edge(hole_b, hit[1])}"
                    if hit is not None
                    else "one lies inside the other"
                )
                raise MeshError(f"holes {k} and {m} overlap: {where}")
