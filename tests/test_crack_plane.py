"""The crack planes' setup (bond.crack_plane, docs/model.md): each bond's slots in its ends' CSR rows, the
arrays present only where planes can open, and a clear error for a mesh they cannot mark. The kernels are
checked against ref.crack_plane_cuts in tests/test_kernels_vs_reference.py::test_crack_plane, the break-up
they give in waves in tests/test_waves.py."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

import rmib
from rmib.config import CaseError
from rmib.forces.bonds import crack_planes_active
from rmib.sim.builder import crack_slots

SMALL = ["mesh.width=8", "mesh.height=6", "mesh.origin=[0,0]", "mesh.refine=[]", "mesh.spacing=1.0", "load=[]",
         "bond.calibrate=false"]


def test_each_bond_knows_its_slot_in_both_rows():
    sim = rmib.Simulation("default", device="cpu", overrides=SMALL)
    m = sim.model
    offsets, bond = m.neighbor_offsets.numpy(), m.neighbor_bond.numpy()
    bi, bj = m.bond_i.numpy(), m.bond_j.numpy()
    slots = m.bond_crack_slots.numpy()
    assert slots.shape == (m.bond_count,) and crack_planes_active(m)
    slot_i, slot_j = slots & 255, slots >> 8
    np.testing.assert_array_equal(bond[offsets[bi] + slot_i], np.arange(m.bond_count))
    np.testing.assert_array_equal(bond[offsets[bj] + slot_j], np.arange(m.bond_count))
    assert slot_i.max() > 0 and slot_j.max() > 0  # not all zero by accident
    assert sim.state.particle_crack.shape == (m.particle_count,)


@pytest.mark.parametrize("setting", ["bond.crack_plane=false", "bond.model=thesis ice.poisson_ratio=0.2", "bond.breakable=false"])
def test_no_crack_planes_where_none_can_open(setting):
    sim = rmib.Simulation("default", device="cpu", overrides=SMALL + setting.split())
    assert not crack_planes_active(sim.model)
    assert sim.model.bond_crack_slots.shape == (0,) and sim.state.particle_crack.shape == (0,)
    assert sim.model.crack_plane_cos == 0.0


def fan(k: int) -> SimpleNamespace:
    """A mesh stand-in: particle 0 bonded to particles 1..k by bonds (0, j), j = 1..k (its CSR rows)."""
    offsets = np.concatenate([[0], np.cumsum([k] + [1] * k)])
    return SimpleNamespace(neighbor_offsets=offsets, node_count=k + 1,
                           neighbor_bond=np.concatenate([np.arange(k), np.arange(k)]))


def test_a_particle_with_more_bonds_than_a_mask_holds_is_refused():
    with pytest.raises(CaseError, match=r"bond.crack_plane = true: a particle has 33 bonds.*bond.crack_plane = false"):
        crack_slots(fan(33), np.zeros(33, np.int64))
    slots = crack_slots(fan(32), np.zeros(32, np.int64))  # 32 fit: the last bond is bit 31 of particle 0
    np.testing.assert_array_equal(slots & 255, np.arange(32))
    np.testing.assert_array_equal(slots >> 8, 0)


def test_angle_out_of_range_is_refused():
    with pytest.raises(CaseError, match="crack_plane_angle_deg"):
        rmib.Simulation("default", device="cpu", overrides=SMALL + ["bond.crack_plane_angle_deg=30"])
