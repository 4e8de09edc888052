"""Panels: parts of a structure's surface whose loads are recorded on their own (sim/panels.py).

The kernel's assignment of contacts to panels is checked against the numpy oracle in
tests/test_contacts.py::test_structure_contact_matches_reference; here: the areas against geometry, the
pressures against the crushing law, the outputs and their restart, and bad input."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from rmib.analysis.panels import pressure_area
from rmib.config import CaseError, Structure, load_case
from rmib.forces.structures import PANEL_KERNELS, kernels_for
from rmib.io.plots import NoData, plot_panels
from rmib.io.results import RunDir, read_csv_columns
from rmib.report.build import build_report
from rmib.runner import run_case
from rmib.sim.panels import area_in_box, surface_in_frame
from rmib.simulation import Simulation


@pytest.mark.parametrize("structure,lo,hi,want", [
    # A 45 deg plane heading 30 deg: a band 2 m high of its face across 5 m (exact: planar triangles clipped).
    (dict(kind="plane", slope_deg=45, width=20, heading_deg=30), (-5, -2, -1), (5, 3, 1), 5 * 2 * math.sqrt(2)),
    # The cap 1 m deep at the bottom of a sphere: 2 pi R d.
    (dict(kind="sphere", radius=25), (-30, -30, -25), (30, 30, -24), 2 * math.pi * 25 * 1.0),
    # A cylinder's front strip 2 m wide and 1 m high, heading 120 deg: R 2 asin(w / 2R) dz.
    (dict(kind="cylinder", radius=5, length_below=5, length_above=5, heading_deg=120), (0, -1, -0.5), (10, 1, 0.5),
     5 * 2 * math.asin(0.2) * 1.0),
    # A cone's band of its face 1 m either side of the water line (the frustum's lateral area; not its caps).
    (dict(kind="cone", radius=5, slope_deg=45, length_below=3, length_above=3), (-20, -20, -1), (20, 20, 1),
     2 * math.pi * 5 * 2 / math.sin(math.radians(45))),
])
def test_panel_area_is_the_surface_in_the_box(structure, lo, hi, want):
    # Tolerance: exact for flat faces (1e-9); the tessellations of the curved ones fall short: the cylinder's and
    # the cone's (720 around) by 1e-6, the sphere's (144 x 288) by 1.8e-4 at its pole (3e-4 allowed).
    got = area_in_box(*surface_in_frame(Structure(**structure), None), lo, hi)
    rel = {"plane": 1e-9, "sphere": 3e-4}.get(structure["kind"], 1e-5)
    assert got == pytest.approx(want, rel=rel)


def test_wedge_bow_panel_area_matches_its_faces():
    """A triangulated surface: its own triangles, clipped. The wedge's stem face is a plane, so a box that holds
    all of the stem's width over a height band of it holds the band's area, the height over sin(stem angle),
    times the stem's width (here the box is narrower, so: its width over cos of the entrance)."""
    case = load_case("ship_bow", ["mesh.width=40", "mesh.height=20", "mesh.spacing=2.0", "mesh.refine=[]"])
    sim = Simulation(case, device="cpu")
    s = case.structure[0]
    points, tris = surface_in_frame(s, sim.structures.host["surfaces"][sim.structure_names[0]])
    total = 0.5 * np.linalg.norm(np.cross(points[tris[:, 1]] - points[tris[:, 0]],
                                          points[tris[:, 2]] - points[tris[:, 0]]), axis=1).sum()
    assert area_in_box(points, tris, points.min(axis=0) - 1, points.max(axis=0) + 1) == pytest.approx(total, rel=1e-9)


def _crushing_cylinder(extra=(), duration=2.4, spacing=0.4):
    """A vertical cylinder (R = 2 m, frictionless) pushed at 0.5 m/s into an unbreakable sheet held at its far
    edge (tests/test_contacts.py's crushing set-up), with panels in its frame: x along its heading (+y here),
    y across (-x here). Returns the simulation and its panel sums every 0.01 s: times, normal forces (rows, P)
    and forces (rows, P, 3), interval means."""
    sim = Simulation("default", device="cpu", overrides=[
        "load=[]", "mesh.refine=[]", "mesh.width=12", "mesh.height=6", "mesh.origin=[-6,0]", f"mesh.spacing={spacing}",
        "mesh.lloyd_iterations=5", "bond.breakable=false", "contact.detection=none", "contact.crushing_pressure=1e6",
        "structure.kind='cylinder'", "structure.radius=2.0", "structure.center=[0,-2.05]", "structure.heading_deg=90",
        "structure.velocity=0.5", "structure.friction=0.0", "hold=[{shape='edge', side='top', depth=1.0}]", *extra])
    steps = int(round(0.01 / sim.dt))
    t, fn, f, total = [], [], [], []
    sim.take_panel_sums()
    while sim.state.time < duration:
        sim.step(steps)
        f_sum, fn_sum, _ = sim.take_panel_sums()
        loads, _ = sim.take_load_sums()
        t.append(sim.state.time)
        fn.append(fn_sum / steps)
        f.append(f_sum / steps)
        total.append(loads[:, :3] / steps)
    return sim, np.array(t), np.array(fn), np.array(f), np.array(total)[:, 0]


STRIPS = ("structure.panels=[{name='centre',lo=[0,-0.5,-1],hi=[3,0.5,1],area=0.3},"
          "{name='left',lo=[0,0.5,-1],hi=[3,3,1]},{name='right',lo=[0,-3,-1],hi=[3,-0.5,1]},"
          "{name='front',lo=[0,-3,-1],hi=[3,3,1]}]")


def test_panels_share_the_crushing_load_and_read_the_crushing_pressure():
    """Every contact on the face sits at the cap p_c h 2 r_p, and the band of contacts carries p_c h per metre
    of face (test_contacts.py::test_cylinder_crushing_load_is_p_c_h_w_whatever_the_mesh), so a panel 1 m wide
    across the stagnation line, over its nominal area 1 m x h, reads p_c. Measured (session 32, 0.8-2.4 s): mean
    0.96 p_c, 0.5 s windows 0.82 / 1.13 / 0.95. Tolerance: the mean within 10 %, each window within 25 % (rows of
    particles entering and leaving a panel 2-3 particles wide). The panels that tile the face carry the
    structure's load, interval by interval, to float32 summation (1e-4)."""
    sim, t, fn, f, total = _crushing_cylinder([STRIPS])
    assert kernels_for(sim.structures) is PANEL_KERNELS[False]  # the panels' loop compiled in (only) here
    centre, left, right, front = range(4)
    np.testing.assert_allclose(f[:, left] + f[:, right] + f[:, centre], f[:, front], rtol=0, atol=1e-4 * np.abs(total).max())
    np.testing.assert_allclose(f[:, front], total, rtol=0, atol=1e-4 * np.abs(total).max())
    keep = t > 0.8  # from 0.3 m of indentation on: the centre panel's width in contact
    ratio = fn[keep, centre] / (1e6 * sim.model.thickness * 1.0)
    windows = [ratio[(t[keep] >= a) & (t[keep] < a + 0.5)].mean() for a in np.arange(0.8, t[-1] - 0.25, 0.5)]
    assert ratio.mean() == pytest.approx(1.0, abs=0.10), ratio.mean()
    assert np.all(np.abs(np.array(windows) - 1.0) < 0.25), windows
    # The sides, on which the chord grows later, carry less than the front in every row, and something at the end.
    assert np.all(fn[:, left] <= fn[:, front]) and fn[-1, left] > 0 and fn[-1, right] > 0


def test_a_panel_grid_tiles_its_box():
    """[structure.panel_grid]: counts[0] x counts[1] x counts[2] cells over its box, those off the surface left
    out; the cells' surface areas sum to the box's, and their loads to the load of one panel over the box."""
    grid = "structure.panel_grid={name='g',lo=[-6,-3,-1],hi=[3,3,1],counts=[3,2,2]}"
    whole = "structure.panels=[{name='box',lo=[-6,-3,-1],hi=[3,3,1]}]"
    sim, t, fn, f, total = _crushing_cylinder([grid, whole], duration=1.2, spacing=0.6)
    panels = sim.structures.host["panels"]
    names = [label for _, label in panels["names"]]
    # The cylinder (R = 2 m about the origin) passes through the cells of x from -3 to 3 only: x < -3 is off it.
    assert names == ["box"] + [f"g_{i}_{j}_{k}" for i in (1, 2) for j in (0, 1) for k in (0, 1)]
    area = panels["area"]
    assert area[1:].sum() == pytest.approx(area[0], rel=1e-9)
    np.testing.assert_allclose(f[:, 1:].sum(axis=1), f[:, 0], rtol=0, atol=1e-4 * np.abs(total).max())
    np.testing.assert_allclose(fn[:, 1:].sum(axis=1), fn[:, 0], rtol=0, atol=1e-4 * fn[:, 0].max())
    assert fn[-1, 0] > 0 and np.count_nonzero(fn[-1, 1:]) >= 2


def test_panels_leave_the_physics_bit_for_bit():
    """Panels only read the contacts: a run with them (the panels' kernel variant) steps exactly as one without."""
    with_panels, _, fn, _, _ = _crushing_cylinder([STRIPS], duration=0.6, spacing=0.6)
    without, *_ = _crushing_cylinder([], duration=0.6, spacing=0.6)
    assert fn[-1, 3] > 0  # in contact
    a, b = with_panels.state.numpy(), without.state.numpy()
    for k in a:
        if not k.startswith("panel_"):
            assert np.array_equal(a[k], b[k]), k


def test_panels_csv_summary_and_restart(tmp_path):
    """panels.csv and summary.json's panels from a run, continued exactly by a restart from a checkpoint."""
    case = load_case(None, {"mesh.width": 8, "mesh.height": 6, "mesh.origin": [0, 0], "mesh.refine": [],
                            "mesh.spacing": 1.0, "load": [], "run.duration": 0.4, "run.load_interval": 0.01,
                            "run.output_interval": 0.2, "run.checkpoint_interval": 0.2,
                            "contact.crushing_pressure": 1e6, "hold": [{"shape": "edge", "side": "top"}],
                            "structure": {"kind": "cylinder", "radius": 2.0, "center": [4.0, -2.7],
                                          "heading_deg": 90.0, "velocity": 0.5,
                                          "panels": [{"name": "stem", "lo": [0, -0.5, -1], "hi": [3, 0.5, 1]},
                                                     {"lo": [0, -3, -1], "hi": [3, 3, 1], "area": 2.0}],
                                          "panel_grid": {"lo": [0, -3, -1], "hi": [3, 3, 1], "counts": [1, 3, 2]}}})
    straight = run_case(case, tmp_path / "a", progress=False, crack_map=False)
    panels = straight["structures"]["cylinder"]["panels"]
    assert set(panels) == {"stem", "panel1", *(f"grid_0_{j}_{k}" for j in range(3) for k in range(2))}
    assert panels["panel1"]["area"] == 2.0
    assert 0 < panels["stem"]["surface_area"] < panels["panel1"]["surface_area"]
    # (the step peak is a float32 maximum, the interval means float64 sums)
    assert panels["panel1"]["pressure_step_peak"] >= (1 - 1e-6) * panels["panel1"]["pressure_peak"] > 0
    text = (tmp_path / "a" / "panels.csv").read_text().splitlines()
    assert text[0].split(",")[:3] == ["time", "stem_pressure", "stem_pressure_step_peak"]
    loads = (tmp_path / "a" / "loads.csv").read_text().splitlines()
    assert len(text) == len(loads) > 10
    # The panel round the whole front carries the cylinder's load.
    rows = [dict(zip(text[0].split(","), map(float, r.split(",")))) for r in text[1:]]
    lrows = [dict(zip(loads[0].split(","), map(float, r.split(",")))) for r in loads[1:]]
    fy = np.array([r["fy"] for r in lrows])
    np.testing.assert_allclose([r["panel1_fy"] for r in rows], fy, atol=1e-4 * np.abs(fy).max())
    assert np.count_nonzero(fy[len(fy) // 2:]) >= 3  # loaded after the restart's checkpoint too
    middle = sorted((tmp_path / "a" / "checkpoints").glob("*.h5"))[0]
    run_case(None, tmp_path / "b", progress=False, crack_map=False, restart=middle)
    assert (tmp_path / "b" / "panels.csv").read_text() == (tmp_path / "a" / "panels.csv").read_text()
    summary = json.loads((tmp_path / "b" / "summary.json").read_text())
    assert summary["structures"]["cylinder"]["panels"] == json.loads(json.dumps(panels))
    extremes = straight["structures"]["cylinder"]["extremes"]  # from loads.csv's rows, restored in full
    assert summary["structures"]["cylinder"]["extremes"] == json.loads(json.dumps(extremes))
    assert list(RunDir(tmp_path / "b").panels()) == ["cylinder"]
    assert plot_panels(tmp_path / "b", tmp_path / "panels.png").stat().st_size > 10_000  # with the grid's map
    page = build_report(tmp_path / "b").read_text()
    assert "peak step pressure" in page and "panels.png" in page and "stem" in page
    with pytest.raises(NoData, match="no panels"):
        plot_panels(tmp_path / "a", tmp_path / "none.png", summary={"structures": {"cylinder": {"fx_mean": 0.0}}})


def test_panels_of_two_structures(tmp_path):
    """Panels on two structures (and none on a third): each structure's its own file, summary and CSR slice;
    each's panel over its whole face carries that structure's load."""
    pier = {"kind": "cylinder", "radius": 1.5, "heading_deg": 90.0, "velocity": 0.5}
    face = {"name": "face", "lo": [0, -2, -1], "hi": [2, 2, 1]}
    case = load_case(None, {"mesh.width": 12, "mesh.height": 6, "mesh.origin": [0, 0], "mesh.refine": [],
                            "mesh.spacing": 1.0, "load": [], "run.duration": 0.6, "run.load_interval": 0.02,
                            "run.output_interval": 0.6, "contact.crushing_pressure": 1e6,
                            "hold": [{"shape": "edge", "side": "top"}],
                            "structure": [{**pier, "name": "a", "center": [3.0, -2.2], "panels": [face]},
                                          {**pier, "name": "b", "center": [6.0, -2.2]},
                                          {**pier, "name": "c", "center": [9.0, -2.2],
                                           "panels": [{"name": "left", "lo": [0, 0, -1], "hi": [2, 2, 1]}, face]}]})
    summary = run_case(case, tmp_path / "run", progress=False, crack_map=False)
    assert not (tmp_path / "run" / "panels-b.csv").exists() and "panels" not in summary["structures"]["b"]
    for name, whole in (("a", "face"), ("c", "face")):
        assert set(summary["structures"][name]["panels"]) == ({"face"} if name == "a" else {"left", "face"})
        panels = read_csv_columns(tmp_path / "run" / f"panels-{name}.csv")
        loads = read_csv_columns(tmp_path / "run" / f"loads-{name}.csv")
        assert np.abs(loads["fy"]).max() > 0
        np.testing.assert_allclose(panels[f"{whole}_fy"], loads["fy"], atol=1e-4 * np.abs(loads["fy"]).max())
    c = read_csv_columns(tmp_path / "run" / "panels-c.csv")
    assert set(RunDir(tmp_path / "run").panels()) == {"a", "c"}
    # Its left half is part of the face: every contact pushes the pier back (-y), so the half carries less.
    assert np.all(np.isfinite(c["left_pressure"])) and np.abs(c["left_fy"]).max() > 0
    assert np.all(np.abs(c["left_fy"]) <= np.abs(c["face_fy"]) * (1 + 1e-6))


def test_pressure_area_fit():
    panels = {f"p{k}": {"area": a, "pressure_step_peak": 3e6 * a ** -0.5} for k, a in enumerate((0.1, 0.4, 1.6))}
    fit = pressure_area(panels)
    assert fit["exponent"] == pytest.approx(-0.5, abs=1e-9) and fit["coefficient"] == pytest.approx(3e6, rel=1e-9)
    assert pressure_area({"a": {"area": 1.0, "pressure_step_peak": 1e6}}) is None


@pytest.mark.parametrize("panels,words", [
    ("[{lo=[0,0,0],hi=[1,0,1]}]", ["structure.panels", "y from 0.0 to 0.0", "hi > lo"]),
    ("[{name='a b',lo=[0,0,0],hi=[1,1,1]}]", ["structure.0.panels.0.name", "'a b'", "letters, digits"]),
    ("[{name='a',lo=[0,0,0],hi=[1,1,1]},{name='a',lo=[0,0,0],hi=[1,1,1]}]", ["used twice", "['a']"]),
    ("[{lo=[0,0,0],hi=[1,1,1],area=0}]", ["area", "greater than 0"]),
])
def test_bad_panels_are_named(panels, words):
    with pytest.raises(CaseError) as err:
        load_case("sphere_bow", [f"structure.panels={panels}"])
    for w in words:
        assert w in str(err.value), (w, str(err.value))


def test_bad_panel_grids_are_named():
    for grid, words in (("{lo=[0,0,0],hi=[1,1,1],counts=[1,300,1]}", "300 cells and 1 panels; allowed: at most 256"),
                        ("{lo=[0,0,0],hi=[1,0,1],counts=[1,2,1]}", "structure.panel_grid: lo = "),
                        ("{lo=[0,0,0],hi=[1,1,1],counts=[1,0,1]}", "panel_grid.counts.1 = 0"),
                        ("{name='g',lo=[0,0,0],hi=[1,1,1],counts=[1,2,1]}", None)):
        overrides = [f"structure.panel_grid={grid}", "structure.panels=[{name='g_0_1_0',lo=[0,0,0],hi=[1,1,1]}]"]
        if words is None:  # a panel named as one of the grid's cells
            words = "['g_0_1_0'] used twice"
        with pytest.raises(CaseError) as err:
            load_case("sphere_bow", overrides)
        assert words in str(err.value), (words, str(err.value))


def test_too_many_panels_and_a_box_off_the_surface_are_refused():
    boxes = ",".join(f"{{lo=[0,{k},0],hi=[1,{k + 1},1]}}" for k in range(257))
    with pytest.raises(CaseError, match="structure.panels: 257 panels; allowed: at most 256"):
        load_case("sphere_bow", [f"structure.panels=[{boxes}]"])
    case = load_case("sphere_bow", ["mesh.width=20", "mesh.height=20", "mesh.refine=[]",
                                    "structure.panels=[{name='far',lo=[100,0,0],hi=[101,1,1]}]"])
    with pytest.raises(CaseError, match=r"panels.far .* holds none of the structure's surface"):
        Simulation(case, device="cpu")
