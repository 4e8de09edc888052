"""The cost of a model option on the whole step: a preset's quick variant with and without it.

Shared by the bench_<option>.py scripts: each case is advanced into the contact (3 s of `sphere_bow` by
default: in contact, breaking), then timed for `steps` steps (best of `repeats`); prints particle-steps/s and bond-updates/s with the machine, device and
problem size, and the ratio of the last variant's speed to the first's.
"""

from __future__ import annotations

import argparse
import platform
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "src"))


def compare(variants: dict[str, list[str]], description: str, preset: str = "sphere_bow",
            advance: float = 3.0) -> dict[str, float]:
    """Time the step of each variant (name -> overrides of the preset's quick variant) after `advance` s;
    returns steps/s by name."""
    ap = argparse.ArgumentParser(description=description)
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    from rmib import Simulation, load_case

    rates = {}
    for name, extra in variants.items():
        sim = Simulation(load_case(preset, extra, quick=True), device=args.device)
        sim.advance(advance)
        best = float("inf")
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            sim.step(args.steps)
            best = min(best, time.perf_counter() - t0)
        n, nb = sim.model.particle_count, sim.model.bond_count
        rates[name] = args.steps / best
        print(f"{name:20s} {platform.node()} {args.device}: {n} particles, {nb} bonds, {rates[name]:,.0f} steps/s, "
              f"{n * rates[name]:.3g} particle-steps/s, {nb * rates[name]:.3g} bond-updates/s")
    first, last = list(rates)[0], list(rates)[-1]
    print(f"{last} / {first}: {rates[last] / rates[first]:.3f} of the speed")
    return rates
