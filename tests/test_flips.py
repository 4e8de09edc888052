"""Local flip repair of the extended complex (rmib.dynamic.flips) and its use by the DelaunayFinder."""

from __future__ import annotations

import numpy as np
import pytest

from rmib.dynamic.candidates import BruteForceFinder, allocate_candidates
from rmib.dynamic.delaunay import (DelaunayFinder, available_backends, dynamic_bonds, extended_complex,
                                   triangulate_points, unique_edges)
from rmib.dynamic.flips import FlipTriangulation, insphere_sign, orient_sign
from rmib.dynamic.stats import dynamic_bond_stats, missed_contacts

from test_dynamic import SKIN, broken_sheet, facet_set, pair_set

BACKEND = available_backends()[0]


def edge_set(tets, m) -> set:
    return set(map(tuple, unique_edges(np.asarray(tets), m).tolist()))


def sheet_points(n: int, rng) -> np.ndarray:
    return np.column_stack([rng.uniform(0, 10, n), rng.uniform(0, 8, n), rng.normal(0, 0.2, n)])


@pytest.mark.parametrize("seed, sigma", [(0, 0.003), (1, 0.01), (2, 0.01)])
def test_repair_equals_fresh_triangulation(seed, sigma):
    """Random points in general position (with the far points and their ring), moved so that facets are no
    longer locally Delaunay: the repair is Delaunay (every facet passes, volume = hull) and has the edges
    of a fresh triangulation of the moved points."""
    rng = np.random.default_rng(seed)
    x = sheet_points(400, rng)
    cx = extended_complex(x, BACKEND, ring=8)
    ft = FlipTriangulation.from_complex(cx)
    q = cx.points.copy()
    q[:400] += rng.normal(0, sigma, (400, 3))
    stale = FlipTriangulation(q, cx.tets, 400)  # the old tetrahedra at the new points
    _, _, abc, d, e = stale.facets()
    assert stale.violated(abc, d, e).sum() > 5  # the motion did break the Delaunay property
    res = ft.repair(q, verify=True)
    assert res.ok, res.reason
    assert res.flips > 0 and res.flips23 > 0 and res.flips32 > 0
    assert ft.validate() == ""
    _, _, abc, d, e = ft.facets()
    assert not ft.violated(abc, d, e).any()
    tets, nb, pairs = ft.finite()
    fresh = triangulate_points(q, BACKEND)
    assert edge_set(tets, len(q)) == edge_set(fresh, len(q))
    assert len(tets) == len(fresh) == ft.counts()[0]
    live = ft.tets[:ft.size][ft.alive[:ft.size] != 0]
    assert ft.counts()[1] == int((live == ft.inf).any(axis=1).sum())  # the hull count kept through the flips
    # the adjacency handed to the finder is closed: neighbour of neighbour is self
    t, k = np.nonzero(nb >= 0)
    assert (nb[nb[t, k]] == t[:, None]).any(axis=1).all()
    assert len(pairs[0]) == len(t) // 2


@pytest.mark.parametrize("seed", [0, 1])
def test_repair_of_a_flat_sheet_moved_in_its_plane(seed):
    """An exactly flat sheet (the undisturbed part of a floating one) moved in its plane: a quad whose 2D
    Delaunay diagonal changes needs the 4-4 flip (its 2-3 flip would make the flat tetrahedron of the four
    coplanar points; before the 4-4 flip, every such repair failed as 'degenerate' and fell back to a
    rebuild). The repair is Delaunay and has the edges of a fresh triangulation."""
    rng = np.random.default_rng(seed)
    n = 300
    x = np.column_stack([rng.uniform(0, 10, n), rng.uniform(0, 8, n), np.zeros(n)])
    cx = extended_complex(x, BACKEND, ring=8)
    q = cx.points.copy()
    q[:n, :2] += rng.normal(0, 0.01, (n, 2))
    ft = FlipTriangulation.from_complex(cx)
    res = ft.repair(q, verify=True)
    assert res.ok, res.reason
    assert res.flips44 > 10 and res.flips44 == res.flips  # in the plane every flip is a 4-4 flip
    assert ft.validate() == ""
    tets, _, _ = ft.finite()
    assert edge_set(tets, len(q)) == edge_set(triangulate_points(q, BACKEND), len(q))


def test_repair_decides_ties_exactly_on_the_host(monkeypatch):
    """Eight particles moved onto the corners of a cube: co-spherical, so insphere determinants are exactly
    0, which float64 cannot tell from a small value. The compiled flip loop then asks the host, which
    decides in integers (a tie is no violation), and resumes; every repair is Delaunay."""
    asked = []
    answer = FlipTriangulation._answer
    monkeypatch.setattr(FlipTriangulation, "_answer", lambda self, req: (asked.append(req[0]), answer(self, req)))
    cube = np.array([[i, j, k] for i in (0, 1) for j in (0, 1) for k in (0, 1)], float) * 0.75 + [4.0, 3.0, -0.25]
    for seed in range(6):
        rng = np.random.default_rng(seed)
        n = 300
        x = np.column_stack([rng.uniform(0, 10, n), rng.uniform(0, 8, n), rng.normal(0, 0.5, n)])
        x[:8] = cube + rng.normal(0, 0.02, (8, 3))
        cx = extended_complex(x, BACKEND, ring=8)
        q = cx.points.copy()
        q[8:n] += rng.normal(0, 0.01, (n - 8, 3))
        q[:8] = cube
        res = FlipTriangulation.from_complex(cx).repair(q, verify=True)
        assert res.ok, (seed, res.reason)
        assert res.flips > 20
    assert asked and set(asked) <= {0, 1, 2}  # some questions reached the host


@pytest.mark.parametrize("seed, sigma", [(7, 0.05), (2, 0.1), (5, 0.1)])
def test_repair_through_slivers_that_turn_over(seed, sigma):
    """A thin sheet moved by a good fraction of its spacing: nearly flat tetrahedra turn over on the way,
    the repair halves its steps and undoes the untangle flips that did not help. Before session 9 these
    repairs failed as 'inverted' (halvings counted over the whole path, failed untangle flips kept, their
    tetrahedra inverted at the shorter step). The result is Delaunay with a fresh triangulation's edges."""
    rng = np.random.default_rng(seed)
    n = 400
    x = np.column_stack([rng.uniform(0, 10, n), rng.uniform(0, 8, n), rng.normal(0, 0.05, n)])
    cx = extended_complex(x, BACKEND, ring=8)
    q = cx.points.copy()
    q[:n] += rng.normal(0, sigma, (n, 3)) * [1, 1, 0.3]
    ft = FlipTriangulation.from_complex(cx)
    res = ft.repair(q, verify=True)
    assert res.ok, res.reason
    assert res.halvings > 0 and res.untangle_flips > 0
    tets, _, _ = ft.finite()
    assert edge_set(tets, len(q)) == edge_set(triangulate_points(q, BACKEND), len(q))


@pytest.mark.parametrize("seed", [24, 39])
def test_halved_step_never_repeats_a_failed_attempt(seed):
    """A step clamped at the path's end (s + step > 1) that fails is halved from the step tried, not from
    the nominal one: halving the nominal step could give the same end point again, the same positions
    and the same failed pass (16 of 120 of these synthetic repairs did so before session 11, these seeds
    among them)."""
    rng = np.random.default_rng(seed)
    n = 400
    x = np.column_stack([rng.uniform(0, 10, n), rng.uniform(0, 8, n), rng.normal(0, 0.05, n)])
    cx = extended_complex(x, BACKEND, ring=8)
    q = cx.points.copy()
    q[:n] += rng.normal(0, 0.05, (n, 3)) * [1, 1, 0.3]
    ft = FlipTriangulation.from_complex(cx)
    passes = []
    full_scan = ft.scan

    def scan(*args, **kw):
        if not kw.get("only_new"):
            passes.append(ft.points.tobytes())
        return full_scan(*args, **kw)

    ft.scan = scan
    res = ft.repair(q, verify=True)
    assert res.ok, res.reason
    assert res.halvings > 0
    assert all(a != b for a, b in zip(passes, passes[1:]))
    assert edge_set(ft.finite()[0], len(q)) == edge_set(triangulate_points(q, BACKEND), len(q))


def test_repair_gives_up_cleanly():
    """Over the flip budget the repair stops as 'budget' (one flip past it); a particle thrown outside the
    far points' hull cannot be repaired and the repair gives up within its bound on sub-steps. Either
    way the finder rebuilds."""
    rng = np.random.default_rng(1)
    x = sheet_points(400, rng)
    cx = extended_complex(x, BACKEND, ring=8)
    q = cx.points.copy()
    q[:400] += rng.normal(0, 0.01, (400, 3))
    res = FlipTriangulation.from_complex(cx).repair(q, max_flips=5)
    assert (res.ok, res.reason, res.flips) == (False, "budget", 6)
    q = cx.points.copy()
    q[0, 0] = 3 * cx.points[400:, 0].max()
    res = FlipTriangulation.from_complex(cx).repair(q, max_substeps=32)
    assert not res.ok and res.reason in ("hull", "inverted")
    assert res.steps + res.halvings <= 32


def test_scipy_backend_is_exactly_delaunay(monkeypatch):
    """The scipy backend runs Qhull without its merging of nearly coplanar facets (20x faster on a sheet)
    and corrects the result by exact flips. On a sheet whose half is exactly flat (the undisturbed part of
    a floating one), with the far points: the tetrahedra validate (positive, locally Delaunay by exact
    predicates, the hull's volume) and are as many as merged Qhull's; when the flips cannot make the
    result exact, merged Qhull's tetrahedra are returned."""
    import rmib.dynamic.delaunay as delaunay
    from scipy.spatial import Delaunay

    rng = np.random.default_rng(3)
    n = 600
    flat = rng.random(n) < 0.5
    x = np.column_stack([rng.uniform(0, 30, n), rng.uniform(0, 20, n), np.where(flat, 0.0, rng.normal(0, 0.1, n))])
    q = extended_complex(x, "scipy", ring=8).points
    tets = triangulate_points(q, "scipy")
    assert FlipTriangulation(q, tets, len(q)).validate() == ""
    merged = Delaunay(q, qhull_options="Qbb Qc Qz Q12").simplices
    assert len(tets) == len(merged)
    monkeypatch.setattr(delaunay, "_exact_by_flips", lambda q, tets, faces_out: None)
    assert edge_set(triangulate_points(q, "scipy"), len(q)) == edge_set(merged, len(q))


def test_edge_log_accounts_for_every_edge_change():
    """The dynamic bonds are updated from the flips' edge log alone: the edges before, plus those logged as
    made, minus those logged as removed (netted in order), are the edges after. The kernel starts with
    room for 2 log rows, 0 spare tetrahedra and no spare queue, so it asks the host to grow all three."""
    rng = np.random.default_rng(2)
    x = sheet_points(400, rng)
    cx = extended_complex(x, BACKEND, ring=8)
    q = cx.points.copy()
    q[:400] += rng.normal(0, 0.01, (400, 3))
    ft = FlipTriangulation.from_complex(cx)
    ft._log = np.zeros((2, 3), np.int32)
    ft.queue_spare = 0
    before = edge_set(ft.finite()[0], len(q))
    res = ft.repair(q)
    assert res.ok and res.flips > 50 and len(ft._log) > 2 and ft._queue.shape[1] > res.violated
    edges = set(before)
    for sign, i, j in np.concatenate(ft.edge_log).tolist():
        key = (min(i, j), max(i, j))
        if sign > 0:
            assert key not in edges
            edges.add(key)
        else:
            edges.remove(key)
    assert edges == edge_set(ft.finite()[0], len(q))


def five_points(e_z: float) -> np.ndarray:
    """Triangle abc in z = 0, d above, e below at depth e_z (plus nothing else)."""
    return np.array([[0, 0, 0], [1, 0, 0], [0.3, 1, 0], [0.4, 0.35, 0.5], [0.45, 0.3, e_z]], float)


def test_flip23_and_flip32_on_five_points():
    """Two tetrahedra abcd, abce sharing abc: e inside sphere(abcd) -> one 2-3 flip to the three around
    edge de; moving e far below again -> one 3-2 flip back to two tetrahedra."""
    p = five_points(-0.2)
    a, b, c, d, e = range(5)
    assert orient_sign(p[a], p[b], p[c], p[d])[0] == 1
    assert insphere_sign(p[a], p[b], p[c], p[d], p[e])[0] == -1  # e inside sphere(abcd)
    ft = FlipTriangulation(p, np.array([[a, b, c, d], [b, a, c, e]]), 5)
    res = ft.repair(p, verify=True)
    assert res.ok and (res.flips23, res.flips32) == (1, 0)
    tets = ft.finite()[0]
    assert len(tets) == 3 and all({d, e} <= set(t) for t in tets.tolist())
    far = five_points(-5.0)  # now e is outside sphere(abcd): edge de must go
    assert insphere_sign(far[a], far[b], far[c], far[d], far[e])[0] == 1
    res = ft.repair(far, verify=True)
    assert res.ok and (res.flips23, res.flips32) == (0, 1)
    tets = ft.finite()[0]
    assert sorted(map(sorted, tets.tolist())) == [[0, 1, 2, 3], [0, 1, 2, 4]]


def test_predicates_exact_on_ties():
    """Exactly co-spherical / coplanar inputs give 0 (a tie), however the float rounds; tiny offsets are
    decided correctly."""
    cube = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 1]], float) * 0.1 + 1e3
    assert insphere_sign(*cube)[0] == 0  # five corners of a cube: on one sphere
    eps = np.array([0, 0, 1e-13])
    assert insphere_sign(cube[0], cube[1], cube[2], cube[3], cube[4] - eps)[0] == -1
    flat = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0.3, 0.7, 0]]) + 1e3
    assert orient_sign(*flat)[0] == 0
    assert orient_sign(flat[0], flat[1], flat[2], flat[3] + [0, 0, 1e-12])[0] == 1


def test_finder_repair_matches_brute_force(device):
    """Broken rafted sheet, small random motion: the finder repairs (no rebuild), its candidates equal
    brute force and a fresh rebuild, no contact is missed, and the counts reach the stats."""
    m, s = broken_sheet(device)
    f = DelaunayFinder(SKIN)
    cand = f.build(m, s, allocate_candidates(m.particle_count, 64, device))
    rng = np.random.default_rng(7)
    u = s.particle_u.numpy() + rng.normal(0, 0.02, (m.particle_count, 3)).astype(np.float32)
    s.particle_u.assign(u)
    before = pair_set(cand.pairs())
    cand = f.update(m, s, cand)
    st = cand.stats
    assert (st["rebuild_count"], st["repair_count"], st["fallback_count"]) == (1, 1, 0)
    assert st["flip_count"] > 0 and f.last["kind"] == "repair"
    brute = BruteForceFinder(SKIN).build(m, s, allocate_candidates(m.particle_count, 64, device))
    got = pair_set(cand.pairs())
    assert got == pair_set(brute.pairs()) and got != before
    assert missed_contacts(m, s, cand) == 0
    # the flipped complex = a fresh triangulation of the moved particles with the same far points
    fresh = extended_complex(m.particle_X + u.astype(np.float64), BACKEND, far=f.far_points())
    n = m.particle_count
    assert edge_set(f.complex.tets, n) == edge_set(fresh.tets, n)
    assert f.last["dynamic_count"] == len(dynamic_bonds(fresh, m.host["mesh"].bonds))
    row = dynamic_bond_stats(m, s, cand, f)
    assert row["repair_count"] == 1 and row["flip_count"] == st["flip_count"] and row["fallback_count"] == 0
    assert not f.is_stale(m, s, cand)  # check data re-uploaded for the repaired complex


def test_fallback_on_inverted_mesh(device):
    """The sheet mirrored in x (every tetrahedron turns over on the way): the repair gives up, the finder
    rebuilds, says why, and the candidates are still those of brute force."""
    m, s = broken_sheet(device)
    f = DelaunayFinder(SKIN, max_flips=2000)
    cand = f.build(m, s, allocate_candidates(m.particle_count, 64, device))
    x = m.particle_X + s.particle_u.numpy()
    cx_ = 0.5 * (x[:, 0].min() + x[:, 0].max())
    mirrored = x.copy()
    mirrored[:, 0] = 2 * cx_ - x[:, 0]
    s.particle_u.assign((mirrored - m.particle_X).astype(np.float32))
    cand = f.update(m, s, cand)
    st = cand.stats
    assert st["fallback_count"] == 1 and st["repair_count"] == 0 and st["rebuild_count"] == 2
    assert set(st["fallback_reasons"]) <= {"inverted", "budget", "unflippable", "degenerate"}
    assert sum(st["fallback_reasons"].values()) == 1
    brute = BruteForceFinder(SKIN).build(m, s, allocate_candidates(m.particle_count, 64, device))
    assert pair_set(cand.pairs()) == pair_set(brute.pairs())
    # and the direct call says 'inverted' when a tetrahedron is turned over at the target itself
    ft = FlipTriangulation.from_complex(extended_complex(x, BACKEND, ring=8))
    q = ft.points.copy()
    q[:m.particle_count] = mirrored
    res = ft.repair(q, max_halvings=0)
    assert not res.ok and res.reason == "inverted"


def test_gates_skip_known_pairs_and_miss_no_contact(device):
    """The broken sheet bent in small increments (each below the displacement check). The gates leave out
    only facets whose flip would make a known pair: a static bond ('static'), or also a current candidate or
    a diagonal of the sheet's bonded quads ('known', the default). So their Delaunay checks flag less often
    than the range gate alone; no contact is missed after any increment, and a final repair gives every gate
    the brute-force candidates."""
    m, s = broken_sheet(device)
    u0, X = s.particle_u.numpy().copy(), m.particle_X
    gates = ("known", "static", "range")
    finders = {g: DelaunayFinder(SKIN, gate=g) for g in gates}
    cands = {g: f.build(m, s, allocate_candidates(m.particle_count, 64, device)) for g, f in finders.items()}
    n = m.particle_count
    static = set(map(tuple, np.sort(m.host["mesh"].bonds, axis=1).tolist()))
    stored = {g: {tuple(sorted(f[3:])) for f in finders[g].facets.numpy().tolist()} for g in gates}
    candidates = pair_set(cands["known"].pairs())
    assert stored["static"] == stored["range"] - static and stored["range"] & static
    diagonals = set(map(tuple, m.host["mesh"].quad_diagonals().tolist()))
    assert stored["known"] == stored["static"] - candidates - diagonals
    flags = dict.fromkeys(gates, 0)
    rng = np.random.default_rng(4)
    for k in range(1, 41):
        u = u0.copy()
        kappa = 4e-4 * k  # curvature [1/m]: up to 0.5 m of deflection at the sheet's ends
        u[:, 2] += 0.5 * kappa * (X[:, 0] - 8.0) ** 2 + 0.3 * kappa * (X[:, 1] - 6.0) ** 2
        u += rng.normal(0.0, 5e-4, u.shape)
        s.particle_u.assign(u.astype(np.float32))
        for gate, f in finders.items():
            flags[gate] += f.delaunay_stale(m, s, cands[gate])
            if f.is_stale(m, s, cands[gate]):
                cands[gate] = f.update(m, s, cands[gate])
        for gate in ("known", "static"):
            assert missed_contacts(m, s, cands[gate]) == 0, f"{gate}, increment {k}"
    assert flags["known"] <= flags["static"] < flags["range"], flags
    brute = pair_set(BruteForceFinder(SKIN).build(m, s, allocate_candidates(n, 64, device)).pairs())
    for gate, f in finders.items():
        assert pair_set(f.update(m, s, cands[gate]).pairs()) == brute


def test_diagonals_flipping_to_and_fro_set_off_no_repairs(device):
    """The broken sheet bent and unbent in turn, each increment below the displacement check, with a skin of
    0.6 x the spacing, so that the other diagonal of a bonded quad is within reach: the quads flip their
    diagonals one way, then back. Selected afresh, with neither the sheet's diagonals nor the earlier
    candidates, the finder repairs at 14 of the 24 increments. Keeping the earlier candidates in reach
    leaves the flips back out of the check (1 repair); the sheet's diagonals as candidates (the default)
    leave out every one of these flips (0). No variant misses a contact, and each one's candidates are those
    selected afresh plus only pairs within reach."""
    skin = 0.6
    m, s = broken_sheet(device)
    u0, X = s.particle_u.numpy().copy(), m.particle_X
    variants = {"default": {}, "kept only": {"sheet_diagonals": False}, "diagonals only": {"keep_candidates": False},
                "afresh": {"sheet_diagonals": False, "keep_candidates": False}}
    finders = {name: DelaunayFinder(skin, **kw) for name, kw in variants.items()}
    cands = {name: f.build(m, s, allocate_candidates(m.particle_count, 64, device)) for name, f in finders.items()}
    rng = np.random.default_rng(5)
    for k in range(24):
        u = u0.copy()
        kappa = 4e-3 * (k % 2)  # curvature [1/m], on and off: up to 0.17 m of deflection
        u[:, 2] += 0.5 * kappa * (X[:, 0] - 8.0) ** 2 + 0.3 * kappa * (X[:, 1] - 6.0) ** 2
        u += rng.normal(0.0, 5e-4, u.shape)
        s.particle_u.assign(u.astype(np.float32))
        for name, f in finders.items():
            if f.is_stale(m, s, cands[name]):
                cands[name] = f.update(m, s, cands[name])
            assert missed_contacts(m, s, cands[name]) == 0, f"{name}, increment {k}"
    repairs = {name: c.stats["repair_count"] for name, c in cands.items()}
    assert repairs["default"] == repairs["diagonals only"] == 0, repairs
    assert 3 * repairs["kept only"] < repairs["afresh"], repairs
    assert all(c.stats["rebuild_count"] == 1 for c in cands.values())
    brute = pair_set(BruteForceFinder(skin).build(m, s, allocate_candidates(m.particle_count, 64, device)).pairs())
    pairs = {name: pair_set(f.update(m, s, cands[name]).pairs()) for name, f in finders.items()}
    assert all(pairs["afresh"] <= p <= brute for p in pairs.values())
    assert len(pairs["kept only"]) > len(pairs["afresh"])


def test_repair_stores_no_facet_of_a_bond_or_sheet_diagonal(device):
    """With a skin at which the sheet's diagonals are within the stored radius, the repair's pass stores no
    facet whose flip would make a static bond or a sheet diagonal (its kernel's skip list), and what it
    stores is the check data that a fresh selection at the same positions gives (the restore path, where
    the host gate leaves them out)."""
    m, s = broken_sheet(device)
    f = DelaunayFinder(0.6)
    cand = f.build(m, s, allocate_candidates(m.particle_count, 64, device))
    rng = np.random.default_rng(11)
    s.particle_u.assign((s.particle_u.numpy() + rng.normal(0, 0.02, (m.particle_count, 3))).astype(np.float32))
    cand = f.update(m, s, cand)
    assert f.last["kind"] == "repair"
    never = set(map(tuple, np.sort(m.host["mesh"].bonds, axis=1).tolist()))
    never |= set(map(tuple, m.host["mesh"].quad_diagonals().tolist()))
    stored = facet_set(f.facets.numpy())
    assert stored and not any(de in never for _, de in stored)
    ft, r = f.flipper, np.asarray(m.host["contact_radius"], np.float64)
    skipped = facet_set(ft.scan(r, 2 * f.skin)[2])  # the kernel's own rows, before the host gate
    ft.never_stored = None
    every = facet_set(ft.scan(r, 2 * f.skin)[2])
    assert skipped == {fa for fa in every if fa[1] not in never} and len(every) > len(skipped)
    f.restore(m, s, cand, f.far_points())
    assert facet_set(f.facets.numpy()) == stored


def test_incremental_final_scan_equals_full_scan():
    """The repair's last scan evaluates only the tetrahedra its flips made (and their neighbours): its
    stored facets, violated faces and inverted tetrahedra equal a full scan of the repaired complex."""
    rng = np.random.default_rng(11)
    x = sheet_points(400, rng)
    cx = extended_complex(x, BACKEND, ring=8)
    ft = FlipTriangulation.from_complex(cx)
    radius = np.full(len(cx.points), 0.3)
    q = cx.points.copy()
    q[:400] += rng.normal(0, 0.01, (400, 3))
    res = ft.repair(q, radius=radius, store_extra=0.3)
    assert res.ok and res.flips > 0 and ft.dirty is False
    inv, bad, stored = ft.scan(radius, 0.3)  # full
    assert len(stored) > 0 and len(inv) == 0 and len(bad[0]) == 0

    def rows(a):
        return sorted(map(tuple, np.asarray(a).tolist()))

    assert rows(res.stored) == rows(stored)
    # the same after more flips from a further move, with the first repair's scan as the base
    q2 = q.copy()
    q2[:400] += rng.normal(0, 0.01, (400, 3))
    res2 = ft.repair(q2, radius=radius, store_extra=0.3)
    assert res2.ok and res2.flips > 0
    assert rows(res2.stored) == rows(ft.scan(radius, 0.3)[2])


@pytest.mark.parametrize("seed", [0, 1, 3])
def test_repair_untangles_a_nearly_flat_sheet(seed):
    """A nearly flat sheet (±2 mm) moved vertically by ±5 mm: slivers turn over, the repair flips them out
    (untangle) and halves the step where needed, and ends Delaunay, equal to a fresh triangulation, with
    the stored facets of a full scan."""
    rng = np.random.default_rng(seed)
    x = np.column_stack([rng.uniform(0, 10, 400), rng.uniform(0, 8, 400), rng.normal(0, 0.002, 400)])
    cx = extended_complex(x, BACKEND, ring=8)
    ft = FlipTriangulation.from_complex(cx)
    q = cx.points.copy()
    q[:400, 2] += rng.normal(0, 0.005, 400)
    radius = np.full(len(q), 0.4)
    res = ft.repair(q, verify=True, radius=radius, store_extra=0.3)
    assert res.ok, res.reason
    assert res.untangle_flips > 0
    assert edge_set(ft.finite()[0], len(q)) == edge_set(triangulate_points(q, BACKEND), len(q))
    assert sorted(map(tuple, res.stored.tolist())) == sorted(map(tuple, ft.scan(radius, 0.3)[2].tolist()))


def test_pass_split_over_host_threads_equals_one_launch(monkeypatch):
    """A large CPU pass is split over host threads (flips.PARALLEL_SCAN_MIN): the split pass finds the
    same inverted tetrahedra, violated faces and stored facets as one launch over all of them, on a moved
    sheet with inversions and violations."""
    import rmib.dynamic.flips as flips

    rng = np.random.default_rng(5)
    x = sheet_points(1500, rng)
    cx = extended_complex(x, BACKEND, ring=8)
    radius = np.full(len(cx.points), 0.3)
    q = cx.points.copy()
    q[:1500] += rng.normal(0, 0.05, (1500, 3))
    scans = {}
    for split, threads in ((False, 1), (True, 3)):
        monkeypatch.setattr(flips, "PARALLEL_SCAN_MIN", 1 if split else 10**9)
        monkeypatch.setattr(flips, "_scan_threads", lambda: threads)
        ft = FlipTriangulation.from_complex(cx)
        ft.points = q  # the tetrahedra of the old points at the moved ones
        inv, bad, stored = ft.scan(radius, 0.3)
        scans[split] = (sorted(inv.tolist()), sorted(zip(bad[0].tolist(), bad[1].tolist())),
                        sorted(map(tuple, stored.tolist())))
    assert scans[True] == scans[False]
    assert scans[False][0] and scans[False][1] and scans[False][2]  # something of each kind was found


