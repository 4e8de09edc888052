"""Validation T1-T5b (physics.md §7.3) on the dynamic code, for two parameter sets, on every device.

Set A: physics.md defaults (h = 0.3 m, E = 1 GPa, specimen default spacings).
Set B: a thicker, stiffer sheet on another spacing (h = 0.5 m, E = 2 GPa, nu = 0.33).
Expected values are computed from each set's material; tolerances are those of the issue / physics.md.
"""

from __future__ import annotations

import pytest

from rmib.validation import specimen
from rmib.validation.specimens import TESTS

SET_A: list[str] = []
SET_B = ["ice.thickness=0.5", "ice.youngs_modulus=2e9"]
# Spacing per specimen for set B (T2's plate scales with l_c = 6.9 m, so its spacing does too).
SPACING_B = {"T1": 0.8, "T2": 1.6, "T3": 0.3, "T3b": 1.5, "T4": 0.4, "T5": 0.3, "T5c": 1.6, "T5b": 0.2, "T5d": 1.0}
# Records expected to fail (docs/validation.md, "Known gaps"): (test, parameter set, record name).
KNOWN_GAPS: set[tuple[str, str, str]] = set()  # none since T5c measures the crack pattern, not its first bond


def _run(name: str, params: list[str], device: str) -> list[dict]:
    sp = specimen(quick=True, overrides=params, device=device)
    return TESTS[name](sp)


@pytest.mark.parametrize("name", sorted(TESTS))
@pytest.mark.parametrize("param_set", ["A", "B"])
def test_validation(name, param_set, device):
    params = SET_A if param_set == "A" else SET_B + [f"mesh.spacing={SPACING_B[name]}"]
    records = _run(name, params, device)
    failed = [r for r in records if not r["passed"]]
    gaps = [r for r in failed if (name, param_set, r["name"]) in KNOWN_GAPS]
    assert not [r for r in failed if r not in gaps], failed
    if gaps:
        pytest.xfail(f"known gap: {gaps}")


# ----------------------------------------------------------------------------------------------
# The analytic references themselves


def test_floating_strip_reference_limits():
    """Levy's floating strip (T5d's reference) against its limits: wide, the centre line is Hetenyi's beam of
    rigidity D in cylindrical bending (M_yy = nu M_xx, plane strain); narrow, the strip is a beam of rigidity
    E h^3 / 12 = D (1 - nu^2) (M_yy = 0 across it); at every width M_yy = 0 at the free edge. At T5d's 16 m
    the edge's M_xx is 1.036 x Hetenyi's, the centre's 0.980 x."""
    import numpy as np

    from rmib.validation.plates import floating_strip_band_load, hetenyi_band_load

    E, h, nu, k, c = 1e9, 0.3, 0.33, 1025.0 * 9.81, 1.0
    D = E * h**3 / (12 * (1 - nu**2))
    M, w = hetenyi_band_load(D, k, c)
    wide = floating_strip_band_load(D, nu, k, c, 100.0, np.array([0.0, 100.0]))
    assert wide.m_xx[0] / M == pytest.approx(1.0, abs=2e-4) and wide.w[0] / w == pytest.approx(1.0, abs=2e-4)
    assert wide.m_yy[0] / wide.m_xx[0] == pytest.approx(nu, abs=1e-4)
    Mb, wb = hetenyi_band_load(D * (1 - nu**2), k, c)
    narrow = floating_strip_band_load(D, nu, k, c, 0.05, np.array([0.0, 0.05]))
    np.testing.assert_allclose(narrow.m_xx / Mb, 1.0, atol=2e-4)
    np.testing.assert_allclose(narrow.w / wb, 1.0, atol=2e-4)
    assert np.abs(narrow.m_yy).max() < 1e-3 * Mb
    t5d = floating_strip_band_load(D, nu, k, c, 8.0, np.array([0.0, 8.0]))
    assert abs(t5d.m_yy[1]) < 1e-6 * M and abs(wide.m_yy[1]) < 1e-6 * M
    assert t5d.m_xx[1] / M == pytest.approx(1.036, abs=2e-3) and t5d.m_xx[0] / M == pytest.approx(0.980, abs=2e-3)
