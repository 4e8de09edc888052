"""Gather the results of a sweep into one table (sweep.csv, sweep.parquet) and plot metrics.

Columns: run_id, seed, the varied parameters (named by their case keys), status, error, wall_s
(the task's wall time), attempts, worker, then every numeric scalar (and top-level word such as
`device`) of the run's summary.json,
flattened with dots (`cracks.count`, `mesh.min_angle_deg`; 3-vectors as `.x/.y/.z`). Per-structure
loads (`structures: {name: {fx_mean, ..., mz_peak}}`) come first, as `<name>.fx_mean`. With a
reference configured, `iso.*` (an inclined plane's ISO load) or `lindqvist.*` (a bow's resistance) columns
hold the analytic loads for each run's case.
"""

from __future__ import annotations

import csv
import fnmatch
import io
import math
from pathlib import Path
from typing import Any

from ..io import write_text_atomic
from ..io.atomic import atomic_path
from .reference import iso_inclined_plane_load
from .spec import Reference, Run, SweepSpec

FIRST = ["run_id", "seed"]
AFTER_PARAMS = ["status", "error", "wall_s", "attempts", "worker"]
# Summary entries that are already sweep columns, or long text.
_SKIP = {"status", "message", "wall_s", "case"}
_RENAME = {"wall_s": "step_wall_s"}


def _scalar(v: Any) -> bool:
    return v is None or isinstance(v, (bool, int, float))


def flatten_summary(summary: dict) -> dict[str, Any]:
    """Numeric scalars of a summary.json, nested dicts flattened with dots, structures first."""
    out: dict[str, Any] = {}
    for name, loads in (summary.get("structures") or {}).items():
        if isinstance(loads, dict):
            out.update(_flat(loads, f"{name}."))

    def walk(node: dict, prefix: str) -> None:
        for k, v in node.items():
            key = f"{prefix}{k}"
            if not prefix and k in _SKIP:
                if k in _RENAME and _scalar(v):
                    out[_RENAME[k]] = v
                continue
            if not prefix and k == "structures":
                continue
            if isinstance(v, dict):
                walk(v, key + ".")
            elif isinstance(v, (list, tuple)) and 1 <= len(v) <= 3 and all(isinstance(x, (int, float)) for x in v):
                for axis, x in zip("xyz", v):
                    out[f"{key}.{axis}"] = x
            elif _scalar(v) or (not prefix and isinstance(v, str)):  # top-level words: device, bond_model
                out[key] = v

    walk(summary, "")
    return out


def _flat(d: dict, prefix: str) -> dict:
    out = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out.update(_flat(v, f"{prefix}{k}."))
        elif _scalar(v):
            out[f"{prefix}{k}"] = v
    return out


def _get(case: dict | None, key: str) -> Any:
    """Value at a dotted case key; a list section ([[structure]]) by index ('structure.1.width') or, with
    one item, directly ('structure.width'), as in `--set`. None when absent."""
    node: Any = case
    parts = key.split(".")
    i = 0
    while i < len(parts):
        if isinstance(node, list):
            if parts[i].isdigit() and int(parts[i]) < len(node):
                node, i = node[int(parts[i])], i + 1
                continue
            if len(node) != 1:
                return None
            node = node[0]
        if not isinstance(node, dict) or parts[i] not in node:
            return None
        node, i = node[parts[i]], i + 1
    return node


def _lookup(case: dict | None, spec) -> float | None:
    """A reference input: a number, a case key, or a list of them (the first one present wins)."""
    for item in spec if isinstance(spec, list) else [spec]:
        v = _get(case, item) if isinstance(item, str) else item
        if isinstance(v, (int, float)) and not isinstance(v, bool):
            return float(v)
    return None


# Per reference kind: its table columns, and the (low, high) columns drawn dashed and dotted with their labels.
REFERENCE_COLUMNS = {
    "iso_inclined_plane": ("iso.vertical", "iso.horizontal_2d", "iso.horizontal_iso", "iso.xi"),
    "lindqvist": ("lindqvist.crushing", "lindqvist.bending", "lindqvist.breaking", "lindqvist.total"),
    "lindqvist_speed": ("lindqvist.speed_breaking", "lindqvist.speed_total"),
}
REFERENCE_CURVES = {
    "iso_inclined_plane": (("iso.horizontal_2d", "ISO 19906 2D (xi V w)"), ("iso.horizontal_iso", "ISO 3D-edge bound")),
    "lindqvist": (("lindqvist.breaking", "Lindqvist breaking (R_c + R_b)"),
                  ("lindqvist.total", "Lindqvist + submersion (modelled length)")),
    "lindqvist_speed": (("lindqvist.speed_breaking", "net thrust = Lindqvist breaking (R_c + R_b)"),
                        ("lindqvist.speed_total", "net thrust = Lindqvist + submersion (modelled length)")),
}


def _speed(metric: str) -> bool:
    """A structure's velocity (motion.<axis>.velocity_*): where a ship's attainable speed is the reference."""
    return metric.rstrip(")").split(".")[-1].startswith("velocity_")


def _horizontal_force(metric: str) -> bool:
    """fx_* / fy_* of a structure: where the ISO breaking load or Lindqvist's resistance is the reference."""
    last = metric.rstrip(")").split(".")[-1]
    return last.startswith(("fx_", "fy_"))


REFERENCE_DRAWN_ON = {"iso_inclined_plane": _horizontal_force, "lindqvist": _horizontal_force,
                      "lindqvist_speed": _speed}
"The metrics each reference kind's curves are drawn on."


def reference_values(ref: Reference, case: dict | None) -> dict[str, Any]:
    """The reference's columns for one run's resolved case (None where a quantity is missing or out of range)."""
    keys = REFERENCE_COLUMNS[ref.kind]
    h, slope, w, mu = (_lookup(case, k) for k in (ref.thickness, ref.slope_deg, ref.width, ref.friction))
    if case is None or None in (h, slope, w, mu):
        return dict.fromkeys(keys)
    ice, water = case.get("ice", {}), case.get("water", {})
    if ref.kind in ("lindqvist", "lindqvist_speed"):
        return _lindqvist_values(ref, case, h, slope, w, mu, keys)
    try:
        r = iso_inclined_plane_load(h, slope, w, mu, flexural_strength=ice.get("flexural_strength", 0.5e6),
                                    youngs_modulus=ice.get("youngs_modulus", 1e9),
                                    water_density=water.get("density", 1025.0),
                                    gravity=case.get("run", {}).get("gravity", 9.81),
                                    poisson_ratio=ice.get("poisson_ratio", 0.33))
    except ValueError:
        return dict.fromkeys(keys)
    return {"iso.vertical": r.vertical, "iso.horizontal_2d": r.horizontal_2d, "iso.horizontal_iso": r.horizontal_iso,
            "iso.xi": r.xi}


def _lindqvist_values(ref: Reference, case: dict, h, stem, beam, mu, keys) -> dict[str, Any]:
    from ..analysis.resistance import attainable_speed, lindqvist_resistance, wedge_bow_length

    alpha, draft, parallel = (_lookup(case, k) for k in (ref.entrance_deg, ref.draft, ref.parallel_length))
    speed = _lookup(case, ref.speed) if ref.kind == "lindqvist" else 0.0
    if None in (alpha, draft, parallel, speed):
        return dict.fromkeys(keys)
    ice, water = case.get("ice", {}), case.get("water", {})

    def resistance(v: float):
        return lindqvist_resistance(thickness=h, flexural_strength=ice.get("flexural_strength", 0.5e6),
                                    youngs_modulus=ice.get("youngs_modulus", 1e9),
                                    poisson_ratio=ice.get("poisson_ratio", 0.33), beam=beam, draft=draft,
                                    length=wedge_bow_length(beam, draft, stem, alpha, parallel), stem_deg=stem,
                                    entrance_deg=alpha, speed=v, friction=mu,
                                    water_density=water.get("density", 1025.0),
                                    ice_density=ice.get("density", 920.0),
                                    gravity=case.get("run", {}).get("gravity", 9.81))

    try:
        if ref.kind == "lindqvist_speed":
            pull, v_ow = _lookup(case, ref.bollard_pull), _lookup(case, ref.open_water_speed)
            if None in (pull, v_ow):
                return dict.fromkeys(keys)
            return {keys[0]: attainable_speed(pull, v_ow, lambda v: resistance(v).breaking),
                    keys[1]: attainable_speed(pull, v_ow, lambda v: resistance(v).total)}
        r = resistance(speed)
    except ValueError:
        return dict.fromkeys(keys)
    return dict(zip(keys, (r.crushing, r.bending, r.breaking, r.total)))


def build_rows(spec: SweepSpec, runs: list[Run], results: dict[str, dict]) -> tuple[list[dict], list[str]]:
    """One row per run (expansion order; runs without a result have status 'pending'), and the columns."""
    rows, extra = [], {}
    for r in runs:
        res = results.get(r.run_id) or {}
        row: dict[str, Any] = {"run_id": r.run_id, "seed": r.seed}
        for k in spec.parameters:
            v = r.params.get(k)
            row[k] = v if _scalar(v) or isinstance(v, str) else str(v)
        row.update(status=res.get("status", "pending"), error=res.get("error", ""), wall_s=res.get("wall_s"),
                   attempts=res.get("attempts"), worker=res.get("worker", ""))
        flat = flatten_summary(res.get("summary") or {})
        if spec.file.plot.reference is not None:
            flat.update(reference_values(spec.file.plot.reference, r.case))
        for k in flat:
            extra.setdefault(k, None)
        row.update({k: v for k, v in flat.items() if k not in row})
        rows.append(row)
    fixed = FIRST + spec.parameters + AFTER_PARAMS
    columns = fixed + [k for k in extra if k not in fixed]
    for row in rows:
        for k in columns:
            row.setdefault(k, None)
    return rows, columns


def write_csv(path: Path, rows: list[dict], columns: list[str]) -> None:
    buf = io.StringIO()
    w = csv.DictWriter(buf, columns, extrasaction="ignore", lineterminator="\n")
    w.writeheader()
    for row in rows:
        w.writerow({k: ("" if row.get(k) is None else row[k]) for k in columns})
    write_text_atomic(path, buf.getvalue())


def write_parquet(path: Path, rows: list[dict], columns: list[str]) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    arrays = {}
    for k in columns:
        values = [row.get(k) for row in rows]
        kinds = {type(v) for v in values if v is not None}
        if kinds <= {int} or kinds <= {bool} or kinds <= {str}:
            arrays[k] = pa.array(values)
        elif kinds <= {int, float}:
            arrays[k] = pa.array([None if v is None else float(v) for v in values], pa.float64())
        else:  # mixed kinds (a parameter given as numbers and words): keep as text
            arrays[k] = pa.array([None if v is None else str(v) for v in values], pa.string())
    atomic_path(path, lambda tmp: pq.write_table(pa.table(arrays), tmp), suffix=".parquet")


def select_metrics(spec: SweepSpec, columns: list[str]) -> list[str]:
    """Metrics named by plot.metrics: columns or glob patterns, optionally as abs(...) (a load whose sign
    is its direction); default: each structure's fx_peak, else broken_bond_count."""
    patterns = spec.file.plot.metrics or ["*.fx_peak"]
    out: list[str] = []
    for p in patterns:
        inner, wrap = (p[4:-1], "abs({})") if p.startswith("abs(") and p.endswith(")") else (p, "{}")
        for c in columns:
            m = wrap.format(c)
            if fnmatch.fnmatchcase(c, inner) and not c.startswith(("iso.", "lindqvist.")) and m not in out:
                out.append(m)
    if not out and not spec.file.plot.metrics:
        out = [c for c in ("broken_bond_count",) if c in columns]
    return out


def metric_value(row: dict, metric: str) -> float | None:
    if metric.startswith("abs(") and metric.endswith(")"):
        v = _numeric(row.get(metric[4:-1]))
        return None if v is None else abs(v)
    return _numeric(row.get(metric))


def _numeric(v) -> float | None:
    return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) else None


def _reference_curve(ref: Reference, case: dict | None, param: str, lo: float, hi: float):
    """(x, low, high) at 60 points of [lo, hi] when `param` is one of the reference's inputs that a sweep
    varies continuously (thickness and slope; a bow's entrance angle and speed, or a ship's thrust, too)."""
    inputs = (ref.thickness, ref.slope_deg) + {"lindqvist": (ref.entrance_deg, ref.speed),
                                                "lindqvist_speed": (ref.entrance_deg, ref.bollard_pull,
                                                                    ref.open_water_speed)}.get(ref.kind, ())
    if case is None or param not in inputs or not hi > lo:
        return None

    from ..config import apply_overrides

    (low, _), (high, _) = REFERENCE_CURVES[ref.kind]
    pts = []
    for i in range(60):
        x = lo + (hi - lo) * i / 59
        v = reference_values(ref, apply_overrides(case, {param: x}))
        if v[low] is not None:
            pts.append((x, v[low], v[high]))
    return pts or None


def plot_metric(spec: SweepSpec, rows: list[dict], metric: str, param: str, path: Path,
                cases: dict[str, dict] | None = None) -> bool:
    """`metric` vs `param`: one marker per run (the scatter over seeds), the mean over seeds as a line,
    one colour per combination of the other varied parameters; the reference curve dashed."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    others = [p for p in spec.parameters if p != param]
    groups: dict[tuple, list[dict]] = {}
    for row in rows:
        if row["status"] != "completed" or _numeric(row.get(param)) is None or metric_value(row, metric) is None:
            continue
        groups.setdefault(tuple(row.get(o) for o in others), []).append(row)
    if not groups:
        return False
    xs_all = [x for x in (_numeric(row.get(param)) for row in rows) if x is not None]
    x_range = (min(xs_all), max(xs_all))  # the reference spans the whole sweep, also where runs failed
    fig, ax = plt.subplots(figsize=(6.4, 4.4))
    ref = spec.file.plot.reference
    for i, (key, members) in enumerate(sorted(groups.items(), key=lambda kv: str(kv[0]))):
        color = f"C{i % 10}"
        label = ", ".join(f"{o} = {v}" for o, v in zip(others, key)) or metric
        xs = [_numeric(m[param]) for m in members]
        ys = [metric_value(m, metric) for m in members]
        ax.scatter(xs, ys, color=color, s=18, alpha=0.7)
        by_x: dict[float, list[float]] = {}
        for x, y in zip(xs, ys):
            by_x.setdefault(x, []).append(y)
        mx = sorted(by_x)
        ax.plot(mx, [sum(by_x[x]) / len(by_x[x]) for x in mx], color=color, label=label)
        if ref is not None and REFERENCE_DRAWN_ON[ref.kind](metric):
            curve = _reference_curve(ref, (cases or {}).get(members[0]["run_id"]), param, *x_range)
            if curve is None:  # the parameter is not an input of the reference: its value per run
                (low, _), (high, _) = REFERENCE_CURVES[ref.kind]
                curve = sorted((_numeric(m[param]), m.get(low), m.get(high)) for m in members if m.get(low) is not None)
            if curve:
                ax.plot([p[0] for p in curve], [p[1] for p in curve], "--", color=color, lw=1)
                ax.plot([p[0] for p in curve], [p[2] for p in curve], ":", color=color, lw=1)
    if ref is not None and REFERENCE_DRAWN_ON[ref.kind](metric):
        (_, low_label), (_, high_label) = REFERENCE_CURVES[ref.kind]
        ax.plot([], [], "k--", lw=1, label=low_label)
        ax.plot([], [], "k:", lw=1, label=high_label)
    ax.set_xlabel(param)
    ax.set_ylabel(metric)
    ax.set_title(f"{spec.name}: {metric} vs {param} ({len(spec.seeds)} seed(s))", fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    atomic_path(path, lambda tmp: fig.savefig(tmp, dpi=110, format="png"), suffix=".png")
    plt.close(fig)
    return True


def write_outputs(spec: SweepSpec, runs: list[Run], results: dict[str, dict], out_dir: Path,
                  console=None, plots: bool = True) -> list[Path]:
    """Write sweep.csv, sweep.parquet and the PNG plots into out_dir; returns the paths written."""
    out_dir = Path(out_dir)
    rows, columns = build_rows(spec, runs, results)
    files = [out_dir / "sweep.csv", out_dir / "sweep.parquet"]
    write_csv(files[0], rows, columns)
    write_parquet(files[1], rows, columns)
    if plots:
        for metric in select_metrics(spec, columns):
            for param in spec.parameters:
                stem = metric.replace("abs(", "abs_").replace(")", "")
                path = out_dir / f"{stem}_vs_{param}.png".replace("/", "_")
                if plot_metric(spec, rows, metric, param, path, cases={r.run_id: r.case for r in runs}):
                    files.append(path)
    if console is not None:
        console.print("wrote " + ", ".join(str(f.name) for f in files))
    return files


__all__ = ["build_rows", "flatten_summary", "reference_values", "select_metrics", "write_outputs"]
