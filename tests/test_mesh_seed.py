"""mesh.seed: a reproducible perturbation of the interior nodes (one mesh per repeat of a sweep)."""

import numpy as np
import pytest

from rmib.config import CaseError, load_case
from rmib.mesh import MeshError, RefineRegion, generate_mesh, rectangle_outline
from rmib.sim.builder import mesh_case

OUTLINE = rectangle_outline(20.0, 12.0)


@pytest.fixture(scope="module")
def meshes():
    return {s: generate_mesh(OUTLINE, 1.0, seed=s) for s in (0, 1, 2)}


def test_same_seed_same_mesh(meshes):
    again = generate_mesh(OUTLINE, 1.0, seed=1)
    assert np.array_equal(again.points, meshes[1].points)
    assert np.array_equal(again.bonds, meshes[1].bonds)
    # seed 0 is the unperturbed mesh of before
    assert np.array_equal(generate_mesh(OUTLINE, 1.0).points, meshes[0].points)


def test_different_seed_different_mesh_same_quality(meshes):
    ref = meshes[0].stats()
    for s in (1, 2):
        m = meshes[s]
        assert not np.allclose(m.points, meshes[0].points)
        assert not np.allclose(m.points, meshes[3 - s].points)
        st = m.stats()
        assert st.min_angle_deg >= 25.0
        assert st.edge_length_mean == pytest.approx(ref.edge_length_mean, rel=0.02)
        assert st.area == pytest.approx(240.0, rel=1e-9)
        # boundary nodes do not move: the outline is kept exactly
        on_edge = (np.isclose(m.points[:, 0], 0) | np.isclose(m.points[:, 0], 20)
                   | np.isclose(m.points[:, 1], 0) | np.isclose(m.points[:, 1], 12))
        assert on_edge.sum() == (np.isclose(meshes[0].points[:, 0], 0) | np.isclose(meshes[0].points[:, 0], 20)
                                 | np.isclose(meshes[0].points[:, 1], 0) | np.isclose(meshes[0].points[:, 1], 12)).sum()


def test_seed_with_refinement_keeps_quality():
    r = [RefineRegion(kind="disk", center=(10.0, 6.0), radius=3.0, spacing=0.5)]
    a, b = generate_mesh(OUTLINE, 1.0, refine=r, seed=0), generate_mesh(OUTLINE, 1.0, refine=r, seed=3)
    assert not np.allclose(a.points, b.points)
    assert b.stats().min_angle_deg >= 25.0


def test_seed_from_case_and_bad_seed():
    tiny = {"mesh.width": 8, "mesh.height": 6, "mesh.refine": [], "mesh.spacing": 1.0}
    a = mesh_case(load_case(None, {**tiny, "mesh.seed": 4}))
    b = mesh_case(load_case(None, {**tiny, "mesh.seed": 4}))
    c = mesh_case(load_case(None, tiny))
    assert np.array_equal(a.points, b.points) and not np.allclose(a.points, c.points)
    with pytest.raises(CaseError, match="mesh.seed"):
        load_case(None, {"mesh.seed": -1})
    with pytest.raises(MeshError, match="seed"):
        generate_mesh(OUTLINE, 1.0, seed=-2)
