"""Ice-load histories: breaking cycles, the slope the load acts on, and the motion of a structure that
moves under its load (host, numpy/scipy).

A breaking event shows as a peak of the horizontal load followed by a drop (the hinge crack); the
peaks are found with scipy.signal.find_peaks by *prominence*, the drop on either side, so that the
noise of contact chatter does not count. The effective slope inverts the load ratio of a face with
Coulomb friction that the ice slides up: H/V = (sin a + mu cos a)/(cos a - mu sin a) = tan(a + atan mu)
(the xi of ISO 19906 / Croasdale, physics.md §7).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.integrate import trapezoid
from scipy.signal import detrend, find_peaks, periodogram

PEAK_PROMINENCE = 0.25
"Smallest drop on both sides of a counted peak, as a fraction of the largest load [-]."


def contact_rows(forces: np.ndarray) -> np.ndarray:
    """Rows of a structure's load records (rows of fx, fy, fz [N]) with any force on it: the first is its first
    contact, from which the summaries count."""
    return np.flatnonzero(np.abs(np.asarray(forces, float)).sum(axis=1) > 0)


def load_cycles(time: np.ndarray, load: np.ndarray, prominence: float = PEAK_PROMINENCE) -> dict:
    """Breaking cycles of a load history (time [s], load [N] >= 0, e.g. |horizontal load|).

    Returns peak_count, peak_times [s], peak_values [N], peak_median [N], period [s] (mean spacing
    of the peaks; None with fewer than two)."""
    t = np.asarray(time, dtype=np.float64)
    f = np.abs(np.asarray(load, dtype=np.float64))
    if len(f) < 3 or not np.any(f > 0):
        return {"peak_count": 0, "peak_times": [], "peak_values": [], "peak_median": 0.0, "period": None}
    idx, _ = find_peaks(f, prominence=prominence * float(f.max()))
    times, values = t[idx], f[idx]
    return {"peak_count": int(len(idx)), "peak_times": times.tolist(), "peak_values": values.tolist(),
            "peak_median": float(np.median(values)) if len(idx) else 0.0,
            "period": float(np.diff(times).mean()) if len(idx) > 1 else None}


def effective_slope_deg(horizontal: float, vertical: float, friction: float) -> float | None:
    """Slope [deg from horizontal] of a frictional face that gives the load ratio H/V (ice sliding up
    it): a = atan(H/V) - atan(mu). None when there is no vertical load."""
    if vertical <= 0.0:
        return None
    return math.degrees(math.atan(horizontal / vertical) - math.atan(friction))


def breaking_summary(time: np.ndarray, fx: np.ndarray, fy: np.ndarray, fz: np.ndarray, friction: float,
                     start: int = 0) -> dict:
    """Horizontal-load cycles and the load ratio from the first contact (row `start`) on; loads [N] on
    the structure in global axes (magnitudes of the horizontal and vertical parts are used)."""
    sl = slice(start, None)
    h = np.hypot(np.asarray(fx)[sl], np.asarray(fy)[sl])
    v = np.abs(np.asarray(fz)[sl])
    cycles = load_cycles(np.asarray(time)[sl], h)
    h_mean, v_mean = (float(h.mean()), float(v.mean())) if len(h) else (0.0, 0.0)
    return {"horizontal_mean": h_mean, "vertical_mean": v_mean,
            "horizontal_peak_count": cycles["peak_count"], "horizontal_peak_median": cycles["peak_median"],
            "horizontal_peak_times": cycles["peak_times"], "breaking_period": cycles["period"],
            "vertical_over_horizontal": v_mean / h_mean if h_mean > 0 else None,
            "effective_slope_deg": effective_slope_deg(h_mean, v_mean, friction)}


def dominant_frequency(time: np.ndarray, signal: np.ndarray) -> float | None:
    """Frequency of the largest peak of the periodogram of `signal` (linear trend removed) [Hz], or None for
    fewer than 8 samples or a flat signal. Samples are taken evenly over the time span (a run's last
    loads.csv row may close a shorter interval)."""
    t, x = np.asarray(time, float), np.asarray(signal, float)
    if len(x) < 8 or not t[-1] > t[0]:
        return None
    even = np.linspace(t[0], t[-1], len(t))
    freq, power = periodogram(detrend(np.interp(even, t, x)), fs=(len(t) - 1) / (t[-1] - t[0]))
    if len(power) < 2 or not power[1:].max() > 0.0:
        return None
    return float(freq[1 + np.argmax(power[1:])])


def motion_summary(time: np.ndarray, motion: np.ndarray, axes: list[str], stiffness, start: int = 0,
                   load: np.ndarray | None = None) -> dict:
    """Per moving axis of a structure ([structure.dynamics]): `axis_motion` of its displacement from its path
    point, from row `start` on (the first contact; the runner gives 0 for a run without any). `motion`: rows
    of (displacement along, across, vertical, then their rates); `stiffness` per axis [N/m]; `load`: the ice
    load on the frame's axes (rows of along, across, vertical [N]). Axes other than those three ('yaw') are
    left to the caller."""
    from ..config import AXES

    out = {}
    for axis in axes:
        if axis not in AXES:
            continue
        a = AXES.index(axis)
        if len(motion) > start:
            out[axis] = axis_motion(time, motion[:, a], motion[:, 3 + a], stiffness[a], start,
                                    None if load is None else np.asarray(load, float)[:, a])
    return out


def axis_motion(time: np.ndarray, q: np.ndarray, qdot: np.ndarray, stiffness: float, start: int = 0,
                load: np.ndarray | None = None) -> dict:
    """One moving axis' displacement q (mean, standard deviation, largest |value| signed) and its rate (mean,
    mean over the second half: a ship's settled speed relative to its path; standard deviation), from row
    `start` on, and the dominant frequency there: of the displacement on a sprung axis, of the rate on a free
    one (a ship's speed fluctuating with the breaking). On a sprung axis with the ice `load` on it, also the
    static displacement F/k (its mean), and the vibration q - F/k (the response beyond the static one:
    standard deviation and dominant frequency, near f_n when the structure rings). The yaw is an axis too:
    its angle, its rate, its torsional stiffness and the ice moment."""
    t = np.asarray(time, float)[start:]
    q, qdot = np.asarray(q, float)[start:], np.asarray(qdot, float)[start:]
    out = {"displacement_mean": float(q.mean()), "displacement_std": float(q.std()),
           "displacement_peak": float(q[np.argmax(np.abs(q))]), "velocity_mean": float(qdot.mean()),
           "velocity_mean_settled": float(qdot[len(qdot) // 2:].mean()),
           "velocity_std": float(qdot.std()),
           "dominant_frequency": dominant_frequency(t, q if stiffness > 0.0 else qdot)}
    if stiffness > 0.0 and load is not None:
        static = np.asarray(load, float)[start:] / stiffness
        vibration = q - static
        out.update(static_displacement_mean=float(static.mean()), vibration_std=float(vibration.std()),
                   vibration_frequency=dominant_frequency(t, vibration))
    return out


def settling_time(time: np.ndarray, value: np.ndarray, target: float, tolerance: float) -> float | None:
    """The time from which `value` stays within `tolerance` of `target` to the end (None: it is not there at
    the end): a weathervaning vessel's time to turn into the drift."""
    outside = np.flatnonzero(np.abs(np.asarray(value, float) - target) > tolerance)
    if not len(outside):
        return float(time[0])
    return None if outside[-1] == len(value) - 1 else float(time[outside[-1] + 1])


def yaw_balance(time: np.ndarray, yaw: np.ndarray, yaw_rate: np.ndarray, moment: np.ndarray, inertia: float,
                stiffness: float = 0.0, damping: float = 0.0) -> dict:
    """The yaw's angular-momentum balance [N m s] from records at `time` (the first row the start):
    psi, psi' [rad, rad/s] at each time and `moment` M_z [N m] the mean over the interval that ends there
    (loads.csv's; moment[0] unused). The ice's angular impulse sum M_z dt equals I (psi'(end) - psi'(0)) plus
    the restoring impulse int k psi dt + c (psi(end) - psi(0)); only the spring's integral (trapezoid over the
    records) is not exact."""
    t, psi, rate = (np.asarray(a, float) for a in (time, yaw, yaw_rate))
    impulse = float(np.sum(np.asarray(moment, float)[1:] * np.diff(t)))
    restoring = stiffness * float(trapezoid(psi, t)) + damping * float(psi[-1] - psi[0])
    return {"ice_angular_impulse": impulse, "inertia_rate_change": float(inertia * (rate[-1] - rate[0])),
            "restoring_impulse": restoring}


def run_yaw_balance(loads: dict, dynamics) -> dict:
    """yaw_balance of one structure's loads.csv columns (`RunDir.loads()[name]`: yaw in degrees) from the start
    of `dynamics` ([structure.dynamics]: its initial yaw and rate, inertia, spring and water damping)."""
    return yaw_balance(np.r_[0.0, loads["time"]], np.radians(np.r_[dynamics.initial_yaw_deg, loads["yaw_deg"]]),
                       np.r_[dynamics.initial_yaw_rate, np.radians(loads["yaw_rate_deg_per_s"])],
                       np.r_[0.0, loads["mz"]], dynamics.yaw_inertia, dynamics.yaw_stiffness, dynamics.yaw_damping)


__all__ = ["PEAK_PROMINENCE", "axis_motion", "breaking_summary", "contact_rows", "dominant_frequency", "effective_slope_deg", "load_cycles",
           "motion_summary", "run_yaw_balance", "settling_time", "yaw_balance"]
