"""Checkpoints and restarts: contents, atomic writes and rotation, bit-identical CPU restarts (API and CLI),
graceful SIGINT."""

from __future__ import annotations

import dataclasses
import json
import os
import signal
import subprocess
import sys
import time

import h5py
import numpy as np
import pytest
import warp as wp

from rmib import Simulation, load_case
from rmib.config import CaseError, case_to_dict
from rmib.io.checkpoint import (CheckpointError, find_checkpoint, list_checkpoints, read_checkpoint,
                                restore_simulation, write_checkpoint)
from rmib.sim.model import State

# A small floe whose centre load breaks bonds within a few hundred steps (so bond_state, slip and
# break times are exercised by the restart), clamped on one edge.
TINY = {"mesh.width": 8, "mesh.height": 6, "mesh.origin": [0, 0], "mesh.refine": [], "mesh.spacing": 1.0,
        "load": [{"shape": "disk", "center": [4, 3], "radius": 1.0, "rate": [0, 0, -2e6]}]}
TINY_SET = ["--set", "mesh.width=8", "--set", "mesh.height=6", "--set", "mesh.origin=[0,0]", "--set",
            "mesh.refine=[]", "--set", "mesh.spacing=1.0", "--set",
            'load=[{shape="disk",center=[4,3],radius=1.0,rate=[0,0,-2e6]}]']


def rmib(*args, check_code=None, **kw):
    proc = subprocess.run([sys.executable, "-m", "rmib.cli", *args], capture_output=True, text=True, timeout=300, **kw)
    if check_code is not None:
        assert proc.returncode == check_code, (proc.returncode, proc.stdout, proc.stderr)
    return proc


# The same floe hit at its edge by a moving sphere (contact, crushing and ice-ice candidates in play).
# A panel on the sphere's lower right quarter carries the panels' sums across the restart.
TINY_STRUCTURE = {**TINY, "load": [], "structure": {"kind": "sphere", "radius": 2.0, "center": [4.0, -1.25],
                                                    "center_z": 1.5, "heading_deg": 90.0, "velocity": 2.0,
                                                    "panels": [{"lo": [-3, -3, -3], "hi": [3, 0, 0]}]}}


# Broken ice: the same floe and sphere with a second floe beside it (floe-floe candidates in play).
TINY_FLOES = {**TINY_STRUCTURE, "mesh.floes": [[[0, 0], [8, 0], [8, 6], [0, 6]], [[0, 7.5], [8, 7.5], [8, 12], [0, 12]]],
              "mesh.floe_thickness": [0.3, 0.45],  # each floe its own thickness
              "contact.ice_ice_crushing_pressure": 5e5}  # and crushed depths in the candidates


# Thickness varying within the floe: a curved rest shape (rest deviations and the normals' tracked side).
# The sphere starts pressed into the ice (contact from the first step); thicker ice there draws a warning.
TINY_VARIED = pytest.param({**TINY_STRUCTURE, "ice.thickness_variation": {"cv": 0.3, "correlation_length": 3.0}},
                           marks=pytest.mark.filterwarnings("ignore:structure 'sphere' overlaps"))


# The floes in waves at full height from the start (the clock drives the surface): a regular one decaying
# into the ice and a seeded sea (its components are rebuilt from the case on restart).
TINY_WAVES = {**TINY_FLOES, "water.waves": [{"amplitude": 0.2, "wavelength": 10.0, "direction_deg": 20.0,
                                             "attenuation": 0.05}],
              "water.wave_spectrum": {"significant_height": 0.2, "peak_period": 4.0, "components": 8, "seed": 3},
              "water.wave_ramp_time": 0.0}


# And with the heave's added mass, driven by the held field's vertical acceleration.
TINY_WAVES_ADDED_MASS = {**TINY_WAVES, "water.heave_added_mass": 0.5}


# The sphere in ice of sea ice's toughness: the bonds' break times carry the cracks' tips across the restart.
TINY_TOUGHNESS = {**TINY_STRUCTURE, "ice.fracture_toughness": 0.15e6}


@pytest.mark.parametrize("overrides", [TINY, TINY_STRUCTURE, TINY_FLOES, TINY_VARIED, TINY_WAVES, TINY_WAVES_ADDED_MASS,
                                       TINY_TOUGHNESS],
                         ids=["patch-load", "sphere", "floes", "varied-thickness", "waves", "waves-added-mass",
                              "fracture-toughness"])
def test_restart_is_bit_identical_cpu(bit_identical_restart, overrides):
    straight = bit_identical_restart(load_case(None, overrides))
    assert straight.broken_bond_count > 0  # the restart must carry damage


@pytest.mark.parametrize("detection", ["grid", "delaunay"])
def test_restart_with_another_skin_selects_the_candidates_afresh(tmp_path, detection):
    """Candidates selected with one skin do not cover a wider skin's reach, so a restart that changes
    contact.skin, or restores a checkpoint that does not say its skin (before session 13), selects them
    afresh; at the same skin the stored candidates are kept as they are."""
    from rmib.dynamic.stats import missed_contacts

    case = load_case(None, {**TINY_STRUCTURE, "contact.detection": detection, "contact.skin": 0.1})
    first = Simulation(case, device="cpu")
    first.step(350)
    path = write_checkpoint(tmp_path / "c.h5", first)
    rebuilds = first.candidates.stats["rebuild_count"]

    same = restore_simulation(path)
    assert np.array_equal(same.candidates.pairs(), first.candidates.pairs())
    assert same.candidates.stats["rebuild_count"] == rebuilds

    wider = restore_simulation(path, run_overrides=["contact.skin=0.8"])
    assert wider.finder.skin == 0.8 and wider.candidates.stats["rebuild_count"] == rebuilds + 1
    narrow, wide = ({tuple(p) for p in s.candidates.pairs()} for s in (first, wider))
    assert narrow < wide  # the wider reach holds more pairs, and every pair the narrow one had
    x, r = wider.positions, wider.model.host["contact_radius"]
    pairs = np.array(sorted(wide))
    assert np.all(np.linalg.norm(x[pairs[:, 1]] - x[pairs[:, 0]], axis=1) < r[pairs[:, 0]] + r[pairs[:, 1]] + 0.8)

    with h5py.File(path, "a") as h:
        del h["extra/candidates/skin"]
    unknown = restore_simulation(path)
    assert unknown.candidates.stats["rebuild_count"] == rebuilds + 1
    # The skin is a search margin: the run goes on as the stored one does, missing no contact.
    first.step(350)
    unknown.step(350)
    assert missed_contacts(unknown.model, unknown.state, unknown.candidates) == 0
    np.testing.assert_allclose(unknown.positions, first.positions, atol=1e-5)
    assert unknown.broken_bond_count == first.broken_bond_count


def test_checkpoint_contents(tmp_path):
    sim = Simulation(load_case(None, TINY), device="cpu")
    sim.step(50)
    path = write_checkpoint(tmp_path / "c.h5", sim, {"history": [{"time": 0.0}]})
    with h5py.File(path) as h:
        assert h.attrs["format"] == "rmib-checkpoint" and h.attrs["step"] == 50 and h.attrs["device"] == "cpu"
        assert h.attrs["rmib_version"] and h.attrs["code_version"].startswith(h.attrs["rmib_version"])
        assert json.loads(h["case"].attrs["json"]) == case_to_dict(sim.case)
        assert np.array_equal(h["mesh/bonds"][()], sim.mesh.bonds)
        assert np.array_equal(h["mesh/points"][()], sim.mesh.points)
        arrays = {f.name for f in dataclasses.fields(State) if isinstance(getattr(sim.state, f.name), wp.array)}
        assert arrays and arrays <= set(h["state"])  # every warp array of State, found generically
    ck = read_checkpoint(path)
    assert ck.step == 50 and ck.time == sim.state.time and ck.run == {"history": [{"time": 0.0}]}
    assert set(ck.extra) == set(sim.extra_state()) and ck.rng is None  # contact candidates, when detected


def _without_case_keys(path, *keys, section="bond"):
    with h5py.File(path, "r+") as h:
        case = json.loads(h["case"].attrs["json"])
        for key in keys:
            del case[section][key]
        h["case"].attrs["json"] = json.dumps(case)


def test_checkpoint_from_before_the_winds_form_drag_restarts_without_it(tmp_path):
    """A checkpoint whose [wind] has no form_drag was written before the wind dragged the faces' freeboard:
    its restart goes on with the top's skin drag alone; a newer one keeps the form drag."""
    sim = Simulation(load_case(None, {**TINY, "wind": {"velocity": [10.0, 0.0]}}), device="cpu")
    assert sim.model.air_form_drag > 0.0
    path = write_checkpoint(tmp_path / "c.h5", sim)
    assert restore_simulation(path).model.air_form_drag == sim.model.air_form_drag
    _without_case_keys(path, "form_drag", section="wind")
    old = restore_simulation(path)
    assert old.case.wind.form_drag == 0.0 and old.model.air_form_drag == 0.0


def test_checkpoint_from_before_the_stencil_weights_restarts_unweighted(tmp_path):
    """A checkpoint whose case has no bond.stencil_weights was written before they existed: its run read the
    unweighted bending stress, and its restart goes on so (c_F the unweighted median); a newer one keeps them.
    Likewise one without bond.edge_flexural_factor (session 25's) restarts with its outline bonds on c_F."""
    sim = Simulation(load_case(None, TINY), device="cpu")
    cal = sim.model.info["calibration"]
    assert sim.case.bond.stencil_weights and sim.model.neighbor_stress_weight.shape == sim.model.neighbor_index.shape
    assert sim.model.flexural_factor == cal["flexural_factor_median"]
    assert sim.model.bond_flexural_scale.shape == (sim.model.bond_count,)
    path = write_checkpoint(tmp_path / "c.h5", sim)
    again = restore_simulation(path)
    np.testing.assert_array_equal(again.model.neighbor_stress_weight.numpy(), sim.model.neighbor_stress_weight.numpy())
    np.testing.assert_array_equal(again.model.bond_flexural_scale.numpy(), sim.model.bond_flexural_scale.numpy())
    _without_case_keys(path, "edge_flexural_factor")
    weighted = restore_simulation(path)
    assert not weighted.case.bond.edge_flexural_factor and weighted.model.bond_flexural_scale.shape == (0,)
    assert weighted.model.neighbor_stress_weight.shape == sim.model.neighbor_index.shape
    _without_case_keys(path, "stencil_weights")
    old = restore_simulation(path)
    assert not old.case.bond.stencil_weights and old.model.neighbor_stress_weight.shape == (0,)
    assert old.model.flexural_factor == cal["flexural_factor_median_unweighted"] != cal["flexural_factor_median"]


def test_checkpoint_from_before_the_crack_planes_restarts_without_them(tmp_path):
    """A checkpoint whose case has no bond.crack_plane was written before the crack planes (session 30): its
    run broke each bond on its own reading, and its restart goes on so; a newer one keeps them. A state
    without particle_crack (cleared every step, so nothing is lost) restores too."""
    sim = Simulation(load_case(None, TINY), device="cpu")
    assert sim.case.bond.crack_plane and sim.model.bond_crack_slots.shape == (sim.model.bond_count,)
    path = write_checkpoint(tmp_path / "c.h5", sim)
    again = restore_simulation(path)
    np.testing.assert_array_equal(again.model.bond_crack_slots.numpy(), sim.model.bond_crack_slots.numpy())
    with h5py.File(path, "r+") as h:
        del h["state"]["particle_crack"]
    assert restore_simulation(path).state.particle_crack.shape == (sim.model.particle_count,)
    _without_case_keys(path, "crack_plane")
    old = restore_simulation(path)
    assert not old.case.bond.crack_plane and old.model.bond_crack_slots.shape == (0,)
    assert old.state.particle_crack.shape == (0,)


def test_checkpoint_from_before_the_panels_restarts(tmp_path):
    """A checkpoint written before the panels (session 32) has no State.panel_* fields; its case has no panels,
    whose sums are then zero (one placeholder row each): it restores with them zeroed."""
    sim = Simulation(load_case(None, TINY_STRUCTURE | {"structure": {**TINY_STRUCTURE["structure"], "panels": []}}),
                     device="cpu")
    sim.step(50)
    path = write_checkpoint(tmp_path / "c.h5", sim)
    with h5py.File(path, "r+") as h:
        for k in [k for k in h["state"] if k.startswith("panel_")]:
            del h["state"][k]
    old = restore_simulation(path)
    assert old.structures.panel_count == 0 and old.state.panel_fn_sum.numpy().tolist() == [0.0]
    sim.step(50)
    old.step(50)
    np.testing.assert_array_equal(old.state.particle_u.numpy(), sim.state.particle_u.numpy())


def test_checkpoint_from_before_the_held_wave_field_restarts(tmp_path):
    """A checkpoint written before the wave field was held between sums (session 33) has no State.wave_held*:
    the restart's first step sums the field afresh, and the run goes on as the uninterrupted one to the hold's
    remainder (a step or two summed at other times: displacements within 1e-6 m; measured 7e-9 m)."""
    sim = Simulation(load_case(None, TINY_WAVES), device="cpu")
    sim.step(157)  # not on a hold's end: the stored field is mid-hold
    path = write_checkpoint(tmp_path / "c.h5", sim)
    with h5py.File(path, "r+") as h:
        del h["state"]["wave_held"], h["state"]["wave_held_time"]
    old = restore_simulation(path)
    assert old.state.wave_held_time.numpy().max() == -1e300
    sim.step(200)
    old.step(200)
    np.testing.assert_allclose(old.state.particle_u.numpy(), sim.state.particle_u.numpy(), rtol=0, atol=1e-6)


def test_checkpoint_errors(tmp_path):
    with pytest.raises(CheckpointError, match="not found"):
        read_checkpoint(tmp_path / "nope.h5")
    bad = tmp_path / "bad.h5"
    with h5py.File(bad, "w") as h:
        h.attrs["x"] = 1
    with pytest.raises(CheckpointError, match="not an rmib checkpoint"):
        read_checkpoint(bad)
    with pytest.raises(CheckpointError, match="holds no checkpoint"):
        find_checkpoint(tmp_path)
    sim = Simulation(load_case(None, TINY), device="cpu")
    path = write_checkpoint(tmp_path / "c.h5", sim)
    with pytest.raises(CaseError, match="only change run"):
        restore_simulation(path, run_overrides=["ice.thickness=0.5"])
    assert restore_simulation(path, run_overrides=["run.duration=3"]).case.run.duration == 3
    # how candidates are found and checked may change too (not the physics or the stored state)
    assert restore_simulation(path, run_overrides=["contact.delaunay_gate=range"]).case.contact.delaunay_gate == "range"
    assert restore_simulation(path, run_overrides=["contact.skin=0.4"]).finder.skin == 0.4


def test_cli_checkpoints_rotate_and_restart_bit_identical(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    rmib("run", "--out", str(a), "--no-progress", *TINY_SET, "--set", "run.duration=0.1", "--set",
         "run.output_interval=0.02", "--set", "run.load_interval=0.02", "--set", "run.checkpoint_interval=0.02", "--set", "run.checkpoint_keep=3",
         check_code=0)
    cks = list_checkpoints(a / "checkpoints")
    assert len(cks) == 3  # 5 written (4 periodic + final), last 3 kept
    assert not [p for p in (a / "checkpoints").iterdir() if p.name.startswith(".")]  # no temp files left
    s = json.loads((a / "summary.json").read_text())
    assert s["broken_bond_count"] > 0 and s["checkpoints"][-1] == f"checkpoints/{cks[-1].name}"
    # Restart from the middle checkpoint into another directory and run to the end.
    rmib("run", "--restart", str(cks[0]), "--out", str(b), "--no-progress", check_code=0)
    end_a, end_b = read_checkpoint(cks[-1]), read_checkpoint(find_checkpoint(b))
    assert end_a.step == end_b.step
    for k in end_a.state:
        assert np.array_equal(end_a.state[k], end_b.state[k]), k
    assert end_a.time == end_b.time
    # Outputs continue: the same history (but wall time) and the same frame list as the straight run.
    ha = [r.split(",")[:-1] for r in (a / "history.csv").read_text().splitlines()]
    hb = [r.split(",")[:-1] for r in (b / "history.csv").read_text().splitlines()]
    assert ha == hb
    assert (a / "particles.pvd").read_text() == (b / "particles.pvd").read_text()
    sb = json.loads((b / "summary.json").read_text())
    assert sb["status"] == "completed" and sb["restarted_at_step"] == read_checkpoint(cks[0]).step
    assert sb["provenance"]["restarted_from"].endswith(cks[0].name)
    # the run's segments: the first start, then the restart, each with the step it started at and its code
    sa = json.loads((a / "summary.json").read_text())
    assert [seg["from_step"] for seg in sa["segments"]] == [0]
    assert [seg["from_step"] for seg in sb["segments"]] == [0, read_checkpoint(cks[0]).step]
    assert all(seg["code_version"] == sb["code_version"] for seg in sb["segments"])
    # A restart that changes a non-run key is refused on one line.
    p = rmib("run", "--restart", str(a), "--out", str(tmp_path / "c"), "--set", "ice.thickness=1", check_code=2)
    assert "run.*" in p.stderr and "Traceback" not in p.stderr


def test_sigint_finishes_chunk_checkpoints_and_exits_130(tmp_path):
    out = tmp_path / "int"
    env = dict(os.environ)
    proc = subprocess.Popen([sys.executable, "-m", "rmib.cli", "run", "--out", str(out), "--no-progress",
                             *TINY_SET[:10], "--set", "run.duration=60", "--set", "run.output_interval=0.01"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    try:
        deadline = time.time() + 120
        while time.time() < deadline and not (out / "history.csv").exists():
            time.sleep(0.1)
        time.sleep(0.5)
        proc.send_signal(signal.SIGINT)
        stdout, stderr = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, (stdout, stderr)
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "interrupted" and "SIGINT" in s["message"]
    assert 0 < s["time"] < 60
    ck = read_checkpoint(find_checkpoint(out))
    assert ck.step == s["steps"]
    assert "rmib run --restart" in stderr
    # The outputs so far include a frame at the stop, and the restart continues from it.
    rows = (out / "history.csv").read_text().strip().splitlines()
    assert float(rows[-1].split(",")[1]) == s["steps"]
    rmib("run", "--restart", str(out), "--no-progress", "--set", f"run.duration={s['time'] + 0.01}", check_code=0)
    s2 = json.loads((out / "summary.json").read_text())
    assert s2["status"] == "completed" and s2["steps"] > s["steps"]


def test_checkpointer_schedule(tmp_path):
    from types import SimpleNamespace

    from rmib.io.checkpoint import Checkpointer

    cfg = SimpleNamespace(checkpoint_interval=0.01, checkpoint_wall_interval=None, checkpoint_keep=2)
    c = Checkpointer(tmp_path, cfg, dt=0.001)
    assert c.every_steps == 10 and c.steps_to_next(3) == 7 and c.steps_to_next(10) == 10
    assert c.due(20, 0.0) and not c.due(21, 0.0) and c.enabled
    wall = Checkpointer(tmp_path, SimpleNamespace(checkpoint_interval=None, checkpoint_wall_interval=5.0,
                                                  checkpoint_keep=1), dt=0.001)
    assert wall.steps_to_next(3) is None and not wall.enabled  # no final checkpoint unless one was written
    assert not wall.due(7, 4.9) and wall.due(7, 5.0)


def test_extra_state_roundtrip_with_nested_keys(tmp_path, monkeypatch):
    got = {}
    extra = {"candidates/pair_i": np.arange(4, dtype=np.int32), "candidates/stats": np.array([1, 2], np.int64),
             "structures": np.ones((2, 3))}
    monkeypatch.setattr(Simulation, "extra_state", lambda self: extra)
    monkeypatch.setattr(Simulation, "restore_extra_state", lambda self, d: got.update(d))
    sim = Simulation(load_case(None, TINY), device="cpu")
    path = write_checkpoint(tmp_path / "c.h5", sim)
    restore_simulation(path)
    assert set(got) == set(extra) and all(np.array_equal(got[k], extra[k]) for k in extra)


def test_graceful_stop_catches_sigterm_then_restores_handler():
    from rmib.interrupt import GracefulStop

    before = signal.getsignal(signal.SIGTERM)
    with GracefulStop() as stop:
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(0.05)
        assert stop.requested and stop.signal_name == "SIGTERM"
        with pytest.raises(KeyboardInterrupt):  # a second signal stops at once
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(0.05)
    assert signal.getsignal(signal.SIGTERM) == before
