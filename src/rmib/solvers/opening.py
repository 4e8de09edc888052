"""The step's opening, done by the threads of its first launch (the normals pass) instead of launches of
their own: particle_f = 0 (and the contacts' touches, read by the form drag, and the crack planes opened), and every structure moved to the clock's time with its per-step load (and its panels') zeroed.

The normals pass reads neither the forces nor the structures, and every later launch of the step that
adds to them comes after it, so this is the order that the memset and the motion kernel gave. It saves
two graph nodes per step (docs/gpu.md). The normals launchers take the opening as an argument:
`no_opening()` (the default) leaves the forces and structures alone, for tests and diagnostics that call
them on their own.
"""

from __future__ import annotations

import warp as wp

from ..forces.structures import place_structure
from ..sim.model import Model, State

wp.set_module_options({"enable_backward": False})


@wp.struct
class StepOpening:
    enabled: int  # 0: the normals pass does its own work only
    particle_f: wp.array(dtype=wp.vec3)
    particle_touch: wp.array(dtype=wp.vec3)  # empty without form drag
    particle_crack: wp.array(dtype=wp.int32)  # empty without crack planes
    structure_count: int
    clock: wp.array(dtype=wp.float64)
    path_offsets: wp.array(dtype=wp.int32)
    path_time: wp.array(dtype=float)
    path_position: wp.array(dtype=wp.vec3)
    path_turn: wp.array(dtype=float)
    path_extrapolate: wp.array(dtype=wp.int32)
    ramp_time: wp.array(dtype=float)
    heading: wp.array(dtype=wp.vec3)
    structure_q: wp.array(dtype=wp.vec3)
    structure_qdot: wp.array(dtype=wp.vec3)
    structure_yaw: wp.array(dtype=wp.vec2d)
    structure_x: wp.array(dtype=wp.vec3)
    structure_v: wp.array(dtype=wp.vec3)
    structure_turn: wp.array(dtype=wp.vec4)
    structure_f: wp.array(dtype=wp.vec3)
    structure_m: wp.array(dtype=wp.vec3)
    panel_count: int
    panel_f: wp.array(dtype=wp.vec3)
    panel_fn: wp.array(dtype=float)


@wp.func
def open_step(i: int, s: StepOpening):
    """Particle i's part of the opening; thread 0 also places the (few) structures."""
    if s.enabled == 0:
        return
    s.particle_f[i] = wp.vec3(0.0)
    if s.particle_touch.shape[0] > 0:
        s.particle_touch[i] = wp.vec3(0.0)
    if s.particle_crack.shape[0] > 0:
        s.particle_crack[i] = 0
    q = i  # the panels' step loads, a thread's share each
    while q < s.panel_count:
        s.panel_f[q] = wp.vec3(0.0)
        s.panel_fn[q] = 0.0
        q += s.particle_f.shape[0]
    if i == 0:
        for k in range(s.structure_count):
            place_structure(k, s.clock, s.path_offsets, s.path_time, s.path_position, s.path_turn,
                            s.path_extrapolate, s.ramp_time, s.heading, s.structure_q, s.structure_qdot,
                            s.structure_yaw, s.structure_x, s.structure_v, s.structure_turn, s.structure_f, s.structure_m)


def step_opening(model: Model, state: State) -> StepOpening:
    """The opening of a step of `model` on `state` (forces zeroed, structures placed)."""
    s = StepOpening()
    s.enabled = 1
    s.particle_f, s.particle_touch, s.particle_crack = state.particle_f, state.particle_touch, state.particle_crack
    s.clock = state.clock
    st = model.structures
    s.structure_count = st.count if st is not None else 0
    if s.structure_count:
        s.path_offsets, s.path_time, s.path_position = st.path_offsets, st.path_time, st.path_position
        s.path_turn, s.path_extrapolate, s.ramp_time = st.path_turn, st.path_extrapolate, st.ramp_time
        s.heading, s.structure_q, s.structure_qdot = st.heading, state.structure_q, state.structure_qdot
        s.structure_yaw = state.structure_yaw
        s.structure_x, s.structure_v, s.structure_turn = state.structure_x, state.structure_v, state.structure_turn
        s.structure_f, s.structure_m = state.structure_f, state.structure_m
        s.panel_count, s.panel_f, s.panel_fn = st.panel_count, state.panel_f, state.panel_fn
    return s


def no_opening() -> StepOpening:
    """An opening that does nothing (normals launched outside a step)."""
    s = StepOpening()
    s.enabled = 0
    s.structure_count = 0
    s.panel_count = 0
    return s


__all__ = ["StepOpening", "no_opening", "open_step", "step_opening"]
