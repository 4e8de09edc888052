"""The crushing bound of a sphere pushed into a straight ice edge (host, numpy).

Where the face is vertical at the water line (the `sphere_bow_deep` preset) the ice does not bend away: it
crushes, and with the contact-pressure cap p_c (docs/structures.md) the load cannot pass p_c h w, w the
chord along which the sphere's water-line circle overlaps the ice. Until the ice splits, every particle on
that chord sits at the cap, so the measured load should follow this envelope.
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


def crushing_envelope(time: np.ndarray, contact_start: float, speed: float, radius: float, centre_height: float,
                      pressure: float, thickness: float) -> np.ndarray:
    """p_c h w(t) [N]: the most load a crushing edge can carry at time t [s], for a sphere moving at `speed`
    [m/s] into the edge from `contact_start` [s] on (indentation δ = speed (t - contact_start))."""
    t = np.asarray(time, float)
    return pressure * thickness * waterline_chord(radius, centre_height, speed * (t - contact_start))


__all__ = ["crushing_envelope", "waterline_chord"]
