"""The flip repair's compiled parts (Warp): the float64 predicates (also used by flips.scan_kernel, the
full pass over every tetrahedron) and the flip loop itself (`lawson_kernel`, `untangle_kernel`: one
thread, since every flip depends on the ones before it). The full pass lives in flips.py so that a run
on a GPU compiles only it, not the loop, for the GPU.

The flip loop runs on the CPU whatever the simulation's device: it is serial and latency-bound, and its
data (the complex) lives on the host. In Python it cost ~0.56 ms a flip, ~125 s of the thesis' 70 s run.

Exactness without big integers on the device: a predicate the float64 filter cannot decide is looked up
in `answers` (kind, vertex ids, sign); when it is not there the kernel writes the request into `state`,
sets ST_NEED_EXACT and returns *before changing anything for the facet at hand*; the host decides it
exactly (flips.py: integer arithmetic), appends the answer and launches again, and the loop resumes from
its queue where it stopped. ST_GROW asks for more tetrahedron or log capacity in the same way. Every
mutation goes through `_replace`, which refuses while a request is pending, so a facet is either flipped
with all its predicates decided or not touched.

The loop keeps the order of the Python loop it replaced in session 9 (a LIFO queue of faces; the faces
that could not flip wait and are retried once others flipped; 2-3, 3-2 and 4-4 flips as described in
flips.py), which gave identical flips, tetrahedra and edge logs on every input compared.
"""

from __future__ import annotations

import warp as wp

wp.set_module_options({"enable_backward": False})

ORIENT_ERR = 1e-13
"Relative error bound of the float64 orientation, times its permanent (Shewchuk's ~1.6e-15, x60)."
INSPHERE_ERR = 2e-13
"Relative error bound of the float64 insphere determinant, times its permanent (Shewchuk's ~3.6e-15, x55)."

# Kinds of exact question (answers[:, 0], state[S_REQ]).
Q_ORIENT = wp.constant(0)
Q_INSPHERE = wp.constant(1)
Q_FOLDED = wp.constant(2)
ANSWER_COLUMNS = 7
"kind, five vertex ids (-1 unused), the answer (a sign, or 1/0 for Q_FOLDED)."

# state[] fields
S_STATUS = wp.constant(0)
S_SIZE = wp.constant(1)
S_FLIPS = wp.constant(2)
S_F23 = wp.constant(3)
S_F32 = wp.constant(4)
S_F44 = wp.constant(5)
S_CUR = wp.constant(6)
S_QLEN = wp.constant(7)  # and 8: the two queue rows' lengths
S_PROGRESS = wp.constant(9)
S_DEGENERATE = wp.constant(10)
S_PHASE = wp.constant(11)
S_FINAL_I = wp.constant(12)
S_NLOG = wp.constant(13)
S_REQ = wp.constant(14)  # 14..19: kind, five ids
S_NOUTER = wp.constant(20)
S_MAX_FLIPS = wp.constant(21)
S_CAP = wp.constant(22)
S_NANSWERS = wp.constant(23)
S_ITEM = wp.constant(24)
S_UNTANGLED = wp.constant(25)
S_LOG_CAP = wp.constant(26)
STATE_SIZE = 32
QUEUE_MARGIN = wp.constant(16)
"""Room a flip needs in its queue row: it queues at most 16 faces (a 4-4 flip: 8 on its cavity's boundary, 8
between its new tetrahedra); the loop asks for more (ST_GROW) before a flip that might not fit."""

# state[S_STATUS]
ST_RUNNING = wp.constant(0)
ST_DONE = wp.constant(1)
ST_NEED_EXACT = wp.constant(2)
ST_GROW = wp.constant(3)
ST_HULL = wp.constant(4)
ST_BUDGET = wp.constant(5)
ST_UNFLIPPABLE = wp.constant(6)
ST_DEGENERATE = wp.constant(7)
STATUS_REASON = {4: "hull", 5: "budget", 6: "unflippable", 7: "degenerate"}

# _try_flip's outcome
F23 = wp.constant(1)
F32 = wp.constant(2)
F44 = wp.constant(3)
F_HULL = wp.constant(4)
F_STUCK = wp.constant(5)
F_DEGENERATE = wp.constant(6)

# work[] scratch (one thread: plain offsets into one small array)
W_STAR = wp.constant(0)  # 4: tetrahedra around an edge
W_OLD = wp.constant(4)  # 2: a 2-3 flip's old pair
W_NEW = wp.constant(8)  # 16: new tetrahedra, 4 ids each
W_DEG3 = wp.constant(28)  # 6: edges (u, v) of degree 3
W_OKEY = wp.constant(40)  # 48: outer face keys (sorted triples)
W_ONB = wp.constant(88)  # 16: their outer neighbours
W_OUSED = wp.constant(104)  # 16
W_IKEY = wp.constant(120)  # 48: inner face keys
W_IJK = wp.constant(168)  # 16: their (4 j + k)
W_IUSED = wp.constant(184)  # 16
W_LINK = wp.constant(200)  # 64: links (4 j + k, kind, other) x16, + pad
W_OUTER = wp.constant(264)  # 32: faces to test next (4 t + k)
W_LINKV = wp.constant(296)  # 8: link vertices of a 4-4 flip's edge
WORK_SIZE = 320


# ----------------------------------------------------------------------------------------------
# float64 predicates with a static error bound


@wp.func
def _orient_w(a: wp.vec3d, b: wp.vec3d, c: wp.vec3d, d: wp.vec3d):
    """+1 / -1, or 2 when within the float64 error bound (decided exactly elsewhere)."""
    u = b - a
    v = c - a
    w = d - a
    m1 = v[1] * w[2]
    m2 = v[2] * w[1]
    m3 = v[0] * w[2]
    m4 = v[2] * w[0]
    m5 = v[0] * w[1]
    m6 = v[1] * w[0]
    det = u[0] * (m1 - m2) - u[1] * (m3 - m4) + u[2] * (m5 - m6)
    perm = (wp.abs(u[0]) * (wp.abs(m1) + wp.abs(m2)) + wp.abs(u[1]) * (wp.abs(m3) + wp.abs(m4))
            + wp.abs(u[2]) * (wp.abs(m5) + wp.abs(m6)))
    if wp.abs(det) <= wp.float64(ORIENT_ERR) * perm:
        return 2
    if det > wp.float64(0.0):
        return 1
    return -1


@wp.func
def _det3p(p: wp.vec3d, q: wp.vec3d, r: wp.vec3d):
    """(det [p; q; r], its permanent of absolute values)."""
    qr = q[0] * r[1] - r[0] * q[1]
    pr = p[0] * r[1] - r[0] * p[1]
    pq = p[0] * q[1] - q[0] * p[1]
    qr_p = wp.abs(q[0] * r[1]) + wp.abs(r[0] * q[1])
    pr_p = wp.abs(p[0] * r[1]) + wp.abs(r[0] * p[1])
    pq_p = wp.abs(p[0] * q[1]) + wp.abs(q[0] * p[1])
    return wp.vec2d(p[2] * qr - q[2] * pr + r[2] * pq, wp.abs(p[2]) * qr_p + wp.abs(q[2]) * pr_p + wp.abs(r[2]) * pq_p)


@wp.func
def _insphere_w(a: wp.vec3d, b: wp.vec3d, c: wp.vec3d, d: wp.vec3d, e: wp.vec3d):
    """Sign of the insphere determinant (as flips.insphere_sign), or 2 within the error bound."""
    va = a - e
    vb = b - e
    vc = c - e
    vd = d - e
    la = wp.dot(va, va)
    lb = wp.dot(vb, vb)
    lc = wp.dot(vc, vc)
    ld = wp.dot(vd, vd)
    bcd = _det3p(vb, vc, vd)
    acd = _det3p(va, vc, vd)
    abd = _det3p(va, vb, vd)
    abc = _det3p(va, vb, vc)
    det = -la * bcd[0] + lb * acd[0] - lc * abd[0] + ld * abc[0]
    perm = la * bcd[1] + lb * acd[1] + lc * abd[1] + ld * abc[1]
    if wp.abs(det) <= wp.float64(INSPHERE_ERR) * perm:
        return 2
    if det > wp.float64(0.0):
        return 1
    return -1


@wp.func
def _flat_exactly(a: wp.vec3d, b: wp.vec3d, c: wp.vec3d, d: wp.vec3d):
    """True when the four points share one coordinate exactly (the flat, undisturbed part of a floating
    sheet: equal z): the orientation is then exactly 0, without asking the host."""
    same = bool(False)
    for i in range(3):
        if a[i] == b[i] and a[i] == c[i] and a[i] == d[i]:
            same = True
    return same


@wp.func
def _answer(answers: wp.array2d(dtype=wp.int32), state: wp.array(dtype=wp.int32), kind: int,
            v0: int, v1: int, v2: int, v3: int, v4: int):
    """The exact answer to a question the floats could not decide, or 0 with a request to the host."""
    for i in range(state[S_NANSWERS]):
        if (answers[i, 0] == kind and answers[i, 1] == v0 and answers[i, 2] == v1 and answers[i, 3] == v2
                and answers[i, 4] == v3 and answers[i, 5] == v4):
            return answers[i, 6]
    if state[S_STATUS] == ST_RUNNING:
        state[S_STATUS] = ST_NEED_EXACT
        state[S_REQ] = kind
        state[S_REQ + 1] = v0
        state[S_REQ + 2] = v1
        state[S_REQ + 3] = v2
        state[S_REQ + 4] = v3
        state[S_REQ + 5] = v4
    return 0


@wp.func
def _orient(p: wp.array(dtype=wp.vec3d), answers: wp.array2d(dtype=wp.int32), state: wp.array(dtype=wp.int32),
            a: int, b: int, c: int, d: int):
    s = _orient_w(p[a], p[b], p[c], p[d])
    if s != 2:
        return s
    if _flat_exactly(p[a], p[b], p[c], p[d]):
        return 0
    return _answer(answers, state, Q_ORIENT, a, b, c, d, -1)


@wp.func
def _positive(p: wp.array(dtype=wp.vec3d), answers: wp.array2d(dtype=wp.int32), state: wp.array(dtype=wp.int32),
              work: wp.array(dtype=wp.int32), slot: int):
    """The new tetrahedron in work slot `slot` is strictly positive."""
    o = W_NEW + 4 * slot
    return _orient(p, answers, state, work[o], work[o + 1], work[o + 2], work[o + 3]) > 0


# ----------------------------------------------------------------------------------------------
# Small helpers of the flip loop


@wp.func
def _vertex_sum(tets: wp.array2d(dtype=wp.int32), t: int):
    return tets[t, 0] + tets[t, 1] + tets[t, 2] + tets[t, 3]


@wp.func
def _has(tets: wp.array2d(dtype=wp.int32), t: int, w: int):
    return tets[t, 0] == w or tets[t, 1] == w or tets[t, 2] == w or tets[t, 3] == w


@wp.func
def _sorted3(a: int, b: int, c: int):
    lo = wp.min(a, wp.min(b, c))
    hi = wp.max(a, wp.max(b, c))
    return wp.vec3i(lo, a + b + c - lo - hi, hi)


@wp.func
def _hull_edge(a: int, b: int, c: int, inf: int):
    """A face (a, b, c) that holds INF, rotated cyclically so that INF is last: its (a, b). The face of an
    INF tetrahedron (a, b, INF, d) is violated when the apex beyond lies outside hull facet (a, d, b)."""
    if a == inf:
        return wp.vec2i(b, c)
    if b == inf:
        return wp.vec2i(c, a)
    return wp.vec2i(a, b)


@wp.func
def _put(work: wp.array(dtype=wp.int32), slot: int, tets: wp.array2d(dtype=wp.int32), t: int, w: int, e: int):
    """New tetrahedron in work slot `slot`: t with vertex w replaced by e (keeps its orientation)."""
    for i in range(4):
        v = tets[t, i]
        if v == w:
            v = e
        work[W_NEW + 4 * slot + i] = v


@wp.func
def _facet_violated(tets: wp.array2d(dtype=wp.int32), nbr: wp.array2d(dtype=wp.int32), p: wp.array(dtype=wp.vec3d),
                    inf: int, face_in: wp.array2d(dtype=wp.int32), answers: wp.array2d(dtype=wp.int32),
                    state: wp.array(dtype=wp.int32), t: int, k: int):
    """Face k of t is not locally Delaunay (strictly; a tie is not). A face on the hull (a, b, INF) is
    violated when the apex beyond lies outside the hull facet, or on it folded over (asked exactly)."""
    d = tets[t, k]
    nb = nbr[t, k]
    e = _vertex_sum(tets, nb) - _vertex_sum(tets, t) + d
    if d == inf or e == inf:
        return False
    a = tets[t, face_in[k, 0]]
    b = tets[t, face_in[k, 1]]
    c = tets[t, face_in[k, 2]]
    if a == inf or b == inf or c == inf:
        ab = _hull_edge(a, b, c, inf)
        o = _orient(p, answers, state, ab[0], d, ab[1], e)
        if o > 0:
            return True
        if o == 0:
            return _answer(answers, state, Q_FOLDED, ab[0], ab[1], d, e, -1) == 1
        return False
    s = _insphere_w(p[a], p[b], p[c], p[d], p[e])
    if s == 2:
        s = _answer(answers, state, Q_INSPHERE, a, b, c, d, e)
    return s < 0


@wp.func
def _edge_star(tets: wp.array2d(dtype=wp.int32), nbr: wp.array2d(dtype=wp.int32), work: wp.array(dtype=wp.int32),
               t: int, u: int, v: int, limit: int):
    """Tetrahedra around edge uv, starting at t (which holds it), in order, into work[W_STAR:]; their count,
    or 0 beyond `limit`."""
    p = int(-1)
    q = int(-1)
    for i in range(4):
        w = tets[t, i]
        if w != u and w != v:
            if p == -1:
                p = w
            else:
                q = w
    work[W_STAR] = t
    count = int(1)
    cur = t
    for _ in range(limit + 1):
        ip = int(0)
        for i in range(4):
            if tets[cur, i] == p:
                ip = i
        nxt = nbr[cur, ip]
        if nxt == t:
            return count
        if count >= limit:
            return 0
        work[W_STAR + count] = nxt
        count += 1
        r = int(-1)
        for i in range(4):
            w = tets[nxt, i]
            if w != u and w != v and w != q:
                r = w
        p = q
        q = r
        cur = nxt
    return 0


@wp.func
def _put_key(work: wp.array(dtype=wp.int32), keys_at: int, used_at: int, i: int, key: wp.vec3i):
    """Store face key i (a sorted triple) of a list in work, not yet used."""
    for c in range(3):
        work[keys_at + 3 * i + c] = key[c]
    work[used_at + i] = 0


@wp.func
def _take_key(work: wp.array(dtype=wp.int32), keys_at: int, used_at: int, count: int, key: wp.vec3i):
    """The first unused key equal to `key` among the `count` of a list in work, marked used; or -1."""
    for o in range(count):
        if (work[used_at + o] == 0 and work[keys_at + 3 * o] == key[0] and work[keys_at + 3 * o + 1] == key[1]
                and work[keys_at + 3 * o + 2] == key[2]):
            work[used_at + o] = 1
            return o
    return -1


@wp.func
def _replace(tets: wp.array2d(dtype=wp.int32), nbr: wp.array2d(dtype=wp.int32), alive: wp.array(dtype=wp.int32),
             face_in: wp.array2d(dtype=wp.int32), state: wp.array(dtype=wp.int32), work: wp.array(dtype=wp.int32),
             old_at: int, n_old: int, n_new: int):
    """Replace the tetrahedra work[old_at:old_at + n_old] by the n_new in work[W_NEW:] (covering the same
    region) and relink faces: n_new, or 0 (nothing changed) when the new faces do not close up with the
    old boundary, a question to the host is pending, or the capacity is short (ST_GROW). The new ones get
    ids size.., and the faces on the cavity's boundary, the ones to test next, go to work[W_OUTER:]."""
    if state[S_STATUS] != ST_RUNNING:
        return 0
    n_outer = int(0)
    for a in range(n_old):
        t = work[old_at + a]
        for k in range(4):
            nb = nbr[t, k]
            inside = bool(False)
            for b in range(n_old):
                if work[old_at + b] == nb:
                    inside = True
            if not inside:
                key = _sorted3(tets[t, face_in[k, 0]], tets[t, face_in[k, 1]], tets[t, face_in[k, 2]])
                _put_key(work, W_OKEY, W_OUSED, n_outer, key)
                work[W_ONB + n_outer] = nb
                n_outer += 1
    n_inner = int(0)
    n_link = int(0)
    for j in range(n_new):
        for k in range(4):
            key = _sorted3(work[W_NEW + 4 * j + face_in[k, 0]], work[W_NEW + 4 * j + face_in[k, 1]],
                           work[W_NEW + 4 * j + face_in[k, 2]])
            # an outer face first (kind 0), else a face of an earlier new tetrahedron (kind 1), else keep it
            kind = int(0)
            found = _take_key(work, W_OKEY, W_OUSED, n_outer, key)
            if found < 0:
                kind = 1
                found = _take_key(work, W_IKEY, W_IUSED, n_inner, key)
            if found >= 0:
                work[W_LINK + 3 * n_link] = 4 * j + k
                work[W_LINK + 3 * n_link + 1] = kind
                work[W_LINK + 3 * n_link + 2] = found
                n_link += 1
            else:
                _put_key(work, W_IKEY, W_IUSED, n_inner, key)
                work[W_IJK + n_inner] = 4 * j + k
                n_inner += 1
    for o in range(n_outer):
        if work[W_OUSED + o] == 0:
            return 0  # e.g. a 2-3 flip next to an edge of degree 3: it would duplicate a tetrahedron
    for o in range(n_inner):
        if work[W_IUSED + o] == 0:
            return 0
    size = state[S_SIZE]
    if size + n_new > state[S_CAP] or state[S_NLOG] + 2 > state[S_LOG_CAP]:
        state[S_STATUS] = ST_GROW
        return 0
    for a in range(n_old):
        alive[work[old_at + a]] = 0
    for j in range(n_new):
        for i in range(4):
            tets[size + j, i] = work[W_NEW + 4 * j + i]
        alive[size + j] = 1
    state[S_SIZE] = size + n_new
    n_out = int(0)
    for li in range(n_link):
        jk = work[W_LINK + 3 * li]
        tid = size + (jk >> 2)
        k = jk & 3
        o = work[W_LINK + 3 * li + 2]
        if work[W_LINK + 3 * li + 1] == 1:  # a face between two new tetrahedra
            jko = work[W_IJK + o]
            other = size + (jko >> 2)
            nbr[tid, k] = other
            nbr[other, jko & 3] = tid
        else:
            work[W_OUTER + n_out] = 4 * tid + k
            n_out += 1
            other = work[W_ONB + o]
            nbr[tid, k] = other
            kk = int(0)
            for i in range(4):
                w = tets[other, i]
                if w != work[W_OKEY + 3 * o] and w != work[W_OKEY + 3 * o + 1] and w != work[W_OKEY + 3 * o + 2]:
                    kk = i
            nbr[other, kk] = tid
    state[S_NOUTER] = n_out
    return n_new


@wp.func
def _log_edge(edge_log: wp.array2d(dtype=wp.int32), state: wp.array(dtype=wp.int32), sign: int, i: int, j: int):
    """Edges the flips made (+1) and removed (-1), for the dynamic bonds (capacity checked by _replace)."""
    n = state[S_NLOG]
    edge_log[n, 0] = sign
    edge_log[n, 1] = i
    edge_log[n, 2] = j
    state[S_NLOG] = n + 1


# ----------------------------------------------------------------------------------------------
# The flips


@wp.func
def _flip23(tets: wp.array2d(dtype=wp.int32), nbr: wp.array2d(dtype=wp.int32), alive: wp.array(dtype=wp.int32),
            p: wp.array(dtype=wp.vec3d), inf: int, face_in: wp.array2d(dtype=wp.int32),
            answers: wp.array2d(dtype=wp.int32), state: wp.array(dtype=wp.int32), work: wp.array(dtype=wp.int32),
            edge_log: wp.array2d(dtype=wp.int32), t: int, k: int):
    """2-3 flip of facet k of t when every new tetrahedron is positive: 3, or 0."""
    nb = nbr[t, k]
    d = tets[t, k]
    e = _vertex_sum(tets, nb) - _vertex_sum(tets, t) + d
    if _has(tets, t, inf) or e == inf:
        return 0  # no flips with INF (the hull stays as the far points make it)
    # Replace each facet vertex of t by e in turn (keeps the orientation of the faces it keeps).
    slot = int(0)
    for i in range(4):
        w = tets[t, i]
        if w != d:
            _put(work, slot, tets, t, w, e)
            slot += 1
    for s in range(3):
        if not _positive(p, answers, state, work, s):
            return 0
    work[W_OLD] = t
    work[W_OLD + 1] = nb
    made = _replace(tets, nbr, alive, face_in, state, work, W_OLD, 2, 3)
    if made > 0:
        _log_edge(edge_log, state, 1, d, e)
    return made


@wp.func
def _flip32(tets: wp.array2d(dtype=wp.int32), nbr: wp.array2d(dtype=wp.int32), alive: wp.array(dtype=wp.int32),
            p: wp.array(dtype=wp.vec3d), inf: int, face_in: wp.array2d(dtype=wp.int32),
            answers: wp.array2d(dtype=wp.int32), state: wp.array(dtype=wp.int32), work: wp.array(dtype=wp.int32),
            edge_log: wp.array2d(dtype=wp.int32), t: int, u: int, v: int):
    """3-2 flip removing edge uv of t when it has degree 3 and both new tetrahedra are positive: 2, or 0."""
    if _edge_star(tets, nbr, work, t, u, v, 3) != 3:
        return 0
    if u == inf or v == inf:
        return 0
    r = int(-1)
    for s in range(3):
        x = work[W_STAR + s]
        for i in range(4):
            w = tets[x, i]
            if w != u and w != v:
                if w == inf:
                    return 0  # no flips with INF
                if not _has(tets, t, w):
                    r = w
    _put(work, 0, tets, t, u, r)
    _put(work, 1, tets, t, v, r)
    for s in range(2):
        if not _positive(p, answers, state, work, s):
            return 0
    made = _replace(tets, nbr, alive, face_in, state, work, W_STAR, 3, 2)
    if made > 0:
        _log_edge(edge_log, state, -1, u, v)
    return made


@wp.func
def _flip44(tets: wp.array2d(dtype=wp.int32), nbr: wp.array2d(dtype=wp.int32), alive: wp.array(dtype=wp.int32),
            p: wp.array(dtype=wp.vec3d), inf: int, face_in: wp.array2d(dtype=wp.int32),
            answers: wp.array2d(dtype=wp.int32), state: wp.array(dtype=wp.int32), work: wp.array(dtype=wp.int32),
            edge_log: wp.array2d(dtype=wp.int32), t: int, d: int, e: int, u: int, v: int):
    """4-4 flip: d, e and the facet's edge uv are coplanar, so the 2-3 flip of the facet would make the flat
    tetrahedron uvde. When uv has degree 4 (ring d, c, e, z), its four tetrahedra are replaced by the
    four around de: the 2-2 flip of the planar quad u-d-v-e, with c and z off the plane. The new ones are
    those of t and of the other tetrahedron of the ring that holds d, with u, then v, replaced by e (each
    keeps a face and its side); all must be positive. 4, or 0."""
    if _edge_star(tets, nbr, work, t, u, v, 4) != 4:
        return 0
    n_link = int(0)
    other = int(-1)
    n_other = int(0)
    for s in range(4):
        x = work[W_STAR + s]
        if x != t and _has(tets, x, d):
            other = x
            n_other += 1
        for i in range(4):
            w = tets[x, i]
            if w != u and w != v:
                if w == inf:
                    return 0
                seen = bool(False)
                for j in range(n_link):
                    if work[W_LINKV + j] == w:
                        seen = True
                if not seen:
                    work[W_LINKV + n_link] = w
                    n_link += 1
    if n_link != 4 or n_other != 1:
        return 0
    _put(work, 0, tets, t, u, e)
    _put(work, 1, tets, t, v, e)
    _put(work, 2, tets, other, u, e)
    _put(work, 3, tets, other, v, e)
    for s in range(4):
        if not _positive(p, answers, state, work, s):
            return 0
    made = _replace(tets, nbr, alive, face_in, state, work, W_STAR, 4, 4)
    if made > 0:
        _log_edge(edge_log, state, 1, d, e)
        _log_edge(edge_log, state, -1, u, v)
        # Unlike a 2-3 or 3-2 flip, the faces between the new tetrahedra need not be Delaunay: test them too.
        first = state[S_SIZE] - 4
        n_out = state[S_NOUTER]
        for j in range(4):
            for k in range(4):
                nb = nbr[first + j, k]
                if nb >= first and nb < first + 4:
                    work[W_OUTER + n_out] = 4 * (first + j) + k
                    n_out += 1
        state[S_NOUTER] = n_out
    return made


@wp.func
def _try_flip(tets: wp.array2d(dtype=wp.int32), nbr: wp.array2d(dtype=wp.int32), alive: wp.array(dtype=wp.int32),
              p: wp.array(dtype=wp.vec3d), inf: int, face_in: wp.array2d(dtype=wp.int32),
              answers: wp.array2d(dtype=wp.int32), state: wp.array(dtype=wp.int32), work: wp.array(dtype=wp.int32),
              edge_log: wp.array2d(dtype=wp.int32), t: int, k: int):
    """Flip the violated facet k of t if possible: F23 | F32 | F44, or F_HULL | F_STUCK | F_DEGENERATE."""
    nb = nbr[t, k]
    d = tets[t, k]
    e = _vertex_sum(tets, nb) - _vertex_sum(tets, t) + d
    f = wp.vec3i(0, 0, 0)
    j = int(0)
    for i in range(4):
        w = tets[t, i]
        if w != d:
            f[j] = w
            j += 1
    if f[0] == inf or f[1] == inf or f[2] == inf:
        # The hull is not convex any more: some particle left the far points' hull. Hull flips are not
        # local (a nearly flat hull face can fold over itself unseen), so: rebuild.
        return F_HULL
    # An edge of the facet with degree 3 (third tetrahedron uvde): the 2-3 flip would duplicate that
    # tetrahedron, the 3-2 flip removing the edge is the move.
    n_deg3 = int(0)
    for i in range(3):
        u = f[i]
        v = f[(i + 1) % 3]
        if _edge_star(tets, nbr, work, t, u, v, 3) == 3:
            if work[W_STAR] == nb or work[W_STAR + 1] == nb or work[W_STAR + 2] == nb:
                work[W_DEG3 + 2 * n_deg3] = u
                work[W_DEG3 + 2 * n_deg3 + 1] = v
                n_deg3 += 1
    if n_deg3 == 0:
        if _flip23(tets, nbr, alive, p, inf, face_in, answers, state, work, edge_log, t, k) > 0:
            return F23
    for i in range(n_deg3):
        if _flip32(tets, nbr, alive, p, inf, face_in, answers, state, work, edge_log, t,
                   work[W_DEG3 + 2 * i], work[W_DEG3 + 2 * i + 1]) > 0:
            return F32
    flat = wp.vec3i(0, 0, 0)
    for i in range(3):
        _put(work, 0, tets, t, f[i], e)
        if _orient(p, answers, state, work[W_NEW], work[W_NEW + 1], work[W_NEW + 2], work[W_NEW + 3]) == 0:
            flat[i] = 1
    for i in range(3):
        if flat[i] == 1:
            # uv: the facet's other two vertices, in the facet's order
            u = f[0]
            v = f[2]
            if i == 0:
                u = f[1]
            elif i == 2:
                v = f[1]
            if _flip44(tets, nbr, alive, p, inf, face_in, answers, state, work, edge_log, t, d, e, u, v) > 0:
                return F44
    if flat[0] + flat[1] + flat[2] > 0:
        return F_DEGENERATE
    return F_STUCK


# ----------------------------------------------------------------------------------------------
# The loops (one thread; resumable: all their state is in `state` and `queue`)


@wp.kernel
def lawson_kernel(tets: wp.array2d(dtype=wp.int32), nbr: wp.array2d(dtype=wp.int32), alive: wp.array(dtype=wp.int32),
                  p: wp.array(dtype=wp.vec3d), inf: int, face_in: wp.array2d(dtype=wp.int32),
                  answers: wp.array2d(dtype=wp.int32), state: wp.array(dtype=wp.int32),
                  work: wp.array(dtype=wp.int32), edge_log: wp.array2d(dtype=wp.int32),
                  queue: wp.array2d(dtype=wp.int32)):
    """Flip until every facet is locally Delaunay: pop a face (4 t + k) from queue row S_CUR; flip it if
    violated and queue its cavity's boundary; one that cannot flip waits in the other row and is retried
    when the queue has drained, as long as flips happened since. Ends ST_DONE, or with why not."""
    while state[S_STATUS] == ST_RUNNING:
        cur = state[S_CUR]
        if state[S_PHASE] == 0:
            n = state[S_QLEN + cur]
            if n == 0:
                if state[S_QLEN + 1 - cur] > 0 and state[S_PROGRESS] == 1:
                    state[S_CUR] = 1 - cur  # retry the facets that could not flip, now that others did
                    state[S_PROGRESS] = 0
                else:
                    state[S_PHASE] = 1
                    state[S_FINAL_I] = 0
                continue
            face = queue[cur, n - 1]
            t = face >> 2
            k = face & 3
            if alive[t] == 0:
                state[S_QLEN + cur] = n - 1
                continue
            violated = _facet_violated(tets, nbr, p, inf, face_in, answers, state, t, k)
            if state[S_STATUS] != ST_RUNNING:
                return  # a question to the host: this face again on the next launch
            if not violated:
                state[S_QLEN + cur] = n - 1
                continue
            if n - 1 + QUEUE_MARGIN > queue.shape[1] or state[S_QLEN + 1 - cur] >= queue.shape[1]:
                state[S_STATUS] = ST_GROW  # room for what this face may queue, before it flips
                return
            kind = _try_flip(tets, nbr, alive, p, inf, face_in, answers, state, work, edge_log, t, k)
            if state[S_STATUS] != ST_RUNNING:
                return
            state[S_QLEN + cur] = n - 1
            if kind == F_HULL:
                state[S_STATUS] = ST_HULL
                return
            if kind >= F_STUCK:
                w = 1 - cur
                queue[w, state[S_QLEN + w]] = face
                state[S_QLEN + w] = state[S_QLEN + w] + 1
                if kind == F_DEGENERATE:
                    state[S_DEGENERATE] = 1
                continue
            state[S_PROGRESS] = 1
            state[S_FLIPS] = state[S_FLIPS] + 1
            if kind == F23:
                state[S_F23] = state[S_F23] + 1
            elif kind == F32:
                state[S_F32] = state[S_F32] + 1
            else:
                state[S_F44] = state[S_F44] + 1
            if state[S_FLIPS] > state[S_MAX_FLIPS]:
                state[S_STATUS] = ST_BUDGET
                return
            # The faces between new tetrahedra are Delaunay (of five points in convex position exactly one of
            # the two triangulations is, and the old one was not); test the cavity's boundary.
            n = n - 1
            for i in range(state[S_NOUTER]):
                queue[cur, n] = work[W_OUTER + i]
                n += 1
            state[S_QLEN + cur] = n
        else:  # the queue has drained: is a waiting facet still violated?
            w = 1 - cur
            i = state[S_FINAL_I]
            if i >= state[S_QLEN + w]:
                state[S_STATUS] = ST_DONE
                return
            face = queue[w, i]
            t = face >> 2
            if alive[t] == 1:
                violated = _facet_violated(tets, nbr, p, inf, face_in, answers, state, t, face & 3)
                if state[S_STATUS] != ST_RUNNING:
                    return
                if violated:
                    if state[S_DEGENERATE] == 1:
                        state[S_STATUS] = ST_DEGENERATE
                    else:
                        state[S_STATUS] = ST_UNFLIPPABLE
                    return
            state[S_FINAL_I] = i + 1


@wp.kernel
def untangle_kernel(tets: wp.array2d(dtype=wp.int32), nbr: wp.array2d(dtype=wp.int32), alive: wp.array(dtype=wp.int32),
                    p: wp.array(dtype=wp.vec3d), inf: int, face_in: wp.array2d(dtype=wp.int32),
                    answers: wp.array2d(dtype=wp.int32), state: wp.array(dtype=wp.int32),
                    work: wp.array(dtype=wp.int32), edge_log: wp.array2d(dtype=wp.int32),
                    queue: wp.array2d(dtype=wp.int32)):
    """One round over the inverted tetrahedra queue[0, :S_QLEN]: take each out by the 3-2 flip of one of its
    edges of degree 3 or a 2-3 flip with a neighbour, when the new tetrahedra are positive; S_UNTANGLED
    counts them."""
    while state[S_STATUS] == ST_RUNNING:
        i = state[S_ITEM]
        if i >= state[S_QLEN]:
            state[S_STATUS] = ST_DONE
            return
        t = queue[0, i]
        if alive[t] == 1:
            v0 = tets[t, 0]
            v1 = tets[t, 1]
            v2 = tets[t, 2]
            v3 = tets[t, 3]
            positive = _orient(p, answers, state, v0, v1, v2, v3) > 0
            done = positive
            tet = wp.vec4i(v0, v1, v2, v3)
            for a in range(4):
                for b in range(a + 1, 4):
                    if not done:
                        if _flip32(tets, nbr, alive, p, inf, face_in, answers, state, work, edge_log, t,
                                   tet[a], tet[b]) > 0:
                            done = True
                            state[S_UNTANGLED] = state[S_UNTANGLED] + 1
            for k in range(4):
                if not done:
                    if _flip23(tets, nbr, alive, p, inf, face_in, answers, state, work, edge_log, t, k) > 0:
                        done = True
                        state[S_UNTANGLED] = state[S_UNTANGLED] + 1
            if state[S_STATUS] != ST_RUNNING:
                return
        state[S_ITEM] = i + 1
