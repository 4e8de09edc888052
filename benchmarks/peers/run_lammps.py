#!/usr/bin/env python
"""Time the LAMMPS BPM peer on the shared bonded plate (see benchmarks/peers/README.md).

Runs, one MPI rank, OMP_NUM_THREADS=1:
  spring          bpm/spring, breakable (SF 1)
  spring_elastic  bpm/spring, unbreakable (SF 1000): pure elastic stepping cost
  rot             bpm/rotational, breakable

and writes benchmarks/peers/lammps_results.json (atomically) plus a short table.
bond-updates/s counts the *starting* bonds: bonds x steps / loop time.

Install the peer with:  pip install "lammps[mpi]==2025.7.22.4.0"   (plain `lammps` fails to load libmpi)
"""

from __future__ import annotations

import argparse
import datetime as _dt
import os
import platform
import re
import shutil
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
REPO = HERE.parents[1]
sys.path.insert(0, str(REPO / "src"))  # run from a checkout without installing rmib

from rmib.io.atomic import write_json_atomic  # noqa: E402

DEFAULT_INPUT = Path("/work/shared/peers/lammps/in.plate")
VARIANTS = {
    "spring": {"BOND": "spring"},
    "spring_elastic": {"BOND": "spring", "SF": "1000"},
    "rot": {"BOND": "rot"},
}
INSTALL_HINT = 'install it with:  pip install "lammps[mpi]==2025.7.22.4.0"'


def find_lmp() -> str:
    """`lmp` on PATH, else the executable shipped inside the `lammps` pip wheel."""
    exe = shutil.which("lmp")
    if exe:
        return exe
    try:
        import lammps  # the wheel puts the `lmp` binary next to its Python module
    except ImportError:
        sys.exit(f"error: LAMMPS executable `lmp` not found on PATH and no `lammps` Python module; {INSTALL_HINT}")
    cand = Path(lammps.__file__).parent / ("lmp.exe" if os.name == "nt" else "lmp")
    if cand.is_file() and os.access(cand, os.X_OK):
        return str(cand)
    sys.exit(f"error: `lammps` module found at {lammps.__file__} but no `lmp` executable next to it; {INSTALL_HINT}")


def cpu_model() -> str:
    # platform.processor() is empty on most Linux builds; /proc/cpuinfo names the chip.
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def _grab(pattern: str, text: str, what: str, cast=float, last=False):
    hits = re.findall(pattern, text, flags=re.MULTILINE)
    if not hits:
        raise RuntimeError(f"could not find {what} in LAMMPS output (pattern {pattern!r})")
    return cast(hits[-1] if last else hits[0])


def run_variant(lmp: str, infile: Path, nstep: int, extra: dict[str, str]) -> tuple[dict, str]:
    cmd = [lmp, "-in", str(infile), "-var", "NSTEP", str(nstep), "-log", "none"]
    for k, v in extra.items():
        cmd += ["-var", k, v]
    env = dict(os.environ, OMP_NUM_THREADS="1")
    proc = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=infile.parent)
    out = proc.stdout + proc.stderr
    if proc.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed (rc {proc.returncode}):\n{out[-3000:]}")
    loop = _grab(r"^Loop time of ([0-9.eE+-]+) on \d+ procs for \d+ steps", out, "Loop time")
    steps = _grab(r"^Loop time of [0-9.eE+-]+ on \d+ procs for (\d+) steps", out, "steps", int)
    procs = _grab(r"^Loop time of [0-9.eE+-]+ on (\d+) procs", out, "procs", int)
    atoms = _grab(r"^Created (\d+) atoms", out, "atom count", int)
    bonds0 = _grab(r"^Added (\d+) bonds, new total = \d+", out, "bond count", int)
    bonds_end = _grab(r"^RESULT .* bonds_end ([0-9.eE+-]+)", out, "final bond count", lambda s: int(float(s)))
    res = {
        "bond_style": "bpm/rotational" if extra["BOND"] == "rot" else "bpm/spring",
        "vars": extra,
        "mpi_ranks": procs,
        "omp_threads": 1,
        "particles": atoms,
        "bonds": bonds0,
        "bonds_end": bonds_end,
        "steps": steps,
        "loop_time_s": loop,
        "bond_updates_per_s": bonds0 * steps / loop,
        "particle_steps_per_s": atoms * steps / loop,
        "command": " ".join(cmd),
    }
    return res, out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--input", type=Path, default=DEFAULT_INPUT, help="LAMMPS input (default: %(default)s)")
    ap.add_argument("--nstep", type=int, default=10000)
    ap.add_argument("--variants", nargs="+", choices=list(VARIANTS), default=list(VARIANTS))
    ap.add_argument("--out", type=Path, default=HERE / "lammps_results.json")
    args = ap.parse_args(argv)

    if not args.input.is_file():
        sys.exit(f"error: LAMMPS input {args.input} not found")
    lmp = find_lmp()
    version = "unknown"
    results = {}
    for name in args.variants:
        print(f"running {name} ({args.nstep} steps) ...", flush=True)
        res, out = run_variant(lmp, args.input.resolve(), args.nstep, VARIANTS[name])
        m = re.search(r"^LAMMPS \((.+?)\)", out, flags=re.MULTILINE)
        if m:
            version = m.group(1)
        results[name] = res

    doc = {
        "peer": "LAMMPS BPM",
        "input": str(args.input),
        "lammps_executable": lmp,
        "lammps_version": version,
        "date_utc": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        "machine": {
            "processor": platform.processor(),
            "cpu_model": cpu_model(),
            "machine": platform.machine(),
            "cpu_count": os.cpu_count(),
            "platform": platform.platform(),
        },
        "variants": results,
    }
    write_json_atomic(args.out, doc)

    print(f"\nLAMMPS {version}  |  {cpu_model()}, {os.cpu_count()} CPUs, 1 rank x 1 thread")
    hdr = f"{'variant':<16}{'particles':>10}{'bonds':>8}{'end':>8}{'steps':>7}{'loop s':>9}{'bond-upd/s':>12}{'part-step/s':>13}"
    print(hdr)
    print("-" * len(hdr))
    for name, r in results.items():
        print(
            f"{name:<16}{r['particles']:>10}{r['bonds']:>8}{r['bonds_end']:>8}{r['steps']:>7}"
            f"{r['loop_time_s']:>9.2f}{r['bond_updates_per_s']:>12.3e}{r['particle_steps_per_s']:>13.3e}"
        )
    print(f"\nwrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
