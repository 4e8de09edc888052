"""Validation specimens T1-T5c (physics.md §1.3, §2.3, §3.4) run with the real dynamic code.

Each test builds a case from the base material (so `--set ice.*` / `mesh.spacing` overrides reach it),
drives the simulation quasi-statically with damping, and returns records
{name, measured, expected, unit, rel_tol, passed}. Expected values are computed from the material.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from scipy import optimize, special

from ..config import apply_overrides, build_case
from ..simulation import Simulation


def record(name: str, measured: float, expected: float, unit: str, rel_tol: float, low: float | None = None,
           high: float | None = None) -> dict:
    """A validation record; passes if |measured/expected - 1| <= rel_tol (or within [low, high] x expected)."""
    ratio = measured / expected if expected else math.inf
    if low is not None:
        passed = low <= ratio <= high
    else:
        passed = abs(ratio - 1.0) <= rel_tol
    return {"name": name, "measured": float(measured), "expected": float(expected), "unit": unit,
            "rel_tol": float(rel_tol), "passed": bool(passed and np.isfinite(measured))}


@dataclass(frozen=True)
class Specimen:
    """Base material and mesh spacing of a validation run (overrides applied)."""

    base: dict
    quick: bool
    device: str | None

    @property
    def ice(self) -> dict:
        return self.base.get("ice", {})

    def material(self):
        case = build_case(self.base)
        return case.ice, case.water

    def simulation(self, spec: dict) -> Simulation:
        """Specimen-specific keys on top of the base material; the user's overrides win for ice and the mesh's
        spacing and seed."""
        data = apply_overrides(spec, {})
        for section in ("ice", "water", "bond"):
            data.setdefault(section, {}).update(self.base.get(section, {}))
        for key in ("spacing", "seed"):  # the user's mesh spacing and draw
            if key in self.base.get("mesh", {}):
                data["mesh"][key] = self.base["mesh"][key]
        data["run"].setdefault("duration", 1.0)
        return Simulation(build_case(data, spec.get("name", "specimen")), device=self.device)


def _spacing(sp: Specimen, default: float) -> float:
    return sp.base.get("mesh", {}).get("spacing", default)


def _mid(values: np.ndarray) -> np.ndarray:
    lo, hi = values.min(), values.max()
    return (values > lo + (hi - lo) / 3) & (values < hi - (hi - lo) / 3)


# ----------------------------------------------------------------------------------------------
# T1 uniaxial tension


def t1_tension(sp: Specimen) -> list[dict]:
    ice, _ = sp.material()
    W, H = 60.0, 30.0  # smaller sheets scatter nu by +-0.015 (edge-dominated)
    l = _spacing(sp, 0.82)
    strain = 1.0e-4
    pull_time = 0.6
    v_pull = strain * W / pull_time
    sim = sp.simulation({
        "name": "T1", "water": {"enabled": False},
        "mesh": {"width": W, "height": H, "spacing": l},
        "bond": {"breakable": False, "damping_ratio": 0.5, "bending_damping_ratio": 0.0},
        "hold": [{"shape": "edge", "side": "left", "fix": ["x", "z"]},
                 {"shape": "edge", "side": "right", "fix": ["x", "z"], "velocity": [v_pull, 0.0, 0.0]},
                 {"shape": "box", "min": [-1e-9, -1e-9], "max": [0.51 * l, 0.51 * l], "fix": ["x", "y", "z"]}],
        "run": {"gravity": 0.0, "dt_safety": 0.5},
    })
    pts = sim.mesh.points
    right = pts[:, 0] >= pts[:, 0].max() - 0.5 * l
    sim.advance(pull_time)
    sim.model.particle_fix_velocity.zero_()
    sim.advance(pull_time)
    f = sim.forces()
    u = sim.displacements
    # Extensometer on the middle third (as in a lab test): strains away from the loaded edge rows.
    sel = _mid(pts[:, 0]) & _mid(pts[:, 1])
    eps = np.polyfit(pts[sel, 0], u[sel, 0], 1)[0]
    E_eff = -f[right, 0].sum() / (H * ice.thickness * eps)
    nu_eff = -np.polyfit(pts[sel, 1], u[sel, 1], 1)[0] / eps
    return [record("T1.youngs_modulus", E_eff, ice.youngs_modulus, "Pa", 0.02),
            record("T1.poisson_ratio", nu_eff, 0.33, "-", 0.01 / 0.33)]


# ----------------------------------------------------------------------------------------------
# T2 floating point load (Hertz)


def kei_deflection(r: np.ndarray, load_r: np.ndarray, load_f: np.ndarray, D: float, rho_g: float) -> np.ndarray:
    """Superposed point-load deflections on an infinite floating plate, w = P l^2/(2 pi D) (-kei(r/l))."""
    l_c = (D / rho_g) ** 0.25
    dist = np.linalg.norm(r[:, None, :] - load_r[None, :, :], axis=2)
    return (load_f[None, :] * l_c**2 / (2 * math.pi * D) * -special.kei(dist / l_c)).sum(axis=1)


def t2_floating_load(sp: Specimen) -> list[dict]:
    ice, water = sp.material()
    D = ice.youngs_modulus * ice.thickness**3 / (12 * (1 - ice.poisson_ratio**2))
    rho_g = water.density * 9.81
    l_c = (D / rho_g) ** 0.25
    half = 6.0 * l_c if sp.quick else 8.75 * l_c
    l = _spacing(sp, 1.0)
    P = 1.0e4
    sim = sp.simulation({
        "name": "T2", "water": {"heave_damping_ratio": 1.0, "vertical_drag": 0.0, "skin_drag": 0.0},
        "mesh": {"width": 2 * half, "height": 2 * half, "origin": [-half, -half], "spacing": l},
        "bond": {"breakable": False, "damping_ratio": 0.3, "bending_damping_ratio": 0.0},
        "load": [{"shape": "disk", "center": [0, 0], "radius": 2.0, "force": [0, 0, -P], "ramp_time": 0.5}],
        "run": {"dt_safety": 0.5},
    })
    sim.advance(2.5 if sp.quick else 3.0)
    pts = sim.mesh.points
    w = -sim.displacements[:, 2]
    loaded = (pts**2).sum(axis=1) <= 4.0
    area = sim.mesh.particle_area
    load_f = P * area[loaded] / area[loaded].sum()
    r = np.linalg.norm(pts, axis=1)
    fit = (r >= 3.0) & (r <= min(16.0, half - 2 * l_c))

    def misfit(logD):
        return np.sum((kei_deflection(pts[fit], pts[loaded], load_f, math.exp(logD), rho_g) - w[fit]) ** 2)

    res = optimize.minimize_scalar(misfit, bounds=(math.log(D / 3), math.log(3 * D)), method="bounded")
    D_eff = math.exp(res.x)
    w0 = w[np.argmin(r)]
    w0_ref = kei_deflection(pts[[np.argmin(r)]], pts[loaded], load_f, D, rho_g)[0]
    return [record("T2.flexural_rigidity", D_eff, D, "N m", 0.04),
            record("T2.center_deflection", w0, w0_ref, "m", 0.05)]


# ----------------------------------------------------------------------------------------------
# T3 dry cantilever and T5 cantilever to failure


def _cantilever(sp: Specimen, load: dict, breakable: bool) -> Simulation:
    l = _spacing(sp, 0.5)
    return sp.simulation({
        "name": "cantilever", "water": {"enabled": False},
        "mesh": {"width": 10.0 + 2 * l, "height": 2.0, "origin": [-2 * l, 0.0], "spacing": l},
        "bond": {"breakable": breakable, "damping_ratio": 0.3, "bending_damping_ratio": 0.0},
        "hold": [{"shape": "box", "min": [-1e9, -1e9], "max": [1e-6, 1e9]}],
        "load": [{"shape": "box", "min": [10.0 - 0.51 * l, -1e9], "max": [1e9, 1e9], **load}],
        "run": {"gravity": 0.0, "dt_safety": 0.5, "viscous_damping": 3.0},
    })


def t3_cantilever(sp: Specimen) -> list[dict]:
    ice, _ = sp.material()
    P, L, b, h = 1.0e3, 10.0, 2.0, ice.thickness
    sim = _cantilever(sp, {"force": [0, 0, -P], "ramp_time": 1.0}, breakable=False)
    sim.advance(6.0 if sp.quick else 8.0)
    tip = sim.mesh.points[:, 0] >= L - 0.51 * _spacing(sp, 0.5)
    delta = -sim.displacements[tip, 2].mean()
    beam = 4 * P * L**3 / (ice.youngs_modulus * h**3 * b)
    # physics.md §2.3: beam theory 74.1 mm; 74-85 mm accepted (one-sided free-edge softening).
    return [record("T3.tip_deflection", delta, beam, "m", 0.15, low=0.98, high=1.15)]


def t5_cantilever_failure(sp: Specimen) -> list[dict]:
    """Tip-load ramp to the first bond failure. The failure load is the clamp reaction at that instant (the
    load the beam carries): under a ramp the applied tip load runs ahead of the damped beam's response by
    rate x lag (~3-5 % here), which is a property of the loading, not of the strength."""
    ice, _ = sp.material()
    L, b, h = 10.0, 2.0, ice.thickness
    P_f = ice.flexural_strength * b * h**2 / (6 * L)
    ramp_s = 5.0 if sp.quick else 8.0
    sim = _cantilever(sp, {"rate": [0, 0, -P_f / ramp_s]}, breakable=True)
    load, broken = _first_failure(sim, sim.mesh.points[:, 0] <= 1e-6, 2 * ramp_s)
    mid_x = sim.mesh.points[sim.mesh.bonds[broken]].mean(axis=1)[:, 0] if len(broken) else np.array([np.inf])
    root = float(np.max(mid_x))
    l = _spacing(sp, 0.5)
    return [record("T5.failure_load", load, P_f, "N", 0.10),
            record("T5.crack_distance_from_root", root, 0.0 + 1.5 * l, "m", 0.0, low=-1e9, high=1.0)]


def _first_broken(sim: Simulation) -> tuple[float, np.ndarray]:
    """Time of the first bond failure [s] and the bonds that failed then (inf and none when none has)."""
    bt = sim.state.bond_break_time.numpy()
    if not (bt >= 0).any():
        return math.inf, np.zeros(0, dtype=np.int64)
    first = float(bt[bt >= 0].min())
    return first, np.flatnonzero((bt >= 0) & (bt <= first + 1e-9))


def _first_failure(sim: Simulation, held: np.ndarray, limit_s: float) -> tuple[float, np.ndarray]:
    """Advance until the first bond fails; returns (support reaction at that instant [N], the bonds that broke
    first). The reaction (minus the z force on the held particles) is extrapolated linearly from the last
    two samples before the failure time."""
    times, reactions = [0.0], [0.0]
    while sim.broken_bond_count == 0 and sim.state.time < limit_s:
        sim.advance(0.05, check_every=500)
        if sim.broken_bond_count == 0:
            times.append(sim.state.time)
            reactions.append(-sim.region_force(held)[2])
    first, broken = _first_broken(sim)
    if not len(broken):
        return math.inf, broken
    if len(times) < 2:
        return math.nan, broken  # failed within the first sample: no load history to read
    (t1, t2), (r1, r2) = times[-2:], reactions[-2:]
    return r2 + (r2 - r1) * (first - t2) / (t2 - t1), broken


def t5b_three_point_bending(sp: Specimen) -> list[dict]:
    """Simply supported strip S = 6 m, b = 1 m (pinned line at x = 0, roller line at x = S), line load at
    mid-span ramped to failure: sigma_f = 3 P S / (2 b h^2), P_f = 2 sigma_f b h^2 / (3 S) (physics.md §3.4)."""
    ice, _ = sp.material()
    S, b, h = 6.0, 1.0, ice.thickness
    P_f = 2 * ice.flexural_strength * b * h**2 / (3 * S)
    l = _spacing(sp, 0.25)
    ramp_s = 4.0 if sp.quick else 8.0
    sim = sp.simulation({
        "name": "T5b", "water": {"enabled": False},
        "mesh": {"width": S, "height": b, "origin": [0.0, 0.0], "spacing": l},
        "bond": {"breakable": True, "damping_ratio": 0.3, "bending_damping_ratio": 0.0},
        "hold": [{"shape": "box", "min": [-1e9, -1e9], "max": [1e-6, 1e9]},
                 {"shape": "box", "min": [S - 1e-6, -1e9], "max": [1e9, 1e9], "fix": ["z"]}],
        "load": [{"shape": "box", "min": [0.5 * S - 0.51 * l, -1e9], "max": [0.5 * S + 0.51 * l, 1e9],
                  "rate": [0, 0, -P_f / ramp_s]}],
        "run": {"gravity": 0.0, "dt_safety": 0.5, "viscous_damping": 3.0},
    })
    pts = sim.mesh.points
    held = (pts[:, 0] <= 1e-6) | (pts[:, 0] >= S - 1e-6)
    load, broken = _first_failure(sim, held, 2 * ramp_s)
    mid_x = pts[sim.mesh.bonds[broken]].mean(axis=1)[:, 0] if len(broken) else np.array([np.inf])
    dist = float(np.max(np.abs(mid_x - 0.5 * S)))
    return [record("T5b.failure_load", load, P_f, "N", 0.10),
            record("T5b.crack_distance_from_midspan", dist, 1.5 * l, "m", 0.0, low=-1e9, high=1.0)]


def t5c_floating_patch_failure(sp: Specimen) -> list[dict]:
    """Floating sheet, downward patch load (a = 0.5 m) growing until the first bond fails (physics.md §3.4).

    Westergaard's first radial cracking for a 0.5 m patch is ~26 kN (h = 0.3 m, sigma_f = 0.5 MPa); 21-35 kN
    is the range over patch radii 0.25-1 m, which a lattice of spacing l resolves only to ~l. The first crack
    must be radial: the first broken bond runs round the load (|cos(bond, radius)| < cos 45 deg)."""
    ice, water = sp.material()
    h, E, nu = ice.thickness, ice.youngs_modulus, ice.poisson_ratio
    D = E * h**3 / (12 * (1 - nu**2))
    l_c = (D / (water.density * 9.81)) ** 0.25
    a = 0.5
    # Westergaard (1926) interior load, bottom stress sigma = 0.275 (1 + nu) P / h^2 log10(E h^3 / (k b^4)),
    # b = sqrt(1.6 a^2 + h^2) - 0.675 h for a < 1.724 h; k = rho_w g.
    b = math.sqrt(1.6 * a**2 + h**2) - 0.675 * h if a < 1.724 * h else a
    P_w = ice.flexural_strength * h**2 / (0.275 * (1 + nu) * math.log10(E * h**3 / (water.density * 9.81 * b**4)))
    half = (5.0 if sp.quick else 7.5) * l_c
    l = _spacing(sp, 1.0 if sp.quick else 1.2)
    rate = (4.0 if sp.quick else 1.0) * P_w / 5.0  # first failure after ~1.25 s (quick) / ~5 s of ramp
    sim = sp.simulation({
        "name": "T5c", "mesh": {"width": 2 * half, "height": 2 * half, "origin": [-half, -half], "spacing": l,
                                "refine": [{"kind": "disk", "center": [0.0, 0.0], "radius": 1.5 * l_c,
                                            "spacing": 0.5}]},
        "bond": {"breakable": True},
        "contact": {"detection": "none"},
        "load": [{"shape": "disk", "center": [0.0, 0.0], "radius": a, "rate": [0.0, 0.0, -rate]}],
        "run": {},
    })
    while sim.broken_bond_count == 0 and sim.state.time < 3 * P_w / rate:
        sim.advance(0.05, check_every=500)
    first, _ = _first_broken(sim)
    if not math.isfinite(first):
        return [record("T5c.first_failure_load", math.inf, P_w, "N", 0.0, low=21 / 26, high=35 / 26)]
    load = rate * first
    # Under the patch the plate stress is nearly isotropic (sigma_r ~ sigma_theta), so which single bond
    # goes first is a near-tie; the cracks that run out of the loaded area are what must be radial (the
    # hoop stress dominates outside it). Load on until cracks reach 2 a (at most to 1.5x the first load,
    # below the circumferential cracking load of ~2-4x) and measure their direction there.
    while sim.state.time < 1.5 * first and crack_reach(sim) < 2 * a:
        sim.advance(0.05 * first)
    share = radial_crack_share(sim, a)
    return [record("T5c.first_failure_load", load, P_w, "N", 0.0, low=21 / 26, high=35 / 26),
            record("T5c.radial_crack_share", share, 1.0, "-", 0.0, low=0.5, high=1.0)]


def t5d_floating_line_load(sp: Specimen) -> list[dict]:
    """Floating strip, a band load q over |x| < c = 1 m across its whole width, growing until the first bond
    fails. Reference: the plate strip on the water's Winkler foundation k = rho_w g with free edges (Levy's
    solution, `plates.floating_strip_band_load`); first failure when the largest outer-fibre stress at x = 0,
    6 max(|M_xx|, |M_yy|) / h^2, reaches sigma_f. At the full width (16 m = 2.9 / beta) that is M_xx at the
    free edges, 1.036 x Hetenyi's infinite beam M(0) = q / (2 beta^2) e^(-beta c) sin(beta c), beta =
    (k / 4D)^(1/4), and 0.980 x at the centre line (the beam's cylindrical bending, which the strip reaches
    only when wide: the solution's own limits, tests/test_validation.py). The moment peak runs along the
    whole band, so the first bond is the weakest reading of a line of stencils, not of one. The flexural
    strength is lowered (where needed) so that the band breaks at 0.6 of the freeboard: deeper, the loaded ice
    submerges, its buoyancy saturates and the linear solution no longer holds (at sigma_f = 0.5 MPa, h = 0.3 m,
    E = 1 GPa the linear deflection at failure is 0.056 m against a 0.031 m freeboard)."""
    from .plates import floating_strip_band_load

    ice, water = sp.material()
    h, E, nu = ice.thickness, ice.youngs_modulus, ice.poisson_ratio
    D = E * h**3 / (12 * (1 - nu**2))
    k = water.density * 9.81
    beta = (k / (4 * D)) ** 0.25
    c = 1.0
    half, width = 5.0 / beta, (10.0 if sp.quick else 16.0)
    strip = floating_strip_band_load(D, nu, k, c, width / 2, np.linspace(0.0, width / 2, 33))
    moment_per_q = float(np.max(np.maximum(np.abs(strip.m_xx), np.abs(strip.m_yy))))
    deflection_per_q = float(strip.w.max())
    freeboard = h * (1 - ice.density / water.density)
    sigma_f = ice.flexural_strength
    q_f = sigma_f * h**2 / (6 * moment_per_q)
    sigma_f *= min(1.0, 0.6 * freeboard / (q_f * deflection_per_q))
    q_f = sigma_f * h**2 / (6 * moment_per_q)
    l = _spacing(sp, 0.7)  # 8 bonds per 1 / beta: at 1.0 m (5.6) the free edges are too coarse (docs/validation.md)
    ramp_s = 2.5 if sp.quick else 5.0
    P_f = q_f * 2 * c * width  # the band's total load at first failure [N]
    sim = sp.simulation({
        "name": "T5d", "ice": {"flexural_strength": sigma_f},
        "mesh": {"width": 2 * half, "height": width, "origin": [-half, -width / 2], "spacing": l},
        "bond": {"breakable": True}, "contact": {"detection": "none"},
        "load": [{"shape": "box", "min": [-c, -1e9], "max": [c, 1e9], "rate": [0.0, 0.0, -P_f / ramp_s]}],
        "run": {},
    })
    while sim.broken_bond_count == 0 and sim.state.time < 2 * ramp_s:
        sim.advance(0.05, check_every=500)
    first, broken = _first_broken(sim)
    if not len(broken):
        return [record("T5d.failure_load", math.inf, P_f, "N", 0.10)]
    mid = sim.mesh.points[sim.mesh.bonds[broken]].mean(axis=1)
    return [record("T5d.failure_load", P_f / ramp_s * first, P_f, "N", 0.10),
            record("T5d.crack_distance_from_band", float(np.abs(mid[:, 0]).max()), c + 1.5 * l, "m", 0.0,
                   low=-1e9, high=1.0)]


def crack_reach(sim) -> float:
    """Largest distance of a broken bond's midpoint from the origin [m] (0 when none is broken)."""
    broken = sim.state.bond_state.numpy() != 0
    if not broken.any():
        return 0.0
    p = sim.mesh.points[sim.mesh.bonds[broken]]
    return float(np.linalg.norm(p.mean(axis=1), axis=1).max())


def radial_crack_share(sim, inner_radius: float) -> float:
    """Length share of crack path that runs radially (within 45 deg of the direction from the load at the
    origin), outside `inner_radius`; 0 when no crack reaches beyond it."""
    from ..analysis.cracks import crack_geometry, crack_segments

    broken = sim.state.bond_state.numpy() != 0
    a, b, _ = crack_segments(crack_geometry(sim.mesh), broken)
    mid = 0.5 * (a + b)
    r = np.linalg.norm(mid, axis=1)
    out = r > inner_radius
    if not out.any():
        return 0.0
    seg = (b - a)[out]
    length = np.linalg.norm(seg, axis=1)
    radial = np.abs(np.einsum("ij,ij->i", seg, mid[out])) >= np.cos(np.pi / 4) * length * r[out]
    return float(length[radial].sum() / max(length.sum(), 1e-12))


# ----------------------------------------------------------------------------------------------
# T3b free heave


def t3b_heave(sp: Specimen) -> list[dict]:
    ice, water = sp.material()
    areal_mass = ice.areal_mass()  # with its snow, if any
    draft = areal_mass / water.density
    # The heave's inertia carries the added mass of water that moves with it (water.heave_added_mass).
    period = 2 * math.pi / math.sqrt(water.density * 9.81 / ((1.0 + water.heave_added_mass) * areal_mass))
    base = {
        "name": "T3b", "mesh": {"width": 10.0, "height": 10.0, "spacing": 2.0, "lloyd_iterations": 5},
        "bond": {"breakable": False},
    }
    # Undamped heave from a 2 cm lift (less where snow leaves less freeboard: the ice's top must stay dry, or
    # the buoyancy saturates and the period grows): period from the upward zero crossings of z - z_eq.
    lift = min(0.02, 0.8 * (ice.thickness - draft))
    sim = sp.simulation({**base, "water": {"heave_damping_ratio": 0.0, "vertical_drag": 0.0, "skin_drag": 0.0},
                         "bond": {"breakable": False, "damping_ratio": 0.0, "bending_damping_ratio": 0.0},
                         "run": {}})
    u = sim.state.particle_u.numpy()
    u[:, 2] += lift
    sim.state.particle_u.assign(u)
    ts, zs = [], []
    steps = max(1, int(0.002 / sim.dt))
    while sim.state.time < 4 * period:
        sim.step(steps)
        ts.append(sim.state.time)
        zs.append(sim.displacements[:, 2].mean())
    ts, zs = np.array(ts), np.array(zs)
    up = np.flatnonzero((zs[:-1] < 0) & (zs[1:] >= 0))
    cross = ts[up] + (ts[up + 1] - ts[up]) * (-zs[up]) / (zs[up + 1] - zs[up])
    T = float(np.mean(np.diff(cross))) if len(cross) >= 2 else math.inf
    # Damped drop from the water line: settles at the hydrostatic draft.
    sim = sp.simulation({**base, "water": {"heave_damping_ratio": 0.5}, "run": {}})
    u = sim.state.particle_u.numpy()
    u[:, 2] += draft  # bottom starts at the water line
    sim.state.particle_u.assign(u)
    sim.advance(6 * period)
    z = sim.positions[:, 2]
    measured_draft = float(np.mean(water.level - (z - 0.5 * ice.thickness)))
    return [record("T3b.draft", measured_draft, draft, "m", 0.01),
            record("T3b.heave_period", T, period, "s", 0.05)]


# ----------------------------------------------------------------------------------------------
# T4 tension bar to failure


def t4_tension_bar(sp: Specimen) -> list[dict]:
    ice, _ = sp.material()
    sigma, _ = tension_bar(sp)
    return [record("T4.tensile_strength", sigma, ice.tensile_strength, "Pa", 0.10)]


def tension_bar(sp: Specimen, W: float = 20.0, H: float = 5.0, prepare: Callable[[Simulation], None] | None = None,
                strain_rate: float = 1.0e-3) -> tuple[float, Simulation]:
    """A W x H bar (no water, gravity off) pulled along x at strain_rate [1/s] until it fails: the largest
    mean stress it carried [Pa] and the simulation at its end (its broken bonds show the crack).
    prepare(sim), if given, runs before the pull (e.g. cuts a crack: scripts/lattice_toughness.py); a bar that
    fails far below sigma_t needs a slower pull, to fail after the 0.05 s ramp of its held edge's speed."""
    ice, _ = sp.material()
    l = _spacing(sp, 0.5)
    sim = sp.simulation({
        "name": "T4", "water": {"enabled": False},
        "mesh": {"width": W, "height": H, "spacing": l},
        "bond": {"damping_ratio": 0.5, "bending_damping_ratio": 0.0},
        "hold": [{"shape": "edge", "side": "left", "fix": ["x", "z"]},
                 {"shape": "edge", "side": "right", "fix": ["x", "z"], "velocity": [strain_rate * W, 0, 0],
                  "ramp_time": 0.05},
                 {"shape": "box", "min": [-1e-9, -1e-9], "max": [0.51 * l, 0.51 * l], "fix": ["x", "y", "z"]}],
        "run": {"gravity": 0.0, "dt_safety": 0.5},
    })
    if prepare is not None:
        prepare(sim)
    right = sim.mesh.points[:, 0] >= sim.mesh.points[:, 0].max() - 0.5 * l
    f_max = 0.0
    limit = 3 * ice.tensile_strength / ice.youngs_modulus / strain_rate
    while sim.state.time < limit:
        sim.step(max(1, int(0.002 / sim.dt)))
        f_max = max(f_max, -float(sim.state.particle_f.numpy()[right, 0].sum()))
        if sim.broken_bond_count > 0.5 * H / l and -sim.state.particle_f.numpy()[right, 0].sum() < 0.2 * f_max:
            break
    return f_max / (H * ice.thickness), sim


class CrackedPlate(NamedTuple):
    sigma: float
    "Largest nominal stress the plate carried [Pa]."
    toughness: float
    "Its apparent toughness K = sigma sqrt(pi a sec(pi a / H)) [Pa m^0.5] (Feddersen's finite-width factor)."
    cut: int
    "Bonds the crack cut."
    sim: Simulation
    "The simulation at its end."


def cracked_plate(sp: Specimen, H: float, a: float, strain_rate: float = 1.0e-3) -> CrackedPlate:
    """A centre-cracked plate: H wide across the crack and 1.5 H long, a crack of length 2a cut across its
    middle (x = 0.75 H, |y - H/2| < a; Simulation.cut_crack) before tension_bar's pull
    (scripts/lattice_toughness.py, tests/test_fracture.py)."""
    cut = []
    sigma, sim = tension_bar(sp, W=1.5 * H, H=H, strain_rate=strain_rate,
                             prepare=lambda s: cut.append(s.cut_crack((0.75 * H, H / 2 - a), (0.75 * H, H / 2 + a))))
    return CrackedPlate(sigma, sigma * math.sqrt(math.pi * a / math.cos(math.pi * a / H)), cut[0], sim)


TESTS = {
    "T1": t1_tension,
    "T2": t2_floating_load,
    "T3": t3_cantilever,
    "T3b": t3b_heave,
    "T4": t4_tension_bar,
    "T5": t5_cantilever_failure,
    "T5b": t5b_three_point_bending,
    "T5c": t5c_floating_patch_failure,
    "T5d": t5d_floating_line_load,
}
