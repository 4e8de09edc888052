"""Command line: `rmib run | report | plot | compare | sweep | mesh | validate | keys | presets`. Bad input: one line on stderr, exit code 2."""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Optional

import typer

from .config import CaseError, load_case, preset_names

_DEFAULT_OUT = Path("runs/latest")

app = typer.Typer(add_completion=False, no_args_is_help=True, pretty_exceptions_enable=False, help="rmib: bonded-DEM sea ice simulator.")


@app.callback()
def _one_line_warnings() -> None:
    """Warnings (a time step above the bound, a structure that starts in the ice, ...) as one line each."""
    import warnings

    warnings.formatwarning = lambda message, category, *_, **__: f"rmib: warning: {message}\n"


def _fail(message: str, code: int = 2) -> None:
    typer.echo(f"rmib: error: {message}", err=True)
    raise typer.Exit(code)


@app.command()
def run(
    case: Optional[str] = typer.Argument(None, help="Preset name or TOML path (default: the 'default' preset)."),
    out: Path = typer.Option(_DEFAULT_OUT, "--out", help="Output directory (restart: the checkpoint's run)."),
    device: Optional[str] = typer.Option(None, "--device", help="cpu | cuda | cuda:N (default: CUDA if present)."),
    set_: list[str] = typer.Option([], "--set", help="Override a case key, e.g. --set ice.thickness=0.5."),
    no_progress: bool = typer.Option(False, "--no-progress", help="No progress bar."),
    quick: bool = typer.Option(False, "--quick", help="The case's short, coarse variant (demos, CI)."),
    restart: Optional[Path] = typer.Option(None, "--restart", help="Continue from a checkpoint file (or a run "
                                           "directory: its latest checkpoint); --set may change run.* keys and "
                                           "how contact candidates are found (contact.skin, ...)."),
):
    """Run a case and write summary.json, history.csv, loads.csv and particles.pvd into OUT.

    Exit codes: 0 completed, 2 bad input, 3 unstable, 130 interrupted (SIGINT/SIGTERM: the current
    chunk of steps is finished, then a checkpoint and the outputs so far are written)."""
    from .io.checkpoint import CheckpointError
    from .runner import run_case

    if restart is not None and case is not None:
        _fail("give either CASE or --restart (a restart takes its case from the checkpoint)")
    if restart is not None and out == _DEFAULT_OUT:
        out = _restart_out(restart)
    try:
        if restart is not None:
            summary = run_case(None, out, device=device, progress=not no_progress, restart=restart,
                               restart_overrides=set_)
        else:
            c = load_case(case, set_, quick=quick)
            summary = run_case(c, out, device=device, progress=not no_progress)
    except (CaseError, CheckpointError) as exc:
        _fail(str(exc))
    typer.echo(json.dumps({k: summary[k] for k in ("status", "particle_count", "bond_count", "steps", "dt", "wall_s",
                                                   "broken_bond_count")}, indent=1))
    if summary["status"] == "unstable":
        typer.echo(f"rmib: {summary['message']} (outputs so far kept in {out})", err=True)
        raise typer.Exit(3)
    if summary["status"] == "interrupted":
        last = (summary.get("checkpoints") or ["(none)"])[-1]
        typer.echo(f"rmib: interrupted at t = {summary['time']:.6g} s; continue with: rmib run --restart "
                   f"{out / last}", err=True)
        raise typer.Exit(130)


def _restart_out(restart: Path) -> Path:
    """Default output of a restart: the run directory the checkpoint belongs to."""
    from .io.checkpoint import CHECKPOINT_DIR

    p = Path(restart)
    if p.is_dir():
        return p.parent if p.name == CHECKPOINT_DIR else p
    return p.parent.parent if p.parent.name == CHECKPOINT_DIR else p.parent


@app.command()
def report(
    run_dir: Path = typer.Argument(..., help="A run directory written by `rmib run`."),
    out: Optional[Path] = typer.Option(None, "--out", help="Report folder (default RUN_DIR/report)."),
    embed: bool = typer.Option(False, "--embed", help="Embed the figures in the HTML (one portable file)."),
    times: Optional[str] = typer.Option(None, "--times", help="Crack-map times, comma-separated [s] "
                                        "(default: four frames spread over the run)."),
):
    """Write an HTML report (index.html + PNG figures) of a run directory."""
    from .io.results import RunDirError
    from .report import build_report

    try:
        t = [float(x) for x in times.split(",")] if times else None
    except ValueError:
        _fail(f"--times '{times}': expected comma-separated numbers, e.g. 1,5,10")
    try:
        path = build_report(run_dir, out, embed=embed, crack_times=t)
    except RunDirError as exc:
        _fail(str(exc))
    typer.echo(str(path))


@app.command()
def plot(
    run_dir: Path = typer.Argument(..., help="A run directory written by `rmib run`."),
    what: str = typer.Argument(..., help="loads | cracks | dynamic | energy | pieces | panels | extremes"),
    out: Optional[Path] = typer.Option(None, "--out", help="PNG path (default RUN_DIR/<what>.png)."),
    time_: Optional[list[float]] = typer.Option(None, "--time", help="Crack-map time(s) [s] (default: last frame); extremes: fit the peaks from this time on (default: the first contact)."),
    deformed: bool = typer.Option(False, "--deformed", help="Crack map at the current positions (broken ice: where the floes went)."),
):
    """Write one figure of a run directory as PNG."""
    from .io.plots import PLOTS, NoData
    from .io.results import RunDirError

    if what not in PLOTS:
        _fail(f"plot '{what}': allowed {' | '.join(PLOTS)}")
    target = out or Path(run_dir) / f"{what}.png"
    try:
        if what == "cracks":
            path = PLOTS[what](run_dir, target, times=time_ or None, deformed=deformed)
        elif what == "extremes":
            path = PLOTS[what](run_dir, target, start_time=time_[0] if time_ else None)
        else:
            path = PLOTS[what](run_dir, target)
    except (RunDirError, NoData) as exc:
        _fail(str(exc))
    typer.echo(str(path))


@app.command()
def mesh(
    case: Optional[str] = typer.Argument(None, help="Preset name or TOML path."),
    set_: list[str] = typer.Option([], "--set", help="Override a case key."),
    quick: bool = typer.Option(False, "--quick", help="The case's short, coarse variant."),
):
    """Mesh a case only and print the mesh statistics."""
    from .sim.builder import mesh_case

    try:
        m = mesh_case(load_case(case, set_, quick=quick))
    except CaseError as exc:
        _fail(str(exc))
    typer.echo(m.stats().format())


@app.command()
def validate(
    quick: bool = typer.Option(False, "--quick", help="Smaller specimens (CI size)."),
    json_path: Optional[Path] = typer.Option(None, "--json", help="Write the records to this JSON file."),
    set_: list[str] = typer.Option([], "--set", help="Override the specimens' ice/mesh keys."),
    device: Optional[str] = typer.Option(None, "--device", help="cpu | cuda."),
    only: Optional[str] = typer.Option(None, "--only", help="Comma-separated test ids, e.g. T1,T3b."),
):
    """Run the validation tests T1-T5d and print measured vs expected."""
    from .io import write_json_atomic
    from .validation import run_validation

    try:
        records = run_validation(quick=quick, overrides=set_, device=device,
                                 only=only.split(",") if only else None, echo=lambda s: typer.echo(s, err=True))
    except CaseError as exc:
        _fail(str(exc))
    _print_table("rmib validation", ["name", "measured", "expected", "unit", "rel_tol", "passed"],
                 [[r["name"], f"{r['measured']:.5g}", f"{r['expected']:.5g}", r["unit"], f"{r['rel_tol']:.3g}",
                   "yes" if r["passed"] else "NO"] for r in records])
    if json_path:
        write_json_atomic(json_path, records)
    if not all(r["passed"] for r in records):
        raise typer.Exit(1)


@app.command()
def sweep(
    sweep_file: str = typer.Argument(..., help="Sweep TOML path, or the name of a shipped sweep."),
    out: Optional[Path] = typer.Option(None, "--out", help="Output directory (default: runs/sweeps/NAME)."),
    scheduler: Optional[str] = typer.Option(None, "--scheduler", help="Dask scheduler address, e.g. "
                                            "tcp://host:8786 (default: start a local cluster)."),
    workers: int = typer.Option(2, "--workers", min=1, help="Local cluster: worker processes (1 thread each)."),
    gpu: bool = typer.Option(False, "--gpu", help="One GPU per run: request resources GPU=1, device cuda."),
    device: Optional[str] = typer.Option(None, "--device", help="Device of every run (default: cpu, cuda with --gpu)."),
    retry_failed: bool = typer.Option(False, "--retry-failed", help="Run again the runs recorded as unstable/error."),
    dry_run: bool = typer.Option(False, "--dry-run", help="List the runs and exit."),
    no_progress: bool = typer.Option(False, "--no-progress", help="No progress bar."),
    quick: bool = typer.Option(False, "--quick", help="Every run uses its case's short, coarse [quick] variant "
                               "(default output runs/sweeps/NAME-quick)."),
    set_: list[str] = typer.Option([], "--set", help="Fix a case key in every run (added to the file's [fixed]), "
                                   "e.g. --set run.duration=7.6."),
):
    """Run a parameter study on Dask; write OUT/sweep.csv, OUT/sweep.parquet, plots and OUT/runs/<id>/."""
    from .sweep import expand, load_sweep

    try:
        spec = load_sweep(sweep_file, quick=quick, overrides=set_)
        runs = expand(spec)
    except CaseError as exc:
        _fail(str(exc))
    if dry_run:
        for r in runs:
            what = ", ".join(f"{k}={v}" for k, v in r.params.items())
            typer.echo(f"{r.run_id}  seed {r.seed}  {what}" + (f"  INVALID: {r.error}" if r.error else ""))
        return
    try:
        import distributed  # noqa: F401
        import pyarrow  # noqa: F401
    except ImportError as exc:
        _fail(f"rmib sweep needs Dask and pyarrow ({exc.name} is missing): pip install 'rmib[sweep]'")
    from .sweep import run_sweep

    out = out or Path("runs") / "sweeps" / (f"{spec.name}-quick" if spec.file.quick else spec.name)
    try:
        outcome = run_sweep(spec, out, scheduler=scheduler, workers=workers, gpu=gpu, device=device,
                            retry_failed=retry_failed, progress=not no_progress)
    except (OSError, TimeoutError) as exc:
        _fail(f"--scheduler {scheduler}: cannot reach the Dask scheduler: {exc}" if scheduler else str(exc))
    typer.echo(json.dumps({"runs": len(outcome.runs), "completed": outcome.completed, "failed": outcome.failed,
                           "left": outcome.left, "skipped": outcome.skipped, "table": str(out / "sweep.csv")}, indent=1))
    if outcome.interrupted:
        raise typer.Exit(130)
    if outcome.completed != len(outcome.runs):
        raise typer.Exit(1)


def _print_table(title: str, header: list[str], rows: list[list[str]]) -> None:
    """A rich table of plain text (units such as [m] and vectors such as [x, y] are not markup), as wide as
    the terminal, or 160 columns into a file or pipe."""
    from rich.console import Console
    from rich.table import Table
    from rich.text import Text

    table = Table(*header, title=Text(title))
    for row in rows:
        table.add_row(*(Text(cell) for cell in row))
    Console(width=None if sys.stdout.isatty() else 160).print(table)


@app.command()
def compare(
    run_dirs: list[Path] = typer.Argument(..., help="Two or more run directories written by `rmib run`."),
    metric: Optional[list[str]] = typer.Option(None, "--metric", help="Metrics to show: globs over summary.json's numbers, flattened as a sweep's table ('*.fy_peak', 'pieces.*'); default: loads, breaking, cracks, pieces, cost."),
    all_: bool = typer.Option(False, "--all", help="Every metric whose values differ."),
):
    """Runs side by side: the case keys they set differently, then their results (with two runs, the change of magnitude against the first)."""
    from .io.compare import change, compare_runs, value_text
    from .io.results import RunDirError

    if len(run_dirs) < 2:
        _fail(f"compare: {len(run_dirs)} run directory given; allowed: at least two")
    try:
        c = compare_runs(run_dirs, metric, every=all_)
    except RunDirError as exc:
        _fail(str(exc))
    names = [Path(r).name for r in c.runs]
    names = names if len(set(names)) == len(names) else c.runs
    if c.case:
        _print_table("case keys set differently", ["key", *names], [[k, *map(value_text, v)] for k, v in c.case])
    else:
        typer.echo("the cases set every key alike")
    two = len(names) == 2
    _print_table("results", ["metric", *names, *(["change"] if two else [])],
                 [[k, *map(value_text, v), *([change(*v)] if two else [])] for k, v in c.metrics])


@app.command()
def keys(
    section: str = typer.Argument("", help="A section (ice, structure.dynamics, mesh.refine) or one key (run.dt); none: the top level."),
    all_: bool = typer.Option(False, "--all", help="Every key below SECTION too, one line each."),
):
    """List a case file's keys: type and bounds, default, description (from rmib.config itself)."""
    from .keys import all_keys, find

    try:
        rows = all_keys(section) if all_ else find(section)
    except CaseError as exc:
        _fail(str(exc))
    short = lambda name: name if all_ or not section or name == section else name[len(section) + 1:]  # noqa: E731
    _print_table(f"[{section}]" if section else "case file", ["key", "type", "default", "description"],
                 [[short(k.name) + (f" ({k.kind})" if k.kind else ""), k.type, k.default, k.description] for k in rows])


@app.command()
def presets(name: str = typer.Argument("", help="A preset: print its case file (a start for your own).")):
    """List the shipped cases with what each is; with NAME, print that case file."""
    from importlib import resources

    if not name:
        width = max(map(len, preset_names()))
        for preset in preset_names():
            typer.echo(f"{preset:<{width}}  {load_case(preset).description}")
        return
    if name not in preset_names():
        _fail(f"presets '{name}': no such preset; presets: {', '.join(preset_names())}")
    typer.echo((resources.files("rmib.cases") / f"{name}.toml").read_text(), nl=False)


def main() -> None:  # pragma: no cover
    app()


if __name__ == "__main__":  # pragma: no cover
    sys.exit(app())
