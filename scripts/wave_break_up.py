"""Whether a free strip in waves parts into floes, with and without the crack plane (docs/model.md).

    python scripts/wave_break_up.py [--factors 1.25 2.0] [--periods 4] [--spacing 1.0]

A free strip 100 x 4 m (l = spacing; the default case's 0.3 m ice, sigma_f = 0.5 MPa) lies in a regular
wave 50 m long travelling along it, grown over two periods (water.wave_ramp_time) and held for the rest.
For each amplitude (a factor of A_c, the amplitude at which the beam's bending stress E h k^2 W / 2 reaches
sigma_f; tests/test_waves.py) it runs with bond.crack_plane = true and false and counts, at the end, the
broken bonds and the pieces the intact bonds hold together (scipy connected components): the floes (more
than 3 particles) with their extents along the strip, and the loose particles. Writes
docs/results/wave_break_up.json.
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from pathlib import Path

import numpy as np

import rmib
from rmib.io.results import piece_sizes
from wave_first_failure import critical_amplitude  # A_c of the beam on the water (scripts/ is on the path)

LENGTH, WIDTH, WAVELENGTH = 100.0, 4.0, 50.0
OUT = Path(__file__).resolve().parent.parent / "docs" / "results" / "wave_break_up.json"


def pieces(sim) -> tuple[list[list[float]], int]:
    """The floes' extents along the strip [[x_min, x_max], ...] (more than 3 particles) and the loose rest."""
    X = sim.model.particle_X
    labels = piece_sizes(len(X), sim.mesh.bonds, sim.state.bond_state.numpy() == 0)["labels"]
    sizes = np.bincount(labels)
    floes = sorted([float(X[labels == k, 0].min()), float(X[labels == k, 0].max())]
                   for k in np.flatnonzero(sizes > 3))
    return floes, int((sizes <= 3).sum())


def run(factor: float, crack_plane: bool, periods: float, spacing: float) -> dict:
    amplitude = factor * critical_amplitude(WAVELENGTH)
    sim = rmib.Simulation("default", device="cpu", overrides=[
        f"mesh.width={LENGTH}", f"mesh.height={WIDTH}", "mesh.origin=[0,0]", f"mesh.spacing={spacing}",
        "mesh.refine=[]", "load=[]", "hold=[]", f"water.waves=[{{amplitude={amplitude}, wavelength={WAVELENGTH}}}]",
        "contact.detection=none", f"bond.crack_plane={'true' if crack_plane else 'false'}"])
    T = sim.model.info["waves"][0]["period"]
    start = time.perf_counter()
    while sim.state.time < periods * T:
        sim.step(50)
    floes, loose = pieces(sim)
    return {"factor": factor, "amplitude_m": amplitude, "crack_plane": crack_plane, "periods": periods,
            "time_s": sim.state.time, "bonds": sim.model.bond_count,
            "broken": int((sim.state.bond_state.numpy() != 0).sum()), "floes": floes, "loose_particles": loose,
            "wall_s": time.perf_counter() - start}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--factors", type=float, nargs="+", default=[1.25, 2.0])
    parser.add_argument("--periods", type=float, default=4.0)
    parser.add_argument("--spacing", type=float, default=1.0)
    args = parser.parse_args()
    rows = []
    for factor in args.factors:
        for crack_plane in (True, False):
            row = run(factor, crack_plane, args.periods, args.spacing)
            rows.append(row)
            print(f"{factor:.2f} A_c, crack plane {'on ' if crack_plane else 'off'}: {row['broken']} of {row['bonds']} "
                  f"bonds broken, {len(row['floes'])} floes {row['floes']}, {row['loose_particles']} loose "
                  f"({row['wall_s']:.0f} s)", flush=True)
    OUT.write_text(json.dumps({"strip_m": [LENGTH, WIDTH], "wavelength_m": WAVELENGTH, "spacing_m": args.spacing,
                               "critical_amplitude_m": critical_amplitude(WAVELENGTH), "machine": platform.node(),
                               "rows": rows}, indent=1) + "\n")
    print(f"wrote {OUT}")


if __name__ == "__main__":
    main()
