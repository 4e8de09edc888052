"""Critical time step of the explicit scheme: a per-particle Gershgorin bound, computed once at setup."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from ..sim.model import MODEL_THESIS, Model


@dataclass(frozen=True)
class TimeStepBound:
    critical: float
    "Gershgorin bound on the stable step [s] (a lower bound of 2 / omega_max)."
    in_plane: float
    "Bound from the axial springs alone [s]."
    bending: float
    "Bound from the out-of-plane springs (+ heave stiffness) [s]."

    def as_dict(self) -> dict:
        return {"critical": self.critical, "in_plane": self.in_plane, "bending": self.bending}


def _shrink(zeta):
    """A dashpot of ratio zeta shortens the stable step of an oscillator by sqrt(1 + zeta^2) - zeta."""
    return np.sqrt(1.0 + zeta**2) - zeta


def critical_time_step(model: Model, mass_scale: float, damping_ratio: float, contact_k: float = 0.0,
                       contact_damping_ratio: float = 0.0) -> TimeStepBound:
    """dt_c = min_i sqrt(2 m_i / (sum_j k_ij + k_c)) in-plane; 2/sqrt((rowsum|K_b| + k_c)/m_i) out of plane.

    k_c is the stiffest contact a particle may carry (physics.md §6). Dashpots shorten each particle's
    bound by _shrink(zeta_i); dashpot coefficients add, so zeta_i = (zeta_b sqrt(K_i) + zeta_c sqrt(k_c)) /
    sqrt(K_i + k_c) mixes the bond ratio over the bond stiffness K_i and the contact ratio over k_c."""
    from ..calibration import bending_stiffness_matrix

    host = model.host
    mesh = host["mesh"]
    inertia = host["mass"] * mass_scale
    bi, bj = mesh.bonds[:, 0], mesh.bonds[:, 1]
    k = host["k_b"]
    if model.bond_model == MODEL_THESIS:
        k = np.maximum(k, abs(host["shear_k"]))
    bonds = np.bincount(bi, k, model.particle_count) + np.bincount(bj, k, model.particle_count)

    def bound(rows, factor):
        total = np.maximum(rows + contact_k, 1e-30)
        zeta = (damping_ratio * np.sqrt(rows) + contact_damping_ratio * np.sqrt(contact_k)) / np.sqrt(total)
        return factor * np.sqrt(inertia / total) * _shrink(zeta)

    moving = host["fix"] != 7
    dt_in = float(np.min(bound(bonds, np.sqrt(2.0))[moving])) if moving.any() else np.inf
    if model.bond_model == MODEL_THESIS:
        rows = 2.0 * bonds
    else:
        K = bending_stiffness_matrix(mesh, host["bend_k"])
        rows = np.asarray(abs(sp.csr_matrix(K)).sum(axis=1)).ravel()
    if model.water_enabled:
        rows = rows + model.water_density * model.gravity * host["area"]
    dt_b = float(np.min(bound(rows, 2.0)[moving])) if moving.any() else np.inf
    return TimeStepBound(critical=min(dt_in, dt_b), in_plane=dt_in, bending=dt_b)
