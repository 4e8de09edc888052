"""Spatial variation of the ice's strength (`[ice.strength_variation]`): a random field of factors, mean 1.

The field is defined in space, not on the mesh: a stationary Gaussian field g with covariance
exp(-r^2 / l^2) is synthesised on its own grid (white noise smoothed by a Gaussian kernel of standard
deviation l/2, scipy.ndimage), read at each bond's midpoint (linear interpolation on a grid of l/8, which
keeps >= 99 % of the variance between nodes) and mapped point by point onto the one-point distribution:
lognormal, exp(s g - s^2/2) with s^2 = ln(1 + cv^2), or Weibull through its quantile of Phi(g). Two
meshes of the same outline therefore see the same field, and the sheet's strength does not change with
the mesh spacing once the spacing is below l. correlation_length = 0 draws each bond independently.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import ndimage, optimize, special, stats
from scipy.interpolate import RegularGridInterpolator

from ..config import CaseError, StrengthVariation

GRID_PER_LENGTH = 8
"Grid cells per correlation length: the kernel's standard deviation l/2 spans 4 cells."
TRUNCATE = 4.0
"The smoothing kernel is cut at 4 standard deviations (2 l); the grid extends that far past the domain."
MAX_GRID_CELLS = 40_000_000
"Largest field grid (the noise and its smoothing, 320 MB of float64 each): larger means a correlation length far below the domain's size."


def gaussian_field(points: np.ndarray, bounds: tuple[float, float, float, float], length: float,
                   rng: np.random.Generator, key: str = "ice.strength_variation.correlation_length") -> np.ndarray:
    """A standard Gaussian field with covariance exp(-r^2/length^2) at points (m, 2) inside bounds
    (xmin, ymin, xmax, ymax): the grid depends only on the bounds and the length, not on the points."""
    step = length / GRID_PER_LENGTH
    sigma_cells = 0.5 * length / step
    pad = TRUNCATE * 0.5 * length + step
    xmin, ymin, xmax, ymax = bounds
    x0 = math.floor((xmin - pad) / step) * step
    y0 = math.floor((ymin - pad) / step) * step
    nx = int(math.ceil((xmax + pad - x0) / step)) + 1
    ny = int(math.ceil((ymax + pad - y0) / step)) + 1
    if nx * ny > MAX_GRID_CELLS:
        shortest = length * math.sqrt(nx * ny / MAX_GRID_CELLS)
        raise CaseError(f"{key} = {length:g} m: the field's grid over this {xmax - xmin:.4g} x {ymax - ymin:.4g} m "
                        f"domain would have {nx * ny:.3g} cells (allowed: <= {MAX_GRID_CELLS:.0e}); use a "
                        f"correlation length >= {shortest:.3g} m, or 0 for independent bonds")
    noise = rng.standard_normal((nx, ny))
    field = ndimage.gaussian_filter(noise, sigma_cells, mode="wrap", truncate=TRUNCATE)
    # Unit variance: the variance of smoothed white noise is the sum of the squared (discrete) kernel.
    impulse = np.zeros((2 * int(TRUNCATE * sigma_cells + 0.5) + 1,) * 2)
    impulse[impulse.shape[0] // 2, impulse.shape[1] // 2] = 1.0
    field /= math.sqrt(float(np.sum(ndimage.gaussian_filter(impulse, sigma_cells, mode="constant",
                                                            truncate=TRUNCATE) ** 2)))
    xs, ys = x0 + step * np.arange(nx), y0 + step * np.arange(ny)
    return RegularGridInterpolator((xs, ys), field, method="linear")(points)


def weibull_modulus(cv: float) -> float:
    "Weibull modulus k whose coefficient of variation sqrt(G(1+2/k)/G(1+1/k)^2 - 1) is cv."
    def excess(log_k: float) -> float:
        k = math.exp(log_k)
        return math.exp(special.gammaln(1 + 2 / k) - 2 * special.gammaln(1 + 1 / k)) - 1.0 - cv**2
    return math.exp(optimize.brentq(excess, math.log(0.2), math.log(1e4), xtol=1e-12))


def to_factors(g: np.ndarray, cv: float, distribution: str) -> np.ndarray:
    "Map standard normal values onto factors of mean 1 and coefficient of variation cv."
    if distribution == "lognormal":
        s = math.sqrt(math.log1p(cv**2))
        return np.exp(s * g - 0.5 * s**2)
    k = weibull_modulus(cv)
    # Lower tail from the normal's cdf and upper from its sf: both keep their precision in the tails.
    lower = g < 0
    f = np.empty_like(g)
    f[lower] = stats.weibull_min.ppf(stats.norm.cdf(g[lower]), k)
    f[~lower] = stats.weibull_min.isf(stats.norm.sf(g[~lower]), k)
    return f / math.gamma(1 + 1 / k)


def strength_factors(variation: StrengthVariation | None, midpoints: np.ndarray,
                     bounds: tuple[float, float, float, float], mesh_seed: int) -> np.ndarray | None:
    """Strength factor of each bond (midpoints (b, 2)) in the domain bounds; None for uniform ice."""
    if variation is None or variation.cv == 0.0:
        return None
    seed = mesh_seed if variation.seed is None else variation.seed
    # The seed's stream is the field's own (not shared with the mesh's perturbation).
    rng = np.random.default_rng([seed, 0x5EED])
    if variation.correlation_length == 0.0:
        g = rng.standard_normal(len(midpoints))
    else:
        g = gaussian_field(midpoints, bounds, variation.correlation_length, rng)
    return to_factors(g, variation.cv, variation.distribution)


def mesh_strength_factors(variation: StrengthVariation | None, points: np.ndarray, bonds: np.ndarray,
                          mesh_seed: int) -> tuple[np.ndarray | None, np.ndarray | None]:
    """(each bond's factor, each particle's crushing factor) of a mesh (points (n, 2), bonds (b, 2)): one field
    read at the bond midpoints and, with variation.crushing, at the particles; None where not varied."""
    midpoints = 0.5 * (points[bonds[:, 0]] + points[bonds[:, 1]])
    crushing = variation is not None and variation.crushing
    factors = strength_factors(variation, np.vstack([midpoints, points]) if crushing else midpoints,
                               (*points.min(axis=0), *points.max(axis=0)), mesh_seed)
    if factors is None:
        return None, None
    return factors[:len(bonds)], (factors[len(bonds):] if crushing else None)


def summary(variation: StrengthVariation, factors: np.ndarray, mesh_seed: int,
            crushing: np.ndarray | None = None) -> dict:
    "Facts for the run's summary: the settings and what the bonds (and, crushing, the particles) drew."
    def stats(f: np.ndarray, prefix: str) -> dict:
        return {f"{prefix}_min": float(f.min()), f"{prefix}_max": float(f.max()), f"{prefix}_mean": float(f.mean()),
                f"{prefix}_cv": float(f.std() / f.mean())}
    return {"cv": variation.cv, "correlation_length": variation.correlation_length,
            "distribution": variation.distribution,
            "seed": mesh_seed if variation.seed is None else variation.seed, "crushing": variation.crushing,
            **stats(factors, "factor"), **(stats(crushing, "crushing_factor") if crushing is not None else {})}
