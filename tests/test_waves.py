"""Regular incident waves (water.waves, forces.waves) against linear wave theory and the beam on the water.

The kernel's force against the numpy reference is in tests/test_kernels_vs_reference.py (test_environment,
"waves"); a restart with waves in tests/test_checkpoint.py. Here:
- the dispersion relation, deep and finite depth;
- a small floe in a long wave heaves and surges with the water (Froude-Krylov: the slope's push on the
  submerged volume accelerates it as the water accelerates);
- a long narrow strip follows a wave as the free-free beam on an elastic foundation does (its free ends
  overshooting the infinite beam's heave as the finite beam's do), and breaks past its
  flexural strength: below the amplitude at which the beam's stress reaches sigma_f it stays whole, above it
  it breaks across;
- a wave that decays into the ice (attenuation) bends it as its local amplitude, and breaks it only near
  the edge;
- an irregular sea (water.wave_spectrum): the JONSWAP spectrum and its components, and a floe heaving with
  them;
- the field held between sums (forces.waves.held_surface) against the field summed at every step.
"""

import math

import numpy as np
import pytest
import warp as wp

import rmib
from rmib.forces.environment import waves_params
from rmib.forces.waves import HOLD_PHASE, MAX_HOLD_STEPS, Waves, dispersion, held_surface, hold_steps, wave_surface
from rmib.io.results import piece_sizes
from rmib.validation.plates import free_beam_in_wave

RHO_W, RHO_I, G, E, H = 1025.0, 920.0, 9.81, 1.0e9, 0.3  # the default case's water and ice


def test_dispersion_deep_and_finite_depth():
    """Deep water: lambda = g T^2 / (2 pi) (1.5613 T^2); at depth H, omega^2 = g k tanh(k H) for a period
    and a wavelength alike, and a wave slows in shallow water (c -> sqrt(g H))."""
    waves = rmib.load_case("default", ["water.waves=[{amplitude=0.1, period=8.0}, {amplitude=0.1, wavelength=80.0}]"]
                           ).water.waves
    k, omega = dispersion(waves, G, None)
    assert 2 * math.pi / k[0] == pytest.approx(G * 8.0**2 / (2 * math.pi), rel=1e-12)
    assert omega[1] ** 2 == pytest.approx(G * 2 * math.pi / 80.0, rel=1e-12)
    k, omega = dispersion(waves, G, 5.0)
    np.testing.assert_allclose(omega**2, G * k * np.tanh(k * 5.0), rtol=1e-12)
    assert omega[0] == pytest.approx(2 * math.pi / 8.0, rel=1e-12) and k[1] == pytest.approx(2 * math.pi / 80.0)
    assert omega[1] / k[1] < math.sqrt(G * 5.0) < math.sqrt(G * 80.0 / (2 * math.pi))  # slower than in deep water


def test_a_small_floe_heaves_and_surges_with_the_wave():
    """A free 10 x 10 m floe in a wave 200 m long (A = 0.3 m, T = 11.3 s), over its third and fourth periods:
    heave amplitude A sinc(k L/2) / (1 - rho_i h k / rho_w) (the floe's mean of eta over its length, and its
    inertia on the hydrostatic spring; 1.0044 A), measured 0.99988 x it; surge velocity amplitude A omega
    sinc(k L/2) (the water's), measured 1.011 x. Tolerances 1 % and 3 %."""
    A, lam, L = 0.3, 200.0, 10.0
    sim = rmib.Simulation("default", device="cpu", overrides=[
        f"mesh.width={L}", f"mesh.height={L}", "mesh.origin=[0,0]", "mesh.spacing=1.0", "mesh.refine=[]", "load=[]",
        "hold=[]", "bond.breakable=false", f"water.waves=[{{amplitude={A}, wavelength={lam}}}]",
        "water.wave_ramp_time=11.318", "contact.detection=none"])
    T = sim.model.info["waves"][0]["period"]
    m = sim.model.host["mass"]
    heave, surge = [], []
    while sim.state.time < 4 * T:
        sim.step(100)
        if sim.state.time > 2 * T:
            heave.append(float(m @ sim.displacements[:, 2] / m.sum()))
            surge.append(float(m @ sim.velocities[:, 0] / m.sum()))
    k, omega = 2 * math.pi / lam, 2 * math.pi / T
    sinc = math.sin(k * L / 2) / (k * L / 2)
    amplitude = lambda series: 0.5 * (max(series) - min(series))  # noqa: E731
    assert amplitude(heave) / (A * sinc / (1 - RHO_I * H * k / RHO_W)) == pytest.approx(1.0, abs=0.01)
    assert amplitude(surge) / (A * omega * sinc) == pytest.approx(1.0, abs=0.03)


def _strip_in_wave(wave: str):
    """A free 100 x 4 m strip (l = 1 m) in one wave (the water.waves entry, e.g. "amplitude=0.1,
    wavelength=50.0"), over its third period (the ramp takes two): (the simulation, each particle's deflection
    amplitude [m] over that period)."""
    sim = rmib.Simulation("default", device="cpu", overrides=[
        "mesh.width=100.0", "mesh.height=4.0", "mesh.origin=[0,0]", "mesh.spacing=1.0", "mesh.refine=[]",
        "load=[]", "hold=[]", f"water.waves=[{{{wave}}}]", "contact.detection=none"])
    T = sim.model.info["waves"][0]["period"]
    low, high = np.full(sim.model.particle_count, np.inf), np.full(sim.model.particle_count, -np.inf)
    while sim.state.time < 3 * T:
        sim.step(50)
        if sim.state.time > 2 * T:
            low, high = np.minimum(low, sim.displacements[:, 2]), np.maximum(high, sim.displacements[:, 2])
    return sim, 0.5 * (high - low)


def _strip(amplitude: float):
    """The strip (_strip_in_wave) in a wave 50 m long along it: (each particle's x [m] and deflection amplitude
    [m], the infinite beam's W [m], the particle counts of its pieces of more than 3 particles (the floes),
    broken bonds)."""
    lam = 50.0
    sim, deflection = _strip_in_wave(f"amplitude={amplitude}, wavelength={lam}")
    X = sim.model.particle_X
    k = 2 * math.pi / lam
    # The beam on the water's foundation under eta travelling: (E h^3/12) k^4 W + rho_w g W - rho_i h omega^2 W
    # = rho_w g A, omega^2 = g k (a strip narrower than sqrt(R h) ~ 14 m bends as a beam, not a plate).
    W = amplitude / (1 + E * H**3 / 12 * k**4 / (RHO_W * G) - RHO_I * H * k / RHO_W)
    state = sim.state.bond_state.numpy()
    sizes = piece_sizes(len(X), sim.mesh.bonds, state == 0)["particles"]
    return X[:, 0], deflection, W, sizes[sizes > 3], int((state != 0).sum())


def critical_amplitude(lam: float = 50.0, strength: float = 0.5e6) -> float:
    """The wave amplitude at which the beam's bending stress E h k^2 W / 2 reaches sigma_f [m] (0.216 m here)."""
    k = 2 * math.pi / lam
    response = 1 / (1 + E * H**3 / 12 * k**4 / (RHO_W * G) - RHO_I * H * k / RHO_W)
    return 2 * strength / (E * H * k**2 * response)


@pytest.mark.parametrize("factor", [0.8, 1.25])
def test_a_strip_follows_the_wave_and_breaks_past_its_strength(factor):
    """At 0.8 A_c (A_c = 0.216 m: the beam's stress E h k^2 W / 2 at sigma_f = 0.5 MPa) the strip stays whole
    and its middle deflects as the beam on the water does, W = 0.979 A (measured 1.005 x W, median over the
    middle; asserted within 2 %); its free ends overshoot that as the free-free beam on the water does
    (rmib.validation.plates.free_beam_in_wave, with the heave dashpot: 1.15 and 1.16 x A at the end metres):
    every particle within 2.4 % of the finite beam, the end metres' median 1.0006 x it (asserted 3 % and
    1 %); at 1.25 A_c it breaks and parts into floes (measured: 174 of 1,394 bonds
    broken by the end of the third period, floes over x = 0-34.5, 34.7-47.4 and 47.8-100 m, 3 loose
    particles). It parts through the crack planes (bond.crack_plane): without them its bonds along the
    wave break (141) but the bonds at +-60 deg, which read cos^2(60 deg) = 1/4 of the stress normal to the
    crack, hold it together as a hinge (one piece; scripts/wave_break_up.py, docs/model.md)."""
    A = factor * critical_amplitude()
    x, deflection, W, floes, broken = _strip(A)
    if factor < 1.0:
        assert broken == 0 and len(floes) == 1
        assert np.median(deflection[np.abs(x - 50.0) < 25.0]) / W == pytest.approx(1.0, abs=0.02)
        k = 2 * math.pi / 50.0
        damping = 2 * 0.2 * math.sqrt(RHO_I * H * RHO_W * G)  # the default heave dashpot, per unit area
        finite = A * free_beam_in_wave(x, E * H**3 / 12, RHO_I * H, RHO_W * G, damping, k, math.sqrt(G * k), 100.0)
        ends = (x < 2.0) | (x > 98.0)
        assert np.median(finite[ends]) > 1.1 * W  # the ends overshoot the infinite beam
        assert np.abs(deflection / finite - 1.0).max() < 0.03
        assert np.median(deflection[ends] / finite[ends]) == pytest.approx(1.0, abs=0.01)
    else:
        assert broken > 20 and len(floes) >= 2, (broken, floes)


def test_a_wave_decays_into_the_ice_and_breaks_it_only_near_the_edge():
    """A wave of 1.6 A_c decaying at alpha = 0.02 1/m from the strip's upwind end (x = 0): the sheet follows
    the local amplitude, so its deflection over x = 45-90 m (clear of the cracks and the far end by > 3 l)
    decays at alpha (log-linear fit, measured 0.01996; asserted within 3 %), and it breaks only where the
    beam's stress passes sigma_f, x < ln(1.6)/alpha = 23.5 m (measured: 26 bonds at x = 10-14 m by the end
    of the third period; asserted: some, all at x < 23.5 m + 3 l, the allowance for a broken end's
    redistribution). The undamped wave at 1.25 A_c breaks the strip along its whole length (above)."""
    lam, alpha, factor = 50.0, 0.02, 1.6
    sim, deflection = _strip_in_wave(
        f"amplitude={factor * critical_amplitude(lam)}, wavelength={lam}, attenuation={alpha}")
    assert sim.model.info["waves"][0]["ice_edge"] == 0.0  # the default edge: the strip's upwind end
    X = sim.model.particle_X
    far = (X[:, 0] > 45.0) & (X[:, 0] < 90.0)
    rate = -np.polyfit(X[far, 0], np.log(deflection[far]), 1)[0]
    assert rate / alpha == pytest.approx(1.0, abs=0.03)
    broken = sim.state.bond_state.numpy() != 0
    bonds = sim.mesh.bonds[broken]
    x_broken = 0.5 * (X[bonds[:, 0], 0] + X[bonds[:, 1], 0])
    flexural_length = (E * H**3 / (12 * (1 - 0.33**2) * RHO_W * G)) ** 0.25
    assert len(x_broken) > 0 and x_broken.max() < math.log(factor) / alpha + 3 * flexural_length, x_broken.max()


@pytest.mark.parametrize("gamma", [1.0, 3.3, 7.0])
def test_jonswap_spectrum_and_its_components(gamma):
    """The JONSWAP formula (DNV-RP-C205 3.5.5) integrates to m0 = H_s^2/16 (measured 1.0000, 1.0024 and 0.982 x
    it for gamma = 1, 3.3, 7: A_gamma's approximation; asserted within 2.5 %) and peaks at omega_p; its components carry H_s exactly, at
    equal frequency steps over the range, with phases from the seed; the surface they make, analysed as a
    record (Welch), peaks at T_p."""
    from scipy.integrate import quad
    from scipy.signal import welch
    from rmib.forces.waves import jonswap, spectrum_waves

    hs, tp = 2.0, 9.0
    m0, _ = quad(lambda w: float(jonswap(w, hs, tp, gamma)), 0.05, 20.0, limit=400)
    assert m0 / (hs**2 / 16) == pytest.approx(1.0, abs=0.025)
    omega = np.linspace(0.3, 2.0, 20001)
    assert omega[np.argmax(jonswap(omega, hs, tp, gamma))] == pytest.approx(2 * math.pi / tp, rel=1e-3)
    sea = rmib.config.WaveSpectrum(significant_height=hs, peak_period=tp, gamma=gamma, components=64, seed=4)
    waves, summary = spectrum_waves(sea)
    a = np.array([w.amplitude for w in waves])
    w = 2 * math.pi / np.array([w.period for w in waves])
    assert (a**2 / 2).sum() == pytest.approx(hs**2 / 16, rel=1e-12) and 0.97 < summary["m0_before_scaling"] <= 1.0
    np.testing.assert_allclose(np.diff(w), (3.0 - 0.5) * 2 * math.pi / tp / 64, rtol=1e-9)
    again, other = spectrum_waves(sea)[0], spectrum_waves(sea.model_copy(update={"seed": 5}))[0]
    assert [x.phase_deg for x in again] == [x.phase_deg for x in waves] != [x.phase_deg for x in other]
    t = np.arange(0.0, summary["repeat_period"], 0.1)
    eta = (a[:, None] * np.cos(-w[:, None] * t + np.radians([x.phase_deg for x in waves])[:, None])).sum(axis=0)
    assert 4 * eta.std() == pytest.approx(hs, rel=1e-3)
    f, S = welch(eta, fs=10.0, nperseg=len(t) // 2)
    assert 1 / f[np.argmax(S)] == pytest.approx(tp, rel=0.08)


def test_a_sea_decays_faster_at_short_periods():
    """With attenuation_exponent n each component decays at alpha_p (omega / omega_p)^n, so the sea reddens as
    it goes into the ice: with alpha_p = 0.01 /m and n = 2 its mean period 2 pi m0/m1 grows from 0.854 T_p at
    the edge (JONSWAP's 0.83 for the whole spectrum) to 1.027 T_p 100 m in and its H_s falls to 0.33 x (from
    the components' amplitudes e^(-alpha x)); the
    kernel's decay of each component is tested in test_kernels_vs_reference (environment, waves)."""
    from rmib.forces.waves import spectrum_waves

    sea = rmib.config.WaveSpectrum(significant_height=1.0, peak_period=8.0, attenuation=0.01, attenuation_exponent=2.0)
    waves, summary = spectrum_waves(sea)
    omega = 2 * math.pi / np.array([w.period for w in waves])
    alpha = np.array([w.attenuation for w in waves])
    np.testing.assert_allclose(alpha, 0.01 * (omega * 8.0 / (2 * math.pi)) ** 2, rtol=1e-12)
    a = np.array([w.amplitude for w in waves])

    def mean_period(x):
        energy = (a * np.exp(-alpha * x)) ** 2
        return 2 * math.pi * energy.sum() / (energy * omega).sum(), 4 * np.sqrt((energy / 2).sum())

    (t_edge, hs_edge), (t_in, hs_in) = mean_period(0.0), mean_period(100.0)
    assert hs_edge == pytest.approx(1.0, rel=1e-12) and t_edge / 8.0 == pytest.approx(0.854, abs=0.005)
    assert t_in > t_edge * 1.15 and hs_in < 0.4
    assert "(omega / omega_p)^2" in rmib.forces.waves.describe_waves({"wave_spectrum": summary})[0]


def test_a_short_crested_sea_spreads_its_components_as_cos_n():
    """With spreading n each component travels in one direction drawn from D ~ cos^n(theta - theta_0) over
    +-90 deg: for n = 4, E[cos^2] = (n + 1)/(n + 2) = 5/6 (measured over 200 components: 0.842; asserted
    within 0.03), none beyond 90 deg, the mean direction theta_0; the phases are those of the long-crested sea
    of the same seed."""
    from rmib.forces.waves import spectrum_waves

    sea = rmib.config.WaveSpectrum(significant_height=1.0, peak_period=8.0, components=200, direction_deg=30.0, seed=2)
    crested = spectrum_waves(sea)[0]
    spread = spectrum_waves(sea.model_copy(update={"spreading": 4.0}))[0]
    assert {w.direction_deg for w in crested} == {30.0}
    d = np.radians([w.direction_deg - 30.0 for w in spread])
    assert np.abs(d).max() < math.pi / 2 and np.mean(np.cos(d) ** 2) == pytest.approx(5 / 6, abs=0.03)
    assert abs(np.degrees(np.arctan2(np.sin(d).mean(), np.cos(d).mean()))) < 3.0
    assert [w.phase_deg for w in spread] == [w.phase_deg for w in crested]


def test_a_small_floe_heaves_with_an_irregular_sea():
    """A free 10 x 10 m floe in a JONSWAP sea (H_s = 0.4 m, T_p = 10 s, 16 components, 5-30 s periods) heaves,
    from 10 to 35 s, as the sum of its components' heaves, each A sinc(k L/2) / (1 - rho_i h k / rho_w) as the
    regular wave's above: correlation 0.9986, standard deviation 0.998 x (asserted > 0.99 and within 3 %)."""
    L = 10.0
    sim = rmib.Simulation("default", device="cpu", overrides=[
        f"mesh.width={L}", f"mesh.height={L}", "mesh.origin=[0,0]", "mesh.spacing=1.0", "mesh.refine=[]", "load=[]",
        "hold=[]", "bond.breakable=false", "contact.detection=none", "water.wave_ramp_time=10.0",
        "water.wave_spectrum={significant_height=0.4, peak_period=10.0, components=16}"])
    waves = sim.model.info["waves"]
    assert len(waves) == 16 and all(w["from_spectrum"] for w in waves)
    m = sim.model.host["mass"]
    times, heave = [], []
    while sim.state.time < 35.0:
        sim.step(100)
        if sim.state.time > 10.0:
            times.append(sim.state.time)
            heave.append(float(m @ sim.displacements[:, 2] / m.sum()))
    times = np.array(times)
    expected = np.zeros_like(times)
    for w in waves:
        k, omega = 2 * math.pi / w["wavelength"], 2 * math.pi / w["period"]
        response = math.sin(k * L / 2) / (k * L / 2) / (1 - RHO_I * H * k / RHO_W)
        expected += w["amplitude"] * response * np.cos(k * L / 2 - omega * times + math.radians(w["phase_deg"]))
    assert np.corrcoef(heave, expected)[0, 1] > 0.99
    assert np.std(heave) / np.std(expected) == pytest.approx(1.0, abs=0.03)


def test_wave_keys_are_checked():
    for overrides, message in (
            (["water.waves=[{amplitude=0.1}]"], r"water.waves: give period or wavelength"),
            (["water.waves=[{amplitude=0.1, period=5.0, wavelength=40.0}]"], r"water.waves: give period or wavelength"),
            (["water.waves=[{amplitude=-0.1, period=5.0}]"], r"amplitude"),
            (["water.depth=0"], r"water.depth"),
            (["water.waves=[{amplitude=0.1, period=5.0, attenuation=-0.01}]"], r"attenuation"),
            (["water.wave_spectrum={significant_height=1.0, peak_period=8.0, frequency_range=[2.0, 1.0]}"],
             r"water.wave_spectrum.frequency_range = \[2, 1\]: the lowest must be below the highest"),
            (["water.wave_spectrum={significant_height=1.0, peak_period=8.0, gamma=9.0}"], r"gamma"),
            (["water.wave_spectrum={peak_period=8.0}"], r"significant_height"),
            (["water.wave_spectrum={significant_height=1.0, peak_period=8.0, spreading=0.5}"], r"spreading"),
    ):
        with pytest.raises(rmib.CaseError, match=message):
            rmib.load_case("default", overrides)
    small = ["mesh.width=6", "mesh.height=4", "mesh.refine=[]", "load=[]", "hold=[]"]
    for overrides, message in (
            (["water.waves=[{amplitude=2.0, wavelength=20.0}]"],
             r"water.waves\[0\].amplitude = 2: steepness A k = 0.628 .*allowed: A k <= pi/7"),
            (["water.wave_spectrum={significant_height=20.0, peak_period=4.0}"],
             r"water.wave_spectrum.significant_height = 20: its component of period .* allowed: A k <= pi/7"),
            (["water.wave_spectrum={significant_height=0.5, peak_period=6.0}", "water.enabled=false"], r"need water"),
            (["water.waves=[{amplitude=0.1, wavelength=20.0}]", "water.enabled=false"], r"need water"),
            (["water.waves=[{amplitude=0.1, wavelength=20.0}]", "run.gravity=0"], r"need gravity"),
    ):
        with pytest.raises(rmib.CaseError, match=message):
            rmib.Simulation("default", device="cpu", overrides=[*small, *overrides])


@wp.kernel
def _held_and_summed(x: wp.array(dtype=wp.vec3), clock: wp.array(dtype=wp.float64), waves: Waves,
                     held: wp.array(dtype=wp.vec4), summed: wp.array(dtype=wp.vec4)):
    i = wp.tid()
    eta, u, slope, _ = held_surface(i, x[i], clock, waves)
    held[2 * i] = wp.vec4(eta, u[0], u[1], u[2])
    held[2 * i + 1] = wp.vec4(slope[0], slope[1], 0.0, 0.0)
    eta, u, slope = wave_surface(x[i], wp.float32(clock[0]), waves)
    summed[2 * i] = wp.vec4(eta, u[0], u[1], u[2])
    summed[2 * i + 1] = wp.vec4(slope[0], slope[1], 0.0, 0.0)


@pytest.mark.parametrize("start", [0.4, 20.0])  # while the sea grows (the ramp's rate counts) and after
def test_the_held_wave_field_follows_the_summed_one(start):
    """forces.waves.held_surface: at fixed points of a decaying JONSWAP sea (32 components, the fastest
    2.8 omega_p) the field held over hold_steps steps and carried forward by its rates stays on the field summed
    at every step: elevation, orbital velocity and slope within (HOLD_PHASE)^2 / 2 of what the components add up
    to (each's share of its amplitude: 1e-5; measured 5.7e-8 and 1.1e-6 x sum A) beside float32's rounding of the
    sums (2e-6 x sum A allowed), and it sums afresh when the hold has run out (values equal there)."""
    sim = rmib.Simulation("sea_ice_edge", device="cpu", overrides=["water.wave_ramp_time=5.0"])
    m = sim.model
    steps = hold_steps(m.wave_omega_max, sim.dt)
    assert steps == MAX_HOLD_STEPS  # a 5.66 s sea at dt ~ 7e-5 s: the cap
    points = wp.array(np.c_[np.linspace(-10.0, 120.0, 64), np.linspace(0.0, 40.0, 64), np.zeros(64)],
                      dtype=wp.vec3)
    state = sim.state
    waves = waves_params(m, state, sim.dt)
    held, summed = (wp.zeros(128, dtype=wp.vec4) for _ in range(2))
    motion = m.wave_motion.numpy()
    amplitude, velocity = motion[:, 0].sum(), motion[:, 2].sum()  # sum A, sum A omega (the slope: sum A k)
    slope = (motion[:, 0] * np.hypot(*m.wave_phase.numpy()[:, :2].T)).sum()
    scale = np.array([amplitude, velocity, velocity, velocity, slope, slope, 1.0, 1.0])
    worst = 0.0
    for j in range(3 * steps + 1):
        state.set_time(start + j * sim.dt)
        wp.launch(_held_and_summed, 64, inputs=[points, state.clock, waves, held, summed])
        error = np.abs(held.numpy() - summed.numpy()).reshape(64, 8) / scale
        if j % steps == 0:  # summed afresh at the hold's end
            assert error.max() == 0.0, j
        worst = max(worst, error.max())
    assert worst <= 2e-6 + HOLD_PHASE**2 / 2, worst


def test_stepping_with_the_held_field_moves_the_ice_as_summing_every_step():
    """The sea_ice_edge quick strip (unbreakable, 785 particles, 16 components), 10,000 steps (0.7 s) held
    against summed every step: displacements within 2e-6 m of up to 0.15 m (measured 8.6e-7 m); a sea 1e-5
    higher, summed every step, moves them by 1.4e-6 m: the hold's error is below the strip's response to a
    change of the sea's height the size of the hold's remainder."""
    def run(hold: bool, height: float = 1.0):
        spectrum = ("{significant_height = %r, peak_period = 5.66, components = 16, attenuation = 0.03, "
                    "attenuation_exponent = 2.0}" % height)  # the quick variant's sea, of height `height`
        case = rmib.load_case("sea_ice_edge", ["bond.breakable=false", "water.wave_ramp_time=1.0",
                                               f"water.wave_spectrum={spectrum}"], quick=True)
        sim = rmib.Simulation(case, device="cpu")
        if not hold:
            sim.model.wave_omega_max = 1e9  # hold_steps -> 1: summed at every step
        sim.step(10000)
        return sim.state.particle_u.numpy()

    summed = run(False)
    held, higher = np.abs(run(True) - summed).max(), np.abs(run(False, 1.0 + 1e-5) - summed).max()
    assert held <= 2e-6 and held < higher, (held, higher)
    assert np.abs(summed).max() > 0.05


def test_the_held_field_steps_the_same_bits_in_any_chunking_and_through_the_graph():
    """The held field's sums fall on the steps its stored time says, not on the calls: one call of 357 steps
    through the graph, and calls of 3, 100 and 254 steps kernel by kernel, end in bitwise the same state."""
    overrides = ["water.wave_spectrum={significant_height=0.3, peak_period=4.0, components=8}",
                 "water.wave_ramp_time=0.0"]
    from rmib.solvers.graph import StepGraph

    graph = rmib.Simulation(rmib.load_case("sea_ice_edge", overrides, quick=True), device="cpu")
    graph.graph = StepGraph(graph.device, graph.CANDIDATE_CHECK_STEPS)  # on the CPU too (tests/test_clock.py)
    plain = rmib.Simulation(rmib.load_case("sea_ice_edge", [*overrides, "run.graph=false"], quick=True), device="cpu")
    assert hold_steps(graph.model.wave_omega_max, graph.dt) > 1
    graph.step(357)
    assert graph.graph.replay_count > 0
    for count in (3, 100, 254):
        plain.step(count)
    assert graph.state.sha256() == plain.state.sha256()


def test_hold_steps_keep_the_fastest_wave_within_the_hold_phase():
    """As many steps as keep omega_max x steps x dt <= HOLD_PHASE, at least 1 (summed every step: calm water,
    no time step, or a wave too fast to hold), at most MAX_HOLD_STEPS."""
    dt = 1e-4
    assert hold_steps(0.0, dt) == hold_steps(2.0, 0.0) == 1
    assert hold_steps(HOLD_PHASE / (3.5 * dt), dt) == 3  # 3.5 steps of turn allowed: 3
    assert hold_steps(HOLD_PHASE / (0.5 * dt), dt) == 1  # a wave turning 2 x HOLD_PHASE a step
    assert hold_steps(1.0, dt) == MAX_HOLD_STEPS  # a 6 s wave: 45 steps allowed, capped
