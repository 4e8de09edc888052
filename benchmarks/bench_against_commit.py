"""The cost of a code change on the whole step: a preset's quick variant under this checkout and under an
earlier commit, timed alternately on the same machine in one invocation.

    python benchmarks/bench_against_commit.py COMMIT [--preset drifting_ice] [--advance 3] [--steps 2000]
                                              [--repeats 3] [--rounds 2]

For a change that has no option to switch it off (bench_<option>.py compares the two settings of an option
instead). The earlier commit is checked out with `git worktree` into a temporary folder, and each round
runs benchmarks/option_cost.py's timing (the case advanced `advance` s, then best of `repeats` x `steps`
steps) in a fresh interpreter per tree, so each imports its own rmib. Prints particle-steps/s and
bond-updates/s per tree and round, and this checkout's speed over the commit's.
"""

from __future__ import annotations

import argparse
import re
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

TIMING = """
import sys
sys.argv = ["option_cost", "--steps", "{steps}", "--repeats", "{repeats}"]
sys.path.insert(0, "benchmarks")
from option_cost import compare
compare({{"{label}": []}}, "one tree", preset="{preset}", advance={advance})
"""


def time_tree(tree: Path, label: str, args) -> float:
    """steps/s of the preset's quick variant under the rmib of `tree` (its line printed)."""
    code = TIMING.format(steps=args.steps, repeats=args.repeats, label=label, preset=args.preset,
                         advance=args.advance)
    out = subprocess.run([sys.executable, "-c", code], cwd=tree, capture_output=True, text=True, check=True).stdout
    line = next(row for row in out.splitlines() if "steps/s" in row and "particles" in row)
    print(line, flush=True)
    return float(re.search(r"([\d,]+) steps/s", line).group(1).replace(",", ""))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("commit", help="the earlier commit to compare with (any git revision)")
    ap.add_argument("--preset", default="drifting_ice")
    ap.add_argument("--advance", type=float, default=3.0, help="simulated seconds before the timing")
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--rounds", type=int, default=2)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory(prefix="rmib-base-") as tmp:
        base = Path(tmp) / "base"
        subprocess.run(["git", "worktree", "add", "--detach", "-q", str(base), args.commit], cwd=ROOT, check=True)
        try:
            ratios = []
            for r in range(args.rounds):
                before = time_tree(base, f"{args.commit[:10]} #{r + 1}", args)
                after = time_tree(ROOT, f"this checkout #{r + 1}", args)
                ratios.append(after / before)
            print("this checkout / " + args.commit + ": " + ", ".join(f"{q:.3f}" for q in ratios) + " of the speed")
        finally:
            subprocess.run(["git", "worktree", "remove", "--force", str(base)], cwd=ROOT, check=False)


if __name__ == "__main__":
    main()
