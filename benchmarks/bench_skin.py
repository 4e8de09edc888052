"""The contact skin against the Delaunay finder's host work, from a checkpoint.

    python benchmarks/bench_skin.py CHECKPOINT --skin 0.15 [--skin 0.225 ...] [--duration 2]
        [--no-keep-candidates] [--json OUT]

For each skin (`contact.skin` [m], changed at the restart, which selects the candidates afresh where the
checkpoint's skin differs or is not stored): the run goes on for `--duration` s of ice, and the script
reports the repairs, the rebuilds, the flips, the full passes over every tetrahedron (one per attempted sub-step), the candidate
updates' host time, the most candidate pairs, the contacts the candidates missed after each load row and
a sha256 of the end state. The skin is a search margin, so the physics is the same (the state hash is the
check). Numbers in benchmarks/RESULTS.md ("Session 11", "Session 12").
"""

from __future__ import annotations

import argparse
import platform
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "src"))

COUNTERS = ("repair_count", "rebuild_count", "flip_count", "repair_wall_s", "rebuild_wall_s")


def run_skin(checkpoint: str, skin: float, duration: float, keep_candidates: bool = True) -> dict:
    from rmib.dynamic.flips import FlipTriangulation
    from rmib.dynamic.stats import missed_contacts
    from rmib.io.checkpoint import restore_simulation

    sim = restore_simulation(checkpoint, device="cpu", run_overrides={"contact.skin": skin})
    sim.finder.keep_candidates = keep_candidates
    passes = [0]
    scan = FlipTriangulation.scan

    def counted(self, *args, **kwargs):
        passes[0] += not kwargs.get("only_new", False)
        return scan(self, *args, **kwargs)

    FlipTriangulation.scan = counted
    try:
        before = {k: sim.candidates.stats[k] for k in COUNTERS}
        t0 = time.perf_counter()
        missed, steps = 0, int(round(duration / sim.dt))
        chunk = max(1, int(round(sim.case.run.load_interval / sim.dt)))
        while steps > 0:  # in load rows, checking the candidates the device steps with after each
            sim.step(min(chunk, steps))
            steps -= chunk
            missed += missed_contacts(sim.model, sim.state, sim.candidates)
        sim.settle()
        wall = time.perf_counter() - t0
    finally:
        FlipTriangulation.scan = scan
    st = sim.candidates.stats
    return {"skin": skin, "keep_candidates": keep_candidates, "duration_s": duration,
            "t_start_s": float(sim.state.time) - duration,
            **{k: st[k] - before[k] for k in COUNTERS}, "full_passes": passes[0],
            "max_candidates": int(st["max_count"]), "wall_s": wall,
            "broken_bonds": int((sim.state.bond_state.numpy() != 0).sum()), "missed_contacts": int(missed),
            "state_sha256": sim.state.sha256(),
            "particles": int(sim.model.particle_count), "dt": float(sim.dt)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("checkpoint")
    ap.add_argument("--skin", type=float, action="append", required=True)
    ap.add_argument("--duration", type=float, default=2.0)
    ap.add_argument("--no-keep-candidates", action="store_true",
                    help="a repair selects its candidates afresh (DelaunayFinder.keep_candidates = False)")
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args()
    import warp as wp

    wp.config.quiet = True
    rows = []
    for skin in args.skin:
        row = run_skin(args.checkpoint, skin, args.duration, not args.no_keep_candidates)
        rows.append(row)
        print(f"skin {skin:.4g} m: {row['repair_count']} repairs, {row['rebuild_count']} rebuilds, "
              f"{row['flip_count']} flips, {row['full_passes']} full passes, host "
              f"{row['repair_wall_s'] + row['rebuild_wall_s']:.2f} s, at most {row['max_candidates']} candidates, "
              f"{row['broken_bonds']} broken bonds, {row['missed_contacts']} missed, sha {row['state_sha256'][:12]}, "
              f"wall {row['wall_s']:.0f} s", flush=True)
    if args.json:
        from rmib.io import write_json_atomic

        write_json_atomic(args.json, {"machine": platform.processor() or platform.machine(),
                                      "date_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
                                      "checkpoint": args.checkpoint, "runs": rows})


if __name__ == "__main__":
    main()
