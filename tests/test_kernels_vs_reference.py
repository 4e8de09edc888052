"""Warp force kernels (src/rmib/forces/) against the float64 numpy oracles (tests/reference/forces.py).

Every law of docs/model.md is evaluated on a small real mesh (8 x 6 m, spacing 1 m, ~70 particles) on
every Warp device present (fixture `device`, tests/conftest.py), one term at a time: zero
``state.particle_f``, call ``eval_normals`` / ``eval_bond_forces`` / ``eval_environment_forces``, compare.

Inputs of the reference are exactly the float32 values the kernels see (u, v, rest vectors, k_b, c_b,
k_s, c_s, ... read back from the device and widened to float64), so the comparison measures only the
float32 arithmetic of the kernels.

Tolerances (float32 kernels vs float64 oracle), ``assert_forces_close``:
  * element-wise  |F_warp - F_ref| <= ATOL_FRAC * max|F_ref|   with ATOL_FRAC = 1e-4
  * relative L2   ||F_warp - F_ref|| / ||F_ref|| < REL_L2      with REL_L2 = 1e-4
Measured on CPU: ~1e-7 for every law (~5e-6 with a 0.7 rad rigid rotation on top, where |u| ~ 1 m and
the float32 rounding of u enters the bond stretch). The float32 floor is the cancellation in L - L0
(eps32 ~ 1.2e-7 of L0 ~ 1 m, i.e. ~1e-7 / eps_a relative on a bond at strain eps_a), so the intact-bond
tests use strains ~ 2e-3 with failure switched off (bond.breakable=false); the failure tests use
strains near the failure strain sigma_t / E = 5e-4. Slip vectors: ``assert_slip_close``.
Failure sets: bonds whose failure index is within 1e-3 of 1 (1e-4 of delta0 for the thesis model) may
go either way; all others must match exactly.
"""

from __future__ import annotations

import numpy as np
import pytest
import warp as wp
from scipy.spatial.transform import Rotation

import rmib.config
from rmib.forces.bonds import eval_bond_forces, eval_normals
from rmib.forces.environment import eval_environment_forces
from rmib.forces.environment import eval_form_drag
from rmib.simulation import Simulation
from rmib.sim.model import SYM6_INDEX

try:  # works whether or not tests/ is a package
    from tests.reference import forces as ref
except ImportError:  # pragma: no cover
    from reference import forces as ref

ATOL_FRAC = 1e-4
REL_L2 = 1e-4

BASE = [
    "mesh.width=8", "mesh.height=6", "mesh.origin=[0,0]", "mesh.refine=[]", "mesh.spacing=1.0",
    "bond.calibrate=false", "water.enabled=false", "run.gravity=0", "load=[]",
    "bond.damping_ratio=0.1", "bond.bending_damping_ratio=0.1",
]
DT = 1.0e-4


# ----------------------------------------------------------------------------------------------
# helpers
# ----------------------------------------------------------------------------------------------
def make_sim(device, *extra):
    return Simulation("default", device=device, overrides=BASE + list(extra))


class Host:
    """Float64 host copies of everything a reference function needs (the kernels' own float32 values)."""

    def __init__(self, sim):
        m = sim.model
        self.sim, self.model, self.state = sim, m, sim.state
        self.n, self.nb = m.particle_count, m.bond_count
        self.X = m.particle_X.astype(np.float64)
        self.bi = m.bond_i.numpy().astype(np.int64)
        self.bj = m.bond_j.numpy().astype(np.int64)
        self.rest = m.bond_rest.numpy().astype(np.float64)
        self.k_b = m.bond_k.numpy().astype(np.float64)
        self.c_b = m.bond_c.numpy().astype(np.float64)
        self.k_s = m.particle_bend_k.numpy().astype(np.float64)
        self.c_s = m.particle_bend_c.numpy().astype(np.float64)
        self.mass = m.particle_mass.numpy().astype(np.float64)
        self.area = m.particle_area.numpy().astype(np.float64)
        self.csr = ref.build_neighbour_csr(self.bi, self.bj, self.n)
        self.tri = m.triangles.numpy().reshape(-1, 3).astype(np.int64)
        self.ring = ref.build_vertex_triangle_csr(self.tri, self.n)

    # --- state setters (float32 on the device; the host keeps the rounded float64 values) ------
    def set(self, u=None, v=None, bond_state=None, slip=None, time=None):
        st = self.state
        if u is not None:
            st.particle_u.assign(np.asarray(u, np.float32))
        if v is not None:
            st.particle_v.assign(np.asarray(v, np.float32))
        if bond_state is not None:
            st.bond_state.assign(np.asarray(bond_state, np.int32))
        if slip is not None:
            st.bond_slip.assign(np.asarray(slip, np.float32))
        if time is not None:
            st.set_time(float(time))

    @property
    def u(self):
        return self.state.particle_u.numpy().astype(np.float64)

    @property
    def v(self):
        return self.state.particle_v.numpy().astype(np.float64)

    @property
    def bond_state(self):
        return self.state.bond_state.numpy().astype(np.int64)

    def bond_forces(self, dt=DT):
        """Zeroed particle_f, then normals + static-bond forces; returns float64 (n, 3)."""
        self.state.particle_f.zero_()
        eval_normals(self.model, self.state)
        eval_bond_forces(self.model, self.state, dt)
        return self.state.particle_f.numpy().astype(np.float64)

    def normals(self):
        eval_normals(self.model, self.state)
        a = self.state.particle_normal.numpy().astype(np.float64)
        ok = self.state.particle_normal_ok.numpy().astype(bool)
        return a, ok

    # --- reference pieces -----------------------------------------------------------------------
    def ref_lmn(self, u, state):
        return ref.lmn_normals(u, self.rest, self.bi, self.bj, state, *self.csr)

    def ref_axial(self, u, v, state):
        return ref.axial_forces(u, v, self.rest, self.bi, self.bj, self.k_b, self.c_b, state)

    def ref_bending(self, u, v, state):
        F, _ = ref.bending_forces(u, v, self.rest, self.bi, self.bj, state, *self.csr, self.k_s, self.c_s)
        return F


def random_stress_weights(h: Host, seed: int) -> np.ndarray:
    """Replace the model's stencil weights (empty with bond.calibrate = false) by random ones in the fitted
    box [0.5, 1.5]; returns them (CSR order: the mesh's CSR is the reference's, asserted)."""
    offsets, index, _, _ = h.csr
    assert np.array_equal(h.model.neighbor_offsets.numpy(), offsets) and np.array_equal(h.model.neighbor_index.numpy(), index)
    alpha = np.random.default_rng(seed).uniform(0.5, 1.5, len(index)).astype(np.float32)
    h.model.neighbor_stress_weight = wp.array(alpha, dtype=float, device=h.model.device)
    return alpha.astype(np.float64)


def bending_with_normals(h: Host, u, v, state, a, valid):
    """ref.bending_forces, but with the normals given (those of the state before this call's failures).

    The kernel computes the normals (eval_normals) from the bond states at the start of the call, then
    breaks bonds and skips the bending springs of the bonds that broke: the stencils shrink but the
    normals are not recomputed. Same formula as ref.bending_forces, entry by entry.
    """
    F = np.zeros_like(u)
    offsets, index, bond, sign = h.csr
    for i in range(h.n):
        if not valid[i]:
            continue
        for e in range(offsets[i], offsets[i + 1]):
            b = bond[e]
            if state[b] != ref.INTACT:
                continue
            j = index[e]
            d = sign[e] * (h.rest[b] + u[h.bj[b]] - u[h.bi[b]])
            f = h.k_s[i] * np.dot(d, a[i]) * a[i] + h.c_s[i] * np.dot(v[j] - v[i], a[i]) * a[i]
            F[i] += f
            F[j] -= f
    return F


def assert_forces_close(got, want, what, rel_l2=REL_L2, atol_frac=ATOL_FRAC):
    got, want = np.asarray(got, np.float64), np.asarray(want, np.float64)
    assert got.shape == want.shape
    scale = float(np.abs(want).max())
    assert scale > 0.0, f"{what}: reference force is identically zero (test does not exercise the law)"
    err = np.abs(got - want)
    worst = np.unravel_index(np.argmax(err), err.shape)
    assert err.max() <= atol_frac * scale, (
        f"{what}: max |F_warp - F_ref| = {err.max():.4g} N at {worst} (F_warp {got[worst]:.6g}, "
        f"F_ref {want[worst]:.6g}) > {atol_frac:g} x max|F_ref| = {atol_frac * scale:.4g} N"
    )
    rel = float(np.linalg.norm(got - want) / np.linalg.norm(want))
    assert rel < rel_l2, f"{what}: relative L2 error {rel:.3g} >= {rel_l2:g}"


def assert_slip_close(s_got, s_want, closed, mu, L0):
    """Slip update: 1e-4 of the largest slip, plus, for Coulomb-capped contacts (s = mu (L0 - L) / 0.8
    along the slip), the float32 floor of the gap L0 - L (4 eps32 L0) times mu / 0.8."""
    s_got, s_want = np.asarray(s_got, np.float64), np.asarray(s_want, np.float64)
    scale = np.abs(s_want[closed]).max()
    floor = 1e-4 * scale + mu / 0.8 * 4 * np.finfo(np.float32).eps * L0
    err = np.linalg.norm(s_got - s_want, axis=1)
    bad = np.flatnonzero(err > floor)
    assert bad.size == 0, f"slip mismatch on bonds {bad}: got {s_got[bad]}, want {s_want[bad]}"


def random_fields(h: Host, seed, strain=2e-3, w=1e-3, speed=0.1, rotation=None):
    """Displacement with a random affine in-plane strain + per-particle jitter (both ~ strain), an
    out-of-plane field w (smooth bowl + jitter, ~ w metres), optionally a rigid rotation about the
    centroid on top; random velocities ~ speed (plus the rigid rotation rate when rotating)."""
    rng = np.random.default_rng(seed)
    X = h.X
    c = X.mean(axis=0)
    Y = X - c
    G = rng.uniform(-strain, strain, (2, 2))
    u = np.zeros((h.n, 3))
    u[:, :2] = Y[:, :2] @ G.T + rng.uniform(-strain, strain, (h.n, 2)) * 1.0
    r2 = (Y[:, :2] ** 2).sum(axis=1)
    u[:, 2] = w * (0.3 * r2 / r2.max() + rng.uniform(-1.0, 1.0, h.n))
    v = rng.uniform(-speed, speed, (h.n, 3))
    if rotation is not None:
        axis = np.asarray(rotation[0], float)
        axis = axis / np.linalg.norm(axis)
        ang = float(rotation[1])
        K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
        R = np.eye(3) + np.sin(ang) * K + (1 - np.cos(ang)) * K @ K
        x_def = Y + u
        u = x_def @ R.T - Y  # x = c + R (Y + u_def)
        v = v @ R.T + np.cross(0.5 * axis, x_def @ R.T)  # plus a rigid spin of 0.5 rad/s
    return u, v


# ----------------------------------------------------------------------------------------------
# setup-time parameters
# ----------------------------------------------------------------------------------------------
def test_setup_parameters_match_reference(device):
    sim = make_sim(device)
    h = Host(sim)
    ice, bond = sim.case.ice, sim.case.bond
    mesh = sim.mesh
    L0 = np.linalg.norm(h.X[h.bj] - h.X[h.bi], axis=1)
    k_b = ref.axial_stiffness(ice.youngs_modulus, ice.thickness, mesh.bond_triangle_area, L0)
    np.testing.assert_allclose(h.k_b, k_b, rtol=1e-6)
    np.testing.assert_allclose(h.c_b, ref.axial_damping(k_b, h.mass[h.bi], h.mass[h.bj], bond.damping_ratio),
                               rtol=1e-6)
    offsets, _, nbr_bond, _ = h.csr
    k_s = ref.bending_stiffness(ice.youngs_modulus, ice.thickness, ice.poisson_ratio, mesh.particle_area,
                                h.X[h.bj] - h.X[h.bi], offsets, nbr_bond)
    np.testing.assert_allclose(h.k_s, k_s, rtol=1e-6)
    np.testing.assert_allclose(h.c_s, ref.bending_damping(k_s, h.mass, bond.bending_damping_ratio), rtol=1e-6)
    np.testing.assert_allclose(sim.model.bond_rest_length.numpy(), L0, rtol=1e-6)
    D = ref.plate_rigidity(ice.youngs_modulus, ice.thickness, ice.poisson_ratio)
    s = ref.free_edge_moment_scale(h.X, h.rest, mesh.bond_is_boundary, mesh.node_is_boundary, mesh.particle_area,
                                   offsets, nbr_bond, h.csr[3], k_s, D, ice.poisson_ratio)
    assert (s[~mesh.node_is_boundary] == 1.0).all() and (s[mesh.node_is_boundary] != 1.0).any()
    np.testing.assert_allclose(sim.model.particle_moment_scale.numpy(), 3.0 * s * k_s / ice.thickness**2,
                               rtol=1e-5)


# ----------------------------------------------------------------------------------------------
# normals
# ----------------------------------------------------------------------------------------------
def _collinear_boundary_particle(h: Host):
    """A particle on the y = 0 edge (not a corner) and the bonds to its two y = 0 neighbours."""
    y = h.X[:, 1]
    offsets, index, bond, _ = h.csr
    for p in range(h.n):
        if abs(y[p]) > 1e-9 or h.X[p, 0] < 0.5 or h.X[p, 0] > 7.5:
            continue
        edge = [bond[e] for e in range(offsets[p], offsets[p + 1]) if abs(y[index[e]]) < 1e-9]
        if len(edge) == 2:
            return p, edge
    raise AssertionError("no particle on the y = 0 edge with two edge neighbours")


@pytest.mark.parametrize("rotate", [False, True], ids=["flat", "rotated"])
def test_lmn_normals(device, rotate):
    h = Host(make_sim(device))
    u, v = random_fields(h, seed=1, rotation=((1.0, 2.0, 0.5), 0.4) if rotate else None)
    state = np.zeros(h.nb, np.int64)
    offsets, index, bond, _ = h.csr
    # particle with a single intact bond -> no normal
    p1 = int(np.argmax(np.diff(offsets)))
    for e in range(offsets[p1] + 1, offsets[p1 + 1]):
        state[bond[e]] = ref.BROKEN
    # particle whose two remaining intact neighbours are collinear -> no normal (free hinge)
    p2, keep = _collinear_boundary_particle(h)
    for e in range(offsets[p2], offsets[p2 + 1]):
        if bond[e] not in keep:
            state[bond[e]] = ref.RELEASED
    if not rotate:  # keep the three particles exactly on the straight edge (collinear to round-off)
        for b in keep:
            u[h.bi[b], 2] = u[h.bj[b], 2] = 0.0
            u[h.bi[b], 1] = u[h.bj[b], 1] = 0.0
    h.set(u=u, v=v, bond_state=state)
    a, ok = h.normals()
    a_ref, ok_ref = h.ref_lmn(h.u, h.bond_state)
    assert not ok_ref[p1]
    if not rotate:
        assert not ok_ref[p2]
    np.testing.assert_array_equal(ok, ok_ref)
    np.testing.assert_allclose(np.linalg.norm(a[ok], axis=1), 1.0, atol=1e-6)
    cos = np.abs(np.einsum("ij,ij->i", a[ok], a_ref[ok]))  # the sign of a_i is free
    assert cos.min() > 1.0 - 1e-6, f"worst normal angle {np.degrees(np.arccos(min(cos.min(), 1.0))):.3g} deg"


# ----------------------------------------------------------------------------------------------
# intact bonds: axial + bending with both dashpots
# ----------------------------------------------------------------------------------------------
@pytest.mark.parametrize("rotate", [False, True], ids=["flat", "rotated"])
def test_intact_axial_and_bending(device, rotate):
    h = Host(make_sim(device, "bond.breakable=false"))
    u, v = random_fields(h, seed=2, w=1e-2, rotation=((0.3, -1.0, 0.8), 0.7) if rotate else None)
    h.set(u=u, v=v)
    F = h.bond_forces()
    u, v, state = h.u, h.v, h.bond_state
    assert (state == ref.INTACT).all()
    F_ax = h.ref_axial(u, v, state)
    F_be = h.ref_bending(u, v, state)
    assert np.abs(F_be).max() > 0.05 * np.abs(F_ax).max()  # both laws matter in the comparison
    assert_forces_close(F, F_ax + F_be, "intact axial + bending")
    # one law at a time: no bending (k_s = c_s = 0) -> the axial law alone
    zero = wp.zeros_like(h.model.particle_bend_k)
    h.model.particle_bend_k, h.model.particle_bend_c = zero, zero
    assert_forces_close(h.bond_forces(), F_ax, "intact axial")
    # no axial spring, only its dashpot
    h.model.bond_k = wp.zeros_like(h.model.bond_k)
    assert_forces_close(h.bond_forces(), ref.axial_forces(u, v, h.rest, h.bi, h.bj, 0.0, h.c_b, state),
                        "intact axial dashpot")


def test_bending_alone(device):
    h = Host(make_sim(device, "bond.breakable=false"))
    u, v = random_fields(h, seed=3)
    h.set(u=u, v=v)
    h.model.bond_k = wp.zeros_like(h.model.bond_k)
    h.model.bond_c = wp.zeros_like(h.model.bond_c)
    F = h.bond_forces()
    assert_forces_close(F, h.ref_bending(h.u, h.v, h.bond_state), "bending spring + dashpot")
    # the test helper used by the failure tests agrees with the oracle when nothing breaks
    a, ok = h.ref_lmn(h.u, h.bond_state)
    np.testing.assert_allclose(bending_with_normals(h, h.u, h.v, h.bond_state, a, ok),
                               h.ref_bending(h.u, h.v, h.bond_state), rtol=1e-12, atol=1e-9)


# ----------------------------------------------------------------------------------------------
# failure (calibrated model): criterion, state, break time, and the broken law in the same call
# ----------------------------------------------------------------------------------------------
VARIED = "ice.strength_variation={cv=0.3, correlation_length=2.0, seed=5}"


@pytest.mark.parametrize("rotate, varied, weighted, edge, tough",
                         [(False, False, False, False, False), (True, False, False, False, False),
                          (False, True, False, False, False), (True, False, True, False, False),
                          (False, True, False, True, False), (False, True, False, False, True)],
                         ids=["plain", "rotated", "varied_strength", "stencil_weights", "edge_factors", "toughness"])
def test_failure(device, rotate, varied, weighted, edge, tough):
    # the criterion alone: the crack planes' companions (test_crack_plane) off
    sim = make_sim(device, "bond.crack_plane=false", *([VARIED] if varied else []),
                   *(["ice.fracture_toughness=0.4e6"] if tough else []))
    h = Host(sim)
    ice, m = sim.case.ice, sim.model
    alpha = random_stress_weights(h, 41) if weighted else None
    flex_scale = 1.0
    if edge:  # each bond's own flexural limit (outline bonds' factors over c_F): random, half the bonds 1
        rng_e = np.random.default_rng(43)
        flex_scale = np.where(rng_e.random(h.nb) < 0.5, 1.0, rng_e.uniform(0.8, 1.5, h.nb)).astype(np.float32)
        m.bond_flexural_scale = wp.array(flex_scale, dtype=float, device=m.device)
        flex_scale = flex_scale.astype(np.float64)
    else:
        assert m.bond_flexural_scale.shape == (0,)
    rng = np.random.default_rng(4)
    # uniform stretch at ~0.8 of the failure strain sigma_t / E = 5e-4, plus jitter and w; rotated:
    # a rigid tilt of 0.6 rad on top (the one-pass moment virial must not lose the bending stress)
    eps_f = ice.tensile_strength / ice.youngs_modulus
    u, v = random_fields(h, seed=4, strain=0.25 * eps_f, w=1.5e-4)
    u[:, :2] += 0.8 * eps_f * (h.X[:, :2] - h.X[:, :2].mean(axis=0))
    if rotate:
        R = Rotation.from_rotvec(0.6 * np.array([0.6, -0.8, 0.0])).as_matrix()
        c = h.X.mean(axis=0)
        u = (h.X + u - c) @ R.T + c - h.X
    state0 = np.zeros(h.nb, np.int64)
    state0[rng.choice(h.nb, 6, replace=False)] = ref.BROKEN  # already broken: never re-broken
    t = 0.123
    h.set(u=u, v=v, bond_state=state0, time=t)
    bt0 = np.full(h.nb, -1.0, np.float32)
    if tough:  # broken in earlier steps: cracks whose tips weaken the bonds at their corners, all but the
        # last two, broken too recently (less than a bond's length per crack speed ago) to count yet
        bt0[state0 == ref.BROKEN] = np.float32(t - 0.01)
        bt0[np.flatnonzero(state0 == ref.BROKEN)[:2]] = np.float32(t - 1e-4)
    h.state.bond_break_time.assign(bt0)
    F = h.bond_forces()
    u, v = h.u, h.v
    a, ok = h.ref_lmn(u, state0)
    # bending stress of the state before this call's failures (what the kernel used)
    S = ref.bending_stress(u, h.rest, h.bi, h.bj, state0, a, ok, *h.csr,
                           m.particle_moment_scale.numpy().astype(np.float64), h.area, stress_weight=alpha)
    if weighted:  # the weights matter here
        S1 = ref.bending_stress(u, h.rest, h.bi, h.bj, state0, a, ok, *h.csr,
                                m.particle_moment_scale.numpy().astype(np.float64), h.area)
        assert np.abs(S - S1).max() > 0.05 * np.abs(S).max()
    S_kernel = h.state.particle_stress.numpy().astype(np.float64)[:, SYM6_INDEX]  # (n, 3, 3)
    sign = np.where(np.einsum("nk,nk->n", a, h.state.particle_normal.numpy()) < 0, -1.0, 1.0)
    # Tilted, float32 positions carry ~1e-7 |d| of noise in w: a few Pa here, with the former two-pass
    # virial too (5 Pa; one pass 9 Pa). It is judged against the strength it is compared with.
    atol = 1e-4 * ice.flexural_strength / float(np.abs(S).max()) if rotate else ATOL_FRAC
    assert_forces_close((sign[:, None, None] * S_kernel).reshape(h.n, 9), S.reshape(h.n, 9), "bending stress",
                        rel_l2=5e-4 if rotate else REL_L2, atol_frac=atol)
    fix = m.particle_fix.numpy()
    args = (u, h.rest, h.bi, h.bj, state0, S, fix, ice.youngs_modulus, ice.tensile_strength, ice.flexural_strength)
    c_T, c_F = m.tensile_factor, m.flexural_factor
    if varied:  # each bond's own strength scales both limits
        strength = m.bond_strength.numpy().astype(np.float64)
        assert strength.shape == (h.nb,) and strength.std() > 0.1
        c_T, c_F = c_T * strength, c_F * strength
    else:
        assert m.bond_strength.shape == (0,)
    c_F = c_F * flex_scale
    if tough:  # at a crack's tip both limits scale by the bond's crack-tip factor phi_b
        delay = np.linalg.norm(h.rest, axis=1) / m.crack_speed
        tip = ref.crack_tip_bonds(h.bi, h.bj, sim.mesh.triangles, bt0, np.float32(t), delay)
        assert tip.sum() < ref.crack_tip_bonds(h.bi, h.bj, sim.mesh.triangles, bt0, np.float32(t), 0.0).sum()
        phi = np.where(tip, m.bond_tip_strength.numpy().astype(np.float64), 1.0)
        assert 10 <= tip.sum() <= 0.5 * h.nb and phi.min() < 0.6
        below_strength = ~ref.failure_mask(*args, c_T * (1 - 1e-3), c_F * (1 - 1e-3))
        c_T, c_F = c_T * phi, c_F * phi
    else:
        assert m.bond_tip_strength.shape == (0,)
    margin = 1e-3  # bonds whose failure index is within 0.1 % of 1 may go either way in float32
    sure = ref.failure_mask(*args, c_T * (1 + margin), c_F * (1 + margin))
    maybe = ref.failure_mask(*args, c_T * (1 - margin), c_F * (1 - margin))
    new_state = h.bond_state
    broke = (state0 == ref.INTACT) & (new_state == ref.BROKEN)
    assert 5 <= sure.sum() <= 0.8 * (state0 == 0).sum(), f"{sure.sum()} of {h.nb} bonds break: adjust strains"
    assert not (broke & ~maybe).any(), f"kernel broke bonds below the criterion: {np.flatnonzero(broke & ~maybe)}"
    assert not (sure & ~broke).any(), f"kernel missed bonds above the criterion: {np.flatnonzero(sure & ~broke)}"
    assert (new_state[state0 == ref.BROKEN] == ref.BROKEN).all()
    if tough:
        assert (broke & below_strength).sum() >= 3  # broken at a crack's tip below the strength
    bt = h.state.bond_break_time.numpy()
    np.testing.assert_array_equal(bt[broke], np.float32(t))
    np.testing.assert_array_equal(bt[~broke], bt0[~broke])
    # forces of this call: the bonds that broke already use the broken law; bending uses the normals
    # computed before the failures (stencils without the broken bonds)
    slip0 = np.zeros((h.nb, 3))
    F_ref = (h.ref_axial(u, v, np.where(new_state == ref.INTACT, ref.INTACT, ref.RELEASED))
             + ref.friction_forces(u, v, h.rest, h.bi, h.bj, h.k_b, h.c_b, m.friction_ice_ice, slip0, DT,
                                   new_state)[0]
             + bending_with_normals(h, u, v, new_state, a, ok))
    assert_forces_close(F, F_ref, "forces in the call that breaks bonds")
    # the next call (normals now without the broken bonds) is the plain reference
    sim.model.breakable = False
    h.state.bond_slip.zero_()
    F2 = h.bond_forces()
    st = h.bond_state
    F2_ref = (h.ref_axial(u, v, np.where(st == ref.INTACT, ref.INTACT, ref.RELEASED))
              + ref.friction_forces(u, v, h.rest, h.bi, h.bj, h.k_b, h.c_b, m.friction_ice_ice, slip0, DT, st)[0]
              + h.ref_bending(u, v, st))
    assert_forces_close(F2, F2_ref, "forces after the failures")


@pytest.mark.parametrize("rotate", [False, True], ids=["flat", "rotated"])
def test_crack_plane(device, rotate):
    """A bond that breaks in bending cuts its particle's other bonds across the crack plane it opens
    (ref.crack_plane_cuts), in the same call, after that call's forces: the same state with
    bond.crack_plane = false gives the criterion's own breaks and the same forces."""
    hosts = {on: Host(make_sim(device, f"bond.crack_plane={'true' if on else 'false'}")) for on in (False, True)}
    h = hosts[True]
    ice, m = h.sim.case.ice, h.model
    assert m.crack_plane_cos == pytest.approx(np.cos(np.radians(70.0)))
    assert h.state.particle_crack.shape == (h.n,) and hosts[False].state.particle_crack.shape == (0,)
    # bending-dominated: a cylindrical fold along x plus a rough w, little in-plane strain
    eps_f = ice.tensile_strength / ice.youngs_modulus
    u, v = random_fields(h, seed=8, strain=0.1 * eps_f, w=1e-4)
    xc = h.X[:, 0] - h.X[:, 0].mean()
    u[:, 2] += 1.5e-3 * xc ** 2  # curvature 3e-3 / m: up to ~1.2 sigma_f here (E = 1 GPa)
    if rotate:
        R = Rotation.from_rotvec(0.6 * np.array([0.6, -0.8, 0.0])).as_matrix()
        c = h.X.mean(axis=0)
        u = (h.X + u - c) @ R.T + c - h.X
    state0 = np.zeros(h.nb, np.int64)
    state0[np.random.default_rng(8).choice(h.nb, 4, replace=False)] = ref.BROKEN
    t = 0.25
    F, broke = {}, {}
    for on, hh in hosts.items():
        hh.set(u=u, v=v, bond_state=state0, time=t)
        hh.state.bond_break_time.assign(np.full(h.nb, -1.0, np.float32))
        F[on] = hh.bond_forces()
        broke[on] = (state0 == ref.INTACT) & (hh.bond_state == ref.BROKEN)
    assert_forces_close(F[True], F[False], "forces of the call (the cuts act from the next call on)")
    u = h.u
    a, ok = h.ref_lmn(u, state0)
    S = ref.bending_stress(u, h.rest, h.bi, h.bj, state0, a, ok, *h.csr,
                           m.particle_moment_scale.numpy().astype(np.float64), h.area)
    criterion = broke[False]
    assert (criterion & ~broke[True]).sum() == 0, "the crack planes lost a bond the criterion broke"
    sure, maybe = ref.crack_plane_cuts(u, h.rest, h.bi, h.bj, state0, criterion, S, a, m.particle_fix.numpy(),
                                       ice.youngs_modulus, m.tensile_factor * ice.tensile_strength,
                                       m.flexural_factor * ice.flexural_strength, m.crack_plane_cos, margin=1e-3)
    cut = broke[True] & ~criterion
    assert sure.sum() >= 3, f"only {sure.sum()} sure cuts of {criterion.sum()} failures: adjust the fold"
    assert not (sure & ~cut).any(), f"kernel missed crack-plane cuts: {np.flatnonzero(sure & ~cut)}"
    assert not (cut & ~maybe).any(), f"kernel cut bonds off every crack plane: {np.flatnonzero(cut & ~maybe)}"
    bt = h.state.bond_break_time.numpy()
    np.testing.assert_array_equal(bt[broke[True]], np.float32(t))
    np.testing.assert_array_equal(bt[~broke[True]], -1.0)


# ----------------------------------------------------------------------------------------------
# broken bonds: compression + Coulomb friction + slip update; release
# ----------------------------------------------------------------------------------------------
def test_broken_compression_friction(device):
    sim = make_sim(device, "bond.breakable=false", "contact.ice_ice_friction=0.3")
    h = Host(sim)
    mu = sim.model.friction_ice_ice
    rng = np.random.default_rng(5)
    # in-plane compression of ~ 2e-3 (most broken bonds closed, some still open by the jitter)
    u, v = random_fields(h, seed=5, strain=1e-3)
    u[:, :2] -= 5e-4 * (h.X[:, :2] - h.X[:, :2].mean(axis=0))
    state = np.zeros(h.nb, np.int64)
    broken = rng.choice(h.nb, h.nb // 2, replace=False)
    state[broken] = ref.BROKEN
    # previous slip: random 3D (with a normal part to be projected out), from 0.01x to 3x the cap
    L0 = np.linalg.norm(h.rest, axis=1)
    d = h.rest + u[h.bj] - u[h.bi]
    gap = np.maximum(L0 - np.linalg.norm(d, axis=1), 0.0)
    s_cap = mu * gap / 0.8
    dirs = rng.normal(size=(h.nb, 3))
    dirs /= np.linalg.norm(dirs, axis=1)[:, None]
    slip = dirs * (s_cap * np.exp(rng.uniform(np.log(0.01), np.log(3.0), h.nb)))[:, None]
    slip[state != ref.BROKEN] = 0.0
    dt = 2e-4
    h.set(u=u, v=v, bond_state=state, slip=slip)
    slip = h.state.bond_slip.numpy().astype(np.float64)
    F = h.bond_forces(dt)
    u, v = h.u, h.v
    F_fr, s_new = ref.friction_forces(u, v, h.rest, h.bi, h.bj, h.k_b, h.c_b, mu, slip, dt, state)
    # which broken bonds are closed / open and capped: the test must exercise every branch
    closed = (state == ref.BROKEN) & (np.linalg.norm(h.rest + u[h.bj] - u[h.bi], axis=1) < L0)
    opened = (state == ref.BROKEN) & ~closed
    Ft = 0.8 * h.k_b[:, None] * s_new
    capped = closed & np.isclose(np.linalg.norm(Ft, axis=1), mu * h.k_b * (L0 - np.linalg.norm(
        h.rest + u[h.bj] - u[h.bi], axis=1)), rtol=1e-9)
    assert closed.sum() >= 10 and opened.sum() >= 3 and capped.sum() >= 5 and (closed & ~capped).sum() >= 5, (
        closed.sum(), opened.sum(), capped.sum())
    np.testing.assert_array_equal(h.bond_state, state)
    F_ref = h.ref_axial(u, v, np.where(state == ref.INTACT, ref.INTACT, ref.RELEASED)) + F_fr \
        + h.ref_bending(u, v, state)
    assert_forces_close(F, F_ref, "intact + broken (compression + friction)")
    # the slip update (incl. the reset of open contacts and the cap s <- F_t / k_t)
    s_got = h.state.bond_slip.numpy().astype(np.float64)
    assert_slip_close(s_got, s_new, closed, mu, L0)
    np.testing.assert_array_equal(s_got[opened], 0.0)
    # friction alone: no intact bonds, no dashpot, no bending -> the friction oracle alone
    h.model.bond_c = wp.zeros_like(h.model.bond_c)
    h.set(slip=slip, bond_state=np.where(state == ref.BROKEN, ref.BROKEN, ref.RELEASED))
    F_only = h.bond_forces(dt)
    F_fr0, _ = ref.friction_forces(u, v, h.rest, h.bi, h.bj, h.k_b, 0.0, mu, slip, dt, h.bond_state)
    assert_forces_close(F_only, F_fr0, "broken-bond spring + friction")
    # tangential part only: subtract the normal spring (friction_forces(include_normal=False))
    F_t, _ = ref.friction_forces(u, v, h.rest, h.bi, h.bj, h.k_b, 0.0, mu, slip, dt, h.bond_state,
                                 include_normal=False)
    F_n = ref.axial_forces(u, v, h.rest, h.bi, h.bj, h.k_b, 0.0, h.bond_state)
    np.testing.assert_allclose(F_t + F_n, F_fr0, rtol=1e-9, atol=1e-6)


def test_release(device):
    sim = make_sim(device, "bond.breakable=false")
    h = Host(sim)
    u, v = random_fields(h, seed=6, strain=1e-4, w=1e-4)
    offsets, index, bond, _ = h.csr
    # pull one interior particle 0.5 m along +x with all its bonds broken: the bonds pointing away
    # open by more than h = 0.3 m (released), the others close (compression + friction) or open a little
    p = int(np.argmin(np.linalg.norm(h.X[:, :2] - h.X[:, :2].mean(axis=0), axis=1)))
    u[p] += (0.5, 0.05, 0.0)
    state = np.zeros(h.nb, np.int64)
    own = bond[offsets[p]:offsets[p + 1]]
    state[own] = ref.BROKEN
    slip = np.zeros((h.nb, 3))
    slip[own] = 1e-3
    h.set(u=u, v=v, bond_state=state, slip=slip)
    F = h.bond_forces()
    u, v = h.u, h.v
    rel = ref.release_mask(u, h.rest, h.bi, h.bj, state, sim.model.thickness)
    assert 1 <= rel.sum() < len(own)
    new_state = h.bond_state
    np.testing.assert_array_equal(new_state, np.where(rel, ref.RELEASED, state))
    s_got = h.state.bond_slip.numpy()
    np.testing.assert_array_equal(s_got[rel], 0.0)
    F_fr, s_new = ref.friction_forces(u, v, h.rest, h.bi, h.bj, h.k_b, h.c_b, sim.model.friction_ice_ice,
                                      slip, DT, new_state)
    F_ref = h.ref_axial(u, v, np.where(new_state == ref.INTACT, ref.INTACT, ref.RELEASED)) + F_fr \
        + h.ref_bending(u, v, new_state)
    assert_forces_close(F, F_ref, "forces with released bonds")
    # a released record stays released and exerts nothing, even when pushed back into compression
    u2 = u.copy()
    u2[p] = u[p] - (1.0, 0.1, 0.0)
    h.set(u=u2, bond_state=np.full(h.nb, ref.RELEASED))
    h.state.particle_f.zero_()
    eval_bond_forces(h.model, h.state, DT)
    np.testing.assert_array_equal(h.state.particle_f.numpy(), 0.0)
    assert (h.bond_state == ref.RELEASED).all()


# ----------------------------------------------------------------------------------------------
# thesis model
# ----------------------------------------------------------------------------------------------
THESIS = ["bond.model=thesis", "ice.poisson_ratio=0.2"]


@pytest.mark.parametrize("rotate", [False, True], ids=["flat", "rotated"])
def test_thesis_normals_and_forces(device, rotate):
    sim = make_sim(device, *THESIS, "bond.breakable=false")
    h = Host(sim)
    info = sim.model.info["thesis"]
    L0 = np.linalg.norm(h.X[h.bj] - h.X[h.bi], axis=1)
    k_n, k_s = ref.thesis_stiffness(sim.case.ice.youngs_modulus, 0.2, L0,
                                    sim.mesh.particle_area.sum() * sim.case.ice.thickness)
    np.testing.assert_allclose([info["k_n"], info["k_s"]], [k_n, k_s], rtol=1e-9)
    np.testing.assert_allclose(info["delta0"], ref.thesis_delta0_default(sim.case.ice.tensile_strength, L0,
                                                                         sim.case.ice.youngs_modulus), rtol=1e-9)
    np.testing.assert_allclose(h.k_b, k_n, rtol=1e-6)
    u, v = random_fields(h, seed=7, rotation=((1.0, 0.2, 0.3), 0.3) if rotate else None)
    h.set(u=u, v=v)
    a, _ = h.normals()
    u, v = h.u, h.v
    a_ref = ref.thesis_normals(u, h.X, h.tri, *h.ring)
    cos = np.einsum("ij,ij->i", a, a_ref)
    assert cos.min() > 1.0 - 1e-6, f"worst thesis normal angle {np.degrees(np.arccos(min(cos.min(), 1))):.3g} deg"
    F = h.bond_forces()
    F_ref = ref.thesis_forces(u, v, h.rest, h.bi, h.bj, a_ref, k_n, sim.model.thesis_shear_k, h.c_b, h.bond_state)
    assert_forces_close(F, F_ref, "thesis intact bonds")


@pytest.mark.parametrize("varied", [False, True], ids=["uniform", "varied_strength"])
def test_thesis_failure_and_broken(device, varied):
    sim = make_sim(device, *THESIS, "bond.thesis_delta0=2e-3", *([VARIED] if varied else []))
    h = Host(sim)
    m = sim.model
    delta0 = m.info["thesis"]["delta0"]
    assert delta0 == pytest.approx(2e-3)
    if varied:  # each bond's own delta0
        delta0 = delta0 * m.bond_strength.numpy().astype(np.float64)
    u, v = random_fields(h, seed=8, strain=1e-3, w=1e-3)
    u[:, :2] -= 1e-3 * (h.X[:, :2] - h.X[:, :2].mean(axis=0))  # closes most bonds that break
    rng = np.random.default_rng(8)
    state0 = np.zeros(h.nb, np.int64)
    state0[rng.choice(h.nb, 8, replace=False)] = ref.BROKEN
    slip = rng.normal(scale=1e-6, size=(h.nb, 3)) * (state0 == ref.BROKEN)[:, None]
    t = 1.5
    h.set(u=u, v=v, bond_state=state0, slip=slip, time=t)
    slip = h.state.bond_slip.numpy().astype(np.float64)
    F = h.bond_forces()
    u, v = h.u, h.v
    du = np.linalg.norm(u[h.bj] - u[h.bi], axis=1)
    sure = ref.thesis_failure_mask(u, h.bi, h.bj, delta0 * (1 + 1e-4), state0)
    maybe = ref.thesis_failure_mask(u, h.bi, h.bj, delta0 * (1 - 1e-4), state0)
    new_state = h.bond_state
    broke = (state0 == ref.INTACT) & (new_state == ref.BROKEN)
    assert sure.sum() >= 5 and (~maybe & (state0 == 0)).sum() >= 5, (sure.sum(), du.max())
    assert not (broke & ~maybe).any() and not (sure & ~broke).any()
    bt = h.state.bond_break_time.numpy()
    np.testing.assert_array_equal(bt[broke], np.float32(t))
    np.testing.assert_array_equal(bt[~broke], -1.0)
    a_ref = ref.thesis_normals(u, h.X, h.tri, *h.ring)
    F_fr, s_new = ref.friction_forces(u, v, h.rest, h.bi, h.bj, h.k_b, h.c_b, m.friction_ice_ice, slip, DT,
                                      new_state)
    F_ref = ref.thesis_forces(u, v, h.rest, h.bi, h.bj, a_ref, h.k_b, m.thesis_shear_k,
                              h.c_b, new_state) + F_fr
    assert_forces_close(F, F_ref, "thesis: intact + newly/previously broken bonds")
    closed = (new_state == ref.BROKEN) & (np.linalg.norm(h.rest + u[h.bj] - u[h.bi], axis=1)
                                          < np.linalg.norm(h.rest, axis=1))
    assert closed.sum() >= 3
    s_got = h.state.bond_slip.numpy().astype(np.float64)
    assert_slip_close(s_got, s_new, closed, m.friction_ice_ice, np.linalg.norm(h.rest, axis=1))


# ----------------------------------------------------------------------------------------------
# environment
# ----------------------------------------------------------------------------------------------
# The first wave decays from the sheet's most upwind point (the default edge), the second from d.x = 1 m, inside
# the sheet (d.x from -5.2 to 4 m): particles before and past its edge.
WAVES = ["water.waves=[{amplitude=0.3, wavelength=30.0, direction_deg=30.0, phase_deg=40.0, attenuation=0.1}, "
         "{amplitude=0.15, wavelength=12.0, direction_deg=-60.0, attenuation=0.15, ice_edge=1.0}]", "water.depth=4.0",
         "water.wave_ramp_time=1.0"]


@pytest.mark.parametrize("drift", [[], ["water.current=[0.3,-0.2]", "wind={velocity=[12.0,5.0],drag=2e-3}"],
                                   ["water.current=[0.3,-0.2]", "water.turning_angle_deg=-30", "water.latitude_deg=-70"],
                                   ["water.current=[0.3,-0.2]", "wind={velocity=[12.0,5.0],drag=2e-3}", *WAVES]],
                         ids=["still", "current+wind", "coriolis+turning", "waves"])
def test_environment(device, drift):
    sim = make_sim(device, "water.enabled=true", "run.gravity=9.81", "water.level=0.05",
                   "water.skin_drag=0.02", "water.vertical_drag=1.2", "water.heave_damping_ratio=0.3", *drift)
    h = Host(sim)
    m, case = sim.model, sim.case
    hh = m.thickness
    rng = np.random.default_rng(9)
    z0 = m.particle_z0.numpy().astype(np.float64)
    # centre heights from well above the water (V_sub = 0) to fully submerged (V_sub = A h)
    z_target = np.linspace(case.water.level - 1.2 * hh, case.water.level + 1.2 * hh, h.n)
    rng.shuffle(z_target)
    u = np.zeros((h.n, 3))
    u[:, :2] = rng.uniform(-1e-3, 1e-3, (h.n, 2))
    u[:, 2] = z_target - z0
    v = rng.uniform(-0.5, 0.5, (h.n, 3))
    h.set(u=u, v=v, time=0.7)
    h.state.particle_f.zero_()
    eval_environment_forces(m, h.state)
    F = h.state.particle_f.numpy().astype(np.float64)
    u, v = h.u, h.v
    z = z0.astype(np.float32).astype(np.float64) + u[:, 2]
    # The water around each particle: the still level and the current, with the waves' surface and motion
    # (at t = 0.7 s, 0.79 of the way up their ramp).
    level, water_v, slope = np.full(h.n, case.water.level), np.zeros((h.n, 3)), np.zeros((h.n, 2))
    water_v[:, :2] = m.current
    if case.water.waves:
        waves = [w.model_dump() for w in case.water.waves]
        eta, orbital, slope = ref.wave_surface(h.X[:, :2] + u[:, :2], 0.7, waves, case.run.gravity, case.water.depth,
                                               case.water.wave_ramp_time, ice_xy=h.X)
        assert np.abs(eta).max() > 0.1 and np.abs(orbital).max() > 0.3
        level, water_v = level + eta, water_v + orbital
    depth = np.clip(level - (z - 0.5 * hh), 0.0, hh)
    assert (depth == 0).sum() >= 5 and (depth == hh).sum() >= 5 and ((depth > 0) & (depth < hh)).sum() >= 5
    F_ref = ref.environment_forces(z, v, h.mass, h.area, hh, case.water.density, case.run.gravity,
                                   level, case.water.vertical_drag, case.water.skin_drag,
                                   case.water.heave_damping_ratio, wind=m.wind, water_v=water_v, slope=slope,
                                   air_drag=m.air_drag, turning=m.turning_angle, coriolis=m.coriolis)
    crack, outline = ref.cell_face_chords(h.X, h.tri, h.bi, h.bj)  # the outline faces' form drag, C_f = 1
    wind = case.wind or rmib.config.Wind(velocity=(0.0, 0.0), form_drag=0.0)
    F_ref += ref.form_drag_forces(u, v, h.rest, h.bi, h.bj, h.bond_state, crack, outline, z, hh, level,
                                  case.water.density, case.water.form_drag, water_v=water_v, wind=m.wind,
                                  rho_a=wind.air_density, c_fa=wind.form_drag, z0=wind.roughness)
    assert_forces_close(F, F_ref, "environment")
    # the heave dashpot coefficient on the device is the reference one
    np.testing.assert_allclose(
        m.particle_heave_c.numpy(),
        2 * case.water.heave_damping_ratio * np.sqrt(h.mass * case.water.density * case.run.gravity * h.area),
        rtol=1e-6)
    # accumulates into particle_f (does not overwrite)
    eval_environment_forces(m, h.state)
    assert_forces_close(h.state.particle_f.numpy(), 2 * F_ref, "environment accumulated twice")
    # dry sheet: gravity only
    dry = make_sim(device, "run.gravity=9.81")
    hd = Host(dry)
    hd.set(u=u, v=v)
    eval_environment_forces(dry.model, dry.state)
    F_dry = dry.state.particle_f.numpy().astype(np.float64)
    want = np.zeros((hd.n, 3))
    want[:, 2] = -hd.mass * 9.81
    assert_forces_close(F_dry, want, "dry sheet: gravity")
    if m.coriolis:  # its force is ~1e-5 of the weight: checked alone, on a dry sheet without gravity
        still = make_sim(device, *drift)
        hs = Host(still)
        hs.set(u=u, v=v)
        eval_environment_forces(still.model, still.state)
        F_c = ref.environment_forces(z, v, hs.mass, hs.area, hh, case.water.density, 0.0, case.water.level,
                                     0.0, 0.0, 0.0, coriolis=m.coriolis)
        F_c[:, 2] = 0.0
        assert_forces_close(still.state.particle_f.numpy(), F_c, "dry sheet: Coriolis")


# ----------------------------------------------------------------------------------------------
# form drag of the exposed faces
# ----------------------------------------------------------------------------------------------
def test_cell_faces_match_reference(device):
    """The mesh's face vectors on the device (per CSR entry, signed out of the entry's particle) are the
    reference chords; every cell closes."""
    h = Host(make_sim(device))
    m = h.model
    crack, outline = ref.cell_face_chords(h.X, h.tri, h.bi, h.bj)
    offsets, index, bond, sign = h.csr
    face, half = m.neighbor_face.numpy().astype(np.float64), m.neighbor_outline.numpy().astype(np.float64)
    dev_bond = m.neighbor_bond.numpy()
    for e_dev in range(len(dev_bond)):
        b = dev_bond[e_dev]
        owner = int(np.searchsorted(m.neighbor_offsets.numpy(), e_dev, side="right") - 1)
        s = 1.0 if h.bi[b] == owner else -1.0
        np.testing.assert_allclose(face[e_dev, :2], s * crack[b], atol=1e-6)
        np.testing.assert_allclose(half[e_dev, :2], outline[b], atol=1e-6)
    closure = np.zeros((h.n, 2))
    np.add.at(closure, h.bi, crack + outline)
    np.add.at(closure, h.bj, -crack + outline)
    assert np.abs(closure).max() < 1e-12
    assert (np.linalg.norm(outline, axis=1) > 0).sum() == 2 * np.sum(m.particle_on_outline.numpy()) // 2


WIND = ["wind={velocity=[8.0,-5.0],form_drag=0.6,roughness=1e-3}", "ice.snow_thickness=0.02"]


@pytest.mark.parametrize("rotate, extra", [(False, []), (True, []), (False, WIND),
                                           (True, [*WIND, "water.enabled=false"])],
                         ids=["plain", "rotated", "wind", "dry-wind-rotated"])
def test_form_drag(device, rotate, extra):
    """Outline faces, broken and released bonds at every opening (pressed shut, half open, past h),
    a crushed-away particle, depths from dry to submerged, a current; optionally a 0.7 rad turn of the
    sheet about z, which turns every face with it; a wind's on the faces' freeboard (from the whole
    thickness out of the water down to under z0, with snow on it while the top is dry), on a floating and
    on a dry sheet; faces sheltered by the contacts' touches (none, short, and longer than 1: capped)."""
    sim = make_sim(device, "water.enabled=true", "water.form_drag=1.3", "water.current=[0.2,-0.1]", *extra)
    h = Host(sim)
    m = h.model
    rng = np.random.default_rng(21)
    u, v = random_fields(h, seed=22, strain=2e-3, speed=0.6, rotation=((0.0, 0.0, 1.0), 0.7) if rotate else None)
    state = np.zeros(h.nb, np.int64)
    broken = rng.choice(h.nb, size=h.nb // 4, replace=False)
    state[broken[: len(broken) // 2]] = ref.BROKEN
    state[broken[len(broken) // 2:]] = ref.RELEASED
    # open the broken and released bonds by -h/2 .. 1.5 h along their current direction
    hh = m.thickness
    for b in broken:
        d = h.rest[b] + u[h.bj[b]] - u[h.bi[b]]
        u[h.bj[b]] += rng.uniform(-0.5, 1.5) * hh * d / np.linalg.norm(d)
    z0 = m.particle_z0.numpy().astype(np.float64)
    u[:, 2] += rng.uniform(-1.2, 1.2, h.n) * hh
    active = np.ones(h.n, np.int32)
    active[rng.choice(h.n, 3, replace=False)] = 0
    h.set(u=u, v=v, bond_state=state)
    h.state.particle_active.assign(active)
    touch = np.zeros((h.n, 3), np.float32)
    touched = rng.choice(h.n, size=h.n // 2, replace=False)
    angle = rng.uniform(0.0, 2.0 * np.pi, len(touched))
    length = rng.choice([0.4, 1.0, 1.7], len(touched))
    touch[touched, 0], touch[touched, 1] = length * np.cos(angle), length * np.sin(angle)
    h.state.particle_touch.assign(touch)
    h.state.particle_f.zero_()
    eval_form_drag(m, h.state)
    F = h.state.particle_f.numpy().astype(np.float64)
    u, v = h.u, h.v
    z = z0.astype(np.float32).astype(np.float64) + u[:, 2]
    crack, outline = ref.cell_face_chords(h.X, h.tri, h.bi, h.bj)
    wind = sim.case.wind or rmib.config.Wind(velocity=(0.0, 0.0), form_drag=0.0)
    F_ref = ref.form_drag_forces(u, v, h.rest, h.bi, h.bj, state, crack, outline, z, hh, m.water_level,
                                 m.water_density, 1.3, current=m.current, active=active, wind=m.wind,
                                 rho_a=wind.air_density, c_fa=wind.form_drag, z0=wind.roughness,
                                 water=m.water_enabled, snow=sim.case.ice.snow_thickness, touch=touch)
    assert (np.abs(F_ref[:, :2]).sum(axis=1) > 0).sum() >= 20
    assert_forces_close(F, F_ref, "form drag")
    # off: C_f = 0 adds nothing
    off = make_sim(device, "water.enabled=true", "water.form_drag=0")
    Host(off).set(u=u, v=v, bond_state=state)
    off.state.particle_f.zero_()
    eval_form_drag(off.model, off.state)
    assert not off.state.particle_f.numpy().any()


# ----------------------------------------------------------------------------------------------
# a curved rest shape (ice.thickness_variation: each particle floats at its own draft)
# ----------------------------------------------------------------------------------------------
CURVED = ["water.enabled=true", "ice.thickness_variation={cv=0.3, correlation_length=3.0, seed=2}",
          "ice.tensile_strength=1e12", "ice.flexural_strength=1e12"]  # bending stress computed, nothing breaks


def _rotation(axis, angle) -> np.ndarray:
    return Rotation.from_rotvec(angle * np.asarray(axis, float) / np.linalg.norm(axis)).as_matrix()


@pytest.mark.parametrize("turn", ["none", "tilted", "flipped", "broken"])
def test_curved_rest_shape(device, turn):
    """Bending springs and moment virial count the deviations from the rest shape, w - o w0, w0_ij = R_ij . a0_i
    with a0_i the rest plane of i's intact stencil: the kernel's rest normals are the reference's, and forces
    and stress after a random deformation are the reference's on top of: none; a rigid tilt of 0.7 rad; a
    flip by 160 deg about x, turned in 10 deg steps so the kernel tracks the body's side of its +z-oriented
    normals (o = -1 past vertical; the reference takes o from the turned rest up-direction R z); a quarter of
    the bonds released (the kernel refits the rest planes of the stencils they leave). The first normal
    pass fits the rest planes of the whole stencils."""
    sim = make_sim(device, *CURVED)
    h = Host(sim)
    alpha = random_stress_weights(h, 33) if turn in ("tilted", "broken") else None  # both paths of the second pass
    offsets, index, bond, sign = h.csr
    assert np.array_equal(h.model.neighbor_offsets.numpy(), offsets) and np.array_equal(h.model.neighbor_index.numpy(), index)
    intact = np.zeros(h.nb, np.int64)
    a0_ref, _ = ref.lmn_normals(np.zeros((h.n, 3)), h.rest, h.bi, h.bj, intact, *h.csr)
    h.normals()  # the first normal pass fits the rest planes
    np.testing.assert_allclose(h.state.particle_rest_normal.numpy(), a0_ref, atol=1e-6)
    assert np.abs(ref.rest_deviations(h.rest, h.bi, h.bj, intact, *h.csr)).max() > 1e-3  # mm over a 1 m bond

    axis, angle = {"none": ((1, 0, 0), 0.0), "tilted": ((0.3, -1.0, 0.8), 0.7),
                   "flipped": ((1, 0, 0), np.radians(160)), "broken": ((1, 0, 0), 0.0)}[turn]
    c = h.X.mean(axis=0)
    for step in np.linspace(0.0, angle, 17)[1:] if turn == "flipped" else []:  # the kernel tracks the turn
        h.set(u=(h.X - c) @ _rotation(axis, step).T + c - h.X)
        h.normals()
    state0 = np.zeros(h.nb, np.int64)
    if turn == "broken":
        state0[np.random.default_rng(32).choice(h.nb, h.nb // 4, replace=False)] = ref.RELEASED
    R = _rotation(axis, angle)
    u_def, v = random_fields(h, seed=31, strain=1e-3, w=3e-3)
    u = (h.X + u_def - c) @ R.T + c - h.X
    h.set(u=u, v=v @ R.T, bond_state=state0)
    F = h.bond_forces()
    u, v, state = h.u, h.v, h.bond_state
    assert np.array_equal(state, state0)
    w0 = ref.rest_deviations(h.rest, h.bi, h.bj, state, *h.csr)
    up = np.broadcast_to(R @ [0.0, 0.0, 1.0], (h.n, 3))
    F_be = ref.bending_forces(u, v, h.rest, h.bi, h.bj, state, *h.csr, h.k_s, h.c_s, rest_w=w0, up=up)[0]
    F_flat = ref.bending_forces(u, v, h.rest, h.bi, h.bj, state, *h.csr, h.k_s, h.c_s)[0]
    assert np.abs(F_be - F_flat).max() > 0.1 * np.abs(F_be).max()  # the rest shape matters here
    assert_forces_close(F, h.ref_axial(u, v, state) + F_be, f"axial + bending from the rest shape ({turn})",
                        rel_l2=5e-4 if turn != "none" else REL_L2)
    a, ok = h.ref_lmn(u, state)
    a0_now, _ = ref.lmn_normals(np.zeros((h.n, 3)), h.rest, h.bi, h.bj, state, *h.csr)
    np.testing.assert_allclose(h.state.particle_rest_normal.numpy()[ok], a0_now[ok], atol=1e-6)
    if turn == "broken":
        assert np.abs(a0_now - a0_ref)[ok].max() > 1e-3  # the stencils' rest planes did turn
    s_kernel = h.state.particle_normal_sign.numpy()
    np.testing.assert_array_equal(s_kernel[ok], ref.orientation_sign(a, up)[ok])
    assert (s_kernel[ok] == -1).all() if turn == "flipped" else (s_kernel[ok] == 1).all()
    S = ref.bending_stress(u, h.rest, h.bi, h.bj, state, a, ok, *h.csr,
                           h.model.particle_moment_scale.numpy().astype(np.float64), h.area, rest_w=w0, up=up,
                           stress_weight=alpha)
    S_kernel = h.state.particle_stress.numpy().astype(np.float64)[:, SYM6_INDEX]
    same = np.where(np.einsum("nk,nk->n", a, h.state.particle_normal.numpy()) < 0, -1.0, 1.0)
    assert_forces_close((same[:, None, None] * S_kernel).reshape(h.n, 9), S.reshape(h.n, 9),
                        f"bending stress from the rest shape ({turn})", rel_l2=5e-4, atol_frac=5e-4)
