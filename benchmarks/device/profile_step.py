"""A few steps for Nsight Compute to profile (issue 6: what limits the GPU step), run by run.sh under ncu:

    ncu --profile-from-start off ... python3 benchmarks/device/profile_step.py [--device cuda:0] [--small]

Two windows, each opened with cuProfilerStart and closed with cuProfilerStop, so that ncu sees only the
step's own launches: sphere_bow at dt = 1e-5 s in contact (the thesis size: 19k particles, latency and
launch gaps expected to dominate) and the 3M-bond lattice (bandwidth and atomics expected to). The
windows step kernel by kernel (the same kernels a replayed graph runs, each one a launch ncu sees); the
steps before them go by graph, as a run does.
Without CUDA (the CPU, or no libcuda) the windows are just run: the test suite runs it so.
"""

from __future__ import annotations

import argparse
import ctypes
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))  # benchmarks/: gpu.py's lattice
sys.path.insert(0, str(HERE.parent.parent / "src"))

import warp as wp  # noqa: E402


def profiler(device: str):
    """(start, stop) of the CUDA profiler window, or no-ops where there is no CUDA driver."""
    if not device.startswith("cuda"):
        return (lambda: None), (lambda: None)
    try:
        cuda = ctypes.CDLL("libcuda.so.1")
    except OSError:
        return (lambda: None), (lambda: None)
    return (lambda: cuda.cuProfilerStart()), (lambda: cuda.cuProfilerStop())


def window(sim, steps: int, start, stop) -> None:
    sim.graph = None  # kernel by kernel from here
    wp.synchronize_device(sim.device)
    start()
    sim.step(steps)
    wp.synchronize_device(sim.device)
    stop()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--device", default="cuda:0")
    ap.add_argument("--small", action="store_true", help="small meshes (to try the script on a CPU)")
    ap.add_argument("--steps", type=int, default=2, help="profiled steps per window")
    args = ap.parse_args()

    from gpu import SIZES, SMALL, lattice_sim
    from rmib.simulation import Simulation

    start, stop = profiler(args.device)
    overrides = ["run.dt=1e-5"] + (
        ["mesh.width=40", "mesh.height=40", "mesh.origin=[-20,0]", "mesh.refine=[]", "mesh.spacing=1.5"]
        if args.small else [])
    sim = Simulation("sphere_bow", device=args.device, overrides=overrides)
    sim.advance(0.05 if args.small else 0.5)  # into contact, every module loaded
    window(sim, args.steps, start, stop)
    print(f"sphere_bow: {sim.model.particle_count} particles, {sim.model.bond_count} bonds, "
          f"{args.steps} steps profiled", flush=True)
    del sim

    sim = lattice_sim((SMALL if args.small else SIZES)["3M"], args.device)
    sim.step(20)
    window(sim, args.steps, start, stop)
    print(f"lattice: {sim.model.particle_count} particles, {sim.model.bond_count} bonds, "
          f"{args.steps} steps profiled", flush=True)


if __name__ == "__main__":
    main()
