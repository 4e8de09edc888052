"""Shared pytest fixtures."""

from __future__ import annotations

import pytest
import warp as wp

import rmib  # noqa: F401,E402  (sets Warp's log level)

# Every Warp device the kernels are checked on: always the CPU, plus the first GPU when present.
devices = ["cpu"] + (["cuda:0"] if wp.is_cuda_available() else [])


@pytest.fixture(params=devices)
def device(request):
    """A Warp device name, parametrised over `devices`."""
    return request.param


@pytest.fixture
def rafting_pieces(device):
    """Factory: the T7 set-up. Two floating pieces (one 10 x 3 m sheet cut along x = 5 m, bonds across the
    cut released), 5 cm apart rim to rim, the left one lifted by h/2 and pushed at 0.5 m/s against the
    held right one; `detection` picks the contact-candidate finder. Candidates are built for the start."""
    import numpy as np

    from rmib.sim.model import BOND_RELEASED
    from rmib.simulation import Simulation

    def make(detection: str = "grid", extra: tuple = ()):
        sim = Simulation("default", device=device, overrides=[
            "load=[]", "mesh.refine=[]", "bond.calibrate=false", "mesh.lloyd_iterations=3",
            "mesh.width=10", "mesh.height=3", "mesh.origin=[0,0]", "mesh.spacing=0.5",
            f"contact.detection={detection}", "bond.breakable=false", "contact.ice_ice_friction=0.05",
            "hold=[{shape='edge', side='left', fix=['x','y'], velocity=[0.5,0,0]}, "
            "{shape='edge', side='right', fix=['x','y']}]", *extra])
        X = sim.model.particle_X
        left = X[:, 0] < 5.0
        bonds = sim.mesh.bonds
        state = sim.state.bond_state.numpy()
        state[left[bonds[:, 0]] != left[bonds[:, 1]]] = BOND_RELEASED
        sim.state.bond_state.assign(state)
        u = np.zeros((sim.model.particle_count, 3), np.float32)
        u[left, 0] = -0.05 - (5.0 - X[left, 0].max())
        u[left, 2] = 0.5 * sim.case.ice.thickness
        sim.state.particle_u.assign(u)
        sim.update_candidates(force=True)
        return sim, left

    return make


@pytest.fixture
def bit_identical_restart(tmp_path):
    """Factory: run `case` 700 steps straight and 350 + a checkpoint restart + 350; assert the two end states
    are bitwise equal (and the restart resumes at the stored step, time and dt). Returns the straight run."""
    import numpy as np

    from rmib.io.checkpoint import restore_simulation, write_checkpoint
    from rmib.simulation import Simulation

    def check(case, steps: int = 700):
        straight = Simulation(case, device="cpu")
        straight.step(steps)
        first = Simulation(case, device="cpu")
        first.step(steps // 2)
        second = restore_simulation(write_checkpoint(tmp_path / "restart.h5", first))
        assert second.state.step == steps // 2 and second.state.time == first.state.time and second.dt == first.dt
        second.step(steps - steps // 2)
        a, b = straight.state.numpy(), second.state.numpy()
        assert set(a) == set(b)
        for k in a:
            assert np.array_equal(a[k], b[k]), k
        return straight

    return check
