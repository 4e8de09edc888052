"""The calibration table of docs/validation.md with and without the stencil weights, and the edge reading
of T5d.

    python scripts/stencil_weight_table.py [--large]      # --large adds the 84k and 265k node meshes (~7 min)
    python scripts/stencil_weight_table.py --edge         # T5d's strip at 1 kN/m: stress read along the band
    python scripts/stencil_weight_table.py --edge --set bond.edge_flexural_factor=false

Table: per mesh (E = 1 GPa, nu = 0.33, h = 0.3 m, no cache), the flexural factors unweighted and weighted
(max (p99), median), the worst bond over the median stencil, the share of weights on the box, the outline
bonds' factor c_F,e, the calibration's time and the weights' fit's share of it. Edge: the T5d strip (56 x 16 m, l = 0.7 m) under a
1 kN/m band load, unbreakable strengths, static after 4 s: the most loaded bond over Hetenyi's plate stress
6 M(0)/h^2, at the edges and inside, and the first-failure load that reading predicts with each bond's
flexural factor; the plate strip's (Levy's) stresses; the edge's own stress E h kappa_tt / 2 from the
curvature of the edge line (M_nn = 0 there), the outline bonds' reading of it and the edge stress at which
the edge first fails.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

import rmib.calibration as cal_mod
from rmib.calibration import Calibration, Material, calibrate
from rmib.mesh import generate_mesh, rectangle_outline, regular_triangular_lattice
from rmib.validation.plates import even_fit, floating_strip_band_load, hetenyi_band_load

ICE = Material(youngs_modulus=1e9, poisson_ratio=0.33, thickness=0.3, tensile_strength=0.5e6, flexural_strength=0.5e6)


def table(large: bool) -> None:
    meshes = [("regular lattice (30 x 30 m at 1 m)", lambda: regular_triangular_lattice(30, 30, 1.0)),
              ("q30 + 30 Lloyd, 60 x 30 m at 0.82 m", lambda: generate_mesh(rectangle_outline(60, 30), 0.82, lloyd_iterations=30)),
              ("raw q30", lambda: generate_mesh(rectangle_outline(60, 30), 0.82, lloyd_iterations=0)),
              ("150 x 300 m at 1.8 m (thesis mesh)", lambda: generate_mesh(rectangle_outline(150, 300), 1.8, lloyd_iterations=30))]
    if large:
        meshes += [(f"150 x 300 m at {s} m", lambda s=s: generate_mesh(rectangle_outline(150, 300), s, lloyd_iterations=30))
                   for s in (0.8, 0.45)]
    fit_time = []
    fit = cal_mod.stencil_weights

    def timed(*args, **kwargs):
        t = time.perf_counter()
        out = fit(*args, **kwargs)
        fit_time.append(time.perf_counter() - t)
        return out

    cal_mod.stencil_weights = timed
    print("| mesh | nodes | c_F unweighted: max (p99), median | c_F weighted: max (p99), median | worst / median "
          "| weights on a bound | c_F,e | calibration (fit) |")
    for name, make in meshes:
        mesh = make()
        t = time.perf_counter()
        c = calibrate(mesh, ICE, use_cache=False)
        row(name, len(mesh.points), c, f"{time.perf_counter() - t:.1f} s ({fit_time[-1]:.1f} s)")
    from rmib.simulation import Simulation

    sim = Simulation("default", device="cpu")
    row("default case (60 x 60 m, 0.5 m disk)", sim.model.particle_count,
        Calibration.from_dict(sim.model.info["calibration"]), "(cache)")


def row(name: str, nodes: int, c: Calibration, timing: str) -> None:
    print(f"| {name} | {nodes} | {c.flexural_factor_unweighted:.2f} ({c.flexural_factor_p99_unweighted:.2f}), "
          f"{c.flexural_factor_median_unweighted:.2f} | {c.flexural_factor:.2f} ({c.flexural_factor_p99:.2f}), "
          f"{c.flexural_factor_median:.2f} | {c.flexural_factor_unweighted / c.flexural_factor_median_unweighted:.2f} "
          f"-> {c.flexural_factor / c.flexural_factor_median:.2f} | {c.stencil_weight_bound_fraction:.2f} | "
          f"{c.edge_flexural_factor:.3f} | {timing} |",
          flush=True)


def edge(overrides: list[str]) -> None:
    from rmib.sim.model import SYM6_INDEX
    from rmib.validation import specimen

    sp = specimen(quick=False, overrides=["ice.flexural_strength=1e12", "ice.tensile_strength=1e12", *overrides],
                  device="cpu")
    ice, water = sp.material()
    h, nu = ice.thickness, ice.poisson_ratio
    D = ice.youngs_modulus * h**3 / (12 * (1 - nu**2))
    beta = (water.density * 9.81 / (4 * D)) ** 0.25
    c, P, width, half = 1.0, 1000.0, 16.0, 5.0 / beta
    plate = 6 * (P / (2 * c)) * hetenyi_band_load(D, water.density * 9.81, c)[0] / h**2
    sim = sp.simulation({"name": "T5d-edge", "mesh": {"width": 2 * half, "height": width, "origin": [-half, -width / 2],
                                                      "spacing": 0.7},
                         "bond": {"breakable": True}, "contact": {"detection": "none"}, "water": {"heave_damping_ratio": 1.0},
                         "load": [{"shape": "box", "min": [-c, -1e9], "max": [c, 1e9], "force": [0, 0, -P * width],
                                   "ramp_time": 1.0}], "run": {}})
    sim.advance(4.0)
    S = sim.state.particle_stress.numpy()[:, SYM6_INDEX].astype(np.float64)
    pts, bonds = sim.mesh.points, sim.mesh.bonds
    d = pts[bonds[:, 1]] - pts[bonds[:, 0]]
    e = np.c_[d / np.linalg.norm(d, axis=1)[:, None], np.zeros(len(d))]
    read = np.maximum(*(np.abs(np.einsum("bi,bij,bj->b", e, S[bonds[:, k]], e)) for k in (0, 1)))
    mid = pts[bonds].mean(axis=1)
    band = np.abs(mid[:, 0]) < c
    outline = sim.mesh.bond_is_boundary
    c_f = sim.model.flexural_factor
    scale = sim.model.bond_flexural_scale.numpy().astype(np.float64)
    factor = c_f * (scale if len(scale) else np.ones(len(bonds)))  # each bond's flexural factor
    # The edge's own stress, from the edge line's curvature: sigma_tt = E h kappa_tt / 2 where M_nn = 0.
    z = sim.state.particle_u.numpy()[:, 2].astype(np.float64)
    edge_stress = np.full(len(bonds), np.nan)
    for side in (-width / 2, width / 2):
        line = sim.mesh.node_is_boundary & (np.abs(pts[:, 1] - side) < 1e-6) & (np.abs(pts[:, 0]) < 4.0)
        curvature = even_fit(pts[line, 0], z[line]).deriv(2)  # the load is symmetric about x = 0
        on = band & outline & (np.abs(mid[:, 1] - side) < 1e-6)
        edge_stress[on] = ice.youngs_modulus * h / 2 * np.abs(curvature(mid[on, 0]))
    for what, sel in (("outline bonds", band & outline), ("inside", band & ~outline)):
        first = np.argmin(np.where(sel, factor / read, np.inf))
        print(f"{what}: most loaded bond {read[sel].max() / plate:.3f} x the plate stress; first failure predicted "
              f"at {factor[first] * plate / read[first]:.3f} x Hetenyi's load (its factor {factor[first]:.3f}, "
              f"c_F = {c_f:.3f})")
    on = band & outline
    levy = floating_strip_band_load(D, nu, water.density * 9.81, c, width / 2, np.array([0.0, width / 2]))
    levy_edge = 6 * levy.m_xx[1] * P / (2 * c) / h**2
    print(f"plate strip (Levy): edge stress {levy_edge / plate:.3f} x Hetenyi's, centre line "
          f"{levy.m_xx[0] / levy.m_xx[1] * levy_edge / plate:.3f} x")
    print(f"edge stress from the edge line's curvature: {np.nanmax(edge_stress) / plate:.3f} x Hetenyi's "
          f"({np.nanmax(edge_stress) / levy_edge:.3f} x Levy's); outline "
          f"bonds read {np.min(read[on] / edge_stress[on]):.3f}-{np.max(read[on] / edge_stress[on]):.3f} x it; "
          f"an edge first fails at {np.min(factor[on] * edge_stress[on] / read[on]):.3f} x sigma_f of its own stress")


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--large", action="store_true")
    parser.add_argument("--edge", action="store_true")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="case override for --edge (e.g. bond.edge_flexural_factor=false)")
    args = parser.parse_args()
    edge(args.set) if args.edge else table(args.large)
