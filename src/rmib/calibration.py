"""Stiffness and strength calibration of the bonded sheet (linear static lattice solves).

The force law is the one in ``docs/model.md``; this module uses its linearisation about the flat,
unstressed reference sheet:

* in-plane: linear axial springs, k_b = c_E E h (A_T1 + A_T2) / L0^2  [N/m];
* out-of-plane: the LMN tangent-plane spring, linearised. For a flat sheet the LSQ plane through x_i
  has slope g_i = (R^T R)^-1 R^T (z_nbr - z_i) (rows of R: r_ij = X_j - X_i), the deviation is
  w_ij = z_j - z_i - g_i . r_ij, i.e. w = B_i z, and E_i = 1/2 k_s,i |B_i z|^2 with
  k_s,i = c_B (32/3) D A_i / sum_j L0_ij^4  [N/m]. This is the exact linearisation of the LMN spring
  (the d a_i / d x terms vanish, physics.md section 0.3).

`calibrate` imposes affine in-plane fields and quadratic out-of-plane fields on the boundary, solves
the interior equilibrium (scipy.sparse direct solves), measures the homogenised membrane stiffness and
bending rigidity in an interior window and returns the correction factors c_E, c_B, the strain
concentration factors c_T, c_F used by the failure criterion, the stencil weights of the bending-stress
reading (`stencil_weights`) and the outline bonds' own flexural factor (`edge_flexural_factors`). Results
are cached on disk.

SI units throughout: lengths [m], E [Pa], D [N m], k [N/m], membrane stress [N/m].
"""

from __future__ import annotations

import hashlib
import io
import json
import os
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from scipy.spatial import cKDTree

# Bump whenever the method or its numbers change, so old cache entries are ignored.
CALIBRATION_VERSION = "7"  # 7: the outline bonds' flexural factor (6: per bond; 5: stencil weights, c_F with them)

# Interior window: nodes at least WINDOW_MARGIN mean bond lengths from the nearest boundary node.
WINDOW_MARGIN = 3.0
# A node whose neighbour moment matrix has lambda_min < COLLINEAR_TOL * lambda_max has no bending
# spring (model.md: collinear neighbours -> free hinge).
COLLINEAR_TOL = 1e-6
# Cap of the free-edge moment scale. Along straight edges it lies in 0.35-1.3 (measured on the presets'
# meshes); far larger values (up to 90) come from corner stencils, where the one-edge bending mode does not
# apply: with both edges free the plate moment at a corner is smaller, not larger, than along an edge.
MAX_EDGE_MOMENT_SCALE = 1.5
# Box of the stencil weights (docs/model.md): wide enough to take out most of the stencil-to-stencil
# scatter (max/median reading 1.34 -> 1.06 on a Lloyd mesh; [0.7, 1.3]: 1.11, [0.33, 3]: 1.05), narrow
# enough that a stencil left with a few of its bonds still reads a positive, near-raw sum.
STENCIL_WEIGHT_BOUNDS = (0.5, 1.5)
# Stencil weights are fitted for particles at least this many bonds from the outline. The specimens clamp
# the outline and its first ring, whose stencils see the imposed field rather than the relaxed lattice, and
# in a run those stencils sit at a free edge, where the specimens' uniform field does not hold: weighted
# there, a 2 m cantilever strip at 0.5 m read up to 1.39 x the beam stress in its span (unweighted 1.19,
# and the crack left the root).
FIT_HOPS = 2
FIT_BATCH = 65536  # particles per batch of the weights' fit (its work arrays: a few hundred MB)
# Cap of the outline bonds' readings of the free-edge mode (the stencil weights' upper bound). Along straight
# edges of Lloyd meshes they lie in 0.9-1.25; lower readings come from corners and kinks, where the one-edge
# bending mode does not hold (a corner's plate stress is lower, not higher, than an edge's).
MAX_EDGE_FLEXURAL_FACTOR = 1.5


@dataclass(frozen=True)
class Material:
    """Ice sheet material. youngs_modulus [Pa], poisson_ratio [-], thickness [m], strengths [Pa]."""

    youngs_modulus: float
    poisson_ratio: float
    thickness: float
    tensile_strength: float
    flexural_strength: float

    @property
    def flexural_rigidity(self) -> float:
        """D = E h^3 / (12 (1 - nu^2)) [N m]."""
        return self.youngs_modulus * self.thickness**3 / (12.0 * (1.0 - self.poisson_ratio**2))


@dataclass(frozen=True)
class Calibration:
    """Calibration factors of a mesh and the measured sheet constants.

    stiffness_factor c_E = E_target / E_measured (in-plane, area-local k with c_E = 1) [-]
    bending_factor   c_B = D_target / D_measured (LMN spring with c_B = 1) [-]
    tensile_factor   c_T = max interior bond axial strain / affine strain, uniaxial stress (max of x, y) [-]
    flexural_factor  c_F = max interior bond bending stress sigma_b / plate stress 6 |M|_max / h^2, cylindrical
                     bending, with c_B applied (sigma_b: `bending_stress`, the failure measure of the model) [-]
    *_raw: measured with all factors 1; youngs_modulus [Pa], poisson_ratio, flexural_rigidity [N m]:
    re-measured with c_E and c_B applied (a check: they must equal the targets).
    tensile/flexural_factor_p99: the 99th percentile instead of the maximum.
    flexural_factor_median: median over window particles of their most loaded bond's ratio (the model's c_F).
    The three flexural factors are measured with the stencil weights; *_unweighted: the same without them
    (the reading of `bond.stencil_weights = false`).
    stencil_weight_bound_fraction: share of the fitted weights that sit on a bound of STENCIL_WEIGHT_BOUNDS.
    stencil_weights: per CSR neighbour entry of the mesh (mesh.neighbor_index order) [-]; 1 where not fitted
    (particles within a bond of the outline, free hinges).
    edge_flexural_factor: the outline bonds' flexural factor, the median outline bond's reading of the free
    edge's stress (`edge_flexural_factors`) [-].
    stencil_weights is not part of as_dict (an array per mesh, cached beside the JSON).
    bending_poisson_ratio_raw: "bending Poisson ratio" of the lattice from a two-parameter fit (1/3 ideal).
    D_measured is the mean of the three single-mode fits (z = x^2/2, y^2/2, xy) with nu fixed at the
    target nu.
    """

    stiffness_factor: float
    bending_factor: float
    tensile_factor: float
    flexural_factor: float
    youngs_modulus_raw: float
    poisson_ratio_raw: float
    flexural_rigidity_raw: float
    youngs_modulus: float
    poisson_ratio: float
    flexural_rigidity: float
    tensile_factor_p99: float = float("nan")
    flexural_factor_p99: float = float("nan")
    flexural_factor_median: float = float("nan")
    bending_poisson_ratio_raw: float = float("nan")
    window_node_count: int = 0
    mean_bond_length: float = float("nan")
    flexural_factor_unweighted: float = float("nan")
    flexural_factor_p99_unweighted: float = float("nan")
    flexural_factor_median_unweighted: float = float("nan")
    stencil_weight_bound_fraction: float = float("nan")
    edge_flexural_factor: float = float("nan")
    stencil_weights: np.ndarray | None = field(default=None, repr=False, compare=False)

    def as_dict(self) -> dict:
        return {f.name: getattr(self, f.name) for f in fields(self) if f.name != "stencil_weights"}

    @classmethod
    def from_dict(cls, data: dict) -> "Calibration":
        names = {f.name for f in fields(cls)}
        return cls(**{k: v for k, v in data.items() if k in names})


# ----------------------------------------------------------------------------------------------
# Stiffnesses and matrices


def _bond_vectors(mesh) -> tuple[np.ndarray, np.ndarray]:
    """Rest vectors R_b = X_j - X_i (b, 2) [m] and rest lengths L0 (b,) [m]."""
    bonds = np.asarray(mesh.bonds, dtype=np.int64)
    pts = np.asarray(mesh.points, dtype=np.float64)
    d = pts[bonds[:, 1]] - pts[bonds[:, 0]]
    return d, np.hypot(d[:, 0], d[:, 1])


def axial_stiffness(mesh, material: Material) -> np.ndarray:
    """Area-local axial stiffness k_b = E h (A_T1 + A_T2) / L0^2 [N/m], shape (b,), without c_E."""
    _, length = _bond_vectors(mesh)
    area = np.asarray(mesh.bond_triangle_area, dtype=np.float64)
    return material.youngs_modulus * material.thickness * area / length**2


def bending_stiffness(mesh, material: Material) -> np.ndarray:
    """LMN spring k_s,i = (32/3) D A_i / sum_j L0_ij^4 [N/m], shape (n,), without c_B.

    The sum runs over all (initial) bonded neighbours of i; isolated nodes get 0.
    """
    _, length = _bond_vectors(mesh)
    bonds = np.asarray(mesh.bonds, dtype=np.int64)
    n = len(mesh.points)
    l4 = np.bincount(bonds[:, 0], weights=length**4, minlength=n) + np.bincount(
        bonds[:, 1], weights=length**4, minlength=n
    )
    area = np.asarray(mesh.particle_area, dtype=np.float64)
    out = np.zeros(n)
    ok = l4 > 0
    out[ok] = (32.0 / 3.0) * material.flexural_rigidity * area[ok] / l4[ok]
    return out


def inplane_stiffness_matrix(mesh, k_b: np.ndarray) -> sp.csr_matrix:
    """(2n, 2n) stiffness of linear axial springs [N/m]; dof 2i = u_x, 2i+1 = u_y of node i.

    Each bond contributes k e e^T to the (i,i), (j,j) blocks and -k e e^T to (i,j), (j,i)
    (the small-strain limit of k (L - L0) e; no transverse stiffness).
    """
    d, length = _bond_vectors(mesh)
    e = d / length[:, None]
    bonds = np.asarray(mesh.bonds, dtype=np.int64)
    n = len(mesh.points)
    kb = np.asarray(k_b, dtype=np.float64)
    # block[b, a, c] = k e_a e_c
    block = kb[:, None, None] * e[:, :, None] * e[:, None, :]
    a = np.array([0, 0, 1, 1])
    c = np.array([0, 1, 0, 1])
    vals = block[:, a, c]  # (b, 4)
    i2 = 2 * bonds[:, 0:1]
    j2 = 2 * bonds[:, 1:2]
    rows = np.concatenate([i2 + a, j2 + a, i2 + a, j2 + a], axis=1).ravel()
    cols = np.concatenate([i2 + c, j2 + c, j2 + c, i2 + c], axis=1).ravel()
    data = np.concatenate([vals, vals, -vals, -vals], axis=1).ravel()
    return sp.coo_matrix((data, (rows, cols)), shape=(2 * n, 2 * n)).tocsr()


@dataclass(frozen=True)
class _BendingOperator:
    """Linear map w = B z over the half-edges (i -> j) of nodes with an active bending spring."""

    B: sp.csr_matrix  # (e, n): w_e = sum_k B[e, k] z_k [m per m of z]
    owner: np.ndarray  # (e,) node i of the half-edge
    neighbor: np.ndarray  # (e,) node j
    length: np.ndarray  # (e,) L0_ij [m]
    active: np.ndarray  # (n,) node has a bending spring
    edge: np.ndarray  # (e,) the half-edge's entry in the mesh's CSR neighbour arrays


def _bending_operator(mesh) -> _BendingOperator:
    """Build B: w_ij = z_j - z_i - r_ij^T M_i^-1 sum_k r_ik (z_k - z_i), M_i = sum_k r_ik r_ik^T."""
    pts = np.asarray(mesh.points, dtype=np.float64)
    n = len(pts)
    off = np.asarray(mesh.neighbor_offsets, dtype=np.int64)
    nbr = np.asarray(mesh.neighbor_index, dtype=np.int64)
    deg = np.diff(off)
    owner = np.repeat(np.arange(n), deg)
    r = pts[nbr] - pts[owner]

    mxx = np.bincount(owner, r[:, 0] * r[:, 0], minlength=n)
    mxy = np.bincount(owner, r[:, 0] * r[:, 1], minlength=n)
    myy = np.bincount(owner, r[:, 1] * r[:, 1], minlength=n)
    # Eigenvalues of the 2x2 moment matrix; collinear or < 2 neighbours -> free hinge.
    tr = mxx + myy
    disc = np.sqrt(np.maximum(0.25 * (mxx - myy) ** 2 + mxy**2, 0.0))
    lam_max = 0.5 * tr + disc
    lam_min = 0.5 * tr - disc
    active = (deg >= 2) & (lam_min > COLLINEAR_TOL * lam_max)

    det = np.where(active, mxx * myy - mxy**2, 1.0)
    # M^-1 = [[myy, -mxy], [-mxy, mxx]] / det
    ixx, ixy, iyy = myy / det, -mxy / det, mxx / det

    keep = active[owner]
    e_idx = np.flatnonzero(keep)  # half-edges kept, in CSR order
    own = owner[e_idx]
    re = r[e_idx]
    # q_e = M_i^-1 r_e, so P_ek = q_e . r_k (hat matrix of the LSQ slope fit)
    q = np.stack([ixx[own] * re[:, 0] + ixy[own] * re[:, 1], ixy[own] * re[:, 0] + iyy[own] * re[:, 1]], axis=1)

    # All (e, k) pairs within the same node: e repeated deg times, k runs over that node's entries.
    m = deg[own]
    e_rep = np.repeat(np.arange(len(e_idx)), m)
    block_start = np.cumsum(m) - m
    pos = np.arange(len(e_rep)) - np.repeat(block_start, m)
    k_glob = off[own[e_rep]] + pos  # global CSR entry of neighbour k
    p_ek = np.einsum("ij,ij->i", q[e_rep], r[k_glob])
    # column nbr_k: delta_ek - P_ek; the delta lands where k == e
    self_pair = k_glob == e_idx[e_rep]
    pair_val = self_pair.astype(np.float64) - p_ek
    # column i: -(1 - sum_k P_ek)
    centre_val = -np.bincount(e_rep, weights=pair_val, minlength=len(e_idx))

    rows = np.concatenate([e_rep, np.arange(len(e_idx))])
    cols = np.concatenate([nbr[k_glob], own])
    data = np.concatenate([pair_val, centre_val])
    B = sp.csr_matrix((data, (rows, cols)), shape=(len(e_idx), n))
    length = np.hypot(re[:, 0], re[:, 1])
    return _BendingOperator(B=B, owner=own, neighbor=nbr[e_idx], length=length, active=active, edge=e_idx)


def free_edge_moment_scale(mesh, k_s: np.ndarray, material: Material) -> np.ndarray:
    """Per-particle factor s_i of the moment virial [-], shape (n,): 1 inside the sheet; on the boundary,
    s_i = D (1 - nu^2) / M_tt, where M_tt is the virial moment (1/A_i) sum_j k_s,i w_ij (t.r_ij)^2 / 2 of the
    particle's own one-sided stencil under the free-edge bending mode kappa = t t^T - nu n n^T (t: edge
    tangent from its boundary bonds, n: edge normal; M_nn = 0 at a free edge) - the exact plate moment there.

    A one-sided stencil cannot see curvature normal to the edge (its tangent plane absorbs it) and reads
    the moment along the edge 1.3-1.5x too high; this normalises it from the reference geometry alone.
    k_s: the bending spring [N/m] (with c_B)."""
    pts = np.asarray(mesh.points, dtype=np.float64)
    n = len(pts)
    off = np.asarray(mesh.neighbor_offsets, dtype=np.int64)
    nbr = np.asarray(mesh.neighbor_index, dtype=np.int64)
    nb = np.asarray(mesh.neighbor_bond, dtype=np.int64)
    on_edge = np.asarray(mesh.bond_is_boundary, dtype=bool)
    area = np.asarray(mesh.particle_area, dtype=np.float64)
    nu, D = material.poisson_ratio, material.flexural_rigidity
    scale = np.ones(n)
    for i in np.flatnonzero(np.asarray(mesh.node_is_boundary, dtype=bool)):
        r = pts[nbr[off[i]:off[i + 1]]] - pts[i]
        edge = r[on_edge[nb[off[i]:off[i + 1]]]]
        XtX = r.T @ r
        # With two neighbours (an acute corner) the tangent plane passes through all three points: the
        # stencil sees no curvature, w = 0 and M_tt would be round-off, its inverse a huge false scale.
        if len(edge) == 0 or len(r) < 3 or np.linalg.det(XtX) <= COLLINEAR_TOL * np.trace(XtX) ** 2:
            continue
        edge = edge / np.linalg.norm(edge, axis=1)[:, None]
        t = np.linalg.eigh(edge.T @ edge)[1][:, 1]
        nrm = np.array([-t[1], t[0]])
        kappa = np.outer(t, t) - nu * np.outer(nrm, nrm)
        z = 0.5 * np.einsum("ja,ab,jb->j", r, kappa, r)
        w = z - r @ np.linalg.solve(XtX, r.T @ z)  # deviation from the LSQ tangent plane through x_i
        m_tt = k_s[i] / (2.0 * area[i]) * np.sum(w * (r @ t) ** 2)
        if m_tt > 1e-9 * k_s[i] / (2.0 * area[i]) * np.sum(np.abs(z) * (r @ t) ** 2):  # not round-off
            scale[i] = min(D * (1.0 - nu**2) / m_tt, MAX_EDGE_MOMENT_SCALE)
    return scale


def bending_stiffness_matrix(mesh, k_s: np.ndarray, _op: _BendingOperator | None = None) -> sp.csr_matrix:
    """(n, n) stiffness of the linearised LMN springs on the vertical displacement z [N/m].

    K_b = sum_i k_s,i B_i^T B_i, so z^T K_b z / 2 = sum_i k_s,i |w_i|^2 / 2.
    """
    op = _bending_operator(mesh) if _op is None else _op
    ks = np.asarray(k_s, dtype=np.float64)[op.owner]
    return (op.B.T @ sp.diags(ks) @ op.B).tocsr()


# ----------------------------------------------------------------------------------------------
# Solves and measurements


def _spd_factor(A: sp.spmatrix):
    """SuperLU factor of a symmetric positive definite matrix.

    SPD needs no pivoting: symmetric mode with MMD on A^T + A keeps the fill of a 2D stencil low
    (17k nodes: 0.3 s instead of 11 s with the default partial pivoting and COLAMD).
    """
    return spla.splu(sp.csc_matrix(A), permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                     options=dict(SymmetricMode=True))


def _solve_dirichlet(K: sp.csr_matrix, fixed: np.ndarray, values: np.ndarray, factor=None):
    """Solve K u = 0 on free dofs with u[fixed] = values (nfixed, m); returns (u (ndof, m), factor).

    factor = (lu, s): a factor of K_ff / s from an earlier call on the same mesh with a matrix that
    differs only by the scalar s (the re-run with c_E, c_B applied), so it is not recomputed.
    """
    free = ~fixed
    Kc = K.tocsc()
    K_fc = Kc[free][:, fixed]
    rhs = -(K_fc @ values)
    u = np.zeros((K.shape[0], values.shape[1]))
    u[fixed] = values
    if free.any():
        if factor is None:
            factor = (_spd_factor(Kc[free][:, free]), 1.0)
        lu, s = factor
        u[free] = lu.solve(rhs) / s
    return u, factor


def graph_hops(mesh, sources: np.ndarray, max_hops: int) -> np.ndarray:
    """Bond-graph distance (capped at max_hops + 1) from the `sources` node mask."""
    n = len(mesh.points)
    bonds = np.asarray(mesh.bonds, dtype=np.int64)
    hops = np.full(n, max_hops + 1, dtype=np.int64)
    hops[sources] = 0
    front = sources.copy()
    for h in range(1, max_hops + 1):
        reach = np.zeros(n, dtype=bool)
        f = front[bonds[:, 0]] | front[bonds[:, 1]]
        reach[bonds[f].ravel()] = True
        new = reach & (hops > h)
        hops[new] = h
        front = new
    return hops


def _window(mesh, mean_length: float) -> np.ndarray:
    """Interior window: nodes at least WINDOW_MARGIN mean bond lengths from any boundary node.

    Narrow sheets (a 2 m strip) fall back to the inner half of the distance range so that a window
    always exists.
    """
    pts = np.asarray(mesh.points, dtype=np.float64)
    bnd = np.asarray(mesh.node_is_boundary, dtype=bool)
    dist, _ = cKDTree(pts[bnd]).query(pts)
    margin = min(WINDOW_MARGIN * mean_length, 0.5 * dist.max())
    win = (dist >= margin) & ~bnd
    if win.sum() < 3:
        raise ValueError("mesh has no interior window for calibration (too few interior nodes)")
    return win


def _fit_gradient(X: np.ndarray, u: np.ndarray) -> np.ndarray:
    """LSQ affine fit u ~ u0 + G X; X (m, 2), u (m, c) -> G (c, 2)."""
    A = np.column_stack([np.ones(len(X)), X])
    coef, *_ = np.linalg.lstsq(A, u, rcond=None)
    return coef[1:].T


def _measure_inplane(mesh, k_b, win, centre, factor=None):
    """Three affine boundary fields -> window strain E (3,3), membrane stress S (3,3) [N/m] (Voigt,
    columns = cases xx, yy, shear) and bond strains (b, 3)."""
    pts = np.asarray(mesh.points, dtype=np.float64) - centre
    n = len(pts)
    bnd = np.asarray(mesh.node_is_boundary, dtype=bool)
    d, length = _bond_vectors(mesh)
    e = d / length[:, None]
    bonds = np.asarray(mesh.bonds, dtype=np.int64)

    grads = [np.array([[1.0, 0.0], [0.0, 0.0]]), np.array([[0.0, 0.0], [0.0, 1.0]]),
             np.array([[0.0, 1.0], [0.0, 0.0]])]  # simple shear u_x = y (gamma_xy = 1)
    fixed = np.repeat(bnd, 2)
    vals = np.stack([(pts[bnd] @ G.T).ravel() for G in grads], axis=1)
    K = inplane_stiffness_matrix(mesh, k_b)
    U, factor = _solve_dirichlet(K, fixed, vals, factor)
    U = U.reshape(n, 2, 3)

    du = U[bonds[:, 1]] - U[bonds[:, 0]]  # (b, 2, 3)
    bond_strain = np.einsum("ba,bac->bc", e, du) / length[:, None]  # (b, 3)

    # Window-average stress from the particle virial: node i owns 1/2 of each of its bonds,
    # sigma = sum_i 1/2 sum_j f_ij (x) d_ij / sum_i A_i (force per unit width).
    weight = 0.5 * (win[bonds[:, 0]].astype(float) + win[bonds[:, 1]])
    tension = np.asarray(k_b)[:, None] * bond_strain * length[:, None]  # axial force f_b (b, 3) [N]
    area = np.asarray(mesh.particle_area)[win].sum()
    ee = np.stack([e[:, 0] * e[:, 0], e[:, 1] * e[:, 1], e[:, 0] * e[:, 1]], axis=1)  # (b, 3)
    S = ((weight * length)[:, None] * ee).T @ tension / area  # (3 comps, 3 cases)

    Xw = pts[win]
    E = np.zeros((3, 3))
    for c in range(3):
        G = _fit_gradient(Xw, U[win][:, :, c])
        E[:, c] = [G[0, 0], G[1, 1], G[0, 1] + G[1, 0]]
    return E, S, bond_strain, factor


def _isotropic_membrane(E: np.ndarray, S: np.ndarray) -> tuple[float, float, float]:
    """Fit plane-stress isotropic (lambda', mu) to C = S E^-1; returns (E h [N/m], nu, anisotropy)."""
    C = S @ np.linalg.inv(E)
    A = np.array([[1.0, 2.0], [1.0, 2.0], [1.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
    b = np.array([C[0, 0], C[1, 1], C[0, 1], C[1, 0], C[2, 2]])
    (lam, mu), *_ = np.linalg.lstsq(A, b, rcond=None)
    eh = 4.0 * mu * (lam + mu) / (lam + 2.0 * mu)
    nu = lam / (lam + 2.0 * mu)
    aniso = float(np.linalg.norm(A @ [lam, mu] - b) / np.linalg.norm(b))
    return float(eh), float(nu), aniso


def _uniaxial_concentration(E, S, bond_strain, bond_win) -> tuple[float, float]:
    """Max / p99 of bond strain over the affine strain along the load, uniaxial stress in x and y."""
    worst, p99 = 0.0, 0.0
    for axis in (0, 1):
        target = np.zeros(3)
        target[axis] = 1.0
        alpha = np.linalg.solve(S, target)  # combination of the 3 cases with sigma = e_axis
        eps = E @ alpha
        ratio = (bond_strain[bond_win] @ alpha) / eps[axis]
        worst = max(worst, float(ratio.max()))
        p99 = max(p99, float(np.percentile(ratio, 99)))
    return worst, p99


def _measure_bending(mesh, op: _BendingOperator, k_s, win, centre, factor=None):
    """Three quadratic boundary fields -> window curvatures Kc (3,3) (Voigt kxx, kyy, 2kxy; columns =
    cases), cross energy densities W (3,3) [N m / m^2 per curvature^2] and half-edge w (e, 3) [m]."""
    pts = np.asarray(mesh.points, dtype=np.float64) - centre
    bnd = np.asarray(mesh.node_is_boundary, dtype=bool)
    # Fix two rings (value and slope), the discrete analogue of the clamped plate's two conditions.
    fixed = graph_hops(mesh, bnd, 1) <= 1
    Z = _curvature_modes(pts)
    K = bending_stiffness_matrix(mesh, k_s, _op=op)
    z, factor = _solve_dirichlet(K, fixed, Z[fixed], factor)

    w = op.B @ z  # (e, 3)
    ks_e = np.asarray(k_s)[op.owner]
    in_win = win[op.owner]
    area = np.asarray(mesh.particle_area)[win].sum()
    W = 0.5 * (w[in_win] * ks_e[in_win, None]).T @ w[in_win] / area

    Xw = pts[win]
    A = np.column_stack([np.ones(len(Xw)), Xw, 0.5 * Xw[:, 0] ** 2, Xw[:, 0] * Xw[:, 1], 0.5 * Xw[:, 1] ** 2])
    coef, *_ = np.linalg.lstsq(A, z[win], rcond=None)
    Kc = np.stack([coef[3], coef[5], 2.0 * coef[4]])  # (kxx, kyy, 2 kxy) per case
    return Kc, W, w, factor


def _curvature_modes(pts: np.ndarray) -> np.ndarray:
    """z of the three unit curvature modes x^2/2, y^2/2, x y at the points (n, 2) [m], shape (n, 3)."""
    x, y = pts[:, 0], pts[:, 1]
    return np.stack([0.5 * x * x, 0.5 * y * y, x * y], axis=1)


def _plate_matrix(nu: float) -> np.ndarray:
    """Continuum D-matrix per unit D in Voigt (kxx, kyy, 2kxy): W = 1/2 k^T Dm k."""
    return np.array([[1.0, nu, 0.0], [nu, 1.0, 0.0], [0.0, 0.0, 0.5 * (1.0 - nu)]])


def _fit_rigidity(Kc, W, nu_target) -> tuple[float, float]:
    """D with nu fixed at the target (mean of the three single-mode fits) and the two-parameter
    (D, nu_b) fit of the measured bending matrix; returns (D [N m], nu_b)."""
    unit = _plate_matrix(nu_target)
    per_mode = [W[c, c] / (0.5 * Kc[:, c] @ unit @ Kc[:, c]) for c in range(3)]
    d_fixed = float(np.mean(per_mode))
    Kinv = np.linalg.inv(Kc)
    Dm = 2.0 * Kinv.T @ W @ Kinv
    # D11 = D22 = D, D12 = D nu, D66 = D (1 - nu)/2 -> linear in (D, D nu)
    A = np.array([[1.0, 0.0], [1.0, 0.0], [0.0, 1.0], [0.0, 1.0], [0.5, -0.5]])
    b = np.array([Dm[0, 0], Dm[1, 1], Dm[0, 1], Dm[1, 0], Dm[2, 2]])
    (d2, dnu), *_ = np.linalg.lstsq(A, b, rcond=None)
    return d_fixed, float(dnu / d2)


def bending_stress_tensor(mesh, op: _BendingOperator, k_s: np.ndarray, w: np.ndarray, h: float,
                          scale: np.ndarray | None = None, weights: np.ndarray | None = None) -> np.ndarray:
    """Smoothed bending stress S_i of the model (docs/model.md), linearised [Pa], shape (n, 3, c) (Voigt xx,
    xy, yy; c cases). w: half-edge deviations (e,) or (e, c) [m].

    V_i = (3 s_i k_s,i / h^2) sum_j alpha_ij w_ij r_ij r_ij^T (moment virial; s_i: `scale`, alpha: `weights`
    per half-edge of op, both default 1) and S_i = (V_i + sum_j V_j) / (A_i + sum_j A_j) over i and its
    bonded neighbours."""
    w2 = w.reshape(len(op.owner), -1)
    if weights is not None:
        w2 = w2 * np.asarray(weights, dtype=np.float64)[:, None]
    pts = np.asarray(mesh.points, dtype=np.float64)
    n = len(pts)
    r = pts[op.neighbor] - pts[op.owner]
    ks = np.asarray(k_s, dtype=np.float64) * (1.0 if scale is None else np.asarray(scale, dtype=np.float64))
    coef = (3.0 * ks[op.owner] / h**2)[:, None] * w2
    V = np.stack([np.stack([np.bincount(op.owner, coef[:, c] * r[:, a] * r[:, b], minlength=n)
                            for a, b in ((0, 0), (0, 1), (1, 1))], axis=1) for c in range(w2.shape[1])], axis=2)
    area = np.asarray(mesh.particle_area, dtype=np.float64)
    off = np.asarray(mesh.neighbor_offsets, dtype=np.int64)
    owner = np.repeat(np.arange(n), np.diff(off))
    nbr = np.asarray(mesh.neighbor_index, dtype=np.int64)
    Vs = V.copy()
    np.add.at(Vs, owner, V[nbr])
    den = area + np.bincount(owner, area[nbr], minlength=n)
    return Vs / den[:, None, None]


def _bond_directions_voigt(mesh) -> np.ndarray:
    """(b, 3) weights of e^T S e in Voigt (xx, xy, yy) for each bond's unit direction e."""
    d, length = _bond_vectors(mesh)
    e = d / length[:, None]
    return np.stack([e[:, 0] ** 2, 2.0 * e[:, 0] * e[:, 1], e[:, 1] ** 2], axis=1)


def bending_stress(mesh, op: _BendingOperator, k_s: np.ndarray, w: np.ndarray, h: float,
                   scale: np.ndarray | None = None, weights: np.ndarray | None = None) -> np.ndarray:
    """Failure measure of the model (docs/model.md), linearised: per bond sigma_b = max over its ends of
    |e^T S e| [Pa], S from `bending_stress_tensor`. Returns (b,) for w (e,), (b, c) for w (e, c)."""
    S = bending_stress_tensor(mesh, op, k_s, w, h, scale, weights)
    ee = _bond_directions_voigt(mesh)
    bonds = np.asarray(mesh.bonds, dtype=np.int64)
    s_i = np.abs(np.einsum("bk,bkc->bc", ee, S[bonds[:, 0]]))
    s_j = np.abs(np.einsum("bk,bkc->bc", ee, S[bonds[:, 1]]))
    out = np.maximum(s_i, s_j)
    return out.reshape(-1) if w.ndim == 1 else out


def _plate_stress_voigt(Kc: np.ndarray, material: Material) -> np.ndarray:
    """Outer-fibre plate stress 6 M / h^2 (Voigt xx, xy, yy; columns = cases) of the curvatures Kc (3, c)."""
    D, nu, h = material.flexural_rigidity, material.poisson_ratio, material.thickness
    kxx, kyy, kxy = Kc[0], Kc[1], 0.5 * Kc[2]
    return 6.0 * D / h**2 * np.stack([(1.0 - nu) * kxx + nu * (kxx + kyy), (1.0 - nu) * kxy,
                                      (1.0 - nu) * kyy + nu * (kxx + kyy)])


def box_least_squares(A: np.ndarray, b: np.ndarray, lo: float, hi: float, iterations: int = 200):
    """Many small bounded least-squares problems at once: x_p = argmin |A_p x - b_p|, lo <= x <= hi.

    A (p, k, m), b (p, k); a column of zeros is a padding variable (returned as 1). The Lawson-Hanson
    active-set method with a feasible line search, batched: scipy.optimize.lsq_linear solves one problem
    per call (~1 ms), too slow for a mesh's particles (a million on the GPU's sheets). A ridge of 1e-8 of the
    mean diagonal pulls the free variables of rank-deficient problems (more neighbours than equations)
    toward 1. Returns x (p, m) and whether each problem converged (p,)."""
    p, _, m = A.shape
    real = np.any(A != 0.0, axis=1)
    N = np.einsum("pka,pkb->pab", A, A)
    trace = np.einsum("paa->p", N)
    ridge = 1e-8 * trace / m
    N = N + ridge[:, None, None] * np.eye(m)
    rhs = np.einsum("pka,pk->pa", A, b) + ridge[:, None]
    eye = np.broadcast_to(np.eye(m), N.shape)
    rows = np.arange(p)
    x = np.ones((p, m))
    at_lo = np.zeros((p, m), bool)
    at_hi = np.zeros((p, m), bool)
    done = ~real.any(axis=1)
    for _ in range(iterations):
        if done.all():
            break
        fixed = ~real | at_lo | at_hi
        # Free variables solve the normal equations with the fixed ones at their values.
        M = np.where(fixed[:, :, None] | fixed[:, None, :], eye, N)
        r = np.where(fixed, x, rhs - np.einsum("pab,pb->pa", N * fixed[:, None, :], x * fixed))
        z = np.linalg.solve(M, r[..., None])[..., 0]
        low, high = ~fixed & (z < lo), ~fixed & (z > hi)
        feasible = ~(low | high).any(axis=1)
        # Infeasible: step from x toward z up to the first bound and fix the variables that reach it.
        with np.errstate(divide="ignore", invalid="ignore"):
            t = np.where(low, (lo - x) / (z - x), np.where(high, (hi - x) / (z - x), np.inf))
        step = np.where(feasible, 1.0, np.clip(t.min(axis=1), 0.0, 1.0))
        hit = (low | high) & (t <= step[:, None] + 1e-12)
        xn = np.where(hit & low, lo, np.where(hit & high, hi, x + step[:, None] * (z - x)))
        # Feasible: free the bound variable whose gradient pulls it inward hardest (KKT), or stop.
        g = np.einsum("pab,pb->pa", N, xn) - rhs
        pull = np.where(at_lo, -g, 0.0) + np.where(at_hi, g, 0.0)
        k = np.argmax(pull, axis=1)
        release = feasible & (pull[rows, k] > 1e-12 * trace)
        live = ~done
        x[live] = xn[live]
        at_lo[live] |= (hit & low)[live]
        at_hi[live] |= (hit & high)[live]
        free_now = live & release
        at_lo[rows[free_now], k[free_now]] = False
        at_hi[rows[free_now], k[free_now]] = False
        done |= live & feasible & ~release
    return np.where(real, x, 1.0), done


def stencil_weights(mesh, op: _BendingOperator, k_s: np.ndarray, w: np.ndarray, Kc: np.ndarray,
                    material: Material, bounds: tuple[float, float] = STENCIL_WEIGHT_BOUNDS) -> np.ndarray:
    """Per-neighbour weights alpha_ij of the moment virial that make each stencil read the plate stress in
    uniform bending: per interior particle, alpha in `bounds` minimises
    sum over the three cases of |V_i(alpha) - A_i 6 M(kappa)/h^2|^2 (Voigt, shear counted twice).

    w (e, 3): the relaxed half-edge deviations of the three quadratic specimens (`_measure_bending`, c_B
    applied), Kc (3, 3) their window curvatures. A particle's own reading scatters from stencil to stencil
    (1.34 x the median at the worst on a Lloyd mesh): one stencil sees the uniform curvature through its own
    few neighbours. Particles within FIT_HOPS - 1 bonds of the outline (boundary ones: s_i,
    `free_edge_moment_scale`) and free hinges keep 1.
    Returns (len(mesh.neighbor_index),) in the mesh's CSR order."""
    n = len(mesh.points)
    area = np.asarray(mesh.particle_area, dtype=np.float64)
    pts = np.asarray(mesh.points, dtype=np.float64)
    r = pts[op.neighbor] - pts[op.owner]
    rr = np.stack([r[:, 0] ** 2, r[:, 0] * r[:, 1], r[:, 1] ** 2], axis=1)
    shear_twice = np.sqrt([1.0, 2.0, 1.0])
    # G[e]: half-edge e's contribution to its owner's 9 fitted numbers at weight 1.
    G = (3.0 * np.asarray(k_s, np.float64)[op.owner] / material.thickness**2)[:, None, None] * rr[:, :, None] * w[:, None, :]
    G = (G * shear_twice[None, :, None]).reshape(len(op.owner), -1)
    target = area[:, None, None] * _plate_stress_voigt(Kc, material)[None]
    target = (target * shear_twice[None, :, None]).reshape(n, -1)

    fit = op.active & (graph_hops(mesh, np.asarray(mesh.node_is_boundary, dtype=bool), FIT_HOPS) >= FIT_HOPS)
    sel = fit[op.owner]
    owner, G = op.owner[sel], G[sel]  # sorted by owner (CSR order)
    particles, first = np.unique(owner, return_index=True)
    row = np.searchsorted(particles, owner)
    slot = np.arange(len(owner)) - first[row]
    width = int(slot.max()) + 1 if len(owner) else 1
    alpha = np.ones(len(owner))
    # In batches of particles, so a million-particle sheet's problems are never in memory at once.
    for start in range(0, len(particles), FIT_BATCH):
        stop = min(start + FIT_BATCH, len(particles))
        e0, e1 = np.searchsorted(row, [start, stop])
        A = np.zeros((stop - start, G.shape[1], width))
        A[row[e0:e1] - start, :, slot[e0:e1]] = G[e0:e1]
        b = target[particles[start:stop]]
        x, converged = box_least_squares(A, b, *bounds)
        if not converged.all():  # not seen; scipy's solver settles what the batch did not
            from scipy.optimize import lsq_linear

            for q in np.flatnonzero(~converged):
                cols = np.any(A[q] != 0.0, axis=0)
                x[q, cols] = lsq_linear(A[q][:, cols], b[q], bounds=bounds).x
        alpha[e0:e1] = x[row[e0:e1] - start, slot[e0:e1]]
    weights = np.ones(len(mesh.neighbor_index))
    weights[op.edge[sel]] = alpha
    return weights


def edge_flexural_factors(mesh, op: _BendingOperator, k_s: np.ndarray, material: Material,
                          edge_scale: np.ndarray) -> np.ndarray:
    """Each outline bond's reading sigma_b of the free edge's bending stress along it, over that stress
    E h kappa_tt / 2 = 6 D (1 - nu^2) kappa_tt / h^2 (M_nn = 0) [-], shape (b,), NaN for the others.

    An outline bond lies along the edge's only stress, while c_F discounts the interior stencils' sampling
    of bond angles (their most loaded bond is 0-30 deg off the principal direction): with c_F, a free edge in
    bending along it failed at 0.83 x sigma_f (T5d's strip, its edge stress measured from the edge line's
    curvature). Specimen: every particle off the outline held on z = r^T kappa r / 2 for the three unit
    curvature modes, the outline free to relax as a discrete free edge does; per outline bond, the three
    combine into the free-edge mode along it, kappa = t t^T - nu n n^T (t: the bond). Capped at
    MAX_EDGE_FLEXURAL_FACTOR; corners and kinks read low. The model gives every outline bond the median
    (Calibration.edge_flexural_factor): bond by bond the reading depends on which end's stencil dominates,
    which a load's gradient decides (in T5d's band one bond read 0.96 in this uniform mode and 1.1 under
    the band, its neighbours 1.1 in both), so single bonds' values would mislead where the median does not.
    edge_scale: s_i (`free_edge_moment_scale`); k_s with c_B."""
    bnd = np.asarray(mesh.node_is_boundary, dtype=bool)
    on_edge = np.asarray(mesh.bond_is_boundary, dtype=bool)
    out = np.full(len(on_edge), np.nan)
    if not on_edge.any():
        return out
    pts = np.asarray(mesh.points, dtype=np.float64)
    Z = _curvature_modes(pts - pts.mean(axis=0))  # kxx = 1, kyy = 1, kxy = 1
    z, _ = _solve_dirichlet(bending_stiffness_matrix(mesh, k_s, _op=op), ~bnd, Z[~bnd])
    S = bending_stress_tensor(mesh, op, k_s, op.B @ z, material.thickness, edge_scale)
    d, length = _bond_vectors(mesh)
    t = d[on_edge] / length[on_edge, None]
    nu = material.poisson_ratio
    mode = np.stack([t[:, 0] ** 2 - nu * t[:, 1] ** 2, t[:, 1] ** 2 - nu * t[:, 0] ** 2,
                     (1.0 + nu) * t[:, 0] * t[:, 1]], axis=1)  # (kxx, kyy, kxy) of the free-edge mode
    ee = _bond_directions_voigt(mesh)[on_edge]
    bonds = np.asarray(mesh.bonds, dtype=np.int64)[on_edge]
    reading = np.max([np.abs(np.einsum("bk,bkc,bc->b", ee, S[bonds[:, end]], mode)) for end in (0, 1)], axis=0)
    edge_stress = 6.0 * material.flexural_rigidity * (1.0 - nu**2) / material.thickness**2
    out[on_edge] = np.minimum(reading / edge_stress, MAX_EDGE_FLEXURAL_FACTOR)
    return out


def _flexural_concentration(mesh, Kc, sigma_b, win, material: Material) -> tuple[float, float, float]:
    """Max / p99 of the bond bending stress over the plate's outer-fibre principal stress 6 |M|_max / h^2,
    M = D [(1 - nu) kappa + nu tr(kappa) I], for the two cylindrical cases (window bonds), and the median
    over window particles of the ratio of their most loaded bond (the typical stencil's reading)."""
    bonds = np.asarray(mesh.bonds, dtype=np.int64)
    b_win = win[bonds[:, 0]] & win[bonds[:, 1]]
    plate = _plate_stress_voigt(Kc, material)  # (xx, xy, yy) per case
    worst, p99, medians = 0.0, 0.0, []
    for c in (0, 1):
        sxx, sxy, syy = plate[:, c]
        sigma = np.max(np.abs(np.linalg.eigvalsh(np.array([[sxx, sxy], [sxy, syy]]))))
        ratio = sigma_b[:, c] / sigma
        worst = max(worst, float(ratio[b_win].max()))
        p99 = max(p99, float(np.percentile(ratio[b_win], 99)))
        node = np.zeros(len(win))
        np.maximum.at(node, bonds[:, 0], ratio)
        np.maximum.at(node, bonds[:, 1], ratio)
        medians.append(float(np.median(node[win])))
    return worst, p99, float(np.mean(medians))


def _measure(mesh, material: Material, c_e: float, c_b: float, reuse=None, with_weights: bool = False):
    """One full measurement with factors c_E, c_B; returns a dict of raw numbers (with_weights: also the
    stencil weights and the flexural factors read with them).

    reuse: the dict of a measurement with c_E = c_B = 1 on the same mesh. Its bending operator
    and LU factors are reused (a matrix scaled by c has the factor scaled by c), which halves the
    cost of the check re-run; the stiffnesses, right-hand sides and measurements are all redone.
    """
    _, length = _bond_vectors(mesh)
    l_mean = float(length.mean())
    win = _window(mesh, l_mean)
    centre = np.asarray(mesh.points)[win].mean(axis=0)
    h = material.thickness
    bonds = np.asarray(mesh.bonds, dtype=np.int64)
    f_in = f_bend = None
    if reuse is not None:
        f_in = (reuse["factor_inplane"][0], c_e)
        f_bend = (reuse["factor_bending"][0], c_b)

    k_b = c_e * axial_stiffness(mesh, material)
    E, S, bond_strain, f_in = _measure_inplane(mesh, k_b, win, centre, f_in)
    eh, nu, _ = _isotropic_membrane(E, S)
    bond_win = win[bonds[:, 0]] & win[bonds[:, 1]]
    c_t, c_t99 = _uniaxial_concentration(E, S, bond_strain, bond_win)

    op = _bending_operator(mesh) if reuse is None else reuse["op"]
    k_s = c_b * bending_stiffness(mesh, material)
    Kc, W, w, f_bend = _measure_bending(mesh, op, k_s, win, centre, f_bend)
    d, nu_b = _fit_rigidity(Kc, W, material.poisson_ratio)
    edge_scale = free_edge_moment_scale(mesh, k_s, material)
    sigma_b = bending_stress(mesh, op, k_s, w, h, edge_scale)
    c_f, c_f99, c_f50 = _flexural_concentration(mesh, Kc, sigma_b, win, material)
    out = dict(E=eh / h, nu=nu, D=d, nu_b=nu_b, c_T=c_t, c_T99=c_t99, c_F=c_f, c_F99=c_f99, c_F50=c_f50,
               window=int(win.sum()), l_mean=l_mean, op=op, factor_inplane=f_in, factor_bending=f_bend)
    if with_weights:  # the stencil weights and the reading with them
        weights = stencil_weights(mesh, op, k_s, w, Kc, material)
        sigma_w = bending_stress(mesh, op, k_s, w, h, edge_scale, weights[op.edge])
        out["c_Fw"], out["c_Fw99"], out["c_Fw50"] = _flexural_concentration(mesh, Kc, sigma_w, win, material)
        fitted = weights[op.edge] != 1.0
        on_bound = np.isin(weights[op.edge[fitted]], STENCIL_WEIGHT_BOUNDS)
        out["weights"] = weights
        out["weight_bound_fraction"] = float(on_bound.mean()) if on_bound.size else 0.0
        out["edge_factors"] = edge_flexural_factors(mesh, op, k_s, material, edge_scale)
    return out


# ----------------------------------------------------------------------------------------------
# Cache and public entry point


def _nanmedian(a: np.ndarray) -> float:
    return float(np.nanmedian(a)) if np.isfinite(a).any() else float("nan")


def _default_cache_dir() -> Path:
    env = os.environ.get("RMIB_CACHE_DIR")
    return Path(env) if env else Path.home() / ".cache" / "rmib" / "calibration"


def calibration_key(mesh, material: Material) -> str:
    """sha256 over the mesh geometry (points, bonds, areas), the material and CALIBRATION_VERSION."""
    h = hashlib.sha256()
    h.update(CALIBRATION_VERSION.encode())
    for arr, dtype in ((mesh.points, np.float64), (mesh.bonds, np.int64),
                       (mesh.bond_triangle_area, np.float64), (mesh.particle_area, np.float64)):
        a = np.ascontiguousarray(arr, dtype=dtype)
        h.update(str(a.shape).encode())
        h.update(a.tobytes())
    h.update(json.dumps(asdict(material), sort_keys=True).encode())
    return h.hexdigest()


def _weights_path(path: Path) -> Path:
    return path.with_suffix(".weights.npy")


def _read_cache(path: Path, mesh) -> Calibration | None:
    try:
        data = json.loads(path.read_text())
        if data.get("version") != CALIBRATION_VERSION:
            return None
        weights = np.load(_weights_path(path), allow_pickle=False)
        if weights.shape != (len(mesh.neighbor_index),):
            return None
        return replace(Calibration.from_dict(data["calibration"]), stencil_weights=weights)
    except (OSError, ValueError, KeyError, TypeError):
        return None  # missing or corrupt entry: recompute


def _write_cache(path: Path, cal: Calibration) -> None:
    from .io.atomic import write_bytes_atomic, write_text_atomic

    buf = io.BytesIO()
    np.save(buf, np.asarray(cal.stencil_weights, dtype=np.float64), allow_pickle=False)
    # Each file is replaced atomically; the weights go first, so a JSON entry always has its weights.
    write_bytes_atomic(_weights_path(path), buf.getvalue())
    write_text_atomic(path, json.dumps({"version": CALIBRATION_VERSION, "calibration": cal.as_dict()},
                                       indent=1))


def calibrate(mesh, material: Material, cache_dir=None, use_cache: bool = True) -> Calibration:
    """Calibrate c_E, c_B, c_T, c_F and the stencil weights for `mesh` (any outline) and `material`.

    Measures E, nu (affine boundary strains, interior virial stress) and D (quadratic boundary
    deflections, interior LMN energy) with the factors at 1, sets c_E = E/E_raw, c_B = D/D_raw, and
    re-measures with the factors applied; the stencil weights are fitted to that re-measurement's bending
    specimens, the outline bonds' factor to a free-edge specimen. cache_dir: cache folder (default
    $RMIB_CACHE_DIR or ~/.cache/rmib/calibration; a JSON file and the weights' .npy per mesh);
    use_cache=False skips reading and writing it.
    """
    path = None
    if use_cache:
        folder = Path(cache_dir) if cache_dir is not None else _default_cache_dir()
        path = folder / f"{calibration_key(mesh, material)}.json"
        cached = _read_cache(path, mesh)
        if cached is not None:
            return cached

    raw = _measure(mesh, material, 1.0, 1.0)
    c_e = material.youngs_modulus / raw["E"]
    c_b = material.flexural_rigidity / raw["D"]
    fixed = _measure(mesh, material, c_e, c_b, reuse=raw, with_weights=True)
    cal = Calibration(
        stiffness_factor=float(c_e),
        bending_factor=float(c_b),
        tensile_factor=raw["c_T"],
        flexural_factor=fixed["c_Fw"],
        youngs_modulus_raw=raw["E"],
        poisson_ratio_raw=raw["nu"],
        flexural_rigidity_raw=raw["D"],
        youngs_modulus=fixed["E"],
        poisson_ratio=fixed["nu"],
        flexural_rigidity=fixed["D"],
        tensile_factor_p99=raw["c_T99"],
        flexural_factor_p99=fixed["c_Fw99"],
        flexural_factor_median=fixed["c_Fw50"],
        bending_poisson_ratio_raw=raw["nu_b"],
        window_node_count=raw["window"],
        mean_bond_length=raw["l_mean"],
        flexural_factor_unweighted=fixed["c_F"],
        flexural_factor_p99_unweighted=fixed["c_F99"],
        flexural_factor_median_unweighted=fixed["c_F50"],
        stencil_weight_bound_fraction=fixed["weight_bound_fraction"],
        edge_flexural_factor=_nanmedian(fixed["edge_factors"]),
        stencil_weights=fixed["weights"],
    )
    if path is not None:
        _write_cache(path, cal)
    return cal


# ----------------------------------------------------------------------------------------------
# Floating plate (test T2)


def floating_plate_deflection(mesh, material: Material, water_density: float, gravity: float,
                              load_points_mask: np.ndarray, total_load: float,
                              calibration: Calibration | None = None) -> np.ndarray:
    """Static vertical displacement z (n,) [m, positive up] of the floating sheet under a load.

    Solves (c_B K_b + diag(rho_w g A_i)) z = f, a Winkler foundation of stiffness rho_w g [N/m^3],
    water_density [kg/m^3], gravity [m/s^2]. total_load [N] acts downward and is spread over the
    nodes in load_points_mask in proportion to their area. Free edges; calibration None -> c_B = 1.
    """
    mask = np.asarray(load_points_mask, dtype=bool)
    area = np.asarray(mesh.particle_area, dtype=np.float64)
    if not mask.any():
        raise ValueError("load_points_mask selects no node")
    c_b = 1.0 if calibration is None else calibration.bending_factor
    K = bending_stiffness_matrix(mesh, c_b * bending_stiffness(mesh, material))
    K = K + sp.diags(water_density * gravity * area)
    f = np.zeros(len(area))
    f[mask] = -total_load * area[mask] / area[mask].sum()
    return _spd_factor(K).solve(f)
