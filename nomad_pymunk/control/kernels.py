"""Optional compiled kernels for the controller's hot loops, with numba: the echo
placement and the echo map's per-scan insertion and carving (:mod:`.echomap`), the via
points' hulls and chain and the clusters' components (:mod:`.viapoints`), the planner's
clearance of a candidate and the new echoes' distance to the path (:mod:`.planner`), the
path follower's step, eq. (13) and (15) (:mod:`.tracking`), the ring's avoidance sum,
eq. (2)-(3), and forward gap (:mod:`.avoidance`), and the navigator's per-tick passes over
the ring: the beams its floor plan explains, the C_s guard's echo arcs and speed cap, the
blind and nearest-echo tests (:mod:`.navigator`).

These loops run over a few hundred cells and a dozen echoes, or a hundred hull points:
numpy's per-call overhead or Python's per-step cost, not the arithmetic, is their cost
(and numba's: a boxed array it returns costs about 0.7 us, so the per-tick kernels write
into arrays their callers pass and return counts).
When `numba <https://numba.pydata.org>`_ is installed (``pip install '.[fast]'``) and
``NOMAD_PYMUNK_JIT`` is not ``0``, :func:`.jit.kernels` hands this module to the callers,
which then run these kernels in place of their numpy / Python code (the code CI runs).
The two give the same floats bit for bit: the kernels do the same IEEE operations in the
same order (``+ - * /``, ``abs``, ``min`` / ``max`` with Python's choice on ties,
comparisons, Python's float ``%``, and the C library's ``hypot``, ``cos``, ``sin``,
``tan``, ``exp``, ``atan2`` and ``sqrt``, which numpy's ``np.hypot``, ``np.sin`` and
``np.cos`` (float64: MCL's motion, tests/test_mcl_fastpaths.py), Python's ``math``
trigonometry and ``exp`` and Python's complex ``abs`` call too). Python's ``math.hypot``
is another algorithm: the kernels use :func:`..pyhypot.py_hypot`, its exact copy.
numpy's ``arctan2`` (its own SIMD version) is not the C library's, so the values it gives
are computed by the callers and passed in. tests/test_kernels.py compares both paths when
numba is present.

This module imports numba; :func:`.jit.kernels` imports it on first use only. numba
compiles each kernel on its first call and caches it beside this file (or in its user
cache when that is read-only): the first call in a process costs numba's start-up, about
0.5-1 s.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from ..pyhypot import py_hypot

_jit = numba.njit(cache=True, nogil=True)


@_jit
def scan_pairs(dr: np.ndarray, alive: np.ndarray, sig: np.ndarray, reach: np.ndarray,
               cx: np.ndarray, cy: np.ndarray, pts: np.ndarray, rng: np.ndarray,
               sg: np.ndarray, dist: np.ndarray, vague_ratio: float, tan_half: float,
               cell: float, reach_max: float
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """:meth:`.echomap.EchoMap._scan_pairs` over ``n`` cells (the map's arrays sliced to
    its ``n``) and ``k`` echoes: (explaining cells, their ptr (k + 1), replaced cells,
    their ptr (k + 1)), the same floats compared in the same way, the pairs in the same
    order (by echo, then by cell)."""
    n, k = dr.size, rng.size
    ep = np.zeros(k + 1, np.int64)
    rp = np.zeros(k + 1, np.int64)
    if n == 0 or k == 0:
        return np.empty(0, np.int64), ep, np.empty(0, np.int64), rp
    lim = reach_max
    dmin, dmax = dist[0], dist[0]
    for j in range(k):
        lim = max(lim, 0.05 + 0.03 * rng[j], max(sg[j], rng[j] * tan_half) + cell)
        dmin, dmax = min(dmin, dist[j]), max(dmax, dist[j])
    lim = lim * (1.0 + 1e-9)
    lo, hi = dmin - lim, dmax + lim
    cols = np.empty(n, np.int64)
    m = 0
    for c in range(n):
        if alive[c] and dr[c] >= lo and dr[c] <= hi:
            cols[m] = c
            m += 1
    ec = np.empty(m * k, np.int64)
    rc = np.empty(m * k, np.int64)
    ne = nr = 0
    for j in range(k):
        vs, sj, dj = vague_ratio * sg[j], sg[j], dist[j]
        tol = 0.05 + 0.03 * rng[j]
        arc = max(sg[j], rng[j] * tan_half) + cell
        px, py = pts[j, 0], pts[j, 1]
        for q in range(m):
            c = cols[q]
            ad = abs(dr[c] - dj)
            e0 = sig[c] <= vs and ad <= tol
            r0 = vague_ratio * sig[c] >= sj and ad <= reach[c] + 1e-9
            if not (e0 or r0):
                continue
            lat = math.hypot(cx[c] - px, cy[c] - py)
            if e0 and lat <= arc:
                ec[ne] = c
                ne += 1
            if r0 and lat <= reach[c]:
                rc[nr] = c
                nr += 1
        ep[j + 1] = ne
        rp[j + 1] = nr
    return ec[:ne], ep, rc[:nr], rp


@_jit
def carve_near(ranges: np.ndarray, fresh: np.ndarray, max_range: float, turret: float,
               tol_abs: float, tol_rel: float, map_range: float, n: int, cxa: np.ndarray,
               cya: np.ndarray, alive: np.ndarray, best: np.ndarray, x: float, y: float,
               dr: np.ndarray, near: np.ndarray, ox: np.ndarray, oy: np.ndarray,
               beams: np.ndarray, short: np.ndarray) -> tuple[int, int]:
    """The first half of :meth:`.echomap.EchoMap.carve` over the first ``n`` cells (of the
    map's whole arrays): the beams that carve (fresh, an echo) into ``beams`` and their
    ``short`` (m) into ``short`` (both (nb,)); if there are any (else nothing more
    written), every cell's distance from (x, y) written into ``dr`` (m), and the cells
    alive, nearer than the largest ``short`` and the map range, and seen only from farther
    than they are now into ``near``, with their offsets from (x, y) into ``ox``, ``oy``
    (m; all (n,)). Returns how many beams and how many cells."""
    nb = ranges.size
    no_echo = max_range - 1e-6
    b = 0
    for i in range(nb):
        if fresh[i] and ranges[i] < no_echo:
            reach = ranges[i] + turret
            beams[b] = i
            short[b] = reach - tol_abs - tol_rel * reach
            b += 1
    if b == 0:
        return 0, 0
    limit = map_range + turret
    smax = short[0]
    for i in range(1, b):
        smax = max(smax, short[i])
    if smax < limit:  # Python's min(limit, smax)
        limit = smax
    m = 0
    for i in range(n):
        dx, dy = cxa[i] - x, cya[i] - y
        d = math.hypot(dx, dy)
        dr[i] = d
        if alive[i] and d < limit and best[i] + turret > d:
            near[m], ox[m], oy[m] = i, dx, dy
            m += 1
    return b, m


@_jit
def carve_through(near: np.ndarray, ang: np.ndarray, dr: np.ndarray, sig: np.ndarray,
                  fov: float, th: float, bearings: np.ndarray, beams: np.ndarray, nb: int,
                  short: np.ndarray, alive: np.ndarray) -> int:
    """The second half of :meth:`.echomap.EchoMap.carve`: delete (``alive`` False) the
    cells of ``near`` (their bearings ``ang`` from the robot, rad, by numpy's arctan2;
    distances ``dr`` and lateral uncertainties ``sig``, m) that lie inside a carving beam's
    cone (``beams[:nb]``, axes ``th + bearings``, cones ``fov`` wide, rad) with their
    uncertainty (as an angle, at most :meth:`.echomap.EchoMap._spare_max`'s, rad) to spare,
    nearer than that beam's ``short`` (m); returns how many."""
    m = 0
    two_pi = 2.0 * np.pi
    spare_max = 0.5 * (fov - 2.0 * math.pi / bearings.size)  # EchoMap._spare_max
    if not spare_max > 0.0:  # Python's max(0.0, spare_max)
        spare_max = 0.0
    half_fov = 0.5 * fov
    axes = np.empty(nb)
    for b in range(nb):
        axes[b] = th + bearings[beams[b]]
    for q in range(near.size):
        d = dr[near[q]]
        w = min(sig[near[q]] / max(d, 1e-9), spare_max)
        for b in range(nb):
            if not d < short[b]:  # the cheap test first (the same verdict)
                continue
            da = abs(np.remainder(ang[q] - axes[b] + np.pi, two_pi) - np.pi)
            if da + w < half_fov:
                alive[near[q]] = False
                m += 1
                break
    return m


@_jit
def add_echoes(w: np.ndarray, wx: np.ndarray, wy: np.ndarray, best: np.ndarray,
               sig: np.ndarray, alive: np.ndarray, cx: np.ndarray, cy: np.ndarray,
               reach: np.ndarray, dr: np.ndarray, firm: np.ndarray, n: int, pts: np.ndarray,
               rng: np.ndarray, sg: np.ndarray, order: np.ndarray, judged: int, slot: np.ndarray,
               group: np.ndarray, rx: float, ry: float, vague_ratio: float, tan_half: float,
               cell: float, reach_max: float, new: np.ndarray, opened: np.ndarray
               ) -> tuple[int, float, int, int]:
    """:meth:`.echomap.EchoMap.add` on the map's arrays (whole capacity, written in place;
    ``n`` cells in use), when no eviction can happen: the echoes ``order[:judged]`` as
    :meth:`_add_scan` adds them (the pair tests of :func:`scan_pairs` against the cells as
    they were before the scan, each echo in turn skipped if explained, else stored into
    its cell (:meth:`_insert` and :meth:`_store`'s arithmetic), then replacing), then the
    firm ones ``order[judged:]`` as :meth:`_add_firm` does (stored, no tests; their
    cells marked ``firm``, whose replacement reach is then ``2 cell``). Each
    echo's distance from the robot (rx, ry), m, is Python's ``math.hypot``
    (:func:`..pyhypot.py_hypot`). The dictionary from cell keys to slots stays in
    Python: ``slot`` (k,) is the slot of the cell of the echo ``order[p]``, -1 for a key
    not in the map, and ``group`` (k,) the first position with the same new key.
    Writes the echoes that opened an empty cell into ``new`` (k, 2) and, per cell opened
    at ``n`` and beyond, the position whose key it has into ``opened`` (k,). Returns the
    new ``n``, the new reach bound, the cells replaced and how many echoes went into
    ``new``."""
    k = order.size
    jp = np.empty((judged, 2))
    jr = np.empty(judged)
    js = np.empty(judged)
    dist = np.empty(judged)
    for p in range(judged):
        j = order[p]
        jp[p, 0], jp[p, 1], jr[p], js[p] = pts[j, 0], pts[j, 1], rng[j], sg[j]
        dist[p] = py_hypot(pts[j, 0] - rx, pts[j, 1] - ry)
    ec, ep, rc, rp = scan_pairs(dr[:n], alive[:n], sig[:n], reach[:n], cx[:n], cy[:n], jp,
                                jr, js, dist, vague_ratio, tan_half, cell, reach_max)
    cap = w.size
    stored = np.zeros(cap, np.bool_)  # in the scan's ``now``: stored into by this scan
    dead = np.zeros(cap, np.bool_)  # deleted by this scan and not stored since
    changed = np.zeros(cap, np.bool_)
    now = np.empty(k, np.int64)  # the cells stored into, in order
    n_now = 0
    alloc = np.full(k, -1, np.int64)  # per group leader: the slot it opened
    q = 0
    n0 = n
    replaced = 0
    for p in range(k):
        j = order[p]
        px, py, r, s = pts[j, 0], pts[j, 1], rng[j], sg[j]
        if p < judged:
            dj = dist[p]
            skip = False
            for e in range(ep[p], ep[p + 1]):
                if not changed[ec[e]]:
                    skip = True  # explained by a cell the scan has not changed
                    break
            if skip:
                continue
            if n_now:
                vs, tol, arc = vague_ratio * s, 0.05 + 0.03 * r, max(s, r * tan_half) + cell
                for t in range(n_now):
                    c = now[t]
                    if (sig[c] <= vs and abs(dr[c] - dj) <= tol
                            and math.hypot(cx[c] - px, cy[c] - py) <= arc and not dead[c]):
                        skip = True  # explained by a cell this scan stored into
                        break
                if skip:
                    continue
        # _insert
        wj = 1.0 / (r * r + 0.01)
        i = slot[p]
        if i < 0:
            g = group[p]
            i = alloc[g]
            if i < 0:
                i = n
                n += 1
                alloc[g] = i
                opened[i - n0] = p
        if not alive[i]:  # a key not in the map, or a cell deleted since
            alive[i] = True
            firm[i] = p >= judged
            new[q, 0], new[q, 1] = px, py
            q += 1
            tw, twx, twy, tb, ts = wj, wj * px, wj * py, r, s
        else:
            if p >= judged:
                firm[i] = True
            tw, twx, twy = w[i] + wj, wx[i] + wj * px, wy[i] + wj * py
            tb, ts = min(best[i], r), min(sig[i], s)
        # _store
        ccx, ccy = twx / tw, twy / tw
        w[i], wx[i], wy[i], best[i], sig[i], cx[i], cy[i] = tw, twx, twy, tb, ts, ccx, ccy
        rch = 2.0 * cell if firm[i] else max(ts, tb * tan_half) + 2.0 * cell
        reach[i] = rch
        if rch > reach_max:
            reach_max = rch
        dr[i] = math.hypot(ccx - rx, ccy - ry)
        if p >= judged:
            continue  # a firm echo: it replaces nothing
        if not stored[i]:
            stored[i] = True
            now[n_now] = i
            n_now += 1
        dead[i] = False
        changed[i] = True
        # replacing: the cells the scan has not changed, then those it stored into
        for e in range(rp[p], rp[p + 1]):
            c = rc[e]
            if not changed[c]:
                alive[c] = False
                dead[c] = True
                changed[c] = True
                replaced += 1
        for t in range(n_now):
            c = now[t]
            if (c != i and vague_ratio * sig[c] >= s
                    and math.hypot(cx[c] - px, cy[c] - py) <= reach[c] and not dead[c]):
                alive[c] = False
                dead[c] = True
                replaced += 1
    return n, reach_max, replaced, q


@_jit
def key_find(tkx: np.ndarray, tky: np.ndarray, tslot: np.ndarray, kx: int, ky: int) -> int:
    """The slot of the cell key (kx, ky) in the open-addressing table (``tkx``, ``tky``,
    ``tslot``; a power of two long, ``tslot`` -1 where empty, at most half full) that
    :meth:`.echomap.EchoMap._add_jit` keeps beside its dictionary of keys, or ``-1 - h``
    when the key is not in it, ``h`` the empty place where it would go."""
    mask = tslot.size - 1
    h = ((kx * 0x9E3779B1) ^ (ky * 0x85EBCA77)) & mask
    while tslot[h] >= 0:
        if tkx[h] == kx and tky[h] == ky:
            return tslot[h]
        h = (h + 1) & mask
    return -1 - h


@_jit
def key_table(keys: np.ndarray, tkx: np.ndarray, tky: np.ndarray, tslot: np.ndarray) -> None:
    """Fill the empty table (``tslot`` all -1) with the cell keys ``keys`` (n, 2), key i at
    slot i (:func:`key_find`)."""
    for i in range(keys.shape[0]):
        h = -1 - key_find(tkx, tky, tslot, keys[i, 0], keys[i, 1])
        tkx[h], tky[h], tslot[h] = keys[i, 0], keys[i, 1], i


@_jit
def add_keyed(w: np.ndarray, wx: np.ndarray, wy: np.ndarray, best: np.ndarray,
              sig: np.ndarray, alive: np.ndarray, cx: np.ndarray, cy: np.ndarray,
              reach: np.ndarray, dr: np.ndarray, firm: np.ndarray, n: int, pts: np.ndarray,
              rng: np.ndarray, sg: np.ndarray, fe: np.ndarray, inv: float, tkx: np.ndarray,
              tky: np.ndarray, tslot: np.ndarray, rx: float, ry: float, vague_ratio: float,
              tan_half: float, cell: float, reach_max: float, new: np.ndarray,
              okeys: np.ndarray) -> tuple[int, float, int, int]:
    """:func:`add_echoes` with the cells looked up here: the echoes not firm (``fe`` (k,)
    bool False) first, then the firm ones, in their order; each echo's cell key
    ``(floor(x inv), floor(y inv))`` (``inv`` the caller's ``1 / cell``, 1/m, as
    :meth:`.echomap.EchoMap._insert` keys it), its slot from the key table (:func:`key_find`;
    -1 for a key not in the map, the echoes of one new key grouped under the first). The
    cells opened go into the table, and their keys, in slot order, into ``okeys`` (k, 2).
    Returns what :func:`add_echoes` returns."""
    k = rng.size
    order = np.empty(k, np.int64)
    judged = 0
    for j in range(k):
        if not fe[j]:
            order[judged] = j
            judged += 1
    p = judged
    for j in range(k):
        if fe[j]:
            order[p] = j
            p += 1
    kx = np.empty(k, np.int64)
    ky = np.empty(k, np.int64)
    slot = np.empty(k, np.int64)
    group = np.empty(k, np.int64)
    for p in range(k):
        j = order[p]
        a, b = math.floor(pts[j, 0] * inv), math.floor(pts[j, 1] * inv)
        kx[p], ky[p] = a, b
        i = key_find(tkx, tky, tslot, a, b)
        group[p] = p
        if i >= 0:
            slot[p] = i
            continue
        slot[p] = -1
        for q in range(p):  # the first echo of the scan with this new key
            if slot[q] < 0 and kx[q] == a and ky[q] == b:
                group[p] = q
                break
    opened = np.empty(k, np.int64)
    n1, reach_max, replaced, q = add_echoes(
        w, wx, wy, best, sig, alive, cx, cy, reach, dr, firm, n, pts, rng, sg, order,
        judged, slot, group, rx, ry, vague_ratio, tan_half, cell, reach_max, new, opened)
    for i in range(n, n1):
        p = opened[i - n]
        a, b = kx[p], ky[p]
        okeys[i - n, 0], okeys[i - n, 1] = a, b
        h = -1 - key_find(tkx, tky, tslot, a, b)
        tkx[h], tky[h], tslot[h] = a, b, i
    return n1, reach_max, replaced, q


@_jit
def ring_sum(r: np.ndarray, b: np.ndarray, phi: float, turret: float, max_range: float,
             d_oa: float, eps: float) -> tuple[float, float, float]:
    """The per-beam loop of :func:`.avoidance.ring_avoidance` (eq. (2)-(3)): the summed
    away vectors (sx, sy), 1/m^2, and the nearest echo's distance from the robot centre,
    m (inf: none), over ranges ``r`` (m) and bearings ``b`` (rad) at heading ``phi``
    (rad). ``(d + eps) ** 3`` is Python's float power, the C library's ``pow``."""
    sx = sy = 0.0
    d_min = math.inf
    no_echo = max_range - 1e-6
    for i in range(r.size):
        if r[i] >= no_echo:
            continue
        d = r[i] + turret
        if d < d_min:
            d_min = d
        if d >= d_oa:
            continue
        w = (d_oa - d) / math.pow(d + eps, 3.0)  # eq. (2)
        if w > 0.0:
            a = phi + b[i] + math.pi
            sx += w * math.cos(a)
            sy += w * math.sin(a)
    return sx, sy, d_min


@_jit
def forward_gap(r: np.ndarray, b: np.ndarray, turret: float, max_range: float, fov: float,
                half_width: float) -> float:
    """:func:`.avoidance.forward_gap` of ranges ``r`` (m) and bearings ``b`` (rad), the
    cone geometry of :func:`.avoidance._gap_geometry` computed per beam (the same floats);
    m, inf if nothing is in the strip."""
    half = 0.5 * fov
    no_echo = max_range - 1e-6
    best = math.inf
    for i in range(r.size):
        bw = (b[i] + math.pi) % (2.0 * math.pi) - math.pi  # geometry.wrap_angle
        lo = bw - half
        bs = lo if lo > 0.0 else 0.0  # Python's max(0.0, lo)
        hi = bw + half
        if hi < bs:  # Python's min(bs, hi)
            bs = hi
        c = math.cos(bs)
        if not c > 0.0 or r[i] >= no_echo:
            continue
        d = r[i] + turret
        if d * abs(math.sin(bs)) < half_width:
            g = d * c
            if g < best:
                best = g
    return best


@_jit
def hidden_beams(r: np.ndarray, b: np.ndarray, x: float, y: float, th: float, turret: float,
                 max_range: float, off: np.ndarray, grid: np.ndarray, x0: float, y0: float,
                 res: float, tol0: float, slack: float, hide: np.ndarray) -> int:
    """The beams :meth:`.navigator.Navigator._hide_mapped` hides, into ``hide`` (bool, the
    size of ``r``); returns how many. Ranges ``r`` (m) and bearings ``b`` (rad) at the pose
    ``x, y`` (m), ``th`` (rad); ``off``: the arc's offsets across the cone (rad); ``grid``:
    the route map's distance field (origin ``x0, y0``, cells of ``res``, m) read as
    :meth:`.route.RouteMap.clearance_at` reads it (:func:`_bilinear_at`). A beam with an echo
    is hidden when the least clearance over its arc points ``(x + (r + turret) cos(th + b +
    o), ...)`` is below ``tol0 + slack (r + turret)``, numpy's ``min`` (a nan wins). The
    numpy code's floats in its order, for a beam with no echo nothing (its row is masked
    there)."""
    no_echo = max_range - 1e-6
    count = 0
    for i in range(r.size):
        hide[i] = False
        if not r[i] < no_echo:
            continue
        d = r[i] + turret
        base = th + b[i]
        best = np.inf
        for k in range(off.size):
            a = base + off[k]
            px = x + d * math.cos(a)
            py = y + d * math.sin(a)
            c = _bilinear_at(grid, (py - y0) / res - 0.5, (px - x0) / res - 0.5, -1.0)
            if c < best or c != c:
                best = c
                if c != c:
                    break
        if best < tol0 + slack * d:
            hide[i] = True
            count += 1
    return count


@_jit
def echo_arcs(r: np.ndarray, b: np.ndarray, fresh: np.ndarray, x: float, y: float,
              th: float, turret: float, max_range: float, off: np.ndarray,
              out: np.ndarray) -> int:
    """:func:`.navigator.echo_arcs` into ``out`` ((n k, 2) for n beams and k offsets
    ``off``, rad): the arc points of the fresh readings with an echo, in beam order, the
    numpy code's floats; returns how many rows it wrote."""
    no_echo = max_range - 1e-6
    m = 0
    for i in range(r.size):
        if not (r[i] < no_echo and fresh[i]):
            continue
        d = r[i] + turret
        base = th + b[i]
        for k in range(off.size):
            a = base + off[k]
            out[m, 0] = x + d * math.cos(a)
            out[m, 1] = y + d * math.sin(a)
            m += 1
    return m


@_jit
def keep_speed(points: np.ndarray, x: float, y: float, c: float, s: float, target: float,
               floor: float, decel: float, rate: float) -> float:
    """:func:`.navigator.keep_speed` over echo ``points`` ((k, 2), m) at the position ``x,
    y`` (m) with the heading's cosine and sine ``c, s``: the same floats (the minimum of
    each set as numpy's ``min``, a nan wins), m/s, inf when no point constrains."""
    gap = np.inf
    cap = np.inf
    n_out = n_in = 0
    for q in range(points.shape[0]):
        dx, dy = points[q, 0] - x, points[q, 1] - y
        a = c * dx + s * dy
        lat = c * dy - s * dx
        if not a > 0.0:
            continue
        r = math.hypot(a, lat)
        if r >= target and abs(lat) < target:
            g = a - math.sqrt(target * target - lat * lat)
            if n_out == 0 or g < gap or g != g:
                if gap == gap:
                    gap = g
            n_out += 1
        elif r < target:
            e = r - floor
            if 0.0 >= e:  # numpy's maximum(0.0, e): 0.0 on ties, a nan passes
                e = 0.0
            v = rate * e * r / a
            if n_in == 0 or v < cap or v != v:
                if cap == cap:
                    cap = v
            n_in += 1
    best = math.inf
    if n_out:
        best = math.sqrt(2.0 * decel * max(0.0, gap))
    if n_in:
        best = min(best, cap)
    return best


@_jit
def nearest_echo(r: np.ndarray, max_range: float) -> float:
    """The least of the ranges ``r`` (m) below ``max_range - 1e-6`` (an echo), inf when
    none: :meth:`.navigator.Navigator._c_s_force`'s ``ranges[echo].min()``."""
    no_echo = max_range - 1e-6
    best = np.inf
    for i in range(r.size):
        if r[i] < no_echo and r[i] < best:
            best = r[i]
    return best


@_jit
def blind_ahead(r: np.ndarray, b: np.ndarray, lim: float, bearing: float) -> bool:
    """:func:`.navigator.blind_ahead`: a range ``r`` (m) at most ``lim`` on a beam whose
    bearing ``b`` (rad, wrapped as :func:`..geometry.wrap_angle`, Python's float %) is
    within ``bearing`` of the heading."""
    for i in range(r.size):
        if r[i] <= lim and abs((b[i] + math.pi) % (2.0 * math.pi) - math.pi) <= bearing:
            return True
    return False


@_jit
def upper_chain(sx: np.ndarray, sy: np.ndarray) -> np.ndarray:
    """The monotone chain of :func:`.viapoints.upper_hull` over points already sorted by
    x, then by y falling (``sx``, ``sy``, m): the upper hull's vertices (m, 2), the same
    cross products and the same pops."""
    n = sx.size
    hx = np.empty(n)
    hy = np.empty(n)
    m = 0
    last_x = 0.0
    for q in range(n):
        px, py = sx[q], sy[q]
        if q > 0 and px == last_x:  # of points with equal x only the first (highest)
            continue
        last_x = px
        while m >= 2:
            ax, ay, bx, by = hx[m - 2], hy[m - 2], hx[m - 1], hy[m - 1]
            if (bx - ax) * (py - ay) - (by - ay) * (px - ax) >= 0.0:  # b not above a->p
                m -= 1
            else:
                break
        hx[m] = px
        hy[m] = py
        m += 1
    out = np.empty((m, 2))
    for i in range(m):
        out[i, 0] = hx[i]
        out[i, 1] = hy[i]
    return out


@_jit
def _hull_of(px: np.ndarray, py: np.ndarray) -> np.ndarray:
    """:func:`.viapoints.upper_hull` of the points (px, py), m: ``np.lexsort((-py, px))``'s
    permutation (two stable sorts, the minor key first), then :func:`upper_chain`."""
    o1 = np.argsort(-py, kind="mergesort")
    o2 = np.argsort(px[o1], kind="mergesort")
    order = o1[o2]
    return upper_chain(px[order], py[order])


@_jit
def via_hull(cluster: np.ndarray, sign: float, ring: np.ndarray, length: float,
             x_min: float) -> np.ndarray:
    """The taut string of :func:`.viapoints.via_points` before its simplification: the
    upper hull of the start, the goal and the upper hull's vertices of ``cluster`` (n, 2;
    y times ``sign``) dilated by ``ring`` (the arc's offsets, numpy's cos and sin, m) and
    kept with x in (x_min, length - x_min); the same points in the same order, m."""
    n = cluster.shape[0]
    cx = np.empty(n)
    cy = np.empty(n)
    for i in range(n):
        cx[i] = cluster[i, 0] * 1.0
        cy[i] = cluster[i, 1] * sign
    core = _hull_of(cx, cy)
    k, a = core.shape[0], ring.shape[0]
    ax = np.empty(2 + k * a)
    ay = np.empty(2 + k * a)
    ax[0], ay[0], ax[1], ay[1] = 0.0, 0.0, length, 0.0
    m = 2
    for i in range(k):
        for j in range(a):
            x = core[i, 0] + ring[j, 0]
            if x > x_min and x < length - x_min:
                ax[m] = x
                ay[m] = core[i, 1] + ring[j, 1]
                m += 1
    return _hull_of(ax[:m], ay[:m])


@_jit
def simplify_chain(chain: np.ndarray, tol: float) -> np.ndarray:
    """:func:`.viapoints.simplify_chain`: drop the interior vertex of the polyline
    ``chain`` (n, 2; m) nearest the chord of its neighbours while one lies within ``tol``
    (m), the same distances (Python's ``math.hypot``: :func:`..pyhypot.py_hypot`) and
    the same choices (the first of equal distances)."""
    m = chain.shape[0]
    xs = chain[:, 0].copy()
    ys = chain[:, 1].copy()
    while m > 2:
        best, k = tol, -1
        for i in range(1, m - 1):
            ax, ay, bx, by, cx, cy = xs[i - 1], ys[i - 1], xs[i], ys[i], xs[i + 1], ys[i + 1]
            den = py_hypot(cx - ax, cy - ay)
            if den <= 0.0:
                continue
            dist = abs((cx - ax) * (by - ay) - (cy - ay) * (bx - ax)) / den
            if dist < best:
                best, k = dist, i
        if k < 0:
            break
        for i in range(k, m - 1):
            xs[i], ys[i] = xs[i + 1], ys[i + 1]
        m -= 1
    out = np.empty((m, 2))
    for i in range(m):
        out[i, 0], out[i, 1] = xs[i], ys[i]
    return out


@_jit
def via_points(cluster: np.ndarray, sign: float, ring: np.ndarray, length: float,
               x_min: float, simplify: float) -> np.ndarray:
    """:func:`.viapoints.via_points` after its ``sign``: :func:`via_hull`, then
    :func:`simplify_chain` (if ``simplify`` > 0, m), the interior vertices, their y times
    ``sign`` (and x times 1.0, as numpy's ``inner * [1, sign]``), m."""
    hull = via_hull(cluster, sign, ring, length, x_min)
    if simplify > 0.0:
        hull = simplify_chain(hull, simplify)
    k = max(hull.shape[0] - 2, 0)
    out = np.empty((k, 2))
    for i in range(k):
        out[i, 0] = hull[i + 1, 0] * 1.0
        out[i, 1] = hull[i + 1, 1] * sign
    return out


#: Above this many echoes :func:`spline_clearance` (all pairs) gives way to the KD tree.
CLEARANCE_MAX_ECHOES = 512


@_jit
def spline_clearance(sx: np.ndarray, scored: np.ndarray, kx: np.ndarray, c: np.ndarray,
                     pts: np.ndarray) -> tuple[np.ndarray, float]:
    """:meth:`.planner._PlanProblem.score`: the natural spline (knots ``kx``, coefficients
    ``c`` (4, n - 1), :class:`.spline.NaturalSpline`) sampled at ``sx`` (its floats: the
    same piece, the same sum of powers), and the least distance from a ``scored`` sample
    to the echoes ``pts`` (k, 2), m (inf if none is scored). The KD tree's nearest
    distance is ``sqrt((0 + dx^2) + dy^2)`` of the nearest pair (scipy's squared distance,
    then its root), and the least root is the root of the least square, so taking all
    pairs gives the same float."""
    n, pieces = sx.size, c.shape[1]
    samp = np.empty((n, 2))
    best = np.inf
    for q in range(n):
        x = sx[q]
        # np.searchsorted(kx, x, side="right") - 1, clipped to the pieces
        i = 0
        while i < kx.size and kx[i] <= x:
            i += 1
        i = min(max(i - 1, 0), pieces - 1)
        t = x - kx[i]
        t2 = t * t
        y = ((0.0 + c[3, i]) + c[2, i] * t) + c[1, i] * t2 + c[0, i] * (t2 * t)
        samp[q, 0] = x
        samp[q, 1] = y
        if scored[q]:
            for j in range(pts.shape[0]):
                dx, dy = x - pts[j, 0], y - pts[j, 1]
                d2 = (0.0 + dx * dx) + dy * dy
                if d2 < best:
                    best = d2
    return samp, math.sqrt(best) if best < np.inf else np.inf



@_jit
def _bilinear_at(grid: np.ndarray, r: float, c: float, cval: float) -> float:
    """One point of :func:`bilinear` (row ``r``, column ``c``, cells)."""
    ny, nx = grid.shape
    if not (r >= 0.0 and r <= ny - 1 and c >= 0.0 and c <= nx - 1):
        return cval
    fr, fc = math.floor(r), math.floor(c)
    i, j = int(fr), int(fc)
    wr0 = 1.0 - (r - fr)
    wr1 = 1.0 - wr0
    wc0 = 1.0 - (c - fc)
    wc1 = 1.0 - wc0
    i1, j1 = i + 1, j + 1
    if i1 >= ny:  # on the last row: scipy's mirror, weight 0
        i1 = ny - 2 if ny > 1 else 0
    if j1 >= nx:
        j1 = nx - 2 if nx > 1 else 0
    t = 0.0
    t += grid[i, j] * wr0 * wc0
    t += grid[i, j1] * wr0 * wc1
    t += grid[i1, j] * wr1 * wc0
    t += grid[i1, j1] * wr1 * wc1
    return t


@_jit
def bilinear(grid: np.ndarray, rows: np.ndarray, cols: np.ndarray, cval: float,
             out: np.ndarray) -> np.ndarray:
    """``scipy.ndimage.map_coordinates(grid, [rows, cols], order=1, mode="constant",
    cval=cval)`` into ``out`` (float64, the size of ``rows``), for
    :meth:`.route.RouteMap.clearance_at`: the same floats, by scipy's own arithmetic
    (``ni_interpolation.c``, ``ni_splines.c``): a coordinate outside ``[0, size - 1]`` (or
    nan) reads ``cval``; the weights are ``w0 = 1 - (x - floor(x))`` and ``w1 = 1 - w0``;
    the neighbour past the last row or column (a coordinate exactly on it, weight 0) is
    the mirrored one; the sum runs from 0.0 over the four corners, last axis fastest, each
    ``(value * w_row) * w_col``. ``grid`` is (rows, cols) float64, coordinates in cells
    (cell centres on the integers)."""
    for k in range(rows.size):
        out[k] = _bilinear_at(grid, rows[k], cols[k], cval)
    return out


@_jit
def first_surface(grid: np.ndarray, x0: float, y0: float, res: float, px: np.ndarray,
                  py: np.ndarray, ux: np.ndarray, uy: np.ndarray, r: np.ndarray,
                  step: float, out: np.ndarray) -> np.ndarray:
    """:func:`.routewidth.ray_lengths` on a map's distance field ``grid`` (cell (i, j)
    centred at ``(x0 + (j + 0.5) res, y0 + (i + 0.5) res)``, m): for each point
    ``(px, py)`` (m, world) and direction ``(ux, uy)``, the distance (m) along the ray to
    the field's first zero crossing among the samples ``r`` (m), ``out`` (points,
    directions). The samples are those the numpy code reads, ``p + r u`` then
    :meth:`.route.RouteMap.clearance_at`'s arithmetic (:func:`_bilinear_at`, cval -1), and
    the crossing is interpolated as it is there; a ray stops at its first sample at or
    below 0, since the samples past it do not change its length."""
    for a in range(px.size):
        for b in range(ux.size):
            first = -1
            d_prev = 0.0
            d_hit = 0.0
            for m in range(r.size):
                qx = px[a] + r[m] * ux[b]
                qy = py[a] + r[m] * uy[b]
                d = _bilinear_at(grid, (qy - y0) / res - 0.5, (qx - x0) / res - 0.5, -1.0)
                if d <= 0.0:
                    first = m
                    d_hit = d
                    break
                d_prev = d
            if first < 0:
                out[a, b] = np.inf
            elif first == 0:
                out[a, b] = 0.0
            else:
                frac = d_prev / (d_prev - d_hit) if d_prev > d_hit else 1.0
                out[a, b] = r[first - 1] + frac * step
    return out


@_jit
def march(flat: np.ndarray, pw: int, x0: float, y0: float, inv: float, hi_x: float,
          hi_y: float, ox: np.ndarray, oy: np.ndarray, ux: np.ndarray, uy: np.ndarray,
          zmax: float, half: float, res: float, steps: int) -> np.ndarray:
    """:meth:`..localization.likelihood.SonarLikelihood._march`: the expected range (m) of
    each beam (M,), the least over its cone's K directions ``(ux, uy)`` (M, K) from the
    mounts ``(ox, oy)`` (M,), sphere-traced on the padded float32 field ``flat`` (row
    length ``pw``; world (x0, y0) m, ``inv`` cells per m, cells clipped to [0, hi]). The
    numpy code's floats step for step: the point ``t u + o`` in cells, truncated to its
    cell, the float32 distance compared and stepped in float64; a direction stops when it
    reads less than ``half`` or reaches ``zmax`` (after that the numpy code leaves its t
    as it is), at most ``steps`` steps."""
    m, k = ux.shape
    out = np.empty(m)
    for a in range(m):
        best = np.inf
        for b in range(k):
            t = 0.0
            for _ in range(steps):
                gx = (t * ux[a, b] + ox[a] - x0) * inv + 1.0
                gy = (t * uy[a, b] + oy[a] - y0) * inv + 1.0
                gx = min(max(gx, 0.0), hi_x)
                gy = min(max(gy, 0.0), hi_y)
                d = np.float64(flat[int(gy) * pw + int(gx)])
                if not (d >= half and t < zmax):
                    break
                t += max(d - res, half)
            best = min(best, min(t, zmax))
        out[a] = best
    return out


@_jit
def cone_min(flat: np.ndarray, pw: int, hi_x: float, hi_y: float, inside: bool,
             c: np.ndarray, s: np.ndarray, px: np.ndarray, py: np.ndarray, ex: np.ndarray,
             ey: np.ndarray, out: np.ndarray) -> np.ndarray:
    """The gather of :meth:`..localization.likelihood.SonarLikelihood.log_likelihood`:
    for each beam m and particle n the least distance (m, float32) over the K cone
    directions of the end point ``(c ex - s ey + px, s ex + c ey + py)`` (cells, float32
    as numpy computes it, in its order), clipped to the padded raster [0, hi] unless
    ``inside``, truncated to its cell of ``flat`` (row length ``pw``). ``c, s, px, py``:
    (N,) float32 heading cosines and sines and positions in cells; ``ex, ey``: (K, M)
    float32 robot-frame end points in cells; ``out``: (M, N) float32."""
    k, m = ex.shape
    n = c.size
    for b in range(m):
        for q in range(n):
            best = np.float32(np.inf)
            for a in range(k):
                gx = c[q] * ex[a, b] - s[q] * ey[a, b] + px[q]
                gy = s[q] * ex[a, b] + c[q] * ey[a, b] + py[q]
                if not inside:
                    gx = min(max(gx, np.float32(0.0)), np.float32(hi_x))
                    gy = min(max(gy, np.float32(0.0)), np.float32(hi_y))
                d = flat[int(gy) * pw + int(gx)]
                if d < best:
                    best = d
            out[b, q] = best
    return out


@_jit
def motion(x: np.ndarray, y: np.ndarray, th: np.ndarray, g0: np.ndarray, g1: np.ndarray,
           sd_t: float, sd_r: float, sys_e: np.ndarray, sys_b: np.ndarray, use_sys: bool,
           dx: float, dy: float, dth: float, ds: float, ux: float, uy: float,
           c: np.ndarray, s: np.ndarray, have_trig: bool, c_out: np.ndarray,
           s_out: np.ndarray) -> None:
    """:func:`..localization.motion.sample_motion`'s noisy move, in place, per particle in
    its order of operations: the distance and heading errors ``t = g0 sd_t (+ e ds)``,
    ``r = g1 sd_r (+ b ds)`` from numpy's normal draws ``g0, g1`` (N,); the chord turned
    by r / 2; the robot-frame move rotated by the heading (cosines and sines ``c, s`` of
    the headings before the move when ``have_trig``, else computed); the heading wrapped
    as ``np.remainder`` wraps it (in [0, 2 pi) it changes nothing; beyond, fmod and
    numpy's sign rule, which numba's float ``%`` shares). ``x, y, th`` (N,) m, m, rad
    (views of the particle array); ``c_out, s_out`` (N,) receive the moved headings'
    cosines and sines. sin and cos are the C library's, as numpy's float64 ``np.sin`` /
    ``np.cos`` (tests/test_mcl_fastpaths.py compares the two paths)."""
    two_pi = 2.0 * math.pi
    for i in range(x.size):
        t = g0[i] * sd_t
        r = g1[i] * sd_r
        if use_sys:
            t = t + sys_e[i] * ds
            r = r + sys_b[i] * ds
        px = t * ux + dx
        py = t * uy + dy
        h = r * 0.5
        sh = math.sin(h)
        ch = math.cos(h)
        qx = ch * px - sh * py
        qy = sh * px + ch * py
        if have_trig:
            cc = c[i]
            ss = s[i]
        else:
            cc = math.cos(th[i])
            ss = math.sin(th[i])
        x[i] = x[i] + (cc * qx - ss * qy)
        y[i] = y[i] + (ss * qx + cc * qy)
        v = th[i] + dth
        v = v + r
        v = v + math.pi
        if not (v >= 0.0 and v < two_pi):
            v = v % two_pi  # Python's float %: fmod, then numpy's (and CPython's) sign rule
        v = v - math.pi
        th[i] = v
        c_out[i] = math.cos(v)
        s_out[i] = math.sin(v)


# --------------------------------------------------------------------------- echo placement


@_jit
def _pmin(a: float, b: float) -> float:
    """Python's ``min(a, b)`` of two floats: ``a`` unless ``b < a`` (so the same float on
    ties and signed zeros, where the C ``fmin`` may choose the other)."""
    return b if b < a else a


@_jit
def _pmax(a: float, b: float) -> float:
    """Python's ``max(a, b)`` of two floats: ``a`` unless ``b > a``."""
    return b if b > a else a


@_jit
def _face_far(psi: float, r_near: float, c1: float, s1: float, e: float) -> float:
    """``far(psi)`` of :func:`.echomap._face_foot`, m: its operations in its order."""
    return (r_near + c1 * math.cos(psi) - s1 * math.sin(psi)) / math.cos(e - psi)


@_jit
def face_foot(r_near: float, r_far: float, edge: float, half: float, turret: float,
              margin: float) -> float:
    """:func:`.echomap._face_foot`, rad, with nan for its None (its answer is never nan:
    a nan reading fails both its tests and ends its bisection on a finite angle)."""
    e = abs(edge)
    g = e + half
    c1, s1 = turret * (1.0 - math.cos(g)), turret * math.sin(g)
    if r_far <= _face_far(e, r_near, c1, s1, e) + margin:
        return np.nan
    lo, hi = -half, e
    if r_far >= _face_far(lo, r_near, c1, s1, e):
        return lo
    for _ in range(30):
        mid = 0.5 * (lo + hi)
        if _face_far(mid, r_near, c1, s1, e) > r_far:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


@_jit
def neighbours(b: np.ndarray, fov: float, nb_j: np.ndarray, nb_edge: np.ndarray,
               nb_pos: np.ndarray) -> None:
    """:func:`.echomap._overlapping_neighbours` of the bearings ``b`` (n >= 3, rad) into
    (n, 2) arrays: each beam's neighbours whose cones overlap it (-1 where there are fewer
    than two), their cone edge nearest its axis (rad) and side; Python's float ``%``
    (numba's is CPython's ``float_rem``) and ``copysign``, the same floats."""
    n = b.size
    half = 0.5 * fov
    for i in range(n):
        q = 0
        for j in ((i - 1) % n, (i + 1) % n):
            gap = (b[j] - b[i] + math.pi) % (2.0 * math.pi) - math.pi
            if abs(gap) < fov:
                nb_j[i, q] = j
                nb_edge[i, q] = gap - math.copysign(half, gap)
                nb_pos[i, q] = gap > 0.0
                q += 1
        for t in range(q, 2):
            nb_j[i, t] = -1


@_jit
def place(r: np.ndarray, b: np.ndarray, fr: np.ndarray, x: float, y: float, th: float,
          turret: float, max_range: float, fov: float, map_range: float, same_abs: float,
          same_rel: float, range_quantum: float, face_margin: float, hedge_step: float,
          noise_k: float, edge_ratio: float, out: np.ndarray, rs: np.ndarray, gss: np.ndarray,
          hyp: np.ndarray, hrs: np.ndarray) -> tuple[int, int]:
    """:func:`.echomap.place_echoes` of one ring (ranges ``r``, bearings ``b`` (n,), rad,
    ``fr`` fresh (n,) bool), its floats step for step: writes the echo points into ``out``
    (2n, 2: a beam whose neighbours both read shorter gives two), their ranges and lateral
    uncertainties into ``rs`` (2, 2n) and whether they are guesses into ``gss`` (2n,), and
    the face hypotheses' points into ``hyp`` (h, 2), their ranges and uncertainties into
    ``hrs`` (2, h), m. Returns how many echoes and how many
    hypotheses, or minus the hypotheses' count when there are more than ``hyp`` holds
    (then call again with room for them). ``noise_k`` is the caller's
    ``3 sqrt(2) range_sigma`` (Python's float); ``edge_ratio`` as there."""
    n = r.size
    no_echo = max_range - 1e-6
    half = 0.5 * fov
    nb_j = np.full((n, 2), -1, np.int64)
    nb_edge = np.zeros((n, 2))
    nb_pos = np.zeros((n, 2), np.bool_)
    if n >= 3:
        neighbours(b, fov, nb_j, nb_edge, nb_pos)
    cap = hyp.shape[0]
    hedges = np.empty((2, 3))
    edges = np.empty(2)  # the edges toward shorter neighbours near our range (rad)
    k = 0
    h = 0
    for i in range(n):
        ri = r[i]
        if not (ri < no_echo and fr[i] and ri <= map_range):
            continue
        lo, hi = -half, half
        guess = False
        same = 0
        w_face = 0.0
        xlo, xhi = -half, half
        nh = 0
        ne = 0
        if n >= 3:
            tol = same_abs + same_rel * ri
            for q in range(2):
                j = nb_j[i, q]
                if j < 0:
                    break
                edge, pos = nb_edge[i, q], nb_pos[i, q]
                rj = r[j]
                diff = rj - ri if rj < no_echo else np.inf
                face = np.nan
                if abs(diff) <= tol:
                    face = face_foot(_pmin(ri, rj), _pmax(ri, rj), edge, half, turret,
                                     face_margin + noise_k * _pmax(ri, rj) + range_quantum)
                if not np.isnan(face):
                    at = (face if diff > 0.0 else half) * (1.0 if pos else -1.0)
                    lo, hi = _pmax(lo, at), _pmin(hi, at)
                    w_face = 0.5 * (half - abs(edge))
                elif abs(diff) <= tol:
                    if pos:
                        lo = _pmax(lo, edge)
                    else:
                        hi = _pmin(hi, edge)
                    same += 1
                    if hedge_step > 0.0 and (diff >= 0.0 or -diff <= noise_k * ri
                                             + range_quantum):
                        far = rj if diff > 0.0 else ri + 0.5 * range_quantum
                        foot = face_foot(ri, far, edge, half, turret, 0.0)
                        if not np.isnan(foot):
                            sgn = 1.0 if pos else -1.0
                            hedges[nh, 0] = foot * sgn
                            hedges[nh, 1] = abs(edge) * sgn
                            hedges[nh, 2] = 0.5 * (half - abs(edge))
                            nh += 1
                elif diff > tol:
                    if pos:
                        hi = _pmin(hi, edge)
                        xhi = _pmin(xhi, edge)
                    else:
                        lo = _pmax(lo, edge)
                        xlo = _pmax(xlo, edge)
                else:
                    if pos:
                        lo = _pmax(lo, half)
                    else:
                        hi = _pmin(hi, -half)
                    guess = True
                    if -diff <= edge_ratio * ri:
                        edges[ne] = half if pos else -half
                        ne += 1
        off = 0.5 * (lo + hi) if lo <= hi else 0.0
        if w_face != 0.0 and lo <= hi:
            w = w_face
        elif same == 2 and not guess:
            w = 0.5 * (half - abs(nb_edge[i, 0]))
        else:
            w = 0.5 * (hi - lo) if (lo <= hi and not guess) else half
        a = th + b[i]
        ox, oy = x + turret * math.cos(a), y + turret * math.sin(a)
        sw = ri * math.tan(w)
        # both neighbours shorter: a guess at the edge toward each that reads near our range
        two = ne > 0 and guess and lo == half and hi == -half and same == 0
        for e in range(ne if two else 1):
            o = edges[e] if two else off
            out[k, 0] = ox + ri * math.cos(a + o)
            out[k, 1] = oy + ri * math.sin(a + o)
            rs[0, k] = ri
            rs[1, k] = sw
            gss[k] = w == half
            k += 1
        for t in range(nh):  # _hedge_angles
            foot, edge = hedges[t, 0], hedges[t, 1]
            a0, a1 = _pmax(_pmin(foot, edge), xlo), _pmin(_pmax(foot, edge), xhi)
            if a1 <= a0:
                continue
            m = max(1, math.ceil(ri * (a1 - a0) / hedge_step))
            start = a0 if foot <= edge else a1
            d = (a1 - a0) / m if foot <= edge else -(a1 - a0) / m
            if h + m > cap:  # no room: count only
                h += m
                continue
            hs = ri * math.tan(hedges[t, 2])
            for q in range(m):
                psi = start + q * d
                hyp[h, 0] = ox + ri * math.cos(a + psi)
                hyp[h, 1] = oy + ri * math.sin(a + psi)
                hrs[0, h] = ri
                hrs[1, h] = hs
                h += 1
    return k, (h if h <= cap else -h)


@_jit
def nearest_ahead(new: np.ndarray, samples: np.ndarray, sample_s: np.ndarray,
                  s_from: float) -> float:
    """:meth:`.planner.Planner.update`'s distance from the new echoes ``new`` (k, 2) to the
    path samples ``samples`` (n, 2) whose parameter ``sample_s`` (n,) is at least
    ``s_from``, m: the least ``np.hypot`` of the differences (the C library's hypot, as
    numba's), nan if any is nan (as numpy's ``min``), inf when no sample is that far on."""
    best = np.inf
    for i in range(sample_s.size):
        if not sample_s[i] >= s_from:
            continue
        ax, ay = samples[i, 0], samples[i, 1]
        for j in range(new.shape[0]):
            d = math.hypot(new[j, 0] - ax, new[j, 1] - ay)
            if d < best:
                best = d
            elif np.isnan(d):
                return d
    return best


@_jit
def components(n: int, pairs: np.ndarray) -> np.ndarray:
    """:func:`.viapoints.component_labels`: the connected components of the graph on ``n``
    nodes with edges ``pairs`` (k, 2), labels (n,) numbered 0, 1, ... by each component's
    lowest node. The labels are a function of the graph alone, so union-find (roots kept
    at the lowest node) gives the numpy rounds' integers."""
    parent = np.arange(n)
    for e in range(pairs.shape[0]):
        a, b = pairs[e, 0], pairs[e, 1]
        while parent[a] != a:
            parent[a] = parent[parent[a]]
            a = parent[a]
        while parent[b] != b:
            parent[b] = parent[parent[b]]
            b = parent[b]
        if a < b:
            parent[b] = a
        elif b < a:
            parent[a] = b
    lab = np.empty(n, np.int64)
    k = 0
    for i in range(n):  # a root is its component's lowest node: numbered in order
        r = i
        while parent[r] != r:
            r = parent[r]
        if r == i:
            lab[i] = k
            k += 1
        else:
            lab[i] = lab[r]
    return lab


# --------------------------------------------------------------------------- path following


@_jit
def _wrap(a: float) -> float:
    """:func:`..geometry.wrap_angle`: Python's float ``%`` (numba's is CPython's)."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


@_jit
def track(s: float, sd: float, dt: float, advance: bool, length: float, ox: float,
          oy: float, theta: float, breaks: np.ndarray, coeffs: np.ndarray, x: float,
          y: float, phi: float, c: float, alpha: float, v0: float, gamma: float, k: float,
          max_speed: float, blend: float, heading_floor: float, brake_accel: float
          ) -> tuple[float, float, float, float, float, float, float, bool]:
    """:meth:`.tracking.Tracker.step` (eq. (13) and (15)) in its floats: s advanced by the
    last ``sd`` over ``dt`` (s) if ``advance``, :meth:`.tracking.Path.eval` on the path
    (origin (ox, oy) m, axis ``theta`` rad, ``length`` m, pieces ``breaks`` (k,) and
    ``coeffs`` (k, 4), none for a straight one), :func:`.tracking.s_dot` and
    :func:`.tracking.steer` with Python's ``math.hypot`` (:func:`..pyhypot.py_hypot`)
    and the C library's ``exp``, ``atan2``, ``cos``, ``sin`` and ``sqrt``, as Python's.
    Returns (s m, s_dot m/s, the reference point p, q m, rho m, v m/s, omega rad/s,
    whether s is at the path's end)."""
    if advance:
        s = _pmin(s + sd * dt, length)
    f = f1 = f2 = 0.0
    n = coeffs.shape[0]
    if n:
        xx = _pmin(_pmax(s, 0.0), length)
        lo, hi = 0, breaks.size  # bisect.bisect_right(breaks, xx)
        while lo < hi:
            mid = (lo + hi) // 2
            if xx < breaks[mid]:
                hi = mid
            else:
                lo = mid + 1
        i = max(0, min(n - 1, lo - 1))
        a, b, cc, d = coeffs[i, 0], coeffs[i, 1], coeffs[i, 2], coeffs[i, 3]
        t = xx - breaks[i]
        f = ((a * t + b) * t + cc) * t + d
        f1 = (3.0 * a * t + 2.0 * b) * t + cc
        f2 = 6.0 * a * t + 2.0 * b
    ct, st = math.cos(theta), math.sin(theta)
    p, q = ox + ct * s - st * f, oy + st * s + ct * f
    dp, dq, ddp, ddq = ct - st * f1, st + ct * f1, -st * f2, ct * f2
    rho = py_hypot(p - x, q - y)
    at_end = s >= length - 1e-9
    sd = 0.0 if at_end else c * math.exp(-alpha * rho) * v0 / py_hypot(dp, dq)  # eq. (13)
    # steer, eq. (15)
    dx, dy = p - x, q - y
    v = _pmin(gamma * rho, max_speed)
    if heading_floor < 1.0 and rho > 0.0:
        v *= _pmax(heading_floor, math.cos(_wrap(math.atan2(dy, dx) - phi)))
    dx_dot = dp * sd - v * math.cos(phi)
    dy_dot = dq * sd - v * math.sin(phi)
    ex, ey, ex_dot, ey_dot = dx, dy, dx_dot, dy_dot
    if blend > 0.0 and rho < blend:
        g = py_hypot(dp, dq)
        tx, ty = dp / g, dq / g
        g_s = (dp * ddp + dq * ddq) / g
        tx_dot = (ddp * g - dp * g_s) / (g * g) * sd
        ty_dot = (ddq * g - dq * g_s) / (g * g) * sd
        u = 1.0 - rho / blend
        lam = blend * u * u
        rho_dot = (dx * dx_dot + dy * dy_dot) / rho if rho > 1e-12 else 0.0
        lam_dot = -2.0 * u * rho_dot
        ex, ey = dx + lam * tx, dy + lam * ty
        ex_dot = dx_dot + lam_dot * tx + lam * tx_dot
        ey_dot = dy_dot + lam_dot * ty + lam * ty_dot
    e2 = ex * ex + ey * ey
    if e2 < 1e-18:
        phi_d, phi_d_dot = math.atan2(dq, dp), 0.0
    else:
        phi_d = math.atan2(ey, ex)
        phi_d_dot = (ex * ey_dot - ey * ex_dot) / e2
    e_phi = _wrap(phi_d - phi)
    fb = k * e_phi
    if brake_accel > 0.0:  # brake_shape
        cap = math.sqrt(2.0 * brake_accel * abs(e_phi))
        fb = _pmax(-cap, _pmin(cap, fb))
    return s, sd, p, q, rho, v, fb + phi_d_dot, at_end
