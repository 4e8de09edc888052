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
