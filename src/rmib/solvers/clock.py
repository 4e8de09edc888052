"""The device clock: the simulated time as a one-element float64 array that the kernels read.

Kernels take `clock` instead of a `time` argument so that a captured CUDA graph (whose launch arguments
are frozen) still sees the time advance. The clock is advanced on the device at the end of every step
with the same float64 add as the host mirror `State.time += dt`, so both stay bitwise equal.
"""

from __future__ import annotations

import warp as wp

wp.set_module_options({"enable_backward": False})


@wp.func
def clock_time(clock: wp.array(dtype=wp.float64)):
    """The simulated time in float32 (rounded to nearest, as a Python float argument was)."""
    return wp.float32(clock[0])


@wp.kernel
def advance_clock_kernel(clock: wp.array(dtype=wp.float64), dt: wp.float64):
    clock[0] = clock[0] + dt


def advance_clock(clock: wp.array, dt: float) -> None:
    wp.launch(advance_clock_kernel, dim=1, device=clock.device, inputs=[clock, float(dt)])


__all__ = ["advance_clock", "advance_clock_kernel", "clock_time"]
