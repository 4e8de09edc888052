"""Ice-structure contact: sphero-disk particles against analytic spheres, finite planes, vertical cylinders,
upward-breaking cones and triangulated surfaces (Warp's BVH mesh queries).

Each particle is a flat core disk (centre x_i, normal a_i, radius r' = r_p - h/2) swept by a sphere of
radius h/2 (physics.md §5.1), so the rim is rounded and the sheet keeps its thickness. Normal law: linear
k_n = pi/4 E* h or Hertz on the rim; dashpot from the restitution; incremental tangential spring
(k_t = 0.8 k_n) with a Coulomb cap; a contact-pressure cap p_c over the particle's edge area h x 2 r_p
models crushing (elastic-perfectly plastic: the excess indentation is stored as crushed depth). A particle
crushed through (its area over 2 r_p deep) is removed (bonds released, frozen, no more contact). With
contact.crushing_rate the cap is scaled by a factor of each contact's low-passed indentation speed.
Forces on the structure (minus the sum over particles) and moments about its reference point are
accumulated per step, and where a structure has panels (sim/panels.py) each contact's force and normal force
also on the panels whose boxes hold its contact point.
"""

from __future__ import annotations

import functools

import warp as wp

from ..sim.model import BOND_RELEASED, Model, State
from .friction import friction_update
from ..solvers.clock import clock_time
from ..sim.structures import CONE, CYLINDER, PLANE, SPHERE, SURFACE, StructureModel

wp.set_module_options({"enable_backward": False, "fast_math": True})

SPHERE_KIND = wp.constant(SPHERE)
PLANE_KIND = wp.constant(PLANE)
CYLINDER_KIND = wp.constant(CYLINDER)
CONE_KIND = wp.constant(CONE)
SURFACE_KIND = wp.constant(SURFACE)
RELEASED = wp.constant(BOND_RELEASED)
LAW_LINEAR = 0
LAW_HERTZ = 1


@wp.func
def disk_normal(a: wp.vec3):
    """The orientation of a particle's contact disk: horizontal, whatever its LMN normal a.

    With the LMN normal the gap jumps whenever a bond breaks (the normal changes with the stencil, or
    vanishes on a free hinge): a jump of up to r' in overlap at full contact stiffness pumps energy into
    the contact, which made rubble on the inclined plane blow up. A horizontal disk makes every contact
    force the gradient of a potential of the positions alone. Tilted pieces are approximated (their rim
    point, not their face, touches a slope)."""
    return wp.vec3(0.0, 0.0, 1.0)


@wp.func
def sphere_gap(x: wp.vec3, a: wp.vec3, core_radius: float, half_h: float, centre: wp.vec3, radius: float):
    """Gap g [m], unit normal n (structure -> particle) and contact point of a sphero-disk vs a sphere."""
    v = centre - x
    vp = v - wp.dot(v, a) * a
    lp = wp.length(vp)
    p = x
    if lp > 0.0:
        p = x + vp * (wp.min(lp, core_radius) / lp)
    diff = p - centre
    dist = wp.length(diff)
    n = wp.vec3(0.0, 0.0, -1.0)
    if dist > 0.0:
        n = diff / dist
    return dist - radius - half_h, n, p - half_h * n


@wp.func
def plane_gap(x: wp.vec3, a: wp.vec3, core_radius: float, half_h: float, origin: wp.vec3, normal: wp.vec3):
    """Gap g [m] and contact point of a sphero-disk vs the plane through origin with unit normal."""
    dn = wp.dot(normal, a)
    toward = normal - dn * a  # in-disk direction of the plane normal
    lt = wp.length(toward)
    low = x
    if lt > 1.0e-9:
        low = x - toward * (core_radius / lt)
    s = wp.dot(normal, low - origin)
    return s - half_h, low - half_h * normal


@wp.func
def cone_face(x: wp.vec3, axis_point: wp.vec3, radius: float, slope: wp.vec3):
    """The tangent plane of an upward-breaking cone (vertical axis through axis_point, water-line radius,
    slope = (sin a, cos a, 0)) in the azimuth of x: its water-line point, unit normal (outward and up) and
    unit up-slope direction. A sphero-disk touches the cone where it would touch this plane (plane_gap):
    the cone is straight along its slope, and the disk's point lowest along the normal lies in x's azimuth."""
    r = wp.vec3(x[0] - axis_point[0], x[1] - axis_point[1], 0.0)
    lr = wp.length(r)
    e = wp.vec3(1.0, 0.0, 0.0)
    if lr > 0.0:
        e = r / lr
    normal = slope[0] * e + wp.vec3(0.0, 0.0, slope[1])
    up = wp.vec3(0.0, 0.0, slope[0]) - slope[1] * e
    return axis_point + radius * e, normal, up


@wp.func
def iso_pressure(h: float, width: float, c_r: float):
    """ISO 19906 global crushing pressure p_G [Pa] of ice h thick on a width w (sim.structures.iso_crushing_pressure)."""
    w = wp.max(width, h)
    n = -0.3
    if h < 1.0:
        n = -0.5 + h / 5.0
    f_ar = wp.exp(-w / (3.0 * h)) * wp.sqrt(1.0 + 5.0 * h / w)
    return c_r * (wp.pow(h, n) * wp.pow(w / h, -0.16) + f_ar)


@wp.func
def surface_side(mesh: wp.uint64, p: wp.vec3, max_dist: float):
    """Signed distance [m] of p from a surface (negative inside, or behind an open one), the unit normal there
    (surface -> p) and whether the surface lies within max_dist. The normal is the direction from the closest
    point, so it turns smoothly round edges and corners (the face normal only where p is on the surface)."""
    q = wp.mesh_query_point_sign_normal(mesh, p, max_dist)
    if not q.result:
        return 1.0, wp.vec3(0.0, 0.0, 1.0), False
    d = p - wp.mesh_eval_position(mesh, q.face, q.u, q.v)
    dist = wp.length(d)
    n = wp.mesh_eval_face_normal(mesh, q.face)
    if dist > 1.0e-7:
        n = d * (q.sign / dist)
    return q.sign * dist, n, True


@wp.func
def surface_gap(x: wp.vec3, a: wp.vec3, core_radius: float, half_h: float, mesh: wp.uint64, max_dist: float):
    """Gap g [m], unit normal n (surface -> particle) and contact point of a sphero-disk vs a triangulated
    surface, x in the surface's frame. The disk's point lowest along the normal at its centre's closest point
    is the one that touches (as on a plane: exact on a flat face, and on a sphere); its own signed distance,
    less the rim, is the gap. No surface within max_dist: g = 1."""
    s0, n0, near = surface_side(mesh, x, max_dist)
    if not near:
        return 1.0, n0, x
    toward = n0 - wp.dot(n0, a) * a
    lt = wp.length(toward)
    low = x
    if lt > 1.0e-9:
        low = x - toward * (core_radius / lt)
    s1, n1, near1 = surface_side(mesh, low, max_dist)
    if not near1:
        return 1.0, n1, low
    return s1 - half_h, n1, low - half_h * n1


@wp.func
def path_state(k: int, time: float, offsets: wp.array(dtype=wp.int32), times: wp.array(dtype=float),
               positions: wp.array(dtype=wp.vec3), extrapolate: int, ramp_time: float):
    """Reference-point position and velocity of structure k at `time` (see sim/structures.py)."""
    lo = offsets[k]
    hi = offsets[k + 1]
    if extrapolate != 0:
        v = (positions[lo + 1] - positions[lo]) / (times[lo + 1] - times[lo])
        if ramp_time > 0.0 and time < ramp_time:
            return positions[lo] + v * (0.5 * time * time / ramp_time), v * (time / ramp_time)
        return positions[lo] + v * (time - 0.5 * ramp_time), v
    if time <= times[lo]:
        return positions[lo], wp.vec3(0.0)
    if time >= times[hi - 1]:
        return positions[hi - 1], wp.vec3(0.0)
    p = positions[lo]
    v = wp.vec3(0.0)
    for q in range(lo, hi - 1):
        if time >= times[q] and time < times[q + 1]:
            v = (positions[q + 1] - positions[q]) / (times[q + 1] - times[q])
            p = positions[q] + v * (time - times[q])
    return p, v


@wp.func
def path_turn_state(k: int, time: float, offsets: wp.array(dtype=wp.int32), times: wp.array(dtype=float),
                    turns: wp.array(dtype=float), extrapolate: int):
    """(angle turned about z [rad], yaw rate [rad/s]) of structure k at `time`: linear in the table, held
    outside it; a constant-velocity structure does not turn."""
    lo = offsets[k]
    hi = offsets[k + 1]
    if extrapolate != 0 or time <= times[lo]:
        return wp.vec2(turns[lo], 0.0)
    if time >= times[hi - 1]:
        return wp.vec2(turns[hi - 1], 0.0)
    out = wp.vec2(turns[lo], 0.0)
    for q in range(lo, hi - 1):
        if time >= times[q] and time < times[q + 1]:
            rate = (turns[q + 1] - turns[q]) / (times[q + 1] - times[q])
            out = wp.vec2(turns[q] + rate * (time - times[q]), rate)
    return out


@wp.func
def turn_z(v: wp.vec3, c: float, s: float):
    """v turned about z by the angle of cosine c and sine s."""
    return wp.vec3(c * v[0] - s * v[1], s * v[0] + c * v[1], v[2])


@wp.func
def frame_along(heading: wp.vec3, turn: wp.vec4):
    """The structure's 'along' axis: its initial heading turned by the angle of structure_turn."""
    return turn_z(heading, turn[2], turn[3])


@wp.func
def place_structure(
    k: int,
    clock: wp.array(dtype=wp.float64),
    path_offsets: wp.array(dtype=wp.int32),
    path_time: wp.array(dtype=float),
    path_position: wp.array(dtype=wp.vec3),
    path_turn: wp.array(dtype=float),
    path_extrapolate: wp.array(dtype=wp.int32),
    ramp_time: wp.array(dtype=float),
    heading: wp.array(dtype=wp.vec3),
    structure_q: wp.array(dtype=wp.vec3),
    structure_qdot: wp.array(dtype=wp.vec3),
    structure_yaw: wp.array(dtype=wp.vec2d),
    structure_x: wp.array(dtype=wp.vec3),
    structure_v: wp.array(dtype=wp.vec3),
    structure_turn: wp.array(dtype=wp.vec4),
    structure_f: wp.array(dtype=wp.vec3),
    structure_m: wp.array(dtype=wp.vec3),
):
    """Structure k to the clock's time, its per-step load zeroed (before the step's contacts add to it): its
    path point and heading, plus a moving structure's displacement and yaw from them (0 for a rigid one)."""
    t = clock_time(clock)
    p, v = path_state(k, t, path_offsets, path_time, path_position, path_extrapolate[k], ramp_time[k])
    psi = structure_yaw[k]
    turn = path_turn_state(k, t, path_offsets, path_time, path_turn, path_extrapolate[k]) + wp.vec2(
        wp.float32(psi[0]), wp.float32(psi[1]))
    structure_x[k] = p + structure_q[k]
    structure_v[k] = v + structure_qdot[k]
    # The angle's cosine and sine once a step here, not once a particle in the contact kernel.
    structure_turn[k] = wp.vec4(turn[0], turn[1], wp.cos(turn[0]), wp.sin(turn[0]))
    structure_f[k] = wp.vec3(0.0)
    structure_m[k] = wp.vec3(0.0)


@wp.func
def move_structure(
    k: int,
    dt64: wp.float64,
    structure_f: wp.array(dtype=wp.vec3),
    structure_v: wp.array(dtype=wp.vec3),
    structure_turn: wp.array(dtype=wp.vec4),
    heading: wp.array(dtype=wp.vec3),
    inv_mass: wp.array(dtype=wp.vec3),
    stiffness: wp.array(dtype=wp.vec3),
    damping: wp.array(dtype=wp.vec3),
    thrust: wp.array(dtype=wp.vec2),
    yaw: wp.array(dtype=wp.vec3),
    structure_m: wp.array(dtype=wp.vec3),
    moment_offset: wp.array(dtype=wp.vec3),
    structure_q: wp.array(dtype=wp.vec3),
    structure_qdot: wp.array(dtype=wp.vec3),
    structure_yaw: wp.array(dtype=wp.vec2d),
):
    """A moving structure one step on under this step's ice load (semi-implicit Euler, as the particles):
    m_a a_a = F_ice.e_a + T_net(u) - k_a q.e_a - c_a q'.e_a on each moving axis e_a of its (turned) frame;
    its velocity relative to the path point is kept on the moving axes only (a ship has no sway velocity
    unless 'across' moves). q, q' are world vectors: a ship's track follows its heading through a turn. A
    yawing one (yaw = (1/I, k_psi, c_psi), 1/I > 0) also turns: I psi'' = M_z - k_psi psi - c_psi psi', M_z
    the ice moment about the vertical through its reference point; psi is summed in float64 (a small
    increment on a large angle, over millions of steps). A rigid structure is left alone."""
    dt = wp.float32(dt64)
    y = yaw[k]
    if y[0] != 0.0:
        # The step's moment is about the moment reference, `moment_offset` from the reference point.
        m_z = structure_m[k][2] + wp.cross(moment_offset[k], structure_f[k])[2]
        psi = structure_yaw[k]
        torque = wp.float64(m_z) - wp.float64(y[1]) * psi[0] - wp.float64(y[2]) * psi[1]
        rate = psi[1] + dt64 * wp.float64(y[0]) * torque
        structure_yaw[k] = wp.vec2d(psi[0] + dt64 * rate, rate)
    w = inv_mass[k]
    if w[0] == 0.0 and w[1] == 0.0 and w[2] == 0.0:
        return
    e1 = frame_along(heading[k], structure_turn[k])
    e2 = wp.vec3(-e1[1], e1[0], 0.0)
    e3 = wp.vec3(0.0, 0.0, 1.0)
    load = structure_f[k]
    q = structure_q[k]
    qd = structure_qdot[k]
    kk = stiffness[k]
    c = damping[k]
    f1 = wp.dot(load, e1) - kk[0] * wp.dot(q, e1) - c[0] * wp.dot(qd, e1)
    tb = thrust[k]
    if tb[0] > 0.0:  # a ship's net thrust at its speed along the heading (Juva and Riska)
        r = wp.dot(structure_v[k], e1) / tb[1]
        f1 = f1 + tb[0] * (1.0 - r / 3.0 - 2.0 / 3.0 * r * r)
    f2 = wp.dot(load, e2) - kk[1] * wp.dot(q, e2) - c[1] * wp.dot(qd, e2)
    f3 = load[2] - kk[2] * q[2] - c[2] * qd[2]
    u1 = wp.where(w[0] != 0.0, wp.dot(qd, e1) + dt * w[0] * f1, 0.0)
    u2 = wp.where(w[1] != 0.0, wp.dot(qd, e2) + dt * w[1] * f2, 0.0)
    u3 = wp.where(w[2] != 0.0, qd[2] + dt * w[2] * f3, 0.0)
    qd = u1 * e1 + u2 * e2 + u3 * e3
    structure_qdot[k] = qd
    structure_q[k] = q + dt * qd


@wp.kernel
def structure_motion_kernel(
    path_offsets: wp.array(dtype=wp.int32),
    path_time: wp.array(dtype=float),
    path_position: wp.array(dtype=wp.vec3),
    path_turn: wp.array(dtype=float),
    path_extrapolate: wp.array(dtype=wp.int32),
    ramp_time: wp.array(dtype=float),
    heading: wp.array(dtype=wp.vec3),
    structure_q: wp.array(dtype=wp.vec3),
    structure_qdot: wp.array(dtype=wp.vec3),
    structure_yaw: wp.array(dtype=wp.vec2d),
    clock: wp.array(dtype=wp.float64),
    # Out:
    structure_x: wp.array(dtype=wp.vec3),
    structure_v: wp.array(dtype=wp.vec3),
    structure_turn: wp.array(dtype=wp.vec4),
    structure_f: wp.array(dtype=wp.vec3),
    structure_m: wp.array(dtype=wp.vec3),
):
    place_structure(wp.tid(), clock, path_offsets, path_time, path_position, path_turn, path_extrapolate, ramp_time,
                    heading, structure_q, structure_qdot, structure_yaw, structure_x, structure_v, structure_turn,
                    structure_f, structure_m)


@wp.func
def remove_particle(i: int, neighbor_offsets: wp.array(dtype=wp.int32), neighbor_bond: wp.array(dtype=wp.int32),
                    particle_active: wp.array(dtype=wp.int32), bond_state: wp.array(dtype=wp.int32),
                    bond_break_time: wp.array(dtype=float), clock: wp.array(dtype=wp.float64)):
    """A crushed-through particle leaves the ice: its bonds go (break time stamped), it stops moving and
    touching."""
    particle_active[i] = 0
    for e in range(neighbor_offsets[i], neighbor_offsets[i + 1]):
        b = neighbor_bond[e]
        if bond_state[b] != RELEASED:
            bond_state[b] = RELEASED
            if bond_break_time[b] < 0.0:
                bond_break_time[b] = clock_time(clock)


@wp.func
def normal_contact_force(overlap: float, crushed: float, k_lin: float, k_hertz: float, law: int, cap: float):
    """Elastic normal force [N] for an indentation, tangent stiffness [N/m] and the updated crushed depth.

    Elastic-perfectly plastic: once the force would pass the cap, the excess indentation is crushed."""
    delta = overlap - crushed
    if delta <= 0.0:
        return 0.0, k_lin, crushed
    force = k_lin * delta
    k_tan = k_lin
    if law == 1:
        root = wp.sqrt(delta)
        force = k_hertz * delta * root
        k_tan = 1.5 * k_hertz * root
    if cap > 0.0 and force > cap:
        if law == 1:
            crushed = overlap - wp.pow(cap / k_hertz, 2.0 / 3.0)
        else:
            crushed = overlap - cap / k_lin
        force = cap
    return force, k_tan, crushed


@wp.struct
class StructureShape:
    """The structures' geometry (StructureModel's arrays of the same names), one argument for the kernels
    that measure gaps."""

    kind: wp.array(dtype=wp.int32)
    radius: wp.array(dtype=float)
    plane_normal: wp.array(dtype=wp.vec3)
    plane_up: wp.array(dtype=wp.vec3)
    plane_across: wp.array(dtype=wp.vec3)
    plane_extent: wp.array(dtype=wp.vec3)
    surface_id: wp.array(dtype=wp.uint64)
    surface_lo: wp.array(dtype=wp.vec3)
    surface_hi: wp.array(dtype=wp.vec3)


def structure_shape(structures: StructureModel) -> StructureShape:
    """The geometry of `structures` as one kernel argument."""
    shape = StructureShape()
    for field in ("kind", "radius", "plane_normal", "plane_up", "plane_across", "plane_extent", "surface_id",
                  "surface_lo", "surface_hi"):
        setattr(shape, field, getattr(structures, field))
    return shape


@wp.struct
class Panels:
    """The structures' panels (sim/panels.py) for the contact kernel: their boxes and this step's loads."""

    offsets: wp.array(dtype=wp.int32)  # CSR by structure (StructureModel.panel_offsets)
    lo: wp.array(dtype=wp.vec3)
    hi: wp.array(dtype=wp.vec3)
    heading: wp.array(dtype=wp.vec3)  # each structure's initial heading: the frame's x axis before it turns
    force: wp.array(dtype=wp.vec3)  # State.panel_f: the ice's force on each panel this step [N]
    normal: wp.array(dtype=float)  # State.panel_fn: the sum of its contacts' normal forces this step [N]


def panels_of(structures: StructureModel, state: State) -> Panels:
    """The panels of `structures` and their step loads in `state` as one kernel argument."""
    panels = Panels()
    panels.offsets, panels.lo, panels.hi = structures.panel_offsets, structures.panel_lo, structures.panel_hi
    panels.heading = structures.heading
    panels.force, panels.normal = state.panel_f, state.panel_fn
    return panels


@wp.func
def add_to_panels(k: int, c: wp.vec3, centre: wp.vec3, turn: wp.vec4, f: wp.vec3, f_n: float, panels: Panels):
    """A contact's load (force f on the particle, normal force f_n, contact point c) to every panel of structure
    k whose box, in the structure's frame (x its heading, y to the left, z up, about `centre`), holds c."""
    first = panels.offsets[k]
    last = panels.offsets[k + 1]
    if last == first:
        return
    e1 = frame_along(panels.heading[k], turn)
    d = c - centre
    xl = wp.vec3(e1[0] * d[0] + e1[1] * d[1], e1[0] * d[1] - e1[1] * d[0], d[2])
    for q in range(first, last):
        lo = panels.lo[q]
        hi = panels.hi[q]
        if (xl[0] >= lo[0] and xl[0] <= hi[0] and xl[1] >= lo[1] and xl[1] <= hi[1] and xl[2] >= lo[2]
                and xl[2] <= hi[2]):
            wp.atomic_sub(panels.force, q, f)
            wp.atomic_add(panels.normal, q, f_n)


@wp.struct
class CrushingRate:
    """contact.crushing_rate for the contact kernel: the factor table and each contact's filtered speed."""

    count: int  # table points; 0: rate-independent crushing (nothing read or written)
    speed: wp.array(dtype=float)
    factor: wp.array(dtype=float)
    blend: float  # the filter's step, dt / filter_time (at most 1)
    filtered: wp.array(dtype=float)  # State.structure_contact_rate: -1 where apart


def crushing_rate(structures: StructureModel, state: State, dt: float) -> CrushingRate:
    """The rate law of `structures` as one kernel argument (count 0 without one)."""
    rate = CrushingRate()
    on = structures.rate_filter_time > 0.0
    rate.count = structures.rate_speed.shape[0] if on else 0
    rate.speed, rate.factor = structures.rate_speed, structures.rate_factor
    rate.blend = min(dt / structures.rate_filter_time, 1.0) if on else 0.0
    rate.filtered = state.structure_contact_rate
    return rate


@wp.func
def rate_factor(speed: float, rate: CrushingRate):
    """The table's factor at `speed`: piecewise linear, constant past its ends."""
    last = rate.count - 1
    f = rate.factor[last]
    if speed <= rate.speed[0]:
        f = rate.factor[0]
    elif speed < rate.speed[last]:
        j = int(1)
        while rate.speed[j] <= speed:
            j += 1
        w = (speed - rate.speed[j - 1]) / (rate.speed[j] - rate.speed[j - 1])
        f = rate.factor[j - 1] + w * (rate.factor[j] - rate.factor[j - 1])
    return f


@wp.func
def indentation_speed(slot: int, rel_v: wp.vec3, n: wp.vec3, rate: CrushingRate):
    """Contact `slot`'s speed into the face, low-passed (an exponential moving average over filter_time, so
    that a particle's own contact chatter does not drive the rate law); it starts at the first touch's."""
    now = wp.max(-wp.dot(rel_v, n), 0.0)
    before = rate.filtered[slot]
    speed = now
    if before >= 0.0:
        speed = before + rate.blend * (now - before)
    rate.filtered[slot] = speed
    return speed


@functools.cache
def structure_kernels(surfaces: bool, panels: bool = False):
    """(structure_gap, structure_contact_kernel, structure_gap_kernel) for structures of the analytic kinds
    only (surfaces=False) or with triangulated surfaces among them, and with panels to add the contacts to
    or without. A surface's BVH query nearly doubles the contact kernel's registers (and adds a 128 B
    traversal stack) on sm_90, which costs every run its occupancy; compiled out, the analytic variant keeps
    them low (benchmarks/RESULTS.md). The panels' loop costs the analytic variant 4 registers (80 -> 84, 3 -> 2
    blocks per SM), so it too is compiled in only where a structure has panels."""
    suffix = ("_surfaces" if surfaces else "") + ("_panels" if panels else "")

    @wp.func(name="structure_gap" + suffix)
    def structure_gap(
        k: int,
        x: wp.vec3,
        a: wp.vec3,
        core: float,
        half_h: float,
        r_p: float,
        thickness: float,
        shape: StructureShape,
        centre: wp.vec3,
        turn: wp.vec4,
    ):
        """Gap g [m] (1 where out of reach: past a finite face's end, far behind it), unit normal n (structure ->
        particle) and contact point c of the sphero-disk at x against structure k placed at `centre`, turned by
        `turn` (structure_turn)."""
        cos_t = turn[2]
        sin_t = turn[3]
        g = float(1.0)
        n = wp.vec3(0.0, 0.0, 1.0)
        c = x
        if shape.kind[k] == SPHERE_KIND:
            g, n, c = sphere_gap(x, a, core, half_h, centre, shape.radius[k])
        elif shape.kind[k] == SURFACE_KIND:
            if wp.static(surfaces):  # compiled into the surfaces' variant only
                # Only a particle within reach of the surface's box asks its BVH; deeper than 2 r_p + h behind
                # the face is a particle that passed it (as for the finite faces below).
                reach = 2.0 * r_p + thickness
                xl = turn_z(x - centre, cos_t, -sin_t)  # into the surface's frame (as built, before any turn)
                lo = shape.surface_lo[k]
                hi = shape.surface_hi[k]
                if (xl[0] > lo[0] - reach and xl[0] < hi[0] + reach and xl[1] > lo[1] - reach
                        and xl[1] < hi[1] + reach and xl[2] > lo[2] - reach and xl[2] < hi[2] + reach):
                    # (A horizontal disk normal is the same in both frames.)
                    g, n, c = surface_gap(xl, a, core, half_h, shape.surface_id[k], reach)
                    n = turn_z(n, cos_t, sin_t)
                    c = turn_z(c, cos_t, sin_t) + centre
                    if g < -reach:
                        g = 1.0
        else:
            # A finite face: `along` runs from -ext[0] to ext[1] (a cylinder: its height about the water
            # line; a cone or a plane: along the slope), `across` to ext[2] (a plane's half width).
            along = float(0.0)
            across = float(0.0)
            if shape.kind[k] == CYLINDER_KIND:
                # Its nearest axis point, at the particle's height, is the centre of a sphere of the same
                # radius with the same gap, normal and contact point (a contact disk is horizontal).
                g, n, c = sphere_gap(x, a, core, half_h, wp.vec3(centre[0], centre[1], x[2]), shape.radius[k])
                along = c[2] - centre[2]
            elif shape.kind[k] == CONE_KIND:
                origin, n, up = cone_face(x, centre, shape.radius[k], shape.plane_normal[k])
                g, c = plane_gap(x, a, core, half_h, origin, n)
                along = wp.dot(c - origin, up)
            else:
                n = turn_z(shape.plane_normal[k], cos_t, sin_t)
                g, c = plane_gap(x, a, core, half_h, centre, n)
                q = c - centre
                along = wp.dot(q, turn_z(shape.plane_up[k], cos_t, sin_t))
                across = wp.abs(wp.dot(q, turn_z(shape.plane_across[k], cos_t, sin_t)))
            ext = shape.plane_extent[k]
            # Past an end or a side there is no contact, nor far behind the face (a particle that passed its edge).
            if along < -ext[0] or along > ext[1] or across > ext[2] or g < -(2.0 * r_p + thickness):
                g = 1.0
        return g, n, c


    @wp.kernel(name="structure_contact_kernel" + suffix)
    def structure_contact_kernel(
        # Model:
        particle_X: wp.array(dtype=wp.vec3),
        particle_mass: wp.array(dtype=float),
        particle_area: wp.array(dtype=float),
        particle_contact_radius: wp.array(dtype=float),
        neighbor_offsets: wp.array(dtype=wp.int32),
        neighbor_bond: wp.array(dtype=wp.int32),
        particle_thickness: wp.array(dtype=float),
        reference_thickness: float,
        structure_count: int,
        shape: StructureShape,
        moment_offset: wp.array(dtype=wp.vec3),
        contact_k: wp.array(dtype=float),
        hertz_k: wp.array(dtype=float),
        friction: wp.array(dtype=float),
        crush_pressure: wp.array(dtype=float),
        crush_iso: wp.array(dtype=wp.vec2),
        crush_factor: wp.array(dtype=float),
        rate: CrushingRate,
        panel_loads: Panels,
        law: int,
        damping_ratio: float,
        dt: float,
        clock: wp.array(dtype=wp.float64),
        # State in:
        particle_u: wp.array(dtype=wp.vec3),
        particle_v: wp.array(dtype=wp.vec3),
        particle_normal: wp.array(dtype=wp.vec3),
        structure_x: wp.array(dtype=wp.vec3),
        structure_v: wp.array(dtype=wp.vec3),
        structure_turn: wp.array(dtype=wp.vec4),
        # State in/out:
        particle_active: wp.array(dtype=wp.int32),
        contact_slip: wp.array(dtype=wp.vec3),
        contact_crush: wp.array(dtype=float),
        bond_state: wp.array(dtype=wp.int32),
        bond_break_time: wp.array(dtype=float),
        # Out:
        particle_f: wp.array(dtype=wp.vec3),
        structure_f: wp.array(dtype=wp.vec3),
        structure_m: wp.array(dtype=wp.vec3),
    ):
        i = wp.tid()
        if particle_active[i] == 0:
            return
        x = particle_X[i] + particle_u[i]
        a = disk_normal(particle_normal[i])
        r_p = particle_contact_radius[i]
        thickness = particle_thickness[i]
        half_h = 0.5 * thickness
        # The contact stiffnesses hold at the reference thickness and scale with the particle's own.
        k_scale = float(1.0)
        if thickness != reference_thickness:
            k_scale = thickness / reference_thickness
        core = wp.max(r_p - half_h, 0.0)
        strength = float(1.0)
        if crush_factor.shape[0] > 0:  # ice.strength_variation.crushing: the particle's own crushing strength
            strength = crush_factor[i]
        for k in range(structure_count):
            slot = i * structure_count + k
            centre = structure_x[k]
            turn = structure_turn[k]  # (angle turned since the start, yaw rate, its cos, sin): frames turn with it
            g, n, c = structure_gap(k, x, a, core, half_h, r_p, thickness, shape, centre, turn)
            if g >= 0.0:
                contact_slip[slot] = wp.vec3(0.0)
                if rate.count > 0:
                    rate.filtered[slot] = -1.0
                continue
            if -g > half_h and contact_crush[slot] == 0.0 and wp.length_sq(contact_slip[slot]) == 0.0:
                # A first touch deeper than h/2 is a particle that came round the edge of a finite face
                # (from the side or behind), not one the face ran into: no contact.
                continue
            p_c = crush_pressure[k]
            if thickness != reference_thickness and crush_iso[k][0] > 0.0:
                p_c = iso_pressure(thickness, crush_iso[k][1], crush_iso[k][0])  # ISO's p_G of this floe's own h
            cap = p_c * thickness * 2.0 * r_p * strength
            # The face's own velocity at the contact point: the reference point's, plus the turn's.
            rel_v = particle_v[i] - structure_v[k] - wp.cross(wp.vec3(0.0, 0.0, turn[1]), c - centre)
            if rate.count > 0:
                cap = cap * rate_factor(indentation_speed(slot, rel_v, n, rate), rate)
            k_lin = k_scale * contact_k[k]
            force, k_tan, crushed = normal_contact_force(-g, contact_crush[slot], k_lin, k_scale * hertz_k[k], law, cap)
            contact_crush[slot] = crushed
            if crushed > particle_area[i] / (2.0 * r_p):
                # Crushed through: the particle leaves the ice (its bonds go, it stops moving and touching). The
                # depth is its area over its contact width 2 r_p, so the face has done p_c times its volume of work
                # on it, and the particles in contact along the face carry p_c h per metre of it, whatever the
                # mesh (docs/structures.md, "Contact laws").
                remove_particle(i, neighbor_offsets, neighbor_bond, particle_active, bond_state, bond_break_time, clock)
                return
            if force <= 0.0:
                contact_slip[slot] = wp.vec3(0.0)
                continue
            c_n = 2.0 * damping_ratio * wp.sqrt(particle_mass[i] * k_tan)
            f_n = force - c_n * wp.dot(rel_v, n)
            if cap > 0.0:
                f_n = wp.min(f_n, cap)
            f_n = wp.max(f_n, 0.0)
            # Tangential spring on the sliding of the particle over the surface, capped at mu * F_n.
            k_t = 0.8 * k_tan
            # Cap on the total normal force: a cap on the spring part alone lets a rattling particle
            # (dashpot pulling the force down while it lifts off) hold on a slope steeper than atan(mu).
            s = friction_update(contact_slip[slot], rel_v, n, dt, k_t, friction[k] * f_n)
            contact_slip[slot] = s
            f = f_n * n - k_t * s
            wp.atomic_add(particle_f, i, f)
            wp.atomic_sub(structure_f, k, f)
            wp.atomic_sub(structure_m, k, wp.cross(c - (centre + moment_offset[k]), f))
            if wp.static(panels):
                add_to_panels(k, c, centre, turn, f, f_n, panel_loads)


    @wp.kernel(name="structure_gap_kernel" + suffix)
    def structure_gap_kernel(
        particle_X: wp.array(dtype=wp.vec3),
        particle_contact_radius: wp.array(dtype=float),
        particle_thickness: wp.array(dtype=float),
        structure_count: int,
        shape: StructureShape,
        particle_u: wp.array(dtype=wp.vec3),
        particle_normal: wp.array(dtype=wp.vec3),
        particle_active: wp.array(dtype=wp.int32),
        structure_x: wp.array(dtype=wp.vec3),
        structure_turn: wp.array(dtype=wp.vec4),
        # Out:
        gap: wp.array2d(dtype=float),
    ):
        """Each particle's gap to each structure where it stands now (the contact kernel's geometry, no force,
        nothing written but `gap`, shape (n, s); 1 out of reach or for a crushed-away particle)."""
        i = wp.tid()
        x = particle_X[i] + particle_u[i]
        r_p = particle_contact_radius[i]
        half_h = 0.5 * particle_thickness[i]
        for k in range(structure_count):
            g = float(1.0)
            if particle_active[i] != 0:
                g, n, c = structure_gap(k, x, disk_normal(particle_normal[i]), wp.max(r_p - half_h, 0.0), half_h, r_p,
                                        particle_thickness[i], shape, structure_x[k], structure_turn[k])
            gap[i, k] = g

    return structure_gap, structure_contact_kernel, structure_gap_kernel


# Every variant is made at import, so that the module's kernels (and its hash) are fixed before a first
# launch: a kernel added later would reload the module, under a CUDA graph's capture too.
ANALYTIC_KERNELS = structure_kernels(False)
SURFACE_KERNELS = structure_kernels(True)
PANEL_KERNELS = {False: structure_kernels(False, True), True: structure_kernels(True, True)}
"The variants with panels, by whether a surface is among the structures."


def kernels_for(structures: StructureModel):
    """The kernel variant for these structures: with the BVH query only where one is a surface, and the
    panels' loop only where a structure has panels."""
    if structures.panel_count:
        return PANEL_KERNELS[structures.has_surfaces]
    return SURFACE_KERNELS if structures.has_surfaces else ANALYTIC_KERNELS


def structure_gaps(model: Model, structures: StructureModel, state: State):
    """(n, s) float64 gaps [m] of every particle to every structure as placed in `state` (negative: overlap;
    1 out of reach), by the contact kernel's geometry; the state is not changed."""
    import numpy as np

    n, count = model.particle_count, structures.count
    if count == 0 or n == 0:
        return np.ones((n, count))
    gap = wp.zeros((n, count), dtype=float, device=model.device)
    s = structures
    wp.launch(kernels_for(s)[2], dim=n, device=model.device,
              inputs=[model.particle_X_device, model.particle_contact_radius, model.particle_thickness, count,
                      structure_shape(s), state.particle_u, state.particle_normal, state.particle_active,
                      state.structure_x, state.structure_turn],
              outputs=[gap])
    return gap.numpy().astype(np.float64)


@wp.func
def accumulate_load(
    k: int,
    structure_f: wp.array(dtype=wp.vec3),
    structure_m: wp.array(dtype=wp.vec3),
    f_sum: wp.array(dtype=wp.vec3),
    m_sum: wp.array(dtype=wp.vec3),
    f_max: wp.array(dtype=wp.vec3),
):
    """Add structure k's load of this step to the recorder's sums and peaks (solvers.integrate.end_step_kernel)."""
    f = structure_f[k]
    f_sum[k] = f_sum[k] + f
    m_sum[k] = m_sum[k] + structure_m[k]
    # Peak of the per-step load magnitude per component (the recorder also keeps interval means).
    f_max[k] = wp.vec3(wp.max(f_max[k][0], wp.abs(f[0])), wp.max(f_max[k][1], wp.abs(f[1])),
                       wp.max(f_max[k][2], wp.abs(f[2])))


@wp.struct
class PanelSums:
    """The panels' step loads and the recorder's sums of them (State.panel_*), for the closing pass."""

    count: int  # panels of all the structures (0: nothing read or written)
    step_f: wp.array(dtype=wp.vec3)
    step_fn: wp.array(dtype=float)
    f_sum: wp.array(dtype=wp.vec3)
    fn_sum: wp.array(dtype=float)
    fn_peak: wp.array(dtype=float)


def panel_sums(structures: StructureModel | None, state: State) -> PanelSums:
    """The panels of `structures` (none: count 0) and their sums in `state` as one kernel argument."""
    s = PanelSums()
    s.count = structures.panel_count if structures is not None else 0
    s.step_f, s.step_fn = state.panel_f, state.panel_fn
    s.f_sum, s.fn_sum, s.fn_peak = state.panel_f_sum, state.panel_fn_sum, state.panel_fn_peak
    return s


@wp.func
def add_panel_sums(i: int, threads: int, s: PanelSums):
    """Thread i's share (panels i, i + threads, ...) of adding the panels' step loads to the recorder's sums and
    peaks, once every contact of the step is in (the step's opening clears them). Spread over the closing
    pass's threads rather than looped in the single-thread tail, where a GPU would serialise a memory round
    trip per panel, every step."""
    q = i
    while q < s.count:
        s.f_sum[q] = s.f_sum[q] + s.step_f[q]
        fn = s.step_fn[q]
        s.fn_sum[q] = s.fn_sum[q] + fn
        s.fn_peak[q] = wp.max(s.fn_peak[q], fn)
        q += threads


def update_structures(structures: StructureModel, state: State) -> None:
    """Move the structures to the clock's time and zero their per-step loads, as a launch of its own (the
    step does this in its first launch instead: solvers.opening)."""
    if structures.count == 0:
        return
    wp.launch(structure_motion_kernel, dim=structures.count, device=state.particle_u.device,
              inputs=[structures.path_offsets, structures.path_time, structures.path_position, structures.path_turn,
                      structures.path_extrapolate, structures.ramp_time, structures.heading, state.structure_q,
                      state.structure_qdot, state.structure_yaw, state.clock],
              outputs=[state.structure_x, state.structure_v, state.structure_turn, state.structure_f,
                       state.structure_m])
    state.panel_f.zero_()
    state.panel_fn.zero_()


def eval_structure_forces(model: Model, structures: StructureModel, state: State, dt: float, law: int,
                          damping_ratio: float) -> None:
    if structures.count == 0 or model.particle_count == 0:
        return
    s = structures
    wp.launch(
        kernels_for(s)[1], dim=model.particle_count, device=model.device,
        inputs=[model.particle_X_device, model.particle_mass, model.particle_area, model.particle_contact_radius,
                model.neighbor_offsets, model.neighbor_bond, model.particle_thickness, model.thickness, s.count,
                structure_shape(s), s.moment_offset, s.contact_k, s.hertz_k, s.friction, s.crush_pressure, s.crush_iso,
                model.particle_crush_factor, crushing_rate(s, state, dt), panels_of(s, state), law,
                damping_ratio, dt, state.clock,
                state.particle_u, state.particle_v, state.particle_normal, state.structure_x, state.structure_v,
                state.structure_turn, state.particle_active, state.structure_contact_slip, state.structure_contact_crush,
                state.bond_state, state.bond_break_time],
        outputs=[state.particle_f, state.structure_f, state.structure_m],
    )


__all__ = ["update_structures", "eval_structure_forces", "structure_gaps", "accumulate_load", "add_panel_sums", "panel_sums", "place_structure", "move_structure", "LAW_LINEAR", "LAW_HERTZ"]
