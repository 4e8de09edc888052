"""Regular incident waves under the ice (water.waves): the water's surface and its orbital motion.

Linear (Airy) waves, superposed: component c has elevation eta_c = A_c cos(theta_c), theta_c = k_c.x - omega_c t
+ phi_c, with omega_c^2 = g k_c tanh(k_c H) (deep water, H absent: omega^2 = g k). At the surface the water
moves with the orbital velocity u_c = A_c omega_c coth(k_c H) cos(theta_c) k^_c horizontally (deep water:
coth = 1) and w_c = A_c omega_c sin(theta_c) vertically. The ice feels them through the environment force
(forces.environment): the wave's pressure at the ice's draft is hydrostatic in eta (e^{k z} ~ 1 for
k d << 1), so its buoyancy counts the submerged depth below the local surface z_w + eta, and the pressure's
horizontal gradient pushes the submerged volume, F_h = -rho_w g V_sub grad(eta) (Froude-Krylov: a small floe
then surges with the water, which accelerates at g k A sin(theta) = -g grad(eta)); its drags and heave
dashpot act on its velocity relative to the water's (current + orbital). The whole field grows
from calm over the ramp time t_r, by (1 - cos(pi t / t_r))/2 (the orbital velocity too), so that the sheet
is not struck at once.

Attenuation into the ice (water.waves[].attenuation alpha, ice_edge s_0): each component's amplitude decays
past the ice edge as A e^(-alpha s), s = d.x - s_0 > 0 along its unit direction d (up to the edge, s <= 0, it
is A), and so do its orbital velocity and its slope, which gains the decay's own gradient:
grad(eta_c) = -A e^(-alpha s) (k sin(theta) + alpha cos(theta)) d. This is the observed exponential decay
of waves in ice, prescribed with the user's rate (from measurements or a model: the field does not solve for
it), valid where alpha << k, the decay slow over a wavelength.

An irregular sea (water.wave_spectrum): a JONSWAP or Pierson-Moskowitz spectrum S(omega) of significant height
H_s and peak period T_p laid out as regular components along one direction (long-crested), at equal steps
d_omega over a range of omega_p, with amplitudes sqrt(2 S d_omega) scaled to carry m0 = H_s^2/16, random
phases from a seed and attenuation alpha_p (omega / omega_p)^n (spectrum_waves); they join water.waves, so everything above holds per component.

The field is prescribed: the ice neither damps nor scatters it beyond the given alpha, and the water under it
moves as in open water with the local amplitude. Valid for thin ice, where the waves are long against the
ice's flexural length and the sheet follows them.

Held between evaluations (held_surface): the field is summed over its components at each particle every
`hold_steps` steps (hold_steps: the fastest component turns by at most HOLD_PHASE rad over the hold, at most
MAX_HOLD_STEPS steps), with its time derivative, and carried forward in between as value + rate (t - t_held):
a first-order Taylor step whose remainder is at most (HOLD_PHASE)^2 / 2 = 1e-5 of each component's amplitude.
A sea's tens of components cost the step most of its time when summed every step (benchmarks/RESULTS.md);
the particle's own motion over the hold (under a millimetre) is not followed. The held values and their
time are State arrays (checkpointed: a restart continues bit for bit).
"""

from __future__ import annotations

import math

import numpy as np
import warp as wp

from ..config import Wave

wp.set_module_options({"enable_backward": False, "fast_math": True})

STEEPEST = math.pi / 7.0  # A k of the steepest (breaking) Stokes wave, H / lambda = 1/7
HOLD_PHASE = 0.0045
"Largest phase [rad] the fastest wave turns through while the field is held: the Taylor remainder (1e-5)."
MAX_HOLD_STEPS = 16
"Most steps the field is held (beyond ~16 the sum's cost is already a few per cent of the step)."


@wp.struct
class Waves:
    """The wave field, one launch argument (the Environment's `waves`): count 0 is calm water."""

    count: int
    position: wp.array(dtype=wp.vec3)  # the particles' reference positions (their current x, y: + u)
    phase: wp.array(dtype=wp.vec4)  # (k_x, k_y [1/m], omega [1/s], phi [rad]) of each wave
    motion: wp.array(dtype=wp.vec4)  # (A [m], A omega coth(k H) / k [m^2/s], A omega [m/s], 0) of each wave
    decay: wp.array(dtype=wp.vec2)  # (alpha [1/m], s_0 [m]) of each wave: its attenuation past the ice edge
    ramp_time: float  # t_r [s]; 0: at full height from the start
    hold: wp.float64  # re-sum the field once it has been held this long [s] ((hold_steps - 1/2) dt); 0: every call
    held: wp.array(dtype=wp.vec4)  # per particle 3 rows: (eta, u), their rates, (grad eta x, y, its rates x, y)
    held_time: wp.array(dtype=wp.float64)  # the time each particle's held field was summed at [s]


@wp.func
def wave_ramp(time: float, ramp_time: float):
    """(1 - cos(pi t / t_r))/2 up to t_r, then 1."""
    if time >= ramp_time:
        return 1.0
    return 0.5 * (1.0 - wp.cos(3.14159265358979 * time / ramp_time))


@wp.func
def wave_ramp_rate(time: float, ramp_time: float):
    """d/dt of wave_ramp [1/s]: (pi / 2 t_r) sin(pi t / t_r) up to t_r, then 0."""
    if time >= ramp_time:
        return 0.0
    return 1.5707963267949 / ramp_time * wp.sin(3.14159265358979 * time / ramp_time)


@wp.func
def wave_surface_rates(x: wp.vec3, time: float, waves: Waves):
    """(eta [m], the water's orbital velocity at the surface [m/s], grad(eta) (x, y, 0) [-]) at horizontal
    position x and time, and their time derivatives at x (theta' = -omega; the ramp's by the product rule)."""
    eta = float(0.0)
    u = wp.vec3(0.0)
    slope = wp.vec3(0.0)
    eta_rate = float(0.0)
    u_rate = wp.vec3(0.0)
    slope_rate = wp.vec3(0.0)
    for c in range(waves.count):
        p = waves.phase[c]
        m = waves.motion[c]
        d = waves.decay[c]
        theta = p[0] * x[0] + p[1] * x[1] - p[2] * time + p[3]
        cos_t = wp.cos(theta)
        sin_t = wp.sin(theta)
        f = float(1.0)  # the amplitude's share left at x
        decay_slope = float(0.0)  # the decay's own slope, alpha cos(theta) / k past the edge
        decay_rate = float(0.0)  # and its rate over omega, alpha sin(theta) / k
        if d[0] > 0.0:
            k = wp.sqrt(p[0] * p[0] + p[1] * p[1])
            s = (p[0] * x[0] + p[1] * x[1]) / k - d[1]  # distance into the ice along the wave
            if s > 0.0:
                f = wp.exp(-d[0] * s)
                decay_slope = d[0] * cos_t / k
                decay_rate = d[0] * sin_t / k
        fw = f * p[2]
        eta += f * m[0] * cos_t
        u += f * wp.vec3(m[1] * cos_t * p[0], m[1] * cos_t * p[1], m[2] * sin_t)
        slope -= (f * m[0] * (sin_t + decay_slope)) * wp.vec3(p[0], p[1], 0.0)
        eta_rate += fw * m[0] * sin_t
        u_rate += fw * wp.vec3(m[1] * sin_t * p[0], m[1] * sin_t * p[1], -m[2] * cos_t)
        slope_rate += (fw * m[0] * (cos_t - decay_rate)) * wp.vec3(p[0], p[1], 0.0)
    r = wave_ramp(time, waves.ramp_time)
    dr = wave_ramp_rate(time, waves.ramp_time)
    return r * eta, r * u, r * slope, dr * eta + r * eta_rate, dr * u + r * u_rate, dr * slope + r * slope_rate


@wp.func
def wave_surface(x: wp.vec3, time: float, waves: Waves):
    """(eta [m], the water's orbital velocity at the surface [m/s], grad(eta) (x, y, 0) [-]) at horizontal
    position x and time, summed over the components."""
    eta, u, slope, eta_rate, u_rate, slope_rate = wave_surface_rates(x, time, waves)
    return eta, u, slope


@wp.func
def held_surface(i: int, x: wp.vec3, clock: wp.array(dtype=wp.float64), waves: Waves):
    """wave_surface at particle i (at x) and the clock's time, and the water's vertical acceleration there
    [m/s^2] (the held rate of its vertical orbital velocity, for the added mass): summed afresh once the field
    has been held for `waves.hold` (or the clock went back), and stored with its rates; in between the held
    values carried forward by their rates. waves.hold = 0 (a force evaluation, no step): summed at every call,
    nothing stored, no acceleration (0)."""
    now = clock[0]
    if waves.hold <= wp.float64(0.0):
        eta, u, slope = wave_surface(x, wp.float32(now), waves)
        return eta, u, slope, 0.0
    age = now - waves.held_time[i]
    if age >= waves.hold or age < wp.float64(0.0):
        eta, u, slope, eta_rate, u_rate, slope_rate = wave_surface_rates(x, wp.float32(now), waves)
        waves.held[3 * i] = wp.vec4(eta, u[0], u[1], u[2])
        waves.held[3 * i + 1] = wp.vec4(eta_rate, u_rate[0], u_rate[1], u_rate[2])
        waves.held[3 * i + 2] = wp.vec4(slope[0], slope[1], slope_rate[0], slope_rate[1])
        waves.held_time[i] = now
        return eta, u, slope, u_rate[2]
    t = wp.float32(age)
    rate = waves.held[3 * i + 1]
    a = waves.held[3 * i] + t * rate
    g = waves.held[3 * i + 2]
    return a[0], wp.vec3(a[1], a[2], a[3]), wp.vec3(g[0] + t * g[2], g[1] + t * g[3], 0.0), rate[3]


def hold_steps(omega_max: float, dt: float) -> int:
    """Steps the wave field is held (Waves.hold): the fastest component turns by at most HOLD_PHASE over
    them, at most MAX_HOLD_STEPS; 1 (summed every step) for none or a time step too long for holding."""
    if omega_max <= 0.0 or dt <= 0.0:
        return 1
    return int(max(1, min(MAX_HOLD_STEPS, math.floor(HOLD_PHASE / (omega_max * dt)))))


def jonswap(omega: np.ndarray, significant_height: float, peak_period: float, gamma: float = 3.3) -> np.ndarray:
    """JONSWAP spectral density S(omega) [m^2 s] (DNV-RP-C205 3.5.5): A_gamma S_PM(omega) gamma^r, with
    S_PM = 5/16 H_s^2 omega_p^4 omega^-5 exp(-5/4 (omega/omega_p)^-4), r = exp(-(omega - omega_p)^2 /
    (2 sigma^2 omega_p^2)), sigma = 0.07 up to omega_p and 0.09 above, A_gamma = 1 - 0.287 ln(gamma) (which
    keeps m0 = H_s^2/16 within 2 % for gamma 1-7: 0.982 at 7); gamma = 1 is Pierson-Moskowitz."""
    omega = np.asarray(omega, float)
    wp_ = 2.0 * math.pi / peak_period
    pm = 5.0 / 16.0 * significant_height**2 * wp_**4 * omega**-5.0 * np.exp(-1.25 * (omega / wp_) ** -4.0)
    sigma = np.where(omega <= wp_, 0.07, 0.09)
    r = np.exp(-((omega - wp_) ** 2) / (2.0 * sigma**2 * wp_**2))
    return (1.0 - 0.287 * math.log(gamma)) * pm * gamma**r


def spectrum_waves(spectrum) -> tuple[list, dict]:
    """The regular components of water.wave_spectrum (config.Wave, periods at equal steps d_omega over its
    frequency_range, amplitudes sqrt(2 S(omega) d_omega) scaled so that sum a^2/2 = H_s^2/16, phases uniform
    at random from its seed) and a summary (the components' m0 before the scaling over H_s^2/16, below 1 by the range's
    truncation, off 1 by the frequency step's sampling of the peak; the repeat period 2 pi / d_omega)."""
    gamma = spectrum.gamma if spectrum.kind == "jonswap" else 1.0
    w_peak = 2.0 * math.pi / spectrum.peak_period
    low, high = spectrum.frequency_range
    step = (high - low) * w_peak / spectrum.components
    omega = low * w_peak + step * (np.arange(spectrum.components) + 0.5)
    variance = jonswap(omega, spectrum.significant_height, spectrum.peak_period, gamma) * step  # a^2 / 2 each
    m0 = spectrum.significant_height**2 / 16.0
    amplitude = np.sqrt(2.0 * variance * m0 / variance.sum())
    rng = np.random.default_rng(spectrum.seed)
    phase = rng.uniform(0.0, 360.0, spectrum.components)
    direction = np.full(spectrum.components, spectrum.direction_deg)
    if spectrum.spreading is not None:  # one direction per component, drawn from D by its inverse CDF
        theta = np.linspace(-0.5 * math.pi, 0.5 * math.pi, 2001)
        cdf = np.concatenate([[0.0], np.cumsum(0.5 * (np.cos(theta[1:]) ** spectrum.spreading
                                                       + np.cos(theta[:-1]) ** spectrum.spreading))])
        direction += np.degrees(np.interp(rng.uniform(0.0, 1.0, spectrum.components), cdf / cdf[-1], theta))
    alpha = spectrum.attenuation * (omega / w_peak) ** spectrum.attenuation_exponent
    waves = [Wave(amplitude=float(a), period=float(2.0 * math.pi / w), direction_deg=float(d),
                  phase_deg=float(p), attenuation=float(r), ice_edge=spectrum.ice_edge)
             for a, w, p, r, d in zip(amplitude, omega, phase, alpha, direction)]
    summary = {"kind": spectrum.kind, "significant_height": spectrum.significant_height,
               "peak_period": spectrum.peak_period, "gamma": gamma, "direction_deg": spectrum.direction_deg,
               "components": spectrum.components, "m0_before_scaling": float(variance.sum() / m0),
               "repeat_period": float(2.0 * math.pi / step), "attenuation": spectrum.attenuation,
               "attenuation_exponent": spectrum.attenuation_exponent, "spreading": spectrum.spreading}
    return waves, summary


def incident_waves(water) -> list:
    """Every regular component the water carries: water.waves, then the spectrum's (spectrum_waves)."""
    waves = list(water.waves)
    if water.wave_spectrum is not None:
        waves += spectrum_waves(water.wave_spectrum)[0]
    return waves


def dispersion(waves, gravity: float, depth: float | None) -> tuple[np.ndarray, np.ndarray]:
    """(k [1/m], omega [1/s]) of each wave from its period or wavelength: omega^2 = g k tanh(k H), deep water
    omega^2 = g k without a depth."""
    k, omega = np.zeros(len(waves)), np.zeros(len(waves))
    for c, w in enumerate(waves):
        if w.wavelength is not None:
            k[c] = 2.0 * math.pi / w.wavelength
            omega[c] = math.sqrt(gravity * k[c] * (math.tanh(k[c] * depth) if depth else 1.0))
            continue
        omega[c] = 2.0 * math.pi / w.period
        k[c] = omega[c] ** 2 / gravity  # deep water; Newton on g k tanh(k H) = omega^2 from it
        if depth:
            for _ in range(60):
                t = math.tanh(k[c] * depth)
                step = (gravity * k[c] * t - omega[c] ** 2) / (gravity * (t + k[c] * depth * (1.0 - t * t)))
                k[c] -= step
                if abs(step) < 1e-14 * k[c]:
                    break
    return k, omega


def wave_table(case) -> list[dict]:
    """The waves of the case with their dispersion: amplitude, period, wavelength, direction, steepness A k,
    phase speed (for the summary and the checks); [] in calm water."""
    water = case.water
    waves = incident_waves(water)
    if not waves:
        return []
    k, omega = dispersion(waves, case.run.gravity, water.depth)
    spectral = len(water.waves)  # the components from here on come from the spectrum
    return [{"amplitude": w.amplitude, "period": float(2.0 * math.pi / omega[c]),
             "wavelength": float(2.0 * math.pi / k[c]), "direction_deg": w.direction_deg, "phase_deg": w.phase_deg,
             "steepness": float(w.amplitude * k[c]), "phase_speed": float(omega[c] / k[c]),
             "attenuation": w.attenuation, "from_spectrum": c >= spectral}
            for c, w in enumerate(waves)]


def describe_wave(w: dict) -> str:
    """One line of a wave_table row: amplitude, period, wavelength, direction, steepness."""
    text = (f"A = {w['amplitude']:.3g} m, T = {w['period']:.3g} s, lambda = {w['wavelength']:.4g} m, travelling "
            f"{w['direction_deg']:g} deg, steepness A k = {w['steepness']:.3g}")
    if w.get("attenuation"):
        text += (f", decaying at alpha = {w['attenuation']:.3g} 1/m (A/e in {1.0 / w['attenuation']:.4g} m) past "
                 f"the ice edge at {w['ice_edge']:.4g} m")
    return text


def describe_waves(info: dict) -> list[str]:
    """Lines for a run's waves (Model.info): each regular wave, then the spectrum as one line."""
    lines = [f"wave {c + 1}: {describe_wave(w)}" for c, w in enumerate(info.get("waves", [])) if not w.get("from_spectrum")]
    sea = info.get("wave_spectrum")
    if sea:
        gamma = f", gamma = {sea['gamma']:g}" if sea["kind"] == "jonswap" else ""
        spread = f" spread as cos^{sea['spreading']:g}" if sea.get("spreading") else " (long-crested)"
        line = (f"sea: {sea['kind']} H_s = {sea['significant_height']:.3g} m, T_p = {sea['peak_period']:.3g} s{gamma}"
                f", travelling {sea['direction_deg']:g} deg{spread}; {sea['components']} components "
                f"(m0 {sea['m0_before_scaling']:.3f} x H_s^2/16 before scaling to H_s), repeating after "
                f"{sea['repeat_period']:.0f} s")
        if sea["attenuation"]:
            line += f", decaying at alpha = {sea['attenuation']:.3g} 1/m at T_p"
            if sea["attenuation_exponent"]:
                line += f" x (omega / omega_p)^{sea['attenuation_exponent']:g}"
        lines.append(line)
    return lines


def ice_edges(waves: list, points: np.ndarray) -> np.ndarray:
    """s_0 of each wave (config.Wave) [m]: its ice_edge, or else the ice's most upwind point, min over points
    (n, 2) of d.x."""
    edges = np.zeros(len(waves))
    for c, w in enumerate(waves):
        a = math.radians(w.direction_deg)
        edges[c] = w.ice_edge if w.ice_edge is not None else float(
            (points[:, :2] @ np.array([math.cos(a), math.sin(a)])).min())
    return edges


def wave_arrays(case, points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """(phases (k_x, k_y, omega, phi) (c, 4), motions (A, A omega coth(k H) / k, A omega, 0) (c, 4), decays
    (alpha, s_0) (c, 2), ramp time [s]) of the case's waves: Waves.phase, .motion and .decay; points (n, 2):
    the ice's reference positions, whose most upwind one is the default ice edge."""
    water = case.water
    waves = incident_waves(water)
    k, omega = dispersion(waves, case.run.gravity, water.depth)
    phase, motion = np.zeros((len(k), 4)), np.zeros((len(k), 4))
    for c, w in enumerate(waves):
        a = math.radians(w.direction_deg)
        phase[c] = k[c] * math.cos(a), k[c] * math.sin(a), omega[c], math.radians(w.phase_deg)
        coth = 1.0 / math.tanh(k[c] * water.depth) if water.depth else 1.0
        motion[c] = w.amplitude, w.amplitude * omega[c] * coth / k[c], w.amplitude * omega[c], 0.0
    decay = np.stack([[w.attenuation for w in waves], ice_edges(waves, points)], axis=1).reshape(-1, 2)
    # Two periods of the longest regular wave or two peak periods of the sea (not of its longest component).
    periods = [2.0 * math.pi / omega[c] for c in range(len(water.waves))]
    if water.wave_spectrum is not None:
        periods.append(water.wave_spectrum.peak_period)
    ramp = water.wave_ramp_time if water.wave_ramp_time is not None else 2.0 * max(periods, default=0.0)
    return phase, motion, decay, ramp


__all__ = ["Waves", "HOLD_PHASE", "MAX_HOLD_STEPS", "held_surface", "hold_steps", "wave_surface", "wave_surface_rates",
           "wave_ramp", "wave_ramp_rate", "dispersion", "wave_table", "wave_arrays", "ice_edges", "jonswap",
           "spectrum_waves", "incident_waves", "describe_wave", "describe_waves", "STEEPEST"]
