"""Structures' surfaces (sphere, rectangle), structures.pvd / run.pvd, VTKHDF frames, bond strain fields."""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET

import meshio
import numpy as np
import pytest
from rich.console import Console

from rmib import load_case, run_case
from rmib.io.results import RunDir
from rmib.io.vtk import (SurfacePvdWriter, read_pvd, read_vtkhdf, run_pvd_text, tessellate_frustum,
                         tessellate_rectangle, tessellate_sphere, write_vtkhdf)


def _closed_and_outward(points, tris, center):
    edges = np.sort(np.concatenate([tris[:, [0, 1]], tris[:, [1, 2]], tris[:, [2, 0]]]), axis=1)
    _, counts = np.unique(edges, axis=0, return_counts=True)
    a, b, c = points[tris[:, 0]], points[tris[:, 1]], points[tris[:, 2]]
    n = np.cross(b - a, c - a)
    outward = np.einsum("ij,ij->i", n, (a + b + c) / 3 - center) > 0
    return (counts == 2).all(), outward.all(), 0.5 * np.linalg.norm(n, axis=1).sum()


def test_sphere_is_closed_outward_on_radius():
    c = np.array([1.0, -2.0, 0.5])
    p, t = tessellate_sphere(c, 2.0, n_lat=24, n_lon=48)
    closed, outward, area = _closed_and_outward(p, t, c)
    assert closed and outward
    assert np.allclose(np.linalg.norm(p - c, axis=1), 2.0)
    assert len(p) - (len(t) * 3 // 2) + len(t) == 2  # Euler: V - E + F = 2
    assert area == pytest.approx(4 * np.pi * 4.0, rel=0.01)
    with pytest.raises(ValueError):
        tessellate_sphere(c, -1.0)


@pytest.mark.parametrize("r_top", [3.0, 1.0])  # a cylinder, a cone's frustum
def test_frustum_is_closed_outward_on_radius(r_top):
    c = np.array([1.0, -2.0, 0.0])
    p, t = tessellate_frustum(c, 3.0, r_top, -4.0, 6.0, n_around=64)
    closed, outward, area = _closed_and_outward(p, t, c + [0, 0, 1.0])  # outward from a point on the axis
    assert closed and outward
    r = np.hypot(p[:, 0] - c[0], p[:, 1] - c[1])
    assert np.allclose(r[:64], 3.0) and np.allclose(r[64:128], r_top) and np.allclose(r[-2:], 0.0)
    assert len(p) - (len(t) * 3 // 2) + len(t) == 2  # Euler: V - E + F = 2
    side = np.pi * (3.0 + r_top) * np.hypot(10.0, 3.0 - r_top)
    assert area == pytest.approx(side + np.pi * (9.0 + r_top**2), rel=0.01)
    with pytest.raises(ValueError, match="above its bottom"):
        tessellate_frustum(c, 3.0, 3.0, 1.0, 1.0)


def test_rectangle_extent_and_normal():
    p, t = tessellate_rectangle([0, 0, -1], [1, 1, 0], [0, 0, 1], 4.0, 2.0, n_u=3, n_v=2)
    assert len(p) == 12 and len(t) == 12
    a, b, c = p[t[:, 0]], p[t[:, 1]], p[t[:, 2]]
    n = np.cross(b - a, c - a)
    assert 0.5 * np.linalg.norm(n, axis=1).sum() == pytest.approx(8.0)
    uxv = np.cross(np.array([1, 1, 0]) / np.sqrt(2), [0, 0, 1])
    assert (n @ uxv > 0).all()
    with pytest.raises(ValueError, match="parallel"):
        tessellate_rectangle([0, 0, 0], [1, 0, 0], [2, 0, 0], 1, 1)


def test_structures_pvd_and_run_pvd(tmp_path):
    w = SurfacePvdWriter(tmp_path)
    assert w.write_frame(0.0, []) is None and not w.pvd_path.exists()
    sphere = tessellate_sphere([0, 0, 0], 1.0)
    plane = tessellate_rectangle([3, 0, 0], [1, 0, 0], [0, 1, 0], 2, 2)
    w.write_frame(0.0, [("cone", *sphere), ("wall", *plane)])
    w.write_frame(0.5, [("cone", *sphere), ("wall", *plane)])
    m = meshio.read(tmp_path / w.frames[-1][1])
    assert len(m.cells_dict["triangle"]) == len(sphere[1]) + len(plane[1])
    assert set(np.unique(m.cell_data["structure"][0])) == {0, 1}
    text = run_pvd_text({"particles": [(0.0, "particles/p0.vtu"), (0.5, "particles/p1.vtu")], "structures": w.frames})
    (tmp_path / "run.pvd").write_text(text)
    parts = read_pvd(tmp_path / "run.pvd")
    assert sorted({p for _, _, p in parts}) == [0, 1] and len(parts) == 4
    groups = {d.get("group") for d in ET.fromstring(text).iter("DataSet")}
    assert groups == {"particles", "structures"}


def test_vtkhdf_roundtrip(tmp_path):
    import h5py

    rng = np.random.default_rng(1)
    x = rng.normal(size=(20, 3))
    bonds = np.array([[0, 1], [1, 2], [5, 19]])
    write_vtkhdf(tmp_path / "f.vtkhdf", x, {"v": x * 2, "d": np.arange(20.0)}, bonds, {"bond_state": np.array([0, 1, 2])})
    r = read_vtkhdf(tmp_path / "f.vtkhdf")
    assert np.array_equal(r["points"], x) and np.array_equal(r["bonds"], bonds)
    assert np.array_equal(r["point_data"]["v"], x * 2) and list(r["bond_data"]["bond_state"]) == [0, 1, 2]
    with h5py.File(tmp_path / "f.vtkhdf") as h:  # the layout ParaView's VTKHDF reader expects
        g = h["VTKHDF"]
        assert g.attrs["Type"] == b"UnstructuredGrid" and list(g.attrs["Version"])[0] == 2
        assert g["NumberOfPoints"][0] == 20 and g["NumberOfCells"][0] == 23
        assert len(g["Offsets"]) == 24 and g["Offsets"][-1] == len(g["Connectivity"]) == 26
        assert len(g["CellData/bond_state"]) == 23


def test_runner_vtkhdf_and_bond_fields(tmp_path):
    over = {"mesh.width": 6, "mesh.height": 4, "mesh.origin": [0, 0], "mesh.refine": [], "mesh.spacing": 1.0,
            "run.duration": 0.02, "run.output_interval": 0.01, "run.load_interval": 0.01}
    a, b = tmp_path / "vtu", tmp_path / "hdf"
    quiet = Console(stderr=True, quiet=True)
    run_case(load_case(None, over), a, device="cpu", console=quiet, progress=False, crack_map=False)
    run_case(load_case(None, {**over, "run.output_format": "vtkhdf"}), b, device="cpu", console=quiet,
             progress=False, crack_map=False)
    assert (b / "particles.vtkhdf.series").exists() and not (b / "particles.pvd").exists()
    series = json.loads((b / "particles.vtkhdf.series").read_text())
    assert len(series["files"]) == len(RunDir(a).frames()) >= 3
    fa, fb = RunDir(a).frame(-1), RunDir(b).frame(-1)
    assert np.array_equal(fa["points"], fb["points"]) and np.array_equal(fa["bonds"], fb["bonds"])
    for k in ("bond_state", "bond_strain", "bond_axial_force"):
        assert np.array_equal(fa["bond_data"][k], fb["bond_data"][k]), k
    # bond_strain is (L - L0) / L0 of the displaced frame
    x, bo = fa["points"], fa["bonds"]
    X = x - fa["point_data"]["displacement"]
    L, L0 = np.linalg.norm(x[bo[:, 1]] - x[bo[:, 0]], axis=1), np.linalg.norm(X[bo[:, 1]] - X[bo[:, 0]], axis=1)
    assert np.allclose(fa["bond_data"]["bond_strain"], (L - L0) / L0, atol=1e-6)
    parts = read_pvd(a / "run.pvd")
    assert [f for _, f, _ in parts] == [f for _, f, _ in read_pvd(a / "particles.pvd")]


def test_recorder_writes_structures_into_run_pvd(tmp_path, monkeypatch):
    from rmib.io.plots import plot_crack_map
    from rmib.simulation import Simulation

    def surfaces(self):
        return [("cone", *tessellate_sphere([3.0 + self.state.time, 2.0, 0.0], 1.0))]

    monkeypatch.setattr(Simulation, "structure_surfaces", surfaces)
    over = {"mesh.width": 6, "mesh.height": 4, "mesh.origin": [0, 0], "mesh.refine": [], "mesh.spacing": 1.0,
            "run.duration": 0.02, "run.output_interval": 0.01, "run.load_interval": 0.01}
    run_case(load_case(None, over), tmp_path, device="cpu", console=Console(stderr=True, quiet=True),
             progress=False, crack_map=False)
    parts = read_pvd(tmp_path / "run.pvd")
    n = len(read_pvd(tmp_path / "particles.pvd"))
    assert n >= 3 and [p for _, _, p in parts].count(1) == n and [p for _, _, p in parts].count(0) == n
    s = RunDir(tmp_path).structure_frame(0.02)
    assert s is not None and np.allclose(s["points"][:, 0].mean(), 3.02, atol=1e-6)
    assert plot_crack_map(tmp_path, tmp_path / "c.png").stat().st_size > 10_000
