"""The run loop: build, step in chunks, record frames and history, write the summary.

Everything already written stays valid if the run stops (instability, Ctrl-C): each file is written
atomically and the summary is rewritten at every frame.
"""

from __future__ import annotations

import csv
import io
import math
import time
from functools import cached_property
from pathlib import Path

import numpy as np

from .analysis.extremes import horizontal_peak_statistics
from .analysis.loads import axis_motion, breaking_summary, contact_rows, motion_summary
from .analysis.panels import panel_columns, panel_row, panel_summary
from .forces.waves import describe_waves
from .config import AXES, Case, case_to_dict
from .io import PvdWriter, write_json_atomic, write_text_atomic
from .io.vtk import SurfacePvdWriter, VtkHdfSeriesWriter, run_pvd_text
from .sim.model import BOND_BROKEN, BOND_INTACT
from .sim.structures import host_position, initial_heading_deg
from .simulation import InstabilityError, Simulation

HISTORY_FIELDS = ["time", "step", "broken_bond_count", "kinetic_energy", "elastic_energy", "load_fx", "load_fy",
                  "load_fz", "max_deflection", "wall_s"]


LOAD_COMPONENTS = ["fx", "fy", "fz", "mx", "my", "mz"]
MOTION_FIELDS = [f"{q}_{a}" for q in ("displacement", "velocity") for a in AXES]
"loads.csv columns of a structure that moves under its load ([structure.dynamics]): q and q' from its path point."
YAW_FIELDS = ["yaw_deg", "yaw_rate_deg_per_s"]
"loads.csv columns of a structure that turns under its load: its yaw beyond its path's heading and its rate."
DYNAMIC_FIELDS = ["time", "dynamic_count", "in_range_count", "contact_count", "static_bond_count", "rebuild_count",
                  "repair_count", "fallback_count"]


def _csv_text(fields: list[str], rows: list[dict]) -> str:
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fields)
    writer.writeheader()
    writer.writerows(rows)
    return buf.getvalue()


class Recorder:
    """Writes frames (VTU/PVD), history.csv, loads.csv, dynamic.csv and summary.json into one run directory."""

    def __init__(self, out_dir: Path, sim: Simulation, resume: dict | None = None, provenance: dict | None = None):
        self.out_dir = Path(out_dir)
        self.out_dir.mkdir(parents=True, exist_ok=True)
        self.sim = sim
        self.pvd = _frame_writer(self.out_dir, sim.case.run.output_format)
        self.structures = SurfacePvdWriter(self.out_dir, "structures")
        self.rows: list[dict] = []
        self.load_rows: list[list[dict]] = [[] for _ in sim.structure_names]
        self.panel_rows: list[list[dict]] = [[] for _ in sim.structure_names]
        self.dynamic_rows: list[dict] = []
        self.crack_geometry = None
        self.step0 = sim.state.step  # first step of this segment (a restart continues a run)
        self.last_load_step = sim.state.step  # step of the last loads.csv row (set by the run loop)
        self.wall_offset = 0.0  # wall time of the earlier segments [s]
        self.provenance = provenance or {}
        self.checkpoints: list[str] = []
        self.phase_s = {"output": 0.0, "checkpoint": 0.0}  # wall time of the run loop outside stepping [s]
        self.segments: list[dict] = []
        "One entry per start or restart: from which step and time, with which code (a long run may span versions)."
        if resume:
            _resume_outputs(self, resume)
        self.segments.append({"from_step": int(sim.state.step), "from_time": float(sim.state.time),
                              "code_version": self.provenance.get("code_version"),
                              "git_commit": self.provenance.get("git_commit"),
                              "started": self.provenance.get("start_time")})
        write_json_atomic(self.out_dir / "case.json", case_to_dict(sim.case))
        if self.provenance:
            write_json_atomic(self.out_dir / "provenance.json", self.provenance)
        m = sim.model
        self._bond_k = m.host["k_b"] if "k_b" in m.host else None
        self._L0 = m.host["L0"] if "L0" in m.host else m.bond_rest_length.numpy().astype(np.float64)
        self._rest = m.bond_rest.numpy().astype(np.float64)

    #: row lists a restart continues (those this recorder has)
    RESUMABLE_ROWS = ("rows", "load_rows", "panel_rows", "dynamic_rows")

    def run_state(self, wall_s: float) -> dict:
        """What a checkpoint needs to continue these outputs (history rows, frames, wall so far)."""
        return {"history": self.rows, "frames": self.pvd.frames, "structure_frames": self.structures.frames,
                "run_dir": str(self.out_dir.resolve()), "output_format": self.sim.case.run.output_format,
                "wall_s_total": self.wall_offset + wall_s, "phase_s": self.phase_s,
                "last_load_step": self.last_load_step, "segments": self.segments,
                "rows": {k: getattr(self, k) for k in self.RESUMABLE_ROWS if hasattr(self, k)}}

    def _bond_fields(self, u: np.ndarray, state: np.ndarray) -> dict:
        """Host-side bond strain (L - L0) / L0 [-] and elastic axial force [N] (tension > 0; a broken
        bond pushes only in compression, a released one carries nothing)."""
        bi, bj = self.sim.mesh.bonds[:, 0], self.sim.mesh.bonds[:, 1]
        d = self._rest + u[bj] - u[bi]
        L = np.linalg.norm(d, axis=1)
        strain = (L - self._L0) / self._L0
        out = {"bond_strain": strain.astype(np.float32)}
        if self._bond_k is not None:
            force = self._bond_k * (L - self._L0)
            force = np.where(state == BOND_INTACT, force, np.where(state == BOND_BROKEN, np.minimum(force, 0.0), 0.0))
            out["bond_axial_force"] = force.astype(np.float32)
        return out

    # --- structure loads ------------------------------------------------------------------------

    def loads(self, steps: int) -> None:
        """One loads.csv row per structure: the load averaged over the last `steps` steps."""
        sim = self.sim
        if not sim.structure_names or steps <= 0:
            return
        sums, peak = sim.take_load_sums()
        positions = sim.structure_positions()
        q, qdot = sim.structure_displacements(frame=True)
        turns, yaws = sim.structure_turns(), sim.structure_yaws()
        headings = [initial_heading_deg(s) + math.degrees(turns[k]) for k, s in enumerate(sim.case.structure)]
        for k, rows in enumerate(self.load_rows):
            row = {"time": sim.state.time}
            row.update({c: sums[k, q] / steps for q, c in enumerate(LOAD_COMPONENTS)})
            row.update({f"{c}_step_peak": peak[k, q] for q, c in enumerate(LOAD_COMPONENTS[:3])})
            row.update({"x": positions[k, 0], "y": positions[k, 1], "z": positions[k, 2], "heading_deg": headings[k]})
            if sim.structures.host["dynamic"][k]:
                row.update(zip(MOTION_FIELDS, [*q[k], *qdot[k]]))
            if sim.structures.host["yawing"][k]:
                row.update(zip(YAW_FIELDS, np.degrees(yaws[k])))
            rows.append(row)
        self._panel_loads(steps)

    def _panel_loads(self, steps: int) -> None:
        """One panels.csv row per structure with panels: their pressures and forces over the last `steps` steps."""
        sim = self.sim
        if sim.structures.panel_count == 0:
            return
        f_sum, fn_sum, fn_peak = sim.take_panel_sums()
        area = sim.structures.host["panels"]["area"]
        for k, rows in enumerate(self.panel_rows):
            labels, part = self.sim.structures.panel_slice(k)
            if labels:
                rows.append(panel_row(sim.state.time, labels, area[part], f_sum[part], fn_sum[part], fn_peak[part],
                                      steps))

    def _load_files(self, stem: str = "loads") -> list[tuple[str, Path]]:
        names = self.sim.structure_names
        if len(names) == 1:
            return [(names[0], self.out_dir / f"{stem}.csv")]
        return [(name, self.out_dir / f"{stem}-{name}.csv") for name in names]

    def write_loads(self) -> None:
        fields = ["time", *LOAD_COMPONENTS, "fx_step_peak", "fy_step_peak", "fz_step_peak", "x", "y", "z", "heading_deg"]
        for k, ((_, path), rows) in enumerate(zip(self._load_files(), self.load_rows)):
            extra = ((MOTION_FIELDS if self.sim.structures.host["dynamic"][k] else [])
                     + (YAW_FIELDS if self.sim.structures.host["yawing"][k] else []))
            write_text_atomic(path, _csv_text(fields + extra, rows))
        for k, ((_, path), rows) in enumerate(zip(self._load_files("panels"), self.panel_rows)):
            labels, _ = self.sim.structures.panel_slice(k)
            if labels:
                write_text_atomic(path, _csv_text(["time", *panel_columns(labels)], rows))

    def load_summary(self, final: bool = False) -> dict:
        """Per structure: mean (from first contact on), settled mean (over the second half of that time: a bow
        or a face fully in the ice) and peak (largest |interval mean|, signed) of each component; in the final
        summary also the extreme-value statistics of the horizontal load's breaking peaks (a few seconds of
        fitting and resampling, so not in the summaries written while running)."""
        out = {}
        for k, (name, rows) in enumerate(zip(self.sim.structure_names, self.load_rows)):
            if not rows:
                continue
            data = np.array([[r[c] for c in LOAD_COMPONENTS] for r in rows])
            t = np.array([r["time"] for r in rows])
            touching = contact_rows(data[:, :3])
            start = touching[0] if len(touching) else len(rows)
            stats = {"contact_start_time": float(t[start]) if len(touching) else None,
                     "load_interval": self.sim.case.run.load_interval}
            for q, c in enumerate(LOAD_COMPONENTS):
                col = data[start:, q]
                stats[f"{c}_mean"] = float(col.mean()) if len(col) else 0.0
                stats[f"{c}_mean_settled"] = float(col[len(col) // 2:].mean()) if len(col) else 0.0
                stats[f"{c}_peak"] = float(data[np.argmax(np.abs(data[:, q])), q])
                stats[f"{c}_std"] = float(col.std()) if len(col) else 0.0
            step_peak = np.array([[r[f"{c}_step_peak"] for c in LOAD_COMPONENTS[:3]] for r in rows]).max(axis=0)
            stats.update({f"{c}_step_peak": float(v) for c, v in zip(LOAD_COMPONENTS[:3], step_peak)})
            if len(touching):
                friction = float(self.sim.structures.host["facts"][k]["friction"])
                stats["breaking"] = breaking_summary(t, data[:, 0], data[:, 1], data[:, 2], friction, start)
                if final:
                    stats["extremes"] = horizontal_peak_statistics(t, data[:, 0], data[:, 1], data[:, 2],
                                                                   self.sim.case.run.extreme_load_exposures)
            labels, part = self.sim.structures.panel_slice(k)
            if labels:
                stats["panels"] = panel_summary(self.panel_rows[k], labels,
                                                self.sim.structures.host["panels"]["facts"][part], start,
                                                self.sim.case.run.extreme_load_exposures if final else None)
            dynamics = self.sim.case.structure[k].dynamics
            if dynamics is not None:
                heading = np.radians([r["heading_deg"] for r in rows])  # the frame at each row's time
                along = data[:, 0] * np.cos(heading) + data[:, 1] * np.sin(heading)
                across = -data[:, 0] * np.sin(heading) + data[:, 1] * np.cos(heading)
                first = start if len(touching) else 0
                stats["motion"] = motion_summary(t, np.array([[r.get(c, 0.0) for c in MOTION_FIELDS] for r in rows]),
                                                 dynamics.axes, dynamics.per_axis("stiffness"), first,
                                                 load=np.stack([along, across, data[:, 2]], axis=1))
                if dynamics.yaws:  # in degrees, its static part M_z/k_psi from the moment about the reference point
                    o = self.sim.structures.host["moment_offset"][k]
                    m_z = data[:, 5] + o[0] * data[:, 1] - o[1] * data[:, 0]
                    yaw = np.array([[r[c] for c in YAW_FIELDS] for r in rows])
                    stats["motion"]["yaw"] = axis_motion(t, yaw[:, 0], yaw[:, 1], dynamics.yaw_stiffness, first,
                                                         np.degrees(m_z))
            out[name] = stats
        return out

    # --- contact candidates ---------------------------------------------------------------------

    def dynamic(self) -> None:
        """One dynamic.csv row: dynamic bonds (all residual Delaunay edges for 'delaunay', else the candidates),
        those within reach, candidates in contact now, rebuilds; plus missed contacts when checked."""
        from .dynamic.stats import dynamic_bond_stats, missed_contacts

        sim = self.sim
        if sim.candidates is None:
            return
        sim.settle()  # the finder's counts, not those of an update still computing
        row = dynamic_bond_stats(sim.model, sim.state, sim.candidates, sim.finder)
        row = {k: row[k] for k in DYNAMIC_FIELDS if k in row}
        row["static_bond_count"] = sim.model.bond_count
        if sim.case.contact.check_missed:
            row["missed_contacts"] = missed_contacts(sim.model, sim.state, sim.candidates)
        self.dynamic_rows.append(row)
        fields = DYNAMIC_FIELDS + (["missed_contacts"] if sim.case.contact.check_missed else [])
        write_text_atomic(self.out_dir / "dynamic.csv", _csv_text(fields, self.dynamic_rows))

    def dynamic_summary(self, wall_s: float) -> dict:
        sim = self.sim
        sim.settle()
        if sim.candidates is None:
            return {"contact_detection": "none"}
        st = sim.candidates.stats
        nb = max(sim.model.bond_count, 1)
        peak = {k: max((r[k] for r in self.dynamic_rows), default=0)
                for k in ("dynamic_count", "in_range_count", "contact_count")}
        out = {
            "contact_detection": sim.case.contact.detection,
            "contact_skin": sim.skin,
            "dynamic_bond_max": int(peak["dynamic_count"]),
            "dynamic_bond_max_fraction": peak["dynamic_count"] / nb,
            "dynamic_in_range_max_fraction": peak["in_range_count"] / nb,
            "contact_count_max": int(peak["contact_count"]),
            "contact_max_fraction": peak["contact_count"] / nb,
            "rebuild_count": int(st["rebuild_count"]),
            "rebuild_wall_s": float(st["rebuild_wall_s"]),
            "rebuild_wall_fraction": float(st["rebuild_wall_s"]) / wall_s if wall_s > 0 else None,
            "rebuild_bytes_moved": int(st["bytes_moved"]),
            "repair_count": int(st.get("repair_count", 0)),
            "flip_count": int(st.get("flip_count", 0)),
            "repair_wall_s": float(st.get("repair_wall_s", 0.0)),
            "repair_wall_fraction": float(st.get("repair_wall_s", 0.0)) / wall_s if wall_s > 0 else None,
            "repair_fallback_count": int(st.get("fallback_count", 0)),
            "repair_fallback_reasons": dict(st.get("fallback_reasons", {})),
            "overlap_update_count": int(st.get("overlap_count", 0)),
            "overlap_update_waits": int(st.get("overlap_waits", 0)),
            "candidate_checks": int(st["check_count"]),
        }
        if sim.case.contact.check_missed:
            out["missed_contacts"] = int(sum(r.get("missed_contacts", 0) for r in self.dynamic_rows))
        return out

    # --- cracks ---------------------------------------------------------------------------------

    def crack_summary(self) -> dict:
        from .analysis.cracks import analyse_cracks, analyse_pieces, crack_geometry, wave_break_up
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

            if sim.structures.host["dynamic"][0]:  # where it went is known from its loads.csv rows
                rows = self.load_rows[0]
                times = np.array([0.0] + [r["time"] for r in rows])
                xy = np.array([host_position(sim.structures, 0, 0.0)[:2]] + [[r["x"], r["y"]] for r in rows])

                def centre(t):
                    t = np.atleast_1d(t)
                    return np.stack([np.interp(t, times, xy[:, 0]), np.interp(t, times, xy[:, 1])], axis=1)
            else:
                def centre(t):
                    return np.array([[*host_position(sim.structures, 0, ti)[:2]] for ti in np.atleast_1d(t)])
        else:
            centres = [np.asarray(ld.center, float) for ld in sim.case.load] or [np.zeros(2)]

            def centre(t):
                return np.tile(centres[0], (len(np.atleast_1d(t)), 1))
        cracks = analyse_cracks(sim.mesh, state, bt, centre, front, self.crack_geometry)
        pieces = analyse_pieces(sim.mesh, state, sim.model.host["area"], sim.active, self.crack_geometry)
        out = {"cracks": cracks, "pieces": pieces}
        if sim.model.info.get("waves"):
            out["wave_break_up"] = wave_break_up(sim.mesh, state, bt, sim.model.info["waves"])
        return out

    def frame(self, wall_s: float) -> None:
        t0 = time.perf_counter()
        try:
            self._frame(wall_s)
        finally:
            self.phase_s["output"] += time.perf_counter() - t0

    @cached_property
    def floe_ids(self) -> np.ndarray:
        """Each particle's floe (0 for a single sheet; broken ice: one id per initial floe)."""
        return self.sim.mesh.floe_labels()[1].astype(np.int32)

    @cached_property
    def _strength_field(self) -> dict:
        """The bonds' strength factors (ice.strength_variation) as a frame field; none for uniform ice."""
        factors = self.sim.model.bond_strength.numpy()
        return {"strength_factor": factors} if len(factors) else {}

    def _frame(self, wall_s: float) -> None:
        sim = self.sim
        u = sim.displacements
        state = sim.bond_states
        damage = _particle_damage(sim.mesh, state)
        self.pvd.write_frame(
            sim.state.time, sim.positions,
            {"displacement": u, "velocity": sim.velocities, "damage": damage,
             "normal": sim.state.particle_normal.numpy(), "area": sim.mesh.particle_area, "active": sim.active,
             "floe": self.floe_ids, "thickness": sim.model.host["thickness"]},
            sim.mesh.bonds, {"bond_state": state, "break_time": sim.state.bond_break_time.numpy(),
                             **self._bond_fields(u, state), **self._strength_field},
        )
        self.structures.write_frame(sim.state.time, sim.structure_surfaces())
        if isinstance(self.pvd, PvdWriter) and not isinstance(self.pvd, VtkHdfSeriesWriter):
            parts = {"particles": self.pvd.frames}
            if self.structures.frames:
                parts["structures"] = self.structures.frames
            write_text_atomic(self.out_dir / "run.pvd", run_pvd_text(parts))
        load = _applied_load(sim)
        energy = sim.energy()
        self.rows.append({
            "time": sim.state.time, "step": sim.state.step, "broken_bond_count": int(np.count_nonzero(state)),
            "kinetic_energy": energy.kinetic, "elastic_energy": energy.axial + energy.bending,
            "load_fx": load[0], "load_fy": load[1], "load_fz": load[2],
            "max_deflection": float(np.abs(u[:, 2]).max()) if len(u) else 0.0, "wall_s": self.wall_offset + wall_s,
        })
        buf = io.StringIO()
        writer = csv.DictWriter(buf, HISTORY_FIELDS)
        writer.writeheader()
        writer.writerows(self.rows)
        write_text_atomic(self.out_dir / "history.csv", buf.getvalue())

    def summary(self, wall_s: float, status: str, message: str = "", final: bool = False) -> dict:
        sim = self.sim
        out = sim.summary()
        out["structures"] = self.load_summary(final or status != "running")
        for facts in sim.structures.host["facts"]:  # what the model made of each (the model info's own list)
            out["structures"].setdefault(facts["name"], {})["model"] = {k: v for k, v in facts.items() if k != "name"}
        out.update(self.dynamic_summary(wall_s))
        if final or status != "running":
            out.update(self.crack_summary())
        steps = sim.state.step - self.step0  # rates of this segment (a restart does not count earlier steps)
        out.update({
            "status": status, "message": message, "wall_s": wall_s,
            "steps_per_s": steps / wall_s if wall_s > 0 else None,
            "particle_steps_per_s": steps * sim.model.particle_count / wall_s if wall_s > 0 else None,
            "bond_updates_per_s": steps * sim.model.bond_count / wall_s if wall_s > 0 else None,
            "frames": len(self.rows),
            "wall_s_total": self.wall_offset + wall_s,
            "code_version": self.provenance.get("code_version"),
            "segments": self.segments,
            "provenance": self.provenance,
            "checkpoints": self.checkpoints,
            "output_format": sim.case.run.output_format,
        })
        if self.step0:
            out["restarted_at_step"] = self.step0
        other = sum(self.phase_s.values())
        out["phases"] = {"stepping_s": max(wall_s - other, 0.0), "output_s": self.phase_s["output"],
                         "checkpoint_s": self.phase_s["checkpoint"]}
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


def _frame_writer(out_dir: Path, output_format: str) -> PvdWriter:
    return VtkHdfSeriesWriter(out_dir, "particles") if output_format == "vtkhdf" else PvdWriter(out_dir, "particles")


def _resume_outputs(rec: Recorder, resume: dict) -> None:
    """Continue the outputs of the run a checkpoint came from: history rows, and the frames already
    written (copied when the restart writes into another directory; dropped if they are gone)."""
    import shutil

    rec.rows = [dict(r) for r in resume.get("history", [])]
    for name, rows in (resume.get("rows") or {}).items():
        if name in rec.RESUMABLE_ROWS and hasattr(rec, name):
            setattr(rec, name, rows)
    rec.wall_offset = float(resume.get("wall_s_total", 0.0))
    # checkpoints written before segments were recorded: the earlier part's code is unknown
    rec.segments = [dict(seg) for seg in resume.get("segments", [{"from_step": 0, "from_time": 0.0, "code_version": None}])]
    src = Path(resume.get("run_dir", rec.out_dir))
    for writer, key in ((rec.pvd, "frames"), (rec.structures, "structure_frames")):
        frames = [(float(t), rel) for t, rel in resume.get(key, [])]
        if key == "frames" and resume.get("output_format", "vtu") != rec.sim.case.run.output_format:
            frames = []  # a different frame format starts a new series
        kept = []
        for t, rel in frames:
            dst = rec.out_dir / rel
            if not dst.exists() and (src / rel).exists():
                dst.parent.mkdir(parents=True, exist_ok=True)
                shutil.copy2(src / rel, dst)
            if not dst.exists():
                break  # keep a contiguous prefix: frame k must be file k
            kept.append((t, rel))
        writer.frames = kept


def run_case(case: Case, out_dir: Path, device: str | None = None, console=None, progress: bool = True,
             restart: str | Path | None = None, restart_overrides=None, crack_map: bool = True) -> dict:
    """Run a case to its duration, writing outputs into out_dir; returns the summary.

    `restart`: a checkpoint file (or a run directory: its latest checkpoint) to continue from; the
    case then comes from the checkpoint and `case` is ignored (`restart_overrides` may change run.*).
    SIGINT/SIGTERM end the current chunk, then write a checkpoint and the outputs (status "interrupted")."""
    from rich.console import Console
    from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn

    from .interrupt import GracefulStop
    from .io.checkpoint import Checkpointer, find_checkpoint, list_checkpoints, read_checkpoint, restore_simulation
    from .provenance import collect, utc_now

    console = console or Console(stderr=True)
    started = utc_now()
    t0 = time.perf_counter()
    resume, restarted_from = None, None
    if restart is not None:
        ckpt = read_checkpoint(find_checkpoint(restart))
        sim = restore_simulation(ckpt, device=device, run_overrides=restart_overrides)
        case, resume, restarted_from = sim.case, ckpt.run, str(ckpt.path)
        console.print(f"[bold]rmib[/] restart from {ckpt.path} at t = {sim.state.time:.6g} s (step {sim.state.step})")
    else:
        # Meshing and (on a mesh not yet in the cache) the calibration's solves come first: seconds here, minutes
        # on a sheet of a few hundred thousand particles; a spinner on a terminal says what it waits for.
        with console.status("meshing and calibrating (a new mesh once, then cached)"):
            sim = Simulation(case, device=device)
    stats = sim.mesh.stats()
    console.print(f"[bold]rmib[/] case '{case.name}' on {sim.device}: {stats.node_count} particles, "
                  f"{stats.bond_count} bonds, {stats.triangle_count} triangles")
    console.print(stats.format())
    tb = sim.dt_bound
    console.print(f"critical time step (Gershgorin): {tb.critical:.3e} s (in-plane {tb.in_plane:.3e}, "
                  f"bending {tb.bending:.3e}); dt = {sim.dt:.3e} s")
    if "thickness" in sim.model.info:
        t = sim.model.info["thickness"]
        within = "thickness_variation" in sim.model.info or case.ice.thickness_map is not None
        what = "ice thickness (varying within the sheet)" if within else "floe thickness"
        console.print(f"{what}: {t['min']:.3g}-{t['max']:.3g} m, area-weighted mean {t['mean_area_weighted']:.3g} m")
    if "brine" in sim.model.info:
        b = sim.model.info["brine"]
        console.print(f"flexural strength from the brine: nu_b = {b['volume']:.4f} -> sigma_f = "
                      f"{b['flexural_strength'] / 1e6:.3f} MPa (Timco & O'Brien 1994)")
    for line in describe_waves(sim.model.info):
        console.print(line)
    for k, name in enumerate(sim.structure_names):
        labels, part = sim.structures.panel_slice(k)
        if labels:
            area = sim.structures.host["panels"]["area"][part]
            console.print(f"panels on {name}: {len(labels)}, areas {area.min():.3g}-{area.max():.3g} m2",
                          highlight=False)
    if "factors" in sim.model.info:
        console.print("calibration factors: " + ", ".join(f"{k} = {v:.4f}" for k, v in sim.model.info["factors"].items()))
    rec = Recorder(out_dir, sim, resume=resume, provenance=collect(sim, started, restarted_from))
    setup_s = time.perf_counter() - t0
    sim.model.info["setup_s"] = setup_s
    total_steps = int(round(case.run.duration / sim.dt))
    load_steps = max(1, int(round(case.run.load_interval / sim.dt)))
    frame_steps = max(1, int(round(case.run.output_interval / sim.dt)))
    # Checkpoints by simulated time fall on load rows, so the row averages never straddle a restart.
    ckpt_writer = Checkpointer(out_dir, case.run, sim.dt, align_steps=load_steps)
    status, message, hard_stop = "completed", "", False
    t_run = time.perf_counter()

    def checkpoint(wall: float) -> None:
        t0 = time.perf_counter()
        path = ckpt_writer.write(sim, rec.run_state(wall), wall)
        rec.phase_s["checkpoint"] += time.perf_counter() - t0
        rec.checkpoints = [str(p.relative_to(rec.out_dir)) for p in list_checkpoints(ckpt_writer.dir)]
        console.print(f"checkpoint {path} (t = {sim.state.time:.6g} s)", highlight=False)

    if resume is None:
        rec.frame(0.0)
        rec.dynamic()
    with GracefulStop() as stop, Progress(
            TextColumn("t = {task.fields[t]:.3f} s"), BarColumn(), TextColumn("{task.fields[rate]:.0f} steps/s"),
            TimeRemainingColumn(), console=console, disable=not progress) as bar:
        task = bar.add_task("run", total=total_steps, t=sim.state.time, rate=0.0)
        try:
            # step of the last load row (a restart may start mid-interval: the interval's sums are in the State)
            last_load = int((resume or {}).get("last_load_step", sim.state.step - sim.state.step % load_steps))
            rec.last_load_step = last_load
            while sim.state.step < total_steps:
                # Step to the next load row, frame, checkpoint or the end, whichever comes first.
                now = sim.state.step
                to_ckpt = ckpt_writer.steps_to_next(now) or total_steps - now
                chunk = min(load_steps - now % load_steps, frame_steps - now % frame_steps, total_steps - now,
                            to_ckpt)
                sim.step(chunk)
                sim.check_stable()
                if sim.state.step % load_steps == 0 or sim.state.step == total_steps:
                    rec.loads(sim.state.step - last_load)
                    last_load = rec.last_load_step = sim.state.step
                wall = time.perf_counter() - t_run
                bar.update(task, completed=sim.state.step, t=sim.state.time,
                           rate=(sim.state.step - rec.step0) / max(wall, 1e-9))
                if sim.state.step % frame_steps == 0 or sim.state.step == total_steps:
                    rec.frame(wall)
                    rec.dynamic()
                    rec.write_loads()
                    rec.summary(wall, "running")
                    if progress and not console.is_terminal:  # a log file: one plain line per frame
                        rate = (sim.state.step - rec.step0) / max(wall, 1e-9)
                        eta = (total_steps - sim.state.step) / max(rate, 1e-9)
                        console.print(f"t = {sim.state.time:.3f} s of {case.run.duration:g} s, step {sim.state.step:,}, "
                                      f"{rate:.0f} steps/s, {sim.broken_bond_count:,} broken bonds, "
                                      f"ETA {int(eta // 3600)}:{int(eta % 3600 // 60):02d}:{int(eta % 60):02d}", highlight=False)
                if stop.requested:
                    status, message = "interrupted", f"stopped by {stop.signal_name}"
                    break
                if sim.state.step < total_steps and ckpt_writer.due(sim.state.step, wall):
                    checkpoint(wall)
        except InstabilityError as exc:
            status, message = "unstable", str(exc)
        except KeyboardInterrupt:  # a second signal (or Ctrl-C outside the main thread): stop now
            status, message, hard_stop = "interrupted", "stopped by the user", True
        wall = time.perf_counter() - t_run
        rec.write_loads()
        if status == "interrupted" and not hard_stop:
            if not rec.rows or rec.rows[-1]["step"] != sim.state.step:
                rec.frame(wall)
                rec.dynamic()
            checkpoint(wall)
        elif status == "completed" and ckpt_writer.enabled:
            checkpoint(wall)  # the end state, so a run can be extended (--restart ... --set run.duration=)
    summary = rec.summary(wall, status, message, final=True)
    rec.pvd.close()
    if crack_map and rec.rows:
        try:
            from .io.plots import plot_crack_map

            plot_crack_map(rec.out_dir, rec.out_dir / "crack_map.png")
        except Exception as exc:  # noqa: BLE001 - a figure must never cost the run its outputs
            console.print(f"[yellow]warning:[/] crack map not drawn: {exc}")
    return summary


__all__ = ["run_case", "Recorder"]
