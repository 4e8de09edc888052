"""`Simulation`: the object a script or notebook drives (build, step, read arrays as numpy)."""

from __future__ import annotations

import time
import warnings
from contextlib import contextmanager
from dataclasses import dataclass

import numpy as np
import warp as wp

from .config import Case, load_case
from .mesh import segments_cross
from .sim.builder import build_model, choose_device, initial_state, mesh_case
from .sim.fpenv import flushed_denormals
from .sim.model import BOND_BROKEN, BOND_INTACT, MODEL_THESIS
from .dynamic.candidates import STALE_SOON, STALE_NOW, allocate_candidates, make_finder
from .sim.structures import frame_axes, host_position, host_turn
from .solvers import explicit
from .solvers.graph import StepGraph, graph_enabled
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


def default_skin(case) -> float:
    """contact.skin when the case leaves it unset [m]: h for the Delaunay finder, whose updates are host work
    (the largest skin the release rule allows: a released bond was pulled apart by h; docs/dynamic-bonds.md,
    "the contact skin"), h/2 for the others, which update on the device."""
    h = case.ice.thickness
    return h if case.contact.detection == "delaunay" else 0.5 * h


class Simulation:
    """A built case: mesh, model, state and time step. `step()` advances in place."""

    def __init__(self, case: Case | str | None = None, device: str | None = None, overrides=None, mesh=None,
                 surfaces: dict | None = None, restart: bool = False):
        """mesh, surfaces: the ice mesh and the structures' surfaces ({name: (points, triangles)}) to use instead
        of making them from the case (a restart's stored ones); restart: the state is about to be restored (no
        check of the start's set-up)."""
        if not isinstance(case, Case):
            case = load_case(case, overrides)
        self.case = case
        wp.config.quiet = True
        self.device = choose_device(device or case.run.device)
        self.mesh = mesh if mesh is not None else mesh_case(case)
        self.model = build_model(case, self.mesh, self.device, surfaces)
        self.state = initial_state(self.model)
        self.structures = self.model.structures
        self.skin = case.contact.skin if case.contact.skin is not None else default_skin(case)
        # Overlapped updates need a finder whose update is host work and a device loop to step on in.
        overlap = case.contact.overlap_updates
        self.finder = make_finder(case.contact.detection, self.skin, case.contact.delaunay_gate,
                                  case.contact.early_trigger if overlap else 1.0)
        self.candidates = None
        if self.finder is not None:
            self.candidates = allocate_candidates(self.model.particle_count, 2 * self.model.particle_count + 64,
                                                  self.device)
            self.candidates = self.finder.build(self.model, self.state, self.candidates)
        contact_k = (self.model.ice_contact_k if self.finder is not None else 0.0) + (
            float(self.structures.host["contact_k"].max()) if self.structures.count else 0.0)
        zeta = max(case.bond.damping_ratio, case.bond.bending_damping_ratio)
        self.dt_bound = critical_time_step(self.model, case.run.mass_scale, zeta, contact_k,
                                           self.model.contact_damping_ratio)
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
        if not restart and self.structures.count:
            self._warn_initial_overlap()
        # One graph per candidate-check interval: between replays the host only reads the stale flag.
        self.graph = (StepGraph(self.device, self.CANDIDATE_CHECK_STEPS)
                      if graph_enabled(case.run.graph, self.device) else None)
        self._overlap = bool(overlap and self.finder is not None and self.finder.overlaps
                             and self.graph is not None and self.graph.looped)
        "Whether stale candidates are updated while the device steps (contact.overlap_updates, where it can)."
        if overlap and not self._overlap:
            warnings.warn("contact.overlap_updates = true has no effect here: it needs contact.detection = "
                          "'delaunay' and graph stepping with a device loop (run.graph = true on the CPU, or a "
                          "CUDA driver with conditional graph nodes); candidates are updated in the step loop",
                          RuntimeWarning, stacklevel=2)
        self._pending = None  # (job, future, record) of an update computing on the worker thread
        self._worker = None  # that thread (a one-thread pool), made at the first overlapped update
        self.install_when_ready = True
        "False: an overlapped update waits for the old candidates' margin to run out (measures the margin)."
        self.overlap_log: list[dict] = []
        """Per overlapped update: blocks stepped meanwhile, whether the host had to wait for it, its host time
        on the worker (host_s) and that of its install (finish_s) [s]."""

    # --- stepping -------------------------------------------------------------------------------

    # Steps between staleness checks of the contact candidates: a particle moving at 0.5 m/s over 10
    # steps of 1e-4 s travels 0.5 mm, far inside the half skin.
    CANDIDATE_CHECK_STEPS = 10

    # Blocks per replay while an update is computing on the worker thread: the host looks for its result
    # between replays (at the GPU target, 50 blocks are ~6 ms).
    OVERLAP_POLL_BLOCKS = 50

    def step(self, count: int = 1) -> None:
        """Advance `count` steps. With a graph, whole check intervals are replayed as one graph; steps
        outside them (a count or start off the interval) are launched one by one, identically. A block ends
        with the candidates' staleness check; a replay runs blocks on the device until the count is done or
        a check finds the candidates stale (rmib.solvers.graph), and then only that flag is read.
        With contact.overlap_updates, a check past the early trigger (STALE_SOON) starts the update on a
        worker thread from the state then, and the device steps on with the old candidates until the
        update is ready (installed between replays) or the old candidates could miss a contact
        (STALE_NOW: the host waits for it); an update may go on past this call (`settle`).
        Candidate updates (host work) run in the normal floating-point environment, the kernels (the
        staleness check's too) with denormals flushed (rmib.sim.fpenv)."""
        every = self.CANDIDATE_CHECK_STEPS
        done = 0
        checked = False  # the last block ended with the staleness check: only its flag is left to read
        while done < count:
            on_check = self.state.step % every == 0
            blocks = (count - done) // every if self.graph is not None and on_check else 0
            stop = STALE_SOON
            if self.finder is not None and on_check:
                level = self._stale_level(checked)
                if self._pending is not None and (level >= STALE_NOW or
                                                  (self.install_when_ready and self._pending[1].done()) or
                                                  not self.graph.is_current(self.model, self.state, self.dt,
                                                                            self.candidates, self.finder)):
                    # (a capture must not run beside the worker's kernel launches: install first)
                    self._install()  # waits for the worker when the old candidates ran out of margin
                    level = self._stale_level(False)  # the new candidates get the whole check
                if self._pending is None and level == STALE_SOON and blocks and self._overlap and self.graph.warm:
                    self._start_update()  # (before the warm-up block the next replay would capture: serial)
                if self._pending is not None:  # step on with the old candidates while they hold
                    stop, blocks = STALE_NOW, min(blocks, self.OVERLAP_POLL_BLOCKS)
                elif level:
                    self.candidates = self.finder.update(self.model, self.state, self.candidates)
            checked = False
            with flushed_denormals():
                if blocks:
                    blocks = self.graph.run(self.model, self.state, self.dt, self.candidates, self.finder,
                                            blocks=blocks, stop=stop)
                    checked = self.finder is not None
                    done += blocks * every
                    if self._pending is not None:
                        self._pending[2]["blocks"] += blocks
                else:
                    # one by one up to the next check step (or the end of the call)
                    chunk = min(count - done, every - self.state.step % every)
                    for _ in range(chunk):
                        explicit.step(self.model, self.state, self.dt, self.candidates)
                    done += chunk

    def _start_update(self) -> None:
        """Take the state now (a device read) and compute the candidate update from it on the worker thread.
        The graph is captured first if it must be: no capture while the worker launches kernels. Called
        outside flushed_denormals, so the worker thread, which inherits the floating-point environment
        when it is made, computes with IEEE denormals like a serial update (tests/test_overlap.py)."""
        from concurrent.futures import ThreadPoolExecutor

        f = self.finder
        self.graph.prepare(self.model, self.state, self.dt, self.candidates, f)
        job = f.begin_update(self.model, self.state, self.candidates, overlapped=True)
        if self._worker is None:
            self._worker = ThreadPoolExecutor(max_workers=1, thread_name_prefix="rmib-candidates")
        self._pending = (job, self._worker.submit(f.compute_update, self.model, job), {"blocks": 0})

    def _install(self) -> None:
        """Install the pending update (waiting for the worker if it is not done: the device waits too)."""
        job, future, record = self._pending
        self._pending = None  # cleared first: a failed update raises here once, not at every later check
        waited = not future.done()
        job = future.result()
        t0 = time.perf_counter()
        self.candidates = self.finder.finish_update(self.model, self.state, self.candidates, job)
        record["finish_s"] = time.perf_counter() - t0  # host time the device does not overlap
        st = self.candidates.stats
        st["overlap_count"] += 1
        st["overlap_blocks"] += record["blocks"]
        st["overlap_waits"] += int(waited)
        self.overlap_log.append({**record, "waited": waited,
                                 "host_s": None if job is None else job.begin_s + job.host_s})

    def settle(self) -> None:
        """Install a candidate update still computing on the worker thread (contact.overlap_updates).
        Whatever reads the candidates or the finder (outputs, checkpoints) calls this first; stepping does
        not need it."""
        if self._pending is not None:
            self._install()

    def update_candidates(self, force: bool = False) -> bool:
        """Rebuild the contact candidates when the finder says they are stale; True if rebuilt."""
        if self.finder is None:
            return False
        self.settle()
        if force:
            self.candidates = self.finder.build(self.model, self.state, self.candidates)
            return True
        if self._stale_level(False):
            self.candidates = self.finder.update(self.model, self.state, self.candidates)
            return True
        return False

    def _stale_level(self, checked: bool) -> int:
        """The staleness level (candidates.py); `checked`: the check already ran on the device (a graph
        block's tail) and nothing has touched the state since, so only its flag is read."""
        if checked:
            return self.finder.read_level(self.candidates)
        with flushed_denormals():  # the check's kernels in the environment of a graph block's tail
            return self.finder.stale_level(self.model, self.state, self.candidates)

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
        clock = float(self.state.clock.numpy()[0])
        if clock != self.state.time:  # the kernels read the clock: a host-only write of time would be ignored
            raise RuntimeError(f"device clock {clock!r} s != state.time {self.state.time!r} s: set the time with "
                               f"state.set_time(t), not by assigning state.time")
        v = self.state.particle_v.numpy()
        speeds = np.sqrt((v.astype(np.float64) ** 2).sum(axis=1)) if len(v) else np.zeros(1)
        worst = int(np.argmax(np.where(np.isfinite(speeds), speeds, np.inf)))
        speed = float(speeds[worst])
        qdot = self.structure_displacements()[1]
        if len(qdot) and not (np.isfinite(qdot).all() and np.abs(qdot).max() <= self._max_speed):
            k = int(np.argmax(np.where(np.isfinite(qdot), np.abs(qdot), np.inf).max(axis=1)))
            d = self.case.structure[k].dynamics
            raise InstabilityError(
                f"unstable at t = {self.state.time:.4g} s (step {self.state.step}): structure "
                f"'{self.structure_names[k]}' moves at {np.abs(qdot[k]).max():.3g} m/s relative to its path. Likely "
                f"cause: structure.dynamics.mass = {d.mass} kg too light for the contact stiffness of the particles "
                f"touching it (k_n = {self.structures.host['contact_k'][k]:.3g} N/m each) at dt = {self.dt:.3g} s; "
                f"give the mass of the structure with its added mass, or lower run.dt_safety")
        yaw_rate = np.abs(self.structure_yaws()[:, 1])
        reach = np.array([max(f["waterline_width"], 1.0) for f in self.structures.host["facts"]])
        if len(yaw_rate) and not (np.isfinite(yaw_rate).all() and (yaw_rate * reach).max() <= self._max_speed):
            k = int(np.argmax(np.where(np.isfinite(yaw_rate), yaw_rate * reach, np.inf)))
            d = self.case.structure[k].dynamics
            per_step = d.yaw_damping * self.dt / d.yaw_inertia
            if per_step > 1.0:  # the explicit dashpot overshoots within a step
                cause = (f"structure.dynamics.yaw_damping = {d.yaw_damping} N m s/rad over yaw_inertia = "
                         f"{d.yaw_inertia} kg m^2 damps {per_step:.3g} of the yaw rate per step (dt = {self.dt:.3g} s);"
                         f" allowed: below 1 (a smaller yaw_damping or the full inertia)")
            else:
                cause = (f"structure.dynamics.yaw_inertia = {d.yaw_inertia} kg m^2 too small for the contact stiffness "
                         f"of the particles touching it (k_n = {self.structures.host['contact_k'][k]:.3g} N/m each) at "
                         f"dt = {self.dt:.3g} s; give its moment of inertia with the added inertia, or lower "
                         f"run.dt_safety")
            raise InstabilityError(
                f"unstable at t = {self.state.time:.4g} s (step {self.state.step}): structure "
                f"'{self.structure_names[k]}' turns at {yaw_rate[k]:.3g} rad/s relative to its path's heading. "
                f"Likely cause: {cause}")
        if not np.isfinite(speed) or speed > self._max_speed:
            where = self.model.particle_X[worst, :2] if len(v) else np.zeros(2)
            raise InstabilityError(
                f"unstable at t = {self.state.time:.4g} s (step {self.state.step}): max particle speed "
                f"{speed:.3g} m/s (particle {worst} at x = {where[0]:.2f}, y = {where[1]:.2f} m). Likely cause: time step dt = {self.dt:.3g} s too large for the bond stiffness "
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

    def cut_crack(self, start, end) -> int:
        """Cut a straight crack from `start` to `end` ((x, y) in the reference configuration [m]): every
        intact bond whose rest segment crosses it breaks now (it still pushes in compression, as a broken bond
        does), at the current time. Returns how many bonds it cut. With ice.fracture_toughness its two ends act
        as the tips of a crack that failure made (forces.bonds.at_crack_tip: a bond's length per crack speed on).
        The cut bonds count among the broken ones (summary.json's counts and first break time)."""
        p, q = np.asarray(start, float)[:2], np.asarray(end, float)[:2]
        a, b = self.model.particle_X[self.mesh.bonds[:, 0], :2], self.model.particle_X[self.mesh.bonds[:, 1], :2]
        state = self.state.bond_state.numpy()
        cut = segments_cross(a, b, p, q) & (state == BOND_INTACT)
        state[cut] = BOND_BROKEN
        self.state.bond_state.assign(state)
        when = self.state.bond_break_time.numpy()
        when[cut] = self.state.time
        self.state.bond_break_time.assign(when)
        return int(cut.sum())

    def forces(self) -> np.ndarray:
        """Total force at the current state [N], (n, 3); does not advance time (contact springs do not slide).

        The structures' per-step loads are restored afterwards, so a recorder's sums are not disturbed."""
        with self._structure_loads_kept():
            explicit.compute_forces(self.model, self.state, 0.0, self.candidates)
        return self.state.particle_f.numpy().astype(np.float64)

    @contextmanager
    def _structure_loads_kept(self):
        """The structures' per-step loads as they were before the block (which evaluates or places them)."""
        saved = [wp.clone(a) for a in (self.state.structure_f, self.state.structure_m)]
        yield
        wp.copy(self.state.structure_f, saved[0])
        wp.copy(self.state.structure_m, saved[1])

    # --- structures -----------------------------------------------------------------------------

    @property
    def structure_names(self) -> list[str]:
        return list(self.structures.names)

    def structure_positions(self) -> np.ndarray:
        """Reference-point position of each structure at the current time [m], (s, 3)."""
        q = self.structure_displacements()[0]
        return np.array([host_position(self.structures, k, self.state.time, q[k] if self.structures.host["dynamic"][k]
                                       else None) for k in range(self.structures.count)])

    def structure_displacements(self, frame: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """(q, q') of each structure: its reference point's displacement from its path point [m] and velocity
        relative to it [m/s], (s, 3) each, world vectors or (frame=True) along, across and vertical of its
        frame now; zeros for a structure that follows its path."""
        count = self.structures.count
        q = self.state.structure_q.numpy()[:count].astype(np.float64)
        qdot = self.state.structure_qdot.numpy()[:count].astype(np.float64)
        if frame:
            turns = self.structure_turns()
            for k in range(count):
                axes = frame_axes(self.structures, k, turns[k])
                q[k], qdot[k] = axes @ q[k], axes @ qdot[k]
        return q, qdot

    def structure_yaws(self) -> np.ndarray:
        """(psi, psi') of each structure: its yaw beyond its path's heading [rad] and yaw rate [rad/s], (s, 2);
        zeros for a structure that keeps its path's heading."""
        return self.state.structure_yaw.numpy()[:self.structures.count].astype(np.float64)

    def structure_turns(self) -> np.ndarray:
        """Angle each structure has turned about z since the start [rad], (s,): its path's turn plus its yaw."""
        yaw = self.structure_yaws()[:, 0]
        return np.array([host_turn(self.structures, k, self.state.time, yaw[k]) for k in range(len(yaw))])

    def structure_gaps(self) -> np.ndarray:
        """(n, s) gap of each particle to each structure where they stand now [m] (negative: overlap; 1: out of
        reach), by the contact kernel's geometry; nothing is changed."""
        from .forces.structures import structure_gaps, update_structures

        with self._structure_loads_kept():  # placed at the clock's time, as the next step's opening does
            update_structures(self.structures, self.state)
        return structure_gaps(self.model, self.structures, self.state)

    def _warn_initial_overlap(self) -> None:
        """A structure that starts in the ice: deeper than h/2 the contact takes a particle as one that came
        round an edge (no contact), shallower it starts loaded; either is a set-up the user did not mean."""
        gaps = self.structure_gaps()
        half_h = 0.5 * self.model.host["thickness"]
        for k, name in enumerate(self.structure_names):
            over = gaps[:, k] < 0.0
            if over.any():
                deep = int(np.sum(gaps[:, k] < -half_h))
                warnings.warn(
                    f"structure '{name}' overlaps {int(over.sum())} particle(s) at the start, by up to "
                    f"{-gaps[over, k].min():.3g} m ({deep} deeper than h/2: no contact for those, as if they came "
                    f"round an edge; the others start loaded); place it clear of the ice (structure.center, "
                    f"center_z or path)", RuntimeWarning, stacklevel=3)

    def structure_loads(self) -> np.ndarray:
        """Ice load of the last step on each structure: (s, 6) = fx, fy, fz [N], mx, my, mz [N m]."""
        count = self.structures.count
        f = self.state.structure_f.numpy()[:count].astype(np.float64)
        m = self.state.structure_m.numpy()[:count].astype(np.float64)
        return np.hstack([f, m])

    @staticmethod
    def _take(arrays, count: int) -> list[np.ndarray]:
        """The first `count` rows of each recorder array as float64, each array then zeroed for the next read."""
        out = [a.numpy()[:count].astype(np.float64) for a in arrays]
        for a in arrays:
            a.zero_()
        return out

    def take_load_sums(self) -> tuple[np.ndarray, np.ndarray]:
        """(sum over steps of the (s, 6) loads, peak |component| of the forces (s, 3)) since the last call."""
        st = self.state
        f, m, peak = self._take((st.structure_f_sum, st.structure_m_sum, st.structure_f_peak), self.structures.count)
        return np.hstack([f, m]), peak

    def take_panel_sums(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(sum over steps of each panel's force (P, 3) [N], of its normal force (P,) [N], the largest normal force
        of a step (P,) [N]) since the last call, the panels of all structures in order."""
        st = self.state
        return tuple(self._take((st.panel_f_sum, st.panel_fn_sum, st.panel_fn_peak), self.structures.panel_count))

    @property
    def active(self) -> np.ndarray:
        """1 for ice, 0 for particles crushed away, (n,)."""
        return self.state.particle_active.numpy()

    def contact_pairs(self) -> np.ndarray:
        """Current ice-ice contact candidates (m, 2)."""
        if self.candidates is None:
            return np.zeros((0, 2), np.int64)
        self.settle()
        return self.candidates.pairs()

    # --- restart --------------------------------------------------------------------------------

    def extra_state(self) -> dict:
        """State outside `State` that a checkpoint must hold to restart exactly: the contact candidates."""
        if self.candidates is None:
            return {}
        self.settle()
        c = self.candidates
        m = c.pair_count()
        far = self.finder.far_points() if hasattr(self.finder, "far_points") else None
        return {"candidates/pair_i": c.pair_i.numpy()[:m], "candidates/pair_j": c.pair_j.numpy()[:m],
                "candidates/pair_bond": c.pair_bond.numpy()[:m], "candidates/pair_slip": c.pair_slip.numpy()[:m],
                "candidates/pair_crush": c.pair_crush.numpy()[:m],
                "candidates/build_u": c.build_u.numpy(),
                "candidates/stats": np.array([c.stats[k] for k in self.CANDIDATE_COUNTERS], np.int64),
                "candidates/skin": np.float64(self.finder.skin),
                **({} if far is None else {"candidates/far_points": far})}

    CANDIDATE_COUNTERS = ("rebuild_count", "check_count", "bytes_moved", "max_count", "repair_count", "flip_count",
                          "fallback_count", "overlap_count", "overlap_blocks", "overlap_waits")
    "Integer cand.stats a checkpoint keeps (older checkpoints hold the first four)."

    def restore_extra_state(self, data: dict) -> None:
        if self.candidates is None or "candidates/pair_i" not in data:
            return
        self.settle()  # an update in flight would be installed over the restored candidates
        m = len(data["candidates/pair_i"])
        c = allocate_candidates(self.model.particle_count, max(m, self.candidates.capacity), self.device)
        for name in ("pair_i", "pair_j", "pair_bond", "pair_slip", "pair_crush"):
            if f"candidates/{name}" not in data:  # pair_crush: absent in checkpoints before session 16 (all 0)
                continue
            src = np.asarray(data[f"candidates/{name}"])
            if m:
                wp.copy(getattr(c, name), wp.array(src, dtype=getattr(c, name).dtype, device=self.device), count=m)
        c.count.assign(np.array([m], np.int32))
        c.build_u.assign(np.asarray(data["candidates/build_u"], np.float32))
        st = np.asarray(data["candidates/stats"])
        c.stats.update({k: int(v) for k, v in zip(self.CANDIDATE_COUNTERS, st)})
        for k in ("rebuild_wall_s", "repair_wall_s", "fallback_reasons"):
            c.stats[k] = self.candidates.stats.get(k, c.stats[k])
        self.candidates = c
        skin = data.get("candidates/skin")  # absent in checkpoints before session 13
        if skin is None or float(np.asarray(skin)) != self.finder.skin:
            # Candidates selected with another skin (or an unknown one: the default changed in session 12)
            # do not cover this skin's reach: select afresh. The friction slip of pairs kept carries over.
            self.candidates = self.finder.build(self.model, self.state, c)
        elif hasattr(self.finder, "restore"):
            far = data.get("candidates/far_points")
            self.finder.restore(self.model, self.state, c, None if far is None else np.asarray(far, np.float64))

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
        z, h = self.positions[:, 2], m.host["thickness"]
        below = m.water_level - (z - 0.5 * h)  # how deep each slab's bottom is under the still water line
        # Per-axis inertia: the vertical one of a particle in the water carries the added mass (calm water's
        # level; the integrator's, forces.environment, is the waves' surface where there are waves).
        axes = np.repeat(inertia[:, None], 3, axis=1)
        if m.heave_added_mass > 0.0:
            axes[below > 0.0, 2] *= 1.0 + m.heave_added_mass
        v = self.velocities + 0.5 * self.dt * f / axes
        for bit, c in ((1, 0), (2, 1), (4, 2)):
            held = (fix & bit) != 0
            v[held, c] = self.velocities[held, c]
        kinetic = 0.5 * float(np.sum(axes * v**2))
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
            if self.state.particle_rest_normal.shape[0]:  # a curved rest shape: deviations from it (forces.bonds)
                a0 = self.state.particle_rest_normal.numpy().astype(np.float64)
                sign = self.state.particle_normal_sign.numpy().astype(np.float64)
                rest = m.bond_rest.numpy().astype(np.float64)
                w_ij -= sign[bi] * np.einsum("ij,ij->i", rest, a0[bi])
                w_ji -= sign[bj] * np.einsum("ij,ij->i", rest, a0[bj])  # +d . a_j here: the kernel's w_ji negated
            ks = m.host["bend_k"]
            bending = 0.5 * float(np.sum((ks[bi] * w_ij**2 + ks[bj] * w_ji**2)[intact]))
        gravity = float(np.sum(mass * m.gravity * z))
        buoyancy = 0.0
        if m.water_enabled:
            phi = np.where(below <= 0, 0.0, np.where(below < h, 0.5 * below**2, 0.5 * h**2 + h * (below - h)))
            buoyancy = float(np.sum(m.water_density * m.gravity * m.host["area"] * phi))
        return Energy(kinetic, axial, bending, gravity, buoyancy)

    # --- output hooks ------------------------------------------------------------------------

    def structure_surfaces(self) -> list[tuple[str, np.ndarray, np.ndarray]]:
        """[(name, points (p, 3) [m], triangles (t, 3))] of every structure at the current time, for
        `structures.pvd`: spheres, finite planes, cylinders and cones tessellated at their current position, surfaces as given."""
        from .sim.structures import structure_tessellation, turn_z

        out = []
        positions = self.structure_positions()
        turns = self.structure_turns()
        for k, (name, s) in enumerate(zip(self.structure_names, self.case.structure)):
            points, tris = structure_tessellation(s, self.structures.host["surfaces"].get(name))
            if s.kind not in ("sphere", "cylinder", "cone"):  # the others turn with the structure; these are round
                points = turn_z(points, turns[k])
            out.append((name, points + positions[k], tris))
        return out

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
