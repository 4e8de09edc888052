"""Cost of the crack-tip strength (ice.fracture_toughness) on the whole step.

    python benchmarks/bench_fracture_toughness.py [--device cpu] [--steps 2000] [--repeats 3]

The `sphere_bow` preset's quick variant (benchmarks/option_cost.py), in contact and breaking, without the key
and with K_IC = 0.25 MPa m^0.5: a bond whose failure index passes f_b phi_b of its strength then reads its two
ends' rings of triangles (three break times each) to see whether it lies ahead of a crack's tip. The numbers
are in benchmarks/RESULTS.md.
"""

from option_cost import compare

if __name__ == "__main__":
    compare({"lattice's own toughness": [], "K_IC = 0.25 MPa m^0.5": ["ice.fracture_toughness=0.25e6"]},
            __doc__.splitlines()[0])
