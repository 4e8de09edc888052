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


def critical_time_step(model: Model, mass_scale: float, damping_ratio: float) -> TimeStepBound:
    """dt_c = min_i sqrt(2 m_i / sum_j k_ij) in-plane; 2/sqrt(rowsum|K_b|/m_i) out of plane.

    A dashpot of ratio zeta shortens the stable step by sqrt(1 + zeta^2) - zeta."""
    from ..calibration import bending_stiffness_matrix

    host = model.host
    mesh = host["mesh"]
    inertia = host["mass"] * mass_scale
    bi, bj = mesh.bonds[:, 0], mesh.bonds[:, 1]
    k = host["k_b"]
    if model.bond_model == MODEL_THESIS:
        k = np.maximum(k, abs(host["shear_k"]))
    ksum = np.bincount(bi, k, model.particle_count) + np.bincount(bj, k, model.particle_count)
    moving = host["fix"] != 7
    dt_in = float(np.min(np.sqrt(2.0 * inertia[moving] / np.maximum(ksum[moving], 1e-30)))) if moving.any() else np.inf
    if model.bond_model == MODEL_THESIS:
        rows = 2.0 * ksum
    else:
        K = bending_stiffness_matrix(mesh, host["bend_k"])
        rows = np.asarray(abs(sp.csr_matrix(K)).sum(axis=1)).ravel()
    if model.water_enabled:
        rows = rows + model.water_density * model.gravity * host["area"]
    dt_b = float(np.min(2.0 / np.sqrt(np.maximum(rows[moving], 1e-30) / inertia[moving]))) if moving.any() else np.inf
    shrink = np.sqrt(1.0 + damping_ratio**2) - damping_ratio
    return TimeStepBound(critical=min(dt_in, dt_b) * shrink, in_plane=dt_in * shrink, bending=dt_b * shrink)
