"""How often a run updates its contact candidates on the host, from the counters its checkpoints keep.

    python benchmarks/host_work_rates.py RUN_DIR_OR_CHECKPOINT ... [BASE,RUN_DIR ...] [--duration 70] [--tail 10] [--out JSON]

Every checkpoint stores the candidate counters (rebuilds, flip repairs, fallbacks, checks; see
Simulation.CANDIDATE_COUNTERS) at its time, so the checkpoints of one run (or of a run and its restarts)
give the updates per interval of simulated time. These counts are the device-independent part of the
candidate host work: benchmarks/gpu.py times one repair and one rebuild on the machine it runs on and
multiplies (`sphere_bow_70s_host`). Counts past the last checkpoint, up to --duration, are extrapolated at
the mean rate of the last --tail seconds measured; the JSON says how much of the total that is.
BASE,RUN_DIR: the part after checkpoint BASE rerun (RUN_DIR restarted from BASE, e.g. with newer code)
replaces the rows after BASE's time (`collect`).
Default output: benchmarks/results/sphere_bow-host-work.json.
"""

from __future__ import annotations

import argparse
import platform
import sys
import time
from pathlib import Path

import h5py

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "src"))

def checkpoint_counters(path: Path) -> dict:
    from rmib.simulation import Simulation  # the order of a checkpoint's extra/candidates/stats

    with h5py.File(path, "r") as f:
        values = f["extra/candidates/stats"][()].tolist()
        row = {"time": float(f["state/clock"][0]), **dict(zip(Simulation.CANDIDATE_COUNTERS, values))}
        row["dt"] = float(f.attrs["dt"])
    return row


CUMULATIVE = ("repair_count", "rebuild_count", "fallback_count", "flip_count", "check_count", "bytes_moved")
"Counters that add up over a run (max_count does not): the ones a segment's rebase shifts."


def _run_rows(paths: list[Path]) -> list[dict]:
    files = []
    for src in paths:
        files += sorted(src.glob("checkpoints/checkpoint_*.h5")) if src.is_dir() else [src]
    rows = {}
    for p in files:
        row = checkpoint_counters(p)
        rows[round(row["time"], 3)] = row  # a restart's first checkpoint repeats the last one's time
    return [rows[t] for t in sorted(rows)]


def collect(sources: list[str]) -> list[dict]:
    """The checkpoints' counters in time order. Plain sources (run directories or checkpoint files) are
    one run. A comma-joined source "BASE,RUN..." is a segment: a run restarted from checkpoint BASE (say
    with newer code) that replaces everything after BASE's time, its counters shifted to continue from
    where the rows so far stood at that time (so the rows read as one run made of the segments)."""
    plain = [Path(s) for s in sources if "," not in s]
    rows = _run_rows(plain) if plain else []
    for seg in (s for s in sources if "," in s):
        base, *runs = (Path(p) for p in seg.split(","))
        b = _run_rows([base])[0]
        before = [r for r in rows if r["time"] <= b["time"] + 1e-3]
        if rows and (not before or abs(before[-1]["time"] - b["time"]) > 1e-3):
            sys.exit(f"host_work_rates: segment {seg}: no row at its base time {b['time']:.3f} s to continue from")
        at = before[-1] if before else b
        shift = {k: at[k] - b[k] for k in CUMULATIVE}
        later = [r for r in _run_rows(runs) if r["time"] > b["time"] + 1e-3]
        rows = before + [{**r, **{k: r[k] + shift[k] for k in CUMULATIVE}} for r in later]
    return rows


def rates(rows: list[dict], duration: float, tail: float) -> dict:
    intervals = []
    for a, b in zip(rows, rows[1:]):
        span = b["time"] - a["time"]
        if span <= 0:
            continue
        d = {k: b[k] - a[k] for k in ("repair_count", "rebuild_count", "fallback_count", "flip_count", "check_count")}
        intervals.append({"t0": a["time"], "t1": b["time"], **d})
    last = rows[-1]
    recent = [r for r in intervals if r["t0"] >= last["time"] - tail - 1e-3]  # whole intervals in the tail
    span = sum(r["t1"] - r["t0"] for r in recent)
    kinds = {"repairs": "repair_count", "flips": "flip_count", "rebuilds": "rebuild_count"}
    per_s = {k: sum(r[c] for r in recent) / span for k, c in kinds.items()} if span else None
    rest = max(duration - last["time"], 0.0)
    measured = {k: last[c] for k, c in kinds.items()}
    extra = {k: rest * per_s[k] if per_s else 0.0 for k in kinds}
    total = {k: measured[k] + extra[k] for k in kinds}
    return {"intervals": intervals, "measured": {**measured, "to_s": last["time"]},
            "tail_rates_per_s": {**per_s, "from_s": last["time"] - span, "to_s": last["time"]} if per_s else None,
            f"projected_{duration:g}s": {
                **total, "extrapolated_share_repairs": extra["repairs"] / max(total["repairs"], 1e-300),
                "extrapolated_from_s": last["time"]}}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("sources", nargs="+", help="run directories (their checkpoints/) or checkpoint files, one run; "
                    "BASE,RUN...: a segment restarted from checkpoint BASE (collect)")
    ap.add_argument("--duration", type=float, default=70.0)
    ap.add_argument("--tail", type=float, default=10.0)
    ap.add_argument("--note", default="", help="what the run was (backend, dt, machine), kept in the JSON")
    ap.add_argument("--out", type=Path, default=HERE / "results" / "sphere_bow-host-work.json")
    args = ap.parse_args()
    rows = collect(args.sources)
    if len(rows) < 2:
        sys.exit(f"host_work_rates: need at least two checkpoints of one run, found {len(rows)}")
    result = {"sources": args.sources, "note": args.note, "machine": platform.processor() or platform.machine(),
              "date_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()), "checkpoints": rows,
              **rates(rows, args.duration, args.tail)}
    from rmib.io import write_json_atomic

    write_json_atomic(args.out, result)
    for r in result["intervals"]:
        print(f"{r['t0']:6.2f}-{r['t1']:6.2f} s: {r['repair_count']:5d} repairs, {r['rebuild_count']:3d} rebuilds "
              f"({r['fallback_count']} after a failed repair), {r['flip_count']:6d} flips")
    key = next(k for k in result if k.startswith("projected_"))
    print(f"{key}: {result[key]['repairs']:.0f} repairs, {result[key]['rebuilds']:.0f} rebuilds "
          f"({100 * result[key]['extrapolated_share_repairs']:.0f} % of the repairs extrapolated); wrote {args.out}")


if __name__ == "__main__":
    main()
