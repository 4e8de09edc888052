"""Candidate updates overlapped with stepping (contact.overlap_updates) against serial updates, from a checkpoint.

    python benchmarks/bench_overlap.py CHECKPOINT [--duration 0.5] [--chunk STEPS]
                                       [--mode all|serial|overlap|margin] [--rate 8e4] [--dt 1e-5] [--json OUT.json]

Each mode restarts the checkpoint (the overlap keys are restart keys) and steps `duration` of ice in calls of
`chunk` steps (default: the case's run.load_interval, the runner's calls between load rows):
- serial: updates in the step loop (the default of contact.overlap_updates = false);
- overlap: computed on the worker thread while the device steps, installed as soon as they are ready;
- margin: the same, but installed only when the old candidates' margin runs out (STALE_NOW) or at the end,
  so the blocks stepped meanwhile measure the margin, in ice time.
It reports what decides the gain on a GPU, where the device steps while the host repairs:
- the updates each mode made (repairs, rebuilds, flips) and their host time;
- per overlapped update, the host time on the worker, that of the install (on the main thread, never
  hidden) and the blocks stepped meanwhile. At `rate` steps/s and time step `dt`
  a margin run's blocks are `blocks x block_steps x dt_run / dt / rate` seconds of device work (the margin is a
  distance: its ice time does not depend on the time step the checkpoint ran at), so an update's hidden part
  is min(host time, that) and the rest is exposed ("at_rate");
- the ice-ice contacts missed at every call's end by the candidates the device steps with (brute force),
  and a sha256 of the state at the end: on the CPU every mode gives the same state when no contact is
  missed (a candidate out of contact adds no force and keeps no slip, and the pairs are summed in sorted
  order).
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from pathlib import Path


def run_mode(checkpoint: str, mode: str, duration: float, chunk: int | None = None, device: str = "cpu") -> dict:
    """mode: 'serial' (updates in the step loop), 'overlap' (contact.overlap_updates: installed as soon as
    ready) or 'margin' (overlapped, installed only when the old candidates' margin runs out)."""
    from rmib.dynamic.stats import missed_contacts
    from rmib.io.checkpoint import restore_simulation

    sim = restore_simulation(checkpoint, device=device, run_overrides={"contact.overlap_updates": mode != "serial"})
    sim.install_when_ready = mode != "margin"
    st = sim.candidates.stats
    keys = ("repair_count", "rebuild_count", "flip_count", "fallback_count", "overlap_count", "overlap_blocks",
            "overlap_waits", "check_count")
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
        missed += missed_contacts(sim.model, sim.state, sim.candidates)  # those the device steps with
    sim.settle()
    st = sim.candidates.stats
    digest = sim.state.sha256()
    return {"mode": mode, "device": device, "t_start_s": float(sim.state.time) - duration, "duration_s": duration,
            "chunk_steps": chunk, "block_steps": sim.CANDIDATE_CHECK_STEPS, "dt": sim.dt,
            "steps": int(round(duration / sim.dt)), "wall_s": wall,
            "missed_contacts": int(missed), "state_sha256": digest,
            "broken_bonds": sim.broken_bond_count, "particles": sim.model.particle_count,
            **{k: int(st[k] - before[k]) for k in keys},
            "repair_wall_s": st["repair_wall_s"] - wall0[0], "rebuild_wall_s": st["rebuild_wall_s"] - wall0[1],
            "updates": sim.overlap_log}


def at_rate(run: dict, rate: float, dt: float) -> dict:
    """The overlapped updates' host time hidden behind, and exposed beyond, the device's stepping at `rate`
    steps/s of time step `dt` [s]."""
    hidden = exposed = 0.0
    for u in run["updates"]:
        device_s = u["blocks"] * run["block_steps"] * run["dt"] / dt / rate
        hidden += min(u["host_s"] or 0.0, device_s)
        exposed += max((u["host_s"] or 0.0) - device_s, 0.0) + u.get("finish_s", 0.0)  # the install: never hidden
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
    ap.add_argument("--mode", choices=("all", "serial", "overlap", "margin"), default="all")
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args()
    modes = ("serial", "overlap", "margin") if args.mode == "all" else (args.mode,)
    out = {"machine": platform.processor() or platform.machine(), "checkpoint": Path(args.checkpoint).name,
           "runs": [run_mode(args.checkpoint, m, args.duration, args.chunk) for m in modes]}
    for r in out["runs"]:
        if r["updates"]:
            r["at_rate"] = at_rate(r, args.rate, args.dt)
    for r in out["runs"]:
        ups = r["updates"]
        print(f"{r['mode']:7s}: {r['repair_count']} repairs, {r['rebuild_count']} rebuilds, "
              f"{r['flip_count']} flips, host {r['repair_wall_s'] + r['rebuild_wall_s']:.2f} s, "
              f"missed {r['missed_contacts']}, sha {r['state_sha256'][:12]}, wall {r['wall_s']:.0f} s", flush=True)
        if ups:
            blocks = sorted(u["blocks"] for u in ups)
            a = r["at_rate"]
            print(f"  overlapped: {len(ups)}, blocks meanwhile median {blocks[len(blocks) // 2]}, min {blocks[0]}, "
                  f"waited for {sum(u['waited'] for u in ups)}; at {a['steps_per_s']:.3g} "
                  f"steps/s, dt = {a['dt']:g} s: {a['hidden_s']:.2f} s of host time hidden, {a['exposed_s']:.2f} s "
                  f"exposed")
    if args.json:
        args.json.write_text(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
