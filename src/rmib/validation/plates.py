"""Analytic plate references of the validation specimens (SI units).

`floating_strip_band_load`: an infinite strip |y| <= b of a thin plate (rigidity D, Poisson ratio nu) on a
Winkler foundation k (the water, rho_w g), free along both edges, under a band load q over |x| < c across
its whole width: a cosine transform in x and, per wavenumber, the plate equation's even solution in y
(Levy's method). It is what Hetenyi's beam is not at T5d's width (2.9 / beta): at the edges M_yy = 0 and
the plate bends anticlastically, so the edge's stress and deflection differ from the beam's by a few per cent.
`free_beam_in_wave`: a free-free beam on the water in a regular wave along it (the waves' strip test), whose
free ends heave more than the infinite beam does.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


def hetenyi_band_load(rigidity: float, k: float, c: float) -> tuple[float, float]:
    """Hetenyi's infinite beam (rigidity per unit width [N m]) on a Winkler foundation k [N/m^3] under a band
    load over |x| < c [m]: moment M(0) [N m/m] and deflection w(0) [m] per unit load q [N/m^2],
    M(0) = e^(-beta c) sin(beta c) / (2 beta^2), w(0) = (1 - e^(-beta c) cos(beta c)) / k, beta = (k / 4 EI)^(1/4)."""
    beta = (k / (4.0 * rigidity)) ** 0.25
    decay = math.exp(-beta * c)
    return decay * math.sin(beta * c) / (2.0 * beta**2), (1.0 - decay * math.cos(beta * c)) / k


def free_beam_in_wave(x: np.ndarray, rigidity: float, mass: float, k_water: float, damping: float, k: float,
                      omega: float, length: float) -> np.ndarray:
    """Heave amplitude |W(x)| per unit wave amplitude of a free-free beam 0 <= x <= length on the water in a
    regular wave eta = e^(i(k x - omega t)) along it: rigidity EI per unit width [N m], mass rho_i h [kg/m^2],
    k_water = rho_w g [N/m^3], damping c [N s/m^3] (a dashpot on the heave relative to the water's),
        EI W'''' + (k_water - mass omega^2 - i omega c) W = (k_water - i omega c) e^(i k x),
    W'' = W''' = 0 at both ends (free: no moment, no shear). W is the infinite beam's W_p e^(i k x) plus the
    four homogeneous waves e^(b x), EI b^4 = -(k_water - mass omega^2 - i omega c), that decay from the ends
    over ~ the flexural length, fitted to the end conditions (each scaled from the end it decays from)."""
    x = np.asarray(x, float)
    stiffness = k_water - mass * omega**2 - 1j * omega * damping
    particular = (k_water - 1j * omega * damping) / (rigidity * k**4 + stiffness)
    roots = np.roots([rigidity, 0.0, 0.0, 0.0, stiffness])
    origin = np.where(roots.real < 0.0, 0.0, length)  # a root decays from the end it is scaled at
    M = np.zeros((4, 4), complex)
    rhs = np.zeros(4, complex)
    for row, (end, order) in enumerate(((0.0, 2), (0.0, 3), (length, 2), (length, 3))):
        M[row] = roots**order * np.exp(roots * (end - origin))
        rhs[row] = -particular * (1j * k) ** order * np.exp(1j * k * end)
    C = np.linalg.solve(M, rhs)
    W = particular * np.exp(1j * k * x) + (C * np.exp(roots * (x[:, None] - origin))).sum(axis=1)
    return np.abs(W)


def even_fit(x: np.ndarray, values: np.ndarray) -> np.polynomial.Polynomial:
    """Least-squares even polynomial a0 + a2 x^2 + a4 x^4 + a6 x^6 through a profile symmetric about x = 0
    (a line of particles under a symmetric load): its value at 0 and its derivatives (`.deriv(2)`: the
    curvature) read the profile without the mesh's scatter."""
    a = np.linalg.lstsq(np.c_[np.ones_like(x), x**2, x**4, x**6], values, rcond=None)[0]
    return np.polynomial.Polynomial([a[0], 0.0, a[1], 0.0, a[2], 0.0, a[3]])


@dataclass(frozen=True)
class StripSolution:
    """Per unit load q [N/m^2] at the points (x, y) [m]: deflection w (down, the load's direction) [m] and
    the moments M = -D (w_xx + nu w_yy), -D (w_yy + nu w_xx) [N m/m] (sagging positive: bottom fibre in
    tension)."""

    y: np.ndarray
    w: np.ndarray
    m_xx: np.ndarray
    m_yy: np.ndarray


def floating_strip_band_load(D: float, nu: float, k: float, c: float, b: float, y: np.ndarray, x: float = 0.0,
                             wavenumbers: int = 40000) -> StripSolution:
    """Levy solution of the floating strip under the band load (module docstring), at x and the ys.

    w(x, y) = int_0^inf W(a, y) cos(a x) da, q(a) = (2 q / pi) sin(a c) / a; per a,
    D (W'''' - 2 a^2 W'' + a^4 W) + k W = q(a): W = q(a) / (D a^4 + k) + 2 Re[A cosh(lambda y)],
    lambda^2 = a^2 + i sqrt(k / D), A from the free edge at y = b: M_yy = 0 (W'' - nu a^2 W = 0) and the
    Kirchhoff shear V_y = 0 (W''' - (2 - nu) a^2 W' = 0). The integral runs to a = 60 / c (the load's
    spectrum falls as 1/a, the response as 1/a^5), trapezoidal on `wavenumbers` points."""
    y = np.asarray(y, dtype=np.float64)
    a = np.linspace(1e-9, 60.0 / c, wavenumbers)
    qa = 2.0 / np.pi * np.sin(a * c) / a
    wp = qa / (D * a**4 + k)
    lam = np.sqrt(a**2 + 1j * np.sqrt(k / D))  # Re > 0
    # cosh(lam y) / cosh(lam b) and tanh(lam b), stable for large lam b
    ratio = lambda yy: (np.exp(lam * (yy - b)) * (1 + np.exp(-2 * lam * yy))  # noqa: E731
                        / (1 + np.exp(-2 * lam * b)))
    th = np.tanh(lam * b)
    # Unknown B = A cosh(lam b) (complex): two real equations per a.
    p = lam**2 - nu * a**2  # M_yy coefficient at the edge
    s = (lam**3 - (2 - nu) * a**2 * lam) * th  # V_y coefficient at the edge
    # 2 Re[B p] = nu a^2 wp ; 2 Re[B s] = 0, with B = Br + i Bi: Re[B p] = Br p.r - Bi p.i
    det = p.real * (-s.imag) - (-p.imag) * s.real
    rhs = 0.5 * nu * a**2 * wp
    Br = rhs * (-s.imag) / det
    Bi = -(s.real * rhs) / det
    B = Br + 1j * Bi
    cos = np.cos(a * x)
    w, m_xx, m_yy = [], [], []
    for yy in y:
        r = ratio(abs(yy))
        W = wp + 2 * (B * r).real
        W2 = 2 * (B * lam**2 * r).real  # W''
        w.append(np.trapezoid(W * cos, a))
        wxx = np.trapezoid(-a**2 * W * cos, a)
        wyy = np.trapezoid(W2 * cos, a)
        m_xx.append(-D * (wxx + nu * wyy))
        m_yy.append(-D * (wyy + nu * wxx))
    return StripSolution(y=y, w=np.array(w), m_xx=np.array(m_xx), m_yy=np.array(m_yy))
