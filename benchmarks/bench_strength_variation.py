"""Cost of a spatially varying strength (ice.strength_variation) on the whole step.

    python benchmarks/bench_strength_variation.py [--device cpu] [--steps 2000] [--repeats 3]

The `sphere_bow` preset's quick variant (benchmarks/option_cost.py) with uniform ice and with a lognormal
field (cv 0.2, l = 5 m): the bond kernel then reads each breakable bond's own strength factor. The
numbers are in benchmarks/RESULTS.md.
"""

from option_cost import compare

FIELD = "ice.strength_variation={cv=0.2,correlation_length=5.0,seed=1}"

if __name__ == "__main__":
    compare({"uniform": [], "strength field": [FIELD]}, __doc__.splitlines()[0])
