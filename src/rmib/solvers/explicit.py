"""The explicit step: the list of physics terms, then the integrator.

Candidate rebuilds (contact search) are a separate, explicit call outside the step (Simulation.step).
`launch_step` is the device work alone (launches and memsets: no host reads, allocations or host state),
so a CUDA graph can capture it (rmib.solvers.graph); `step` adds the host mirrors of time and step."""

from __future__ import annotations

from ..dynamic.candidates import ContactCandidates
from ..forces.bonds import eval_bond_forces, eval_normals
from ..forces.environment import eval_environment_forces
from ..forces.structures import eval_structure_forces
from ..sim.model import Model, State
from .integrate import end_step, integrate_with_environment
from .opening import step_opening


def interaction_forces(model: Model, state: State, dt: float, candidates: ContactCandidates | None = None) -> None:
    """Every force but the environment's (bonds, contacts, structures) into state.particle_f."""
    # The normals launch opens the step: particle_f = 0, structures to the clock's time, loads zeroed.
    eval_normals(model, state, step_opening(model, state))
    eval_bond_forces(model, state, dt, candidates)  # static and dynamic bonds, one launch
    if model.structures is not None and model.structures.count:
        eval_structure_forces(model, model.structures, state, dt, model.contact_law, model.contact_damping_ratio)


def compute_forces(model: Model, state: State, dt: float, candidates: ContactCandidates | None = None) -> None:
    """Total force on every particle at the current displacement into state.particle_f."""
    interaction_forces(model, state, dt, candidates)
    eval_environment_forces(model, state)


def launch_step(model: Model, state: State, dt: float, candidates: ContactCandidates | None = None) -> None:
    """The device work of one time step (the leapfrog needs one force evaluation per step), ending with the
    clock advance. Leaves the host mirrors state.time / state.step alone."""
    interaction_forces(model, state, dt, candidates)
    # The environment force is added in the integrator's pass (one kernel); particle_f ends as the total.
    integrate_with_environment(model, state, dt)
    end_step(model, state, dt)  # structure load sums and the clock, one launch


def advance_host(state: State, dt: float, steps: int = 1) -> None:
    """Advance the host mirrors by `steps` steps: one float64 add per step, as the device clock does."""
    for _ in range(steps):
        state.time += dt
    state.step += steps


def step(model: Model, state: State, dt: float, candidates: ContactCandidates | None = None) -> None:
    """Advance one time step in place."""
    launch_step(model, state, dt, candidates)
    advance_host(state, dt)
