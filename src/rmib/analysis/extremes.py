"""Extreme ice loads: the statistics of a run's breaking peaks, and the largest load to expect over a longer
exposure to the same ice (host, scipy.stats).

A run of tens of seconds holds tens of breaking events; a design asks for the largest load of an hour, or of
a kilometre of ice. The usual short-term method (e.g. Suyuthi, Leira & Riska 2012 for hull loads; Jordaan et
al. 1993, the "event-maximum" method behind ISO 19906's local pressures) takes the event maxima as independent
draws from one distribution, fits that distribution, and gives the largest of the n events of the exposure
from it: P(largest <= x) = F(x)^n. Two fits, as engineers compare them:

- a two-parameter Weibull of all peaks, F(x) = 1 - exp(-(x/c)^k) (the whole sample, its body sets the tail);
- an exponential tail over a threshold u (the median peak by default), 1 - F(x) = q exp(-(x - u)/alpha) for
  x > u, q the fraction of peaks above u (the upper peaks alone set it; Jordaan's form, mostly the higher).

For each, and each exposure of n = rate x duration events: the characteristic largest x_n, where
n (1 - F(x_n)) = 1 (for large n the mode of the largest, "most probable"), and the load that the largest
stays below with probability 0.9. Their sampling uncertainty, from the run's limited peaks, is a bootstrap
interval (scipy.stats.bootstrap, percentile); the Anderson-Darling p-values (scipy.stats.goodness_of_fit,
parameters fitted to each Monte Carlo sample) say whether a fit is plausible at all. The peak rate is held
at the run's own (its Poisson uncertainty is not in the interval). The peaks are those of
rmib.analysis.loads.load_cycles (by prominence: breaking events, not contact chatter).
"""

from __future__ import annotations

import numpy as np
from scipy import stats

from .loads import PEAK_PROMINENCE, contact_rows, load_cycles

MIN_PEAKS = 10
"Fewest peaks fitted; with fewer, peak_statistics says so and fits nothing."
TAIL_FRACTION = 0.5
"Fraction of the peaks above the exponential tail's threshold (the threshold is that quantile of the peaks)."
PROBABILITY = 0.9
"The largest of an exposure stays below its `p90` load with this probability."
CONFIDENCE = 0.9
"Confidence level of the bootstrap intervals."
FITS = ("weibull", "exponential_tail")


def fit_weibull(peaks: np.ndarray) -> dict:
    "Two-parameter Weibull (location 0) of the peaks: {'shape' k, 'scale' c}."
    k, _, c = stats.weibull_min.fit(np.asarray(peaks, float), floc=0.0)
    return {"shape": float(k), "scale": float(c)}


def fit_exponential_tail(peaks: np.ndarray, tail_fraction: float = TAIL_FRACTION) -> dict:
    """Exponential tail of the peaks over the threshold u, their (1 - tail_fraction) quantile:
    {'threshold' u, 'tail_count' (peaks above u), 'mean_excess' alpha}."""
    x = np.asarray(peaks, float)
    u = float(np.quantile(x, 1.0 - tail_fraction))
    _, alpha = stats.expon.fit(x[x > u] - u, floc=0.0)
    return {"threshold": u, "tail_count": int(np.count_nonzero(x > u)), "mean_excess": float(alpha)}


def frozen(fit: str, params: dict, peak_count: int):
    """A fit's distribution (scipy frozen) and the share of all peaks it describes (the tail's: those above u)."""
    if fit == "weibull":
        return stats.weibull_min(params["shape"], scale=params["scale"]), 1.0
    return stats.expon(loc=params["threshold"], scale=params["mean_excess"]), params["tail_count"] / peak_count


def frozen_fits(result: dict) -> dict:
    "{fit: (distribution, share of peaks)} of a peak_statistics result that has fits."
    return {f: frozen(f, result[f], result["peak_count"]) for f in FITS if f in result}


class FitError(ValueError):
    """The peaks cannot be fitted (all alike, or no tail above the threshold)."""


def _fits(peaks: np.ndarray, tail_fraction: float) -> dict:
    "{fit: (distribution, share of peaks, parameters)} of a sample of peaks; FitError where one cannot be made."
    if np.ptp(peaks) <= 1e-9 * np.abs(peaks).max():
        raise FitError(f"the {len(peaks)} peaks are all alike ({peaks[0]:.6g}): no spread to fit")
    params = {"weibull": fit_weibull(peaks), "exponential_tail": fit_exponential_tail(peaks, tail_fraction)}
    if params["exponential_tail"]["tail_count"] < 2 or not all(
            np.isfinite(v) and v > 0 for p in params.values() for k, v in p.items() if k != "threshold"):
        raise FitError(f"no fit of the {len(peaks)} peaks: {params}")
    return {f: (*frozen(f, p, len(peaks)), p) for f, p in params.items()}


def largest_of(dist, events: float, probability: float | None = None) -> float | None:
    """The largest of `events` independent draws of `dist`: its characteristic value (probability None:
    1 - F(x) = 1/events) or the load it stays below with `probability` (F(x)^events = probability). None for
    fewer than one event."""
    if events < 1.0:
        return None
    if probability is None:
        return float(dist.isf(1.0 / events))
    return float(dist.ppf(probability ** (1.0 / events)))


def _exposure_loads(peaks: np.ndarray, tail_fraction: float, counts: list[float]) -> np.ndarray:
    """Characteristic largest of each fit of `peaks` for each count of peaks, fit by fit (the bootstrap's
    statistic; NaN for a resample that cannot be fitted, e.g. one peak drawn every time)."""
    try:
        fits = _fits(peaks, tail_fraction)
    except FitError:
        return np.full(len(FITS) * len(counts), np.nan)
    return np.array([largest_of(dist, n * share) or np.nan for dist, share, _ in fits.values() for n in counts])


def _anderson_darling_p(dist_family, data: np.ndarray, samples: int, rng) -> float | None:
    "Anderson-Darling p-value of `data` against the family (location 0), refitted per sample; None if it fails."
    try:
        result = stats.goodness_of_fit(dist_family, data, known_params={"loc": 0.0}, statistic="ad",
                                       n_mc_samples=samples, rng=rng)
    except (ValueError, RuntimeError, FloatingPointError):
        return None
    return float(result.pvalue)


def peak_statistics(time: np.ndarray, load: np.ndarray, exposures=(3600.0,), prominence: float = PEAK_PROMINENCE,
                    tail_fraction: float = TAIL_FRACTION, resamples: int = 499, goodness_samples: int = 199,
                    seed: int = 0) -> dict:
    """Extreme-value statistics of a load history's breaking peaks (time [s], load [N] >= 0 from the first
    contact on, e.g. the horizontal load of loads.csv), and the largest load of each exposure [s of the same
    interaction]. Returns peak_count, window_s, peak_rate [1/s], observed_largest; with at least MIN_PEAKS
    peaks also, per fit (FITS), its parameters, its Anderson-Darling p-value and its characteristic largest
    of the run's own peak count (to hold against observed_largest), and per exposure (keyed '<seconds>s') the
    count of peaks and per fit `most_probable`, `p90` and `most_probable_ci` (CONFIDENCE bootstrap interval).
    Deterministic for a given `seed`; `resamples` (bootstrap) or `goodness_samples` (Anderson-Darling's Monte
    Carlo) = 0 skips that part (each costs a Weibull fit a sample, ~5 ms)."""
    t, load = np.asarray(time, float), np.asarray(load, float)
    finite = np.isfinite(load)  # an unstable run's last rows
    t, load = t[finite], load[finite]
    cycles = load_cycles(t, load, prominence)
    peaks = np.asarray(cycles["peak_values"], float)
    window = float(t[-1] - t[0]) if len(t) > 1 else 0.0
    out = {"peak_count": int(len(peaks)), "window_s": window,
           "peak_rate": len(peaks) / window if window > 0 else None,
           "observed_largest": float(peaks.max()) if len(peaks) else None,
           "prominence": prominence, "tail_fraction": tail_fraction}
    if len(peaks) < MIN_PEAKS or not window > 0:
        out["note"] = f"{len(peaks)} breaking peaks; at least {MIN_PEAKS} are fitted"
        return out
    try:
        fits = _fits(peaks, tail_fraction)
    except FitError as e:
        out["note"] = str(e)
        return out
    rng = np.random.default_rng(seed)
    for name, (dist, share, params) in fits.items():
        out[name] = {**params, "largest_in_run": largest_of(dist, len(peaks) * share)}
    if goodness_samples > 0:
        tail = fits["exponential_tail"][2]
        excess = peaks[peaks > tail["threshold"]] - tail["threshold"]
        out["weibull"]["anderson_darling_p"] = _anderson_darling_p(stats.weibull_min, peaks, goodness_samples, rng)
        out["exponential_tail"]["anderson_darling_p"] = _anderson_darling_p(stats.expon, excess, goodness_samples, rng)
    counts = [out["peak_rate"] * float(d) for d in exposures]
    if resamples > 0 and counts:
        boot = stats.bootstrap((peaks,), lambda x: _exposure_loads(x, tail_fraction, counts),
                               n_resamples=resamples, confidence_level=CONFIDENCE, method="percentile",
                               vectorized=False, rng=rng)
        low, high = (np.asarray(v).reshape(len(FITS), len(counts)) for v in
                     (boot.confidence_interval.low, boot.confidence_interval.high))
    out["exposures"] = {}
    for e, (duration, n) in enumerate(zip(exposures, counts)):
        entry = {"duration_s": float(duration), "peaks": n}
        for f, (name, (dist, share, _)) in enumerate(fits.items()):
            entry[name] = {"most_probable": largest_of(dist, n * share),
                           "p90": largest_of(dist, n * share, PROBABILITY)}
            interval = [float(low[f, e]), float(high[f, e])] if resamples > 0 else [np.nan]
            if entry[name]["most_probable"] is not None and np.isfinite(interval).all():
                entry[name]["most_probable_ci"] = interval
        out["exposures"][exposure_key(duration)] = entry
    return out


def horizontal_load(time: np.ndarray, fx: np.ndarray, fy: np.ndarray, fz: np.ndarray,
                    start_time: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(time, |(fx, fy)|) of a structure's loads from its first contact (the first row with any force) on, or
    from `start_time` if later (a settled stretch of a run whose load still grows after the contact)."""
    t = np.asarray(time, float)
    f = np.stack([np.asarray(c, float) for c in (fx, fy, fz)], axis=1)
    touching = contact_rows(f)
    if start_time is not None:
        touching = touching[t[touching] >= start_time]
    start = touching[0] if len(touching) else len(f)
    return t[start:], np.hypot(f[start:, 0], f[start:, 1])


def horizontal_peak_statistics(time: np.ndarray, fx: np.ndarray, fy: np.ndarray, fz: np.ndarray, exposures=(3600.0,),
                               start_time: float | None = None, **options) -> dict:
    """peak_statistics of a structure's horizontal load from its first contact (or `start_time`) on
    (horizontal_load): what summary.json's structures.<name>.extremes holds, from loads.csv's columns."""
    return peak_statistics(*horizontal_load(time, fx, fy, fz, start_time), exposures, **options)


def exposure_key(duration: float) -> str:
    "A summary's key for an exposure of `duration` seconds: '3600s'."
    return f"{duration:g}s"


def empirical_exceedance(peaks: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Sorted peaks and their exceedance probabilities i/(n + 1) (Weibull's plotting positions), largest last."""
    x = np.sort(np.asarray(peaks, float))
    return x, 1.0 - np.arange(1, len(x) + 1) / (len(x) + 1)


__all__ = ["FITS", "MIN_PEAKS", "PROBABILITY", "CONFIDENCE", "TAIL_FRACTION", "FitError", "empirical_exceedance",
           "exposure_key", "fit_exponential_tail", "fit_weibull", "frozen", "frozen_fits", "horizontal_load",
           "horizontal_peak_statistics", "largest_of", "peak_statistics"]
