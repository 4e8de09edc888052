"""Command line: `rmib run | mesh | validate | sweep | presets`. Bad input: one line on stderr, exit code 2."""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Optional

import typer

from .config import CaseError, load_case, preset_names

app = typer.Typer(add_completion=False, no_args_is_help=True, pretty_exceptions_enable=False, help="rmib: bonded-DEM sea ice simulator.")


def _fail(message: str, code: int = 2) -> None:
    typer.echo(f"rmib: error: {message}", err=True)
    raise typer.Exit(code)


@app.command()
def run(
    case: Optional[str] = typer.Argument(None, help="Preset name or TOML path (default: the 'default' preset)."),
    out: Path = typer.Option(Path("runs/latest"), "--out", help="Output directory."),
    device: Optional[str] = typer.Option(None, "--device", help="cpu | cuda | cuda:N (default: CUDA if present)."),
    set_: list[str] = typer.Option([], "--set", help="Override a case key, e.g. --set ice.thickness=0.5."),
    no_progress: bool = typer.Option(False, "--no-progress", help="No progress bar."),
    quick: bool = typer.Option(False, "--quick", help="The case's short, coarse variant (demos, CI)."),
):
    """Run a case and write summary.json, history.csv, loads.csv and particles.pvd into OUT."""
    from .runner import run_case

    try:
        c = load_case(case, set_, quick=quick)
        summary = run_case(c, out, device=device, progress=not no_progress)
    except CaseError as exc:
        _fail(str(exc))
    typer.echo(json.dumps({k: summary[k] for k in ("status", "particle_count", "bond_count", "steps", "dt", "wall_s",
                                                   "broken_bond_count")}, indent=1))
    if summary["status"] == "unstable":
        typer.echo(f"rmib: {summary['message']} (outputs so far kept in {out})", err=True)
        raise typer.Exit(3)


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
    """Run the validation tests T1-T5 and print measured vs expected."""
    from .io import write_json_atomic
    from .validation import run_validation

    try:
        records = run_validation(quick=quick, overrides=set_, device=device,
                                 only=only.split(",") if only else None, echo=lambda s: typer.echo(s, err=True))
    except CaseError as exc:
        _fail(str(exc))
    from rich.console import Console
    from rich.table import Table

    table = Table(title="rmib validation")
    for col in ("name", "measured", "expected", "unit", "rel_tol", "passed"):
        table.add_column(col)
    for r in records:
        table.add_row(r["name"], f"{r['measured']:.5g}", f"{r['expected']:.5g}", r["unit"], f"{r['rel_tol']:.3g}",
                      "yes" if r["passed"] else "NO")
    Console().print(table)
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
):
    """Run a parameter study on Dask; write OUT/sweep.csv, OUT/sweep.parquet, plots and OUT/runs/<id>/."""
    from .sweep import expand, load_sweep

    try:
        spec = load_sweep(sweep_file)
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

    out = out or Path("runs") / "sweeps" / spec.name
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


@app.command()
def presets():
    """List the shipped cases."""
    for name in preset_names():
        typer.echo(name)


def main() -> None:  # pragma: no cover
    app()


if __name__ == "__main__":  # pragma: no cover
    sys.exit(app())
