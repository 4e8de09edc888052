"""Physics checks of the linear stiffness/strength calibration (physics.md sections 1 and 2).

Meshes: 60 x 30 m at 0.82 m (the physics.md section 1.2 set-up) as a regular lattice, a Triangle
q30 CDT with 30 Lloyd iterations and the raw q30 CDT. E = 1 GPa, h = 0.3 m.
"""

from __future__ import annotations

import json
import types

import numpy as np
import pytest
import scipy.sparse.linalg as spla
from scipy.optimize import minimize_scalar
from scipy.special import kei

from rmib import calibration as cal_mod
from rmib.calibration import (
    Calibration,
    Material,
    axial_stiffness,
    bending_stiffness,
    bending_stiffness_matrix,
    calibrate,
    floating_plate_deflection,
    inplane_stiffness_matrix,
)
from rmib.mesh import generate_mesh, rectangle_outline, regular_triangular_lattice
from rmib.validation.plates import even_fit, floating_strip_band_load

E, H = 1e9, 0.3
ICE = Material(youngs_modulus=E, poisson_ratio=0.33, thickness=H, tensile_strength=0.5e6, flexural_strength=0.5e6)
ICE3 = Material(youngs_modulus=E, poisson_ratio=1.0 / 3.0, thickness=H, tensile_strength=0.5e6,
                flexural_strength=0.5e6)
W, HT, SPACING = 60.0, 30.0, 0.82


@pytest.fixture(scope="module")
def lattice():
    return regular_triangular_lattice(W, HT, SPACING)


@pytest.fixture(scope="module")
def lloyd():
    return generate_mesh(rectangle_outline(W, HT), SPACING, lloyd_iterations=30)


@pytest.fixture(scope="module")
def raw_q30():
    return generate_mesh(rectangle_outline(W, HT), SPACING, lloyd_iterations=0)


def _cal(mesh, material=ICE):
    return calibrate(mesh, material, use_cache=False)


def _interior_window(mesh, margin):
    """Nodes farther than `margin` [m] from the rectangle's edges."""
    x, y = mesh.points.T
    x0, y0 = mesh.points.min(axis=0)
    x1, y1 = mesh.points.max(axis=0)
    return (x > x0 + margin) & (x < x1 - margin) & (y > y0 + margin) & (y < y1 - margin)


def _window_energy_density(mesh, material, z, win):
    """Bending energy per area [N m / m^2] of the LMN springs of the window nodes for the field z,
    from the public matrix with k_s set to 0 outside the window (no private helpers)."""
    k_s = bending_stiffness(mesh, material) * win
    K = bending_stiffness_matrix(mesh, k_s)
    return 0.5 * z @ (K @ z) / mesh.particle_area[win].sum()


# ---------------------------------------------------------------------------------------------
# Stiffness rules and matrices


def test_lattice_axial_stiffness_is_sqrt3_over_2_Eh(lattice):
    # Area-local rule on an equilateral lattice: E h (2 * sqrt(3)/4 L^2) / L^2 = (sqrt(3)/2) E h.
    k = axial_stiffness(lattice, ICE3)
    interior = ~lattice.bond_is_boundary
    np.testing.assert_allclose(k[interior], np.sqrt(3) / 2 * E * H, rtol=1e-12)
    np.testing.assert_allclose(k[~interior], np.sqrt(3) / 4 * E * H, rtol=1e-12)  # one triangle
    assert np.sqrt(3) / 2 * E * H == pytest.approx(2.60e8, rel=1e-3)  # physics.md 1.1


def test_lattice_bending_stiffness_value(lattice):
    # physics.md 2.1: regular lattice k_s = 8 D / (3 sqrt(3) l^2) for an interior node.
    k_s = bending_stiffness(lattice, ICE)
    inner = ~lattice.node_is_boundary
    np.testing.assert_allclose(k_s[inner], 8 * ICE.flexural_rigidity / (3 * np.sqrt(3) * SPACING**2), rtol=1e-9)


def test_inplane_matrix_rigid_modes_and_symmetry(lloyd):
    K = inplane_stiffness_matrix(lloyd, axial_stiffness(lloyd, ICE))
    assert abs(K - K.T).max() <= 1e-9 * abs(K).max()
    x, y = (lloyd.points - lloyd.points.mean(axis=0)).T
    for u in (np.stack([np.ones_like(x), 0 * x], 1), np.stack([0 * x, np.ones_like(x)], 1),
              np.stack([-y, x], 1)):  # translations and the infinitesimal rotation
        u = u.ravel()
        assert np.abs(K @ u).max() <= 1e-11 * abs(K).max() * np.abs(u).max()


def test_bending_rigid_tilt_has_zero_energy(raw_q30):
    K = bending_stiffness_matrix(raw_q30, bending_stiffness(raw_q30, ICE))
    assert abs(K - K.T).max() <= 1e-10 * abs(K).max()
    x, y = (raw_q30.points - raw_q30.points.mean(axis=0)).T
    Kabs = abs(K)
    r2 = x**2 + y**2
    op = cal_mod._bending_operator(raw_q30)
    k_e = bending_stiffness(raw_q30, ICE)[op.owner]

    def energy(z):
        return 0.5 * np.sum(k_e * (op.B @ z) ** 2)

    for z in (0.3 * x - 0.7 * y + 2.0, x, y):
        # (a) relative to the sum of absolute terms: measures cancellation, scale-free
        assert abs(z @ (K @ z)) / (np.abs(z) @ (Kabs @ np.abs(z))) < 1e-12
        # (b) E = 1/2 sum_i k_s,i |w_i|^2 from the deviations w = B z themselves (z^T K z loses
        # ~1e-5 of a paraboloid's energy to cancellation), relative to a same-amplitude paraboloid
        zp = np.abs(z).max() * r2 / r2.max()
        assert energy(z) / energy(zp) < 1e-12


def test_bending_paraboloid_energy_on_lattice(lattice):
    # z = kappa (x^2 + y^2)/2 on the lattice, unrelaxed: continuum W = D kappa^2 (1 + nu).
    # The lattice has bending Poisson ratio 1/3, so for nu = 0.33 it is off by 0.25 % only.
    kappa = 1e-3
    x, y = (lattice.points - lattice.points.mean(axis=0)).T
    z = 0.5 * kappa * (x**2 + y**2)
    win = _interior_window(lattice, 2 * SPACING)
    w_lat = _window_energy_density(lattice, ICE, z, win)
    w_cont = ICE.flexural_rigidity * kappa**2 * (1 + ICE.poisson_ratio)
    assert w_lat / w_cont == pytest.approx(1.0, abs=0.02)


# ---------------------------------------------------------------------------------------------
# Calibration on the three mesh types (physics.md 1.2 table and 2.1)


def test_regular_lattice_calibration(lattice):
    c = _cal(lattice, ICE3)
    # physics.md: 0.996 / 0.335 from a finite free-edge tension test; the interior window of the
    # lattice is exactly affine, so we get 1 and 1/3 (to rounding).
    assert c.youngs_modulus_raw / E == pytest.approx(1.0, abs=0.01)
    assert c.poisson_ratio_raw == pytest.approx(1 / 3, abs=0.01)
    # physics.md 2.1: D_eff/D = 0.99 (floating plate); exact quadratic is an equilibrium here.
    assert c.flexural_rigidity_raw / ICE3.flexural_rigidity == pytest.approx(0.99, abs=0.03)
    assert c.bending_poisson_ratio_raw == pytest.approx(1 / 3, abs=0.01)
    assert c.tensile_factor == pytest.approx(1.0, abs=0.03)
    assert c.flexural_factor == pytest.approx(1.0, abs=0.03)


def test_lloyd_mesh_calibration(lloyd):
    c = _cal(lloyd)
    assert 0.95 <= c.youngs_modulus_raw / E <= 1.02  # physics.md: 0.987
    assert 0.32 <= c.poisson_ratio_raw <= 0.35  # physics.md: 0.338
    # physics.md 2.1: 0.96 (floating plate, Lloyd); we measure 0.949 with imposed curvature.
    assert 0.92 <= c.flexural_rigidity_raw / ICE.flexural_rigidity <= 0.99
    # physics.md 3.2: max/affine bond strain under uniaxial stress 1.15 (Lloyd), p99 1.05-1.10
    assert 1.05 <= c.tensile_factor <= 1.3
    assert 1.0 <= c.tensile_factor_p99 <= 1.12
    assert c.flexural_factor >= 1.0


def test_raw_q30_calibration(raw_q30):
    c = _cal(raw_q30)
    assert 0.88 <= c.youngs_modulus_raw / E <= 0.96  # physics.md: 0.925
    assert 0.32 <= c.poisson_ratio_raw <= 0.36  # physics.md: 0.339
    # physics.md: 0.78 (floating-plate fit) and 0.85-0.88 (imposed curvature). The imposed-curvature
    # numbers there are UNRELAXED energies (see the next test: we reproduce 0.85 without relaxing);
    # the relaxed solve measured here gives 0.785, in line with the floating-plate 0.78 (0.76-0.79
    # over l_c). Band 0.74-0.84: +-0.05 around both relaxed values, and it excludes the unrelaxed 0.85.
    assert 0.74 <= c.flexural_rigidity_raw / ICE.flexural_rigidity <= 0.84
    assert c.tensile_factor > 1.1  # physics.md 3.2: 1.28
    assert c.flexural_factor > c.flexural_factor_p99 >= 1.0


def test_raw_q30_unrelaxed_curvature_energy_matches_physics_md(raw_q30):
    # Imposed quadratic fields evaluated without relaxation: physics.md reports 0.88/0.85/0.86
    # (cylindrical / spherical / twist, LSQ normal) for its q30 CDT.
    D, nu = ICE.flexural_rigidity, ICE.poisson_ratio
    x, y = (raw_q30.points - raw_q30.points.mean(axis=0)).T
    win = _interior_window(raw_q30, 3 * SPACING)
    cases = {  # field, continuum W for kappa = 1
        "cylindrical": (0.5 * x**2, 0.5 * D),
        "spherical": (0.5 * (x**2 + y**2), D * (1 + nu)),
        "twist": (x * y, D * (1 - nu)),
    }
    for name, (z, w_cont) in cases.items():
        ratio = _window_energy_density(raw_q30, ICE, z, win) / w_cont
        assert 0.80 <= ratio <= 0.90, name


def test_factors_applied_hit_targets(lloyd, raw_q30):
    for mesh in (lloyd, raw_q30):
        c = _cal(mesh)
        assert c.stiffness_factor == pytest.approx(E / c.youngs_modulus_raw, rel=1e-12)
        assert c.bending_factor == pytest.approx(ICE.flexural_rigidity / c.flexural_rigidity_raw, rel=1e-12)
        assert c.youngs_modulus == pytest.approx(E, rel=1e-6)
        assert c.flexural_rigidity == pytest.approx(ICE.flexural_rigidity, rel=1e-6)
        # A uniform scale cannot move nu: the corrected nu is the mesh's own (0.335-0.345 vs 0.33).
        assert c.poisson_ratio == pytest.approx(c.poisson_ratio_raw, abs=1e-9)
        assert c.poisson_ratio == pytest.approx(ICE.poisson_ratio, abs=0.015)


def test_free_edge_tension_test_agrees_with_window_measurement(lloyd):
    # physics.md T1, independent of the window/virial method: u_x = 0 on the left edge,
    # u_x = eps W on the right edge, u_y free, one corner pinned; E_eff = F_x / (H h eps).
    c = _cal(lloyd)
    eps = 1e-4
    x, y = lloyd.points.T
    left, right = x < 1e-6, x > W - 1e-6
    k = c.stiffness_factor * axial_stiffness(lloyd, ICE)
    K = inplane_stiffness_matrix(lloyd, k).tocsr()
    n = len(x)
    fixed = np.zeros(2 * n, dtype=bool)
    fixed[2 * np.flatnonzero(left | right)] = True
    corner = np.flatnonzero(left)[np.argmin(y[left])]
    fixed[2 * corner + 1] = True
    u = np.zeros(2 * n)
    u[2 * np.flatnonzero(right)] = eps * W
    free = ~fixed
    u[free] = spla.spsolve(K[free][:, free].tocsc(), -K[free][:, fixed] @ u[fixed])
    f = K @ u
    e_eff = f[2 * np.flatnonzero(right)].sum() / (HT * H * eps)
    mid = (x > W / 3) & (x < 2 * W / 3)
    nu_eff = -np.polyfit(y[mid], u[2 * np.flatnonzero(mid) + 1], 1)[0] / eps
    assert e_eff / E == pytest.approx(1.0, abs=0.02)  # physics.md T1: 1.00 +- 0.02 GPa
    assert nu_eff == pytest.approx(0.33, abs=0.015)


@pytest.mark.parametrize("size,spacing", [((10.0, 2.0), 0.25), ((20.0, 5.0), 0.5)])
def test_calibrates_strip_and_bar(size, spacing):
    mesh = generate_mesh(rectangle_outline(*size), spacing, lloyd_iterations=20)
    c = _cal(mesh)
    assert 0.93 <= c.youngs_modulus_raw / E <= 1.03
    assert 0.88 <= c.flexural_rigidity_raw / ICE.flexural_rigidity <= 1.02
    assert c.youngs_modulus == pytest.approx(E, rel=1e-6)
    assert c.flexural_rigidity == pytest.approx(ICE.flexural_rigidity, rel=1e-6)
    assert c.tensile_factor >= 1.0 and c.flexural_factor >= 1.0


# ---------------------------------------------------------------------------------------------
# Cache


def test_cache_roundtrip_and_hit(lloyd, tmp_path, monkeypatch):
    c1 = calibrate(lloyd, ICE, cache_dir=tmp_path)
    files = list(tmp_path.glob("*.json"))
    assert len(files) == 1 and not list(tmp_path.glob("*.tmp"))
    payload = json.loads(files[0].read_text())
    assert payload["version"] == cal_mod.CALIBRATION_VERSION

    def boom(*args, **kwargs):
        raise AssertionError("cache miss: _measure was called")

    monkeypatch.setattr(cal_mod, "_measure", boom)
    c2 = calibrate(lloyd, ICE, cache_dir=tmp_path)
    assert c2 == c1
    np.testing.assert_array_equal(c2.stencil_weights, c1.stencil_weights)
    assert Calibration.from_dict(c1.as_dict()) == c1
    # weights lost or torn: the entry is recomputed, not used without them
    files[0].with_suffix(".weights.npy").write_bytes(b"torn")
    with pytest.raises(AssertionError, match="cache miss"):
        calibrate(lloyd, ICE, cache_dir=tmp_path)
    # another material is another key -> miss
    with pytest.raises(AssertionError, match="cache miss"):
        calibrate(lloyd, ICE3, cache_dir=tmp_path)
    # default folder from the environment
    monkeypatch.setenv("RMIB_CACHE_DIR", str(tmp_path / "env"))
    with pytest.raises(AssertionError, match="cache miss"):
        calibrate(lloyd, ICE)


def test_corrupt_cache_entry_is_recomputed(lattice, tmp_path):
    key = cal_mod.calibration_key(lattice, ICE)
    (tmp_path / f"{key}.json").write_text("{not json")
    c = calibrate(lattice, ICE, cache_dir=tmp_path)
    assert json.loads((tmp_path / f"{key}.json").read_text())["calibration"] == c.as_dict()


# ---------------------------------------------------------------------------------------------
# T2: floating point load (physics.md 2.3)


def test_floating_plate_kei_fit():
    rho_w, g, P = 1025.0, 9.81, 10e3
    mesh = generate_mesh(rectangle_outline(70.0, 70.0, origin=(-35.0, -35.0)), 1.0, lloyd_iterations=20)
    c = _cal(mesh)
    r_node = np.hypot(*mesh.points.T)
    loaded = r_node < 2.0
    z = floating_plate_deflection(mesh, ICE, rho_w, g, loaded, P, c)
    w = -z  # downward deflection [m]
    # kei superposition over the loaded nodes with the same area-weighted split
    p_k = P * mesh.particle_area[loaded] / mesh.particle_area[loaded].sum()
    fit = (r_node >= 3.0) & (r_node <= 16.0)
    dist = np.linalg.norm(mesh.points[fit, None, :] - mesh.points[None, loaded, :], axis=2)

    def model(d):
        lc = (d / (rho_w * g)) ** 0.25
        return (p_k * lc**2 / (2 * np.pi * d) * -kei(dist / lc)).sum(axis=1)

    res = minimize_scalar(lambda d: np.sum((model(d) - w[fit]) ** 2), bounds=(1e6, 5e6), method="bounded")
    D = ICE.flexural_rigidity
    assert res.x / D == pytest.approx(1.0, abs=0.04)  # physics.md T2: D_eff = 2.53e6 +- 4 %
    # profile within 3 % of the target-D kei superposition (relative to the centre deflection)
    assert np.abs(model(D) - w[fit]).max() / w.max() < 0.03
    assert w.max() == pytest.approx(7.15e-3, abs=0.15e-3)  # physics.md: 7.1-7.2 mm for the patch
    # uncalibrated raw-factor plate is softer (D_eff < D)
    w_raw = -floating_plate_deflection(mesh, ICE, rho_w, g, loaded, P, None)
    assert w_raw.max() > w.max()


# ---------------------------------------------------------------------------------------------
# Failure measure: free-edge moment scale and the bending-stress concentration factor


def test_free_edge_moment_scale_regular_edge(lattice):
    """Straight lattice edge (stencil: two edge bonds and two bonds into the sheet): the tangent plane
    absorbs the normal curvature, only the edge bonds carry w = kappa l^2 / 2, so M_tt = k_s l^4 / (2 A)
    = (4/3) D and s = D (1 - nu^2) / M_tt = 0.75 (1 - nu^2). Interior particles keep s = 1."""
    k_s = bending_stiffness(lattice, ICE)
    s = cal_mod.free_edge_moment_scale(lattice, k_s, ICE)
    assert (s[~lattice.node_is_boundary] == 1.0).all()
    off, nbr, bnd = lattice.neighbor_offsets, lattice.neighbor_index, lattice.neighbor_bond
    straight = []
    for i in np.flatnonzero(lattice.node_is_boundary):
        edge = [nbr[e] for e in range(off[i], off[i + 1]) if lattice.bond_is_boundary[bnd[e]]]
        if off[i + 1] - off[i] == 4 and len(edge) == 2:
            a, b = lattice.points[edge[0]] - lattice.points[i], lattice.points[edge[1]] - lattice.points[i]
            if abs(a @ b + np.linalg.norm(a) * np.linalg.norm(b)) < 1e-9:  # collinear, opposite
                straight.append(i)
    assert len(straight) > 20
    np.testing.assert_allclose(s[straight], 0.75 * (1 - ICE.poisson_ratio**2), rtol=1e-9)


def test_flexural_factor_median_near_one(lloyd, raw_q30):
    """Unweighted, the median stencil reads the plate stress (~1) and the tail (p99, max) is the
    weakest-link spread of the stencils; the model's c_F is the median of the weighted reading, which
    samples the stress at the bond angles (a regular lattice's 0.92, see the next tests)."""
    for mesh, hi in ((lloyd, 1.04), (raw_q30, 1.08)):
        c = _cal(mesh)
        assert 0.96 <= c.flexural_factor_median_unweighted <= hi
        assert c.flexural_factor_unweighted >= c.flexural_factor_p99_unweighted >= c.flexural_factor_median_unweighted
        assert 0.90 <= c.flexural_factor_median <= 0.99


def _stencil_spread(c):
    return c.flexural_factor / c.flexural_factor_median, c.flexural_factor_p99 / c.flexural_factor_median


def test_stencil_weights_even_out_uniform_bending(lloyd, raw_q30):
    """With the stencil weights every interior stencil reads the plate stress of the three bending specimens
    they are fitted to: the worst bond over the median stencil (the first failure in a uniform bending field)
    drops from 1.34 to 1.07 on the Lloyd mesh and from 1.54 to 1.13 on the raw CDT (measured); the weights
    stay in their box and are 1 within a bond of the outline (the specimens clamp those two rings)."""
    for mesh, (worst, p99), raw_worst in ((lloyd, (1.10, 1.05), 1.30), (raw_q30, (1.17, 1.10), 1.45)):
        c = _cal(mesh)
        spread, spread99 = _stencil_spread(c)
        assert spread <= worst and spread99 <= p99
        assert c.flexural_factor_unweighted / c.flexural_factor_median_unweighted >= raw_worst
        alpha = c.stencil_weights
        lo, hi = cal_mod.STENCIL_WEIGHT_BOUNDS
        assert alpha.shape == mesh.neighbor_index.shape and alpha.min() >= lo and alpha.max() <= hi
        owner = np.repeat(np.arange(len(mesh.points)), np.diff(mesh.neighbor_offsets))
        near = cal_mod.graph_hops(mesh, mesh.node_is_boundary, 1) <= 1
        assert (alpha[near[owner]] == 1.0).all() and (alpha[~near[owner]] != 1.0).mean() > 0.5
        assert alpha.std() > 0.1 and 0.0 < c.stencil_weight_bound_fraction < 0.6


def test_stencil_weights_are_one_on_a_regular_lattice(lattice):
    """A regular lattice's interior stencils already read the plate stress exactly: nothing to weigh."""
    c = _cal(lattice)
    np.testing.assert_allclose(c.stencil_weights, 1.0, atol=3e-3)
    assert c.flexural_factor == pytest.approx(c.flexural_factor_unweighted, abs=3e-3)


def test_stencil_weights_hold_for_a_load_they_were_not_fitted_to(lloyd):
    """Held out: a clamped strip of the Lloyd mesh loaded by q = D k^4 cos(k x) (lambda = 30 m), whose plate
    solution is w = cos(k x): moment, shear force and load vary along x, none of which the uniform specimens
    had. Near the crests (|cos kx| > 0.8) the most loaded bond of each window stencil over the local plate
    stress 6 D k^2 |w| / h^2: max / median 1.27 unweighted, 1.15 weighted (measured; the lattice's own
    solution deviates 3 % from cos(kx), part of what remains)."""
    c = _cal(lloyd)
    op = cal_mod._bending_operator(lloyd)
    k_s = c.bending_factor * bending_stiffness(lloyd, ICE)
    D, h = ICE.flexural_rigidity, ICE.thickness
    bnd = lloyd.node_is_boundary
    fixed = cal_mod.graph_hops(lloyd, bnd, 1) <= 1
    x = lloyd.points[:, 0] - lloyd.points[:, 0].mean()
    k = 2.0 * np.pi / 30.0
    w_exact = 1e-3 * np.cos(k * x)
    K = bending_stiffness_matrix(lloyd, k_s).tocsc()
    free = ~fixed
    z = w_exact.copy()
    z[free] = spla.spsolve(K[free][:, free], D * k**4 * (w_exact * lloyd.particle_area)[free]
                           - K[free][:, fixed] @ w_exact[fixed])
    assert np.abs(z - w_exact)[free].max() < 0.05e-3
    scale = cal_mod.free_edge_moment_scale(lloyd, k_s, ICE)
    win = _interior_window(lloyd, 3.0)
    crest = win & (np.abs(np.cos(k * x)) > 0.8)
    plate = 6.0 * D * k**2 * np.abs(w_exact) / h**2  # |M_xx| > |M_yy| = nu |M_xx|

    def spread(weights):
        sigma = cal_mod.bending_stress(lloyd, op, k_s, op.B @ z, h, scale, weights)
        node = np.zeros(len(x))
        np.maximum.at(node, lloyd.bonds[:, 0], sigma)
        np.maximum.at(node, lloyd.bonds[:, 1], sigma)
        ratio = node[crest] / plate[crest]
        return ratio.max() / np.median(ratio)

    raw, weighted = spread(None), spread(c.stencil_weights[op.edge])
    assert raw >= 1.22 and weighted <= 1.20 and weighted < raw - 0.07


def test_stencil_weights_at_a_crack():
    """A stencil split by a crack keeps the weights of its whole stencil. Held out: a 12 m zig-zag crack (the
    bonds crossing x = 0.1 m, |y| < 6 m) through a 30 x 20 m Lloyd mesh at 0.5 m, the clamped outline driven
    in the free-edge mode kappa = y y^T - nu x x^T (M_xx = 0: the crack faces are free, the plate field is
    uniform). The most loaded bond beside the crack over the plate stress 6 D (1 - nu^2) / h^2: max 0.98, p90
    0.89 unweighted, 1.04 and 0.94 weighted; away from it 1.21 and 0.98 unweighted, 1.03 and 0.97 weighted
    (measured). The one-sided stencils at a crack keep their whole cell's area, so unweighted they read low,
    not high as the outline's half cells did before s_i."""
    mesh = generate_mesh(rectangle_outline(30.0, 20.0), 0.5, lloyd_iterations=30)
    c = _cal(mesh)
    nu, D, h = ICE.poisson_ratio, ICE.flexural_rigidity, ICE.thickness
    pts = mesh.points - mesh.points.mean(axis=0)
    x, y = pts.T
    a, b = pts[mesh.bonds[:, 0]], pts[mesh.bonds[:, 1]]
    mid = 0.5 * (a + b)
    cut = ((a[:, 0] - 0.1) * (b[:, 0] - 0.1) < 0) & (np.abs(mid[:, 1]) < 6.0)
    n = len(pts)
    owner = np.repeat(np.arange(n), np.diff(mesh.neighbor_offsets))
    keep = ~cut[mesh.neighbor_bond]
    cracked = types.SimpleNamespace(
        points=mesh.points, neighbor_index=mesh.neighbor_index[keep], neighbor_bond=mesh.neighbor_bond[keep],
        neighbor_offsets=np.concatenate([[0], np.cumsum(np.bincount(owner[keep], minlength=n))]),
        node_is_boundary=mesh.node_is_boundary, particle_area=mesh.particle_area, bonds=mesh.bonds)
    op = cal_mod._bending_operator(cracked)
    k_s = c.bending_factor * bending_stiffness(mesh, ICE)  # the springs keep their setup stiffness
    fixed = cal_mod.graph_hops(mesh, mesh.node_is_boundary, 1) <= 1
    z_far = 0.5 * (y**2 - nu * x**2)
    z, _ = cal_mod._solve_dirichlet(bending_stiffness_matrix(cracked, k_s, _op=op), fixed, z_far[fixed][:, None])
    scale = cal_mod.free_edge_moment_scale(mesh, k_s, ICE)
    plate = 6.0 * D * (1.0 - nu**2) / h**2
    faces = np.unique(mesh.bonds[cut].ravel())
    near = ~cut & np.isin(mesh.bonds, faces).any(axis=1) & (np.abs(mid[:, 1]) < 5.0)
    far = ~cut & (np.abs(mid[:, 0]) > 4.0) & (np.abs(mid[:, 0]) < 10.0) & (np.abs(mid[:, 1]) < 5.0)

    def reading(weights):  # the most loaded bonds near and far from the crack / plate stress
        sigma = cal_mod.bending_stress(cracked, op, k_s, op.B @ z[:, 0], h, scale, weights) / plate
        return [(sigma[sel].max(), np.percentile(sigma[sel], 90)) for sel in (near, far)]

    (raw_near, raw_far), (w_near, w_far) = reading(None), reading(c.stencil_weights[keep][op.edge])
    assert near.sum() > 60 and far.sum() > 300
    assert raw_far[0] >= 1.15 and w_far[0] <= 1.08  # the weights take out the far field's worst stencil
    assert w_near[0] <= 1.10 and 0.88 <= w_near[1] <= 1.02  # and keep the crack's stencils near the plate stress
    assert raw_near[1] <= 0.95  # unweighted they read low there


def test_held_particles_and_their_neighbours_read_unweighted():
    """The model takes the calibration's weights, except where a hold fixes z: a held particle and its
    neighbours read the clamp's kinematics, not the specimens' uniform field (T5's crack then starts at the
    root again: docs/validation.md)."""
    from rmib import Simulation, load_case

    sim = Simulation(load_case(None, {"mesh.width": 12, "mesh.height": 8, "mesh.origin": [0, 0], "mesh.refine": [],
                                      "mesh.spacing": 0.7, "load": [],
                                      "hold": [{"shape": "box", "min": [-1, -1], "max": [1.0, 9]}]}), device="cpu")
    mesh, m = sim.mesh, sim.model
    alpha = m.neighbor_stress_weight.numpy().astype(np.float64)
    cal = calibrate(mesh, Material(youngs_modulus=sim.case.ice.youngs_modulus, poisson_ratio=sim.case.ice.poisson_ratio,
                                   thickness=sim.case.ice.thickness, tensile_strength=sim.case.ice.tensile_strength,
                                   flexural_strength=sim.case.ice.flexural_strength))
    fitted = cal.stencil_weights
    rows = np.repeat(np.arange(len(mesh.points)), np.diff(mesh.neighbor_offsets))
    held = (m.particle_fix.numpy() & 4) != 0
    near = held.copy()
    near[rows[held[mesh.neighbor_index]]] = True  # a held particle's neighbours: the rows of entries naming it
    assert held.sum() > 5 and (~near).sum() > 50
    assert (alpha[near[rows]] == 1.0).all()
    np.testing.assert_allclose(alpha[~near[rows]], fitted[~near[rows]], rtol=1e-7)
    assert (fitted[near[rows]] != 1.0).any()  # the hold did take weights away
    # The outline bonds' flexural factor likewise: a bond touching the clamp's stencils takes c_F.
    scale = m.bond_flexural_scale.numpy().astype(np.float64)
    c_F = m.flexural_factor
    clamp = near[mesh.bonds[:, 0]] | near[mesh.bonds[:, 1]]
    outline = mesh.bond_is_boundary
    assert (scale[clamp | ~outline] == 1.0).all() and (outline & clamp).any()
    np.testing.assert_allclose(scale[outline & ~clamp], cal.edge_flexural_factor / c_F, rtol=1e-6)
    assert cal.edge_flexural_factor / c_F > 1.02
    assert m.info["factors"]["edge_flexural_factor"] == pytest.approx(cal.edge_flexural_factor, rel=1e-9)


def test_floating_strip_with_free_edges_deflects_as_the_plate_strip():
    """The linear static floating strip (56 x 16 m, Lloyd, 0.5 m; `floating_plate_deflection`, free edges) under
    a band load across its width against the plate strip on a Winkler foundation (Levy's solution, T5d's
    reference, `validation.plates`), at the band's effective half-width (the loaded cells' area / 2 W):
    deflection under the band at the centre line 1.019 x, at the free edges 0.990 x (measured; 0.7 m: 1.000
    and 0.982, 0.35 m: 0.997 and 0.995)."""
    L, B = 56.0, 16.0
    mesh = generate_mesh(rectangle_outline(L, B, origin=(-L / 2, -B / 2)), 0.5, lloyd_iterations=30)
    c = _cal(mesh)
    band = np.abs(mesh.points[:, 0]) < 1.0
    half_width = mesh.particle_area[band].sum() / (2 * B)
    z = -floating_plate_deflection(mesh, ICE, 1025.0, 9.81, band, 1e3 * 2 * half_width * B, c)
    plate = floating_strip_band_load(ICE.flexural_rigidity, ICE.poisson_ratio, 1025.0 * 9.81, half_width, B / 2,
                                     np.array([0.0, B / 2]))
    for y, tol, w_plate in ((0.0, 0.15, plate.w[0]), (B / 2, 1e-6, plate.w[1])):
        line = (np.abs(np.abs(mesh.points[:, 1]) - y) <= tol) & (np.abs(mesh.points[:, 0]) < 4.0)
        assert even_fit(mesh.points[line, 0], z[line])(0.0) / (1e3 * w_plate) == pytest.approx(1.0, abs=0.03), y
    assert plate.w[1] / plate.w[0] == pytest.approx(1.097, abs=2e-3)  # the edges deflect most


def test_edge_flexural_factor_reads_a_floating_strips_free_edge():
    """Held out: a floating 40 x 12 m strip (Lloyd, 0.7 m) under a band load across its width (|x| < 1 m),
    the linear static solution (`floating_plate_deflection`, free edges). The edge's own stress is
    E h kappa_tt / 2 (M_nn = 0 there), kappa_tt from the edge line's deflection (an even fit about the load).
    The outline bonds at the moment peak read it 1.06-1.08 x (measured), so with c_F (0.966) an edge bent
    along it broke at 0.90 x sigma_f; the calibration's outline factor (the median outline bond's reading
    of the free-edge mode, 1.06, from a specimen the strip is not) is their mean reading within 2 %. Bond by
    bond the uniform mode's readings scatter (corners read low; capped)."""
    mesh = generate_mesh(rectangle_outline(40.0, 12.0, origin=(-20.0, -6.0)), 0.7, lloyd_iterations=30)
    c = _cal(mesh)
    assert 1.02 <= c.edge_flexural_factor <= 1.12
    op = cal_mod._bending_operator(mesh)
    k_s = c.bending_factor * bending_stiffness(mesh, ICE)
    scale = cal_mod.free_edge_moment_scale(mesh, k_s, ICE)
    per_bond = cal_mod.edge_flexural_factors(mesh, op, k_s, ICE, scale)
    outline = mesh.bond_is_boundary
    assert np.isfinite(per_bond[outline]).all() and np.isnan(per_bond[~outline]).all()
    assert per_bond[outline].max() <= cal_mod.MAX_EDGE_FLEXURAL_FACTOR and per_bond[outline].min() < 0.9
    assert c.edge_flexural_factor == pytest.approx(np.median(per_bond[outline]))
    z = floating_plate_deflection(mesh, ICE, 1025.0, 9.81, np.abs(mesh.points[:, 0]) < 1.0, 12e3, c)
    read = cal_mod.bending_stress(mesh, op, k_s, op.B @ z, H, scale, c.stencil_weights[op.edge])
    mid = mesh.points[mesh.bonds].mean(axis=1)
    ratios = []
    for side in (-6.0, 6.0):
        line = mesh.node_is_boundary & (np.abs(mesh.points[:, 1] - side) < 1e-6) & (np.abs(mesh.points[:, 0]) < 4.0)
        curvature = even_fit(mesh.points[line, 0], z[line]).deriv(2)
        peak = outline & (np.abs(mid[:, 1] - side) < 1e-6) & (np.abs(mid[:, 0]) < 0.5)
        edge_stress = E * H / 2 * np.abs(curvature(mid[peak, 0]))
        ratios.extend(read[peak] / edge_stress)
    ratios = np.array(ratios)
    assert len(ratios) >= 2 and (ratios >= 1.03).all()  # the reading that made c_F too low at the edge
    assert (c.flexural_factor_median / ratios <= 0.94).all()
    assert c.edge_flexural_factor / ratios.mean() == pytest.approx(1.0, abs=0.02)


def test_stencil_weights_do_not_depend_on_the_batch(lloyd, monkeypatch):
    """The fit runs in batches of particles (memory); the weights are the same whatever the batch size."""
    whole = _cal(lloyd).stencil_weights
    monkeypatch.setattr(cal_mod, "FIT_BATCH", 97)
    np.testing.assert_array_equal(_cal(lloyd).stencil_weights, whole)


def test_box_least_squares_matches_scipy():
    """The batched bounded least squares agrees with scipy.optimize.lsq_linear problem by problem (random
    problems with 9 equations and 3-10 unknowns, padded, some of them rank-deficient)."""
    from scipy.optimize import lsq_linear

    rng = np.random.default_rng(7)
    p, k, m = 300, 9, 10
    A = rng.normal(size=(p, k, m))
    sizes = rng.integers(3, m + 1, p)
    for q in range(p):
        A[q, :, sizes[q]:] = 0.0
    b = rng.normal(size=(p, k)) * 3.0 + A.sum(axis=2)  # solutions near 1, some far outside the box
    x, converged = cal_mod.box_least_squares(A, b, 0.5, 1.5)
    assert converged.all()
    for q in range(p):
        cols = slice(0, sizes[q])
        ref = lsq_linear(A[q][:, cols], b[q], bounds=(0.5, 1.5), tol=1e-12).x
        cost = lambda v: np.sum((A[q][:, cols] @ v - b[q]) ** 2)  # noqa: E731
        assert cost(x[q, cols]) <= cost(ref) * (1.0 + 1e-6) + 1e-12
        assert (x[q, sizes[q]:] == 1.0).all()
    assert x.min() >= 0.5 and x.max() <= 1.5
