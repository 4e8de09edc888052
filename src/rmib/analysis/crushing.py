"""The crushing bound of a sphere or a vertical cylinder pushed into a straight ice edge (host, numpy).

Where the face is vertical at the water line (the `sphere_bow_deep` and `vertical_cylinder` presets) the ice
does not bend away: it crushes, and with the contact-pressure cap p_c (docs/structures.md) the normal load
cannot pass p_c h w, w the chord along which the structure's water-line circle overlaps the ice; friction on
the face adds at most μ p_c h 2δ. Until the ice splits, every particle on that chord sits at the cap, so the
measured load should follow this envelope.
"""

from __future__ import annotations

import numpy as np


def waterline_chord(radius: float, centre_height: float, indentation: np.ndarray) -> np.ndarray:
    """Chord [m] cut from a straight ice edge by the water-line circle of a sphere (radius R, centre
    `centre_height` above the water line) pushed `indentation` δ [m] past the edge: 2 sqrt(2 a δ - δ^2),
    a = sqrt(R^2 - c^2) the circle's radius, capped at 2a once δ passes a."""
    a2 = radius**2 - centre_height**2
    if a2 <= 0.0:
        raise ValueError(f"centre_height={centre_height} with radius={radius}: the sphere does not reach the "
                         "water line, it has no water-line chord")
    a = np.sqrt(a2)
    d = np.clip(np.asarray(indentation, float), 0.0, a)
    return 2.0 * np.sqrt(2.0 * a * d - d * d)


def friction_projection(radius: float, centre_height: float, indentation: np.ndarray) -> np.ndarray:
    """∫ sin θ ds [m] over the contact arc of the water-line circle pushed δ past a straight edge: what the
    face friction μ p_c h adds to the load along the motion per unit μ p_c h. The arc spans |θ| ≤ θ_m,
    cos θ_m = 1 - δ/a, so it is 2 a (1 - cos θ_m) = 2 δ, and 2a once δ passes a (the front half circle)."""
    a = np.sqrt(radius**2 - centre_height**2)
    return 2.0 * np.clip(np.asarray(indentation, float), 0.0, a)


def crushing_envelope(time: np.ndarray, contact_start: float, speed: float, radius: float, centre_height: float,
                      pressure: float, thickness: float, friction: float = 0.0) -> np.ndarray:
    """p_c h [w(t) + 2 μ δ(t)] [N]: the most load a crushing edge can carry at time t [s], for a sphere or a
    vertical cylinder (centre_height 0) moving at `speed` [m/s] into the edge from `contact_start` [s] on
    (indentation δ = speed (t - contact_start)). The cap bounds each particle's normal force at p_c h 2 r_p,
    whose sum along the motion is p_c h w; with friction μ on the face each particle also carries up to
    μ times that along the face, which adds μ p_c h 2δ (friction_projection). friction = 0: the normal
    part alone, p_c h w, ISO 19906's global crushing load F_G = p_G h w when p_c = p_G."""
    t = np.asarray(time, float)
    delta = speed * (t - contact_start)
    arc = friction_projection(radius, centre_height, delta) if friction else 0.0
    return pressure * thickness * (waterline_chord(radius, centre_height, delta) + friction * arc)


def limit_momentum_impact(mass: float, speed: float, radius: float, centre_height: float, pressure: float,
                          thickness: float) -> tuple[float, float]:
    """(largest indentation δ_m [m], peak load p_c h w(δ_m) [N]) of a free floe of `mass` [kg] hitting a fixed
    sphere or vertical cylinder head-on at `speed` [m/s] and stopped by crushing alone: the limit-momentum
    scenario of ISO 19906 (A.8.2.5), ½ m v² = ∫₀^δm p_c h w(δ) dδ with the water-line chord w of
    waterline_chord; the floe's elastic energy, its rotation and the water are left out."""
    from scipy.integrate import quad
    from scipy.optimize import brentq

    energy = 0.5 * mass * speed**2
    a = np.sqrt(radius**2 - centre_height**2)

    def work(delta: float) -> float:
        return pressure * thickness * quad(lambda d: float(waterline_chord(radius, centre_height, d)), 0.0, delta)[0]

    if work(a) < energy:
        raise ValueError(f"the floe's {energy:.3g} J pass the {work(a):.3g} J of crushing up to the structure's "
                         "widest section: it is not stopped by crushing at the front alone")
    delta = brentq(lambda d: work(d) - energy, 0.0, a, xtol=1e-12)
    return delta, float(pressure * thickness * waterline_chord(radius, centre_height, delta))


__all__ = ["crushing_envelope", "friction_projection", "limit_momentum_impact", "waterline_chord"]
