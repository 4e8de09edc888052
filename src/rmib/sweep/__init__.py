"""Parameter studies: sweep files expanded into runs, executed on Dask, gathered into one table.

    spec = load_sweep("study.toml")          # validate (SweepError: one line)
    runs = expand(spec)                      # combinations x mesh seeds, stable run ids
    outcome = run_sweep(spec, "runs/study")  # LocalCluster or scheduler=...; sweep.csv/.parquet, PNGs
"""

from .execute import SweepOutcome, execute_run, run_sweep
from .reference import InclinedPlaneLoad, iso_inclined_plane_load
from .spec import Run, SweepError, SweepSpec, expand, expand_values, load_sweep, parse_sweep, run_id, sweep_names
from .table import build_rows, flatten_summary, write_outputs

__all__ = ["InclinedPlaneLoad", "Run", "SweepError", "SweepOutcome", "SweepSpec", "build_rows", "execute_run",
           "expand", "expand_values", "flatten_summary", "iso_inclined_plane_load", "load_sweep", "parse_sweep",
           "run_id", "run_sweep", "sweep_names", "write_outputs"]
