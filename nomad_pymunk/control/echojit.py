"""Optional compiled kernels for the echo map's hot loops (:mod:`.echomap`), with numba.

The echo map's per-scan tests run over a few hundred cells and a dozen echoes: numpy's
per-call overhead, not the arithmetic, is their cost. When `numba <https://numba.pydata.org>`_
is installed (``pip install 'nomad-pymunk[fast]'``) these kernels do the same tests in one
compiled call each; without it :class:`.echomap.EchoMap` runs its numpy code (what CI
runs). The two give the same floats bit for bit: the kernels do the same IEEE operations
in the same order (``+ - * /``, ``abs``, ``min``/``max`` and the C library's ``hypot``,
which numpy's ``np.hypot`` calls too); numpy's ``arctan2`` is not the C library's (it has
its own SIMD version), so the one angle :meth:`.echomap.EchoMap.carve` needs is still taken
by numpy. tests/test_echojit.py compares both paths when numba is present.

This module imports numba: :func:`.echomap.accelerator` imports it only when numba is
installed and ``NOMAD_PYMUNK_JIT`` is not ``0`` (the numpy path then runs even with numba
installed). numba compiles the kernels on their first call and caches them beside this
file (or in its user cache when that is read-only).
"""

from __future__ import annotations

import math

import numba
import numpy as np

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
def carve_near(cxa: np.ndarray, cya: np.ndarray, alive: np.ndarray, best: np.ndarray,
               x: float, y: float, turret: float, limit: float, dr: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The first half of :meth:`.echomap.EchoMap.carve` over ``n`` cells (the map's arrays
    sliced to its ``n``): every cell's distance from (x, y) written into ``dr`` (m), and
    the cells alive, nearer than ``limit`` (m) and seen only from farther than they are now
    (``best + turret > distance``), with their offsets from (x, y), m."""
    n = cxa.size
    near = np.empty(n, np.int64)
    ox = np.empty(n)
    oy = np.empty(n)
    m = 0
    for i in range(n):
        dx, dy = cxa[i] - x, cya[i] - y
        d = math.hypot(dx, dy)
        dr[i] = d
        if alive[i] and d < limit and best[i] + turret > d:
            near[m], ox[m], oy[m] = i, dx, dy
            m += 1
    return near[:m], ox[:m], oy[:m]


@_jit
def carve_through(near: np.ndarray, ang: np.ndarray, dr: np.ndarray, axis: np.ndarray,
                  short: np.ndarray, half_fov: float) -> np.ndarray:
    """The second half of :meth:`.echomap.EchoMap.carve`: the cells of ``near`` (their
    bearings ``ang`` from the robot, rad, numpy's arctan2; distances ``dr``, m) inside some
    beam's cone (axes ``axis``, rad) nearer than that beam's ``short`` (m)."""
    kill = np.empty(near.size, np.int64)
    m = 0
    two_pi = 2.0 * np.pi
    for q in range(near.size):
        d = dr[near[q]]
        for b in range(axis.size):
            da = abs(np.remainder(ang[q] - axis[b] + np.pi, two_pi) - np.pi)
            if da < half_fov and d < short[b]:
                kill[m] = near[q]
                m += 1
                break
    return kill[:m]
