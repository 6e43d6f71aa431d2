"""Optional compiled kernels for one plan of :func:`.planner.plan` (numba): the echoes near
the line and those that block it, their clusters, each candidate spline's fit, samples,
clearance, bending cost and next blocking obstacle, and the sides the driven path passes
the clusters on; and for what a plan hands on: a path's points and sample abscissae
(:class:`.tracking.Path`) and the plan event's rounded points. All in the plan's
start-goal frame (origin at the start, x axis toward the goal, m) unless noted.

A plan costs 0.3-2 ms in numpy and scipy, most of it the per-call overhead of a few dozen
small array operations and KD-tree queries per candidate; these kernels do the same
arithmetic in a handful of calls. :mod:`.planner` uses them when :func:`.jit.kernels` is
on (numba installed, ``NOMAD_PYMUNK_JIT`` not ``0``); the plans are the same bit for bit
(tests/test_plankernels.py), by the rules of :mod:`.kernels`: the same IEEE operations in
the same order, the C library's ``hypot``. Three things are not re-derived here but
decided exactly or handed back:

* **numpy's ``h**3``** (an SVML ``pow`` on AVX-512 machines, not the C library's, nor
  ``h*h*h``) is computed by the caller and passed in; ``h**2`` is numpy's ``square``,
  ``h*h``. numpy's ``sum`` is its pairwise sum (:func:`_np_sum`).
* **The KD tree's ball queries** (cluster links, the next blocking obstacle) prune with
  rectangle distances kept up to rounding; a kernel compares each squared distance with the
  squared radius directly, and hands the decision back (a flag) when one lies within
  :data:`MARGIN` m^2 of it, far more than that rounding, so that whatever it returns is
  what the tree returns.
* **Ties** that Python breaks by an iteration order (two obstacles whose echoes reach
  equally near the start) and driven paths with repeated abscissae (where ``np.interp``
  picks among equal knots) are handed back too.

The union-find of the clusters and the tridiagonal solve of the spline fit are written out
here again (the first as in :func:`.kernels.components`, the second as
``spline._tridiagonal_solve``, LAPACK's ``dgtsv`` operation for operation): a cached numba
function that calls into another module is not recompiled when that module changes, so a
shared helper could run stale code.
"""

from __future__ import annotations

import math

import numba
import numpy as np

_jit = numba.njit(cache=True, nogil=True)

#: Squared distances (m^2) this near a squared radius are left to the KD tree.
MARGIN = 1e-9
#: numpy's pairwise summation block (``PW_BLOCKSIZE``); longer sums are left to numpy.
PW_BLOCK = 128


@_jit
def near_line(pts: np.ndarray, sigma: np.ndarray, has_sigma: bool, ox: float, oy: float,
              c: float, s: float, lo: float, hi: float, lateral: float, length: float,
              reach: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, bool]:
    """:func:`.planner._near_line` and :func:`.planner._blocking` in one pass: the echoes
    ``pts`` (n, 2; odometry frame, m) in the frame of origin (``ox``, ``oy``) and axis
    (``c``, ``s``) = (cos, sin) of its angle (:func:`.viapoints.to_local`'s floats), those
    with ``lo < x < hi`` and ``|y| < lateral``, as (k, 2); their ``sigma`` (k,) (zeros
    without); which lie within ``reach`` of the segment from (0, 0) to (``length``, 0)
    (``np.hypot`` of the offset from ``np.clip``'s foot); and whether every kept value is
    finite (else the caller plans in numpy)."""
    n = pts.shape[0]
    lx = np.empty(n)
    ly = np.empty(n)
    keep = np.zeros(n, np.bool_)
    k = 0
    for i in range(n):
        d0 = pts[i, 0] - ox
        d1 = pts[i, 1] - oy
        x = c * d0 + s * d1
        y = -s * d0 + c * d1
        lx[i] = x
        ly[i] = y
        if x > lo and x < hi and abs(y) < lateral:
            keep[i] = True
            k += 1
    loc = np.empty((k, 2))
    sig = np.zeros(k)
    block = np.zeros(k, np.bool_)
    finite = True
    j = 0
    for i in range(n):
        if not keep[i]:
            continue
        x, y = lx[i], ly[i]
        loc[j, 0] = x
        loc[j, 1] = y
        if has_sigma:
            sig[j] = sigma[i]
            if not np.isfinite(sigma[i]):
                finite = False
        if not (np.isfinite(x) and np.isfinite(y)):
            finite = False
        xs = min(max(x, 0.0), length)  # np.clip(x, 0, length)
        block[j] = math.hypot(x - xs, y) < reach
        j += 1
    return loc, sig, block, finite


@_jit
def _components(loc: np.ndarray, link: float) -> tuple[np.ndarray, int, bool]:
    """:func:`.viapoints.cluster_labels`' labels (n,) of the single-linkage clusters of
    ``loc`` (n, 2) with link distance ``link`` (m): every pair ``(0 + dx^2) + dy^2 <=
    link^2`` (the tree's squared distance; found by a sweep in x, which stops where
    ``dx^2`` alone is beyond it) joined by union-find, roots at the lowest node,
    numbered in order (:func:`.kernels.components`' numbering, a function of the graph
    alone); their number; and False if a pair's squared distance lies within
    :data:`MARGIN` of ``link^2`` (the KD tree decides it: the caller falls back)."""
    n = loc.shape[0]
    r2 = link * link
    near = r2 + 2.0 * MARGIN  # pairs with dx^2 beyond this are neither links nor unsure
    order = np.argsort(loc[:, 0], kind="mergesort")  # a sweep in x (any order: a graph)
    parent = np.arange(n)
    for oi in range(n):
        i = order[oi]
        xi, yi = loc[i, 0], loc[i, 1]
        for oj in range(oi + 1, n):
            j = order[oj]
            dx = xi - loc[j, 0]
            dx2 = dx * dx
            if dx2 > near:
                break
            dy = yi - loc[j, 1]
            d2 = (0.0 + dx2) + dy * dy
            if abs(d2 - r2) <= MARGIN:
                return parent, 0, False
            if d2 <= r2:
                a, b = i, j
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
    for i in range(n):
        r = i
        while parent[r] != r:
            r = parent[r]
        if r == i:
            lab[i] = k
            k += 1
        else:
            lab[i] = lab[r]
    return lab, k, True


@_jit
def problem(loc: np.ndarray, sig: np.ndarray, block: np.ndarray, link: float,
            driven: np.ndarray, ox: float, oy: float, c: float, s: float
            ) -> tuple[int, np.ndarray, np.ndarray, np.ndarray, np.ndarray, int, bool,
                       np.ndarray]:
    """What :func:`.planner.plan` needs of the echoes near the line ``loc`` (n, 2; their
    uncertainties ``sig`` (n,), m, and which block the line ``block`` (n,)) before its
    candidates: a status (1: a link at the link distance ``link`` to rounding, the caller
    plans in numpy; else 0), the clusters' labels (n,) (:func:`_components`), each
    cluster's least x (nlab,), m, the echoes grouped by cluster (n, 2; in the order of
    ``loc`` within each, ``loc[labels == lab]``) and each group's start (nlab + 1,); the
    first blocking cluster (that of the blocking echo of least x, the first of equals, as
    ``np.argmin``); whether every blocking echo of it lies within its uncertainty of the
    line (the side is not known yet); and :func:`passed_sides` of the driven path
    ``driven`` (k, 2; odometry frame, m; none when k = 0) with the frame (``ox``, ``oy``,
    ``c``, ``s``)."""
    n = loc.shape[0]
    lab, nlab, sure = _components(loc, link)
    if not sure:
        e = np.empty(0)
        return 1, lab, e, np.empty((0, 2)), np.empty(0, np.int64), -1, False, \
            np.empty(0, np.int64)
    minx = np.full(nlab, np.inf)
    off = np.zeros(nlab + 1, np.int64)
    for i in range(n):
        if loc[i, 0] < minx[lab[i]]:
            minx[lab[i]] = loc[i, 0]
        off[lab[i] + 1] += 1
    for q in range(nlab):
        off[q + 1] += off[q]
    fill = off[:-1].copy()
    grouped = np.empty((n, 2))
    for i in range(n):
        g = fill[lab[i]]
        grouped[g, 0] = loc[i, 0]
        grouped[g, 1] = loc[i, 1]
        fill[lab[i]] = g + 1
    best = -1
    for i in range(n):
        if block[i] and (best < 0 or loc[i, 0] < loc[best, 0]):
            best = i
    first = lab[best]
    unknown = True
    for i in range(n):
        if block[i] and lab[i] == first and not abs(loc[i, 1]) <= sig[i]:
            unknown = False
    codes = passed_sides(driven, ox, oy, c, s, loc, lab, nlab)
    return 0, lab, minx, grouped, off, first, unknown, codes


@_jit
def linspace(start: float, stop: float, n: int) -> np.ndarray:
    """``np.linspace(start, stop, n)`` for n >= 2 and ``stop - start`` whose n - 1-th part
    is not 0: ``i * ((stop - start) / (n - 1)) + start``, the last ``stop``."""
    step = (stop - start) / (n - 1)
    out = np.empty(n)
    for i in range(n):
        out[i] = float(i) * step + start
    out[n - 1] = stop
    return out


@_jit
def samples(length: float, n: int, skip: float) -> tuple[np.ndarray, np.ndarray]:
    """A plan's sample abscissae ``np.linspace(0, length, n)`` (:func:`linspace`), m, and
    which are at least ``skip`` (m)."""
    sx = linspace(0.0, length, n)
    return sx, sx >= skip


@_jit
def path_points(ss: np.ndarray, ox: float, oy: float, ct: float, st: float, length: float,
                breaks: np.ndarray, coeffs: np.ndarray) -> np.ndarray:
    """:meth:`.tracking.Path.points` of a path with pieces (``breaks`` (k,), ``coeffs``
    (k, 4), k >= 1) at the parameters ``ss`` (n,), m: its floats (``np.maximum`` and
    ``np.minimum``, ``np.searchsorted(side="right") - 1`` clipped, the same sums), with
    ``ct``, ``st`` the cosine and sine of its axis. Returns (n, 2), odometry frame, m."""
    n, k = ss.size, coeffs.shape[0]
    out = np.empty((n, 2))
    for q in range(n):
        s = ss[q]
        # np.maximum(s, 0.0), then np.minimum(x, length): the second on equality, nan kept
        x = s if (s > 0.0 or s != s) else 0.0
        x = x if (x < length or x != x) else length
        lo, hi = 0, breaks.size
        while lo < hi:
            mid = (lo + hi) >> 1
            if x < breaks[mid]:
                hi = mid
            else:
                lo = mid + 1
        i = min(max(lo - 1, 0), k - 1)
        a, b, c, d = coeffs[i, 0], coeffs[i, 1], coeffs[i, 2], coeffs[i, 3]
        t = x - breaks[i]
        f = ((a * t + b) * t + c) * t + d
        out[q, 0] = ox + ct * s - st * f
        out[q, 1] = oy + st * s + ct * f
    return out


@_jit
def fit(vias: np.ndarray, length: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:meth:`.planner._PlanProblem.fit` and :func:`.spline.natural_spline`: the via
    points ``vias`` (m, 2) sorted by x (stably), those at least 0.1 m in x after the
    previous knot and before the goal kept, between the start (0, 0) and the goal
    (``length``, 0): the knots (k, 2), the natural spline's coefficients (4, k - 1) (the
    tridiagonal solve of :func:`.spline._tridiagonal_solve`, operation for operation) and
    the knot spacings (k - 1,) (``np.diff`` of the knots' x), m."""
    m = vias.shape[0]
    order = np.arange(m)
    for i in range(1, m):  # a stable insertion sort by x (np.argsort(kind="stable"))
        o = order[i]
        j = i - 1
        while j >= 0 and vias[order[j], 0] > vias[o, 0]:
            order[j + 1] = order[j]
            j -= 1
        order[j + 1] = o
    kx = np.empty(m + 2)
    ky = np.empty(m + 2)
    kx[0] = 0.0
    ky[0] = 0.0
    n = 1
    for q in range(m):
        vx, vy = vias[order[q], 0], vias[order[q], 1]
        if vx - kx[n - 1] >= 0.1 and length - vx >= 0.1:
            kx[n] = vx
            ky[n] = vy
            n += 1
    kx[n] = length
    ky[n] = 0.0
    n += 1
    knots = np.empty((n, 2))
    for i in range(n):
        knots[i, 0] = kx[i]
        knots[i, 1] = ky[i]
    dx = np.empty(n - 1)
    dyv = np.empty(n - 1)
    sl = np.empty(n - 1)
    for i in range(n - 1):
        dx[i] = kx[i + 1] - kx[i]
        dyv[i] = ky[i + 1] - ky[i]
        sl[i] = dyv[i] / dx[i]
    d = np.empty(n)
    du = np.empty(n - 1)
    dl = np.empty(n - 1)
    b = np.empty(n)
    d[0] = 2.0 * dx[0]
    du[0] = dx[0]
    b[0] = 3.0 * dyv[0]
    for i in range(1, n - 1):
        d[i] = 2.0 * (dx[i - 1] + dx[i])
        du[i] = dx[i - 1]
        dl[i - 1] = dx[i]
        b[i] = 3.0 * (dx[i] * sl[i - 1] + dx[i - 1] * sl[i])
    d[n - 1] = 2.0 * dx[n - 2]
    dl[n - 2] = dx[n - 2]
    b[n - 1] = 3.0 * dyv[n - 2]
    # _tridiagonal_solve (LAPACK dgtsv's elimination with partial pivoting)
    for i in range(n - 1):
        if abs(d[i]) >= abs(dl[i]):
            fact = dl[i] / d[i]
            d[i + 1] -= fact * du[i]
            b[i + 1] -= fact * b[i]
            dl[i] = 0.0
        else:
            fact = d[i] / dl[i]
            d[i] = dl[i]
            temp = d[i + 1]
            d[i + 1] = du[i] - fact * temp
            if i < n - 2:
                dl[i] = du[i + 1]
                du[i + 1] = -fact * dl[i]
            du[i] = temp
            temp = b[i]
            b[i] = b[i + 1]
            b[i + 1] = temp - fact * b[i + 1]
    b[n - 1] /= d[n - 1]
    b[n - 2] = (b[n - 2] - du[n - 2] * b[n - 1]) / d[n - 2]
    for i in range(n - 3, -1, -1):
        b[i] = (b[i] - du[i] * b[i + 1] - dl[i] * b[i + 2]) / d[i]
    c = np.empty((4, n - 1))
    for i in range(n - 1):
        t = (b[i] + b[i + 1] - 2.0 * sl[i]) / dx[i]
        c[0, i] = t / dx[i]
        c[1, i] = (sl[i] - b[i]) / dx[i] - t
        c[2, i] = b[i]
        c[3, i] = ky[i]
    return knots, c, dx


@_jit
def _np_sum(t: np.ndarray) -> float:
    """``np.sum`` of a float64 array of at most :data:`PW_BLOCK` values: ``0.0 +`` numpy's
    pairwise sum (a plain loop under 8 values, else 8 accumulators, combined pairwise,
    then the rest)."""
    n = t.size
    if n < 8:
        res = 0.0
        for i in range(n):
            res += t[i]
        return 0.0 + res
    r0, r1, r2, r3 = t[0], t[1], t[2], t[3]
    r4, r5, r6, r7 = t[4], t[5], t[6], t[7]
    i = 8
    while i < n - (n % 8):
        r0 += t[i]
        r1 += t[i + 1]
        r2 += t[i + 2]
        r3 += t[i + 3]
        r4 += t[i + 4]
        r5 += t[i + 5]
        r6 += t[i + 6]
        r7 += t[i + 7]
        i += 8
    res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < n:
        res += t[i]
        i += 1
    return 0.0 + res


@_jit
def bending(c: np.ndarray, h: np.ndarray, h3: np.ndarray) -> float:
    """:func:`.spline.bending_cost`, eq. (7): ``sum(12 a a h^3 + 12 a b h^2 + 4 b b h)``
    over the pieces, numpy's operations in numpy's order, ``h3`` numpy's ``h**3``; 1/m."""
    n = h.size
    t = np.empty(n)
    for i in range(n):
        a, b, hi = c[0, i], c[1, i], h[i]
        t[i] = ((12.0 * a) * a) * h3[i] + ((12.0 * a) * b) * (hi * hi) + ((4.0 * b) * b) * hi
    return _np_sum(t)


@_jit
def score(sx: np.ndarray, scored: np.ndarray, kx: np.ndarray, c: np.ndarray,
          h: np.ndarray, h3: np.ndarray, loc: np.ndarray, labels: np.ndarray,
          minx: np.ndarray, taken: np.ndarray, reach: float
          ) -> tuple[np.ndarray, float, int, float]:
    """:meth:`.planner._PlanProblem.score`, :meth:`~.planner._PlanProblem.next_blocker`
    and :func:`bending` (knot spacings ``h``, numpy's ``h**3`` ``h3``) in one call: the
    spline (knots' x ``kx``, coefficients ``c``) sampled at ``sx``
    (increasing; :func:`.kernels.spline_clearance`'s floats), the least distance from a ``scored``
    sample to the echoes ``loc`` (inf if none is scored), m, and the cluster (``labels``)
    not in ``taken`` (labels, int64) that a scored sample comes within ``reach`` of (the
    tree's ``<=`` on the squared distance), the one of least ``minx``: -1 if none, -2 if
    the kernel leaves it to the KD tree (a squared distance within :data:`MARGIN` of
    ``reach^2``, or a tie in ``minx``); and the bending cost, 1/m."""
    n, pieces = sx.size, c.shape[1]
    samp = np.empty((n, 2))
    best = np.inf
    r2 = reach * reach
    hit = np.zeros(minx.size, np.bool_)
    unsure = False
    i = 0
    for q in range(n):
        x = sx[q]
        # np.searchsorted(kx, x, side="right") - 1, clipped to the pieces (sx increasing)
        while i < kx.size and kx[i] <= x:
            i += 1
        p = min(max(i - 1, 0), pieces - 1)
        t = x - kx[p]
        t2 = t * t
        samp[q, 0] = x
        samp[q, 1] = ((0.0 + c[3, p]) + c[2, p] * t) + c[1, p] * t2 + c[0, p] * (t2 * t)
    # each echo against the scored samples outward from its abscissa, while dx^2 (a lower
    # bound of the squared distance) can still beat the least so far or reach r2 (to
    # MARGIN): the same least value and the same hits as all pairs
    near = r2 + 2.0 * MARGIN
    for j in range(loc.shape[0]):
        ex, ey = loc[j, 0], loc[j, 1]
        lo_, hi_ = 0, n  # k0: the first sample at or beyond ex
        while lo_ < hi_:
            mid = (lo_ + hi_) >> 1
            if sx[mid] < ex:
                lo_ = mid + 1
            else:
                hi_ = mid
        k0 = lo_
        for step in (1, -1):
            k = k0 if step == 1 else k0 - 1
            while 0 <= k < n:
                dx = samp[k, 0] - ex
                dx2 = dx * dx
                if dx2 > best and dx2 > near:
                    break
                if scored[k]:
                    dy = samp[k, 1] - ey
                    d2 = (0.0 + dx2) + dy * dy
                    if d2 < best:
                        best = d2
                    if d2 <= r2:
                        hit[labels[j]] = True
                    if abs(d2 - r2) <= MARGIN:
                        unsure = True
                k += step
    for q in range(taken.size):
        hit[taken[q]] = False
    nxt = -1
    tie = False
    for lab in range(minx.size):
        if hit[lab]:
            if nxt < 0 or minx[lab] < minx[nxt]:
                nxt = lab
                tie = False
            elif minx[lab] == minx[nxt]:
                tie = True
    if unsure or tie:
        nxt = -2
    return samp, math.sqrt(best) if best < np.inf else np.inf, nxt, bending(c, h, h3)


@_jit
def passed_sides(prev: np.ndarray, ox: float, oy: float, c: float, s: float,
                 loc: np.ndarray, labels: np.ndarray, nlab: int) -> np.ndarray:
    """:meth:`.planner._PlanProblem.passed_sides` of the driven path ``prev`` (n, 2;
    odometry frame, m; put in the plan's frame as :func:`.viapoints.to_local` does): per
    cluster (nlab,) 1 "above" (the path, ``np.interp`` at each of its echoes within the
    path's x extent, runs above all of them), 2 "below", 0 neither; [-1] when the path's
    abscissae, sorted, repeat (``np.interp``'s choice among equal knots is left to numpy)."""
    n = prev.shape[0]
    out = np.zeros(nlab, np.int64)
    if n < 2:
        return out
    px = np.empty(n)
    py = np.empty(n)
    for i in range(n):
        d0 = prev[i, 0] - ox
        d1 = prev[i, 1] - oy
        px[i] = c * d0 + s * d1
        py[i] = -s * d0 + c * d1
    order = np.arange(n)
    for i in range(1, n):  # stable insertion sort by x (mostly sorted already)
        o = order[i]
        j = i - 1
        while j >= 0 and px[order[j]] > px[o]:
            order[j + 1] = order[j]
            j -= 1
        order[j + 1] = o
    xs = np.empty(n)
    ys = np.empty(n)
    for i in range(n):
        xs[i] = px[order[i]]
        ys[i] = py[order[i]]
    for i in range(n - 1):
        if not xs[i] < xs[i + 1]:  # repeated (or nan) abscissae
            out = np.full(1, -1)
            return out
    above = np.ones(nlab, np.bool_)
    below = np.ones(nlab, np.bool_)
    seen = np.zeros(nlab, np.bool_)
    x0, x1 = xs[0], xs[n - 1]
    for q in range(loc.shape[0]):
        x = loc[q, 0]
        if not (x >= x0 and x <= x1):
            continue
        lab = labels[q]
        seen[lab] = True
        # np.interp (compiled_base.c) at x, knots strictly increasing: the last j with
        # xs[j] <= x
        lo, hi = 0, n
        while lo < hi:
            mid = lo + ((hi - lo) >> 1)
            if x >= xs[mid]:
                lo = mid + 1
            else:
                hi = mid
        j = lo - 1
        if j == n - 1 or xs[j] == x:
            f = ys[j]
        else:
            slope = (ys[j + 1] - ys[j]) / (xs[j + 1] - xs[j])
            f = slope * (x - xs[j]) + ys[j]
            if np.isnan(f):
                f = slope * (x - xs[j + 1]) + ys[j + 1]
                if np.isnan(f) and ys[j] == ys[j + 1]:
                    f = ys[j]
        dy = f - loc[q, 1]
        if not dy > 0.0:
            above[lab] = False
        if not dy < 0.0:
            below[lab] = False
    for lab in range(nlab):
        if seen[lab]:
            out[lab] = 1 if above[lab] else (2 if below[lab] else 0)
    return out


@_jit
def round4(a: np.ndarray) -> tuple[np.ndarray, np.ndarray, int]:
    """Python's ``round(v, 4)`` of each value of ``a`` (n, 2), and which values (n, 2) it
    leaves to ``round`` itself. ``round`` gives the double nearest ``k / 10^4``, k the
    integer nearest ``v * 10^4`` exactly (ties to even), and so does the division
    ``k / 1e4`` (exact operands, rounded once). ``rint(v * 1e4)`` is that k wherever the
    rounded product (below 2^31 within 2.4e-7 of the exact one) is more than 1e-6 from a
    half-integer; the others, and values that are not finite, are flagged (and
    counted)."""
    out = np.empty_like(a)
    unsure = np.zeros(a.shape, np.bool_)
    n = 0
    for i in range(a.shape[0]):
        for j in range(a.shape[1]):
            t = a[i, j] * 1e4
            if abs(t) < 2147483648.0:
                k = np.rint(t)
                out[i, j] = k / 1e4
                if not abs(abs(t - k) - 0.5) > 1e-6:
                    unsure[i, j] = True
                    n += 1
            else:
                out[i, j] = a[i, j]
                unsure[i, j] = True
                n += 1
    return out, unsure, n
