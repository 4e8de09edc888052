"""Structures that move under their ice load ([structure.dynamics]): the kernel against its numpy oracle,
the analytic damped oscillator, a ship's open-water acceleration to its open-water speed, momentum
exchanged with the ice, restart and bad input (docs/structures.md, 'Structures that move')."""

from __future__ import annotations

import csv
import json
import math

import numpy as np
import pytest
from rich.console import Console
from scipy.integrate import solve_ivp

from rmib import CaseError, Simulation, load_case, run_case
from rmib.analysis.resistance import net_thrust

try:
    from tests.reference.contacts import structure_motion_step
except ImportError:  # pragma: no cover
    from reference.contacts import structure_motion_step

SMALL = {"mesh.width": 6, "mesh.height": 4, "mesh.origin": [0, 0], "mesh.refine": [], "mesh.spacing": 1.0, "load": []}


def far_cylinder(dynamics: dict, **structure) -> dict:
    """A small sheet and a cylinder 25 m from it that never touches it: the structure alone."""
    return {**SMALL, "structure": {"kind": "cylinder", "radius": 2.0, "center": [30.0, 2.0], "velocity": 0.0,
                                   "dynamics": dynamics, **structure}}


def test_motion_kernel_is_the_oracle(device):
    """Random loads, moments, displacements, velocities, yaws, turned frames, per-axis masses, springs,
    dashpots, thrust and yaw inertias, torsional springs and dashpots: the device step equals the float64
    oracle (float32 tolerance), and a rigid structure is left alone."""
    import warp as wp

    from rmib.forces.structures import move_structure

    @wp.kernel
    def one_step(dt: wp.float64, f: wp.array(dtype=wp.vec3), v: wp.array(dtype=wp.vec3), turn: wp.array(dtype=wp.vec4),
                 heading: wp.array(dtype=wp.vec3), w: wp.array(dtype=wp.vec3), k: wp.array(dtype=wp.vec3),
                 c: wp.array(dtype=wp.vec3), thrust: wp.array(dtype=wp.vec2), yaw: wp.array(dtype=wp.vec3),
                 m: wp.array(dtype=wp.vec3), offset: wp.array(dtype=wp.vec3), q: wp.array(dtype=wp.vec3),
                 qdot: wp.array(dtype=wp.vec3), psi: wp.array(dtype=wp.vec2d)):
        move_structure(wp.tid(), dt, f, v, turn, heading, w, k, c, thrust, yaw, m, offset, q, qdot, psi)

    rng = np.random.default_rng(5)
    n, dt = 64, 1e-3
    angle = rng.uniform(-np.pi, np.pi, n)
    heading_angle = rng.uniform(-np.pi, np.pi, n)
    heading = np.stack([np.cos(heading_angle), np.sin(heading_angle), np.zeros(n)], axis=1)
    mass = rng.uniform(1e4, 1e6, (n, 3))
    inv_mass = np.where(rng.random((n, 3)) < 0.3, 0.0, 1.0 / mass)
    inv_mass[:4] = 0.0  # rigid structures
    stiffness = np.where(rng.random((n, 3)) < 0.4, 0.0, rng.uniform(1e5, 1e8, (n, 3)))
    damping = rng.uniform(0.0, 1e6, (n, 3))
    thrust = np.stack([np.where(rng.random(n) < 0.5, rng.uniform(1e5, 2e6, n), 0.0), rng.uniform(2, 8, n)], axis=1)
    load, v_ref = rng.normal(0, 5e5, (n, 3)), rng.normal(0, 2.0, (n, 3))
    q, qdot = rng.normal(0, 0.5, (n, 3)), rng.normal(0, 1.0, (n, 3))
    turn = np.stack([angle, np.zeros(n), np.cos(angle), np.sin(angle)], axis=1)
    # Half of them yaw (some of those with no moving axis besides), under a moment about an offset point.
    inertia = rng.uniform(1e6, 1e8, n)
    yaw = np.stack([np.where(rng.random(n) < 0.5, 1.0 / inertia, 0.0), rng.uniform(0, 1e8, n),
                    rng.uniform(0, 1e7, n)], axis=1)
    yaw[:2, 0] = 0.0
    yaw[[4, 5, 6], 0] = 1.0 / inertia[[4, 5, 6]]
    inv_mass[[4, 5]] = 0.0  # yaw only
    moment, offset = rng.normal(0, 5e6, (n, 3)), rng.normal(0, 5.0, (n, 3))
    psi = np.stack([rng.normal(0, 0.3, n), rng.normal(0, 0.2, n)], axis=1)
    arr = lambda a, t=wp.vec3: wp.array(np.asarray(a, np.float32), dtype=t, device=device)  # noqa: E731
    q_d, qdot_d, psi_d = arr(q), arr(qdot), wp.array(psi, dtype=wp.vec2d, device=device)
    wp.launch(one_step, dim=n, device=device,
              inputs=[dt, arr(load), arr(v_ref), arr(turn, wp.vec4), arr(heading), arr(inv_mass), arr(stiffness),
                      arr(damping), arr(thrust, wp.vec2), arr(yaw), arr(moment), arr(offset), q_d, qdot_d, psi_d])
    f32 = lambda a: np.float32(a).astype(np.float64)  # noqa: E731
    for i in range(n):
        q_ref, qdot_ref, psi_ref = structure_motion_step(
            f32(q[i]), f32(qdot[i]), f32(load[i]), f32(v_ref[i]), f32(heading[i]), angle[i], f32(inv_mass[i]),
            f32(stiffness[i]), f32(damping[i]), f32(thrust[i]), dt, f32(yaw[i]), f32(moment[i]), f32(offset[i]),
            psi[i])
        scale = 1.0 + np.abs(qdot_ref).max()
        np.testing.assert_allclose(qdot_d.numpy()[i], qdot_ref, atol=2e-5 * scale, err_msg=f"structure {i}")
        np.testing.assert_allclose(q_d.numpy()[i], q_ref, atol=2e-5 * (1.0 + np.abs(q_ref).max()))
        np.testing.assert_allclose(psi_d.numpy()[i], psi_ref, atol=2e-5 * (1.0 + np.abs(psi_ref).max()),
                                   err_msg=f"structure {i}'s yaw")
    assert np.abs(psi_d.numpy()[yaw[:, 0] > 0] - psi[yaw[:, 0] > 0]).max() > 1e-3  # they did turn
    still = [0, 1, 2, 3, 4, 5]  # no moving axis (4, 5 only yaw): the point stays
    np.testing.assert_array_equal(q_d.numpy()[still], np.float32(q[still]))
    np.testing.assert_array_equal(qdot_d.numpy()[still], np.float32(qdot[still]))
    np.testing.assert_array_equal(psi_d.numpy()[:2], psi[:2])  # rigid: does not turn either


def test_free_vibration_is_the_damped_oscillator(tmp_path):
    """A structure on springs, set moving and left alone, is the damped oscillator on each axis
    (q = v0/w_d e^(-zeta w t) sin w_d t), in the frame of its heading; loads.csv and summary.json carry it."""
    m, zeta = (2.0e5, 5.0e5), 0.05
    k = (8.0e6, 2.0e6)  # f_n = 1.007 Hz along, 0.318 Hz across
    v0 = (0.3, -0.2)
    heading = 30.0
    case = load_case(None, {**far_cylinder({"axes": ["along", "across"], "mass": [m[0], m[1], 1.0],
                                            "stiffness": [k[0], k[1], 0.0], "damping_ratio": zeta,
                                            "initial_velocity": [v0[0], v0[1], 0.0]}, heading_deg=heading),
                            "run.duration": 1.5, "run.load_interval": 0.01})
    run_case(case, tmp_path, device="cpu", progress=False, console=Console(quiet=True))
    with open(tmp_path / "loads.csv") as fh:
        rows = list(csv.DictReader(fh))
    t = np.array([float(r["time"]) for r in rows])
    d = np.radians(heading)
    along, across = np.array([np.cos(d), np.sin(d)]), np.array([-np.sin(d), np.cos(d)])
    for axis, mm, kk, vv, e in (("along", m[0], k[0], v0[0], along), ("across", m[1], k[1], v0[1], across)):
        w = math.sqrt(kk / mm)
        wd = w * math.sqrt(1.0 - zeta**2)
        expected = vv / wd * np.exp(-zeta * w * t) * np.sin(wd * t)
        q = np.array([float(r[f"displacement_{axis}"]) for r in rows])
        # Symplectic Euler at w dt ~ 3e-4 is exact to far less; what is left is q summed in float32.
        np.testing.assert_allclose(q, expected, atol=1e-3 * abs(vv) / wd)
        xy = np.array([[float(r["x"]) - 30.0, float(r["y"]) - 2.0] for r in rows])
        np.testing.assert_allclose(xy @ e, expected, atol=1e-3 * abs(vv) / wd)
    motion = json.loads((tmp_path / "summary.json").read_text())["structures"]["cylinder"]["motion"]
    assert set(motion) == {"along", "across"}
    from rmib.io.plots import plot_loads

    assert plot_loads(tmp_path, tmp_path / "loads.png").stat().st_size > 1000  # with its motion panels
    assert motion["along"]["displacement_peak"] == pytest.approx(
        float(np.abs([float(r["displacement_along"]) for r in rows]).max()))


def test_free_yaw_vibration_is_the_damped_oscillator(tmp_path):
    """A structure on a torsional spring, set turning and left alone, is the damped oscillator in its yaw
    (psi = w0/w_d e^(-zeta w t) sin w_d t); loads.csv's yaw and heading and summary.json carry it."""
    inertia, k, zeta, w0, heading = 2.0e6, 8.0e6, 0.05, 0.1, 30.0  # f_n = 0.318 Hz
    case = load_case(None, {**far_cylinder({"axes": ["yaw"], "yaw_inertia": inertia, "yaw_stiffness": k,
                                            "yaw_damping_ratio": zeta, "initial_yaw_rate": w0},
                                           heading_deg=heading),
                            "run.duration": 3.0, "run.load_interval": 0.01})
    run_case(case, tmp_path, device="cpu", progress=False, console=Console(quiet=True))
    with open(tmp_path / "loads.csv") as fh:
        rows = list(csv.DictReader(fh))
    t = np.array([float(r["time"]) for r in rows])
    w = math.sqrt(k / inertia)
    wd = w * math.sqrt(1.0 - zeta**2)
    expected = np.degrees(w0 / wd * np.exp(-zeta * w * t) * np.sin(wd * t))
    yaw = np.array([float(r["yaw_deg"]) for r in rows])
    np.testing.assert_allclose(yaw, expected, atol=1e-3 * np.abs(expected).max())
    np.testing.assert_allclose([float(r["heading_deg"]) for r in rows], heading + expected,
                               atol=1e-3 * np.abs(expected).max())
    rate = np.degrees(w0 * np.exp(-zeta * w * t) * (np.cos(wd * t) - zeta * w / wd * np.sin(wd * t)))
    np.testing.assert_allclose([float(r["yaw_rate_deg_per_s"]) for r in rows], rate, atol=2e-3 * np.degrees(w0))
    np.testing.assert_allclose([[float(r["x"]), float(r["y"])] for r in rows], [[30.0, 2.0]] * len(rows))  # pinned
    motion = json.loads((tmp_path / "summary.json").read_text())["structures"]["cylinder"]["motion"]
    assert set(motion) == {"yaw"}
    assert motion["yaw"]["displacement_peak"] == pytest.approx(yaw[np.argmax(np.abs(yaw))])
    model = json.loads((tmp_path / "summary.json").read_text())["structures"]["cylinder"]["model"]
    assert model["dynamics"]["yaw_natural_frequency"] == pytest.approx(w / (2.0 * math.pi))
    import matplotlib.pyplot as plt

    from rmib.io.plots import DPI, plot_loads

    figure = plt.imread(plot_loads(tmp_path, tmp_path / "loads.png"))
    assert round(figure.shape[0] / (2.8 * DPI)) == 4  # forces, moments, yaw, yaw rate


def test_water_yaw_damping_brings_a_free_hull_to_rest(tmp_path):
    """A free (spring-less) body set turning with only the water's yaw damping c_w: its yaw rate decays as
    w0 e^(-c_w t/I) and it comes to rest turned by w0 I/c_w."""
    inertia, c, w0, yaw0 = 2.0e6, 4.0e6, 0.1, -25.0  # time constant I/c = 0.5 s
    case = load_case(None, {**far_cylinder({"axes": ["yaw"], "yaw_inertia": inertia, "yaw_damping": c,
                                            "initial_yaw_rate": w0, "initial_yaw_deg": yaw0}),
                            "run.duration": 3.0, "run.load_interval": 0.01})
    run_case(case, tmp_path, device="cpu", progress=False, console=Console(quiet=True))
    with open(tmp_path / "loads.csv") as fh:
        rows = list(csv.DictReader(fh))
    t = np.array([float(r["time"]) for r in rows])
    decay = np.exp(-c / inertia * t)
    np.testing.assert_allclose([float(r["yaw_rate_deg_per_s"]) for r in rows], np.degrees(w0 * decay),
                               atol=1e-3 * np.degrees(w0))
    np.testing.assert_allclose([float(r["yaw_deg"]) for r in rows],
                               yaw0 + np.degrees(w0 * inertia / c * (1.0 - decay)),
                               atol=1e-3 * np.degrees(w0 * inertia / c))
    model = json.loads((tmp_path / "summary.json").read_text())["structures"]["cylinder"]["model"]
    assert model["dynamics"]["yaw_damping"] == c


def test_a_body_starting_yawed_stands_as_if_its_path_were_turned():
    """initial_yaw_deg turns the body about its reference point before the first step: a plane pinned at
    [3, -1], heading 90 deg and yawed -20 deg, is where the same plane heading 70 deg stands (its gaps to
    every particle), and not where the unturned one stands."""
    plane = {"kind": "plane", "slope_deg": 60.0, "width": 4.0, "center": [3.0, -1.0], "velocity": 0.0}

    def gaps(heading, dynamics=None):
        structure = {**plane, "heading_deg": heading, **({"dynamics": dynamics} if dynamics else {})}
        return Simulation(load_case(None, {**SMALL, "structure": structure}), device="cpu").structure_gaps()[:, 0]

    yawed = gaps(90.0, {"axes": ["yaw"], "yaw_inertia": 1e6, "initial_yaw_deg": -20.0})
    assert (yawed < 0.999).sum() >= 5  # particles within reach (1: out of reach)
    np.testing.assert_allclose(yawed, gaps(70.0), atol=1e-5)
    assert np.abs(yawed - gaps(90.0)).max() > 0.2


def test_a_yaw_dashpot_too_strong_for_the_step_stops_with_its_cause():
    """c_w dt / I > 1: the explicit dashpot overshoots every step; the run stops naming yaw_damping."""
    from rmib import InstabilityError

    sim = Simulation(load_case(None, far_cylinder({"axes": ["yaw"], "yaw_inertia": 1.0, "yaw_damping": 1e9,
                                                   "initial_yaw_rate": 0.1})), device="cpu")
    with pytest.raises(InstabilityError, match=r"structure.dynamics.yaw_damping = 1000000000.0 .* allowed: below 1"):
        sim.advance(0.5)


def test_floe_striking_a_pivoted_plane_conserves_angular_momentum():
    """A dry, weightless floe drifting at 0.5 m/s onto a vertical plane pinned at its mid-point, free to turn
    ('yaw' only), striking one half of it, frictionless: the angular momentum of the ice about the pin plus
    the plane's I psi' is conserved to round-off (the pin carries force, no moment), the kinetic energy does
    not grow, and the plane turns away from the blow (clockwise: the floe hits its +y half moving +x)."""
    inertia, v0 = 5.0e4, 0.5
    pin = np.array([6.7, 0.0, 0.0])
    sim = Simulation("default", device="cpu", overrides=[
        "water.enabled=false", "run.gravity=0", "run.viscous_damping=0", "bond.breakable=false", "load=[]",
        "mesh.refine=[]", "mesh.width=6", "mesh.height=4", "mesh.origin=[0,0]", "mesh.spacing=1.0",
        f"ice.initial_velocity=[{v0},0.0]", "contact.detection=none", "contact.ice_structure_friction=0",
        "structure={kind='plane', slope_deg=90.0, width=6.0, center=[6.7,0.0], heading_deg=180.0, velocity=0.0, "
        f"length_below=1.0, length_above=1.0, dynamics={{axes=['yaw'], yaw_inertia={inertia}}}}}"])
    m = sim.model.host["mass"]
    assert sim.structure_gaps().min() > 0.0  # apart at the start

    def angular_momentum():
        r = sim.positions - pin
        return float((m * (r[:, 0] * sim.velocities[:, 1] - r[:, 1] * sim.velocities[:, 0])).sum()
                     + inertia * sim.structure_yaws()[0, 1])

    def kinetic():
        return 0.5 * (m[:, None] * sim.velocities**2).sum() + 0.5 * inertia * sim.structure_yaws()[0, 1] ** 2

    l0, e0 = angular_momentum(), kinetic()
    sim.step(16000)
    psi, rate = sim.structure_yaws()[0]
    assert rate < 0.0 and psi < -0.01  # it turned, away from the blow
    r = np.linalg.norm((sim.positions - pin)[:, :2], axis=1)
    scale = float((m * r * np.linalg.norm(sim.velocities, axis=1)).sum() + inertia * abs(rate))
    assert abs(angular_momentum() - l0) / scale < 1e-5
    assert kinetic() <= e0 * (1.0 + 1e-5)
    np.testing.assert_allclose(sim.structure_positions()[0], pin)  # the pin holds


@pytest.mark.parametrize("turn", ["path", "yaw"])
def test_ship_in_open_water_makes_its_open_water_speed(tmp_path, turn):
    """A ship under its net thrust alone (no ice) accelerates as m u' = T_net(u) from rest towards v_ow, and
    its track follows its heading through a turn (the path point stays; the frame turns 30 deg/s): a turn of
    its path's heading, or its own yaw, free and set turning at the start (no moment: it keeps its rate)."""
    m, t_b, v_ow = 1.0e5, 1.0e6, 5.0
    dynamics = {"mass": m, "bollard_pull": t_b, "open_water_speed": v_ow}
    if turn == "path":
        how = {"path": [[0.0, 30.0, 2.0, 0.0, 0.0], [1.5, 30.0, 2.0, 0.0, 45.0]]}
    else:
        dynamics.update(axes=["along", "yaw"], yaw_inertia=1.0e7, initial_yaw_rate=math.radians(30.0))
        how = {"center": [30.0, 2.0]}
    case = load_case(None, {**far_cylinder(dynamics, **how), "run.duration": 1.5, "run.load_interval": 0.01})
    run_case(case, tmp_path, device="cpu", progress=False, console=Console(quiet=True))
    with open(tmp_path / "loads.csv") as fh:
        rows = list(csv.DictReader(fh))
    t = np.array([float(r["time"]) for r in rows])
    ode = solve_ivp(lambda _, u: net_thrust(u, t_b, v_ow) / m, (0.0, 1.5), [0.0], dense_output=True,
                    rtol=1e-10, atol=1e-12)
    u = ode.sol(t)[0]
    assert u[-1] > 0.8 * v_ow  # it gets near its open-water speed
    np.testing.assert_allclose([float(r["velocity_along"]) for r in rows], u, atol=2e-3 * v_ow)
    # No sway: the velocity lies along the frame of the step's start, one step (w dt) behind the row's.
    omega, dt = math.radians(30.0), case_dt(tmp_path)
    np.testing.assert_array_less(np.abs([float(r["velocity_across"]) for r in rows]), 1.01 * u * omega * dt + 1e-9)
    # The track: the integral of u along the turning heading (30 deg/s), on a fine grid.
    fine = np.linspace(0.0, t[-1], 20001)
    speed = ode.sol(fine)[0]
    a = np.radians(30.0 * fine)
    track = np.stack([np.cumsum(speed * np.cos(a)), np.cumsum(speed * np.sin(a))], axis=1) * (fine[1] - fine[0])
    xy = np.array([[float(rows[-1]["x"]) - 30.0, float(rows[-1]["y"]) - 2.0]])
    np.testing.assert_allclose(xy[0], track[-1], atol=2e-3 * np.linalg.norm(track[-1]))
    assert float(rows[-1]["heading_deg"]) == pytest.approx(30.0 * t[-1], abs=1e-3)


def case_dt(run_dir) -> float:
    return json.loads((run_dir / "summary.json").read_text())["dt"]


def test_momentum_is_exchanged_with_the_ice():
    """A dry, weightless floe drifting at 0.5 m/s onto a free cylinder (it moves on every axis, no spring),
    starting 2 cm apart: the ice's momentum plus the structure's is conserved to round-off, the kinetic
    energy does not grow (the contact dashpot dissipates), and the cylinder leaves slower than a perfectly
    elastic impact of two rigid bodies would send it, 2 m_f v / (m_f + M)."""
    big_m, v0 = 3000.0, 0.5
    sim = Simulation("default", device="cpu", overrides=[
        "water.enabled=false", "run.gravity=0", "run.viscous_damping=0", "bond.breakable=false", "load=[]",
        "mesh.refine=[]", "mesh.width=6", "mesh.height=4", "mesh.origin=[0,0]", "mesh.spacing=1.0",
        f"ice.initial_velocity=[{v0},0.0]", "contact.detection=none",
        "structure={kind='cylinder', radius=2.0, center=[8.6,2.3], velocity=0.0, length_below=1.0, "
        f"length_above=1.0, dynamics={{axes=['along','across','vertical'], mass={big_m}}}}}"])
    m = sim.model.host["mass"][:, None]
    assert sim.model.particle_contact_radius.numpy().max() < 8.6 - 2.0 - 6.0 - 0.01  # apart at the start

    def momentum():
        return (m * sim.velocities).sum(axis=0) + big_m * sim.structure_displacements()[1][0]

    def kinetic():
        return 0.5 * (m * sim.velocities**2).sum() + 0.5 * big_m * (sim.structure_displacements()[1][0] ** 2).sum()

    p0, e0 = momentum(), kinetic()
    sim.step(16000)
    q, qdot = sim.structure_displacements()
    scale = float((m * np.abs(sim.velocities)).sum() + big_m * np.abs(qdot).sum())
    assert np.abs(momentum() - p0).max() / scale < 1e-5
    assert kinetic() <= e0 * (1.0 + 1e-5)
    floe = float(m.sum())
    assert 0.5 * 2.0 * floe * v0 / (floe + big_m) < qdot[0, 0] < 2.0 * floe * v0 / (floe + big_m)
    np.testing.assert_allclose(sim.structure_positions()[0], [8.6, 2.3, 0.0] + q[0], atol=1e-6)


def test_restart_of_a_moving_structure_is_bit_identical(bit_identical_restart):
    """A small bow under thrust breaking through a floe, free to yaw: the restart continues bit for bit (its
    displacement, velocity and yaw are State and live in the checkpoint)."""
    case = load_case(None, {**SMALL, "mesh.width": 8, "mesh.height": 6, "structure": {
        "kind": "wedge_bow", "width": 3.0, "length_below": 1.0, "length_above": 1.0, "parallel_length": 2.0,
        "entrance_deg": 30.0, "center": [4.0, -0.3], "heading_deg": 90.0, "velocity": 0.0,
        "dynamics": {"axes": ["along", "yaw"], "mass": 2.0e4, "bollard_pull": 2.0e4, "open_water_speed": 3.0,
                     "initial_velocity": 1.0, "yaw_inertia": 3.0e4, "initial_yaw_rate": 0.05}}})
    straight = bit_identical_restart(case)
    assert straight.broken_bond_count > 0
    assert straight.state.structure_f_sum.numpy()[0, 1] < 0.0  # the ice pushed back
    assert straight.structure_yaws()[0, 0] != 0.0


def test_too_light_a_structure_stops_with_its_cause():
    """A structure far too light for the contact stiffness (1 g on a spring, kicked harder at each return to
    the ice) blows up: the run stops naming its mass."""
    from rmib import InstabilityError

    sim = Simulation(load_case(None, {**SMALL, "structure": {
        "kind": "cylinder", "radius": 2.0, "center": [3.0, -2.53], "heading_deg": 90.0, "velocity": 0.2,
        "length_below": 1.0, "length_above": 1.0, "dynamics": {"mass": 1e-3, "stiffness": 1e4}}}), device="cpu")
    with pytest.raises(InstabilityError, match=r"structure 'cylinder' moves at .* structure.dynamics.mass = 0.001"):
        sim.advance(0.3)


def test_too_small_a_yaw_inertia_stops_with_its_cause():
    """A plate pinned at its middle with a tiny moment of inertia, pushed into a held sheet off its centre
    (elastic contact: no crushing cap to bound the contact stiffness): its yaw blows up and the run stops
    naming the inertia."""
    from rmib import InstabilityError

    sim = Simulation(load_case(None, {**SMALL, "contact.crushing_pressure": "off", "hold": [
        {"shape": "edge", "side": s, "depth": 0.5} for s in ("top", "left", "right")], "structure": {
        "kind": "plane", "slope_deg": 90.0, "width": 4.0, "center": [1.0, -0.6], "heading_deg": 90.0,
        "velocity": 0.2, "length_below": 1.0, "length_above": 1.0,
        "dynamics": {"axes": ["yaw"], "yaw_inertia": 1e-2, "yaw_stiffness": 1.0}}}), device="cpu")
    with pytest.raises(InstabilityError, match=r"structure 'plane' turns at .* structure.dynamics.yaw_inertia = 0.01"):
        sim.advance(0.5)


@pytest.mark.parametrize("dynamics, message", [
    ({"mass": 1e5, "axes": []}, r"structure.dynamics.axes = \[\]: give each"),
    ({"mass": 1e5, "axes": ["along", "along"]}, "at most once"),
    ({"mass": -1.0}, "structure.0.dynamics.mass|structure.dynamics.mass"),
    ({"mass": [1e5, 0.0, 0.0], "axes": ["along", "across"]}, "axis 'across' moves .* needs a positive mass"),
    ({"mass": 1e5, "stiffness": [1e6, 1e6, 0.0]}, r"structure.dynamics.stiffness = \(1000000.0, 1000000.0, 0.0\): "
                                                   "axis 'across' does not move"),
    ({"mass": 1e5, "axes": ["across"], "initial_velocity": 1.0}, "initial_velocity = 1.0: axis 'along' does not move"),
    ({"mass": 1e5, "damping_ratio": [0.1, 0.0, 0.0]}, "axis 'along' has no spring"),
    ({"mass": 1e5, "axes": ["across"], "bollard_pull": 1e6, "open_water_speed": 5.0}, "add 'along' to axes"),
    ({"mass": 1e5, "bollard_pull": 1e6}, "open_water_speed: missing"),
    ({"mass": 1e5, "open_water_speed": 5.0}, "only used with a bollard_pull"),
    ({"axes": ["yaw"]}, "yaw_inertia: missing"),
    ({"axes": ["along", "yaw"], "yaw_inertia": 1e6}, "mass: missing"),
    ({"axes": ["yaw"], "yaw_inertia": 1e6, "mass": 1e5}, r"mass = 100000.0: the reference point does not move"),
    ({"mass": 1e5, "yaw_inertia": 1e6}, r"yaw_inertia = 1000000.0: the body does not turn .* add 'yaw'"),
    ({"mass": 1e5, "initial_yaw_rate": 0.1}, "initial_yaw_rate = 0.1: the body does not turn"),
    ({"axes": ["yaw"], "yaw_inertia": 1e6, "yaw_damping_ratio": 0.1}, "yaw has no spring.* a yaw_damping"),
    ({"mass": 1e5, "yaw_damping": 1e6}, "yaw_damping = 1000000.0: the body does not turn"),
    ({"mass": 1e5, "initial_yaw_deg": 10.0}, "initial_yaw_deg = 10.0: the body does not turn"),
    ({"axes": ["yaw"], "yaw_inertia": 1e6, "initial_yaw_deg": 200.0}, "initial_yaw_deg"),
    ({"axes": ["yaw"], "yaw_inertia": 1e6, "yaw_damping": -1.0}, "yaw_damping"),
    ({"axes": ["yaw"], "yaw_inertia": -1.0}, "yaw_inertia"),
])
def test_bad_dynamics_input_is_named(dynamics, message):
    with pytest.raises(CaseError, match=message):
        load_case(None, far_cylinder(dynamics))


def test_compliant_structure_deflects_by_its_load_over_its_stiffness(tmp_path):
    """A cylinder on a spring (f_n = 3 Hz, zeta 5 %) crushing into a held sheet: over the settled contact its
    mean displacement is its mean ice load over k (m q'' + c q' + k q = F averaged: the inertia and damping
    terms are the change of momentum and of q over the window, ~1 %); summary.json's static part F/k is
    loads.csv's."""
    m, f_n, zeta = 5.0e4, 3.0, 0.05
    k = m * (2.0 * math.pi * f_n) ** 2
    case = load_case(None, {
        **SMALL, "mesh.width": 10, "mesh.height": 6, "mesh.spacing": 0.8, "run.duration": 4.0,
        "run.load_interval": 0.01, "contact.crushing_pressure": 1.0e6,
        "hold": [{"shape": "edge", "side": s, "depth": 0.5} for s in ("top", "left", "right")],
        "structure": {"kind": "cylinder", "radius": 2.0, "center": [5.0, -2.6], "heading_deg": 90.0,
                      "velocity": 0.4, "length_below": 1.0, "length_above": 1.0,
                      "dynamics": {"mass": m, "stiffness": k, "damping_ratio": zeta}}})
    run_dir = tmp_path / "runs" / "compliant"  # laid out as a sweep's run, for scripts/vibration_table.py
    run_case(case, run_dir, device="cpu", progress=False, console=Console(quiet=True))
    with open(run_dir / "loads.csv") as fh:
        rows = list(csv.DictReader(fh))
    t = np.array([float(r["time"]) for r in rows])
    fy = np.array([float(r["fy"]) for r in rows])
    q = np.array([float(r["displacement_along"]) for r in rows])
    assert np.count_nonzero(fy) > len(rows) // 2
    window = t >= 1.0  # the face well in the sheet
    mean_f = float(fy[window].mean())  # along the heading (+y): the ice pushes it back, fy < 0
    assert mean_f < -5e4
    assert float(q[window].mean()) == pytest.approx(mean_f / k, rel=0.05)
    motion = json.loads((run_dir / "summary.json").read_text())["structures"]["cylinder"]["motion"]["along"]
    assert motion["displacement_mean"] == pytest.approx(motion["static_displacement_mean"], rel=0.1)
    touching = np.abs(fy) > 0  # the summary's static part is the load of loads.csv over k, from first contact
    first = int(np.argmax(touching))
    assert motion["static_displacement_mean"] == pytest.approx(float(fy[first:].mean()) / k, rel=1e-6)
    # At 0.4 m/s the load's slow changes carry most of the motion: the vibration beyond them is smaller.
    assert 0.0 < motion["vibration_std"] < motion["displacement_std"]
    # docs/cases.md's table script reads the run back: against the motion, so H and q are positive here.
    import importlib.util
    from pathlib import Path

    spec = importlib.util.spec_from_file_location(
        "vibration_table", Path(__file__).resolve().parents[1] / "scripts" / "vibration_table.py")
    script = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(script)
    (row,) = script.run_rows(tmp_path)
    late = t >= t[first] + 2.0
    assert row["h_mean"] == pytest.approx(-float(fy[late].mean()), rel=1e-9) and row["f_n"] == pytest.approx(f_n)
    assert row["q_mean"] == pytest.approx(row["static"], rel=0.05)
    assert "| 0.4 | 3 |" in script.table([row])


def test_torsional_spring_turns_by_the_ice_moment_over_its_stiffness(tmp_path):
    """A vertical plate on a torsional spring (f_n 32 Hz alone, zeta 5 %) crushing into a sheet held on three
    sides, which loads its half by the held edge more: over the settled contact its mean yaw is the mean ice
    moment about its pivot over k_psi (I psi'' + c psi' + k psi = M_z averaged), the moment taken from the
    loads' moment reference 1.5 m off the pivot (M_pivot = M_ref + offset x F); summary.json's static part
    is the same."""
    k = 4.0e7
    offset = np.array([1.5, 0.5, 0.0])
    case = load_case(None, {
        **SMALL, "mesh.width": 8, "mesh.height": 5, "run.duration": 1.2, "run.load_interval": 0.005,
        "hold": [{"shape": "edge", "side": s, "depth": 0.5} for s in ("top", "left", "right")],
        "structure": {"kind": "plane", "slope_deg": 90.0, "width": 4.0, "center": [2.0, -0.6], "heading_deg": 90.0,
                      "velocity": 0.2, "length_below": 1.0, "length_above": 1.0,
                      "moment_reference": [2.0 + offset[0], -0.6 + offset[1], 0.0],
                      "dynamics": {"axes": ["yaw"], "yaw_inertia": 1.0e3, "yaw_stiffness": k,
                                   "yaw_damping_ratio": 0.05}}})
    run_case(case, tmp_path, device="cpu", progress=False, console=Console(quiet=True))
    with open(tmp_path / "loads.csv") as fh:
        rows = list(csv.DictReader(fh))
    col = lambda c: np.array([float(r[c]) for r in rows])  # noqa: E731
    t, fx, fy = col("time"), col("fx"), col("fy")
    m_pivot = col("mz") + offset[0] * fy - offset[1] * fx
    window = t >= 0.5  # the face well in the sheet (contact from 0.17 s)
    assert float(m_pivot[window].mean()) > 2e5  # the held left edge carries more
    yaw = np.radians(col("yaw_deg"))
    assert float(yaw[window].mean()) == pytest.approx(float(m_pivot[window].mean()) / k, rel=0.02)
    motion = json.loads((tmp_path / "summary.json").read_text())["structures"]["plane"]["motion"]["yaw"]
    assert motion["displacement_mean"] == pytest.approx(motion["static_displacement_mean"], rel=0.02)
    np.testing.assert_allclose(col("x"), 2.0)  # the pivot holds


FALLING = {"speed": [0.0, 0.1, 0.4], "factor": [2.0, 2.0, 1.0]}  # a crushing strength falling past 0.1 m/s


def _spring_cylinder_case(p_c, table=None, v=0.25):
    """A cylinder on a spring (f_n 3 Hz, zeta 5 %) crushing at v into a small sheet held on three sides, its
    wall 0.05 m clear of the edge particles (contact from 0.2 s); loads.csv every 5 ms over 3 s."""
    m, f_n = 5.0e4, 3.0
    return load_case(None, {
        **SMALL, "mesh.width": 8, "mesh.height": 5, "run.duration": 3.0, "run.load_interval": 0.005,
        "contact.crushing_pressure": p_c, **({"contact.crushing_rate": table} if table else {}),
        "hold": [{"shape": "edge", "side": s, "depth": 0.5} for s in ("top", "left", "right")],
        "structure": {"kind": "cylinder", "radius": 2.0, "center": [4.0, -2.55], "heading_deg": 90.0, "velocity": v,
                      "length_below": 1.0, "length_above": 1.0,
                      "dynamics": {"mass": m, "stiffness": m * (2.0 * math.pi * f_n) ** 2, "damping_ratio": 0.05}}})


def _crushing_cylinder_on_a_spring(tmp_path, tag, p_c, table=None, v=0.25):
    """The structure's velocity along its motion after the first 0.5 s of _spring_cylinder_case's run."""
    run_case(_spring_cylinder_case(p_c, table, v), tmp_path / tag, device="cpu", progress=False,
             console=Console(quiet=True))
    with open(tmp_path / tag / "loads.csv") as fh:
        rows = [r for r in csv.DictReader(fh) if float(r["time"]) > 0.5]
    return np.array([float(r["velocity_along"]) for r in rows])


def test_crushing_strength_falling_with_speed_drives_the_vibration(tmp_path):
    """Negative damping (Blenkarn; Maattanen): with a crushing load F(u) of the indentation speed u = v + q',
    m q'' + c q' + k q = -F(v + q') linearises to m q'' + (c + dF/du) q' + k q = -F(v). A strength that falls
    with the speed (dF/du < 0, here -3e6 N s/m against c = 9.4e4) drives the structure's vibration; one that
    rises damps it. The three runs carry the same crushing pressure at the ice speed (1.5 MPa at 0.25 m/s).
    Measured (session 19, the structure's velocity std after 0.5 s): falling 0.330, rate-independent 0.130,
    rising 0.063 m/s (over three meshes 2.35-2.59x and 0.44-0.49x; at 0.2 m/s 2.2-2.3x and 0.49-0.53x).
    Tolerance: falling at least 1.8x, rising at most 0.7x the rate-independent run's."""
    plain = _crushing_cylinder_on_a_spring(tmp_path, "plain", 1.5e6).std()
    falling = _crushing_cylinder_on_a_spring(tmp_path, "falling", 1.0e6, FALLING)
    rising = _crushing_cylinder_on_a_spring(tmp_path, "rising", 1.0e6, {**FALLING, "factor": [1.0, 1.0, 2.0]})
    assert falling.std() >= 1.8 * plain, (falling.std(), plain)
    assert rising.std() <= 0.7 * plain, (rising.std(), plain)
    # Driven, the structure is pushed back at times (its speed v + q' below zero: -0.23 m/s measured, the
    # load building up before a release); damped, it never stops (v + q' >= 0.03 m/s measured).
    assert (0.25 + falling).min() < -0.15 and (0.25 + rising).min() > -0.05


def test_restart_with_rate_dependent_crushing_is_bit_identical(bit_identical_restart):
    """The contacts' filtered indentation speeds are State: a restart in mid-crush continues bit for bit."""
    case = _spring_cylinder_case(1.0e6, FALLING)
    probe = Simulation(case, device="cpu")
    steps = 2 * int(round(0.3 / probe.dt))  # the checkpoint 0.1 s into the contact
    straight = bit_identical_restart(case, steps)
    speeds = straight.state.structure_contact_rate.numpy()
    assert np.count_nonzero(speeds > 0) >= 1  # still crushing at the end (contact from 0.2 s)
