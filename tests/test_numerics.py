"""Float32 bond strain far from the origin: rest vectors + displacements resolve a 1e-6 strain to 1 %."""

from __future__ import annotations

import numpy as np
import warp as wp

from rmib.forces.bonds import bond_stretch, bond_vector
from rmib.simulation import Simulation


@wp.kernel
def _strain_kernel(rest: wp.array(dtype=wp.vec3), bi: wp.array(dtype=wp.int32), bj: wp.array(dtype=wp.int32),
                   u: wp.array(dtype=wp.vec3), L0: wp.array(dtype=float), out: wp.array(dtype=float)):
    b = wp.tid()
    du = u[bj[b]] - u[bi[b]]
    d = bond_vector(rest[b], u[bi[b]], u[bj[b]])
    out[b] = bond_stretch(rest[b], du, wp.length(d), L0[b]) / L0[b]


def test_microstrain_resolved_10km_from_origin(device):
    """A floe whose corner is 10 km x 10 km from the field origin; uniform strain 1e-6 about the origin."""
    eps = 1e-6
    sim = Simulation("default", device=device, overrides=[
        "mesh.width=6", "mesh.height=6", "mesh.origin=[9994.0, 9994.0]", "mesh.refine=[]", "mesh.spacing=1.0",
        "bond.calibrate=false", "load=[]"])
    m = sim.model
    X = m.particle_X
    u = np.zeros_like(X)
    u[:, 0] = eps * X[:, 0]  # ~1 cm displacements: the field is stretched about the far origin
    sim.state.particle_u.assign(u.astype(np.float32))
    out = wp.zeros(m.bond_count, dtype=float, device=device)
    wp.launch(_strain_kernel, dim=m.bond_count, device=device,
              inputs=[m.bond_rest, m.bond_i, m.bond_j, sim.state.particle_u, m.bond_rest_length, out])
    rest = X[sim.mesh.bonds[:, 1]] - X[sim.mesh.bonds[:, 0]]
    nx2 = rest[:, 0] ** 2 / (rest**2).sum(axis=1)
    expected = eps * nx2
    sel = nx2 > 0.5
    err = np.abs(out.numpy()[sel] - expected[sel]) / expected[sel]
    assert err.max() < 0.01, err.max()
    # The naive alternative (absolute float32 positions) cannot resolve it: show the test has teeth.
    x32 = (X + u).astype(np.float32)
    d32 = x32[sim.mesh.bonds[:, 1]] - x32[sim.mesh.bonds[:, 0]]
    naive = (np.linalg.norm(d32.astype(np.float64), axis=1) - np.linalg.norm(rest, axis=1)) / np.linalg.norm(rest, axis=1)
    assert (np.abs(naive[sel] - expected[sel]) / expected[sel]).max() > 0.1
