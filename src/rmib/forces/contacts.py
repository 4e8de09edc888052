"""General ice-ice contact between sphero-disk particles over the contact candidates.

Pairs come from a finder (rmib.dynamic); pairs still joined by a broken bond record are skipped (the
broken-bond law acts on them). Geometry for nearly parallel disks (physics.md §5.1): with the mean normal
a, s = (x_j - x_i).a and d the in-plane distance, q = max(d - r'_i - r'_j, 0), the gap is
g = sqrt(q^2 + s^2) - h and the normal runs along the closest-point vector (q d_hat + s a). Edge-on
contact is in-plane; a vertical offset tilts the normal so one piece rides over the other (rafting);
stacked pieces (q = 0) push along a.
Law: linear k_n = pi/4 E* h with E* = E / (2 (1 - nu^2)), dashpot from the restitution, incremental
tangential spring k_t = 0.8 k_n capped at mu_ii k_n delta.

A pair in contact or nearly (gap g under s = min(h, its rest gap)) adds its cover, 1 - clamp(g/s, 0, 1), times
the horizontal part of its normal to each particle's touch (towards the other): the faces it covers take no
form drag (forces.form_drag). A crack's faces open by their gap over h too; the rest gap keeps a pair of one
floe's neighbours (which no bond joins) from covering anything at rest, and the cover counts from the gap,
not the force, because two discrete edges pressed together touch at a few particles, with gaps of
millimetres between the others that no water flows into. A pair whose disks already overlap at the
reference positions (h > L) counts its overlap from there.
"""

from __future__ import annotations

import warp as wp

from ..dynamic.candidates import ContactCandidates
from ..sim.model import BOND_RELEASED, Model, State
from .friction import friction_update
from .structures import disk_normal, remove_particle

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


@wp.func
def record_touch(i: int, j: int, n: wp.vec3, g: float, reach: float, particle_touch: wp.array(dtype=wp.vec3)):
    """Add the pair's cover of each other's faces, 1 - clamp(g/reach, 0, 1) (1 in contact), along the
    horizontal part of its normal n (from i to j) to the touches of i (towards j) and j (towards i)."""
    cover = float(1.0)
    if g >= reach:
        return
    if g > 0.0:
        cover = 1.0 - g / reach
    touch = wp.vec3(cover * n[0], cover * n[1], 0.0)
    wp.atomic_add(particle_touch, i, touch)
    wp.atomic_sub(particle_touch, j, touch)


@wp.struct
class IceContact:
    """The contact candidates (the dynamic bonds) with the law's constants and the particle data it reads:
    one launch argument (ice_contact_params)."""

    pair_i: wp.array(dtype=wp.int32)
    pair_j: wp.array(dtype=wp.int32)
    pair_bond: wp.array(dtype=wp.int32)
    pair_count: wp.array(dtype=wp.int32)
    pair_slip: wp.array(dtype=wp.vec3)
    pair_crush: wp.array(dtype=float)
    particle_X: wp.array(dtype=wp.vec3)
    particle_mass: wp.array(dtype=float)
    particle_contact_radius: wp.array(dtype=float)
    particle_thickness: wp.array(dtype=float)
    particle_area: wp.array(dtype=float)
    neighbor_offsets: wp.array(dtype=wp.int32)
    neighbor_bond: wp.array(dtype=wp.int32)
    particle_touch: wp.array(dtype=wp.vec3)  # State.particle_touch: out (empty without form drag)
    crush_pressure: float  # contact.ice_ice_crushing_pressure [Pa]; 0 = elastic
    thickness: float  # the reference thickness, at which contact_k holds (it scales with the pair's mean h)
    contact_k: float
    damping_ratio: float
    friction: float


@wp.func
def ice_contact_pair(
    p: int,
    ic: IceContact,
    dt: float,
    # State in:
    particle_u: wp.array(dtype=wp.vec3),
    particle_v: wp.array(dtype=wp.vec3),
    particle_normal: wp.array(dtype=wp.vec3),
    particle_active: wp.array(dtype=wp.int32),
    bond_state: wp.array(dtype=wp.int32),
    bond_break_time: wp.array(dtype=float),
    clock: wp.array(dtype=wp.float64),
    # Out:
    particle_f: wp.array(dtype=wp.vec3),
):
    """Contact force of candidate pair p (its slip spring and crushed depth updated) added to its two
    particles."""
    if p >= ic.pair_count[0]:
        return
    i = ic.pair_i[p]
    j = ic.pair_j[p]
    b = ic.pair_bond[p]
    if (b >= 0 and bond_state[b] != RELEASED) or particle_active[i] == 0 or particle_active[j] == 0:
        ic.pair_slip[p] = wp.vec3(0.0)
        return
    h_i = ic.particle_thickness[i]
    h_j = ic.particle_thickness[j]
    h = 0.5 * (h_i + h_j)  # the rims' gap: half of each disk's thickness
    dx = (ic.particle_X[j] - ic.particle_X[i]) + (particle_u[j] - particle_u[i])
    core_i = wp.max(ic.particle_contact_radius[i] - 0.5 * h_i, 0.0)
    core_j = wp.max(ic.particle_contact_radius[j] - 0.5 * h_j, 0.0)
    a_i = disk_normal(particle_normal[i])
    a_j = disk_normal(particle_normal[j])
    g, n = disk_pair_gap(dx, a_i, a_j, core_i, core_j, h)
    # A pair that overlaps in the reference sheet (rims wider than the spacing: h > L) pushes only when
    # closer than it was there, as a broken bond does below L0: an intact sheet carries no contact force.
    g_rest, n_rest = disk_pair_gap(ic.particle_X[j] - ic.particle_X[i], a_i, a_j, core_i, core_j, h)
    g = g - wp.min(g_rest, 0.0)
    if ic.particle_touch.shape[0] > 0:
        record_touch(i, j, n, g, wp.min(h, wp.max(g_rest, 0.0)), ic.particle_touch)
    if g >= 0.0:
        ic.pair_slip[p] = wp.vec3(0.0)
        return
    dv = particle_v[j] - particle_v[i]
    mi = ic.particle_mass[i]
    mj = ic.particle_mass[j]
    k = ic.contact_k
    if h != ic.thickness:  # floes of their own thickness: the stiffness is per thickness
        k = ic.contact_k * (h / ic.thickness)
    c_n = 2.0 * ic.damping_ratio * wp.sqrt(mi * mj / (mi + mj) * k)
    f_n = float(0.0)
    friction_cap = float(0.0)  # Coulomb cap: mu times the elastic part of the normal force
    if ic.crush_pressure > 0.0:
        # Crushing (docs/structures.md): elastic up to p h min(r_i, r_j), half a particle's contact width (an
        # edge particle touches about two of the other side's), then the excess overlap is crushed away.
        r_i = ic.particle_contact_radius[i]
        r_j = ic.particle_contact_radius[j]
        cap = ic.crush_pressure * h * wp.min(r_i, r_j)
        crushed = ic.pair_crush[p]
        spring = k * (-g - crushed)
        if spring > cap:
            crushed = -g - cap / k
            spring = cap
            ic.pair_crush[p] = crushed
        if spring <= 0.0:
            ic.pair_slip[p] = wp.vec3(0.0)
            return
        # Crushed through the smaller particle (its area over its contact width, as at a structure): that
        # particle leaves the ice.
        gone = i
        through = ic.particle_area[i] / (2.0 * r_i)
        through_j = ic.particle_area[j] / (2.0 * r_j)
        if through_j < through:
            gone = j
            through = through_j
        if crushed > through:
            remove_particle(gone, ic.neighbor_offsets, ic.neighbor_bond, particle_active, bond_state,
                            bond_break_time, clock)
            ic.pair_slip[p] = wp.vec3(0.0)
            return
        f_n = wp.min(wp.max(spring - c_n * wp.dot(dv, n), 0.0), cap)
        friction_cap = ic.friction * spring
    else:
        f_n = wp.max(-k * g - c_n * wp.dot(dv, n), 0.0)
        friction_cap = -ic.friction * k * g
    slip = friction_update(ic.pair_slip[p], dv, n, dt, 0.8 * k, friction_cap)
    ic.pair_slip[p] = slip
    f_i = -f_n * n + 0.8 * k * slip
    wp.atomic_add(particle_f, i, f_i)
    wp.atomic_sub(particle_f, j, f_i)


@wp.kernel
def ice_contact_kernel(
    ic: IceContact,
    dt: float,
    particle_u: wp.array(dtype=wp.vec3),
    particle_v: wp.array(dtype=wp.vec3),
    particle_normal: wp.array(dtype=wp.vec3),
    particle_active: wp.array(dtype=wp.int32),
    bond_state: wp.array(dtype=wp.int32),
    bond_break_time: wp.array(dtype=float),
    clock: wp.array(dtype=wp.float64),
    particle_f: wp.array(dtype=wp.vec3),
):
    """The ice contact alone (tests; the step launches it with the static bonds: forces.bonds)."""
    ice_contact_pair(wp.tid(), ic, dt, particle_u, particle_v, particle_normal, particle_active, bond_state,
                     bond_break_time, clock, particle_f)


def ice_contact_params(model: Model, cand: ContactCandidates | None, particle_touch: wp.array
                       ) -> tuple[IceContact, int]:
    """(the IceContact launch argument, the number of pair threads: the candidate capacity, 0 without);
    particle_touch: State.particle_touch, where the pairs in contact record their normals."""
    ic = IceContact()
    if cand is not None:
        ic.pair_i, ic.pair_j, ic.pair_bond, ic.pair_count = cand.pair_i, cand.pair_j, cand.pair_bond, cand.count
        ic.pair_slip, ic.pair_crush = cand.pair_slip, cand.pair_crush
    ic.particle_X, ic.particle_mass = model.particle_X_device, model.particle_mass
    ic.particle_contact_radius, ic.particle_thickness = model.particle_contact_radius, model.particle_thickness
    ic.particle_area, ic.neighbor_offsets, ic.neighbor_bond = (model.particle_area, model.neighbor_offsets,
                                                               model.neighbor_bond)
    ic.particle_touch = particle_touch
    ic.crush_pressure = model.ice_crush_pressure
    ic.thickness, ic.contact_k = model.thickness, model.ice_contact_k
    ic.damping_ratio, ic.friction = model.contact_damping_ratio, model.friction_ice_ice
    return ic, (cand.capacity if cand is not None else 0)


def eval_ice_contact_forces(model: Model, state: State, cand: ContactCandidates | None, dt: float) -> None:
    """Add the ice-ice contact forces of the candidates to state.particle_f, on their own."""
    if cand is None or model.particle_count == 0:
        return
    ic, capacity = ice_contact_params(model, cand, state.particle_touch)
    wp.launch(ice_contact_kernel, dim=capacity, device=model.device,
              inputs=[ic, dt, state.particle_u, state.particle_v, state.particle_normal, state.particle_active,
                      state.bond_state, state.bond_break_time, state.clock],
              outputs=[state.particle_f])


__all__ = ["eval_ice_contact_forces", "ice_contact_params", "ice_contact_pair", "IceContact", "disk_pair_gap"]
