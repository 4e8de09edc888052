"""Analytic references for sweep plots: ISO 19906 / Croasdale breaking load on an inclined plane."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass


@dataclass(frozen=True)
class InclinedPlaneLoad:
    """Breaking loads on an inclined plane of width w (physics.md §7.2). Forces [N], lengths [m]."""

    vertical_per_width: float
    "2D vertical breaking force V per metre of width [N/m] (Croasdale 1980), independent of slope."
    xi: float
    "Load ratio (sin a + mu cos a)/(cos a - mu sin a) [-]."
    characteristic_length: float
    "L_c = (D / (rho_w g))^(1/4) with D = E h^3 / (12 (1 - nu^2)) [m]."
    vertical: float
    "Vertical breaking load V w [N]."
    horizontal_2d: float
    "Horizontal breaking load H_B = xi V w (2D) [N]."
    horizontal_iso: float
    "ISO 3D-edge upper bound xi V (w + pi^2 L_c / 4) [N]."

    def as_dict(self) -> dict:
        return asdict(self)


def iso_inclined_plane_load(
    h: float,
    slope_deg: float,
    width: float,
    friction: float = 0.25,
    flexural_strength: float = 0.5e6,
    youngs_modulus: float = 1.0e9,
    water_density: float = 1025.0,
    gravity: float = 9.81,
    poisson_ratio: float = 0.33,
) -> InclinedPlaneLoad:
    """ISO 19906 / Croasdale 2D breaking load of level ice of thickness `h` [m] on a plane of slope
    `slope_deg` [deg from horizontal] and width `width` [m] with ice-structure friction `friction` [-].

    V = 0.68 sigma_f (rho_w g h^5 / E)^(1/4) per metre; xi = (sin a + mu cos a) / (cos a - mu sin a);
    H_B = xi V w; ISO 3D-edge upper bound xi V (w + pi^2 L_c / 4). Ride-up terms are not included.
    Raises ValueError where cos a <= mu sin a (the ice cannot slide up: the load is unbounded).
    """
    if not (h > 0 and width > 0 and friction >= 0 and flexural_strength > 0 and youngs_modulus > 0):
        raise ValueError("iso_inclined_plane_load: h, width, flexural_strength, youngs_modulus must be > 0, "
                         "friction >= 0")
    a = math.radians(slope_deg)
    denom = math.cos(a) - friction * math.sin(a)
    if not (0 < slope_deg < 90) or denom <= 0:
        raise ValueError(f"iso_inclined_plane_load: slope {slope_deg} deg with friction {friction}: need "
                         f"0 < slope < atan(1/mu) = {math.degrees(math.atan2(1, friction)):.1f} deg")
    xi = (math.sin(a) + friction * math.cos(a)) / denom
    v = 0.68 * flexural_strength * (water_density * gravity * h**5 / youngs_modulus) ** 0.25
    rigidity = youngs_modulus * h**3 / (12.0 * (1.0 - poisson_ratio**2))
    lc = (rigidity / (water_density * gravity)) ** 0.25
    return InclinedPlaneLoad(vertical_per_width=v, xi=xi, characteristic_length=lc, vertical=v * width,
                             horizontal_2d=xi * v * width, horizontal_iso=xi * v * (width + math.pi**2 * lc / 4.0))


__all__ = ["InclinedPlaneLoad", "iso_inclined_plane_load"]
