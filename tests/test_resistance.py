"""Lindqvist's (1989) level-ice resistance (rmib.analysis.resistance): one set of inputs worked by hand,
the limits the formula must meet, and bad inputs. No published worked example with every input stated was
found, so the numbers here are computed step by step in this file, apart from the module."""

from __future__ import annotations

import dataclasses
import math

import pytest

from rmib.analysis.resistance import LindqvistResistance, lindqvist_resistance

# An icebreaking-tanker-like bow in Baltic ice (not a published case): h 1 m, sigma_b 500 kPa, E 2 GPa
BASE = dict(thickness=1.0, flexural_strength=500e3, youngs_modulus=2e9, poisson_ratio=0.3, beam=22.0,
            draft=9.0, length=150.0, stem_deg=30.0, entrance_deg=25.0, speed=2.0, friction=0.1)


def run(**changes) -> LindqvistResistance:
    return lindqvist_resistance(**{**BASE, **changes})


def test_hand_computed_example():
    r = run()
    g, rho_w, rho_i = 9.81, 1025.0, 900.0
    # angles: tan(30) = 0.57735, sin(25) = 0.42262, tan psi = 1.36613, psi = 53.796 deg, cos psi = 0.59066
    tan_phi, sin_phi, cos_phi = math.tan(math.pi / 6), 0.5, math.sqrt(3.0) / 2
    sin_a, tan_a = math.sin(math.radians(25.0)), math.tan(math.radians(25.0))
    tan_psi = tan_phi / sin_a
    cos_psi = 1.0 / math.sqrt(1.0 + tan_psi**2)
    assert r.normal_angle_deg == pytest.approx(53.79601, abs=1e-5)
    # crushing: 0.5 * 500e3 * 1^2 * (0.57735 + 0.1 * 0.86603 / 0.59066) / (1 - 0.1 * 0.5 / 0.59066)
    rc = 0.5 * 500e3 * 1.0 * (tan_phi + 0.1 * cos_phi / cos_psi) / (1.0 - 0.1 * sin_phi / cos_psi)
    assert rc == pytest.approx(197_730.48, rel=1e-7)
    # bending: sqrt(2e9 / (12 * 0.91 * 9.81 * 1025)) = 134.9607 m^0.5
    scale = math.sqrt(2e9 / (12.0 * 0.91 * g * rho_w))
    rb = 27.0 / 64.0 * 500e3 * 22.0 * 1.0 / scale * (tan_psi + 0.1 * cos_phi / (sin_a * cos_psi)) * (1 + 1 / cos_psi)
    assert rb == pytest.approx(158_628.18, rel=1e-7)
    # submersion: 0.7 L = 105, T/tan phi = 15.588, B/(4 tan a) = 11.795, bow surface 13.5; T(B+T)/(B+2T) = 6.975
    bow = 9.0 * cos_phi * cos_psi * math.sqrt(1 / sin_phi**2 + 1 / tan_a**2)
    k = 0.1 * (105.0 - 9.0 / tan_phi - 22.0 / (4.0 * tan_a) + bow)
    rs = (rho_w - rho_i) * g * 1.0 * 22.0 * (9.0 * 31.0 / 40.0 + k)
    assert rs == pytest.approx(433_978.29, rel=1e-7)
    # speed factors: 1 + 1.4 * 2 / sqrt(9.81) = 1.89397, 1 + 9.4 * 2 / sqrt(9.81 * 150) = 1.49009
    breaking = (rc + rb) * (1.0 + 2.8 / math.sqrt(g))
    sub_dyn = rs * (1.0 + 18.8 / math.sqrt(g * 150.0))
    assert breaking + sub_dyn == pytest.approx(1_321_600.67, rel=1e-7)
    for got, want in [(r.crushing, rc), (r.bending, rb), (r.submersion, rs), (r.breaking, breaking),
                      (r.submersion_dynamic, sub_dyn), (r.total, breaking + sub_dyn)]:
        assert got == pytest.approx(want, rel=1e-12)


@pytest.mark.parametrize("entrance", [10.0, 25.0, 45.0, 80.0])
def test_bow_surface_friction_length(entrance):
    # T cos(phi) cos(psi) sqrt(1/sin^2 phi + 1/tan^2 alpha) reduces to T cos^2(phi) / sin(phi) for any alpha
    # (cos^2 psi = sin^2 a / (sin^2 a + tan^2 phi)); a K without the sqrt would not
    r = run(entrance_deg=entrance, length=200.0)
    phi, alpha = math.radians(30.0), math.radians(entrance)
    per_friction = r.submersion / ((1025.0 - 900.0) * 9.81 * 1.0 * 22.0) - 9.0 * 31.0 / 40.0
    bow = per_friction / 0.1 - (140.0 - 9.0 / math.tan(phi) - 22.0 / (4.0 * math.tan(alpha)))
    assert bow == pytest.approx(9.0 * math.cos(phi) ** 2 / math.sin(phi), rel=1e-10)


@pytest.mark.parametrize("stem", [15.0, 30.0, 60.0])
def test_frictionless_crushing_is_half_sigma_h2_tan_phi(stem):
    r = run(friction=0.0, stem_deg=stem, thickness=0.7)
    assert r.crushing == pytest.approx(0.5 * 500e3 * 0.7**2 * math.tan(math.radians(stem)), rel=1e-12)


def test_bending_scales_with_beam_and_h_to_the_1_5_crushing_with_h2():
    r = run()
    assert run(beam=44.0).bending == pytest.approx(2.0 * r.bending, rel=1e-12)
    assert run(thickness=4.0).bending == pytest.approx(8.0 * r.bending, rel=1e-12)
    assert run(thickness=0.25).bending == pytest.approx(r.bending / 8.0, rel=1e-12)
    assert run(thickness=3.0).crushing == pytest.approx(9.0 * r.crushing, rel=1e-12)
    assert run(beam=44.0).crushing == pytest.approx(r.crushing, rel=1e-12)  # the stem alone crushes


def test_bending_prefactor_matches_the_0_003_of_a_public_implementation():
    # msevon/ice-resistance-design-load-calculator folds 27/64 / sqrt(E/(12(1-nu^2) g rho_w)) into 0.003;
    # at E = 2 GPa, nu = 0.3, rho_w = 1025 kg/m^3 that prefactor is 0.003126
    r = run()
    psi = math.radians(r.normal_angle_deg)
    shape = (math.tan(psi) + 0.1 * math.cos(math.pi / 6) / (math.sin(math.radians(25.0)) * math.cos(psi))) \
        * (1.0 + 1.0 / math.cos(psi))
    assert r.bending / (500e3 * 22.0 * 1.0 * shape) == pytest.approx(0.003, rel=0.05)


def test_speed_factors():
    still = run(speed=0.0)
    assert still.breaking == pytest.approx(still.crushing + still.bending, rel=1e-15)
    assert still.submersion_dynamic == pytest.approx(still.submersion, rel=1e-15)
    assert still.total == pytest.approx(still.crushing + still.bending + still.submersion, rel=1e-15)
    speeds = [0.0, 1.0, 2.5, 4.0]
    br = [run(speed=v).breaking for v in speeds]
    slope = (still.crushing + still.bending) * 1.4 / math.sqrt(9.81 * 1.0)
    for v, b in zip(speeds, br):
        assert b == pytest.approx(br[0] + slope * v, rel=1e-12)
    # the static parts do not change with speed
    assert run(speed=4.0).crushing == still.crushing and run(speed=4.0).submersion == still.submersion


def test_normal_angle_and_as_dict():
    r = run(stem_deg=45.0, entrance_deg=30.0)
    assert r.normal_angle_deg == pytest.approx(math.degrees(math.atan(2.0)), rel=1e-12)  # tan 45 / sin 30
    d = r.as_dict()
    assert set(d) == {"crushing", "bending", "submersion", "breaking", "submersion_dynamic", "total",
                      "normal_angle_deg"}
    assert d["total"] == r.total
    with pytest.raises(dataclasses.FrozenInstanceError):
        r.total = 0.0


@pytest.mark.parametrize("name, value", [
    ("thickness", 0.0), ("thickness", -0.5), ("thickness", math.nan), ("flexural_strength", 0.0),
    ("youngs_modulus", -1e9), ("poisson_ratio", 0.5), ("poisson_ratio", -0.1), ("beam", 0.0),
    ("draft", -1.0), ("length", 0.0), ("stem_deg", 0.0), ("stem_deg", 90.0), ("entrance_deg", 90.0),
    ("entrance_deg", -5.0), ("speed", -1.0), ("speed", math.inf), ("friction", -0.1), ("water_density", 0.0),
    ("ice_density", 1100.0), ("ice_density", 0.0), ("gravity", 0.0),
])
def test_bad_input_names_argument_and_value(name, value):
    with pytest.raises(ValueError, match=rf"{name}={value!r}: must be"):
        run(**{name: value})


def test_friction_too_high_for_the_bow():
    # 1 - mu sin(phi) / cos(psi) > 0 needs mu < cos(psi) / sin(phi): 1.18 for the base bow, 0.21 at 60/10 deg
    run(friction=1.1)
    with pytest.raises(ValueError, match=r"friction=1\.2 .*friction too high for this bow"):
        run(friction=1.2)
    with pytest.raises(ValueError, match=r"friction=0\.3 with stem_deg=60\.0, entrance_deg=10\.0"):
        run(friction=0.3, stem_deg=60.0, entrance_deg=10.0)


def test_ship_too_short_for_its_bow():
    # 0.7 * 10 - 15.59 - 11.79 + 13.5 < 0: the friction length in K would be negative
    with pytest.raises(ValueError, match=r"length=10\.0: too short for this bow"):
        run(length=10.0)


def test_net_thrust_and_attainable_speed():
    """Juva and Riska's net thrust: T_B at rest, 0 at the open-water speed; against a constant resistance R0
    the attainable speed is the root of 2/3 r^2 + r/3 - (1 - R0/T_B) = 0; a resistance above the bollard
    pull at rest leaves the ship stuck (None)."""
    from rmib.analysis.resistance import attainable_speed, net_thrust

    assert net_thrust(0.0, 2e5, 6.0) == 2e5
    assert net_thrust(6.0, 2e5, 6.0) == pytest.approx(0.0, abs=1e-9)
    r0 = 1.2e5
    c = 1.0 - r0 / 2e5
    r = (-1.0 / 3.0 + math.sqrt(1.0 / 9.0 + 8.0 / 3.0 * c)) / (4.0 / 3.0)
    assert attainable_speed(2e5, 6.0, lambda v: r0) == pytest.approx(6.0 * r, rel=1e-9)
    assert attainable_speed(2e5, 6.0, lambda v: 2.1e5) is None
    # With Lindqvist's resistance, rising with speed: the thrust and the resistance meet there.
    res = lambda v: run(speed=v).total  # noqa: E731
    v = attainable_speed(3e6, 8.0, res)
    assert 0.0 < v < 6.0
    assert net_thrust(v, 3e6, 8.0) == pytest.approx(res(v), rel=1e-6)
