"""Floes of their own thickness (mesh.floe_thickness, mesh.floe_field.thickness_cv; docs/structures.md).

Tolerances: a floe given its own thickness h is the same model as a sheet of thickness h (arrays to 1e-6,
float32; a loaded, floating run to 1e-4 of its largest displacement); each floe floats at its own draft (net
force at the start below 1e-5 of its weight); the field's area-weighted mean thickness is ice.thickness to 1e-12.
"""

import numpy as np
import pytest

import rmib
from rmib.sim.builder import case_floe_field, floe_thicknesses, mesh_case, particle_thickness

SQUARE = [[0.0, 0.0], [8.0, 0.0], [8.0, 6.0], [0.0, 6.0]]
RIGHT = [[9.5, 0.0], [17.5, 0.0], [17.5, 6.0], [9.5, 6.0]]
BASE = {"mesh.spacing": 1.0, "mesh.refine": [], "mesh.lloyd_iterations": 5, "hold": []}
# A growing patch load in the middle of the square floe.
LOAD = [{"shape": "disk", "center": [4.0, 3.0], "radius": 1.0, "rate": [0.0, 0.0, -4.0e4]}]


def _case(**extra):
    return rmib.load_case("default", {**BASE, "load": [], **extra})


def test_a_floe_of_its_own_thickness_is_the_sheet_of_that_thickness(device):
    """ice.thickness = 0.3 with the floe's own 0.6 must give the model (masses, drafts, stiffnesses, failure
    scales, dashpots) and the loaded, floating run of ice.thickness = 0.6: the per-floe path is the sheet."""
    own = rmib.Simulation(_case(**{"mesh.floes": [SQUARE], "mesh.floe_thickness": [0.6], "load": LOAD,
                                   "bond.breakable": False}), device=device)
    sheet = rmib.Simulation(_case(**{"mesh.floes": [SQUARE], "ice.thickness": 0.6, "load": LOAD,
                                     "bond.breakable": False, "run.dt": own.dt}), device=device)
    assert own.dt == pytest.approx(sheet.dt, rel=1e-9)
    for name in ("particle_mass", "particle_z0", "bond_k", "bond_c", "particle_bend_k", "particle_bend_c",
                 "particle_moment_scale", "particle_heave_c", "particle_thickness"):
        np.testing.assert_allclose(getattr(own.model, name).numpy(), getattr(sheet.model, name).numpy(),
                                   rtol=1e-6, err_msg=name)
    own.advance(0.5)
    sheet.advance(0.5)
    u_own, u_sheet = own.state.particle_u.numpy(), sheet.state.particle_u.numpy()
    assert np.abs(u_sheet[:, 2]).max() > 1e-3  # the load bent it
    np.testing.assert_allclose(u_own, u_sheet, atol=1e-4 * np.abs(u_sheet).max())


def test_floes_float_at_their_own_draft(device):
    """Two floes, 0.9 m and 0.3 m thick (given in that order, the thick one on the right): each particle
    carries its floe's thickness, sits at its floe's draft, and the pair stays at rest."""
    sim = rmib.Simulation(_case(**{"mesh.floes": [RIGHT, SQUARE], "mesh.floe_thickness": [0.9, 0.3]}), device=device)
    x = sim.mesh.points[:, 0]
    h = sim.model.particle_thickness.numpy()
    assert (h[x > 9.0] == np.float32(0.9)).all() and (h[x < 8.5] == np.float32(0.3)).all()
    ice, water = sim.case.ice, sim.case.water
    z0 = sim.model.particle_z0.numpy()
    np.testing.assert_allclose(z0, water.level - (ice.density / water.density - 0.5) * h, rtol=1e-6, atol=1e-7)
    mass = sim.model.host["mass"]
    np.testing.assert_allclose(mass, ice.density * sim.model.host["thickness"] * sim.mesh.particle_area)
    sim.advance(0.3)
    assert np.abs(sim.state.particle_u.numpy()[:, 2]).max() < 1e-4
    assert np.abs(sim.state.particle_v.numpy()).max() < 1e-4


def _field_case(**field):
    spec = {"concentration": 0.4, "mean_diameter": 6.0, "seed": 5, "thickness_cv": 0.3, **field}
    return _case(**{"mesh.width": 60.0, "mesh.height": 40.0, "mesh.origin": [0.0, 0.0], "mesh.spacing": 0.5,
                    "mesh.floe_field": spec})


def test_field_thickness_draw_keeps_the_ice_volume():
    case = _field_case()
    areas = case_floe_field(case).areas
    h = floe_thicknesses(case)
    assert len(h) == len(areas) >= 30
    assert np.sum(h * areas) / areas.sum() == pytest.approx(case.ice.thickness, rel=1e-12)
    cv = h.std() / h.mean()
    assert 0.18 < cv < 0.42, cv  # a lognormal draw with cv 0.3 (~0.04 sampling spread at this count)
    assert np.array_equal(h, floe_thicknesses(case))  # reproducible
    other = floe_thicknesses(_field_case(seed=6))
    assert len(other) != len(h) or not np.allclose(other, h)
    assert floe_thicknesses(_field_case(thickness_cv=0.0)) is None


def test_particles_of_a_floe_share_its_thickness():
    case = _field_case(mean_diameter=12.0, thickness_cv=0.5)
    mesh = mesh_case(case)
    h = particle_thickness(case, mesh)
    count, floe = mesh.floe_labels()
    per_floe = [np.unique(h[floe == k]) for k in range(count)]
    assert all(len(u) == 1 for u in per_floe)  # one thickness per floe
    assert sorted(u[0] for u in per_floe) == pytest.approx(sorted(floe_thicknesses(case)))


def test_floe_thickness_keys_are_checked():
    with pytest.raises(rmib.CaseError, match=r"mesh.floe_thickness: 1 values for 2 floes; allowed: one thickness"):
        _case(**{"mesh.floes": [SQUARE, RIGHT], "mesh.floe_thickness": [0.5]})
    with pytest.raises(rmib.CaseError, match=r"mesh.floe_thickness"):
        _case(**{"mesh.floes": [SQUARE], "mesh.floe_thickness": [-0.5]})
    with pytest.raises(rmib.CaseError, match=r"mesh.floe_field.thickness_cv"):
        _case(**{"mesh.floe_field": {"concentration": 0.5, "mean_diameter": 10.0, "thickness_cv": 1.5}})
    case = _case(**{"mesh.floes": [SQUARE, RIGHT], "mesh.floe_thickness": [0.3, 0.6], "bond.model": "thesis",
                    "ice.poisson_ratio": 0.2})
    with pytest.raises(rmib.CaseError, match=r"bond.model = 'thesis': .*need bond.model = 'calibrated'"):
        rmib.Simulation(case, device="cpu")
