"""Flip repairs of the Delaunay finder at a checkpoint: where a repair's time goes, and gpu.py's fit.

    python benchmarks/bench_repair.py CHECKPOINT [--steps 200 2000] [--repeats 3] [--out JSON]

From CHECKPOINT (dt = 1e-5 s): the finder's complex is made, the run is stepped on by each of `--steps`
in turn (200, then 2,000 more), and each time the repair of that complex to the new positions is timed `repeats` times on copies of the same complex (best
of them), split into the flip kernels (flip_kernels.py) and the passes over every tetrahedron (scan).
Then benchmarks/gpu.py's `host_update_costs` at the checkpoint: a repair after one block, one after 2,000
steps, a full rebuild, and the fixed + per-flip fit. Numbers in benchmarks/RESULTS.md ("Session 9").
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "src"))
sys.path.insert(0, str(HERE))


def timed_repair(points, tets, n, target, radius, extra, repeats: int) -> dict:
    """Best of `repeats` repairs of the same complex, with its time in the flip kernels and in the scans."""
    from rmib.dynamic.flips import FlipTriangulation

    spent = {"loop": 0.0, "scan": 0.0}

    def timing(name, fn):
        def wrapped(*a, **k):
            t0 = time.perf_counter()
            out = fn(*a, **k)
            spent[name] += time.perf_counter() - t0
            return out
        return wrapped

    best = None
    for _ in range(repeats):
        ft = FlipTriangulation(points, tets, n)
        ft.scan()  # compiled and warm
        ft._run_loop, ft.scan = timing("loop", ft._run_loop), timing("scan", ft.scan)
        spent.update(loop=0.0, scan=0.0)
        t0 = time.perf_counter()
        res = ft.repair(target, radius=radius, store_extra=extra)
        row = {"wall_s": time.perf_counter() - t0, "flip_kernels_s": spent["loop"], "scans_s": spent["scan"],
               "ok": res.ok, "flips": res.flips, "untangle_flips": res.untangle_flips, "sub_steps": res.steps}
        if best is None or row["wall_s"] < best["wall_s"]:
            best = row
    return best


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("checkpoint", type=Path)
    ap.add_argument("--steps", type=int, nargs="+", default=[200, 2000])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args()
    import warp as wp

    wp.config.quiet = True
    import gpu
    from rmib.dynamic.candidates import host_positions
    from rmib.io.checkpoint import restore_simulation

    sim = restore_simulation(args.checkpoint, device="cpu", run_overrides=["run.dt=1e-5"])
    finder = sim.finder
    sim.candidates = finder.update(sim.model, sim.state, sim.candidates)  # makes the flipper
    ft = finder.flipper
    points, tets = ft.points.copy(), ft.finite()[0].copy()
    radius = np.asarray(sim.model.host["contact_radius"], np.float64)
    out = {"checkpoint": str(args.checkpoint), "machine": platform.processor() or platform.machine(),
           "date_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()), "points": len(points),
           "tetrahedra": len(tets), "repairs": []}
    done = 0
    for steps in args.steps:  # each after the ones before
        sim.step(steps)
        done += steps
        target = np.concatenate([host_positions(sim.model, sim.state), finder._far])
        row = timed_repair(points, tets, ft.particle_count, target, radius, 2.0 * finder.skin, args.repeats)
        out["repairs"].append({"after_steps": done, **row})
        print(f"repair after {done} steps: {row['flips']} flips, {1e3 * row['wall_s']:.1f} ms "
              f"(flip kernels {1e3 * row['flip_kernels_s']:.1f} ms, scans {1e3 * row['scans_s']:.1f} ms), "
              f"{row['sub_steps']} sub-steps, ok {row['ok']}")
    sim = restore_simulation(args.checkpoint, device="cpu", run_overrides=["run.dt=1e-5"])
    costs = gpu.host_update_costs(sim)
    out["host_update_costs"] = costs
    print("host_update_costs:", json.dumps(costs))
    if args.out:
        from rmib.io import write_json_atomic

        write_json_atomic(args.out, out)


if __name__ == "__main__":
    main()
