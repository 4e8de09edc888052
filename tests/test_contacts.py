"""Contact: kernels against the numpy oracles (tests/reference/contacts.py), and the physics tests
T6 (restitution on a plane and a sphere; sliding on a tilted plane iff tan(theta) > mu) and T7
(pieces pushed together with a vertical offset raft instead of locking), physics.md §5.3.

Tolerances: kernels vs float64 oracle 1e-4 of the largest force (float32 arithmetic); restitution
+-0.03 absolute (the contact lasts ~20 steps; the leapfrog samples it); sliding acceleration 2 %.
"""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest
import warp as wp

from rmib.analysis.crushing import crushing_envelope
from rmib.config import CaseError, load_case
from rmib.dynamic.candidates import BruteForceFinder, HashGridFinder, allocate_candidates
from rmib.forces.bonds import eval_bond_forces, eval_normals
from rmib.forces.contacts import eval_ice_contact_forces
from rmib.forces.structures import LAW_HERTZ, LAW_LINEAR, eval_structure_forces, update_structures
from rmib.sim.builder import restitution_damping_ratio
from rmib.sim.model import BOND_BROKEN, BOND_RELEASED
from rmib.sim.structures import host_position, iso_crushing_pressure
from rmib.simulation import Simulation

try:
    from tests.reference import contacts as ref
except ImportError:  # pragma: no cover
    from reference import contacts as ref

DRY = ["water.enabled=false", "run.gravity=0", "load=[]", "mesh.refine=[]", "bond.calibrate=false",
       "mesh.lloyd_iterations=3"]


def free_particles(device, extra=(), width=6.0, height=4.0, spacing=1.0):
    """A small sheet whose bonds are all released: independent sphero-disk particles."""
    sim = Simulation("default", device=device, overrides=[
        *DRY, f"mesh.width={width}", f"mesh.height={height}", "mesh.origin=[0,0]", f"mesh.spacing={spacing}",
        "contact.detection=none", *extra])
    sim.state.bond_state.assign(np.full(sim.model.bond_count, BOND_RELEASED, np.int32))
    sim.state.particle_normal.zero_()
    return sim


def set_state(sim, u=None, v=None):
    if u is not None:
        sim.state.particle_u.assign(np.asarray(u, np.float32))
    if v is not None:
        sim.state.particle_v.assign(np.asarray(v, np.float32))


def set_thickness(sim, kind: str, rng) -> np.ndarray:
    """The particles' thicknesses (float64): the model's ('uniform') or random ones in [0.5 h, 2 h] written
    into the model ('per_particle': floes of their own thickness, seen by the contact kernels)."""
    if kind == "per_particle":
        h = rng.uniform(0.5, 2.0, sim.model.particle_count) * sim.model.thickness
        sim.model.particle_thickness.assign(h.astype(np.float32))
    return sim.model.particle_thickness.numpy().astype(np.float64)


def struct_dict(sim, k=0):
    s = sim.structures
    get = lambda a: a.numpy()[k].astype(np.float64)  # noqa: E731
    name = sim.structure_names[k]
    return {"kind": ["sphere", "plane", "cylinder", "cone", "surface"][int(s.kind.numpy()[k])],
            "surface": s.host["surfaces"].get(name),
            "slope_deg": sim.case.structure[k].slope_deg,
            "centre": sim.state.structure_x.numpy()[k].astype(np.float64),
            "velocity": sim.state.structure_v.numpy()[k].astype(np.float64),
            "radius": float(get(s.radius)), "normal": get(s.plane_normal), "up": get(s.plane_up),
            "across": get(s.plane_across), "extent": get(s.plane_extent), "k_lin": float(get(s.contact_k)),
            "k_hertz": float(get(s.hertz_k)), "mu": float(get(s.friction)), "p_c": float(get(s.crush_pressure)),
            "iso": tuple(get(s.crush_iso)), "turn": tuple(sim.state.structure_turn.numpy()[k, :2].astype(np.float64)),
            "moment_offset": get(s.moment_offset)}


def structure_forces(sim, law=LAW_LINEAR):
    sim.state.particle_f.zero_()
    sim.state.panel_f.zero_()  # (the step's tail clears them: not called here)
    sim.state.panel_fn.zero_()
    update_structures(sim.structures, sim.state)
    eval_structure_forces(sim.model, sim.structures, sim.state, sim.dt, law, sim.model.contact_damping_ratio)
    return sim.state.particle_f.numpy().astype(np.float64)


SPHERE = ["structure.kind='sphere'", "structure.radius=10.0", "structure.center=[3.0,2.0]", "structure.center_z=9.9",
          "structure.velocity=[0.0,0.0,-0.2]"]
PLANE = ["structure.kind='plane'", "structure.center=[3.0,2.0]", "structure.slope_deg=30", "structure.width=3.0",
         "structure.length_below=1.5", "structure.length_above=1.5", "structure.velocity=0.3"]
# A cylinder whose wall crosses the sheet, with its bottom 0.1 m under the sheet's mid-plane: particles pushed
# down by more than that (and their contact points) pass under it.
CYLINDER = ["structure.kind='cylinder'", "structure.radius=2.0", "structure.center=[3.0,2.0]",
            "structure.length_below=0.1", "structure.length_above=2.0", "structure.velocity=[0.2,-0.1,0.0]"]
# An upward-breaking cone (water-line radius 2 m, 40 deg) whose face crosses the sheet, 0.3 m of it below the
# water line along the slope: particles lowered past that pass under it.
CONE = ["structure.kind='cone'", "structure.radius=2.0", "structure.center=[3.0,2.0]", "structure.slope_deg=40",
        "structure.length_below=0.3", "structure.length_above=1.5", "structure.velocity=[0.2,-0.1,0.0]"]

# Rate-dependent crushing: the cap doubles and more between rest and 0.2 m/s, then falls below the static one;
# the filter's time constant near dt, so that this step's speed counts.
RATE = ["contact.crushing_rate={speed=[0.0,0.2,0.5], factor=[1.0,2.5,0.8], filter_time=2e-4}"]

# A small wedge bow (a triangulated surface: Warp's BVH queries) turned 20 deg, its stem and a side crossing the
# sheet; particles deep inside it are out of reach.
WEDGE = ["structure.kind='wedge_bow'", "structure.center=[3.5,2.0]", "structure.center_z=0.05", "structure.width=3.0",
         "structure.slope_deg=30", "structure.entrance_deg=30", "structure.length_below=1.0",
         "structure.length_above=1.0", "structure.parallel_length=1.5", "structure.heading_deg=20",
         "structure.velocity=[0.3,0.1,0.0]"]

# Turning about the reference point (a path with headings): at t = 0 the structure is 0.6 rad round from
# its first heading and turning at 0.5 rad/s (the face's velocity at a contact then has an omega x r part).
TURNING = ["structure.heading_deg=0", "structure.path=[[-1.2, 3.0, 2.0, 0.0, -34.38], [4.0, 3.0, 2.0, 0.0, 114.6]]"]
# Panels in the structure's frame: its left and right halves, the whole, and a low strip (contacts above and
# below its top and across its sides in every geometry).
PANELS = ("structure.panels=[{name='left',lo=[-50,0,-50],hi=[50,50,50]},{name='right',lo=[-50,-50,-50],hi=[50,0,50]},"
          "{name='whole',lo=[-50,-50,-50],hi=[50,50,50]},{name='low',lo=[-50,-1,-50],hi=[50,1.5,-0.02]}]")
# Crushing strength that varies per particle (independent draws: every particle its own cap).
VARIED_CRUSHING = "ice.strength_variation={cv=0.3, correlation_length=0.0, seed=4, crushing=true}"


# ----------------------------------------------------------------------------------------------
# Kernels vs the numpy oracle


# "per_particle": floes of their own thickness, random per particle (set_thickness).
# "iso": ISO's crushing pressure, which a particle of another thickness takes at its own (p_G depends on h).
@pytest.mark.parametrize("geometry,law,thickness", [
    (SPHERE, LAW_LINEAR, "uniform"), (SPHERE, LAW_HERTZ, "uniform"), (PLANE, LAW_LINEAR, "uniform"),
    (CYLINDER, LAW_LINEAR, "uniform"), (CYLINDER, LAW_HERTZ, "uniform"), (CONE, LAW_LINEAR, "uniform"),
    (SPHERE, LAW_HERTZ, "per_particle"), (PLANE, LAW_LINEAR, "per_particle"), (CONE, LAW_LINEAR, "per_particle"),
    (WEDGE, LAW_LINEAR, "uniform"), (WEDGE, LAW_HERTZ, "per_particle"),
    (CYLINDER + ["contact.crushing_pressure='iso'"], LAW_LINEAR, "per_particle"),
    (WEDGE + ["contact.crushing_pressure='iso'"], LAW_LINEAR, "per_particle"),
    (WEDGE + TURNING, LAW_LINEAR, "uniform"), (PLANE + TURNING, LAW_LINEAR, "uniform"),
    (CYLINDER + TURNING, LAW_HERTZ, "uniform"), (CYLINDER + RATE, LAW_LINEAR, "uniform"),
    (PLANE + RATE + ["contact.crushing_pressure='iso'"], LAW_HERTZ, "per_particle"),
    (CYLINDER + RATE + [VARIED_CRUSHING], LAW_LINEAR, "uniform"),
    (WEDGE + [VARIED_CRUSHING, "contact.crushing_pressure='iso'"], LAW_HERTZ, "per_particle")])
def test_structure_contact_matches_reference(device, geometry, law, thickness):
    """Forces, moments, removals and filtered speeds, and the loads of panels that split the contacts across the
    structure's frame (its heading's, turned)."""
    sim = free_particles(device, ["contact.crushing_pressure=4e5", *geometry, PANELS])
    n = sim.model.particle_count
    rng = np.random.default_rng(5)
    h = set_thickness(sim, thickness, np.random.default_rng(17))
    # Put the particles around the structure surface with overlaps up to 5 cm and tilted normals.
    update_structures(sim.structures, sim.state)
    st = struct_dict(sim)
    u = np.zeros((n, 3))
    if st["kind"] == "sphere":
        u[:, 2] = rng.uniform(-0.1, 0.1, n)
    elif st["kind"] in ("cylinder", "cone"):
        # Radial jitter around the wall, and some particles lowered past its bottom.
        u[:, 0] = rng.uniform(-0.3, 0.3, n)
        u[:, 2] = rng.uniform(-0.4, 0.1, n)
    else:
        u[:, 2] = rng.uniform(-0.3, 0.3, n)
        u[:, 1] = rng.uniform(-0.5, 0.5, n)
    v = rng.normal(0, 0.3, (n, 3))
    a = rng.normal(0, 0.15, (n, 3)) + [0, 0, 1]
    a /= np.linalg.norm(a, axis=1)[:, None]
    a[:3] = 0.0  # free hinges lie flat
    slip0 = rng.normal(0, 1e-4, (n, 3))
    crush0 = np.where(rng.random(n) < 0.3, rng.uniform(0, 0.02, n), 0.0)
    fresh = rng.random(n) < 0.4  # not in contact last step: a deep first touch is ignored
    slip0[fresh], crush0[fresh] = 0.0, 0.0
    set_state(sim, u, v)
    sim.state.particle_normal.assign(a.astype(np.float32))
    sim.state.structure_contact_slip.assign(slip0.astype(np.float32))
    sim.state.structure_contact_crush.assign(crush0.astype(np.float32))
    table = sim.case.contact.crushing_rate
    # Filtered indentation speeds before the step: apart (-1) for the fresh contacts, across the table else.
    filtered0 = np.where(fresh, -1.0, rng.uniform(0.0, 0.6, n)).astype(np.float32)
    if table is not None:
        sim.state.structure_contact_rate.assign(filtered0)
    f = structure_forces(sim, law)
    uu = sim.state.particle_u.numpy().astype(np.float64)
    vv = sim.state.particle_v.numpy().astype(np.float64)
    aa = sim.state.particle_normal.numpy().astype(np.float64)
    X = sim.model.particle_X_device.numpy().astype(np.float64)
    r = sim.model.particle_contact_radius.numpy().astype(np.float64)
    mass = sim.model.particle_mass.numpy().astype(np.float64)
    area = sim.model.particle_area.numpy().astype(np.float64)
    s0 = slip0.astype(np.float32).astype(np.float64)
    c0 = crush0.astype(np.float32).astype(np.float64)
    want = np.zeros((n, 3))
    total_f, total_m = np.zeros(3), np.zeros(3)
    contacts, touches = 0, []
    removed = np.zeros(n, bool)
    filtered = np.full(n, -1.0)
    crush = sim.model.particle_crush_factor.numpy().astype(np.float64)
    assert (len(crush) == n and crush.std() > 0.1) if VARIED_CRUSHING in geometry else len(crush) == 0
    for i in range(n):
        rate = None if table is None else {"speed": table.speed, "factor": table.factor, "filtered": float(filtered0[i]),
                                           "blend": min(sim.dt / table.filter_time, 1.0)}
        fi, _, _, c, f_n = ref.structure_contact(X[i] + uu[i], vv[i], aa[i], mass[i], area[i], r[i], h[i], st,
                                            s0[i], c0[i], sim.dt, sim.model.contact_damping_ratio,
                                            hertz=law == LAW_HERTZ, h_ref=sim.model.thickness, rate=rate,
                                            crush_factor=crush[i] if len(crush) else 1.0)
        filtered[i] = filtered0[i] if rate is None else rate["filtered"]
        if isinstance(fi, str):
            removed[i] = True
        elif fi is not None:
            contacts += 1
            touches.append((fi, f_n, c))
            want[i] = fi
            total_f -= fi
            total_m += np.cross(c - (st["centre"] + st["moment_offset"]), -fi)
    assert contacts >= 5, "the set-up must put several particles in contact (random states by particle id)"
    np.testing.assert_array_equal(sim.active == 0, removed)
    scale = np.abs(want).max()
    np.testing.assert_allclose(f, want, atol=1e-4 * scale)
    got_f = sim.state.structure_f.numpy()[0].astype(np.float64)
    got_m = sim.state.structure_m.numpy()[0].astype(np.float64)
    np.testing.assert_allclose(got_f, total_f, atol=1e-4 * np.abs(total_f).max())
    np.testing.assert_allclose(got_m, total_m, atol=1e-4 * np.abs(total_m).max() + 1e-3)
    if table is not None:
        got = sim.state.structure_contact_rate.numpy()
        np.testing.assert_allclose(got[~removed], filtered[~removed], atol=1e-5)
        assert np.count_nonzero((got >= 0) & (got != filtered0)) >= 5  # speeds filtered this step
    heading = sim.structures.host["headings"][0]
    boxes = [(np.array(p.lo), np.array(p.hi)) for p in sim.case.structure[0].panels]
    panel_f, panel_fn = ref.panel_loads(touches, st["centre"], np.arctan2(heading[1], heading[0]) + st["turn"][0], boxes)
    got_f, got_fn = sim.state.panel_f.numpy().astype(np.float64), sim.state.panel_fn.numpy().astype(np.float64)
    assert np.count_nonzero(panel_fn[:3] > 0) >= 2 and np.all(panel_fn[:2] < panel_fn[2])  # the halves split it
    np.testing.assert_allclose(got_f, panel_f, atol=1e-4 * np.abs(total_f).max())
    np.testing.assert_allclose(got_fn, panel_fn, atol=1e-4 * panel_fn.max())
    np.testing.assert_allclose(panel_f[2], total_f, atol=1e-9 * np.abs(total_f).max())  # the whole holds them all


@pytest.mark.parametrize("thickness", ["uniform", "per_particle"])
def test_ice_contact_matches_reference(device, thickness):
    """The pairs' forces, and their touches (the horizontal part of the normal towards the other, summed per
    particle, which shelters the faces from the form drag: a wind's here, so that they are recorded)."""
    sim = free_particles(device, ["contact.detection=brute", "wind={velocity=[10.0,0.0],form_drag=0.2}"],
                         spacing=0.8)
    n = sim.model.particle_count
    rng = np.random.default_rng(5)
    h = set_thickness(sim, thickness, np.random.default_rng(17))
    # Squeeze the sheet by 25 % in x and shake it vertically: edge-on, offset and stacked contacts.
    X = sim.model.particle_X
    u = np.zeros((n, 3))
    u[:, 0] = -0.25 * (X[:, 0] - X[:, 0].mean())
    u[:, 2] = rng.uniform(-0.15, 0.15, n)
    v = rng.normal(0, 0.2, (n, 3))
    set_state(sim, u, v)
    sim.update_candidates(force=True)
    cand = sim.candidates
    m = cand.pair_count()
    assert m > 20
    slip0 = rng.normal(0, 1e-4, (m, 3)).astype(np.float32)
    cand.pair_slip.assign(np.vstack([slip0, np.zeros((cand.capacity - m, 3), np.float32)]))
    sim.state.particle_f.zero_()
    eval_ice_contact_forces(sim.model, sim.state, cand, sim.dt)
    f = sim.state.particle_f.numpy().astype(np.float64)
    uu = sim.state.particle_u.numpy().astype(np.float64)
    vv = sim.state.particle_v.numpy().astype(np.float64)
    Xd = sim.model.particle_X_device.numpy().astype(np.float64)
    r = sim.model.particle_contact_radius.numpy().astype(np.float64)
    mass = sim.model.particle_mass.numpy().astype(np.float64)
    want, want_touch = np.zeros((n, 3)), np.zeros((n, 3))
    touching = partial = 0
    for p, (i, j) in enumerate(cand.pairs()):
        dx = (Xd[j] - Xd[i]) + (uu[j] - uu[i])
        fi, _ = ref.ice_contact(dx, vv[j] - vv[i], np.zeros(3), np.zeros(3), r[i], r[j], mass[i], mass[j],
                                (h[i], h[j]), sim.model.ice_contact_k, sim.model.contact_damping_ratio,
                                sim.model.friction_ice_ice, slip0[p].astype(np.float64), sim.dt, Xd[j] - Xd[i],
                                h_ref=sim.model.thickness)
        if fi is not None:
            touching += 1
            want[i] += fi
            want[j] -= fi
        # The cover: 1 in contact, 1 - g/s nearly, s = min(h, the rest gap).
        a, mean_h = ref.disk_normal(np.zeros(3)), 0.5 * (h[i] + h[j])
        cores = max(r[i] - h[i] / 2, 0.0), max(r[j] - h[j] / 2, 0.0)
        g, normal = ref.disk_pair_gap(dx, a, a, *cores, mean_h)
        g_rest = ref.disk_pair_gap(Xd[j] - Xd[i], a, a, *cores, mean_h)[0]
        g -= min(g_rest, 0.0)
        reach = min(mean_h, max(g_rest, 0.0))
        if g < reach or g < 0.0:
            cover = 1.0 if g <= 0.0 else 1.0 - g / reach
            partial += 0.0 < cover < 1.0
            want_touch[i, :2] += cover * normal[:2]
            want_touch[j, :2] -= cover * normal[:2]
    assert touching > 10 and partial > 5
    np.testing.assert_allclose(f, want, atol=1e-4 * np.abs(want).max())
    np.testing.assert_allclose(sim.state.particle_touch.numpy(), want_touch, atol=1e-5)
    assert np.abs(want_touch[:, :2]).max() > 0.5 and not want_touch[:, 2].any()


def test_ice_contact_crushing_matches_reference(device):
    """contact.ice_ice_crushing_pressure: each pair elastic beyond its crushed depth up to p h 2 min(r), the
    excess overlap crushed (kernel vs tests/reference/contacts.py, random thicknesses and crushed depths)."""
    sim = free_particles(device, ["contact.detection=brute", "contact.ice_ice_crushing_pressure=3e5"], spacing=0.8)
    n = sim.model.particle_count
    rng = np.random.default_rng(8)
    h = set_thickness(sim, "per_particle", np.random.default_rng(17))
    X = sim.model.particle_X
    u = np.zeros((n, 3))
    u[:, 0] = -0.08 * (X[:, 0] - X[:, 0].mean())  # squeezed, but not through the boundary particles
    u[:, 2] = rng.uniform(-0.05, 0.05, n)
    set_state(sim, u, rng.normal(0, 0.2, (n, 3)))
    sim.update_candidates(force=True)
    cand = sim.candidates
    m = cand.pair_count()
    slip0 = rng.normal(0, 1e-5, (m, 3)).astype(np.float32)
    crush0 = np.where(rng.random(m) < 0.5, rng.uniform(0, 0.03, m), 0.0).astype(np.float32)
    pad = cand.capacity - m
    cand.pair_slip.assign(np.vstack([slip0, np.zeros((pad, 3), np.float32)]))
    cand.pair_crush.assign(np.concatenate([crush0, np.zeros(pad, np.float32)]))
    sim.state.particle_f.zero_()
    eval_ice_contact_forces(sim.model, sim.state, cand, sim.dt)
    f = sim.state.particle_f.numpy().astype(np.float64)
    crush = cand.pair_crush.numpy()[:m].astype(np.float64)
    uu, vv = sim.state.particle_u.numpy().astype(np.float64), sim.state.particle_v.numpy().astype(np.float64)
    Xd = sim.model.particle_X_device.numpy().astype(np.float64)
    r = sim.model.particle_contact_radius.numpy().astype(np.float64)
    mass = sim.model.particle_mass.numpy().astype(np.float64)
    area = sim.model.particle_area.numpy().astype(np.float64)
    k_ref = sim.model.ice_contact_k / sim.model.thickness
    want, want_crush = np.zeros((n, 3)), crush0.astype(np.float64).copy()
    capped = 0
    for p, (i, j) in enumerate(cand.pairs()):
        dx = (Xd[j] - Xd[i]) + (uu[j] - uu[i])
        fi, _, c = ref.ice_contact_crushing(dx, vv[j] - vv[i], r[i], r[j], mass[i], mass[j], area[i], area[j],
                                            (h[i], h[j]), k_ref * 0.5 * (h[i] + h[j]), sim.model.contact_damping_ratio,
                                            sim.model.friction_ice_ice, slip0[p].astype(np.float64), want_crush[p],
                                            3e5, sim.dt, Xd[j] - Xd[i])
        assert not isinstance(fi, str), "the set-up crushes no particle through"
        capped += c > want_crush[p]
        want_crush[p] = c
        if fi is not None:
            want[i] += fi
            want[j] -= fi
    assert capped >= 5, "several pairs must reach the cap"
    np.testing.assert_allclose(crush, want_crush, atol=1e-6)
    np.testing.assert_allclose(f, want, atol=1e-4 * np.abs(want).max())
    assert (sim.active == 1).all()


@pytest.mark.parametrize("model", [[], ["bond.model=thesis", "ice.poisson_ratio=0.2"]], ids=["calibrated", "thesis"])
def test_static_and_dynamic_bonds_in_one_launch(device, model):
    """The step launches static bonds and contact candidates as one kernel (docs/gpu.md): it must give what
    the static-bond launch followed by the contact launch gives (forces, bond states, slips)."""
    sim = Simulation("default", device=device, overrides=[
        *DRY, "mesh.width=6.0", "mesh.height=4.0", "mesh.origin=[0,0]", "mesh.spacing=0.8",
        "contact.detection=brute", *model])
    n, nb = sim.model.particle_count, sim.model.bond_count
    rng = np.random.default_rng(11)
    X = sim.model.particle_X
    u = np.zeros((n, 3))
    u[:, 0] = -0.2 * (X[:, 0] - X[:, 0].mean())  # squeezed: broken bonds in compression, pairs in contact
    u[:, 2] = rng.uniform(-0.1, 0.1, n)
    set_state(sim, u, rng.normal(0, 0.2, (n, 3)))
    # Intact, broken (friction) and released bonds; the released ones leave their pairs to the contact law.
    sim.state.bond_state.assign(rng.choice([0, BOND_BROKEN, BOND_RELEASED], nb, p=[0.4, 0.3, 0.3]).astype(np.int32))
    sim.update_candidates(force=True)
    cand = sim.candidates
    assert cand.pair_count() > 20
    eval_normals(sim.model, sim.state)
    results = []
    for fused in (True, False):
        state, pairs = sim.state.clone(), copy.copy(cand)
        pairs.pair_slip = wp.clone(cand.pair_slip)
        state.particle_f.zero_()
        if fused:
            eval_bond_forces(sim.model, state, sim.dt, pairs)
        else:
            eval_bond_forces(sim.model, state, sim.dt)
            eval_ice_contact_forces(sim.model, state, pairs, sim.dt)
        results.append((state.particle_f.numpy(), state.bond_state.numpy(), state.bond_slip.numpy(),
                        pairs.pair_slip.numpy()))
    (f1, b1, s1, p1), (f2, b2, s2, p2) = results
    np.testing.assert_array_equal(b1, b2)
    assert np.any(p2 != 0), "some pairs must be in contact (a slip spring set)"
    for a, b in ((f1, f2), (s1, s2), (p1, p2)):
        np.testing.assert_allclose(a, b, rtol=1e-5, atol=1e-6 * max(np.abs(b).max(), 1e-30))


def test_thick_sheet_at_rest_carries_no_contact_force(device):
    # h = 0.5 m on a 0.3 m mesh: the rims of second neighbours overlap at rest; they must not push.
    sim = free_particles(device, ["ice.thickness=0.5", "contact.detection=brute"], spacing=0.3, width=3.0, height=2.0)
    sim.update_candidates(force=True)
    assert sim.candidates.pair_count() > 0
    sim.state.particle_f.zero_()
    eval_ice_contact_forces(sim.model, sim.state, sim.candidates, sim.dt)
    assert not np.any(sim.state.particle_f.numpy())


def test_iso_crushing_pressure():
    # ISO 19906 p_G for h = 0.3 m: 2.72 MPa at w = 10 m and 2.42 MPa at w = 20 m with C_R = 2.8 MPa.
    for w in (10.0, 20.0, 50.0):
        assert iso_crushing_pressure(0.3, w) == pytest.approx(ref.iso_crushing_pressure(0.3, w), rel=1e-12)
    assert 2.3e6 < iso_crushing_pressure(0.3, 20.0) < 2.8e6
    assert iso_crushing_pressure(0.3, 50.0) < iso_crushing_pressure(0.3, 10.0)


def test_crushing_caps_the_contact_pressure(device):
    # A vertical wall driven 10 cm into held particles: every particle's force is capped at p_c h 2 r_p.
    p_c = 1.0e6
    sim = free_particles(device, ["structure.kind='plane'", "structure.slope_deg=90", "structure.center=[-0.6,2.0]",
                                  "structure.heading_deg=0", "structure.velocity=1.0", "structure.width=10",
                                  f"contact.crushing_pressure={p_c}", "hold=[{shape='box', fix=['x']}]"])
    sim.advance(0.2)
    f = sim.state.particle_f.numpy().astype(np.float64)
    r = sim.model.host["contact_radius"]
    cap = p_c * sim.model.thickness * 2.0 * r
    touching = np.abs(f[:, 0]) > 0
    assert touching.sum() >= 3
    assert np.all(np.abs(f[touching, 0]) <= cap[touching] * (1 + 1e-5))
    capped = np.isclose(np.abs(f[:, 0]), cap, rtol=1e-5)
    assert capped.sum() >= 1
    assert np.all(sim.state.structure_contact_crush.numpy()[capped] > 0)


def _cylinder_crushing_ratio(device, spacing, mu, R=2.0, v=0.5, p_c=1.0e6, duration=3.0, extra=()):
    """H(t) / p_c h (w(t) + 2 mu delta(t)) every 0.01 s for a vertical cylinder pushed into an unbreakable sheet."""
    sim = Simulation("default", device=device, overrides=[
        *extra, "load=[]", "mesh.refine=[]", "mesh.width=16", "mesh.height=8", "mesh.origin=[-8,0]",
        f"mesh.spacing={spacing}", "mesh.lloyd_iterations=5", "bond.breakable=false", "contact.detection=none",
        f"contact.crushing_pressure={p_c}", "structure.kind='cylinder'", f"structure.radius={R}",
        f"structure.center=[0,{-R - 0.05}]", "structure.heading_deg=90", f"structure.velocity={v}",
        f"structure.friction={mu}", "hold=[{shape='edge', side='top', depth=1.0}]"])
    steps = int(round(0.01 / sim.dt))
    t, h = [], []
    while sim.state.time < duration:
        sim.step(steps)
        t.append(sim.state.time)
        h.append(-sim.structure_loads()[0, 1])
    t = np.array(t)
    env = crushing_envelope(t, 0.05 / v, v, R, 0.0, p_c, sim.model.thickness, friction=mu)
    keep = t > 0.05 / v + 0.4  # from ~0.2 m of indentation on, a few particles wide
    return t[keep], np.array(h)[keep] / env[keep], sim


def test_cylinder_crushing_load_is_p_c_h_w_whatever_the_mesh(device):
    # A vertical cylinder (R = 2 m) driven 1.5 m into an unbreakable sheet held at its far edge: every
    # particle touching the face sits at the cap, so the global load follows p_c h [w(delta) + 2 mu delta],
    # the chord w carrying the normal pressure and the friction mu adding along the arc (analysis.crushing).
    # A particle is removed once crushed its area over 2 r_p deep, so the band of particles in contact
    # carries p_c h per metre of face at any mesh size. Measured (session 14, 3 s): mean ratio 1.016 / 1.002 at
    # spacings 0.4 / 0.6 m with mu = 0.25, 1.009 / 0.990 with mu = 0 (0.92 at 0.7-0.8 m, where the 2.8 m chord
    # is 3-4 particles). With the old removal depth r_p + h/2 the ratio grew with refinement: 1.08 / 1.23 /
    # 1.36 of p_c h w at 0.8 / 0.5 / 0.35 m with mu = 0.25 over 4 s.
    # Tolerance: the mean within 10 %, each 0.5 s window (rows of particles entering and leaving) within 25 %.
    means = {}
    for spacing, mu in ((0.4, 0.25), (0.6, 0.0)):
        t, ratio, sim = _cylinder_crushing_ratio(device, spacing, mu)
        windows = [ratio[(t >= a) & (t < a + 0.5)].mean() for a in np.arange(t[0], t[-1] - 0.25, 0.5)]
        assert ratio.mean() == pytest.approx(1.0, abs=0.10), (spacing, mu, ratio.mean())
        assert np.all(np.abs(np.array(windows) - 1.0) < 0.25), (spacing, mu, windows)
        assert (sim.active == 0).sum() >= 3, (spacing, (sim.active == 0).sum())  # crushed through some
        means[spacing] = ratio.mean()
    assert abs(means[0.4] - means[0.6]) < 0.10, means


def test_crushing_strength_follows_the_strength_field(device):
    """ice.strength_variation.crushing: the cylinder's crushing load scales by the field's factor where it
    crushes. A field constant over the sheet (l = 10 km, f = 1.063) scales the load by f; one varying over
    l = 1.5 m (cv 0.3) gives the uniform load times the mean factor of the particles crushed through.
    Measured (session 22, spacing 0.6 m, mu = 0): 1.0627 for 1.063; 0.633 for a crushed mean of 0.605.
    Tolerance: 1 % (constant: only the cap changes); 10 % (the crushed-through particles stand for the ones
    in contact at each moment)."""
    _, uniform, _ = _cylinder_crushing_ratio(device, 0.6, 0.0)
    for var, tol in (("{cv=0.2, correlation_length=1e4, seed=3, crushing=true}", 0.01),
                     ("{cv=0.3, correlation_length=1.5, seed=3, crushing=true}", 0.10)):
        _, ratio, sim = _cylinder_crushing_ratio(device, 0.6, 0.0, extra=[f"ice.strength_variation={var}"])
        f = sim.model.particle_crush_factor.numpy().astype(np.float64)
        crushed = sim.active == 0
        assert crushed.sum() >= 5 and len(f) == sim.model.particle_count
        assert ratio.mean() / uniform.mean() == pytest.approx(f[crushed].mean(), rel=tol), var
    assert f[crushed].mean() < 0.8  # the varying field crushed weak ice here: the test sees the field
    plain = Simulation("default", device=device, overrides=["ice.strength_variation={cv=0.3, correlation_length=1.5}"])
    assert plain.model.particle_crush_factor.shape == (0,) and plain.model.bond_strength.shape[0] > 0


@pytest.mark.parametrize("bad, words", [
    ({"speed": [0.0], "factor": [1.0]}, ["1 speed(s)", "two or more"]),
    ({"speed": [0.0, 0.1], "factor": [1.0, 2.0, 3.0]}, ["3 factor(s)", "one factor per speed"]),
    ({"speed": [0.0, 0.1, 0.1], "factor": [1.0, 2.0, 3.0]}, ["speed = [0.0, 0.1, 0.1]", "strictly increasing"]),
    ({"speed": [-0.1, 0.1], "factor": [1.0, 2.0]}, ["crushing_rate.speed.0", "-0.1", "greater than or equal to 0"]),
    ({"speed": [0.0, 0.1], "factor": [0.0, 2.0]}, ["crushing_rate.factor.0", "greater than 0"]),
    ({"speed": [0.0, 0.1], "factor": [1.0, 2.0], "filter_time": -1}, ["filter_time", "-1", "greater than 0"]),
    ({"speed": [0.0, 0.1], "factor": [1.0, 2.0], "filter": 1}, ["filter", "unknown key", "filter_time"]),
])
def test_bad_crushing_rate_is_named(bad, words):
    with pytest.raises(CaseError) as info:
        load_case("vertical_cylinder", {"contact.crushing_rate": bad})
    msg = str(info.value)
    assert "\n" not in msg and all(w in msg for w in words), msg


def test_rate_dependent_crushing_load_is_the_table_factor_at_the_speed(device):
    """contact.crushing_rate: a rigid cylinder crushing into the held sheet at a steady speed v carries the
    rate-independent load times the table's factor at v (the contacts' indentation speed is the face's; the
    filter passes a steady speed unchanged). The table doubles-and-more the cap up to 0.3 m/s and falls to
    the static cap by 0.4: factor 1.6 at 0.2 m/s, 1.0 at 0.5 m/s. Measured (session 19, spacing 0.6 m): mean
    ratios 1.59 and 1.06 of the rate-independent run's. Tolerance: 0.1 on each (the indentation speed of a
    particle in the elastic sheet is not quite the face's)."""
    table = "contact.crushing_rate={speed=[0.0,0.3,0.4],factor=[1.6,1.6,1.0]}"
    for v, duration, factor in ((0.2, 2.5, 1.6), (0.5, 2.0, 1.0)):
        _, plain, _ = _cylinder_crushing_ratio(device, 0.6, 0.25, v=v, duration=duration)
        _, rated, sim = _cylinder_crushing_ratio(device, 0.6, 0.25, v=v, duration=duration, extra=[table])
        assert rated.mean() / plain.mean() == pytest.approx(factor, abs=0.1), (v, rated.mean(), plain.mean())
        speeds = sim.state.structure_contact_rate.numpy()
        touching = speeds >= 0
        assert touching.sum() >= 3 and np.median(speeds[touching]) == pytest.approx(v, rel=0.2), speeds[touching]
    assert sim.model.info["structures"][0]["crushing_rate"] == {"speed": [0.0, 0.3, 0.4], "factor": [1.6, 1.6, 1.0],
                                                                "filter_time": 0.02}  # summary.json's model facts


# ----------------------------------------------------------------------------------------------
# T6: restitution and sliding


def _bounce(sim, v0=1.0, axis=2):
    """Restitution of the particles that hit: |v_out.n| / |v_in.n| after the contact ends."""
    v = np.zeros((sim.model.particle_count, 3))
    v[:, axis] = -v0
    set_state(sim, v=v)
    for _ in range(400):
        sim.step(5)
        if np.all(sim.velocities[:, axis] > 0) and np.all(np.abs(sim.structure_loads()[0, :3]) == 0):
            break
    return sim.velocities[:, axis] / v0


@pytest.mark.parametrize("e", [0.2, 0.5])
def test_t6_restitution_on_plane(device, e):
    # Free particles 1 mm above a horizontal plane, falling at 1 m/s.
    sim = free_particles(device, ["structure.kind='plane'", "structure.slope_deg=0.001", "structure.center=[3,2]",
                                  "structure.velocity=0", "structure.width=20", "structure.length_above=20",
                                  "structure.length_below=20", "structure.heading_deg=0",
                                  "structure.friction=0", f"contact.restitution={e}"])
    u = np.zeros((sim.model.particle_count, 3))
    u[:, 2] = 0.5 * sim.model.thickness + 1e-3  # rim bottom 1 mm above the plane through z = 0
    set_state(sim, u)
    ratio = _bounce(sim)
    assert np.allclose(ratio, e, atol=0.03), ratio


def test_t6_restitution_on_sphere(device):
    e = 0.3
    sim = free_particles(device, ["structure.kind='sphere'", "structure.radius=2.0", "structure.center=[3.0,2.0]",
                                  "structure.center_z=-2.0", "structure.velocity=0", "structure.friction=0",
                                  f"contact.restitution={e}"])
    # Keep the particle above the sphere top: it falls onto the pole along the normal.
    X = sim.model.particle_X
    top = int(np.argmin(np.hypot(X[:, 0] - 3.0, X[:, 1] - 2.0)))
    u = np.zeros((sim.model.particle_count, 3))
    u[:, 2] = 5.0
    u[top, 0:2] = [3.0 - X[top, 0], 2.0 - X[top, 1]]
    u[top, 2] = 0.5 * sim.model.thickness + 1e-3
    set_state(sim, u)
    v = np.zeros((sim.model.particle_count, 3))
    v[top, 2] = -1.0
    set_state(sim, v=v)
    for _ in range(400):
        sim.step(5)
        if sim.velocities[top, 2] > 0 and not np.any(sim.structure_loads()[0, :3]):
            break
    assert sim.velocities[top, 2] == pytest.approx(e, abs=0.03)


def test_restitution_damping_ratio():
    """The dashpot ratio for a set restitution, checked by integrating the no-pull contact law directly.

    physics.md §5.2's unclamped ratios (0.59 / 0.36 / 0.22 for e = 0.1 / 0.3 / 0.5) bounce higher once the
    force may not pull; the clamped law needs larger ratios."""
    for e, unclamped in ((0.1, 0.59), (0.3, 0.36), (0.5, 0.22)):
        zeta = restitution_damping_ratio(e)
        assert zeta > unclamped
        # Unit mass and stiffness, unit approach speed, tiny steps of the exact damped oscillator.
        x, v, dt = 0.0, 1.0, 1e-5
        while True:
            a = -(x + 2 * zeta * v)
            if a >= 0 and x > 0:  # the force would pull: contact over
                break
            v += a * dt
            x += v * dt
        assert -v == pytest.approx(e, abs=2e-3)


@pytest.mark.parametrize("theta,slides", [(10.0, False), (20.0, True)])
def test_t6_sliding_iff_tan_theta_above_mu(device, theta, slides):
    mu, g = 0.25, 9.81
    sim = free_particles(device, ["structure.kind='plane'", f"structure.slope_deg={theta}", "structure.center=[3,2]",
                                  "structure.velocity=0", "structure.width=30", "structure.length_above=30",
                                  "structure.length_below=30", "structure.heading_deg=0", f"structure.friction={mu}",
                                  "run.gravity=9.81", "contact.restitution=0.1"])
    n = sim.model.particle_count
    normal, up = sim.structures.plane_normal.numpy()[0].astype(float), sim.structures.plane_up.numpy()[0].astype(float)
    X = sim.model.particle_X
    # Particles resting on the plane: lowest rim point on the surface, a small static overlap.
    x0 = np.array([3.0, 2.0, 0.0])
    r = sim.model.host["contact_radius"]
    core = r - 0.5 * sim.model.thickness
    u = np.zeros((n, 3))
    mass = sim.model.host["mass"]
    k_n = sim.structures.host["contact_k"][0]
    for i in range(n):
        z = x0[2] + (-(normal[0] * (X[i, 0] - x0[0]) + normal[1] * (X[i, 1] - x0[1]))) / normal[2]
        # Lift so the disk's lowest rim point sits on the plane (disk flat: its low point is down the slope),
        # less the static overlap m g cos(theta) / k_n.
        lift = (core[i] * math.sin(math.radians(theta)) + 0.5 * sim.model.thickness) / math.cos(math.radians(theta))
        u[i, 2] = z + lift - mass[i] * g * math.cos(math.radians(theta)) / k_n / normal[2]
    set_state(sim, u)
    sim.advance(0.3)
    v0 = sim.velocities @ up
    sim.advance(0.5)
    a_meas = (sim.velocities @ up - v0) / 0.5
    expect = -g * (math.sin(math.radians(theta)) - mu * math.cos(math.radians(theta)))
    if slides:
        assert np.allclose(a_meas, expect, rtol=0.02), (a_meas.mean(), expect)
    else:
        assert np.all(np.abs(sim.velocities) < 1e-3)


# ----------------------------------------------------------------------------------------------
# T7: rafting


def test_t7_offset_pieces_raft_instead_of_locking(rafting_pieces):
    """Two floating pieces (one sheet cut along x = 5 m) pushed together with the left piece h/2 higher:
    the rim contact tilts the normal and one piece rides over (or under) the other instead of stopping."""
    sim, left = rafting_pieces("grid")  # a 5 cm gap (rim to rim) and the left piece lifted by h/2
    h = sim.case.ice.thickness
    X = sim.model.particle_X
    edge0 = X[~left, 0].min()
    sim.advance(4.0)  # 2 m of push
    x = sim.positions
    over = left & (x[:, 0] > edge0 + 0.5)
    assert over.sum() >= 3, "the left piece must pass over the right piece's edge"
    under = ~left & (x[:, 0] < x[left, 0].max() - 0.3)
    # Stacked, one piece over the other (which one rides up depends on how the lifted piece bobs).
    assert abs(x[over, 2].mean() - x[under, 2].mean()) > 0.7 * h, "the overlapping parts are stacked"
    assert x[~left, 0].min() < edge0 + 0.2, "the right piece is not pushed away: it is over-ridden"


# ----------------------------------------------------------------------------------------------
# Candidate finders, structure motion, configuration


def test_grid_finder_matches_brute_force(device):
    sim = free_particles(device, spacing=0.7, width=8.0, height=5.0)
    n = sim.model.particle_count
    rng = np.random.default_rng(11)
    state = rng.choice([0, BOND_BROKEN, BOND_RELEASED], sim.model.bond_count, p=[0.5, 0.2, 0.3]).astype(np.int32)
    sim.state.bond_state.assign(state)
    set_state(sim, rng.normal(0, 0.1, (n, 3)))
    results = []
    for finder in (BruteForceFinder(0.15), HashGridFinder(0.15)):
        cand = finder.build(sim.model, sim.state, allocate_candidates(n, 8, device))
        results.append((cand.pairs(), cand.pair_bond.numpy()[:cand.pair_count()]))
    assert len(results[0][0]) > 50
    np.testing.assert_array_equal(results[0][0], results[1][0])
    np.testing.assert_array_equal(results[0][1], results[1][1])
    # Intact bonds are never candidates; broken ones carry their bond id.
    pb = results[0][1]
    assert np.all(state[pb[pb >= 0]] == BOND_BROKEN)


def pair_moved_reference(du: np.ndarray, active: np.ndarray, skin: float) -> bool:
    """The displacement check in numpy: the two largest |du| of the active particles add up to more than
    the skin (a pair beyond reach + skin at the build cannot touch before)."""
    d = np.sort(np.linalg.norm(du[active].astype(np.float64), axis=1))[::-1]
    return bool(len(d) and d[0] + (d[1] if len(d) > 1 else 0.0) > skin)


def test_displacement_check_on_pairs_matches_reference(device):
    """Stale once two particles may have closed the skin between them: one particle alone may move up to
    the skin, two must do it together (ties, inactive particles), and random sets agree with the reference."""
    sim = free_particles(device, spacing=0.7, width=8.0, height=5.0)
    n, skin = sim.model.particle_count, 0.15
    finder = HashGridFinder(skin)
    cand = finder.build(sim.model, sim.state, allocate_candidates(n, 8, device))
    base = cand.build_u.numpy()

    def stale(du, active=None):
        active = np.ones(n, bool) if active is None else active
        sim.state.particle_u.assign((base + du).astype(np.float32))
        sim.state.particle_active.assign(active.astype(np.int32))
        got = finder.is_stale(sim.model, sim.state, cand)
        assert got == pair_moved_reference(du, active, skin)
        return got

    def moved(*sizes, direction=(0.6, 0.0, 0.8)):
        du = np.zeros((n, 3))
        for k, size in enumerate(sizes):
            du[3 * k + 1] = size * np.asarray(direction)
        return du

    assert not stale(moved())
    assert not stale(moved(0.9 * skin))  # alone: up to the skin (the half-skin rule fired at 0.5)
    assert stale(moved(1.1 * skin))
    assert not stale(moved(0.49 * skin, 0.49 * skin))
    assert stale(moved(0.51 * skin, 0.51 * skin))  # a tie at the largest: the second is as large
    assert stale(moved(0.7 * skin, 0.35 * skin, 0.1 * skin))
    assert not stale(moved(0.45 * skin, 0.45 * skin, 0.45 * skin))
    far = moved(5.0 * skin, 0.3 * skin)
    active = np.ones(n, bool)
    active[1] = False  # the far mover left the sheet: not counted
    assert not stale(far, active)
    rng = np.random.default_rng(5)
    outcomes = [stale(rng.exponential(0.008, (n, 1)) * rng.normal(size=(n, 3)), rng.random(n) > 0.1)
                for _ in range(20)]
    assert 0 < sum(outcomes) < len(outcomes)  # the random sets fall on both sides


def test_rebuild_keeps_tangential_springs_of_persisting_pairs(device):
    sim = free_particles(device, ["contact.detection=grid"], spacing=0.7)
    n = sim.model.particle_count
    sim.update_candidates(force=True)
    cand = sim.candidates
    m = cand.pair_count()
    slip = np.random.default_rng(2).normal(0, 1e-3, (cand.capacity, 3)).astype(np.float32)
    cand.pair_slip.assign(slip)
    before = {tuple(p): slip[k] for k, p in enumerate(cand.pairs())}
    u = sim.state.particle_u.numpy()
    u[: n // 2, 0] += 0.3  # move half the particles: some pairs go, some stay, some appear
    sim.state.particle_u.assign(u)
    assert sim.finder.is_stale(sim.model, sim.state, cand)
    sim.update_candidates(force=True)
    after = sim.candidates
    kept = 0
    for k, p in enumerate(after.pairs()):
        s = after.pair_slip.numpy()[k]
        if tuple(p) in before:
            np.testing.assert_array_equal(s, before[tuple(p)])
            kept += 1
        else:
            assert not np.any(s)
    assert 0 < kept < m + 1


def test_structure_motion_device_matches_host(device):
    for extra in (["structure.velocity=[0.5,0.1,0]", "structure.ramp_time=2.0"],
                  ["structure.path=[[0,0,0,1],[1,1,0,1],[3,1,2,0]]"]):
        sim = free_particles(device, ["structure.kind='sphere'", "structure.radius=1", *extra])
        for t in (0.0, 0.7, 1.5, 2.5, 4.0):
            sim.state.set_time(t)
            update_structures(sim.structures, sim.state)
            np.testing.assert_allclose(sim.state.structure_x.numpy()[0], host_position(sim.structures, 0, t),
                                       atol=1e-5)
    # Ramp: position 0.5 a t^2 before the ramp ends, v (t - T/2) after.
    sim = free_particles(device, ["structure.velocity=[1,0,0]", "structure.ramp_time=2.0", "structure.center=[0,0]"])
    assert host_position(sim.structures, 0, 1.0)[0] == pytest.approx(0.25)
    assert host_position(sim.structures, 0, 3.0)[0] == pytest.approx(2.0)


@pytest.mark.parametrize("model", [[], ["bond.model=thesis", "ice.poisson_ratio=0.2"]], ids=["calibrated", "thesis"])
def test_step_opening_in_the_normals_launch(device, model):
    """The step's first launch opens it (docs/gpu.md): forces zeroed, structures placed at the clock's time
    with their loads zeroed, as the memset and the motion kernel did; without the opening it touches neither."""
    from rmib.solvers.opening import step_opening

    sim = free_particles(device, ["structure.kind='sphere'", "structure.radius=1",
                                  "structure.path=[[0,0,0,1],[1,1,0,1],[3,1,2,0]]", *model])
    n = sim.model.particle_count
    rng = np.random.default_rng(3)
    junk = rng.normal(0, 1, (n, 3)).astype(np.float32)
    sim.state.set_time(1.5)
    for opened in (False, True):
        sim.state.particle_f.assign(junk)
        sim.state.structure_x.zero_()
        sim.state.structure_f.fill_(7.0)
        sim.state.structure_m.fill_(-7.0)
        eval_normals(sim.model, sim.state, step_opening(sim.model, sim.state) if opened else None)
        f = sim.state.particle_f.numpy()
        x, sf, sm = (a.numpy()[0] for a in (sim.state.structure_x, sim.state.structure_f, sim.state.structure_m))
        if opened:
            assert not np.any(f) and not np.any(sf) and not np.any(sm)
            np.testing.assert_allclose(x, host_position(sim.structures, 0, 1.5), atol=1e-5)
        else:
            np.testing.assert_array_equal(f, junk)
            assert not np.any(x) and np.all(sf == 7.0) and np.all(sm == -7.0)
    assert np.linalg.norm(x) > 0.5  # the path point at t = 1.5 is away from the origin the test reset to


def test_structure_overrides_and_errors():
    case = load_case("inclined_plane", ["structure.slope_deg=30", "structure.width=12"])
    assert case.structure[0].slope_deg == 30 and case.structure[0].width == 12
    with pytest.raises(CaseError, match="structure.0.slope_deg"):
        load_case("inclined_plane", ["structure.slope_deg=120"])
    with pytest.raises(CaseError, match="strictly increasing"):
        load_case("sphere_bow", ["structure.path=[[0,0,0,0],[0,1,0,0]]"])
    with pytest.raises(CaseError, match="no \\[quick\\] variant"):
        load_case("default", quick=True)
    # A cone whose face would run past its axis above the water line
    with pytest.raises(CaseError, match=r"structure.length_above = 8.0: a cone of water-line radius 5.0 m .* allowed below 7.07"):
        load_case("cone", ["structure.length_above=8"])


def test_structure_gaps_and_the_start_in_the_ice_warning(device):
    """Simulation.structure_gaps is the contact kernel's geometry (against the cylinder oracle, every particle
    within its height), and a structure that starts in the ice is named at construction with how many
    particles it overlaps and how deep; one started clear is not."""
    import warnings

    sets = [*DRY, "mesh.width=6", "mesh.height=4", "mesh.origin=[0,0]", "mesh.spacing=1.0", "contact.detection=none"]
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        sim = Simulation("default", device=device, overrides=[
            *sets, "structure={kind='cylinder', radius=2.0, center=[8.3,2.3], velocity=0.0}"])
    sim.step(20)
    load = sim.structure_loads()
    gaps = sim.structure_gaps()[:, 0]
    assert np.abs(load).max() > 0.0
    np.testing.assert_array_equal(sim.structure_loads(), load)  # it changes nothing
    x = sim.positions
    half_h = 0.5 * sim.model.thickness
    core = np.maximum(sim.model.particle_contact_radius.numpy() - half_h, 0.0)
    want = np.array([ref.cylinder_gap(x[i].astype(np.float64), np.array([0.0, 0.0, 1.0]), core[i], half_h,
                                      np.array([8.3, 2.3, 0.0]), 2.0)[0] for i in range(len(x))])
    reach = want > -(2.0 * sim.model.particle_contact_radius.numpy() + sim.model.thickness)
    np.testing.assert_allclose(gaps[reach], want[reach], atol=1e-5)
    over = want < 0.0
    message = [str(w.message) for w in caught if "overlaps" in str(w.message)]
    assert over.any() and len(message) == 1
    assert f"structure 'cylinder' overlaps {int(over.sum())} particle(s) at the start, by up to {-want.min():.3g} m" \
        in message[0]
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        Simulation("default", device=device, overrides=[
            *sets, "structure={kind='cylinder', radius=2.0, center=[8.7,2.3], velocity=0.0}"])
    assert not [w for w in caught if "overlaps" in str(w.message)]
