"""The heave's added mass (water.heave_added_mass = C_a, physics.md section 4): a particle in the water moves
vertically with (1 + C_a) x its inertia, the added water driven by the waves' vertical acceleration a_w:
(m + m_a) a_z = f_z + m_a a_w.

- Free heave (T3b): period 2 pi sqrt((1 + C_a) m / (rho_w g A)), measured within 3e-8 (C_a = 1: 1.4722 s).
- The energy of the undamped heave, its kinetic part with the added mass, is conserved.
- A free floe in a long wave heaves A sinc(kL/2) (1 - C_a e) / (1 - (1 + C_a) e), e = rho_i h k / rho_w (the
  water's acceleration drives the added mass, so the floe still follows the surface): C_a = 3 at
  lambda = 100 m measured 0.9988 x it, 0.948 x the response without the drive.
- Out of the water a particle falls under its own weight alone.
"""

import math

import numpy as np
import pytest

import rmib
from rmib.validation import run_validation

RHO_W, RHO_I, H = 1025.0, 920.0, 0.3
SHEET = ["mesh.width=10", "mesh.height=8", "mesh.origin=[0,0]", "mesh.spacing=1.0", "mesh.refine=[]", "load=[]",
         "hold=[]", "mesh.lloyd_iterations=3", "bond.breakable=false", "contact.detection=none"]


def test_free_heave_period_carries_the_added_mass():
    records = run_validation(quick=True, overrides=["water.heave_added_mass=1.0"], only=["T3b"], echo=lambda _: None)
    period = next(r for r in records if r["name"] == "T3b.heave_period")
    assert period["expected"] == pytest.approx(2 * math.pi * math.sqrt(2 * RHO_I * H / (RHO_W * 9.81)), rel=1e-12)
    for r in records:
        assert r["measured"] == pytest.approx(r["expected"], rel=1e-5), r


def test_undamped_heave_conserves_energy_with_the_added_mass():
    sim = rmib.Simulation("default", device="cpu", overrides=[
        *SHEET, "water.heave_added_mass=1.5", "water.heave_damping_ratio=0", "water.vertical_drag=0",
        "water.skin_drag=0", "water.form_drag=0", "bond.damping_ratio=0"])
    rest = sim.energy().total
    u = sim.state.particle_u.numpy()
    u[:, 2] += 0.02
    sim.state.particle_u.assign(u)
    totals, kinetic = [], []
    for _ in range(60):  # ~3 heave periods (1.32 s each)
        sim.step(int(0.07 / sim.dt))
        e = sim.energy()
        totals.append(e.total)
        kinetic.append(e.kinetic)
    swing = max(kinetic)  # the heave's energy, all kinetic at the water line
    assert swing == pytest.approx(RHO_W * 9.81 * 80.0 * 0.02**2 / 2, rel=0.01)  # rho_w g A lift^2 / 2 = 161 J
    assert (max(totals) - min(totals)) / swing < 2e-3
    assert min(totals) > rest


def test_a_floe_follows_a_long_wave_with_its_added_mass():
    A, lam, L, ca = 0.3, 100.0, 10.0, 3.0
    sim = rmib.Simulation("default", device="cpu", overrides=[
        f"mesh.width={L}", f"mesh.height={L}", "mesh.origin=[0,0]", "mesh.spacing=1.0", "mesh.refine=[]", "load=[]",
        "hold=[]", "bond.breakable=false", f"water.waves=[{{amplitude={A}, wavelength={lam}}}]",
        "water.wave_ramp_time=8.0", "contact.detection=none", f"water.heave_added_mass={ca}"])
    T = sim.model.info["waves"][0]["period"]
    m = sim.model.host["mass"]
    heave = []
    while sim.state.time < 4 * T:
        sim.step(100)
        if sim.state.time > 2 * T:
            heave.append(float(m @ sim.displacements[:, 2] / m.sum()))
    k = 2 * math.pi / lam
    e = RHO_I * H * k / RHO_W
    sinc = math.sin(k * L / 2) / (k * L / 2)
    amplitude = 0.5 * (max(heave) - min(heave))
    assert amplitude / (A * sinc * (1 - ca * e) / (1 - (1 + ca) * e)) == pytest.approx(1.0, abs=0.01)
    assert amplitude / (A * sinc / (1 - (1 + ca) * e)) < 0.96  # not as if the added water stood still


def test_out_of_the_water_a_particle_falls_under_its_own_weight():
    sim = rmib.Simulation("default", device="cpu", overrides=[*SHEET, "water.heave_added_mass=2.0"])
    u = sim.state.particle_u.numpy()
    u[:, 2] += 2.0  # the whole sheet 2 m up: dry
    sim.state.particle_u.assign(u)
    steps = 200
    sim.step(steps)
    t = steps * sim.dt
    np.testing.assert_allclose(sim.velocities[:, 2], -9.81 * t, rtol=1e-4)
    dry = rmib.Simulation("default", device="cpu", overrides=[*SHEET, "water.heave_added_mass=2.0",
                                                              "water.enabled=false"])
    assert dry.model.heave_added_mass == 0.0
