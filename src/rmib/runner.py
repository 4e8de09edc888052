"""The run loop: build, step in chunks, record frames and history, write the summary.

Everything already written stays valid if the run stops (instability, Ctrl-C): each file is written
atomically and the summary is rewritten at every frame.
"""

from __future__ import annotations

import csv
import io
import time
from pathlib import Path

import numpy as np

from .config import Case, case_to_dict
from .io import PvdWriter, write_json_atomic, write_text_atomic
from .sim.model import BOND_INTACT
from .simulation import InstabilityError, Simulation

HISTORY_FIELDS = ["time", "step", "broken_bond_count", "kinetic_energy", "elastic_energy", "load_fx", "load_fy",
                  "load_fz", "max_deflection", "wall_s"]


class Recorder:
    """Writes frames (VTU/PVD), history.csv and summary.json into one run directory."""

    def __init__(self, out_dir: Path, sim: Simulation):
        self.out_dir = Path(out_dir)
        self.out_dir.mkdir(parents=True, exist_ok=True)
        self.sim = sim
        self.pvd = PvdWriter(self.out_dir, "particles")
        self.rows: list[dict] = []
        write_json_atomic(self.out_dir / "case.json", case_to_dict(sim.case))

    def frame(self, wall_s: float) -> None:
        sim = self.sim
        u = sim.displacements
        state = sim.bond_states
        damage = _particle_damage(sim.mesh, state)
        self.pvd.write_frame(
            sim.state.time, sim.positions,
            {"displacement": u, "velocity": sim.velocities, "damage": damage,
             "normal": sim.state.particle_normal.numpy()},
            sim.mesh.bonds, {"bond_state": state, "break_time": sim.state.bond_break_time.numpy()},
        )
        load = _applied_load(sim)
        energy = sim.energy()
        self.rows.append({
            "time": sim.state.time, "step": sim.state.step, "broken_bond_count": int(np.count_nonzero(state)),
            "kinetic_energy": energy.kinetic, "elastic_energy": energy.axial + energy.bending,
            "load_fx": load[0], "load_fy": load[1], "load_fz": load[2],
            "max_deflection": float(np.abs(u[:, 2]).max()) if len(u) else 0.0, "wall_s": wall_s,
        })
        buf = io.StringIO()
        writer = csv.DictWriter(buf, HISTORY_FIELDS)
        writer.writeheader()
        writer.writerows(self.rows)
        write_text_atomic(self.out_dir / "history.csv", buf.getvalue())

    def summary(self, wall_s: float, status: str, message: str = "") -> dict:
        sim = self.sim
        out = sim.summary()
        out.update({
            "status": status, "message": message, "wall_s": wall_s,
            "steps_per_s": sim.state.step / wall_s if wall_s > 0 else None,
            "particle_steps_per_s": sim.state.step * sim.model.particle_count / wall_s if wall_s > 0 else None,
            "bond_updates_per_s": sim.state.step * sim.model.bond_count / wall_s if wall_s > 0 else None,
            "frames": len(self.rows),
        })
        if self.rows:
            first_break = next((r["time"] for r in self.rows if r["broken_bond_count"] > 0), None)
            out["first_break_time"] = first_break
            loads = np.array([[r["load_fx"], r["load_fy"], r["load_fz"]] for r in self.rows])
            out["applied_load_peak"] = loads[np.argmax(np.abs(loads).max(axis=1))].tolist()
        bt = sim.state.bond_break_time.numpy()
        broken = bt >= 0
        if broken.any():
            out["first_bond_break_time"] = float(bt[broken].min())
            out["load_at_first_break"] = _applied_load(sim, float(bt[broken].min())).tolist()
        write_json_atomic(self.out_dir / "summary.json", out)
        return out


def _particle_damage(mesh, bond_state: np.ndarray) -> np.ndarray:
    """Share of a particle's bonds that are no longer intact [-]."""
    n = mesh.node_count
    broken = (bond_state != BOND_INTACT).astype(float)
    total = np.bincount(mesh.bonds.ravel(), minlength=n).astype(float)
    hit = np.bincount(mesh.bonds[:, 0], broken, n) + np.bincount(mesh.bonds[:, 1], broken, n)
    return hit / np.maximum(total, 1.0)


def _applied_load(sim: Simulation, at_time: float | None = None) -> np.ndarray:
    """Total external (patch) load at a time [N]."""
    t = sim.state.time if at_time is None else at_time
    total = np.zeros(3)
    for load in sim.case.load:
        if load.rate is not None:
            total += t * np.asarray(load.rate)
        else:
            r = 1.0 if load.ramp_time <= 0 else min(t / load.ramp_time, 1.0)
            total += r * np.asarray(load.force)
    return total


def run_case(case: Case, out_dir: Path, device: str | None = None, console=None, progress: bool = True) -> dict:
    """Run a case to its duration, writing outputs into out_dir; returns the summary."""
    from rich.console import Console
    from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn

    console = console or Console(stderr=True)
    t0 = time.perf_counter()
    sim = Simulation(case, device=device)
    stats = sim.mesh.stats()
    console.print(f"[bold]rmib[/] case '{case.name}' on {sim.device}: {stats.node_count} particles, "
                  f"{stats.bond_count} bonds, {stats.triangle_count} triangles")
    console.print(stats.format())
    tb = sim.dt_bound
    console.print(f"critical time step (Gershgorin): {tb.critical:.3e} s (in-plane {tb.in_plane:.3e}, "
                  f"bending {tb.bending:.3e}); dt = {sim.dt:.3e} s")
    if "factors" in sim.model.info:
        console.print("calibration factors: " + ", ".join(f"{k} = {v:.4f}" for k, v in sim.model.info["factors"].items()))
    rec = Recorder(out_dir, sim)
    setup_s = time.perf_counter() - t0
    sim.model.info["setup_s"] = setup_s

    total_steps = int(round(case.run.duration / sim.dt))
    frame_steps = max(1, int(round(case.run.output_interval / sim.dt)))
    check_steps = min(frame_steps, 1000)
    status, message = "completed", ""
    t_run = time.perf_counter()
    rec.frame(0.0)
    with Progress(TextColumn("t = {task.fields[t]:.3f} s"), BarColumn(), TextColumn("{task.fields[rate]:.0f} steps/s"),
                  TimeRemainingColumn(), console=console, disable=not progress) as bar:
        task = bar.add_task("run", total=total_steps, t=0.0, rate=0.0)
        try:
            while sim.state.step < total_steps:
                chunk = min(check_steps, total_steps - sim.state.step)
                sim.step(chunk)
                sim.check_stable()
                wall = time.perf_counter() - t_run
                bar.update(task, completed=sim.state.step, t=sim.state.time, rate=sim.state.step / max(wall, 1e-9))
                if sim.state.step % frame_steps == 0 or sim.state.step == total_steps:
                    rec.frame(wall)
                    rec.summary(wall, "running")
        except InstabilityError as exc:
            status, message = "unstable", str(exc)
        except KeyboardInterrupt:
            status, message = "interrupted", "stopped by the user"
    wall = time.perf_counter() - t_run
    summary = rec.summary(wall, status, message)
    rec.pvd.close()
    return summary


__all__ = ["run_case", "Recorder"]
