"""Dynamic-bond statistics through a run (thesis Figures 7 and 9) and the missed-contact count.

`dynamic_bond_stats` gives one row of `dynamic.csv` (columns DYNAMIC_COLUMNS); `DynamicSeries` collects
rows and writes the CSV; `plot_dynamic_count` draws dynamic bonds against time (Figure 7a/9a) and
`plot_dynamic_map` a top view of where they are (Figure 7b). matplotlib is imported lazily.
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from ..sim.model import BOND_INTACT, Model, State
from .candidates import ContactCandidates, host_positions
from .delaunay import edge_keys, in_contact

DYNAMIC_COLUMNS = ("time", "dynamic_count", "in_range_count", "contact_count", "rebuild_count")
"Columns of dynamic.csv: time [s]; dynamic bonds at the last rebuild (all residual Delaunay edges), those within reach, candidate pairs in contact now (gap < 0); rebuilds so far."


def contact_count(model: Model, state: State, cand: ContactCandidates) -> int:
    """Candidate pairs in contact now (|x_j - x_i| < r_i + r_j)."""
    pairs = cand.pairs()
    if len(pairs) == 0:
        return 0
    return int(in_contact(pairs, host_positions(model, state), model.host["contact_radius"]).sum())


def dynamic_bond_stats(model: Model, state: State, cand: ContactCandidates, finder=None) -> dict:
    """Counts for one moment of a run, with fractions of the static bond count.

    dynamic_count / in_range_count come from the finder's last build (DelaunayFinder.last; other finders:
    the candidate count for both); contact_count is evaluated now. Also: rebuild_count, bytes_moved,
    rebuild_wall_s, check_count and the flip repair's repair_count, flip_count, repair_wall_s,
    fallback_count, fallback_reasons from cand.stats."""
    last = getattr(finder, "last", None) or {}
    m = cand.pair_count()
    dyn = int(last.get("dynamic_count", m))
    rng = int(last.get("in_range_count", m))
    con = contact_count(model, state, cand)
    nb = max(int(model.bond_count), 1)
    s = cand.stats
    return {
        "time": float(state.time), "dynamic_count": dyn, "in_range_count": rng, "contact_count": con,
        "candidate_count": m, "static_count": int(model.bond_count),
        "dynamic_fraction": dyn / nb, "in_range_fraction": rng / nb, "contact_fraction": con / nb,
        "rebuild_count": int(s["rebuild_count"]), "bytes_moved": int(s["bytes_moved"]),
        "rebuild_wall_s": float(s["rebuild_wall_s"]), "check_count": int(s["check_count"]),
        "repair_count": int(s.get("repair_count", 0)), "flip_count": int(s.get("flip_count", 0)),
        "repair_wall_s": float(s.get("repair_wall_s", 0.0)), "fallback_count": int(s.get("fallback_count", 0)),
        "fallback_reasons": dict(s.get("fallback_reasons", {})),
    }


def missed_contacts(model: Model, state: State, cand: ContactCandidates, return_pairs: bool = False):
    """Brute-force contacts (center distance < r_i + r_j, both active, not joined by an intact bond) that are
    in neither the static bonds nor the candidates. On the host, by a k-d tree (independent of every
    finder): for tests and checks (contact.check_missed)."""
    from scipy.spatial import cKDTree

    x = host_positions(model, state)
    r = np.asarray(model.host["contact_radius"], np.float64)
    active = state.particle_active.numpy() != 0
    n = model.particle_count
    touching = cKDTree(x).query_pairs(2.0 * float(r.max()), output_type="ndarray").astype(np.int64)
    if len(touching):
        touching.sort(axis=1)
        i, j = touching[:, 0], touching[:, 1]
        touching = touching[(np.linalg.norm(x[j] - x[i], axis=1) < r[i] + r[j]) & active[i] & active[j]]
    bonds = model.host["mesh"].bonds
    known = np.concatenate([edge_keys(bonds, n) if len(bonds) else np.zeros(0, np.int64),
                            edge_keys(cand.pairs(), n) if cand.pair_count() else np.zeros(0, np.int64)])
    missed = touching[~np.isin(edge_keys(touching, n), known)] if len(touching) else touching
    return (len(missed), missed) if return_pairs else len(missed)


def dynamic_bond_breakdown(model: Model, state: State, finder) -> dict:
    """What the Delaunay finder's dynamic bonds are, now: how many join particles of one intact piece
    (chords of the bent sheet: not contacts) and how many join different pieces, their lengths and gaps
    to contact (|x_j - x_i| - r_i - r_j) [m]. The thesis counts all of them (its 2-3 % of static bonds)."""
    from ..io.results import piece_sizes

    n = model.particle_count
    keys = np.asarray(getattr(finder, "_dynamic_keys", np.zeros(0, np.int64)), np.int64)
    i, j = keys // n, keys % n
    x = host_positions(model, state)
    r = np.asarray(model.host["contact_radius"], np.float64)
    length = np.linalg.norm(x[j] - x[i], axis=1)
    gap = length - r[i] - r[j]
    labels = piece_sizes(n, model.host["mesh"].bonds, state.bond_state.numpy() == BOND_INTACT)["labels"]
    same = labels[i] == labels[j]
    q = (lambda a: [float(v) for v in np.quantile(a, [0.0, 0.5, 0.9, 1.0])] if len(a) else [])
    nb = max(int(model.bond_count), 1)
    return {"time": float(state.time), "dynamic_count": int(len(keys)), "dynamic_fraction": len(keys) / nb,
            "same_piece_count": int(same.sum()), "other_piece_count": int((~same).sum()),
            "other_piece_fraction": float((~same).sum()) / nb,
            "length_quantiles_m": q(length), "gap_quantiles_m": q(gap),
            "other_piece_gap_quantiles_m": q(gap[~same])}


class DynamicSeries:
    """Rows of dynamic.csv collected through a run: `record(...)` then `write(path)`."""

    def __init__(self):
        self.rows: list[dict] = []

    def record(self, model: Model, state: State, cand: ContactCandidates, finder=None) -> dict:
        row = dynamic_bond_stats(model, state, cand, finder)
        self.rows.append(row)
        return row

    def write(self, path) -> Path:
        path = Path(path)
        with path.open("w", newline="") as f:
            w = csv.writer(f)
            w.writerow(DYNAMIC_COLUMNS)
            for row in self.rows:
                w.writerow([row[c] for c in DYNAMIC_COLUMNS])
        return path


def read_dynamic_csv(path) -> dict[str, np.ndarray]:
    with Path(path).open() as f:
        rows = list(csv.DictReader(f))
    return {c: np.array([float(r[c]) for r in rows]) for c in DYNAMIC_COLUMNS}


def plot_dynamic_count(csv_path, static_count: int | None = None, ax=None, out=None):
    """Dynamic bonds against time (thesis Figure 7a / 9a); with static_count a right axis in % of it."""
    import matplotlib

    if out is not None:
        matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    d = read_dynamic_csv(csv_path)
    fig = None
    if ax is None:
        fig, ax = plt.subplots(figsize=(7, 4))
    ax.plot(d["time"], d["dynamic_count"], label="dynamic bonds (all)")
    ax.plot(d["time"], d["in_range_count"], label="within contact reach")
    ax.plot(d["time"], d["contact_count"], label="in contact")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("count")
    ax.legend(loc="upper left")
    if static_count:
        sec = ax.secondary_yaxis("right", functions=(lambda c: 100.0 * c / static_count,
                                                     lambda p: p * static_count / 100.0))
        sec.set_ylabel("% of static bonds")
    ax.set_title("Dynamic bonds")
    if out is not None:
        (fig or ax.figure).savefig(out, dpi=120, bbox_inches="tight")
    return ax


def plot_dynamic_map(positions: np.ndarray, pairs: np.ndarray, static_bonds: np.ndarray | None = None,
                     bond_state: np.ndarray | None = None, ax=None, out=None):
    """Top view of where the dynamic bonds are (thesis Figure 7b): particles grey, pairs red; with
    static_bonds (and bond_state) the intact static bonds faint and broken ones black."""
    import matplotlib

    if out is not None:
        matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt
    from matplotlib.collections import LineCollection

    x = np.asarray(positions, float)
    fig = None
    if ax is None:
        fig, ax = plt.subplots(figsize=(7, 7))
    if static_bonds is not None and len(static_bonds):
        sb = np.asarray(static_bonds)
        intact = np.ones(len(sb), bool) if bond_state is None else np.asarray(bond_state) == BOND_INTACT
        ax.add_collection(LineCollection(x[sb[intact]][:, :, :2], colors="0.8", linewidths=0.3))
        if (~intact).any():
            ax.add_collection(LineCollection(x[sb[~intact]][:, :, :2], colors="k", linewidths=0.6))
    ax.scatter(x[:, 0], x[:, 1], s=1, c="0.5")
    if len(pairs):
        ax.add_collection(LineCollection(x[np.asarray(pairs)][:, :, :2], colors="r", linewidths=0.8))
    ax.set_aspect("equal")
    ax.autoscale()
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(f"Dynamic bonds ({len(pairs)})")
    if out is not None:
        (fig or ax.figure).savefig(out, dpi=120, bbox_inches="tight")
    return ax


__all__ = ["DYNAMIC_COLUMNS", "DynamicSeries", "dynamic_bond_breakdown", "contact_count", "dynamic_bond_stats", "missed_contacts",
           "plot_dynamic_count", "plot_dynamic_map", "read_dynamic_csv"]
