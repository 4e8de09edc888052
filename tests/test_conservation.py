"""Conservation laws of the explicit scheme: energy (undamped) and linear/angular momentum."""

from __future__ import annotations

import numpy as np

from rmib.simulation import Simulation

SMALL = ["mesh.width=10", "mesh.height=8", "mesh.origin=[0,0]", "mesh.refine=[]", "mesh.spacing=1.0", "load=[]"]
UNDAMPED = ["bond.damping_ratio=0", "bond.bending_damping_ratio=0", "water.heave_damping_ratio=0",
            "water.vertical_drag=0", "water.skin_drag=0"]


def test_energy_drift_undamped(device):
    """Floating sheet, all damping off: total energy drifts < 1 % of the injected energy over 1e5 steps."""
    sim = Simulation("default", device=device, overrides=SMALL + UNDAMPED + ["bond.breakable=false"])
    # Smooth heave/bending and in-plane modes: white noise would excite the highest lattice modes,
    # whose leapfrog energy error (omega dt)^2/8 is an oscillation, not a drift.
    x, y = sim.mesh.points[:, 0] / 10.0, sim.mesh.points[:, 1] / 8.0
    v = np.zeros((sim.model.particle_count, 3), np.float32)
    v[:, 2] = 0.02 * np.sin(2 * np.pi * x) * np.cos(np.pi * y)
    v[:, 0] = 0.002 * np.sin(np.pi * y)
    v[:, 1] = 0.002 * np.cos(np.pi * x)
    sim.state.particle_v.assign(v)
    e0 = sim.energy()
    rest = Simulation("default", device=device, overrides=SMALL + UNDAMPED + ["bond.breakable=false"]).energy().total
    injected = e0.total - rest
    assert injected > 0
    totals = []
    for _ in range(10):
        sim.step(10_000)
        totals.append(sim.energy().total)
    drift = np.max(np.abs(np.array(totals) - e0.total)) / injected
    assert sim.state.step == 100_000
    assert drift < 0.01, drift


def test_momentum_conserved(device):
    """Free dry sheet with random velocities: total momentum and angular momentum conserved to round-off."""
    sim = Simulation("default", device=device, overrides=SMALL + ["water.enabled=false", "run.gravity=0",
                                                                   "bond.breakable=false"])
    rng = np.random.default_rng(2)
    n = sim.model.particle_count
    sim.state.particle_v.assign(rng.normal(0, 0.01, (n, 3)).astype(np.float32))
    sim.state.particle_u.assign(rng.normal(0, 1e-4, (n, 3)).astype(np.float32))
    m = sim.model.host["mass"][:, None]

    def momenta():
        x, v = sim.positions, sim.velocities
        # Leapfrog half-step velocities: total momentum is still exactly conserved step to step.
        return (m * v).sum(axis=0), (m * np.cross(x - x.mean(axis=0), v)).sum(axis=0)

    p0, l0 = momenta()
    scale_p = float((m * np.abs(sim.velocities)).sum())
    x = sim.positions
    scale_l = float((m[:, 0] * np.linalg.norm(x - x.mean(axis=0), axis=1) * np.linalg.norm(sim.velocities, axis=1)).sum())
    sim.step(2000)
    p1, l1 = momenta()
    assert np.abs(p1 - p0).max() / scale_p < 1e-5
    assert np.abs(l1 - l0).max() / scale_l < 1e-3
