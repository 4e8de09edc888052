"""Crack extraction and classification (rmib.analysis.cracks) on cracks cut by hand into a real mesh."""

from __future__ import annotations

import numpy as np
import pytest

from rmib.analysis.cracks import analyse_cracks, analyse_pieces, crack_geometry, crack_segments
from rmib.config import load_case
from rmib.sim.builder import mesh_case
from rmib.sim.model import BOND_BROKEN, BOND_INTACT


@pytest.fixture(scope="module")
def mesh():
    case = load_case(None, ["mesh.width=30", "mesh.height=30", "mesh.origin=[-15,-15]", "mesh.spacing=0.6",
                            "mesh.refine=[]", "mesh.lloyd_iterations=5"])
    return mesh_case(case)


def _crossing(mesh, inside):
    """Bonds with one end inside a region and one outside: the crack along the region's boundary."""
    b = mesh.bonds
    return inside[b[:, 0]] != inside[b[:, 1]]


def test_radial_and_circumferential_cracks(mesh):
    p = mesh.points
    r = np.hypot(p[:, 0], p[:, 1])
    ring = _crossing(mesh, r < 5.0)  # circle of radius 5 m
    # A straight radial cut along +x from r = 6 m to r = 12 m (bonds crossing y = 0 there).
    b = mesh.bonds
    mid = 0.5 * (p[b[:, 0]] + p[b[:, 1]])
    ray = (np.sign(p[b[:, 0], 1]) != np.sign(p[b[:, 1], 1])) & (mid[:, 0] > 6.0) & (mid[:, 0] < 12.0)
    state = np.full(mesh.bond_count, BOND_INTACT, np.int32)
    state[ring | ray] = BOND_BROKEN
    t = np.where(ring, 2.0, np.where(ray, 1.0, -1.0))
    out = analyse_cracks(mesh, state, t, lambda times: np.zeros((len(np.atleast_1d(times)), 2)))
    assert out["radial_count"] == 1 and out["circumferential_count"] == 1
    assert out["radial_length"] == pytest.approx(6.0, rel=0.15)
    assert out["circumferential_length"] == pytest.approx(2 * np.pi * 5.0, rel=0.15)
    assert out["first_radial_time"] == 1.0 and out["first_circumferential_time"] == 2.0
    # The ring cuts out a disk piece of pi 5^2 m^2; the radial cut alone makes no piece.
    pieces = analyse_pieces(mesh, state, mesh.particle_area)
    assert pieces["piece_count"] == 1
    assert pieces["piece_area_max"] == pytest.approx(np.pi * 25.0, rel=0.06)
    assert pieces["parent_area"] + pieces["piece_area_total"] == pytest.approx(900.0, rel=1e-9)


def test_rigid_pieces_part_what_a_bar_still_links(mesh):
    """The ring's disk is a piece by both counts; with one crossing bond left intact the bond graph joins it
    to the sheet again, but that bond lies in no intact triangle (each triangle across the ring has two
    crossing edges): a pin-jointed bar, so the rigid count still parts the disk. Areas: the disk's triangles."""
    from rmib.analysis.cracks import rigid_pieces

    p = mesh.points
    inside = np.hypot(p[:, 0], p[:, 1]) < 5.0
    ring = _crossing(mesh, inside)
    state = np.where(ring, BOND_BROKEN, BOND_INTACT).astype(np.int32)
    cut = analyse_pieces(mesh, state, mesh.particle_area)
    assert cut["piece_count"] == 1 and cut["rigid_piece_count"] == 1
    tri_in = inside[mesh.triangles].all(axis=1)
    q = p[mesh.triangles[tri_in]]
    e1, e2 = q[:, 1] - q[:, 0], q[:, 2] - q[:, 0]
    disk = 0.5 * np.abs(e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]).sum()
    assert cut["rigid_piece_area_max"] == pytest.approx(disk, rel=1e-12)
    state[np.flatnonzero(ring)[0]] = BOND_INTACT  # one bar across the crack
    bar = analyse_pieces(mesh, state, mesh.particle_area)
    assert bar["piece_count"] == 0 and bar["rigid_piece_count"] == 1
    assert rigid_pieces(mesh, np.full(mesh.bond_count, BOND_INTACT, np.int32))["rigid_piece_count"] == 0
    # a particle out of the ice takes its triangles with it: the disk's centre one leaves a hole, not a piece
    active = np.ones(mesh.node_count, np.int32)
    active[np.argmin(np.hypot(p[:, 0], p[:, 1]))] = 0
    assert rigid_pieces(mesh, state, active)["rigid_piece_area_max"] < disk


def test_front_parallel_cracks_for_a_plane(mesh):
    # For a plane facing +y, a crack along x (parallel to the front) is 'circumferential'.
    p = mesh.points
    state = np.where(_crossing(mesh, p[:, 1] < 2.0), BOND_BROKEN, BOND_INTACT).astype(np.int32)
    out = analyse_cracks(mesh, state, np.zeros(mesh.bond_count), None, front_direction=[1.0, 0.0])
    assert out["circumferential_count"] == 1 and out["radial_count"] == 0
    assert out["circumferential_length"] == pytest.approx(30.0, rel=0.15)


def test_crack_path_is_traced_through_edge_midpoints(mesh):
    # A straight cut: the traced path runs through the crossed edges' midpoints, which zigzag about the
    # cut by up to half a bond (measured +15 % on this mesh; the centroid-to-centroid dual path is +28 %).
    p = mesh.points
    broken = _crossing(mesh, p[:, 0] < 0.3)
    a, b, owner = crack_segments(crack_geometry(mesh), broken)
    assert np.linalg.norm(b - a, axis=1).sum() == pytest.approx(30.0 * 1.15, rel=0.05)
    assert set(owner) <= set(np.nonzero(broken)[0])
