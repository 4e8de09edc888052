"""The numbers of docs/cases.md's tables from one run directory of `rmib run`, as markdown rows.

    python scripts/case_table.py RUN_DIR [--structure NAME] [--friction MU]

Loads from loads.csv (0.05 s means, from the first contact on), cracks and pieces from summary.json,
dynamic bonds from dynamic.csv; every number is recomputed from the files, so a finished, an interrupted
and a restarted run are read the same way.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np

from rmib.analysis.loads import breaking_summary, contact_rows, load_cycles, run_yaw_balance, settling_time
from rmib.analysis.crushing import crushing_envelope
from rmib.analysis.resistance import attainable_speed, lindqvist_resistance, net_thrust, wedge_bow_length
from rmib.analysis.rideup import iso_load_band, ride_up_history
from rmib.config import Case, build_case
from rmib.io.results import RunDir, RunDirError
from rmib.sim.builder import mesh_case, particle_thickness, start_velocity
from rmib.sim.structures import crushing_pressure, reference_point
from rmib.sweep.reference import iso_inclined_plane_load


def rows(run: Path, structure: str | None = None, friction: float = 0.25) -> list[tuple[str, str]]:
    rd = RunDir(run)
    s, case = rd.summary, build_case(rd.case)
    name = structure or next(iter(s["structures"]))
    L = rd.loads()[name]
    t, fx, fy, fz = L["time"], L["fx"], L["fy"], L["fz"]
    h = np.hypot(fx, fy)
    touching = contact_rows(np.column_stack([fx, fy, fz]))
    start = int(touching[0]) if len(touching) else 0  # the summary's own first contact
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
    out += extreme_rows(rd, name)
    # H in 10 s windows: does the load settle?
    win = []
    for a in np.arange(0.0, t[-1], 10.0):
        sel = (t >= a) & (t < a + 10.0) & (np.arange(len(t)) >= start)
        if sel.sum() > 10:
            win.append(f"{a:.0f}-{a + 10:.0f} s: {h[sel].mean() / 1e3:.1f}")
    out.append(("H mean per 10 s [kN]", "; ".join(win)))
    k = list(s["structures"]).index(name)
    kind = case.structure[k].kind
    if kind == "plane":
        out += ride_up_rows(rd, case, k, cyc, t[start:], h[start:], friction)
    elif kind == "cone":
        out += cone_rows(case, k, cyc, friction)
    elif kind == "wedge_bow" and case.structure[k].dynamics is not None:
        out += transit_rows(case, k, L, start)
    elif kind == "wedge_bow":
        out += resistance_rows(case, k, t, h, start)
    elif kind == "mesh":
        pass  # a surface of any shape: no analytic bound
    else:  # a sphere or a cylinder: the crushing bound of its water-line circle
        out += crushing_rows(case, k, t, h, start)
    if case.structure[k].dynamics is not None and case.structure[k].dynamics.yaws:
        out += yaw_rows(case, k, L, start)
    c = s.get("cracks") or {}
    if c:
        out.append(("cracks", f"first radial {c.get('first_radial_time') or float('nan'):.2f} s, first circumferential "
                              f"{c.get('first_circumferential_time') or float('nan'):.2f} s; {c['radial_count']} radial / "
                              f"{c['circumferential_count']} circumferential branches ({c['radial_length']:.0f} m / "
                              f"{c['circumferential_length']:.0f} m); {s['broken_bond_count']:,} broken bonds"))
    p = s.get("pieces") or {}
    floes = p.get("floe_count", 1)
    if floes > 1:
        out.append(("floes", f"{floes} at the start; {p.get('floes_split', 0)} split (lost a piece of several particles)"))
    parent = "every floe is whole" if floes > 1 else "the parent sheet is whole"
    if p and not p.get("piece_count"):
        out.append(("pieces", f"none: {parent} (crushed particles leave the ice, they are no piece)"))
    elif p:
        out.append(("pieces", f"{p['piece_count']} ({p['piece_count_multi_particle']} of several particles), median "
                              f"{p.get('piece_diameter_median', 0):.2f} m, largest {p.get('piece_diameter_max', 0):.2f} m"))
    D = rd.dynamic
    if D:
        nb = s["bond_count"]
        what = ("dynamic bonds (all residual Delaunay edges)" if case.contact.detection == "delaunay"
                else f"contact candidates ({case.contact.detection})")
        out.append((what,
                    f"at most {D['dynamic_count'].max():,.0f} = {100 * D['dynamic_count'].max() / nb:.1f} % of static "
                    f"bonds; within reach at most {D['in_range_count'].max():,.0f}; in contact at most "
                    f"{D['contact_count'].max():,.0f} ({100 * D['contact_count'].max() / nb:.2f} %)"))
    # Counts are the run's; wall shares and rates are the last segment's (a restart's own timing).
    segments, restart_step = s.get("segments") or [], s.get("restarted_at_step") or 0
    since = segments[-1]["from_time"] if len(segments) > 1 else restart_step * s["dt"]
    scope = f"from {since:.2f} s, the last segment" if restart_step else "the whole run"
    out.append(("host work", f"{s.get('rebuild_count', 0)} rebuilds, {s.get('repair_count', 0):,} flip repairs; "
                             f"{100 * (s.get('rebuild_wall_fraction', 0) + s.get('repair_wall_fraction', 0)):.1f} % of wall "
                             f"and {s['steps_per_s']:.0f} steps/s {scope}"))
    return out


def extreme_rows(rd: RunDir, name: str) -> list[tuple[str, str]]:
    """The largest H to expect over each of the run's exposures, from its breaking peaks (RunDir.extremes:
    Weibull and exponential-tail fits, their most probable largest with its 90 % bootstrap interval)."""
    e = rd.extremes()[name]
    if "weibull" not in e:
        return [("H extremes", e.get("note", "-"))]
    fits = (("weibull", "Weibull"), ("exponential_tail", "exponential tail"))
    out = [("H peak fits", "; ".join(f"{label} AD p {e[f]['anderson_darling_p']:.2f}, the run's characteristic "
                                     f"largest {e[f]['largest_in_run'] / 1e3:.1f} kN" for f, label in fits)
            + f" (observed {e['observed_largest'] / 1e3:.1f} kN)")]
    for x in e["exposures"].values():
        out.append((f"largest H of {x['duration_s']:g} s ({x['peaks']:.0f} peaks)", "; ".join(
            f"{label} {x[f]['most_probable'] / 1e3:.1f} kN ({x[f]['most_probable_ci'][0] / 1e3:.1f}-"
            f"{x[f]['most_probable_ci'][1] / 1e3:.1f}), p90 {x[f]['p90'] / 1e3:.1f} kN" for f, label in fits)))
    return out


def iso_breaking_load(case: Case, slope_deg: float, width: float, friction: float):
    """ISO 19906's breaking load of the case's ice on a face of this slope and width (sweep.reference)."""
    ice = case.ice
    return iso_inclined_plane_load(ice.thickness, slope_deg, width, friction, ice.flexural_strength,
                                   ice.youngs_modulus, case.water.density, poisson_ratio=ice.poisson_ratio)


def ride_up_rows(rd: RunDir, case: Case, k: int, cyc: dict, t: np.ndarray, h: np.ndarray,
                 friction: float) -> list[tuple[str, str]]:
    """Ice carried by plane k (from the frames) and the H peaks against ISO 19906 with that ride-up weight."""
    ice, plane = case.ice, case.structure[k]
    r = ride_up_history(rd, k)
    if not len(r["time"]):
        return []
    b = iso_breaking_load(case, plane.slope_deg, plane.width, friction)
    weight = np.interp(cyc["peak_times"], r["time"], r["weight"])
    low, high = iso_load_band(weight, b, ice.flexural_strength, ice.thickness, plane.width)
    peaks = np.asarray(cyc["peak_values"])
    inside, above = int(np.sum((peaks >= low) & (peaks <= high))), peaks > high
    over = f", the largest {100 * (peaks[above] / high[above]).max() - 100:.0f} % over" if above.any() else ""
    rest = h - b.xi * np.interp(t, r["time"], r["weight"])  # H less the ride-up part
    return [
        (f"ice on the face ({len(r['time'])} frames)",
         f"weight mean {r['weight'].mean() / 1e3:.1f} kN, largest {r['weight'].max() / 1e3:.1f} kN (ISO height Z "
         f"{r['equivalent_height'].mean():.2f} m mean, {r['equivalent_height'].max():.2f} m largest); highest ice "
         f"{r['top'].max():.2f} m above water"),
        ("H peaks against ISO with the measured ride-up",
         f"{inside} of {len(peaks)} within (H_B + xi W)/(1 - ...), H_B {b.horizontal_2d / 1e3:.0f}-"
         f"{b.horizontal_iso / 1e3:.0f} kN, xi {b.xi:.2f}; {int(above.sum())} above{over}; "
         f"{int(np.sum(peaks < low))} below"),
        ("H mean less the ride-up part xi W", f"{rest.mean() / 1e3:.1f} kN "
         f"({100 * rest.mean() / b.horizontal_2d:.0f} % of the 2D breaking load)"),
    ]


def cone_rows(case: Case, k: int, cyc: dict, friction: float) -> list[tuple[str, str]]:
    """The H peaks of cone k against ISO 19906's cone breaking term (Croasdale, physics.md §7.1): from its 2D
    part xi V w to xi V (w + pi^2 L_c / 4), w the water-line diameter; ride-up terms not included."""
    cone = case.structure[k]
    b = iso_breaking_load(case, cone.slope_deg, 2.0 * cone.radius, friction)
    peaks = np.asarray(cyc["peak_values"])
    if not len(peaks):
        return []
    inside = int(np.sum((peaks >= b.horizontal_2d) & (peaks <= b.horizontal_iso)))
    return [("H peaks against ISO's cone breaking load",
             f"{inside} of {len(peaks)} within xi V w - xi V (w + pi^2 L_c/4) = {b.horizontal_2d / 1e3:.0f}-"
             f"{b.horizontal_iso / 1e3:.0f} kN (xi {b.xi:.2f}, L_c {b.characteristic_length:.2f} m; no ride-up "
             f"terms), {int(np.sum(peaks > b.horizontal_iso))} above, {int(np.sum(peaks < b.horizontal_2d))} below; "
             f"median peak {np.median(peaks) / b.horizontal_iso:.2f} x the ISO term")]


def bow_resistance(case: Case, k: int):
    """(Lindqvist's resistance of wedge bow k as a function of the speed, its friction mu, the stem-to-shoulder
    length 0.5 B / tan(alpha) [m], the modelled waterline length [m])."""
    bow, ice = case.structure[k], case.ice
    mu = bow.friction if bow.friction is not None else case.contact.ice_structure_friction
    entrance = 0.5 * bow.width / math.tan(math.radians(bow.entrance_deg))
    length = wedge_bow_length(bow.width, bow.length_below, bow.slope_deg, bow.entrance_deg, bow.parallel_length)

    def resistance(speed: float):
        return lindqvist_resistance(thickness=ice.thickness, flexural_strength=ice.flexural_strength,
                                    youngs_modulus=ice.youngs_modulus, poisson_ratio=ice.poisson_ratio,
                                    beam=bow.width, draft=bow.length_below, length=length, stem_deg=bow.slope_deg,
                                    entrance_deg=bow.entrance_deg, speed=speed, friction=mu,
                                    water_density=case.water.density, ice_density=ice.density,
                                    gravity=case.run.gravity)

    return resistance, mu, entrance, length


def resistance_rows(case: Case, k: int, t: np.ndarray, h: np.ndarray, start: int) -> list[tuple[str, str]]:
    """The mean H of wedge bow k, once its shoulders are in the ice, against Lindqvist's level-ice resistance
    (analysis.resistance): its breaking part (crushing + bending, with his speed factor), and that plus the
    submersion of the modelled waterline length (bow and parallel body: the model ends there)."""
    bow = case.structure[k]
    if bow.path is not None or not isinstance(bow.velocity, (int, float)) or case.run.gravity <= 0 \
            or not case.water.enabled:
        return []  # not the straight push through floating ice that the formula is for
    speed = bow.velocity + approach_drift(case, bow)
    resistance, mu, entrance, length = bow_resistance(case, k)
    r = resistance(speed)
    full = t >= t[start] + entrance / speed  # the shoulders have reached the ice edge
    if not np.any(full):
        return [("H against Lindqvist", f"the bow's shoulders ({entrance:.1f} m behind the stem) did not reach the "
                                         f"ice; Lindqvist's breaking resistance {r.breaking / 1e3:.1f} kN")]
    mean = float(np.mean(h[full]))
    return [("H mean against Lindqvist",
             f"{mean / 1e3:.1f} kN from {t[full][0]:.1f} s (shoulders in the ice) = {mean / r.breaking:.2f} x his "
             f"breaking resistance (R_c {r.crushing / 1e3:.1f} + R_b {r.bending / 1e3:.1f} kN, x {r.breaking / (r.crushing + r.bending):.2f} "
             f"at {speed:.2f} m/s: {r.breaking / 1e3:.1f} kN), {mean / (r.breaking + r.submersion_dynamic):.2f} x "
             f"that plus the submersion of the modelled {length:.1f} m ({r.submersion_dynamic / 1e3:.1f} kN); "
             f"psi {r.normal_angle_deg:.1f} deg, mu {mu:.2f}")]


def yaw_rows(case: Case, k: int, loads: dict, start: int) -> list[tuple[str, str]]:
    """A structure turning under its ice moment ('yaw' in [structure.dynamics]): its yaw beyond its path's
    heading per 10 s, when it stays within 5 deg of it (a weathervaning vessel turned into the drift), and
    the angular-momentum balance of the records (analysis.loads.run_yaw_balance)."""
    t, psi, rate, mz = loads["time"], loads["yaw_deg"], loads["yaw_rate_deg_per_s"], loads["mz"]
    within = settling_time(t, psi, 0.0, 5.0)
    per = "; ".join(f"{a:.0f} s: {np.interp(a, t, psi):.1f}" for a in np.arange(0.0, t[-1] + 1e-9, 10.0))
    bal = run_yaw_balance(loads, case.structure[k].dynamics)
    sel = np.arange(len(t)) >= start
    return [("yaw beyond the path's heading [deg]", f"{per}; largest rate {np.abs(rate).max():.2f} deg/s; "
                                                     + (f"within 5 deg from {within:.1f} s" if within is not None
                                                        else f"not within 5 deg at the end ({psi[-1]:.1f})")),
            ("ice moment about the reference point", f"M_z mean {mz[sel].mean() / 1e3:.0f} kN m (largest "
                                                      f"{mz[np.argmax(np.abs(mz))] / 1e3:.0f}); angular impulse "
                                                      f"{bal['ice_angular_impulse'] / 1e6:.2f} MN m s = I dpsi' "
                                                      f"{bal['inertia_rate_change'] / 1e6:.2f} + restoring "
                                                      f"{bal['restoring_impulse'] / 1e6:.2f} MN m s")]


def transit_rows(case: Case, k: int, loads: dict, start: int) -> list[tuple[str, str]]:
    """A wedge bow under its own thrust ([structure.dynamics] with a bollard pull): its speed and resistance
    (the load against its heading) once its shoulders are in the ice, against Lindqvist's resistance at that
    speed and the speed at which the net thrust meets his resistance (analysis.resistance.attainable_speed)."""
    dyn = case.structure[k].dynamics
    if dyn.bollard_pull <= 0.0 or "velocity_along" not in loads or not case.water.enabled or case.run.gravity <= 0:
        return []
    t, u, q = loads["time"], loads["velocity_along"], loads["displacement_along"]
    # The resistance is the load against the heading (not |H|: the sides' lateral loads would add to it).
    heading = np.radians(loads["heading_deg"])
    h = -(loads["fx"] * np.cos(heading) + loads["fy"] * np.sin(heading))
    resistance, _, entrance, length = bow_resistance(case, k)
    v_b = attainable_speed(dyn.bollard_pull, dyn.open_water_speed, lambda v: resistance(v).breaking)
    v_t = attainable_speed(dyn.bollard_pull, dyn.open_water_speed, lambda v: resistance(v).total)
    full = (q >= q[start] + entrance) & (np.arange(len(t)) >= start)  # the shoulders have reached the ice edge
    out = [("speed in the ice", f"{u[start]:.2f} m/s at first contact; per 5 s: " + "; ".join(
        f"{a:.0f}-{a + 5:.0f} s: {u[(t >= a) & (t < a + 5)].mean():.2f}" for a in np.arange(0.0, t[-1], 5.0)
        if np.any((t >= a) & (t < a + 5))))]
    if not np.any(full):
        return out + [("speed against Lindqvist", f"the shoulders ({entrance:.1f} m behind the stem) did not reach "
                                                   f"the ice edge")]
    # The settled part: the second half of the time with the shoulders in the ice.
    first = int(np.argmax(full))
    settled = np.arange(len(t)) >= first + (len(t) - first) // 2
    speed, mean_h = float(u[settled].mean()), float(h[settled].mean())
    r = resistance(speed)
    fmt = lambda v: f"{v:.2f} m/s" if v is not None else "none (stuck: it rams)"  # noqa: E731
    return out + [
        ("settled speed against Lindqvist",
         f"{speed:.2f} m/s (std {u[settled].std():.2f}) from {t[settled][0]:.1f} s; net thrust there "
         f"{net_thrust(speed, dyn.bollard_pull, dyn.open_water_speed) / 1e3:.1f} kN of T_B "
         f"{dyn.bollard_pull / 1e3:.0f} kN (v_ow {dyn.open_water_speed:g} m/s); Lindqvist's resistance meets it "
         f"at {fmt(v_b)} (crushing + bending) or {fmt(v_t)} (plus the submersion of the modelled {length:.1f} m)"),
        ("settled resistance against Lindqvist",
         f"{mean_h / 1e3:.1f} kN against the heading (the net thrust less m du/dt: "
         f"{(net_thrust(speed, dyn.bollard_pull, dyn.open_water_speed) - dyn.per_axis('mass')[0] * np.polyfit(t[settled], u[settled], 1)[0]) / 1e3:.1f} kN) "
         f"= {mean_h / r.breaking:.2f} x his breaking resistance at {speed:.2f} m/s "
         f"({r.breaking / 1e3:.1f} kN), {mean_h / r.total:.2f} x with the submersion ({r.total / 1e3:.1f} kN)")]


def approach_drift(case: Case, s) -> float:
    """The ice's starting drift towards structure s [m/s] (along -heading; 0 for ice at rest). Drifting floes
    slow down once they touch, so the envelope at this speed is an upper bound on their indentation."""
    mesh = mesh_case(case)
    v = np.atleast_2d(start_velocity(case, mesh, particle_thickness(case, mesh)))  # (floe by floe: per particle)
    a = math.radians(s.heading_deg)
    return float(np.max(-(v[:, 0] * math.cos(a) + v[:, 1] * math.sin(a))))  # the fastest bounds them all


def crushing_rows(case: Case, k: int, t: np.ndarray, h: np.ndarray, start: int) -> list[tuple[str, str]]:
    """The largest H against the crushing bound p_c h w(t) of sphere or cylinder k (analysis.crushing)."""
    sphere, level, thickness = case.structure[k], case.water.level, case.ice.thickness
    p_c = crushing_pressure(case, sphere)
    if p_c <= 0.0 or sphere.path is not None or not isinstance(sphere.velocity, (int, float)):
        return []  # no cap, or not the straight, constant-speed push the envelope assumes
    speed = sphere.velocity + approach_drift(case, sphere)
    if speed <= 0.0:
        return []
    contact_start = t[start - 1] if start > 0 else 0.0  # the last load-free row
    centre = reference_point(sphere, level)[2] - level
    mu = sphere.friction if sphere.friction is not None else case.contact.ice_structure_friction
    env = crushing_envelope(t, contact_start, speed, sphere.radius, centre, p_c, thickness)
    env_mu = crushing_envelope(t, contact_start, speed, sphere.radius, centre, p_c, thickness, mu)
    i = int(np.argmax(h))
    after = t >= contact_start + 1.0  # from 0.5 m of indentation at 0.5 m/s, where the chord spans particles
    mean = (f"; mean H/bound from {contact_start + 1.0:.1f} s: {np.mean(h[after] / env[after]):.2f} (normal), "
            f"{np.mean(h[after] / env_mu[after]):.2f} (with friction)" if after.sum() > 10 else "")
    return [("largest H against the crushing bound p_c h w(t)",
             f"{h[i] / 1e3:.0f} kN at {t[i]:.2f} s = {100 * h[i] / env[i]:.1f} % of {env[i] / 1e3:.0f} kN "
             f"(p_c {p_c / 1e6:.2f} MPa, chord {env[i] / (p_c * thickness):.2f} m), {100 * h[i] / env_mu[i]:.1f} % "
             f"of p_c h (w + 2 mu delta) = {env_mu[i] / 1e3:.0f} kN (mu {mu:g}){mean}")]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run", type=Path)
    ap.add_argument("--structure", default=None)
    ap.add_argument("--friction", type=float, default=0.25, help="ice-structure friction for the face slope")
    args = ap.parse_args()
    try:
        names = list(RunDir(args.run).summary.get("structures") or {})
    except RunDirError as exc:
        ap.error(str(exc))
    if not names:
        ap.error(f"run = '{args.run}': the run has no structures (summary.json 'structures' is empty)")
    if args.structure is not None and args.structure not in names:
        ap.error(f"--structure = '{args.structure}': allowed {', '.join(names)}")
    print("| quantity | rmib |\n|---|---|")
    for key, value in rows(args.run, args.structure, args.friction):
        print(f"| {key} | {value} |")


if __name__ == "__main__":
    main()
