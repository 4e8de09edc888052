"""Dynamic bonds (thesis §2): extended-complex Delaunay, the DelaunayFinder and the device check."""

from __future__ import annotations

import numpy as np
import pytest

from rmib.dynamic.candidates import BruteForceFinder, allocate_candidates, make_finder
from rmib.dynamic.check import facet_violations, time_check
from rmib.dynamic.delaunay import (DelaunayFinder, available_backends, dynamic_bonds, extended_complex,
                                   face_neighbors, within_reach)
from rmib.dynamic.stats import (DynamicSeries, dynamic_bond_stats, missed_contacts, plot_dynamic_count,
                                plot_dynamic_map, read_dynamic_csv)
from rmib.mesh.geometry import regular_triangular_lattice
from rmib.sim.model import BOND_BROKEN, BOND_RELEASED
from rmib.simulation import Simulation

SMALL = ["mesh.width=16", "mesh.height=12", "mesh.origin=[0,0]", "mesh.refine=[]", "mesh.spacing=1.0", "load=[]"]
SKIN = 0.15


def broken_sheet(device: str, seed: int = 3):
    """A 16 x 12 m sheet (~250 particles): random displacements, 5 % bonds broken, the part x > 10 m cut
    free (bonds released) and slid 2.5 m over the rest, 0.3 m up (rafting: piled, overlapping particles)."""
    sim = Simulation("default", device=device, overrides=SMALL)
    m, s = sim.model, sim.state
    X, n = m.particle_X, m.particle_count
    rng = np.random.default_rng(seed)
    u = rng.normal(0, 0.05, (n, 3))
    u[:, 2] *= 0.2
    raft = X[:, 0] > 10
    u[raft, 0] -= 2.5
    u[raft, 2] += 0.3
    bs = np.zeros(m.bond_count, np.int32)
    bi, bj = m.host["mesh"].bonds.T
    bs[rng.random(m.bond_count) < 0.05] = BOND_BROKEN
    bs[raft[bi] != raft[bj]] = BOND_RELEASED
    s.bond_state.assign(bs)
    s.particle_u.assign(u.astype(np.float32))
    return m, s


def facet_set(facets) -> set:
    """Stored check facets (a, b, c, d, e) as a set independent of vertex and row order."""
    return {(tuple(sorted(f[:3])), tuple(sorted(f[3:]))) for f in np.asarray(facets).tolist()}


def pair_set(pairs) -> set:
    return set(map(tuple, np.asarray(pairs).tolist()))


@pytest.mark.parametrize("backend", available_backends())
def test_flat_lattice_is_not_degenerate(backend):
    """Exactly coplanar, co-circular input (a regular lattice at rest): no flat tetrahedra, every particle
    connects to a far point, the face adjacency is a closed manifold, and no dynamic bond is within reach."""
    mesh = regular_triangular_lattice(12.0, 10.0, 1.0)
    x = np.zeros((mesh.node_count, 3))
    x[:, :2] = mesh.points
    cx = extended_complex(x, backend, spacing=1.0)
    assert cx.flat_count() == 0
    jittered = extended_complex(x, backend, jitter=1e-6, spacing=1.0)  # the optional input jitter
    assert jittered.flat_count() == 0 and len(jittered.tets) >= len(cx.tets)
    assert cx.far_connected_fraction() == 1.0
    # Every interior face is shared by exactly two tetrahedra: neighbour of neighbour is self.
    t, k = np.nonzero(cx.neighbors >= 0)
    back = cx.neighbors[cx.neighbors[t, k]]
    assert (back == t[:, None]).any(axis=1).all()
    dyn = dynamic_bonds(cx, mesh.bonds)
    r = np.full(mesh.node_count, 0.5)
    assert not within_reach(dyn, x, r, SKIN).any()


def test_backends_agree_and_neighbors_match_scipy():
    """Points in general position: every installed backend gives the same Delaunay edges; our face
    adjacency equals Qhull's."""
    from scipy.spatial import Delaunay

    rng = np.random.default_rng(0)
    x = np.column_stack([rng.uniform(0, 10, 300), rng.uniform(0, 8, 300), rng.normal(0, 0.2, 300)])
    edges = {b: pair_set(extended_complex(x, b, jitter=0).edges()) for b in available_backends()}
    ref = edges["scipy"]
    for b, e in edges.items():
        assert e == ref, b
    for b in available_backends():  # backend adjacency (TetGen's face list) = our face sort
        cx = extended_complex(x, b)
        assert np.array_equal(cx.neighbors, face_neighbors(cx.tets)), b
    q = np.random.default_rng(1).random((200, 3))
    d = Delaunay(q)
    ours = face_neighbors(d.simplices.astype(np.int32))
    assert np.array_equal(ours, d.neighbors)


def test_no_missed_contacts_on_broken_sheet(device):
    """Rafted, broken sheet: every brute-force pair within reach is a candidate (closure on), and no pair
    in contact is missing from static bonds + candidates; without closure the Delaunay edges alone lack a
    few in-reach pairs (and at most one touching pair)."""
    m, s = broken_sheet(device)
    brute = BruteForceFinder(SKIN).build(m, s, allocate_candidates(m.particle_count, 64, device))
    ref = pair_set(brute.pairs())
    f = DelaunayFinder(SKIN)
    cand = f.build(m, s, allocate_candidates(m.particle_count, 64, device))
    got = pair_set(cand.pairs())
    assert ref <= got and got <= ref  # same set as brute force (candidates outside reach are never kept)
    assert missed_contacts(m, s, cand) == 0
    assert f.last["dynamic_count"] > f.last["in_range_count"] > 0
    plain = DelaunayFinder(SKIN, closure=False)
    cand0 = plain.build(m, s, allocate_candidates(m.particle_count, 64, device))
    # The Delaunay graph alone misses in-reach pairs, and may miss a touching one (a pile decides which
    # diagonal of a co-spherical set is an edge: 0 or 1 here, depending on the node numbering).
    assert missed_contacts(m, s, cand0) <= 1
    assert len(ref - pair_set(cand0.pairs())) > 0
    # Same candidate bond ids as brute force (broken-not-released bonds carry their id).
    bid = dict(zip(map(tuple, brute.pairs().tolist()), brute.pair_bond.numpy()[:brute.pair_count()]))
    for p, b in zip(map(tuple, cand.pairs().tolist()), cand.pair_bond.numpy()[:cand.pair_count()]):
        assert bid[p] == b


def test_check_predicate_signs():
    """The device predicate: inside/outside the circumsphere, either vertex order, d <-> e symmetry,
    tangled tets, and five coplanar points (a tie, never a violation)."""
    a, b, c, d = [0, 0, 0], [1, 0, 0], [0, 1, 0], [0.2, 0.2, 1.0]
    near, far = [0.3, 0.3, -0.1], [0.3, 0.3, -5.0]
    cases = [([a, b, c, d, near], 1), ([a, b, c, d, far], 0), ([b, a, c, d, near], 1), ([b, a, c, d, far], 0),
             ([a, b, c, near, d], 1), ([a, b, c, far, d], 0), ([a, b, c, d, [0.3, 0.3, 0.5]], 1),
             ([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0], [0.5, -0.5, 0]], 0)]
    got = facet_violations(np.array([p for p, _ in cases], float))
    assert got.tolist() == [v for _, v in cases]


def test_check_flags_delaunay_break_not_rigid_motion(device):
    """Built state: not stale. Rigid translation (twice its length below the skin): neither check fires. A particle
    pushed into its neighbour's pile: the device Delaunay check fires."""
    m, s = broken_sheet(device)
    f = DelaunayFinder(SKIN)
    cand = f.build(m, s, allocate_candidates(m.particle_count, 64, device))
    assert not f.is_stale(m, s, cand)
    u0 = s.particle_u.numpy()
    s.particle_u.assign(u0 + np.array([0.03, -0.02, 0.01], np.float32))
    assert not f.delaunay_stale(m, s, cand)
    assert not f.is_stale(m, s, cand)
    # 0.5 m: still Delaunay. The far points stay put, so a large translation is not rigid for the
    # extended complex (on this sheet ~0.75-1 m flag, depending on direction and node numbering).
    s.particle_u.assign(u0 + np.array([0.3, 0.4, 0.0], np.float32))
    assert not f.delaunay_stale(m, s, cand)
    assert f.is_stale(m, s, cand)  # ...but the displacement safety net fires
    # Move one rafted particle (not on the sheet's edge) next to a particle of the lower layer it is not
    # joined to. (The edge row is left out: with the ring of far points it is inside the complex, and a
    # 1 m jump there is the displacement check's case; on the two-point complex its hull facets fired.)
    X = m.particle_X
    x = X + u0
    fired = 0
    inner = (X[:, 0] > 12) & (X[:, 0] < 15) & (X[:, 1] > 2) & (X[:, 1] < 10)
    for k in np.nonzero(inner)[0][:8]:
        j = int(np.argsort(((x[:, :2] - x[k, :2]) ** 2).sum(axis=1))[3])
        u = u0.copy()
        u[k] = (x[j] + np.array([0.25, 0.1, 0.2]) - X[k]).astype(np.float32)
        s.particle_u.assign(u)
        fired += f.delaunay_stale(m, s, cand)
    assert fired >= 6
    assert time_check(f, m, s, cand, repeat=3) > 0


def test_tangential_springs_survive_rebuild(device):
    """store_pairs through a Delaunay rebuild: persisting pairs keep their tangential spring, new ones start
    at zero."""
    m, s = broken_sheet(device)
    f = DelaunayFinder(SKIN)
    cand = f.build(m, s, allocate_candidates(m.particle_count, 64, device))
    pairs = cand.pairs()
    slip = np.zeros((cand.capacity, 3), np.float32)
    slip[:len(pairs), 0] = np.arange(len(pairs)) + 1.0
    cand.pair_slip.assign(slip)
    before = {p: v for p, v in zip(map(tuple, pairs.tolist()), slip[:len(pairs), 0])}
    u = s.particle_u.numpy()
    u[m.particle_X[:, 0] > 10, 0] -= 0.4  # the raft slides on: pairs change
    s.particle_u.assign(u)
    cand = f.build(m, s, cand)
    after = cand.pairs()
    kept = 0
    for p, v in zip(map(tuple, after.tolist()), cand.pair_slip.numpy()[:len(after), 0]):
        if p in before:
            assert v == before[p]
            kept += 1
        else:
            assert v == 0.0
    assert 0 < kept < len(after)
    assert cand.stats["rebuild_count"] == 2 and cand.stats["bytes_moved"] > 0


def test_make_finder_and_stats(tmp_path, device):
    """make_finder('delaunay'), the dynamic.csv series and both plots (Agg)."""
    m, s = broken_sheet(device)
    f = make_finder("delaunay", SKIN)
    assert isinstance(f, DelaunayFinder)
    cand = f.build(m, s, allocate_candidates(m.particle_count, 16, device))
    row = dynamic_bond_stats(m, s, cand, f)
    assert row["dynamic_count"] >= row["in_range_count"] >= row["contact_count"] > 0
    assert 0 < row["dynamic_fraction"] and row["rebuild_count"] == 1 and row["rebuild_wall_s"] > 0
    series = DynamicSeries()
    for t in (0.0, 1.0):
        s.time = t
        series.record(m, s, cand, f)
    path = series.write(tmp_path / "dynamic.csv")
    d = read_dynamic_csv(path)
    assert d["time"].tolist() == [0.0, 1.0]
    plot_dynamic_count(path, static_count=m.bond_count, out=tmp_path / "count.png")
    x = m.particle_X + s.particle_u.numpy()
    plot_dynamic_map(x, cand.pairs(), m.host["mesh"].bonds, s.bond_state.numpy(), out=tmp_path / "map.png")
    assert (tmp_path / "count.png").stat().st_size > 0 and (tmp_path / "map.png").stat().st_size > 0


def test_closure_recovers_contacts_in_piles(device):
    """Strongly piled particles (0.4 m random displacements, 30 % bonds released): the Delaunay edges alone
    miss some touching pairs (a third particle inside the pair's diametral sphere); the two-hop closure
    recovers every one, and the candidates equal the brute-force set."""
    m, s = broken_sheet(device)
    n = m.particle_count
    rng = np.random.default_rng(7)
    u = s.particle_u.numpy().astype(np.float64) + rng.normal(0, 0.4, (n, 3)) * [1, 1, 0.5]
    s.particle_u.assign(u.astype(np.float32))
    bs = s.bond_state.numpy()
    bs[rng.random(len(bs)) < 0.3] = BOND_RELEASED
    s.bond_state.assign(bs)
    plain = DelaunayFinder(SKIN, closure=False).build(m, s, allocate_candidates(n, 64, device))
    assert missed_contacts(m, s, plain) > 0
    f = DelaunayFinder(SKIN)
    cand = f.build(m, s, allocate_candidates(n, 64, device))
    assert missed_contacts(m, s, cand) == 0
    brute = BruteForceFinder(SKIN).build(m, s, allocate_candidates(n, 64, device))
    assert pair_set(cand.pairs()) == pair_set(brute.pairs())
    assert f.last["closure_count"] > 0


def test_simulation_with_delaunay_matches_grid(rafting_pieces):
    """The run loop with contact.detection = 'delaunay': the rafting pieces move as with the hash grid
    (same contacts), with zero missed contacts along the way; a checkpoint restore rebuilds the same
    check data."""
    runs = {}
    for detection in ("grid", "delaunay"):
        sim, _ = rafting_pieces(detection)
        missed = 0
        for _ in range(2):
            sim.advance(0.1)
            missed += missed_contacts(sim.model, sim.state, sim.candidates)
        runs[detection] = (sim, missed)
    (grid, _), (dela, missed) = runs["grid"], runs["delaunay"]
    assert missed == 0
    assert np.allclose(dela.positions, grid.positions, atol=1e-4)
    assert dela.candidates.stats["rebuild_count"] >= 2
    facets = facet_set(dela.finder.facets.numpy())
    dela.restore_extra_state(dela.extra_state())
    assert facet_set(dela.finder.facets.numpy()) == facets  # same check data (order may differ after a repair)


def test_dynamic_bond_breakdown(device):
    """The breakdown of the finder's dynamic bonds adds up, and matches a direct count: on the rafted sheet
    the pairs across the cut (raft over sheet) join different pieces, pairs inside the raft one piece."""
    from rmib.dynamic.stats import dynamic_bond_breakdown
    from rmib.io.results import piece_sizes

    m, s = broken_sheet(device)
    f = DelaunayFinder(SKIN)
    f.build(m, s, allocate_candidates(m.particle_count, 64, device))
    row = dynamic_bond_breakdown(m, s, f)
    assert row["dynamic_count"] == f.last["dynamic_count"] > 0
    assert row["same_piece_count"] + row["other_piece_count"] == row["dynamic_count"]
    n = m.particle_count
    i, j = f._dynamic_keys // n, f._dynamic_keys % n
    labels = piece_sizes(n, m.host["mesh"].bonds, s.bond_state.numpy() == 0)["labels"]
    assert row["other_piece_count"] == int((labels[i] != labels[j]).sum()) > 0
    raft = m.particle_X[:, 0] > 10
    assert row["other_piece_count"] >= int((raft[i] != raft[j]).sum())  # the cut separates pieces
    lo, med, p90, hi = row["length_quantiles_m"]
    assert 0 < lo <= med <= p90 <= hi
