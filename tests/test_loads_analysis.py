"""Load-history analysis (rmib.analysis.loads): breaking cycles and the effective slope."""

import math

import numpy as np
import pytest

from rmib.analysis.loads import breaking_summary, effective_slope_deg, load_cycles


def sawtooth(period=2.5, duration=30.0, dt=0.05, peak=100e3, noise=0.0, seed=0):
    """Ice-breaking-like history: linear rise over a period, sudden drop to 20 %, plus chatter."""
    t = np.arange(0.0, duration, dt)
    f = peak * (0.2 + 0.8 * ((t % period) / period))
    return t, f + noise * peak * np.random.default_rng(seed).standard_normal(len(t))


def test_sawtooth_period_and_count():
    t, f = sawtooth(noise=0.03)
    c = load_cycles(t, f)
    assert c["peak_count"] == 11  # drops at 2.5, 5, ..., 27.5 s (the last ramp has no drop after it)
    assert c["period"] == pytest.approx(2.5, rel=0.02)
    assert c["peak_median"] == pytest.approx(100e3, rel=0.1)


def test_chatter_alone_is_not_a_cycle():
    t = np.arange(0.0, 10.0, 0.05)
    f = 50e3 * (1.0 + 0.05 * np.sin(40.0 * t))  # 5 % ripple: below the 25 % prominence
    assert load_cycles(t, f)["peak_count"] == 0
    assert load_cycles(t, np.zeros_like(t))["period"] is None


@pytest.mark.parametrize("alpha", [11.5, 30.0, 45.0])
def test_effective_slope_inverts_the_cone_ratio(alpha):
    mu = 0.25
    a = math.radians(alpha)
    xi = (math.sin(a) + mu * math.cos(a)) / (math.cos(a) - mu * math.sin(a))  # physics.md §7.1
    assert effective_slope_deg(xi * 84e3, 84e3, mu) == pytest.approx(alpha, abs=1e-9)
    assert effective_slope_deg(1.0, 0.0, mu) is None


def test_breaking_summary_from_first_contact():
    t, h = sawtooth(period=2.0, duration=20.0)
    h[:40] = 0.0  # no contact for the first 2 s
    fx, fy, fz = 0.6 * h, -0.8 * h, 2.0 * h  # |H| = h, V/H = 2
    b = breaking_summary(t, fx, fy, fz, friction=0.25, start=40)
    assert b["horizontal_mean"] == pytest.approx(h[40:].mean())
    assert b["vertical_over_horizontal"] == pytest.approx(2.0)
    assert b["effective_slope_deg"] == pytest.approx(math.degrees(math.atan(0.5) - math.atan(0.25)))
    assert b["breaking_period"] == pytest.approx(2.0, rel=0.02)
