"""Cost of structure panels ([[structure.panels]]) on the whole step.

    python benchmarks/bench_panels.py [--device cpu] [--steps 2000] [--repeats 3]

The `sphere_bow` preset's quick variant (benchmarks/option_cost.py) without panels, with 16 strips 1 m wide
across the bow's front (every contact in one of them, each contact tested against its structure's 16 boxes)
and with 256 (the most a case may have; 16 rows of the same strips, every contact in 16 of them): the contact
kernel compiles the panels' loop in only where a structure has panels, and the step's tail adds each panel's
step load to the recorder's sums. The numbers are in benchmarks/RESULTS.md.
"""

from option_cost import compare


def strips(rows: int) -> str:
    """`rows` x 16 boxes 1 m wide across the bow (frame y from -8 to 8 m), each row the whole depth of the face."""
    boxes = [f"{{lo=[-30,{y},-30],hi=[30,{y + 1},30]}}" for _ in range(rows) for y in range(-8, 8)]
    return "structure.panels=[" + ",".join(boxes) + "]"


if __name__ == "__main__":
    compare({"no panels": [], "16 panels": [strips(1)], "256 panels": [strips(16)]}, __doc__.splitlines()[0])
