"""`Simulation`: the object a script or notebook drives (build, step, read arrays as numpy)."""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
import warp as wp

from .config import Case, load_case
from .sim.builder import build_model, choose_device, initial_state, mesh_case
from .sim.model import BOND_BROKEN, BOND_INTACT, MODEL_THESIS
from .solvers import explicit
from .solvers.timestep import critical_time_step


class InstabilityError(RuntimeError):
    """The run blew up; the message names the likely cause."""


@dataclass(frozen=True)
class Energy:
    kinetic: float
    axial: float
    bending: float
    gravity: float
    buoyancy: float

    @property
    def total(self) -> float:
        return self.kinetic + self.axial + self.bending + self.gravity + self.buoyancy

    def as_dict(self) -> dict:
        return {**self.__dict__, "total": self.total}


class Simulation:
    """A built case: mesh, model, state and time step. `step()` advances in place."""

    def __init__(self, case: Case | str | None = None, device: str | None = None, overrides=None, mesh=None):
        if not isinstance(case, Case):
            case = load_case(case, overrides)
        self.case = case
        wp.config.quiet = True
        self.device = choose_device(device or case.run.device)
        self.mesh = mesh if mesh is not None else mesh_case(case)
        self.model = build_model(case, self.mesh, self.device)
        self.state = initial_state(self.model)
        zeta = max(case.bond.damping_ratio, case.bond.bending_damping_ratio)
        self.dt_bound = critical_time_step(self.model, case.run.mass_scale, zeta)
        if case.run.dt == "auto":
            self.dt = case.run.dt_safety * self.dt_bound.critical
        else:
            self.dt = float(case.run.dt)
            if self.dt > self.dt_bound.critical:
                warnings.warn(
                    f"run.dt = {self.dt:.3g} s is above the critical time step {self.dt_bound.critical:.3g} s "
                    f"(Gershgorin bound): the run will likely go unstable; use run.dt = 'auto' or a smaller dt",
                    stacklevel=2,
                )
        self.model.info["time_step"] = {**self.dt_bound.as_dict(), "dt": self.dt}
        self._max_speed = 0.05 * np.sqrt(case.ice.youngs_modulus / case.ice.density)  # far above any ice motion

    # --- stepping -------------------------------------------------------------------------------

    def step(self, count: int = 1) -> None:
        for _ in range(count):
            explicit.step(self.model, self.state, self.dt)

    def advance(self, duration: float, check_every: int = 2000) -> None:
        """Step for `duration` simulated seconds, checking stability every `check_every` steps."""
        steps = int(round(duration / self.dt))
        done = 0
        while done < steps:
            chunk = min(check_every, steps - done)
            self.step(chunk)
            done += chunk
            self.check_stable()

    def check_stable(self) -> None:
        v = self.state.particle_v.numpy()
        speed = float(np.sqrt((v.astype(np.float64) ** 2).sum(axis=1)).max()) if len(v) else 0.0
        if not np.isfinite(speed) or speed > self._max_speed:
            raise InstabilityError(
                f"unstable at t = {self.state.time:.4g} s (step {self.state.step}): max particle speed "
                f"{speed:.3g} m/s. Likely cause: time step dt = {self.dt:.3g} s too large for the bond stiffness "
                f"(critical {self.dt_bound.critical:.3g} s); use run.dt = 'auto', lower run.dt_safety, "
                f"or check ice.youngs_modulus / mesh.spacing"
            )

    # --- reading --------------------------------------------------------------------------------

    @property
    def positions(self) -> np.ndarray:
        """Current positions x = X + u [m], (n, 3) float64."""
        return self.model.particle_X + self.state.particle_u.numpy().astype(np.float64)

    @property
    def displacements(self) -> np.ndarray:
        return self.state.particle_u.numpy().astype(np.float64)

    @property
    def velocities(self) -> np.ndarray:
        return self.state.particle_v.numpy().astype(np.float64)

    @property
    def bond_states(self) -> np.ndarray:
        return self.state.bond_state.numpy()

    @property
    def broken_bond_count(self) -> int:
        return int(np.count_nonzero(self.bond_states != BOND_INTACT))

    def forces(self) -> np.ndarray:
        """Total force at the current state [N], (n, 3); does not advance time."""
        explicit.compute_forces(self.model, self.state, 0.0)
        return self.state.particle_f.numpy().astype(np.float64)

    def region_force(self, mask: np.ndarray) -> np.ndarray:
        """Sum of the forces of the last evaluation on a set of particles [N] (reaction = minus this)."""
        return self.state.particle_f.numpy()[mask].astype(np.float64).sum(axis=0)

    def energy(self) -> Energy:
        """Energy at the current positions, with leapfrog velocities synchronised to them."""
        m = self.model
        f = self.forces()
        mass = m.host["mass"]
        inertia = mass * self.case.run.mass_scale
        fix = m.host["fix"]
        v = self.velocities + 0.5 * self.dt * f / inertia[:, None]
        for bit, c in ((1, 0), (2, 1), (4, 2)):
            held = (fix & bit) != 0
            v[held, c] = self.velocities[held, c]
        kinetic = 0.5 * float(np.sum(inertia[:, None] * v**2))
        u = self.displacements
        bi, bj = self.mesh.bonds[:, 0], self.mesh.bonds[:, 1]
        d = m.bond_rest.numpy().astype(np.float64) + u[bj] - u[bi]
        L = np.linalg.norm(d, axis=1)
        L0 = m.host["L0"]
        state = self.bond_states
        stretch = L - L0
        active = (state == BOND_INTACT) | ((state == BOND_BROKEN) & (stretch < 0))
        axial = 0.5 * float(np.sum(m.host["k_b"][active] * stretch[active] ** 2))
        bending = 0.0
        if m.bond_model != MODEL_THESIS:
            a = self.state.particle_normal.numpy().astype(np.float64)  # zero where no bending spring
            intact = state == BOND_INTACT
            w_ij = np.einsum("ij,ij->i", d, a[bi])
            w_ji = np.einsum("ij,ij->i", d, a[bj])
            ks = m.host["bend_k"]
            bending = 0.5 * float(np.sum((ks[bi] * w_ij**2 + ks[bj] * w_ji**2)[intact]))
        z = self.positions[:, 2]
        gravity = float(np.sum(mass * m.gravity * z))
        buoyancy = 0.0
        if m.water_enabled:
            h = m.thickness
            s = m.water_level - (z - 0.5 * h)
            phi = np.where(s <= 0, 0.0, np.where(s < h, 0.5 * s**2, 0.5 * h**2 + h * (s - h)))
            buoyancy = float(np.sum(m.water_density * m.gravity * m.host["area"] * phi))
        return Energy(kinetic, axial, bending, gravity, buoyancy)

    # --- restart hooks (checkpoints) ---------------------------------------------------------

    def extra_state(self) -> dict[str, np.ndarray]:
        """State outside `self.state` that a restart needs (structures, contact candidates), as
        host arrays keyed by name; written into checkpoints next to the State fields."""
        return {}

    def restore_extra_state(self, data: dict[str, np.ndarray]) -> None:
        """Inverse of `extra_state` (called after the State arrays are restored)."""

    def structure_surfaces(self) -> list[tuple[str, np.ndarray, np.ndarray]]:
        """[(name, points (p, 3) [m], triangles (t, 3))] of every structure at the current time, for
        `structures.pvd` (see `rmib.io.vtk.tessellate_sphere` / `tessellate_rectangle`)."""
        return []

    def summary(self) -> dict:
        return {
            "case": self.case.name,
            "device": self.device,
            "particle_count": self.model.particle_count,
            "bond_count": self.model.bond_count,
            "steps": self.state.step,
            "time": self.state.time,
            "dt": self.dt,
            "broken_bond_count": self.broken_bond_count,
            "bond_model": self.case.bond.model,
            **{k: v for k, v in self.model.info.items()},
        }
