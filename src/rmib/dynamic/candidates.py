"""Ice-ice contact candidates: the fixed-capacity device buffers and the finders that fill them.

The contact kernel only ever sees `ContactCandidates` (pairs i < j without an intact bond, plus a
tangential spring per pair). A finder fills the buffers and says, from one device flag, when they go
stale. Three finders sit behind one interface, selected by `contact.detection`:

- `BruteForceFinder` ("brute"): all pairs on the host, O(n^2); the reference for tests.
- `HashGridFinder` ("grid"): a uniform hash grid on the device with a skin (Verlet list).
- `DelaunayFinder` ("delaunay", rmib.dynamic.delaunay): the thesis' dynamic bonds.

A pair is a candidate when |x_j - x_i| < r_i + r_j + skin (r = particle contact radius). Pairs joined by
an intact static bond are left out; pairs whose bond is broken but not yet released carry that bond's id
so the contact kernel can skip them until the bond record is deleted (the broken-bond law handles them).
Correctness of the skin: a bond is released only once pulled apart by h, so with skin <= h a released
pair cannot come back into contact before its two particles have moved the skin between them, which
forces a rebuild.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
import warp as wp

from ..sim.model import BOND_INTACT, BOND_RELEASED, Model, State

wp.set_module_options({"enable_backward": False, "fast_math": True})

INTACT = wp.constant(BOND_INTACT)
RELEASED = wp.constant(BOND_RELEASED)


@dataclass
class ContactCandidates:
    """Device buffers of the candidate pairs; `count`/`overflow` are one-element device arrays."""

    capacity: int
    pair_i: wp.array
    "First particle of each pair, shape (capacity,) int32."
    pair_j: wp.array
    "Second particle (j > i), shape (capacity,) int32."
    pair_bond: wp.array
    "Static bond joining the pair (broken, not yet released) or -1, shape (capacity,) int32."
    pair_slip: wp.array
    "Tangential contact spring [m], shape (capacity,) vec3; survives rebuilds for persisting pairs."
    pair_crush: wp.array
    "Crushed depth of the pair's contact [m] (contact.ice_ice_crushing_pressure), shape (capacity,); survives rebuilds like pair_slip."
    count: wp.array
    "Number of valid pairs, shape (1,) int32 (device-side counter)."
    overflow: wp.array
    "1 when a device build ran out of capacity, shape (1,) int32."
    build_u: wp.array
    "Displacements at the last build [m], shape (n,) vec3 (the skin check)."
    stale: wp.array
    "Set to 1 by the staleness check, shape (1,) int32: the one flag the run loop reads."
    moved: wp.array
    "The displacement check's scratch: largest and second largest |u - build_u|^2 [m^2], count at the largest; (3,) float32."
    stats: dict = field(default_factory=lambda: {"rebuild_count": 0, "rebuild_wall_s": 0.0, "bytes_moved": 0,
                                                 "check_count": 0, "max_count": 0, "repair_count": 0,
                                                 "flip_count": 0, "repair_wall_s": 0.0, "fallback_count": 0,
                                                 "fallback_reasons": {}, "overlap_count": 0, "overlap_blocks": 0,
                                                 "overlap_waits": 0})
    """rebuild_*: full rebuilds; repair_*, flip_count, fallback_*: the Delaunay finder's flip repairs (a
    fallback is a failed repair followed by a rebuild; fallback_reasons counts why); overlap_*: updates
    made while the device stepped on (contact.overlap_updates), the blocks it stepped meanwhile, and how
    many of them the host had to wait for (the old candidates ran out of margin before the update was ready)."""

    @property
    def device(self) -> str:
        return str(self.pair_i.device)

    def pair_count(self) -> int:
        return int(self.count.numpy()[0])

    def pairs(self) -> np.ndarray:
        """Valid pairs as a host (m, 2) int array."""
        m = self.pair_count()
        return np.stack([self.pair_i.numpy()[:m], self.pair_j.numpy()[:m]], axis=1)


def allocate_candidates(particle_count: int, capacity: int, device: str) -> ContactCandidates:
    capacity = max(int(capacity), 16)
    return ContactCandidates(
        capacity=capacity,
        pair_i=wp.zeros(capacity, dtype=wp.int32, device=device),
        pair_j=wp.zeros(capacity, dtype=wp.int32, device=device),
        pair_bond=wp.full(capacity, -1, dtype=wp.int32, device=device),
        pair_slip=wp.zeros(capacity, dtype=wp.vec3, device=device),
        pair_crush=wp.zeros(capacity, dtype=float, device=device),
        count=wp.zeros(1, dtype=wp.int32, device=device),
        overflow=wp.zeros(1, dtype=wp.int32, device=device),
        build_u=wp.zeros(particle_count, dtype=wp.vec3, device=device),
        stale=wp.zeros(1, dtype=wp.int32, device=device),
        moved=wp.zeros(3, dtype=float, device=device),
    )


def pair_bond_ids(model: Model, pairs: np.ndarray, bond_state: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Drop pairs joined by an intact bond; return (kept pairs, bond id or -1 of each)."""
    bonds = model.host["mesh"].bonds
    n = np.int64(model.particle_count)
    key_b = np.minimum(bonds[:, 0], bonds[:, 1]).astype(np.int64) * n + np.maximum(bonds[:, 0], bonds[:, 1])
    order = np.argsort(key_b)
    key_sorted = key_b[order]
    key_p = pairs[:, 0].astype(np.int64) * n + pairs[:, 1]
    pos = np.clip(np.searchsorted(key_sorted, key_p), 0, max(len(key_sorted) - 1, 0))
    hit = (key_sorted[pos] == key_p) if len(key_sorted) else np.zeros(len(key_p), bool)
    bond = np.where(hit, order[pos] if len(order) else -1, -1)
    state = np.where(bond >= 0, bond_state[np.maximum(bond, 0)], BOND_RELEASED)
    keep = state != BOND_INTACT
    bond = np.where(state == BOND_RELEASED, -1, bond)
    return pairs[keep], bond[keep].astype(np.int32)


def store_pairs(cand: ContactCandidates, pairs: np.ndarray, pair_bond: np.ndarray, particle_count: int) -> ContactCandidates:
    """Upload host-found pairs (sorted, i < j), keeping the tangential spring and crushed depth of pairs
    that persist.

    Grows the buffers when needed (a new ContactCandidates is returned in that case)."""
    m = len(pairs)
    old_m = cand.pair_count()
    old_keys = cand.pair_i.numpy()[:old_m].astype(np.int64) * particle_count + cand.pair_j.numpy()[:old_m]
    old_slip = cand.pair_slip.numpy()[:old_m]
    old_crush = cand.pair_crush.numpy()[:old_m]
    if m > cand.capacity:
        grown = allocate_candidates(particle_count, int(1.5 * m) + 16, cand.device)
        grown.stats = cand.stats
        wp.copy(grown.build_u, cand.build_u)
        cand = grown
    keys = pairs[:, 0].astype(np.int64) * particle_count + pairs[:, 1]
    slip = np.zeros((m, 3), np.float32)
    crush = np.zeros(m, np.float32)
    if old_m and m:
        order = np.argsort(old_keys)
        pos = np.clip(np.searchsorted(old_keys[order], keys), 0, old_m - 1)
        hit = old_keys[order][pos] == keys
        slip[hit] = old_slip[order][pos][hit]
        crush[hit] = old_crush[order][pos][hit]
    dev = cand.device
    for dst, src in ((cand.pair_i, pairs[:, 0]), (cand.pair_j, pairs[:, 1]), (cand.pair_bond, pair_bond)):
        if m:
            wp.copy(dst, wp.array(np.asarray(src, np.int32), dtype=wp.int32, device=dev), count=m)
    if m:
        wp.copy(cand.pair_slip, wp.array(slip, dtype=wp.vec3, device=dev), count=m)
        wp.copy(cand.pair_crush, wp.array(crush, dtype=float, device=dev), count=m)
    cand.count.assign(np.array([m], np.int32))
    cand.overflow.zero_()
    cand.stats["bytes_moved"] += int(m * (3 * 4 + 16) + old_m * (2 * 4 + 16))
    cand.stats["max_count"] = max(cand.stats["max_count"], m)
    return cand


# ----------------------------------------------------------------------------------------------
# Kernels shared by the finders


@wp.kernel
def current_positions_kernel(
    particle_X: wp.array(dtype=wp.vec3), particle_u: wp.array(dtype=wp.vec3), x_out: wp.array(dtype=wp.vec3)
):
    i = wp.tid()
    x_out[i] = particle_X[i] + particle_u[i]


# The displacement check (the Verlet-list criterion on pairs): a pair that was beyond reach at the build,
# |x_j - x_i| >= r_i + r_j + skin, can touch only after |du_i| + |du_j| >= skin, so the candidates are stale
# once the two largest displacements since the build add up to more than the skin. Three launches: the
# largest squared displacement, then the largest below it and how many particles reach the largest (a
# tie makes the second as large), then the decision, which also zeroes moved = (largest^2, second^2, count
# at the largest) for the next check.
#
# The flag has two levels (atomic max, so the checks of one block combine): STALE_NOW, the candidates
# could miss a contact in the next step; STALE_SOON, past the early trigger (a fraction `early` of the
# skin), where an update may start on the host while the device steps on with these candidates until
# STALE_NOW (Simulation, contact.overlap_updates). With early = 1 every stale check is STALE_NOW.

STALE_SOON = 1
STALE_NOW = 2


@wp.func
def displacement_sq(i: int, particle_u: wp.array(dtype=wp.vec3), build_u: wp.array(dtype=wp.vec3)):
    d = particle_u[i] - build_u[i]
    return wp.dot(d, d)


@wp.kernel
def largest_displacement_kernel(
    particle_u: wp.array(dtype=wp.vec3),
    build_u: wp.array(dtype=wp.vec3),
    particle_active: wp.array(dtype=wp.int32),
    moved: wp.array(dtype=float),
):
    i = wp.tid()
    if particle_active[i] != 0:
        wp.atomic_max(moved, 0, displacement_sq(i, particle_u, build_u))


@wp.kernel
def second_displacement_kernel(
    particle_u: wp.array(dtype=wp.vec3),
    build_u: wp.array(dtype=wp.vec3),
    particle_active: wp.array(dtype=wp.int32),
    moved: wp.array(dtype=float),
):
    i = wp.tid()
    if particle_active[i] != 0:
        dd = displacement_sq(i, particle_u, build_u)
        if dd < moved[0]:
            wp.atomic_max(moved, 1, dd)
        else:
            wp.atomic_add(moved, 2, 1.0)


@wp.kernel
def pair_moved_beyond_kernel(moved: wp.array(dtype=float), skin: float, early: float,
                             stale_out: wp.array(dtype=wp.int32)):
    """Flag when the two largest displacements since the build add up to more than the skin (STALE_NOW),
    or to more than early x skin (STALE_SOON)."""
    second = moved[1]
    if moved[2] > 1.5:
        second = moved[0]
    total = wp.sqrt(moved[0]) + wp.sqrt(second)
    if total > skin:
        wp.atomic_max(stale_out, 0, 2)
    elif total > early * skin:
        wp.atomic_max(stale_out, 0, 1)
    for k in range(3):  # ready for the next check (saves a memset node per block in a graph)
        moved[k] = 0.0


@wp.kernel
def grid_pairs_kernel(
    grid: wp.uint64,
    x: wp.array(dtype=wp.vec3),
    radius: wp.array(dtype=float),
    particle_active: wp.array(dtype=wp.int32),
    neighbor_offsets: wp.array(dtype=wp.int32),
    neighbor_index: wp.array(dtype=wp.int32),
    neighbor_bond: wp.array(dtype=wp.int32),
    bond_state: wp.array(dtype=wp.int32),
    query_radius: float,
    skin: float,
    capacity: int,
    # Out:
    pair_i: wp.array(dtype=wp.int32),
    pair_j: wp.array(dtype=wp.int32),
    pair_bond: wp.array(dtype=wp.int32),
    count: wp.array(dtype=wp.int32),
    overflow: wp.array(dtype=wp.int32),
):
    i = wp.tid()
    if particle_active[i] == 0:
        return
    xi = x[i]
    query = wp.hash_grid_query(grid, xi, query_radius)
    j = int(0)
    while wp.hash_grid_query_next(query, j):
        if j > i and particle_active[j] != 0:
            reach = radius[i] + radius[j] + skin
            if wp.length_sq(x[j] - xi) < reach * reach:
                bond = int(-1)
                for e in range(neighbor_offsets[i], neighbor_offsets[i + 1]):
                    if neighbor_index[e] == j:
                        bond = neighbor_bond[e]
                keep = int(1)
                if bond >= 0:
                    s = bond_state[bond]
                    if s == INTACT:
                        keep = 0
                    elif s == RELEASED:
                        bond = -1
                if keep != 0:
                    k = wp.atomic_add(count, 0, 1)
                    if k < capacity:
                        pair_i[k] = i
                        pair_j[k] = j
                        pair_bond[k] = bond
                    else:
                        overflow[0] = 1


# ----------------------------------------------------------------------------------------------
# Finders


class CandidateFinder(Protocol):
    """Fills ContactCandidates and tells when they are stale (one device flag per check)."""

    name: str

    def build(self, model: Model, state: State, cand: ContactCandidates) -> ContactCandidates:
        """Full rebuild at the current state; may return grown buffers. Resets the staleness reference."""

    def is_stale(self, model: Model, state: State, cand: ContactCandidates) -> bool:
        """Cheap device check: must the candidates be rebuilt before the next step?"""

    def launch_check(self, model: Model, state: State, cand: ContactCandidates) -> None:
        """is_stale's device part: launches that set cand.stale[0] = 1 (no host read: a graph captures it)."""

    def read_stale(self, cand: ContactCandidates) -> bool:
        """is_stale's host part: the flag that launch_check left (one device sync; the launcher counts the
        check in cand.stats)."""


class SkinFinder:
    """Base of the Verlet-list finders: stale once two particles may have closed the skin between them (the two
    largest displacements since the build add up to more than the skin)."""

    name = "skin"

    overlaps = False
    "Whether compute_update is host work that can run while the device steps (the Delaunay repair)."

    def __init__(self, skin: float, early: float = 1.0):
        self.skin = float(skin)
        if not 0.0 < early <= 1.0:
            raise ValueError(f"contact.early_trigger = {early}: allowed 0 < early_trigger <= 1")
        self.early = float(early)
        "Fraction of the skin at which the check says STALE_SOON (1: never before STALE_NOW)."

    def is_stale(self, model: Model, state: State, cand: ContactCandidates) -> bool:
        return self.stale_level(model, state, cand) != 0

    def stale_level(self, model: Model, state: State, cand: ContactCandidates) -> int:
        """The whole check from the host: 0, STALE_SOON or STALE_NOW."""
        cand.stale.zero_()
        self.launch_check(model, state, cand)
        cand.stats["check_count"] += 1
        return self.read_level(cand)

    def launch_check(self, model: Model, state: State, cand: ContactCandidates) -> None:
        """The displacement check into cand.stale (no host read): the two largest displacements since the
        build add up to more than the skin."""
        n, dev, moved = model.particle_count, model.device, cand.moved  # zero: allocated so, reset by the last kernel
        for kernel in (largest_displacement_kernel, second_displacement_kernel):
            wp.launch(kernel, dim=n, device=dev, inputs=[state.particle_u, cand.build_u, state.particle_active],
                      outputs=[moved])
        wp.launch(pair_moved_beyond_kernel, dim=1, device=dev, inputs=[moved, self.skin, self.early],
                  outputs=[cand.stale])

    def read_stale(self, cand: ContactCandidates) -> bool:
        return self.read_level(cand) != 0

    def read_level(self, cand: ContactCandidates) -> int:
        """The level launch_check left: 0, STALE_SOON or STALE_NOW (one device sync)."""
        return int(cand.stale.numpy()[0])

    # An update in three parts, so that the host work can run while the device steps on with the old
    # candidates (Simulation, contact.overlap_updates): begin_update reads what it needs from the device,
    # compute_update touches no device array of the simulation, finish_update installs the result at the
    # state then current. Here (device finders) everything is done by finish_update, as a rebuild.

    def begin_update(self, model: Model, state: State, cand: ContactCandidates, overlapped: bool = False):
        return None

    def compute_update(self, model: Model, job):
        return job

    def finish_update(self, model: Model, state: State, cand: ContactCandidates, job) -> ContactCandidates:
        return self.build(model, state, cand)

    def update(self, model: Model, state: State, cand: ContactCandidates) -> ContactCandidates:
        """Stale candidates updated at the current state (the three parts in a row)."""
        job = self.compute_update(model, self.begin_update(model, state, cand))
        return self.finish_update(model, state, cand, job)

    def _mark_built(self, state: State, cand: ContactCandidates, wall_s: float) -> None:
        wp.copy(cand.build_u, state.particle_u)
        cand.stats["rebuild_count"] += 1
        cand.stats["rebuild_wall_s"] += wall_s


def host_positions(model: Model, state: State) -> np.ndarray:
    return model.particle_X + state.particle_u.numpy().astype(np.float64)


class BruteForceFinder(SkinFinder):
    """All pairs within reach, on the host in blocks (O(n^2)): the reference the other finders are tested on."""

    name = "brute"

    def build(self, model: Model, state: State, cand: ContactCandidates) -> ContactCandidates:
        import time

        t0 = time.perf_counter()
        x = host_positions(model, state)
        r = model.host["contact_radius"]
        active = state.particle_active.numpy() != 0
        pairs = all_pairs_within(x, r, self.skin, active)
        pairs, bond = pair_bond_ids(model, pairs, state.bond_state.numpy())
        cand = store_pairs(cand, pairs, bond, model.particle_count)
        self._mark_built(state, cand, time.perf_counter() - t0)
        return cand


def all_pairs_within(x: np.ndarray, r: np.ndarray, skin: float, active: np.ndarray | None = None,
                     block: int = 1024) -> np.ndarray:
    """Pairs i < j with |x_j - x_i| < r_i + r_j + skin, by brute force, sorted (host, float64)."""
    n = len(x)
    out = []
    for a in range(0, n, block):
        xa = x[a:a + block]
        d2 = ((xa[:, None, :] - x[None, :, :]) ** 2).sum(axis=2)
        reach = r[a:a + block, None] + r[None, :] + skin
        ii, jj = np.nonzero(d2 < reach**2)
        ii = ii + a
        keep = jj > ii
        out.append(np.stack([ii[keep], jj[keep]], axis=1))
    pairs = np.concatenate(out) if out else np.zeros((0, 2), np.int64)
    if active is not None and len(pairs):
        pairs = pairs[active[pairs[:, 0]] & active[pairs[:, 1]]]
    order = np.lexsort((pairs[:, 1], pairs[:, 0]))
    return pairs[order].astype(np.int64)


class HashGridFinder(SkinFinder):
    """Device search on a uniform hash grid (cells = the largest reach). The found pairs are sorted on the
    host, so the force accumulation order, hence a CPU run, is deterministic and restarts exactly."""

    name = "grid"

    def __init__(self, skin: float, early: float = 1.0):
        super().__init__(skin, early)
        self.grid = None

    def build(self, model: Model, state: State, cand: ContactCandidates) -> ContactCandidates:
        import time

        t0 = time.perf_counter()
        dev, n = model.device, model.particle_count
        if self.grid is None:
            self.grid = wp.HashGrid(128, 128, 8, device=dev)
            self.x = wp.zeros(n, dtype=wp.vec3, device=dev)
            self.found = wp.zeros(1, dtype=wp.int32, device=dev)
            self.overflow = wp.zeros(1, dtype=wp.int32, device=dev)
            self.scratch_capacity = cand.capacity
        wp.launch(current_positions_kernel, dim=n, device=dev, inputs=[model.particle_X_device, state.particle_u],
                  outputs=[self.x])
        reach = 2.0 * model.contact_radius_max + self.skin
        self.grid.build(self.x, reach)
        while True:
            self.found.zero_()
            self.overflow.zero_()
            scratch = [wp.empty(self.scratch_capacity, dtype=wp.int32, device=dev) for _ in range(3)]
            wp.launch(grid_pairs_kernel, dim=n, device=dev,
                      inputs=[self.grid.id, self.x, model.particle_contact_radius, state.particle_active,
                              model.neighbor_offsets, model.neighbor_index, model.neighbor_bond, state.bond_state,
                              reach, self.skin, self.scratch_capacity],
                      outputs=[*scratch, self.found, self.overflow])
            m = int(self.found.numpy()[0])
            if m <= self.scratch_capacity:
                break
            self.scratch_capacity = int(1.5 * m) + 16
        pi, pj, pb = (a.numpy()[:m] for a in scratch)
        order = np.lexsort((pj, pi))
        cand = store_pairs(cand, np.stack([pi[order], pj[order]], axis=1), pb[order], n)
        self._mark_built(state, cand, time.perf_counter() - t0)
        return cand


def make_finder(detection: str, skin: float, delaunay_gate: str = "known", early: float = 1.0
                ) -> CandidateFinder | None:
    if detection == "none":
        return None
    if detection == "brute":
        return BruteForceFinder(skin, early)
    if detection == "grid":
        return HashGridFinder(skin, early)
    if detection == "delaunay":
        from .delaunay import DelaunayFinder

        return DelaunayFinder(skin, gate=delaunay_gate, early=early)
    raise ValueError(f"contact.detection = '{detection}': allowed 'grid', 'brute', 'delaunay', 'none'")


__all__ = ["STALE_NOW", "STALE_SOON", "ContactCandidates", "CandidateFinder", "BruteForceFinder", "HashGridFinder", "SkinFinder",
           "allocate_candidates", "all_pairs_within", "make_finder", "pair_bond_ids", "store_pairs"]
