"""Cost of a spatially varying strength (ice.strength_variation) on the whole step.

    python benchmarks/bench_strength_variation.py [--device cpu] [--steps 2000] [--repeats 3]

The `sphere_bow` preset's quick variant advanced 3 s (in contact, breaking), then timed for --steps steps
(best of --repeats) with uniform ice and with a lognormal field (cv 0.2, l = 5 m): the bond kernel then
reads each breakable bond's own strength factor. Prints particle-steps/s and bond-updates/s with the
machine, device and problem size; the numbers are in benchmarks/RESULTS.md.
"""

from __future__ import annotations

import argparse
import platform
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "src"))

FIELD = "ice.strength_variation={cv=0.2,correlation_length=5.0,seed=1}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    from rmib import Simulation, load_case

    rates = {}
    for name, extra in (("uniform", []), ("strength field", [FIELD])):
        sim = Simulation(load_case("sphere_bow", extra, quick=True), device=args.device)
        sim.advance(3.0)
        best = float("inf")
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            sim.step(args.steps)
            best = min(best, time.perf_counter() - t0)
        n, nb = sim.model.particle_count, sim.model.bond_count
        rates[name] = args.steps / best
        print(f"{name:15s} {platform.node()} {args.device}: {n} particles, {nb} bonds, {rates[name]:,.0f} steps/s, "
              f"{n * rates[name]:.3g} particle-steps/s, {nb * rates[name]:.3g} bond-updates/s")
    print(f"with the field / uniform: {rates['strength field'] / rates['uniform']:.3f} of the speed")


if __name__ == "__main__":
    main()
