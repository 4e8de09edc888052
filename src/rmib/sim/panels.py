"""Panels: parts of a structure's surface whose loads are recorded on their own (host side, runs once).

A panel is a box in its structure's frame (x along the heading, y across to its left, z up, about the
reference point; it moves and turns with the structure). The contact kernel adds every contact whose contact
point lies in the box to the panel: its force and its normal force, whose sum over the panel's area is the
panel's mean pressure (forces/structures.py, `Panels`). The area is, unless the case gives it, the area of
the structure's surface inside the box, clipped exactly from a fine tessellation of the surface.
"""

from __future__ import annotations

import math

import numpy as np

from ..config import Case, CaseError, Structure, panel_names


def surface_in_frame(s: Structure, surface: tuple[np.ndarray, np.ndarray] | None) -> tuple[np.ndarray, np.ndarray]:
    """(points (p, 3) [m], triangles (t, 3)) of structure s's contact surface in its frame at the start: the
    faces the ice can touch, finely tessellated (sim.structures.structure_tessellation, fine). `surface`: a
    triangulated structure's (points, triangles) about its reference point, as placed."""
    from .structures import initial_heading_deg, structure_tessellation, turn_z

    points, tris = structure_tessellation(s, surface, fine=True)
    # From the world's orientation at the start into the heading's frame.
    return turn_z(np.asarray(points, float), -math.radians(initial_heading_deg(s))), np.asarray(tris)


def _clip(polygon: list[np.ndarray], axis: int, bound: float, keep_below: bool) -> list[np.ndarray]:
    """The part of a convex polygon on one side of the plane x[axis] = bound (Sutherland-Hodgman)."""
    out = []
    for k, p in enumerate(polygon):
        q = polygon[k - 1]
        inside_p = p[axis] <= bound if keep_below else p[axis] >= bound
        inside_q = q[axis] <= bound if keep_below else q[axis] >= bound
        if inside_p != inside_q:
            t = (bound - q[axis]) / (p[axis] - q[axis])
            out.append(q + t * (p - q))
        if inside_p:
            out.append(p)
    return out


def area_in_box(points: np.ndarray, tris: np.ndarray, lo, hi) -> float:
    """Area [m^2] of the triangulated surface inside the axis-aligned box lo..hi (each triangle clipped)."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    corners = points[tris]
    near = np.all(corners.max(axis=1) >= lo, axis=1) & np.all(corners.min(axis=1) <= hi, axis=1)
    total = 0.0
    for tri in corners[near]:
        polygon = list(tri)
        for axis in range(3):
            polygon = _clip(polygon, axis, lo[axis], keep_below=False)
            polygon = _clip(polygon, axis, hi[axis], keep_below=True) if polygon else polygon
        if len(polygon) >= 3:
            p0 = polygon[0]
            total += 0.5 * np.linalg.norm(sum(np.cross(a - p0, b - p0) for a, b in zip(polygon[1:-1], polygon[2:])))
    return float(total)


def build_panels(case: Case, surfaces: dict[str, tuple[np.ndarray, np.ndarray]], names: list[str]) -> dict:
    """The case's panels, all structures together: {'offsets' (s + 1) CSR into the panels by structure, 'lo',
    'hi' (P, 3), 'area' (P,) [m^2], 'names' [(structure, panel)], 'facts' per panel for the summary}."""
    offsets, lo, hi, area, labels, facts = [0], [], [], [], [], []
    for name, s in zip(names, case.structure):
        panels = s.all_panels
        if panels:
            geometry = surface_in_frame(s, surfaces.get(name))
        for q, (p, label) in enumerate(zip(panels, panel_names(panels))):
            on_surface = area_in_box(*geometry, p.lo, p.hi)
            if on_surface <= 0.0 and q >= len(s.panels):
                continue  # a grid's cell off the surface
            if on_surface <= 0.0 and p.area is None:
                raise CaseError(f"structure {name}: panels.{label} (lo = {list(p.lo)}, hi = {list(p.hi)}) holds none "
                                 f"of the structure's surface; allowed: a box the surface passes through (its frame: "
                                 f"x along the heading, y to its left, z up, about its reference point), or an area")
            lo.append(p.lo)
            hi.append(p.hi)
            area.append(p.area if p.area is not None else on_surface)
            labels.append((name, label))
            facts.append({"lo": list(p.lo), "hi": list(p.hi), "area": area[-1], "surface_area": on_surface})
        offsets.append(len(lo))
    return {"offsets": np.asarray(offsets, np.int32), "lo": np.asarray(lo, float).reshape(-1, 3),
            "hi": np.asarray(hi, float).reshape(-1, 3), "area": np.asarray(area, float), "names": labels,
            "facts": facts}


__all__ = ["surface_in_frame", "area_in_box", "build_panels"]
