"""Tests for rmib.io: atomic writes and ParaView (.vtu/.pvd) output."""

from __future__ import annotations

import json
import os
import xml.etree.ElementTree as ET

import meshio
import numpy as np
import pytest

from rmib.io import PvdWriter, write_bytes_atomic, write_json_atomic, write_text_atomic
from rmib.io import atomic as atomic_mod


# ---------------------------------------------------------------- atomic writes


def _leftovers(d):
    return sorted(p.name for p in d.iterdir() if p.name.startswith("."))


def test_write_bytes_and_text(tmp_path):
    p = tmp_path / "sub" / "a.bin"
    write_bytes_atomic(p, b"\x00\x01abc")
    assert p.read_bytes() == b"\x00\x01abc"
    write_text_atomic(p, "héllo\n")
    assert p.read_text(encoding="utf-8") == "héllo\n"
    assert _leftovers(p.parent) == []


def test_json_numpy_nan_sorted(tmp_path):
    p = tmp_path / "r.json"
    obj = {
        "b": np.float32(1.5),
        "a": np.arange(3, dtype=np.int64),
        "nan": float("nan"),
        "np_nan": np.float64("nan"),
        "inf": np.inf,
        "arr": np.array([[1.0, np.nan], [2.0, 3.0]]),
        "flag": np.bool_(True),
        "t": (np.int32(4), "x"),
    }
    write_json_atomic(p, obj)
    text = p.read_text()
    assert "NaN" not in text and "Infinity" not in text
    back = json.loads(text)
    assert back == {
        "a": [0, 1, 2],
        "arr": [[1.0, None], [2.0, 3.0]],
        "b": 1.5,
        "flag": True,
        "inf": None,
        "nan": None,
        "np_nan": None,
        "t": [4, "x"],
    }
    assert type(back["a"][0]) is int
    # indent=2 and sort_keys
    assert text.startswith('{\n  "a": [')
    assert list(back) == sorted(back)


def test_json_failed_serialisation_keeps_previous_file(tmp_path):
    p = tmp_path / "r.json"
    write_json_atomic(p, {"ok": 1})
    before = p.read_bytes()
    with pytest.raises(TypeError):
        write_json_atomic(p, {"bad": object()})
    assert p.read_bytes() == before
    assert _leftovers(tmp_path) == []


def test_interrupted_write_keeps_previous_file(tmp_path, monkeypatch):
    # Simulate a crash between writing the temp file and the rename.
    p = tmp_path / "r.txt"
    write_text_atomic(p, "old")

    def boom(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(atomic_mod.os, "replace", boom)
    with pytest.raises(KeyboardInterrupt):
        write_text_atomic(p, "new" * 1000)
    monkeypatch.undo()
    assert p.read_text() == "old"
    assert _leftovers(tmp_path) == []


@pytest.mark.skipif(os.name != "posix", reason="POSIX permissions")
def test_atomic_file_mode_is_not_0600(tmp_path):
    p = tmp_path / "m.txt"
    write_text_atomic(p, "x")
    assert p.stat().st_mode & 0o077 == 0o666 & ~_umask() & 0o077
    os.chmod(p, 0o640)
    write_text_atomic(p, "y")  # keeps an existing file's mode
    assert p.stat().st_mode & 0o777 == 0o640


def _umask():
    m = os.umask(0o022)
    os.umask(m)
    return m


# ---------------------------------------------------------------- vtu / pvd


def _frame(n=7, seed=0):
    rng = np.random.default_rng(seed)
    pts = rng.random((n, 3))
    bonds = np.array([[i, i + 1] for i in range(n - 1)] + [[0, n - 1]], dtype=np.int32)
    b = len(bonds)
    pdata = {
        "radius": rng.random(n),
        "velocity": rng.random((n, 3)),
        "id": np.arange(n, dtype=np.int64),
    }
    bdata = {
        "bond_state": np.array([0, 1, 2, 0, 1, 0, 2][:b], dtype=np.int8),
        "bond_stress": rng.random(b),
    }
    return pts, pdata, bonds, bdata


def test_vtu_roundtrip(tmp_path):
    pts, pdata, bonds, bdata = _frame()
    n, b = len(pts), len(bonds)
    w = PvdWriter(tmp_path, name="particles")
    path = w.write_frame(0.25, pts, pdata, bonds, bdata)
    assert path == tmp_path / "particles" / "particles_00000.vtu"
    assert w.frames == [(0.25, "particles/particles_00000.vtu")]

    m = meshio.read(path)
    np.testing.assert_allclose(m.points, pts)
    for k, v in pdata.items():
        np.testing.assert_allclose(m.point_data[k], v)

    assert [c.type for c in m.cells] == ["vertex", "line"]
    np.testing.assert_array_equal(m.cells[0].data.ravel(), np.arange(n))
    np.testing.assert_array_equal(m.cells[1].data, bonds)

    vs, ls = m.cell_data["bond_state"]
    assert len(vs) == n and len(ls) == b
    np.testing.assert_array_equal(vs, -1)
    np.testing.assert_array_equal(ls, bdata["bond_state"])
    assert np.issubdtype(ls.dtype, np.integer)  # state stays an integer array
    vst, lst = m.cell_data["bond_stress"]
    np.testing.assert_array_equal(vst, -1.0)
    np.testing.assert_allclose(lst, bdata["bond_stress"])
    assert _leftovers(tmp_path / "particles") == []


def test_vtu_is_valid_xml_unstructured_grid(tmp_path):
    pts, pdata, bonds, bdata = _frame()
    w = PvdWriter(tmp_path)
    path = w.write_frame(0.0, pts, pdata, bonds, bdata)
    root = ET.parse(path).getroot()
    assert root.tag == "VTKFile" and root.get("type") == "UnstructuredGrid"
    piece = root.find("UnstructuredGrid/Piece")
    assert int(piece.get("NumberOfPoints")) == len(pts)
    assert int(piece.get("NumberOfCells")) == len(pts) + len(bonds)
    # VTK cell type codes: 1 = VTK_VERTEX, 3 = VTK_LINE (checked via meshio's reader)
    m = meshio.read(path)
    assert sum(len(c.data) for c in m.cells) == len(pts) + len(bonds)


def test_pvd_lists_every_frame(tmp_path):
    w = PvdWriter(tmp_path / "out", name="ice")
    times = [0.0, 1e-4, 0.5, 1.0 / 3.0]
    for k, t in enumerate(times):
        pts, pdata, bonds, bdata = _frame(seed=k)
        w.write_frame(t, pts, pdata, bonds, bdata)
        # valid after every frame, not only at close(): a killed run keeps what it wrote
        ds = ET.parse(tmp_path / "out" / "ice.pvd").getroot().findall("Collection/DataSet")
        assert len(ds) == k + 1
    w.close()
    w.close()  # idempotent

    root = ET.parse(tmp_path / "out" / "ice.pvd").getroot()
    assert root.tag == "VTKFile" and root.get("type") == "Collection"
    ds = root.findall("Collection/DataSet")
    assert [float(d.get("timestep")) for d in ds] == times  # exact round-trip
    files = [d.get("file") for d in ds]
    assert files == [f"ice/ice_{k:05d}.vtu" for k in range(len(times))]
    assert w.frames == list(zip(times, files))
    for f in files:
        assert not os.path.isabs(f)
        assert (tmp_path / "out" / f).is_file()
        meshio.read(tmp_path / "out" / f)
    with pytest.raises(RuntimeError):
        w.write_frame(2.0, *_frame())


def test_bad_frame_does_not_touch_pvd(tmp_path):
    w = PvdWriter(tmp_path)
    w.write_frame(0.0, *_frame())
    before = (tmp_path / "particles.pvd").read_bytes()
    pts, pdata, bonds, bdata = _frame()
    with pytest.raises(ValueError):
        w.write_frame(1.0, pts, {"radius": np.ones(3)}, bonds, bdata)  # wrong length
    with pytest.raises(ValueError):
        w.write_frame(1.0, pts, pdata, bonds + 100, bdata)  # index out of range
    with pytest.raises(ValueError):
        w.write_frame(float("nan"), pts, pdata, bonds, bdata)
    assert (tmp_path / "particles.pvd").read_bytes() == before
    assert len(w.frames) == 1
    assert sorted(p.name for p in (tmp_path / "particles").iterdir()) == ["particles_00000.vtu"]


def test_no_bonds_and_2d_points(tmp_path):
    w = PvdWriter(tmp_path)
    pts2 = np.random.default_rng(1).random((5, 2))
    path = w.write_frame(0.0, pts2, {"r": np.ones(5)}, np.zeros((0, 2), int), {"bond_state": np.zeros(0, np.int8)})
    m = meshio.read(path)
    np.testing.assert_allclose(m.points[:, :2], pts2)
    np.testing.assert_array_equal(m.points[:, 2], 0.0)
    assert [c.type for c in m.cells] == ["vertex"]
    np.testing.assert_array_equal(m.cell_data["bond_state"][0], -1)
