"""Cost of rate-dependent crushing (contact.crushing_rate) on the whole step.

    python benchmarks/bench_crushing_rate.py [--device cpu] [--steps 2000] [--repeats 3]

The `vertical_cylinder` preset's quick variant, its wall 0.05 m clear of the ice, advanced 2 s into the
contact, then timed for --steps steps (best of --repeats) without a rate law and with the lock-in study's
table (docs/cases.md). Prints particle-steps/s with the machine, device and problem size; the numbers are in
benchmarks/RESULTS.md.
"""

from __future__ import annotations

import argparse
import platform
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "src"))

TABLE = "contact.crushing_rate={speed=[0.0,0.02,0.04,0.12],factor=[1.0,2.0,2.0,1.0]}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    from rmib import Simulation, load_case

    rates = {}
    for name, extra in (("rate-independent", []), ("crushing_rate table", [TABLE])):
        sim = Simulation(load_case("vertical_cylinder", [*extra, "structure.center=[0.0,-5.55]"], quick=True),
                         device=args.device)
        sim.advance(2.0)
        best = float("inf")
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            sim.step(args.steps)
            best = min(best, time.perf_counter() - t0)
        n = sim.model.particle_count
        rates[name] = args.steps / best
        print(f"{name:20s} {platform.node()} {args.device}: {n} particles, {rates[name]:,.0f} steps/s, "
              f"{n * rates[name]:.3g} particle-steps/s")
    print(f"with the table / without: {rates['crushing_rate table'] / rates['rate-independent']:.3f} of the speed")


if __name__ == "__main__":
    main()
