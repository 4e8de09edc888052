"""Spatially varying ice strength (ice.strength_variation; sim.strength_field, docs/model.md).

Tolerances: the field's one-point statistics from 2e5 draws (mean and cv to 0.01, a KS test at 1 %); the
correlated field's variance to 0.05 and its correlation at lag l to 0.03 (1.3e4 correlation areas); two
meshes of one outline see one field (coarse vs nearest fine bond factor correlate > 0.95: their midpoints are
up to 0.25 l apart); a field constant over the specimen scales the measured tensile (T4) and flexural (T5b)
strength by its factor to 1.5 % (the load sampling: 0.4 % of the failure strain per sample); a bar whose
strength varies along it cracks within 0.2 l of its weakest section, at a stress between 0.97 and c_T times
that section's factor times the uniform bar's (c_T = the mesh's largest bond-strain ratio: the weak section's
most strained bond may strain less than the uniform bar's; 3 % for the spread across the section).
"""

import json
import math

import numpy as np
import pytest
from rich.console import Console
from scipy import stats

import rmib
from rmib import run_case
from rmib.io.results import RunDir
from rmib.config import StrengthVariation
from rmib.sim.strength_field import gaussian_field, strength_factors, weibull_modulus
from rmib.validation.specimens import Specimen, t4_tension_bar, t5b_three_point_bending, tension_bar

BASE = {"mesh.width": 12.0, "mesh.height": 8.0, "mesh.spacing": 1.0, "mesh.refine": [], "mesh.lloyd_iterations": 3,
        "hold": [], "load": []}


def _sim(device, **extra):
    return rmib.Simulation(rmib.load_case("default", {**BASE, **extra}), device=device)


@pytest.mark.parametrize("distribution", ["lognormal", "weibull"])
def test_independent_factors_have_the_distribution(distribution):
    cv = 0.25
    points = np.random.default_rng(0).uniform(0, 100, (200_000, 2))
    f = strength_factors(StrengthVariation(cv=cv, correlation_length=0.0, distribution=distribution), points,
                         (0, 0, 100, 100), mesh_seed=7)
    assert f.mean() == pytest.approx(1.0, abs=0.01)
    assert f.std() / f.mean() == pytest.approx(cv, abs=0.01)
    if distribution == "lognormal":
        s = math.sqrt(math.log1p(cv**2))
        dist = stats.lognorm(s, scale=math.exp(-0.5 * s**2))
    else:
        k = weibull_modulus(cv)
        dist = stats.weibull_min(k, scale=1 / math.gamma(1 + 1 / k))
        assert math.sqrt(math.gamma(1 + 2 / k) / math.gamma(1 + 1 / k) ** 2 - 1) == pytest.approx(cv, rel=1e-9)
    assert stats.kstest(f, dist.cdf).pvalue > 0.01


def test_correlated_field_has_its_covariance():
    """Covariance exp(-r^2/l^2): variance 1, correlation e^-1 at lag l and e^-4 at 2 l."""
    length, size = 2.0, 240.0
    rng = np.random.default_rng(1)
    p = rng.uniform(0, size - 2 * length, (100_000, 2))
    lags = [0.0, length, 2 * length]
    g = gaussian_field(np.vstack([p + [lag, 0.0] for lag in lags]), (0, 0, size, size), length,
                       np.random.default_rng(2)).reshape(len(lags), -1)
    assert g[0].mean() == pytest.approx(0.0, abs=0.03)
    assert g[0].var() == pytest.approx(1.0, abs=0.05)
    assert np.corrcoef(g[0], g[1])[0, 1] == pytest.approx(math.exp(-1), abs=0.03)
    assert np.corrcoef(g[0], g[2])[0, 1] == pytest.approx(math.exp(-4), abs=0.03)


def test_two_meshes_of_one_outline_see_one_field(device):
    var = {"cv": 0.3, "correlation_length": 4.0, "seed": 3}
    coarse = _sim(device, **{"ice.strength_variation": var})
    fine = _sim(device, **{"ice.strength_variation": var, "mesh.spacing": 0.5})

    def midpoints(sim):
        return sim.mesh.points[sim.mesh.bonds].mean(axis=1)
    mc, mf = midpoints(coarse), midpoints(fine)
    nearest = np.argmin(np.linalg.norm(mc[:, None] - mf[None], axis=2), axis=1)
    fc, ff = coarse.model.bond_strength.numpy(), fine.model.bond_strength.numpy()
    assert np.corrcoef(fc, ff[nearest])[0, 1] > 0.95
    assert np.linalg.norm(mc - mf[nearest], axis=1).max() <= 0.25 * var["correlation_length"]


def test_uniform_ice_reads_no_factors_and_the_seed_follows_the_mesh(device):
    assert _sim(device).model.bond_strength.shape == (0,)
    assert _sim(device, **{"ice.strength_variation": {"cv": 0.0, "correlation_length": 2.0}}).model.bond_strength.shape == (0,)
    var = {"cv": 0.2, "correlation_length": 2.0}
    by_mesh = _sim(device, **{"ice.strength_variation": var, "mesh.seed": 2})
    explicit = _sim(device, **{"ice.strength_variation": {**var, "seed": 2}, "mesh.seed": 2})
    other = _sim(device, **{"ice.strength_variation": {**var, "seed": 3}, "mesh.seed": 2})
    f = by_mesh.model.bond_strength.numpy()
    np.testing.assert_array_equal(f, explicit.model.bond_strength.numpy())
    assert np.abs(f - other.model.bond_strength.numpy()).max() > 0.1
    facts = by_mesh.model.info["strength_variation"]
    assert facts["seed"] == 2 and facts["distribution"] == "lognormal"
    assert facts["factor_min"] == pytest.approx(f.min(), rel=1e-6)
    assert facts["factor_mean"] == pytest.approx(f.mean(), rel=1e-5)


@pytest.mark.parametrize("key, value, message", [
    ("cv", -0.1, r"^ice.strength_variation.cv = -0.1: .*greater than or equal to 0"),
    ("cv", 1.5, r"^ice.strength_variation.cv = 1.5: .*less than or equal to 1"),
    ("correlation_length", -1.0, r"^ice.strength_variation.correlation_length = -1.0: .*greater than or equal"),
    ("distribution", "gauss", r"^ice.strength_variation.distribution = \"gauss\": .*'lognormal' or 'weibull'"),
])
def test_bad_variation_is_refused(key, value, message):
    var = {"cv": 0.2, "correlation_length": 2.0, key: value}
    with pytest.raises(rmib.CaseError, match=message):
        rmib.load_case("default", {**BASE, "ice.strength_variation": var})


def test_a_grid_too_fine_for_the_domain_is_refused(device):
    with pytest.raises(rmib.CaseError, match=r"^ice.strength_variation.correlation_length = 0.001 m: .*"
                                             r"use a correlation length >= .* or 0 for independent bonds"):
        _sim(device, **{"ice.strength_variation": {"cv": 0.2, "correlation_length": 0.001}})


def test_a_constant_factor_scales_tensile_and_flexural_strength(device):
    """A field constant over the specimen (l = 10 km) is ice of that strength: T4's tensile and T5b's
    flexural failure loads scale by its factor."""
    var = {"cv": 0.2, "correlation_length": 1.0e4, "seed": 3}
    uniform = Specimen(base={}, quick=True, device=device)
    varied = Specimen(base={"ice": {"strength_variation": var}}, quick=True, device=device)
    factor = strength_factors(StrengthVariation(**var), np.array([[3.0, 0.5], [10.0, 2.5]]), (0, 0, 20, 5), 0)
    assert abs(factor[0] - factor[1]) < 1e-4 and abs(factor[0] - 1) > 0.05  # constant here, and not 1
    for test in (t4_tension_bar, t5b_three_point_bending):
        ratio = test(varied)[0]["measured"] / test(uniform)[0]["measured"]
        assert ratio == pytest.approx(factor[0], rel=0.015), test.__name__


@pytest.mark.parametrize("seed", [0, 1])
def test_a_bar_cracks_at_its_weakest_section(device, seed):
    """A 20 x 2 m bar whose strength varies along it (l = 10 m: nearly uniform across its width) in
    uniaxial tension: the crack runs through the weakest 1 m section, at that section's strength."""
    length, H = 10.0, 2.0
    sigma_uniform, _ = tension_bar(Specimen(base={}, quick=True, device=device), H=H)
    var = {"cv": 0.25, "correlation_length": length, "seed": seed}
    sigma, sim = tension_bar(Specimen(base={"ice": {"strength_variation": var}}, quick=True, device=device), H=H)
    mid = sim.mesh.points[sim.mesh.bonds].mean(axis=1)
    f = sim.model.bond_strength.numpy()
    section = np.minimum(mid[:, 0].astype(int), 19)
    section_factor = np.array([f[section == s].mean() for s in range(20)])
    weakest = int(np.argmin(section_factor))
    assert section_factor.max() - section_factor.min() > 0.2  # the bar has a weak section
    broken = sim.state.bond_state.numpy() != 0
    assert broken.sum() >= H / 0.5
    assert abs(np.median(mid[broken, 0]) - (weakest + 0.5)) <= 0.2 * length
    ratio = sigma / sigma_uniform / section_factor[weakest]
    assert 0.97 <= ratio <= sim.model.tensile_factor, (ratio, sim.model.tensile_factor)


def test_a_run_writes_the_field_and_its_facts(tmp_path):
    case = rmib.load_case("default", {**BASE, "run.duration": 0.01, "run.output_interval": 0.01,
                                      "ice.strength_variation": {"cv": 0.2, "correlation_length": 3.0}})
    run_case(case, tmp_path, device="cpu", progress=False, console=Console(quiet=True))
    frame = RunDir(tmp_path).frame(-1)
    sim = rmib.Simulation(case, device="cpu")
    np.testing.assert_array_equal(frame["bond_data"]["strength_factor"], sim.model.bond_strength.numpy())
    facts = json.loads((tmp_path / "summary.json").read_text())["strength_variation"]
    from rmib.io.plots import plot_crack_map
    assert plot_crack_map(tmp_path, tmp_path / "cracks.png").stat().st_size > 1000  # intact bonds shaded by f_b
    from rmib.report.build import build_report
    assert "factor_min" in build_report(tmp_path, tmp_path / "report").read_text()
    f = sim.model.bond_strength.numpy()
    assert facts["correlation_length"] == 3.0 and facts["factor_cv"] == pytest.approx(f.std() / f.mean(), rel=1e-5)


def test_restart_with_a_strength_field_is_bit_identical(bit_identical_restart):
    """The field is rebuilt from the case and the stored mesh at a restart: the same factors, the same run.
    The patch-loaded floe of tests/test_checkpoint.py with a sphere at its edge, its bonds and its crushing
    cap varied; it breaks bonds in the run."""
    case = rmib.load_case(None, {
        "mesh.width": 8, "mesh.height": 6, "mesh.origin": [0, 0], "mesh.refine": [], "mesh.spacing": 1.0,
        "load": [{"shape": "disk", "center": [4, 3], "radius": 1.0, "rate": [0, 0, -2e6]}],
        "structure": {"kind": "sphere", "radius": 2.0, "center": [4.0, -1.25], "center_z": 1.5, "heading_deg": 90.0,
                      "velocity": 2.0},
        "ice.strength_variation": {"cv": 0.3, "correlation_length": 2.0, "crushing": True}})
    straight = bit_identical_restart(case)
    assert straight.broken_bond_count > 0 and straight.model.particle_crush_factor.shape == (straight.model.particle_count,)
