"""Numpy reference oracles for the force laws of ``docs/model.md``.

Independent, deliberately plain float64 implementations (explicit loops over bonds / particles) that the
Warp kernels in ``src/rmib/forces/`` are compared against. Nothing here imports ``rmib``.

Conventions (all arrays are plain numpy; inputs are converted to float64 / int64 internally)
--------------------------------------------------------------------------------------------
n particles, b bonds, nnz = 2 b neighbour-CSR entries.

u, v        displacement [m] and velocity [m/s] of the particles, shape (n, 3). x = X + u.
rest_vec    R_b = X_j - X_i for bond b = (bond_i[b], bond_j[b]) [m], shape (b, 3). L0 = |R_b|.
bond_i/j    particle indices of each bond, shape (b,).
state       bond state, shape (b,): 0 = intact, 1 = broken (contact in compression), 2 = released.
d_b         current bond vector R_b + (u_j - u_i) (never absolute positions), L = |d_b|, e = d_b / L.

Per-bond parameters (k_b, c_b, mu, ...) may be scalars or arrays of shape (b,); per-particle
parameters (k_s, c_s, mass, area, h, ...) scalars or arrays of shape (n,).

Neighbour CSR (one row per particle, over ALL initial bonds whatever their state; the functions
filter on ``state == 0`` themselves):
    nbr_offsets (n+1,)  row i is entries nbr_offsets[i] : nbr_offsets[i+1]
    nbr_index   (nnz,)  the neighbour particle j of entry e
    nbr_bond    (nnz,)  the bond id b joining i and j
    nbr_sign    (nnz,)  +1 if bond b is stored as (i -> j), i.e. bond_i[b] == i; -1 if stored (j -> i)
  so for entry e of row i:  d_ij = x_j - x_i = nbr_sign[e] * (rest_vec[b] + u[bond_j[b]] - u[bond_i[b]]).
``build_neighbour_csr`` builds these (entries within a row in increasing bond id order).

Triangle ring CSR (thesis normals): tri_offsets (n+1,), tri_index (sum of ring sizes,) = ids of the
triangles (rows of ``triangles``) incident to particle i.  ``build_vertex_triangle_csr`` builds it.

Force sign convention: every function returns the force ON each particle, shape (n, 3), summed over
all contributions (forces from bond b are added to F[i] and F[j] with F_j = -F_i).

Splitting of the bond force between functions (so that nothing is counted twice):
  * ``axial_forces``    : normal (along e) part of intact (state 0) AND broken (state 1) bonds.
  * ``friction_forces`` : broken bonds only; tangential friction, plus the broken-bond normal part
                          when ``include_normal=True`` (default, as briefed). The full calibrated
                          model is therefore either
                              axial(all) + friction(include_normal=False) + bending + environment, or
                              axial(state 0 only) + friction(include_normal=True) + bending + environment.
  * ``thesis_forces``   : intact bonds only; broken bonds of the thesis model use axial/friction with
                          k_b = k_n.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "INTACT",
    "BROKEN",
    "RELEASED",
    "COLLINEAR_TOL",
    "build_neighbour_csr",
    "build_vertex_triangle_csr",
    "bond_vectors",
    "axial_stiffness",
    "axial_damping",
    "plate_rigidity",
    "bending_stiffness",
    "bending_damping",
    "thesis_stiffness",
    "thesis_delta0_default",
    "axial_forces",
    "axial_energy",
    "lmn_normals",
    "rest_deviations",
    "orientation_sign",
    "bending_forces",
    "bending_energy",
    "free_edge_moment_scale",
    "bending_stress",
    "failure_mask",
    "friction_forces",
    "release_mask",
    "thesis_normals",
    "thesis_forces",
    "thesis_failure_mask",
    "environment_forces",
    "cell_face_chords",
    "form_drag_forces",
]

INTACT, BROKEN, RELEASED = 0, 1, 2
COLLINEAR_TOL = 1e-6  # middle eigenvalue of C_i below this x largest -> no bending spring
MAX_EDGE_MOMENT_SCALE = 1.5  # free-edge moment scale cap: straight edges give 0.35-1.3, corner stencils more


# ----------------------------------------------------------------------------------------------
# small helpers
# ----------------------------------------------------------------------------------------------
def _f64(a) -> np.ndarray:
    return np.asarray(a, dtype=np.float64)


def _per(value, count: int) -> np.ndarray:
    """Broadcast a scalar or (count,) parameter to a float64 array of shape (count,)."""
    out = np.broadcast_to(_f64(value), (count,))
    return np.array(out, dtype=np.float64)


def _vec3(a) -> np.ndarray:
    """(n,2) or (n,3) -> float64 (n,3) (z = 0 padded)."""
    a = _f64(a)
    if a.ndim == 2 and a.shape[1] == 2:
        a = np.concatenate([a, np.zeros((a.shape[0], 1))], axis=1)
    return a


def bond_vectors(u, rest_vec, bond_i, bond_j) -> np.ndarray:
    """Current bond vectors d_b = R_b + (u_j - u_i) [m], shape (b, 3)."""
    u = _f64(u)
    rest_vec = _f64(rest_vec)
    bond_i = np.asarray(bond_i, dtype=np.int64)
    bond_j = np.asarray(bond_j, dtype=np.int64)
    return rest_vec + (u[bond_j] - u[bond_i])


def build_neighbour_csr(bond_i, bond_j, n: int):
    """Neighbour CSR of the bond graph (see module docstring).

    Returns (nbr_offsets (n+1,), nbr_index (2b,), nbr_bond (2b,), nbr_sign (2b,)), all int64.
    Row i lists every bond touching i in increasing bond id order.
    """
    bond_i = np.asarray(bond_i, dtype=np.int64)
    bond_j = np.asarray(bond_j, dtype=np.int64)
    rows = [[] for _ in range(n)]
    for b in range(bond_i.shape[0]):
        i, j = int(bond_i[b]), int(bond_j[b])
        rows[i].append((j, b, +1))
        rows[j].append((i, b, -1))
    offsets = np.zeros(n + 1, dtype=np.int64)
    index, bond, sign = [], [], []
    for i in range(n):
        for j, b, s in rows[i]:
            index.append(j)
            bond.append(b)
            sign.append(s)
        offsets[i + 1] = len(index)
    return (
        offsets,
        np.asarray(index, dtype=np.int64),
        np.asarray(bond, dtype=np.int64),
        np.asarray(sign, dtype=np.int64),
    )


def build_vertex_triangle_csr(triangles, n: int):
    """Ring CSR: for each particle the ids of the triangles that contain it (increasing order).

    Returns (tri_offsets (n+1,), tri_index (3 t,)), int64.
    """
    triangles = np.asarray(triangles, dtype=np.int64)
    rows = [[] for _ in range(n)]
    for t in range(triangles.shape[0]):
        for k in range(3):
            rows[int(triangles[t, k])].append(t)
    offsets = np.zeros(n + 1, dtype=np.int64)
    index = []
    for i in range(n):
        index.extend(rows[i])
        offsets[i + 1] = len(index)
    return offsets, np.asarray(index, dtype=np.int64)


# ----------------------------------------------------------------------------------------------
# stiffness / damping parameters (setup-time formulas of docs/model.md)
# ----------------------------------------------------------------------------------------------
def axial_stiffness(E, h, tri_area_sum, L0, c_E=1.0) -> np.ndarray:
    """k_b = c_E E h (A_T1 + A_T2) / L0^2 [N/m]; tri_area_sum = A_T1 (+ A_T2), shape (b,)."""
    return c_E * _f64(E) * _f64(h) * _f64(tri_area_sum) / _f64(L0) ** 2


def axial_damping(k_b, m_i, m_j, zeta_b) -> np.ndarray:
    """c_b = 2 zeta_b sqrt(m_ij k_b), m_ij = m_i m_j / (m_i + m_j) [N s/m]."""
    m_i, m_j = _f64(m_i), _f64(m_j)
    m_ij = m_i * m_j / (m_i + m_j)
    return 2.0 * _f64(zeta_b) * np.sqrt(m_ij * _f64(k_b))


def plate_rigidity(E, h, nu) -> float:
    """D = E h^3 / (12 (1 - nu^2)) [N m]."""
    return E * h**3 / (12.0 * (1.0 - nu**2))


def bending_stiffness(E, h, nu, area, rest_vec, nbr_offsets, nbr_bond, c_B=1.0) -> np.ndarray:
    """k_s,i = c_B (32/3) D A_i / sum_j L0_ij^4 over ALL initial neighbours [N/m], shape (n,).

    h may be a scalar or per particle; a particle without neighbours gets 0.
    """
    rest_vec = _f64(rest_vec)
    n = len(nbr_offsets) - 1
    area = _per(area, n)
    h = _per(h, n)
    L0 = np.linalg.norm(rest_vec, axis=1)
    k_s = np.zeros(n)
    for i in range(n):
        s4 = 0.0
        for e in range(nbr_offsets[i], nbr_offsets[i + 1]):
            s4 += L0[nbr_bond[e]] ** 4
        if s4 > 0.0:
            D = plate_rigidity(E, h[i], nu)
            k_s[i] = c_B * (32.0 / 3.0) * D * area[i] / s4
    return k_s


def bending_damping(k_s, mass, zeta_s) -> np.ndarray:
    """c_s,i = 2 zeta_s sqrt(m_i k_s,i) [N s/m]."""
    return 2.0 * _f64(zeta_s) * np.sqrt(_f64(mass) * _f64(k_s))


def thesis_stiffness(E, nu, L0, V):
    """Konovalov eqs. (2): alpha = sum_b L0_b^2 / V;
    k_n = 3E / (alpha (1 - 2 nu)),  k_s = 3 (1 - 4 nu) E / (alpha (1 + nu)(1 - 2 nu)).
    Raises ValueError for nu > 1/4 (k_s < 0) or nu >= 1/2."""
    if nu > 0.25:
        raise ValueError(f"thesis model: nu = {nu} > 1/4 gives k_s < 0 (eq. 2)")
    alpha = float(np.sum(_f64(L0) ** 2)) / V
    k_n = 3.0 * E / (alpha * (1.0 - 2.0 * nu))
    k_s = 3.0 * (1.0 - 4.0 * nu) * E / (alpha * (1.0 + nu) * (1.0 - 2.0 * nu))
    return k_n, k_s


def thesis_delta0_default(sigma_t, L0, E) -> float:
    """delta0 = sigma_t mean(L0) / E [m]."""
    return sigma_t * float(np.mean(_f64(L0))) / E


# ----------------------------------------------------------------------------------------------
# axial spring + dashpot
# ----------------------------------------------------------------------------------------------
def axial_forces(u, v, rest_vec, bond_i, bond_j, k_b, c_b, state) -> np.ndarray:
    """Normal (along e) bond forces, shape (n, 3).

    state 0 (intact): F_i = k_b (L - L0) e + c_b ((v_j - v_i).e) e
    state 1 (broken): F_i = k_b min(L - L0, 0) e + [L < L0] c_b ((v_j - v_i).e) e
                      (spring and dashpot only while in compression, L < L0)
    state 2 (released): nothing.      F_j = -F_i in every case.
    """
    u, v = _f64(u), _f64(v)
    rest_vec = _f64(rest_vec)
    nb = rest_vec.shape[0]
    k_b, c_b = _per(k_b, nb), _per(c_b, nb)
    state = np.asarray(state)
    F = np.zeros_like(u)
    for b in range(nb):
        if state[b] == RELEASED:
            continue
        i, j = int(bond_i[b]), int(bond_j[b])
        d = rest_vec[b] + (u[j] - u[i])
        L = np.linalg.norm(d)
        L0 = np.linalg.norm(rest_vec[b])
        e = d / L
        vn = np.dot(v[j] - v[i], e)
        if state[b] == INTACT:
            f = k_b[b] * (L - L0) * e + c_b[b] * vn * e
        elif state[b] == BROKEN:
            if L < L0:
                f = k_b[b] * (L - L0) * e + c_b[b] * vn * e
            else:
                f = np.zeros(3)
        else:
            raise ValueError(f"bond {b}: unknown state {state[b]}")
        F[i] += f
        F[j] -= f
    return F


def axial_energy(u, rest_vec, bond_i, bond_j, k_b, state) -> float:
    """Elastic energy of the axial springs: sum over intact bonds of 1/2 k_b (L - L0)^2 plus, over
    broken bonds, 1/2 k_b min(L - L0, 0)^2 [J]. Its negative gradient is the undamped axial_forces."""
    rest_vec = _f64(rest_vec)
    nb = rest_vec.shape[0]
    k_b = _per(k_b, nb)
    d = bond_vectors(u, rest_vec, bond_i, bond_j)
    E = 0.0
    for b in range(nb):
        L = np.linalg.norm(d[b])
        L0 = np.linalg.norm(rest_vec[b])
        if state[b] == INTACT:
            E += 0.5 * k_b[b] * (L - L0) ** 2
        elif state[b] == BROKEN:
            E += 0.5 * k_b[b] * min(L - L0, 0.0) ** 2
    return E


# ----------------------------------------------------------------------------------------------
# LMN tangent-plane (bending) spring
# ----------------------------------------------------------------------------------------------
def _d_entry(u, rest_vec, bond_i, bond_j, nbr_bond, nbr_sign, e) -> np.ndarray:
    """d_ij = x_j - x_i for CSR entry e."""
    b = int(nbr_bond[e])
    return nbr_sign[e] * (rest_vec[b] + (u[int(bond_j[b])] - u[int(bond_i[b])]))


def lmn_normals(u, rest_vec, bond_i, bond_j, state, nbr_offsets, nbr_index, nbr_bond, nbr_sign):
    """LMN normals a_i, shape (n, 3), and validity, shape (n,) bool.

    C_i = sum over intact neighbours j of d_ij d_ij^T; a_i = unit eigenvector of its smallest eigenvalue.
    valid[i] is False (a_i = 0) if i has < 2 intact neighbours or the middle eigenvalue of C_i is below
    COLLINEAR_TOL x its largest. The sign is free in the model; here it is fixed to a_z >= 0 (ties: the
    first non-zero component positive) only to make outputs reproducible - compare up to sign.
    """
    u = _f64(u)
    rest_vec = _f64(rest_vec)
    n = u.shape[0]
    a = np.zeros((n, 3))
    valid = np.zeros(n, dtype=bool)
    for i in range(n):
        C = np.zeros((3, 3))
        count = 0
        for e in range(nbr_offsets[i], nbr_offsets[i + 1]):
            if state[nbr_bond[e]] != INTACT:
                continue
            d = _d_entry(u, rest_vec, bond_i, bond_j, nbr_bond, nbr_sign, e)
            C += np.outer(d, d)
            count += 1
        if count < 2:
            continue
        lam, vec = np.linalg.eigh(C)  # ascending eigenvalues
        if lam[1] < COLLINEAR_TOL * lam[2]:
            continue
        ai = vec[:, 0] / np.linalg.norm(vec[:, 0])
        for k in (2, 0, 1):
            if ai[k] != 0.0:
                if ai[k] < 0.0:
                    ai = -ai
                break
        a[i] = ai
        valid[i] = True
    return a, valid


def rest_deviations(rest_vec, bond_i, bond_j, state, nbr_offsets, nbr_index, nbr_bond, nbr_sign) -> np.ndarray:
    """w0 per CSR entry, shape (nnz,): d0_ij . a0_i, the rest bond vectors' deviations from the rest LMN
    normals of the same intact stencils (``lmn_normals`` at u = 0 with this bond state, a0_z >= 0). Zero
    for a flat sheet."""
    n = len(nbr_offsets) - 1
    u0 = np.zeros((n, 3))
    a0, _ = lmn_normals(u0, rest_vec, bond_i, bond_j, state, nbr_offsets, nbr_index, nbr_bond, nbr_sign)
    return np.array([np.dot(_d_entry(u0, _f64(rest_vec), bond_i, bond_j, nbr_bond, nbr_sign, e), a0[i])
                     for i in range(n) for e in range(nbr_offsets[i], nbr_offsets[i + 1])])


def orientation_sign(a, up) -> np.ndarray:
    """s_i = sign(a_i . up_i), shape (n,): +1 where the body's rest upper side ``up`` (e.g. R z for a rigid turn
    R; default +z) lies on the +a_i side. The rest deviations are measured against s_i a_i."""
    a = _f64(a)
    up = np.broadcast_to(np.array([0.0, 0.0, 1.0]) if up is None else _f64(up), a.shape)
    return np.where(np.einsum("ij,ij->i", a, up) < 0.0, -1.0, 1.0)


def bending_forces(u, v, rest_vec, bond_i, bond_j, state, nbr_offsets, nbr_index, nbr_bond, nbr_sign, k_s, c_s,
                   rest_w=None, up=None):
    """Tangent-plane spring + dashpot forces, shape (n, 3), and w_ij - o_i w0_ij per CSR entry, shape (nnz,).

    For every valid particle i and every intact neighbour j (CSR entry e):
        w_ij = d_ij . a_i - o_i w0_ij        (rest_w: w0 per CSR entry, ``rest_deviations``; None: 0;
                                               o_i = ``orientation_sign(a, up)``)
        f    = k_s,i w_ij a_i + c_s,i ((v_j - v_i) . a_i) a_i
        F_i += f,  F_j -= f
    w[e] = 0 for non-intact entries and for particles without a valid normal. (w is sign-dependent
    with a_i; compare |w| or fix the sign convention of a.)
    """
    u, v = _f64(u), _f64(v)
    rest_vec = _f64(rest_vec)
    n = u.shape[0]
    k_s, c_s = _per(k_s, n), _per(c_s, n)
    a, valid = lmn_normals(u, rest_vec, bond_i, bond_j, state, nbr_offsets, nbr_index, nbr_bond, nbr_sign)
    w0 = np.zeros(len(nbr_bond)) if rest_w is None else _f64(rest_w)
    s = orientation_sign(a, up)
    F = np.zeros_like(u)
    w = np.zeros(len(nbr_bond))
    for i in range(n):
        if not valid[i]:
            continue
        ai = a[i]
        for e in range(nbr_offsets[i], nbr_offsets[i + 1]):
            if state[nbr_bond[e]] != INTACT:
                continue
            j = int(nbr_index[e])
            d = _d_entry(u, rest_vec, bond_i, bond_j, nbr_bond, nbr_sign, e)
            w[e] = np.dot(d, ai) - s[i] * w0[e]
            f = k_s[i] * w[e] * ai + c_s[i] * np.dot(v[j] - v[i], ai) * ai
            F[i] += f
            F[j] -= f
    return F, w


def bending_energy(u, rest_vec, bond_i, bond_j, state, nbr_offsets, nbr_index, nbr_bond, nbr_sign, k_s,
                   rest_w=None, up=None) -> float:
    """E = 1/2 sum_i k_s,i sum_j w_ij^2 over valid particles and intact neighbours [J] (w_ij as in
    ``bending_forces``: from the rest shape)."""
    u = _f64(u)
    n = u.shape[0]
    k_s = _per(k_s, n)
    zeros = np.zeros_like(u)
    _, w = bending_forces(u, zeros, rest_vec, bond_i, bond_j, state, nbr_offsets, nbr_index, nbr_bond, nbr_sign,
                          k_s, 0.0, rest_w, up)
    E = 0.0
    for i in range(n):
        for e in range(nbr_offsets[i], nbr_offsets[i + 1]):
            E += 0.5 * k_s[i] * w[e] ** 2
    return E


# ----------------------------------------------------------------------------------------------
# failure of intact bonds (calibrated model)
# ----------------------------------------------------------------------------------------------
def free_edge_moment_scale(points, rest_vec, bond_is_boundary, node_is_boundary, area, nbr_offsets, nbr_bond,
                           nbr_sign, k_s, D, nu) -> np.ndarray:
    """s_i [-], shape (n,): 1 for interior particles. For a boundary particle with >= 1 boundary bond and
    a non-degenerate stencil (det(R^T R) > COLLINEAR_TOL tr^2, rows r_ij = X_j - X_i in the plane):
        t      = principal direction of sum over boundary bonds of e e^T (edge tangent), n = t rotated 90 deg
        kappa  = t t^T - nu n n^T                         (free-edge bending mode, M_nn = 0)
        z_j    = 1/2 r_j^T kappa r_j,  g = (R^T R)^-1 R^T z,  w_j = z_j - g . r_j
        M_tt   = k_s,i / (2 A_i) sum_j w_j (t . r_j)^2
        s_i    = min(D (1 - nu^2) / M_tt, MAX_EDGE_MOMENT_SCALE)
                 (if M_tt > 1e-9 k_s,i / (2 A_i) sum_j |z_j| (t . r_j)^2, i.e. not round-off; and only with >= 3
                 neighbours: with two the tangent plane passes through all three points, w = 0)
    points: reference positions (n, 2 or 3); only x, y are used."""
    rest_vec = _f64(rest_vec)
    n = len(nbr_offsets) - 1
    area, k_s = _per(area, n), _per(k_s, n)
    s = np.ones(n)
    for i in range(n):
        if not node_is_boundary[i]:
            continue
        rows, tang = [], np.zeros((2, 2))
        for e in range(nbr_offsets[i], nbr_offsets[i + 1]):
            b = int(nbr_bond[e])
            r = nbr_sign[e] * rest_vec[b, :2]
            rows.append(r)
            if bond_is_boundary[b]:
                u = r / np.linalg.norm(r)
                tang += np.outer(u, u)
        R = np.array(rows)
        if len(R) < 3 or not tang.any():
            continue
        RtR = R.T @ R
        if np.linalg.det(RtR) <= COLLINEAR_TOL * np.trace(RtR) ** 2:
            continue
        t = np.linalg.eigh(tang)[1][:, 1]
        nrm = np.array([-t[1], t[0]])
        kappa = np.outer(t, t) - nu * np.outer(nrm, nrm)
        z = np.array([0.5 * r @ kappa @ r for r in R])
        g = np.linalg.solve(RtR, R.T @ z)
        m_tt = k_s[i] / (2.0 * area[i]) * sum((zj - g @ r) * (t @ r) ** 2 for zj, r in zip(z, R))
        noise = 1e-9 * k_s[i] / (2.0 * area[i]) * sum(abs(zj) * (t @ r) ** 2 for zj, r in zip(z, R))
        if m_tt > noise:
            s[i] = min(D * (1.0 - nu**2) / m_tt, MAX_EDGE_MOMENT_SCALE)
    return s


def bending_stress(u, rest_vec, bond_i, bond_j, state, a, valid, nbr_offsets, nbr_index, nbr_bond, nbr_sign,
                   moment_scale, area, rest_w=None, up=None, stress_weight=None) -> np.ndarray:
    """Outer-fibre bending stress tensor per particle [Pa], shape (n, 3, 3).

    a, valid: LMN normals (``lmn_normals``; any sign). moment_scale_i = 3 s_i k_s,i / h^2 [N/m^3].
        V_i = moment_scale_i sum_j alpha_ij (w_ij - o_i w0_ij) p_ij p_ij^T,  w_ij = d_ij . a_i,  p_ij = d_ij - w_ij a_i
              (intact neighbours j; V_i = 0 if i has no valid normal; w0, o_i = orientation_sign(a, up):
              as in ``bending_forces``; alpha: stress_weight per CSR entry, default 1)
        S_i = (V_i + sum_j sgn(a_i . a_j) V_j) / (A_i + sum_j A_j)   (j: intact neighbours of i;
              V_i flips sign with a_i, so S_i is defined up to the sign of a_i; |e^T S e| is not)
    """
    u = _f64(u)
    rest_vec = _f64(rest_vec)
    a = _f64(a)
    n = u.shape[0]
    moment_scale, area = _per(moment_scale, n), _per(area, n)
    w0 = np.zeros(len(nbr_bond)) if rest_w is None else _f64(rest_w)
    alpha = np.ones(len(nbr_bond)) if stress_weight is None or len(stress_weight) == 0 else _f64(stress_weight)
    o = orientation_sign(a, up)
    V = np.zeros((n, 3, 3))
    for i in range(n):
        if not valid[i]:
            continue
        for e in range(nbr_offsets[i], nbr_offsets[i + 1]):
            if state[nbr_bond[e]] != INTACT:
                continue
            d = _d_entry(u, rest_vec, bond_i, bond_j, nbr_bond, nbr_sign, e)
            w = np.dot(d, a[i])
            p = d - w * a[i]
            V[i] += moment_scale[i] * alpha[e] * (w - o[i] * w0[e]) * np.outer(p, p)
    S = np.zeros((n, 3, 3))
    for i in range(n):
        tot, A = V[i].copy(), area[i]
        for e in range(nbr_offsets[i], nbr_offsets[i + 1]):
            if state[nbr_bond[e]] != INTACT:
                continue
            j = int(nbr_index[e])
            tot += (-1.0 if np.dot(a[i], a[j]) < 0.0 else 1.0) * V[j]
            A += area[j]
        S[i] = tot / A
    return S


def failure_mask(u, rest_vec, bond_i, bond_j, state, S, fix, E, sigma_t, sigma_f, c_T, c_F) -> np.ndarray:
    """Bonds that break this step, shape (b,) bool (only intact bonds can be True).

    S: bending stress per particle (``bending_stress``) (n, 3, 3); fix: held-component bit mask (n,)
    (7 = fully held).
        eps_a   = (L - L0) / L0                        (signed: compression lowers the measure)
        sigma_b = max(|e^T S_i e|, |e^T S_j e|),  e = d_b / L
        break if  E eps_a / (c_T sigma_t) + sigma_b / (c_F sigma_f) >= 1,
        except bonds between two fully held particles (fix == 7 at both ends), which never break.
    E, sigma_t, sigma_f, c_T, c_F: scalars or per bond (b,).
    """
    u = _f64(u)
    rest_vec = _f64(rest_vec)
    S = _f64(S)
    nb = rest_vec.shape[0]
    E = _per(E, nb)
    sigma_t, sigma_f = _per(sigma_t, nb), _per(sigma_f, nb)
    c_T, c_F = _per(c_T, nb), _per(c_F, nb)
    brk = np.zeros(nb, dtype=bool)
    for b in range(nb):
        if state[b] != INTACT:
            continue
        i, j = int(bond_i[b]), int(bond_j[b])
        if fix[i] == 7 and fix[j] == 7:
            continue
        d = rest_vec[b] + (u[j] - u[i])
        L = np.linalg.norm(d)
        L0 = np.linalg.norm(rest_vec[b])
        e = d / L
        eps_a = (L - L0) / L0
        sigma_b = max(abs(e @ S[i] @ e), abs(e @ S[j] @ e))
        measure = E[b] * eps_a / (c_T[b] * sigma_t[b]) + sigma_b / (c_F[b] * sigma_f[b])
        brk[b] = measure >= 1.0
    return brk


def crack_tip_bonds(bond_i, bond_j, triangles, break_time, now, delay) -> np.ndarray:
    """Bonds with an end ahead of a crack's tip, shape (b,) bool (ice.fracture_toughness): a tip triangle has
    exactly one edge broken before `now` (0 <= break_time < now); bond b counts it once that edge broke at
    least delay[b] (its length over the crack speed) before now, and if b's end is the triangle's corner
    opposite the broken edge. Such bonds break at their crack-tip strength phi_b (docs/model.md)."""
    edge = {(min(int(i), int(j)), max(int(i), int(j))): b for b, (i, j) in enumerate(zip(bond_i, bond_j))}
    delay = _per(delay, len(bond_i))
    ring = {}
    for tri in triangles:
        for p in tri:
            ring.setdefault(int(p), []).append([int(x) for x in tri])
    tip = np.zeros(len(bond_i), dtype=bool)
    for b, (i, j) in enumerate(zip(bond_i, bond_j)):
        for p in (int(i), int(j)):
            for tri in ring.get(p, []):
                broken = []
                for x, y in ((tri[0], tri[1]), (tri[1], tri[2]), (tri[2], tri[0])):
                    t = float(break_time[edge[(min(x, y), max(x, y))]])
                    if 0.0 <= t < now:
                        broken.append((t, x, y))
                if len(broken) == 1 and broken[0][0] <= now - delay[b] and p not in broken[0][1:]:
                    tip[b] = True
    return tip


def crack_plane_cuts(u, rest_vec, bond_i, bond_j, state, broke, S, a, fix, E, st, sf, cos_limit,
                     margin=0.0):
    """Bonds that the crack planes of this step's bending failures cut, as (sure, maybe) masks (b,).

    broke: bonds the criterion broke this step (failure_mask); state: the states before this step;
    S: bending stress (n, 3, 3); a: particle normals (n, 3) (either sign); st, sf: the tensile and
    flexural limits of each bond (c_T sigma_t and c_F sigma_f with the bond's own factors).
        A bond b = (i, j) of ``broke`` broke in bending when sigma_b / sf >= E eps_a / st. Then a crack
        plane opens at its end t of larger |e^T S_t e|; its normal n is the principal direction of larger
        |lambda| of S_t within the tangent plane of a_t. Every other bond t -> m, intact after the
        criterion and not between two fully held particles, on b's side of the plane
        (sign(e_tm . n) = sign(e_tb . n)) and at most acos(cos_limit) off n (|e_tm . n| >= cos_limit),
        breaks with it.
    margin > 0: readings within that relative margin of a tie (bending vs tension, end i vs end j,
    |lambda_1| vs |lambda_2|, cos_limit) may go either way in float32: they count in ``maybe`` only.
    With margin = 0 the two masks are equal.
    """
    u, rest_vec, S, a = _f64(u), _f64(rest_vec), _f64(S), _f64(a)
    nb = rest_vec.shape[0]
    E, st, sf = _per(E, nb), _per(st, nb), _per(sf, nb)
    after = np.where(broke, BROKEN, state)
    d = rest_vec + u[bond_j] - u[bond_i]
    e = d / np.linalg.norm(d, axis=1)[:, None]
    eps = np.linalg.norm(d, axis=1) / np.linalg.norm(rest_vec, axis=1) - 1.0
    sure, maybe = np.zeros(nb, bool), np.zeros(nb, bool)
    bonds_of = [[] for _ in range(len(u))]
    for b in range(nb):
        bonds_of[bond_i[b]].append((b, 1.0))
        bonds_of[bond_j[b]].append((b, -1.0))

    def cut_from(t, e_t, certain):
        # principal bending direction at t: 2D eigenproblem in an orthonormal tangent basis of a_t
        n_a = a[t] / np.linalg.norm(a[t])
        ref = np.array([0.0, 1.0, 0.0]) if abs(n_a[0]) > 0.9 else np.array([1.0, 0.0, 0.0])
        t1 = np.cross(n_a, ref)
        t1 /= np.linalg.norm(t1)
        T = np.stack([t1, np.cross(n_a, t1)], axis=1)  # (3, 2)
        lam, vec = np.linalg.eigh(T.T @ S[t] @ T)
        order = np.argsort(-np.abs(lam))
        n = T @ vec[:, order[0]]
        degenerate = abs(abs(lam[order[0]]) - abs(lam[order[1]])) <= 1e-2 * abs(lam[order[0]]) if margin else False
        side = float(np.dot(e_t, n))
        for m_b, sgn in bonds_of[t]:
            if after[m_b] != INTACT or (fix[bond_i[m_b]] == 7 and fix[bond_j[m_b]] == 7):
                continue
            c = sgn * float(np.dot(e[m_b], n))
            if degenerate or abs(side) <= margin:
                maybe[m_b] |= abs(c) >= cos_limit - margin
                continue
            c *= np.sign(side)
            if c >= cos_limit + margin and certain:
                sure[m_b] = True
            if c >= cos_limit - margin:
                maybe[m_b] = True

    for b in np.flatnonzero(broke):
        i, j = int(bond_i[b]), int(bond_j[b])
        s_i, s_j = abs(e[b] @ S[i] @ e[b]), abs(e[b] @ S[j] @ e[b])
        flex, tens = max(s_i, s_j) / sf[b], E[b] * eps[b] / st[b]
        if flex < tens - margin * abs(tens):
            continue
        certain = flex >= tens + margin * abs(tens)
        if not margin:  # the end of larger stress, i on a tie
            cut_from(i, e[b], certain) if s_i >= s_j else cut_from(j, -e[b], certain)
            continue
        if s_i >= s_j * (1 - margin):
            cut_from(i, e[b], certain and s_i > s_j * (1 + margin))
        if s_j >= s_i * (1 - margin):
            cut_from(j, -e[b], certain and s_j > s_i * (1 + margin))
    return sure, maybe


# ----------------------------------------------------------------------------------------------
# broken bonds: compression + friction, release
# ----------------------------------------------------------------------------------------------
def friction_forces(u, v, rest_vec, bond_i, bond_j, k_b, c_b, mu, s, dt, state, include_normal=True):
    """Broken-bond (state 1) contact forces, shape (n, 3), and the new tangential spring s_new, (b, 3).

    For each broken bond, with dv = v_j - v_i:
      L >= L0: no force, s_new = 0.
      L <  L0: F_n = k_b (L - L0) (< 0)
               normal   f_n = F_n e + c_b (dv.e) e                      (only if include_normal)
               s <- s - (s.e) e + v_t dt,  v_t = dv - (dv.e) e
               F_t = k_t s, k_t = 0.8 k_b; if |F_t| > mu |F_n|: F_t <- F_t mu |F_n| / |F_t|, s <- F_t / k_t
               F_i += f_n + F_t,  F_j -= f_n + F_t
    Bonds in other states: no force, s_new = s (unchanged copy).
    The Coulomb cap uses the spring normal force |F_n| only (not the dashpot).
    """
    u, v = _f64(u), _f64(v)
    rest_vec = _f64(rest_vec)
    nb = rest_vec.shape[0]
    k_b, c_b, mu = _per(k_b, nb), _per(c_b, nb), _per(mu, nb)
    s_new = np.array(_f64(s), dtype=np.float64, copy=True).reshape(nb, 3)
    F = np.zeros_like(u)
    for b in range(nb):
        if state[b] != BROKEN:
            continue
        i, j = int(bond_i[b]), int(bond_j[b])
        d = rest_vec[b] + (u[j] - u[i])
        L = np.linalg.norm(d)
        L0 = np.linalg.norm(rest_vec[b])
        if L >= L0:
            s_new[b] = 0.0
            continue
        e = d / L
        dv = v[j] - v[i]
        Fn = k_b[b] * (L - L0)
        f = np.zeros(3)
        if include_normal:
            f += Fn * e + c_b[b] * np.dot(dv, e) * e
        v_t = dv - np.dot(dv, e) * e
        sb = s_new[b] - np.dot(s_new[b], e) * e + v_t * dt
        k_t = 0.8 * k_b[b]
        Ft = k_t * sb
        cap = mu[b] * abs(Fn)
        Ft_norm = np.linalg.norm(Ft)
        if Ft_norm > cap:
            Ft = Ft * (cap / Ft_norm)
            sb = Ft / k_t if k_t > 0.0 else np.zeros(3)
        s_new[b] = sb
        f += Ft
        F[i] += f
        F[j] -= f
    return F, s_new


def release_mask(u, rest_vec, bond_i, bond_j, state, h) -> np.ndarray:
    """Broken bonds to release (state 1 -> 2): L > L0 + h, shape (b,) bool. h: scalar or (b,)."""
    rest_vec = _f64(rest_vec)
    nb = rest_vec.shape[0]
    h = _per(h, nb)
    d = bond_vectors(u, rest_vec, bond_i, bond_j)
    L = np.linalg.norm(d, axis=1)
    L0 = np.linalg.norm(rest_vec, axis=1)
    return (np.asarray(state) == BROKEN) & (L > L0 + h)


# ----------------------------------------------------------------------------------------------
# thesis model (Konovalov RMIB)
# ----------------------------------------------------------------------------------------------
def thesis_normals(u, points_ref, triangles, tri_offsets, tri_index) -> np.ndarray:
    """Thesis LMN normals a_i, shape (n, 3).

    For each triangle T = (p0, p1, p2) of i's ring (current positions x = X + u):
        n_T = 1/2 (x1 - x0) x (x2 - x0)   (length = area: area weighting), flipped so n_T,z >= 0
    a_i = sum_T n_T / |sum_T n_T|  (a_i = 0 if the ring is empty or the sum vanishes).
    points_ref: reference positions X, (n, 2) or (n, 3).
    """
    x = _vec3(points_ref) + _f64(u)
    triangles = np.asarray(triangles, dtype=np.int64)
    n = x.shape[0]
    a = np.zeros((n, 3))
    for i in range(n):
        acc = np.zeros(3)
        for k in range(tri_offsets[i], tri_offsets[i + 1]):
            p0, p1, p2 = triangles[int(tri_index[k])]
            nt = 0.5 * np.cross(x[p1] - x[p0], x[p2] - x[p0])
            if nt[2] < 0.0:
                nt = -nt
            acc += nt
        norm = np.linalg.norm(acc)
        if norm > 0.0:
            a[i] = acc / norm
    return a


def thesis_forces(u, v, rest_vec, bond_i, bond_j, a, k_n, k_s, c_b, state) -> np.ndarray:
    """Thesis-model intact-bond forces, shape (n, 3). Broken/released bonds: nothing here.

    For each intact bond (i, j):  abar = normalise(a_i + a_j)  (abar = 0 if a_i + a_j = 0)
        du = u_j - u_i,  u_s = (du . abar) abar,  u_n = du - u_s
        F_i = k_n u_n + k_s u_s + c_b ((v_j - v_i) . e) e,   e = d / |d|, d = R + du
        F_j = -F_i
    k_n, k_s, c_b: scalars or (b,).
    """
    u, v = _f64(u), _f64(v)
    rest_vec = _f64(rest_vec)
    a = _f64(a)
    nb = rest_vec.shape[0]
    k_n, k_s, c_b = _per(k_n, nb), _per(k_s, nb), _per(c_b, nb)
    F = np.zeros_like(u)
    for b in range(nb):
        if state[b] != INTACT:
            continue
        i, j = int(bond_i[b]), int(bond_j[b])
        s = a[i] + a[j]
        sn = np.linalg.norm(s)
        abar = s / sn if sn > 0.0 else np.zeros(3)
        du = u[j] - u[i]
        u_s = np.dot(du, abar) * abar
        u_n = du - u_s
        d = rest_vec[b] + du
        e = d / np.linalg.norm(d)
        f = k_n[b] * u_n + k_s[b] * u_s + c_b[b] * np.dot(v[j] - v[i], e) * e
        F[i] += f
        F[j] -= f
    return F


def thesis_failure_mask(u, bond_i, bond_j, delta0, state) -> np.ndarray:
    """Intact bonds with |u_j - u_i| > delta0 (strict), shape (b,) bool. delta0: scalar or (b,)."""
    u = _f64(u)
    bond_i = np.asarray(bond_i, dtype=np.int64)
    bond_j = np.asarray(bond_j, dtype=np.int64)
    delta0 = _per(delta0, bond_i.shape[0])
    du = np.linalg.norm(u[bond_j] - u[bond_i], axis=1)
    return (np.asarray(state) == INTACT) & (du > delta0)


# ----------------------------------------------------------------------------------------------
# environment
# ----------------------------------------------------------------------------------------------
def wave_surface(xy, t, waves, g, depth=None, ramp_time=0.0, ice_xy=None):
    """Linear waves' elevation eta (n,), the water's orbital velocity at the surface (n, 3) and the surface's
    slope grad(eta) (n, 2) at positions xy (n, 2) and time t. waves: dicts with amplitude, wavelength [m], direction_deg, phase_deg,
    attenuation alpha [1/m], ice_edge s_0 [m] or None (then the most upwind of ice_xy (m, 2) along d); omega
    from omega^2 = g k tanh(k H) (deep water: g k); eta = A f cos(theta), theta = k.x - omega t + phi,
    f = exp(-alpha s), s = max(d.x - s_0, 0); u = A f omega coth(k H) cos(theta) along d, w = A f omega sin(theta);
    grad(eta) = -A f (k sin(theta) + alpha [s > 0] cos(theta)) d; all times (1 - cos(pi t / t_r))/2 before t_r."""
    xy = _f64(xy)[:, :2]
    eta, u, slope = np.zeros(len(xy)), np.zeros((len(xy), 3)), np.zeros((len(xy), 2))
    for w in waves:
        k = 2 * np.pi / w["wavelength"]
        omega = np.sqrt(g * k * (np.tanh(k * depth) if depth else 1.0))
        a = np.radians(w["direction_deg"])
        d = np.array([np.cos(a), np.sin(a)])
        alpha = w.get("attenuation", 0.0)
        edge = w.get("ice_edge")
        if edge is None:
            edge = float((_f64(ice_xy)[:, :2] @ d).min()) if alpha else 0.0
        s = xy @ d - edge
        amp = w["amplitude"] * np.exp(-alpha * np.maximum(s, 0.0))
        theta = k * (xy @ d) - omega * t + np.radians(w["phase_deg"])
        eta += amp * np.cos(theta)
        coth = 1.0 / np.tanh(k * depth) if depth else 1.0
        u[:, :2] += (amp * omega * coth * np.cos(theta))[:, None] * d
        u[:, 2] += amp * omega * np.sin(theta)
        slope -= (amp * (k * np.sin(theta) + np.where(s > 0, alpha, 0.0) * np.cos(theta)))[:, None] * d
    scale = 0.5 * (1 - np.cos(np.pi * t / ramp_time)) if t < ramp_time else 1.0
    return scale * eta, scale * u, scale * slope


def environment_forces(z, v, mass, area, h, rho_w, g, z_w, C_dz, C_w, zeta_h, current=(0.0, 0.0),
                       wind=(0.0, 0.0), air_drag=0.0, turning=0.0, coriolis=0.0, water_v=None, slope=None) -> np.ndarray:
    """Per-particle environment forces, shape (n, 3).

    z: current height of the particle centre (X_z + u_z) [m], shape (n,); z_w: water level [m], or each
    particle's (n,) (waves: z_w + eta); water_v: the water's velocity at each particle (n, 3) (waves: the
    current plus the orbital velocity); None: the current (x, y) and 0 vertically. Drags and the dashpot act
    on the velocity relative to the water's; slope (n, 2): the surface's grad(eta), which pushes the
    submerged volume by F_xy += -rho_w g V_sub grad(eta).
        gravity   F_z  = -m g                         (true mass)
        buoyancy  z_bot = z - h/2, V_sub = A clamp(z_w - z_bot, 0, h), F_z += rho_w g V_sub
        while V_sub > 0:
          vertical drag   F_z += -1/2 rho_w C_dz A |v_z| v_z
          heave dashpot   F_z += -c_h v_z,  c_h = 2 zeta_h sqrt(m rho_w g A)
          skin drag       F_xy = -rho_w C_w A |v_h| R(theta) v_h,  v_h = (v_x, v_y) - U_w (current), |v_h| its
                          norm, R(theta) the counter-clockwise turn by the turning angle [rad]
        while V_sub < A h (the top in the air):
          wind drag       F_xy += rho_a C_a A |U_a - v_xy| (U_a - v_xy),  air_drag = rho_a C_a
        Coriolis          F_xy += -m f z x v = m f (v_y, -v_x),  coriolis = f [1/s]
    mass, area, h: scalars or (n,).
    """
    z = _f64(z).reshape(-1)
    v = _f64(v)
    n = z.shape[0]
    mass, area, h = _per(mass, n), _per(area, n), _per(h, n)
    level = _per(z_w, n)
    if water_v is None:
        water_v = np.zeros((n, 3))
        water_v[:, :2] = np.asarray(current, float)
    F = np.zeros((n, 3))
    for p in range(n):
        fz = -mass[p] * g
        z_bot = z[p] - 0.5 * h[p]
        V_sub = area[p] * min(max(level[p] - z_bot, 0.0), h[p])
        fz += rho_w * g * V_sub
        if V_sub > 0.0:
            vz = v[p, 2] - water_v[p, 2]
            fz += -0.5 * rho_w * C_dz * area[p] * abs(vz) * vz
            c_h = 2.0 * zeta_h * np.sqrt(mass[p] * rho_w * g * area[p])
            fz += -c_h * vz
            vh = v[p, :2] - water_v[p, :2]
            turn = np.array([[np.cos(turning), -np.sin(turning)], [np.sin(turning), np.cos(turning)]])
            F[p, :2] = -rho_w * C_w * area[p] * np.linalg.norm(vh) * (turn @ vh)
            if slope is not None:
                F[p, :2] -= rho_w * g * V_sub * slope[p]
        if air_drag > 0.0 and V_sub < area[p] * h[p]:
            rel = np.asarray(wind, float) - v[p, :2]
            F[p, :2] += air_drag * area[p] * np.linalg.norm(rel) * rel
        F[p, :2] += mass[p] * coriolis * np.array([v[p, 1], -v[p, 0]])
        F[p, 2] = fz
    return F


def cell_face_chords(points, triangles, bond_i, bond_j):
    """Face vectors (length x unit normal, (b, 2)) of the barycentric cells, bond by bond [m].

    crack[b]: the chord of the cell boundary between the cells of bond_i[b] and bond_j[b] (from the centroid
    of one adjacent triangle to the other's, or to the edge midpoint on the outline), normal towards
    bond_j. outline[b]: for an outline edge, half its length times its outward normal (zero inside)."""
    points = _f64(points)[:, :2]
    triangles = np.asarray(triangles, np.int64)
    crack, outline = np.zeros((len(bond_i), 2)), np.zeros((len(bond_i), 2))
    for b, (i, j) in enumerate(zip(np.asarray(bond_i), np.asarray(bond_j))):
        owners = [t for t in triangles if i in t and j in t]
        mid = 0.5 * (points[i] + points[j])
        ends = [points[t].mean(axis=0) for t in owners]
        if len(ends) == 1:
            ends.append(mid)
            apex = points[[k for k in owners[0] if k not in (i, j)][0]]
            edge = points[j] - points[i]
            n_out = np.array([edge[1], -edge[0]]) / np.linalg.norm(edge)
            if np.dot(n_out, apex - mid) > 0.0:
                n_out = -n_out
            outline[b] = 0.5 * np.linalg.norm(edge) * n_out
        chord = ends[1] - ends[0]
        normal = np.array([-chord[1], chord[0]])
        crack[b] = normal if np.dot(normal, points[j] - points[i]) > 0.0 else -normal
    return crack, outline


def form_drag_forces(u, v, rest_vec, bond_i, bond_j, state, crack, outline, z, h, z_w, rho_w, C_f,
                     current=(0.0, 0.0), active=None, wind=(0.0, 0.0), rho_a=1.3, c_fa=0.0, z0=3.27e-4,
                     water=True, snow=0.0, touch=None, water_v=None) -> np.ndarray:
    """Form drag of the exposed vertical faces, water's and wind's, shape (n, 3) (horizontal only).

    Particle p's faces: the outline halves of its boundary bonds, and the crack faces of its broken
    (state 1) and released (state 2) bonds, signed out of p and weighted by their opening
    clamp((L - L0) / h, 0, 1) (released ones too: pieces that close up again shut their faces). Each face vector A is turned about z by the least-squares
    angle of p's intact neighbourhood, theta = atan2(sum R x d, sum R . d) over intact bonds (0 with none).
    A touch c_p ((n, 2): the contacts' horizontal normals towards what p touches, summed), capped at length 1,
    shelters each turned face A to (1 - max(A.c / |A|, 0)) A.
    With w = v_h - U_w and depth d = clamp(z_w - (z - h/2), 0, h): the frontal length of the faces,
        F_p = -1/2 rho_w C_f d |w| w sum_faces max(w . A / |w|, 0);
    and with a = v_h - U_a and the height above water f = h - d (h on a dry sheet, water=False, where
    d = 0 and C_f does nothing), plus the snow's h_s while f > 0, P = ln(f/z0)/ln(10/z0) (the wind's part
    only where f > z0):
        F_p += -1/2 rho_a c_fa f P^2 |a| a sum_faces max(a . A / |a|, 0).
    Nothing acts on an inactive particle. h, z_w: scalar or (n,); water_v: the water's velocity at each
    particle (n, 2 or 3) (waves), in place of the current."""
    u, v = _f64(u), _f64(v)
    rest = _f64(rest_vec)
    n = u.shape[0]
    h = _per(h, n)
    z = _f64(z).reshape(-1)
    active = np.ones(n, bool) if active is None else np.asarray(active, bool)
    touch = np.zeros((n, 2)) if touch is None else _f64(touch)[:, :2]
    level = _per(z_w, n)
    flow = np.tile(np.asarray(current, float), (n, 1)) if water_v is None else _f64(water_v)[:, :2]
    F = np.zeros((n, 3))
    for p in range(n):
        if not active[p]:
            continue
        depth = min(max(level[p] - (z[p] - 0.5 * h[p]), 0.0), h[p]) if water else 0.0
        w = v[p, :2] - flow[p]
        a = v[p, :2] - np.asarray(wind, float)
        f = h[p] - depth
        f += snow if f > 0.0 else 0.0
        mine = [b for b in range(len(bond_i)) if p in (bond_i[b], bond_j[b])]
        cross = dot = 0.0
        for b in mine:
            sign = 1.0 if bond_i[b] == p else -1.0
            R = sign * rest[b]
            d = sign * (rest[b] + u[bond_j[b]] - u[bond_i[b]])
            if state[b] == INTACT:
                cross += R[0] * d[1] - R[1] * d[0]
                dot += R[0] * d[0] + R[1] * d[1]
        theta = np.arctan2(cross, dot) if (cross or dot) else 0.0
        turn = np.array([[np.cos(theta), -np.sin(theta)], [np.sin(theta), np.cos(theta)]])
        faces = []
        for b in mine:
            sign = 1.0 if bond_i[b] == p else -1.0
            faces.append(outline[b])
            if state[b] != INTACT:
                stretch = np.linalg.norm(rest[b] + u[bond_j[b]] - u[bond_i[b]]) - np.linalg.norm(rest[b])
                opening = min(max(stretch / h[p], 0.0), 1.0)
                faces.append(opening * sign * crack[b])
        c = touch[p] / max(np.linalg.norm(touch[p]), 1.0)
        faces = [turn @ A for A in faces]
        faces = [A * (1.0 - max(np.dot(A, c), 0.0) / np.linalg.norm(A)) if np.dot(A, c) > 0.0 else A
                 for A in faces]
        speed = np.linalg.norm(w)
        if speed > 0.0 and water:
            frontal = sum(max(np.dot(w / speed, A), 0.0) for A in faces)
            F[p, :2] = -0.5 * rho_w * C_f * depth * frontal * speed * w
        speed = np.linalg.norm(a)
        if speed > 0.0 and c_fa > 0.0 and f > z0:
            P = np.log(f / z0) / np.log(10.0 / z0)
            frontal = sum(max(np.dot(a / speed, A), 0.0) for A in faces)
            F[p, :2] += -0.5 * rho_a * c_fa * f * P**2 * frontal * speed * a
    return F
