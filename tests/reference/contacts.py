"""Float64 numpy oracles of the contact laws (src/rmib/forces/structures.py, contacts.py; docs/model.md §Contact).

Written from physics.md §5 independently of the kernels: one particle at a time, plain loops.
"""

from __future__ import annotations

import numpy as np


def disk_normal(a):
    """Contact disks are horizontal whatever the LMN normal (docs/structures.md)."""
    return np.array([0.0, 0.0, 1.0])


def sphere_gap(x, a, core, half_h, centre, radius):
    """Sphero-disk vs sphere: closest core-disk point to the centre, then sphere distances."""
    v = centre - x
    vp = v - (v @ a) * a
    lp = np.linalg.norm(vp)
    p = x + vp * (min(lp, core) / lp) if lp > 0 else x.copy()
    diff = p - centre
    dist = np.linalg.norm(diff)
    n = diff / dist
    return dist - radius - half_h, n, p - half_h * n


def cylinder_gap(x, a, core, half_h, axis_point, radius):
    """Sphero-disk vs vertical cylinder: the core-disk point nearest the axis, then its horizontal distance."""
    v = axis_point - x
    v[2] = 0.0
    vp = v - (v @ a) * a
    lp = np.linalg.norm(vp)
    p = x + vp * (min(lp, core) / lp) if lp > 0 else x.copy()
    d = p - axis_point
    d[2] = 0.0
    dist = np.linalg.norm(d)
    n = d / dist if dist > 0 else np.array([0.0, 0.0, -1.0])  # on the axis: the kernel's choice
    return dist - radius - half_h, n, p - half_h * n


def plane_gap(x, a, core, half_h, origin, normal):
    """Sphero-disk vs plane: the core-disk point lowest along the normal, minus the rim."""
    dn = normal @ a
    toward = normal - dn * a
    lt = np.linalg.norm(toward)
    low = x - toward * (core / lt) if lt > 1e-9 else x.copy()
    s = normal @ (low - origin)
    return s - half_h, low - half_h * normal


def closest_on_triangle(p, a, b, c):
    """Closest point to p on triangle abc (Ericson, Real-Time Collision Detection, 5.1.5)."""
    ab, ac, ap = b - a, c - a, p - a
    d1, d2 = ab @ ap, ac @ ap
    if d1 <= 0 and d2 <= 0:
        return a
    bp = p - b
    d3, d4 = ab @ bp, ac @ bp
    if d3 >= 0 and d4 <= d3:
        return b
    vc = d1 * d4 - d3 * d2
    if vc <= 0 and d1 >= 0 and d3 <= 0:
        return a + d1 / (d1 - d3) * ab
    cp = p - c
    d5, d6 = ab @ cp, ac @ cp
    if d6 >= 0 and d5 <= d6:
        return c
    vb = d5 * d2 - d1 * d6
    if vb <= 0 and d2 >= 0 and d6 <= 0:
        return a + d2 / (d2 - d6) * ac
    va = d3 * d6 - d5 * d4
    if va <= 0 and d4 - d3 >= 0 and d5 - d6 >= 0:
        return b + (d4 - d3) / ((d4 - d3) + (d5 - d6)) * (c - b)
    denom = 1.0 / (va + vb + vc)
    return a + ab * (vb * denom) + ac * (vc * denom)


def winding_number(p, points, tris):
    """Generalised winding number of a closed surface about p (1 inside, 0 outside): solid angles / 4 pi."""
    a, b, c = (points[tris[:, k]] - p for k in range(3))
    la, lb, lc = (np.linalg.norm(v, axis=1) for v in (a, b, c))
    num = np.einsum("ij,ij->i", a, np.cross(b, c))
    den = la * lb * lc + np.einsum("ij,ij->i", a, b) * lc + np.einsum("ij,ij->i", b, c) * la \
        + np.einsum("ij,ij->i", c, a) * lb
    return float(np.sum(2.0 * np.arctan2(num, den)) / (4.0 * np.pi))


def surface_side(p, points, tris, max_dist):
    """(signed distance, unit normal surface -> p, near) of p from a closed surface: brute force over its
    triangles, the side from the winding number (independent of the kernel's BVH and pseudo-normals)."""
    q = np.array([closest_on_triangle(p, *points[t]) for t in tris])
    d2 = np.sum((p - q) ** 2, axis=1)
    k = int(np.argmin(d2))
    dist = float(np.sqrt(d2[k]))
    if dist > max_dist:
        return 1.0, np.array([0.0, 0.0, 1.0]), False
    sign = -1.0 if winding_number(p, points, tris) > 0.5 else 1.0
    return sign * dist, (p - q[k]) * (sign / dist), True


def surface_gap(x, a, core, half_h, points, tris, max_dist):
    """Sphero-disk vs triangulated surface (x about its reference point): the disk point lowest along the
    normal at x's closest surface point, its signed distance less the rim."""
    s0, n0, near = surface_side(x, points, tris, max_dist)
    if not near:
        return 1.0, n0, x
    toward = n0 - (n0 @ a) * a
    lt = np.linalg.norm(toward)
    low = x - toward * (core / lt) if lt > 1e-9 else x.copy()
    s1, n1, near = surface_side(low, points, tris, max_dist)
    if not near:
        return 1.0, n1, low
    return s1 - half_h, n1, low - half_h * n1


def cone_face(x, axis_point, radius, slope_deg):
    """Upward-breaking cone: the tangent plane in x's azimuth (water-line point, outward-up normal, up-slope)."""
    e = np.array([x[0] - axis_point[0], x[1] - axis_point[1], 0.0])
    e = e / np.linalg.norm(e) if np.linalg.norm(e) > 0 else np.array([1.0, 0.0, 0.0])
    a = np.radians(slope_deg)
    z = np.array([0.0, 0.0, 1.0])
    return axis_point + radius * e, np.sin(a) * e + np.cos(a) * z, np.sin(a) * z - np.cos(a) * e


def normal_force(overlap, crushed, k_lin, k_hertz, hertz, cap):
    """Elastic-perfectly plastic normal force: (force, tangent stiffness, new crushed depth)."""
    delta = overlap - crushed
    if delta <= 0:
        return 0.0, k_lin, crushed
    if hertz:
        force, k_tan = k_hertz * delta**1.5, 1.5 * k_hertz * np.sqrt(delta)
    else:
        force, k_tan = k_lin * delta, k_lin
    if cap > 0 and force > cap:
        crushed = overlap - ((cap / k_hertz) ** (2 / 3) if hertz else cap / k_lin)
        force = cap
    return force, k_tan, crushed


def rate_factor(speed, speeds, factors):
    """contact.crushing_rate's factor at an indentation speed: piecewise linear, constant past the table's ends."""
    return float(np.interp(speed, speeds, factors))


def filtered_speed(before, now, blend):
    """The contact's low-passed indentation speed: the first touch's own (before < 0: apart last step)."""
    now = max(now, 0.0)
    return now if before < 0 else before + blend * (now - before)


def structure_contact(x, v, a, mass, area, r_p, h, struct, slip, crushed, dt, zeta, hertz=False, h_ref=None,
                      rate=None, crush_factor=1.0):
    """Force on one particle from one structure, the new (slip, crushed), the contact point and the normal force
    f_n; None force when apart.
    A particle crushed deeper than area / (2 r_p) (the face has done p_c h area of work on it) is removed.
    h: the particle's thickness; h_ref: the thickness the struct's stiffnesses hold at (default h).
    rate: contact.crushing_rate as {speed, factor, blend, filtered}: the cap is p_c h 2 r_p times the table's
    factor at the contact's filtered indentation speed; `filtered` (the speed before) is set to the new one
    (-1 when apart). crush_factor: the particle's crushing-strength factor (ice.strength_variation.crushing),
    which scales the cap.

    struct: dict with kind ('sphere'|'plane'|'cylinder'|'cone'|'surface'), centre, velocity, radius | normal, up, across,
    extent (plane: length_below, length_above, half_width; cylinder: depth, height, -; cone: length_below,
    length_above, -), slope_deg (cone), surface (points, triangles about the centre), k_lin, k_hertz, mu, p_c,
    iso ((C_R, width) where p_c is ISO's, else (0, 0)), turn ((angle turned about z [rad], yaw rate [rad/s])),
    moment_offset."""
    a = disk_normal(a)
    half_h = 0.5 * h
    core = max(r_p - half_h, 0.0)
    centre = struct["centre"]
    angle, yaw_rate = struct.get("turn", (0.0, 0.0))  # turned about z since the start [rad], yaw rate [rad/s]
    cz, sz = np.cos(angle), np.sin(angle)
    turn = lambda v, s=1.0: np.array([cz * v[0] - s * sz * v[1], s * sz * v[0] + cz * v[1], v[2]])  # noqa: E731
    if struct["kind"] == "sphere":
        g, n, c = sphere_gap(x, a, core, half_h, centre, struct["radius"])
    elif struct["kind"] == "surface":
        g, n, c = 1.0, np.zeros(3), x
        reach = 2 * r_p + h
        pts, tris = struct["surface"]
        xl = turn(x - centre, -1.0)
        if np.all(xl > pts.min(axis=0) - reach) and np.all(xl < pts.max(axis=0) + reach):
            g, n, c = surface_gap(xl, a, core, half_h, pts, tris, reach)
            n, c = turn(n), turn(c) + centre
            if g < -reach:
                g = 1.0
    elif struct["kind"] == "cone":
        origin, n, up = cone_face(x, centre, struct["radius"], struct["slope_deg"])
        g, c = plane_gap(x, a, core, half_h, origin, n)
        lb, la, _ = struct["extent"]
        if not (-lb <= (c - origin) @ up <= la) or g < -(2 * r_p + h):
            g = 1.0
    elif struct["kind"] == "cylinder":
        g, n, c = cylinder_gap(x, a, core, half_h, centre, struct["radius"])
        depth, height, _ = struct["extent"]
        if not (-depth <= c[2] - centre[2] <= height) or g < -(2 * r_p + h):
            g = 1.0
    else:
        n = turn(struct["normal"])
        g, c = plane_gap(x, a, core, half_h, centre, n)
        q = c - centre
        lb, la, hw = struct["extent"]
        if not (-lb <= q @ turn(struct["up"]) <= la) or abs(q @ turn(struct["across"])) > hw or g < -(2 * r_p + h):
            g = 1.0
    if g >= 0:
        if rate is not None:
            rate["filtered"] = -1.0
        return None, np.zeros(3), crushed, None, 0.0
    if -g > half_h and crushed == 0 and not np.any(slip):  # came round an edge: no contact
        return None, slip, crushed, None, 0.0
    p_c = struct["p_c"]
    c_r, width = struct.get("iso", (0.0, 0.0))
    if c_r > 0 and h_ref is not None and h != h_ref:  # 'iso': ISO's p_G of the particle's own thickness
        p_c = iso_crushing_pressure(h, max(width, h), c_r)
    cap = p_c * h * 2 * r_p * crush_factor
    rel_v = v - struct["velocity"] - np.cross([0.0, 0.0, yaw_rate], c - centre)  # the face's velocity at c
    if rate is not None:
        rate["filtered"] = filtered_speed(rate["filtered"], -(rel_v @ n), rate["blend"])
        cap *= rate_factor(rate["filtered"], rate["speed"], rate["factor"])
    k_scale = 1.0 if h_ref is None else h / h_ref
    force, k_tan, crushed = normal_force(-g, crushed, k_scale * struct["k_lin"], k_scale * struct["k_hertz"], hertz,
                                         cap)
    if crushed > area / (2 * r_p):  # crushed through: removed from the ice
        return "removed", np.zeros(3), crushed, None, 0.0
    if force <= 0:
        return None, np.zeros(3), crushed, None, 0.0
    c_n = 2 * zeta * np.sqrt(mass * k_tan)
    f_n = force - c_n * (rel_v @ n)
    if cap > 0:
        f_n = min(f_n, cap)
    f_n = max(f_n, 0.0)
    k_t = 0.8 * k_tan
    s = slip - (slip @ n) * n + (rel_v - (rel_v @ n) * n) * dt
    ft = k_t * np.linalg.norm(s)
    if ft > struct["mu"] * f_n:
        s = s * (struct["mu"] * f_n / ft)
    return f_n * n - k_t * s, s, crushed, c, f_n


def panel_loads(contacts, centre, heading_rad, boxes):
    """Force on each panel (P, 3) [N] and the sum of its normal forces (P,) [N] from `contacts` [(force on the
    particle, normal force, contact point)]: a contact loads every box (lo, hi) that holds its contact point in
    the structure's frame (x along the heading `heading_rad` (the turned one), y to its left, z up, about
    `centre`)."""
    e1 = np.array([np.cos(heading_rad), np.sin(heading_rad), 0.0])
    e2 = np.array([-e1[1], e1[0], 0.0])
    force, normal = np.zeros((len(boxes), 3)), np.zeros(len(boxes))
    for f, f_n, c in contacts:
        d = c - centre
        xl = np.array([d @ e1, d @ e2, d[2]])
        for q, (lo, hi) in enumerate(boxes):
            if np.all(xl >= lo) and np.all(xl <= hi):
                force[q] -= f
                normal[q] += f_n
    return force, normal


def disk_pair_gap(dx, a_i, a_j, core_i, core_j, h):
    a = (a_i + a_j) / np.linalg.norm(a_i + a_j)
    s = dx @ a
    inplane = dx - s * a
    d = np.linalg.norm(inplane)
    q = max(d - core_i - core_j, 0.0)
    dist = np.hypot(q, s)
    if dist > 1e-9:
        n = (inplane * (q / d) + s * a) / dist if d > 1e-9 else a * np.sign(s)
    else:
        n = inplane / d if d > 1e-9 else a
    return dist - h, n


def ice_contact(dx, dv, a_i, a_j, r_i, r_j, m_i, m_j, h, k, zeta, mu, slip, dt, dx_rest=None, h_ref=None):
    """Force on particle i of an ice-ice contact (j gets minus it) and the new slip; None when apart.

    h: the thickness, or the pair (h_i, h_j) of two floes' own; k holds at h_ref (default: the pair's mean
    thickness) and scales with the mean. dx_rest: X_j - X_i; a pair overlapping there counts its overlap from
    the reference overlap."""
    h_i, h_j = (h, h) if np.isscalar(h) else h
    core_i, core_j = max(r_i - h_i / 2, 0.0), max(r_j - h_j / 2, 0.0)
    h = 0.5 * (h_i + h_j)
    if h_ref is not None:
        k = k * h / h_ref
    g, n = disk_pair_gap(dx, disk_normal(a_i), disk_normal(a_j), core_i, core_j, h)
    if dx_rest is not None:
        g -= min(disk_pair_gap(dx_rest, disk_normal(a_i), disk_normal(a_j), core_i, core_j, h)[0], 0.0)
    if g >= 0:
        return None, np.zeros(3)
    c_n = 2 * zeta * np.sqrt(m_i * m_j / (m_i + m_j) * k)
    f_n = max(-k * g - c_n * (dv @ n), 0.0)
    s = slip - (slip @ n) * n + (dv - (dv @ n) * n) * dt
    cap = -mu * k * g
    if 0.8 * k * np.linalg.norm(s) > cap:
        s = s * (cap / (0.8 * k * np.linalg.norm(s)))
    return -f_n * n + 0.8 * k * s, s


def ice_contact_crushing(dx, dv, r_i, r_j, m_i, m_j, area_i, area_j, h, k, zeta, mu, slip, crushed, p_c, dt,
                         dx_rest=None):
    """ice_contact with crushing at p_c [Pa] (flat disks, a = e_z): the normal force is elastic on the
    overlap beyond the crushed depth, capped at p_c h 2 min(r_i, r_j); the excess overlap is crushed. When the
    crushed depth passes the smaller particle's area / (2 r) (its crush-through depth), that particle leaves.
    h: (h_i, h_j); k holds at the pair's mean thickness. Returns (force on i | None | "removed i"/"removed j",
    new slip, new crushed depth)."""
    h_i, h_j = h
    a = np.array([0.0, 0.0, 1.0])
    core_i, core_j = max(r_i - h_i / 2, 0.0), max(r_j - h_j / 2, 0.0)
    hm = 0.5 * (h_i + h_j)
    g, n = disk_pair_gap(dx, a, a, core_i, core_j, hm)
    if dx_rest is not None:
        g -= min(disk_pair_gap(dx_rest, a, a, core_i, core_j, hm)[0], 0.0)
    if g >= 0:
        return None, np.zeros(3), crushed
    cap = p_c * hm * min(r_i, r_j)
    spring = k * (-g - crushed)
    if spring > cap:
        crushed, spring = -g - cap / k, cap
    if spring <= 0:
        return None, np.zeros(3), crushed
    gone = "j" if area_j / r_j < area_i / r_i else "i"
    if crushed > (area_j / (2 * r_j) if gone == "j" else area_i / (2 * r_i)):
        return f"removed {gone}", np.zeros(3), crushed
    c_n = 2 * zeta * np.sqrt(m_i * m_j / (m_i + m_j) * k)
    f_n = min(max(spring - c_n * (dv @ n), 0.0), cap)
    s = slip - (slip @ n) * n + (dv - (dv @ n) * n) * dt
    t_cap = mu * spring
    if 0.8 * k * np.linalg.norm(s) > t_cap:
        s = s * (t_cap / (0.8 * k * np.linalg.norm(s)))
    return -f_n * n + 0.8 * k * s, s, crushed


def iso_crushing_pressure(h, w, c_r=2.8e6):
    """ISO 19906 p_G = C_R [(h/h1)^n (w/h)^m + f_AR], h1 = 1 m, m = -0.16, n = -0.5 + h/5 (h < 1 m)."""
    n = -0.5 + h / 5 if h < 1 else -0.3
    return c_r * (h**n * (w / h) ** -0.16 + np.exp(-w / (3 * h)) * np.sqrt(1 + 5 * h / w))


def structure_motion_step(q, qdot, load, v_ref, heading, turned, inv_mass, stiffness, damping, thrust, dt,
                          yaw=(0.0, 0.0, 0.0), moment=(0.0, 0.0, 0.0), moment_offset=(0.0, 0.0, 0.0), psi=(0.0, 0.0)):
    """One step of a structure that moves under its load ([structure.dynamics]), float64: on each moving axis
    e_a of its frame (the heading turned by `turned`, across to its left, vertical), m_a a_a = F.e_a +
    T_net - k_a q.e_a - c_a q'.e_a; the relative velocity is kept on the moving axes only (semi-implicit
    Euler: velocity first, then q += dt q'). thrust = (T_B, v_ow): T_net = T_B (1 - u/3v - 2/3 (u/v)^2) at
    the speed u = v_ref.e_along (Juva and Riska 2002). yaw = (1/I, k_psi, c_psi): I psi'' = M_z - k_psi psi
    - c_psi psi', M_z the moment about the vertical through the reference point (`moment` is about the
    point `moment_offset` from it: M_ref = M + offset x F). Returns (q, q', (psi, psi')); a structure with
    no moving axis is left alone."""
    psi = np.asarray(psi, float)
    if yaw[0] != 0.0:
        m_z = moment[2] + np.cross(moment_offset, load)[2]
        rate = psi[1] + dt * yaw[0] * (m_z - yaw[1] * psi[0] - yaw[2] * psi[1])
        psi = np.array([psi[0] + dt * rate, rate])
    if not np.any(inv_mass):  # rigid: follows its path
        return q, qdot, psi
    c, s = np.cos(turned), np.sin(turned)
    e1 = np.array([c * heading[0] - s * heading[1], s * heading[0] + c * heading[1], 0.0])
    axes = [e1, np.array([-e1[1], e1[0], 0.0]), np.array([0.0, 0.0, 1.0])]
    new_qdot = np.zeros(3)
    for a, e in enumerate(axes):
        if inv_mass[a] == 0.0:
            continue
        f = load @ e - stiffness[a] * (q @ e) - damping[a] * (qdot @ e)
        if a == 0 and thrust[0] > 0.0:
            r = (v_ref @ e) / thrust[1]
            f += thrust[0] * (1.0 - r / 3.0 - 2.0 / 3.0 * r * r)
        new_qdot += (qdot @ e + dt * inv_mass[a] * f) * e
    return q + dt * new_qdot, new_qdot, psi
