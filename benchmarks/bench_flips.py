"""Full rebuild vs flip repair (DelaunayFinder.update) on the synthetic broken sheet of bench_delaunay.py.

    PYTHONPATH=src python benchmarks/bench_flips.py [particles=17000] [amplitude m=0.01] [steps=4]

Each step adds a bending wave (amplitude) and noise (amplitude/5 in plane, /10 vertical) to the
displacements, repairs, then times a fresh rebuild of the same state and compares the candidate sets."""
import sys, time
import numpy as np
sys.path.insert(0, __import__("os").path.dirname(__file__))
import warp as wp
wp.config.quiet = True
from bench_delaunay import scenario, fake_model, SKIN
from rmib.dynamic.candidates import allocate_candidates
from rmib.dynamic.delaunay import DelaunayFinder
n_target = int(sys.argv[1]) if len(sys.argv) > 1 else 17000
amp = float(sys.argv[2]) if len(sys.argv) > 2 else 0.01
X, u, bonds, bs = scenario("broken", n_target)
model, state = fake_model(X, u, bonds, bs)
f = DelaunayFinder(SKIN)
cand = allocate_candidates(len(X), 1024, "cpu")
t0 = time.perf_counter(); cand = f.build(model, state, cand); tb = time.perf_counter() - t0
print("particles", len(X), "build", round(tb, 3), {k: f.last[k] for k in ("tet_count", "candidate_count", "facet_count", "triangulate_s")})
rng = np.random.default_rng(5)
for it in range(int(sys.argv[3]) if len(sys.argv) > 3 else 4):
    x = X + u
    # smooth bending wave + per-particle noise (mm)
    u = u + np.column_stack([rng.normal(0, amp * 0.2, len(X)), rng.normal(0, amp * 0.2, len(X)),
                             amp * np.sin(x[:, 0] / 7.0 + it) * np.cos(x[:, 1] / 5.0) + rng.normal(0, amp * 0.1, len(X))])
    state.particle_u.assign(u.astype(np.float32))
    t0 = time.perf_counter(); cand = f.update(model, state, cand); tr = time.perf_counter() - t0
    st = cand.stats
    print(f"repair {it}: {tr:.3f} s", {k: st[k] for k in ("repair_count", "flip_count", "rebuild_count", "fallback_reasons")},
          {k: f.last.get(k) for k in ("violated", "flips", "untangle_flips", "repair_steps", "triangulate_s")})
    f2 = DelaunayFinder(SKIN)
    t0 = time.perf_counter(); c2 = f2.build(model, state, allocate_candidates(len(X), 1024, "cpu")); tb = time.perf_counter() - t0
    a = set(map(tuple, cand.pairs().tolist())); b = set(map(tuple, c2.pairs().tolist()))
    print(f"   fresh build {tb:.3f} s; candidates equal: {a == b} ({len(a)} vs {len(b)})")
