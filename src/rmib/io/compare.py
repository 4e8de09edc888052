"""Runs side by side (`rmib compare`): which case keys they set differently, and how their results differ.

The cases are read from each run's case.json (resolved: every default filled in), so a difference is one
a run really had, however it was given (a preset, a file, `--set`). The results are summary.json's numbers,
flattened as a sweep's table flattens them (sweep.table.flatten_summary: `<structure>.fy_mean`,
`pieces.piece_count`, ...).
"""

from __future__ import annotations

import fnmatch
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..sweep.table import flatten_summary
from .results import RunDir

# What most comparisons ask first: loads, breaking, cracks, pieces, contact candidates, cost.
DEFAULT_METRICS = (
    "status", "time", "particle_count", "broken_bond_count", "first_bond_break_time",
    "*.fx_mean", "*.fy_mean", "*.fz_mean", "*.fx_peak", "*.fy_peak", "*.fz_peak",
    "*.breaking.horizontal_mean", "*.breaking.horizontal_peak_count", "*.breaking.horizontal_peak_median",
    "*.breaking.breaking_period",
    "cracks.radial_count", "cracks.circumferential_count", "cracks.first_radial_time",
    "cracks.first_circumferential_time",
    "pieces.piece_count", "pieces.rigid_piece_count", "pieces.piece_diameter_median",
    "wave_break_up.reach", "dynamic_bond_max_fraction", "steps_per_s", "wall_s_total",
)
# Case keys that name or describe a run rather than set its physics.
_CASE_WORDS = {"name", "description"}


@dataclass(frozen=True)
class Comparison:
    runs: list[str]
    "The run directories, as given."
    case: list[tuple[str, list[Any]]]
    "(dotted case key, its value in each run) for the keys whose values differ."
    metrics: list[tuple[str, list[Any]]]
    "(metric, its value in each run; None where a run has none)."


def flat_case(case: dict, prefix: str = "") -> dict[str, Any]:
    """A case.json as {dotted key: value}; a list of tables (structure, hold, load) by index
    (structure.0.radius), any other list whole."""
    out: dict[str, Any] = {}
    for key, value in case.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            out.update(flat_case(value, name + "."))
        elif isinstance(value, list) and value and all(isinstance(v, dict) for v in value):
            for k, item in enumerate(value):
                out.update(flat_case(item, f"{name}.{k}."))
        else:
            out[name] = value
    return out


def _differing(rows: list[dict[str, Any]]) -> list[tuple[str, list[Any]]]:
    keys = list(dict.fromkeys(k for row in rows for k in row))
    return [(k, [row.get(k) for row in rows]) for k in keys
            if len({json.dumps(row.get(k), sort_keys=True) for row in rows}) > 1]


def compare_runs(paths: list[str | Path], metrics: list[str] | None = None, every: bool = False) -> Comparison:
    """Compare run directories (RunDirError for one that is not): the case keys set differently, and the
    metrics matching `metrics` (globs over the flattened summary; default DEFAULT_METRICS), or with
    every=True each metric whose values differ."""
    runs = [RunDir(p) for p in paths]
    cases = [{k: v for k, v in flat_case(r.case).items() if k not in _CASE_WORDS} for r in runs]
    results = [{"status": r.summary.get("status"), **flatten_summary(r.summary)} for r in runs]
    if every:
        rows = [(k, v) for k, v in _differing(results) if not k.startswith("provenance.")]
    else:
        keys = list(dict.fromkeys(k for row in results for k in row))
        chosen = [k for pattern in (metrics or DEFAULT_METRICS) for k in keys if fnmatch.fnmatchcase(k, pattern)]
        rows = [(k, [row.get(k) for row in results]) for k in dict.fromkeys(chosen)]
    return Comparison([str(p) for p in paths], _differing(cases), rows)


def change(a: Any, b: Any) -> str:
    """How much larger b is than a in magnitude, in per cent ('+12.3 %': a load's sign is its direction, so
    -15.6 -> -20.4 kN is +30.8 %); '' where that means nothing (words, a zero, a missing value, a sign that
    turned)."""
    numbers = all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in (a, b))
    if not numbers or a == 0 or (a < 0) != (b < 0):
        return ""
    return f"{100.0 * (abs(b) - abs(a)) / abs(a):+.1f} %"


def value_text(value: Any) -> str:
    if value is None:
        return "-"
    if isinstance(value, float):  # loads in newtons with thousands marks (-10,580), the rest to 4 digits
        return f"{value:,.0f}" if 1e3 <= abs(value) < 1e12 else f"{value:.4g}"
    if isinstance(value, (list, dict)):
        return json.dumps(value)
    return str(value)
