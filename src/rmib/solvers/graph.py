"""Low-overhead stepping: blocks of explicit steps captured once as a graph (a device loop over blocks
where the graph can hold one) and replayed.

A captured graph replays its launches with their arguments frozen at capture: array pointers, launch
dims and scalars (dt, the damping factor, the candidate capacity). Time is no such argument: the kernels
read the device clock (rmib.solvers.clock). The graph is captured again whenever what it holds changes:
dt, the Model, or any array of the State, the contact candidates or the structures replaced by another
(a rebuild that grows the candidate buffers, a checkpoint restore). A rebuild or flip repair that fits
the capacity (candidates, checked facets) writes into the same buffers and keeps the graph.

Warp captures CUDA graphs, and since 1.19 also CPU graphs (a recorded operation stream replayed in C++),
which is how the tests exercise this path without a GPU. Simulation uses it on both (run.graph).
"""

from __future__ import annotations

import warnings

import warp as wp

from ..dynamic.candidates import STALE_SOON, ContactCandidates
from ..sim.model import Model, State
from . import explicit

wp.set_module_options({"enable_backward": False})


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


# The device loop's state, one int32 array: [go on, blocks done, blocks wanted, the stale level that stops
# it]; capture_while reads [0].
GO, DONE, WANTED, STOP = 0, 1, 2, 3


@wp.kernel
def loop_start_kernel(blocks: int, stop: int, loop: wp.array(dtype=wp.int32)):
    loop[GO] = 1
    loop[DONE] = 0
    loop[WANTED] = blocks
    loop[STOP] = stop


@wp.kernel
def block_done_kernel(stale: wp.array(dtype=wp.int32), loop: wp.array(dtype=wp.int32)):
    """After a block: go on while blocks are wanted and the check's level is below the stop level (the host
    updates stale candidates before the next block; candidates.py for the levels)."""
    loop[DONE] = loop[DONE] + 1
    if stale[0] >= loop[STOP] or loop[DONE] >= loop[WANTED]:
        loop[GO] = 0


class StepGraph:
    """Blocks of `steps` explicit steps, replayed as one graph; `run` advances the State by whole blocks.

    Given the contact finder, a block ends with its staleness check (`finder.launch_check` into
    `candidates.stale`). Where graphs may hold a device loop (the CPU; CUDA with conditional nodes, driver
    12.4+), the graph is that loop (`wp.capture_while`): it runs blocks until the wanted count is done or
    the check finds the candidates stale, so one replay is up to a whole `Simulation.step` call and the host
    reads one small array after it. Elsewhere one replay is one block. The first `run` launches a block
    kernel by kernel (a warm-up that loads the kernel modules outside any capture), later ones replay the
    graph, capturing it first when the launch key changed. If capture fails, a warning is given once and
    the blocks are launched kernel by kernel from then on."""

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
        self.replayed_blocks = 0  # blocks run by replays (several per replay when looped)
        self.looped = str(device) == "cpu" or wp.is_conditional_graph_supported()
        self.loop = wp.zeros(4, dtype=wp.int32, device=device)
        self.never_stale = wp.zeros(1, dtype=wp.int32, device=device)  # the check flag of a run without finder

    def run(self, model: Model, state: State, dt: float, candidates: ContactCandidates | None = None,
            finder=None, blocks: int = 1, stop: int = STALE_SOON) -> int:
        """Advance up to `blocks` blocks (each followed, given the finder and candidates, by the staleness
        check; a check at level `stop` or above ends the call); returns the number of blocks done, at least 1."""
        finder = finder if candidates is not None else None
        if self.warm and self.failed is None:
            self.prepare(model, state, dt, candidates, finder)
            if self.graph is not None:
                if self.looped:
                    wp.launch(loop_start_kernel, dim=1, inputs=[int(blocks), int(stop)], outputs=[self.loop],
                              device=self.device)
                wp.capture_launch(self.graph)
                done = int(self.loop.numpy()[DONE]) if self.looped else 1  # one device sync
                self.replay_count += 1
                self.replayed_blocks += done
                self._count_checks(candidates, finder, done)
                explicit.advance_host(state, dt, self.steps * done)
                return done
        if self.looped:  # the loop's kernels too, so that every module is loaded before a capture
            wp.launch(loop_start_kernel, dim=1, inputs=[1, int(stop)], outputs=[self.loop], device=self.device)
            self._block(model, state, dt, candidates, finder)
        else:
            launch_block(model, state, dt, self.steps, candidates, finder)
        self._count_checks(candidates, finder, 1)
        explicit.advance_host(state, dt, self.steps)
        self.warm = True
        return 1

    def is_current(self, model: Model, state: State, dt: float, candidates: ContactCandidates | None = None,
                   finder=None) -> bool:
        """Whether the next run() replays without capturing first."""
        finder = finder if candidates is not None else None
        return not self.warm or self.failed is not None or launch_key(model, state, dt, candidates, finder)[0] == self.key

    def prepare(self, model: Model, state: State, dt: float, candidates: ContactCandidates | None = None,
                finder=None) -> None:
        """Capture the graph now if the next run() would (its launch key changed since the last capture)."""
        finder = finder if candidates is not None else None
        if self.warm and self.failed is None:
            key, arrays = launch_key(model, state, dt, candidates, finder)
            if key != self.key:
                self._capture(model, state, dt, candidates, finder, key, arrays)

    @staticmethod
    def _count_checks(candidates, finder, blocks: int) -> None:
        if finder is not None:
            candidates.stats["check_count"] += blocks

    def _block(self, model, state, dt, candidates, finder) -> None:
        launch_block(model, state, dt, self.steps, candidates, finder)
        stale = candidates.stale if finder is not None else self.never_stale
        wp.launch(block_done_kernel, dim=1, inputs=[stale], outputs=[self.loop], device=self.device)

    def _capture(self, model, state, dt, candidates, finder, key, arrays) -> None:
        # Drop the old graph first: its arrays may be the ones that were replaced.
        self.graph, self.key, self.held = None, None, []
        try:
            # Modules are loaded by the warm-up; force-loading every module would compile unrelated kernels.
            with wp.ScopedCapture(device=self.device, force_module_load=False) as capture:
                if self.looped:
                    wp.capture_while(self.loop, self._block, model=model, state=state, dt=dt,
                                     candidates=candidates, finder=finder)
                else:
                    launch_block(model, state, dt, self.steps, candidates, finder)
        except Exception as exc:  # e.g. a driver without graph support: the captured work never ran
            self.failed = exc
            warnings.warn(f"graph capture failed on {self.device} ({type(exc).__name__}: {exc}); "
                          f"stepping without a graph", RuntimeWarning, stacklevel=3)
            return
        self.graph, self.key, self.held = capture.graph, key, arrays
        self.capture_count += 1


__all__ = ["StepGraph", "block_done_kernel", "graph_enabled", "launch_block", "launch_key", "loop_start_kernel"]
