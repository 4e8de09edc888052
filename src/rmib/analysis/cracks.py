"""Crack patterns and broken pieces from the bond states (host, numpy/scipy; runs at output time).

A crack is a chain of broken bonds between branch points: two broken bonds are connected when they are
the two broken edges of one triangle (the crack runs through it). The crack path is traced as in marching triangles: inside a
triangle with two broken edges it runs between their midpoints; with three (a branch point) or one (a
crack tip) it runs from each broken edge's midpoint to the centroid. A path segment is *radial* when it
points within 45 deg of the direction from the contact (the structure's position when the bond broke),
else *circumferential*; for a plane, circumferential means parallel to the plane's front. A crack takes
the kind of the larger share of its length. Pieces are the connected components of intact bonds among
particles still in the ice.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from ..mesh import SheetMesh
from ..sim.model import BOND_INTACT


@dataclass(frozen=True)
class CrackGeometry:
    """Mesh facts the crack tracer needs (computed once per mesh)."""

    triangle_bonds: np.ndarray
    "Bond id of each triangle edge, (t, 3)."
    bond_midpoint: np.ndarray
    "Bond midpoints [m], (b, 2)."
    centroid: np.ndarray
    "Triangle centroids [m], (t, 2)."


def crack_geometry(mesh: SheetMesh) -> CrackGeometry:
    pts, bonds = mesh.points[:, :2], mesh.bonds
    return CrackGeometry(mesh.triangle_bonds, 0.5 * (pts[bonds[:, 0]] + pts[bonds[:, 1]]),
                         pts[mesh.triangles].mean(axis=1))


def crack_segments(geom: CrackGeometry, broken: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Crack path segments (start, end) [m], each with one broken bond it belongs to, (k, 2), (k, 2), (k,)."""
    hit = broken[geom.triangle_bonds]
    count = hit.sum(axis=1)
    starts, ends, owner = [], [], []
    two = np.nonzero(count == 2)[0]
    if len(two):
        cols = np.argsort(~hit[two], axis=1, kind="stable")[:, :2]  # the two broken edges
        b0 = geom.triangle_bonds[two, cols[:, 0]]
        b1 = geom.triangle_bonds[two, cols[:, 1]]
        starts.append(geom.bond_midpoint[b0])
        ends.append(geom.bond_midpoint[b1])
        owner.append(b0)
    other = np.nonzero((count == 1) | (count == 3))[0]
    if len(other):
        t, c = np.nonzero(hit[other])
        b = geom.triangle_bonds[other[t], c]
        starts.append(geom.bond_midpoint[b])
        ends.append(geom.centroid[other[t]])
        owner.append(b)
    if not starts:
        return np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0, np.int64)
    return np.concatenate(starts), np.concatenate(ends), np.concatenate(owner)


def _crack_components(geom: CrackGeometry, broken: np.ndarray) -> tuple[int, np.ndarray]:
    """Label broken bonds by crack (-1 for intact bonds)."""
    ids = np.nonzero(broken)[0]
    labels = np.full(len(broken), -1, np.int64)
    if len(ids) == 0:
        return 0, labels
    # Bipartite graph broken bond -- triangle through which the crack runs on (two broken edges); a
    # branch point (three) or tip (one) does not join, so a network splits into its branches.
    hit = broken[geom.triangle_bonds]
    t, c = np.nonzero(hit & (hit.sum(axis=1) == 2)[:, None])
    b = geom.triangle_bonds[t, c]
    local = np.full(len(broken), -1, np.int64)
    local[ids] = np.arange(len(ids))
    m, nt = len(ids), len(geom.triangle_bonds)
    g = sp.coo_matrix((np.ones(len(b)), (local[b], m + t)), shape=(m + nt, m + nt))
    _, lab = connected_components(g, directed=False)
    _, inv = np.unique(lab[:m], return_inverse=True)
    labels[ids] = inv
    return int(inv.max()) + 1, labels


def analyse_cracks(
    mesh: SheetMesh,
    bond_state: np.ndarray,
    break_time: np.ndarray,
    contact_xy,
    front_direction=None,
    geometry: CrackGeometry | None = None,
) -> dict:
    """Cracks (kind, time, length, centroid) and their totals.

    contact_xy(t) -> (m, 2) gives the contact centre at the break times t (the structure's position);
    front_direction (2,) switches the classification to 'parallel to the front' (a plane)."""
    geom = geometry or crack_geometry(mesh)
    broken = bond_state != BOND_INTACT
    count, labels = _crack_components(geom, broken)
    out = {"crack_count": 0, "radial_count": 0, "circumferential_count": 0, "radial_length": 0.0,
           "circumferential_length": 0.0, "first_radial_time": None, "first_circumferential_time": None,
           "broken_bond_count": int(broken.sum()), "single_bond_branches": 0, "cracks": []}
    if count == 0:
        return out
    a, b, owner = crack_segments(geom, broken)
    seg = b - a
    length = np.linalg.norm(seg, axis=1)
    direction = seg / np.maximum(length, 1e-12)[:, None]
    mid = 0.5 * (a + b)
    t = np.where(break_time[owner] >= 0, break_time[owner], 0.0)
    if front_direction is not None:
        f = np.asarray(front_direction, float)[:2]
        circ = np.abs(direction @ (f / np.linalg.norm(f))) >= np.cos(np.pi / 4)
    else:
        r = mid - np.asarray(contact_xy(t), float).reshape(-1, 2)
        r = r / np.maximum(np.linalg.norm(r, axis=1), 1e-12)[:, None]
        circ = np.abs(np.einsum("ij,ij->i", direction, r)) < np.cos(np.pi / 4)
    lab = labels[owner]
    circ_len = np.bincount(lab, length * circ, count)
    total_len = np.bincount(lab, length, count)
    ids = np.nonzero(broken)[0]
    first = np.full(count, np.inf)
    np.minimum.at(first, labels[ids], np.where(break_time[ids] >= 0, break_time[ids], 0.0))
    cx = np.bincount(lab, mid[:, 0] * length, count) / np.maximum(total_len, 1e-12)
    cy = np.bincount(lab, mid[:, 1] * length, count) / np.maximum(total_len, 1e-12)
    bonds_in = np.bincount(labels[ids], minlength=count)
    cracks = []
    for k in np.argsort(first):
        kind = "circumferential" if circ_len[k] > 0.5 * total_len[k] else "radial"
        cracks.append({"kind": kind, "time": float(first[k]), "length": float(total_len[k]),
                       "bonds": int(bonds_in[k]), "centroid": [float(cx[k]), float(cy[k])]})
    # One-bond branches (flaws, tips, stubs between branch points) are counted but not classified.
    real = [c for c in cracks if c["bonds"] >= 2]
    out["crack_count"] = len(real)
    out["single_bond_branches"] = len(cracks) - len(real)
    for kind in ("radial", "circumferential"):
        sel = [c for c in real if c["kind"] == kind]
        out[f"{kind}_count"] = len(sel)
        out[f"{kind}_length"] = float(sum(c["length"] for c in sel))
        out[f"first_{kind}_time"] = min((c["time"] for c in sel), default=None)
    out["cracks"] = real
    return out


def rigid_clusters(mesh: SheetMesh, bond_state: np.ndarray, active: np.ndarray | None = None,
                   geometry: CrackGeometry | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The rigid clusters: intact triangles (all three bonds intact, all three particles in the ice) joined
    through a shared intact bond. Returns (the intact triangles' ids, their cluster labels 0..k-1, their
    areas [m^2]); empty arrays where no triangle is intact."""
    geom = geometry or crack_geometry(mesh)
    tb, tri = geom.triangle_bonds, mesh.triangles
    rigid = (bond_state[tb] == BOND_INTACT).all(axis=1)
    if active is not None:
        rigid &= (np.asarray(active)[tri] != 0).all(axis=1)
    ids = np.flatnonzero(rigid)
    if len(ids) == 0:
        return ids, np.zeros(0, np.int64), np.zeros(0)
    # Bipartite graph rigid triangle -- its bonds: two triangles sharing an intact bond join.
    nt, nb = len(tb), len(bond_state)
    t = np.repeat(ids, 3)
    g = sp.coo_matrix((np.ones(len(t)), (t, nt + tb[ids].reshape(-1))), shape=(nt + nb, nt + nb))
    _, labels = connected_components(g, directed=False)
    _, cluster = np.unique(labels[ids], return_inverse=True)
    p = mesh.points[:, :2][tri[ids]]
    e1, e2 = p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]
    return ids, cluster, 0.5 * np.abs(e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0])


def rigid_pieces(mesh: SheetMesh, bond_state: np.ndarray, active: np.ndarray | None = None,
                 geometry: CrackGeometry | None = None) -> dict:
    """Pieces as rigid clusters (rigid_clusters). In the plane a bond is a pin-jointed bar, so two clusters
    linked only by bars or at one particle (a hinge) move apart freely though their particles are connected:
    after an in-plane split (docs/model.md, crack plane) the bond graph still says one piece, this count says
    two. The largest cluster of each floe is its parent; areas are the triangles'."""
    ids, cluster, tri_area = rigid_clusters(mesh, bond_state, active, geometry)
    out = {"rigid_piece_count": 0, "rigid_piece_area_max": None, "rigid_piece_diameter_median": None}
    if len(ids) == 0:
        return out
    count = int(cluster.max()) + 1
    areas = np.bincount(cluster, tri_area, count)
    floe = np.zeros(count, np.int64)
    floe[cluster] = mesh.floe_labels()[1][mesh.triangles[ids, 0]]
    order = np.lexsort((-areas, floe))
    pieces = order[~np.r_[True, floe[order][1:] != floe[order][:-1]]]  # all but each floe's largest
    if len(pieces):
        out.update(rigid_piece_count=int(len(pieces)), rigid_piece_area_max=float(areas[pieces].max()),
                   rigid_piece_diameter_median=float(np.median(np.sqrt(4.0 * areas[pieces] / np.pi))))
    return out


def analyse_pieces(mesh: SheetMesh, bond_state: np.ndarray, area: np.ndarray, active: np.ndarray | None = None,
                   geometry: CrackGeometry | None = None) -> dict:
    """Broken pieces: connected components of intact bonds. The largest component of each floe (a connected
    component of all bonds: one for a single sheet, many in broken ice) is its parent, the rest are pieces.
    With them the rigid clusters' count (rigid_pieces), which also parts pieces held only by pin-jointed bars."""
    n = mesh.node_count
    floe_count, floe = mesh.floe_labels()
    intact = bond_state == BOND_INTACT
    b = mesh.bonds[intact]
    g = sp.coo_matrix((np.ones(len(b)), (b[:, 0], b[:, 1])), shape=(n, n))
    count, labels = connected_components(g, directed=False)
    if active is not None:
        labels = np.where(active != 0, labels, -1)
    valid = labels >= 0
    areas = np.bincount(labels[valid], area[valid], count)
    sizes = np.bincount(labels[valid], minlength=count)
    component_floe = np.zeros(count, dtype=np.int64)
    component_floe[labels[valid]] = floe[valid]  # a component lies inside one floe
    # Per floe, the component of largest area is the parent: sort by (floe, -area), keep the first of each.
    order = np.lexsort((-areas, component_floe))
    first = np.r_[True, component_floe[order][1:] != component_floe[order][:-1]]
    parents = order[first]
    pieces = order[~first]
    pieces = pieces[areas[pieces] > 0]
    piece_areas = areas[pieces]
    multi = pieces[sizes[pieces] > 1]
    diam = np.sqrt(4.0 * piece_areas / np.pi)
    return {
        "floe_count": int(floe_count),
        "floes_split": int(len(np.unique(component_floe[multi]))),
        "piece_count": int(len(pieces)),
        "piece_count_multi_particle": int(len(multi)),
        "parent_area": float(areas[parents].sum()) if count else 0.0,
        "piece_area_total": float(piece_areas.sum()),
        "piece_area_mean": float(piece_areas.mean()) if len(pieces) else None,
        "piece_area_max": float(piece_areas.max()) if len(pieces) else None,
        "piece_diameter_median": float(np.median(diam)) if len(pieces) else None,
        "piece_diameter_max": float(diam.max()) if len(pieces) else None,
        "piece_areas": sorted((float(a) for a in piece_areas), reverse=True)[:500],
        **rigid_pieces(mesh, bond_state, active, geometry),
    }


def wave_break_up(mesh: SheetMesh, bond_state: np.ndarray, break_time: np.ndarray, waves: list[dict]) -> dict:
    """How far into the ice the waves broke it (the marginal ice zone's width): along the direction of the
    highest wave (`waves`: Model.info's, each with amplitude, direction_deg and ice_edge s_0), the distance
    past the edge of the broken bonds' reference midpoints: the furthest (`reach`), those within which half and
    90 % of them lie, and the first break's time; reach None while none is broken."""
    w = max(waves, key=lambda x: x["amplitude"])
    d = np.array([np.cos(np.radians(w["direction_deg"])), np.sin(np.radians(w["direction_deg"]))])
    broken = bond_state != BOND_INTACT
    mid = 0.5 * (mesh.points[mesh.bonds[broken, 0], :2] + mesh.points[mesh.bonds[broken, 1], :2])
    s = mid @ d - w["ice_edge"]
    out = {"direction_deg": w["direction_deg"], "ice_edge": w["ice_edge"], "broken_bond_count": int(broken.sum()),
           "reach": None, "reach_median": None, "reach_p90": None, "first_break_time": None}
    if broken.any():
        out.update(reach=float(s.max()), reach_median=float(np.median(s)), reach_p90=float(np.quantile(s, 0.9)),
                   first_break_time=float(np.asarray(break_time)[broken].min()))
    return out


__all__ = ["analyse_cracks", "analyse_pieces", "rigid_clusters", "rigid_pieces", "crack_geometry", "crack_segments",
           "CrackGeometry", "wave_break_up"]
