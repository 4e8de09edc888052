"""Throughput of the full rmib step (normals + bonds + failure + water + integration).

Prints and records particle-steps/s and bond-updates/s (bonds x steps / wall) with the machine, device
and problem size, and (with --with-lammps) runs the LAMMPS BPM peer on the same machine in the same
invocation. Results go to benchmarks/results.json and benchmarks/RESULTS.md.

    python benchmarks/bench_step.py [--device cpu] [--sizes plate thesis large] [--with-lammps]
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent

# name -> (description, case overrides, measured steps)
SIZES = {
    "plate": ("LAMMPS-equivalent plate: regular lattice 129.5 x 111.7 m at 1 m (16.9k particles)", "lattice", 2000),
    "thesis": ("thesis sheet: 150 x 300 m CDT at 1.8 m, Lloyd (17k particles, 50k bonds)",
               ["mesh.width=150", "mesh.height=300", "mesh.origin=[0,0]", "mesh.refine=[]", "mesh.spacing=1.8"], 2000),
    "large": ("large sheet: 150 x 300 m CDT at 0.52 m (200k particles)",
              ["mesh.width=150", "mesh.height=300", "mesh.origin=[0,0]", "mesh.refine=[]", "mesh.spacing=0.52"], 200),
}
COMMON = ["load=[{shape='disk', center=[75.0, 150.0], radius=2.0, force=[0.0, 0.0, -3.0e4], ramp_time=0.1}]",
          "run.duration=1.0"]


def machine() -> dict:
    cpu = next((line.split(":", 1)[1].strip() for line in open("/proc/cpuinfo") if line.startswith("model name")),
               platform.processor()) if os.path.exists("/proc/cpuinfo") else platform.processor()
    return {"cpu_model": cpu, "cpu_count": os.cpu_count(), "platform": platform.platform(),
            "python": platform.python_version()}


def build(name: str, device: str):
    from rmib.config import load_case
    from rmib.mesh import regular_triangular_lattice
    from rmib.simulation import Simulation

    desc, overrides, steps = SIZES[name]
    if overrides == "lattice":
        # Same lattice as the LAMMPS input: 130 rows at 1 m spacing, top 3 rows held.
        mesh = regular_triangular_lattice(129.5, 111.71, 1.0)
        case = load_case("default", COMMON + [
            "mesh.width=129.5", "mesh.height=111.71", "mesh.origin=[0,0]", "mesh.refine=[]", "mesh.spacing=1.0",
            "load=[{shape='disk', center=[64.75, 10.0], radius=3.0, force=[0.0, 0.0, -3.0e4], ramp_time=0.1}]",
            "hold=[{shape='box', min=[-1e9, 109.0], max=[1e9, 1e9]}]"])
        return Simulation(case, device=device, mesh=mesh), desc, steps
    return Simulation("default", device=device, overrides=COMMON + overrides), desc, steps


def bench(name: str, device: str) -> dict:
    import warp as wp

    sim, desc, steps = build(name, device)
    sim.step(20)  # compile/load kernels, touch memory
    wp.synchronize_device(sim.device)
    t0 = time.perf_counter()
    sim.step(steps)
    wp.synchronize_device(sim.device)
    wall = time.perf_counter() - t0
    n, b = sim.model.particle_count, sim.model.bond_count
    return {"size": name, "description": desc, "device": sim.device, "particles": n, "bonds": b, "steps": steps,
            "wall_s": wall, "ms_per_step": 1e3 * wall / steps, "particle_steps_per_s": n * steps / wall,
            "bond_updates_per_s": b * steps / wall, "broken_bonds": sim.broken_bond_count, "dt": sim.dt}


def breakdown(name: str, device: str, repeat: int = 200) -> dict:
    """Wall time of each pass of the step on its own [ms] (launch overhead included), to show where it goes."""
    import warp as wp

    from rmib.forces import bonds
    from rmib.forces.contacts import eval_ice_contact_forces
    from rmib.sim.fpenv import flushed_denormals
    from rmib.solvers.integrate import integrate_with_environment

    sim, _, _ = build(name, device)
    sim.step(20)
    m, s, dt = sim.model, sim.state, sim.dt

    passes = {"normals + moment virial": lambda: bonds.eval_lmn_normals(m, s),
              "bending-stress smoothing": lambda: bonds.eval_bending_stress(m, s),
              # the step launches these two as one (eval_bond_forces with the candidates); timed apart here
              "static bonds (forces, failure)": lambda: bonds.eval_bond_forces(m, s, dt),
              "ice-ice contacts": lambda: eval_ice_contact_forces(m, s, sim.candidates, dt),
              # one kernel since session 4 (was environment 0.128 + integration 0.081 ms);
              # dt = 0: the state stays put while timing
              "environment + integration": lambda: integrate_with_environment(m, s, 0.0)}
    out = {}
    with flushed_denormals():  # as Simulation.step runs the kernels (a sheet at rest has denormals)
        for label, fn in passes.items():
            fn()
            wp.synchronize_device(sim.device)
            best = float("inf")
            for _ in range(5):  # best of 5: the least disturbed by other load on the machine
                t0 = time.perf_counter()
                for _ in range(repeat // 5):
                    fn()
                wp.synchronize_device(sim.device)
                best = min(best, (time.perf_counter() - t0) / (repeat // 5))
            out[label] = 1e3 * best
    return out


def run_lammps() -> dict | None:
    """bpm/spring (the target peer) at 10,000 steps; bpm/rotational (BPM with bending, the physics closest
    to rmib's) at 2,000 steps, as it is ~6x slower. Both with the same input, one rank, one thread."""
    runs = [(["spring", "spring_elastic"], 10000, "lammps_results.json"), (["rot"], 2000, "lammps_rot_results.json")]
    merged = None
    for variants, nstep, name in runs:
        out = HERE / "peers" / name
        cmd = [sys.executable, str(HERE / "peers" / "run_lammps.py"), "--variants", *variants, "--nstep", str(nstep),
               "--out", str(out)]
        if subprocess.run(cmd).returncode != 0:
            return merged
        doc = json.loads(out.read_text())
        if merged is None:
            merged = doc
        else:
            merged["variants"].update(doc["variants"])
    return merged


def write_results(results: list[dict], lammps: dict | None, passes: dict | None = None) -> None:
    from rmib.io import write_json_atomic, write_text_atomic

    stamp = datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")
    data = {"date_utc": stamp, "machine": machine(), "rmib": results, "lammps": lammps, "plate_passes_ms": passes}
    write_json_atomic(HERE / "results.json", data)
    m = data["machine"]
    lines = ["# Benchmark results", "",
             f"Measured {stamp} by `python benchmarks/bench_step.py --with-lammps` on {m['cpu_model']} "
             f"({m['cpu_count']} cores), {m['platform']}, Python {m['python']}. Warp's CPU backend runs a kernel on one "
             "thread; LAMMPS ran 1 MPI rank x 1 OpenMP thread, in the same invocation.", "",
             "Full rmib step = LMN normals + bonds (axial, two tangent-plane springs, failure, broken-bond friction)"
             " + gravity/buoyancy/drag/loads + integration, float32, stepped as `Simulation.step` does (10-step "
             "graphs replayed, run.graph = true).", "",
             "| problem | device | particles | bonds | steps | ms/step | particle-steps/s | bond-updates/s |",
             "|---|---|---:|---:|---:|---:|---:|---:|"]
    for r in results:
        lines.append(f"| {r['description']} | {r['device']} | {r['particles']:,} | {r['bonds']:,} | {r['steps']} | "
                     f"{r['ms_per_step']:.3f} | {r['particle_steps_per_s']:.3g} | {r['bond_updates_per_s']:.3g} |")
    if passes:
        lines += ["", "Where the plate's step goes (each pass timed on its own, best of 5, launch overhead included):", "",
                  "| pass | ms |", "|---|---:|"] + [f"| {k} | {v:.3f} |" for k, v in passes.items()]
    if lammps:
        lines += ["", "LAMMPS BPM on the same plate (16,900 particles, 50,181 bonds at start; 2D, `enforce2d`):", "",
                  "| variant | steps | loop time (s) | bond-updates/s | particle-steps/s |", "|---|---:|---:|---:|---:|"]
        for name, v in lammps["variants"].items():
            lines.append(f"| {name} ({v['bond_style']}) | {v['steps']} | {v['loop_time_s']:.2f} | "
                         f"{v['bond_updates_per_s']:.3g} | {v['particle_steps_per_s']:.3g} |")
        plate = next((r for r in results if r["size"] == "plate"), None)
        if plate:
            lines += [""]
            for name, v in lammps["variants"].items():
                ratio = plate["bond_updates_per_s"] / v["bond_updates_per_s"]
                lines.append(f"- rmib plate / LAMMPS {name}: **{ratio:.2f}x** bond-updates/s")
    # Keep the sections other benchmarks wrote ("## ..." headings, e.g. bench_delaunay.py's "Dynamic bonds").
    old = (HERE / "RESULTS.md").read_text() if (HERE / "RESULTS.md").exists() else ""
    kept = old[old.index("\n## ") + 1:] if "\n## " in old else ""
    write_text_atomic(HERE / "RESULTS.md", "\n".join(lines) + "\n" + ("\n" + kept if kept else ""))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--sizes", nargs="+", default=list(SIZES), choices=list(SIZES))
    ap.add_argument("--with-lammps", action="store_true")
    args = ap.parse_args()
    results = []
    for name in args.sizes:
        r = bench(name, args.device)
        print(f"{name:7s} {r['device']:6s} n={r['particles']:>8,} b={r['bonds']:>9,} {r['ms_per_step']:8.3f} ms/step "
              f"{r['particle_steps_per_s']:.3g} particle-steps/s {r['bond_updates_per_s']:.3g} bond-updates/s", flush=True)
        results.append(r)
    passes = breakdown("plate", args.device) if "plate" in args.sizes else None
    lammps = run_lammps() if args.with_lammps else None
    write_results(results, lammps, passes)


if __name__ == "__main__":
    main()
