"""PNG figures of a run directory (matplotlib, Agg backend, imported lazily).

Each `plot_*` reads what it needs through `RunDir`, writes one PNG and returns its path; one whose
data are absent raises `NoData` (the CLI turns it into a one-line message, the report into a note).
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np

from .results import RunDir

__all__ = ["NoData", "PLOTS", "plot_crack_map", "plot_dynamic", "plot_energy", "plot_extremes", "plot_loads",
           "plot_pieces"]

DPI = 110


class NoData(LookupError):
    """The run holds no data for this figure (message says which file or key is missing)."""


def _plt():
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def _run(run_dir) -> RunDir:
    return run_dir if isinstance(run_dir, RunDir) else RunDir(run_dir)


def _save(fig, out_png) -> Path:
    from .atomic import atomic_path

    out = Path(out_png)
    atomic_path(out, lambda tmp: fig.savefig(tmp, dpi=DPI, format="png"), suffix=".png")
    _plt().close(fig)
    return out


# ---------------------------------------------------------------------------------- crack map


def structure_footprints(case: dict) -> list[tuple[str, str, tuple]]:
    """Top-view outlines of the structures of case.json at their initial position: [(name, 'circle',
    (cx, cy, r)) or (name, 'polygon', (xy,))]. A sphere is drawn by its water-line circle (its full
    radius when it does not reach the water line), a cylinder or a cone by its water-line circle, a plane
    by the projection of its rectangle; entries with a 'footprint'/'polygon' are drawn as given; unknown
    kinds are skipped."""
    items = case.get("structure", case.get("structures", []))
    if isinstance(items, dict):
        items = [items]
    level = float((case.get("water") or {}).get("level", 0.0))
    out = []
    for k, s in enumerate(items or []):
        if not isinstance(s, dict):
            continue
        name = str(s.get("name") or f"{s.get('kind', 'structure')} {k}")
        c = s.get("center")
        poly = s.get("footprint") or s.get("polygon")
        kind = s.get("kind", "sphere" if s.get("radius") is not None else None)
        if poly is not None:
            out.append((name, "polygon", (np.asarray(poly, float)[:, :2],)))
        elif c is None:
            continue
        elif kind == "sphere" and s.get("radius") is not None:
            r = float(s["radius"])
            cz = s.get("center_z")
            cz = level + r - 0.5 if cz is None else float(cz)
            dz = level - cz
            rw = np.sqrt(r * r - dz * dz) if abs(dz) < r else r
            out.append((name, "circle", (float(c[0]), float(c[1]), float(rw))))
        elif kind in ("cylinder", "cone"):
            out.append((name, "circle", (float(c[0]), float(c[1]), float(s.get("radius", 25.0)))))
        elif kind == "plane":
            h = np.radians(float(s.get("heading_deg", 0.0)))
            d, p = np.array([np.cos(h), np.sin(h)]), np.array([-np.sin(h), np.cos(h)])
            cs = np.cos(np.radians(float(s.get("slope_deg", 45.0))))
            fwd, back = float(s.get("length_below", 4.0)) * cs, float(s.get("length_above", 6.0)) * cs
            w = 0.5 * float(s.get("width", 20.0))
            c2 = np.asarray(c, float)[:2]
            xy = np.array([c2 + a * d + b * p for a, b in ((fwd, -w), (fwd, w), (-back, w), (-back, -w))])
            out.append((name, "polygon", (xy,)))
    return out


def waterline_segments(points: np.ndarray, triangles: np.ndarray, level: float) -> np.ndarray:
    """Top-view segments (m, 2, 2) where a triangulated surface crosses the plane z = level."""
    from ..sim.surfaces import section

    return section(points, triangles, level)[:, :, :2]


def _draw_structures(ax, run: RunDir, time: float | None) -> bool:
    from matplotlib.collections import PolyCollection
    from matplotlib.patches import Circle, Polygon

    surf = None
    try:
        surf = run.structure_frame(time)
    except Exception:  # noqa: BLE001 - a broken structures file must not stop the crack map
        surf = None
    if surf is not None and len(surf["triangles"]):
        from matplotlib.collections import LineCollection

        tri = np.asarray(surf["triangles"], np.int64)
        pts = np.asarray(surf["points"], float)
        # the water-line contour (where the structure meets the ice); a surface that does not reach
        # the water line is drawn as its faint top view
        level = float((run.case.get("water") or {}).get("level", 0.0))
        seg = waterline_segments(pts, tri, level)
        if len(seg):
            ax.add_collection(LineCollection(seg, colors="tab:blue", linewidths=2.0, zorder=3))
        else:
            ax.add_collection(PolyCollection(pts[:, :2][tri], facecolor="tab:blue", edgecolor="none", alpha=0.15,
                                             zorder=0))
        return True
    drawn = False
    for name, kind, geo in structure_footprints(run.case):
        # Initial position (dashed): the case file does not say where a moving structure is later.
        if kind == "circle":
            ax.add_patch(Circle(geo[:2], geo[2], fill=False, ec="tab:blue", lw=1.5, ls="--", zorder=3))
        else:
            ax.add_patch(Polygon(geo[0], closed=True, fill=False, ec="tab:blue", lw=1.5, ls="--", zorder=3))
        drawn = True
    return drawn


def plot_crack_map(run_dir, out_png, times=None, ncols: int | None = None, deformed: bool = False,
                   zoom: float | None = None) -> Path:
    """Top view of the sheet at the frames nearest to `times` (None: the last frame): intact bonds
    light grey (with [ice.strength_variation]: shaded by their strength factor, weaker darker),
    broken/released bonds coloured by break time, structures' footprints in blue.
    Bonds are drawn at their reference positions (a crack map), or displaced with `deformed`.
    zoom: show only the broken region with this margin [m] (large fields)."""
    from matplotlib.collections import LineCollection
    from matplotlib.colors import ListedColormap, Normalize

    plt = _plt()
    run = _run(run_dir)
    frames = run.frames()
    if not frames:
        raise NoData(f"'{run.path}' has no particle frames (particles.pvd missing)")
    if times is None:
        idx = [len(frames) - 1]
    else:
        times = [times] if np.isscalar(times) else list(times)
        idx = sorted(set(run.frame_index(float(t)) for t in times))
    data = [run.frame(i) for i in idx]
    tmax = max(float(run.summary.get("time", 0.0)) or 0.0, max(f["time"] for f in data), 1e-12)
    norm = Normalize(0.0, tmax)
    cmap = plt.get_cmap("plasma")
    strength = [np.asarray(f["bond_data"]["strength_factor"], float) for f in data
                if "strength_factor" in f["bond_data"]]
    # Weak ice darker, in greys light enough for the cracks' colours to stand out.
    shade = ListedColormap(plt.get_cmap("Greys")(np.linspace(0.6, 0.1, 256)))
    strength_norm = Normalize(min(a.min() for a in strength), max(a.max() for a in strength)) if strength else None
    n = len(data)
    nc = min(ncols or (2 if n == 4 else 3), n)
    nr = -(-n // nc)
    fig, axes = plt.subplots(nr, nc, figsize=(5.2 * nc + 0.8, 5.0 * nr), squeeze=False, constrained_layout=True)
    for ax in axes.ravel()[n:]:
        ax.set_visible(False)
    for ax, f in zip(axes.ravel(), data):
        xy = f["points"][:, :2]
        if not deformed and "displacement" in f["point_data"]:
            xy = xy - np.asarray(f["point_data"]["displacement"])[:, :2]
        bonds = np.asarray(f["bonds"], np.int64)
        state = np.asarray(f["bond_data"].get("bond_state", np.zeros(len(bonds))))
        bt = np.asarray(f["bond_data"].get("break_time", np.full(len(bonds), -1.0)), float)
        seg = xy[bonds]
        intact = state == 0
        f_b = f["bond_data"].get("strength_factor")
        grey = "0.82" if f_b is None else shade(strength_norm(np.asarray(f_b, float)[intact]))
        ax.add_collection(LineCollection(seg[intact], colors=grey, linewidths=0.5, zorder=1))
        if (~intact).any():
            ax.add_collection(LineCollection(seg[~intact], colors=cmap(norm(np.maximum(bt[~intact], 0.0))),
                                             linewidths=1.6, zorder=2))
        _draw_structures(ax, run, f["time"])
        ax.set_aspect("equal")
        ax.autoscale_view()
        if zoom is not None and (~intact).any():
            lo, hi = seg[~intact].reshape(-1, 2).min(axis=0) - zoom, seg[~intact].reshape(-1, 2).max(axis=0) + zoom
            ax.set_xlim(lo[0], hi[0])
            ax.set_ylim(lo[1], hi[1])
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.set_title(f"t = {f['time']:.3g} s: {int((~intact).sum())} of {len(bonds)} bonds broken", fontsize=10)
    sm = plt.cm.ScalarMappable(norm=norm, cmap=cmap)
    fig.colorbar(sm, ax=axes.ravel().tolist(), shrink=0.8, label="break time [s]")
    if strength_norm is not None:
        fig.colorbar(plt.cm.ScalarMappable(norm=strength_norm, cmap=shade), ax=axes.ravel().tolist(), shrink=0.8,
                     label="strength factor (intact bonds)")
    where = "deformed" if deformed else "reference positions"
    fig.suptitle(f"Crack map: {run.summary.get('case', run.path.name)} ({where})")
    return _save(fig, out_png)


# ---------------------------------------------------------------------------------- loads


COMPONENTS = (("fx", "fy", "fz"), ("mx", "my", "mz"))
MOTION = tuple(tuple(f"{q}_{a}" for a in ("along", "across", "vertical")) for q in ("displacement", "velocity")) + (
    ("yaw_deg",), ("yaw_rate_deg_per_s",))
"loads.csv columns of a structure that moves under its load (and turns), plotted under its loads."
PANEL = {"fx": ("force [kN]", 1e-3), "mx": ("moment [kN m]", 1e-3), "displacement_along": ("displacement [m]", 1.0),
         "velocity_along": ("velocity [m/s]", 1.0), "yaw_deg": ("yaw [deg]", 1.0),
         "yaw_rate_deg_per_s": ("yaw rate [deg/s]", 1.0)}
"Axis label and scale of each panel, by its first column."


def load_stats(cols: dict[str, np.ndarray]) -> dict[str, dict[str, float]]:
    """{component: {'mean', 'peak' (largest |value|, signed), 'peak_time'}} of a loads table."""
    t = cols.get("time")
    out = {}
    for comp in (*COMPONENTS[0], *COMPONENTS[1]):
        v = cols.get(comp)
        if v is None or not len(v) or not np.isfinite(v).any():
            continue
        k = int(np.nanargmax(np.abs(v)))
        out[comp] = {"mean": float(np.nanmean(v)), "peak": float(v[k]),
                     "peak_time": float(t[k]) if t is not None else float("nan")}
    return out


def plot_loads(run_dir, out_png) -> Path:
    """Force and moment histories of every structure (loads.csv / loads-<name>.csv), and the displacement and
    velocity of one that moves under its load; without structures, the applied patch load of history.csv."""
    plt = _plt()
    run = _run(run_dir)
    loads = run.loads()
    if not loads:
        h = run.history
        if "load_fx" not in h or not len(h["time"]):
            raise NoData(f"'{run.path}' has no loads.csv / loads-<name>.csv and no applied load in history.csv")
        loads = {"applied patch load": {"time": h["time"], "fx": h["load_fx"], "fy": h["load_fy"], "fz": h["load_fz"]}}
    rows = [(name, group) for name in loads for group in COMPONENTS + MOTION
            if any(c in loads[name] for c in group)]
    fig, axes = plt.subplots(len(rows), 1, figsize=(8.5, 2.8 * len(rows)), squeeze=False, constrained_layout=True)
    for ax, (name, group) in zip(axes[:, 0], rows):
        cols = loads[name]
        t = cols.get("time", np.arange(len(next(iter(cols.values())))))
        label, scale = PANEL[group[0]]
        for c in group:
            # a moving structure's columns: only the axes that move (the others stay 0)
            if c in cols and (group in COMPONENTS or np.any(cols[c] != 0.0)):
                ax.plot(t, cols[c] * scale, label=c, lw=1.2)
        ax.set_ylabel(label)
        ax.set_title(name)
        ax.grid(alpha=0.3)
        ax.legend(loc="best", fontsize=8)
    axes[-1, 0].set_xlabel("time [s]")
    return _save(fig, out_png)


# ---------------------------------------------------------------------------------- pieces


def plot_pieces(run_dir, out_png, pieces: dict | None = None) -> Path:
    """Size distribution of the broken pieces of the last frame (connected components of intact bonds)."""
    plt = _plt()
    run = _run(run_dir)
    p = pieces or run.pieces(-1)
    area = p.get("area")
    sizes = np.asarray(area if area is not None else p["particles"], float)
    label = "piece area [m²]" if area is not None else "piece size [particles]"
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 3.8), constrained_layout=True)
    if len(sizes) > 1 and sizes.max() > sizes.min():
        bins = np.geomspace(max(sizes.min(), 1e-9), sizes.max(), min(30, len(sizes) + 1))
        a1.hist(sizes, bins=bins, color="tab:blue", edgecolor="white")
        a1.set_xscale("log")
    else:
        a1.hist(sizes, bins=5, color="tab:blue", edgecolor="white")
    a1.set_xlabel(label)
    a1.set_ylabel("number of pieces")
    a1.set_title(f"{p['count']} piece(s)")
    s = np.sort(sizes)[::-1]
    a2.loglog(np.arange(1, len(s) + 1), s, "o-", ms=3)
    a2.set_xlabel("rank")
    a2.set_ylabel(label)
    a2.set_title("pieces by size")
    a2.grid(alpha=0.3, which="both")
    return _save(fig, out_png)


# ---------------------------------------------------------------------------------- dynamic bonds


def plot_dynamic(run_dir, out_png) -> Path:
    """Every column of dynamic.csv against time (dynamic-bond counts, rebuilds, ...)."""
    plt = _plt()
    run = _run(run_dir)
    d = run.dynamic
    if not d:
        raise NoData(f"'{run.path}' has no dynamic.csv (no dynamic bonds in this run)")
    tkey = "time" if "time" in d else next(iter(d))
    cols = [k for k in d if k != tkey and np.isfinite(d[k]).any()]
    if not cols:
        raise NoData(f"'{run.path}/dynamic.csv' has no numeric columns besides {tkey}")
    fig, axes = plt.subplots(len(cols), 1, figsize=(8.5, 2.0 * len(cols) + 0.6), squeeze=False, sharex=True,
                             constrained_layout=True)
    for ax, k in zip(axes[:, 0], cols):
        ax.plot(d[tkey], d[k], lw=1.2)
        ax.set_ylabel(k, fontsize=8)
        ax.grid(alpha=0.3)
    axes[-1, 0].set_xlabel(f"{tkey} [s]" if tkey == "time" else tkey)
    return _save(fig, out_png)


# ---------------------------------------------------------------------------------- energy


ENERGY_KEYS = ("kinetic_energy", "elastic_energy", "dissipated_energy", "external_work")


def plot_energy(run_dir, out_png) -> Path:
    """Energy histories of history.csv (kinetic, elastic and, when recorded, dissipated / external work)."""
    plt = _plt()
    run = _run(run_dir)
    h = run.history
    keys = [k for k in ENERGY_KEYS if k in h]
    if "time" not in h or not keys:
        raise NoData(f"'{run.path}' has no energy columns in history.csv")
    fig, ax = plt.subplots(figsize=(8.5, 3.8), constrained_layout=True)
    for k in keys:
        ax.plot(h["time"], h[k], lw=1.3, label=k.replace("_", " "))
    if "kinetic_energy" in h and "elastic_energy" in h:
        ax.plot(h["time"], h["kinetic_energy"] + h["elastic_energy"], "k--", lw=1, label="kinetic + elastic")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("energy [J]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return _save(fig, out_png)


# ---------------------------------------------------------------------------------- panels


def plot_panels(run_dir, out_png, summary: dict | None = None) -> Path:
    """Per structure with panels: their mean-pressure histories (panels.csv / panels-<name>.csv), and their peak
    pressures against their areas with the fit p = C A^e (rmib.analysis.panels.pressure_area). `summary`: the
    run's summary.json (default: read from the run)."""
    from ..analysis.panels import pressure_area, structure_panels

    plt = _plt()
    run = _run(run_dir)
    with_panels = structure_panels(summary or run.summary)
    if not with_panels:
        raise NoData(f"'{run.path}' has no panels (structure.panels) in its summary.json")
    grids = _panel_grids(run, with_panels)
    ncols = 3 if grids else 2
    fig, axes = plt.subplots(len(with_panels), ncols, figsize=(5.5 * ncols, 3.8 * len(with_panels)), squeeze=False,
                             constrained_layout=True)
    tables = run.panels()
    for row, (name, panels) in zip(axes, with_panels.items()):
        a1, a2 = row[:2]
        if grids:
            _draw_panel_grid(fig, row[2], name, panels, grids.get(name))
        if name not in tables:
            raise NoData(f"'{run.path}' has no panels.csv / panels-{name}.csv for structure '{name}'")
        cols = tables[name]
        # Many panels (a grid): the histories of the 8 with the highest peaks, so that they can be told apart.
        shown = sorted(panels, key=lambda q: -panels[q]["pressure_step_peak"])[:8] if len(panels) > 12 else panels
        for label in shown:
            a1.plot(cols["time"], cols[f"{label}_pressure"] / 1e6, lw=1.1, label=label)
        a1.set_xlabel("time [s]")
        a1.set_ylabel("mean pressure [MPa]")
        a1.set_title(f"{name}: panel pressures" + (f" (the {len(shown)} of {len(panels)} with the highest peaks)"
                                                  if len(shown) < len(panels) else ""))
        a1.grid(alpha=0.3)
        a1.legend(fontsize=7, ncol=2)
        area = np.array([p["area"] for p in panels.values()])
        for key, marker in (("pressure_peak", "s"), ("pressure_step_peak", "o")):  # open circles over the squares
            a2.loglog(area, [p[key] / 1e6 for p in panels.values()], marker, ls="none", mfc="none", ms=7,
                      label=key.replace("_", " "))
        fit = pressure_area(panels)
        if fit is not None:
            a = np.geomspace(area.min(), area.max(), 20)
            a2.loglog(a, fit["coefficient"] * a ** fit["exponent"] / 1e6, "k--", lw=1,
                      label=f"fit over all panels: p = {fit['coefficient'] / 1e6:.3g} A^{fit['exponent']:.2f} MPa")
        a2.set_xlabel("panel area [m²]")
        a2.set_ylabel("pressure [MPa]")
        a2.set_title(f"{name}: pressure against area")
        a2.grid(alpha=0.3, which="both")
        a2.legend(fontsize=7)
    return _save(fig, out_png)


def plot_extremes(run_dir, out_png, exposures=None, start_time: float | None = None) -> Path:
    """Per structure: the largest horizontal load against the number of breaking peaks, on a log axis: the
    run's peaks at their plotting positions (the i-th largest of N at (N + 1)/i peaks), each fit's
    characteristic largest (rmib.analysis.extremes) and, at each exposure, its most probable largest with its
    bootstrap interval. `exposures` [s] and `start_time` [s]: as RunDir.extremes."""
    from ..analysis.extremes import empirical_exceedance, frozen_fits, horizontal_load, largest_of
    from ..analysis.loads import load_cycles

    plt = _plt()
    run = _run(run_dir)
    extremes = {name: e for name, e in run.extremes(exposures, start_time).items() if "weibull" in e}
    if not extremes:
        raise NoData(f"'{run.path}' has no structure with enough breaking peaks to fit (loads.csv)")
    loads = run.loads()
    fig, axes = plt.subplots(1, len(extremes), figsize=(6.5 * len(extremes), 4.5), squeeze=False,
                             constrained_layout=True)
    for ax, (name, e) in zip(axes[0], extremes.items()):
        cols = loads[name]
        t, h = horizontal_load(cols["time"], cols["fx"], cols["fy"], cols["fz"], start_time)
        peaks = np.asarray(load_cycles(t, h, e["prominence"])["peak_values"])
        x, exceed = empirical_exceedance(peaks)
        ax.semilogx(1.0 / exceed, x / 1e3, "ko", mfc="none", ms=5, label=f"run: {len(peaks)} peaks")
        most = max([len(peaks)] + [v["peaks"] for v in e["exposures"].values()]) * 1.5
        n = np.geomspace((len(peaks) + 1) / len(peaks), most, 60)  # from the smallest plotting position
        for (fit, (dist, share)), colour in zip(frozen_fits(e).items(), ("C0", "C3")):
            curve = [largest_of(dist, k * share) for k in n]
            p = e[fit].get("anderson_darling_p")
            ax.semilogx(n, [np.nan if c is None else c / 1e3 for c in curve], color=colour, lw=1.3,
                        label=fit.replace("_", " ") + (f" (Anderson-Darling p {p:.2f})" if p is not None else ""))
            for v in e["exposures"].values():
                q = v[fit]
                if q.get("most_probable_ci"):
                    lo, hi = q["most_probable_ci"]
                    ax.errorbar(v["peaks"], q["most_probable"] / 1e3, yerr=[[(q["most_probable"] - lo) / 1e3],
                                [(hi - q["most_probable"]) / 1e3]], fmt="s", color=colour, capsize=4, ms=5)
        for v in e["exposures"].values():
            ax.axvline(v["peaks"], color="0.6", lw=0.8, ls=":")
            ax.annotate(f"{v['duration_s']:g} s", (v["peaks"], ax.get_ylim()[0]), fontsize=7, color="0.4",
                        rotation=90, va="bottom", ha="right")
        ax.set_xlabel("number of breaking peaks (the largest of so many)")
        ax.set_ylabel("horizontal load [kN]")
        ax.set_title(f"{name}: largest horizontal load" + (f" (peaks from {start_time:g} s)" if start_time else ""))
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=7, loc="upper left")
    return _save(fig, out_png)


def _panel_grids(run: RunDir, with_panels: dict) -> dict:
    """{structure: its [structure.panel_grid] (dict: name, lo, hi, counts)} from case.json, for those with one."""
    from types import SimpleNamespace

    from ..sim.structures import structure_names

    structures = (run.case or {}).get("structure") or []
    names = structure_names([SimpleNamespace(name=s.get("name"), kind=s.get("kind", "sphere")) for s in structures])
    return {n: s["panel_grid"] for n, s in zip(names, structures) if s.get("panel_grid") and n in with_panels}


def _draw_panel_grid(fig, ax, name: str, panels: dict, grid: dict | None) -> None:
    """The grid's peak step pressures as a map over its two finest axes (the largest over the third)."""
    if grid is None:
        ax.set_axis_off()
        return
    counts = grid["counts"]
    peak = np.full(counts, np.nan)
    for i in range(counts[0]):
        for j in range(counts[1]):
            for k in range(counts[2]):
                cell = panels.get(f"{grid['name']}_{i}_{j}_{k}")
                if cell is not None:
                    peak[i, j, k] = cell["pressure_step_peak"] / 1e6
    keep = sorted(sorted(range(3), key=lambda a: -counts[a])[:2])  # the two axes of most cells, in x, y, z order
    drop = ({0, 1, 2} - set(keep)).pop()
    with warnings.catch_warnings():  # a column of cells all off the surface stays blank
        warnings.simplefilter("ignore", RuntimeWarning)
        shown = np.nanmax(peak, axis=drop)
    edges = [np.linspace(grid["lo"][a], grid["hi"][a], counts[a] + 1) for a in keep]
    mesh = ax.pcolormesh(edges[0], edges[1], shown.T, cmap="inferno", shading="flat")
    fig.colorbar(mesh, ax=ax, label="peak step pressure [MPa]")
    ax.set_xlabel(f"{'xyz'[keep[0]]} in the structure's frame [m]")
    ax.set_ylabel(f"{'xyz'[keep[1]]} [m]")
    ax.set_title(f"{name}: pressure map ({grid['name']})")


PLOTS = {"cracks": plot_crack_map, "loads": plot_loads, "dynamic": plot_dynamic, "energy": plot_energy,
         "pieces": plot_pieces, "panels": plot_panels, "extremes": plot_extremes}
