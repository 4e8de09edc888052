"""Extreme loads from a run's breaking peaks (rmib.analysis.extremes): the fits against the distributions they
are drawn from, the largest of n draws against Monte Carlo, the bootstrap interval's coverage, the
goodness of fit, and the summary, RunDir, plot and report that carry them."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy import stats

from rmib.analysis.extremes import (MIN_PEAKS, fit_exponential_tail, fit_weibull, horizontal_peak_statistics,
                                    largest_of, peak_statistics)
from rmib.config import load_case
from rmib.io.plots import NoData, plot_extremes
from rmib.io.results import RunDir
from rmib.report.build import build_report
from rmib.runner import LOAD_COMPONENTS, Recorder, run_case
from rmib.simulation import Simulation

WEIBULL = stats.weibull_min(6.0, scale=100e3)
"Breaking peaks of a narrow spread (shape 6), as the sphere_bow preset's (docs/structures.md 'Extreme loads')."


def breaking_history(peaks, period: float = 1.0, rows: int = 5):
    """A load history with one breaking event per `period`: the load rises linearly to each peak over `rows`
    rows and drops to zero (so each peak's prominence is its value)."""
    ramp = np.linspace(0.0, 1.0, rows)
    load = np.concatenate([p * ramp for p in peaks] + [[0.0]])
    return np.arange(len(load)) * period / rows, load


def test_fits_recover_the_distributions_they_are_drawn_from():
    """4,000 draws: the Weibull's shape within 4 % and scale within 1 % (3 standard errors of the MLE:
    0.78 k / sqrt(n), 1.05 c / (k sqrt(n))); a shifted exponential's mean excess over its median within 7 %
    (3 x 1 / sqrt(2000)), the memoryless tail's own scale."""
    rng = np.random.default_rng(1)
    w = fit_weibull(WEIBULL.rvs(4000, random_state=rng))
    assert w["shape"] == pytest.approx(6.0, rel=0.04) and w["scale"] == pytest.approx(100e3, rel=0.01)
    x = 50e3 + rng.exponential(8e3, 4000)
    e = fit_exponential_tail(x)
    assert e["tail_count"] == 2000
    assert e["threshold"] == pytest.approx(50e3 + 8e3 * np.log(2), rel=0.01)
    assert e["mean_excess"] == pytest.approx(8e3, rel=0.07)


@pytest.mark.parametrize("dist, share", [(WEIBULL, 1.0), (stats.expon(loc=50e3, scale=8e3), 0.5)])
def test_largest_of_is_the_distribution_of_the_maximum(dist, share):
    """The largest of n draws, 20,000 times: it falls below the characteristic largest with probability
    (1 - 1/n)^n (0.368 for n = 300) and below `p90` with 0.9, to 0.01 (3 standard errors of the count). A fit
    of a tail (share of the peaks) sees share x n of them."""
    n = 300
    maxima = dist.rvs((20000, int(n * share)), random_state=np.random.default_rng(2)).max(axis=1)
    assert np.mean(maxima <= largest_of(dist, n * share)) == pytest.approx((1 - 1 / (n * share)) ** (n * share), abs=0.01)
    assert np.mean(maxima <= largest_of(dist, n * share, 0.9)) == pytest.approx(0.9, abs=0.01)
    assert largest_of(dist, 0.5) is None


def test_peak_statistics_of_a_breaking_history():
    """60 breaking events at 1 s: every peak found, the rate, the observed largest, the fits near the
    distribution drawn from (shape within 35 %, scale within 5 %: 60 peaks) and the 1 h extremes ordered as
    they must be (the run's largest < the hour's most probable < its p90; the interval round its estimate)."""
    peaks = WEIBULL.rvs(60, random_state=np.random.default_rng(3))
    t, load = breaking_history(peaks)
    out = peak_statistics(t, load, exposures=(3600.0,), resamples=199)
    assert out["peak_count"] == 60 and out["observed_largest"] == pytest.approx(peaks.max())
    assert out["peak_rate"] == pytest.approx(60 / t[-1])
    assert out["weibull"]["shape"] == pytest.approx(6.0, rel=0.35)
    assert out["weibull"]["scale"] == pytest.approx(100e3, rel=0.05)
    hour = out["exposures"]["3600s"]
    assert hour["peaks"] == pytest.approx(3600 * 60 / t[-1])
    for fit in ("weibull", "exponential_tail"):
        h = hour[fit]
        assert out[fit]["largest_in_run"] < h["most_probable"] < h["p90"]
        assert h["most_probable_ci"][0] < h["most_probable"] < h["most_probable_ci"][1]
    # The Weibull is the true family here: its hour within 10 % of the truth (whether its interval holds the
    # truth as often as it says: the next test).
    assert hour["weibull"]["most_probable"] == pytest.approx(largest_of(WEIBULL, hour["peaks"]), rel=0.10)
    assert out == peak_statistics(t, load, exposures=(3600.0,), resamples=199)  # seeded: the same every time


def test_bootstrap_interval_covers_the_true_extreme():
    """40 runs of 40 peaks each from one Weibull: the 90 % interval of the fitted hour's most probable largest
    (99 resamples) holds the true value in 33 of them (measured); allowed 70-100 %, and the interval must be
    narrow enough to say something (median width under 15 % of the value: measured 12 %)."""
    rng = np.random.default_rng(4)
    hits, widths = [], []
    for _ in range(40):
        t, load = breaking_history(WEIBULL.rvs(40, random_state=rng))
        out = peak_statistics(t, load, exposures=(3600.0,), resamples=99, goodness_samples=0,
                              seed=int(rng.integers(1 << 30)))
        hour = out["exposures"]["3600s"]
        truth = largest_of(WEIBULL, hour["peaks"])
        lo, hi = hour["weibull"]["most_probable_ci"]
        hits.append(lo <= truth <= hi)
        widths.append((hi - lo) / truth)
    assert 0.7 <= np.mean(hits) <= 1.0, np.mean(hits)
    assert np.median(widths) < 0.15, np.median(widths)


def test_goodness_of_fit_tells_a_weibull_from_two_kinds_of_event():
    """Anderson-Darling (parameters refitted to each Monte Carlo sample): 60 Weibull peaks fit it (p > 0.1);
    60 peaks of two kinds of event, 50 and 100 kN (each +-2 %), do not (p < 0.01)."""
    rng = np.random.default_rng(5)
    good = peak_statistics(*breaking_history(WEIBULL.rvs(60, random_state=rng)), resamples=99)
    two = np.r_[rng.uniform(49e3, 51e3, 30), rng.uniform(98e3, 102e3, 30)]
    bad = peak_statistics(*breaking_history(rng.permutation(two)), resamples=99)
    assert good["weibull"]["anderson_darling_p"] > 0.1
    assert bad["weibull"]["anderson_darling_p"] < 0.01


def test_too_few_peaks_fit_nothing():
    t, load = breaking_history(WEIBULL.rvs(MIN_PEAKS - 1, random_state=np.random.default_rng(6)))
    out = peak_statistics(t, load)
    assert out["peak_count"] == MIN_PEAKS - 1 and "weibull" not in out and "exposures" not in out
    assert f"at least {MIN_PEAKS}" in out["note"]
    assert peak_statistics([0.0], [0.0])["peak_count"] == 0


def test_peaks_that_cannot_be_fitted_are_said_so():
    """Peaks all alike (no spread), and an unstable run's non-finite rows: a note or the finite rows' fit,
    never an exception (the final summary of an unstable run must still be written)."""
    t, h = breaking_history(np.full(12, 5e4))
    out = peak_statistics(t, h, resamples=20, goodness_samples=20)
    assert "weibull" not in out and "all alike" in out["note"] and out["peak_count"] == 12
    peaks = WEIBULL.rvs(12, random_state=np.random.default_rng(10))
    t, h = breaking_history(np.r_[peaks, 0.5 * peaks.min()])
    h[-3:] = [np.nan, np.inf, np.nan]  # the last event's rows: the run blew up
    out = peak_statistics(t, h, resamples=20, goodness_samples=20)
    assert out["peak_count"] == 12 and out["observed_largest"] == pytest.approx(peaks.max())
    assert np.isfinite(out["exposures"]["3600s"]["weibull"]["most_probable"])


def _tiny_structure_case(**run):
    return load_case(None, {"mesh.width": 8, "mesh.height": 6, "mesh.origin": [0, 0], "mesh.refine": [],
                            "mesh.spacing": 1.0, "load": [], "run.duration": 0.4, "run.output_interval": 0.4,
                            **{f"run.{k}": v for k, v in run.items()},
                            "hold": [{"shape": "edge", "side": "top"}],
                            "structure": {"kind": "cylinder", "radius": 2.0, "center": [4.0, -2.7],
                                          "heading_deg": 90.0, "velocity": 0.5}})


def _load_rows(t, fx, fy):
    rows = []
    for ti, x, y in zip(t, fx, fy):
        r = {c: 0.0 for c in LOAD_COMPONENTS} | {"fx_step_peak": 0.0, "fy_step_peak": 0.0, "fz_step_peak": 0.0,
                                                  "x": 0.0, "y": 0.0, "z": 0.0, "heading_deg": 90.0}
        rows.append(r | {"time": ti, "fx": x, "fy": y, "fz": 0.1 * y})
    return rows


def test_the_final_summary_carries_the_extremes(tmp_path):
    """The recorder's final summary fits the horizontal load |(fx, fy)| of loads.csv from the first contact on,
    for the case's run.extreme_load_exposures; the summaries written while running do not fit."""
    sim = Simulation(_tiny_structure_case(extreme_load_exposures=[60.0, 7200.0]), device="cpu")
    rec = Recorder(tmp_path, sim)
    t, h = breaking_history(WEIBULL.rvs(30, random_state=np.random.default_rng(7)))
    t, h = np.r_[0.0, 0.5, t + 1.0], np.r_[0.0, 0.0, h]  # no contact for the first second
    angle = np.radians(70.0)
    rec.load_rows[0] = _load_rows(t, h * np.cos(angle), h * np.sin(angle))
    final = rec.load_summary(final=True)["cylinder"]["extremes"]
    assert final == horizontal_peak_statistics(t, h * np.cos(angle), h * np.sin(angle), 0.1 * h, [60.0, 7200.0])
    assert final["peak_count"] == 30 and final["window_s"] == pytest.approx(t[-1] - t[np.argmax(h > 0)])
    assert list(final["exposures"]) == ["60s", "7200s"]
    assert "extremes" not in rec.load_summary()["cylinder"]


def test_run_dir_plot_and_report(tmp_path):
    """A run's summary holds its extremes (here too few peaks: the note); RunDir.extremes recomputes them from
    loads.csv for other exposures (or a run from before them), the plot draws them, the report lists them."""
    run_case(_tiny_structure_case(), tmp_path, progress=False, crack_map=False)
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert "note" in summary["structures"]["cylinder"]["extremes"]
    with pytest.raises(NoData, match="enough breaking peaks"):
        plot_extremes(tmp_path, tmp_path / "none.png")
    # Put a breaking history in its loads.csv (as a long run would have) and take its extremes out of the summary.
    t, h = breaking_history(WEIBULL.rvs(25, random_state=np.random.default_rng(8)))
    rows = _load_rows(t, np.zeros_like(h), -h)
    header = list(rows[0])
    (tmp_path / "loads.csv").write_text(",".join(header) + "\n" + "".join(
        ",".join(repr(float(r[c])) for c in header) + "\n" for r in rows))
    del summary["structures"]["cylinder"]["extremes"]
    (tmp_path / "summary.json").write_text(json.dumps(summary))
    run = RunDir(tmp_path)
    got = run.extremes([3600.0])["cylinder"]
    assert got == horizontal_peak_statistics(t, np.zeros_like(h), -h, -0.1 * h, [3600.0])
    assert got["peak_count"] == 25
    later = run.extremes([3600.0], start_time=10.0)["cylinder"]  # the peaks from 10 s on: a settled stretch
    assert later["peak_count"] == np.count_nonzero(np.arange(25) + 0.8 >= 10.0) and later["window_s"] < got["window_s"]
    assert plot_extremes(tmp_path, tmp_path / "extremes.png").stat().st_size > 10_000
    assert plot_extremes(tmp_path, tmp_path / "later.png", start_time=10.0).stat().st_size > 10_000
    page = build_report(tmp_path).read_text()
    assert "Extreme loads" in page and "most probable" in page and "extremes.png" in page


def test_panels_carry_their_pressure_extremes():
    """In the final summary each panel's mean-pressure peaks are fitted as the structure's load is (without
    the interval and the goodness of fit: seconds a panel); the report lists the longest exposure's."""
    from rmib.analysis.panels import panel_summary

    t, p = breaking_history(20.0 * WEIBULL.rvs(20, random_state=np.random.default_rng(9)))  # ~2 MPa
    rows = [{"time": ti, "stem_pressure": x, "stem_pressure_step_peak": 1.2 * x, "stem_fx": 0.0, "stem_fy": x,
             "stem_fz": 0.0} for ti, x in zip(t, p)]
    facts = [{"area": 1.0, "lo": [0, 0, 0], "hi": [1, 1, 1]}]
    out = panel_summary(rows, ["stem"], facts, 0, [3600.0])["stem"]
    assert out["extremes"] == peak_statistics(t, p, [3600.0], resamples=0, goodness_samples=0)
    assert out["extremes"]["peak_count"] == 20 and "most_probable_ci" not in out["extremes"]["exposures"]["3600s"]["weibull"]
    assert "extremes" not in panel_summary(rows, ["stem"], facts, 0)["stem"]
