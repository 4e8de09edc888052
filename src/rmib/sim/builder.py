"""Case + sheet mesh -> Model and initial State (host side, runs once)."""

from __future__ import annotations

import math

import numpy as np
import warp as wp

from ..config import Case, CaseError, Region
from ..mesh import Outline, RefineRegion, SheetMesh, generate_mesh, rectangle_outline
from ..mesh.floes import (DEFAULT_GAP_SPACINGS, MIN_FLOE_WIDTH_SPACINGS, FloeField, FloeFieldSpec, floe_field,
                          floes_mesh)
from ..forces.bonds import crack_planes_active
from ..forces.environment import free_drift_velocity, has_waves
from ..forces.form_drag import form_drag_active, wind_profile
from ..forces.waves import STEEPEST, incident_waves, spectrum_waves, wave_arrays, wave_table
from .model import MODEL_CALIBRATED, MODEL_THESIS, Model, State, sym6
from .structures import build_structures
from .strength_field import mesh_strength_factors
from .strength_field import summary as strength_summary
from .toughness import crack_tip_factors, local_spacing, rayleigh_speed
from .thickness_field import map_thickness, summary as thickness_summary, thickness_factors


def linear_restitution(zeta: float) -> float:
    """Restitution of a linear spring-dashpot contact whose force never pulls (clamped at zero).

    The contact ends when k x + c x' reaches 0, before the overlap does (Schwager & Poeschel 2007), so
    e is higher than the unclamped exp(-zeta pi / sqrt(1 - zeta^2)). Unit frequency; zeta > 1 allowed."""
    from scipy.optimize import brentq

    if zeta <= 0.0:
        return 1.0
    if zeta < 1.0:
        wd = np.sqrt(1.0 - zeta**2)

        def motion(t):  # overlap and its rate for x(0) = 0, x'(0) = 1
            decay = np.exp(-zeta * t)
            return decay * np.sin(wd * t) / wd, decay * (np.cos(wd * t) - zeta / wd * np.sin(wd * t))

        end = np.pi / wd
    else:
        root = np.sqrt(max(zeta**2 - 1.0, 1e-18))
        r1, r2 = -zeta + root, -zeta - root

        def motion(t):
            e1, e2 = np.exp(r1 * t), np.exp(r2 * t)
            return (e1 - e2) / (r1 - r2), (r1 * e1 - r2 * e2) / (r1 - r2)

        end = 20.0 / abs(r1)

    def force(t):
        x, xdot = motion(t)
        return x + 2.0 * zeta * xdot

    return float(-motion(brentq(force, 1e-12, end))[1])


def restitution_damping_ratio(e: float) -> float:
    """Dashpot ratio zeta that gives restitution e with the no-pull (clamped) linear contact law.

    physics.md §5.2 quotes the unclamped -ln e / sqrt(pi^2 + ln^2 e); with the clamp that zeta bounces
    higher (e = 0.2 -> 0.32), so zeta is found by inverting linear_restitution."""
    from scipy.optimize import brentq

    if e >= 1.0:
        return 0.0
    return float(brentq(lambda z: linear_restitution(z) - e, 1e-6, 50.0, xtol=1e-10))


def init_warp() -> None:
    """Initialise Warp quietly. Without a CUDA driver its native init prints a GPU warning on stderr,
    which on a CPU-only machine is noise on every command; it is silenced only in that case."""
    import ctypes
    import os
    import sys

    wp.config.quiet = True
    try:
        ctypes.CDLL("libcuda.so.1")
        has_driver = True
    except OSError:
        has_driver = False
    if has_driver:
        wp.init()
    else:
        sys.stderr.flush()
        saved, devnull = os.dup(2), os.open(os.devnull, os.O_WRONLY)
        try:
            os.dup2(devnull, 2)
            wp.init()
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            os.close(devnull)


def choose_device(requested: str | None = None) -> str:
    """'cuda' when present and nothing was asked for, else 'cpu'; a clear error for an absent device."""
    init_warp()
    if requested in (None, "", "auto"):
        return "cuda:0" if wp.is_cuda_available() else "cpu"
    if requested.startswith("cuda") and not wp.is_cuda_available():
        raise CaseError(f"device = '{requested}': no CUDA device is present here; use 'cpu'")
    if requested != "cpu" and not requested.startswith("cuda"):
        raise CaseError(f"device = '{requested}': allowed 'cpu', 'cuda' or 'cuda:N'")
    return "cuda:0" if requested == "cuda" else requested


def case_outline(case: Case) -> Outline:
    m = case.mesh
    if m.polygon is not None:
        return Outline(np.asarray(m.polygon, float), tuple(np.asarray(h, float) for h in m.holes))
    return rectangle_outline(m.width, m.height, m.origin)


def mesh_case(case: Case) -> SheetMesh:
    m = case.mesh
    refine = []
    for r in m.refine:
        if r.kind == "band":
            refine.append(RefineRegion(kind="band", spacing=r.spacing, p0=r.p0, p1=r.p1, half_width=r.half_width))
        else:
            refine.append(RefineRegion(kind="disk", spacing=r.spacing, center=r.center, radius=r.radius))
    options = dict(refine=refine, lloyd_iterations=m.lloyd_iterations, min_angle=m.min_angle, seed=m.seed)
    floes = case_floe_field(case).polygons if m.floe_field is not None else m.floes  # floes_mesh makes Outlines
    try:
        if floes:
            return floes_mesh(floes, m.spacing, **options)
        return generate_mesh(case_outline(case), m.spacing, **options)
    except ValueError as exc:  # MeshError and friends: bad outline
        where = "mesh.floes" if m.floes else "mesh.floe_field" if m.floe_field is not None else "mesh"
        raise CaseError(f"{where}: {exc}") from None


def case_floe_field(case: Case) -> FloeField:
    """The floes of `mesh.floe_field` over the mesh's width x height rectangle."""
    m, f = case.mesh, case.mesh.floe_field
    spec = FloeFieldSpec(width=m.width, height=m.height, origin=m.origin, concentration=f.concentration,
                         mean_diameter=f.mean_diameter, relax=f.relax, seed=f.seed,
                         min_gap=f.min_gap if f.min_gap is not None else DEFAULT_GAP_SPACINGS * m.spacing,
                         min_width=MIN_FLOE_WIDTH_SPACINGS * m.spacing, min_edge=0.5 * m.spacing)
    try:
        return floe_field(spec)
    except ValueError as exc:  # the message starts with the field's key
        raise CaseError(f"mesh.floe_field.{exc}") from None


def floe_thicknesses(case: Case) -> np.ndarray | None:
    """Thickness of each floe [m], in the floes' order (`mesh.floes` or the generated field's), or None when
    every floe has ice.thickness. A field's spread (`thickness_cv`) is one lognormal draw per floe, scaled so
    the area-weighted mean is ice.thickness: the field's ice volume does not depend on the draw."""
    m = case.mesh
    if m.floe_thickness:
        return np.asarray(m.floe_thickness, float)
    f = m.floe_field
    if f is None or f.thickness_cv == 0.0:
        return None
    field = case_floe_field(case)
    sigma2 = np.log1p(f.thickness_cv**2)
    draw = np.random.default_rng([f.seed, 1]).lognormal(-0.5 * sigma2, np.sqrt(sigma2), len(field.polygons))
    return case.ice.thickness * draw * field.areas.sum() / np.sum(draw * field.areas)


def particle_thickness(case: Case, mesh: SheetMesh) -> np.ndarray:
    """Ice thickness h_i at each particle [m], shape (n,): ice.thickness_map's, or its floe's thickness
    (floe_thicknesses), else ice.thickness; times the factor of ice.thickness_variation where given."""
    h_floe = floe_thicknesses(case)
    if case.ice.thickness_map is not None:
        if h_floe is not None:
            raise CaseError("ice.thickness_map with floes of their own thickness (mesh.floe_thickness, "
                            "mesh.floe_field.thickness_cv): allowed: one of the two")
        h = map_thickness(case.ice.thickness_map, mesh.points)
    elif h_floe is None:
        h = np.full(mesh.node_count, case.ice.thickness)
    else:
        polygons = case.mesh.floes or case_floe_field(case).polygons
        h = h_floe[particle_floe_index(mesh, polygons)]
    factor = thickness_factors(case.ice.thickness_variation, mesh.points, mesh.particle_area, case.mesh.seed)
    return h if factor is None else h * factor


def particle_floe_index(mesh: SheetMesh, polygons) -> np.ndarray:
    """Index of the outline in `polygons` that holds each particle, shape (n,). A floe of the mesh (a
    connected component of its bonds) is matched by the centroid of one of its triangles, which lies inside
    its outline, never on it."""
    from matplotlib.path import Path

    count, component = mesh.floe_labels()
    tris = np.asarray(mesh.triangles)
    first = np.unique(component[tris[:, 0]], return_index=True)[1]
    centroid = np.asarray(mesh.points)[tris[first]].mean(axis=1)
    index = np.full(count, -1)
    for k, polygon in enumerate(polygons):
        index[Path(np.asarray(polygon, float)).contains_points(centroid)] = k
    if len(first) != count or (index < 0).any():
        raise CaseError("mesh.floes: a floe of the mesh lies in none of the outlines (internal error)")
    return index[component]


def wind_drag(case: Case) -> tuple[tuple[float, float], float]:
    """(wind velocity U_a [m/s], rho_a C_a [kg/m^3]) of the case's [wind]; ((0, 0), 0) without one."""
    if case.wind is None:
        return (0.0, 0.0), 0.0
    return tuple(case.wind.velocity), case.wind.air_density * case.wind.drag


def hydrostatic_draft(case: Case, thickness) -> np.ndarray:
    """Draft [m] of ice of this thickness under the case's snow, (rho_i h + rho_s h_s) / rho_w; refused when
    the snow would sink the ice's top under the water (flooded ice, which this model does not carry)."""
    ice, water = case.ice, case.water
    h = np.asarray(thickness, float)
    draft = ice.density / water.density * h + ice.snow_density / water.density * ice.snow_thickness
    if water.enabled and ice.snow_thickness > 0.0 and np.any(draft >= h):
        thin = float(h.min())
        limit = (water.density - ice.density) * thin / ice.snow_density
        raise CaseError(f"ice.snow_thickness = {ice.snow_thickness:g}: the snow sinks the ice ({thin:.3g} m) below "
                        f"the water line (flooded); allowed: below (rho_w - rho_i) h / rho_s = {limit:.3g} m")
    return draft


def check_waves(case: Case) -> list[dict]:
    """The case's waves with their dispersion (forces.waves.wave_table), refused without water or gravity
    or steeper than a wave can stand."""
    if not incident_waves(case.water):
        return []
    if not case.water.enabled:
        raise CaseError("water.waves: the waves need water (water.enabled = true)")
    if case.run.gravity <= 0.0:
        raise CaseError("water.waves: the waves need gravity (run.gravity > 0) for their dispersion")
    table = wave_table(case)
    for c, w in enumerate(table):
        if w["steepness"] > STEEPEST and w["from_spectrum"]:
            hs = case.water.wave_spectrum.significant_height
            raise CaseError(f"water.wave_spectrum.significant_height = {hs:g}: its component of period "
                            f"{w['period']:.3g} s has steepness A k = {w['steepness']:.3g}; allowed: A k <= pi/7 = "
                            f"{STEEPEST:.3f} (the breaking limit) for every component: a lower H_s, a longer "
                            f"peak_period or a lower frequency_range")
        if w["steepness"] > STEEPEST:
            raise CaseError(f"water.waves[{c}].amplitude = {w['amplitude']:g}: steepness A k = {w['steepness']:.3g} "
                            f"(wavelength {w['wavelength']:.4g} m); allowed: A k <= pi/7 = {STEEPEST:.3f} (the "
                            f"breaking limit), amplitude <= {STEEPEST * w['wavelength'] / (2 * math.pi):.4g} m")
    return table


EARTH_ROTATION = 7.2921e-5  # Omega [rad/s], the sidereal day's


def coriolis_parameter(latitude_deg: float | None) -> float:
    """f = 2 Omega sin(latitude) [1/s]; 0 without a latitude."""
    return 0.0 if latitude_deg is None else 2.0 * EARTH_ROTATION * math.sin(math.radians(latitude_deg))


def wind_form_pressure(case: Case) -> float:
    """1/2 rho_a c_fa of the wind's form drag on the faces' freeboard [kg/m^3]; 0 without wind."""
    return 0.0 if case.wind is None else 0.5 * case.wind.air_density * case.wind.form_drag


def start_velocity(case: Case, mesh: SheetMesh, thickness: np.ndarray) -> np.ndarray:
    """The ice's horizontal velocity at the start [m/s], (2,) or per particle (n, 2): ice.initial_velocity,
    'free_drift' resolved floe by floe (each floe's outline form drag, its weight's Coriolis force and the
    skin drag's turning join the balance; forces.environment.free_drift_velocity)."""
    v = case.ice.initial_velocity
    if v != "free_drift":
        return np.asarray(v, float)
    wind, air_drag = wind_drag(case)
    ice, water, air_form = case.ice, case.water, wind_form_pressure(case)
    f, turning = coriolis_parameter(water.latitude_deg), math.radians(water.turning_angle_deg)
    if water.form_drag <= 0.0 and air_form <= 0.0 and f == 0.0 and turning == 0.0:
        return free_drift_velocity(water.current, wind, water.density, water.skin_drag, air_drag)
    count, label = mesh.floe_labels()
    area = np.bincount(label, mesh.particle_area, count)
    mean_h = np.bincount(label, thickness, count) / np.bincount(label, minlength=count)
    draft = hydrostatic_draft(case, mean_h)  # of each floe
    # The air's form drag per unit frontal length and |a| a on each floe's freeboard f and snow (forces.form_drag).
    air = [air_form * height * wind_profile(height, case.wind.roughness) ** 2 if air_form > 0.0 else 0.0
           for height in mean_h - draft + ice.snow_thickness]
    coriolis = f * ice.areal_mass(mean_h)  # m f per area [kg/m^2/s]
    # Each floe's outline edges, whole (both halves), grouped by floe.
    _, outline = mesh.cell_faces()
    edges = np.flatnonzero(mesh.bond_is_boundary)
    edges = edges[np.argsort(label[mesh.bonds[edges, 0]], kind="stable")]
    bounds = np.searchsorted(label[mesh.bonds[edges, 0]], np.arange(count + 1))
    velocity = np.array([free_drift_velocity(water.current, wind, water.density, water.skin_drag, air_drag,
                                             2.0 * outline[edges[bounds[k]:bounds[k + 1]]], area[k],
                                             0.5 * water.density * water.form_drag * draft[k], air[k],
                                             coriolis[k], turning)
                         for k in range(count)])
    return velocity[label]


def select_region(region: Region, points: np.ndarray, spacing: float) -> np.ndarray:
    """Boolean mask of the particles inside a region (box, disk or bounding-box edge)."""
    x, y = points[:, 0], points[:, 1]
    if region.shape == "box":
        return (x >= region.min[0]) & (x <= region.max[0]) & (y >= region.min[1]) & (y <= region.max[1])
    if region.shape == "disk":
        return (x - region.center[0]) ** 2 + (y - region.center[1]) ** 2 <= region.radius**2
    depth = region.depth if region.depth > 0 else 0.5 * spacing
    lo, hi = points.min(axis=0), points.max(axis=0)
    return {
        "left": x <= lo[0] + depth, "right": x >= hi[0] - depth,
        "bottom": y <= lo[1] + depth, "top": y >= hi[1] - depth,
    }[region.side]


def _thesis_stiffness(case: Case, mesh: SheetMesh, L0: np.ndarray) -> tuple[float, float]:
    """Thesis eqs. (1)-(3): alpha = sum l^2 / V with V = floe area x h."""
    E, nu, h = case.ice.youngs_modulus, case.ice.poisson_ratio, case.ice.thickness
    alpha = float(np.sum(L0**2) / (mesh.particle_area.sum() * h))
    k_n = 3.0 * E / (alpha * (1.0 - 2.0 * nu))
    k_s = 3.0 * (1.0 - 4.0 * nu) * E / (alpha * (1.0 + nu) * (1.0 - 2.0 * nu))
    if k_s <= 0.0:
        raise CaseError(
            f"bond.model = 'thesis' with ice.poisson_ratio = {nu}: eq. (2) gives a shear stiffness "
            f"k_s = {k_s:.3g} N/m <= 0 (unstable) for nu >= 1/4; use nu < 0.25 or bond.model = 'calibrated'"
        )
    return k_n, k_s


def build_model(case: Case, mesh: SheetMesh, device: str, surfaces: dict | None = None) -> Model:
    """All fixed arrays of a run. Calibration factors are computed on this mesh (cached). surfaces: the
    structures' stored surfaces (sim.structures.build_structures)."""
    from ..calibration import (Material, axial_stiffness, bending_stiffness, calibrate, free_edge_moment_scale,
                               graph_hops)

    ice, water, bond = case.ice, case.water, case.bond
    h, E = ice.thickness, ice.youngs_modulus  # h: the reference thickness; each floe may have its own h_p
    n, nb = mesh.node_count, mesh.bond_count
    area = mesh.particle_area.astype(np.float64)
    h_p = particle_thickness(case, mesh)
    mass = ice.areal_mass(h_p) * area  # the snow: weight alone
    bi, bj = mesh.bonds[:, 0], mesh.bonds[:, 1]
    thesis = bond.model == "thesis"
    if thesis and np.any(h_p != h):
        raise CaseError("bond.model = 'thesis': its eqs. (1)-(3) give one stiffness for one thickness; floes of "
                        "their own thickness (mesh.floe_thickness, mesh.floe_field.thickness_cv), ice.thickness_map and "
                        "ice.thickness_variation need bond.model = 'calibrated'")

    # Flat sheet at its hydrostatic draft (or at z = 0 dry).
    draft = hydrostatic_draft(case, h_p)
    z0 = water.level - draft + 0.5 * h_p if water.enabled else 0.0
    X = np.zeros((n, 3))
    X[:, :2] = mesh.points
    X[:, 2] = z0
    rest = X[bj] - X[bi]
    L0 = np.linalg.norm(rest, axis=1)

    material = Material(youngs_modulus=E, poisson_ratio=ice.poisson_ratio, thickness=h,
                        tensile_strength=ice.tensile_strength, flexural_strength=ice.flexural_strength)
    info: dict = {"mesh": mesh.stats().as_dict()}
    waves = check_waves(case)
    if waves:
        info["waves"] = waves
    if case.water.wave_spectrum is not None:
        info["wave_spectrum"] = spectrum_waves(case.water.wave_spectrum)[1]
    if ice.brine is not None:  # what the brine made of the strength (config.Brine)
        info["brine"] = {"volume": ice.brine.brine_volume, "flexural_strength": ice.flexural_strength}
    if np.any(h_p != h):  # floes of their own thickness (area-weighted mean: the field's ice volume / area)
        info["thickness"] = {"min": float(h_p.min()), "max": float(h_p.max()),
                             "mean_area_weighted": float(np.sum(h_p * area) / area.sum())}
    if ice.thickness_variation is not None and ice.thickness_variation.cv > 0.0:
        info["thickness_variation"] = thickness_summary(ice.thickness_variation, h_p, area, case.mesh.seed)
    factors = {"stiffness_factor": 1.0, "bending_factor": 1.0, "tensile_factor": 1.0, "flexural_factor": 1.0}
    stress_weight = np.zeros(0)  # empty: the kernel weighs every neighbour 1
    flexural_scale = np.zeros(0)  # empty: every bond's flexural limit is sigma_f c_F
    if not thesis and bond.calibrate:
        cal = calibrate(mesh, material)
        info["calibration"] = cal.as_dict()
        factors = {k: getattr(cal, k) for k in factors}
        # Flexural strength factor: the median stencil's reading of the bending stress (calibration), not an
        # upper percentile: bending failure starts in a local stress peak (clamp, load, breaking distance)
        # that spans a few stencils, whose stress the typical stencil reads (docs/model.md). Tension keeps
        # the maximum: a uniform tensile field fails at its weakest bond (T4).
        factors["flexural_factor"] = cal.flexural_factor_median
        if bond.stencil_weights:
            stress_weight = cal.stencil_weights
        else:  # the unweighted reading's own median stencil
            factors["flexural_factor"] = cal.flexural_factor_median_unweighted
        if bond.edge_flexural_factor and np.isfinite(cal.edge_flexural_factor):
            # The outline bonds' limit over sigma_f c_F, floored at 1: an outline bond is never weaker than an
            # interior one (a median under c_F comes from sides whose bonds run off the edge: a lattice's).
            edge_scale = max(cal.edge_flexural_factor, factors["flexural_factor"]) / factors["flexural_factor"]
            flexural_scale = np.where(mesh.bond_is_boundary, edge_scale, 1.0)
    for k in factors:
        if getattr(bond, k) is not None:
            factors[k] = getattr(bond, k)
    info["factors"] = dict(factors)
    if len(flexural_scale):  # the outline bonds' factor as applied (an override of c_F scales it too)
        info["factors"]["edge_flexural_factor"] = factors["flexural_factor"] * edge_scale

    m_pair = mass[bi] * mass[bj] / (mass[bi] + mass[bj])
    bend_k = np.zeros(n)
    moment_scale = np.zeros(n)
    shear_k, delta0 = 0.0, 1.0
    if thesis:
        k_n, shear_k = _thesis_stiffness(case, mesh, L0)
        k_b = np.full(nb, k_n)
        delta0 = bond.thesis_delta0 or ice.tensile_strength * float(L0.mean()) / E
        info["thesis"] = {"k_n": k_n, "k_s": shear_k, "delta0": delta0}
    else:
        # The factors are the same for every thickness (the calibration's tests scale exactly with h), so
        # one calibration at h serves floes of any thickness: k_b scales with h, k_s with D ~ h^3.
        k_b = factors["stiffness_factor"] * axial_stiffness(mesh, material) * (0.5 * (h_p[bi] + h_p[bj]) / h)
        bend_k = factors["bending_factor"] * bending_stiffness(mesh, material)
        # The free-edge scale s_i is a ratio of two moments that both scale with h^3: also taken at h.
        edge_scale = free_edge_moment_scale(mesh, bend_k, material)
        bend_k = bend_k * (h_p / h) ** 3
        # Failure stress: moment virial 3 s_i k_s,i / h_i^2 sum_j w p p^T, s_i normalising free-edge stencils.
        moment_scale = 3.0 * edge_scale * bend_k / h_p**2
    c_b = 2.0 * bond.damping_ratio * np.sqrt(m_pair * k_b)
    bend_c = 2.0 * bond.bending_damping_ratio * np.sqrt(mass * bend_k)
    # The dashpot keeps its damping ratio on the heave's inertia, the added mass's included.
    heave_c = 2.0 * water.heave_damping_ratio * np.sqrt(
        (1.0 + water.heave_added_mass) * mass * water.density * case.run.gravity * area)

    # Prescribed velocities: later holds override earlier ones on shared particles.
    fix = np.zeros(n, np.int32)
    fix_v = np.zeros((n, 3))
    fix_ramp = np.zeros(n)
    for hold in case.hold:
        sel = select_region(hold, mesh.points, case.mesh.spacing)
        if not sel.any():
            raise CaseError(f"hold: region {hold.model_dump(exclude_defaults=True)} selects no particle")
        bits = sum({"x": 1, "y": 2, "z": 4}[c] for c in set(hold.fix))
        fix[sel] |= bits
        fix_v[sel] = hold.velocity
        fix_ramp[sel] = hold.ramp_time

    if (len(stress_weight) or len(flexural_scale)) and (fix & 4).any():
        # A held particle and its neighbours read the clamp's kinematics, not the specimens' fields the weights
        # and the outline factors were fitted to: they read unweighted (as the outline's first two rings do)
        # and their bonds take c_F.
        near = graph_hops(mesh, (fix & 4) != 0, 1) <= 1
        if len(stress_weight):
            stress_weight = np.where(near[_csr_rows(mesh)], 1.0, stress_weight)
        if len(flexural_scale):
            flexural_scale = np.where(near[bi] | near[bj], 1.0, flexural_scale)

    groups = max(len(case.load), 1)
    load_group = np.full(n, -1, np.int32)
    load_share = np.zeros(n)
    load_force = np.zeros((groups, 3))
    load_ramp = np.zeros(groups)
    load_rate = np.zeros((groups, 3))
    for g, load in enumerate(case.load):
        sel = select_region(load, mesh.points, case.mesh.spacing)
        if not sel.any():
            raise CaseError(f"load: region {load.model_dump(exclude_defaults=True)} selects no particle")
        load_group[sel] = g
        load_share[sel] = area[sel] / area[sel].sum()
        load_force[g] = load.force
        load_ramp[g] = load.ramp_time
        if load.rate is not None:
            load_ramp[g], load_rate[g] = -1.0, load.rate

    strength, crush_factor = mesh_strength_factors(ice.strength_variation, mesh.points, mesh.bonds, case.mesh.seed)
    if strength is not None:
        info["strength_variation"] = strength_summary(ice.strength_variation, strength, case.mesh.seed, crush_factor)

    tip_strength, triangle_bonds, crack_speed = np.zeros(0), np.zeros(0), rayleigh_speed(ice)
    if ice.fracture_toughness is not None and bond.breakable:
        triangle_bonds = mesh.triangle_bonds.reshape(-1)
        tip_strength = crack_tip_factors(ice.fracture_toughness, ice.tensile_strength * factors["tensile_factor"],
                                         local_spacing(mesh))
        info["fracture_toughness"] = {"K_IC": ice.fracture_toughness, "crack_speed": crack_speed,
                                      "tip_factor_min": float(tip_strength.min()),
                                      "tip_factor_median": float(np.median(tip_strength)),
                                      "tip_factor_max": float(tip_strength.max())}

    contact_radius = mesh.contact_radius
    wind, air_drag = wind_drag(case)
    v_start = start_velocity(case, mesh, h_p)
    if ice.initial_velocity == "free_drift":  # the area-weighted mean over the floes
        mean = v_start if v_start.ndim == 1 else area @ v_start / area.sum()
        info["free_drift_velocity"] = [float(c) for c in mean]

    faces = neighbor_faces(mesh)
    crack_planes = bond.crack_plane and bond.breakable and not thesis
    f32 = lambda a: wp.array(np.asarray(a, np.float32), dtype=float, device=device)  # noqa: E731
    i32 = lambda a: wp.array(np.asarray(a, np.int32), dtype=wp.int32, device=device)  # noqa: E731
    v3 = lambda a: wp.array(np.asarray(a, np.float32).reshape(-1, 3), dtype=wp.vec3, device=device)  # noqa: E731
    v4 = lambda a: wp.array(np.asarray(a, np.float32).reshape(-1, 4), dtype=wp.vec4, device=device)  # noqa: E731

    wave_phase, wave_motion, wave_decay, wave_ramp = wave_arrays(case, X)
    for w, (_, edge) in zip(info.get("waves", []), wave_decay):
        w["ice_edge"] = float(edge)
    model = Model(
        device=device, particle_count=n, bond_count=nb, particle_X=X,
        particle_z0=f32(X[:, 2]), particle_mass=f32(mass),
        particle_inv_inertia=f32(1.0 / (case.run.mass_scale * mass)), particle_area=f32(area),
        particle_bend_k=f32(bend_k), particle_bend_c=f32(bend_c), particle_moment_scale=f32(moment_scale),
        neighbor_offsets=i32(mesh.neighbor_offsets), neighbor_index=i32(mesh.neighbor_index),
        neighbor_bond=i32(mesh.neighbor_bond), neighbor_rest=v3(X[mesh.neighbor_index] - X[_csr_rows(mesh)]),
        neighbor_stress_weight=f32(stress_weight),
        neighbor_face=v3(faces["crack"]), neighbor_outline=v3(faces["outline"]),
        particle_on_outline=i32(mesh.node_is_boundary), ring_offsets=i32(mesh.ring_offsets),
        ring_triangles=i32(mesh.ring_triangles), triangles=i32(mesh.triangles.reshape(-1)),
        bond_i=i32(bi), bond_j=i32(bj), bond_rest=v3(rest), bond_rest_length=f32(L0), bond_k=f32(k_b),
        bond_c=f32(c_b), bond_strength=f32(strength if strength is not None else np.zeros(0)),
        bond_flexural_scale=f32(flexural_scale),
        bond_tip_strength=f32(tip_strength), triangle_bonds=i32(triangle_bonds),
        particle_crush_factor=f32(crush_factor if crush_factor is not None else np.zeros(0)),
        particle_fix=i32(fix), particle_fix_velocity=v3(fix_v), particle_fix_ramp=f32(fix_ramp),
        particle_load_share=f32(load_share), particle_load_group=i32(load_group), load_force=v3(load_force),
        load_ramp=f32(load_ramp), load_rate=v3(load_rate),
        bond_model=MODEL_THESIS if thesis else MODEL_CALIBRATED, thickness=h, youngs_modulus=E,
        tensile_strength=ice.tensile_strength, flexural_strength=ice.flexural_strength,
        tensile_factor=factors["tensile_factor"], flexural_factor=factors["flexural_factor"],
        thesis_shear_k=shear_k, thesis_delta0=delta0, breakable=bond.breakable,
        crack_plane_cos=math.cos(math.radians(bond.crack_plane_angle_deg)) if crack_planes else 0.0,
        crack_speed=crack_speed,
        bond_crack_slots=i32(crack_slots(mesh, bi) if crack_planes else np.zeros(0)),
        bending_damped=bool(np.any(bend_c > 0)),
        friction_ice_ice=case.contact.ice_ice_friction, gravity=case.run.gravity,
        viscous_damping=case.run.viscous_damping,
        water_enabled=water.enabled, water_density=water.density, water_level=water.level,
        drag_vertical=water.vertical_drag, drag_skin=water.skin_drag, form_drag=water.form_drag, heave_damping=heave_c,
        heave_added_mass=water.heave_added_mass if water.enabled else 0.0,
        current=tuple(water.current), wind=tuple(wind), air_drag=air_drag, air_form_drag=wind_form_pressure(case),
        snow_thickness=ice.snow_thickness, turning_angle=math.radians(water.turning_angle_deg),
        wave_phase=v4(wave_phase), wave_motion=v4(wave_motion),
        wave_decay=wp.array(np.asarray(wave_decay, np.float32).reshape(-1, 2), dtype=wp.vec2, device=device),
        wave_ramp_time=wave_ramp,
        wave_omega_max=float(np.max(np.asarray(wave_phase).reshape(-1, 4)[:, 2], initial=0.0)),
        coriolis=coriolis_parameter(water.latitude_deg),
        air_roughness=case.wind.roughness if case.wind else Model.air_roughness, initial_velocity=v_start,
        particle_heave_c=f32(heave_c), info=info,
        particle_thickness=f32(h_p),
        # A sheet whose thickness varies floats with a curved mid-surface (bonds with a height difference):
        # its rest shape, unstressed (forces.bonds measures the bending from each stencil's rest plane).
        curved_rest=bool(np.any(rest[:, 2] != 0.0)),
        particle_contact_radius=f32(contact_radius), contact_radius_max=float(contact_radius.max()) if n else 0.0,
        ice_contact_k=0.25 * np.pi * E / (2.0 * (1.0 - ice.poisson_ratio**2)) * h,
        contact_damping_ratio=restitution_damping_ratio(case.contact.restitution),
        ice_crush_pressure=0.0 if case.contact.ice_ice_crushing_pressure == "off" else case.contact.ice_ice_crushing_pressure,
        contact_law=0 if case.contact.law == "linear" else 1,
    )
    # Host-side stiffness facts used by the time-step bound (kept out of the device arrays).
    model.host = {"mass": mass, "area": area, "thickness": h_p, "k_b": k_b, "bend_k": bend_k, "L0": L0, "mesh": mesh,
                  "shear_k": shear_k, "fix": fix, "contact_radius": contact_radius}
    model.particle_X_device = v3(X)  # thesis normals and contact positions (float32 is enough there)
    model.structures = build_structures(case, device, surfaces)
    info["structures"] = model.structures.host["facts"]
    return model


def neighbor_faces(mesh: SheetMesh) -> dict:
    """The cells' crack and outline face vectors per CSR entry, (2b, 3) each, z = 0 (SheetMesh.cell_faces):
    a crack face points out of the entry's own particle, so bond_j's entry takes the bond's face negated."""
    crack, outline = mesh.cell_faces()
    rows, bond = _csr_rows(mesh), mesh.neighbor_bond
    sign = np.where(mesh.bonds[bond, 0] == rows, 1.0, -1.0)[:, None]
    pad = lambda a: np.concatenate([a, np.zeros((len(a), 1))], axis=1)  # noqa: E731
    return {"crack": pad(sign * crack[bond]), "outline": pad(outline[bond])}


def _csr_rows(mesh: SheetMesh) -> np.ndarray:
    """Owning particle of each CSR neighbour entry."""
    return np.repeat(np.arange(mesh.node_count), np.diff(mesh.neighbor_offsets))


def crack_slots(mesh: SheetMesh, bond_i: np.ndarray) -> np.ndarray:
    """Each bond's slots in its two ends' CSR rows, slot_i | slot_j << 8: a bond breaking in bending marks its
    slot in a 32-bit mask of the end where its crack plane opens (forces.bonds.crack_plane_kernel)."""
    degree = np.diff(mesh.neighbor_offsets)
    if degree.max(initial=0) > 32:
        raise CaseError(f"bond.crack_plane = true: a particle has {int(degree.max())} bonds, more than the 32 a "
                        f"crack plane can mark (a badly shaped mesh: raise mesh.min_angle, or set "
                        f"bond.crack_plane = false)")
    rows = _csr_rows(mesh)
    slot = np.arange(len(rows)) - mesh.neighbor_offsets[rows]
    bond = np.asarray(mesh.neighbor_bond)
    at_i = np.asarray(bond_i)[bond] == rows
    slots = np.zeros(len(bond_i), np.int64)
    slots[bond[at_i]] |= slot[at_i]
    slots[bond[~at_i]] |= slot[~at_i] << 8
    return slots


def initial_state(model: Model) -> State:
    n, nb, dev = model.particle_count, model.bond_count, model.device
    curved = n if model.curved_rest else 0  # the rest planes' arrays: empty for a flat sheet
    zeros3 = lambda k: wp.zeros(k, dtype=wp.vec3, device=dev)  # noqa: E731
    normal = np.zeros((n, 3), np.float32)
    normal[:, 2] = 1.0
    v = np.zeros((n, 3), np.float32)
    v[:, :2] = model.initial_velocity
    fix = model.host["fix"]
    v[fix & 1 != 0, 0] = 0.0  # held components start at their hold's (ramped) velocity, set by the first step
    v[fix & 2 != 0, 1] = 0.0
    return State(
        particle_u=zeros3(n), particle_v=wp.array(v, dtype=wp.vec3, device=dev), particle_f=zeros3(n),
        particle_normal=wp.array(normal, dtype=wp.vec3, device=dev),
        particle_normal_ok=wp.zeros(n, dtype=wp.int32, device=dev),
        particle_moment=wp.zeros(n, dtype=sym6, device=dev),
        particle_stress=wp.zeros(n, dtype=sym6, device=dev),
        bond_state=wp.zeros(nb, dtype=wp.int32, device=dev), bond_slip=zeros3(nb),
        bond_break_time=wp.array(np.full(nb, -1.0, np.float32), dtype=float, device=dev),
        particle_active=wp.full(n, 1, dtype=wp.int32, device=dev),
        particle_touch=zeros3(n if form_drag_active(model) else 0),
        particle_crack=wp.zeros(n if crack_planes_active(model) else 0, dtype=wp.int32, device=dev),
        # Stencil count 0: the first normal pass fits every stencil's rest plane (forces.bonds).
        particle_normal_sign=wp.full(curved, 1.0, dtype=float, device=dev),
        particle_rest_normal=zeros3(curved), particle_stencil_count=wp.zeros(curved, dtype=wp.int32, device=dev),
        clock=wp.zeros(1, dtype=wp.float64, device=dev),
        wave_held=wp.zeros(3 * n if has_waves(model) else 0, dtype=wp.vec4, device=dev),
        wave_held_time=wp.full(n if has_waves(model) else 0, -1e300, dtype=wp.float64, device=dev),
        **structure_state(model),
    )


def structure_state(model: Model) -> dict:
    """Per-step arrays of the structures and their contacts (one row when there is no structure)."""
    count = model.structures.count if model.structures is not None else 0
    rows, dev = max(count, 1), model.device
    z3 = lambda k: wp.zeros(k, dtype=wp.vec3, device=dev)  # noqa: E731
    z1 = lambda k: wp.zeros(k, dtype=float, device=dev)  # noqa: E731
    panels = max(model.structures.panel_count if model.structures is not None else 0, 1)
    return {"structure_x": z3(rows), "structure_v": z3(rows), "structure_f": z3(rows), "structure_m": z3(rows),
            "structure_turn": wp.zeros(rows, dtype=wp.vec4, device=dev),
            "structure_q": z3(rows),
            "structure_qdot": wp.array(np.asarray(model.structures.host["initial_velocity"], np.float32).reshape(-1, 3)
                                       if count else np.zeros((1, 3), np.float32), dtype=wp.vec3, device=dev),
            "structure_yaw": wp.array(np.asarray(model.structures.host["initial_yaw"], np.float64).reshape(-1, 2)
                                      if count else np.zeros((1, 2)), dtype=wp.vec2d, device=dev),
            "structure_f_sum": z3(rows), "structure_m_sum": z3(rows), "structure_f_peak": z3(rows),
            "panel_f": z3(panels), "panel_fn": z1(panels), "panel_f_sum": z3(panels), "panel_fn_sum": z1(panels),
            "panel_fn_peak": z1(panels),
            "structure_contact_slip": z3(model.particle_count * count),
            "structure_contact_crush": wp.zeros(model.particle_count * count, dtype=float, device=dev),
            "structure_contact_rate": wp.full(model.particle_count * count, -1.0, dtype=float, device=dev)}


__all__ = ["build_model", "initial_state", "mesh_case", "select_region", "choose_device"]
