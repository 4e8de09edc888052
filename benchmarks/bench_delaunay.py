"""Dynamic-bond (extended-complex Delaunay) benchmark: backends, finder rebuild and device check.

    PYTHONPATH=src python benchmarks/bench_delaunay.py [--sizes 17000 200000 1000000] [--out benchmarks/delaunay_results.json]

Synthetic sheets with the thesis' spacing (1.75 m, 17k particles on 150 x 300 m; larger sizes keep the
2:1 shape): a triangular lattice with 5 % in-plane jitter (a Lloyd-smoothed mesh is close to that).
Scenarios of the triangulation input:
  flat   exactly coplanar (the sheet at rest);
  rough  +-1 mm vertical noise (a floating, gently bending sheet);
  broken rough, plus 5 cm in-plane noise, 5 % bonds broken, and the last 5 % of the sheet's length cut
         free and slid 2.5 m back over the rest, 0.3 m up (rafting) - synthetic, not a simulation.
Each backend x scenario runs in its own process (peak RSS is per process, imports included). The
finder (DelaunayFinder.build + the device check on the CPU) runs on `broken` with the default backend.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time
from types import SimpleNamespace

import numpy as np

SPACING = 1.75
THICKNESS = 0.3
SKIN = 0.5 * THICKNESS


def lattice(n_target: int, seed: int = 1):
    """Jittered triangular lattice of about n_target points on a 2:1 rectangle: points (n, 3), bonds (b, 2)."""
    L = SPACING
    dy = L * np.sqrt(3) / 2
    height = np.sqrt(n_target * L * dy / 2)
    nr, nc = int(height / dy) + 1, int(2 * height / L) + 1
    r, k = np.meshgrid(np.arange(nr), np.arange(nc), indexing="ij")
    rng = np.random.default_rng(seed)
    x = np.zeros((nr * nc, 3))
    x[:, 0] = (L * (k + 0.5 * (r % 2))).ravel() + rng.normal(0, 0.05 * L, nr * nc)
    x[:, 1] = (dy * r).ravel() + rng.normal(0, 0.05 * L, nr * nc)
    x[:, 2] = -0.11
    idx = (r * nc + k)
    rr, kk = np.meshgrid(np.arange(nr - 1), np.arange(nc - 1), indexing="ij")
    even = (rr % 2 == 0)
    a, b = idx[rr, kk], idx[rr, kk + 1]
    c_up = idx[rr + 1, np.where(even, kk, kk + 1)]
    d0, d1, d2 = idx[rr, np.where(even, kk + 1, kk)], idx[rr + 1, kk + 1], idx[rr + 1, kk]
    tri = np.concatenate([np.stack([a, b, c_up], -1).reshape(-1, 3), np.stack([d0, d1, d2], -1).reshape(-1, 3)])
    e = np.sort(np.concatenate([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [0, 2]]]), axis=1).astype(np.int64)
    key = np.unique(e[:, 0] * len(x) + e[:, 1])
    return x, np.stack([key // len(x), key % len(x)], axis=1)


def scenario(name: str, n_target: int):
    """(reference positions X, displacements u, bonds, bond_state)."""
    X, bonds = lattice(n_target)
    n = len(X)
    u = np.zeros((n, 3))
    bond_state = np.zeros(len(bonds), np.int32)
    rng = np.random.default_rng(2)
    if name in ("rough", "broken"):
        u[:, 2] = rng.uniform(-1e-3, 1e-3, n)
    if name == "broken":
        u[:, :2] += rng.normal(0, 0.05, (n, 2))
        raft = X[:, 0] > 0.95 * X[:, 0].max()
        u[raft, 0] -= 2.5
        u[raft, 2] += 0.3
        bond_state[rng.random(len(bonds)) < 0.05] = 1
        bond_state[raft[bonds[:, 0]] != raft[bonds[:, 1]]] = 2
    return X, u, bonds, bond_state


def peak_rss_mib() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def worker_triangulate(backend: str, n_target: int, scen: str) -> dict:
    from rmib.dynamic.delaunay import dynamic_bonds, extended_complex, within_reach

    X, u, bonds, _ = scenario(scen, n_target)
    x = X + u
    rss0 = peak_rss_mib()
    t0 = time.perf_counter()
    cx = extended_complex(x, backend, spacing=SPACING)
    wall = time.perf_counter() - t0
    dyn = dynamic_bonds(cx, bonds)
    r = np.full(len(x), 0.5 * SPACING)
    sheet_only = int((cx.tets < len(x)).all(axis=1).sum())
    return {"backend": backend, "scenario": scen, "particles": len(x), "static_bonds": len(bonds),
            "triangulate_s": round(cx.wall_s["triangulate"], 3), "neighbors_s": round(cx.wall_s["neighbors"], 3),
            "total_s": round(wall, 3), "peak_rss_mib": round(peak_rss_mib(), 1),
            "rss_before_mib": round(rss0, 1), "tets": cx.tet_count, "flat_tets": cx.flat_count(),
            "sheet_only_tets": sheet_only, "far_connected": round(cx.far_connected_fraction(), 4),
            "dynamic_all": int(len(dyn)), "dynamic_in_reach": int(within_reach(dyn, x, r, SKIN).sum())}


def fake_model(X, u, bonds, bond_state, device="cpu"):
    """The few Model/State fields the finder reads (building a real Model at 1M would mesh and calibrate)."""
    import warp as wp

    n = len(X)
    r = np.full(n, 0.5 * SPACING)
    model = SimpleNamespace(
        device=device, particle_count=n, bond_count=len(bonds), particle_X=X,
        host={"contact_radius": r, "mesh": SimpleNamespace(bonds=bonds), "L0": np.full(len(bonds), SPACING)},
        particle_contact_radius=wp.array(r.astype(np.float32), dtype=float, device=device))
    state = SimpleNamespace(
        particle_u=wp.array(u.astype(np.float32), dtype=wp.vec3, device=device),
        particle_active=wp.full(n, 1, dtype=wp.int32, device=device),
        bond_state=wp.array(bond_state, dtype=wp.int32, device=device), time=0.0)
    return model, state


def worker_finder(n_target: int, backend: str = "auto") -> dict:
    import warp as wp

    wp.config.quiet = True
    wp.init()
    from rmib.dynamic.candidates import allocate_candidates
    from rmib.dynamic.check import time_check
    from rmib.dynamic.delaunay import DelaunayFinder

    X, u, bonds, bs = scenario("broken", n_target)
    model, state = fake_model(X, u, bonds, bs)
    out = {"particles_target": n_target, "particles": len(X), "static_bonds": len(bonds), "scenario": "broken"}
    for all_facets in (False, True):
        f = DelaunayFinder(SKIN, backend=backend, all_facets=all_facets)
        cand = allocate_candidates(len(X), 1024, "cpu")
        t0 = time.perf_counter()
        cand = f.build(model, state, cand)
        build = time.perf_counter() - t0
        check = time_check(f, model, state, cand, repeat=5)
        key = "all_facets" if all_facets else "near_facets"
        from rmib.dynamic.stats import contact_count

        contacts = contact_count(model, state, cand)
        out[key] = {"build_s": round(build, 3), "check_s": round(check, 5), "stale_at_build": bool(f.is_stale(model, state, cand)),
                    "bytes_moved": int(cand.stats["bytes_moved"]), "contact_count": contacts, **{k: (round(v, 3) if isinstance(v, float) else v)
                                                                    for k, v in f.last.items()}}
    from rmib.dynamic.candidates import SkinFinder

    skin_check = SkinFinder(0.15)
    wp.synchronize()
    t0 = time.perf_counter()
    for _ in range(5):
        skin_check.launch_check(model, state, cand)
        cand.stale.numpy()
    out["displacement_check_s"] = round((time.perf_counter() - t0) / 5, 5)
    out["peak_rss_mib"] = round(peak_rss_mib(), 1)
    return out


def run_worker(args: list[str], timeout: float) -> dict:
    env = dict(os.environ)
    src = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "src")
    env["PYTHONPATH"] = os.path.abspath(src) + os.pathsep + env.get("PYTHONPATH", "")
    try:
        p = subprocess.run([sys.executable, __file__, "--worker", *args], capture_output=True, text=True,
                           timeout=timeout, env=env)
    except subprocess.TimeoutExpired:
        return {"error": f"timeout after {timeout:.0f} s", "args": args}
    lines = [ln for ln in p.stdout.splitlines() if ln.startswith("{")]
    if p.returncode != 0 or not lines:
        return {"error": f"rc {p.returncode}: {p.stderr.strip().splitlines()[-1:] if p.stderr.strip() else ''}",
                "args": args}
    return json.loads(lines[-1])


def markdown(results: dict) -> str:
    """The tables of benchmarks/RESULTS.md ("Dynamic bonds") from the JSON."""
    out = ["| particles | scenario | backend | triangulate [s] | + neighbours [s] | peak RSS [MiB] | tets | flat | "
           "sheet-only tets | far-connected | dynamic bonds | within reach |",
           "|---:|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for r in results["triangulation"]:
        if "error" in r:
            w = r["args"]
            out.append(f"| {int(w[2]):,} (target) | {w[3]} | {w[1]} | {r['error']} | | | | | | | | |")
            continue
        out.append(f"| {r['particles']:,} | {r['scenario']} | {r['backend']} | {r['triangulate_s']:.2f} | "
                   f"{r['neighbors_s']:.2f} | {r['peak_rss_mib']:.0f} | {r['tets']:,} | {r['flat_tets']} | "
                   f"{r['sheet_only_tets']:,} | {r['far_connected']:.3f} | {r['dynamic_all']:,} | {r['dynamic_in_reach']:,} |")
    out += ["", "| particles | facets stored | build [s] | of which triangulate [s] | check [ms] | displacement check [ms] | "
            "bytes moved | static | dynamic (all) | within reach | closure added | candidates | touching | "
            "all facets: stored / check [ms] / bytes |",
            "|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|"]
    for r in results["finder"]:
        if "error" in r:
            out.append(f"| {r['args']} | {r['error']} |")
            continue
        a, b = r["near_facets"], r["all_facets"]
        nb = a["static_count"]
        out.append(f"| {r['particles']:,} | {a['facet_count']:,} | {a['build_s']:.2f} | {a['triangulate_s']:.2f} | "
                   f"{1e3 * a['check_s']:.3f} | {1e3 * r['displacement_check_s']:.3f} | {a['bytes_moved']:,} | {nb:,} | "
                   f"{a['dynamic_count']:,} ({100 * a['dynamic_count'] / nb:.2f} %) | "
                   f"{a['in_range_count']:,} ({100 * a['in_range_count'] / nb:.2f} %) | {a['closure_count']:,} | "
                   f"{a['candidate_count']:,} | {a.get('contact_count', '')} | "
                   f"{b['facet_count']:,} / {1e3 * b['check_s']:.2f} / {b['bytes_moved']:,} |")
    return "\n".join(out)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--sizes", type=int, nargs="+", default=[17000, 200000, 1000000])
    ap.add_argument("--backends", nargs="+", default=["tetgen", "scipy", "cgal"])
    ap.add_argument("--scenarios", nargs="+", default=["flat", "rough", "broken"])
    ap.add_argument("--timeout", type=float, default=900.0)
    ap.add_argument("--out", default=os.path.join(os.path.dirname(os.path.abspath(__file__)), "delaunay_results.json"))
    ap.add_argument("--append", action="store_true", help="add to the results already in --out")
    ap.add_argument("--no-finder", action="store_true")
    ap.add_argument("--finder-only", action="store_true", help="replace the finder rows, keep the triangulation rows")
    ap.add_argument("--worker", nargs="+")
    ap.add_argument("--markdown", action="store_true", help="print the RESULTS.md tables of --out and exit")
    a = ap.parse_args()
    if a.markdown:
        with open(a.out) as f:
            print(markdown(json.load(f)))
        return
    if a.worker:
        kind, *rest = a.worker
        if kind == "tri":
            print(json.dumps(worker_triangulate(rest[0], int(rest[1]), rest[2])))
        else:
            print(json.dumps(worker_finder(int(rest[0]))))
        return
    from rmib.dynamic.delaunay import available_backends

    have = available_backends()
    load = os.getloadavg()[0]
    results = {"load_average_at_start": round(load, 2), "machine": f"{os.cpu_count()} CPU cores (shared)", "spacing_m": SPACING, "skin_m": SKIN,
               "triangulation": [], "finder": []}
    if a.append and os.path.exists(a.out):
        with open(a.out) as f:
            results = json.load(f)
    if a.finder_only:
        results["finder"] = [r for r in results.get("finder", []) if r.get("particles_target") not in a.sizes]
    for n in a.sizes:
        for scen in ([] if a.finder_only else a.scenarios):
            for b in a.backends:
                if b not in have:
                    continue
                r = run_worker(["tri", b, str(n), scen], a.timeout)
                print(json.dumps(r), flush=True)
                results["triangulation"].append(r)
        if not a.no_finder:
            r = run_worker(["finder", str(n)], a.timeout)
            print(json.dumps(r), flush=True)
            results["finder"].append(r)
        with open(a.out, "w") as f:
            json.dump(results, f, indent=1)
    print("wrote", a.out)


if __name__ == "__main__":
    main()
