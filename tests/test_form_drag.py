"""Form drag of the exposed faces (forces.form_drag) against the pressure-drag law on a W x H floe.

A rectangle moving at w along x with its edges along x and y leads with one face: F_x = -1/2 rho_w C_f d H w^2
(d the draft). Turned by theta, two faces lead: F = -1/2 rho_w C_f d |w| w sum L cos(phi) over the faces
whose normal is within 90 deg of the motion (phi the angle between them): their frontal length. Tolerance: 1e-4 relative
(float32 faces and the turn's least-squares angle on a rigidly turned sheet).
The time integration of the same law is tested in tests/test_drift.py (spin-up in a current, free drift).
"""

import numpy as np
import pytest

import rmib
from rmib.forces.environment import eval_form_drag

W, H, SPEED = 10.0, 8.0, 0.5
RECTANGLE = ["mesh.width=10", "mesh.height=8", "mesh.origin=[0,0]", "mesh.spacing=1.0", "mesh.refine=[]", "load=[]",
             "hold=[]", "mesh.lloyd_iterations=3", "water.current=[0,0]"]


def _drag(sim, u=None, velocity=(SPEED, 0.0), bond_state=None) -> np.ndarray:
    """Total form drag on the sheet [N] (x, y) at displacement u and a uniform horizontal velocity."""
    st, n = sim.state, sim.model.particle_count
    if u is not None:
        st.particle_u.assign(np.asarray(u, np.float32))
    v = np.zeros((n, 3), np.float32)
    v[:, :2] = velocity
    st.particle_v.assign(v)
    if bond_state is not None:
        st.bond_state.assign(np.asarray(bond_state, np.int32))
    st.particle_f.zero_()
    eval_form_drag(sim.model, st)
    return st.particle_f.numpy().astype(np.float64).sum(axis=0)[:2]


def _pressure(sim) -> float:
    """1/2 rho_w C_f d [kg/m^3 m] at the floe's hydrostatic draft."""
    ice, water = sim.case.ice, sim.case.water
    return 0.5 * water.density * water.form_drag * ice.density / water.density * ice.thickness


def _turned(sim, theta: float) -> np.ndarray:
    """Displacement that turns the sheet rigidly by theta about its centre."""
    X = sim.model.particle_X
    c = X[:, :2].mean(axis=0)
    rot = np.array([[np.cos(theta), -np.sin(theta)], [np.sin(theta), np.cos(theta)]])
    u = np.zeros_like(X)
    u[:, :2] = (X[:, :2] - c) @ rot.T + c - X[:, :2]
    return u


@pytest.fixture(scope="module")
def sheet():
    return rmib.Simulation("default", device="cpu", overrides=RECTANGLE)


@pytest.mark.parametrize("theta_deg", [0.0, 30.0, 90.0, 200.0])
def test_a_floe_leads_with_the_faces_it_has_turned_to(sheet, theta_deg):
    """Its faces turn with the floe: after a 90 deg turn the long side (W) leads instead of the short (H)."""
    theta = np.radians(theta_deg)
    got = _drag(sheet, _turned(sheet, theta))
    # Outward normals of the four sides after the turn, with their lengths.
    normals = [(H, theta), (W, theta + np.pi / 2), (H, theta + np.pi), (W, theta - np.pi / 2)]
    frontal = sum(length * max(np.cos(angle), 0.0) for length, angle in normals)
    want = -_pressure(sheet) * frontal * SPEED * np.array([SPEED, 0.0])
    np.testing.assert_allclose(got, want, rtol=1e-4, atol=1e-4 * np.abs(want).max())


def test_a_crack_exposes_its_faces_as_it_opens(sheet):
    """Bonds across x = 5.25 (clear of the outline's nodes) broken: pressed shut (broken, or released and
    pushed back together) the crack adds no drag; the trailing piece's crack face leads
    once the faces part, by the gap over h up to release (past h: whole), and its zig-zag of cell faces
    drags as the straight face it spans, 1/2 rho_w C_f d H w^2 (to 1 %: the zig-zag doubles back a little)."""
    X = sheet.model.particle_X
    bonds = np.stack([sheet.model.bond_i.numpy(), sheet.model.bond_j.numpy()], axis=1)
    cut = 5.25
    assert np.abs(X[:, 0] - cut).min() > 1e-3
    across = (X[bonds, 0].min(axis=1) < cut) & (X[bonds, 0].max(axis=1) > cut)
    ahead = X[:, 0] > cut
    intact = _drag(sheet, np.zeros_like(X), bond_state=np.zeros(len(bonds)))
    h = sheet.case.ice.thickness

    def with_gap(gap, state):
        u = np.zeros_like(X)
        u[ahead, 0] = gap
        return _drag(sheet, u, bond_state=np.where(across, state, 0))

    shut = with_gap(0.0, 1)  # broken, faces touching
    half = with_gap(0.5 * h, 1)
    released = with_gap(2.0 * h, 2)
    closed_again = with_gap(0.0, 2)  # released, then pushed back together
    np.testing.assert_allclose(shut, intact, rtol=1e-6, atol=1e-6 * np.abs(intact).max())
    np.testing.assert_allclose(closed_again, intact, rtol=1e-6, atol=1e-6 * np.abs(intact).max())
    crack = released - intact
    straight = -_pressure(sheet) * H * SPEED**2
    np.testing.assert_allclose(crack, [straight, 0.0], rtol=1e-2, atol=1e-2 * abs(straight))
    # Half open: each bond's weight is its own stretch over h (the bonds cross the cut at an angle).
    d = X[bonds[:, 1]] - X[bonds[:, 0]]
    stretch = np.linalg.norm(d + np.where(ahead[bonds[:, 1]], 1.0, -1.0)[:, None] * [0.5 * h, 0, 0], axis=1) \
        - np.linalg.norm(d, axis=1)
    weight = np.clip(stretch[across] / h, 0.0, 1.0)
    assert 0.2 < weight.min() and weight.max() < 0.55
    assert weight.max() * crack[0] * 1.0001 < half[0] - intact[0] < weight.min() * crack[0] * 0.9999


def test_a_jam_drags_on_its_exposed_faces_only():
    """Two 6 x 6 m floes in a line, carried by a 1 m/s current onto a fixed wall, come to rest pressed
    together: the wall then carries the skin drag of both, rho_w C_w (2 W^2) U^2, and the form drag of the
    faces the current meets, 1/2 rho_w C_f d L U^2 with L the upstream floe's face and whatever of the
    downstream floe's sticks out of its lee (the discrete edges nest, staggered by half a spacing: ~0.5 m
    here, measured from the corners). Without the shelter the downstream floe's face, pressed against the
    upstream floe, takes it too (+67 %). Measured: 0.992 of it (the rims' bumps leave centimetre gaps between
    some pairs, which cover their faces in part); asserted within 3 %, the load's mean over 30-35 s."""
    W, U, gap = 6.0, 1.0, 1.6
    sim = rmib.Simulation("default", device="cpu", overrides=[
        f"mesh.floes=[[[0,0],[{W},0],[{W},{W}],[0,{W}]],[[{-W - gap},0],[{-gap},0],[{-gap},{W}],[{-W - gap},{W}]]]",
        "mesh.spacing=1.0", "mesh.refine=[]", "load=[]", "hold=[]", "mesh.lloyd_iterations=5",
        "bond.breakable=false", f"water.current=[{U},0]", "contact.detection=brute", "contact.ice_structure_friction=0",
        f"structure={{kind='plane', slope_deg=90.0, width=10.0, center=[{W + gap},3.0], heading_deg=180.0, "
        "velocity=0.0, length_below=1.0, length_above=1.0}"])
    ice, water = sim.case.ice, sim.case.water
    loads = []
    while sim.state.time < 35.0:
        sim.step(200)
        if sim.state.time > 30.0:
            loads.append(float(sim.state.structure_f.numpy()[0][0]))
    assert np.abs(sim.velocities).max() < 0.01  # at rest
    X = sim.positions
    upstream = X[:, 0] < X[:, 0].min() + W + 0.5 * gap
    ya, yb = X[upstream, 1], X[~upstream, 1]
    exposed = max(ya.min() - yb.min(), 0.0) + max(yb.max() - ya.max(), 0.0)
    assert exposed < 1.0
    skin = water.density * sim.model.drag_skin * 2 * W * W * U**2
    form = 0.5 * water.density * water.form_drag * (ice.density / water.density * ice.thickness) * U**2
    want, unsheltered = skin + form * (W + exposed), skin + form * 2 * W
    assert abs(np.mean(loads) / want - 1.0) < 0.03, (np.mean(loads), want, unsheltered)


def test_drag_off_and_without_water():
    """water.form_drag = 0 or a dry sheet: no form drag."""
    for extra in (["water.form_drag=0"], ["water.enabled=false"]):
        sim = rmib.Simulation("default", device="cpu", overrides=[*RECTANGLE, *extra])
        assert not _drag(sim).any()


def test_form_drag_key_is_checked():
    with pytest.raises(rmib.CaseError, match=r"water.form_drag"):
        rmib.load_case("default", {"water": {"form_drag": -1.0}})
