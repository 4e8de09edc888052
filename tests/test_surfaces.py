"""Structures given as triangulated surfaces (`structure.kind = "mesh"` from a file, and the built-in
`"wedge_bow"`): the surface kernel against the analytic kinds it must reproduce, file checks, placement,
waterline width and restarts. The kernel against the brute-force numpy oracle is in test_contacts.py
(`WEDGE`).

Tolerances: a flat face as a surface = the analytic plane to 1e-5 of the largest force (float32; the BVH's
closest point and the plane's projection round differently); a faceted sphere's gap lies between the
sphere's and the sphere's plus the polyhedron's largest sag (1e-5 m of float32 slack); placement to 1e-6 m.
"""

from __future__ import annotations

import math

import meshio
import numpy as np
import pytest
from scipy.spatial import ConvexHull
from typer.testing import CliRunner

from rmib import Simulation, load_case
from rmib.cli import app
from rmib.config import CaseError
from rmib.forces.structures import ANALYTIC_KERNELS, LAW_LINEAR, SURFACE_KERNELS, kernels_for
from rmib.io.checkpoint import restore_simulation, write_checkpoint
from rmib.sim.structures import plane_frame, structure_surface
from rmib.sim.surfaces import prepare_surface, signed_volume, waterline_width, wedge_bow

try:
    from tests.test_contacts import PLANE, SPHERE, free_particles, set_state, structure_forces
except ImportError:  # pragma: no cover
    from test_contacts import PLANE, SPHERE, free_particles, set_state, structure_forces


def write_surface(path, points, tris) -> str:
    mesh = meshio.Mesh(np.asarray(points, float), [("triangle", np.asarray(tris))])
    meshio.write(str(path), mesh, **({"binary": True} if str(path).endswith(".stl") else {}))
    return str(path)


def outward(points, tris):
    """A Qhull hull's triangles wound outward (its simplices are not consistently oriented)."""
    tris = np.array(tris)
    c = points.mean(axis=0)
    n = np.cross(points[tris[:, 1]] - points[tris[:, 0]], points[tris[:, 2]] - points[tris[:, 0]])
    flip = np.einsum("ij,ij->i", n, points[tris[:, 0]] - c) < 0
    tris[flip] = tris[flip][:, ::-1]
    return tris


def sphere_surface(radius: float, n: int):
    """A closed polyhedron inscribed in a sphere: the hull of n Fibonacci points."""
    k = np.arange(n) + 0.5
    z = 1.0 - 2.0 * k / n
    phi = math.pi * (1.0 + 5**0.5) * k
    p = radius * np.column_stack([np.sqrt(1 - z**2) * np.cos(phi), np.sqrt(1 - z**2) * np.sin(phi), z])
    return p, outward(p, ConvexHull(p).simplices)


def jittered(sim, rng, dz: float, dx: float = 0.0, touched: bool = False):
    """Random vertical (and x) offsets at rest; touched: every particle was in contact last step (a tiny slip),
    so a deep overlap counts too."""
    n = sim.model.particle_count
    u = np.zeros((n, 3))
    u[:, 2] = rng.uniform(-dz, dz, n)
    u[:, 0] = rng.uniform(-dx, dx, n)
    set_state(sim, u, np.zeros((n, 3)))
    if touched:
        sim.state.structure_contact_slip.assign(np.full((n, 3), 1e-9, np.float32))
    return u


def test_flat_face_as_a_surface_is_the_plane(tmp_path, device):
    """A finite plane and the same rectangle as a two-triangle open surface push every particle in front of
    its middle alike (the surface's normal faces forward and up, like the plane's)."""
    common = [*PLANE, "structure.width=5.0", "contact.crushing_pressure=4e5"]
    plane = free_particles(device, common)
    s = plane.case.structure[0]
    normal, up, across = plane_frame(s)
    corners = np.array([up * la + across * w for la in (-s.length_below, s.length_above)
                        for w in (-0.5 * s.width, 0.5 * s.width)])
    tris = np.array([[0, 1, 3], [0, 3, 2]])
    if np.cross(corners[1] - corners[0], corners[3] - corners[0]) @ normal < 0:
        tris = tris[:, ::-1]  # wound to face the ice
    path = write_surface(tmp_path / "face.obj", corners, tris)
    surf = free_particles(device, [*common, "structure.kind='mesh'", f"structure.file='{path}'"])
    # Two compiled variants of the contact kernel meet here: the plane's has no BVH query compiled in.
    assert kernels_for(plane.structures) is ANALYTIC_KERNELS and kernels_for(surf.structures) is SURFACE_KERNELS
    u = jittered(plane, np.random.default_rng(3), 0.3, 0.6, touched=True)
    jittered(surf, np.random.default_rng(3), 0.3, 0.6, touched=True)
    f_plane, f_surf = structure_forces(plane), structure_forces(surf)
    X = plane.model.particle_X + u
    middle = np.abs(X[:, 1] - s.center[1]) < 0.5 * s.width - 1.0  # a rim away from the side edges
    assert np.count_nonzero(np.linalg.norm(f_plane[middle], axis=1)) >= 4
    scale = np.abs(f_plane).max()
    np.testing.assert_allclose(f_surf[middle], f_plane[middle], atol=1e-5 * scale)
    # The loads on the structure too (all contacts here lie in the middle or nowhere)
    assert np.linalg.norm(f_plane[~middle]) == pytest.approx(np.linalg.norm(f_surf[~middle]), rel=0.05, abs=1e-6 * scale)


def test_faceted_sphere_within_its_sag(tmp_path, device):
    """An inscribed polyhedron's gap is the sphere's plus at most its largest sag (R - the nearest face's
    distance from the centre): with no velocity, crushing or slip the normal force is k (-g), so each
    particle's force is the sphere's less at most k sag, and points the same way to within the facet angle."""
    R = 10.0
    pts, tris = sphere_surface(R, 20000)
    c = pts[tris].mean(axis=1)
    n = np.cross(pts[tris[:, 1]] - pts[tris[:, 0]], pts[tris[:, 2]] - pts[tris[:, 0]])
    sag = R - np.min(np.abs(np.einsum("ij,ij->i", c, n / np.linalg.norm(n, axis=1)[:, None])))
    assert 1e-4 < sag < 0.01
    path = write_surface(tmp_path / "sphere.ply", pts, tris)
    common = [*SPHERE, "structure.velocity=[0,0,0]", "contact.crushing_pressure=off", "contact.restitution=1.0"]
    ana = free_particles(device, common)
    surf = free_particles(device, [*common, "structure.kind='mesh'", f"structure.file='{path}'"])
    jittered(ana, np.random.default_rng(4), 0.12)
    jittered(surf, np.random.default_rng(4), 0.12)
    f_a, f_s = structure_forces(ana), structure_forces(surf)
    k = float(ana.structures.contact_k.numpy()[0])
    na, ns = np.linalg.norm(f_a, axis=1), np.linalg.norm(f_s, axis=1)
    touching = na > k * (sag + 1e-4)  # deeper than the sag: both touch
    assert touching.sum() >= 5
    assert np.all(ns <= na + k * 1e-5) and np.all(na - ns <= k * (sag + 1e-5))
    cos = np.einsum("ij,ij->i", f_a[touching], f_s[touching]) / (na[touching] * ns[touching])
    assert cos.min() > math.cos(3.0 * math.sqrt(8.0 * sag / R))  # facet size ~ sqrt(8 R sag)


def test_wedge_bow_geometry():
    """The built-in bow: a closed convex solid of the asked volume, waterline beam and entrance angle."""
    B, T, F, phi, alpha, Lp = 12.0, 4.0, 3.0, 30.0, 25.0, 10.0
    p, t = wedge_bow(B, T, F, phi, alpha, Lp)
    p2, t2, closed = prepare_surface(p, t)
    assert closed and len(t2) == len(t)
    # The waterline pentagon sheared along the stem and cut square aft: at height z its parallel body is
    # Lp + (z + T) / tan(phi) long, so V = (T + F)(B l_bow / 2 + B Lp) + B (T + F)^2 / (2 tan(phi)).
    bow_length = 0.5 * B / math.tan(math.radians(alpha))
    volume = (T + F) * (0.5 * B * bow_length + B * Lp) + B * (T + F) ** 2 / (2 * math.tan(math.radians(phi)))
    assert signed_volume(p, t) == pytest.approx(volume, rel=1e-12)
    assert waterline_width(p, t, 0.0, np.array([0.0, 1.0, 0.0])) == pytest.approx(B, rel=1e-12)
    # The stem: at the origin on the water line, at x = z / tan(phi) above and below it.
    zs = p[:, 2]
    stem = p[np.abs(p[:, 1]) < 1e-12]
    np.testing.assert_allclose(stem[:, 0], stem[:, 2] / math.tan(math.radians(phi)), atol=1e-12)
    assert set(np.round(zs, 12)) == {-T, F}
    # Waterline entrance: the side from the stem reaches the beam 0.5 B / tan(alpha) aft.
    shoulder = p[(np.abs(p[:, 2]) == T) & (np.abs(p[:, 1] - 0.5 * B) < 1e-12)][:, 0].max()
    assert shoulder == pytest.approx(-T / math.tan(math.radians(phi)) - bow_length)


def test_surface_file_scale_heading_and_orientation(tmp_path):
    """A file in millimetres (scale 0.001), turned 90 deg and wound inside out, is the built-in bow turned 90."""
    bow = dict(width=12.0, length_below=4.0, length_above=3.0, slope_deg=30.0, entrance_deg=25.0, parallel_length=10.0)
    p, t = wedge_bow(12.0, 4.0, 3.0, 30.0, 25.0, 10.0)
    path = write_surface(tmp_path / "bow_mm.obj", 1000.0 * p, t[:, ::-1])
    sets = [f"structure.{k}={v}" for k, v in bow.items()] + ["structure.heading_deg=90"]
    ref = load_case("ship_bow", sets + ["structure.kind='wedge_bow'"]).structure[0]
    mine = load_case("ship_bow", sets + ["structure.kind='mesh'", f"structure.file='{path}'",
                                         "structure.scale=0.001"]).structure[0]
    (pa, ta), (pb, tb) = structure_surface(ref), structure_surface(mine)
    assert signed_volume(pb, tb) == pytest.approx(signed_volume(pa, ta), rel=1e-9) and signed_volume(pa, ta) > 0
    key = lambda q: q[np.lexsort(np.round(q, 6).T)]  # noqa: E731
    np.testing.assert_allclose(key(pb), key(pa), atol=1e-6)
    assert np.ptp(pa[:, 1]) > np.ptp(pa[:, 0])  # heading 90: the bow's length now runs along y


@pytest.mark.parametrize("what,message", [
    ("missing", "structure.file: missing; a 'mesh' structure needs"),
    ("nofile", "no such file"),
    ("notmesh", "meshio cannot read it"),
    ("points", "no triangles or quads"),
    ("wound", "edge(s) join triangles wound against each other"),
    ("nonmanifold", "shared by more than two triangles"),
    ("sphere_with_file", "only a 'mesh' structure reads a file"),
    ("scale", "structure.0.scale = -1.0: Input should be greater than 0"),
])
def test_bad_surface_input_is_named(tmp_path, what, message):
    p, t = wedge_bow(12.0, 4.0, 3.0, 30.0, 25.0, 10.0)
    good = write_surface(tmp_path / "good.obj", p, t)
    sets = {"missing": ["structure.kind='mesh'"],
            "nofile": ["structure.kind='mesh'", f"structure.file='{tmp_path / 'nope.stl'}'"],
            "sphere_with_file": [f"structure.file='{good}'"],
            "scale": ["structure.kind='mesh'", f"structure.file='{good}'", "structure.scale=-1.0"]}.get(what)
    if sets is None:
        bad = tmp_path / f"{what}.obj"
        if what == "notmesh":
            bad = bad.with_suffix(".surface")
            bad.write_text("this is not a surface\n")
        elif what == "points":
            meshio.write(str(bad.with_suffix(".vtu")), meshio.Mesh(p, [("vertex", np.arange(len(p))[:, None])]))
            bad = bad.with_suffix(".vtu")
        elif what == "wound":  # an open square whose two halves face opposite ways
            write_surface(bad, [[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], [[0, 1, 2], [0, 3, 2]])
        else:  # a fin: a third triangle on the first triangle's first edge
            q = np.vstack([p, [[50.0, 50.0, 50.0]]])
            write_surface(bad, q, np.vstack([t, [[t[0, 0], t[0, 1], len(p)]]]))
        sets = ["structure.kind='mesh'", f"structure.file='{bad}'"]
    with pytest.raises(CaseError, match=None) as err:
        load_case("ship_bow", sets)
    assert message in str(err.value), str(err.value)
    assert "\n" not in str(err.value)
    if what == "wound":
        result = CliRunner().invoke(app, ["mesh", "ship_bow", *[a for s in sets for a in ("--set", s)]])
        assert result.exit_code == 2 and message in result.output


def test_closed_surface_of_mixed_winding_is_wound_outward():
    """A closed surface whose triangles are wound any which way (a scan, a careless export) is wound alike
    and outward, each of its parts: a bow with half its triangles flipped, and a sphere beside it inside out."""
    p, t = wedge_bow(12.0, 4.0, 3.0, 30.0, 25.0, 10.0)
    ball, ball_t = sphere_surface(3.0, 500)
    points = np.vstack([p, ball + [0.0, 20.0, 0.0]])
    good = np.vstack([t, ball_t + len(p)])
    mixed = np.vstack([t, ball_t[:, ::-1] + len(p)])
    flip = np.random.default_rng(1).random(len(mixed)) < 0.5
    mixed[flip] = mixed[flip][:, ::-1]
    want = signed_volume(points, good)
    q, tris, closed = prepare_surface(points, mixed)
    assert closed and signed_volume(q, tris) == pytest.approx(want, rel=1e-12) and want > 0
    # every edge now runs both ways: wound alike
    directed = np.concatenate([tris[:, [0, 1]], tris[:, [1, 2]], tris[:, [2, 0]]])
    assert len(np.unique(directed, axis=0)) == len(directed)


def test_relative_file_is_taken_from_the_case_folder(tmp_path, monkeypatch):
    p, t = wedge_bow(12.0, 4.0, 3.0, 30.0, 25.0, 10.0)
    (tmp_path / "hulls").mkdir()
    write_surface(tmp_path / "hulls" / "bow.stl", p, t)
    (tmp_path / "case.toml").write_text('[[structure]]\nkind = "mesh"\nfile = "hulls/bow.stl"\n')
    monkeypatch.chdir("/")
    case = load_case(tmp_path / "case.toml")
    assert case.structure[0].file == str((tmp_path / "hulls" / "bow.stl").resolve())


def test_restart_with_a_surface_is_bit_identical_without_its_file(tmp_path):
    """The surface is stored in the checkpoint: a restart after the file is gone continues bit for bit."""
    p, t = wedge_bow(3.0, 1.0, 1.0, 30.0, 30.0, 2.0)
    path = tmp_path / "bow.obj"
    write_surface(path, p, t)
    case = load_case(None, {"mesh.width": 8, "mesh.height": 6, "mesh.origin": [0, 0], "mesh.refine": [],
                            "mesh.spacing": 1.0, "load": [],
                            "structure": {"kind": "mesh", "file": str(path), "center": [4.0, -0.3],
                                          "heading_deg": 90.0, "velocity": 2.0}})
    straight = Simulation(case, device="cpu")
    straight.step(700)
    assert straight.broken_bond_count > 0 and np.abs(straight.state.structure_f.numpy()).max() >= 0
    first = Simulation(case, device="cpu")
    first.step(350)
    ckpt = write_checkpoint(tmp_path / "c.h5", first)
    path.unlink()
    second = restore_simulation(ckpt)
    second.step(350)
    a, b = straight.state.numpy(), second.state.numpy()
    for k in a:
        assert np.array_equal(a[k], b[k]), k


def test_ship_bow_preset_loads_and_waterline_width():
    full, quick = load_case("ship_bow"), load_case("ship_bow", quick=True)
    s = full.structure[0]
    assert s.kind == "wedge_bow" and quick.run.duration < full.run.duration
    sim_facts = Simulation(quick, device="cpu").structures.host["facts"][0]
    assert sim_facts["waterline_width"] == pytest.approx(s.width, rel=1e-6)
    assert LAW_LINEAR == 0


@pytest.mark.parametrize("kind", ["wedge_bow", "plane"])
def test_turned_structure_is_the_structure_built_at_that_heading(device, kind):
    """A path with headings turns the structure about its reference point: once it has turned 40 deg and
    stopped, it pushes the ice as the same structure built at 40 deg does, and is drawn there."""
    from rmib.forces.structures import update_structures

    try:
        from tests.test_contacts import WEDGE
    except ImportError:  # pragma: no cover
        from test_contacts import WEDGE
    shape = WEDGE if kind == "wedge_bow" else [*PLANE, "structure.width=5.0"]
    turned = free_particles(device, [*shape, "structure.heading_deg=0", "contact.crushing_pressure=4e5",
                                     "structure.path=[[0.0, 3.5, 2.0, 0.05, 0.0], [1.0, 3.5, 2.0, 0.05, 40.0]]"])
    built = free_particles(device, [*shape, "structure.heading_deg=40", "contact.crushing_pressure=4e5",
                                    "structure.path=[[0.0, 3.5, 2.0, 0.05], [1.0, 3.5, 2.0, 0.05]]"])
    for sim in (turned, built):
        sim.state.set_time(2.0)
        jittered(sim, np.random.default_rng(8), 0.3, 0.6, touched=True)
    f_t, f_b = structure_forces(turned), structure_forces(built)
    assert np.count_nonzero(np.linalg.norm(f_b, axis=1)) >= 4
    np.testing.assert_allclose(f_t, f_b, atol=1e-5 * np.abs(f_b).max())
    update_structures(turned.structures, turned.state)
    assert turned.state.structure_turn.numpy()[0] == pytest.approx(
        [math.radians(40.0), 0.0, math.cos(math.radians(40.0)), math.sin(math.radians(40.0))], abs=1e-6)
    (_, p_t, t_t), (_, p_b, t_b) = turned.structure_surfaces()[0], built.structure_surfaces()[0]
    np.testing.assert_allclose(p_t, p_b, atol=1e-9)


def test_turning_path_checks_and_restart(bit_identical_restart):
    with pytest.raises(CaseError, match=r"structure.path: rows of \[4, 5\] values"):
        load_case("ship_bow", ["structure.path=[[0, 0, 0, 0], [1, 1, 0, 0, 10]]"])
    with pytest.raises(CaseError, match="structure.heading_deg = 90.0: the path gives the headings"):
        load_case("ship_bow", ["structure.path=[[0, 0, 0, 0, 0], [1, 1, 0, 0, 10]]"])
    # A small bow turning through a floe: the restart continues bit for bit.
    case = load_case(None, {"mesh.width": 8, "mesh.height": 6, "mesh.origin": [0, 0], "mesh.refine": [],
                            "mesh.spacing": 1.0, "load": [],
                            "structure": {"kind": "wedge_bow", "width": 3.0, "length_below": 1.0, "length_above": 1.0,
                                          "parallel_length": 2.0, "entrance_deg": 30.0,
                                          "path": [[0.0, 4.0, -0.3, 0.0, 90.0], [1.0, 4.5, 1.5, 0.0, 60.0]]}})
    straight = bit_identical_restart(case)
    assert straight.broken_bond_count > 0


def test_loads_csv_records_the_heading(tmp_path):
    import csv

    from rich.console import Console

    from rmib import run_case

    case = load_case(None, {"mesh.width": 8, "mesh.height": 6, "mesh.origin": [0, 0], "mesh.refine": [],
                            "mesh.spacing": 1.0, "load": [], "run.duration": 0.2, "run.load_interval": 0.05,
                            "structure": {"kind": "wedge_bow", "width": 3.0, "length_below": 1.0, "length_above": 1.0,
                                          "parallel_length": 2.0,
                                          "path": [[0.0, 4.0, -0.3, 0.0, 90.0], [1.0, 4.5, 1.5, 0.0, 60.0]]}})
    run_case(case, tmp_path / "r", device="cpu", progress=False, console=Console(quiet=True))
    with open(tmp_path / "r" / "loads.csv") as f:
        rows = list(csv.DictReader(f))
    for r in rows:  # 90 deg turning to 60 over 1 s: the heading at each row's time
        assert float(r["heading_deg"]) == pytest.approx(90.0 - 30.0 * float(r["time"]), abs=1e-4)
    assert len(rows) >= 4
