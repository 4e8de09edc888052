"""Candidate updates overlapped with stepping (contact.overlap_updates) against serial updates, from a checkpoint.

    python benchmarks/bench_overlap.py CHECKPOINT [--duration 0.5] [--chunk STEPS] [--mode both|serial|overlap]
                                       [--rate 8e4] [--dt 1e-5] [--json OUT.json]

Each mode restarts the checkpoint (the overlap keys are restart keys) and steps `duration` of ice in calls of
`chunk` steps (default: the case's run.load_interval, the runner's calls between load rows). It reports what
decides the gain on a GPU, where the device steps while the host repairs:
- the updates each mode made (repairs, rebuilds, flips) and their host time;
- per overlapped update, the host time of the repair and the ice time the device could step meanwhile
  (until the old candidates' margin ran out, STALE_NOW, or the step call ended). At `rate` steps/s and time
  step `dt` that ice time is `ice / dt / rate` seconds of device work, so the hidden part of an update is
  min(host time, that) and the rest is exposed ("at_rate"; the margin is a distance, so its ice time does not
  depend on the time step the checkpoint ran at);
- the ice-ice contacts the candidates missed at every call's end (brute force), and a sha256 of the state
  at the end (on the CPU the two modes give the same state when no contact is missed: a candidate out of
  contact adds no force and keeps no slip, and the pairs are summed in sorted order).
On the CPU the replay returns before the host works, so the wall times here are not the GPU's overlap.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import platform
import time
from pathlib import Path


def run_mode(checkpoint: str, overlap: bool, duration: float, chunk: int | None = None, device: str = "cpu") -> dict:
    import numpy as np

    from rmib.dynamic.stats import missed_contacts
    from rmib.io.checkpoint import restore_simulation

    sim = restore_simulation(checkpoint, device=device, run_overrides={"contact.overlap_updates": overlap})
    log = []
    if overlap:  # per update: the repair's host time and the blocks the device stepped meanwhile
        finder, graph = sim.finder, sim.graph
        compute, finish = finder.compute_update, graph.finish

        def timed_compute(model, job):
            job = compute(model, job)
            log.append({"host_s": (job.begin_s + job.host_s) if job is not None else None,
                        "flips": int(job.repair.flips) if job is not None else 0})
            return job

        def counted_finish(state, dt):
            done = finish(state, dt)
            if log and "blocks" not in log[-1]:
                log[-1]["blocks"] = done
                log[-1]["stopped"] = finder.read_level(sim.candidates) >= 2
            return done

        finder.compute_update, graph.finish = timed_compute, counted_finish
    st = sim.candidates.stats
    keys = ("repair_count", "rebuild_count", "flip_count", "fallback_count", "overlap_count", "overlap_blocks",
            "overlap_stops", "check_count")
    before = {k: st[k] for k in keys}
    wall0 = (st["repair_wall_s"], st["rebuild_wall_s"])
    steps = int(round(duration / sim.dt))
    chunk = chunk or max(1, int(round(sim.case.run.load_interval / sim.dt)))
    missed, wall = 0, 0.0
    while steps > 0:
        n = min(chunk, steps)
        t0 = time.perf_counter()
        sim.step(n)
        sim.state.particle_u.numpy()  # the device's work is done
        wall += time.perf_counter() - t0
        steps -= n
        missed += missed_contacts(sim.model, sim.state, sim.candidates)
    st = sim.candidates.stats
    state = sim.state.numpy()
    digest = hashlib.sha256(b"".join(np.ascontiguousarray(v).tobytes() for k, v in sorted(state.items())
                                     if isinstance(v, np.ndarray))).hexdigest()
    return {"overlap": overlap, "device": device, "t_start_s": float(sim.state.time) - duration, "duration_s": duration,
            "chunk_steps": chunk, "dt": sim.dt, "steps": int(round(duration / sim.dt)), "wall_s": wall, "missed_contacts": int(missed), "state_sha256": digest,
            "broken_bonds": sim.broken_bond_count, "particles": sim.model.particle_count,
            **{k: int(st[k] - before[k]) for k in keys},
            "repair_wall_s": st["repair_wall_s"] - wall0[0], "rebuild_wall_s": st["rebuild_wall_s"] - wall0[1],
            "updates": log}


def at_rate(run: dict, rate: float, dt: float) -> dict:
    """The overlapped updates' host time hidden behind, and exposed beyond, the device's stepping at `rate`
    steps/s of time step `dt` [s]."""
    hidden = exposed = 0.0
    for u in run["updates"]:
        device_s = u.get("blocks", 0) * 10 * run["dt"] / dt / rate  # a block is 10 steps
        hidden += min(u["host_s"] or 0.0, device_s)
        exposed += max((u["host_s"] or 0.0) - device_s, 0.0)
    total = hidden + exposed
    return {"steps_per_s": rate, "dt": dt, "hidden_s": hidden, "exposed_s": exposed,
            "hidden_fraction": hidden / total if total else None}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("checkpoint")
    ap.add_argument("--duration", type=float, default=0.5)
    ap.add_argument("--chunk", type=int, default=None)
    ap.add_argument("--rate", type=float, default=8e4, help="device steps/s to project the hidden host time at")
    ap.add_argument("--dt", type=float, default=1e-5, help="time step of that projection [s]")
    ap.add_argument("--mode", choices=("both", "serial", "overlap"), default="both")
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args()
    modes = {"both": (False, True), "serial": (False,), "overlap": (True,)}[args.mode]
    out = {"machine": platform.processor() or platform.machine(), "checkpoint": Path(args.checkpoint).name,
           "runs": [run_mode(args.checkpoint, m, args.duration, args.chunk) for m in modes]}
    for r in out["runs"]:
        if r["updates"]:
            r["at_rate"] = at_rate(r, args.rate, args.dt)
    for r in out["runs"]:
        ups = r["updates"]
        print(f"{'overlap' if r['overlap'] else 'serial '}: {r['repair_count']} repairs, {r['rebuild_count']} rebuilds, "
              f"{r['flip_count']} flips, host {r['repair_wall_s'] + r['rebuild_wall_s']:.2f} s, "
              f"missed {r['missed_contacts']}, sha {r['state_sha256'][:12]}, wall {r['wall_s']:.0f} s", flush=True)
        if ups:
            blocks = sorted(u.get("blocks", 0) for u in ups)
            a = r["at_rate"]
            print(f"  overlapped: {len(ups)}, blocks meanwhile median {blocks[len(blocks) // 2]}, min {blocks[0]}, "
                  f"stopped by the margin {sum(bool(u.get('stopped')) for u in ups)}; at {a['steps_per_s']:.3g} "
                  f"steps/s, dt = {a['dt']:g} s: {a['hidden_s']:.2f} s of host time hidden, {a['exposed_s']:.2f} s "
                  f"exposed")
    if args.json:
        args.json.write_text(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
