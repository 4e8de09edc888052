"""Read a run directory back as numpy arrays (for notebooks, `rmib plot` and `rmib report`).

    >>> run = RunDir("runs/latest")
    >>> run.history["time"], run.history["kinetic_energy"]      # dict of 1-D float arrays
    >>> run.loads()                                              # {structure: {"time": ..., "fx": ...}}
    >>> f = run.frame(-1)                                        # last frame: points, bonds, bond_data

Every reader returns an empty result when its file is absent, so callers degrade gracefully;
`RunDir(path)` itself raises `RunDirError` naming the missing file when `path` is no run directory.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np

__all__ = ["RunDir", "RunDirError", "read_csv_columns", "piece_sizes"]


class RunDirError(ValueError):
    """Not a run directory (the message names what is missing)."""


def read_csv_columns(path: str | Path) -> dict[str, np.ndarray]:
    """A CSV with a header row as {column: float array} (non-numeric cells become NaN)."""
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    if not rows:
        return {}
    header, body = rows[0], rows[1:]
    out = {}
    for k, name in enumerate(header):
        vals = []
        for r in body:
            try:
                vals.append(float(r[k]))
            except (ValueError, IndexError):
                vals.append(np.nan)
        out[name.strip()] = np.asarray(vals, dtype=np.float64)
    return out


def piece_sizes(n: int, bonds: np.ndarray, intact: np.ndarray, area: np.ndarray | None = None) -> dict:
    """Connected components of the intact-bond graph: {'count', 'particles' (sizes, largest first),
    'area' (m^2 per piece, when particle areas are known), 'labels' (piece id per particle)}."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    b = np.asarray(bonds, dtype=np.int64).reshape(-1, 2)[np.asarray(intact, bool)]
    g = coo_matrix((np.ones(len(b)), (b[:, 0], b[:, 1])), shape=(n, n))
    count, labels = connected_components(g, directed=False)
    sizes = np.bincount(labels, minlength=count)
    order = np.argsort(-sizes, kind="stable")
    out = {"count": int(count), "particles": sizes[order], "labels": labels}
    if area is not None:
        out["area"] = np.bincount(labels, weights=np.asarray(area, float), minlength=count)[order]
    return out


class RunDir:
    """One run directory written by `rmib run`."""

    REQUIRED = ("summary.json",)

    def __init__(self, path: str | Path):
        self.path = Path(path)
        if not self.path.is_dir():
            raise RunDirError(f"'{self.path}' is not a directory")
        for name in self.REQUIRED:
            if not (self.path / name).is_file():
                raise RunDirError(f"'{self.path}' is not an rmib run directory: {name} is missing "
                                  f"(write one with `rmib run --out {self.path}`)")
        self.summary: dict = json.loads((self.path / "summary.json").read_text())
        self.case: dict = self._json("case.json")
        self.provenance: dict = self._json("provenance.json") or self.summary.get("provenance") or {}

    def _json(self, name: str) -> dict:
        p = self.path / name
        return json.loads(p.read_text()) if p.is_file() else {}

    # --- time series ---------------------------------------------------------------------------

    @property
    def history(self) -> dict[str, np.ndarray]:
        p = self.path / "history.csv"
        return read_csv_columns(p) if p.is_file() else {}

    @property
    def dynamic(self) -> dict[str, np.ndarray]:
        p = self.path / "dynamic.csv"
        return read_csv_columns(p) if p.is_file() else {}

    def load_files(self, stem: str = "loads") -> dict[str, Path]:
        """{structure name: CSV}: ``loads.csv`` (one structure, named after summary.json's single
        structure or 'structure') and ``loads-<name>.csv`` (one per structure); stem 'panels': the panels'."""
        out = {}
        single = self.path / f"{stem}.csv"
        if single.is_file():
            names = list((self.summary.get("structures") or {}).keys())
            if stem == "panels":  # the single structure with panels among several
                from ..analysis.panels import structure_panels

                names = list(structure_panels(self.summary)) or names
            out[names[0] if len(names) == 1 else "structure"] = single
        for p in sorted(self.path.glob(f"{stem}-*.csv")):
            out[p.stem[len(stem) + 1:]] = p
        return out

    def loads(self) -> dict[str, dict[str, np.ndarray]]:
        """{structure: {'time', 'fx', 'fy', 'fz', 'mx', 'my', 'mz'}} (whatever columns the files hold)."""
        return {name: read_csv_columns(p) for name, p in self.load_files().items()}

    def panels(self) -> dict[str, dict[str, np.ndarray]]:
        """{structure: {'time', '<panel>_pressure', '<panel>_pressure_step_peak', '<panel>_fx', ...}} of the
        structures with panels (panels.csv / panels-<name>.csv)."""
        return {name: read_csv_columns(p) for name, p in self.load_files("panels").items()}

    def extremes(self, exposures=None, start_time: float | None = None) -> dict[str, dict]:
        """{structure: the extreme-value statistics of its horizontal load's breaking peaks}
        (rmib.analysis.extremes.horizontal_peak_statistics): summary.json's `extremes` where the run wrote
        them for these exposures, else computed from its loads file (a run from before session 33, other
        exposures [s], default the case's run.extreme_load_exposures, or peaks from `start_time` [s] on
        instead of the first contact)."""
        from ..analysis.extremes import horizontal_peak_statistics
        from ..config import Run

        if exposures is None:
            exposures = (self.case.get("run") or {}).get("extreme_load_exposures",
                                                         Run().extreme_load_exposures)
        structures = self.summary.get("structures") or {}
        out = {}
        for name, cols in self.loads().items():
            written = (structures.get(name) or {}).get("extremes")
            same = [e["duration_s"] for e in ((written or {}).get("exposures") or {}).values()] == list(exposures)
            if written and same and start_time is None:
                out[name] = written
            elif all(c in cols for c in ("time", "fx", "fy", "fz")):
                out[name] = horizontal_peak_statistics(cols["time"], cols["fx"], cols["fy"], cols["fz"], exposures,
                                                       start_time)
        return out

    # --- frames --------------------------------------------------------------------------------

    def frames(self, part: str = "particles") -> list[tuple[float, Path]]:
        """[(time, file)] of the particle (or 'structures') frames, from the .pvd or .vtkhdf.series."""
        from .vtk import read_pvd

        pvd = self.path / f"{part}.pvd"
        if pvd.is_file():
            return [(t, self.path / rel) for t, rel, _ in read_pvd(pvd)]
        series = self.path / f"{part}.vtkhdf.series"
        if series.is_file():
            data = json.loads(series.read_text())
            return [(float(f["time"]), self.path / f["name"]) for f in data.get("files", [])]
        return []

    def frame_index(self, time: float | None, part: str = "particles") -> int:
        """Index of the frame nearest to `time` (None: the last)."""
        frames = self.frames(part)
        if not frames:
            raise RunDirError(f"'{self.path}' has no {part} frames ({part}.pvd is missing or empty)")
        if time is None:
            return len(frames) - 1
        return int(np.argmin([abs(t - time) for t, _ in frames]))

    def frame(self, index: int = -1) -> dict:
        """Frame `index` as {'time', 'points', 'point_data', 'bonds', 'bond_data'}."""
        from .vtk import read_frame

        frames = self.frames()
        if not frames:
            raise RunDirError(f"'{self.path}' has no particle frames (particles.pvd is missing or empty)")
        t, path = frames[index]
        if not path.is_file():
            raise RunDirError(f"frame file '{path}' listed in the run's collection is missing")
        return {"time": t, **read_frame(path)}

    def structure_frame(self, time: float | None = None) -> dict | None:
        from .vtk import read_surface

        frames = self.frames("structures")
        if not frames:
            return None
        t, path = frames[self.frame_index(time, "structures")]
        return {"time": t, **read_surface(path)} if path.is_file() else None

    def pieces(self, index: int = -1) -> dict:
        """Broken pieces (connected components of intact bonds) of frame `index`."""
        f = self.frame(index)
        state = f["bond_data"].get("bond_state")
        intact = np.ones(len(f["bonds"]), bool) if state is None else np.asarray(state) == 0
        return piece_sizes(len(f["points"]), f["bonds"], intact, f["point_data"].get("area"))
