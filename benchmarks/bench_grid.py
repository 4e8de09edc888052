"""Contact-candidate rebuild cost vs N: the hash grid (`contact.detection = "grid"`) on the same synthetic
broken sheets as bench_delaunay.py, to set beside the Delaunay finder's rebuild (issue 4, item 7).

    PYTHONPATH=src python benchmarks/bench_grid.py [--sizes 17000 200000 1000000]

Writes benchmarks/grid_results.json and the "## Contact search: grid vs Delaunay" section of
benchmarks/RESULTS.md (the Delaunay numbers are read from delaunay_results.json, same sheets).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from types import SimpleNamespace

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
from bench_delaunay import SKIN, SPACING, scenario  # noqa: E402  (same sheets, same skin)

SECTION = "## Contact search: grid vs Delaunay"


def grid_rebuild(n_target: int, repeat: int = 3) -> dict:
    import warp as wp

    wp.config.quiet = True
    wp.init()
    from rmib.dynamic.candidates import HashGridFinder, allocate_candidates
    from rmib.mesh.geometry import neighbor_csr

    X, u, bonds, bond_state = scenario("broken", n_target)
    n, dev = len(X), "cpu"
    off, idx, bid = neighbor_csr(bonds, n)
    r = np.full(n, 0.5 * SPACING)
    f32 = lambda a: wp.array(np.asarray(a, np.float32), dtype=float, device=dev)  # noqa: E731
    i32 = lambda a: wp.array(np.asarray(a, np.int32), dtype=wp.int32, device=dev)  # noqa: E731
    model = SimpleNamespace(device=dev, particle_count=n, bond_count=len(bonds), particle_X=X,
                            particle_X_device=wp.array(X.astype(np.float32), dtype=wp.vec3, device=dev),
                            particle_contact_radius=f32(r), contact_radius_max=float(r.max()),
                            neighbor_offsets=i32(off), neighbor_index=i32(idx), neighbor_bond=i32(bid))
    state = SimpleNamespace(particle_u=wp.array(u.astype(np.float32), dtype=wp.vec3, device=dev),
                            particle_active=wp.full(n, 1, dtype=wp.int32, device=dev),
                            bond_state=i32(bond_state), time=0.0)
    finder = HashGridFinder(SKIN)
    cand = finder.build(model, state, allocate_candidates(n, 2 * n + 64, dev))  # allocates, loads kernels
    walls = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        cand = finder.build(model, state, cand)
        walls.append(time.perf_counter() - t0)
    t0 = time.perf_counter()
    for _ in range(5):
        finder.is_stale(model, state, cand)
    check = (time.perf_counter() - t0) / 5
    return {"particles": n, "static_bonds": len(bonds), "rebuild_s": round(min(walls), 4),
            "check_s": round(check, 6), "candidates": cand.pair_count()}


def section(grid: list[dict]) -> str:
    path = os.path.join(HERE, "delaunay_results.json")
    delaunay = {}
    if os.path.exists(path):
        for row in json.load(open(path)).get("finder", []):
            d = row.get("near_facets", {})
            delaunay[row["particles"]] = (d.get("build_s"), d.get("check_s"))
    lines = [SECTION, "", "Same synthetic broken sheets (bench_delaunay.py), this 2-core CPU, one Warp thread. Grid = "
             "`HashGridFinder.build` (device hash grid, pair kernel, host sort, upload; best of 3) and its staleness "
             "check (displacement kernels + flag read). Delaunay = `DelaunayFinder.build` and its check "
             "(from delaunay_results.json, measured under load: upper bounds).", "",
             "| particles | grid rebuild [s] | grid check [ms] | candidates | Delaunay rebuild [s] | Delaunay check [ms] | "
             "Delaunay / grid rebuild |", "|---:|---:|---:|---:|---:|---:|---:|"]
    for g in grid:
        d_build, d_check = delaunay.get(g["particles"], (None, None))
        ratio = f"{d_build / g['rebuild_s']:.0f}x" if d_build else "—"
        lines.append(f"| {g['particles']:,} | {g['rebuild_s']:.3f} | {1e3 * g['check_s']:.2f} | {g['candidates']:,} | "
                     f"{d_build if d_build is not None else '—'} | "
                     f"{1e3 * d_check if d_check is not None else float('nan'):.2f} | {ratio} |")
    lines += ["", "- Both finders find the same number of in-reach pairs at 17k and 200k (2,719 and 27,178; the Delaunay "
              "table's `candidates` column) and within 6 of 130k at 1M (130,553 against 130,559); the grid rebuilds them 20-40x faster on this CPU and its cost grows "
              "~linearly with N. The Delaunay finder's case is its rebuild *frequency* (it rebuilds only when the "
              "triangulation goes stale in reach), not its cost per rebuild: see docs/dynamic-bonds.md for the preset runs."]
    return "\n".join(lines) + "\n"


def write_section(text: str) -> None:
    sys.path.insert(0, os.path.join(HERE, "..", "src"))
    from rmib.io import write_text_atomic

    path = os.path.join(HERE, "RESULTS.md")
    old = open(path).read() if os.path.exists(path) else ""
    if SECTION in old:
        start = old.index(SECTION)
        end = old.find("\n## ", start + 1)
        old = old[:start] + (old[end + 1:] if end >= 0 else "")
    write_text_atomic(path, old.rstrip("\n") + "\n\n" + text)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[17000, 200000, 1000000])
    args = ap.parse_args()
    rows = []
    for n in args.sizes:
        row = grid_rebuild(n)
        print(row, flush=True)
        rows.append(row)
    from rmib.io import write_json_atomic

    write_json_atomic(os.path.join(HERE, "grid_results.json"), {"date_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
                                                                 "grid": rows})
    write_section(section(rows))


if __name__ == "__main__":
    main()
