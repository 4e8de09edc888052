"""Broken-ice fields: many floes, meshed one by one, with no bond between floes.

A generated field is a Voronoi tessellation of a rectangular domain (seeds uniform at random, optionally
relaxed by Lloyd iterations), each cell shrunk by the same distance from its neighbours so that neighbouring
floes keep a uniform gap. The gap is chosen (bisection) so that the floes cover the asked fraction of the
domain, the ice concentration. Cells are shrunk by intersecting their bisector half-planes moved inward
(scipy's HalfspaceIntersection), and each floe is meshed like a single sheet.

Lengths in metres, areas in square metres.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from scipy.optimize import linprog
from scipy.spatial import ConvexHull, Delaunay, HalfspaceIntersection, cKDTree

from .errors import MeshError
from .geometry import SheetMesh, mesh_from_arrays
from .outline import Outline, signed_area
from .triangulate import generate_mesh_arrays, morton_order, morton_reorder

# A floe narrower than this many mesh spacings (twice its inradius) carries no interior node, so it can
# neither bend nor break like ice; the generator drops such slivers (their area is made up by the others).
MIN_FLOE_WIDTH_SPACINGS = 4.0
# Default smallest gap between floes [mesh spacings]: boundary particles of neighbouring floes touch at a
# centre distance r_i + r_j, about one spacing; the margin keeps the initial field free of contact.
DEFAULT_GAP_SPACINGS = 1.5
# Bisection steps for the gap: 2^-60 of the largest inradius. (Triangle's refinement is not continuous in
# its input: outlines 1e-14 m apart can mesh to different node counts, so the gap's root finder is part of
# what makes a field reproducible; keep it.)
_BISECTION_STEPS = 60


@dataclass(frozen=True)
class FloeFieldSpec:
    """A generated broken-ice field.

    Domain: `width` x `height` [m] with its lower-left corner at `origin` [m]. `concentration`: ice area
    over domain area [-]. `mean_diameter`: the mean floe's area-equivalent diameter sqrt(4 A / pi) [m], which
    sets the number of floes. `relax`: Lloyd iterations of the seeds (0: Poisson-Voronoi floes, a broad size
    spread; more: rounder, more even floes). `seed`: random seed of the layout. `min_gap`: the smallest
    allowed gap between floes [m]. `min_width`: floes narrower than this (twice the inradius) are dropped [m].
    `min_edge`: outline edges shorter than this are merged away (a short edge would make a short, stiff bond
    and cut the critical time step) [m].
    """

    width: float
    height: float
    origin: tuple = (0.0, 0.0)
    concentration: float = 0.7
    mean_diameter: float = 20.0
    relax: int = 2
    seed: int = 0
    min_gap: float = 1.0
    min_width: float = 0.0
    min_edge: float = 0.0


@dataclass(frozen=True)
class FloeField:
    """The floes of a field (counter-clockwise convex polygons [m]) and what they measure."""

    polygons: tuple[np.ndarray, ...]
    gap: float
    concentration: float
    domain_area: float

    @property
    def areas(self) -> np.ndarray:
        return np.array([signed_area(p) for p in self.polygons])

    @property
    def mean_diameter(self) -> float:
        """Area-equivalent diameter of the mean floe area [m]."""
        return float(np.sqrt(4.0 * self.areas.mean() / np.pi))


def _halfspaces(points: np.ndarray, k: int, neighbours: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Voronoi cell of seed k clipped to the domain [lo, hi], as rows [a, b, c] of a x + b y + c <= 0, with
    (a, b) unit: the bisectors to its neighbours first, the four domain walls last."""
    p = points[k]
    q = points[neighbours]
    n = q - p
    n /= np.linalg.norm(n, axis=1)[:, None]
    mid = 0.5 * (p + q)
    rows = np.column_stack([n, -np.einsum("ij,ij->i", n, mid)])
    walls = np.array([[-1.0, 0.0, lo[0]], [1.0, 0.0, -hi[0]], [0.0, -1.0, lo[1]], [0.0, 1.0, -hi[1]]])
    return np.vstack([rows, walls])


def _chebyshev(rows: np.ndarray) -> tuple[np.ndarray, float]:
    """Centre and radius of the largest disk inside {A x + c <= 0} (a linear programme, as scipy's
    HalfspaceIntersection documentation does it)."""
    A, c = rows[:, :2], rows[:, 2]
    res = linprog([0.0, 0.0, -1.0], A_ub=np.column_stack([A, np.ones(len(A))]), b_ub=-c,
                  bounds=[(None, None), (None, None), (0.0, None)], method="highs")
    if res.status != 0:
        return np.zeros(2), 0.0
    return res.x[:2], float(res.x[2])


def _cell_polygon(rows: np.ndarray, inset: np.ndarray, centre: np.ndarray) -> np.ndarray:
    """Counter-clockwise polygon of {A x + c + inset <= 0}; `centre` must lie strictly inside."""
    shifted = rows.copy()
    shifted[:, 2] += inset
    corners = HalfspaceIntersection(shifted, centre).intersections
    hull = ConvexHull(corners)
    return corners[hull.vertices]  # scipy orders a 2D hull counter-clockwise


def _drop_short_edges(polygon: np.ndarray, min_edge: float) -> np.ndarray:
    """Remove vertices of a convex polygon, the one with the shortest adjacent edge first, until no edge is
    shorter than `min_edge` (or a triangle is left). The result is convex and lies inside the input, so the
    gaps to the neighbours only grow."""
    poly = polygon
    while len(poly) > 3:
        edge = np.linalg.norm(np.roll(poly, -1, axis=0) - poly, axis=1)  # edge k: vertex k -> k + 1
        k = int(np.argmin(edge))
        if edge[k] >= min_edge:
            break
        # Of the edge's two ends drop the one whose other edge is also the shorter one.
        drop = k if edge[k - 1] < edge[(k + 1) % len(poly)] else (k + 1) % len(poly)
        poly = np.delete(poly, drop, axis=0)
    return poly


def _neighbour_lists(points: np.ndarray) -> list[np.ndarray]:
    n = len(points)
    if n < 8:  # tiny fields: every other seed (a superset of the Voronoi neighbours is still exact)
        return [np.delete(np.arange(n), k) for k in range(n)]
    indptr, indices = Delaunay(points).vertex_neighbor_vertices
    return [indices[indptr[k]:indptr[k + 1]] for k in range(n)]


def _cell_rows(points, lo, hi) -> list[np.ndarray]:
    """Half-planes of every seed's Voronoi cell in the domain."""
    return [_halfspaces(points, k, nbr, lo, hi) for k, nbr in enumerate(_neighbour_lists(points))]


def _centroid(poly: np.ndarray) -> np.ndarray:
    """Area centroid of a counter-clockwise polygon."""
    x, y = poly[:, 0], poly[:, 1]
    cross = x * np.roll(y, -1) - np.roll(x, -1) * y
    return np.array([np.sum((x + np.roll(x, -1)) * cross), np.sum((y + np.roll(y, -1)) * cross)]) / (3.0 * cross.sum())


def _lloyd(points, lo, hi, iterations):
    """Move every seed to its cell's centroid, `iterations` times. A seed lies strictly inside its own cell
    (half its distance to each neighbour from every bisector), so it is the interior point the half-plane
    intersection needs."""
    for _ in range(iterations):
        points = np.array([_centroid(_cell_polygon(rows, 0.0, p)) for rows, p in zip(_cell_rows(points, lo, hi), points)])
    return points


@lru_cache(maxsize=8)
def floe_field(spec: FloeFieldSpec) -> FloeField:
    """Generate the floes of `spec` (deterministic for a given seed); MeshError where it cannot. Cached: a
    case's mesh and its floes' thicknesses read one field (its polygons are read-only)."""
    W, H, c = float(spec.width), float(spec.height), float(spec.concentration)
    if not (0.0 < c < 1.0):
        raise MeshError(f"concentration = {c}: allowed 0 < concentration < 1")
    domain = W * H
    count = int(round(c * domain / (0.25 * np.pi * spec.mean_diameter**2)))
    if count < 1:
        raise MeshError(
            f"mean_diameter = {spec.mean_diameter} m: larger than one floe covering {c:g} of the "
            f"{W:g} x {H:g} m domain; allowed up to {np.sqrt(4.0 * c * domain / np.pi):.3g} m")
    lo = np.asarray(spec.origin, float)
    hi = lo + (W, H)
    rng = np.random.default_rng(spec.seed)
    points = _lloyd(lo + rng.random((count, 2)) * (W, H), lo, hi, int(spec.relax))
    cells = [(rows, *_chebyshev(rows)) for rows in _cell_rows(points, lo, hi)]

    def polygons(half_gap: float) -> list[np.ndarray]:
        out = []
        for rows, centre, radius in cells:
            if radius - half_gap <= max(0.5 * spec.min_width, 0.0):  # too narrow (or gone)
                continue
            inset = np.r_[np.full(len(rows) - 4, half_gap), np.zeros(4)]  # no gap at the domain walls
            out.append(_drop_short_edges(_cell_polygon(rows, inset, centre), spec.min_edge))
        return out

    def covered(half_gap: float) -> float:
        return sum(signed_area(p) for p in polygons(half_gap)) / domain

    lo_d = 0.5 * spec.min_gap
    densest = covered(lo_d)
    if densest < c:
        raise MeshError(
            f"concentration = {c:g}: with gaps of at least {spec.min_gap:.3g} m between floes of mean diameter "
            f"{spec.mean_diameter:g} m the densest field covers {densest:.3f}; allowed up to {densest:.3f} "
            "(lower the concentration, enlarge the floes or refine mesh.spacing, which sets the smallest gap)")
    hi_d = max(radius for _, _, radius in cells)
    for _ in range(_BISECTION_STEPS):  # the covered fraction falls as the gap grows
        mid = 0.5 * (lo_d + hi_d)
        lo_d, hi_d = (mid, hi_d) if covered(mid) > c else (lo_d, mid)
    floes = polygons(lo_d)
    for p in floes:
        p.setflags(write=False)
    covered_final = sum(signed_area(p) for p in floes) / domain
    return FloeField(tuple(floes), gap=2.0 * lo_d, concentration=covered_final, domain_area=domain)


def floes_mesh(outlines, spacing: float, refine=(), lloyd_iterations: int = 20, min_angle: float = 30.0,
               seed: int = 0) -> SheetMesh:
    """Mesh each floe outline like a single sheet and join them into one mesh with no bond between floes.
    Nodes are renumbered along one Morton curve over the whole field. `seed` != 0 perturbs floe k with
    seed + k. MeshError when a floe cannot be meshed or two floes touch (`check_floe_gaps`)."""
    points, tris, floe, start = [], [], [], 0
    for k, outline in enumerate(outlines):
        if not isinstance(outline, Outline):
            outline = Outline(np.asarray(outline, float))
        try:
            p, t = generate_mesh_arrays(outline, spacing, refine, lloyd_iterations, min_angle,
                                        seed=seed + k if seed else 0)
        except MeshError as exc:
            raise MeshError(f"floe {k}: {exc}") from None
        points.append(p)
        tris.append(t + start)
        floe.append(np.full(len(p), k))
        start += len(p)
    if not points:
        raise MeshError("no floe to mesh")
    points, tris = np.concatenate(points), np.concatenate(tris)
    order = morton_order(points)
    floe = np.concatenate(floe)[order]
    mesh = mesh_from_arrays(*morton_reorder(points, tris, order))
    check_floe_gaps(mesh, floe)
    return mesh


def check_floe_gaps(mesh: SheetMesh, floe: np.ndarray) -> None:
    """MeshError when particles of two different floes (`floe`: each node's floe index) touch or overlap at
    the start (centre distance below r_i + r_j, where their contact starts pushing): the floes overlap or
    lie too close."""
    radius = mesh.contact_radius
    pairs = cKDTree(mesh.points).query_pairs(2.0 * float(radius.max()), output_type="ndarray")
    if not len(pairs):
        return
    i, j = pairs[:, 0], pairs[:, 1]
    dist = np.linalg.norm(mesh.points[i] - mesh.points[j], axis=1)
    bad = (floe[i] != floe[j]) & (dist < radius[i] + radius[j])
    if bad.any():
        k = int(np.argmax(bad))
        a, b = sorted((int(floe[i[k]]), int(floe[j[k]])))
        x, y = mesh.points[i[k]]
        raise MeshError(
            f"floes {a} and {b} touch near ({x:.4g}, {y:.4g}): particles {dist[k]:.3g} m apart, within their "
            f"contact reach {radius[i[k]] + radius[j[k]]:.3g} m; allowed: floes apart by more than about one "
            "mesh spacing (move them apart or refine mesh.spacing)")


__all__ = ["DEFAULT_GAP_SPACINGS", "FloeField", "FloeFieldSpec", "MIN_FLOE_WIDTH_SPACINGS", "check_floe_gaps",
           "floe_field", "floes_mesh"]
