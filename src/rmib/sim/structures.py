"""Rigid structures: case -> fixed geometry and prescribed motion on the device (host side, runs once).

A structure is an analytic sphere, a finite inclined plane, a finite vertical cylinder, a finite
upward-breaking cone, or a triangulated surface (a ship's wedge bow made here, or any surface file: a
`wp.Mesh` that the contact kernel queries, sim/surfaces.py). Its motion is a time table of positions of its
reference point (the sphere centre; the plane's waterline midpoint; the cylinder's or cone's axis at the water
line; a surface's origin), linear in between and held after the end; a constant velocity is the two-point
table that is extrapolated (`path_extrapolate`). A path with headings also turns the structure about its
reference point (`path_turn`: the angle since its first row; a ship turning); the frames (a plane's, a
surface's) are built at the first heading and turned on the device.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import warp as wp

from ..config import Case, Structure
from .panels import build_panels
from .surfaces import load_surface, place_surface, prepare_surface, waterline_width as surface_waterline_width, wedge_bow

SPHERE = 0
PLANE = 1
CYLINDER = 2
CONE = 3
SURFACE = 4
KIND_CODES = {"sphere": SPHERE, "plane": PLANE, "cylinder": CYLINDER, "cone": CONE, "wedge_bow": SURFACE,
              "mesh": SURFACE}


@dataclass
class StructureModel:
    count: int
    names: list[str]
    kind: wp.array
    "0 sphere, 1 plane, 2 cylinder, 3 cone (KIND_CODES), shape (s,) int32."
    radius: wp.array
    "Sphere or cylinder radius R, cone water-line radius [m], shape (s,)."
    plane_normal: wp.array
    "Plane unit normal n (forward and up); cone: (sin a, cos a, 0) of its slope a [-], shape (s,) vec3."
    plane_up: wp.array
    "Unit vector up the slope t1 [-], shape (s,) vec3."
    plane_across: wp.array
    "Unit vector across the plane t2 [-], shape (s,) vec3."
    plane_extent: wp.array
    "Plane: (length_below, length_above, half_width); cone: (length_below, length_above, 0); cylinder: (depth below, height above the water line, 0) [m], shape (s,) vec3."
    path_offsets: wp.array
    "CSR offsets into the motion table, shape (s+1,) int32."
    path_time: wp.array
    "Table times [s], shape (p,)."
    path_position: wp.array
    "Reference-point positions [m], shape (p,) vec3."
    path_turn: wp.array
    "Angle turned about z since the table's first row [rad] (paths with headings; else 0), shape (p,)."
    path_extrapolate: wp.array
    "1: constant velocity (extrapolate the last segment), 0: hold the last position, shape (s,) int32."
    ramp_time: wp.array
    "Velocity ramp time [s] (constant-velocity motion), shape (s,)."
    moment_offset: wp.array
    "Moment reference point relative to the reference point [m], shape (s,) vec3."
    contact_k: wp.array
    "Linear normal stiffness k_n = pi/4 E* h [N/m], shape (s,)."
    hertz_k: wp.array
    "Hertz factor 4/3 E* sqrt(R_eff) [N/m^1.5] (law = 'hertz'), shape (s,)."
    friction: wp.array
    "Ice-structure friction mu [-], shape (s,)."
    crush_pressure: wp.array
    "Contact pressure cap p_c [Pa] (<= 0: elastic) at the reference thickness, shape (s,)."
    crush_iso: wp.array
    "ISO's (C_R [Pa], crushing width w [m]) where p_c is 'iso' (a particle of another thickness gets p_G of its own), else 0, shape (s,) vec2."
    surface_id: wp.array
    "wp.Mesh id of a surface structure (0 for the analytic kinds), shape (s,) uint64."
    surface_lo: wp.array
    "Lower corner of a surface's box in its frame (about the reference point) [m], shape (s,) vec3."
    surface_hi: wp.array
    "Upper corner of that box [m], shape (s,) vec3."
    heading: wp.array
    "Unit vector of the initial heading d0 (the frame's 'along' axis before it turns) [-], shape (s,) vec3."
    dynamics_inv_mass: wp.array
    "1/m per frame axis (along, across, vertical) of a structure that moves under its load; 0: the axis follows the path [1/kg], shape (s,) vec3."
    dynamics_stiffness: wp.array
    "Spring to the path point per frame axis k [N/m], shape (s,) vec3."
    dynamics_damping: wp.array
    "Dashpot per frame axis c = 2 zeta sqrt(k m) [N s/m], shape (s,) vec3."
    dynamics_thrust: wp.array
    "(Bollard pull T_B [N], open-water speed v_ow [m/s]) of a ship's net thrust along its heading (T_B = 0: none), shape (s,) vec2."
    dynamics_yaw: wp.array
    "(1/I [1/(kg m^2)], k_psi [N m/rad], c_psi [N m s/rad]) of a structure that turns under its load (1/I = 0: it keeps its path's heading), shape (s,) vec3."
    rate_speed: wp.array | None = None
    "Indentation speeds of contact.crushing_rate's table [m/s], shape (r,) (a one-row placeholder without one)."
    rate_factor: wp.array | None = None
    "Factors on the crushing pressure at those speeds [-], shape (r,)."
    rate_filter_time: float = 0.0
    "Time constant of the contacts' indentation-speed filter [s] (0: no rate law)."
    panel_offsets: wp.array | None = None
    "CSR offsets of each structure's panels (sim/panels.py), shape (s+1,) int32."
    panel_lo: wp.array | None = None
    "Lower corner of each panel's box in its structure's frame [m], shape (P,) vec3 (one row without panels)."
    panel_hi: wp.array | None = None
    "Upper corner of that box [m], shape (P,) vec3."
    surfaces: list = field(default_factory=list)
    "The wp.Mesh objects (kept alive: the kernel holds only their ids)."
    # Host facts
    host: dict = field(default_factory=dict)

    @property
    def panel_count(self) -> int:
        "Panels of all the structures together."
        return len(self.host["panels"]["area"]) if "panels" in self.host else 0

    def panel_slice(self, k: int) -> tuple[list[str], slice]:
        """Structure k's panel labels and their slice in the panels of all structures (host["panels"])."""
        panels = self.host["panels"]
        lo, hi = panels["offsets"][k], panels["offsets"][k + 1]
        return [label for _, label in panels["names"][lo:hi]], slice(lo, hi)

    @property
    def has_surfaces(self) -> bool:
        "Whether a triangulated surface is among the structures (its contact needs the BVH query's kernel)."
        return bool(self.surfaces)


def effective_modulus(E1: float, nu1: float, E2: float, nu2: float) -> float:
    """E* = [(1 - nu1^2)/E1 + (1 - nu2^2)/E2]^-1 [Pa]."""
    return 1.0 / ((1.0 - nu1**2) / E1 + (1.0 - nu2**2) / E2)


def iso_crushing_pressure(h: float, width: float, c_r: float = 2.8e6) -> float:
    """ISO 19906 (A.8.2.4.3) global crushing pressure p_G = C_R [(h/h1)^n (w/h)^m + f_AR] [Pa].

    h1 = 1 m, m = -0.16, n = -0.5 + h/5 for h < 1 m (-0.30 above), f_AR = e^(-w/3h) sqrt(1 + 5h/w)."""
    n = -0.5 + h / 5.0 if h < 1.0 else -0.3
    f_ar = math.exp(-width / (3.0 * h)) * math.sqrt(1.0 + 5.0 * h / width)
    return c_r * ((h / 1.0) ** n * (width / h) ** -0.16 + f_ar)


def crushing_pressure(case: Case, s: Structure, width: float | None = None) -> float:
    """Contact-pressure cap p_c of structure s [Pa] (`contact.crushing_pressure`: 'off' -> 0, 'iso' -> ISO's
    p_G for the structure's waterline width (`width`, default computed), or a number)."""
    cp = case.contact.crushing_pressure
    if cp == "off":
        return 0.0
    if cp == "iso":
        h = case.ice.thickness
        w = waterline_width(s, case.water.level) if width is None else width
        return iso_crushing_pressure(h, max(w, h), case.contact.crushing_cr)
    return float(cp)


def initial_heading_deg(s: Structure) -> float:
    """The heading the structure's frame is built at [deg]: a turning path's first, else heading_deg."""
    return float(s.path[0][4]) if s.path is not None and len(s.path[0]) == 5 else s.heading_deg


def heading(s: Structure) -> np.ndarray:
    a = math.radians(initial_heading_deg(s))
    return np.array([math.cos(a), math.sin(a), 0.0])


def reference_point(s: Structure, water_level: float) -> np.ndarray:
    if s.kind == "sphere":
        z = s.center_z if s.center_z is not None else water_level + s.radius - 0.5
        return np.array([s.center[0], s.center[1], z])
    if s.kind in ("wedge_bow", "mesh") and s.center_z is not None:
        return np.array([s.center[0], s.center[1], s.center_z])
    return np.array([s.center[0], s.center[1], water_level])


def structure_surface(s: Structure) -> tuple[np.ndarray, np.ndarray]:
    """(points about the reference point [m], triangles) of a surface structure, turned to its heading."""
    if s.kind == "wedge_bow":
        points, tris, _ = prepare_surface(*wedge_bow(s.width, s.length_below, s.length_above, s.slope_deg,
                                                     s.entrance_deg, s.parallel_length))
        scale = 1.0
    else:
        points, tris = load_surface(s.file)
        scale = s.scale
    return place_surface(points, scale, initial_heading_deg(s)), tris


def waterline_width(s: Structure, water_level: float, surface=None) -> float:
    """Width of the structure at the water line [m] (the crushing width); `surface`: a surface structure's
    (points, triangles) about its reference point."""
    if s.kind == "plane":
        return s.width
    if s.kind in ("cylinder", "cone"):
        return 2.0 * s.radius
    if s.kind in ("wedge_bow", "mesh"):
        points, tris = surface if surface is not None else structure_surface(s)
        d = heading(s)
        return surface_waterline_width(points, tris, water_level - reference_point(s, water_level)[2],
                                       np.array([-d[1], d[0], 0.0]))
    dz = reference_point(s, water_level)[2] - water_level
    return 2.0 * math.sqrt(max(s.radius**2 - dz**2, 0.0))


def motion_table(s: Structure, water_level: float, duration: float):
    """(times, positions, extrapolate, turned) of the reference point; turned: the angle the structure has
    turned about z since the first row [rad] (a path with headings; zeros otherwise)."""
    if s.path is not None:
        table = np.asarray(s.path, float)
        turned = np.radians(table[:, 4] - table[0, 4]) if table.shape[1] == 5 else np.zeros(len(table))
        return table[:, 0], table[:, 1:4], 0, turned
    v = np.asarray(s.velocity, float) if not isinstance(s.velocity, (int, float)) else s.velocity * heading(s)
    p0 = reference_point(s, water_level)
    return np.array([0.0, 1.0]), np.stack([p0, p0 + v]), 1, np.zeros(2)


def structure_names(structures: list[Structure]) -> list[str]:
    names, seen = [], {}
    for s in structures:
        base = s.name or s.kind
        seen[base] = seen.get(base, 0) + 1
        names.append(base)
    count = {}
    out = []
    for base in names:
        if seen[base] > 1:
            count[base] = count.get(base, 0) + 1
            out.append(f"{base}{count[base]}")
        else:
            out.append(base)
    if len(set(out)) != len(out):
        raise ValueError(f"structure names {out} are not unique")
    return out


def plane_frame(s: Structure) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(normal, up-slope, across) of a plane facing its heading d: n = d sin a + z cos a."""
    d = heading(s)
    a = math.radians(s.slope_deg)
    z = np.array([0.0, 0.0, 1.0])
    normal = d * math.sin(a) + z * math.cos(a)
    up = -d * math.cos(a) + z * math.sin(a)
    across = np.cross(normal, up)
    return normal, up, across


def structure_tessellation(s: Structure, surface: tuple[np.ndarray, np.ndarray] | None = None,
                           fine: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """(points (p, 3) [m], triangles (t, 3)) of structure s about its reference point, in the world's
    orientation at the start (a turned structure is turned by the caller): a triangulated one's own (`surface`,
    as placed), the analytic kinds tessellated. fine=False: for output, a closed sphere (24 x 48) and frustums
    with their end caps (48 around); fine=True: for measuring areas (sim/panels.py), a finer sphere
    (144 x 288) and a cylinder's or cone's wall alone (720 around), the faces the ice can touch."""
    from ..io.vtk import tessellate_frustum, tessellate_rectangle, tessellate_sphere

    origin = np.zeros(3)
    if s.kind in ("wedge_bow", "mesh"):
        return surface
    if s.kind == "sphere":
        return tessellate_sphere(origin, s.radius, n_lat=144 if fine else 24, n_lon=288 if fine else 48)
    if s.kind in ("cylinder", "cone"):
        # The reference point is on the axis at the water line; a cone's face runs from length_below under it to
        # length_above over it, along the slope, a cylinder's wall from length_below to length_above in height.
        below, above = s.length_below, s.length_above
        n = 720 if fine else 48
        if s.kind == "cylinder":
            points, tris = tessellate_frustum(origin, s.radius, s.radius, -below, above, n_around=n)
        else:
            a = math.radians(s.slope_deg)
            points, tris = tessellate_frustum(origin, s.radius + below * math.cos(a), s.radius - above * math.cos(a),
                                              -below * math.sin(a), above * math.sin(a), n_around=n)
        return (points, tris[np.all(tris < 2 * n, axis=1)]) if fine else (points, tris)  # fine: no end fans
    # plane: from length_below under the reference point to length_above over it, up the slope
    _, up, across = plane_frame(s)
    return tessellate_rectangle(up * 0.5 * (s.length_above - s.length_below), up, across,
                                s.length_below + s.length_above, s.width)


def build_structures(case: Case, device: str, surfaces: dict | None = None) -> StructureModel:
    """The device arrays of the case's structures. `surfaces`: {name: (points, triangles)} of the surface
    structures about their reference points, as stored in a checkpoint (default: made or read from the case)."""
    ice, structures = case.ice, case.structure
    names = structure_names(structures)
    count = len(structures)
    rows = max(count, 1)
    kind = np.zeros(rows, np.int32)
    radius = np.zeros(rows)
    normal, up, across, extent = (np.zeros((rows, 3)) for _ in range(4))
    offsets, times, positions, turns = [0], [], [], []
    extrapolate = np.zeros(rows, np.int32)
    ramp = np.zeros(rows)
    moment_offset = np.zeros((rows, 3))
    k_lin, k_hertz, mu, p_c = (np.zeros(rows) for _ in range(4))
    crush_iso = np.zeros((rows, 2))
    surface_id = np.zeros(rows, np.uint64)
    surface_lo, surface_hi = np.zeros((rows, 3)), np.zeros((rows, 3))
    headings = np.zeros((rows, 3))
    inv_mass, stiffness, damping = np.zeros((rows, 3)), np.zeros((rows, 3)), np.zeros((rows, 3))
    thrust = np.zeros((rows, 2))
    yaw, initial_yaw = np.zeros((rows, 3)), np.zeros((rows, 2))
    meshes, placed = [], {}
    facts = []
    h = ice.thickness
    for k, s in enumerate(structures):
        kind[k] = KIND_CODES[s.kind]
        radius[k] = s.radius
        if s.kind == "plane":
            normal[k], up[k], across[k] = plane_frame(s)
            extent[k] = (s.length_below, s.length_above, 0.5 * s.width)
        elif s.kind == "cylinder":
            extent[k] = (s.length_below, s.length_above, 0.0)
        elif s.kind == "cone":
            a = math.radians(s.slope_deg)
            normal[k] = (math.sin(a), math.cos(a), 0.0)
            extent[k] = (s.length_below, s.length_above, 0.0)
        elif kind[k] == SURFACE:
            pts, tris = surfaces[names[k]] if surfaces and names[k] in surfaces else structure_surface(s)
            placed[names[k]] = (pts, tris)
            mesh = wp.Mesh(points=wp.array(pts.astype(np.float32), dtype=wp.vec3, device=device),
                           indices=wp.array(tris.astype(np.int32).ravel(), dtype=wp.int32, device=device))
            meshes.append(mesh)
            surface_id[k] = mesh.id
            surface_lo[k], surface_hi[k] = pts.min(axis=0), pts.max(axis=0)
        headings[k] = heading(s)
        if s.dynamics is not None:
            inv_mass[k], stiffness[k], damping[k], thrust[k] = dynamics_arrays(s.dynamics)
            yaw[k] = yaw_arrays(s.dynamics)
            initial_yaw[k] = (math.radians(s.dynamics.initial_yaw_deg), s.dynamics.initial_yaw_rate)
        t, p, ext, turned = motion_table(s, case.water.level, case.run.duration)
        times.extend(t)
        positions.extend(p)
        turns.extend(turned)
        offsets.append(len(times))
        extrapolate[k] = ext
        ramp[k] = s.ramp_time if ext else 0.0
        ref0 = p[0]
        if s.moment_reference is not None:
            moment_offset[k] = np.asarray(s.moment_reference) - ref0
        e_star = effective_modulus(ice.youngs_modulus, ice.poisson_ratio, s.youngs_modulus, s.poisson_ratio)
        k_lin[k] = 0.25 * math.pi * e_star * h
        # The rim's curvature 2/h, plus the structure's across the contact (a cylinder's in the horizontal).
        # (A surface's own curvature is not known: taken as flat, like a plane's.)
        r_eff = 1.0 / (2.0 / h + (1.0 / s.radius if s.kind in ("sphere", "cylinder", "cone") else 0.0))
        k_hertz[k] = 4.0 / 3.0 * e_star * math.sqrt(r_eff)
        mu[k] = s.friction if s.friction is not None else case.contact.ice_structure_friction
        width = waterline_width(s, case.water.level, placed.get(names[k]))
        p_c[k] = crushing_pressure(case, s, width)
        if case.contact.crushing_pressure == "iso":
            crush_iso[k] = (case.contact.crushing_cr, width)
        facts.append({"name": names[k], "kind": s.kind, "effective_modulus": e_star, "contact_k": k_lin[k],
                      "waterline_width": width, "crushing_pressure": p_c[k], "friction": mu[k],
                      "reference_point": ref0.tolist(),
                      **({"crushing_rate": case.contact.crushing_rate.model_dump()}
                         if case.contact.crushing_rate is not None else {}),
                      **({"dynamics": dynamics_facts(s.dynamics)} if s.dynamics is not None else {})})
    if not times:
        times, positions, turns, offsets = [0.0], [np.zeros(3)], [0.0], [0, 1]

    panels = build_panels(case, placed, names)
    rate = case.contact.crushing_rate
    f32 = lambda a: wp.array(np.asarray(a, np.float32), dtype=float, device=device)  # noqa: E731
    i32 = lambda a: wp.array(np.asarray(a, np.int32), dtype=wp.int32, device=device)  # noqa: E731
    v3 = lambda a: wp.array(np.asarray(a, np.float32).reshape(-1, 3), dtype=wp.vec3, device=device)  # noqa: E731
    return StructureModel(
        count=count, names=names, kind=i32(kind), radius=f32(radius), plane_normal=v3(normal), plane_up=v3(up),
        plane_across=v3(across), plane_extent=v3(extent), path_offsets=i32(offsets), path_time=f32(times),
        path_position=v3(np.asarray(positions)), path_turn=f32(turns), path_extrapolate=i32(extrapolate),
        ramp_time=f32(ramp),
        moment_offset=v3(moment_offset), contact_k=f32(k_lin), hertz_k=f32(k_hertz), friction=f32(mu),
        crush_pressure=f32(p_c), crush_iso=wp.array(crush_iso.astype(np.float32), dtype=wp.vec2, device=device),
        surface_id=wp.array(surface_id, dtype=wp.uint64, device=device), surface_lo=v3(surface_lo),
        surface_hi=v3(surface_hi), heading=v3(headings), dynamics_inv_mass=v3(inv_mass),
        dynamics_stiffness=v3(stiffness), dynamics_damping=v3(damping),
        dynamics_thrust=wp.array(thrust.astype(np.float32), dtype=wp.vec2, device=device),
        dynamics_yaw=v3(yaw),
        rate_speed=f32(rate.speed if rate else [0.0]), rate_factor=f32(rate.factor if rate else [1.0]),
        rate_filter_time=rate.filter_time if rate else 0.0,
        panel_offsets=i32(panels["offsets"] if count else [0, 0]),
        panel_lo=v3(panels["lo"] if len(panels["lo"]) else np.zeros((1, 3))),
        panel_hi=v3(panels["hi"] if len(panels["hi"]) else np.zeros((1, 3))), surfaces=meshes,
        host={"facts": facts, "panels": panels, "surfaces": placed, "times": np.asarray(times), "positions": np.asarray(positions),
              "offsets": np.asarray(offsets), "turns": np.asarray(turns), "extrapolate": extrapolate, "ramp": ramp,
              "contact_k": k_lin, "headings": headings,
              "dynamic": [s.dynamics is not None and s.dynamics.translates for s in structures],
              "yawing": [s.dynamics is not None and s.dynamics.yaws for s in structures],
              "initial_yaw": initial_yaw, "moment_offset": moment_offset,
              "initial_velocity": [np.asarray(s.dynamics.per_axis("initial_velocity")) @ frame_axes_at(heading(s))
                                   if s.dynamics is not None else np.zeros(3) for s in structures]},
    )


def dynamics_arrays(d) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(1/m, k, c, (T_B, v_ow)) per frame axis of [structure.dynamics] `d` (0 on the axes that do not move)."""
    m, k, zeta = (np.asarray(d.per_axis(key)) for key in ("mass", "stiffness", "damping_ratio"))
    moving = m > 0.0
    inv_mass = np.where(moving, 1.0 / np.where(moving, m, 1.0), 0.0)
    damping = 2.0 * zeta * np.sqrt(k * m)
    return inv_mass, k, damping, np.array([d.bollard_pull, d.open_water_speed or 0.0])


def yaw_arrays(d) -> np.ndarray:
    """(1/I, k_psi, c_psi) of [structure.dynamics] `d`'s yaw (zeros: it does not turn under its load)."""
    if not d.yaws:
        return np.zeros(3)
    inertia, k = d.yaw_inertia, d.yaw_stiffness
    return np.array([1.0 / inertia, k, d.yaw_damping + 2.0 * d.yaw_damping_ratio * math.sqrt(k * inertia)])


def dynamics_facts(d) -> dict:
    """Natural frequencies and damping of a moving structure's axes (summary.json: structures.<name>.model)."""
    m, k = np.asarray(d.per_axis("mass")), np.asarray(d.per_axis("stiffness"))
    out = {"axes": list(d.axes), "mass": m.tolist(), "stiffness": k.tolist(),
           "natural_frequency": [math.sqrt(kk / mm) / (2.0 * math.pi) if mm > 0 and kk > 0 else 0.0
                                 for kk, mm in zip(k, m)],
           "damping_ratio": list(d.per_axis("damping_ratio"))}
    if d.yaws:
        out.update(yaw_inertia=d.yaw_inertia, yaw_stiffness=d.yaw_stiffness, yaw_damping_ratio=d.yaw_damping_ratio,
                   yaw_damping=d.yaw_damping,
                   yaw_natural_frequency=math.sqrt(d.yaw_stiffness / d.yaw_inertia) / (2.0 * math.pi))
    if d.bollard_pull > 0.0:
        out.update(bollard_pull=d.bollard_pull, open_water_speed=d.open_water_speed)
    return out


def frame_axes_at(along: np.ndarray) -> np.ndarray:
    """(3, 3) rows: the along (horizontal unit `along`), across (to its left) and vertical axes."""
    return np.array([along, [-along[1], along[0], 0.0], [0.0, 0.0, 1.0]])


def frame_axes(structures: StructureModel, k: int, turned: float) -> np.ndarray:
    """Structure k's frame axes (frame_axes_at) once it has turned by `turned` [rad] from its first heading."""
    return frame_axes_at(turn_z(structures.host["headings"][k], turned))


def host_turn(structures: StructureModel, k: int, t: float, yaw: float = 0.0) -> float:
    """Angle structure k has turned about z by time t [rad] (the same rule as the device kernel): its path's
    turn, plus a yawing structure's `yaw` beyond it (State.structure_yaw's angle) [rad]."""
    h = structures.host
    if h["extrapolate"][k]:
        return yaw
    lo, hi = h["offsets"][k], h["offsets"][k + 1]
    return float(np.interp(t, h["times"][lo:hi], h["turns"][lo:hi])) + yaw


def turn_z(v: np.ndarray, angle: float) -> np.ndarray:
    """Vectors (..., 3) turned by angle [rad] about z."""
    c, s = math.cos(angle), math.sin(angle)
    v = np.asarray(v, float)
    return np.stack([c * v[..., 0] - s * v[..., 1], s * v[..., 0] + c * v[..., 1], v[..., 2]], axis=-1)


def host_position(structures: StructureModel, k: int, t: float, displacement=None) -> np.ndarray:
    """Reference-point position of structure k at time t [m] (the same rule as the device kernel): its path
    point, plus a moving structure's `displacement` from it [m] (State.structure_q, a world vector)."""
    if displacement is not None:
        return host_position(structures, k, t) + np.asarray(displacement, float)
    h = structures.host
    lo, hi = h["offsets"][k], h["offsets"][k + 1]
    times, pos = h["times"][lo:hi], h["positions"][lo:hi]
    if h["extrapolate"][k]:
        v = (pos[1] - pos[0]) / (times[1] - times[0])
        T = h["ramp"][k]
        travelled = t - 0.5 * T if t >= T else (0.5 * t * t / T if T > 0 else t)
        return pos[0] + v * travelled
    return np.array([np.interp(t, times, pos[:, c]) for c in range(3)])


__all__ = ["StructureModel", "build_structures", "crushing_pressure", "host_position", "host_turn", "turn_z",
           "dynamics_arrays", "yaw_arrays", "frame_axes", "frame_axes_at",
           "initial_heading_deg", "iso_crushing_pressure", "effective_modulus",
           "structure_surface", "SPHERE", "PLANE", "CYLINDER", "CONE", "SURFACE", "KIND_CODES"]
