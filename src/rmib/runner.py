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
from .sim.structures import host_position
from .simulation import InstabilityError, Simulation

HISTORY_FIELDS = ["time", "step", "broken_bond_count", "kinetic_energy", "elastic_energy", "load_fx", "load_fy",
                  "load_fz", "max_deflection", "wall_s"]


LOAD_COMPONENTS = ["fx", "fy", "fz", "mx", "my", "mz"]
DYNAMIC_FIELDS = ["time", "dynamic_count", "in_range_count", "contact_count", "static_bond_count", "rebuild_count"]


def _csv_text(fields: list[str], rows: list[dict]) -> str:
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fields)
    writer.writeheader()
    writer.writerows(rows)
    return buf.getvalue()


class Recorder:
    """Writes frames (VTU/PVD), history.csv, loads.csv, dynamic.csv and summary.json into one run directory."""

    def __init__(self, out_dir: Path, sim: Simulation):
        self.out_dir = Path(out_dir)
        self.out_dir.mkdir(parents=True, exist_ok=True)
        self.sim = sim
        self.pvd = PvdWriter(self.out_dir, "particles")
        self.rows: list[dict] = []
        self.load_rows: list[list[dict]] = [[] for _ in sim.structure_names]
        self.dynamic_rows: list[dict] = []
        self.crack_geometry = None
        write_json_atomic(self.out_dir / "case.json", case_to_dict(sim.case))

    # --- structure loads ------------------------------------------------------------------------

    def loads(self, steps: int) -> None:
        """One loads.csv row per structure: the load averaged over the last `steps` steps."""
        sim = self.sim
        if not sim.structure_names or steps <= 0:
            return
        sums, peak = sim.take_load_sums()
        positions = sim.structure_positions()
        for k, rows in enumerate(self.load_rows):
            row = {"time": sim.state.time}
            row.update({c: sums[k, q] / steps for q, c in enumerate(LOAD_COMPONENTS)})
            row.update({f"{c}_step_peak": peak[k, q] for q, c in enumerate(LOAD_COMPONENTS[:3])})
            row.update({"x": positions[k, 0], "y": positions[k, 1], "z": positions[k, 2]})
            rows.append(row)

    def _load_files(self) -> list[tuple[str, Path]]:
        names = self.sim.structure_names
        if len(names) == 1:
            return [(names[0], self.out_dir / "loads.csv")]
        return [(name, self.out_dir / f"loads-{name}.csv") for name in names]

    def write_loads(self) -> None:
        fields = ["time", *LOAD_COMPONENTS, "fx_step_peak", "fy_step_peak", "fz_step_peak", "x", "y", "z"]
        for (_, path), rows in zip(self._load_files(), self.load_rows):
            write_text_atomic(path, _csv_text(fields, rows))

    def load_summary(self) -> dict:
        """Per structure: mean (from first contact on) and peak (largest |interval mean|, signed) of each component."""
        out = {}
        for name, rows in zip(self.sim.structure_names, self.load_rows):
            if not rows:
                continue
            data = np.array([[r[c] for c in LOAD_COMPONENTS] for r in rows])
            t = np.array([r["time"] for r in rows])
            touching = np.nonzero(np.abs(data[:, :3]).sum(axis=1) > 0)[0]
            start = touching[0] if len(touching) else len(rows)
            stats = {"contact_start_time": float(t[start]) if len(touching) else None,
                     "load_interval": self.sim.case.run.load_interval}
            for q, c in enumerate(LOAD_COMPONENTS):
                col = data[start:, q]
                stats[f"{c}_mean"] = float(col.mean()) if len(col) else 0.0
                stats[f"{c}_peak"] = float(data[np.argmax(np.abs(data[:, q])), q])
                stats[f"{c}_std"] = float(col.std()) if len(col) else 0.0
            step_peak = np.array([[r[f"{c}_step_peak"] for c in LOAD_COMPONENTS[:3]] for r in rows]).max(axis=0)
            stats.update({f"{c}_step_peak": float(v) for c, v in zip(LOAD_COMPONENTS[:3], step_peak)})
            out[name] = stats
        return out

    # --- contact candidates ---------------------------------------------------------------------

    def dynamic(self) -> None:
        sim = self.sim
        if sim.candidates is None:
            return
        pairs = sim.contact_pairs()
        x = sim.positions
        r = sim.model.host["contact_radius"]
        dist = np.linalg.norm(x[pairs[:, 1]] - x[pairs[:, 0]], axis=1) if len(pairs) else np.zeros(0)
        reach = r[pairs[:, 0]] + r[pairs[:, 1]] if len(pairs) else np.zeros(0)
        self.dynamic_rows.append({
            "time": sim.state.time, "dynamic_count": len(pairs),
            "in_range_count": int(np.count_nonzero(dist < reach + sim.skin)),
            "contact_count": int(np.count_nonzero(dist < reach)),
            "static_bond_count": sim.model.bond_count, "rebuild_count": sim.candidates.stats["rebuild_count"],
        })
        write_text_atomic(self.out_dir / "dynamic.csv", _csv_text(DYNAMIC_FIELDS, self.dynamic_rows))

    def dynamic_summary(self, wall_s: float) -> dict:
        sim = self.sim
        if sim.candidates is None:
            return {"contact_detection": "none"}
        st = sim.candidates.stats
        counts = [r["dynamic_count"] for r in self.dynamic_rows] or [0]
        return {
            "contact_detection": sim.case.contact.detection,
            "contact_skin": sim.skin,
            "dynamic_bond_max": int(max(max(counts), st["max_count"])),
            "dynamic_bond_max_fraction": max(max(counts), st["max_count"]) / max(sim.model.bond_count, 1),
            "contact_count_max": int(max((r["contact_count"] for r in self.dynamic_rows), default=0)),
            "rebuild_count": int(st["rebuild_count"]),
            "rebuild_wall_s": float(st["rebuild_wall_s"]),
            "rebuild_wall_fraction": float(st["rebuild_wall_s"]) / wall_s if wall_s > 0 else None,
            "rebuild_bytes_moved": int(st["bytes_moved"]),
            "candidate_checks": int(st["check_count"]),
        }

    # --- cracks ---------------------------------------------------------------------------------

    def crack_summary(self) -> dict:
        from .analysis.cracks import analyse_cracks, analyse_pieces, crack_geometry
        from .sim.structures import plane_frame

        sim = self.sim
        if self.crack_geometry is None:
            self.crack_geometry = crack_geometry(sim.mesh)
        state, bt = sim.bond_states, sim.state.bond_break_time.numpy()
        front = None
        structures = sim.case.structure
        if structures:
            s0 = structures[0]
            if s0.kind == "plane":
                front = plane_frame(s0)[2][:2]

            def centre(t):
                return np.array([[*host_position(sim.structures, 0, ti)[:2]] for ti in np.atleast_1d(t)])
        else:
            centres = [np.asarray(ld.center, float) for ld in sim.case.load] or [np.zeros(2)]

            def centre(t):
                return np.tile(centres[0], (len(np.atleast_1d(t)), 1))
        cracks = analyse_cracks(sim.mesh, state, bt, centre, front, self.crack_geometry)
        pieces = analyse_pieces(sim.mesh, state, sim.model.host["area"], sim.active)
        return {"cracks": cracks, "pieces": pieces}

    def frame(self, wall_s: float) -> None:
        sim = self.sim
        u = sim.displacements
        state = sim.bond_states
        damage = _particle_damage(sim.mesh, state)
        self.pvd.write_frame(
            sim.state.time, sim.positions,
            {"displacement": u, "velocity": sim.velocities, "damage": damage,
             "normal": sim.state.particle_normal.numpy(), "active": sim.active},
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

    def summary(self, wall_s: float, status: str, message: str = "", final: bool = False) -> dict:
        sim = self.sim
        out = sim.summary()
        out["structures"] = self.load_summary()
        out.update(self.dynamic_summary(wall_s))
        if final or status != "running":
            out.update(self.crack_summary())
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
    load_steps = max(1, int(round(case.run.load_interval / sim.dt)))
    frame_steps = max(1, int(round(case.run.output_interval / sim.dt)))
    status, message = "completed", ""
    t_run = time.perf_counter()
    rec.frame(0.0)
    rec.dynamic()
    with Progress(TextColumn("t = {task.fields[t]:.3f} s"), BarColumn(), TextColumn("{task.fields[rate]:.0f} steps/s"),
                  TimeRemainingColumn(), console=console, disable=not progress) as bar:
        task = bar.add_task("run", total=total_steps, t=0.0, rate=0.0)
        try:
            last_load = 0
            while sim.state.step < total_steps:
                # Step to the next load row or frame, whichever comes first.
                now = sim.state.step
                chunk = min(load_steps - now % load_steps, frame_steps - now % frame_steps, total_steps - now)
                sim.step(chunk)
                sim.check_stable()
                if sim.state.step % load_steps == 0 or sim.state.step == total_steps:
                    rec.loads(sim.state.step - last_load)
                    last_load = sim.state.step
                wall = time.perf_counter() - t_run
                bar.update(task, completed=sim.state.step, t=sim.state.time, rate=sim.state.step / max(wall, 1e-9))
                if sim.state.step % frame_steps == 0 or sim.state.step == total_steps:
                    rec.frame(wall)
                    rec.dynamic()
                    rec.write_loads()
                    rec.summary(wall, "running")
        except InstabilityError as exc:
            status, message = "unstable", str(exc)
        except KeyboardInterrupt:
            status, message = "interrupted", "stopped by the user"
    wall = time.perf_counter() - t_run
    rec.write_loads()
    summary = rec.summary(wall, status, message, final=True)
    rec.pvd.close()
    return summary


__all__ = ["run_case", "Recorder"]
