"""The tension bar's strength against the mesh spacing, uniform and with a varying strength (docs/model.md).

With an independent draw per bond (correlation_length = 0) a finer mesh has more, and so weaker, weakest
bonds: the bar's strength falls as it is refined. A field correlated over l >> spacing is the same field on
every mesh, and so is the bar's strength. Prints one markdown row per (variation, spacing):

    python scripts/strength_size_effect.py --cv 0.25 --lengths 3 6 --seeds 6 --spacings 1.0 0.5 0.25
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from rmib.validation.specimens import Specimen, tension_bar


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cv", type=float, default=0.25)
    ap.add_argument("--lengths", type=float, nargs="+", default=[3.0],
                    help="correlation lengths of the correlated fields [m]")
    ap.add_argument("--seeds", type=int, default=4)
    ap.add_argument("--spacings", type=float, nargs="+", default=[1.0, 0.5, 0.25])
    ap.add_argument("--device", default="cpu")
    args = ap.parse_args()
    print("| strength field | spacing [m] | bonds | σ/σ_t (mean ± std over seeds) | ÷ uniform bar | "
          "weakest bond's factor | ÷ uniform ÷ weakest | wall [s] |")
    print("|---|---|---|---|---|---|---|---|")
    uniform = {}
    fields = [("uniform", None), ("independent bonds", 0.0)] + [(f"l = {v:g} m", v) for v in args.lengths]
    for label, length in fields:
        for spacing in args.spacings:
            t0 = time.perf_counter()
            seeds = [0] if length is None else range(args.seeds)
            ratios, weakest, bonds = [], [], 0
            for seed in seeds:
                ice = {} if length is None else {
                    "strength_variation": {"cv": args.cv, "correlation_length": length, "seed": seed}}
                sp = Specimen(base={"ice": ice, "mesh": {"spacing": spacing}}, quick=True, device=args.device)
                sigma, sim = tension_bar(sp)
                ratios.append(sigma / sim.case.ice.tensile_strength)
                f = sim.model.bond_strength.numpy()
                weakest.append(float(f.min()) if len(f) else 1.0)
                bonds = sim.model.bond_count
            r, w = np.array(ratios), np.array(weakest)
            uniform.setdefault(spacing, r[0])
            rel = r / uniform[spacing]
            print(f"| {label} | {spacing:g} | {bonds:,} | {r.mean():.3f} ± {r.std(ddof=1) if len(r) > 1 else 0:.3f} | "
                  f"{rel.mean():.3f} | {w.mean():.3f} | {(rel / w).mean():.3f} ± "
                  f"{(rel / w).std(ddof=1) if len(r) > 1 else 0:.3f} | {time.perf_counter() - t0:.0f} |", flush=True)


if __name__ == "__main__":
    main()
