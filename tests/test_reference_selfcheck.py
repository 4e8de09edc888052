"""Self-checks of the numpy reference oracles (tests/reference/forces.py) against docs/model.md.

Fast (< a few seconds): tiny meshes, float64, finite differences and conservation laws.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import Delaunay

try:  # works whether or not tests/ is a package
    from tests.reference import forces as ref
except ImportError:  # pragma: no cover
    from reference import forces as ref


# ----------------------------------------------------------------------------------------------
# fixtures
# ----------------------------------------------------------------------------------------------
def _patch(seed=0, nx=5, ny=4, spacing=1.0, jitter=0.2):
    """Small jittered triangular patch: reference points X (n,3), triangles, bonds (i<j)."""
    rng = np.random.default_rng(seed)
    gx, gy = np.meshgrid(np.arange(nx) * spacing, np.arange(ny) * spacing * np.sqrt(3) / 2)
    gx = gx + 0.5 * spacing * (np.arange(ny)[:, None] % 2)
    pts = np.column_stack([gx.ravel(), gy.ravel()])
    pts = pts + rng.uniform(-jitter, jitter, pts.shape) * spacing
    tri = Delaunay(pts).simplices
    edges = set()
    for t in tri:
        for a, b in ((t[0], t[1]), (t[1], t[2]), (t[2], t[0])):
            edges.add((min(a, b), max(a, b)))
    edges = np.array(sorted(edges), dtype=np.int64)
    X = np.column_stack([pts, np.zeros(len(pts))])
    # store some bonds reversed so that nbr_sign = -1 for row i = bond_i is exercised
    flip = rng.random(len(edges)) < 0.5
    edges[flip] = edges[flip][:, ::-1]
    return X, tri, edges[:, 0].copy(), edges[:, 1].copy()


@pytest.fixture
def mesh():
    X, tri, bi, bj = _patch()
    n, nb = len(X), len(bi)
    rng = np.random.default_rng(1)
    rest = X[bj] - X[bi]
    csr = ref.build_neighbour_csr(bi, bj, n)
    # perturbed (bent, slightly stretched) configuration
    u = np.zeros((n, 3))
    u[:, 2] = 0.1 * rng.standard_normal(n)
    u[:, :2] = 0.02 * rng.standard_normal((n, 2))
    v = rng.standard_normal((n, 3))
    return dict(X=X, tri=tri, bi=bi, bj=bj, n=n, nb=nb, rest=rest, csr=csr, u=u, v=v, rng=rng)


def _fd_grad(fun, u, eps=1e-6):
    g = np.zeros_like(u)
    for p in range(u.shape[0]):
        for k in range(3):
            up, um = u.copy(), u.copy()
            up[p, k] += eps
            um[p, k] -= eps
            g[p, k] = (fun(up) - fun(um)) / (2 * eps)
    return g


# ----------------------------------------------------------------------------------------------
# CSR
# ----------------------------------------------------------------------------------------------
def test_csr_convention(mesh):
    off, idx, bnd, sgn = mesh["csr"]
    bi, bj, rest, u = mesh["bi"], mesh["bj"], mesh["rest"], mesh["u"]
    x = mesh["X"] + u
    assert off[-1] == 2 * mesh["nb"]
    assert np.any(sgn == -1) and np.any(sgn == 1)
    for i in range(mesh["n"]):
        for e in range(off[i], off[i + 1]):
            b, j = bnd[e], idx[e]
            assert {bi[b], bj[b]} == {i, j}
            assert (sgn[e] == 1) == (bi[b] == i)
            d = sgn[e] * (rest[b] + u[bj[b]] - u[bi[b]])
            np.testing.assert_allclose(d, x[j] - x[i], atol=1e-14)


# ----------------------------------------------------------------------------------------------
# axial
# ----------------------------------------------------------------------------------------------
def test_axial_is_gradient_of_spring_energy(mesh):
    rng = mesh["rng"]
    nb = mesh["nb"]
    k_b = rng.uniform(1.0, 3.0, nb)
    state = rng.choice([0, 1, 2], nb, p=[0.6, 0.25, 0.15])
    args = (mesh["rest"], mesh["bi"], mesh["bj"])
    F = ref.axial_forces(mesh["u"], np.zeros_like(mesh["u"]), *args, k_b, 0.0, state)
    g = _fd_grad(lambda uu: ref.axial_energy(uu, *args, k_b, state), mesh["u"])
    np.testing.assert_allclose(F, -g, rtol=0, atol=1e-7 * np.abs(F).max())


def test_axial_broken_compression_only_and_newton3():
    X = np.array([[0.0, 0, 0], [1.0, 0, 0]])
    rest = (X[1] - X[0])[None]
    bi, bj = np.array([0]), np.array([1])
    v = np.array([[0.0, 0, 0], [0.5, 0, 0]])  # separating
    for state in (0, 1, 2):
        for stretch in (+0.1, -0.1):
            u = np.array([[0.0, 0, 0], [stretch, 0, 0]])
            F = ref.axial_forces(u, v, rest, bi, bj, 10.0, 2.0, np.array([state]))
            np.testing.assert_allclose(F.sum(axis=0), 0.0, atol=1e-14)
            if state == 2 or (state == 1 and stretch > 0):
                assert np.all(F == 0.0)
            else:
                # F_i = k (L - L0) e + c (dv.e) e with e = +x
                np.testing.assert_allclose(F[0], [10.0 * stretch + 2.0 * 0.5, 0, 0], atol=1e-14)


# ----------------------------------------------------------------------------------------------
# bending (LMN)
# ----------------------------------------------------------------------------------------------
def _bend_args(mesh, state=None):
    off, idx, bnd, sgn = mesh["csr"]
    if state is None:
        state = np.zeros(mesh["nb"], dtype=np.int64)
    return (mesh["rest"], mesh["bi"], mesh["bj"], state, off, idx, bnd, sgn)


@pytest.mark.parametrize("with_broken", [False, True])
def test_bending_is_gradient_of_energy(mesh, with_broken):
    state = np.zeros(mesh["nb"], dtype=np.int64)
    if with_broken:
        state[mesh["rng"].choice(mesh["nb"], 4, replace=False)] = 1
    args = _bend_args(mesh, state)
    k_s = mesh["rng"].uniform(1.0, 2.0, mesh["n"])
    F, w = ref.bending_forces(mesh["u"], np.zeros_like(mesh["u"]), *args, k_s, 0.0)
    g = _fd_grad(lambda uu: ref.bending_energy(uu, *args, k_s), mesh["u"])
    assert np.abs(F).max() > 1e-3  # non-trivial
    rel = np.linalg.norm(F + g) / np.linalg.norm(F)
    assert rel < 1e-6, rel
    if with_broken:  # the broken bonds really removed stencil entries / changed normals
        F0, _ = ref.bending_forces(mesh["u"], np.zeros_like(mesh["u"]), *_bend_args(mesh), k_s, 0.0)
        assert np.abs(F - F0).max() > 1e-3 * np.abs(F0).max()
    # energy consistent with the returned w
    E = ref.bending_energy(mesh["u"], *args, k_s)
    off = mesh["csr"][0]
    E_w = sum(0.5 * k_s[i] * np.sum(w[off[i]:off[i + 1]] ** 2) for i in range(mesh["n"]))
    np.testing.assert_allclose(E, E_w, rtol=1e-14)


def test_bending_conserves_momentum_and_angular_momentum(mesh):
    args = _bend_args(mesh)
    k_s = mesh["rng"].uniform(1.0, 2.0, mesh["n"])
    F, _ = ref.bending_forces(mesh["u"], np.zeros_like(mesh["u"]), *args, k_s, 0.0)
    x = mesh["X"] + mesh["u"]
    scale = np.abs(F).max()
    np.testing.assert_allclose(F.sum(axis=0), 0.0, atol=1e-13 * scale * mesh["n"])
    torque = np.cross(x, F).sum(axis=0)
    np.testing.assert_allclose(torque, 0.0, atol=1e-13 * scale * mesh["n"] * np.abs(x).max())
    # the dashpot still conserves linear momentum
    Fd, _ = ref.bending_forces(mesh["u"], mesh["v"], *args, k_s, 0.7)
    np.testing.assert_allclose(Fd.sum(axis=0), 0.0, atol=1e-13 * np.abs(Fd).max() * mesh["n"])


def test_bending_flat_and_rigid_motion_give_no_force(mesh):
    args = _bend_args(mesh)
    n = mesh["n"]
    # flat in-plane deformation: a = e_z, w = 0
    u = np.zeros((n, 3))
    u[:, :2] = 0.05 * mesh["rng"].standard_normal((n, 2))
    a, valid = ref.lmn_normals(u, *args)
    assert valid.all()
    np.testing.assert_allclose(a[valid], np.tile([0, 0, 1.0], (valid.sum(), 1)), atol=1e-12)
    F, w = ref.bending_forces(u, np.zeros_like(u), *args, 1.0, 0.0)
    np.testing.assert_allclose(F, 0.0, atol=1e-12)
    # rigid rotation of the flat patch about the x-axis: still no bending force
    th = 0.3
    Rx = np.array([[1, 0, 0], [0, np.cos(th), -np.sin(th)], [0, np.sin(th), np.cos(th)]])
    X = mesh["X"]
    u = X @ Rx.T - X
    F, _ = ref.bending_forces(u, np.zeros_like(u), *args, 1.0, 0.0)
    np.testing.assert_allclose(F, 0.0, atol=1e-12)


def test_lmn_invalid_cases():
    # particle 0 with two collinear neighbours, particle 1/2 with a single neighbour
    X = np.array([[0.0, 0, 0], [1.0, 0, 0], [-1.0, 0, 0]])
    bi, bj = np.array([0, 0]), np.array([1, 2])
    rest = X[bj] - X[bi]
    csr = ref.build_neighbour_csr(bi, bj, 3)
    u = np.zeros((3, 3))
    a, valid = ref.lmn_normals(u, rest, bi, bj, np.zeros(2, int), *csr)
    assert not valid.any() and np.all(a == 0)
    # missing normals carry no bending stress in failure: pure stretch decides
    S = ref.bending_stress(u, rest, bi, bj, np.zeros(2, int), a, valid, *csr, 1.0, 1.0)
    assert not S.any()
    brk = ref.failure_mask(u, rest, bi, bj, np.zeros(2, int), S, np.zeros(3, int), 1.0, 1.0, 1.0, 1.0, 1.0)
    assert not brk.any()


def test_bending_stiffness_regular_lattice():
    # regular triangular lattice interior node: k_s = 8 D / (3 sqrt3 l^2) (physics.md §2.1)
    l = 0.7
    ang = np.arange(6) * np.pi / 3
    X = np.vstack([[0, 0, 0], np.column_stack([l * np.cos(ang), l * np.sin(ang), np.zeros(6)])])
    bi, bj = np.zeros(6, int), np.arange(1, 7)
    rest = X[bj] - X[bi]
    csr = ref.build_neighbour_csr(bi, bj, 7)
    A = np.sqrt(3) / 2 * l**2
    E, h, nu = 1e9, 0.3, 1 / 3
    k_s = ref.bending_stiffness(E, h, nu, A, rest, csr[0], csr[2])
    D = ref.plate_rigidity(E, h, nu)
    np.testing.assert_allclose(k_s[0], 8 * D / (3 * np.sqrt(3) * l**2), rtol=1e-12)


# ----------------------------------------------------------------------------------------------
# failure
# ----------------------------------------------------------------------------------------------
def test_failure_mask_formula(mesh):
    args = _bend_args(mesh)
    u = mesh["u"]
    a, valid = ref.lmn_normals(u, *args)
    rest, bi, bj, n = mesh["rest"], mesh["bi"], mesh["bj"], mesh["n"]
    area = 0.5 + mesh["rng"].random(n)
    scale_m = 1e7 * (1.0 + mesh["rng"].random(n))
    S = ref.bending_stress(u, *args[:4], a, valid, *args[4:], scale_m, area)
    E, st, sf, cT, cF = 1e9, 0.4e6, 0.6e6, 1.3, 0.9
    d = rest + u[bj] - u[bi]
    L, L0 = np.linalg.norm(d, axis=1), np.linalg.norm(rest, axis=1)
    e = d / L[:, None]
    s_b = np.maximum(abs(np.einsum("bk,bkl,bl->b", e, S[bi], e)), abs(np.einsum("bk,bkl,bl->b", e, S[bj], e)))
    meas = E * (L - L0) / L0 / (cT * st) + s_b / (cF * sf)
    # choose the threshold so that roughly half the bonds break
    scale = np.median(meas)
    state = np.zeros(mesh["nb"], int)
    state[:3] = 1
    fix = np.zeros(n, int)
    brk = ref.failure_mask(u, rest, bi, bj, state, S, fix, E, st * scale, sf * scale, cT, cF)
    expect = (meas / scale >= 1.0) & (state == 0)
    np.testing.assert_array_equal(brk, expect)
    assert 0 < brk.sum() < mesh["nb"]
    # the sign of a is free: S flips with it, the failure measure does not
    a2 = a.copy()
    a2[::2] *= -1.0
    S2 = ref.bending_stress(u, *args[:4], a2, valid, *args[4:], scale_m, area)
    np.testing.assert_allclose(S2[::2], -S[::2], rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(S2[1::2], S[1::2], rtol=1e-12, atol=1e-9)
    np.testing.assert_array_equal(brk, ref.failure_mask(u, rest, bi, bj, state, S2, fix, E, st * scale, sf * scale,
                                                        cT, cF))
    # bonds between two fully held particles never break; one held end is not enough
    fix[bi[expect][0]] = 7
    fix[bj[expect][0]] = 7
    brk3 = ref.failure_mask(u, rest, bi, bj, state, S, fix, E, st * scale, sf * scale, cT, cF)
    both = (fix[bi] == 7) & (fix[bj] == 7)
    assert both.sum() == 1
    np.testing.assert_array_equal(brk3, expect & ~both)


def test_bending_stress_regular_lattice():
    """Uniform cylindrical bending z = kappa x^2 / 2 of a regular lattice: the interior stress equals the
    plate's outer-fibre stress 6 M / h^2 with M = D (kappa, nu kappa), nu = 1/3 (the lattice's own nu)."""
    l, kappa, E, h, nu = 0.8, 1e-3, 1e9, 0.3, 1.0 / 3.0
    rows = 9
    pts = np.array([[(c + 0.5 * (r % 2)) * l, r * l * np.sqrt(3) / 2] for r in range(rows) for c in range(rows)])
    tri = Delaunay(pts).simplices
    edges = sorted({(min(a, b), max(a, b)) for t in tri for a, b in ((t[0], t[1]), (t[1], t[2]), (t[2], t[0]))})
    edges = np.array([e for e in edges if abs(np.linalg.norm(pts[e[1]] - pts[e[0]]) - l) < 1e-9])
    bi, bj = edges[:, 0], edges[:, 1]
    n = len(pts)
    X = np.column_stack([pts, np.zeros(n)])
    rest = X[bj] - X[bi]
    csr = ref.build_neighbour_csr(bi, bj, n)
    A = np.sqrt(3) / 2 * l**2  # interior cell
    k_s = ref.bending_stiffness(E, h, nu, A, rest, csr[0], csr[2])
    D = ref.plate_rigidity(E, h, nu)
    u = np.zeros((n, 3))
    u[:, 2] = 0.5 * kappa * (pts[:, 0] - pts[:, 0].mean()) ** 2
    state = np.zeros(len(bi), int)
    a, valid = ref.lmn_normals(u, rest, bi, bj, state, *csr)
    S = ref.bending_stress(u, rest, bi, bj, state, a, valid, *csr, 3.0 * k_s / h**2, A)
    centre = np.argmin(np.linalg.norm(pts - pts.mean(axis=0), axis=1))
    sigma = 6.0 * D * kappa / h**2
    np.testing.assert_allclose([S[centre, 0, 0], S[centre, 1, 1], S[centre, 0, 1]], [sigma, nu * sigma, 0.0],
                               rtol=2e-3, atol=2e-3 * sigma)


# ----------------------------------------------------------------------------------------------
# friction
# ----------------------------------------------------------------------------------------------
def test_friction_cap_and_reset():
    rng = np.random.default_rng(5)
    nb = 40
    n = 2 * nb
    bi, bj = np.arange(0, n, 2), np.arange(1, n, 2)
    rest = rng.standard_normal((nb, 3))
    rest[:, 2] *= 0.1
    u = 0.05 * rng.standard_normal((n, 3))
    v = rng.standard_normal((n, 3)) * 10.0 ** rng.uniform(-4, 0, (n, 1))  # some bonds capped, some not
    s = 1e-5 * rng.standard_normal((nb, 3))
    k_b = rng.uniform(1e3, 1e4, nb)
    mu, dt = 0.05, 1e-2
    state = rng.choice([0, 1, 2], nb, p=[0.1, 0.8, 0.1])
    F, s_new = ref.friction_forces(u, v, rest, bi, bj, k_b, 0.0, mu, s, dt, state, include_normal=False)
    Fn_full, _ = ref.friction_forces(u, v, rest, bi, bj, k_b, 0.0, mu, s, dt, state)
    d = rest + u[bj] - u[bi]
    L, L0 = np.linalg.norm(d, axis=1), np.linalg.norm(rest, axis=1)
    n_capped = n_free = 0
    for b in range(nb):
        Ft = F[bi[b]]
        np.testing.assert_allclose(F[bj[b]], -Ft, atol=0)
        if state[b] != 1:
            assert np.all(Ft == 0) and np.all(s_new[b] == s[b])
            continue
        if L[b] >= L0[b]:
            assert np.all(Ft == 0) and np.all(s_new[b] == 0)
            assert np.all(Fn_full[bi[b]] == 0)
            continue
        e = d[b] / L[b]
        Fn = k_b[b] * (L[b] - L0[b])
        assert abs(np.dot(Ft, e)) <= 1e-12 * np.linalg.norm(Ft) + 1e-300  # tangential
        assert np.linalg.norm(Ft) <= mu * abs(Fn) * (1 + 1e-12)  # Coulomb cap
        np.testing.assert_allclose(s_new[b], Ft / (0.8 * k_b[b]), rtol=1e-12)
        # normal part = k_b (L-L0) e (no dashpot here)
        np.testing.assert_allclose(Fn_full[bi[b]] - Ft, Fn * e, rtol=1e-12, atol=1e-12 * abs(Fn))
        dv = v[bj[b]] - v[bi[b]]
        s_trial = s[b] - np.dot(s[b], e) * e + (dv - np.dot(dv, e) * e) * dt
        if 0.8 * k_b[b] * np.linalg.norm(s_trial) > mu * abs(Fn):
            n_capped += 1
            np.testing.assert_allclose(np.linalg.norm(Ft), mu * abs(Fn), rtol=1e-12)
        else:
            n_free += 1
            np.testing.assert_allclose(Ft, 0.8 * k_b[b] * s_trial, rtol=1e-12)
    assert n_capped > 0 and n_free > 0


def test_release_mask():
    X = np.array([[0.0, 0, 0], [1.0, 0, 0]])
    rest = (X[1] - X[0])[None]
    bi, bj = np.array([0]), np.array([1])
    h = 0.3
    for dx, state, expect in ((0.31, 1, True), (0.29, 1, False), (0.31, 0, False)):
        u = np.array([[0.0, 0, 0], [dx, 0, 0]])
        assert ref.release_mask(u, rest, bi, bj, np.array([state]), h)[0] == expect


# ----------------------------------------------------------------------------------------------
# thesis model
# ----------------------------------------------------------------------------------------------
def test_thesis_normals_and_forces(mesh):
    X, tri, bi, bj, rest, n, nb = (mesh[k] for k in ("X", "tri", "bi", "bj", "rest", "n", "nb"))
    toff, tidx = ref.build_vertex_triangle_csr(tri, n)
    # flat patch -> e_z everywhere, also for clockwise triangles
    a = ref.thesis_normals(np.zeros((n, 3)), X[:, :2], tri[:, ::-1], toff, tidx)
    np.testing.assert_allclose(a, np.tile([0, 0, 1.0], (n, 1)), atol=1e-14)
    # tilted plane z = 0.3 x: normal (-0.3, 0, 1)/|.|
    u = np.zeros((n, 3))
    u[:, 2] = 0.3 * X[:, 0]
    a = ref.thesis_normals(u, X, tri, toff, tidx)
    np.testing.assert_allclose(a, np.tile(np.array([-0.3, 0, 1.0]) / np.hypot(0.3, 1), (n, 1)), atol=1e-12)
    # forces: rigid translation -> 0; single bond split into k_n / k_s parts
    state = np.zeros(nb, int)
    F = ref.thesis_forces(np.tile([0.1, -0.2, 0.3], (n, 1)), np.zeros((n, 3)), rest, bi, bj, a, 5.0, 2.0, 1.0,
                          state)
    np.testing.assert_allclose(F, 0.0, atol=1e-14)
    uu = mesh["u"]
    an = ref.thesis_normals(uu, X, tri, toff, tidx)
    F = ref.thesis_forces(uu, mesh["v"], rest, bi, bj, an, 5.0, 2.0, 0.5, state)
    np.testing.assert_allclose(F.sum(axis=0), 0.0, atol=1e-12 * np.abs(F).max())
    b = 0
    one = np.zeros(nb, int) + 1
    one[b] = 0
    Fb = ref.thesis_forces(uu, np.zeros((n, 3)), rest, bi, bj, an, 5.0, 2.0, 0.0, one)
    abar = an[bi[b]] + an[bj[b]]
    abar /= np.linalg.norm(abar)
    du = uu[bj[b]] - uu[bi[b]]
    us = np.dot(du, abar) * abar
    np.testing.assert_allclose(Fb[bi[b]], 5.0 * (du - us) + 2.0 * us, rtol=1e-12)
    np.testing.assert_allclose(Fb[bj[b]], -Fb[bi[b]], rtol=0)
    # failure
    dnorm = np.linalg.norm(uu[bj] - uu[bi], axis=1)
    delta0 = np.median(dnorm)
    brk = ref.thesis_failure_mask(uu, bi, bj, delta0, one * 0)
    np.testing.assert_array_equal(brk, dnorm > delta0)
    np.testing.assert_array_equal(ref.thesis_failure_mask(uu, bi, bj, delta0, one), (dnorm > delta0) & (one == 0))
    assert not ref.thesis_failure_mask(uu, bi, bj, 0.0, np.ones(nb, int)).any()


def test_thesis_stiffness():
    k_n, k_s = ref.thesis_stiffness(1e9, 0.2, np.ones(10), 5.0)
    alpha = 10 / 5.0
    np.testing.assert_allclose(k_n, 3e9 / (alpha * 0.6))
    np.testing.assert_allclose(k_s, 3 * 0.2 * 1e9 / (alpha * 1.2 * 0.6))
    with pytest.raises(ValueError):
        ref.thesis_stiffness(1e9, 1 / 3, np.ones(10), 5.0)


# ----------------------------------------------------------------------------------------------
# environment
# ----------------------------------------------------------------------------------------------
def test_environment_equilibrium_draft_and_drags():
    rho_i, rho_w, g, h, z_w = 917.0, 1025.0, 9.81, np.array([0.3, 0.5, 1.2]), 0.7
    A = np.array([0.5, 1.0, 2.0])
    m = rho_i * h * A
    draft = rho_i / rho_w * h
    z = z_w - draft + h / 2
    kw = dict(rho_w=rho_w, g=g, z_w=z_w, C_dz=1.0, C_w=0.0055, zeta_h=0.3)
    F = ref.environment_forces(z, np.zeros((3, 3)), m, A, h, **kw)
    np.testing.assert_allclose(F, 0.0, atol=1e-12 * m.max() * g)
    # moving particle at equilibrium draft: only drags + heave dashpot
    v = np.array([[0.3, -0.4, 0.2], [0.0, 0.0, -0.1], [1.0, 0.0, 0.0]])
    F = ref.environment_forces(z, v, m, A, h, **kw)
    vh = np.linalg.norm(v[:, :2], axis=1)
    np.testing.assert_allclose(F[:, :2], -rho_w * 0.0055 * A[:, None] * vh[:, None] * v[:, :2], rtol=1e-12)
    c_h = 2 * 0.3 * np.sqrt(m * rho_w * g * A)
    np.testing.assert_allclose(F[:, 2], -0.5 * rho_w * A * np.abs(v[:, 2]) * v[:, 2] - c_h * v[:, 2],
                               rtol=1e-12, atol=1e-12 * m.max() * g)
    # out of the water: gravity only; fully submerged: full buoyancy
    F = ref.environment_forces(z_w + h, v, m, A, h, **kw)
    np.testing.assert_allclose(F, np.column_stack([np.zeros((3, 2)), -m * g]), rtol=1e-14)
    F = ref.environment_forces(z_w - 2 * h, np.zeros((3, 3)), m, A, h, **kw)
    np.testing.assert_allclose(F[:, 2], -m * g + rho_w * g * A * h, rtol=1e-12)
