"""Low-overhead stepping: a block of explicit steps captured once as a graph and replayed.

A captured graph replays its launches with their arguments frozen at capture: array pointers, launch
dims and scalars (dt, the damping factor, the candidate capacity). Time is no such argument: the kernels
read the device clock (rmib.solvers.clock). The graph is captured again whenever what it holds changes:
dt, the Model, or any array of the State, the contact candidates or the structures replaced by another
(a rebuild that grows the candidate buffers, a checkpoint restore). A rebuild that fits the capacity
writes into the same buffers and keeps the graph.

Warp captures CUDA graphs, and since 1.19 also CPU graphs (a recorded operation stream replayed in C++),
which is how the tests exercise this path without a GPU. Simulation uses it on both (run.graph).
"""

from __future__ import annotations

import warnings

import warp as wp

from ..dynamic.candidates import ContactCandidates
from ..sim.model import Model, State
from . import explicit


def graph_enabled(graph: bool, device: str) -> bool:
    """Whether Simulation steps through a graph: run.graph, on CUDA or the CPU (Warp >= 1.19 captures
    both; the CPU replay is bitwise equal to kernel-by-kernel stepping, tests/test_clock.py)."""
    return bool(graph) and (str(device).startswith("cuda") or str(device) == "cpu")


def launch_key(model: Model, state: State, dt: float, candidates: ContactCandidates | None, finder=None):
    """(key, arrays): what a captured block depends on, and the arrays it points at (the finder's too:
    the block ends with its staleness check).

    The key holds ids, so the arrays and the finder are kept alive with the graph (an id is unique only
    while its object lives)."""
    arrays = [a for obj in (state, candidates, model.structures, finder) if obj is not None
              for a in vars(obj).values() if isinstance(a, wp.array)]
    capacity = candidates.capacity if candidates is not None else 0
    return (id(model), id(finder), float(dt), capacity, tuple(id(a) for a in arrays)), [*arrays, finder]


def launch_block(model: Model, state: State, dt: float, steps: int, candidates: ContactCandidates | None,
                 finder) -> None:
    """The device work of a block: `steps` steps, then the finder's staleness check (none without one)."""
    for _ in range(steps):
        explicit.launch_step(model, state, dt, candidates)
    if finder is not None:
        candidates.stale.zero_()
        finder.launch_check(model, state, candidates)


class StepGraph:
    """`steps` explicit steps as one graph; `run` advances the State by that many steps.

    Given the contact finder, a block ends with its staleness check (`finder.launch_check` into
    `candidates.stale`), so that between two replays the host only reads that flag (`finder.read_stale`).
    The first `run` launches the block kernel by kernel (a warm-up that loads the kernel modules outside
    any capture), later ones replay the graph, capturing it first when the launch key changed. If capture
    fails, a warning is given once and the blocks are launched kernel by kernel from then on."""

    def __init__(self, device: str, steps: int):
        self.device = device
        self.steps = int(steps)
        self.graph = None
        self.key = None
        self.held: list = []
        self.warm = False
        self.failed: Exception | None = None
        self.capture_count = 0
        self.replay_count = 0

    def run(self, model: Model, state: State, dt: float, candidates: ContactCandidates | None = None,
            finder=None) -> None:
        """Advance `steps` steps, then (given the finder and candidates) launch the staleness check."""
        finder = finder if candidates is not None else None
        if self.warm and self.failed is None:
            key, arrays = launch_key(model, state, dt, candidates, finder)
            if key != self.key:
                self._capture(model, state, dt, candidates, finder, key, arrays)
            if self.graph is not None:
                wp.capture_launch(self.graph)
                self.replay_count += 1
                explicit.advance_host(state, dt, self.steps)
                return
        launch_block(model, state, dt, self.steps, candidates, finder)
        explicit.advance_host(state, dt, self.steps)
        self.warm = True

    def _capture(self, model, state, dt, candidates, finder, key, arrays) -> None:
        # Drop the old graph first: its arrays may be the ones that were replaced.
        self.graph, self.key, self.held = None, None, []
        try:
            # Modules are loaded by the warm-up; force-loading every module would compile unrelated kernels.
            with wp.ScopedCapture(device=self.device, force_module_load=False) as capture:
                launch_block(model, state, dt, self.steps, candidates, finder)
        except Exception as exc:  # e.g. a driver without graph support: the captured work never ran
            self.failed = exc
            warnings.warn(f"graph capture failed on {self.device} ({type(exc).__name__}: {exc}); "
                          f"stepping without a graph", RuntimeWarning, stacklevel=3)
            return
        self.graph, self.key, self.held = capture.graph, key, arrays
        self.capture_count += 1


__all__ = ["StepGraph", "graph_enabled", "launch_block", "launch_key"]
