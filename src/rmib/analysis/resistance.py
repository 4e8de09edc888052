"""Lindqvist's (1989) level-ice resistance of a ship bow (host, math only).

G. Lindqvist, "A straightforward method for calculation of ice resistance of ships", POAC '89, Luleå:
the ice crushes at the stem (R_c), the sheet then fails in bending against the bow (R_b), and the broken
pieces are pushed down and slide along the bottom (R_s). All three come from the bow's stem angle φ
(from the horizontal) and waterline entrance half-angle α through the normal angle ψ of the hull surface,
tan ψ = tan φ / sin α. The speed factors 1.4 and 9.4 are Lindqvist's fit to full-scale tests:

    R_c = ½ σ_b h² (tan φ + μ cos φ / cos ψ) / (1 - μ sin φ / cos ψ)
    R_b = 27/64 σ_b B h^1.5 / sqrt(E / (12 (1 - ν²) g ρ_w)) (tan ψ + μ cos φ / (sin α cos ψ)) (1 + 1/cos ψ)
    R_s = (ρ_w - ρ_i) g h B (T (B + T) / (B + 2T) + K),
          K = μ (0.7 L - T/tan φ - B/(4 tan α) + T cos φ cos ψ sqrt(1/sin² φ + 1/tan² α))
    R   = (R_c + R_b) (1 + 1.4 v / sqrt(g h)) + R_s (1 + 9.4 v / sqrt(g L))

Riska ("Design of ice breaking ships", EOLSS) and Su, Riska & Moan (2010) reproduce it; neither they nor
the primary paper could be read here. What the terms were checked against: a public TypeScript
`lindqvist()` (a ship simulator, found by code search) that has every term above, sqrt in K included;
and msevon/ice-resistance-design-load-calculator, whose crushing term and speed factors are the same and
whose bending prefactor 0.003 is 27/64 / sqrt(E/(12(1-ν²)gρ_w)) at E = 2 GPa, ν = 0.3, ρ_w = 1025 kg/m³
(0.00313); its K drops the sqrt and misplaces a bracket, taken as its slips. No published worked example
with every input stated was found, so the tests check hand-computed values and limits.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import asdict, dataclass

from scipy.optimize import brentq


@dataclass(frozen=True)
class LindqvistResistance:
    """Lindqvist's level-ice resistance and its parts, all in N along the ship's motion."""

    crushing: float  # R_c, static [N]
    bending: float  # R_b, static [N]
    submersion: float  # R_s, static [N]
    breaking: float  # (R_c + R_b) (1 + 1.4 v/sqrt(g h)) [N]
    submersion_dynamic: float  # R_s (1 + 9.4 v/sqrt(g L)) [N]
    total: float  # breaking + submersion_dynamic [N]
    normal_angle_deg: float  # ψ, the hull-surface normal angle at the stem [deg]

    def as_dict(self) -> dict:
        return asdict(self)


def _check(name: str, value: float, ok: bool, allowed: str) -> float:
    # one place for the message, so every bad input names itself, its value and what is allowed
    if not (math.isfinite(value) and ok):
        raise ValueError(f"{name}={value!r}: must be {allowed}")
    return float(value)


def lindqvist_resistance(*, thickness: float, flexural_strength: float, youngs_modulus: float,
                         poisson_ratio: float, beam: float, draft: float, length: float, stem_deg: float,
                         entrance_deg: float, speed: float, friction: float, water_density: float = 1025.0,
                         ice_density: float = 900.0, gravity: float = 9.81) -> LindqvistResistance:
    """Level-ice resistance [N] of a ship moving at `speed` [m/s] (≥ 0) through ice `thickness` h [m] of
    `flexural_strength` σ_b [Pa], `youngs_modulus` E [Pa] and `poisson_ratio` ν [-], by Lindqvist (1989).
    Hull: waterline `beam` B, `draft` T and waterline `length` L [m]; `stem_deg` φ, the stem angle from the
    horizontal, and `entrance_deg` α, the waterline entrance half-angle [deg], both strictly between 0 and
    90; `friction` μ, ice on hull [-]. Densities [kg/m³] of water ρ_w and ice ρ_i (ρ_i < ρ_w), `gravity` g
    [m/s²]. Lindqvist's σ_b stands in the crushing term too: the formula has no crushing strength."""
    h = _check("thickness", thickness, thickness > 0, "a positive ice thickness [m]")
    sigma = _check("flexural_strength", flexural_strength, flexural_strength > 0, "positive [Pa]")
    E = _check("youngs_modulus", youngs_modulus, youngs_modulus > 0, "positive [Pa]")
    nu = _check("poisson_ratio", poisson_ratio, 0 <= poisson_ratio < 0.5, "in [0, 0.5)")
    B = _check("beam", beam, beam > 0, "a positive length [m]")
    T = _check("draft", draft, draft > 0, "a positive length [m]")
    L = _check("length", length, length > 0, "a positive length [m]")
    phi_deg = _check("stem_deg", stem_deg, 0 < stem_deg < 90, "strictly between 0 and 90 deg")
    alpha_deg = _check("entrance_deg", entrance_deg, 0 < entrance_deg < 90, "strictly between 0 and 90 deg")
    v = _check("speed", speed, speed >= 0, "non-negative [m/s] (the formula is for ahead motion)")
    mu = _check("friction", friction, friction >= 0, "non-negative")
    rho_w = _check("water_density", water_density, water_density > 0, "positive [kg/m³]")
    rho_i = _check("ice_density", ice_density, 0 < ice_density < rho_w,
                   f"positive and below water_density={rho_w!r} [kg/m³] (the ice must float)")
    g = _check("gravity", gravity, gravity > 0, "positive [m/s²]")

    phi, alpha = math.radians(phi_deg), math.radians(alpha_deg)
    # the normal of the bow surface at the stem, from the stem line and the waterline tangent
    psi = math.atan(math.tan(phi) / math.sin(alpha))
    # friction along the stem lifts the normal force; at μ sin φ / cos ψ ≥ 1 the ice wedges on the bow
    lock = 1.0 - mu * math.sin(phi) / math.cos(psi)
    if lock <= 0.0:
        raise ValueError(f"friction={friction!r} with stem_deg={stem_deg!r}, entrance_deg={entrance_deg!r}: "
                         f"friction too high for this bow, 1 - μ sin φ / cos ψ = {lock:.3g} must be > 0 "
                         f"(μ < {math.cos(psi) / math.sin(phi):.3g} here)")
    crushing = 0.5 * sigma * h**2 * (math.tan(phi) + mu * math.cos(phi) / math.cos(psi)) / lock

    # bending: sqrt(E / (12 (1 - ν²) g ρ_w)) = l_c² / h^1.5 with l_c the sheet's characteristic length,
    # so R_b = 27/64 σ_b B h³ / l_c²: the sheet's bending capacity over the breaking length, ~ h^1.5
    stiffness = math.sqrt(E / (12.0 * (1.0 - nu**2) * g * rho_w))
    bending = (27.0 / 64.0 * sigma * B * h**1.5 / stiffness
               * (math.tan(psi) + mu * math.cos(phi) / (math.sin(alpha) * math.cos(psi)))
               * (1.0 + 1.0 / math.cos(psi)))

    # submersion: buoyancy of the pieces pushed down the bow (first term), friction along the flat
    # bottom (0.7 L less the bow's share) and along the bow surface (K)
    run = (0.7 * L - T / math.tan(phi) - B / (4.0 * math.tan(alpha))
           + T * math.cos(phi) * math.cos(psi) * math.sqrt(1.0 / math.sin(phi)**2 + 1.0 / math.tan(alpha)**2))
    if run < 0.0:
        raise ValueError(f"length={length!r}: too short for this bow (draft={draft!r}, beam={beam!r}); the "
                         f"friction length in K is {run:.3g} m, it must be ≥ 0")
    submersion = (rho_w - rho_i) * g * h * B * (T * (B + T) / (B + 2.0 * T) + mu * run)

    # Lindqvist's speed factors: Froude numbers on the ice thickness and on the waterline length
    breaking = (crushing + bending) * (1.0 + 1.4 * v / math.sqrt(g * h))
    submersion_dynamic = submersion * (1.0 + 9.4 * v / math.sqrt(g * L))
    return LindqvistResistance(crushing=crushing, bending=bending, submersion=submersion, breaking=breaking,
                               submersion_dynamic=submersion_dynamic, total=breaking + submersion_dynamic,
                               normal_angle_deg=math.degrees(psi))


def wedge_bow_length(beam: float, draft: float, stem_deg: float, entrance_deg: float, parallel_length: float) -> float:
    """Waterline length [m] of rmib's wedge bow (`structure.kind = "wedge_bow"`, sim/surfaces.py): the bow
    0.5 B / tan α from the stem to the shoulders, plus the parallel body, which is `parallel_length` at the
    keel and T / tan φ longer at the water line (the stem rakes forward)."""
    return (0.5 * beam / math.tan(math.radians(entrance_deg)) + draft / math.tan(math.radians(stem_deg))
            + parallel_length)


def net_thrust(speed, bollard_pull: float, open_water_speed: float):
    """A ship's net thrust at `speed` u [N] (numbers or arrays): T_B (1 - u/(3 v_ow) - 2/3 (u/v_ow)^2), the
    bollard pull T_B less the open-water resistance, 0 at the open-water speed v_ow (Juva and Riska 2002, the
    form of the Finnish-Swedish ice class rules). The device kernel (forces.structures.move_structure) uses
    the same formula."""
    r = speed / open_water_speed
    return bollard_pull * (1.0 - r / 3.0 - 2.0 / 3.0 * r * r)


def attainable_speed(bollard_pull: float, open_water_speed: float, resistance: Callable[[float], float]) -> float | None:
    """The speed [m/s] at which the net thrust equals the ice `resistance(v)` [N] (a ship's speed in level
    ice), between 0 and the open-water speed; None if the resistance at rest already exceeds the bollard pull
    (the ship is stuck: it rams)."""
    gap = lambda v: net_thrust(v, bollard_pull, open_water_speed) - resistance(v)  # noqa: E731
    if gap(0.0) <= 0.0:
        return None
    return float(brentq(gap, 0.0, open_water_speed, xtol=1e-9))


__all__ = ["LindqvistResistance", "attainable_speed", "lindqvist_resistance", "net_thrust", "wedge_bow_length"]
