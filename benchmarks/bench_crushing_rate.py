"""Cost of rate-dependent crushing (contact.crushing_rate) on the whole step.

    python benchmarks/bench_crushing_rate.py [--device cpu] [--steps 2000] [--repeats 3]

The `vertical_cylinder` preset's quick variant, its wall 0.05 m clear of the ice, advanced 2 s into the
contact (benchmarks/option_cost.py), then timed without a rate law and with the lock-in study's table
(docs/cases.md). The numbers are in benchmarks/RESULTS.md.
"""

from option_cost import compare

TABLE = "contact.crushing_rate={speed=[0.0,0.02,0.04,0.12],factor=[1.0,2.0,2.0,1.0]}"
CLEAR = "structure.center=[0.0,-5.55]"

if __name__ == "__main__":
    compare({"rate-independent": [CLEAR], "crushing_rate table": [TABLE, CLEAR]}, __doc__.splitlines()[0],
            preset="vertical_cylinder", advance=2.0)
