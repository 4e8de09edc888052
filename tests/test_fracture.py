"""A brittle plate with a crack (scripts/lattice_toughness.py; docs/model.md "Fracture toughness").

A centre-cracked plate, 20 m wide and 30 m long, pulled across its 6 m crack (T4's pull, 1e-3/s): a brittle
solid is notch-sensitive, so it fails below 0.85 x the net section's strength sigma_t (1 - 2a/H) that a
ductile one would carry (measured 0.73 x at l = 1 m: the crack's tip concentrates the stress; the lattice's
own toughness is 2.3-3.6 x sea ice's K_IC, docs/model.md); and the crack runs on from both tips across the
pull (mode I), through the whole ligament: the new broken bonds' median within l of the crack's line and
90 % within 2 l (a random mesh at l = 1 m lets the path wander by a bond or two; where the crack meets the
free edge it breaks a few edge bonds beside it).

With ice.fracture_toughness = K_IC the plate (30 m wide, a 10 m crack, pulled 10 x slower so that it fails
after its held edge's 0.05 s ramp) fails at K = sigma_N sqrt(pi a sec(pi a / H)) = K_IC within 15 % at
l = 1 and 0.7 m (measured 0.90 and 0.99; over l = 0.35-1 m, a = 3 and 5 m, two meshes each: docs/model.md);
and a bar without a crack keeps its strength (T4: its first failure is the strength's, to 1 %: measured
0.998 x the bar's without).
"""

import numpy as np
import pytest

from rmib.validation.specimens import Specimen, cracked_plate, tension_bar

H, A, L = 20.0, 3.0, 1.0


def test_a_cracked_plate_fails_brittle_and_splits_along_its_crack(device):
    plate = cracked_plate(Specimen(base={"mesh": {"spacing": L}}, quick=True, device=device), H, A)
    sim = plate.sim
    assert plate.cut >= 2 * A / L
    assert plate.sigma < 0.85 * sim.case.ice.tensile_strength * (1 - 2 * A / H)  # notch-sensitive
    X, bonds = sim.model.particle_X, sim.mesh.bonds
    mid = 0.5 * (X[bonds[:, 0]] + X[bonds[:, 1]])
    new = sim.state.bond_break_time.numpy() > 0  # the cut broke at t = 0
    assert new.sum() > H / L
    off = np.abs(mid[new, 0] - 0.75 * H)
    assert np.median(off) < L and np.quantile(off, 0.9) < 2 * L, off  # measured 0.56 l and 1.65 l
    assert mid[new, 1].min() < 1.5 * L and mid[new, 1].max() > H - 1.5 * L  # through the whole ligament


def test_a_specimen_takes_the_users_mesh_seed(device):
    """`rmib validate --set mesh.seed=N` draws the specimens' meshes with N (the scatter between meshes)."""
    seen = []
    tension_bar(Specimen(base={"mesh": {"spacing": 1.0, "seed": 3}}, quick=True, device=device), W=10.0, H=4.0,
                prepare=lambda sim: seen.append(sim.case.mesh.seed))
    assert seen == [3]


@pytest.mark.parametrize("spacing", [1.0, 0.7])
def test_a_crack_runs_at_the_fracture_toughness(device, spacing):
    K_IC, H, a = 0.25e6, 30.0, 5.0
    sp = Specimen(base={"mesh": {"spacing": spacing}, "ice": {"fracture_toughness": K_IC}}, quick=True, device=device)
    plate = cracked_plate(sp, H, a, strain_rate=1e-4)
    assert abs(plate.toughness / K_IC - 1) < 0.15, plate.toughness / K_IC
    assert plate.sim.broken_bond_count > H / spacing  # and it split the plate


def test_toughness_leaves_the_strength(device):
    sigma = [tension_bar(Specimen(base={"ice": ice}, quick=True, device=device))[0]
             for ice in ({}, {"fracture_toughness": 0.15e6})]
    assert sigma[1] == pytest.approx(sigma[0], rel=0.01)
