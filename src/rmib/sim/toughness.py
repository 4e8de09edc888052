"""Fracture toughness (`ice.fracture_toughness`): each bond's crack-tip strength factor phi_b.

A lattice of brittle bonds runs its cracks at its own toughness, 0.6-0.9 MPa m^0.5 at the spacings a sheet
can afford (0.35-1 m: scripts/lattice_toughness.py), 2.3-3.6 x sea ice's K_IC, and refining the mesh lowers
it only as about l^0.2. With K_IC given, a bond ahead of a crack's tip (forces.bonds.at_crack_tip) breaks
at phi_b = min(1, K_IC / (beta c_T sigma_t sqrt(l_b))) of its strength, beta calibrated on centre-cracked
plates so that they fail at K_IC (docs/model.md, "Fracture toughness"); a bond away from every crack still
breaks at the strength, so the sheet's strength (T4, T5-T5d) is unchanged. phi is capped at 1 (no bond is
made stronger than the ice). A crack advances at most one bond per L0 / c_R, c_R the Rayleigh wave speed.
"""

from __future__ import annotations

import math

import numpy as np

from ..mesh import SheetMesh

LATTICE_TOUGHNESS = 1.61
"beta in phi_b, calibrated on centre-cracked plates at l = 0.35-1 m (at 1.8 they failed at 0.895 K_IC on average; docs/model.md)."


def local_spacing(mesh: SheetMesh) -> np.ndarray:
    """Each bond's local spacing l_b [m]: the mean of its two ends' mean bond lengths (smooth across a
    graded mesh, where one bond's own length scatters by +-20 %; twice the contact radius at each end)."""
    r = mesh.contact_radius
    return r[mesh.bonds[:, 0]] + r[mesh.bonds[:, 1]]


def crack_tip_factors(toughness: float, tensile_limit: float, spacing: np.ndarray) -> np.ndarray:
    """phi_b = min(1, K_IC / (beta sigma_lim sqrt(l_b))) per bond; tensile_limit = c_T sigma_t [Pa]."""
    return np.minimum(1.0, toughness / (LATTICE_TOUGHNESS * tensile_limit * np.sqrt(spacing)))


def rayleigh_speed(ice) -> float:
    """The ice's Rayleigh wave speed c_R [m/s] (Viktorov's c_R = c_s (0.862 + 1.14 nu) / (1 + nu), c_s the
    shear wave speed sqrt(E / (2 (1 + nu) rho))): the fastest a brittle crack runs."""
    nu = ice.poisson_ratio
    return (0.862 + 1.14 * nu) / (1 + nu) * math.sqrt(ice.youngs_modulus / (2 * (1 + nu) * ice.density))
