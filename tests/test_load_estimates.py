"""Ride-up on an inclined plane and the crushing bound of a sphere: the ISO 19906 / Croasdale numbers of
physics.md §7.2 with the ride-up term, the weight of ice the face carries measured from particles (a layer
laid on the face weighs what ISO's Z says), and the water-line chord against sampled geometry."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rmib.analysis.crushing import crushing_envelope, waterline_chord
from rmib.analysis.rideup import G, equivalent_height, ice_on_face, iso_load_band
from rmib.config import Structure
from rmib.sim.structures import plane_frame
from rmib.sweep.reference import iso_inclined_plane_load


def test_face_ratio_and_locking():
    assert iso_inclined_plane_load(0.3, 45.0, 20.0, 0.25).xi == pytest.approx(1.25 / 0.75, rel=1e-12)
    assert iso_inclined_plane_load(0.3, 30.0, 20.0, 0.0).xi == pytest.approx(math.tan(math.radians(30.0)), rel=1e-12)
    with pytest.raises(ValueError, match="slope 80.0 deg"):
        iso_inclined_plane_load(0.3, 80.0, 20.0, 0.25)  # cos 80 < 0.25 sin 80: the face locks


def test_croasdale_matches_physics_md():
    # physics.md §7.2 (h = 0.3 m, sigma_f = 0.5 MPa, E = 1 GPa, nu = 0.33, w = 20 m, 45 deg, mu = 0.25)
    b = iso_inclined_plane_load(0.3, 45.0, 20.0, 0.25, 0.5e6, 1e9, 1025.0, poisson_ratio=0.33)
    assert b.vertical_per_width == pytest.approx(4.25e3, rel=0.005)
    assert b.characteristic_length == pytest.approx(3.98, rel=0.005)
    assert b.horizontal_2d == pytest.approx(142e3, rel=0.005)
    assert b.horizontal_iso == pytest.approx(211e3, rel=0.005)
    # ISO's ride-up term per metre of ride-up height: H_R(Z = 1 m) = xi rho_i g h w / sin a = 128 kN
    w_1m = 920.0 * G * 0.3 * 20.0 * 1.0 / math.sin(math.radians(45.0))
    low, high = iso_load_band(np.array([0.0, w_1m]), b, 0.5e6, 0.3, 20.0)
    assert low[1] - low[0] == pytest.approx(128e3 / (1 - 142e3 / (0.5e6 * 0.3 * (20 + math.pi**2 * 3.98 / 4))), rel=0.01)
    assert high[0] == pytest.approx(211e3 * 1.05, rel=0.01)  # "that factor is about 1.05 at 45 deg"


def test_layer_on_the_face_weighs_iso_height():
    plane = Structure(kind="plane", slope_deg=45.0, width=20.0, heading_deg=90.0, length_above=8.0)
    normal, up, across = axes = plane_frame(plane)
    h, rho, d, length = 0.3, 920.0, 0.25, 3.0
    ref = np.array([0.0, 5.0, 0.0])
    s_up, s_across = np.meshgrid(np.arange(d / 2, length, d), np.arange(-10.0 + d / 2, 10.0, d), indexing="ij")
    layer = ref + s_up.reshape(-1, 1) * up + s_across.reshape(-1, 1) * across + 0.5 * h * normal
    # not carried: the floating sheet in front, ice beside the plane, ice behind the face
    sheet = np.array([[x, y, -0.12] for x in np.arange(-9, 9, 1.0) for y in (5.5, 7.0, 9.0)])
    beside = ref + 1.0 * up + 10.5 * across + 0.5 * h * normal
    behind = ref + 1.0 * up - 1.0 * normal
    points = np.vstack([layer, sheet, beside, behind])
    mass = np.full(len(points), rho * h * d * d)
    on = ice_on_face(points, mass, ref, axes, plane.length_above, 10.0, 0.0, h)
    assert on["count"] == len(layer)
    assert on["weight"] == pytest.approx(len(layer) * rho * h * d * d * G, rel=1e-12)
    # the layer covers the face up to height length sin a: ISO's Z of the same weight
    assert equivalent_height(on["weight"], rho * h, 20.0, 45.0) == pytest.approx(length * math.sin(math.radians(45.0)), rel=1e-9)
    assert on["top"] == pytest.approx(layer[:, 2].max(), rel=1e-12)
    # a pile: a second layer resting on the first is carried too; one beyond pile_depth is not
    second = layer + 0.3 * normal
    far = layer + 5.0 * normal
    both = ice_on_face(np.vstack([layer, second, far]), np.full(3 * len(layer), rho * h * d * d), ref, axes, 8.0,
                       10.0, 0.0, h)
    assert both["count"] == 2 * len(layer)


def test_waterline_chord_against_geometry():
    # circle of the deep preset's sphere (R 25 m, centre 0.5 m above water) pushed delta past a straight edge
    R, c = 25.0, 0.5
    a = math.sqrt(R * R - c * c)
    x = np.linspace(-30.0, 30.0, 600001)  # the edge y = 0, sampled every 0.1 mm
    for delta in (0.05, 0.5, 2.0, 10.0):
        inside = x**2 + (0.0 - (delta - a)) ** 2 <= a * a  # circle centre at y = delta - a
        measured = inside.sum() * (x[1] - x[0])
        assert waterline_chord(R, c, np.array([delta]))[0] == pytest.approx(measured, abs=2e-4)
    assert waterline_chord(R, c, np.array([0.0, -1.0, a, 2 * a])).tolist() == pytest.approx([0, 0, 2 * a, 2 * a])
    with pytest.raises(ValueError, match="centre_height=30"):
        waterline_chord(R, 30.0, np.array([1.0]))


def test_crushing_envelope_is_cap_times_chord():
    t = np.array([0.0, 0.2, 1.2])
    env = crushing_envelope(t, 0.2, 0.5, 25.0, 0.5, 2.1e6, 0.3)
    assert env[0] == 0.0 and env[1] == 0.0
    assert env[2] == pytest.approx(2.1e6 * 0.3 * waterline_chord(25.0, 0.5, np.array([0.5]))[0], rel=1e-12)
