"""Candidate updates overlapped with stepping (contact.overlap_updates): the two-level staleness check
against a numpy reference, the device loop stopping where the old candidates' margin ends, no contact
missed on the way, and the same state as serial updates."""

from __future__ import annotations

import numpy as np
import pytest
import warp as wp

from rmib.config import CaseError, load_case
from rmib.dynamic.candidates import STALE_NOW, STALE_SOON, HashGridFinder, allocate_candidates
from rmib.dynamic.check import facet_violations, launch_delaunay_check
from rmib.dynamic.stats import missed_contacts
from rmib.sim.fpenv import denormals_flushed
from rmib.simulation import Simulation

SKIN, EARLY = 0.15, 0.75


def displacement_level(u: np.ndarray, skin: float, early: float) -> int:
    """numpy reference of the displacement check: the two largest |u| against skin and early x skin."""
    d = np.sort(np.linalg.norm(u.astype(np.float64), axis=1))
    total = d[-1] + d[-2]
    return STALE_NOW if total > skin else STALE_SOON if total > early * skin else 0


def facet_level(points: np.ndarray, r: float, skin: float, early: float) -> int:
    """numpy reference of the facet check on one facet (a, b, c, d, e) with contact radius r everywhere:
    none beyond reach or when locally Delaunay; NOW within (1 - early) skin of touching, else SOON."""
    dist = np.linalg.norm(points[3] - points[4])
    if dist >= 2 * r + skin or not facet_violations(points[None])[0]:
        return 0
    return STALE_NOW if dist < 2 * r + (1 - early) * skin else STALE_SOON


def test_displacement_levels_match_reference():
    sim = Simulation("default", device="cpu", overrides=["mesh.width=6", "mesh.height=4", "mesh.origin=[0,0]",
                                                        "mesh.refine=[]", "mesh.spacing=1.0", "load=[]"])
    m, s = sim.model, sim.state
    finder = HashGridFinder(SKIN, EARLY)
    cand = finder.build(m, s, allocate_candidates(m.particle_count, 64, "cpu"))
    rng = np.random.default_rng(1)
    seen = set()
    for scale in (0.01, 0.05, 0.06, 0.07, 0.08, 0.1, 0.2):
        u = (rng.normal(0, 1, (m.particle_count, 3)) * scale / 2.5).astype(np.float32)
        s.particle_u.assign(u)
        want = displacement_level(u, SKIN, EARLY)
        assert finder.stale_level(m, s, cand) == want
        seen.add(want)
    assert seen == {0, STALE_SOON, STALE_NOW}  # every level was exercised
    assert HashGridFinder(SKIN).stale_level(m, s, cand) in (0, STALE_NOW)  # early = 1: never SOON


@pytest.mark.parametrize("h_e", [0.005, 0.03, 0.06, 0.2])
def test_facet_levels_match_reference(h_e):
    """Facet abc (an equilateral triangle of circumradius 1 in z = 0) between apexes d above and e below:
    e is inside the sphere of abcd, so the facet is violated; the d-e distance sets the level."""
    r, h_d = 0.01, 0.02
    ang = 2 * np.pi * np.arange(3) / 3
    p = np.array([*np.stack([np.cos(ang), np.sin(ang), np.zeros(3)], 1), [0, 0, h_d], [0, 0, -h_e]])
    out = wp.zeros(1, dtype=wp.int32, device="cpu")
    launch_delaunay_check(wp.array(np.arange(5, dtype=np.int32).reshape(1, 5), dtype=wp.int32, device="cpu"),
                          wp.array([1], dtype=wp.int32, device="cpu"), wp.array(p, dtype=wp.vec3d, device="cpu"),
                          wp.zeros(5, dtype=wp.vec3, device="cpu"), wp.full(5, r, dtype=float, device="cpu"),
                          wp.ones(5, dtype=wp.int32, device="cpu"), SKIN, 1e-9, out, 5, EARLY)
    want = facet_level(p, r, SKIN, EARLY)
    assert int(out.numpy()[0]) == want
    assert want == {0.005: STALE_NOW, 0.03: STALE_NOW, 0.06: STALE_SOON, 0.2: 0}[h_e]


def test_early_trigger_is_checked():
    with pytest.raises(CaseError, match="early_trigger"):
        load_case("default", ["contact.early_trigger=1.0"])


def test_overlap_where_it_cannot_work_says_so():
    small = ["mesh.width=6", "mesh.height=4", "mesh.origin=[0,0]", "mesh.refine=[]", "mesh.spacing=1.0", "load=[]",
             "contact.overlap_updates=true"]
    with pytest.warns(RuntimeWarning, match="overlap_updates = true has no effect"):
        sim = Simulation("default", device="cpu", overrides=[*small, "contact.detection=grid"])
    assert not sim._overlap
    assert Simulation("default", device="cpu", overrides=[*small, "contact.detection=delaunay"])._overlap


def test_old_candidates_miss_nothing_until_installed(rafting_pieces):
    """Rafting pieces pushed together with overlapped updates in one long step call: the device steps
    past the early trigger with the old candidates until their margin runs out (STALE_NOW stops the
    loop), and at every replay's end, before the new candidates are installed, no contact is missed."""
    # skin h/2 (the Delaunay default is h): updates often enough for two of them in these 8,000 steps
    sim, _ = rafting_pieces("delaunay", ("contact.overlap_updates=true", "contact.skin=0.15"))
    assert sim._overlap
    sim.install_when_ready = False  # each update waits for the margin to run out: that is what is tested
    graph, run, replays = sim.graph, sim.graph.run, []

    def checked_run(*args, blocks=1, stop=STALE_SOON):
        count = graph.replay_count
        done = run(*args, blocks=blocks, stop=stop)
        state = sim.state
        assert missed_contacts(sim.model, state, sim.candidates) == 0  # the candidates the device stepped with
        u = state.particle_u.numpy() - sim.candidates.build_u.numpy()
        replays.append({"blocks": blocks, "stop": stop, "done": done,
                        "replayed": graph.replay_count > count,  # not the first, kernel-by-kernel block
                        "level": sim.finder.read_level(sim.candidates),
                        "moved": displacement_level(u, sim.skin, EARLY)})
        return done

    compute, envs = sim.finder.compute_update, []

    def compute_recorded(model, job):  # on the worker thread
        envs.append(denormals_flushed())
        return compute(model, job)

    graph.run, sim.finder.compute_update = checked_run, compute_recorded
    sim.step(8000)
    sim.settle()
    st = sim.candidates.stats
    assert st["overlap_count"] >= 1 and len(envs) == st["overlap_count"] and not any(envs)  # IEEE host work
    overlapped = [r for r in replays if r["stop"] == STALE_NOW]
    assert sum(r["done"] for r in overlapped) == st["overlap_blocks"] == sum(u["blocks"] for u in sim.overlap_log)
    for r in replays:  # a loop ends early only on a check at its stop level, and the device agrees
        if r["replayed"] and r["done"] < r["blocks"]:
            assert r["level"] >= r["stop"]
    # this set-up runs into the displacement margin: where it stopped there, the reference says NOW too
    assert any(r["moved"] == STALE_NOW for r in overlapped if r["done"] < r["blocks"])
    assert missed_contacts(sim.model, sim.state, sim.candidates) == 0


# sphere_bow quick at the ice edge, with skin h/2 (the Delaunay default is h): updates often enough to overlap
SPHERE = ["structure.center=[0.0,-5.15]", "run.duration=0.2", "contact.skin=0.15"]


def sphere_run(overlap: bool, call: int, steps: int = 20000):
    sim = Simulation(load_case("sphere_bow", [*SPHERE, f"contact.overlap_updates={str(overlap).lower()}"],
                               quick=True), device="cpu")
    missed = 0
    while sim.state.step < steps:
        sim.step(call)
        missed += missed_contacts(sim.model, sim.state, sim.candidates)
    return sim, missed


def test_overlapped_updates_give_the_serial_state():
    """sphere_bow quick in contact: overlapped updates start earlier and are installed later, in two
    different step-call sizes, yet every State array is bitwise the serial run's (a candidate out of
    contact adds no force and keeps no slip, the pairs are summed in sorted order) and no contact is missed."""
    serial, missed = sphere_run(False, 500)
    assert missed == 0 and serial.candidates.stats["overlap_count"] == 0
    ref = serial.state.numpy()
    for call in (500, 2000):
        sim, missed = sphere_run(True, call)
        st = sim.candidates.stats
        # How many updates overlap depends on the worker thread's speed (a busy machine, pytest-xdist
        # workers beside it): at least one must; the state must be the serial one whatever the count.
        assert missed == 0 and st["overlap_count"] >= 1 and st["overlap_blocks"] >= st["overlap_count"]
        got = sim.state.numpy()
        for k, v in ref.items():
            if isinstance(v, np.ndarray):
                assert np.array_equal(got[k], v), k
    assert serial.broken_bond_count > 0 and np.abs(ref["structure_f_sum"]).max() > 0  # in contact, cracking


def test_update_in_flight_across_calls_and_checkpoints(rafting_pieces, tmp_path):
    """An overlapped update may still be computing when step() returns; a checkpoint installs it first
    (settle), and the restart continues to the same state as the run that wrote it."""
    from rmib.io.checkpoint import restore_simulation, write_checkpoint

    sim, _ = rafting_pieces("delaunay", ("contact.overlap_updates=true",))
    sim.install_when_ready = False  # keep the update in flight until the margin runs out
    while sim._pending is None:
        sim.step(50)
    path = write_checkpoint(tmp_path / "ckpt.h5", sim)
    assert sim._pending is None  # installed before the candidates were written
    restarted = restore_simulation(path, device="cpu")
    for s in (sim, restarted):
        s.step(3000)
        s.settle()
    assert restarted.candidates.stats["overlap_count"] >= 1
    a, b = sim.state.numpy(), restarted.state.numpy()
    for k, v in a.items():
        if isinstance(v, np.ndarray):
            assert np.array_equal(b[k], v), k


def test_run_reports_overlapped_updates(tmp_path):
    """Through the runner (outputs, dynamic rows, summary): the overlapped updates are counted in
    summary.json and no contact is missed at any frame (contact.check_missed)."""
    from rich.console import Console

    from rmib import run_case

    case = load_case("sphere_bow", [*SPHERE, "run.duration=1.2", "run.output_interval=0.3",
                                    "contact.overlap_updates=true", "contact.check_missed=true"], quick=True)
    s = run_case(case, tmp_path / "run", device="cpu", console=Console(stderr=True, quiet=True), progress=False,
                 crack_map=False)
    assert s["status"] == "completed"
    assert s["overlap_update_count"] >= 1 and s["missed_contacts"] == 0 and s["repair_fallback_count"] == 0
