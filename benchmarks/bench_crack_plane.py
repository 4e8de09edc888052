"""Cost of the crack planes (bond.crack_plane) on the whole step.

    python benchmarks/bench_crack_plane.py [--device cpu] [--steps 2000] [--repeats 3]

The `sphere_bow` preset's quick variant (benchmarks/option_cost.py), in contact and breaking, with
bond.crack_plane = false and with the default true: the bond pass then reads, at each failure, which end
opens a plane, and one more per-particle launch (crack_plane_kernel) reads one int per particle and cuts
the bonds across the planes opened that step. The numbers are in benchmarks/RESULTS.md.
"""

from option_cost import compare

if __name__ == "__main__":
    compare({"no crack planes": ["bond.crack_plane=false"], "crack planes": []}, __doc__.splitlines()[0])
