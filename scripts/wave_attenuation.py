"""How far waves that decay into the ice break it: the break-up's reach against ln(A/A_c)/alpha.

    python scripts/wave_attenuation.py [--factor 2.0] [--alphas 0 0.01 0.02 0.04] [--periods 4]

A free strip 200 x 4 m (l = 1 m; the default case's 0.3 m ice, sigma_f = 0.5 MPa) lies in a regular wave 50 m
long travelling along it from x = 0, the ice edge, with amplitude factor x A_c there (A_c: the amplitude at
which the beam's bending stress reaches sigma_f; tests/test_waves.py), decaying as A e^(-alpha x)
(water.waves[].attenuation). The beam follows the local amplitude, so it should break out to
x* = ln(A/A_c)/alpha and stay whole beyond. For each alpha it counts, after the periods, the broken bonds,
the furthest one from the edge and the floes (scripts/wave_break_up.pieces). Writes
docs/results/wave_attenuation.json.
"""

from __future__ import annotations

import argparse
import json
import math
import platform
import time
from pathlib import Path

import numpy as np

import rmib
from wave_break_up import pieces  # scripts/ is on the path
from wave_first_failure import critical_amplitude

LENGTH, WIDTH, WAVELENGTH = 200.0, 4.0, 50.0
OUT = Path(__file__).resolve().parent.parent / "docs" / "results" / "wave_attenuation.json"


def run(factor: float, alpha: float, periods: float) -> dict:
    amplitude = factor * critical_amplitude(WAVELENGTH)
    sim = rmib.Simulation("default", device="cpu", overrides=[
        f"mesh.width={LENGTH}", f"mesh.height={WIDTH}", "mesh.origin=[0,0]", "mesh.spacing=1.0", "mesh.refine=[]",
        "load=[]", "hold=[]", "contact.detection=none",
        f"water.waves=[{{amplitude={amplitude}, wavelength={WAVELENGTH}, attenuation={alpha}}}]"])
    T = sim.model.info["waves"][0]["period"]
    start = time.perf_counter()
    while sim.state.time < periods * T:
        sim.step(50)
    X, bonds = sim.model.particle_X, sim.mesh.bonds
    broken = sim.state.bond_state.numpy() != 0
    x_broken = 0.5 * (X[bonds[broken, 0], 0] + X[bonds[broken, 1], 0])
    floes, loose = pieces(sim)
    return {"factor": factor, "amplitude_m": amplitude, "attenuation_per_m": alpha, "periods": periods,
            "predicted_reach_m": math.log(factor) / alpha if alpha > 0 else None,
            "broken": int(broken.sum()), "bonds": sim.model.bond_count,
            "furthest_broken_m": float(x_broken.max()) if broken.any() else None,
            "floes": floes, "loose_particles": loose, "wall_s": time.perf_counter() - start}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--factor", type=float, default=2.0)
    parser.add_argument("--alphas", type=float, nargs="+", default=[0.0, 0.01, 0.02, 0.04])
    parser.add_argument("--periods", type=float, default=4.0)
    args = parser.parse_args()
    rows = []
    for alpha in args.alphas:
        row = run(args.factor, alpha, args.periods)
        rows.append(row)
        reach = f"{row['predicted_reach_m']:.1f} m" if row["predicted_reach_m"] is not None else "the whole strip"
        print(f"alpha = {alpha:g} 1/m (predicted reach {reach}): {row['broken']} of {row['bonds']} bonds broken, "
              f"furthest at {row['furthest_broken_m']} m, {len(row['floes'])} floes "
              f"{[[round(a, 1), round(b, 1)] for a, b in row['floes']]}, {row['loose_particles']} loose "
              f"({row['wall_s']:.0f} s)", flush=True)
    OUT.write_text(json.dumps({"strip_m": [LENGTH, WIDTH], "wavelength_m": WAVELENGTH, "spacing_m": 1.0,
                               "critical_amplitude_m": critical_amplitude(WAVELENGTH), "machine": platform.node(),
                               "rows": rows}, indent=1) + "\n")
    print(f"wrote {OUT}")


if __name__ == "__main__":
    main()
