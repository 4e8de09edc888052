"""General ice-ice contact between sphero-disk particles over the contact candidates.

Pairs come from a finder (rmib.dynamic); pairs still joined by a broken bond record are skipped (the
broken-bond law acts on them). Geometry for nearly parallel disks (physics.md §5.1): with the mean normal
a, s = (x_j - x_i).a and d the in-plane distance, q = max(d - r'_i - r'_j, 0), the gap is
g = sqrt(q^2 + s^2) - h and the normal runs along the closest-point vector (q d_hat + s a). Edge-on
contact is in-plane; a vertical offset tilts the normal so one piece rides over the other (rafting);
stacked pieces (q = 0) push along a.
Law: linear k_n = pi/4 E* h with E* = E / (2 (1 - nu^2)), dashpot from the restitution, incremental
tangential spring k_t = 0.8 k_n capped at mu_ii k_n delta.
"""

from __future__ import annotations

import warp as wp

from ..dynamic.candidates import ContactCandidates
from ..sim.model import BOND_RELEASED, Model, State
from .bonds import friction_update
from .structures import disk_normal

wp.set_module_options({"enable_backward": False, "fast_math": True})

RELEASED = wp.constant(BOND_RELEASED)


@wp.func
def disk_pair_gap(dx: wp.vec3, a_i: wp.vec3, a_j: wp.vec3, core_i: float, core_j: float, thickness: float):
    """Gap [m] and unit normal (from i to j) of two nearly parallel sphero-disks, dx = x_j - x_i."""
    a = wp.normalize(a_i + a_j)
    s = wp.dot(dx, a)
    inplane = dx - s * a
    d = wp.length(inplane)
    q = wp.max(d - core_i - core_j, 0.0)
    dist = wp.sqrt(q * q + s * s)
    n = a
    if dist > 1.0e-9:
        if d > 1.0e-9:
            n = (inplane * (q / d) + s * a) / dist
        else:
            n = a * wp.sign(s)
    elif d > 1.0e-9:
        n = inplane / d
    return dist - thickness, n


@wp.kernel
def ice_contact_kernel(
    # Model:
    particle_X: wp.array(dtype=wp.vec3),
    particle_mass: wp.array(dtype=float),
    particle_contact_radius: wp.array(dtype=float),
    thickness: float,
    contact_k: float,
    damping_ratio: float,
    friction: float,
    dt: float,
    # Candidates:
    pair_i: wp.array(dtype=wp.int32),
    pair_j: wp.array(dtype=wp.int32),
    pair_bond: wp.array(dtype=wp.int32),
    pair_count: wp.array(dtype=wp.int32),
    # State in:
    particle_u: wp.array(dtype=wp.vec3),
    particle_v: wp.array(dtype=wp.vec3),
    particle_normal: wp.array(dtype=wp.vec3),
    particle_active: wp.array(dtype=wp.int32),
    bond_state: wp.array(dtype=wp.int32),
    # State in/out:
    pair_slip: wp.array(dtype=wp.vec3),
    # Out:
    particle_f: wp.array(dtype=wp.vec3),
):
    p = wp.tid()
    if p >= pair_count[0]:
        return
    i = pair_i[p]
    j = pair_j[p]
    b = pair_bond[p]
    if (b >= 0 and bond_state[b] != RELEASED) or particle_active[i] == 0 or particle_active[j] == 0:
        pair_slip[p] = wp.vec3(0.0)
        return
    half_h = 0.5 * thickness
    dx = (particle_X[j] - particle_X[i]) + (particle_u[j] - particle_u[i])
    core_i = wp.max(particle_contact_radius[i] - half_h, 0.0)
    core_j = wp.max(particle_contact_radius[j] - half_h, 0.0)
    g, n = disk_pair_gap(dx, disk_normal(particle_normal[i]), disk_normal(particle_normal[j]), core_i, core_j,
                         thickness)
    if g >= 0.0:
        pair_slip[p] = wp.vec3(0.0)
        return
    dv = particle_v[j] - particle_v[i]
    mi = particle_mass[i]
    mj = particle_mass[j]
    c_n = 2.0 * damping_ratio * wp.sqrt(mi * mj / (mi + mj) * contact_k)
    f_n = wp.max(-contact_k * g - c_n * wp.dot(dv, n), 0.0)
    slip = friction_update(pair_slip[p], dv, n, dt, 0.8 * contact_k, -friction * contact_k * g)
    pair_slip[p] = slip
    f_i = -f_n * n + 0.8 * contact_k * slip
    wp.atomic_add(particle_f, i, f_i)
    wp.atomic_sub(particle_f, j, f_i)


def eval_ice_contact_forces(model: Model, state: State, cand: ContactCandidates | None, dt: float) -> None:
    if cand is None or model.particle_count == 0:
        return
    wp.launch(
        ice_contact_kernel, dim=cand.capacity, device=model.device,
        inputs=[model.particle_X_device, model.particle_mass, model.particle_contact_radius, model.thickness,
                model.ice_contact_k, model.contact_damping_ratio, model.friction_ice_ice, dt,
                cand.pair_i, cand.pair_j, cand.pair_bond, cand.count,
                state.particle_u, state.particle_v, state.particle_normal, state.particle_active, state.bond_state,
                cand.pair_slip],
        outputs=[state.particle_f],
    )


__all__ = ["eval_ice_contact_forces", "disk_pair_gap"]
