"""Semi-implicit (symplectic) Euler, the leapfrog with velocities at half steps, and the step's two
closing launches: environment force + leapfrog over the particles, then the single-thread tail (load sums
+ clock)."""

from __future__ import annotations

import math

import warp as wp

from ..forces.environment import CALM, WAVES, Environment, environment_params, has_waves, ramp
from ..forces.structures import PanelSums, accumulate_load, add_panel_sums, move_structure, panel_sums
from ..sim.model import Model, State
from .clock import advance, clock_time

# Forward-only kernels: no adjoint code to compile; fast math is safe for these force laws.
wp.set_module_options({"enable_backward": False, "fast_math": True})


@wp.func
def leapfrog(
    i: int,
    f: wp.vec3,
    particle_inv_inertia: wp.array(dtype=float),
    particle_fix: wp.array(dtype=wp.int32),
    particle_fix_velocity: wp.array(dtype=wp.vec3),
    particle_fix_ramp: wp.array(dtype=float),
    dt: float,
    clock: wp.array(dtype=wp.float64),
    velocity_decay: float,
    particle_active: wp.array(dtype=wp.int32),
    particle_u: wp.array(dtype=wp.vec3),
    particle_v: wp.array(dtype=wp.vec3),
):
    """Advance particle i by one step under the total force f (prescribed components, crushed particles)."""
    if particle_active[i] == 0:  # crushed away: frozen where it was removed
        particle_v[i] = wp.vec3(0.0)
        return
    v = (particle_v[i] + dt * particle_inv_inertia[i] * f) * velocity_decay
    fix = particle_fix[i]
    if fix != 0:
        # Prescribed components take the velocity of the half step they drive.
        vp = ramp(clock_time(clock) + 0.5 * dt, particle_fix_ramp[i]) * particle_fix_velocity[i]
        if fix & 1:
            v = wp.vec3(vp[0], v[1], v[2])
        if fix & 2:
            v = wp.vec3(v[0], vp[1], v[2])
        if fix & 4:
            v = wp.vec3(v[0], v[1], vp[2])
    particle_v[i] = v
    particle_u[i] = particle_u[i] + dt * v


def environment_integrate_variant(waves: bool, added_mass: bool = False):
    """The fused environment-and-leapfrog kernel of the environment's variant without waves or with them
    (forces.environment.environment_variant: the calm one keeps the water's level and velocity constants),
    and with the heave's added mass (water.heave_added_mass > 0) or without: its arithmetic costs the calm
    kernel 8 registers on sm_90 (48 -> 56, 62.5 -> 50 % occupancy), so runs without it do not carry it."""
    suffix = ("_waves" if waves else "") + ("_added_mass" if added_mass else "")
    environment_force = (WAVES if waves else CALM).force

    @wp.kernel(name="environment_integrate_kernel" + suffix)
    def environment_integrate_kernel(
        env: Environment,
        clock: wp.array(dtype=wp.float64),
        particle_u: wp.array(dtype=wp.vec3),
        particle_v: wp.array(dtype=wp.vec3),
        bond_state: wp.array(dtype=wp.int32),
        # Integrator:
        particle_inv_inertia: wp.array(dtype=float),
        particle_fix: wp.array(dtype=wp.int32),
        particle_fix_velocity: wp.array(dtype=wp.vec3),
        particle_fix_ramp: wp.array(dtype=float),
        dt: float,
        velocity_decay: float,
        particle_active: wp.array(dtype=wp.int32),
        particle_touch: wp.array(dtype=wp.vec3),
        panels: PanelSums,
        # In/out: the interaction forces in, the total force out (as the separate kernels leave it).
        particle_f: wp.array(dtype=wp.vec3),
    ):
        """The environment force and the leapfrog in one pass over the particles (one launch, one read of
        u, v, f instead of two): the same arithmetic as environment_kernel followed by a separate leapfrog.
        Its threads also add the panels' step loads to their sums (the structures' contacts are all in)."""
        i = wp.tid()
        add_panel_sums(i, particle_f.shape[0], panels)
        f_env, wet, accel = environment_force(i, env, clock, particle_u, particle_v, bond_state, particle_active,
                                              particle_touch)
        f = particle_f[i] + f_env
        particle_f[i] = f
        if wp.static(added_mass) and wet > 0.0:  # compiled into the added mass's variants only
            # Added mass m_a = C_a m of water heaves with a particle in it, driven by the water's acceleration:
            # (m + m_a) a_z = f_z + m_a a_w, i.e. the leapfrog's a_z = f_z' / m with f_z' as below.
            m = 1.0 / particle_inv_inertia[i]
            f = wp.vec3(f[0], f[1], (f[2] + env.added_mass * m * accel) / (1.0 + env.added_mass))
        leapfrog(i, f, particle_inv_inertia, particle_fix, particle_fix_velocity, particle_fix_ramp, dt, clock,
                 velocity_decay, particle_active, particle_u, particle_v)

    return environment_integrate_kernel


# (waves, added mass) -> kernel
INTEGRATE = {(w, a): environment_integrate_variant(w, a) for w in (False, True) for a in (False, True)}
environment_integrate_kernel = INTEGRATE[False, False]


def integrate_with_environment(model: Model, state: State, dt: float) -> None:
    """Add the environment force to state.particle_f and integrate, in one kernel (the explicit step)."""
    if model.particle_count == 0:
        return
    wp.launch(
        INTEGRATE[has_waves(model), model.heave_added_mass > 0.0], dim=model.particle_count, device=model.device,
        inputs=[environment_params(model, state, dt), state.clock, state.particle_u, state.particle_v, state.bond_state,
                model.particle_inv_inertia, model.particle_fix, model.particle_fix_velocity, model.particle_fix_ramp, dt,
                math.exp(-model.viscous_damping * dt), state.particle_active, state.particle_touch,
                panel_sums(model.structures, state)],
        outputs=[state.particle_f],
    )


@wp.kernel
def end_step_kernel(
    structure_count: int,
    structure_f: wp.array(dtype=wp.vec3),
    structure_m: wp.array(dtype=wp.vec3),
    structure_v: wp.array(dtype=wp.vec3),
    structure_turn: wp.array(dtype=wp.vec4),
    heading: wp.array(dtype=wp.vec3),
    inv_mass: wp.array(dtype=wp.vec3),
    stiffness: wp.array(dtype=wp.vec3),
    damping: wp.array(dtype=wp.vec3),
    thrust: wp.array(dtype=wp.vec2),
    yaw: wp.array(dtype=wp.vec3),
    moment_offset: wp.array(dtype=wp.vec3),
    dt: wp.float64,
    # Out:
    f_sum: wp.array(dtype=wp.vec3),
    m_sum: wp.array(dtype=wp.vec3),
    f_max: wp.array(dtype=wp.vec3),
    structure_q: wp.array(dtype=wp.vec3),
    structure_qdot: wp.array(dtype=wp.vec3),
    structure_yaw: wp.array(dtype=wp.vec2d),
    clock: wp.array(dtype=wp.float64),
):
    """The step's single-thread tail, one launch: the structures' loads into the recorder's sums, the moving
    structures a step on under them, then the clock advance (last: every kernel of the step has read the
    step's time)."""
    for k in range(structure_count):
        accumulate_load(k, structure_f, structure_m, f_sum, m_sum, f_max)
        move_structure(k, dt, structure_f, structure_v, structure_turn, heading, inv_mass, stiffness,
                       damping, thrust, yaw, structure_m, moment_offset, structure_q, structure_qdot, structure_yaw)
    advance(clock, dt)


def end_step(model: Model, state: State, dt: float) -> None:
    """Record the structures' loads of the step, move the structures that move under them, and advance the
    device clock (the step's last launch)."""
    st = model.structures
    count = st.count if st is not None else 0
    if st is not None:
        dyn = [st.heading, st.dynamics_inv_mass, st.dynamics_stiffness, st.dynamics_damping, st.dynamics_thrust,
               st.dynamics_yaw, st.moment_offset]
    else:  # no structures: the loop is empty, any arrays of the right types do
        dyn = [state.structure_f] * 4 + [wp.zeros(1, dtype=wp.vec2, device=state.clock.device)] + [state.structure_f] * 2
    wp.launch(end_step_kernel, dim=1, device=state.clock.device,
              inputs=[count, state.structure_f, state.structure_m, state.structure_v, state.structure_turn, *dyn,
                      float(dt)],
              outputs=[state.structure_f_sum, state.structure_m_sum, state.structure_f_peak, state.structure_q,
                       state.structure_qdot, state.structure_yaw, state.clock])


