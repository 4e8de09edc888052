"""Crack patterns and broken pieces from the bond states (host, numpy/scipy; runs at output time).

A crack is a connected set of broken bonds, two broken bonds being connected when they are edges of one
triangle (the crack runs through it). Each broken bond contributes the dual segment across it (between
the centroids of its two triangles, or centroid to bond midpoint on the floe edge); the crack runs along
that segment, perpendicular to the bond. A segment is *radial* when it points within 45 deg of the
direction from the contact (the structure's position when the bond broke), else *circumferential*; for a
plane, circumferential means parallel to the plane's front. A crack takes the kind of the larger share of
its length. Pieces are the connected components of intact bonds among particles still in the ice.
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
    """Per-bond crack segment geometry of a mesh (computed once)."""

    bond_triangles: np.ndarray
    "Up to two triangles per bond, -1 where absent, (b, 2)."
    segment_a: np.ndarray
    "Segment start (first triangle centroid) [m], (b, 2)."
    segment_b: np.ndarray
    "Segment end (second centroid, or the bond midpoint on the floe edge) [m], (b, 2)."

    @property
    def segment_length(self) -> np.ndarray:
        return np.linalg.norm(self.segment_b - self.segment_a, axis=1)


def crack_geometry(mesh: SheetMesh) -> CrackGeometry:
    pts = mesh.points[:, :2]
    tri = mesh.triangles
    n = mesh.node_count
    bonds = mesh.bonds
    key_b = np.minimum(bonds[:, 0], bonds[:, 1]).astype(np.int64) * n + np.maximum(bonds[:, 0], bonds[:, 1])
    order = np.argsort(key_b)
    edges = np.concatenate([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [2, 0]]])
    key_e = np.minimum(edges[:, 0], edges[:, 1]).astype(np.int64) * n + np.maximum(edges[:, 0], edges[:, 1])
    bond_of_edge = order[np.searchsorted(key_b[order], key_e)]
    tri_of_edge = np.tile(np.arange(len(tri)), 3)
    bt = np.full((len(bonds), 2), -1, np.int64)
    by_bond = np.argsort(bond_of_edge, kind="stable")  # each bond has one or two triangles
    sb = bond_of_edge[by_bond]
    start = np.r_[True, sb[1:] != sb[:-1]]
    bt[sb[start], 0] = tri_of_edge[by_bond[start]]
    bt[sb[~start], 1] = tri_of_edge[by_bond[~start]]
    centroid = pts[tri].mean(axis=1)
    mid = 0.5 * (pts[bonds[:, 0]] + pts[bonds[:, 1]])
    a = centroid[bt[:, 0]]
    b = np.where(bt[:, 1:2] >= 0, centroid[np.maximum(bt[:, 1], 0)], mid)
    return CrackGeometry(bt, a, b)


def _crack_components(geom: CrackGeometry, broken: np.ndarray) -> tuple[int, np.ndarray]:
    """Label broken bonds by crack (-1 for intact bonds)."""
    ids = np.nonzero(broken)[0]
    labels = np.full(len(broken), -1, np.int64)
    if len(ids) == 0:
        return 0, labels
    # Bipartite graph broken bond -- triangle; components of it are cracks.
    tri = geom.bond_triangles[ids]
    rows = np.repeat(np.arange(len(ids)), 2)
    cols = tri.ravel()
    keep = cols >= 0
    t_count = int(geom.bond_triangles.max()) + 1
    m = len(ids)
    g = sp.coo_matrix((np.ones(keep.sum()), (rows[keep], m + cols[keep])), shape=(m + t_count, m + t_count))
    count, lab = connected_components(g, directed=False)
    # Relabel to consecutive ids over the bonds only.
    uniq, inv = np.unique(lab[:m], return_inverse=True)
    labels[ids] = inv
    return len(uniq), labels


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
    ids = np.nonzero(broken)[0]
    out = {"crack_count": 0, "radial_count": 0, "circumferential_count": 0, "radial_length": 0.0,
           "circumferential_length": 0.0, "first_radial_time": None, "first_circumferential_time": None,
           "broken_bond_count": int(len(ids)), "cracks": []}
    if count == 0:
        return out
    seg = geom.segment_b[ids] - geom.segment_a[ids]
    length = np.linalg.norm(seg, axis=1)
    direction = seg / np.maximum(length, 1e-12)[:, None]
    mid = 0.5 * (geom.segment_a[ids] + geom.segment_b[ids])
    t = np.where(break_time[ids] >= 0, break_time[ids], 0.0)
    if front_direction is not None:
        f = np.asarray(front_direction, float)[:2]
        f = f / np.linalg.norm(f)
        circ = np.abs(direction @ f) >= np.cos(np.pi / 4)
    else:
        r = mid - np.asarray(contact_xy(t), float).reshape(-1, 2)
        r = r / np.maximum(np.linalg.norm(r, axis=1), 1e-12)[:, None]
        circ = np.abs(np.einsum("ij,ij->i", direction, r)) < np.cos(np.pi / 4)
    lab = labels[ids]
    circ_len = np.bincount(lab, length * circ, count)
    total_len = np.bincount(lab, length, count)
    first = np.full(count, np.inf)
    np.minimum.at(first, lab, t)
    cx = np.bincount(lab, mid[:, 0] * length, count) / np.maximum(total_len, 1e-12)
    cy = np.bincount(lab, mid[:, 1] * length, count) / np.maximum(total_len, 1e-12)
    bonds_in = np.bincount(lab, minlength=count)
    cracks = []
    for k in np.argsort(first):
        kind = "circumferential" if circ_len[k] > 0.5 * total_len[k] else "radial"
        cracks.append({"kind": kind, "time": float(first[k]), "length": float(total_len[k]),
                       "bonds": int(bonds_in[k]), "centroid": [float(cx[k]), float(cy[k])]})
    # Single broken bonds (a flaw, not a crack) are counted but not classified.
    real = [c for c in cracks if c["bonds"] >= 2]
    out["crack_count"] = len(real)
    out["isolated_broken_bonds"] = len(cracks) - len(real)
    for kind in ("radial", "circumferential"):
        sel = [c for c in real if c["kind"] == kind]
        out[f"{kind}_count"] = len(sel)
        out[f"{kind}_length"] = float(sum(c["length"] for c in sel))
        out[f"first_{kind}_time"] = min((c["time"] for c in sel), default=None)
    out["cracks"] = real
    return out


def analyse_pieces(mesh: SheetMesh, bond_state: np.ndarray, area: np.ndarray, active: np.ndarray | None = None) -> dict:
    """Broken pieces: connected components of intact bonds; the largest is the parent sheet."""
    n = mesh.node_count
    intact = bond_state == BOND_INTACT
    b = mesh.bonds[intact]
    g = sp.coo_matrix((np.ones(len(b)), (b[:, 0], b[:, 1])), shape=(n, n))
    count, labels = connected_components(g, directed=False)
    if active is not None:
        labels = np.where(active != 0, labels, -1)
    valid = labels >= 0
    areas = np.bincount(labels[valid], area[valid], count)
    sizes = np.bincount(labels[valid], minlength=count)
    order = np.argsort(areas)[::-1]
    pieces = order[1:][areas[order[1:]] > 0]
    piece_areas = areas[pieces]
    multi = piece_areas[sizes[pieces] > 1]
    diam = np.sqrt(4.0 * piece_areas / np.pi)
    return {
        "piece_count": int(len(pieces)),
        "piece_count_multi_particle": int(len(multi)),
        "parent_area": float(areas[order[0]]) if count else 0.0,
        "piece_area_total": float(piece_areas.sum()),
        "piece_area_mean": float(piece_areas.mean()) if len(pieces) else None,
        "piece_area_max": float(piece_areas.max()) if len(pieces) else None,
        "piece_diameter_median": float(np.median(diam)) if len(pieces) else None,
        "piece_diameter_max": float(diam.max()) if len(pieces) else None,
        "piece_areas": sorted((float(a) for a in piece_areas), reverse=True)[:500],
    }


__all__ = ["analyse_cracks", "analyse_pieces", "crack_geometry", "CrackGeometry"]
