"""Long- and short-crested seas breaking a square sheet: strips across the sea against floes.

    python scripts/sea_spreading.py [--hs 1.0] [--tp 5.66] [--duration 30] [--spreading 2]

A free 40 x 40 m sheet (l = 1 m; the default case's 0.3 m ice) in a JONSWAP sea (gamma 3.3, 32 components,
no decay) travelling along +x, long-crested and spread as cos^n (water.wave_spectrum.spreading). At the end
it counts the rigid pieces (analysis.cracks.rigid_pieces: intact triangles joined through intact bonds) and,
for those over 4 m^2, their extents across (y) and along (x) the sea: a long-crested sea bends the sheet in
x only and should cut it into strips across it (extent in y ~ the sheet's 40 m), a spread one into floes.
Writes docs/results/sea_spreading.json.
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from pathlib import Path

import numpy as np

import rmib
from rmib.analysis.cracks import rigid_clusters, rigid_pieces

OUT = Path(__file__).resolve().parent.parent / "docs" / "results" / "sea_spreading.json"


def cluster_extents(sim) -> list[list[float]]:
    """[area, x extent, y extent] of each rigid cluster over 4 m^2 (analysis.cracks.rigid_clusters)."""
    ids, cluster, area = rigid_clusters(sim.mesh, sim.state.bond_state.numpy())
    p = sim.mesh.points[:, :2][sim.mesh.triangles[ids]]
    out = []
    for k in range(cluster.max() + 1 if len(ids) else 0):
        sel = cluster == k
        if area[sel].sum() > 4.0:
            q = p[sel].reshape(-1, 2)
            out.append([float(area[sel].sum()), float(np.ptp(q[:, 0])), float(np.ptp(q[:, 1]))])
    return sorted(out, reverse=True)


def run(hs: float, tp: float, spreading: float | None, duration: float) -> dict:
    spread = f", spreading={spreading}" if spreading else ""
    sim = rmib.Simulation("default", device="cpu", overrides=[
        "mesh.width=40", "mesh.height=40", "mesh.origin=[0,0]", "mesh.spacing=1.0", "mesh.refine=[]", "load=[]",
        "hold=[]", "contact.detection=grid",
        f"water.wave_spectrum={{significant_height={hs}, peak_period={tp}{spread}}}"])
    start = time.perf_counter()
    while sim.state.time < duration:
        sim.step(50)
    state = sim.state.bond_state.numpy()
    return {"spreading": spreading, "broken": int((state != 0).sum()), "bonds": sim.model.bond_count,
            **rigid_pieces(sim.mesh, state), "clusters_area_x_y": cluster_extents(sim),
            "wall_s": time.perf_counter() - start}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--hs", type=float, default=1.0)
    parser.add_argument("--tp", type=float, default=5.66)
    parser.add_argument("--duration", type=float, default=30.0)
    parser.add_argument("--spreading", type=float, default=2.0)
    args = parser.parse_args()
    rows = []
    for spreading in (None, args.spreading):
        row = run(args.hs, args.tp, spreading, args.duration)
        rows.append(row)
        print(f"spreading {spreading}: {row['broken']} of {row['bonds']} bonds broken, {row['rigid_piece_count']} "
              f"rigid pieces; clusters > 4 m^2 [area, x, y]: "
              f"{[[round(v, 1) for v in c] for c in row['clusters_area_x_y']]} ({row['wall_s']:.0f} s)", flush=True)
    OUT.write_text(json.dumps({"sheet_m": [40.0, 40.0], "spacing_m": 1.0, "significant_height_m": args.hs,
                               "peak_period_s": args.tp, "duration_s": args.duration, "machine": platform.node(),
                               "rows": rows}, indent=1) + "\n")
    print(f"wrote {OUT}")


if __name__ == "__main__":
    main()
