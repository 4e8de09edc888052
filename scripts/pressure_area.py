"""Local pressures on a pier: peak mean pressure against panel area on a crushing vertical cylinder.

    python scripts/pressure_area.py [--duration 8] [--spacing 0.5] [--out docs/results/pressure_area.json]
    python scripts/pressure_area.py --mesh-study 0.7,0.5,0.35 [--out docs/results/pressure_area_mesh.json]
    python scripts/pressure_area.py --seed-study 2,3 [--out docs/results/pressure_area_seeds.json]

The vertical_cylinder preset's pier (D = 10 m, 0.3 m ice, ISO crushing pressure for w = 10 m, 0.5 m/s) in a
30 x 16 m field with a 0.5 m band in front of it, run twice: uniform ice, and ice whose crushing strength
varies (ice.strength_variation: cv 0.3, correlation length 1 m, crushing = true). Panels on its face: nested
ones centred on the stagnation line, 0.5-8 m wide, and eight adjacent 1 m strips across +-4 m, each over its
nominal area (width x h). Writes, per run, every panel's peak pressures and the fit p = C A^e of the nested
ones at least two particles wide (rmib.analysis.panels.pressure_area), and for the strips how far their peaks fall apart in time
(the non-simultaneous failure that makes a small area's peak pressure higher than a large one's).
`--mesh-study` runs the uniform ice alone at each band spacing instead, to show how much of the curve is the
mesh's; `--seed-study` the varied ice alone with other seeds of its strength field (the realisations' scatter).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from rmib.analysis.panels import pressure_area
from rmib.config import load_case
from rmib.io.results import read_csv_columns
from rmib.runner import run_case

H = 0.3
NESTED = (0.5, 1.0, 2.0, 4.0, 8.0)
VARIED = "ice.strength_variation={{cv=0.3, correlation_length=1.0, seed={seed}, crushing=true}}"
STRIPS = np.arange(-4.0, 4.0, 1.0)


def panels() -> str:
    """The panels as a --set value: x (forward, the face's front at 5 m) 2.5-7 m, z +-1 m about the water line."""
    boxes = [f"{{name='w{w:g}',lo=[2.5,{-w / 2},-1],hi=[7,{w / 2},1],area={w * H}}}" for w in NESTED]
    boxes += [f"{{name='s{k}',lo=[2.5,{y},-1],hi=[7,{y + 1.0},1],area={H}}}" for k, y in enumerate(STRIPS)]
    return "structure.panels=[" + ",".join(boxes) + "]"


def run(label: str, extra: list[str], duration: float, spacing: float, out_dir: Path) -> dict:
    case = load_case("vertical_cylinder", [
        "mesh.width=30", "mesh.height=16", "mesh.origin=[-15,0]", "mesh.spacing=2.0", "mesh.lloyd_iterations=5",
        f"mesh.refine=[{{kind='band', p0=[0,0], p1=[0,{0.5 * duration + 2}], half_width=7, spacing={spacing}}}]",
        "structure.center=[0,-5.5]", f"run.duration={duration}", "run.output_interval=2.0", "run.load_interval=0.02",
        panels(), *extra])
    summary = run_case(case, out_dir / label, progress=False, crack_map=False)
    s = summary["structures"]["cylinder"]
    table = s["panels"]
    # The fit over panels at least two particles wide (a narrower one reads one or two particles' caps: its
    # pressure is the mesh's, not the ice's); every panel is in the table.
    nested = {k: v for k, v in table.items() if k.startswith("w") and float(k[1:]) >= 2 * spacing}
    cols = read_csv_columns(out_dir / label / "panels.csv")
    keep = cols["time"] > 2.0  # the face in contact across the strips' width
    strips = np.array([cols[f"s{k}_pressure"][keep] for k in range(len(STRIPS))])
    peak_times = cols["time"][keep][np.argmax(strips, axis=1)]
    return {
        "particles": summary["particle_count"], "wall_s": summary["wall_s"],
        "fy_mean_settled": s["fy_mean_settled"], "crushing_pressure": s["model"]["crushing_pressure"]
        if "model" in s else None,
        "panels": {k: {key: v[key] for key in ("area", "pressure_mean", "pressure_peak", "pressure_step_peak")}
                   for k, v in table.items()},
        "fit_step_peak": pressure_area(nested, "pressure_step_peak"),
        "fit_interval_peak": pressure_area(nested, "pressure_peak"),
        "strips": {"peak_pressure": strips.max(axis=1).tolist(), "peak_time": peak_times.tolist(),
                   "mean_pressure": strips.mean(axis=1).tolist(),
                   # the 8 m band's own peak against the mean of its strips' peaks
                   "band_peak_over_mean_strip_peak": float(strips.mean(axis=0).max() / strips.max(axis=1).mean())},
    }


def study(cases: list, duration: float, out_dir: Path, out: str, facts: dict) -> None:
    """Run each (key, title, run label, overrides, band spacing) of a study, print its fit and nested peaks, and
    write {'duration', **facts, 'runs': {key: run's result}} to `out`."""
    results = {"duration": duration, **facts, "runs": {}}
    for key, title, label, extra, spacing in cases:
        r = results["runs"][key] = run(label, extra, duration, spacing, out_dir)
        fit = r["fit_step_peak"]
        print(f"{title}: {r['particles']} particles, {r['wall_s']:.0f} s wall; step-peak p = "
              f"{fit['coefficient'] / 1e6:.2f} A^{fit['exponent']:.2f} MPa over {len(fit['areas'])} panels; "
              + ", ".join(f"{k} {v['pressure_step_peak'] / 1e6:.2f}" for k, v in r["panels"].items()
                          if k.startswith("w")) + " MPa", flush=True)
    Path(out).write_text(json.dumps(results, indent=1) + "\n")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=8.0)
    parser.add_argument("--spacing", type=float, default=0.5)
    parser.add_argument("--runs", default="runs/pressure_area")
    parser.add_argument("--out", default=None, help="default docs/results/pressure_area.json "
                                                     "(_mesh.json for --mesh-study, _seeds.json for --seed-study)")
    parser.add_argument("--mesh-study", default=None, help="band spacings [m], comma-separated")
    parser.add_argument("--seed-study", default=None, help="seeds of the varied strength field, comma-separated")
    args = parser.parse_args()
    out_dir = Path(args.runs)
    if args.seed_study:
        seeds = [int(x) for x in args.seed_study.split(",")]
        study([(str(seed), f"seed {seed}", f"varied-seed{seed}", [VARIED.format(seed=seed)], args.spacing)
               for seed in seeds], args.duration, out_dir, args.out or "docs/results/pressure_area_seeds.json",
              {"band_spacing": args.spacing})
        return
    if args.mesh_study:
        spacings = [float(x) for x in args.mesh_study.split(",")]
        study([(f"{sp:g}", f"band {sp:g} m", f"uniform-{sp:g}", [], sp) for sp in spacings], args.duration, out_dir,
              args.out or "docs/results/pressure_area_mesh.json", {"thickness": H})
        return
    results = {"duration": args.duration, "band_spacing": args.spacing, "thickness": H,
               "uniform": run("uniform", [], args.duration, args.spacing, out_dir),
               "varied": run("varied", [VARIED.format(seed=1)], args.duration, args.spacing, out_dir)}
    for label in ("uniform", "varied"):
        r = results[label]
        fit = r["fit_step_peak"]
        print(f"{label}: {r['particles']} particles, {r['wall_s']:.0f} s wall; step-peak p = "
              f"{fit['coefficient'] / 1e6:.2f} A^{fit['exponent']:.2f} MPa; interval-peak exponent "
              f"{r['fit_interval_peak']['exponent']:.2f}; strips peak "
              f"{min(r['strips']['peak_pressure']) / 1e6:.2f}-{max(r['strips']['peak_pressure']) / 1e6:.2f} MPa at "
              f"t = {min(r['strips']['peak_time']):.2f}-{max(r['strips']['peak_time']):.2f} s; band peak / mean strip "
              f"peak {r['strips']['band_peak_over_mean_strip_peak']:.2f}")
        for k, v in r["panels"].items():
            if k.startswith("w"):
                print(f"  {k}: A = {v['area']:.2f} m2, mean {v['pressure_mean'] / 1e6:.2f}, interval peak "
                      f"{v['pressure_peak'] / 1e6:.2f}, step peak {v['pressure_step_peak'] / 1e6:.2f} MPa")
    Path(args.out or "docs/results/pressure_area.json").write_text(json.dumps(results, indent=1) + "\n")


if __name__ == "__main__":
    main()
