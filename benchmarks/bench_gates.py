"""Delaunay-finder gates on a real run: the same checkpoint stepped with each `contact.delaunay_gate`.

    python benchmarks/bench_gates.py CHECKPOINT_OR_RUN_DIR [--steps 1000] [--checks 10]

For each gate ('known', 'static', 'range') the checkpoint is restored, the gate set, and `steps` steps
are run; every steps/checks steps the contacts the candidates missed are counted (k-d tree,
`dynamic.stats.missed_contacts`). Prints repairs, their wall time, the total wall time and the misses,
and writes benchmarks/gates_results.json (append: one entry per checkpoint and machine).
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "src"))


def run_gate(checkpoint: str, gate: str, steps: int, checks: int) -> dict:
    from rmib.dynamic.stats import missed_contacts
    from rmib.io.checkpoint import find_checkpoint, read_checkpoint, restore_simulation

    ckpt = read_checkpoint(find_checkpoint(checkpoint))
    sim = restore_simulation(ckpt, device="cpu", run_overrides=[f"contact.delaunay_gate={gate}"])
    st = sim.candidates.stats
    repairs0, repair_s0, rebuilds0 = st["repair_count"], st["repair_wall_s"], st["rebuild_count"]
    missed, chunk = 0, max(1, steps // checks)
    t0 = time.perf_counter()
    for _ in range(checks):
        sim.step(chunk)
        missed += missed_contacts(sim.model, sim.state, sim.candidates)
    wall = time.perf_counter() - t0
    st = sim.candidates.stats
    return {"gate": gate, "time": float(ckpt.time), "steps": chunk * checks, "particles": sim.model.particle_count,
            "repairs": st["repair_count"] - repairs0, "repair_wall_s": st["repair_wall_s"] - repair_s0,
            "rebuilds": st["rebuild_count"] - rebuilds0, "wall_s": wall, "missed_contacts": missed,
            "checks": checks, "candidates": sim.candidates.pair_count()}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("checkpoint")
    ap.add_argument("--steps", type=int, default=1000)
    ap.add_argument("--checks", type=int, default=10)
    args = ap.parse_args()
    rows = []
    for gate in ("known", "static", "range"):
        r = run_gate(args.checkpoint, gate, args.steps, args.checks)
        rows.append(r)
        print(f"{gate:6s} t = {r['time']:.2f} s  {r['steps']} steps  {r['repairs']:4d} repairs "
              f"({r['repair_wall_s']:.2f} s)  {r['rebuilds']} rebuilds  wall {r['wall_s']:.2f} s  "
              f"missed {r['missed_contacts']} in {r['checks']} checks", flush=True)
    entry = {"checkpoint": str(args.checkpoint), "machine": platform.processor() or platform.machine(),
             "date_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()), "rows": rows}
    from rmib.io import write_json_atomic

    path = HERE / "gates_results.json"
    old = json.loads(path.read_text()) if path.exists() else []
    write_json_atomic(path, old + [entry])  # the appended history survives an interrupted write
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
