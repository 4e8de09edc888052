"""Broken ice: the generated floe field, multi-floe meshes and floe-floe contact.

Tolerances: the field's concentration is set by bisection to 1e-9; momentum in a free collision is conserved
to float32 round-off of the pair forces (1e-4 of the initial momentum); a floe field at rest stays at rest.
"""

import numpy as np
import pytest

import rmib
from rmib.analysis.cracks import analyse_pieces
from rmib.calibration import Material, bending_stiffness, free_edge_moment_scale
from rmib.mesh import MeshError
from rmib.mesh.floes import FloeFieldSpec, floe_field, floes_mesh
from rmib.mesh.outline import signed_area

SPEC = FloeFieldSpec(width=60.0, height=40.0, origin=(-30.0, 0.0), concentration=0.6, mean_diameter=12.0,
                     relax=2, seed=3, min_gap=1.5, min_width=4.0, min_edge=0.5)


def _polygon_distance(a: np.ndarray, b: np.ndarray) -> float:
    """Distance between two disjoint convex polygons: the nearest vertex-edge pair."""
    def vertex_edges(p, q):
        a0, a1 = q, np.roll(q, -1, axis=0)
        d = a1 - a0
        t = np.clip(np.einsum("vkj,kj->vk", p[:, None] - a0[None], d) / np.einsum("kj,kj->k", d, d), 0, 1)
        foot = a0[None] + t[..., None] * d[None]
        return np.linalg.norm(p[:, None] - foot, axis=2).min()
    return min(vertex_edges(a, b), vertex_edges(b, a))


def test_floe_field_has_the_asked_concentration_size_and_gaps():
    field = floe_field(SPEC)
    count = round(0.6 * 60 * 40 / (np.pi / 4 * 12.0**2))
    assert abs(len(field.polygons) - count) <= 1  # a sliver may be dropped
    assert field.concentration == pytest.approx(0.6, abs=1e-9)
    assert sum(signed_area(p) for p in field.polygons) == pytest.approx(0.6 * 2400.0, rel=1e-9)
    assert field.mean_diameter == pytest.approx(12.0, rel=0.1)
    assert all(signed_area(p) > 0 for p in field.polygons)  # counter-clockwise
    lo, hi = np.array([-30.0, 0.0]), np.array([30.0, 40.0])
    assert all(((p >= lo - 1e-9) & (p <= hi + 1e-9)).all() for p in field.polygons)
    gaps = [_polygon_distance(a, b) for k, a in enumerate(field.polygons) for b in field.polygons[k + 1:]]
    assert min(gaps) == pytest.approx(field.gap, rel=1e-6)  # neighbours share one uniform gap
    assert field.gap >= SPEC.min_gap
    edges = [np.linalg.norm(np.roll(p, -1, axis=0) - p, axis=1).min() for p in field.polygons]
    assert min(edges) >= SPEC.min_edge


def test_floe_field_is_reproducible_per_seed():
    a, b = floe_field(SPEC), floe_field(SPEC)
    assert all(np.array_equal(p, q) for p, q in zip(a.polygons, b.polygons))
    c = floe_field(FloeFieldSpec(**{**SPEC.__dict__, "seed": 4}))
    assert not all(len(p) == len(q) and np.allclose(p, q) for p, q in zip(a.polygons, c.polygons))


def test_floe_field_refuses_what_it_cannot_build():
    with pytest.raises(MeshError, match=r"concentration = 0.99: .*allowed up to 0\.\d+"):
        floe_field(FloeFieldSpec(**{**SPEC.__dict__, "concentration": 0.99}))
    with pytest.raises(MeshError, match=r"mean_diameter = 500.0 m: .*allowed up to"):
        floe_field(FloeFieldSpec(**{**SPEC.__dict__, "mean_diameter": 500.0}))


def test_floes_mesh_joins_floes_without_bonds_between_them():
    field = floe_field(SPEC)
    mesh = floes_mesh(field.polygons, 1.5, lloyd_iterations=5)
    count, labels = mesh.floe_labels()
    assert count == len(field.polygons)
    assert (labels[mesh.bonds[:, 0]] == labels[mesh.bonds[:, 1]]).all()
    assert mesh.triangle_area.sum() == pytest.approx(field.concentration * 2400.0, rel=1e-9)
    # No two particles of different floes within contact reach at the start.
    r = mesh.contact_radius
    d = np.linalg.norm(mesh.points[:, None] - mesh.points[None], axis=2)
    other = labels[:, None] != labels[None]
    assert (d[other] > (r[:, None] + r[None])[other]).all()


def test_touching_explicit_floes_are_refused_with_their_indices():
    square = np.array([[0.0, 0.0], [6.0, 0.0], [6.0, 6.0], [0.0, 6.0]])
    floes_mesh([square, square + (9.0, 0.0)], 1.0)  # 3 m apart: fine
    with pytest.raises(MeshError, match=r"floes 0 and 1 touch near .*within their contact reach"):
        floes_mesh([square, square + (6.4, 0.0)], 1.0)


def test_case_floe_keys_are_checked():
    with pytest.raises(rmib.CaseError, match="polygon and floe_field are both given"):
        rmib.load_case("default", {"mesh.polygon": [[0, 0], [5, 0], [0, 5]],
                                   "mesh.floe_field": {"concentration": 0.5, "mean_diameter": 10.0}})
    with pytest.raises(rmib.CaseError, match=r"^mesh.floe_field.mean_diameter: missing; this key is required"):
        rmib.load_case("default", {"mesh.floe_field.concentration": 0.5})
    with pytest.raises(rmib.CaseError, match=r"mesh.floe_field.concentration"):
        rmib.load_case("default", {"mesh.floe_field": {"concentration": 1.5, "mean_diameter": 10.0}})
    case = rmib.load_case("default", {"mesh.floe_field": {"concentration": 0.97, "mean_diameter": 10.0},
                                      "mesh.refine": []})
    with pytest.raises(rmib.CaseError, match=r"^mesh.floe_field.concentration = 0.97: .*allowed up to"):
        rmib.Simulation(case, device="cpu")


def test_acute_corner_gets_no_false_edge_moment_scale():
    """A corner particle with two neighbours: its tangent plane passes through all three points, so it sees
    no curvature and its moment scale stays 1 (a round-off M_tt once gave 1e15 and broke bonds at rest)."""
    tri = np.array([[0.0, 0.0], [8.0, 0.0], [8.0, 2.5]])  # a 17 deg corner at the origin
    mesh = floes_mesh([tri], 0.8, lloyd_iterations=3)
    material = Material(1e9, 0.33, 0.3, 5e5, 5e5)
    scale = free_edge_moment_scale(mesh, bending_stiffness(mesh, material), material)
    two = np.diff(mesh.neighbor_offsets) == 2
    assert two.any()
    assert (scale[two] == 1.0).all()
    assert scale.max() <= 1.5  # corners stay within the straight-edge range (MAX_EDGE_MOMENT_SCALE)


def _two_floe_case(**extra):
    floes = [[[0.0, 0.0], [6.0, 0.0], [6.0, 6.0], [0.0, 6.0]], [[8.0, 0.5], [14.0, 0.5], [14.0, 6.5], [8.0, 6.5]]]
    return rmib.load_case("default", {"mesh.floes": floes, "mesh.spacing": 1.0, "mesh.refine": [],
                                      "mesh.lloyd_iterations": 5, "load": [], **extra})


@pytest.mark.parametrize("detection,thickness", [("grid", []), ("delaunay", []), ("grid", [0.3, 0.9])])
def test_free_floe_collision_conserves_momentum(detection, thickness):
    """Floe 0 at 1 m/s hits floe 1 at rest, no water, no gravity: pair forces cancel, so the total momentum
    stays; the collision hands momentum to floe 1 and kinetic energy does not grow. (Bonds are unbreakable
    here: edge-on at 1 m/s the elastic impact stress is ~1 MPa, and its reflection at the far edge is tension.)
    thickness: the floes' own (mesh.floe_thickness): a thin floe into one three times as thick."""
    case = _two_floe_case(**{"water.enabled": False, "run.gravity": 0.0, "contact.detection": detection,
                             "bond.breakable": False, "mesh.floe_thickness": thickness})
    sim = rmib.Simulation(case, device="cpu")
    _, floe = sim.mesh.floe_labels()
    mass = sim.model.host["mass"]
    first = floe == floe[np.argmin(sim.mesh.points[:, 0])]
    v = np.zeros((sim.model.particle_count, 3))
    v[first, 0] = 1.0
    sim.state.particle_v.assign(v.astype(np.float32))
    p0 = (mass[:, None] * v).sum(axis=0)
    ke0 = 0.5 * (mass * (v**2).sum(axis=1)).sum()
    sim.advance(4.0)
    v = sim.state.particle_v.numpy().astype(np.float64)
    p1 = (mass[:, None] * v).sum(axis=0)
    ke1 = 0.5 * (mass * (v**2).sum(axis=1)).sum()
    assert np.abs(p1 - p0).max() < 1e-4 * p0[0]
    second = (mass[~first] * v[~first, 0]).sum()
    assert second > 0.3 * p0[0], second / p0[0]  # they collided
    assert ke1 <= ke0 * (1 + 1e-6)


@pytest.mark.parametrize("thickness_cv", [0.0, 0.5])
def test_floe_field_at_rest_stays_at_rest(thickness_cv):
    """Floating floes of every shape, no load: nothing moves or breaks (each floe floats at its draft, also
    when each has its own thickness)."""
    field = {"concentration": 0.6, "mean_diameter": 12.0, "seed": 3, "thickness_cv": thickness_cv}
    case = rmib.load_case("default", {"mesh.width": 60.0, "mesh.height": 40.0, "mesh.origin": [-30.0, 0.0],
                                      "mesh.spacing": 1.5, "mesh.refine": [], "mesh.lloyd_iterations": 5,
                                      "mesh.floe_field": field, "load": [], "hold": []})
    sim = rmib.Simulation(case, device="cpu")
    sim.advance(0.5)
    assert (sim.state.bond_state.numpy() == 0).all()
    assert np.abs(sim.state.particle_v.numpy()).max() < 1e-5


def test_pieces_count_per_floe():
    """Each floe's largest component is its parent: an intact field has no pieces; cutting one floe in two
    makes one piece and one split floe."""
    field = floe_field(SPEC)
    mesh = floes_mesh(field.polygons, 1.5, lloyd_iterations=5)
    state = np.zeros(mesh.bond_count, np.int32)
    intact = analyse_pieces(mesh, state, mesh.particle_area)
    assert (intact["floe_count"], intact["piece_count"], intact["floes_split"]) == (len(field.polygons), 0, 0)
    assert intact["parent_area"] == pytest.approx(mesh.particle_area.sum())
    _, floe = mesh.floe_labels()
    x = mesh.points[:, 0]
    k = floe[np.argmax(np.bincount(floe))]  # the floe with the most particles
    cx = np.median(x[floe == k])
    cut = (floe[mesh.bonds[:, 0]] == k) & ((x[mesh.bonds[:, 0]] - cx) * (x[mesh.bonds[:, 1]] - cx) < 0)
    state[cut] = 1
    split = analyse_pieces(mesh, state, mesh.particle_area)
    assert (split["piece_count"], split["floes_split"]) == (1, 1)
    assert split["parent_area"] + split["piece_area_total"] == pytest.approx(mesh.particle_area.sum())


def test_relax_0_gives_poisson_voronoi_cells():
    """Uniform seeds without relaxation: the cells are a Poisson-Voronoi tessellation, whose normalised cell
    area has variance 0.280 (Gilbert 1962; Tanemura 2003), CV 0.529. Cells touching the domain's sides are
    left out; 1,500 seeds give ~1,300 cells, so the CV is known to ~0.015."""
    from rmib.mesh.floes import _cell_polygon, _cell_rows, _lloyd

    rng = np.random.default_rng(7)
    lo, hi = np.zeros(2), np.array([100.0, 100.0])

    def inner_areas(seeds):
        polygons = [_cell_polygon(rows, 0.0, p) for rows, p in zip(_cell_rows(seeds, lo, hi), seeds)]
        return np.array([signed_area(q) for q in polygons if (q > 1e-9).all() and (q < 100.0 - 1e-9).all()])

    seeds = rng.random((1500, 2)) * 100.0
    areas = inner_areas(seeds)
    assert len(areas) > 1200
    assert areas.std() / areas.mean() == pytest.approx(0.529, abs=0.04)
    relaxed = inner_areas(_lloyd(seeds, lo, hi, 2))  # relaxed seeds give more even cells
    assert relaxed.std() / relaxed.mean() < 0.7 * areas.std() / areas.mean()  # measured: 0.32 against 0.53


def test_floe_corner_crushes_on_impact():
    """contact.ice_ice_crushing_pressure = 0.1 MPa: a free diamond floe (18 m^2) hits a free 8 x 7 m floe corner
    first at 1 m/s (no water or gravity, unbreakable). The corner crushes: the peak contact force is near
    the wedge's limit-momentum load (½ mu v² = p h δ², F = 2 p h δ: 15.0 kN; measured 1.35x at this 0.4 m
    lattice, 1.22-1.29x at 0.25 m), the floes part at 0.03 of the approach speed (0.98 without crushing)
    and momentum is kept but for the crushed-through particles' own."""
    floes = [[[0, 1.5], [3, 4.5], [0, 7.5], [-3, 4.5]], [[-4, -6], [4, -6], [4, 1.0], [-4, 1.0]]]
    case = rmib.load_case("default", {
        "mesh.floes": floes, "mesh.spacing": 0.4, "mesh.refine": [], "mesh.lloyd_iterations": 5, "load": [],
        "hold": [], "water.enabled": False, "run.gravity": 0.0, "bond.breakable": False,
        "contact.ice_ice_crushing_pressure": 1e5})
    sim = rmib.Simulation(case, device="cpu")
    _, floe = sim.mesh.floe_labels()
    a = floe == floe[np.argmax(sim.mesh.points[:, 1])]
    mass = sim.model.host["mass"]
    v = np.zeros((sim.model.particle_count, 3))
    v[a, 1] = -1.0
    sim.state.particle_v.assign(v.astype(np.float32))
    peak = 0.0
    while sim.state.time < 1.3:
        sim.step(5)
        act = sim.active.astype(bool)
        peak = max(peak, abs(float(sim.state.particle_f.numpy()[a & act, 1].sum())))
    m_a, m_b = mass[a].sum(), mass[~a].sum()
    ph = 1e5 * case.ice.thickness
    delta = np.sqrt(0.5 * m_a * m_b / (m_a + m_b) / ph)
    assert 0.9 < peak / (2.0 * ph * delta) < 1.6, peak / (2.0 * ph * delta)
    vel = sim.state.particle_v.numpy().astype(np.float64)
    act = sim.active.astype(bool)
    v_a = (mass[a & act] * vel[a & act, 1]).sum() / mass[a & act].sum()
    v_b = (mass[~a & act] * vel[~a & act, 1]).sum() / mass[~a & act].sum()
    assert 0.0 <= v_a - v_b < 0.1  # parting slowly: the impact was nearly plastic
    assert (~act).sum() >= 1  # the corner particle crushed through
    lost = mass[~act].sum() * 1.0
    assert abs((mass[act] * vel[act, 1]).sum() + m_a) <= lost + 1e-4 * m_a
