"""The wave amplitude at which a free strip first breaks, against the beam on the water's foundation.

    python scripts/wave_first_failure.py [--wavelengths 25 50 100] [--spacing 1.0] [--steps 4]

For each wavelength a free strip 2 lambda long and 4 m wide (l = spacing; the default case's 0.3 m ice,
sigma_f = 0.5 MPa) lies in a regular wave travelling along it, grown over two periods and held for a third.
The amplitude at which its first bond breaks is bracketed by bisection between 0.6 and 1.6 A_c (`steps`
halvings), A_c the amplitude at which the beam's bending stress E h k^2 W / 2 reaches sigma_f, with
W = A / (1 + D k^4 / (rho_w g) - rho_i h k / rho_w) and D = E h^3 / 12 (tests/test_waves.py). Prints the
bracket over A_c per wavelength and writes docs/results/wave_first_failure.json.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

import rmib

RHO_W, RHO_I, G, E, H, SIGMA_F = 1025.0, 920.0, 9.81, 1.0e9, 0.3, 0.5e6
OUT = Path(__file__).resolve().parent.parent / "docs" / "results" / "wave_first_failure.json"


def critical_amplitude(lam: float) -> float:
    k = 2 * math.pi / lam
    response = 1 / (1 + E * H**3 / 12 * k**4 / (RHO_W * G) - RHO_I * H * k / RHO_W)
    return 2 * SIGMA_F / (E * H * k**2 * response)


def breaks(lam: float, amplitude: float, spacing: float) -> bool:
    """Whether the strip breaks a bond within three periods of this wave."""
    sim = rmib.Simulation("default", device="cpu", overrides=[
        f"mesh.width={2 * lam}", "mesh.height=4", "mesh.origin=[0,0]", f"mesh.spacing={spacing}", "mesh.refine=[]",
        "load=[]", "hold=[]", f"water.waves=[{{amplitude={amplitude}, wavelength={lam}}}]", "contact.detection=none"])
    end = 3 * sim.model.info["waves"][0]["period"]
    while sim.state.time < end:
        sim.step(200)
        if sim.broken_bond_count:
            return True
    return False


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--wavelengths", type=float, nargs="+", default=[25.0, 50.0, 100.0])
    ap.add_argument("--spacing", type=float, default=1.0)
    ap.add_argument("--steps", type=int, default=4)
    args = ap.parse_args()
    rows = []
    for lam in args.wavelengths:
        t0 = time.perf_counter()
        a_c = critical_amplitude(lam)
        low, high = 0.6, 1.6
        for _ in range(args.steps):
            mid = 0.5 * (low + high)
            low, high = (low, mid) if breaks(lam, mid * a_c, args.spacing) else (mid, high)
        rows.append({"wavelength": lam, "critical_amplitude": a_c, "first_failure_over_critical": [low, high],
                     "spacing": args.spacing, "wall_s": time.perf_counter() - t0})
        print(f"lambda {lam:g} m: A_c = {a_c:.4g} m, first failure within [{low:.3f}, {high:.3f}] A_c "
              f"({rows[-1]['wall_s']:.0f} s)", flush=True)
    OUT.write_text(json.dumps({"script": "scripts/wave_first_failure.py", "rows": rows}, indent=1) + "\n")
    print(f"wrote {OUT}")


if __name__ == "__main__":
    main()
