"""Device clock and graph stepping (CPU): the clock tracks the host time bitwise, results are unchanged
(against fingerprints of the code before the clock, and against an explicit per-step loop), restarts
stay exact, and the graph wrapper re-captures, falls back and is switched as documented.

Warp 1.19 captures graphs on the CPU too, so the StepGraph that Simulation uses on CUDA runs here for real
(captured once, replayed with wp.capture_launch); only the CUDA driver side is untested without a GPU.
"""

from __future__ import annotations

import hashlib
import json
import platform
import sys
import warnings
from pathlib import Path

import h5py
import numpy as np
import pytest
import warp as wp

from rmib import Simulation, load_case
from rmib.config import CaseError
from rmib.dynamic.candidates import allocate_candidates
from rmib.sim.structures import host_position
from rmib.solvers import explicit

REFERENCE = Path(__file__).parent / "reference" / "clock_base.json"

# A small sheet with everything that reads the time: a load growing at a rate (breaks bonds), a load with
# a ramp, and an edge lifted at a ramped prescribed velocity (fast: broken pieces meet, candidates rebuild).
SHEET = {"mesh.width": 8, "mesh.height": 6, "mesh.origin": [0, 0], "mesh.refine": [], "mesh.spacing": 1.0,
         "load": [{"shape": "disk", "center": [4, 3], "radius": 1.0, "rate": [0, 0, -2e6]},
                  {"shape": "disk", "center": [6, 2], "radius": 1.0, "force": [0, 0, -3e4], "ramp_time": 0.01}],
         "hold": [{"shape": "edge", "side": "left", "depth": 1.0, "velocity": [0, 0, 4.0], "fix": ["z"],
                   "ramp_time": 0.02}]}
SHEET_STEPS = 700
# sphere_bow quick moved up to the ice edge: in contact (loads, crushing) within 2500 steps, Delaunay rebuilds.
SPHERE = ["structure.center=[0.0,-5.15]", "run.duration=0.2"]
SPHERE_STEPS = 2500
# The fingerprints' code had no form drag on exposed faces, read the bending stress unweighted, gave the
# outline bonds c_F and broke each bond on its own reading (no crack planes).
CODE_BEFORE = {"water.form_drag": 0, "bond.stencil_weights": "false", "bond.edge_flexural_factor": "false",
               "bond.crack_plane": "false"}


def make(name: str, extra: dict | None = None) -> Simulation:
    """The case stepped kernel by kernel (run.graph = false); with_graph() adds the graph. extra: overrides."""
    extra = extra or {}
    if name == "sheet":
        return Simulation(load_case(None, {**SHEET, "run.graph": False, **extra}), device="cpu")
    return Simulation(load_case("sphere_bow", [*SPHERE, "run.graph=false", *(f"{k}={v}" for k, v in extra.items())],
                                quick=True), device="cpu")


def with_graph(sim: Simulation) -> Simulation:
    """Step this CPU simulation through the graph wrapper (what run.graph = true gives)."""
    from rmib.solvers.graph import StepGraph

    sim.graph = StepGraph(sim.device, sim.CANDIDATE_CHECK_STEPS)
    return sim


def arrays(sim: Simulation) -> dict:
    out = sim.state.numpy()
    out["candidate_pairs"] = sim.contact_pairs()
    return out


def fingerprint(sim: Simulation) -> dict:
    """sha256 of every State array (no clock: the base code had none), time and step, and a few readable numbers."""
    st = sim.state.numpy()
    digest = {k: hashlib.sha256(f"{v.dtype}{v.shape}".encode() + np.ascontiguousarray(v).tobytes()).hexdigest()
              for k, v in st.items() if isinstance(v, np.ndarray) and k != "clock"}
    return {"sha256": digest, "time": float(sim.state.time), "step": int(sim.state.step),
            "broken": int(sim.broken_bond_count), "load_f_sum": st["structure_f_sum"][0].astype(float).tolist()}


def reference_run(name: str) -> Simulation:
    sim = make(name, CODE_BEFORE)
    sim.step(SHEET_STEPS if name == "sheet" else SPHERE_STEPS)
    return sim


def step_loop(sim: Simulation, count: int) -> None:
    """The stepping loop as it was before graphs: candidate check every CANDIDATE_CHECK_STEPS, one step at a time."""
    for _ in range(count):
        if sim.finder is not None and sim.state.step % sim.CANDIDATE_CHECK_STEPS == 0:
            sim.update_candidates()
        explicit.step(sim.model, sim.state, sim.dt, sim.candidates)


def assert_same(a: dict, b: dict) -> None:
    assert set(a) == set(b)
    for k in a:
        assert np.array_equal(a[k], b[k]), k


# ----------------------------------------------------------------------------------------------


@pytest.mark.parametrize("graph", [False, True], ids=["plain", "graph"])
def test_clock_equals_host_time_bitwise(graph):
    sim = make("sheet")
    if graph:
        with_graph(sim)
    t = 0.0
    for count in (3, 7, 40, 1, 129):  # off and on the 10-step interval
        sim.step(count)
        for _ in range(count):
            t += sim.dt
        assert sim.state.clock.numpy()[0] == t == sim.state.time
    assert sim.state.step == 180
    assert not graph or sim.graph.replay_count > 0
    sim.check_stable()  # passes: mirror and clock agree


# Warp versions whose x86-64 CPU kernels gave these fingerprints from the code of commit 32078f4 (1.20.1:
# checked 2026-12-17 by running that commit); another version may compile the same code to other bits.
# particle_moment and particle_stress were re-fingerprinted on 2026-12-18 when corner particles' free-edge
# moment scale got its cap (calibration.MAX_EDGE_MOMENT_SCALE): only those two arrays changed, at corners;
# every other array still equals 32078f4's.
FINGERPRINT_WARP = ("1.19.", "1.20.")


@pytest.mark.skipif(platform.machine() != "x86_64" or not wp.config.version.startswith(FINGERPRINT_WARP),
                    reason=f"fingerprints are of Warp {FINGERPRINT_WARP} CPU kernels on x86-64")
@pytest.mark.parametrize("name", ["sheet", "sphere"])
@pytest.mark.parametrize("graph", [False, True], ids=["plain", "graph"])
def test_results_equal_code_before_clock(name, graph):
    """Bitwise equal to fingerprints written by the code before the device clock (commit 32078f4), which had
    no form drag on the exposed faces and no stencil weights (water.form_drag = 0, bond.stencil_weights = false
    here; the other tests step with both)."""
    want = json.loads(REFERENCE.read_text())[name]
    sim = make(name, CODE_BEFORE)
    if graph:
        with_graph(sim)
    sim.step(SHEET_STEPS if name == "sheet" else SPHERE_STEPS)
    got = fingerprint(sim)
    assert got["broken"] == want["broken"] > 0  # the run breaks bonds (break times are checked)
    if name == "sphere":
        assert abs(want["load_f_sum"][1]) > 0  # and loads the structure
    assert (got["time"], got["step"]) == (want["time"], want["step"])
    bad = [k for k in want["sha256"] if got["sha256"].get(k) != want["sha256"][k]]
    assert not bad, f"arrays differ from the code before the clock: {bad}"


@pytest.mark.parametrize("name", ["sheet", "sphere"])
def test_graph_path_equals_step_loop(name):
    a = make(name)
    b = with_graph(make(name))
    for count in (5, 1000, 13, 482):  # Simulation.step splits these into graph blocks and single steps
        step_loop(a, count)
        b.step(count)
    assert_same(arrays(a), arrays(b))
    assert b.graph.capture_count >= 1 and b.graph.replayed_blocks >= 140
    assert b.graph.looped and b.graph.replay_count < b.graph.replayed_blocks  # a replay runs several blocks
    assert a.broken_bond_count > 0
    if name == "sheet":  # rebuilds into the same buffers between replays (the graph is kept)
        assert b.candidates.stats["rebuild_count"] >= 5 and b.candidates.pair_count() > 0
        assert b.graph.capture_count == 1


def test_graph_recaptured_when_launch_arguments_change():
    a = make("sphere")
    b = with_graph(make("sphere"))
    for s in (a, b):
        s.step(200)
    assert b.graph.capture_count == 1
    # Grown candidate buffers (what a rebuild that outgrows the capacity does): the graph must follow.
    for s in (a, b):
        s.candidates = s.finder.build(s.model, s.state, allocate_candidates(
            s.model.particle_count, 2 * s.candidates.capacity, s.device))
        s.step(200)
    assert b.graph.capture_count == 2
    # A new time step (frozen into every launch).
    for s in (a, b):
        s.dt *= 0.5
        s.step(200)
    assert b.graph.capture_count == 3
    for s in (a, b):
        s.step(100)
    assert b.graph.capture_count == 3  # nothing changed: replayed, not captured again
    # Flip repairs refill the candidate and checked-facet buffers in place: no re-capture.
    rows = b.finder.facet_rows
    for _ in range(3):
        for s in (a, b):
            s.candidates = s.finder.update(s.model, s.state, s.candidates)
            s.step(100)
    assert b.candidates.stats["repair_count"] >= 3 and b.finder.facet_rows is rows
    assert b.graph.capture_count == 3
    assert int(b.finder.facet_count.numpy()[0]) == len(b.finder.facets)
    # Checked facets that outgrow their buffer get a new one: the graph must follow. (All five corners one
    # particle: a tie, never violated, so the rows change no decision.)
    for s in (a, b):
        s.finder._store_facets(s.model, np.zeros((rows.shape[0] + 1, 5), np.int32))
        s.step(100)
    assert b.graph.capture_count == 4
    assert_same(arrays(a), arrays(b))


def test_graph_capture_failure_falls_back(monkeypatch):
    """A capture that fails inside the captured block ends cleanly, warns once, and the run goes on
    kernel by kernel with the same results (the captured work never ran)."""
    real = explicit.launch_step

    def failing(*args, **kw):
        if wp.get_device("cpu").is_capturing:
            raise RuntimeError("no graphs here")
        real(*args, **kw)

    monkeypatch.setattr(explicit, "launch_step", failing)
    a = make("sheet")
    b = with_graph(make("sheet"))
    step_loop(a, 100)
    with pytest.warns(RuntimeWarning, match="graph capture failed.*no graphs here"):
        b.step(100)
    assert isinstance(b.graph.failed, RuntimeError) and b.graph.graph is None
    assert not wp.get_device("cpu").is_capturing
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # warned once only
        step_loop(a, 100)
        b.step(100)
    assert b.graph.replay_count == 0
    assert_same(arrays(a), arrays(b))


@pytest.mark.parametrize("graph", [False, True], ids=["plain", "graph"])
def test_restart_exact_with_clock(tmp_path, graph):
    from rmib.io.checkpoint import restore_simulation, write_checkpoint

    straight = make("sheet")
    straight.step(300)
    first = make("sheet")
    if graph:
        with_graph(first)
    first.step(150)
    path = write_checkpoint(tmp_path / "c.h5", first)
    with h5py.File(path) as h:
        assert h["state/clock"][0] == first.state.time  # the clock is saved as a State array
    second = restore_simulation(path)
    assert second.state.clock.numpy()[0] == second.state.time == first.state.time
    if graph:
        with_graph(second)
    second.step(150)
    assert_same(arrays(straight), arrays(second))


def test_restore_sets_clock_from_the_stored_time(tmp_path):
    """The stored float64 time decides; a clock that disagrees (or is missing: an older checkpoint) is reset."""
    from rmib.io.checkpoint import restore_simulation, write_checkpoint

    sim = make("sheet")
    sim.step(50)
    for edit in ("tamper", "delete"):
        path = write_checkpoint(tmp_path / f"{edit}.h5", sim)
        with h5py.File(path, "a") as h:
            if edit == "tamper":
                h["state/clock"][0] = 123.0
            else:
                del h["state/clock"]
        restored = restore_simulation(path)
        assert restored.state.clock.numpy()[0] == restored.state.time == sim.state.time


def test_set_time_reaches_the_kernels_and_a_host_only_write_is_caught():
    sim = Simulation(load_case(None, {**SHEET, "structure": {"kind": "sphere", "radius": 2.0, "center": [4.0, -3.0],
                                                             "velocity": 1.0, "heading_deg": 90.0}}), device="cpu")
    sim.state.set_time(0.5)
    sim.step(1)
    x = sim.state.structure_x.numpy()[0]
    assert x[1] > -3.0 + 0.1  # moved to t = 0.5, not t = 0
    np.testing.assert_allclose(x, host_position(sim.structures, 0, 0.5), atol=1e-5)
    sim.state.time = 2.0  # host mirror only
    with pytest.raises(RuntimeError, match="set_time"):
        sim.check_stable()


def test_one_replay_runs_the_blocks_of_a_step_call():
    """Issue 6: many steps per replay, host work between replays only reading flags. One step() call on a
    sheet at rest is one replay of all its blocks (each ending with the staleness check, counted), and the
    host launches only the first check and the loop's start."""
    sim = with_graph(Simulation(load_case(None, {**SHEET, "load": [], "hold": [], "run.graph": False}), device="cpu"))
    assert sim.finder is not None
    sim.step(30)  # warm-up and capture
    stats = sim.candidates.stats
    before = (stats["check_count"], stats["rebuild_count"], sim.graph.replay_count, sim.graph.replayed_blocks)
    real_launch, real_zero, calls = wp.launch, wp.array.zero_, []

    def counted(fn):
        def wrapper(*args, **kwargs):
            calls.append(args[0] if args else fn)
            return fn(*args, **kwargs)
        return wrapper

    wp.launch, wp.array.zero_ = counted(real_launch), counted(real_zero)
    try:
        sim.step(500)
    finally:
        wp.launch, wp.array.zero_ = real_launch, real_zero
    after = (stats["check_count"], stats["rebuild_count"], sim.graph.replay_count, sim.graph.replayed_blocks)
    assert after[1] == before[1]  # no rebuild: a sheet at rest
    assert after[2] - before[2] == 1 and after[3] - before[3] == 50  # one replay, fifty blocks
    assert after[0] - before[0] == 51  # the host's check before the call, then one after every block
    # that first check (the flag's memset, three displacement kernels, the facet check) and the loop's start
    assert 0 < len(calls) <= 6
    assert sim.state.clock.numpy()[0] == sim.state.time and sim.state.step == 530


def test_graph_switch():
    from rmib.solvers.graph import graph_enabled

    assert load_case(None).run.graph is True
    assert load_case(None, ["run.graph=false"]).run.graph is False
    with pytest.raises(CaseError, match="graph"):
        load_case(None, {"run.graph": "sometimes"})
    assert graph_enabled(True, "cuda:0") and graph_enabled(True, "cuda") and graph_enabled(True, "cpu")
    assert not graph_enabled(False, "cuda:0") and not graph_enabled(False, "cpu")
    assert Simulation(load_case(None, SHEET), device="cpu").graph is not None  # the default steps by graph
    assert make("sheet").graph is None


def write_reference() -> None:
    """Regenerate tests/reference/clock_base.json (only from code whose results are known to be right)."""
    REFERENCE.write_text(json.dumps({name: fingerprint(reference_run(name)) for name in ("sheet", "sphere")},
                                    indent=1) + "\n")


if __name__ == "__main__" and "--write-reference" in sys.argv:
    write_reference()
