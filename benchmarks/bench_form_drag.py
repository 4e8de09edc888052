"""Cost of the exposed faces' form drag (water.form_drag) on the whole step.

    python benchmarks/bench_form_drag.py [--device cpu] [--steps 2000] [--repeats 3]

The `sphere_bow` preset's quick variant (benchmarks/option_cost.py) with C_f = 0 and with the default
C_f = 1: the environment pass then reads every particle's bond states, and a particle on the outline or
at a failed bond its neighbours' displacements (the faces' turn and openings). The numbers are in
benchmarks/RESULTS.md.
"""

from option_cost import compare

if __name__ == "__main__":
    compare({"no form drag": ["water.form_drag=0"], "form drag": []}, __doc__.splitlines()[0])
