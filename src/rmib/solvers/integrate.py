"""Semi-implicit (symplectic) Euler: the leapfrog with velocities at half steps."""

from __future__ import annotations

import math

import warp as wp

from ..forces.environment import ramp
from ..sim.model import Model, State
from .clock import clock_time

# Forward-only kernels: no adjoint code to compile; fast math is safe for these force laws.
wp.set_module_options({"enable_backward": False, "fast_math": True})


@wp.kernel
def integrate_kernel(
    # Model:
    particle_inv_inertia: wp.array(dtype=float),
    particle_fix: wp.array(dtype=wp.int32),
    particle_fix_velocity: wp.array(dtype=wp.vec3),
    particle_fix_ramp: wp.array(dtype=float),
    dt: float,
    clock: wp.array(dtype=wp.float64),
    velocity_decay: float,
    # State in:
    particle_f: wp.array(dtype=wp.vec3),
    particle_active: wp.array(dtype=wp.int32),
    # State in/out:
    particle_u: wp.array(dtype=wp.vec3),
    particle_v: wp.array(dtype=wp.vec3),
):
    i = wp.tid()
    if particle_active[i] == 0:  # crushed away: frozen where it was removed
        particle_v[i] = wp.vec3(0.0)
        return
    v = (particle_v[i] + dt * particle_inv_inertia[i] * particle_f[i]) * velocity_decay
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


def integrate(model: Model, state: State, dt: float) -> None:
    if model.particle_count == 0:
        return
    wp.launch(
        integrate_kernel, dim=model.particle_count, device=model.device,
        inputs=[model.particle_inv_inertia, model.particle_fix, model.particle_fix_velocity, model.particle_fix_ramp,
                dt, state.clock, math.exp(-model.viscous_damping * dt), state.particle_f, state.particle_active],
        outputs=[state.particle_u, state.particle_v],
    )
