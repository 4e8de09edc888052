"""Run a sweep on Dask: one task per run, retries, skip of finished runs, progress.

Without a scheduler address a `LocalCluster` is started (N worker processes, one thread each: a run
is single-threaded Warp on the CPU, or one GPU). With an address the runs go to that cluster; its
workers need rmib installed. Each run writes its outputs into `OUT/runs/<run_id>/` on the worker and
its result (status, error, wall time, summary) as `result.json` there; the client writes the same
result again when it arrives, so `OUT` on the client has every result even without a shared disk.
A run already finished (`result.json` with status completed, unstable or error) is skipped.
"""

from __future__ import annotations

import io
import os
import socket
import time
import traceback
from contextlib import ExitStack
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

from ..io import write_json_atomic, write_text_atomic
from ..io.atomic import to_jsonable
from .spec import Run, SweepSpec, expand

FINISHED = ("completed", "unstable", "error")
"Statuses a restarted sweep skips (with retry_failed only 'completed')."
RESULT = "result.json"


def run_dir(out_dir: Path, rid: str) -> Path:
    return Path(out_dir) / "runs" / rid


def _mark_attempt(folder: Path) -> int:
    """Create attempt-<k> (exclusive create, k = 1, 2, ...) and return k: counts the tries of a run."""
    folder.mkdir(parents=True, exist_ok=True)
    for k in range(1, 1000):
        try:
            fd = os.open(folder / f"attempt-{k}", os.O_CREAT | os.O_EXCL | os.O_WRONLY)
        except FileExistsError:
            continue
        os.write(fd, f"{socket.gethostname()} pid {os.getpid()} {time.time():.3f}\n".encode())
        os.close(fd)
        return k
    return 1000


def _worker_address() -> str:
    try:
        from distributed import get_worker

        return get_worker().address
    except (ImportError, ValueError):
        return f"{socket.gethostname()}:{os.getpid()}"


def pick_device(device: str | None, worker_name, cuda_count: int, env=os.environ) -> str | None:
    """Device of a run on this worker. 'cuda' on a local cluster of several workers on a multi-GPU machine
    (worker names 0, 1, ...; no CUDA_VISIBLE_DEVICES) spreads the workers over the GPUs: cuda:<name % count>.
    Workers that each see one GPU (CUDA_VISIBLE_DEVICES, dask-cuda) keep 'cuda'."""
    if device != "cuda" or cuda_count < 2 or env.get("CUDA_VISIBLE_DEVICES"):
        return device
    try:
        return f"cuda:{int(worker_name) % cuda_count}"
    except (TypeError, ValueError):
        return device


def _cuda_count() -> int:
    import warp as wp

    wp.init()
    return wp.get_cuda_device_count()


def _worker_name():
    try:
        from distributed import get_worker

        return get_worker().name
    except (ImportError, ValueError):
        return None


def _record(run: Run, status: str, error: str = "", **extra) -> dict:
    return {"run_id": run.run_id, "index": run.index, "seed": run.seed, "params": run.params,
            "overrides": run.overrides, "status": status, "error": error, **extra}


def execute_run(run: Run, out_dir: str, device: str | None = None) -> dict:
    """The Dask task: run one case into OUT/runs/<id>/, write result.json there, return the result.

    Failures of the run itself (invalid case, instability, an exception in the solver) are results
    with status 'error' / 'unstable'; OSError and MemoryError propagate so that Dask retries them."""
    from rich.console import Console

    from ..config import CaseError, build_case
    from ..runner import run_case

    folder = run_dir(Path(out_dir), run.run_id)
    attempt = _mark_attempt(folder)
    t0 = time.perf_counter()
    log = io.StringIO()
    summary: dict = {}
    try:
        if run.case is None:
            raise CaseError(run.error)
        case = build_case(run.case)
        if device == "cuda":
            device = pick_device(device, _worker_name(), _cuda_count())
        summary = run_case(case, folder, device=device, console=Console(file=log, width=120), progress=False)
        status, error = summary["status"], summary.get("message", "")
    except CaseError as exc:
        status, error = "error", str(exc)
    except (OSError, MemoryError):
        raise
    except Exception as exc:  # noqa: BLE001  (a bug in one run must not stop the sweep: record it)
        status, error = "error", f"{type(exc).__name__}: {exc}"
        log.write(traceback.format_exc())
    write_text_atomic(folder / "log.txt", log.getvalue())
    result = to_jsonable(_record(run, status, error, wall_s=time.perf_counter() - t0, attempts=attempt,
                                 worker=_worker_address(), summary=summary))
    write_json_atomic(folder / RESULT, result)
    return result


def read_result(out_dir: Path, rid: str) -> dict | None:
    import json

    path = run_dir(out_dir, rid) / RESULT
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


@dataclass
class SweepOutcome:
    """What a sweep did: results per run (in expansion order) and counts."""

    runs: list[Run]
    results: dict[str, dict]
    skipped: int = 0
    interrupted: bool = False
    files: list[Path] = field(default_factory=list)

    def count(self, *statuses: str) -> int:
        return sum(1 for r in self.results.values() if r.get("status") in statuses)

    @property
    def completed(self) -> int:
        return self.count("completed")

    @property
    def failed(self) -> int:
        return self.count("unstable", "error", "lost")

    @property
    def left(self) -> int:
        return len(self.runs) - len(self.results)


def _start_cluster(stack: ExitStack, workers: int, gpu: bool):
    import logging

    from distributed import Client, LocalCluster

    cluster = stack.enter_context(LocalCluster(
        n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None,
        silence_logs=logging.ERROR, resources={"GPU": 1} if gpu else None))
    return stack.enter_context(Client(cluster))


def run_sweep(
    spec: SweepSpec,
    out_dir: str | Path,
    *,
    scheduler: str | None = None,
    workers: int = 2,
    client=None,
    gpu: bool = False,
    device: str | None = None,
    retry_failed: bool = False,
    progress: bool = True,
    console=None,
    on_result: Callable[[dict], Any] | None = None,
) -> SweepOutcome:
    """Run every run of `spec` not finished yet in `out_dir`, then write the table and plots.

    scheduler: a Dask scheduler address ('tcp://host:8786'); None starts a LocalCluster of `workers`
    processes with one thread each (or use `client`, an existing distributed.Client). gpu: request
    resources={'GPU': 1} per run (workers started with `--resources GPU=1`) and run on 'cuda' unless
    `device` says otherwise. retry_failed: run again the runs recorded as unstable or error."""
    from distributed import Client, KilledWorker, as_completed
    from distributed.client import FutureCancelledError
    from rich.console import Console
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    from .table import write_outputs

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    console = console or Console(stderr=True)
    runs = expand(spec)
    keep = ("completed",) if retry_failed else FINISHED
    results: dict[str, dict] = {}
    todo: list[Run] = []
    skipped = 0
    for r in runs:
        old = read_result(out, r.run_id)
        if old is not None and old.get("status") in keep:
            results[r.run_id] = old
            skipped += 1
        elif r.case is None:  # invalid overrides: recorded now, never submitted
            res = _record(r, "error", r.error, wall_s=0.0, attempts=0, worker="", summary={})
            write_json_atomic(run_dir(out, r.run_id) / RESULT, res)
            results[r.run_id] = res
        else:
            todo.append(r)
    outcome = SweepOutcome(runs, results, skipped=skipped)
    device = device or ("cuda" if gpu else "cpu")
    console.print(f"[bold]rmib sweep[/] '{spec.name}': {len(runs)} runs ({len(spec.seeds)} seed(s)), "
                  f"{outcome.skipped} already finished, {len(todo)} to run -> {out}")

    with ExitStack() as stack:
        if todo:
            if client is None and scheduler:
                client = stack.enter_context(Client(scheduler, timeout="20s"))
            elif client is None:
                client = _start_cluster(stack, workers, gpu)
            console.print(f"dask: {client.scheduler.address}, {len(client.nthreads())} worker(s) now")
        bar = stack.enter_context(Progress(
            TextColumn("[bold]{task.description}"), BarColumn(),
            TextColumn("done {task.fields[done]}  failed {task.fields[failed]}  left {task.fields[left]}"),
            TimeElapsedColumn(), console=console, disable=not progress))
        task = bar.add_task(spec.name, total=len(runs), completed=len(results), done=outcome.completed,
                            failed=outcome.failed, left=outcome.left)
        by_key: dict[str, Run] = {}
        futures = []
        for r in todo:
            key = f"rmib-run-{r.run_id}"
            fut = client.submit(execute_run, r, str(out.resolve()), device, key=key, pure=False,
                                retries=spec.file.retries, resources={"GPU": 1} if gpu else None)
            by_key[fut.key] = r
            futures.append(fut)
        try:
            for fut in as_completed(futures) if futures else ():
                r = by_key[fut.key]
                try:
                    res = fut.result()
                except KilledWorker as exc:
                    res = _record(r, "lost", f"worker lost while running it (Dask gave up): {exc}", wall_s=None)
                except FutureCancelledError:
                    continue
                except Exception as exc:  # noqa: BLE001  (raised after Dask's retries: record it)
                    res = _record(r, "error", f"{type(exc).__name__}: {exc}", wall_s=None)
                write_json_atomic(run_dir(out, r.run_id) / RESULT, res)
                results[r.run_id] = res
                if on_result:
                    on_result(res)
                bar.update(task, completed=len(results), done=outcome.completed, failed=outcome.failed,
                           left=outcome.left)
        except KeyboardInterrupt:
            outcome.interrupted = True
            for fut in futures:
                fut.cancel()
    outcome.files = write_outputs(spec, runs, results, out, console=console)
    return outcome


__all__ = ["FINISHED", "SweepOutcome", "execute_run", "pick_device", "read_result", "run_dir", "run_sweep"]
