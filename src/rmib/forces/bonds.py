"""Static-bond forces: axial springs, LMN tangent-plane bending, failure, broken-bond friction.

Three layers per term: pure `@wp.func` laws, thin kernels, and Python launchers (`eval_*`).
The exact formulas are in docs/model.md; tests/reference/ holds numpy oracles of each.
"""

from __future__ import annotations

import warp as wp

from ..solvers.clock import clock_time
from ..solvers.opening import StepOpening, no_opening, open_step
from ..dynamic.candidates import ContactCandidates
from .contacts import IceContact, ice_contact_pair, ice_contact_params
from .friction import friction_update
from ..sim.model import BOND_BROKEN, BOND_INTACT, BOND_RELEASED, MODEL_THESIS, Model, State, sym6

# Forward-only kernels: no adjoint code to compile; fast math is safe for these force laws.
wp.set_module_options({"enable_backward": False, "fast_math": True})

INTACT = wp.constant(BOND_INTACT)
BROKEN = wp.constant(BOND_BROKEN)
RELEASED = wp.constant(BOND_RELEASED)

# The 10 distinct components of a symmetric third-order tensor (third moments of the bond vectors).
vec10 = wp.types.vector(length=10, dtype=float)


# ----------------------------------------------------------------------------------------------
# Laws


@wp.func
def bond_vector(rest: wp.vec3, u_i: wp.vec3, u_j: wp.vec3):
    """Current bond vector d = R + (u_j - u_i): accurate in float32 far from the origin."""
    return rest + (u_j - u_i)


@wp.func
def bond_stretch(rest: wp.vec3, du: wp.vec3, length: float, rest_length: float):
    """L - L0 without cancellation: (|R + du|^2 - |R|^2) / (L + L0) = (2 R.du + du.du) / (L + L0).

    Subtracting two float32 lengths near 1 m resolves only ~1e-7 m; this form resolves a 1e-6 strain
    to ~1e-4 relative (tests/test_numerics.py)."""
    return (2.0 * wp.dot(rest, du) + wp.dot(du, du)) / (length + rest_length)


@wp.func
def axial_force(e: wp.vec3, dv: wp.vec3, stretch: float, k: float, c: float, compression_only: int):
    """Force on particle i of an axial spring-dashpot along the unit bond direction e (F_j = -F_i)."""
    if compression_only != 0 and stretch >= 0.0:
        return wp.vec3(0.0)
    return (k * stretch + c * wp.dot(dv, e)) * e


@wp.func
def smallest_eigenvector(C: wp.mat33):
    """Unit eigenvector of the smallest eigenvalue of a symmetric PSD 3x3 matrix, oriented +z.

    The adjugate adj(C) = sum_k (prod_{m!=k} lambda_m) q_k q_k^T is dominated by the smallest-eigenvalue
    direction when that eigenvalue is well separated (a bond stencil: lambda_min ~ sum w^2 << sum l^2).
    Its largest row, refined by one power step, gives the eigenvector with a contamination of
    (lambda_min / lambda_mid)^2, with no transcendental functions (5x cheaper than the trigonometric
    closed form on the CPU). Returns (normal, ratio); ratio = I2 / tr^2 ~ lambda_mid / lambda_max
    (near 0: collinear stencil)."""
    c0 = wp.vec3(C[0, 0], C[1, 0], C[2, 0])
    c1 = wp.vec3(C[0, 1], C[1, 1], C[2, 1])
    c2 = wp.vec3(C[0, 2], C[1, 2], C[2, 2])
    r0 = wp.cross(c1, c2)
    r1 = wp.cross(c2, c0)
    r2 = wp.cross(c0, c1)
    a = r0
    if wp.length_sq(r1) > wp.length_sq(a):
        a = r1
    if wp.length_sq(r2) > wp.length_sq(a):
        a = r2
    a = wp.vec3(wp.dot(r0, a), wp.dot(r1, a), wp.dot(r2, a))
    trace = C[0, 0] + C[1, 1] + C[2, 2]
    invariant2 = r0[0] + r1[1] + r2[2]
    if a[2] < 0.0:
        a = -a
    norm = wp.length(a)
    if norm <= 0.0:
        return wp.vec3(0.0, 0.0, 1.0), 0.0
    return a / norm, invariant2 / wp.max(trace * trace, 1.0e-30)


@wp.func
def normal_component(S: sym6, e: wp.vec3):
    """e^T S e for a symmetric tensor stored as (xx, xy, xz, yy, yz, zz)."""
    return (S[0] * e[0] * e[0] + S[3] * e[1] * e[1] + S[5] * e[2] * e[2]
            + 2.0 * (S[1] * e[0] * e[1] + S[2] * e[0] * e[2] + S[4] * e[1] * e[2]))


@wp.func
def bending_readings(e: wp.vec3, stress_i: sym6, stress_j: sym6):
    """|e^T S e| at the two ends: the bending (outer-fibre) stress normal to the bond's crack plane, from the
    smoothed moment-virial stress S of each end particle (docs/model.md)."""
    return wp.abs(normal_component(stress_i, e)), wp.abs(normal_component(stress_j, e))


@wp.func
def crack_normal(S: sym6, a: wp.vec3):
    """Unit in-plane direction of the principal bending stress of larger magnitude of S (the normal of the
    crack plane a failure opens), in the tangent plane of a; zero where a is (a free hinge). Its sign is
    fixed by the basis (t1 = a x ref), so the same S and a give the same n in every kernel."""
    ref = wp.vec3(1.0, 0.0, 0.0)
    if wp.abs(a[0]) > 0.9:
        ref = wp.vec3(0.0, 1.0, 0.0)
    t1 = wp.cross(a, ref)
    if wp.length_sq(t1) <= 0.0:
        return wp.vec3(0.0)
    t1 = wp.normalize(t1)
    t2 = wp.cross(a, t1)
    s11 = normal_component(S, t1)
    s22 = normal_component(S, t2)
    s12 = (S[0] * t1[0] * t2[0] + S[3] * t1[1] * t2[1] + S[5] * t1[2] * t2[2]
           + S[1] * (t1[0] * t2[1] + t1[1] * t2[0]) + S[2] * (t1[0] * t2[2] + t1[2] * t2[0])
           + S[4] * (t1[1] * t2[2] + t1[2] * t2[1]))
    theta = 0.5 * wp.atan2(2.0 * s12, s11 - s22)  # the direction of the algebraically larger eigenvalue
    if s11 + s22 < 0.0:  # then the smaller one is larger in magnitude: the bottom fibre governs
        theta += 0.5 * wp.pi
    return wp.cos(theta) * t1 + wp.sin(theta) * t2


@wp.func
def broken_bond_force(
    b: int, e: wp.vec3, dv: wp.vec3, stretch: float, k: float, c: float, thickness: float, friction: float,
    dt: float, bond_state: wp.array(dtype=wp.int32), bond_slip: wp.array(dtype=wp.vec3),
):
    """Broken bond: compression-only contact with Coulomb friction; released once pulled apart by > h.

    Returns the force on particle i and updates the bond's state and tangential spring."""
    if stretch > thickness:
        bond_state[b] = RELEASED
        bond_slip[b] = wp.vec3(0.0)
        return wp.vec3(0.0)
    if stretch >= 0.0:
        bond_slip[b] = wp.vec3(0.0)
        return wp.vec3(0.0)
    f_n = axial_force(e, dv, stretch, k, c, 1)
    # Coulomb cap from the spring part of the normal force (the dashpot does not press the faces).
    slip = friction_update(bond_slip[b], dv, e, dt, 0.8 * k, -friction * k * stretch)
    bond_slip[b] = slip
    return f_n + 0.8 * k * slip


# ----------------------------------------------------------------------------------------------
# Kernels


@wp.func
def projected_moment(a: wp.vec3, t: vec10):
    """P (sum_j w_j d_j d_j^T) P with w_j = d_j . a and P = I - a a^T, from the third moments
    t = sum_j d_j (x) d_j (x) d_j (10 symmetric components xxx xxy xxz xyy xyz xzz yyy yyz yzz zzz).

    Equals sum_j w_j p_j p_j^T, p_j = P d_j, without a second pass over the neighbours. In float32 the
    contraction loses ~eps |d|^3 per neighbour: ~1e-4 of the stress at failure (w ~ 1e-3 |d|)."""
    m00 = a[0] * t[0] + a[1] * t[1] + a[2] * t[2]
    m01 = a[0] * t[1] + a[1] * t[3] + a[2] * t[4]
    m02 = a[0] * t[2] + a[1] * t[4] + a[2] * t[5]
    m11 = a[0] * t[3] + a[1] * t[6] + a[2] * t[7]
    m12 = a[0] * t[4] + a[1] * t[7] + a[2] * t[8]
    m22 = a[0] * t[5] + a[1] * t[8] + a[2] * t[9]
    M = wp.mat33(m00, m01, m02, m01, m11, m12, m02, m12, m22)
    P = wp.identity(n=3, dtype=float) - wp.outer(a, a)
    V = P * M * P
    return sym6(V[0, 0], V[0, 1], V[0, 2], V[1, 1], V[1, 2], V[2, 2])


@wp.func
def rest_plane_normal(i: int, neighbor_rest: wp.array(dtype=wp.vec3), neighbor_offsets: wp.array(dtype=wp.int32),
                      neighbor_bond: wp.array(dtype=wp.int32), bond_state: wp.array(dtype=wp.int32)):
    """The rest normal a0_i of particle i's intact stencil: the least-squares plane through X_i of its intact
    neighbours' rest positions, oriented +z (zero for a degenerate stencil)."""
    C = wp.mat33(0.0)
    for e in range(neighbor_offsets[i], neighbor_offsets[i + 1]):
        if bond_state[neighbor_bond[e]] == INTACT:
            C += wp.outer(neighbor_rest[e], neighbor_rest[e])
    a0, ratio = smallest_eigenvector(C)
    if ratio > 1.0e-6:
        return a0
    return wp.vec3(0.0)


@wp.kernel
def lmn_normal_kernel(
    # Model:
    neighbor_rest: wp.array(dtype=wp.vec3),
    neighbor_offsets: wp.array(dtype=wp.int32),
    neighbor_index: wp.array(dtype=wp.int32),
    neighbor_bond: wp.array(dtype=wp.int32),
    neighbor_stress_weight: wp.array(dtype=float),
    particle_moment_scale: wp.array(dtype=float),
    compute_moment: int,
    # State in:
    particle_u: wp.array(dtype=wp.vec3),
    bond_state: wp.array(dtype=wp.int32),
    # State in/out (a curved rest shape only; empty for a flat sheet):
    normal_sign: wp.array(dtype=float),
    rest_normal: wp.array(dtype=wp.vec3),
    stencil_count: wp.array(dtype=wp.int32),
    # Out:
    normal_out: wp.array(dtype=wp.vec3),
    normal_ok_out: wp.array(dtype=wp.int32),
    moment_out: wp.array(dtype=sym6),
    opening: StepOpening,
):
    """Least-squares tangent-plane normal through x_i over intact bonded neighbours and (compute_moment)
    the moment virial V_i = (3 k_s,i / h^2) sum_j alpha_ij (w_ij - o_i w0_ij) p_ij p_ij^T, p_ij = d_ij - w_ij a_i
    [N m = Pa m^2]; w0 = 0 on a flat sheet, alpha the stencil weights (empty: 1).

    One pass over the neighbours: second moments for the normal, third moments for the virial. As the
    step's first launch it also opens the step (solvers.opening). A curved rest shape measures w against
    the rest plane of the same intact stencil, w0_ij = R_ij . a0_i: a0_i (rest_normal) is fitted in the first
    pass and refitted when a bond of the stencil has failed (its intact count fell below stencil_count),
    since the plane of part of a curved stencil is not the whole one's. And it tracks o_i, the side of the +z-oriented normal the body's
    rest upper side is on: the orientation flips o_i when the particle turns past vertical (the new normal
    then opposes last step's)."""
    i = wp.tid()
    open_step(i, opening)
    u_i = particle_u[i]
    curved = rest_normal.shape[0] > 0
    weighted = neighbor_stress_weight.shape[0] > 0
    # Second moments sum d d^T (symmetric) and third moments sum d (x) d (x) d, as scalars: the
    # CPU compiler keeps them in registers.
    cxx = float(0.0)
    cxy = float(0.0)
    cxz = float(0.0)
    cyy = float(0.0)
    cyz = float(0.0)
    czz = float(0.0)
    t = vec10()
    count = int(0)
    for e in range(neighbor_offsets[i], neighbor_offsets[i + 1]):
        if bond_state[neighbor_bond[e]] == INTACT:
            d = bond_vector(neighbor_rest[e], u_i, particle_u[neighbor_index[e]])
            xx = d[0] * d[0]
            xy = d[0] * d[1]
            xz = d[0] * d[2]
            yy = d[1] * d[1]
            yz = d[1] * d[2]
            zz = d[2] * d[2]
            cxx += xx
            cxy += xy
            cxz += xz
            cyy += yy
            cyz += yz
            czz += zz
            if compute_moment != 0:
                m = vec10(
                    xx * d[0], xx * d[1], xx * d[2], xy * d[1], xy * d[2], xz * d[2], yy * d[1], yy * d[2],
                    yz * d[2], zz * d[2])
                if weighted:
                    m = neighbor_stress_weight[e] * m
                t += m
            count += 1
    previous = normal_out[i]
    # A free hinge gets a zero normal: its w and bending forces then vanish without a flag read per bond.
    normal_out[i] = wp.vec3(0.0)
    normal_ok_out[i] = 0
    if count >= 2:
        C = wp.mat33(cxx, cxy, cxz, cxy, cyy, cyz, cxz, cyz, czz)
        a, ratio = smallest_eigenvector(C)
        if ratio > 1.0e-6:
            normal_out[i] = a
            normal_ok_out[i] = 1
            s = float(1.0)
            a0 = wp.vec3(0.0)
            if curved:
                s = normal_sign[i]
                if wp.dot(a, previous) < 0.0:  # a's +z orientation flipped it: the body did not
                    s = -s
                    normal_sign[i] = s
                a0 = rest_normal[i]
                if count != stencil_count[i]:  # the first pass, or (bonds never heal) a failure in the stencil
                    a0 = rest_plane_normal(i, neighbor_rest, neighbor_offsets, neighbor_bond, bond_state)
                    rest_normal[i] = a0
                    stencil_count[i] = count
            if compute_moment != 0:
                V = projected_moment(a, t)
                if curved:
                    # The rest deviations' part, - s sum_j w0_ij p_ij p_ij^T, in a second pass: accumulated
                    # in the first it would hold six more sums live beside t and C (53 -> 90 registers on
                    # sm_90, half the occupancy, paid by level ice too); here t and C are dead.
                    for e in range(neighbor_offsets[i], neighbor_offsets[i + 1]):
                        if bond_state[neighbor_bond[e]] == INTACT:
                            R = neighbor_rest[e]
                            d = bond_vector(R, u_i, particle_u[neighbor_index[e]])
                            p = d - wp.dot(d, a) * a
                            weight = float(1.0)
                            if weighted:
                                weight = neighbor_stress_weight[e]
                            V -= (weight * s * wp.dot(R, a0)) * sym6(p[0] * p[0], p[0] * p[1], p[0] * p[2], p[1] * p[1],
                                                            p[1] * p[2], p[2] * p[2])
                moment_out[i] = particle_moment_scale[i] * V
                return
    if compute_moment != 0:
        moment_out[i] = sym6()


@wp.kernel
def stress_smoothing_kernel(
    # Model:
    neighbor_offsets: wp.array(dtype=wp.int32),
    neighbor_index: wp.array(dtype=wp.int32),
    neighbor_bond: wp.array(dtype=wp.int32),
    particle_area: wp.array(dtype=float),
    # State in:
    bond_state: wp.array(dtype=wp.int32),
    normal: wp.array(dtype=wp.vec3),
    moment: wp.array(dtype=sym6),
    # Out:
    stress_out: wp.array(dtype=sym6),
):
    """Bending stress S_i = (V_i + sum_j sgn(a_i.a_j) V_j) / (A_i + sum_j A_j) over i and its intact
    neighbours [Pa]: the area average of the moment-virial stress V/A over the one-ring (outer fibre,
    6 M / h^2). V flips sign with a; the sign factor keeps the average consistent for any orientation."""
    i = wp.tid()
    V = moment[i]
    a_i = normal[i]
    area = particle_area[i]
    for e in range(neighbor_offsets[i], neighbor_offsets[i + 1]):
        if bond_state[neighbor_bond[e]] == INTACT:
            j = neighbor_index[e]
            if wp.dot(a_i, normal[j]) < 0.0:
                V -= moment[j]
            else:
                V += moment[j]
            area += particle_area[j]
    stress_out[i] = V / area


@wp.kernel
def triangle_normal_kernel(
    # Model:
    particle_X: wp.array(dtype=wp.vec3),
    triangles: wp.array(dtype=wp.int32),
    ring_offsets: wp.array(dtype=wp.int32),
    ring_triangles: wp.array(dtype=wp.int32),
    # State in:
    particle_u: wp.array(dtype=wp.vec3),
    # Out:
    normal_out: wp.array(dtype=wp.vec3),
    normal_ok_out: wp.array(dtype=wp.int32),
    opening: StepOpening,
):
    """Thesis normal: average of the area-weighted triangle normals of the LMN (edge vectors from u); opens
    the step too (solvers.opening)."""
    i = wp.tid()
    open_step(i, opening)
    n = wp.vec3(0.0)
    for r in range(ring_offsets[i], ring_offsets[i + 1]):
        t = ring_triangles[r]
        a = triangles[3 * t]
        b = triangles[3 * t + 1]
        c = triangles[3 * t + 2]
        e1 = (particle_X[b] - particle_X[a]) + (particle_u[b] - particle_u[a])
        e2 = (particle_X[c] - particle_X[a]) + (particle_u[c] - particle_u[a])
        tn = wp.cross(e1, e2)
        if tn[2] < 0.0:
            tn = -tn
        n += tn
    normal_out[i] = wp.normalize(n)
    normal_ok_out[i] = 1


@wp.func
def at_crack_tip(p: int, ring_offsets: wp.array(dtype=wp.int32), ring_triangles: wp.array(dtype=wp.int32),
                 triangles: wp.array(dtype=wp.int32), triangle_bonds: wp.array(dtype=wp.int32),
                 bond_break_time: wp.array(dtype=float), now: float, delay: float):
    """Whether particle p is the apex of a crack's tip triangle: one with exactly one broken edge, opposite p
    (a crack that runs across a triangle breaks two of its edges, so one is where a crack ends; its faces'
    have two), broken at least `delay` before now (a crack runs no faster than its speed limit). p's bonds
    are the ones ahead of the tip; the broken edge's own ends lie on the crack's faces, which keep the
    strength. Only edges broken before this step count (one breaking this step carries this step's time):
    the same in any thread order."""
    tip = bool(False)
    for r in range(ring_offsets[p], ring_offsets[p + 1]):
        t = ring_triangles[r]
        broken = int(0)
        edge = int(0)
        when = float(0.0)
        for c in range(3):
            tb = bond_break_time[triangle_bonds[3 * t + c]]
            if tb >= 0.0 and tb < now:
                broken += 1
                edge = c
                when = tb
        # edge c joins corners c and c + 1: its apex is corner c + 2
        if broken == 1 and when <= now - delay and triangles[3 * t + (edge + 2) % 3] == p:
            tip = True
    return tip


@wp.kernel
def bond_force_kernel(
    # Model:
    bond_i: wp.array(dtype=wp.int32),
    bond_j: wp.array(dtype=wp.int32),
    bond_rest: wp.array(dtype=wp.vec3),
    bond_rest_length: wp.array(dtype=float),
    bond_k: wp.array(dtype=float),
    bond_c: wp.array(dtype=float),
    bond_strength: wp.array(dtype=float),
    bond_flexural_scale: wp.array(dtype=float),
    bond_tip_strength: wp.array(dtype=float),
    crack_speed: float,
    ring_offsets: wp.array(dtype=wp.int32),
    ring_triangles: wp.array(dtype=wp.int32),
    triangles: wp.array(dtype=wp.int32),
    triangle_bonds: wp.array(dtype=wp.int32),
    particle_bend_k: wp.array(dtype=float),
    particle_bend_c: wp.array(dtype=float),
    bending_damped: int,
    particle_thickness: wp.array(dtype=float),
    youngs_modulus: float,
    tensile_limit: float,
    flexural_limit: float,
    breakable: int,
    bond_crack_slots: wp.array(dtype=wp.int32),
    friction: float,
    dt: float,
    clock: wp.array(dtype=wp.float64),
    # State in:
    particle_u: wp.array(dtype=wp.vec3),
    particle_v: wp.array(dtype=wp.vec3),
    normal: wp.array(dtype=wp.vec3),
    normal_sign: wp.array(dtype=float),
    rest_normal: wp.array(dtype=wp.vec3),
    stress: wp.array(dtype=sym6),
    particle_fix: wp.array(dtype=wp.int32),
    particle_active: wp.array(dtype=wp.int32),
    # Dynamic bonds (threads past the static ones):
    pairs: IceContact,
    # State in/out:
    bond_state: wp.array(dtype=wp.int32),
    bond_slip: wp.array(dtype=wp.vec3),
    bond_break_time: wp.array(dtype=float),
    # Out:
    particle_f: wp.array(dtype=wp.vec3),
    particle_crack: wp.array(dtype=wp.int32),
):
    """Default model: axial + two tangent-plane springs per intact bond; friction for broken ones. A bond
    that breaks in bending marks the end where its crack plane opens (particle_crack; empty: none)."""
    b = wp.tid()
    if b >= bond_i.shape[0]:  # a dynamic bond: contact candidate b - (static count)
        ice_contact_pair(b - bond_i.shape[0], pairs, dt, particle_u, particle_v, normal, particle_active, bond_state,
                         bond_break_time, clock, particle_f)
        return
    state = bond_state[b]
    if state == RELEASED:
        return
    i = bond_i[b]
    j = bond_j[b]
    rest = bond_rest[b]
    du = particle_u[j] - particle_u[i]
    d = rest + du
    dv = particle_v[j] - particle_v[i]
    L0 = bond_rest_length[b]
    length = wp.length(d)
    stretch = bond_stretch(rest, du, length, L0)
    e = d / wp.max(length, 1.0e-12)
    k = bond_k[b]

    if state == INTACT:
        # Out-of-plane deviations of j from i's tangent plane and of i from j's.
        a_i = normal[i]
        a_j = normal[j]
        w_ij = wp.dot(d, a_i)
        w_ji = -wp.dot(d, a_j)
        if rest_normal.shape[0] > 0:  # a curved rest shape: deviations from its planes (lmn_normal_kernel)
            w_ij -= normal_sign[i] * wp.dot(rest, rest_normal[i])
            w_ji += normal_sign[j] * wp.dot(rest, rest_normal[j])  # w0_ji = -R . a0_j
        if breakable != 0:
            sf = flexural_limit
            if bond_flexural_scale.shape[0] > 0:  # outline bonds: c_F,e / c_F (bond.edge_flexural_factor)
                sf = flexural_limit * bond_flexural_scale[b]
            # Failure index E eps_a / st + sigma_b / sf (>= 1 breaks; st, sf include the mesh factors), sigma_b
            # the larger end's reading.
            s_i, s_j = bending_readings(e, stress[i], stress[j])
            tensile = youngs_modulus * stretch / (L0 * tensile_limit)
            flexural = wp.max(s_i, s_j) / sf
            index = tensile + flexural
            # A bond between two fully held particles cannot deform: it is part of the clamp, not the
            # body (checked only for the rare bond at failure: two fewer gathers per bond).
            limit = 1.0
            if bond_strength.shape[0] > 0:  # ice.strength_variation: the bond's own strength
                limit = bond_strength[b]
            if bond_tip_strength.shape[0] > 0 and index >= limit * bond_tip_strength[b]:
                # ice.fracture_toughness: a bond with an end ahead of a crack's tip (the apex of a triangle with
                # one broken edge) breaks at its crack-tip strength; the crack's faces keep the strength.
                now = clock_time(clock)
                delay = L0 / crack_speed  # a bond's length per crack speed: the crack's next step
                if (at_crack_tip(i, ring_offsets, ring_triangles, triangles, triangle_bonds, bond_break_time, now,
                                 delay)
                        or at_crack_tip(j, ring_offsets, ring_triangles, triangles, triangle_bonds, bond_break_time,
                                        now, delay)):
                    limit = limit * bond_tip_strength[b]
            if index >= limit and (particle_fix[i] != 7 or particle_fix[j] != 7):
                state = BROKEN
                bond_state[b] = BROKEN
                bond_break_time[b] = clock_time(clock)
                if flexural >= tensile and particle_crack.shape[0] > 0:
                    # Broken in bending: a crack plane opens at the end that read the larger stress; the bond
                    # is marked by its slot in that end's row (crack_plane_kernel finds the plane).
                    slots = bond_crack_slots[b]
                    if s_i >= s_j:
                        wp.atomic_or(particle_crack, i, 1 << (slots & 255))
                    else:
                        wp.atomic_or(particle_crack, j, 1 << (slots >> 8))
        if state == INTACT:
            f_i = axial_force(e, dv, stretch, k, bond_c[b], 0)
            # Stencil of j: deviation of i is w_ji, relative velocity of i w.r.t. j is -dv.
            f_bi = particle_bend_k[i] * w_ij
            f_bj = particle_bend_k[j] * w_ji
            if bending_damped != 0:
                f_bi += particle_bend_c[i] * wp.dot(dv, a_i)
                f_bj -= particle_bend_c[j] * wp.dot(dv, a_j)
            f_i += f_bi * a_i - f_bj * a_j
            wp.atomic_add(particle_f, i, f_i)
            wp.atomic_sub(particle_f, j, f_i)
            return

    h = 0.5 * (particle_thickness[i] + particle_thickness[j])
    f_i = broken_bond_force(b, e, dv, stretch, k, bond_c[b], h, friction, dt, bond_state, bond_slip)
    wp.atomic_add(particle_f, i, f_i)
    wp.atomic_sub(particle_f, j, f_i)


@wp.kernel
def thesis_bond_force_kernel(
    # Model:
    bond_i: wp.array(dtype=wp.int32),
    bond_j: wp.array(dtype=wp.int32),
    bond_rest: wp.array(dtype=wp.vec3),
    bond_rest_length: wp.array(dtype=float),
    bond_k: wp.array(dtype=float),
    bond_c: wp.array(dtype=float),
    bond_strength: wp.array(dtype=float),
    shear_k: float,
    delta0: float,
    thickness: float,
    breakable: int,
    friction: float,
    dt: float,
    clock: wp.array(dtype=wp.float64),
    # State in:
    particle_u: wp.array(dtype=wp.vec3),
    particle_v: wp.array(dtype=wp.vec3),
    normal: wp.array(dtype=wp.vec3),
    particle_active: wp.array(dtype=wp.int32),
    # Dynamic bonds (threads past the static ones):
    pairs: IceContact,
    # State in/out:
    bond_state: wp.array(dtype=wp.int32),
    bond_slip: wp.array(dtype=wp.vec3),
    bond_break_time: wp.array(dtype=float),
    # Out:
    particle_f: wp.array(dtype=wp.vec3),
):
    """Thesis RMIB (eqs. 1-3): u = u_j - u_i split by the mean LMN normal; |u| > delta0 breaks."""
    b = wp.tid()
    if b >= bond_i.shape[0]:  # a dynamic bond: contact candidate b - (static count)
        ice_contact_pair(b - bond_i.shape[0], pairs, dt, particle_u, particle_v, normal, particle_active, bond_state,
                         bond_break_time, clock, particle_f)
        return
    state = bond_state[b]
    if state == RELEASED:
        return
    i = bond_i[b]
    j = bond_j[b]
    u = particle_u[j] - particle_u[i]
    d = bond_rest[b] + u
    dv = particle_v[j] - particle_v[i]
    L0 = bond_rest_length[b]
    length = wp.length(d)
    stretch = bond_stretch(bond_rest[b], u, length, L0)
    e = d / wp.max(length, 1.0e-12)
    k = bond_k[b]
    if state == INTACT:
        limit = delta0
        if bond_strength.shape[0] > 0:  # ice.strength_variation: the bond's own strength
            limit = delta0 * bond_strength[b]
        if breakable != 0 and wp.length(u) > limit:
            state = BROKEN
            bond_state[b] = BROKEN
            bond_break_time[b] = clock_time(clock)
        if state == INTACT:
            a = wp.normalize(normal[i] + normal[j])
            u_s = wp.dot(u, a) * a
            f_i = k * (u - u_s) + shear_k * u_s + bond_c[b] * wp.dot(dv, e) * e
            wp.atomic_add(particle_f, i, f_i)
            wp.atomic_sub(particle_f, j, f_i)
            return
    f_i = broken_bond_force(b, e, dv, stretch, k, bond_c[b], thickness, friction, dt, bond_state, bond_slip)
    wp.atomic_add(particle_f, i, f_i)
    wp.atomic_sub(particle_f, j, f_i)


@wp.kernel
def crack_plane_kernel(
    neighbor_offsets: wp.array(dtype=wp.int32),
    neighbor_index: wp.array(dtype=wp.int32),
    neighbor_bond: wp.array(dtype=wp.int32),
    neighbor_rest: wp.array(dtype=wp.vec3),
    cos_limit: float,
    clock: wp.array(dtype=wp.float64),
    particle_u: wp.array(dtype=wp.vec3),
    normal: wp.array(dtype=wp.vec3),
    stress: wp.array(dtype=sym6),
    particle_fix: wp.array(dtype=wp.int32),
    particle_crack: wp.array(dtype=wp.int32),
    bond_state: wp.array(dtype=wp.int32),
    bond_break_time: wp.array(dtype=float),
):
    """After the bond pass, one thread per particle. Where bonds broke in bending at p this step (the bits of
    particle_crack[p]: their slots in p's row), a crack plane opens through p, normal to its principal
    bending direction n (crack_normal), and every other intact bond of p on a broken bond's side of it, at
    most acos(cos_limit) off n, breaks with it: the crack runs through the particle's stencil, not along one
    bond. Two threads may cut the same bond: both write the same state and time, so the breaks are the same
    on any device and in any thread order."""
    p = wp.tid()
    slots = particle_crack[p]
    if slots == 0:
        return
    n = crack_normal(stress[p], normal[p])
    start = neighbor_offsets[p]
    end = neighbor_offsets[p + 1]
    sides = int(0)  # 1: a broken bond on the +n side, 2: on the -n side
    for e in range(start, end):
        if (slots >> (e - start)) & 1 != 0:
            d = bond_vector(neighbor_rest[e], particle_u[p], particle_u[neighbor_index[e]])
            if wp.dot(d, n) >= 0.0:
                sides = sides | 1
            else:
                sides = sides | 2
    for e in range(start, end):
        b = neighbor_bond[e]
        m = neighbor_index[e]
        if bond_state[b] != INTACT or (particle_fix[p] == 7 and particle_fix[m] == 7):  # broken, or the clamp
            continue
        c = wp.dot(wp.normalize(bond_vector(neighbor_rest[e], particle_u[p], particle_u[m])), n)
        if ((sides & 1) != 0 and c >= cos_limit) or ((sides & 2) != 0 and c <= -cos_limit):
            bond_state[b] = BROKEN
            bond_break_time[b] = clock_time(clock)


# ----------------------------------------------------------------------------------------------
# Launchers


def crack_planes_active(model: Model) -> bool:
    """Whether bonds breaking in bending open crack planes (bond.crack_plane on a breakable calibrated sheet)."""
    return bool(model.breakable and model.bond_crack_slots is not None and model.bond_crack_slots.shape[0] > 0)


def eval_normals(model: Model, state: State, opening: StepOpening | None = None) -> None:
    """Particle normals (and, breakable, the bending stress). `opening` (solvers.opening.step_opening):
    the step's opening done in the same launch; None leaves forces and structures alone."""
    if model.particle_count == 0:
        return
    opening = opening if opening is not None else no_opening()
    if model.bond_model == MODEL_THESIS:
        wp.launch(
            triangle_normal_kernel, dim=model.particle_count, device=model.device,
            inputs=[model.particle_X_device, model.triangles, model.ring_offsets, model.ring_triangles,
                    state.particle_u],
            outputs=[state.particle_normal, state.particle_normal_ok, opening],
        )
        return
    eval_lmn_normals(model, state, opening)
    if model.breakable:
        eval_bending_stress(model, state)


def eval_lmn_normals(model: Model, state: State, opening: StepOpening | None = None) -> None:
    """Default model: LMN normals and (breakable) the moment virial, one pass over the neighbours."""
    wp.launch(
        lmn_normal_kernel, dim=model.particle_count, device=model.device,
        inputs=[model.neighbor_rest, model.neighbor_offsets, model.neighbor_index, model.neighbor_bond,
                model.neighbor_stress_weight, model.particle_moment_scale, int(model.breakable), state.particle_u, state.bond_state,
                state.particle_normal_sign, state.particle_rest_normal, state.particle_stencil_count],
        outputs=[state.particle_normal, state.particle_normal_ok, state.particle_moment,
                 opening if opening is not None else no_opening()],
    )


def eval_bending_stress(model: Model, state: State) -> None:
    """One-ring smoothing of the moment virial into the bending stress (after eval_lmn_normals)."""
    wp.launch(
        stress_smoothing_kernel, dim=model.particle_count, device=model.device,
        inputs=[model.neighbor_offsets, model.neighbor_index, model.neighbor_bond, model.particle_area,
                state.bond_state, state.particle_normal, state.particle_moment],
        outputs=[state.particle_stress],
    )


def eval_bond_forces(model: Model, state: State, dt: float, candidates: ContactCandidates | None = None) -> None:
    """Accumulate the static-bond forces and, given the contact candidates, the dynamic bonds' (ice-ice
    contact) into state.particle_f (which the caller zeroes): one launch, a thread per bond of either kind.

    A contact thread may read the state of a bond that a static thread of the same launch releases; the
    result is the same either way: a bond is released only when pulled apart by more than h, where the
    pair's gap is positive, and a skipped pair and an open one both just zero the pair's slip."""
    pairs, pair_threads = ice_contact_params(model, candidates, state.particle_touch)
    if model.bond_count + pair_threads == 0:
        return
    if model.bond_model == MODEL_THESIS:
        wp.launch(
            thesis_bond_force_kernel, dim=model.bond_count + pair_threads, device=model.device,
            inputs=[model.bond_i, model.bond_j, model.bond_rest, model.bond_rest_length, model.bond_k, model.bond_c,
                    model.bond_strength, model.thesis_shear_k, model.thesis_delta0, model.thickness, int(model.breakable),
                    model.friction_ice_ice, dt, state.clock,
                    state.particle_u, state.particle_v, state.particle_normal, state.particle_active, pairs,
                    state.bond_state, state.bond_slip, state.bond_break_time],
            outputs=[state.particle_f],
        )
        return
    wp.launch(
        bond_force_kernel, dim=model.bond_count + pair_threads, device=model.device,
        inputs=[model.bond_i, model.bond_j, model.bond_rest, model.bond_rest_length, model.bond_k,
                model.bond_c, model.bond_strength, model.bond_flexural_scale, model.bond_tip_strength,
                model.crack_speed, model.ring_offsets, model.ring_triangles, model.triangles, model.triangle_bonds, model.particle_bend_k, model.particle_bend_c, int(model.bending_damped), model.particle_thickness,
                model.youngs_modulus,
                model.tensile_strength * model.tensile_factor, model.flexural_strength * model.flexural_factor,
                int(model.breakable), model.bond_crack_slots, model.friction_ice_ice, dt, state.clock,
                state.particle_u, state.particle_v, state.particle_normal, state.particle_normal_sign,
                state.particle_rest_normal, state.particle_stress, model.particle_fix,
                state.particle_active, pairs, state.bond_state, state.bond_slip, state.bond_break_time],
        outputs=[state.particle_f, state.particle_crack],
    )
    if state.particle_crack.shape[0] > 0:
        eval_crack_planes(model, state)


def eval_crack_planes(model: Model, state: State) -> None:
    """Break the bonds across the crack planes the bond pass opened (after eval_bond_forces)."""
    wp.launch(
        crack_plane_kernel, dim=model.particle_count, device=model.device,
        inputs=[model.neighbor_offsets, model.neighbor_index, model.neighbor_bond, model.neighbor_rest,
                model.crack_plane_cos, state.clock, state.particle_u, state.particle_normal, state.particle_stress,
                model.particle_fix, state.particle_crack],
        outputs=[state.bond_state, state.bond_break_time],
    )
