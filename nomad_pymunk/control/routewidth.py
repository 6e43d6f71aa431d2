"""The free width along a route: where it passes a door or a corridor narrower than a
threshold, from a map's distance field (:meth:`~nomad_pymunk.control.route.RouteMap.narrow_spans`);
and the sampling of segments and polylines it uses.

World frame, metres; arc lengths from the route's first waypoint.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np

Point = tuple[float, float]
#: A distance field: (N, 2) points, m -> (N,) distances to the nearest surface, m.
Clearance = Callable[[np.ndarray], np.ndarray]
#: Ray lengths: (P, 2) points, (D, 2) directions, (M,) sample distances (m), their step (m)
#: -> (P, D) distances to the first surface, m (:func:`ray_lengths`).
Rays = Callable[[np.ndarray, np.ndarray, np.ndarray, float], np.ndarray]


def narrow_spans(
    clearance_at: Clearance,
    resolution: float,
    waypoints: Sequence[Point],
    threshold: float = 1.0,
    n_directions: int = 36,
    rays: Rays | None = None,
) -> list[tuple[float, float, float]]:
    """Intervals of the route where the free width is below ``threshold`` (m; e.g.
    ``2 C_s``): ``[(s0, s1, width), ...]`` with s the arc length (m) from the first
    waypoint and width the smallest width (m) in the interval.

    The width at a point is the shortest chord of free space through it: the minimum
    over ``n_directions`` line directions (over 180 deg) of the distance to the first
    mapped surface one way plus the other way (ray marching on the distance field,
    surface = its zero crossing, +-res/2). A chord through p is at least twice p's
    clearance, so only points with clearance below ``threshold / 2`` are examined.
    In a door the shortest chord runs from jamb to jamb: the door's width.
    ``clearance_at`` is the map's distance field (N x 2 points, m -> N distances, m,
    negative inside), sampled at ``resolution`` (m) / 2. ``rays``: the ray lengths
    (:func:`ray_lengths`' numbers by other means, e.g. the compiled
    :func:`..kernels.first_surface`); default :func:`ray_lengths` on ``clearance_at``.
    """
    res = resolution
    s, p = resample(waypoints, 0.5 * res)
    if len(p) == 0:
        return []
    width = np.full(len(p), np.inf)
    cand = np.flatnonzero(clearance_at(p) < 0.5 * threshold)
    if len(cand):
        th = np.arange(2 * n_directions) * (math.pi / n_directions)
        u = np.column_stack([np.cos(th), np.sin(th)])  # (2K, 2)
        r = np.arange(0.0, threshold + 0.5 * res, 0.5 * res)  # (M,)
        if rays is None:
            ray = ray_lengths(clearance_at, p[cand], u, r, 0.5 * res)
        else:
            ray = rays(p[cand], u, r, 0.5 * res)
        chord = ray[:, :n_directions] + ray[:, n_directions:]
        width[cand] = chord.min(axis=1)
    narrow = width < threshold
    spans: list[tuple[float, float, float]] = []
    k = 0
    while k < len(p):
        if narrow[k]:
            m = k
            while m + 1 < len(p) and narrow[m + 1]:
                m += 1
            spans.append((float(s[k]), float(s[m]), float(width[k : m + 1].min())))
            k = m + 1
        else:
            k += 1
    return spans


#: Samples per ray evaluated at a time by :func:`ray_lengths` (then only the rays that
#: have not met a surface go on).
RAY_CHUNK = 8


def ray_lengths(clearance_at: Clearance, points: np.ndarray, u: np.ndarray, r: np.ndarray,
                step: float) -> np.ndarray:
    """Distance (m) from each of ``points`` (P, 2; m, world) along each direction ``u``
    (D, 2; unit) to the first mapped surface, (P, D): the field ``clearance_at`` sampled at
    ``r`` (M,; m, ``step`` m apart from 0), the surface its first sample at or below 0 with
    the crossing interpolated linearly from the sample before; 0 when the point itself is
    not free, inf when no sample is.

    The samples are taken :data:`RAY_CHUNK` at a time along every ray still going, so a ray
    that meets a wall early costs no more samples (``clearance_at`` is pointwise: the same
    floats as sampling every ray to the end, tests/test_route.py)."""
    pts = np.asarray(points, dtype=float)
    n_p, n_d, m = len(pts), len(u), len(r)
    first = np.full(n_p * n_d, -1)
    d0 = np.ones(n_p * n_d)  # the field at the samples first - 1 and first (k - 1, k)
    d1 = np.zeros(n_p * n_d)
    origin = np.repeat(pts, n_d, axis=0)  # (P D, 2), ray by ray
    direction = np.tile(np.asarray(u, dtype=float), (n_p, 1))
    going = np.arange(n_p * n_d)
    prev = None  # the field at the last sample of the chunk before, for the rays going
    for j0 in range(0, m, RAY_CHUNK):
        rr = r[j0:j0 + RAY_CHUNK]
        q = origin[going][:, None, :] + rr[None, :, None] * direction[going][:, None, :]
        d = clearance_at(q.reshape(-1, 2)).reshape(len(going), len(rr))
        hit = d <= 0.0
        met = hit.any(axis=1)
        at = hit.argmax(axis=1)[met]
        rays = going[met]
        first[rays] = j0 + at
        # k = clip(first, 1, M - 1): first 0 reads samples 0 and 1 (its ray is 0 anyway)
        k = np.clip(j0 + at, 1, m - 1) - j0
        dm = d[met]
        before = np.where(k >= 1, dm[np.arange(len(k)), np.maximum(k - 1, 0)],
                          prev[met] if prev is not None else 0.0)
        d0[rays] = before
        d1[rays] = np.where(k < len(rr), dm[np.arange(len(k)), np.minimum(k, len(rr) - 1)],
                            1.0)
        going, prev = going[~met], d[~met, -1]
        if not len(going):
            break
    first = first.reshape(n_p, n_d)
    d0, d1 = d0.reshape(n_p, n_d), d1.reshape(n_p, n_d)
    k = np.clip(first, 1, m - 1)
    frac = np.where(d0 > d1, d0 / np.where(d0 > d1, d0 - d1, 1.0), 1.0)
    ray = np.where(first > 0, r[k - 1] + frac * step, np.inf)
    return np.where(first == 0, 0.0, ray)


def samples(a: Sequence[float], b: Sequence[float], spacing: float) -> np.ndarray:
    """Points from a to b (both included) at most ``spacing`` (m) apart."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    n = max(int(math.ceil(float(np.hypot(*(b - a))) / spacing)), 1) + 1
    t = np.linspace(0.0, 1.0, n)[:, None]
    return a + t * (b - a)


def resample(waypoints: Sequence[Point], spacing: float) -> tuple[np.ndarray, np.ndarray]:
    """Arc lengths s (m) and points along the polyline, at most ``spacing`` apart."""
    w = np.asarray(waypoints, dtype=float)
    if len(w) < 2:
        return np.zeros(len(w)), w.reshape(-1, 2)
    ss, pp, s0 = [], [], 0.0
    for a, b in zip(w[:-1], w[1:], strict=True):
        q = samples(a, b, spacing)
        t = np.hypot(*(q - a).T)
        ss.append(s0 + t[:-1])
        pp.append(q[:-1])
        s0 += float(np.hypot(*(b - a)))
    ss.append(np.array([s0]))
    pp.append(w[-1:])
    return np.concatenate(ss), np.concatenate(pp)
