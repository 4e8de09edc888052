"""Cost of the outline bonds' flexural factor (bond.edge_flexural_factor) on the whole step.

    python benchmarks/bench_edge_flexural_factor.py [--device cpu] [--steps 2000] [--repeats 3]

The `sphere_bow` preset's quick variant (benchmarks/option_cost.py) with and without the factor: it adds
one float read per bond and a multiply in the bond kernel's failure check. The numbers are in
benchmarks/RESULTS.md.
"""

from option_cost import compare

if __name__ == "__main__":
    compare({"outline on c_F": ["bond.edge_flexural_factor=false"], "edge factor": []}, __doc__.splitlines()[0])
