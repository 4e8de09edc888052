"""The explicit step: the list of physics terms, then the integrator."""

from __future__ import annotations

from ..forces.bonds import eval_bond_forces, eval_normals
from ..forces.environment import eval_environment_forces
from ..sim.model import Model, State
from .integrate import integrate


def compute_forces(model: Model, state: State, dt: float) -> None:
    """Total force on every particle at the current displacement into state.particle_f."""
    state.particle_f.zero_()
    eval_normals(model, state)
    eval_bond_forces(model, state, dt)
    eval_environment_forces(model, state)


def step(model: Model, state: State, dt: float) -> None:
    """Advance one time step in place (the leapfrog needs one force evaluation per step)."""
    compute_forces(model, state, dt)
    integrate(model, state, dt)
    state.time += dt
    state.step += 1
