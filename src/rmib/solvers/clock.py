"""The device clock: the simulated time as a one-element float64 array that the kernels read.

Kernels take `clock` instead of a `time` argument so that a captured CUDA graph (whose launch arguments
are frozen) still sees the time advance. The step's last launch (integrate.end_step_kernel) advances it on
the device with the same float64 add as the host mirror `State.time += dt`, so both stay bitwise equal.
"""

from __future__ import annotations

import warp as wp

wp.set_module_options({"enable_backward": False})


@wp.func
def clock_time(clock: wp.array(dtype=wp.float64)):
    """The simulated time in float32 (rounded to nearest, as a Python float argument was)."""
    return wp.float32(clock[0])


@wp.func
def advance(clock: wp.array(dtype=wp.float64), dt: wp.float64):
    """clock += dt in float64 (called by one thread, after every other read of the step's time)."""
    clock[0] = clock[0] + dt


__all__ = ["advance", "clock_time"]
