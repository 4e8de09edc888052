"""The numbers of docs/cases.md's tables from one run directory of `rmib run`, as markdown rows.

    python scripts/case_table.py RUN_DIR [--structure NAME] [--friction MU]

Loads from loads.csv (0.05 s means, from the first contact on), cracks and pieces from summary.json,
dynamic bonds from dynamic.csv; every number is recomputed from the files, so a finished, an interrupted
and a restarted run are read the same way.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from rmib.analysis.loads import breaking_summary, load_cycles
from rmib.analysis.crushing import crushing_envelope
from rmib.analysis.rideup import croasdale_breaking_load, iso_load_band, ride_up_history
from rmib.config import Structure
from rmib.io.results import RunDir, read_csv_columns
from rmib.sim.structures import iso_crushing_pressure, reference_point, waterline_width


def rows(run: Path, structure: str | None = None, friction: float = 0.25) -> list[tuple[str, str]]:
    s = json.loads((run / "summary.json").read_text())
    name = structure or next(iter(s["structures"]))
    path = run / "loads.csv"
    if not path.exists():
        path = run / f"loads_{name}.csv"
    L = read_csv_columns(path)
    t, fx, fy, fz = L["time"], L["fx"], L["fy"], L["fz"]
    h = np.hypot(fx, fy)
    start = int(np.argmax(h > 0)) if np.any(h > 0) else 0
    b = breaking_summary(t, fx, fy, fz, friction, start)
    cyc = load_cycles(t[start:], h[start:])
    v = np.abs(fz[start:])
    out = [
        ("simulated time", f"{s['time']:.2f} s ({s['steps']:,} steps of {s['dt']:.3g} s; status {s['status']})"),
        ("particles / static bonds", f"{s['particle_count']:,} / {s['bond_count']:,}"),
        ("H mean (from first contact at %.2f s)" % t[start], f"{b['horizontal_mean'] / 1e3:.1f} kN (std {h[start:].std() / 1e3:.1f})"),
        ("H peaks (prominence >= 25 %)", f"{cyc['peak_count']} peaks, median {cyc['peak_median'] / 1e3:.1f} kN, "
                                          f"largest {max(cyc['peak_values'], default=0) / 1e3:.1f} kN"),
        ("V", f"mean {b['vertical_mean'] / 1e3:.1f} kN, largest {v.max() / 1e3:.1f} kN" if len(v) else "-"),
        ("V/H, effective face slope", f"{b['vertical_over_horizontal']:.2f}; {b['effective_slope_deg']:.1f} deg"
         if b["vertical_over_horizontal"] else "-"),
        ("breaking period", f"{cyc['period']:.2f} s" if cyc["period"] else "-"),
    ]
    # H in 10 s windows: does the load settle?
    win = []
    for a in np.arange(0.0, t[-1], 10.0):
        sel = (t >= a) & (t < a + 10.0) & (np.arange(len(t)) >= start)
        if sel.sum() > 10:
            win.append(f"{a:.0f}-{a + 10:.0f} s: {h[sel].mean() / 1e3:.1f}")
    out.append(("H mean per 10 s [kN]", "; ".join(win)))
    k = list(s["structures"]).index(name)
    kind = RunDir(run).case["structure"][k]["kind"]
    if kind == "plane":
        out += ride_up_rows(run, k, cyc, t[start:], h[start:], friction)
    elif kind == "sphere":
        out += crushing_rows(run, k, t, h, start)
    c = s.get("cracks") or {}
    if c:
        out.append(("cracks", f"first radial {c.get('first_radial_time') or float('nan'):.2f} s, first circumferential "
                              f"{c.get('first_circumferential_time') or float('nan'):.2f} s; {c['radial_count']} radial / "
                              f"{c['circumferential_count']} circumferential branches ({c['radial_length']:.0f} m / "
                              f"{c['circumferential_length']:.0f} m); {s['broken_bond_count']:,} broken bonds"))
    p = s.get("pieces") or {}
    if p:
        out.append(("pieces", f"{p['piece_count']} ({p['piece_count_multi_particle']} of several particles), median "
                              f"{p.get('piece_diameter_median', 0):.2f} m, largest {p.get('piece_diameter_max', 0):.2f} m"))
    dpath = run / "dynamic.csv"
    if dpath.exists():
        D = read_csv_columns(dpath)
        nb = s["bond_count"]
        out.append(("dynamic bonds (all residual Delaunay edges)",
                    f"at most {D['dynamic_count'].max():,.0f} = {100 * D['dynamic_count'].max() / nb:.1f} % of static "
                    f"bonds; within reach at most {D['in_range_count'].max():,.0f}; in contact at most "
                    f"{D['contact_count'].max():,.0f} ({100 * D['contact_count'].max() / nb:.2f} %)"))
    out.append(("host work", f"{s.get('rebuild_count', 0)} rebuilds, {s.get('repair_count', 0):,} flip repairs; "
                             f"{100 * (s.get('rebuild_wall_fraction', 0) + s.get('repair_wall_fraction', 0)):.1f} % of wall; "
                             f"{s['steps_per_s']:.0f} steps/s"))
    return out


def ride_up_rows(run: Path, k: int, cyc: dict, t: np.ndarray, h: np.ndarray, friction: float) -> list[tuple[str, str]]:
    """Ice carried by plane k (from the frames) and the H peaks against ISO 19906 with that ride-up weight."""
    case = RunDir(run).case
    ice, plane = case["ice"], case["structure"][k]
    r = ride_up_history(run, k)
    if not len(r["time"]):
        return []
    b = croasdale_breaking_load(ice["flexural_strength"], ice["thickness"], ice["youngs_modulus"], ice["poisson_ratio"],
                                case["water"]["density"], plane["width"], plane["slope_deg"], friction)
    weight = np.interp(cyc["peak_times"], r["time"], r["weight"])
    low, high = iso_load_band(weight, b, ice["flexural_strength"], ice["thickness"], plane["width"])
    peaks = np.asarray(cyc["peak_values"])
    inside, above = int(np.sum((peaks >= low) & (peaks <= high))), peaks > high
    over = f", the largest {100 * (peaks[above] / high[above]).max() - 100:.0f} % over" if above.any() else ""
    w_t = np.interp(t, r["time"], r["weight"])
    return [
        (f"ice on the face ({len(r['time'])} frames)",
         f"weight mean {r['weight'].mean() / 1e3:.1f} kN, largest {r['weight'].max() / 1e3:.1f} kN (ISO height Z "
         f"{r['equivalent_height'].mean():.2f} m mean, {r['equivalent_height'].max():.2f} m largest); highest ice "
         f"{r['top'].max():.2f} m above water"),
        ("H peaks against ISO with the measured ride-up",
         f"{inside} of {len(peaks)} within (H_B + xi W)/(1 - ...), H_B {b['horizontal_2d'] / 1e3:.0f}-"
         f"{b['horizontal_iso'] / 1e3:.0f} kN, xi {b['xi']:.2f}; {int(above.sum())} above{over}; "
         f"{int(np.sum(peaks < low))} below"),
        ("H mean less the ride-up part xi W", f"{(h - b['xi'] * w_t).mean() / 1e3:.1f} kN "
         f"({100 * (h - b['xi'] * w_t).mean() / b['horizontal_2d']:.0f} % of the 2D breaking load)"),
    ]


def crushing_rows(run: Path, k: int, t: np.ndarray, h: np.ndarray, start: int) -> list[tuple[str, str]]:
    """The largest H against the crushing bound p_c h w(t) of sphere k (analysis.crushing)."""
    case = RunDir(run).case
    cap = case["contact"]["crushing_pressure"]
    if cap == "off":
        return []
    sphere = Structure.model_validate(case["structure"][k])
    if sphere.path is not None or not isinstance(sphere.velocity, (int, float)):
        return []  # the envelope assumes a straight, constant-speed push
    level, thickness = case["water"]["level"], case["ice"]["thickness"]
    width = waterline_width(sphere, level)
    p_c = iso_crushing_pressure(thickness, max(width, thickness), case["contact"]["crushing_cr"]) if cap == "iso" else float(cap)
    contact_start = t[start - 1] if start > 0 else 0.0  # the last load-free row
    centre = reference_point(sphere, level)[2] - level
    env = crushing_envelope(t, contact_start, sphere.velocity, sphere.radius, centre, p_c, thickness)
    i = int(np.argmax(h))
    return [("largest H against the crushing bound p_c h w(t)",
             f"{h[i] / 1e3:.0f} kN at {t[i]:.2f} s = {100 * h[i] / env[i]:.1f} % of {env[i] / 1e3:.0f} kN "
             f"(p_c {p_c / 1e6:.2f} MPa, chord {env[i] / (p_c * thickness):.2f} m)")]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run", type=Path)
    ap.add_argument("--structure", default=None)
    ap.add_argument("--friction", type=float, default=0.25, help="ice-structure friction for the face slope")
    args = ap.parse_args()
    print("| quantity | rmib |\n|---|---|")
    for key, value in rows(args.run, args.structure, args.friction):
        print(f"| {key} | {value} |")


if __name__ == "__main__":
    main()
