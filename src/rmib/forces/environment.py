"""Per-particle environment: gravity, hydrostatic buoyancy, water drag, heave damping, external loads."""

from __future__ import annotations

import warp as wp

from ..sim.model import Model, State
from ..solvers.clock import clock_time

# Forward-only kernels: no adjoint code to compile; fast math is safe for these force laws.
wp.set_module_options({"enable_backward": False, "fast_math": True})


@wp.func
def submerged_depth(z: float, thickness: float, water_level: float):
    """Depth of the particle's slab below the water line, clamped to [0, h] [m]."""
    return wp.clamp(water_level - (z - 0.5 * thickness), 0.0, thickness)


@wp.func
def water_force(
    z: float, v: wp.vec3, mass: float, area: float, heave_c: float, thickness: float,
    rho_w: float, g: float, water_level: float, c_dz: float, c_w: float,
):
    """Buoyancy + vertical form drag + horizontal skin drag + heave dashpot (docs/model.md)."""
    depth = submerged_depth(z, thickness, water_level)
    if depth <= 0.0:
        return wp.vec3(0.0)
    vh = wp.vec3(v[0], v[1], 0.0)
    fz = rho_w * g * area * depth - 0.5 * rho_w * c_dz * area * wp.abs(v[2]) * v[2] - heave_c * v[2]
    return wp.vec3(0.0, 0.0, fz) - rho_w * c_w * area * wp.length(vh) * vh


@wp.func
def ramp(time: float, ramp_time: float):
    if ramp_time <= 0.0:
        return 1.0
    return wp.min(time / ramp_time, 1.0)


@wp.func
def environment_force(
    i: int,
    particle_z0: wp.array(dtype=float),
    particle_mass: wp.array(dtype=float),
    particle_area: wp.array(dtype=float),
    particle_heave_c: wp.array(dtype=float),
    particle_load_group: wp.array(dtype=wp.int32),
    particle_load_share: wp.array(dtype=float),
    load_force: wp.array(dtype=wp.vec3),
    load_ramp: wp.array(dtype=float),
    load_rate: wp.array(dtype=wp.vec3),
    thickness: float,
    gravity: float,
    water_enabled: int,
    rho_w: float,
    water_level: float,
    c_dz: float,
    c_w: float,
    clock: wp.array(dtype=wp.float64),
    particle_u: wp.array(dtype=wp.vec3),
    particle_v: wp.array(dtype=wp.vec3),
):
    """Gravity, water (buoyancy, drag, heave dashpot) and the external load share of particle i [N]."""
    m = particle_mass[i]
    f = wp.vec3(0.0, 0.0, -m * gravity)
    if water_enabled != 0:
        z = particle_z0[i] + particle_u[i][2]
        f += water_force(z, particle_v[i], m, particle_area[i], particle_heave_c[i], thickness,
                         rho_w, gravity, water_level, c_dz, c_w)
    g = particle_load_group[i]
    if g >= 0:
        time = clock_time(clock)
        if load_ramp[g] < 0.0:
            f += particle_load_share[i] * time * load_rate[g]
        else:
            f += particle_load_share[i] * ramp(time, load_ramp[g]) * load_force[g]
    return f


@wp.kernel
def environment_kernel(
    # Model:
    particle_z0: wp.array(dtype=float),
    particle_mass: wp.array(dtype=float),
    particle_area: wp.array(dtype=float),
    particle_heave_c: wp.array(dtype=float),
    particle_load_group: wp.array(dtype=wp.int32),
    particle_load_share: wp.array(dtype=float),
    load_force: wp.array(dtype=wp.vec3),
    load_ramp: wp.array(dtype=float),
    load_rate: wp.array(dtype=wp.vec3),
    thickness: float,
    gravity: float,
    water_enabled: int,
    rho_w: float,
    water_level: float,
    c_dz: float,
    c_w: float,
    clock: wp.array(dtype=wp.float64),
    # State in:
    particle_u: wp.array(dtype=wp.vec3),
    particle_v: wp.array(dtype=wp.vec3),
    # Out:
    particle_f: wp.array(dtype=wp.vec3),
):
    i = wp.tid()
    particle_f[i] = particle_f[i] + environment_force(
        i, particle_z0, particle_mass, particle_area, particle_heave_c, particle_load_group, particle_load_share,
        load_force, load_ramp, load_rate, thickness, gravity, water_enabled, rho_w, water_level, c_dz, c_w, clock,
        particle_u, particle_v)


def environment_inputs(model: Model, state: State) -> list:
    """The arguments of environment_force after i, in order (also used by the fused integrator kernel)."""
    return [model.particle_z0, model.particle_mass, model.particle_area, model.particle_heave_c,
            model.particle_load_group, model.particle_load_share, model.load_force, model.load_ramp,
            model.load_rate, model.thickness, model.gravity, int(model.water_enabled), model.water_density,
            model.water_level, model.drag_vertical, model.drag_skin, state.clock,
            state.particle_u, state.particle_v]


def eval_environment_forces(model: Model, state: State) -> None:
    if model.particle_count == 0:
        return
    wp.launch(environment_kernel, dim=model.particle_count, device=model.device,
              inputs=environment_inputs(model, state), outputs=[state.particle_f])
