"""The shipped presets run by name: every quick variant runs end to end through the CLI (CI size).

Checks are on what a user relies on: the run completes, loads.csv and summary.json carry the structure
loads (mean and peak of each component), the ice is actually loaded (the structure pushes: force along
its heading and, on sloping faces, upward on the structure... downward on the ice), cracks are
classified, and the dynamic-bond statistics are written."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from rmib.analysis.loads import run_yaw_balance
from rmib.cli import app
from rmib.config import load_case, preset_names

STRUCTURE_PRESETS = ["sphere_bow", "sphere_bow_deep", "inclined_plane", "vertical_cylinder", "cone"]
# A water-line circle: case_table's crushing bound.
CRUSHING = {"sphere_bow", "sphere_bow_deep", "vertical_cylinder", "broken_ice", "drifting_ice"}
# Floe fields (150 x 100 m): the sphere_bow bow pushed into one; one drifting onto the fixed cylinder.
BROKEN_ICE = ["broken_ice", "drifting_ice"]
# A ship's wedge bow (a triangulated surface) through the thesis' field at 1 m/s for 40 s, and the same bow
# under its own thrust (its speed a result).
SHIP = ["ship_bow", "ship_transit"]
# The same bow moored at its stem, 30 deg off a level-ice drift: it turns under the ice's moment.
MOORED = ["moored_vessel"]


def test_presets_listed_and_valid():
    names = preset_names()
    for p in ["default", *STRUCTURE_PRESETS]:
        assert p in names
        load_case(p)
    for p in STRUCTURE_PRESETS:
        full, quick = load_case(p), load_case(p, quick=True)
        assert full.mesh.width == 150.0 and full.mesh.height == 300.0 and full.run.duration == 70.0
        assert quick.run.duration < full.run.duration and quick.name == f"{p}-quick"
    ship = load_case("ship_bow")
    assert ship.mesh.width == 150.0 and ship.mesh.height == 300.0 and ship.structure[0].kind == "wedge_bow"
    assert ship.structure[0].velocity * ship.run.duration == 40.0 > load_case("ship_bow", quick=True).run.duration
    transit = load_case("ship_transit").structure[0]
    assert transit.velocity == 0.0 and transit.dynamics.bollard_pull > 0 and transit.dynamics.axes == ["along", "across"]
    assert transit.dynamics.per_axis("stiffness")[0] == 0.0 < transit.dynamics.per_axis("stiffness")[1]
    assert {k: v for k, v in transit.model_dump().items() if k not in ("velocity", "dynamics")} == {
        k: v for k, v in ship.structure[0].model_dump().items() if k not in ("velocity", "dynamics")}
    for p in BROKEN_ICE:
        full, quick = load_case(p), load_case(p, quick=True)
        assert full.mesh.floe_field is not None and full.run.duration == 70.0 > quick.run.duration
    assert load_case("broken_ice").structure[0] == load_case("sphere_bow").structure[0]  # the level-ice bow
    drift, pier = load_case("drifting_ice"), load_case("vertical_cylinder").structure[0]
    assert drift.structure[0].velocity == 0.0 and drift.structure[0].radius == pier.radius and not drift.hold
    moored = load_case("moored_vessel")
    bow = moored.structure[0]
    assert bow.kind == "wedge_bow" and bow.dynamics.axes == ["yaw"] and bow.dynamics.initial_yaw_deg == 30.0
    assert bow.center[1] + bow.velocity * moored.run.duration < moored.mesh.height - 10.0  # the drift fits the field
    deep = load_case("sphere_bow_deep").structure[0]
    shallow = load_case("sphere_bow").structure[0]
    assert shallow.center_z == pytest.approx(shallow.radius - 0.5) and deep.center_z == pytest.approx(0.5)


@pytest.mark.parametrize("preset", STRUCTURE_PRESETS + BROKEN_ICE + SHIP + MOORED)
def test_quick_preset_runs(tmp_path, preset):
    out = tmp_path / preset
    result = CliRunner().invoke(app, ["run", preset, "--quick", "--out", str(out), "--no-progress", "--device", "cpu"])
    assert result.exit_code == 0, result.output
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "completed"
    name = summary["structure_names"][0] if "structure_names" in summary else next(iter(summary["structures"]))
    loads = summary["structures"][name]
    for c in ("fx", "fy", "fz", "mx", "my", "mz"):
        assert f"{c}_mean" in loads and f"{c}_peak" in loads
    # Moving +y into the ice (or the ice drifting -y onto it): the ice pushes the structure -y.
    assert loads["fy_mean"] < 0 and loads["fy_peak"] < 0
    # Breaking cycles: at least one counted horizontal peak; the load ratio gives the slope of the face
    # where the ice touches it: the shallow dome 0-11.5 deg, the deep sphere's near-vertical face
    # (88.9 deg at the water line; the ice rides up a little), the plane 45 deg (less with rubble weight), the
    # vertical cylinder 90 - atan(mu) = 76 deg (no vertical load: only friction tilts the resultant), the
    # 45 deg cone 20-60 like the plane.
    b = loads["breaking"]
    assert b["horizontal_peak_count"] >= 1 and b["horizontal_mean"] == pytest.approx(
        float(np.hypot(loads["fx_mean"], loads["fy_mean"])), rel=0.3)
    low, high = {"sphere_bow": (0.0, 20.0), "broken_ice": (0.0, 20.0), "sphere_bow_deep": (60.0, 90.0),
                 "vertical_cylinder": (60.0, 90.0), "drifting_ice": (60.0, 90.0)}.get(preset, (20.0, 60.0))
    assert low < b["effective_slope_deg"] < high
    with open(out / "loads.csv") as f:
        rows = list(csv.DictReader(f))
    assert {"time", "fx", "fy", "fz", "mx", "my", "mz"} <= set(rows[0])
    if preset == "ship_transit":  # driven by its thrust: it makes way into the ice
        speed = np.array([float(r["velocity_along"]) for r in rows])
        assert float(rows[-1]["y"]) - float(rows[0]["y"]) > 5.0 and speed.min() > 0.5
        touching = np.array([float(r["time"]) for r in rows]) >= loads["contact_start_time"]
        assert loads["motion"]["along"]["velocity_mean"] == pytest.approx(speed[touching].mean(), rel=1e-6)
    if preset in MOORED:  # the ice's moment about the stem turns the hull towards the drift (yaw 30 -> 0)
        col = lambda c: np.array([float(r[c]) for r in rows])  # noqa: E731
        dyn = load_case(preset, quick=True).structure[0].dynamics
        assert col("mz").mean() < 0 and col("yaw_rate_deg_per_s")[-1] < 0 and col("yaw_deg")[-1] < dyn.initial_yaw_deg
        assert col("heading_deg")[-1] == pytest.approx(90.0 + col("yaw_deg")[-1])
        bal = run_yaw_balance({c: col(c) for c in ("time", "yaw_deg", "yaw_rate_deg_per_s", "mz")}, dyn)
        assert bal["ice_angular_impulse"] < 0  # the impulse turns it
        assert bal["inertia_rate_change"] + bal["restoring_impulse"] == pytest.approx(bal["ice_angular_impulse"],
                                                                                      rel=0.01)
    fy = np.array([float(r["fy"]) for r in rows])
    # A pushed structure stays in contact; a drifting floe hits the fixed cylinder, is stopped and rebounds
    # (the current brings it back only slowly): a few load intervals per impact.
    assert len(rows) >= 10 and np.count_nonzero(fy) > (2 if preset == "drifting_ice" else len(rows) // 3)
    assert summary["cracks"]["broken_bond_count"] > 0
    assert "dynamic_bond_max_fraction" in summary and summary["rebuild_count"] >= 1
    assert (out / "dynamic.csv").exists() and (out / "particles.pvd").exists()
    # docs/cases.md's table script reads the run back
    table = subprocess.run([sys.executable, str(Path(__file__).resolve().parents[1] / "scripts" / "case_table.py"),
                            str(out)], capture_output=True, text=True, timeout=120)
    assert table.returncode == 0, table.stderr[-2000:]
    assert "| H mean" in table.stdout and "| cracks |" in table.stdout and "| pieces |" in table.stdout
    assert ("| H peaks against ISO with the measured ride-up |" in table.stdout) == (preset == "inclined_plane")
    assert ("| H peaks against ISO's cone breaking load |" in table.stdout) == (preset == "cone")
    assert ("| largest H against the crushing bound p_c h w(t) |" in table.stdout) == (preset in CRUSHING)
    assert ("| floes |" in table.stdout) == (preset in BROKEN_ICE)
    assert ("against Lindqvist |" in table.stdout) == (preset in SHIP)
    assert ("| yaw beyond the path's heading [deg] |" in table.stdout) == (preset in MOORED)
    bad = subprocess.run([sys.executable, str(Path(__file__).resolve().parents[1] / "scripts" / "case_table.py"),
                          str(out), "--structure", "nope"], capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2 and "--structure = 'nope': allowed" in bad.stderr


def test_sea_ice_edge_quick_preset_breaks_the_ice_near_its_edge(tmp_path):
    """The irregular sea entering the ice (sea_ice_edge, quick: a 100 x 6 m strip, H_s = 1 m, T_p = 5.66 s,
    alpha = 0.03 1/m at the peak, 20 s) breaks it, and only where its waves are still high: every crack lies
    within the reach of H_s at A_c, ln(H_s / A_c) / alpha = 51 m (A_c = 0.216 m at the peak's 50 m, the
    beam's flexural strength, tests/test_waves.py), plus 3 flexural lengths. Measured: 52 broken bonds,
    cracks at x = 8.7-19.3 m, 4 rigid pieces (floes of ~9 m) while the bond graph still holds one piece; the
    summary's wave_break_up: reach 19.5 m, half the broken bonds within 11.0 m, 90 % within 18.5 m (session
    33, with the wave field held between sums: the same 52 bonds and cracks as summed every step)."""
    out = tmp_path / "sea"
    result = CliRunner().invoke(app, ["run", "sea_ice_edge", "--quick", "--out", str(out), "--no-progress",
                                      "--device", "cpu"])
    assert result.exit_code == 0, result.output
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "completed" and summary["wave_spectrum"]["components"] == 16
    assert "sea: jonswap H_s = 1 m" in result.output
    reach = np.log(1.0 / 0.216) / 0.03 + 3 * 3.98
    x = [c["centroid"][0] for c in summary["cracks"]["cracks"]]
    assert summary["broken_bond_count"] > 10 and len(x) > 0 and max(x) < reach, (summary["broken_bond_count"], x)
    assert summary["pieces"]["rigid_piece_count"] >= 1
    # The break-up's reach along the sea from its edge (x = 0): the furthest broken bond, within the same bound.
    zone = summary["wave_break_up"]
    assert zone["direction_deg"] == 0.0 and zone["ice_edge"] == 0.0
    assert zone["broken_bond_count"] == summary["broken_bond_count"]
    assert 0 < zone["reach_median"] <= zone["reach_p90"] <= zone["reach"] < reach, zone
    from rmib.report.build import build_report

    assert "summary.json wave_break_up" in build_report(out).read_text()  # in the broken pieces' section
