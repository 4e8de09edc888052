"""Quality mesh generation: Triangle CDT with a sizing field, then Lloyd (CVT) smoothing.

Lengths in metres, areas in square metres.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import triangle

from .errors import MeshError
from .geometry import SheetMesh, mesh_from_arrays, triangle_areas
from .outline import Outline, validate_outline

_EQUILATERAL = np.sqrt(3.0) / 4.0  # area of an equilateral triangle of unit edge
# Triangle's quality refinement leaves triangles well below the area bound; with this factor
# the mean edge length of the (smoothed) mesh matches the target spacing. Calibrated empirically.
AREA_FACTOR = 1.54
# Growth of the target spacing away from a refined region [m per m]: a graded transition.
DEFAULT_GRADING = 0.3
_MAX_REFINE_PASSES = 12
# Lloyd density exponent rho = h^-k. CVT theory says k = 4, but with the ring-centroid
# approximation k = 2 keeps the region spacing closer to target and the angles better (measured).
_DENSITY_EXP = 2
# Seeded perturbation of interior nodes (mesh.seed != 0) [fraction of the local spacing h]:
# large enough that Lloyd smoothing settles in a different local optimum, small enough to fold nothing.
JITTER_FRACTION = 0.3


@dataclass(frozen=True)
class RefineRegion:
    """Region with a finer target bond length `spacing` [m].

    kind "band": points within `half_width` [m] of the segment p0 -> p1 [m].
    kind "disk": points within `radius` [m] of `center` [m].
    """

    kind: str
    spacing: float
    p0: tuple = (0.0, 0.0)
    p1: tuple = (0.0, 0.0)
    half_width: float = 0.0
    center: tuple = (0.0, 0.0)
    radius: float = 0.0

    def __post_init__(self) -> None:
        if self.kind not in ("band", "disk"):
            raise MeshError(f"refine region kind must be 'band' or 'disk', got {self.kind!r}")
        if not (np.isfinite(self.spacing) and self.spacing > 0):
            raise MeshError(f"refine region spacing must be positive, got {self.spacing}")
        if self.kind == "band" and not (self.half_width >= 0 and np.isfinite(self.half_width)):
            raise MeshError(f"band half_width must be >= 0, got {self.half_width}")
        if self.kind == "disk" and not (self.radius > 0 and np.isfinite(self.radius)):
            raise MeshError(f"disk radius must be positive, got {self.radius}")

    def distance(self, xy: np.ndarray) -> np.ndarray:
        """(m,) distance [m] from points (m, 2) to the region (0 inside)."""
        if self.kind == "disk":
            d = np.hypot(xy[:, 0] - self.center[0], xy[:, 1] - self.center[1]) - self.radius
        else:
            a, b = np.asarray(self.p0, float), np.asarray(self.p1, float)
            ab = b - a
            denom = float(ab @ ab)
            t = np.clip((xy - a) @ ab / denom, 0.0, 1.0) if denom > 0 else np.zeros(len(xy))
            foot = a + t[:, None] * ab
            d = np.hypot(xy[:, 0] - foot[:, 0], xy[:, 1] - foot[:, 1]) - self.half_width
        return np.maximum(d, 0.0)


class SizingField:
    """Target edge length h(x) [m]: `spacing`, reduced in refine regions with linear grading."""

    def __init__(self, spacing: float, refine=(), grading: float = DEFAULT_GRADING):
        self.spacing = float(spacing)
        self.refine = tuple(refine)
        self.grading = float(grading)

    @property
    def uniform(self) -> bool:
        return not any(r.spacing < self.spacing for r in self.refine)

    def __call__(self, xy: np.ndarray) -> np.ndarray:
        h = np.full(len(xy), self.spacing)
        for region in self.refine:
            h = np.minimum(h, region.spacing + self.grading * region.distance(xy))
        return h


def _densify_ring(ring: np.ndarray, size: SizingField) -> np.ndarray:
    """Split every edge of a closed ring so sub-segments have about the local spacing h(x)."""
    out = []
    for a, b in zip(ring, np.roll(ring, -1, axis=0)):
        length = float(np.hypot(*(b - a)))
        if size.uniform:
            count = max(1, int(round(length / size.spacing)))
            s = np.arange(count) / count
        else:
            # Equidistribute the number of target lengths, integral of ds / h(s), along the edge.
            samples = max(2, int(np.ceil(8 * length / min(r.spacing for r in size.refine))) + 1)
            t = np.linspace(0.0, 1.0, samples)
            inv_h = 1.0 / size(a + t[:, None] * (b - a))
            cum = np.concatenate([[0.0], np.cumsum(0.5 * (inv_h[1:] + inv_h[:-1]) * np.diff(t) * length)])
            count = max(1, int(round(cum[-1])))
            s = np.interp(np.arange(count) * cum[-1] / count, cum, t)
        out.append(a + s[:, None] * (b - a))
    return np.concatenate(out)


def _hole_point(hole: np.ndarray) -> np.ndarray:
    """A point strictly inside a simple polygon: centroid of its largest CDT triangle."""
    seg = np.stack([np.arange(len(hole)), np.roll(np.arange(len(hole)), -1)], axis=1)
    t = triangle.triangulate({"vertices": np.array(hole), "segments": seg}, "pQ")  # Triangle needs writable arrays
    tri = t["triangles"]
    k = int(np.argmax(np.abs(triangle_areas(t["vertices"], tri))))
    return t["vertices"][tri[k]].mean(axis=0)


def _pslg(outline: Outline, size: SizingField) -> dict:
    """Planar straight-line graph for Triangle: densified rings, their segments, hole markers."""
    verts, segs, start = [], [], 0
    for ring in outline.rings:
        dense = _densify_ring(ring, size)
        idx = np.arange(len(dense)) + start
        verts.append(dense)
        segs.append(np.stack([idx, np.roll(idx, -1)], axis=1))
        start += len(dense)
    pslg = {
        "vertices": np.concatenate(verts),
        "segments": np.concatenate(segs).astype(np.int32),
    }
    pslg["segment_markers"] = np.ones((len(pslg["segments"]), 1), dtype=np.int32)
    pslg["vertex_markers"] = np.ones((len(pslg["vertices"]), 1), dtype=np.int32)
    if outline.holes:
        pslg["holes"] = np.array([_hole_point(h) for h in outline.holes])
    return pslg


def _target_area(points: np.ndarray, tris: np.ndarray, size: SizingField) -> np.ndarray:
    """Per-triangle area bound [m^2]; h is the minimum over vertices and centroid so that
    small refine regions inside a large triangle are not missed."""
    corners = points[tris]
    h = np.minimum(size(corners.mean(axis=1)), size(corners.reshape(-1, 2)).reshape(-1, 3).min(axis=1))
    return AREA_FACTOR * _EQUILATERAL * h**2


def _quality_cdt(pslg: dict, size: SizingField, min_angle: float) -> dict:
    """Steiner CDT with minimum angle `min_angle` [deg] and the sizing-field area bound."""
    switches = f"pq{min_angle:g}Q"
    coarse = AREA_FACTOR * _EQUILATERAL * size.spacing**2
    mesh = triangle.triangulate(pslg, f"{switches}a{coarse:.17g}")
    if size.uniform:
        return mesh
    for _ in range(_MAX_REFINE_PASSES):
        target = _target_area(mesh["vertices"], mesh["triangles"], size)
        area = np.abs(triangle_areas(mesh["vertices"], mesh["triangles"]))
        if (area <= target).all():
            break
        mesh["triangle_max_area"] = target
        mesh = triangle.triangulate(mesh, f"r{switches}a")
    return mesh


def _ring_centroids(points, tris, weight) -> np.ndarray:
    """Per node: weighted mean of incident triangle centroids (CVT centroid approximation)."""
    n = len(points)
    centroid = points[tris].mean(axis=1)
    w = np.repeat(weight, 3)
    node = tris.ravel()
    wsum = np.bincount(node, weights=w, minlength=n)
    cx = np.bincount(node, weights=w * np.repeat(centroid[:, 0], 3), minlength=n)
    cy = np.bincount(node, weights=w * np.repeat(centroid[:, 1], 3), minlength=n)
    return np.stack([cx, cy], axis=1) / wsum[:, None]


def jitter_interior(mesh: dict, size: SizingField, seed: int, fraction: float = JITTER_FRACTION) -> dict:
    """Move the interior (Steiner) nodes of a Triangle mesh by a reproducible random offset.

    Each interior node moves by up to `fraction` x h(x) in a uniformly random direction
    (numpy default_rng(seed)); boundary nodes stay. Nodes whose move would fold a triangle keep
    their place. The points are then re-triangulated as a CDT (no Steiner points). Returns a new
    mesh dict; the input is not modified.
    """
    rng = np.random.default_rng(seed)
    points = mesh["vertices"]
    tris = mesh["triangles"].astype(np.int64)
    movable = mesh["vertex_markers"].ravel() == 0
    radius = fraction * size(points) * np.sqrt(rng.random(len(points)))
    angle = rng.random(len(points)) * 2.0 * np.pi
    target = points + np.where(movable, radius, 0.0)[:, None] * np.c_[np.cos(angle), np.sin(angle)]
    revert_folded(target, points, tris, attempts=8)
    base = {"vertices": target, "segments": mesh["segments"]}
    if "holes" in mesh and len(mesh["holes"]):
        base["holes"] = mesh["holes"]
    out = triangle.triangulate(base, "pQ")
    if len(out["vertices"]) != len(points):
        raise MeshError("mesh seed: re-triangulation of the perturbed nodes inserted Steiner points")
    return {**mesh, "vertices": target, "triangles": out["triangles"]}


def revert_folded(target: np.ndarray, points: np.ndarray, tris: np.ndarray, attempts: int) -> bool:
    """Move back to `points` (in place in `target`) the nodes of every triangle that the move would fold,
    up to `attempts` rounds; True when no triangle is folded (checked before each round)."""
    for _attempt in range(attempts):
        bad = triangle_areas(target, tris) <= 0.0
        if not bad.any():
            return True
        revert = np.zeros(len(points), dtype=bool)
        revert[tris[bad].ravel()] = True
        target[revert] = points[revert]
    return False


def lloyd_smooth(mesh: dict, size: SizingField, iterations: int) -> tuple[np.ndarray, np.ndarray]:
    """Lloyd/CVT smoothing of interior nodes, boundary nodes fixed, constrained re-triangulation.

    Each interior node moves to the area-weighted centroid of its triangle ring (density
    h^-_DENSITY_EXP where graded, so cells stay ~ h); then the points are re-triangulated
    as a CDT with the boundary segments (no Steiner points). Returns (points, triangles).
    """
    points = mesh["vertices"].copy()
    tris = mesh["triangles"].astype(np.int64)
    movable = mesh["vertex_markers"].ravel() == 0
    base = {"segments": mesh["segments"]}
    if "holes" in mesh and len(mesh["holes"]):
        base["holes"] = mesh["holes"]
    for _ in range(iterations):
        area = np.abs(triangle_areas(points, tris))
        weight = area if size.uniform else area / size(points[tris].mean(axis=1)) ** _DENSITY_EXP
        target = np.where(movable[:, None], _ring_centroids(points, tris, weight), points)
        # Guard: never fold a triangle of the current connectivity, so nodes cannot cross the
        # boundary or each other (matters near reflex corners); revert offending nodes.
        if not revert_folded(target, points, tris, attempts=4):
            break
        out = triangle.triangulate({"vertices": target, **base}, "pQ")
        if len(out["vertices"]) != len(points):
            raise MeshError("Lloyd re-triangulation inserted Steiner points (outline too coarse?)")
        points, tris = target, out["triangles"].astype(np.int64)
    return points, tris


def generate_mesh_arrays(
    outline: Outline,
    spacing: float,
    refine=(),
    lloyd_iterations: int = 20,
    min_angle: float = 30.0,
    grading: float = DEFAULT_GRADING,
    seed: int = 0,
) -> tuple[np.ndarray, np.ndarray]:
    """`generate_mesh`'s points (n, 2) [m] and triangles (t, 3), in Triangle's numbering."""
    if not (np.isfinite(spacing) and spacing > 0):
        raise MeshError(f"spacing must be a positive length [m], got {spacing}")
    if not (0 < min_angle <= 34):
        raise MeshError(f"min_angle must lie in (0, 34] deg for Triangle to terminate, got {min_angle}")
    if lloyd_iterations < 0:
        raise MeshError(f"lloyd_iterations must be >= 0, got {lloyd_iterations}")
    if not (np.isfinite(grading) and grading > 0):
        raise MeshError(f"grading must be positive, got {grading}")
    if int(seed) != seed or seed < 0:
        raise MeshError(f"seed must be an integer >= 0, got {seed}")
    refine = tuple(refine)
    for region in refine:
        if not isinstance(region, RefineRegion):
            raise MeshError(f"refine entries must be RefineRegion, got {type(region).__name__}")
    validate_outline(outline)

    size = SizingField(spacing, refine, grading)
    cdt = _quality_cdt(_pslg(outline, size), size, min_angle)
    if seed:
        cdt = jitter_interior(cdt, size, int(seed))
    return lloyd_smooth(cdt, size, lloyd_iterations)


def generate_mesh(
    outline: Outline,
    spacing: float,
    refine=(),
    lloyd_iterations: int = 20,
    min_angle: float = 30.0,
    grading: float = DEFAULT_GRADING,
    seed: int = 0,
) -> SheetMesh:
    """Mesh a floe outline with target mean bond length `spacing` [m].

    Triangle quality CDT (`pq<min_angle>` [deg] with area bound (sqrt(3)/4) h^2 scaled by
    AREA_FACTOR), boundary pre-split to the local spacing, optional RefineRegion(s) with a
    graded transition (`grading` [m/m]), then `lloyd_iterations` of Lloyd smoothing.
    Deterministic: the same input gives the same mesh. `seed` != 0 perturbs the interior nodes of
    the CDT reproducibly before smoothing (`jitter_interior`), giving another mesh of the same
    spacing and quality: one seed per repeat of a parameter study. Nodes are numbered along a
    Morton curve (`morton_reorder`).
    """
    points, tris = generate_mesh_arrays(outline, spacing, refine, lloyd_iterations, min_angle, grading, seed)
    return mesh_from_arrays(*morton_reorder(points, tris))


def morton_order(points: np.ndarray, bits: int = 16) -> np.ndarray:
    """Permutation that sorts 2D points along a Z-order (Morton) curve on a 2^bits grid.

    Triangle numbers Steiner points in insertion order, which scatters neighbours through memory;
    along the curve a particle's bonded neighbours sit close in every per-particle array, so the
    kernels' gathers hit the cache (benchmarks/RESULTS.md)."""
    p = np.asarray(points, dtype=np.float64)
    lo, span = p.min(axis=0), max(float(np.ptp(p, axis=0).max()), 1e-300)
    q = np.minimum(((p - lo) / span * (1 << bits)).astype(np.uint64), (1 << bits) - 1)

    def spread(v):  # insert a zero bit between consecutive bits of a 16-bit integer
        v = (v | (v << np.uint64(8))) & np.uint64(0x00FF00FF)
        v = (v | (v << np.uint64(4))) & np.uint64(0x0F0F0F0F)
        v = (v | (v << np.uint64(2))) & np.uint64(0x33333333)
        return (v | (v << np.uint64(1))) & np.uint64(0x55555555)

    return np.argsort(spread(q[:, 0]) | (spread(q[:, 1]) << np.uint64(1)), kind="stable")


def morton_reorder(points: np.ndarray, triangles: np.ndarray, order: np.ndarray | None = None
                   ) -> tuple[np.ndarray, np.ndarray]:
    """Renumber the nodes along the Morton curve (`order`: morton_order(points), when the caller has it)
    and sort the triangles by first node."""
    if order is None:
        order = morton_order(points)
    new_id = np.empty_like(order)
    new_id[order] = np.arange(len(order))
    tris = new_id[np.asarray(triangles)]
    tris = tris[np.argsort(tris.min(axis=1), kind="stable")]
    return np.asarray(points)[order], tris
