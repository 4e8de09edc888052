"""The break-up of a `sea_ice_edge` run: how far into the ice the sea broke it, when, and into what.

    python scripts/sea_ice_edge_table.py RUN_DIR [--band 25]

Reads a run directory of the `sea_ice_edge` preset (or any sheet in a sea travelling along +x from its ice
edge) at its last frame: the broken bonds by distance from the edge (their reference midpoints' x), the first
break time in each band, the pieces (connected by intact bonds, RunDir.pieces) with their extents along x,
and the rigid pieces (intact triangles joined through intact bonds, rmib.analysis.cracks.rigid_clusters, on the
mesh of the run's latest checkpoint: what parts where the bond graph still hangs together through hinges)
of more than `--floe` m^2 with their extents and areas, the floe size distribution of the broken-off rigid
pieces (equivalent diameters sqrt(4 A / pi); the exponent b of N(> d) ~ d^-b fitted by maximum likelihood over
those of at least `--floe`'s diameter, scipy.stats.pareto: the observed FSDs of the marginal ice zone read
b ~ 2 for floes past tens of metres, Toyota et al. 2011, which a 40 m wide sheet at l = 1 m can only touch),
and the reach a decaying regular wave of amplitude
H_s/2 and H_s would break to, ln(A/A_c)/alpha at the peak
wavelength (scripts/wave_attenuation.py's x*: between them the sea's reach should lie, docs/cases.md).
Prints a markdown table.
"""

from __future__ import annotations

import argparse
import math

import numpy as np
from scipy import stats

from rmib.analysis.cracks import rigid_clusters
from rmib.io.checkpoint import list_checkpoints, read_checkpoint
from rmib.io.results import RunDir
from rmib.mesh.geometry import mesh_from_arrays
from wave_first_failure import critical_amplitude  # scripts/ is on the path


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run_dir")
    parser.add_argument("--band", type=float, default=25.0, help="width of the distance bands [m]")
    parser.add_argument("--floe", type=float, default=10.0, help="smallest rigid piece listed [m^2]")
    args = parser.parse_args()
    run = RunDir(args.run_dir)
    frame = run.frame(-1)
    reference = frame["points"] - frame["point_data"]["displacement"]
    bonds, state = frame["bonds"], frame["bond_data"]["bond_state"]
    broken = state != 0
    x_mid = 0.5 * (reference[bonds[:, 0], 0] + reference[bonds[:, 1], 0])
    when = frame["bond_data"]["break_time"]
    edge = float(reference[:, 0].min())
    sea = (run.case.get("water") or {}).get("wave_spectrum") or {}
    hs, tp, alpha = sea.get("significant_height"), sea.get("peak_period"), sea.get("attenuation")
    print(f"| quantity | {run.path.name} at {frame['time']:.1f} s |\n|---|---|")
    print(f"| broken bonds | {int(broken.sum()):,} of {len(bonds):,}; furthest at x = "
          f"{x_mid[broken].max() - edge:.1f} m from the edge |" if broken.any() else "| broken bonds | none |")
    if hs and tp and alpha:
        a_c = critical_amplitude(9.81 * tp**2 / (2 * math.pi))
        reach = [math.log(a / a_c) / alpha if a > a_c else 0.0 for a in (hs / 2, hs)]
        print(f"| a regular wave's reach, H_s/2 and H_s | {reach[0]:.0f} and {reach[1]:.0f} m (A_c = {a_c:.3f} m at "
              f"the peak wavelength, alpha = {alpha:g} 1/m) |")
    pieces = run.pieces(-1)
    labels = pieces["labels"]
    count = int(labels.max()) + 1 if len(labels) else 0
    lo = np.full(count, np.inf)
    hi = np.full(count, -np.inf)
    np.minimum.at(lo, labels, reference[:, 0])
    np.maximum.at(hi, labels, reference[:, 0])
    size = np.bincount(labels, minlength=count)
    floes = [(a - edge, b - edge) for a, b, n in zip(lo, hi, size) if n > 3]
    floes.sort()
    print(f"| pieces of more than 3 particles | {len(floes)}: " + ", ".join(f"{a:.0f}–{b:.0f} m" for a, b in floes)
          + f"; {int(np.count_nonzero(size <= 3))} of 3 particles or fewer |")
    checkpoints = list_checkpoints(run.path / "checkpoints")
    if checkpoints:
        ckpt = read_checkpoint(checkpoints[-1])
        mesh = mesh_from_arrays(ckpt.points, ckpt.triangles)
        assert np.array_equal(mesh.bonds, bonds), "the frame's bonds are not the checkpoint mesh's"
        ids, cluster, area = rigid_clusters(mesh, state, frame["point_data"].get("active"))
        x = mesh.points[mesh.triangles[ids], 0]
        k = int(cluster.max()) + 1 if len(cluster) else 0
        a = np.bincount(cluster, area, k)
        lo, hi = np.full(k, np.inf), np.full(k, -np.inf)
        np.minimum.at(lo, cluster, x.min(axis=1))
        np.maximum.at(hi, cluster, x.max(axis=1))
        big = sorted((lo[c] - edge, hi[c] - edge, a[c]) for c in range(k) if a[c] > args.floe)
        print(f"| rigid pieces of more than {args.floe:g} m² | {len(big)} of {k}: "
              + ", ".join(f"{u:.0f}–{v:.0f} m ({s:,.0f} m²)" for u, v, s in big) + " |")
        pieces = np.sort(a)[:-1]  # all but the parent sheet (the largest)
        d = np.sqrt(4.0 * pieces / np.pi)
        d_min = math.sqrt(4.0 * args.floe / math.pi)
        fit = d[d >= d_min]
        if len(fit) >= 5:
            b, _, _ = stats.pareto.fit(fit, floc=0.0, fscale=d_min)
            print(f"| floe sizes (rigid pieces but the parent) | {len(d)}, diameters {d.min():.1f}–{d.max():.1f} m, "
                  f"median {np.median(d):.1f} m; N(> d) ~ d^-b over the {len(fit)} of d >= {d_min:.1f} m: "
                  f"b = {b:.2f} ± {b / math.sqrt(len(fit)):.2f} |")
    for start in np.arange(0.0, float(reference[:, 0].max()) - edge, args.band):
        sel = broken & (x_mid - edge >= start) & (x_mid - edge < start + args.band)
        if sel.any():
            print(f"| x = {start:.0f}–{start + args.band:.0f} m | {int(sel.sum()):,} broken, the first at "
                  f"{when[sel].min():.1f} s |")


if __name__ == "__main__":
    main()
