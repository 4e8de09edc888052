"""The table and figure of docs/cases.md's compliant-cylinder study, from a sweep's run directories.

    python scripts/vibration_table.py runs/sweeps/compliant_cylinder_speed [--plot docs/results/compliant_cylinder_speed.png]
    python scripts/vibration_table.py runs/sweeps/compliant_cylinder_lock_in --series FIG.png --speeds 0.02,0.06,0.12,0.4

Per completed run with [structure.dynamics] on its first structure: from 2 s after the first contact on, the
load against the motion H (mean, std, peak), the displacement against the motion q (mean, std), the static
part F/k, and the vibration beyond it, q - F/k (std, and the peak of its Welch spectrum: 128-row segments);
the structure's velocity q' (std, and its ratio to the ice speed v: near 1/sqrt 2 where the structure's speed
swings through the ice's, as in frequency lock-in) and the share of the time the structure stands still or
moves back (v - q' <= 0, v the path's speed); whether the crushing depends on the rate
(contact.crushing_rate with factors that differ).
"""

from __future__ import annotations

import argparse
import csv
import json
import math
from pathlib import Path

import numpy as np
from scipy.signal import detrend, welch


def run_rows(sweep_dir: Path, settle: float = 2.0) -> list[dict]:
    out = []
    for d in sorted((sweep_dir / "runs").glob("*/")):
        try:
            summary = json.loads((d / "summary.json").read_text())
            case = json.loads((d / "case.json").read_text())
        except (OSError, ValueError):
            continue
        structure = case["structure"][0] if isinstance(case["structure"], list) else case["structure"]
        if summary.get("status") != "completed" or not structure.get("dynamics"):
            continue
        name = next(iter(summary["structures"]))
        with open(d / "loads.csv") as fh:
            rows = list(csv.DictReader(fh))
        t = np.array([float(r["time"]) for r in rows])
        a = math.radians(structure["heading_deg"])
        h = -(np.array([float(r["fx"]) for r in rows]) * math.cos(a) + np.array([float(r["fy"]) for r in rows]) * math.sin(a))
        q = -np.array([float(r["displacement_along"]) for r in rows])
        qdot = -np.array([float(r["velocity_along"]) for r in rows])
        k, m = structure["dynamics"]["stiffness"], structure["dynamics"]["mass"]
        k, m = (k if isinstance(k, (int, float)) else k[0]), (m if isinstance(m, (int, float)) else m[0])
        w = t >= summary["structures"][name]["contact_start_time"] + settle
        vibration = q[w] - h[w] / k
        fs = (len(t) - 1) / (t[-1] - t[0])
        freq, power = welch(detrend(vibration), fs=fs, nperseg=min(len(vibration), 128))
        factors = ((case.get("contact") or {}).get("crushing_rate") or {}).get("factor") or [1.0]
        out.append({"v": structure["velocity"], "k": k, "rate": len(set(factors)) > 1, "f_n": math.sqrt(k / m) / (2 * math.pi),
                    "window": float(t[w][-1] - t[w][0]), "h_mean": h[w].mean(), "h_std": h[w].std(),
                    "h_peak": h.max(), "q_mean": q[w].mean(), "static": (h[w] / k).mean(), "q_std": q[w].std(),
                    "vib_std": vibration.std(), "vib_peak": float(freq[1 + np.argmax(power[1:])]),
                    "spectrum": (freq, power), "broken": summary["broken_bond_count"], "qdot_std": qdot[w].std(),
                    "standstill": float(np.mean(structure["velocity"] - qdot[w] <= 0.0)),
                    "series": (t, q, qdot)})
    return sorted(out, key=lambda r: (r["k"], not r["rate"], r["v"]))


def table(rows: list[dict]) -> str:
    lines = ["| v [m/s] | f_n [Hz] | window [s] | H mean [MN] | H std [MN] | H peak [MN] | q mean [mm] | F/k mean [mm] "
             "| q std [mm] | q − F/k std [mm] | its spectral peak [Hz] | broken bonds | q' std [m/s] | q' std / v "
             "| stands still [%] | crushing |", "|---" * 16 + "|"]
    for r in rows:
        peak = "—" if r["f_n"] > 20.0 else f"{r['vib_peak']:.2f}"  # the all-but-rigid spring: nothing rings
        lines.append(f"| {r['v']} | {r['f_n']:.3g} | {r['window']:.1f} | {r['h_mean'] / 1e6:.2f} | {r['h_std'] / 1e6:.2f} "
                     f"| {r['h_peak'] / 1e6:.2f} | {r['q_mean'] * 1e3:.2f} | {r['static'] * 1e3:.2f} | {r['q_std'] * 1e3:.2f} "
                     f"| {r['vib_std'] * 1e3:.2f} | {peak} | {r['broken']} | {r['qdot_std']:.3f} "
                     f"| {r['qdot_std'] / r['v']:.2f} | {100 * r['standstill']:.0f} "
                     f"| {'rate-dependent' if r['rate'] else 'rate-independent'} |")
    return "\n".join(lines)


def plot(rows: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 2, figsize=(11, 4))
    soft = [r for r in rows if r["f_n"] <= 20.0]
    rated = any(r["rate"] for r in rows)  # a study of rate laws: draw the rate-independent runs dashed
    for r in soft:
        law = (" rate-dependent" if r["rate"] else " rate-independent") if rated else ""
        ax[0].semilogy(*r["spectrum"], ls="-" if r["rate"] or not rated else "--", label=f"v = {r['v']} m/s{law}")
    for f_n in sorted({round(r["f_n"], 3) for r in soft}):
        ax[0].axvline(f_n, color="k", ls=":", lw=1)
    ax[0].set(xlabel="frequency [Hz]", ylabel="PSD of q - F/k [m²/Hz]")
    ax[0].set_title("vibration beyond the static response (dotted: f_n)", fontsize=9)
    for k, rate in sorted({(r["k"], r["rate"]) for r in rows}):
        rr = [r for r in rows if r["k"] == k and r["rate"] == rate]
        law = (", rate-dependent" if rate else ", rate-independent") if rated else ""
        ax[1].errorbar([r["v"] for r in rr], [r["h_mean"] / 1e6 for r in rr], yerr=[r["h_std"] / 1e6 for r in rr],
                       marker="o", capsize=3, label=f"f_n = {rr[0]['f_n']:.3g} Hz{law}")
    ax[1].set(xscale="log", xlabel="ice speed [m/s]", ylabel="H mean ± std [MN]")
    from matplotlib.ticker import NullFormatter, ScalarFormatter

    ax[1].set_xticks(sorted({r["v"] for r in rows}))  # the speeds run, plainly written
    ax[1].xaxis.set_major_formatter(ScalarFormatter())
    ax[1].xaxis.set_minor_formatter(NullFormatter())
    ax[1].set_title("ice load, 2 s after the first contact on", fontsize=9)
    for a in ax:
        a.grid(alpha=0.3)
        a.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def plot_series(rows: list[dict], speeds: list[float], path: Path) -> None:
    """Per ice speed, the displacement q and the structure's speed into the ice v - q' over time, every run
    at that speed (rate-dependent red, rate-independent grey)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(len(speeds), 2, figsize=(13, 2.3 * len(speeds)), sharex=True, squeeze=False)
    for row, v in enumerate(speeds):
        for r in (r for r in rows if math.isclose(r["v"], v) and r["f_n"] <= 20.0):
            t, q, qdot = r["series"]
            colour, label = ("C3", "rate-dependent") if r["rate"] else ("0.6", "rate-independent")
            ax[row, 0].plot(t, q * 1e3, lw=0.7, color=colour, label=label)
            ax[row, 1].plot(t, v - qdot, lw=0.7, color=colour, label=label)
        ax[row, 0].set_ylabel(f"v = {v} m/s\nq [mm]")
        ax[row, 1].set_ylabel("v − q' [m/s]")
        ax[row, 1].axhline(0.0, color="k", lw=0.5)
        for a in ax[row]:
            a.grid(alpha=0.3)
    ax[0, 0].legend(fontsize=8, loc="upper left")
    ax[0, 0].set_title("displacement against the motion (the ice pushes it back)", fontsize=9)
    ax[0, 1].set_title("the structure's speed into the ice (0: it stands still)", fontsize=9)
    for a in ax[-1]:
        a.set_xlabel("time [s]")
    fig.tight_layout()
    fig.savefig(path, dpi=90)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("sweep_dir", type=Path)
    parser.add_argument("--plot", type=Path, default=None)
    parser.add_argument("--series", type=Path, default=None, help="time series of q and v - q' at --speeds")
    parser.add_argument("--speeds", default="", help="comma-separated ice speeds for --series [m/s]")
    args = parser.parse_args()
    rows = run_rows(args.sweep_dir)
    print(table(rows))
    if args.plot:
        plot(rows, args.plot)
    if args.series:
        speeds = [float(v) for v in args.speeds.split(",") if v] or sorted({r["v"] for r in rows})
        plot_series(rows, speeds, args.series)


if __name__ == "__main__":
    main()
