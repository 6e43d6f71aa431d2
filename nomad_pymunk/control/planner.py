"""Path planning, section 3: echo map, obstacles, spline candidates above and below, replanning.

Everything here is in the odometry frame (m, rad) unless it says "local": the local frame
of a plan has its origin at the robot's odometry position when the plan is made and its x
axis toward the goal; a candidate path is ``y = f(x)`` there, for ``0 <= x <= L``.

* **Echo map** (:class:`EchoMap`): a bounded 0.1 m grid of echo points. An echo is placed
  with what the ring knows (:func:`place_echoes`): a beam whose neighbour reads about the same
  range puts its echo in the overlap of the two cones (on the bisector of the two axes);
  a beam alone puts it on its axis, since the echo must then lie in the part of the cone no
  neighbour covers. Max-range readings insert nothing. A cell's point is the mean of its
  echoes weighted by ``1/range^2`` (near echoes count more), and a cell is deleted when a
  later, nearer echo shows the beam passes through it (:meth:`EchoMap.carve`), which removes
  the false points far echoes leave around corners.
* **Vague echoes** (a departure, the paper places echoes without saying how): each echo has
  a lateral uncertainty ``r tan(w)`` (``w`` half the angular width the neighbours leave:
  7.5 deg for a lone beam, 3.75 deg in an overlap). A well-localised echo (``vague_ratio``
  times the uncertainty or better) deletes the vague cells whose cones it lies in, and a
  vague reading it explains is not mapped: a thin pole 2.9 m ahead and 2.9 deg off the line
  is heard by one beam and put on its axis, on the line; the overlap echoes heard when the
  robot turns replace that guess instead of widening the obstacle across the line.
* **Obstacles**: echoes within ``cluster_link`` (default ``2 C_s``: no gap narrower than that
  can be passed at the safety distance) are one obstacle (single-linkage clustering).
* **Candidates**: an obstacle blocks when the path comes within ``C_s + margin`` of it. For
  the side "above" the via points are the interior vertices of the upper convex hull of the
  start, the goal and the obstacle's echoes dilated by ``C_s`` (the taut string over the
  safety region); "below" likewise with the lower hull. The path is the natural cubic spline
  through start, via points and goal, which minimises ``integral f''^2 dx`` among curves
  through those points; that integral is the cost (:func:`bending_cost`, exact).
* **Several obstacles** are planned *one after another along the start-to-goal axis, fitted
  jointly*: the first blocking obstacle gets both sides; for each side, the next obstacle
  the resulting spline comes within ``C_s + margin`` of gets the cheaper of its two sides, and
  so on (greedy, at most ``max_obstacles``); one natural spline passes through all the via
  points. The event reports the two candidates for the first obstacle.
* **Choice** (a departure): the paper keeps the cheaper side. Here a feasible side whose
  clearance is at least ``C_s - clear_slack`` wins over one that is not, whatever the costs
  (``clear_slack = inf`` restores the cost-only rule): in cluttered worlds the cheaper side
  often threads a gap at 0.25-0.4 m, inside the safety region the avoidance must then repair.
  A *near-tie* (costs within ``tie`` = 15 % of each other, same class) keeps the side being
  driven (the first plan takes the cheaper) and makes the choice *tentative*, as does a first
  blocking obstacle all of whose echoes near the line lie nearer it than their lateral
  uncertainty. While tentative the other side is re-evaluated every ``min_interval`` and
  taken as soon as it is cheaper at all (else only when cheaper by ``switch_ratio``).
* **Replanning** (Fig. 3b): when echoes in cells that were empty before come within
  ``C_s - replan_tolerance`` of the path ahead, or when re-evaluation with new echoes finds
  the other side cheaper by ``switch_ratio``, the planner replans from the robot's current
  odometry position (never from the reference point, which may have stalled).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .base import Observation
from .tracking import Path

SIDES = ("above", "below")


# --------------------------------------------------------------------------- echo placement


def place_echoes(
    ranges: np.ndarray, bearings: np.ndarray, pose: tuple[float, float, float],
    turret_radius: float, max_range: float, fov: float, fresh: np.ndarray | None = None,
    map_range: float = 3.0, same_abs: float = 0.03, same_rel: float = 0.02,
    spread: bool = False,
) -> tuple[np.ndarray, ...]:
    """Echo points (k, 2) in the odometry frame and their ranges (k,), m; with ``spread``
    also their lateral uncertainty (k,), m (see below).

    A reading is the nearest echo anywhere in the beam's cone (half-angle fov/2, rad); the
    neighbours' readings narrow down where in the cone it is. Start from the whole cone and,
    for each neighbour j whose cone overlaps it:

    * j reads about the same (``|r_j - r_i| <= same_abs + same_rel * r_i``): the echo is the
      same point, in the overlap of the two cones;
    * j reads longer, or nothing: the echo is not in j's cone (j would read it), so it is
      in the part of the cone j does not cover;
    * j reads shorter: j's nearer surface most likely runs on into this cone, whose nearest
      point is then at the cone's edge toward j.

    The echo goes at the middle of what is left (on the axis if the constraints conflict),
    at ``range_i`` from the transducer on the turret rim. Readings at max range, beyond
    ``map_range`` or not fresh are skipped.

    The lateral uncertainty is ``range_i * tan(w)``, ``w`` half the angular width of what is
    left: a lone beam whose neighbours read longer keeps the 15 deg between their cones
    (``w`` = 7.5 deg, 0.38 m at 2.9 m), an echo in the overlap of two cones the 7.5 deg
    overlap (``w`` = 3.75 deg); an echo put at a cone edge by a shorter neighbour, or on the
    axis because the constraints conflict, is a guess and keeps the whole cone (``w = fov/2``).
    """
    r: list[float] = np.asarray(ranges, dtype=float).tolist()
    b: tuple[float, ...] = tuple(np.asarray(bearings, dtype=float).tolist())
    n = len(r)
    neighbours = _overlapping_neighbours(b, fov) if n >= 3 else ()
    no_echo = max_range - 1e-6
    valid = [v < no_echo for v in r]
    fr = [True] * n if fresh is None else [bool(v) for v in fresh]
    x, y, th = pose
    half = 0.5 * fov
    out: list[tuple[float, float]] = []
    rng: list[float] = []
    sig: list[float] = []
    for i in range(n):
        ri = r[i]
        if not (valid[i] and fr[i] and ri <= map_range):
            continue
        lo, hi = -half, half
        guess = False
        if n >= 3:
            tol = same_abs + same_rel * ri
            for j, edge, pos in neighbours[i]:
                diff = r[j] - ri if valid[j] else math.inf
                if abs(diff) <= tol:  # the same echo: in the overlap
                    lo, hi = (max(lo, edge), hi) if pos else (lo, min(hi, edge))
                elif diff > tol:  # j would have seen it: not in the overlap
                    lo, hi = (lo, min(hi, edge)) if pos else (max(lo, edge), hi)
                else:  # j's nearer surface runs on into our cone: our edge toward j
                    lo, hi = (max(lo, half), hi) if pos else (lo, min(hi, -half))
                    guess = True
        off = 0.5 * (lo + hi) if lo <= hi else 0.0
        w = 0.5 * (hi - lo) if (lo <= hi and not guess) else half
        a = th + b[i]
        out.append((x + turret_radius * math.cos(a) + ri * math.cos(a + off),
                    y + turret_radius * math.sin(a) + ri * math.sin(a + off)))
        rng.append(ri)
        sig.append(ri * math.tan(w))
    if not out:
        return (np.zeros((0, 2)), np.zeros(0)) + ((np.zeros(0),) if spread else ())
    return (np.array(out), np.array(rng)) + ((np.array(sig),) if spread else ())


@functools.lru_cache(maxsize=8)
def _overlapping_neighbours(bearings: tuple[float, ...], fov: float
                            ) -> tuple[tuple[tuple[int, float, bool], ...], ...]:
    """For each beam of the ring, its neighbours j whose cones overlap it (the angle
    ``gap`` to j's axis below ``fov``, rad) as ``(j, edge, gap > 0)``, ``edge`` being j's cone
    edge nearest our axis, rad: the fixed geometry of :func:`place_echoes`, computed once
    per ring."""
    n, half = len(bearings), 0.5 * fov
    out = []
    for i in range(n):
        row = []
        for j in ((i - 1) % n, (i + 1) % n):
            gap = (bearings[j] - bearings[i] + math.pi) % (2.0 * math.pi) - math.pi
            if abs(gap) < fov:
                row.append((j, gap - math.copysign(half, gap), gap > 0.0))
        out.append(tuple(row))
    return tuple(out)


class EchoMap:
    """A bounded grid of echo points in the odometry frame (cells of ``cell`` m, at most
    ``capacity`` of them; when full, the farthest quarter from the robot is dropped).

    Each cell keeps the smallest lateral uncertainty its echoes had (``sigma``, m, see
    :func:`place_echoes`). A vague echo (a lone beam far away) is *explained* by a cell at
    least ``1 / vague_ratio`` times better localised that lies in its cone at about its
    range, and is then not inserted; inserting a well-localised echo deletes the vague cells
    whose cones it lies in (:meth:`add`). So the overlap echoes of a pole replace the
    on-axis guesses one beam left of it earlier (``vague_ratio = 0`` turns this off). The
    whole cone (``half_cone``, rad), not only the part the neighbours leave, is used for
    this: a neighbour that misses an echo (noise, a specular miss) makes the lone-beam
    reasoning of :func:`place_echoes` put it up to a half-cone off."""

    def __init__(self, cell: float = 0.1, capacity: int = 4000, map_range: float = 3.0,
                 vague_ratio: float = 0.5, half_cone: float = math.radians(15.0)):
        self.cell = cell
        self.capacity = capacity
        self.map_range = map_range
        self.vague_ratio = vague_ratio
        self.tan_half = math.tan(half_cone)
        self._slot: dict[tuple[int, int], int] = {}
        self._keys: list[tuple[int, int]] = []
        self._w = np.zeros(capacity)
        self._wx = np.zeros(capacity)
        self._wy = np.zeros(capacity)
        self._best = np.zeros(capacity)  # smallest range the cell was seen from, m
        self._sig = np.zeros(capacity)  # smallest lateral uncertainty of its echoes, m
        self._alive = np.zeros(capacity, dtype=bool)
        # caches, refreshed when a cell changes (_store): point, replacement reach and
        # distance from ``_dr_from`` (m), the robot position for which _distances() last
        # computed them all (in carve() or add(); add() redoes it for another position)
        self._cx = np.zeros(capacity)
        self._cy = np.zeros(capacity)
        self._reach = np.zeros(capacity)
        self._dr = np.zeros(capacity)
        self._dr_from: tuple[float, float] | None = None
        self._n = 0
        self.replaced = 0  # vague cells deleted by better-localised echoes so far

    def __len__(self) -> int:
        return int(self._alive[: self._n].sum())

    def points(self) -> np.ndarray:
        """(n, 2) echo points, m."""
        a = self._alive[: self._n]
        return np.column_stack([self._cx[: self._n][a], self._cy[: self._n][a]])

    def sigmas(self) -> np.ndarray:
        """(n,) lateral uncertainty of the points of :meth:`points`, m."""
        return self._sig[: self._n][self._alive[: self._n]].copy()

    def _store(self, i: int, w: float, wx: float, wy: float, best: float, sig: float,
               robot: tuple[float, float]) -> None:
        """Set cell i's sums (weight ``w``, weighted x and y ``wx``, ``wy``, m), the smallest
        range it was seen from and lateral uncertainty of its echoes (m), and recompute the
        values cached from them: its point ``wx / w``, ``wy / w``, its replacement reach
        ``max(sigma, range tan(half_cone)) + 2 cell`` (:meth:`_replace`) and its distance
        from ``robot``."""
        cx, cy = wx / w, wy / w
        self._w[i], self._wx[i], self._wy[i] = w, wx, wy
        self._best[i], self._sig[i] = best, sig
        self._cx[i], self._cy[i] = cx, cy
        self._reach[i] = max(sig, best * self.tan_half) + 2.0 * self.cell
        self._dr[i] = np.hypot(cx - robot[0], cy - robot[1])

    def _distances(self, robot: tuple[float, float], dx: np.ndarray | None = None,
                   dy: np.ndarray | None = None) -> np.ndarray:
        """Recompute every cell's distance from ``robot`` (m; ``dx``, ``dy``: the cells'
        offsets from it if already at hand) and return them, (n,)."""
        n = self._n
        if dx is None or dy is None:
            dx, dy = self._cx[:n] - robot[0], self._cy[:n] - robot[1]
        self._dr[:n] = np.hypot(dx, dy)
        self._dr_from = (robot[0], robot[1])
        return self._dr[:n]

    def _lateral(self, px: float, py: float, cells: np.ndarray) -> np.ndarray:
        """Distances from (px, py) to the points of ``cells`` (indices), m."""
        return np.hypot(self._cx[cells] - px, self._cy[cells] - py)

    def _explained(self, px: float, py: float, r: float, s: float,
                   robot: tuple[float, float]) -> bool:
        """Is a reading at (px, py), range r, lateral uncertainty s (m) explained by a cell
        at least 1/vague_ratio times better localised in its cone (within
        ``max(s, r tan(half_cone)) + cell`` of it, at about the same distance from the
        robot)? The cells' distances from ``robot`` are the cached ones of this :meth:`add`."""
        n = self._n
        rad = np.abs(self._dr[:n] - math.hypot(px - robot[0], py - robot[1]))
        # the same tests as one mask over all cells, the costly lateral distance taken last,
        # only for the cells that pass the others (elementwise: the same values)
        cand = (self._alive[:n] & (self._sig[:n] <= self.vague_ratio * s)
                & (rad <= 0.05 + 0.03 * r)).nonzero()[0]
        if not cand.size:
            return False
        arc = max(s, r * self.tan_half) + self.cell
        return bool(np.count_nonzero(self._lateral(px, py, cand) <= arc))

    def _replace(self, px: float, py: float, s: float, keep: int) -> None:
        """Delete the vague cells (uncertainty >= s / vague_ratio) whose cone holds (px, py):
        within ``max(sigma, range tan(half_cone)) + 2 cell`` of the cell's point. Cell
        ``keep`` (the one (px, py) just went into) stays."""
        n = self._n
        vague = self._alive[:n] & (self.vague_ratio * self._sig[:n] >= s)
        vague[keep] = False
        cells = vague.nonzero()[0]
        if not cells.size:
            return
        kill = cells[self._lateral(px, py, cells) <= self._reach[cells]]  # vague ones only
        self._alive[kill] = False
        self.replaced += int(kill.size)

    def add(self, pts: np.ndarray, rng: np.ndarray, robot: tuple[float, float],
            sig: np.ndarray | None = None) -> np.ndarray:
        """Insert echo points seen from ranges ``rng`` (m) with lateral uncertainty ``sig``
        (m; None: all exact, no replacement); return those that opened a cell that was
        empty (the newly seen echoes), (k, 2)."""
        new = []
        inv = 1.0 / self.cell
        sg = np.zeros(len(rng)) if sig is None else np.asarray(sig, dtype=float)
        use = self.vague_ratio > 0.0 and sig is not None
        if self._dr_from != (robot[0], robot[1]):  # else carve() has just computed them
            self._distances(robot)
        for (px, py), r, s in zip(pts.tolist(), rng.tolist(), sg.tolist(), strict=True):
            if use and self._n and self._explained(px, py, r, s, robot):
                continue
            key = (math.floor(px * inv), math.floor(py * inv))
            w = 1.0 / (r * r + 0.01)
            i = self._slot.get(key)
            if i is None or not self._alive[i]:
                if i is None:
                    if self._n >= self.capacity:
                        self._evict(robot)
                    i = self._n
                    self._n += 1
                    self._slot[key] = i
                    self._keys.append(key)
                self._alive[i] = True
                new.append((px, py))
                self._store(i, w, w * px, w * py, r, s, robot)
            else:
                self._store(i, self._w.item(i) + w, self._wx.item(i) + w * px,
                            self._wy.item(i) + w * py, min(self._best.item(i), r),
                            min(self._sig.item(i), s), robot)
            if use:
                self._replace(px, py, s, i)
        return np.array(new).reshape(-1, 2)

    def carve(self, obs: Observation, tol_abs: float = 0.05, tol_rel: float = 0.03) -> int:
        """Delete cells that this scan shows are empty. A reading is the nearest echo in the
        beam's cone, so a cell inside a fresh beam's cone nearer than the reading
        (by ``tol_abs + tol_rel * r``, m, above the range noise) holds nothing, if it was
        seen only from farther away than it is now (near echoes are trusted over far ones,
        not the other way round). Only real echoes carve: a max-range reading may be a
        specular miss. Returns how many cells were deleted."""
        if self._n == 0:
            return 0
        r = np.asarray(obs.ranges, dtype=float)
        beams = (np.asarray(obs.fresh, dtype=bool) & (r < obs.max_range - 1e-6)).nonzero()[0]
        if beams.size == 0:
            return 0
        reach = r[beams] + obs.turret_radius
        short = reach - tol_abs - tol_rel * reach  # (b,) a cell in the cone nearer is carved, m
        x, y, th = obs.pose
        n = self._n
        cx, cy = self._cx[:n] - x, self._cy[:n] - y  # dead cells' values are never used
        dc = self._distances((x, y), cx, cy)
        # exact prefilter: a carved cell is nearer than some beam's ``short``, so than the
        # largest; the others need no angles
        near = (self._alive[:n] & (dc < self.map_range + obs.turret_radius)
                & (self._best[:n] + obs.turret_radius > dc) & (dc < short.max())).nonzero()[0]
        if near.size == 0:
            return 0
        ang = np.arctan2(cy[near], cx[near])[:, None]
        axis = th + np.asarray(obs.bearings, dtype=float)[beams]
        da = np.abs((ang - axis + np.pi) % (2 * np.pi) - np.pi)
        through = (da < 0.5 * obs.fov) & (dc[near][:, None] < short)
        kill = near[through.any(axis=1)]
        self._alive[kill] = False
        return int(kill.size)

    def _evict(self, robot: tuple[float, float]) -> None:
        pts_all = np.column_stack([self._wx[: self._n], self._wy[: self._n]])
        pts_all /= np.maximum(self._w[: self._n], 1e-12)[:, None]
        d = np.hypot(pts_all[:, 0] - robot[0], pts_all[:, 1] - robot[1])
        d[~self._alive[: self._n]] = np.inf
        keep = np.sort(np.argsort(d)[: (3 * self.capacity) // 4])
        keep = keep[self._alive[keep]]
        keys = [self._keys[i] for i in keep]
        m = keep.size
        for arr in (self._w, self._wx, self._wy, self._best, self._sig, self._alive,
                    self._cx, self._cy, self._reach, self._dr):
            arr[:m] = arr[keep]
            arr[m:] = 0
        self._keys = keys
        self._slot = {k: i for i, k in enumerate(keys)}
        self._n = m


# --------------------------------------------------------------------------- geometry of a plan


def to_local(pts: np.ndarray, origin: tuple[float, float], theta: float) -> np.ndarray:
    """Odometry-frame points (n, 2) -> local frame of a plan (origin, x axis at theta)."""
    c, s = math.cos(theta), math.sin(theta)
    d = pts - np.asarray(origin, dtype=float)
    return np.column_stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]])


def upper_hull(pts: np.ndarray) -> np.ndarray:
    """Vertices of the upper convex hull of (n, 2) points, by increasing x (monotone chain;
    of points with equal x only the highest is kept)."""
    if len(pts) == 0:
        return pts.reshape(0, 2)
    order = np.lexsort((-pts[:, 1], pts[:, 0]))
    hull: list[tuple[float, float]] = []
    last_x = None
    for px, py in pts[order].tolist():
        if px == last_x:
            continue
        last_x = px
        while len(hull) >= 2:
            (ax, ay), (bx, by) = hull[-2], hull[-1]
            if (bx - ax) * (py - ay) - (by - ay) * (px - ax) >= 0.0:  # b not above a->p
                hull.pop()
            else:
                break
        hull.append((px, py))
    return np.array(hull)


def simplify_chain(chain: np.ndarray, tol: float) -> np.ndarray:
    """Drop interior vertices of a polyline (n, 2) that lie within ``tol`` (m) of the chord
    of their neighbours, nearest first, until none does (the end points stay)."""
    pts = [tuple(p) for p in chain.tolist()]
    while len(pts) > 2:
        best, k = tol, -1
        for i in range(1, len(pts) - 1):
            (ax, ay), (bx, by), (cx, cy) = pts[i - 1], pts[i], pts[i + 1]
            den = math.hypot(cx - ax, cy - ay)
            if den <= 0.0:
                continue
            dist = abs((cx - ax) * (by - ay) - (cy - ay) * (bx - ax)) / den
            if dist < best:
                best, k = dist, i
        if k < 0:
            break
        del pts[k]
    return np.array(pts).reshape(-1, 2)


def via_points(cluster: np.ndarray, length: float, c_s: float, side: str,
               n_arc: int = 9, x_min: float = 0.1, simplify: float = 0.04) -> np.ndarray:
    """Via points (m, 2) in the local frame for passing a cluster of echoes (local, m) on
    ``side``: the interior vertices of the upper ("above") or lower ("below") convex hull of
    the start (0, 0), the goal (L, 0) and the echoes dilated by C_s (sampled with ``n_arc``
    directions over a half circle). Vertices with x outside (x_min, L - x_min) are dropped,
    and so are vertices within ``simplify`` m of the chord of their neighbours
    (:func:`simplify_chain`): sampled arc points 0.2 m apart beside the apex change the
    taut string by millimetres but, as knots, force the spline through a bend of radius
    C_s that costs about ``length of arc / C_s^2`` whatever the side, so that the cost would
    measure the arc sampling rather than how far the path must deviate.
    """
    sign = 1.0 if side == "above" else -1.0
    c = cluster * np.array([1.0, sign])
    core = upper_hull(c)
    ang = np.linspace(0.0, math.pi, n_arc)
    ring = np.column_stack([np.cos(ang), np.sin(ang)]) * c_s
    dil = (core[:, None, :] + ring[None, :, :]).reshape(-1, 2)
    dil = dil[(dil[:, 0] > x_min) & (dil[:, 0] < length - x_min)]
    allp = np.vstack([[[0.0, 0.0], [length, 0.0]], dil])
    hull = upper_hull(allp)
    if simplify > 0.0:
        hull = simplify_chain(hull, simplify)
    inner = hull[1:-1]
    return inner * np.array([1.0, sign])


class NaturalSpline:
    """A natural cubic spline as scipy's ``PPoly`` holds it: knots ``x`` (n,) and
    coefficients ``c`` (4, n - 1), piece i being ``c[0] t^3 + c[1] t^2 + c[2] t + c[3]``
    with ``t = x - x[i]``. Evaluating it gives the same floats as ``PPoly.__call__``."""

    __slots__ = ("x", "c")

    def __init__(self, x: np.ndarray, c: np.ndarray):
        self.x = x
        self.c = c

    def __call__(self, xs: np.ndarray) -> np.ndarray:
        """f at the abscissae ``xs`` (m), extrapolating the end pieces like ``PPoly``."""
        i = np.clip(np.searchsorted(self.x, xs, side="right") - 1, 0, self.c.shape[1] - 1)
        t = xs - self.x[i]
        t2 = t * t
        # scipy's evaluate_poly1 sums the powers of t in this order, not by Horner's rule
        return ((0.0 + self.c[3, i]) + self.c[2, i] * t) + self.c[1, i] * t2 + self.c[0, i] * (
            t2 * t)


def _tridiagonal_solve(dl: list[float], d: list[float], du: list[float], b: list[float]
                       ) -> list[float]:
    """Solve a tridiagonal system (sub-, main and super-diagonal, right-hand side; n >= 2)
    by Gaussian elimination with partial pivoting, operation for operation as LAPACK's
    ``dgtsv`` (which scipy's ``solve_banded`` calls), so the result is the same to the bit.
    The lists are overwritten."""
    n = len(d)
    for i in range(n - 1):
        if abs(d[i]) >= abs(dl[i]):  # no row interchange
            fact = dl[i] / d[i]
            d[i + 1] -= fact * du[i]
            b[i + 1] -= fact * b[i]
            dl[i] = 0.0
        else:  # interchange rows i and i + 1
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
    return b


def natural_spline(xs: np.ndarray, ys: np.ndarray) -> NaturalSpline:
    """The natural cubic spline through the knots (f'' = 0 at both ends), the minimiser of
    ``integral f''^2 dx`` among interpolants.

    The same floats as scipy's ``CubicSpline(xs, ys, bc_type="natural")``, by the same
    operations: the knot slopes ``s`` solve the tridiagonal system
    ``dx[i] s[i-1] + 2 (dx[i-1] + dx[i]) s[i] + dx[i-1] s[i+1]
    = 3 (dx[i] m[i-1] + dx[i-1] m[i])`` (``m`` the chord slopes) with the natural end rows
    ``2 dx s[0] + dx s[1] = 3 dy`` (:func:`_tridiagonal_solve`), then the Hermite pieces
    follow from them. Plain floats: for the 2 to 20 knots of a plan scipy's set-up costs
    ten times the arithmetic."""
    x = [float(v) for v in xs]
    y = [float(v) for v in ys]
    n = len(x)
    dx = [x[i + 1] - x[i] for i in range(n - 1)]
    dy = [y[i + 1] - y[i] for i in range(n - 1)]
    m = [dy[i] / dx[i] for i in range(n - 1)]
    d = [2.0 * dx[0]] + [2.0 * (dx[i - 1] + dx[i]) for i in range(1, n - 1)] + [2.0 * dx[-1]]
    du = [dx[0]] + [dx[i - 1] for i in range(1, n - 1)]
    dl = [dx[i] for i in range(1, n - 1)] + [dx[-1]]
    b = ([3.0 * dy[0]] + [3.0 * (dx[i] * m[i - 1] + dx[i - 1] * m[i]) for i in range(1, n - 1)]
         + [3.0 * dy[-1]])
    s = _tridiagonal_solve(dl, d, du, b)
    c = np.empty((4, n - 1))
    for i in range(n - 1):
        t = (s[i] + s[i + 1] - 2.0 * m[i]) / dx[i]
        c[0, i] = t / dx[i]
        c[1, i] = (m[i] - s[i]) / dx[i] - t
        c[2, i] = s[i]
        c[3, i] = y[i]
    return NaturalSpline(np.array(x), c)


def bending_cost(spline: Any) -> float:
    """``integral f''^2 dx`` over the spline, exactly: on a piece ``a t^3 + b t^2 + ...`` of
    width h, f'' = 6 a t + 2 b and the integral is ``12 a^2 h^3 + 12 a b h^2 + 4 b^2 h``,
    1/m."""
    a, b = spline.c[0], spline.c[1]
    h = np.diff(spline.x)
    return float(np.sum(12.0 * a * a * h**3 + 12.0 * a * b * h**2 + 4.0 * b * b * h))


def spline_path(spline: Any, origin: tuple[float, float], theta: float, length: float) -> Path:
    """A :class:`Path` from a local-frame spline."""
    coeffs = tuple(tuple(float(v) for v in spline.c[:, i]) for i in range(spline.c.shape[1]))
    return Path(float(origin[0]), float(origin[1]), float(theta), float(length),
                tuple(float(v) for v in spline.x[:-1]), coeffs)  # type: ignore[arg-type]


def component_labels(n: int, pairs: np.ndarray) -> np.ndarray:
    """Connected components of the graph on n nodes with edges ``pairs`` (k, 2): labels (n,)
    numbered by each component's lowest node, as scipy's ``connected_components`` numbers
    them. Min-label hooking with pointer jumping, vectorised (a few rounds for the
    thousands of edges of a cluttered map, where building a sparse matrix costs 4x more)."""
    lab = np.arange(n)
    if len(pairs) == 0:
        return lab
    a, b = pairs[:, 0], pairs[:, 1]
    while True:
        la, lb = lab[a], lab[b]
        lo = np.minimum(la, lb)
        new = lab.copy()
        np.minimum.at(new, la, lo)  # hook each root to the lowest label it touches
        np.minimum.at(new, lb, lo)
        while True:  # jump pointers until every node points at a root
            nxt = new[new]
            if np.array_equal(nxt, new):
                break
            new = nxt
        if np.array_equal(new, lab):
            break
        lab = new
    return np.unique(lab, return_inverse=True)[1]


def cluster_labels(pts: np.ndarray, link: float) -> tuple[np.ndarray, Any]:
    """Single-linkage clusters of (n, 2) points with link distance ``link`` (m): labels (n,)
    and the KD tree of the points."""
    from scipy.spatial import cKDTree

    tree = cKDTree(pts)
    pairs = tree.query_pairs(link, output_type="ndarray")
    return component_labels(len(pts), pairs), tree


# --------------------------------------------------------------------------- one plan


@dataclass
class Candidate:
    """One side: its cost (integral of f''^2, 1/m), clearance (m, min distance from the
    path beyond its first ``skip`` m to any echo), feasibility, knots (local) and the path."""

    side: str
    cost: float
    clearance: float
    feasible: bool
    knots: np.ndarray
    path: Path

    def as_event(self, n: int = 40) -> dict[str, Any]:
        pts = self.path.sample(n)
        return {"side": self.side, "cost": round(float(self.cost), 6),
                "clearance": (round(float(self.clearance), 4) if math.isfinite(self.clearance)
                              else None),
                "feasible": bool(self.feasible),
                "points": [[round(float(px), 4), round(float(py), 4)] for px, py in pts]}


@dataclass
class Plan:
    """Both candidates and the choice."""

    candidates: list[Candidate]
    chosen: str
    obstacles: int = 0
    tentative: bool = False  # the evidence does not separate the sides (a near-tie)

    @property
    def path(self) -> Path:
        return next(c.path for c in self.candidates if c.side == self.chosen)

    def cost(self, side: str) -> float:
        return next(c.cost for c in self.candidates if c.side == side)

    def feasible(self, side: str) -> bool:
        return next(c.feasible for c in self.candidates if c.side == side)


@dataclass(frozen=True)
class PlanParams:
    """Planner settings, m unless noted."""

    c_s: float = 0.5  # C_s, safety distance from the robot centre
    margin: float = 0.05  # an obstacle blocks within C_s + margin of the path
    link: float = 1.0  # cluster link distance (default 2 C_s)
    lateral: float = 4.0  # echoes farther than this from the start-to-goal axis are ignored
    max_obstacles: int = 4  # obstacles planned around in one plan
    feasible_frac: float = 0.5  # a path nearer than this * C_s to an echo is infeasible
    skip: float = 0.3  # the first metres of a path are not scored for clearance
    n_samples: int = 80  # path samples for clearance checks
    # a departure: of two feasible sides, one keeping C_s - clear_slack wins over one that
    # does not, whatever their costs (inf: the paper's choice by cost alone)
    clear_slack: float = 0.1
    # a departure: two sides of the same class whose costs differ by at most this fraction
    # of the larger are a near-tie: the current side is kept and the choice is tentative
    tie: float = 0.15


def plan(points: np.ndarray, start: tuple[float, float], goal: tuple[float, float],
         prm: PlanParams, sigma: np.ndarray | None = None, prefer: str | None = None
         ) -> Plan | None:
    """Plan from ``start`` to ``goal`` (odometry frame, m) around the echoes ``points``
    (n, 2) with lateral uncertainties ``sigma`` (n,), m (None: exact). Returns None when no
    obstacle blocks the straight segment.

    The choice is *tentative* when the sides are a near-tie (costs within ``prm.tie`` of
    each other, same feasibility class), or when every echo of the first blocking obstacle
    that lies within ``C_s + margin`` of the line is nearer the line than its lateral
    uncertainty (the side of the line the obstacle is on is not known yet). On a near-tie
    ``prefer`` (the side being driven) is kept; with none, the cheaper side is taken."""
    theta = math.atan2(goal[1] - start[1], goal[0] - start[0])
    length = math.hypot(goal[0] - start[0], goal[1] - start[1])
    if length < 2.0 * prm.skip or len(points) == 0:
        return None
    loc = to_local(points, start, theta)
    keep = (loc[:, 0] > -prm.link) & (loc[:, 0] < length + prm.link)
    keep &= np.abs(loc[:, 1]) < prm.lateral
    loc = loc[keep]
    sig = np.zeros(len(loc)) if sigma is None else np.asarray(sigma, dtype=float)[keep]
    if len(loc) == 0:
        return None
    labels, tree = cluster_labels(loc, prm.link)
    reach = prm.c_s + prm.margin
    xs = np.clip(loc[:, 0], 0.0, length)
    dseg = np.hypot(loc[:, 0] - xs, loc[:, 1])
    blocking = dseg < reach
    if not blocking.any():
        return None
    idx = np.flatnonzero(blocking)
    first = int(labels[idx[np.argmin(loc[idx, 0])]])
    members = {int(lab): loc[labels == lab] for lab in np.unique(labels)}
    cache: dict[tuple[int, str], np.ndarray] = {}

    def vias(lab: int, side: str) -> np.ndarray:
        key = (lab, side)
        if key not in cache:
            cache[key] = via_points(members[lab], length, prm.c_s, side)
        return cache[key]

    def fit(assign: list[tuple[int, str]]) -> tuple[Any, np.ndarray]:
        vp = [vias(lab, side) for lab, side in assign]
        allv = np.vstack([np.zeros((0, 2))] + vp)
        allv = allv[np.argsort(allv[:, 0], kind="stable")]
        knots = [(0.0, 0.0)]
        for vx, vy in allv.tolist():
            if vx - knots[-1][0] >= 0.1 and length - vx >= 0.1:
                knots.append((vx, vy))
        knots.append((length, 0.0))
        k = np.array(knots)
        return natural_spline(k[:, 0], k[:, 1]), k

    sx = np.linspace(0.0, length, prm.n_samples)
    scored = sx >= min(prm.skip, 0.5 * length)

    def score(spl: Any) -> tuple[np.ndarray, float]:
        samp = np.column_stack([sx, spl(sx)])
        dist, _ = tree.query(samp[scored])
        return samp, float(np.min(dist)) if dist.size else math.inf

    def candidate(side: str) -> Candidate:
        assign = [(first, side)]
        spl, knots = fit(assign)
        samp, clear = score(spl)
        for _ in range(prm.max_obstacles - 1):
            near = tree.query_ball_point(samp[scored], reach)
            hit = {int(labels[j]) for lst in near for j in lst} - {lab for lab, _ in assign}
            if not hit:
                break
            nxt = min(hit, key=lambda lab: float(members[lab][:, 0].min()))
            best = None
            for s2 in SIDES:
                spl2, knots2 = fit(assign + [(nxt, s2)])
                samp2, clear2 = score(spl2)
                ok = clear2 >= prm.feasible_frac * prm.c_s
                key = (not ok, bending_cost(spl2))
                if best is None or key < best[0]:
                    best = (key, s2, spl2, knots2, samp2, clear2)
            assert best is not None
            assign.append((nxt, best[1]))
            spl, knots, samp, clear = best[2], best[3], best[4], best[5]
        cost = bending_cost(spl)
        feasible = clear >= prm.feasible_frac * prm.c_s
        return Candidate(side, cost, clear, feasible, knots,
                         spline_path(spl, start, theta, length))

    cands = [candidate(s) for s in SIDES]
    clear = prm.c_s - prm.clear_slack  # a departure: prefer the side that keeps the clearance

    def klass(c: Candidate) -> tuple[bool, bool]:
        return (not c.feasible, c.clearance < clear)

    best = min(cands, key=lambda c: (*klass(c), c.cost if c.feasible else -c.clearance))
    a, b = cands
    tie = (klass(a) == klass(b) and a.feasible
           and abs(a.cost - b.cost) <= prm.tie * max(a.cost, b.cost))
    if tie and prefer in SIDES:  # keep the side being driven (none yet: the cheaper)
        best = next(c for c in cands if c.side == prefer)
    on_line = (labels == first) & blocking
    unknown = bool(np.all(np.abs(loc[on_line, 1]) <= sig[on_line]))
    return Plan(cands, best.side, len(np.unique(labels)), tentative=tie or unknown)


# --------------------------------------------------------------------------- the planner's state


@dataclass
class Planner:
    """The planning behaviour over time: the echo map, the current path and when to replan.

    ``update`` is called every control tick; it returns a new path (or None) and the
    events of the tick. Times in s.
    """

    prm: PlanParams
    goal: tuple[float, float]
    path: Path
    replan_tolerance: float = 0.1  # replan when new echoes are within C_s - this of the path, m
    min_interval: float = 0.5  # at most one replan per this long, s
    eval_interval: float = 1.0  # re-evaluate the other side at most this often, s
    switch_ratio: float = 0.7  # switch sides when the other costs less than this fraction
    map_range: float = 3.0  # echoes farther than this (sonar range, m) are not mapped
    vague_ratio: float = 0.5  # an echo this much better localised replaces a vague one
    echo_map: EchoMap = field(init=False)
    side: str | None = None
    tentative: bool = False  # the side was chosen on a near-tie: re-decide on new evidence
    last_plan_t: float = -math.inf
    last_eval_t: float = -math.inf
    pending: str | None = None
    plans: int = 0
    _samples: np.ndarray = field(init=False)
    _sample_s: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        self.echo_map = EchoMap(map_range=self.map_range, vague_ratio=self.vague_ratio)
        self._set_path(self.path)

    def _set_path(self, path: Path) -> None:
        self.path = path
        n = max(2, min(120, int(path.length / 0.05) + 2))
        self._sample_s = np.linspace(0.0, path.length, n)
        self._samples = np.array([path.point(float(s)) for s in self._sample_s])

    def update(self, obs: Observation, s_ref: float) -> tuple[Path | None, list[dict[str, Any]]]:
        """Map this scan, and plan or replan if it calls for it."""
        x, y, _ = obs.pose
        pts, rng, sig = place_echoes(obs.ranges, obs.bearings, obs.pose, obs.turret_radius,
                                     obs.max_range, obs.fov, obs.fresh, self.map_range,
                                     spread=True)
        if len(pts) == 0:
            new = pts
        else:
            self.echo_map.carve(obs)
            new = self.echo_map.add(pts, rng, (x, y), sig)
        events: list[dict[str, Any]] = []
        reason = self.pending
        if math.hypot(self.goal[0] - x, self.goal[1] - y) < 2.0 * self.prm.skip:
            return None, events
        if len(new):
            ahead = self._samples[self._sample_s >= s_ref - 0.3]
            if len(ahead):
                dd = np.hypot(new[:, None, 0] - ahead[None, :, 0],
                              new[:, None, 1] - ahead[None, :, 1])
                dmin = float(dd.min())
            else:
                dmin = math.inf
            if self.side is None and dmin < self.prm.c_s + self.prm.margin:
                events.append({"type": "obstacle_detected", "t": round(obs.t, 4),
                               "reason": f"echo {dmin:.2f} m from the path "
                               f"(< C_s + margin = {self.prm.c_s + self.prm.margin:.2f} m)",
                               "distance": round(dmin, 4)})
                reason = "obstacle detected"
            elif self.side is not None and dmin < self.prm.c_s - self.replan_tolerance:
                reason = (f"new echoes {dmin:.2f} m from the path "
                          f"(< C_s - tolerance = {self.prm.c_s - self.replan_tolerance:.2f} m)")
        if reason is not None and obs.t - self.last_plan_t < self.min_interval:
            self.pending = reason
            return None, events
        if reason is not None:
            self.pending = None
            p = self._plan(x, y)
            self.last_plan_t = self.last_eval_t = obs.t
            if p is None:
                return None, events
            return self._adopt(p, obs.t, reason, events)
        # re-evaluate the other side: after new echoes at most every eval_interval; while
        # the choice is tentative every min_interval, new cells or not (the echoes of the
        # cells already there move as the robot nears and the overlaps localise them)
        every = self.min_interval if self.tentative else self.eval_interval
        if (self.side is not None and (len(new) or self.tentative)
                and obs.t - self.last_eval_t >= every):
            self.last_eval_t = obs.t
            p = self._plan(x, y)
            if p is None or p.chosen == self.side:
                if p is not None:
                    self.tentative = p.tentative
                return None, events
            ratio = 1.0 if self.tentative else self.switch_ratio
            if p.cost(p.chosen) < ratio * p.cost(self.side) or not p.feasible(self.side):
                self.last_plan_t = obs.t
                why = "the evidence separates the sides: " if self.tentative else ""
                return self._adopt(p, obs.t, f"{why}other side cheaper "
                                   f"({p.cost(p.chosen):.3g} vs {p.cost(self.side):.3g})",
                                   events)
        return None, events

    def _plan(self, x: float, y: float) -> Plan | None:
        return plan(self.echo_map.points(), (x, y), self.goal, self.prm,
                    self.echo_map.sigmas(), self.side)

    def _adopt(self, p: Plan, t: float, reason: str, events: list[dict[str, Any]]
               ) -> tuple[Path, list[dict[str, Any]]]:
        kind = "plan" if self.side is None else "replan"
        self.side = p.chosen
        self.tentative = p.tentative
        self.plans += 1
        self._set_path(p.path)
        events.append({"type": kind, "t": round(t, 4), "reason": reason,
                       "start": [round(p.path.ox, 4), round(p.path.oy, 4)],
                       "obstacles": p.obstacles,
                       "candidates": [c.as_event() for c in p.candidates],
                       "chosen": p.chosen, "tentative": p.tentative})
        return p.path, events


def warm_up() -> None:
    """Import scipy's pieces and run one tiny plan, so that the first real plan is fast."""
    pts = np.array([[1.0, 0.05], [1.05, 0.0], [1.0, -0.05]])
    plan(pts, (0.0, 0.0), (2.0, 0.0), PlanParams())
