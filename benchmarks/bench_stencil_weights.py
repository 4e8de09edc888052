"""Cost of the stencil weights of the bending-stress reading (bond.stencil_weights) on the whole step.

    python benchmarks/bench_stencil_weights.py [--device cpu] [--steps 2000] [--repeats 3]

The `sphere_bow` preset's quick variant (benchmarks/option_cost.py) with and without the weights: they add
one float read per CSR entry and a multiply of its third moments in the normal pass. The numbers are in
benchmarks/RESULTS.md.
"""

from option_cost import compare

if __name__ == "__main__":
    compare({"unweighted": ["bond.stencil_weights=false"], "stencil weights": []}, __doc__.splitlines()[0])
