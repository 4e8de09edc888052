"""Per-particle environment: gravity, hydrostatic buoyancy, water drag, heave damping, external loads; the water
moves with its current and, given water.waves, with the waves' surface and orbital motion (forces.waves)."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import warp as wp

from ..sim.model import Model, State
from ..solvers.clock import clock_time
from .form_drag import Faces, faces_params, form_drag_force
from .waves import Waves, held_surface, hold_steps

# Forward-only kernels: no adjoint code to compile; fast math is safe for these force laws.
wp.set_module_options({"enable_backward": False, "fast_math": True})


@wp.func
def submerged_depth(z: float, thickness: float, water_level: float):
    """Depth of the particle's slab below the water line, clamped to [0, h] [m]."""
    return wp.clamp(water_level - (z - 0.5 * thickness), 0.0, thickness)


@wp.func
def water_force(
    z: float, v: wp.vec3, mass: float, area: float, heave_c: float, thickness: float,
    rho_w: float, g: float, water_level: float, c_dz: float, c_w: float, water_v: wp.vec3, turning: wp.vec2,
    slope: wp.vec3,
):
    """Buoyancy below the (local) water level, and the push of the surface's slope on the submerged volume,
    -rho_w g V_sub grad(eta) (waves) + vertical form drag + horizontal skin drag (on the velocity relative to
    the water's, water_v: the current and the waves' orbital motion; turned by the angle of (cos, sin)
    `turning`) + heave dashpot (docs/model.md)."""
    depth = submerged_depth(z, thickness, water_level)
    if depth <= 0.0:
        return wp.vec3(0.0)
    vh = wp.vec3(v[0] - water_v[0], v[1] - water_v[1], 0.0)
    vz = v[2] - water_v[2]
    fz = rho_w * g * area * depth - 0.5 * rho_w * c_dz * area * wp.abs(vz) * vz - heave_c * vz
    if turning[1] != 0.0:  # the Ekman layer turns the stress off the relative velocity
        vh = wp.vec3(turning[0] * vh[0] - turning[1] * vh[1], turning[1] * vh[0] + turning[0] * vh[1], 0.0)
    return wp.vec3(0.0, 0.0, fz) - rho_w * c_w * area * wp.length(vh) * vh - (rho_w * g * area * depth) * slope


@wp.func
def wind_force(z: float, v: wp.vec3, area: float, thickness: float, water_enabled: int, water_level: float,
               wind: wp.vec3, c_air: float):
    """Air-ice drag on the particle's top, rho_a C_a A |U_a - v_h| (U_a - v_h); none on a particle pushed
    wholly under water."""
    if water_enabled != 0 and submerged_depth(z, thickness, water_level) >= thickness:
        return wp.vec3(0.0)
    rel = wp.vec3(wind[0] - v[0], wind[1] - v[1], 0.0)
    return c_air * area * wp.length(rel) * rel


@wp.func
def ramp(time: float, ramp_time: float):
    if ramp_time <= 0.0:
        return 1.0
    return wp.min(time / ramp_time, 1.0)


@wp.struct
class Environment:
    """The model's per-particle environment data and constants, one launch argument (environment_params)."""

    z0: wp.array(dtype=float)
    mass: wp.array(dtype=float)
    area: wp.array(dtype=float)
    heave_c: wp.array(dtype=float)
    load_group: wp.array(dtype=wp.int32)
    load_share: wp.array(dtype=float)
    load_force: wp.array(dtype=wp.vec3)
    load_ramp: wp.array(dtype=float)
    load_rate: wp.array(dtype=wp.vec3)
    thickness: wp.array(dtype=float)
    gravity: float
    water_enabled: int
    rho_w: float
    water_level: float
    c_dz: float
    c_w: float
    current: wp.vec3
    turning: wp.vec2  # (cos, sin) of the skin drag's turning angle
    coriolis: float  # f [1/s]; 0 without a latitude
    wind: wp.vec3
    c_air: float  # rho_a C_a [kg/m^3]; 0 without wind
    faces: Faces  # the exposed faces' form drag (forces.form_drag)
    added_mass: float  # C_a of the heave (water.heave_added_mass); 0: none
    waves: Waves  # the incident waves (forces.waves); count 0: calm water


@wp.func
def exposed_faces_drag(i: int, env: Environment, z: float, v: wp.vec3, level: float, water_v: wp.vec3,
                       particle_u: wp.array(dtype=wp.vec3), bond_state: wp.array(dtype=wp.int32),
                       particle_active: wp.array(dtype=wp.int32), particle_touch: wp.array(dtype=wp.vec3)):
    """Form drag of water and wind on particle i's exposed faces at height z and velocity v [N], in the water
    around it at `level`, moving at water_v (local_water; forces.form_drag; particle_touch: the step's
    contacts, which shelter the faces against them); zero with both off (pressures 0) and for a crushed-away
    particle."""
    if (env.faces.pressure <= 0.0 and env.faces.air_pressure <= 0.0) or particle_active[i] == 0:
        return wp.vec3(0.0)
    h = env.thickness[i]
    depth = float(0.0)
    if env.water_enabled != 0:
        depth = submerged_depth(z, h, level)
    w = wp.vec3(v[0] - water_v[0], v[1] - water_v[1], 0.0)
    a = wp.vec3(v[0] - env.wind[0], v[1] - env.wind[1], 0.0)
    height = h - depth  # above the water: the ice's freeboard and its snow (none once the top is under)
    if height > 0.0:
        height += env.faces.snow_thickness
    return form_drag_force(i, env.faces, w, depth, a, height, h, particle_u, bond_state, particle_touch)


def environment_variant(waves: bool) -> SimpleNamespace:
    """The environment's functions and kernels without waves (waves=False: the water's level and velocity are
    launch constants) or with them. Two variants, because the waves make the level and velocity values the
    pass computes, which costs it 8 registers on sm_90 (48 -> 56, 62.5 -> 50 % occupancy) whether a run
    has waves or not (benchmarks/RESULTS.md); as for the structures' surfaces (forces.structures).
    Namespace: local_water, force (environment_force), kernel (environment_kernel), form_drag_kernel."""
    suffix = "_waves" if waves else ""

    @wp.func(name="local_water" + suffix)
    def local_water(i: int, env: Environment, clock: wp.array(dtype=wp.float64), particle_u: wp.array(dtype=wp.vec3)):
        """(water level [m], the water's velocity [m/s], the surface's slope grad(eta) [-], its vertical
        acceleration [m/s^2]) at particle i: the still level, the current, no slope and no acceleration, with
        the waves' elevation, orbital velocity, slope and acceleration in the waves' variant."""
        level = env.water_level
        water_v = env.current
        slope = wp.vec3(0.0)
        accel = float(0.0)
        if wp.static(waves):  # compiled into the waves' variant only
            eta, orbital, slope, accel = held_surface(i, env.waves.position[i] + particle_u[i], clock, env.waves)
            level += eta
            water_v += orbital
        return level, water_v, slope, accel

    @wp.func(name="environment_force" + suffix)
    def environment_force(i: int, env: Environment, clock: wp.array(dtype=wp.float64),
                          particle_u: wp.array(dtype=wp.vec3), particle_v: wp.array(dtype=wp.vec3),
                          bond_state: wp.array(dtype=wp.int32), particle_active: wp.array(dtype=wp.int32),
                          particle_touch: wp.array(dtype=wp.vec3)):
        """(force [N], wet, a_w): gravity, water (buoyancy, drag, heave dashpot), Coriolis, wind, the exposed
        faces' form drag of both and the external load share of particle i; for the heave's added mass, wet = 1
        where the particle is in the water (else 0) and a_w the water's vertical acceleration there [m/s^2]
        (0 out of it and in calm water)."""
        m = env.mass[i]
        f = wp.vec3(0.0, 0.0, -m * env.gravity)
        z = env.z0[i] + particle_u[i][2]
        # The water around the particle, once: the waves' trigonometry is most of their cost.
        level, water_v, slope, accel = local_water(i, env, clock, particle_u)
        wet = float(0.0)
        if env.water_enabled != 0:
            if submerged_depth(z, env.thickness[i], level) > 0.0:
                wet = 1.0
            v = particle_v[i]
            f += water_force(z, v, m, env.area[i], env.heave_c[i], env.thickness[i],
                             env.rho_w, env.gravity, level, env.c_dz, env.c_w, water_v, env.turning, slope)
        if env.coriolis != 0.0:  # -m f z x v
            f += (m * env.coriolis) * wp.vec3(particle_v[i][1], -particle_v[i][0], 0.0)
        f += exposed_faces_drag(i, env, z, particle_v[i], level, water_v, particle_u, bond_state, particle_active,
                                particle_touch)
        if env.c_air > 0.0:
            f += wind_force(z, particle_v[i], env.area[i], env.thickness[i], env.water_enabled, level,
                            env.wind, env.c_air)
        g = env.load_group[i]
        if g >= 0:
            time = clock_time(clock)
            if env.load_ramp[g] < 0.0:
                f += env.load_share[i] * time * env.load_rate[g]
            else:
                f += env.load_share[i] * ramp(time, env.load_ramp[g]) * env.load_force[g]
        return f, wet, wet * accel

    @wp.kernel(name="environment_kernel" + suffix)
    def environment_kernel(
        env: Environment,
        clock: wp.array(dtype=wp.float64),
        # State in:
        particle_u: wp.array(dtype=wp.vec3),
        particle_v: wp.array(dtype=wp.vec3),
        bond_state: wp.array(dtype=wp.int32),
        particle_active: wp.array(dtype=wp.int32),
        particle_touch: wp.array(dtype=wp.vec3),
        # Out:
        particle_f: wp.array(dtype=wp.vec3),
    ):
        i = wp.tid()
        f, wet, accel = environment_force(i, env, clock, particle_u, particle_v, bond_state, particle_active,
                                          particle_touch)
        particle_f[i] = particle_f[i] + f

    @wp.kernel(name="form_drag_kernel" + suffix)
    def form_drag_kernel(env: Environment, clock: wp.array(dtype=wp.float64), particle_u: wp.array(dtype=wp.vec3),
                         particle_v: wp.array(dtype=wp.vec3), bond_state: wp.array(dtype=wp.int32),
                         particle_active: wp.array(dtype=wp.int32), particle_touch: wp.array(dtype=wp.vec3),
                         particle_f: wp.array(dtype=wp.vec3)):
        i = wp.tid()
        level, water_v, slope, accel = local_water(i, env, clock, particle_u)
        particle_f[i] = particle_f[i] + exposed_faces_drag(i, env, env.z0[i] + particle_u[i][2], particle_v[i],
                                                           level, water_v, particle_u, bond_state, particle_active,
                                                           particle_touch)

    return SimpleNamespace(local_water=local_water, force=environment_force, kernel=environment_kernel,
                           form_drag_kernel=form_drag_kernel)


CALM, WAVES = environment_variant(False), environment_variant(True)
environment_force, environment_kernel, form_drag_kernel = CALM.force, CALM.kernel, CALM.form_drag_kernel


def has_waves(model: Model) -> bool:
    """Whether the model's water carries waves (the environment's waves variant)."""
    return model.water_enabled and model.wave_phase is not None and model.wave_phase.shape[0] > 0


def environment_params(model: Model, state: State, dt: float = 0.0) -> Environment:
    """The Environment launch argument from the model's current arrays and constants and the state's held wave
    field; with the stepping's time step dt that field is held between sums (waves_params)."""
    env = Environment()
    env.z0, env.mass, env.area, env.heave_c = (model.particle_z0, model.particle_mass, model.particle_area,
                                               model.particle_heave_c)
    env.load_group, env.load_share = model.particle_load_group, model.particle_load_share
    env.load_force, env.load_ramp, env.load_rate = model.load_force, model.load_ramp, model.load_rate
    env.thickness, env.gravity, env.water_enabled = model.particle_thickness, model.gravity, int(model.water_enabled)
    env.rho_w, env.water_level = model.water_density, model.water_level
    env.c_dz, env.c_w = model.drag_vertical, model.drag_skin
    env.turning = wp.vec2(math.cos(model.turning_angle), math.sin(model.turning_angle))
    env.coriolis = model.coriolis
    env.current, env.wind, env.c_air = wp.vec3(*model.current, 0.0), wp.vec3(*model.wind, 0.0), model.air_drag
    env.faces = faces_params(model)
    env.added_mass = model.heave_added_mass
    env.waves = waves_params(model, state, dt)
    return env


def waves_params(model: Model, state: State, dt: float = 0.0) -> Waves:
    """The Waves launch argument: the model's incident waves (count 0 in calm water). With the stepping's time
    step dt their field is held in the state for hold_steps steps between sums (forces.waves.held_surface);
    with dt = 0 (a force evaluation on its own), and in calm water, it is summed at every call."""
    waves = Waves()
    waves.count = model.wave_phase.shape[0] if has_waves(model) else 0
    waves.position = model.particle_X_device
    waves.phase, waves.motion, waves.ramp_time = model.wave_phase, model.wave_motion, model.wave_ramp_time
    waves.decay = model.wave_decay
    steps = hold_steps(model.wave_omega_max, dt) if waves.count else 1
    held = state.wave_held.shape[0] == 3 * model.particle_count  # (empty in calm water)
    waves.hold = (steps - 0.5) * dt if steps > 1 and held else 0.0
    waves.held, waves.held_time = state.wave_held, state.wave_held_time
    return waves


def free_drift_velocity(current, wind, rho_w: float, c_w: float, air_drag: float, outline=None,
                        area: float = 1.0, form: float = 0.0, air_form: float = 0.0, coriolis: float = 0.0,
                        turning: float = 0.0) -> np.ndarray:
    """Steady horizontal drift [m/s] of free ice under wind and current with quadratic drags: with the drags
    alone, rho_a C_a |U_a - v| (U_a - v) = rho_w C_w |v - U_w| (v - U_w) puts v on the segment U_w -> U_a at
    v = U_w + beta (U_a - U_w), beta = sqrt(rho_a C_a) / (sqrt(rho_a C_a) + sqrt(rho_w C_w)) (~1.8 % of the
    wind for the defaults: Nansen's 2 % rule). air_drag: rho_a C_a.

    With a floe's outline (k, 2) face vectors (length x outward normal) [m], its area [m^2] and
    form = 1/2 rho_w C_f d [kg/m^3 m], the form drag of the faces leading into the flow joins the balance
    (forces.form_drag), and the wind's on the freeboard with air_form = 1/2 rho_a c_fa f P(f)^2 [kg/m^3 m];
    coriolis = m f / A [kg/m^2/s] adds the Coriolis force -m f z x v, turning [rad] turns the skin drag
    (counter-clockwise for theta > 0). The balance is then solved numerically from beta's velocity: a floe
    drifts slower the more edge it has per area (the water's form drag outweighs the wind's), and Coriolis
    turns a heavy floe's drift off the wind (to the right in the northern hemisphere)."""
    current, wind = np.asarray(current, float), np.asarray(wind, float)
    beta = np.sqrt(air_drag) / (np.sqrt(air_drag) + np.sqrt(rho_w * c_w))
    v0 = current + beta * (wind - current)
    faces = np.asarray(outline if outline is not None else np.zeros((0, 2)), float).reshape(-1, 2)
    if not (len(faces) and (form > 0.0 or air_form > 0.0)) and coriolis == 0.0 and turning == 0.0:
        return v0
    from scipy.optimize import root

    scale = max(air_drag * np.dot(wind - current, wind - current), 1e-30) * area  # the wind's pull on still ice
    c, s = np.cos(turning), np.sin(turning)

    def residual(v):
        a, w = wind - v, v - current
        frontal = np.maximum(faces @ w, 0.0).sum()  # |w| x the frontal length of the leading faces
        windward = np.maximum(faces @ -a, 0.0).sum()  # |a| x that of the faces the wind meets
        skin = rho_w * c_w * area * np.linalg.norm(w) * np.array([c * w[0] - s * w[1], s * w[0] + c * w[1]])
        return (air_drag * area * np.linalg.norm(a) * a - skin - form * frontal * w + air_form * windward * a
                + coriolis * area * np.array([v[1], -v[0]])) / scale

    solution = root(residual, v0, method="hybr", options={"xtol": 1e-14})
    return solution.x


def eval_environment_forces(model: Model, state: State) -> None:
    if model.particle_count == 0:
        return
    wp.launch((WAVES if has_waves(model) else CALM).kernel, dim=model.particle_count, device=model.device,
              inputs=[environment_params(model, state), state.clock, state.particle_u, state.particle_v, state.bond_state,
                      state.particle_active, state.particle_touch],
              outputs=[state.particle_f])


def eval_form_drag(model: Model, state: State) -> None:
    """Add the exposed faces' form drag alone to state.particle_f (tests, diagnostics; the step has it in
    the environment force), sheltered by the touches in state.particle_touch (the last step's contacts)."""
    if model.particle_count == 0:
        return
    wp.launch((WAVES if has_waves(model) else CALM).form_drag_kernel, dim=model.particle_count, device=model.device,
              inputs=[environment_params(model, state), state.clock, state.particle_u, state.particle_v, state.bond_state,
                      state.particle_active, state.particle_touch],
              outputs=[state.particle_f])
