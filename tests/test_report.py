"""`rmib report` / `rmib plot` / RunDir: every section from a real tiny run, graceful degradation when
data are absent, clear errors, and (when a Chromium is available) the page renders with no broken image."""

from __future__ import annotations

import importlib.util
import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from rich.console import Console

from rmib import load_case, run_case
from rmib.io.plots import NoData, plot_crack_map, plot_dynamic
from rmib.io.results import RunDir, RunDirError, piece_sizes
from rmib.report import build_report

ROOT = Path(__file__).resolve().parents[1]
TINY = {"mesh.width": 8, "mesh.height": 6, "mesh.origin": [0, 0], "mesh.refine": [], "mesh.spacing": 1.0,
        "load": [{"shape": "disk", "center": [4, 3], "radius": 1.0, "rate": [0, 0, -2e6]}],
        "run.duration": 0.1, "run.output_interval": 0.02, "run.load_interval": 0.02}


def _quiet():
    return Console(stderr=True, quiet=True)


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("run")
    s = run_case(load_case(None, TINY), out, device="cpu", console=_quiet(), progress=False)
    assert s["status"] == "completed" and s["broken_bond_count"] > 0
    return out


def _copy(run_dir, tmp_path, name="copy"):
    dst = tmp_path / name
    shutil.copytree(run_dir, dst, ignore=shutil.ignore_patterns("report", "checkpoints"))
    return dst


def test_run_dir_reader(run_dir):
    run = RunDir(run_dir)
    assert run.case["name"] == "default" and run.provenance["device"] == "cpu"
    assert len(run.history["time"]) == run.summary["frames"] == len(run.frames())
    f = run.frame(-1)
    assert f["points"].shape == (run.summary["particle_count"], 3)
    assert {"bond_state", "break_time", "bond_strain", "bond_axial_force"} <= set(f["bond_data"])
    p = run.pieces()
    assert p["count"] >= 1 and p["particles"].sum() == run.summary["particle_count"]
    assert np.isclose(p["area"].sum(), run.summary["mesh"]["area"])
    assert (run_dir / "crack_map.png").stat().st_size > 10_000  # drawn by the runner at the end


def test_piece_sizes_two_components():
    bonds = np.array([[0, 1], [1, 2], [2, 3], [3, 4]])
    p = piece_sizes(5, bonds, np.array([1, 1, 0, 1], bool), area=np.array([1, 1, 1, 2, 2.0]))
    assert p["count"] == 2 and list(p["particles"]) == [3, 2] and list(p["area"]) == [3.0, 4.0]


def test_report_all_sections(run_dir, tmp_path):
    index = build_report(run_dir, tmp_path / "rep", crack_times=[0.0, 0.05, 0.1])
    text = index.read_text()
    for title in ("Run", "Case &amp; mesh", "Loads", "Panels", "Crack map", "Broken pieces", "Dynamic bonds",
                  "Energy", "Performance", "Files"):
        assert f">{title}</h2>" in text, title
    assert "no structures in this run" in text and "no panels in this run" in text
    assert ("dynamic.png" in text) == (run_dir / "dynamic.csv").exists()  # contact candidates, when detected
    assert "could not be made" not in text
    imgs = [p.name for p in (tmp_path / "rep").glob("*.png")]
    assert {"loads.png", "crack_map.png", "energy.png"} <= set(imgs)
    for name in imgs:
        assert f"src='{name}'" in text
    assert "bond_updates_per_s" in text and "stiffness_factor" in text


def test_report_with_structures_and_dynamic(run_dir, tmp_path):
    d = _copy(run_dir, tmp_path)
    t = np.linspace(0, 0.1, 11)
    rows = "\n".join(f"{x},{1e3 * x},{-2e3 * x},{5e2},{0},{0},{1e2 * x}" for x in t)
    (d / "loads-bow.csv").write_text("time,fx,fy,fz,mx,my,mz\n" + rows + "\n")
    (d / "loads-stern.csv").write_text("time,fx,fy,fz,mx,my,mz\n" + rows + "\n")
    (d / "dynamic.csv").write_text("time,dynamic_bond_count,rebuilds\n" + "\n".join(f"{x},{int(1e3 * x)},{int(x * 50)}" for x in t) + "\n")
    s = json.loads((d / "summary.json").read_text())
    s["structures"] = {"bow": {"fx_mean": 50.0, "fx_peak": 100.0}, "stern": {"fx_mean": 50.0, "fx_peak": 100.0}}
    s.update(dynamic_bond_max_fraction=0.01, rebuild_count=5, rebuild_wall_fraction=0.2,
             pieces={"count": 3, "largest_area": 40.0}, phases={"bonds": 0.6, "integrate": 0.4})
    (d / "summary.json").write_text(json.dumps(s))
    text = build_report(d).read_text()
    assert "no structures in this run" not in text and "bow" in text and "stern" in text
    assert "rebuild_count" in text and "dynamic.png" in text and "largest_area" in text
    assert "integrate" in text and "no per-phase timings" not in text
    assert (d / "report" / "dynamic.png").exists()


def test_report_degrades_when_data_absent(run_dir, tmp_path):
    d = _copy(run_dir, tmp_path)
    for name in ("history.csv", "particles.pvd", "run.pvd", "case.json", "provenance.json"):
        (d / name).unlink()
    shutil.rmtree(d / "particles")
    s = json.loads((d / "summary.json").read_text())
    for k in ("mesh", "provenance", "steps_per_s", "wall_s"):
        s.pop(k, None)
    (d / "summary.json").write_text(json.dumps(s))
    text = build_report(d, embed=True).read_text()
    assert "no case.json" in text and "no particle frames" in text and "could not be made" not in text
    assert "no energy columns" in text


def test_report_on_non_run_dir_names_missing_file(tmp_path):
    p = subprocess.run([sys.executable, "-m", "rmib.cli", "report", str(tmp_path)], capture_output=True, text=True)
    assert p.returncode == 2 and "summary.json is missing" in p.stderr and "Traceback" not in p.stderr
    with pytest.raises(RunDirError, match="not a directory"):
        RunDir(tmp_path / "none")


def test_plot_cli(run_dir, tmp_path):
    from rmib.io.plots import PLOTS

    for what in ("loads", "energy"):
        assert PLOTS[what](run_dir, tmp_path / f"{what}.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    out = tmp_path / "cracks.png"
    p = subprocess.run([sys.executable, "-m", "rmib.cli", "plot", str(run_dir), "cracks", "--out", str(out),
                        "--time", "0.04", "--time", "0.1"], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    moved = tmp_path / "moved.png"
    p = subprocess.run([sys.executable, "-m", "rmib.cli", "plot", str(run_dir), "cracks", "--out", str(moved),
                        "--deformed"], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    assert moved.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and moved.read_bytes() != out.read_bytes()
    d = _copy(run_dir, tmp_path)
    (d / "dynamic.csv").unlink(missing_ok=True)
    p = subprocess.run([sys.executable, "-m", "rmib.cli", "plot", str(d), "dynamic"], capture_output=True, text=True)
    assert p.returncode == 2 and "dynamic.csv" in p.stderr
    p = subprocess.run([sys.executable, "-m", "rmib.cli", "plot", str(run_dir), "bogus"], capture_output=True, text=True)
    assert p.returncode == 2 and "allowed" in p.stderr


def test_crack_map_with_structure_footprint(run_dir, tmp_path):
    d = _copy(run_dir, tmp_path)
    case = json.loads((d / "case.json").read_text())
    case["structure"] = [{"name": "cone", "kind": "sphere", "center": [4, 3], "radius": 1.0, "center_z": 0.0},
                         {"kind": "plane", "center": [1, 3], "width": 2.0, "heading_deg": 180.0}]
    from rmib.io.plots import structure_footprints

    fp = structure_footprints(case)
    assert fp[0] == ("cone", "circle", (4.0, 3.0, 1.0)) and fp[1][1] == "polygon"
    (d / "case.json").write_text(json.dumps(case))
    (d / "dynamic.csv").unlink(missing_ok=True)
    assert plot_crack_map(d, tmp_path / "c.png").stat().st_size > 10_000
    with pytest.raises(NoData):
        plot_dynamic(d, tmp_path / "d.png")


def _browser_ready() -> bool:
    if importlib.util.find_spec("playwright") is None:
        return False
    sys.path.insert(0, str(ROOT / "scripts"))
    try:
        import check_report

        return check_report.find_browser() is not None or bool(list(Path.home().glob(".cache/ms-playwright/chromium*")))
    finally:
        sys.path.pop(0)


@pytest.mark.skipif(not _browser_ready(), reason="no playwright + Chromium here")
def test_report_renders_in_headless_chromium(run_dir, tmp_path):
    sys.path.insert(0, str(ROOT / "scripts"))
    try:
        import check_report
    finally:
        sys.path.pop(0)
    index = build_report(run_dir, tmp_path / "rep")
    shot = tmp_path / "shot.png"
    r = check_report.check(index, shot)
    assert len(r["images"]) >= 3 and r["broken"] == [] and r["errors"] == []
    assert "Crack map" in r["sections"] and shot.stat().st_size > 50_000


def test_run_provenance_and_complete_case(run_dir):
    from rmib.config import Case, build_case

    case = json.loads((run_dir / "case.json").read_text())
    assert set(case) == set(Case.model_fields)  # every section, defaults filled in
    assert set(case["run"]) >= {"duration", "dt", "dt_safety", "checkpoint_interval", "output_format"}
    assert build_case(case) == load_case(None, TINY)  # the resolved case rebuilds the same case
    prov = json.loads((run_dir / "provenance.json").read_text())
    for key in ("rmib_version", "code_version", "git_commit", "python", "versions", "device", "device_name",
                "hostname", "start_time", "dt", "factors", "time_step"):
        assert key in prov, key
    assert prov["versions"]["warp"] and prov["versions"]["numpy"]
    s = json.loads((run_dir / "summary.json").read_text())
    assert prov["dt"] == s["dt"] and prov["factors"] == s["factors"] and s["provenance"] == prov


def test_report_shows_the_ice_and_its_environment(tmp_path):
    """Snow, the brine's strength, the wind and the Earth's rotation appear among the case parameters."""
    case = load_case(None, {**TINY, "ice.snow_thickness": 0.02, "ice.brine": {"volume": 0.05},
                            "wind": {"velocity": [10.0, 0.0]}, "water.latitude_deg": 70.0})
    run_case(case, tmp_path / "run", device="cpu", console=_quiet(), progress=False)
    text = build_report(tmp_path / "run", tmp_path / "rep").read_text()
    for key in ("ice.snow_thickness", "wind.velocity", "wind.form_drag", "water.latitude_deg",
                "flexural strength from the brine"):
        assert key in text, key
    assert "water.turning_angle_deg" in text and "ice.flexural_strength" in text
