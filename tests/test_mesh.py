"""Tests for rmib.mesh: outline validation, mesh generation, derived arrays."""

import numpy as np
import pytest

from rmib.mesh import (
    MeshError,
    Outline,
    RefineRegion,
    generate_mesh,
    mesh_from_arrays,
    rectangle_outline,
    regular_triangular_lattice,
    validate_outline,
)
from rmib.mesh.geometry import triangle_areas


def _circle(r, n=48, c=(0.0, 0.0)):
    t = np.linspace(0.0, 2.0 * np.pi, n, endpoint=False)
    return np.c_[c[0] + r * np.cos(t), c[1] + r * np.sin(t)]


@pytest.fixture(scope="module")
def rect_mesh():
    return generate_mesh(rectangle_outline(40.0, 20.0, origin=(5.0, -3.0)), 1.0)


@pytest.fixture(scope="module")
def rect_mesh_raw():
    return generate_mesh(rectangle_outline(40.0, 20.0, origin=(5.0, -3.0)), 1.0, lloyd_iterations=0)


@pytest.fixture(scope="module")
def holed_outline():
    return Outline(_circle(20.0), holes=(_circle(4.0, 24, c=(5.0, 0.0)), [[-12, -2], [-8, -2], [-8, 2], [-12, 2]]))


@pytest.fixture(scope="module")
def holed_mesh(holed_outline):
    return generate_mesh(holed_outline, 1.2)


# ----------------------------------------------------------------------------- areas, topology


def test_particle_area_sums_to_floe_area(rect_mesh, holed_mesh, holed_outline):
    assert rect_mesh.particle_area.sum() == pytest.approx(800.0, rel=1e-9)
    assert holed_mesh.particle_area.sum() == pytest.approx(holed_outline.area, rel=1e-9)
    assert holed_mesh.stats().area == pytest.approx(holed_outline.area, rel=1e-9)
    assert (rect_mesh.particle_area > 0).all()


def test_euler_relation(rect_mesh, holed_mesh):
    m = rect_mesh
    assert m.bond_count == m.node_count + m.triangle_count - 1
    assert 2.8 < m.bond_count / m.node_count < 3.0
    # Two holes: V - E + F = 1 - 2.
    h = holed_mesh
    assert h.node_count - h.bond_count + h.triangle_count == -1


def test_bonds_unique_sorted(rect_mesh):
    b = rect_mesh.bonds
    assert b.dtype == np.int32 and rect_mesh.triangles.dtype == np.int32
    assert (b[:, 0] < b[:, 1]).all()
    keys = b[:, 0].astype(np.int64) * rect_mesh.node_count + b[:, 1]
    assert (np.diff(keys) > 0).all()


def test_triangles_counter_clockwise(holed_mesh):
    assert (triangle_areas(holed_mesh.points, holed_mesh.triangles) > 0).all()


def test_bond_triangle_area_is_sum_of_adjacent(holed_mesh):
    m = holed_mesh
    area = triangle_areas(m.points, m.triangles)
    expected = {}
    for t, tri in enumerate(m.triangles):
        for a, b in ((tri[0], tri[1]), (tri[1], tri[2]), (tri[2], tri[0])):
            key = (min(a, b), max(a, b))
            expected[key] = expected.get(key, 0.0) + area[t]
    got = dict(zip(map(tuple, m.bonds.tolist()), m.bond_triangle_area))
    assert got.keys() == expected.keys()
    np.testing.assert_allclose([got[k] for k in expected], list(expected.values()), rtol=1e-12)


def test_boundary_flags(rect_mesh, holed_mesh, holed_outline):
    m = rect_mesh
    p = m.points
    on_edge = (
        np.isclose(p[:, 0], 5.0) | np.isclose(p[:, 0], 45.0) | np.isclose(p[:, 1], -3.0) | np.isclose(p[:, 1], 17.0)
    )
    np.testing.assert_array_equal(m.node_is_boundary, on_edge)
    # Boundary bonds have one triangle and both ends on the boundary; their lengths sum to the perimeter.
    assert m.node_is_boundary[m.bonds[m.bond_is_boundary]].all()
    np.testing.assert_allclose(m.bond_length[m.bond_is_boundary].sum(), 120.0, rtol=1e-12)
    h = holed_mesh
    perimeter = sum(np.hypot(*(np.roll(r, -1, 0) - r).T).sum() for r in holed_outline.rings)
    np.testing.assert_allclose(h.bond_length[h.bond_is_boundary].sum(), perimeter, rtol=1e-12)
    # Boundary bond area is a single triangle: less than interior bond areas on average.
    assert h.bond_triangle_area[h.bond_is_boundary].mean() < h.bond_triangle_area[~h.bond_is_boundary].mean()


def test_csr_consistency(holed_mesh):
    m = holed_mesh
    n, b = m.node_count, m.bond_count
    off, idx, bid = m.neighbor_offsets, m.neighbor_index, m.neighbor_bond
    assert off.shape == (n + 1,) and off[0] == 0 and off[-1] == 2 * b
    assert idx.dtype == np.int32 and bid.dtype == np.int32 and off.dtype == np.int32
    assert (np.bincount(bid, minlength=b) == 2).all()
    node = np.repeat(np.arange(n), np.diff(off))
    pair = np.sort(np.c_[node, idx], axis=1)
    np.testing.assert_array_equal(pair, m.bonds[bid])
    # Ring CSR: each triangle appears once in the ring of each of its three nodes.
    roff, rtri = m.ring_offsets, m.ring_triangles
    assert roff[-1] == 3 * m.triangle_count
    ring_node = np.repeat(np.arange(n), np.diff(roff))
    assert (m.triangles[rtri] == ring_node[:, None]).any(axis=1).all()
    assert (np.bincount(rtri, minlength=m.triangle_count) == 3).all()


# ----------------------------------------------------------------------------- quality


def test_quad_diagonals_are_the_apexes_opposite_each_interior_bond(holed_mesh):
    """Against a loop over the bonds: the two triangles holding both ends of an interior bond give the pair of
    their third vertices; boundary bonds (one triangle) give none, nor does a pair that is a bond itself."""
    tris = [set(t) for t in holed_mesh.triangles.tolist()]
    bonds = set(map(tuple, holed_mesh.bonds.tolist()))
    expected = set()
    for i, j in bonds:
        apexes = [(t - {i, j}).pop() for t in tris if i in t and j in t]
        if len(apexes) == 2:
            pair = tuple(sorted(apexes))
            if pair not in bonds:
                expected.add(pair)
    got = holed_mesh.quad_diagonals()
    assert got.dtype == np.int64 and np.all(got[:, 0] < got[:, 1])
    assert set(map(tuple, got.tolist())) == expected and len(got) == len(expected)
    assert 0.99 * (~holed_mesh.bond_is_boundary).sum() < len(expected) <= (~holed_mesh.bond_is_boundary).sum()


def test_mean_edge_length_matches_spacing(rect_mesh, holed_mesh):
    assert rect_mesh.stats().edge_length_mean == pytest.approx(1.0, rel=0.10)
    assert holed_mesh.stats().edge_length_mean == pytest.approx(1.2, rel=0.10)
    big = generate_mesh(rectangle_outline(60.0, 30.0), 0.82)
    assert big.stats().edge_length_mean == pytest.approx(0.82, rel=0.05)


def test_min_angle_after_lloyd(rect_mesh, holed_mesh, rect_mesh_raw):
    assert rect_mesh_raw.stats().min_angle_deg >= 29.9
    assert rect_mesh.stats().min_angle_deg >= 25.0
    assert holed_mesh.stats().min_angle_deg >= 25.0


def test_lloyd_reduces_edge_length_spread(rect_mesh, rect_mesh_raw):
    s0, s1 = rect_mesh_raw.stats(), rect_mesh.stats()
    assert s1.node_count == s0.node_count
    assert s1.edge_length_std / s1.edge_length_mean < 0.8 * (s0.edge_length_std / s0.edge_length_mean)
    # Boundary nodes stay fixed during smoothing.
    np.testing.assert_array_equal(
        rect_mesh.points[rect_mesh.node_is_boundary], rect_mesh_raw.points[rect_mesh_raw.node_is_boundary]
    )


@pytest.mark.parametrize(
    "region",
    [
        RefineRegion("disk", 0.3, center=(30.0, 15.0), radius=4.0),
        RefineRegion("band", 0.4, p0=(0.0, 10.0), p1=(60.0, 20.0), half_width=1.0),
    ],
)
def test_refine_region_has_shorter_edges(region):
    m = generate_mesh(rectangle_outline(60.0, 30.0), 1.5, refine=[region])
    mid = m.points[m.bonds].mean(axis=1)
    dist = region.distance(mid)
    inside, far = m.bond_length[dist == 0].mean(), m.bond_length[dist > 15].mean()
    assert inside == pytest.approx(region.spacing, rel=0.2)
    assert far == pytest.approx(1.5, rel=0.1)
    assert m.stats().min_angle_deg >= 22.0
    assert m.particle_area.sum() == pytest.approx(1800.0, rel=1e-9)


def test_deterministic(holed_outline):
    a = generate_mesh(holed_outline, 2.0, refine=[RefineRegion("disk", 0.8, center=(-5.0, 8.0), radius=2.0)])
    b = generate_mesh(holed_outline, 2.0, refine=[RefineRegion("disk", 0.8, center=(-5.0, 8.0), radius=2.0)])
    np.testing.assert_array_equal(a.points, b.points)
    np.testing.assert_array_equal(a.triangles, b.triangles)
    np.testing.assert_array_equal(a.bonds, b.bonds)


def test_outline_orientation_normalised():
    cw = Outline([[0, 0], [0, 1], [1, 1], [1, 0], [0, 0]])
    assert len(cw.exterior) == 4
    x, y = cw.exterior.T
    assert 0.5 * (x @ np.roll(y, -1) - np.roll(x, -1) @ y) > 0
    m = generate_mesh(cw, 0.2)
    assert m.particle_area.sum() == pytest.approx(1.0, rel=1e-9)


# ----------------------------------------------------------------------------- lattice, arrays


def test_regular_lattice_edges_exact():
    m = regular_triangular_lattice(10.0, 8.0, 0.5)
    np.testing.assert_allclose(m.bond_length, 0.5, rtol=1e-12)
    s = m.stats()
    assert s.min_angle_deg == pytest.approx(60.0, abs=1e-9)
    assert m.bond_count == m.node_count + m.triangle_count - 1
    assert (m.points[:, 0] >= 0).all() and (m.points[:, 0] <= 10.0 + 1e-9).all()
    assert (m.points[:, 1] <= 8.0 + 1e-9).all()
    assert m.particle_area.sum() == pytest.approx(m.triangle_count * np.sqrt(3) / 4 * 0.25, rel=1e-12)
    interior = ~m.node_is_boundary
    assert (np.diff(m.neighbor_offsets)[interior] == 6).all()
    np.testing.assert_allclose(m.particle_area[interior], np.sqrt(3) / 2 * 0.25, rtol=1e-12)


def test_mesh_from_arrays_fixes_orientation_and_rejects_bad_input():
    pts = [[0, 0], [1, 0], [1, 1], [0, 1]]
    m = mesh_from_arrays(pts, [[0, 2, 1], [0, 2, 3]])
    assert (triangle_areas(m.points, m.triangles) > 0).all()
    np.testing.assert_array_equal(m.bonds, [[0, 1], [0, 2], [0, 3], [1, 2], [2, 3]])
    np.testing.assert_allclose(m.bond_triangle_area, [0.5, 1.0, 0.5, 0.5, 0.5])
    np.testing.assert_array_equal(m.bond_is_boundary, [True, False, True, True, True])
    with pytest.raises(MeshError, match="not used"):
        mesh_from_arrays(pts + [[3, 3]], [[0, 1, 2], [0, 2, 3]])
    with pytest.raises(MeshError, match="degenerate"):
        mesh_from_arrays([[0, 0], [1, 0], [2, 0]], [[0, 1, 2]])


def test_stats_format(rect_mesh):
    s = rect_mesh.stats()
    d = s.as_dict()
    assert d["node_count"] == rect_mesh.node_count and set(d) >= {"min_angle_deg", "edge_length_std"}
    text = s.format()
    assert "nodes" in text and "min angle" in text and text.count("\n") >= 4


# ----------------------------------------------------------------------------- validation errors


SQUARE = [[0, 0], [10, 0], [10, 10], [0, 10]]


@pytest.mark.parametrize(
    "outline, match",
    [
        (Outline([[0, 0], [1, 0]]), "fewer than 3"),
        (Outline([[0, 0], [1, np.nan], [0, 1]]), "non-finite"),
        (Outline([[0, 0], [1, np.inf], [0, 1]]), "non-finite"),
        (Outline([[0, 0], [1, 1], [2, 2]]), "zero area"),
        (Outline([[0, 0], [1, 1], [1, 0], [0, 1]]), "exterior is self-intersecting"),  # bow-tie
        (Outline([[0, 0], [4, 0], [4, 4], [2, 4], [2, -1], [0, 4]]), "self-intersecting"),
        (Outline([[0, 0], [2, 0], [1, 0], [1, 1]]), "self-intersecting"),  # folds back
        (Outline([[0, 0], [1, 0], [1, 0], [0, 1]]), "zero-length"),
        (Outline(SQUARE, holes=([[2, 2], [4, 4], [4, 2], [2, 4]],)), "hole 0 is self-intersecting"),
        (Outline(SQUARE, holes=([[8, 2], [12, 2], [12, 4], [8, 4]],)), "hole 0 is not strictly inside"),
        (Outline(SQUARE, holes=([[20, 2], [22, 2], [22, 4], [20, 4]],)), "hole 0 is not strictly inside"),
        (Outline(SQUARE, holes=([[0, 2], [2, 2], [2, 4], [0, 4]],)), "hole 0 is not strictly inside"),
        (
            Outline(SQUARE, holes=([[2, 2], [5, 2], [5, 5], [2, 5]], [[4, 4], [7, 4], [7, 7], [4, 7]])),
            "holes 0 and 1 overlap",
        ),
        (
            Outline(SQUARE, holes=([[2, 2], [8, 2], [8, 8], [2, 8]], [[4, 4], [5, 4], [5, 5], [4, 5]])),
            "holes 0 and 1 overlap",
        ),
    ],
)
def test_validate_outline_errors(outline, match):
    with pytest.raises(MeshError, match=match) as err:
        validate_outline(outline)
    assert "\n" not in str(err.value)
    assert isinstance(err.value, ValueError)
    with pytest.raises(MeshError):
        generate_mesh(outline, 1.0)


def test_bow_tie_message_names_edges():
    with pytest.raises(MeshError, match=r"edge \d .*crosses edge \d"):
        validate_outline(Outline([[0, 0], [1, 1], [1, 0], [0, 1]]))


def test_valid_outlines_pass(holed_outline):
    validate_outline(rectangle_outline(3.0, 2.0))
    validate_outline(holed_outline)


def test_bad_parameters():
    with pytest.raises(MeshError, match="spacing"):
        generate_mesh(rectangle_outline(1, 1), 0.0)
    with pytest.raises(MeshError, match="shape"):
        Outline(np.zeros((3, 3)))
    with pytest.raises(MeshError, match="kind"):
        RefineRegion("square", 0.1)
    with pytest.raises(MeshError, match="radius"):
        RefineRegion("disk", 0.1)
