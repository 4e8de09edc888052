"""The tangential spring with a Coulomb cap that every frictional contact uses (broken bonds, ice-ice and
ice-structure contact)."""

from __future__ import annotations

import warp as wp

wp.set_module_options({"enable_backward": False, "fast_math": True})


@wp.func
def friction_update(slip: wp.vec3, dv: wp.vec3, e: wp.vec3, dt: float, k_t: float, f_cap: float):
    """Incremental tangential spring with a Coulomb cap; returns the new slip (force = k_t * slip)."""
    s = slip - wp.dot(slip, e) * e
    s = s + (dv - wp.dot(dv, e) * e) * dt
    f = k_t * wp.length(s)
    if f > f_cap:
        s = s * (f_cap / f)
    return s
