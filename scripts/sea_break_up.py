"""Break-up of a strip by an irregular sea decaying into the ice: the floes' sizes against the distance from
the edge, and the break-up's reach against the local wave heights.

    python scripts/sea_break_up.py [--hs 1.0] [--tp 5.66] [--alpha 0.01] [--duration 60] [--seeds 0 1]

A free strip 200 x 4 m (l = 1 m; the default case's 0.3 m ice, sigma_f = 0.5 MPa) in a JONSWAP sea (gamma 3.3,
32 components) travelling along it from x = 0, decaying as e^(-alpha x) (water.wave_spectrum). A regular
wave breaks the beam where its local amplitude passes A_c (scripts/wave_attenuation.py); a sea's amplitudes
vary, so its reach should lie between where the significant amplitude H_s/2 and where the largest crest of
the run (~ H_s for ~10 waves) fall to A_c at the peak wavelength. For each seed it counts the floes (more than
3 particles, scripts/wave_break_up.pieces) with their extents, and the furthest broken bond. Writes
docs/results/sea_break_up.json.
"""

from __future__ import annotations

import argparse
import json
import math
import platform
import time
from pathlib import Path

import rmib
from wave_break_up import pieces  # scripts/ is on the path
from wave_first_failure import critical_amplitude

LENGTH, WIDTH = 200.0, 4.0
OUT = Path(__file__).resolve().parent.parent / "docs" / "results" / "sea_break_up.json"


def run(hs: float, tp: float, alpha: float, duration: float, seed: int) -> dict:
    sim = rmib.Simulation("default", device="cpu", overrides=[
        f"mesh.width={LENGTH}", f"mesh.height={WIDTH}", "mesh.origin=[0,0]", "mesh.spacing=1.0", "mesh.refine=[]",
        "load=[]", "hold=[]", "contact.detection=none", f"run.duration={duration}",
        f"water.wave_spectrum={{significant_height={hs}, peak_period={tp}, attenuation={alpha}, seed={seed}}}"])
    start = time.perf_counter()
    while sim.state.time < duration:
        sim.step(50)
    X, bonds = sim.model.particle_X, sim.mesh.bonds
    broken = sim.state.bond_state.numpy() != 0
    x_broken = 0.5 * (X[bonds[broken, 0], 0] + X[bonds[broken, 1], 0])
    floes, loose = pieces(sim)
    return {"seed": seed, "broken": int(broken.sum()), "bonds": sim.model.bond_count,
            "furthest_broken_m": float(x_broken.max()) if broken.any() else None,
            "floes": floes, "floe_lengths_m": [b - a for a, b in floes], "loose_particles": loose,
            "wall_s": time.perf_counter() - start}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--hs", type=float, default=1.0)
    parser.add_argument("--tp", type=float, default=5.66)
    parser.add_argument("--alpha", type=float, default=0.01)
    parser.add_argument("--duration", type=float, default=60.0)
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1])
    args = parser.parse_args()
    wavelength = 9.81 * args.tp**2 / (2 * math.pi)
    a_c = critical_amplitude(wavelength)
    reach = [math.log(a / a_c) / args.alpha if a > a_c else 0.0 for a in (args.hs / 2, args.hs)]
    print(f"peak wavelength {wavelength:.1f} m, A_c there {a_c:.3f} m; H_s/2 falls to A_c at {reach[0]:.0f} m, "
          f"H_s at {reach[1]:.0f} m")
    rows = []
    for seed in args.seeds:
        row = run(args.hs, args.tp, args.alpha, args.duration, seed)
        rows.append(row)
        print(f"seed {seed}: {row['broken']} of {row['bonds']} bonds broken, furthest at {row['furthest_broken_m']} m, "
              f"{len(row['floes'])} floes {[[round(a, 1), round(b, 1)] for a, b in row['floes']]}, "
              f"{row['loose_particles']} loose ({row['wall_s']:.0f} s)", flush=True)
    OUT.write_text(json.dumps({"strip_m": [LENGTH, WIDTH], "spacing_m": 1.0, "significant_height_m": args.hs,
                               "peak_period_s": args.tp, "peak_wavelength_m": wavelength, "attenuation_per_m": args.alpha,
                               "duration_s": args.duration, "critical_amplitude_at_peak_m": a_c,
                               "reach_significant_amplitude_m": reach[0], "reach_significant_height_m": reach[1],
                               "machine": platform.node(), "rows": rows}, indent=1) + "\n")
    print(f"wrote {OUT}")


if __name__ == "__main__":
    main()
