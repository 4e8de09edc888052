"""Local Delaunay check on the device (thesis §2, Figure 4): one kernel over facets, one stale flag.

A triangulation is Delaunay iff every interior facet is locally Delaunay (Delaunay's lemma): for facet
abc between tetrahedra abcd and abce, e is not inside the circumsphere of abcd. The kernel evaluates, for
each stored facet (a, b, c, d, e), at the current positions x = X + u in float64:

- O_d = orient(a, b, c, d), O_e = orient(a, b, c, e): the two tetrahedra must lie on opposite sides of
  abc (else the mesh has tangled: stale);
- the insphere determinant D of (a, b, c, d) and e, relative to e (rows p - e, |p - e|^2); the facet is
  violated when D * sign(O_d) > tolerance * scale, scale = |a-e| |b-e| |c-e| |d-e| max|p-e| [m^5]. The
  sign comes from the better-conditioned of the two tetrahedra (D is antisymmetric in d <-> e), so a
  sliver on one side does not decide; when both are flat (five nearly coplanar points, D ~ 0) the facet
  is not violated: that is the exactly flat sheet at rest, where every co-circular quad is a tie.

Range gate: a violation matters only when its repair (the 2-3 flip creates edge d-e) would give a pair
within contact reach, |x_d - x_e| < r_d + r_e + skin; facets with a far point as d or e are never stored.
A near-flat sheet has many Delaunay ties between far-apart diagonals that bending flips constantly; the
gate keeps those from triggering rebuilds that could not change the candidate set.
"""

from __future__ import annotations

import time

import numpy as np
import warp as wp

wp.set_module_options({"enable_backward": False})


@wp.func
def point_at(i: int, x_ref: wp.array(dtype=wp.vec3d), u: wp.array(dtype=wp.vec3), n: int):
    if i < n:
        ui = u[i]
        return x_ref[i] + wp.vec3d(wp.float64(ui[0]), wp.float64(ui[1]), wp.float64(ui[2]))
    return x_ref[i]


@wp.func
def orient3(a: wp.vec3d, b: wp.vec3d, c: wp.vec3d, d: wp.vec3d):
    """6 x signed volume of abcd [m^3]."""
    return wp.dot(wp.cross(b - a, c - a), d - a)


@wp.func
def insphere_rel(a: wp.vec3d, b: wp.vec3d, c: wp.vec3d, d: wp.vec3d, e: wp.vec3d):
    """Insphere determinant of sphere(abcd) and e, rows (p - e, |p - e|^2) [m^5]."""
    va = a - e
    vb = b - e
    vc = c - e
    vd = d - e
    m = wp.mat44d(va[0], va[1], va[2], wp.dot(va, va),
                  vb[0], vb[1], vb[2], wp.dot(vb, vb),
                  vc[0], vc[1], vc[2], wp.dot(vc, vc),
                  vd[0], vd[1], vd[2], wp.dot(vd, vd))
    return wp.determinant(m)


@wp.func
def facet_violation(a: wp.vec3d, b: wp.vec3d, c: wp.vec3d, d: wp.vec3d, e: wp.vec3d, tol: wp.float64):
    """1 when facet abc between abcd and abce is not locally Delaunay (or the two tets overlap), else 0."""
    od = orient3(a, b, c, d)
    oe = orient3(a, b, c, e)
    lab = wp.length(b - a)
    lac = wp.length(c - a)
    sd = lab * lac * wp.length(d - a)
    se = lab * lac * wp.length(e - a)
    rd = wp.abs(od) / wp.max(sd, wp.float64(1e-300))
    re = wp.abs(oe) / wp.max(se, wp.float64(1e-300))
    if rd > tol and re > tol and od * oe > wp.float64(0.0):
        return 1  # both on one side of abc: tangled
    if rd <= tol and re <= tol:
        return 0  # five nearly coplanar points: a tie
    sign = wp.float64(1.0)
    if rd >= re:
        if od < wp.float64(0.0):
            sign = wp.float64(-1.0)
    else:
        if oe > wp.float64(0.0):
            sign = wp.float64(-1.0)
    la = wp.length(a - e)
    lb = wp.length(b - e)
    lc = wp.length(c - e)
    ld = wp.length(d - e)
    scale = la * lb * lc * ld * wp.max(wp.max(la, lb), wp.max(lc, ld))
    if sign * insphere_rel(a, b, c, d, e) < -tol * scale:
        return 1
    return 0


@wp.kernel
def delaunay_check_kernel(
    # Check data:
    facets: wp.array2d(dtype=wp.int32),
    facet_count: wp.array(dtype=wp.int32),
    x_ref: wp.array(dtype=wp.vec3d),
    # State in:
    particle_u: wp.array(dtype=wp.vec3),
    radius: wp.array(dtype=float),
    particle_active: wp.array(dtype=wp.int32),
    skin: float,
    early: float,
    tol: wp.float64,
    n: int,
    # Out:
    stale_out: wp.array(dtype=wp.int32),
):
    f = wp.tid()
    if f >= facet_count[0]:  # the buffer has spare rows (a repair refills it without a new array)
        return
    id_ = facets[f, 3]
    ie = facets[f, 4]
    if particle_active[id_] == 0 or particle_active[ie] == 0:
        return
    d = point_at(id_, x_ref, particle_u, n)
    e = point_at(ie, x_ref, particle_u, n)
    touch = wp.float64(radius[id_] + radius[ie])
    reach = touch + wp.float64(skin)
    de = d - e
    de2 = wp.dot(de, de)
    if de2 >= reach * reach:
        return
    a = point_at(facets[f, 0], x_ref, particle_u, n)
    b = point_at(facets[f, 1], x_ref, particle_u, n)
    c = point_at(facets[f, 2], x_ref, particle_u, n)
    if facet_violation(a, b, c, d, e, tol) != 0:
        # STALE_NOW once d, e are within (1 - early) skin of touching: the margin an update that started at
        # STALE_SOON keeps while the device steps on (candidates.py); with early = 1, only when touching
        near = touch + wp.float64((1.0 - early) * skin)
        level = 1
        if de2 < near * near:
            level = 2
        wp.atomic_max(stale_out, 0, level)


def launch_delaunay_check(facets: wp.array, facet_count: wp.array, x_ref: wp.array, particle_u: wp.array,
                          radius: wp.array, particle_active: wp.array, skin: float, tolerance: float,
                          stale_out: wp.array, particle_count: int, early: float = 1.0) -> None:
    """Launch the facet check over the first facet_count[0] rows of `facets` (a thread per row of the
    buffer); raises stale_out[0] on a violation within reach, to STALE_NOW when d, e are within
    (1 - early) skin of touching, else to STALE_SOON (no host read)."""
    if facets.shape[0] == 0:
        return
    wp.launch(delaunay_check_kernel, dim=facets.shape[0], device=facets.device,
              inputs=[facets, facet_count, x_ref, particle_u, radius, particle_active, float(skin), float(early),
                      wp.float64(tolerance), int(particle_count)],
              outputs=[stale_out])


@wp.kernel
def facet_violation_kernel(p: wp.array2d(dtype=wp.float64), tol: wp.float64, out: wp.array(dtype=wp.int32)):
    """Test helper: rows of p hold a, b, c, d, e (15 float64 each)."""
    k = wp.tid()
    a = wp.vec3d(p[k, 0], p[k, 1], p[k, 2])
    b = wp.vec3d(p[k, 3], p[k, 4], p[k, 5])
    c = wp.vec3d(p[k, 6], p[k, 7], p[k, 8])
    d = wp.vec3d(p[k, 9], p[k, 10], p[k, 11])
    e = wp.vec3d(p[k, 12], p[k, 13], p[k, 14])
    out[k] = facet_violation(a, b, c, d, e, tol)


def facet_violations(points: np.ndarray, tolerance: float = 1e-9, device: str = "cpu") -> np.ndarray:
    """The device predicate on a batch of configurations (m, 5, 3) [m] -> (m,) int (1 = violated)."""
    p = np.ascontiguousarray(np.asarray(points, np.float64).reshape(-1, 15))
    out = wp.zeros(len(p), dtype=wp.int32, device=device)
    if len(p):
        wp.launch(facet_violation_kernel, dim=len(p), device=device,
                  inputs=[wp.array(p, dtype=wp.float64, device=device), wp.float64(tolerance)], outputs=[out])
    return out.numpy()


def time_check(finder, model, state, cand, repeat: int = 20) -> float:
    """Mean wall time of one staleness check (both kernels + the flag read) [s]."""
    finder.launch_check(model, state, cand)
    wp.synchronize_device(model.device)
    t0 = time.perf_counter()
    for _ in range(repeat):
        cand.stale.zero_()
        finder.launch_check(model, state, cand)
        cand.stale.numpy()
    return (time.perf_counter() - t0) / repeat


__all__ = ["delaunay_check_kernel", "facet_violation", "facet_violations", "launch_delaunay_check", "time_check"]
