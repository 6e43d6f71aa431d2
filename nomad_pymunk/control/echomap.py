"""The echo map of section 3: where in its cone each sonar echo lies, and a bounded grid of
the echoes heard so far, in the odometry frame (m, rad).

* **Placement** (:func:`place_echoes`): an echo is placed with what the ring knows: a beam
  whose neighbour reads about the same range puts its echo in the overlap of the two cones
  (on the bisector of the two axes), unless the two readings differ too much for one point
  and fit a flat face read head-on (then at the face's foot: a departure, for an exact
  sonar); a beam alone puts it on its axis, since the echo must then lie in the part of the
  cone no neighbour covers. Max-range readings insert nothing.
* **Map** (:class:`EchoMap`): a bounded 0.1 m grid of echo points. A cell's point is the
  mean of its echoes weighted by ``1/range^2`` (near echoes count more), and a cell is
  deleted when a later, nearer echo shows the beam passes through it (:meth:`EchoMap.carve`),
  which removes the false points far echoes leave around corners.
* **Vague echoes** (a departure, the paper places echoes without saying how): each echo has
  a lateral uncertainty ``r tan(w)`` (``w`` half the angular width the neighbours leave:
  7.5 deg for a lone beam, 3.75 deg in an overlap). A well-localised echo (``vague_ratio``
  times the uncertainty or better) deletes the vague cells whose cones it lies in, and a
  vague reading it explains is not mapped: a thin pole 2.9 m ahead and 2.9 deg off the line
  is heard by one beam and put on its axis, on the line; the overlap echoes heard when the
  robot turns replace that guess instead of widening the obstacle across the line.
"""

from __future__ import annotations

import functools
import math

import numpy as np

from . import jit
from .base import Observation

# --------------------------------------------------------------------------- echo placement

#: the face hypotheses' arrays :func:`place_echoes` gives the kernel when it asks for none
_NO_HYP = (np.empty((0, 2)), np.empty((2, 0)))


def place_echoes(
    ranges: np.ndarray, bearings: np.ndarray, pose: tuple[float, float, float],
    turret_radius: float, max_range: float, fov: float, fresh: np.ndarray | None = None,
    map_range: float = 3.0, same_abs: float = 0.03, same_rel: float = 0.02,
    spread: bool = False, range_sigma: float = 0.0, range_quantum: float = 0.0,
    face_margin: float = 0.02, hedge_step: float = 0.0, guesses: bool = False,
    edge_ratio: float = 0.0,
) -> tuple[np.ndarray, ...]:
    """Echo points (k, 2) in the odometry frame and their ranges (k,), m; with ``spread``
    also their lateral uncertainty (k,), m, and with ``guesses`` then which of them are
    guesses (k,) bool (see below).

    A reading is the nearest echo anywhere in the beam's cone (half-angle fov/2, rad); the
    neighbours' readings narrow down where in the cone it is. Start from the whole cone and,
    for each neighbour j whose cone overlaps it:

    * j reads about the same (``|r_j - r_i| <= same_abs + same_rel * r_i``): the echo is the
      same point, in the overlap of the two cones, unless the farther reading is too long
      for one point there and fits a flat face instead (:func:`_face_foot`): then the nearer
      beam's echo is that face's foot, the farther beam's its cone edge toward it. "Too
      long" is beyond what one point gives (the transducers' offset, mm) by ``face_margin``
      (m; a round pole is no point: up to 0.017 m more for poles up to 0.2 m across at
      0.8-3.2 m, measured) plus three sigma of two readings' difference and the resolution,
      from the sonar's datasheet figures ``range_sigma`` (fraction of range) and
      ``range_quantum`` (m). With the default noise (1 %, 1 in) that exceeds the "same"
      band, so point and face are not told apart; an exact sonar (both 0) tells them apart,
      and fig3's head-on face is put at its foot (2.775 and 2.815 m: 0.15 deg off the axis,
      where the overlap rule put it 11 deg off, 0.54 m up the face);
    * j reads longer, or nothing: the echo is not in j's cone (j would read it), so it is
      in the part of the cone j does not cover;
    * j reads shorter: j's nearer surface most likely runs on into this cone, whose nearest
      point is then at the cone's edge toward j. Both neighbours shorter (and neither the
      same) is a conflict for one point; then the echo goes at the edge toward each
      neighbour whose reading is within ``edge_ratio`` times ours (a guess at each, a
      departure), else on the axis. A surface that runs from j's echo out to our range at
      our edge recedes by ``r_i - r_j`` over at most the 22.5 deg between the axes: by more
      than about 0.16 ``r_i`` it would meet our beam beyond the 22.5 deg specular angle
      of a Polaroid face and give no echo there (a corridor's side walls, read by both
      neighbours of a beam down the corridor, whose echo is the end wall on its axis: with
      a guess at each edge instead, the navigator looped by a goal at a corridor's end).
      Seen in `several` with noise on (seeds 9, 10, 11): a beam between the L block's face
      (2.87 m) and the small block (0.86 m) read the face's corner at its edge (2.97 m); on
      its axis the echo was 0.77 m off, and a replan cut the corner.

    The echo goes at the middle of what is left (on the axis if the constraints conflict),
    at ``range_i`` from the transducer on the turret rim. Both neighbours reading the same
    is such a conflict for one point but what a surface across the three cones gives (a
    face or a wall read head-on): its echo goes on the axis with an overlap's uncertainty,
    not as a guess (else the two overlap echoes beside it replace it as vague, and a plan
    can thread between them through the face: `box` with noise on, seeds 1, 3, 4, 6).
    Readings at max range, beyond ``map_range`` or not fresh are skipped.

    *Face hypotheses* (``hedge_step`` > 0, a departure): when two beams read the same and
    one point in their overlap explains them, a flat face may explain them too (with noise
    on, any face read head-on near the overlap; with an exact sonar, one whose foot is a few
    degrees off it, fig6's box). Then the nearer beam's cone (both beams' when the two read
    exactly alike; on both sides when both neighbours read the same) also gets the face the
    two readings give as they are (its foot by :func:`_face_foot` with no margin, up to the
    overlap's edge; two equal readings are taken half a quantum apart, the mean of what the
    rounding hides when the farther is the longer; with noise on, two readings that differ
    by less than the noise can give either order, so the farther beam also gets the face
    its reading gives, taken as equal to the nearer: with 1 % and 1 in, 0.12 m at 2.8 m,
    and fig6's face, heard on the axis of the beam that read 0.02-0.10 m longer, was the
    face the first plan ran through in seeds 18, 24 and 25), as points at its range every
    ``hedge_step`` m, inside what the longer-reading neighbours leave. They are returned
    apart (three more arrays: points (h, 2), ranges (h,) and the overlap's lateral
    uncertainty (h,), m): they are not echoes, and the planner uses them for its first
    plan only (:class:`.planner.Planner`).

    The lateral uncertainty is ``range_i * tan(w)``, ``w`` half the angular width of what is
    left: a lone beam whose neighbours read longer keeps the 15 deg between their cones
    (``w`` = 7.5 deg, 0.38 m at 2.9 m), an echo in the overlap of two cones the 7.5 deg
    overlap (``w`` = 3.75 deg); an echo put at a cone edge by a shorter neighbour, or on the
    axis because the constraints conflict, is a guess and keeps the whole cone (``w = fov/2``),
    except an echo whose two neighbours both read the same (a surface across the cone, above):
    it and an echo placed on a face keep the overlap's 3.75 deg. The echoes that keep the
    whole cone are the *guesses* flagged with ``guesses``: the echo map does not let a
    better-localised cell explain them away (:meth:`EchoMap.add`, ``firm``).

    With the compiled kernels (:mod:`.jit`) the ring is placed by :func:`.kernels.place`,
    the same floats bit for bit (tests/test_kernels.py); else by :func:`_place_python`.
    """
    k = jit.kernels()
    if k is None:
        return _place_python(ranges, bearings, pose, turret_radius, max_range, fov, fresh,
                             map_range, same_abs, same_rel, spread, range_sigma,
                             range_quantum, face_margin, hedge_step, guesses, edge_ratio)
    r = np.ascontiguousarray(ranges, dtype=float)
    n = r.size
    fr = (np.ones(n, dtype=bool) if fresh is None
          else np.ascontiguousarray(fresh, dtype=bool))
    bb = np.ascontiguousarray(bearings, dtype=float)
    x, y, th = pose
    args = (r, bb, fr, float(x), float(y), float(th), float(turret_radius), float(max_range),
            float(fov), float(map_range), float(same_abs), float(same_rel),
            float(range_quantum), float(face_margin), float(hedge_step),
            3.0 * math.sqrt(2.0) * range_sigma, float(edge_ratio))
    out, rs, gss = np.empty((2 * n, 2)), np.empty((2, 2 * n)), np.empty(2 * n, dtype=bool)
    if hedge_step > 0.0:
        room = 4 * n + 16
        hyp, hrs = np.empty((room, 2)), np.empty((2, room))
    else:  # no hypotheses, none written: the kernel is given no room
        hyp, hrs = _NO_HYP
    m, h = k.place(*args, out, rs, gss, hyp, hrs)
    if h < 0:  # more hypotheses than room for them: again, with room
        hyp, hrs = np.empty((-h, 2)), np.empty((2, -h))
        m, h = k.place(*args, out, rs, gss, hyp, hrs)
    res: tuple[np.ndarray, ...] = (out[:m], rs[0, :m])
    if spread:
        res += (rs[1, :m],)
        if guesses:
            res += (gss[:m],)
    if hedge_step > 0.0:
        res += (hyp[:h], hrs[0, :h], hrs[1, :h])
    return res


def _place_python(
    ranges: np.ndarray, bearings: np.ndarray, pose: tuple[float, float, float],
    turret_radius: float, max_range: float, fov: float, fresh: np.ndarray | None,
    map_range: float, same_abs: float, same_rel: float, spread: bool, range_sigma: float,
    range_quantum: float, face_margin: float, hedge_step: float, guesses: bool,
    edge_ratio: float,
) -> tuple[np.ndarray, ...]:
    """:func:`place_echoes` in Python (the reference, and the code without numba)."""
    r: list[float] = np.asarray(ranges, dtype=float).tolist()
    b: tuple[float, ...] = tuple(np.asarray(bearings, dtype=float).tolist())
    n = len(r)
    neighbours = _overlapping_neighbours(b, fov) if n >= 3 else ()
    no_echo = max_range - 1e-6
    valid = [v < no_echo for v in r]
    fr = [True] * n if fresh is None else [bool(v) for v in fresh]
    x, y, th = pose
    half = 0.5 * fov
    noise_k = 3.0 * math.sqrt(2.0) * range_sigma  # 3 sigma of two readings' difference
    out: list[tuple[float, float]] = []
    rng: list[float] = []
    sig: list[float] = []
    gss: list[bool] = []
    hyp: list[tuple[float, float]] = []
    hyp_r: list[float] = []
    hyp_s: list[float] = []
    for i in range(n):
        ri = r[i]
        if not (valid[i] and fr[i] and ri <= map_range):
            continue
        lo, hi = -half, half
        guess = False
        same = 0  # neighbours that read the same
        w_face = 0.0  # > 0: placed on a face, with an overlap's uncertainty (rad)
        xlo, xhi = -half, half  # what the longer-reading neighbours leave (rad)
        hedges: list[tuple[float, ...]] = []  # face hypotheses: foot, edge, width (rad)
        edges: list[float] = []  # the edges toward shorter neighbours near our range (rad)
        if n >= 3:
            tol = same_abs + same_rel * ri
            for j, edge, pos in neighbours[i]:
                diff = r[j] - ri if valid[j] else math.inf
                face = (_face_foot(min(ri, r[j]), max(ri, r[j]), edge, half, turret_radius,
                                   face_margin + noise_k * max(ri, r[j]) + range_quantum)
                        if abs(diff) <= tol else None)
                if face is not None:  # a face: at our foot, or at our edge toward j's foot
                    at = (face if diff > 0.0 else half) * (1.0 if pos else -1.0)
                    lo, hi = max(lo, at), min(hi, at)
                    w_face = 0.5 * (half - abs(edge))
                elif abs(diff) <= tol:  # the same echo: in the overlap
                    lo, hi = (max(lo, edge), hi) if pos else (lo, min(hi, edge))
                    same += 1
                    # we are the nearer beam, or may be: the noise can swap the two
                    if hedge_step > 0.0 and (diff >= 0.0 or -diff <= noise_k * ri
                                             + range_quantum):
                        # equal readings: the rounding hides up to a quantum; half of it
                        far = r[j] if diff > 0.0 else ri + 0.5 * range_quantum
                        foot = _face_foot(ri, far, edge, half, turret_radius)
                        if foot is not None:
                            sgn = 1.0 if pos else -1.0
                            hedges.append((foot * sgn, abs(edge) * sgn,
                                           0.5 * (half - abs(edge))))
                elif diff > tol:  # j would have seen it: not in the overlap
                    lo, hi = (lo, min(hi, edge)) if pos else (max(lo, edge), hi)
                    xlo, xhi = (xlo, min(xhi, edge)) if pos else (max(xlo, edge), xhi)
                else:  # j's nearer surface runs on into our cone: our edge toward j
                    lo, hi = (max(lo, half), hi) if pos else (lo, min(hi, -half))
                    guess = True
                    if -diff <= edge_ratio * ri:
                        edges.append(half if pos else -half)
        off = 0.5 * (lo + hi) if lo <= hi else 0.0
        if w_face and lo <= hi:  # as well placed as an overlap echo (it may be a pole)
            w = w_face
        elif same == 2 and not guess:  # in both overlaps: a surface across the cone
            w = 0.5 * (half - abs(neighbours[i][0][1]))
        else:
            w = 0.5 * (hi - lo) if (lo <= hi and not guess) else half
        a = th + b[i]
        ox, oy = x + turret_radius * math.cos(a), y + turret_radius * math.sin(a)
        # both neighbours shorter: a guess at the edge toward each that reads near our range
        offs = (off,)
        if edges and guess and lo == half and hi == -half and same == 0:
            offs = tuple(edges)
        for o in offs:
            out.append((ox + ri * math.cos(a + o), oy + ri * math.sin(a + o)))
            rng.append(ri)
            sig.append(ri * math.tan(w))
            gss.append(w == half)
        for hedge in hedges:  # one per neighbour that reads the same, on its side
            for psi in _hedge_angles(hedge, xlo, xhi, ri, hedge_step):
                hyp.append((ox + ri * math.cos(a + psi), oy + ri * math.sin(a + psi)))
                hyp_r.append(ri)
                hyp_s.append(ri * math.tan(hedge[2]))
    res = ((np.array(out), np.array(rng)) if out else (np.zeros((0, 2)), np.zeros(0)))
    if spread:
        res += (np.array(sig),)
        if guesses:
            res += (np.array(gss, dtype=bool),)
    if hedge_step > 0.0:
        res += (np.array(hyp).reshape(-1, 2), np.array(hyp_r), np.array(hyp_s))
    return res


def _hedge_angles(hedge: tuple[float, ...], xlo: float, xhi: float, r: float,
                  step: float) -> list[float]:
    """Angles off the axis (rad) of the face hypotheses from the foot ``hedge[0]`` toward
    the overlap's edge ``hedge[1]`` (both signed, rad), every ``step`` m at range ``r`` (m),
    within [xlo, xhi] (rad); the edge itself is left out (the overlap echo is there)."""
    foot, edge = hedge[0], hedge[1]
    a0, a1 = max(min(foot, edge), xlo), min(max(foot, edge), xhi)
    if a1 <= a0:
        return []
    k = max(1, math.ceil(r * (a1 - a0) / step))
    start = a0 if foot <= edge else a1
    d = (a1 - a0) / k if foot <= edge else -(a1 - a0) / k
    return [start + q * d for q in range(k)]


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


def _face_foot(r_near: float, r_far: float, edge: float, half: float, turret: float,
               margin: float = 0.0) -> float | None:
    """Where a flat face lies that two overlapping beams both read (m, rad), or None when a
    single point in their overlap explains the two readings as well.

    The nearer reading ``r_near`` is taken as the foot of the perpendicular from its
    transducer, at an angle ``psi`` off its axis toward the other beam; the other beam then
    reads the face at its own cone edge nearest the first axis (``|edge|`` off that axis),
    from a transducer ``turret`` away on the ring. Solving the farther reading for ``psi``
    (the range grows as the foot moves away from the overlap; bisection on [-half, |edge|])
    gives the foot's angle, rad (positive toward the other beam). A foot at or beyond
    ``|edge|`` lies in the overlap, where one point and one face read alike, and so does a
    farther reading within ``margin`` (m) of what such a point gives: None then, and the
    overlap rule of :func:`place_echoes` applies.
    """
    e = abs(edge)
    g = e + half  # the angle between the two axes
    c1, s1 = turret * (1.0 - math.cos(g)), turret * math.sin(g)

    def far(psi: float) -> float:  # the farther beam's reading of a face with foot at psi
        return (r_near + c1 * math.cos(psi) - s1 * math.sin(psi)) / math.cos(e - psi)

    if r_far <= far(e) + margin:
        return None
    lo, hi = -half, e
    if r_far >= far(lo):
        return lo
    for _ in range(30):  # far() falls monotonically on [-half, e]: 30 halvings, < 1e-9 rad
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if far(mid) > r_far else (lo, mid)
    return 0.5 * (lo + hi)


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
        self._firm = np.zeros(capacity, dtype=bool)  # holds a guess (add(..., firm))
        # replacement reach: max(sigma, range tan(half_cone)) + 2 cell, a guess's 2 cell
        # caches, refreshed when a cell changes (_store): point, replacement reach and
        # distance from ``_dr_from`` (m), the robot position for which _distances() last
        # computed them all (in carve() or add(); add() redoes it for another position)
        self._cx = np.zeros(capacity)
        self._cy = np.zeros(capacity)
        self._reach = np.zeros(capacity)
        self._dr = np.zeros(capacity)
        self._dr_from: tuple[float, float] | None = None
        self._reach_max = 0.0  # at least the largest reach of any cell, m
        self._n = 0
        self.replaced = 0  # vague cells deleted by better-localised echoes so far
        self._jit = jit.kernels()  # compiled per-scan loops (same results), or None
        # the keys of _slot for the kernels (_key_table), None until built or once stale
        self._table: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        self._scratch: tuple[np.ndarray, ...] | None = None  # _carve_jit's working arrays

    def __len__(self) -> int:
        return int(self._alive[: self._n].sum())

    def __getstate__(self) -> dict[str, object]:
        """Picklable and deep-copyable: the compiled kernels (a module) are not copied but
        looked up again (:meth:`__setstate__`)."""
        state = self.__dict__.copy()
        state["_jit"] = state["_jit"] is not None
        state["_scratch"] = None  # working arrays: not state
        return state

    def __setstate__(self, state: dict[str, object]) -> None:
        self._table = self._scratch = None  # (a state from before they were kept)
        self.__dict__.update(state)
        self._jit = jit.kernels() if state["_jit"] else None

    def points(self) -> np.ndarray:
        """(n, 2) echo points, m."""
        a = self._alive[: self._n]
        return np.column_stack([self._cx[: self._n][a], self._cy[: self._n][a]])

    def sigmas(self) -> np.ndarray:
        """(n,) lateral uncertainty of the points of :meth:`points`, m."""
        return self._sig[: self._n][self._alive[: self._n]].copy()

    @staticmethod
    def _hypot(dx: float, dy: float) -> float:
        """``np.hypot(dx, dy)`` of two floats, the same float (both are the C library's
        ``hypot``: CPython's complex ``abs`` calls it) at a tenth of the cost of a numpy
        scalar call; ``math.hypot`` is another algorithm and differs in the last bit now
        and then. tests/test_echomap.py checks the two agree."""
        return abs(complex(dx, dy))

    def _store(self, i: int, w: float, wx: float, wy: float, best: float, sig: float,
               robot: tuple[float, float]) -> None:
        """Set cell i's sums (weight ``w``, weighted x and y ``wx``, ``wy``, m), the smallest
        range it was seen from and lateral uncertainty of its echoes (m), and recompute the
        values cached from them: its point ``wx / w``, ``wy / w``, its replacement reach
        ``max(sigma, range tan(half_cone)) + 2 cell`` (:meth:`_replace`; ``2 cell`` for a
        cell holding a guess, :meth:`add`) and its distance from ``robot``."""
        cx, cy = wx / w, wy / w
        self._w[i], self._wx[i], self._wy[i] = w, wx, wy
        self._best[i], self._sig[i] = best, sig
        self._cx[i], self._cy[i] = cx, cy
        self._reach[i] = reach = (2.0 * self.cell if self._firm[i] else
                                  max(sig, best * self.tan_half) + 2.0 * self.cell)
        if reach > self._reach_max:
            self._reach_max = reach
        self._dr[i] = self._hypot(cx - robot[0], cy - robot[1])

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
            sig: np.ndarray | None = None, firm: np.ndarray | None = None) -> np.ndarray:
        """Insert echo points (k, 2; odometry frame, m) seen from ranges ``rng`` (m) with
        lateral uncertainty ``sig`` (m; None: all exact, no replacement); return those that
        opened a cell that was empty (the newly seen echoes), (k, 2).

        ``firm`` (k,) bool, a departure: the guesses of :func:`place_echoes` (an echo put at
        its cone's edge because a neighbour reads shorter: the neighbour's surface runs on
        into this cone). Such a reading is not the same point as the neighbour's echo, so
        no cell explains it away: it goes in after the others, neither explained nor
        replacing others. Seen in fig3 with noise on (seeds 23, 27, 28; `box` seed 28): the
        face's foot on beam 0's axis explained the reading of the beam beside it, the face's
        extent was lost and the first plan ran 0.44 m through the box; with the guess kept it
        goes round. A cell holding a guess is replaced later only by a better-localised echo
        in the cell itself or the next one (within the reach's ``2 cell`` slack): the guess
        is at its cone's edge, not anywhere in the cone, so an echo farther off is another
        point of the surface (`several` with noise on, seed 14: the echoes of the L block's
        face below replaced the guess at its corner, and a replan cut the corner). Kept from
        replacement altogether, `several` looped (seeds 1 and 2).

        The echoes go in one after another, in order: whether an echo is explained
        (:meth:`_explained`) and which cells it replaces (:meth:`_replace`) depend on the
        echoes of the same scan before it. :meth:`_add_scan` does exactly that with the
        tests against the cells as they were before the scan batched over the scan (numpy)
        and only the cells the scan itself changes tested one by one; :meth:`_add_each` is
        the plain loop, used when the map may fill up during the scan (an eviction
        renumbers the cells) or without replacement. tests/test_echomap.py checks that
        the two give the same map, bit for bit."""
        if (self._jit is not None and sig is not None and self.vague_ratio > 0.0
                and self._n + len(rng) <= self.capacity):
            return self._add_jit(pts, rng, robot, sig, firm)
        if firm is not None and firm.any():
            keep = ~firm
            sg = np.asarray(sig, dtype=float) if sig is not None else np.zeros(len(rng))
            new = self._add_judged(pts[keep], rng[keep], robot, sg[keep], sig is not None)
            return np.vstack([new, self._add_firm(pts[firm], rng[firm], robot, sg[firm])])
        sg = np.zeros(len(rng)) if sig is None else np.asarray(sig, dtype=float)
        return self._add_judged(pts, rng, robot, sg, sig is not None)

    def _add_judged(self, pts: np.ndarray, rng: np.ndarray, robot: tuple[float, float],
                    sg: np.ndarray, spread: bool) -> np.ndarray:
        """:meth:`add` of echoes that may be explained and replace (``spread``: their
        uncertainties ``sg`` are given; else all exact, no replacement)."""
        use = self.vague_ratio > 0.0 and spread
        if self._dr_from != (robot[0], robot[1]):  # else carve() has just computed them
            self._distances(robot)
        if use and self._n + len(rng) <= self.capacity:
            return self._add_scan(pts, rng, robot, sg)
        return self._add_each(pts, rng, robot, sg, use)

    def _add_firm(self, pts: np.ndarray, rng: np.ndarray, robot: tuple[float, float],
                  sg: np.ndarray) -> np.ndarray:
        """Insert the firm echoes of :meth:`add` one by one: not explained, not replacing."""
        if self._dr_from != (robot[0], robot[1]):
            self._distances(robot)
        new: list[tuple[float, float]] = []
        for (px, py), r, s in zip(pts.tolist(), rng.tolist(), sg.tolist(), strict=True):
            self._insert(px, py, r, s, robot, new, firm=True)
        return np.array(new).reshape(-1, 2)

    def _insert(self, px: float, py: float, r: float, s: float, robot: tuple[float, float],
                new: list[tuple[float, float]], firm: bool = False) -> int:
        """Put the echo at (px, py) (m), range r, lateral uncertainty s (m) into its cell,
        opening the cell if it is empty (then (px, py) goes to ``new``); return the cell."""
        inv = 1.0 / self.cell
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
                self._table = None  # a key the kernels' table lacks
            self._alive[i] = True
            self._firm[i] = firm
            new.append((px, py))
            self._store(i, w, w * px, w * py, r, s, robot)
        else:
            if firm:
                self._firm[i] = True
            self._store(i, self._w.item(i) + w, self._wx.item(i) + w * px,
                        self._wy.item(i) + w * py, min(self._best.item(i), r),
                        min(self._sig.item(i), s), robot)
        return i

    def _add_each(self, pts: np.ndarray, rng: np.ndarray, robot: tuple[float, float],
                  sg: np.ndarray, use: bool) -> np.ndarray:
        """:meth:`add` one echo after another, each test over all cells (the reference)."""
        new: list[tuple[float, float]] = []
        for (px, py), r, s in zip(pts.tolist(), rng.tolist(), sg.tolist(), strict=True):
            if use and self._n and self._explained(px, py, r, s, robot):
                continue
            i = self._insert(px, py, r, s, robot, new)
            if use:
                self._replace(px, py, s, i)
        return np.array(new).reshape(-1, 2)

    def _scan_pairs(self, pts: np.ndarray, rng: np.ndarray, sg: np.ndarray, dist: list[float]
                    ) -> tuple[tuple[list[int], list[int]], tuple[list[int], list[int]]]:
        """For each echo j of a scan (points ``pts`` (k, 2), ranges ``rng``, lateral
        uncertainties ``sg`` and distances from the robot ``dist`` (k,), m), the cells alive
        now that would explain it (:meth:`_explained`) and those it would replace
        (:meth:`_replace`), with the cells as they are before the scan: the same tests on
        elementwise the same floats, for all (echo, cell) pairs at once. Each as (cells,
        ptr): echo j's cells are ``cells[ptr[j]:ptr[j + 1]]``.

        A pair whose distances from the robot differ by more than the radial tolerance
        (explained) or the cell's cone reach (replaced: triangle inequality, with a slack of
        1e-9, far above the rounding) cannot pass, nor a cell that is that far from every
        echo; the costly lateral distance is taken only for the pairs that pass the rest."""
        n, k = self._n, len(rng)
        none: tuple[list[int], list[int]] = ([], [0] * (k + 1))
        if not n or not k:
            return none, none
        vs = self.vague_ratio * sg  # (k,) the thresholds of _explained, m
        tol = 0.05 + 0.03 * rng
        arc = np.maximum(sg, rng * self.tan_half) + self.cell
        lim = max(float(tol.max()), float(arc.max()), self._reach_max) * (1.0 + 1e-9)
        dr = self._dr[:n]
        cols = (self._alive[:n] & (dr >= min(dist) - lim)
                & (dr <= max(dist) + lim)).nonzero()[0]
        m = cols.size
        if not m:
            return none, none
        ad = np.abs(dr[cols] - np.array(dist)[:, None])  # (k, m) radial offsets, m
        sig = self._sig[cols]
        e0 = (sig <= vs[:, None]) & (ad <= tol[:, None])  # (k, m)
        # vague, and radially within the cell's reach (the lateral test implies it)
        r0 = (self.vague_ratio * sig >= sg[:, None]) & (ad <= self._reach[cols] + 1e-9)
        # (flatnonzero: a 2-D nonzero costs about 5 times as much at these sizes)
        flat = np.flatnonzero(e0 | r0)
        jj, cc = flat // m, flat % m
        cells = cols[cc]
        lat = np.hypot(self._cx[cells] - pts[jj, 0], self._cy[cells] - pts[jj, 1])
        expl = e0.ravel()[flat] & (lat <= arc[jj])  # in the arc too
        repl = r0.ravel()[flat] & (lat <= self._reach[cells])  # the echo in the cell's cone
        bins = np.arange(k + 1)
        return ((cells[expl].tolist(), np.searchsorted(jj[expl], bins).tolist()),
                (cells[repl].tolist(), np.searchsorted(jj[repl], bins).tolist())
                if repl.any() else none)

    def _add_scan(self, pts: np.ndarray, rng: np.ndarray, robot: tuple[float, float],
                  sg: np.ndarray) -> np.ndarray:
        """:meth:`add` with replacement, no eviction possible: the same result as
        :meth:`_add_each`. A cell the scan has not touched (not stored into, not deleted)
        is as it was, so its tests are those of :meth:`_scan_pairs`; the cells the scan
        has touched (a few) are tested as :meth:`_explained` and :meth:`_replace` test
        them, on their current values."""
        pl = pts.tolist()
        dist = [math.hypot(px - robot[0], py - robot[1]) for px, py in pl]
        if self._jit is not None:
            return self._add_scan_jit(pl, pts, rng, robot, sg, dist)
        rl, sl = rng.tolist(), sg.tolist()
        (ec, ep), (rc, rp) = self._scan_pairs(pts, rng, sg, dist)
        vr, tan_half, cell = self.vague_ratio, self.tan_half, self.cell
        hypot = self._hypot
        # the cells stored into by this scan: their sigma, distance from the robot, point
        # and reach now (m, Python floats: the arrays' values), and those deleted since
        now: dict[int, tuple[float, float, float, float, float]] = {}
        dead: set[int] = set()
        changed: set[int] = set()  # the cells stored into or deleted by this scan
        new: list[tuple[float, float]] = []
        for j, (px, py) in enumerate(pl):
            r, s = rl[j], sl[j]
            e0, e1 = ep[j], ep[j + 1]
            if e1 > e0 and (not changed or any(c not in changed for c in ec[e0:e1])):
                continue  # explained by a cell the scan has not changed
            if now:
                vs, tol, arc = vr * s, 0.05 + 0.03 * r, max(s, r * tan_half) + cell
                if any(cs <= vs and abs(cd - dist[j]) <= tol and hypot(ccx - px, ccy - py) <= arc
                       and c not in dead for c, (cs, cd, ccx, ccy, _) in now.items()):
                    continue  # explained by a cell this scan stored into
            i = self._insert(px, py, r, s, robot, new)
            now[i] = (self._sig.item(i), self._dr.item(i), self._cx.item(i), self._cy.item(i),
                      self._reach.item(i))
            dead.discard(i)
            changed.add(i)
            kill = [c for c in rc[rp[j]:rp[j + 1]] if c not in changed]
            kill += [c for c, (cs, _, ccx, ccy, cr) in now.items()
                     if c != i and vr * cs >= s and hypot(ccx - px, ccy - py) <= cr
                     and c not in dead]
            for c in kill:
                self._alive[c] = False
                dead.add(c)
                changed.add(c)
            self.replaced += len(kill)
        return np.array(new).reshape(-1, 2)

    def _add_scan_jit(self, pl: list[list[float]], pts: np.ndarray, rng: np.ndarray,
                      robot: tuple[float, float], sg: np.ndarray, dist: list[float]
                      ) -> np.ndarray:
        """:meth:`_add_scan` by the compiled kernel (:func:`.kernels.add_echoes`, all the
        echoes judged; it takes the distances ``dist`` again itself, the same floats)."""
        return self._add_jit(pts, rng, robot, sg, None)

    def _add_jit(self, pts: np.ndarray, rng: np.ndarray, robot: tuple[float, float],
                 sig: np.ndarray, firm: np.ndarray | None) -> np.ndarray:
        """:meth:`add` with replacement when no eviction can happen (``n + k`` within the
        capacity), by the compiled kernel (:func:`.kernels.add_echoes`): the echoes not
        ``firm`` as :meth:`_add_scan` adds them, then the firm ones as :meth:`_add_firm`
        does, in one call (:func:`.kernels.add_keyed`), which also looks the echoes' cells
        up, in a table of the keys (:meth:`_key_table`, built again after the keys changed
        otherwise: ``_table`` None) kept beside the key -> slot dictionary; the keys of the
        cells it opens go into the dictionary here."""
        if self._dr_from != (robot[0], robot[1]):  # else carve() has just computed them
            self._distances(robot)
        if self._table is None:
            self._table = self._key_table()
        k = len(rng)
        n0 = self._n
        new = np.empty((k, 2))
        okeys = np.empty((k, 2), dtype=np.int64)
        fe = np.zeros(k, dtype=bool) if firm is None else np.ascontiguousarray(firm, dtype=bool)
        n, self._reach_max, replaced, q = self._jit.add_keyed(
            self._w, self._wx, self._wy, self._best, self._sig, self._alive, self._cx,
            self._cy, self._reach, self._dr, self._firm, n0,
            np.ascontiguousarray(pts, dtype=float), np.ascontiguousarray(rng, dtype=float),
            np.ascontiguousarray(sig, dtype=float), fe, 1.0 / self.cell, *self._table,
            float(robot[0]), float(robot[1]), self.vague_ratio, self.tan_half, self.cell,
            self._reach_max, new, okeys)
        if n > n0:
            slot, keys = self._slot, self._keys
            for i, (kx, ky) in enumerate(okeys[:n - n0].tolist(), start=n0):
                slot[kx, ky] = i
                keys.append((kx, ky))
        self._n = n
        self.replaced += replaced
        return new[:q]

    def _key_table(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The cell keys of ``_keys`` (slot i's at i) as the open-addressing table of
        :func:`.kernels.key_find` (kx, ky, slot; -1 where empty), at least twice the
        capacity long, so at most half full."""
        size = 1 << max(4, (2 * self.capacity - 1).bit_length())
        tab = (np.zeros(size, dtype=np.int64), np.zeros(size, dtype=np.int64),
               np.full(size, -1, dtype=np.int64))
        keys = np.array(self._keys, dtype=np.int64).reshape(-1, 2)
        self._jit.key_table(keys, *tab)
        return tab

    def carve(self, obs: Observation, tol_abs: float = 0.05, tol_rel: float = 0.03) -> int:
        """Delete cells that this scan shows are empty. A reading is the nearest echo in the
        beam's cone, so a cell inside a fresh beam's cone nearer than the reading
        (by ``tol_abs + tol_rel * r``, m, above the range noise) holds nothing, if it was
        seen only from farther away than it is now (near echoes are trusted over far ones,
        not the other way round). Only real echoes carve: a max-range reading may be a
        specular miss. A cell is inside the cone when its point is, by its lateral
        uncertainty (``sigma / distance`` rad, at most an overlap echo's,
        :meth:`_spare_max`) to spare: its echo may be anywhere within sigma of its point,
        and a cone that holds the point but not all of that does not show the echo absent.
        Seen in `several` with noise on (seeds 16, 27): an echo put 0.16 m beyond a box's
        corner, sigma 0.19 m, was carved by a beam grazing the corner, and a replan cut it.
        Returns how many cells were deleted."""
        if self._n == 0:
            return 0
        if self._jit is not None:
            return self._carve_jit(obs, tol_abs, tol_rel)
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
        near = (self._alive[:n] & (dc < min(self.map_range + obs.turret_radius, short.max()))
                & (self._best[:n] + obs.turret_radius > dc)).nonzero()[0]
        if near.size == 0:
            return 0
        ang = np.arctan2(cy[near], cx[near])[:, None]
        axis = th + np.asarray(obs.bearings, dtype=float)[beams]
        da = np.abs((ang - axis + np.pi) % (2 * np.pi) - np.pi)
        # inside the cone with its lateral uncertainty (as an angle, rad) to spare
        w = np.minimum(self._sig[near] / np.maximum(dc[near], 1e-9), self._spare_max(obs))
        through = (da + w[:, None] < 0.5 * obs.fov) & (dc[near][:, None] < short)
        kill = near[through.any(axis=1)]
        self._alive[kill] = False
        return int(kill.size)

    def _carve_jit(self, obs: Observation, tol_abs: float, tol_rel: float) -> int:
        """:meth:`carve` by the compiled kernels (:func:`.kernels.carve_near`,
        :func:`.kernels.carve_through`), the cells' bearings by numpy's ``arctan2`` between
        them (the kernels' would be the C library's, not always the same float). The
        kernels' working arrays (``_scratch``: near cells, their offsets, m, the carving
        beams and their reach, m) are the map's, allocated once."""
        n, jit = self._n, self._jit
        x, y, th = obs.pose
        dr = self._dr
        ranges = np.ascontiguousarray(obs.ranges, dtype=float)
        nb = ranges.size
        sc = self._scratch
        if sc is None or sc[3].size < nb:
            cap = self.capacity
            sc = self._scratch = (np.empty(cap, dtype=np.int64), np.empty(cap), np.empty(cap),
                                  np.empty(nb, dtype=np.int64), np.empty(nb))
        near, ox, oy, beams, short = sc
        b, m = jit.carve_near(
            ranges, np.ascontiguousarray(obs.fresh, dtype=bool), obs.max_range,
            obs.turret_radius, tol_abs, tol_rel, self.map_range, n, self._cx, self._cy,
            self._alive, self._best, x, y, dr, near, ox, oy, beams, short)
        if b == 0:
            return 0
        self._dr_from = (x, y)
        if m == 0:
            return 0
        return jit.carve_through(near[:m], np.arctan2(oy[:m], ox[:m]), dr, self._sig,
                                 float(obs.fov), th,
                                 np.ascontiguousarray(obs.bearings, dtype=float), beams, b,
                                 short, self._alive)

    @staticmethod
    def _spare_max(obs: Observation) -> float:
        """The most of a cell's uncertainty :meth:`carve` asks a cone to hold, rad: an
        overlap echo's, half the overlap of two neighbouring cones (3.75 deg for 30 deg
        cones 22.5 deg apart). A guess keeps the whole cone's uncertainty, which no other
        cone would ever hold: its cell could never be carved (`several` with the paper's
        laws then looped)."""
        return max(0.0, 0.5 * (obs.fov - 2.0 * math.pi / len(obs.bearings)))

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
                    self._firm,
                    self._cx, self._cy, self._reach, self._dr):
            arr[:m] = arr[keep]
            arr[m:] = 0
        self._keys = keys
        self._slot = {k: i for i, k in enumerate(keys)}
        self._table = None
        self._n = m

