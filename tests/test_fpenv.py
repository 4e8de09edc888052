"""Denormals are flushed only while the kernels step, never process-wide (rmib.sim.fpenv)."""

import numpy as np
import pytest
from scipy.spatial import cKDTree

from rmib.config import load_case
from rmib.sim.builder import init_warp, mesh_case
from rmib.sim.fpenv import denormals_flushed, flushed_denormals
from rmib.simulation import Simulation

DENORMAL = np.float32(1e-39)  # below float32's smallest normal, 1.18e-38


def test_flush_only_inside_the_block():
    if not _supported():
        pytest.skip("FTZ/DAZ control is x86-64 glibc only")
    assert not denormals_flushed()
    assert DENORMAL * np.float32(1.0) != 0.0  # IEEE gradual underflow
    with flushed_denormals():
        assert denormals_flushed()
        assert DENORMAL * np.float32(1.0) == 0.0  # DAZ: numpy's SSE arithmetic sees zero
    assert not denormals_flushed()
    assert DENORMAL * np.float32(1.0) != 0.0


def test_simulation_leaves_the_environment_ieee():
    sim = Simulation("default", overrides=["mesh.width=8", "mesh.height=6", "mesh.origin=[0,0]", "mesh.refine=[]",
                                           "mesh.spacing=1.0", "bond.calibrate=false", "load=[]"])
    sim.step(25)
    assert not denormals_flushed()


def test_kdtree_on_a_mesh_that_crashed_under_a_global_flush():
    # This mesh made scipy's cKDTree segfault in the calibration window when FTZ/DAZ was set
    # process-wide at Warp initialisation (before rmib.sim.fpenv).
    case = load_case("inclined_plane", ['mesh.refine=[{kind="band",p0=[0.0,0.0],p1=[0.0,10.0],half_width=14.0,'
                                        'spacing=0.7}]'], quick=True)
    init_warp()  # as a run does before calibrating
    mesh = mesh_case(case)
    pts = np.asarray(mesh.points)
    bnd = np.asarray(mesh.node_is_boundary, dtype=bool)
    dist, _ = cKDTree(pts[bnd]).query(pts)
    assert np.isfinite(dist).all() and dist.max() > 10.0


def _supported() -> bool:
    with flushed_denormals():
        return denormals_flushed()
