"""Figure of docs/model.md: a free strip following a wave, against the beam on the water's foundation.

    python scripts/wave_strip_figure.py [--amplitude 0.1]

A free 100 x 4 m strip (l = 1 m, the default case's 0.3 m ice) in a regular wave of lambda = 50 m travelling
along it (tests/test_waves.py), after its two-period ramp and one more period: the centre line's heave
against the infinite beam's W cos(k x - omega t), W = A / (1 + D k^4 / (rho_w g) - rho_i h k / rho_w), the
free-free beam's envelope +-|W(x)| (rmib.validation.plates.free_beam_in_wave, with the heave dashpot: its
ends overshoot W) and the water's surface eta. Writes docs/results/wave_strip_deflection.png.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import rmib  # noqa: E402
from rmib.validation.plates import free_beam_in_wave  # noqa: E402

RHO_W, RHO_I, G, E, H = 1025.0, 920.0, 9.81, 1.0e9, 0.3
OUT = Path(__file__).resolve().parent.parent / "docs" / "results" / "wave_strip_deflection.png"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--amplitude", type=float, default=0.1)
    args = ap.parse_args()
    lam, length, A = 50.0, 100.0, args.amplitude
    sim = rmib.Simulation("default", device="cpu", overrides=[
        f"mesh.width={length}", "mesh.height=4", "mesh.origin=[0,0]", "mesh.spacing=1.0", "mesh.refine=[]",
        "load=[]", "hold=[]", f"water.waves=[{{amplitude={A}, wavelength={lam}}}]", "contact.detection=none"])
    T = sim.model.info["waves"][0]["period"]
    sim.advance(3 * T)
    t = sim.state.time
    X, u = sim.model.particle_X, sim.displacements
    centre = np.abs(X[:, 1] - 2.0) < 0.6
    k, omega = 2 * math.pi / lam, 2 * math.pi / T
    W = A / (1 + E * H**3 / 12 * k**4 / (RHO_W * G) - RHO_I * H * k / RHO_W)
    x = np.linspace(0, length, 400)
    fig, ax = plt.subplots(figsize=(8, 3.2))
    ax.plot(x, A * np.cos(k * x - omega * t), color="0.6", lw=1, label="water surface eta")
    ax.plot(x, W * np.cos(k * x - omega * t), "k--", lw=1, label="beam on the water (infinite)")
    damping = 2 * 0.2 * math.sqrt(RHO_I * H * RHO_W * G)  # the default heave dashpot, per unit area
    envelope = A * free_beam_in_wave(x, E * H**3 / 12, RHO_I * H, RHO_W * G, damping, k, omega, length)
    ax.plot(x, envelope, "k:", lw=1, label="free-free beam's envelope")
    ax.plot(x, -envelope, "k:", lw=1)
    order = np.argsort(X[centre, 0])
    ax.plot(X[centre, 0][order], u[centre, 2][order], "o-", ms=3, lw=1, color="C0", label="rmib, centre line")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("heave [m]")
    ax.set_title(f"free 100 x 4 m strip in a wave A = {A} m, lambda = {lam:g} m, t = {t:.1f} s (3 T)", fontsize=9)
    ax.legend(fontsize=8, loc="lower center")
    fig.tight_layout()
    fig.savefig(OUT, dpi=120)
    print(f"wrote {OUT}")


if __name__ == "__main__":
    main()
