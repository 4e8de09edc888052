"""CLI contract: outputs of `rmib run`, `rmib mesh`, one-line errors with exit code 2, instability exit 3."""

from __future__ import annotations

import json
import subprocess
import sys
import xml.etree.ElementTree as ET

import pytest

TINY = ["--set", "mesh.width=8", "--set", "mesh.height=6", "--set", "mesh.origin=[0,0]", "--set", "mesh.refine=[]",
        "--set", "mesh.spacing=1.0", "--set", "run.duration=0.05", "--set", "run.output_interval=0.02"]


def rmib(*args, check_code=None):
    proc = subprocess.run([sys.executable, "-m", "rmib.cli", *args], capture_output=True, text=True, timeout=600)
    if check_code is not None:
        assert proc.returncode == check_code, (proc.returncode, proc.stdout, proc.stderr)
    return proc


def test_run_writes_outputs(tmp_path):
    out = tmp_path / "run"
    rmib("run", "--out", str(out), "--no-progress", *TINY, check_code=0)
    s = json.loads((out / "summary.json").read_text())
    for key in ("particle_count", "bond_count", "steps", "dt", "wall_s", "broken_bond_count"):
        assert key in s
    assert s["status"] == "completed" and s["steps"] > 0 and s["particle_count"] > 10
    frames = ET.parse(out / "particles.pvd").getroot().findall(".//DataSet")
    assert len(frames) >= 3
    assert (out / frames[-1].get("file")).exists()
    assert (out / "history.csv").read_text().startswith("time,")


def test_progress_lines_in_a_log(tmp_path):
    """Without a terminal (a log file), `rmib run` prints one plain progress line per output frame."""
    proc = rmib("run", "--out", str(tmp_path / "run"), *TINY, check_code=0)
    lines = [ln for ln in proc.stderr.splitlines() if ln.startswith("t = ") and "ETA" in ln]
    assert len(lines) >= 2, proc.stderr[-2000:]
    assert "of 0.05 s" in lines[-1] and "steps/s" in lines[-1] and "broken bonds" in lines[-1]


def test_thesis_model_runs(tmp_path):
    out = tmp_path / "thesis"
    rmib("run", "--out", str(out), "--no-progress", *TINY, "--set", "bond.model=thesis", "--set",
         "ice.poisson_ratio=0.2", check_code=0)
    s = json.loads((out / "summary.json").read_text())
    assert s["bond_model"] == "thesis" and s["thesis"]["k_s"] > 0


def test_mesh_command_prints_stats():
    proc = rmib("mesh", *TINY[:10], check_code=0)
    assert "nodes" in proc.stdout and "min angle" in proc.stdout


@pytest.mark.parametrize("args, words", [
    (["--set", "ice.thickness=-0.3"], ["ice.thickness", "-0.3", "greater than 0"]),
    (["--set", "ice.thicknes=0.3"], ["ice.thicknes", "unknown key", "did you mean 'thickness'",
                                     "[ice] allows: brine, density, flexural_strength"]),
    (["--set", "mesh.refine=[{kind='disk',center=[0,0],radius=5,spacing=1,spacng=2}]"],
     ["mesh.refine.0.disk.spacng", "did you mean 'spacing'", "[mesh.refine.disk] allows: center, kind, radius"]),
    (["--set", "solver.dt=1"], ["solver", "unknown key", "the top level allows: bond, contact"]),
    (["--set", "run.dt=fast"], ["run.dt", "fast", "'auto'"]),
    # A union key names itself once and every member's allowed values.
    (["--set", "ice.initial_velocity=fast"], ['ice.initial_velocity = "fast"', "valid tuple", "or", "'free_drift'"]),
    (["--set", "contact.ice_ice_crushing_pressure=-5"],
     ["contact.ice_ice_crushing_pressure = -5", "greater than 0", "'off'"]),
    (["--set", "contact.crushing_rate={speed=[0.1,0.05],factor=[2.0,1.0]}"],
     ["contact.crushing_rate.speed", "[0.1, 0.05]", "strictly increasing"]),
    (["--set", "contact.crushing_pressure='off'", "--set", "contact.crushing_rate={speed=[0,0.1],factor=[2,1]}"],
     ["contact.crushing_rate", "crushing_pressure", "'off'"]),
    (["--set", "bond.model=magic"], ["bond.model", "magic", "calibrated"]),
    (["--set", "run.extreme_load_exposures=[3600,0]"], ["run.extreme_load_exposures", "= 0", "greater than 0"]),
    (["--set", "mesh.polygon=[[0,0],[10,10],[10,0],[0,10]]"], ["mesh", "intersect"]),
    (["--set", "bond.model=thesis"], ["poisson_ratio", "0.33", "0.25"]),
    (["--set", "run.dt=inf"], ["run.dt = Infinity", "finite number", "'auto'"]),
    (["--set", "structure.velocity=nan"], ["structure.0.velocity = NaN", "finite number"]),
    (["sphere_bow", "--set", "ice.density=1100"], ["ice.density = 1100", "sinks", "below water.density"]),
    (["--set", "water.depth=0.2"], ["water.depth = 0.2", "draft 0.269 m", "deeper than the draft"]),
    (["--set", "ice.fracture_toughness=-2e5"], ["ice.fracture_toughness = -200000", "greater than 0"]),
    (["--set", "ice.fracture_toughness=2e5", "--set", "bond.model=thesis", "--set", "ice.poisson_ratio=0.2"],
     ["ice.fracture_toughness", "bond.model = 'thesis'", "calibrated bond model only"]),
    (["no_such_case"], ["no_such_case", "presets"]),
])
def test_bad_input_one_line_exit_2(args, words, tmp_path):
    proc = rmib("run", "--out", str(tmp_path / "x"), "--no-progress", *args, check_code=2)
    lines = [line for line in proc.stderr.strip().splitlines() if line.strip()]
    assert len(lines) == 1, proc.stderr
    assert "Traceback" not in proc.stderr
    for w in words:
        assert w.lower() in lines[0].lower(), (w, lines[0])


def test_unstable_run_stops_with_cause_and_keeps_outputs(tmp_path):
    out = tmp_path / "unstable"
    proc = rmib("run", "--out", str(out), "--no-progress", *TINY[:10], "--set", "run.dt=0.01",
                "--set", "run.duration=2", "--set", "run.output_interval=0.05", check_code=3)
    assert "time step" in proc.stderr and "critical" in proc.stderr
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "unstable"
    assert (out / "particles.pvd").exists()


def test_warnings_are_one_line_each(tmp_path):
    """A run dt above the critical bound and a structure that starts in the ice: each one line on stderr,
    no source line of rmib's."""
    proc = rmib("run", "--out", str(tmp_path / "w"), "--no-progress", *TINY[:10], "--set", "run.dt=0.01",
                "--set", "run.duration=0.01",
                "--set", "structure={kind='cylinder', radius=2.0, center=[3.0,-1.5], velocity=0.0}", check_code=None)
    warned = [ln for ln in proc.stderr.splitlines() if ln.startswith("rmib: warning: ")]
    assert any("above the critical time step" in ln for ln in warned), proc.stderr
    assert any("structure 'cylinder' overlaps" in ln for ln in warned), proc.stderr
    assert "warnings.warn" not in proc.stderr and "Simulation(case" not in proc.stderr


def test_validate_quick_json(tmp_path):
    path = tmp_path / "v.json"
    rmib("validate", "--quick", "--only", "T1", "--json", str(path), check_code=0)
    records = json.loads(path.read_text())
    assert {r["name"] for r in records} == {"T1.youngs_modulus", "T1.poisson_ratio"}
    assert set(records[0]) == {"name", "measured", "expected", "unit", "rel_tol", "passed"}


def test_presets_list_with_descriptions_and_print_a_case_file(tmp_path):
    listing = rmib("presets", check_code=0).stdout.splitlines()
    assert len(listing) >= 12 and any(line.startswith("sphere_bow ") and "Table 1" in line for line in listing)
    text = rmib("presets", "cone", check_code=0).stdout
    (tmp_path / "my_cone.toml").write_text(text)  # a user's own copy reads as the preset
    mesh = rmib("mesh", str(tmp_path / "my_cone.toml"), "--set", "mesh.spacing=4", "--set", "mesh.refine=[]",
                check_code=0)
    assert "nodes:" in mesh.stdout
    bad = rmib("presets", "con", check_code=2)
    assert bad.stderr.count("\n") == 1 and "presets 'con': no such preset; presets: broken_ice, cone" in bad.stderr
