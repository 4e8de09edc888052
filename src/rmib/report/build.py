"""`rmib report DIR`: a run directory -> DIR/report/index.html with its PNG figures beside it.

Sections: run & provenance, case & mesh, loads per structure, crack maps, broken pieces, dynamic bonds,
energy, performance, files. Each section says what is missing instead of failing when its data are
absent, so a report can be made of any run (also an interrupted or unstable one).
"""

from __future__ import annotations

import base64
import html
import math
import traceback
from pathlib import Path

import numpy as np

from ..forces.waves import describe_waves
from ..io.atomic import write_text_atomic
from ..io.results import RunDir

__all__ = ["build_report"]

CSS = """
body{font-family:system-ui,-apple-system,'DejaVu Sans',sans-serif;max-width:1100px;margin:2em auto;padding:0 1em;
color:#222;line-height:1.4}
h1{font-size:1.6em;margin-bottom:.2em}h2{border-bottom:1px solid #ccc;padding-bottom:.2em;margin-top:1.8em}
table{border-collapse:collapse;margin:.6em 0;font-size:.92em}td,th{border:1px solid #ddd;padding:.25em .6em;
text-align:left;vertical-align:top}th{background:#f3f3f3}td.num{text-align:right;font-variant-numeric:tabular-nums}
img{max-width:100%;border:1px solid #eee;margin:.4em 0}.note{color:#666;font-style:italic}
.status-completed{color:#17702b}.status-interrupted{color:#a66300}.status-unstable,.status-running{color:#b00020}
.grid{display:flex;flex-wrap:wrap;gap:1.5em;align-items:flex-start}.grid table{margin-top:0}
code{background:#f5f5f5;padding:0 .2em}
"""


def _fmt(v) -> str:
    if v is None:
        return "–"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, (int, np.integer)):
        return f"{int(v):,}"
    if isinstance(v, (float, np.floating)):
        v = float(v)
        if not math.isfinite(v):
            return "–"
        if v == 0:
            return "0"
        return f"{v:.4g}" if 1e-3 <= abs(v) < 1e6 else f"{v:.3e}"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_fmt(x) for x in v) + "]"
    return str(v)


def _table(rows, header=None) -> str:
    out = ["<table>"]
    if header:
        out.append("<tr>" + "".join(f"<th>{html.escape(str(h))}</th>" for h in header) + "</tr>")
    for r in rows:
        cells = []
        for k, c in enumerate(r):
            num = isinstance(c, (int, float, np.number)) and not isinstance(c, bool)
            cells.append(f"<td class='num'>{html.escape(_fmt(c))}</td>" if num and k else
                         f"<td>{html.escape(_fmt(c))}</td>")
        out.append("<tr>" + "".join(cells) + "</tr>")
    out.append("</table>")
    return "\n".join(out)


def _kv(d: dict, keys=None, units: dict | None = None) -> str:
    units = units or {}
    keys = keys or list(d)
    rows = [(f"{k} [{units[k]}]" if k in units else k, d[k]) for k in keys if k in d and not isinstance(d[k], dict)]
    return _table(rows) if rows else ""


def _note(text: str) -> str:
    return f"<p class='note'>{html.escape(text)}</p>"


class _Figures:
    """Writes PNGs into the report folder and returns the <img> tag (file link or embedded)."""

    def __init__(self, folder: Path, embed: bool):
        self.folder, self.embed = folder, embed
        self.written: list[Path] = []

    def img(self, name: str, draw, alt: str) -> str:
        path = draw(self.folder / name)
        self.written.append(path)
        if self.embed:
            src = "data:image/png;base64," + base64.b64encode(path.read_bytes()).decode("ascii")
        else:
            src = html.escape(path.name)
        return f"<img src='{src}' alt='{html.escape(alt)}'>"


def _section(title: str, body) -> str:
    """A section whose builder may fail: the report then says so instead of stopping."""
    try:
        content = body()
    except Exception as exc:  # noqa: BLE001
        from ..io.plots import NoData

        if isinstance(exc, NoData):
            content = _note(str(exc))
        else:
            content = _note(f"this section could not be made: {type(exc).__name__}: {exc}") + \
                f"<!-- {html.escape(traceback.format_exc())} -->"
    anchor = title.lower().replace(" ", "-").replace("&", "and")
    return f"<h2 id='{anchor}'>{html.escape(title)}</h2>\n{content}"


# ---------------------------------------------------------------------------------- sections


def _run_section(run: RunDir) -> str:
    s, p = run.summary, run.provenance
    status = s.get("status", "unknown")
    rows = [("status", status), ("message", s.get("message") or None), ("simulated time [s]", s.get("time")),
            ("steps", s.get("steps")), ("dt [s]", s.get("dt")), ("frames", s.get("frames")),
            ("broken bonds", s.get("broken_bond_count")), ("first bond break [s]", s.get("first_bond_break_time")),
            ("load at first break [N]", s.get("load_at_first_break")), ("restarted at step", s.get("restarted_at_step"))]
    prov = [("code version", p.get("code_version") or s.get("code_version")), ("git commit", p.get("git_commit")),
            ("device", p.get("device") or s.get("device")), ("device name", p.get("device_name")),
            ("host", p.get("hostname")), ("started (UTC)", p.get("start_time")), ("python", p.get("python")),
            ("restarted from", p.get("restarted_from"))]
    prov += [(f"{k} version", v) for k, v in (p.get("versions") or {}).items() if v]
    body = "<div class='grid'>" + _table([r for r in rows if r[1] is not None], ["run", ""]) + \
        _table([r for r in prov if r[1] is not None], ["provenance", ""]) + "</div>"
    if not p:
        body += _note("no provenance.json in this run (written by rmib ≥ 0.1 with issue 5)")
    return body


def _case_section(run: RunDir) -> str:
    c, s = run.case, run.summary
    if not c:
        return _note("no case.json in this run")
    params = []
    for sec, keys in (("ice", ["thickness", "density", "youngs_modulus", "poisson_ratio", "flexural_strength",
                               "tensile_strength", "snow_thickness", "initial_velocity"]),
                      ("water", ["enabled", "density", "level", "heave_damping_ratio", "current", "form_drag",
                                 "latitude_deg", "turning_angle_deg"]),
                      ("wind", ["velocity", "drag", "form_drag"]),
                      ("mesh", ["width", "height", "spacing", "lloyd_iterations", "min_angle"]),
                      ("bond", ["model", "damping_ratio", "bending_damping_ratio", "breakable"]),
                      ("run", ["duration", "dt", "dt_safety", "output_interval", "mass_scale", "viscous_damping",
                               "checkpoint_interval"])):
        for k in keys:
            if k in (c.get(sec) or {}) and c[sec][k] is not None:
                params.append((f"{sec}.{k}", c[sec][k]))
    params.append(("loads ([[load]])", len(c.get("load", []))))
    params.append(("held regions ([[hold]])", len(c.get("hold", []))))
    for key in ("structure", "structures"):
        if key in c:
            params.append((f"{key}", len(c[key]) if isinstance(c[key], (list, dict)) else c[key]))
    body = f"<p><b>{html.escape(str(c.get('name', '')))}</b>: {html.escape(str(c.get('description', '')))}</p>"
    body += "<div class='grid'>" + _table(params, ["case parameter", "value"])
    mesh = s.get("mesh") or {}
    if mesh:
        body += _table([(k, mesh[k]) for k in ("node_count", "bond_count", "triangle_count", "area", "min_angle_deg",
                                               "edge_length_mean", "edge_length_min", "edge_length_max",
                                               "edge_length_std") if k in mesh], ["mesh", ""])
    ts, fac = s.get("time_step") or {}, s.get("factors") or {}
    extra = [(f"dt {k} [s]", v) for k, v in ts.items()] + [(k, v) for k, v in fac.items()]
    if extra:
        body += _table(extra, ["time step & calibration", ""])
    if s.get("strength_variation"):
        body += _table(list(s["strength_variation"].items()), ["strength variation", ""])
    if s.get("brine"):
        body += _table(list(s["brine"].items()), ["flexural strength from the brine", ""])
    if s.get("waves"):
        body += _table([tuple(line.split(": ", 1)) for line in describe_waves(s)], ["incident waves", ""])
    body += "</div>"
    if not mesh:
        body += _note("summary.json has no mesh statistics")
    return body


def _loads_section(run: RunDir, figs: _Figures) -> str:
    from ..io.plots import load_stats, plot_loads

    structures = run.summary.get("structures") or {}
    loads = run.loads()
    body = ""
    if not structures and not loads:
        body += _note("no structures in this run (no loads.csv / loads-<name>.csv, no 'structures' in "
                      "summary.json); the applied patch load follows")
    comps = ("fx", "fy", "fz", "mx", "my", "mz")
    for name in list(structures) + [n for n in loads if n not in structures]:
        v = structures.get(name) if isinstance(structures.get(name), dict) else {}
        st = load_stats(loads[name]) if name in loads else {}
        body += f"<p><b>{html.escape(name)}</b></p>"
        facts = [(k, x) for k, x in v.items() if not any(k.startswith(c + "_") for c in comps)
                 and not isinstance(x, dict)]
        facts += [(f"{k}.{q}", y) for k, x in v.items() if isinstance(x, dict)
                  and k not in ("motion", "panels", "extremes")
                  for q, y in x.items()]  # the breaking summary, one line each
        stats = sorted({k.split("_", 1)[1] for k in v if any(k.startswith(c + "_") for c in comps)},
                       key=lambda q: ("mean", "peak", "std", "step_peak").index(q)
                       if q in ("mean", "peak", "std", "step_peak") else 9)
        rows = []
        for c in comps:
            row = [c, "N m" if c.startswith("m") else "N"] + [v.get(f"{c}_{q}") for q in stats]
            if c in st:
                row += [st[c]["peak_time"]]
            elif st:
                row += [None]
            if any(x is not None for x in row[2:]):
                rows.append(row)
        header = ["component", "unit"] + [f"{q.replace('_', ' ')} (summary)" for q in stats] + \
            (["peak time [s] (load file)"] if st else [])
        if not stats and st:  # no summary statistics: compute them from the load file
            rows = [(c, "N m" if c.startswith("m") else "N", x["mean"], x["peak"], x["peak_time"]) for c, x in st.items()]
            header = ["component", "unit", "mean (whole run)", "peak", "peak time [s]"]
        body += "<div class='grid'>" + (_table(rows, header) if rows else "") + \
            (_table(facts, ["", ""]) if facts else "") + "</div>"
        motion = v.get("motion") or {}
        if motion:  # a structure that moves under its load: one row per moving axis
            keys = list(next(iter(motion.values())))
            body += _table([[axis, *(m.get(q) for q in keys)] for axis, m in motion.items()],
                           ["motion (axis)", *(q.replace("_", " ") for q in keys)])
    h = run.history
    if not loads and "load_fx" in h and len(h.get("time", [])):
        st = load_stats({"time": h["time"], "fx": h["load_fx"], "fy": h["load_fy"], "fz": h["load_fz"]})
        body += _table([(c, v["mean"], v["peak"], v["peak_time"]) for c, v in st.items()],
                       ["applied load", "mean [N]", "peak [N]", "peak time [s]"])
    body += figs.img("loads.png", lambda p: plot_loads(run, p), "load histories")
    return body


PANEL_KEYS = ("area", "pressure_mean", "pressure_peak", "pressure_step_peak", "force_peak", "loaded_fraction")


def _panels_section(run: RunDir, figs: _Figures) -> str:
    from ..analysis.panels import structure_panels
    from ..io.plots import plot_panels

    structures = structure_panels(run.summary)
    if not structures:
        return _note("no panels in this run (structure.panels)")
    body = ""
    for name, panels in structures.items():
        body += f"<p><b>{html.escape(name)}</b></p>"
        # The largest mean pressure of the longest exposure (the final summary's peak fits), where fitted.
        longest = [list((p.get("extremes") or {}).get("exposures", {}).values())[-1:] for p in panels.values()]
        hours = next((x[0]["duration_s"] for x in longest if x), None)
        rows = [[label, *(p.get(k) for k in PANEL_KEYS)]
                + ([" / ".join(f"{x[0][f]['most_probable']:.4g}" for f in ("weibull", "exponential_tail"))
                    if x else (p.get("extremes") or {}).get("note", "")] if hours else [])
                for (label, p), x in zip(panels.items(), longest)]
        body += _table(rows, ["panel", "area [m²]", "mean pressure [Pa]", "peak interval pressure [Pa]",
                              "peak step pressure [Pa]", "peak force [N]", "loaded fraction"]
                       + ([f"most probable largest pressure of {hours:g} s, Weibull / exponential tail [Pa]"]
                          if hours else []))
    return body + figs.img("panels.png", lambda p: plot_panels(run, p), "panel pressures and pressure against area")


def _extremes_section(run: RunDir, figs: _Figures) -> str:
    from ..analysis.extremes import FITS
    from ..io.plots import plot_extremes

    extremes = run.extremes()
    if not extremes:
        return _note("no structures in this run (no loads.csv / loads-<name>.csv)")
    body, fitted = "", False
    for name, e in extremes.items():
        body += f"<p><b>{html.escape(name)}</b>: {e['peak_count']} breaking peaks of the horizontal load in " \
                f"{e['window_s']:.4g} s, the largest {e['observed_largest'] or 0:.4g} N</p>"
        if "weibull" not in e:
            body += _note(e.get("note", "no fit"))
            continue
        fitted = True
        body += _table([[f.replace("_", " "), ", ".join(f"{k} {v:.4g}" for k, v in e[f].items()
                                                       if k not in ("largest_in_run", "anderson_darling_p")),
                         e[f].get("anderson_darling_p"), e[f]["largest_in_run"]] for f in FITS],
                       ["fit", "parameters [N]", "Anderson-Darling p", "characteristic largest of the run's peaks [N]"])
        body += _table([[x["duration_s"], x["peaks"], f.replace("_", " "), x[f]["most_probable"],
                         " – ".join(f"{v:.4g}" for v in x[f].get("most_probable_ci") or []), x[f]["p90"]]
                        for x in e["exposures"].values() for f in FITS],
                       ["exposure [s]", "peaks", "fit", "most probable largest [N]", "90 % interval [N]",
                        "largest not exceeded with 0.9 [N]"])
    if fitted:
        body += figs.img("extremes.png", lambda p: plot_extremes(run, p), "largest horizontal load against peaks")
    return body


def _crack_times(run: RunDir, n: int = 4) -> list[float]:
    frames = run.frames()
    times = np.array([t for t, _ in frames])
    h = run.history
    start = 0
    if "broken_bond_count" in h and len(h["broken_bond_count"]) == len(times):
        hit = np.nonzero(h["broken_bond_count"] > 0)[0]
        start = max(int(hit[0]) - 1, 0) if len(hit) else len(times) - 1
    idx = np.unique(np.linspace(start, len(times) - 1, n).round().astype(int))
    return [float(times[i]) for i in idx]


def _cracks_section(run: RunDir, figs: _Figures, times) -> str:
    from ..io.plots import NoData, plot_crack_map

    if not run.frames():
        raise NoData("no particle frames in this run (particles.pvd missing), so no crack map")
    t = times or _crack_times(run)
    body = _note("Top view of the ice at its reference (undeformed) positions; intact bonds light grey, broken "
                 "bonds coloured by the time they broke; structures in blue at their position at that time "
                 "(water-line contour), or dashed at their initial position when only the case file knows them.")
    return body + figs.img("crack_map.png", lambda p: plot_crack_map(run, p, times=t), "crack maps")


def _pieces_section(run: RunDir, figs: _Figures) -> str:
    from ..io.plots import plot_pieces

    s = run.summary
    body = ""
    for key in ("cracks", "pieces", "wave_break_up"):
        v = s.get(key)
        if isinstance(v, dict):
            scalars = [(k, x) for k, x in v.items() if not isinstance(x, (dict, list)) or
                       (isinstance(x, list) and len(x) <= 6 and not any(isinstance(e, dict) for e in x))]
            body += "<div class='grid'>" + _table(scalars, [f"summary.json {key}", ""])
            for k, x in v.items():  # lists of records (e.g. one per crack) as their own table
                if isinstance(x, list) and x and all(isinstance(e, dict) for e in x):
                    cols = list(dict.fromkeys(c for e in x for c in e))
                    body += _table([[e.get(c) for c in cols] for e in x[:50]], [f"{k}: {c}" if i == 0 else c
                                                                                 for i, c in enumerate(cols)])
            body += "</div>"
        elif v is not None:
            body += _table([(key, v)])
    if not run.frames():
        return body + _note("no particle frames: piece sizes cannot be computed")
    p = run.pieces(-1)
    sizes = p["particles"]
    rows = [("pieces, the parent sheet (in broken ice: every floe's parent) included (last frame)", p["count"]),
            ("largest [particles]", int(sizes[0])),
            ("median [particles]", float(np.median(sizes))), ("single-particle pieces", int(np.sum(sizes == 1)))]
    if "area" in p:
        a = p["area"]
        rows += [("largest [m²]", float(a[0])), ("total [m²]", float(a.sum())),
                 ("largest share of area", float(a[0] / a.sum()) if a.sum() > 0 else None)]
    body += _table(rows, ["broken pieces (connected components of intact bonds)", ""])
    if p["count"] <= 1:
        return body + _note("the sheet is still one piece at the last frame")
    return body + figs.img("pieces.png", lambda q: plot_pieces(run, q, p), "piece size distribution")


DYNAMIC_KEYS = ("dynamic_bond_max_fraction", "rebuild_count", "rebuild_wall_fraction")


def _dynamic_section(run: RunDir, figs: _Figures) -> str:
    from ..io.plots import plot_dynamic

    s = run.summary
    keys = [k for k in s if k in DYNAMIC_KEYS or k.startswith(("dynamic_", "rebuild_", "repair_", "flip_", "contact_",
                                                                 "candidate_"))]
    body = _kv(s, keys) if keys else ""
    if not run.dynamic:
        return body + _note("no dynamic bonds in this run (no dynamic.csv)")
    return body + figs.img("dynamic.png", lambda p: plot_dynamic(run, p), "dynamic bonds")


def _energy_section(run: RunDir, figs: _Figures) -> str:
    from ..io.plots import ENERGY_KEYS, plot_energy

    h = run.history
    keys = [k for k in ENERGY_KEYS if k in h]
    body = ""
    if keys and len(h["time"]):
        rows = [(k.replace("_", " ") + " [J]", float(h[k][-1]), float(np.nanmax(h[k]))) for k in keys]
        body += _table(rows, ["energy", "last frame", "max"])
    if "dissipated_energy" not in h:
        body += _note("Dissipated energy is not recorded: it needs the work of the loads and the held regions, "
                      "which history.csv does not hold; kinetic + elastic (bonds: axial + bending) are shown.")
    return body + figs.img("energy.png", lambda p: plot_energy(run, p), "energy")


PERF_KEYS = ("wall_s", "wall_s_total", "setup_s", "steps", "steps_per_s", "particle_steps_per_s",
             "bond_updates_per_s", "particle_count", "bond_count", "device")


def _perf_section(run: RunDir) -> str:
    s = run.summary
    body = _kv(s, [k for k in PERF_KEYS if k in s])
    phases = s.get("phases") or s.get("phase_shares") or {k: v for k, v in s.items() if k.startswith("phase_")}
    if isinstance(phases, dict) and phases:
        total = sum(v for v in phases.values() if isinstance(v, (int, float)))
        body += _table([(k, v, v / total if total else None) for k, v in phases.items()
                        if isinstance(v, (int, float))], ["phase of the run loop", "wall [s]", "share"])
        body += _note("stepping includes the force kernels and the stability checks; output is frames, "
                      "history and summary; per-kernel shares are not recorded")
    else:
        body += _note("no per-phase timings recorded")
    if not body.strip():
        body = _note("summary.json has no performance figures")
    return body


def _files_section(run: RunDir, rel_root: str) -> str:
    names = ["run.pvd", "particles.pvd", "particles.vtkhdf.series", "structures.pvd", "summary.json", "case.json",
             "provenance.json", "history.csv", "loads.csv", "dynamic.csv", "crack_map.png"]
    names += sorted(p.name for p in run.path.glob("loads-*.csv")) + ["panels.csv"]
    names += sorted(p.name for p in run.path.glob("panels-*.csv"))
    found = [n for n in names if (run.path / n).exists()]
    ck = sorted((run.path / "checkpoints").glob("checkpoint_*.h5")) if (run.path / "checkpoints").is_dir() else []
    items = "".join(f"<li><a href='{html.escape(rel_root + n)}'>{html.escape(n)}</a></li>" for n in found)
    items += "".join(f"<li>checkpoint: <code>{html.escape(str(p.relative_to(run.path)))}</code> "
                     f"(continue with <code>rmib run --restart {html.escape(str(p))}</code>)</li>" for p in ck[-1:])
    return (f"<ul>{items}</ul>" + _note("Open run.pvd in ParaView for the whole run (particles and structures)."))


def build_report(run_dir, out_dir=None, embed: bool = False, crack_times=None) -> Path:
    """Write the report of `run_dir` into `out_dir` (default run_dir/report); returns index.html."""
    run = run_dir if isinstance(run_dir, RunDir) else RunDir(run_dir)
    out = Path(out_dir) if out_dir is not None else run.path / "report"
    out.mkdir(parents=True, exist_ok=True)
    figs = _Figures(out, embed)
    try:
        rel_root = Path(__import__("os").path.relpath(run.path, out)).as_posix() + "/"
    except ValueError:  # different drives (Windows)
        rel_root = run.path.resolve().as_uri() + "/"
    s = run.summary
    status = s.get("status", "unknown")
    title = f"rmib run report: {s.get('case', run.path.name)}"
    sections = [
        ("Run", lambda: _run_section(run)),
        ("Case & mesh", lambda: _case_section(run)),
        ("Loads", lambda: _loads_section(run, figs)),
        ("Panels", lambda: _panels_section(run, figs)),
        ("Extreme loads", lambda: _extremes_section(run, figs)),
        ("Crack map", lambda: _cracks_section(run, figs, crack_times)),
        ("Broken pieces", lambda: _pieces_section(run, figs)),
        ("Dynamic bonds", lambda: _dynamic_section(run, figs)),
        ("Energy", lambda: _energy_section(run, figs)),
        ("Performance", lambda: _perf_section(run)),
        ("Files", lambda: _files_section(run, rel_root)),
    ]
    toc = " · ".join(f"<a href='#{t.lower().replace(' ', '-').replace('&', 'and')}'>{html.escape(t)}</a>"
                     for t, _ in sections)
    body = "\n".join(_section(t, f) for t, f in sections)
    page = (f"<!DOCTYPE html>\n<html lang='en'><head><meta charset='utf-8'><title>{html.escape(title)}</title>"
            f"<style>{CSS}</style></head><body>\n<h1>{html.escape(title)}</h1>\n"
            f"<p>Run directory <code>{html.escape(str(run.path.resolve()))}</code> · status "
            f"<b class='status-{html.escape(status)}'>{html.escape(status)}</b></p>\n<p>{toc}</p>\n{body}\n"
            f"</body></html>\n")
    index = out / "index.html"
    write_text_atomic(index, page)
    return index
