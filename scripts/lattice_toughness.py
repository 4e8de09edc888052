"""The lattice's own fracture toughness: centre-cracked plates pulled apart (physics.md section 3.3).

    python scripts/lattice_toughness.py [--spacings 1.0 0.7 0.5 0.35] [--half-lengths 2 3 5] [--seeds 3]
                                        [--toughness K_IC] [--strain-rate RATE]

A plate H wide (across the crack) and 1.5 H long, no water, with a crack of length 2a cut across its middle
(validation.specimens.cracked_plate: the cut bonds start broken, and still push in compression), is pulled
along x like T4. The peak nominal stress sigma_N gives the apparent toughness
K = sigma_N sqrt(pi a sec(pi a / H)) (Feddersen's finite-width factor), to set against sea ice's
K_IC = 0.1-0.25 MPa m^0.5 and against physics.md's energy estimate G_lat = (sqrt 3 / 2) sigma_c^2 l / E,
sigma_c = c_T sigma_t (the bonds' tensile limit), K = sqrt(E G / (1 - nu^2)). With --toughness K_IC the plates
are ice.fracture_toughness's (the crack-tip strength), and K should read K_IC. Writes
docs/results/lattice_toughness.json (lattice_toughness_K<K_IC in MPa m^0.5>.json with --toughness).
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path

import numpy as np

from rmib.io.atomic import write_json_atomic
from rmib.validation.specimens import Specimen, cracked_plate


def measure(spacing: float, a: float, H: float, seed: int, toughness: float | None = None,
            strain_rate: float = 1e-3) -> dict:
    ice = {"fracture_toughness": toughness} if toughness else {}
    sp = Specimen(base={"mesh": {"spacing": spacing, "seed": seed}, "ice": ice}, quick=False, device="cpu")
    start = time.perf_counter()
    plate = cracked_plate(sp, H, a, strain_rate)
    sim, K = plate.sim, plate.toughness
    ice = sim.case.ice
    l = float(sim.mesh.bond_length.mean())
    limit = ice.tensile_strength * sim.model.tensile_factor
    G_estimate = math.sqrt(3) / 2 * limit**2 * l / ice.youngs_modulus
    return {"fracture_toughness": toughness, "spacing": spacing, "mean_bond_length": l, "half_length": a,
            "width": H, "seed": seed, "strain_rate": strain_rate, "particles": sim.model.particle_count,
            "cut_bonds": plate.cut, "sigma_N": plate.sigma, "K": K, "K_over_limit_sqrt_l": K / (limit * math.sqrt(l)),
            "tensile_factor": sim.model.tensile_factor, "G": K**2 * (1 - ice.poisson_ratio**2) / ice.youngs_modulus,
            "G_estimate": G_estimate, "broken": sim.broken_bond_count, "wall_s": time.perf_counter() - start}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--spacings", type=float, nargs="+", default=[1.0, 0.7, 0.5, 0.35])
    parser.add_argument("--half-lengths", type=float, nargs="+", default=[2.0, 3.0, 5.0])
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--width", type=float, default=30.0, help="plate width H across the crack [m]")
    parser.add_argument("--toughness", type=float, default=None,
                        help="ice.fracture_toughness K_IC [Pa m^0.5] (default: none, the lattice's own)")
    parser.add_argument("--strain-rate", type=float, default=None,
                        help="pull [1/s] (default 1e-3, 1e-4 with --toughness: such plates fail 10 x lower)")
    parser.add_argument("--out", default=None,
                        help="JSON file (default docs/results/lattice_toughness[_K<K_IC in MPa m^0.5>].json)")
    args = parser.parse_args()
    rows = []
    rate = args.strain_rate or (1e-4 if args.toughness else 1e-3)
    print(f"{'l':>5} {'a':>4} {'seed':>4} {'n':>6} {'sigma_N MPa':>11} {'K MPa m^.5':>10} {'K/(c_T s_t sqrt l)':>18} "
          f"{'G J/m2':>7} {'G_est':>6}")
    for l in args.spacings:
        for a in args.half_lengths:
            for seed in range(args.seeds):
                r = measure(l, a, args.width, seed, args.toughness, rate)
                rows.append(r)
                print(f"{l:5.2f} {a:4.1f} {seed:4d} {r['particles']:6d} {r['sigma_N'] / 1e6:11.4f} {r['K'] / 1e6:10.4f} "
                      f"{r['K_over_limit_sqrt_l']:18.3f} {r['G']:7.0f} {r['G_estimate']:6.0f}", flush=True)
    summary = []
    for l in args.spacings:
        for a in args.half_lengths:
            K = np.array([r["K"] for r in rows if r["spacing"] == l and r["half_length"] == a])
            G = np.array([r["G"] for r in rows if r["spacing"] == l and r["half_length"] == a])
            summary.append({"spacing": l, "half_length": a, "K_mean": float(K.mean()), "K_std": float(K.std()),
                            "G_mean": float(G.mean())})
    out = args.out or ("docs/results/lattice_toughness" + (f"_K{args.toughness / 1e6:g}" if args.toughness else "")
                       + ".json")
    write_json_atomic(Path(out), {"runs": rows, "summary": summary})
    for s in summary:
        print(f"l = {s['spacing']:.2f} m, a = {s['half_length']:.1f} m: K = {s['K_mean'] / 1e6:.3f} +- "
              f"{s['K_std'] / 1e6:.3f} MPa m^0.5, G = {s['G_mean']:.0f} J/m^2")


if __name__ == "__main__":
    main()
