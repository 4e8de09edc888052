"""Panel loads: a panel's rows in panels.csv, its statistics in summary.json, and pressure against area.

A panel (sim/panels.py) records, per load interval, its mean pressure (the mean over the interval's steps of
the sum of its contacts' normal forces, over its area), the largest such pressure of a single step, and the
mean force on it. Over panels of different areas the peak pressures give the spatial pressure-area relation
p = C A^e (ISO 19906's local pressures fall with area in the same form).
"""

from __future__ import annotations

import numpy as np

from .extremes import peak_statistics

PANEL_FIELDS = ("pressure", "pressure_step_peak", "fx", "fy", "fz")
"Columns of each panel in panels.csv, after its name: [Pa], [Pa], [N] x 3."


def panel_columns(labels: list[str]) -> list[str]:
    """panels.csv's columns for these panels, after 'time'."""
    return [f"{label}_{field}" for label in labels for field in PANEL_FIELDS]


def panel_row(time: float, labels: list[str], area: np.ndarray, f_sum: np.ndarray, fn_sum: np.ndarray,
              fn_peak: np.ndarray, steps: int) -> dict:
    """One panels.csv row: each panel's mean and peak pressure and mean force over the last `steps` steps."""
    row = {"time": time}
    for q, label in enumerate(labels):
        row[f"{label}_pressure"] = fn_sum[q] / steps / area[q]
        row[f"{label}_pressure_step_peak"] = fn_peak[q] / area[q]
        row.update({f"{label}_{c}": f_sum[q, a] / steps for a, c in enumerate(("fx", "fy", "fz"))})
    return row


def panel_summary(rows: list[dict], labels: list[str], facts: list[dict], start: int, exposures=None) -> dict:
    """Per panel: its box and area, and from row `start` on (the structure's first contact) its mean pressure,
    the largest interval-mean and single-step pressures, the largest interval-mean force and the fraction of
    intervals it was loaded in; with `exposures` [s] also `extremes`, the peak statistics of its mean pressure
    (rmib.analysis.extremes.peak_statistics, the fits and each exposure's largest pressure, without the
    bootstrap interval and the goodness of fit, which cost seconds a panel: peak_statistics on the panel's
    panels.csv column gives them)."""
    out = {}
    for label, fact in zip(labels, facts):
        p = np.array([r[f"{label}_pressure"] for r in rows[start:]])
        peak = np.array([r[f"{label}_pressure_step_peak"] for r in rows[start:]])
        f = np.array([[r[f"{label}_{c}"] for c in ("fx", "fy", "fz")] for r in rows[start:]]).reshape(-1, 3)
        out[label] = {**fact,
                      "pressure_mean": float(p.mean()) if len(p) else 0.0,
                      "pressure_peak": float(p.max()) if len(p) else 0.0,
                      "pressure_step_peak": float(peak.max()) if len(peak) else 0.0,
                      "force_peak": float(np.linalg.norm(f, axis=1).max()) if len(f) else 0.0,
                      "loaded_fraction": float(np.mean(p > 0.0)) if len(p) else 0.0}
        if exposures is not None:
            t = np.array([r["time"] for r in rows[start:]])
            out[label]["extremes"] = peak_statistics(t, p, exposures, resamples=0, goodness_samples=0)
    return out


def structure_panels(summary: dict) -> dict[str, dict]:
    """{structure: its panels' summary (panel_summary)} of a summary.json, for the structures that have panels."""
    return {name: v["panels"] for name, v in (summary.get("structures") or {}).items()
            if isinstance(v, dict) and v.get("panels")}


def pressure_area(panels: dict, key: str = "pressure_step_peak") -> dict | None:
    """Least-squares fit of log p = log C + e log A over the panels' `key` pressures [Pa] and areas [m^2]:
    {'coefficient' C [Pa at 1 m^2], 'exponent' e, 'areas', 'pressures'}; None with fewer than two distinct
    areas carrying a load."""
    area = np.array([p["area"] for p in panels.values()], float)
    pressure = np.array([p[key] for p in panels.values()], float)
    keep = pressure > 0.0
    if len(np.unique(area[keep])) < 2:
        return None
    e, log_c = np.polyfit(np.log(area[keep]), np.log(pressure[keep]), 1)
    return {"coefficient": float(np.exp(log_c)), "exponent": float(e), "key": key,
            "areas": area[keep].tolist(), "pressures": pressure[keep].tolist()}


__all__ = ["PANEL_FIELDS", "panel_columns", "panel_row", "panel_summary", "structure_panels", "pressure_area"]
