"""Path planning, section 3: spline candidates above and below the obstacles, the choice,
and replanning (Fig. 2, Fig. 3).

The planner's inputs are in the odometry frame (m, rad). A plan works in its *start-goal
frame*: origin at the robot's odometry position when the plan is made, x axis toward the
goal; a candidate path is ``y = f(x)`` there, for ``0 <= x <= L``. The pieces it uses live
beside it: the echo map in :mod:`.echomap`, the splines and their cost in :mod:`.spline`,
the frame, the obstacle clusters and the via points in :mod:`.viapoints`.

* **Obstacles**: echoes within ``cluster_link`` (default ``2 C_s``: no gap narrower than that
  can be passed at the safety distance) are one obstacle (single-linkage clustering).
* **Candidates**: an obstacle blocks when the path comes within ``C_s + margin`` of it. For
  the side "above" the via points are the interior vertices of the upper convex hull of the
  start, the goal and the obstacle's echoes dilated by ``C_s`` (the taut string over the
  safety region); "below" likewise with the lower hull. The path is the natural cubic spline
  through start, via points and goal, which minimises ``integral f''^2 dx`` among curves
  through those points (eq. (7) with ``f''`` for the curvature); that integral is the cost
  (:func:`.spline.bending_cost`, exact).
* **Several obstacles** are planned *jointly, a side per obstacle*: the first blocking
  obstacle gets both sides; for each, the next obstacle the spline comes within
  ``C_s + margin`` of gets both of its sides, and so on, depth first: every combination of
  sides over at most ``max_obstacles`` obstacles (so at most ``2^(max_obstacles - 1)``
  combinations per first side, 8 with the default 4, each one natural spline through all
  its via points), and the feasible one of least ``integral f''^2`` wins (the paper's
  above/below, generalised). *Hysteresis*: a combination that passes an obstacle on
  another side than the path being driven passed it is taken only if it costs less than
  ``1 - tie`` times the best one that keeps those sides (``side_changes`` in the plan
  event counts the obstacles whose side changed). The event reports the two candidates for
  the first obstacle, each with its sides.
* **Choice** (a departure): the paper keeps the cheaper side. Here a feasible side whose
  clearance is at least ``C_s - clear_slack`` wins over one that is not, whatever the costs
  (``clear_slack = inf`` restores the cost-only rule): in cluttered worlds the cheaper side
  may thread a gap inside the safety region, which the avoidance must then repair.
  A *near-tie* (costs within ``tie`` of each other, same class) keeps the side being
  driven (the first plan takes the cheaper) and makes the choice *tentative*, as does a first
  blocking obstacle all of whose echoes near the line lie nearer it than their lateral
  uncertainty. While tentative the other side is re-evaluated every ``min_interval`` and
  taken as soon as it is cheaper at all (else only when cheaper by ``switch_ratio``).
* **Replanning** (Fig. 3b): when echoes in cells that were empty before come within
  ``C_s - replan_tolerance`` of the path ahead, or when re-evaluation with new echoes finds
  the other side cheaper by ``switch_ratio``, the planner replans from the robot's current
  odometry position (never from the reference point, which may have stalled).

With the compiled kernels on (:func:`.jit.kernels`) a plan runs on :mod:`.plankernels`:
the same plans to the bit, 3-4x faster (tests/test_plankernels.py).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from . import jit
from .base import Observation
from .echomap import EchoMap, place_echoes
from .spline import NaturalSpline, bending_cost, natural_spline, spline_path
from .tracking import Path, plan_kernels
from .viapoints import cluster_labels, to_local, via_points

SIDES = ("above", "below")


# --------------------------------------------------------------------------- one plan


@dataclass
class Candidate:
    """One side: its cost (integral of f''^2, 1/m), clearance (m, min distance from the
    path beyond its first ``skip`` m to any echo), feasibility, knots (local) and the path
    (odometry frame; made when first asked for when the planner passes a function that
    makes it: a re-evaluation that keeps the side never needs it)."""

    side: str
    cost: float
    clearance: float
    feasible: bool
    knots: np.ndarray
    _path: Path | Callable[[], Path] | None
    sides: tuple[str, ...] = ()  # the side of each obstacle passed, in the order planned
    changes: int = 0  # obstacles after the first passed on another side than before

    @property
    def path(self) -> Path:
        """The candidate's path, odometry frame."""
        if callable(self._path):
            self._path = self._path()
        return self._path  # type: ignore[return-value]

    def as_event(self, n: int = 40) -> dict[str, Any]:
        pts = self.path.sample(n)
        ev = {"side": self.side, "cost": round(float(self.cost), 6),
              "clearance": (round(float(self.clearance), 4) if math.isfinite(self.clearance)
                            else None),
              "feasible": bool(self.feasible),
              "points": round4(pts)}
        if len(self.sides) > 1:  # one obstacle: the side says it all
            ev["sides"] = list(self.sides)
        if self.changes:
            ev["side_changes"] = self.changes
        return ev


def round4(pts: np.ndarray) -> list[list[float]]:
    """Points (n, 2) as ``[[round(x, 4), round(y, 4)], ...]``, Python's ``round``; with
    the compiled kernels by :func:`.plankernels.round4`, the same floats."""
    kern = _plan_kernels()
    if kern is None:
        return [[round(px, 4), round(py, 4)] for px, py in pts.tolist()]
    out, unsure, n_unsure = kern.round4(np.ascontiguousarray(pts, dtype=float))
    if n_unsure:
        out[unsure] = [round(v, 4) for v in pts[unsure].tolist()]
    return out.tolist()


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
    # the echo map's and echo placement's settings (:mod:`.echomap`), used by Planner
    echo_cell: float = 0.1  # grid cell, m
    echo_capacity: int = 4000  # cells at most
    echo_half_cone: float = math.radians(15.0)  # replacement cone half-angle, rad
    echo_same_abs: float = 0.03  # two beams read the same echo within this + rel * range, m
    echo_same_rel: float = 0.02
    echo_face_margin: float = 0.02  # a face, not one point: longer by this + the noise, m
    echo_hedge_step: float = 0.15  # face hypotheses every this along the arc, m; 0: none
    echo_hedge_memory: float = 0.5  # the first plan uses the hypotheses of scans this recent, s
    echo_edge_ratio: float = 0.15  # both neighbours shorter: edges toward those this near, ratio
    carve_tol_abs: float = 0.05  # carve a cell nearer than a reading by this + rel * reach, m
    carve_tol_rel: float = 0.03



class _PlanProblem:
    """The data of one :func:`plan` call, in its start-goal frame (origin at the start, x
    axis toward the goal, m): the echoes near the line grouped into clusters (obstacles),
    their KD tree, the abscissae at which a candidate is sampled, and the via points of
    each cluster and side, computed when first asked for.

    With ``kern`` (:mod:`.plankernels`, numba) a candidate's fit, samples, clearance, cost
    and next blocking obstacle come from its kernels (:meth:`node`), the same floats; the
    KD tree and the clusters' members are then made only if a kernel hands a decision back
    (or a caller asks for them)."""

    __slots__ = ("prm", "length", "loc", "labels", "_tree", "reach", "_members", "sx",
                 "scored", "_vias", "kern", "minx", "groups")

    def __init__(self, loc: np.ndarray, labels: np.ndarray, tree: Any, length: float,
                 prm: PlanParams, kern: Any = None, minx: np.ndarray | None = None,
                 groups: tuple[np.ndarray, np.ndarray] | None = None):
        """``loc`` (n, 2) echoes, start-goal frame, m; ``labels`` (n,) their clusters;
        ``tree`` their KD tree (None: built when first needed); ``length`` the start-goal
        distance, m; ``kern`` the compiled kernels or None, ``minx`` (clusters,) each
        cluster's least x, m, and ``groups`` the echoes grouped by cluster (n, 2) with each
        group's start (clusters + 1,) (with ``kern``)."""
        self.prm = prm
        self.length = length
        self.loc = loc
        self.labels = labels
        self._tree = tree
        self.reach = prm.c_s + prm.margin  # an obstacle this near the path blocks it, m
        self._members: dict[int, np.ndarray] | None = None
        skip = min(prm.skip, 0.5 * length)
        if kern is not None and prm.n_samples >= 2:  # np.linspace's floats
            self.sx, self.scored = kern.samples(length, prm.n_samples, skip)
        else:
            self.sx = np.linspace(0.0, length, prm.n_samples)  # sample abscissae, m
            self.scored = self.sx >= skip  # the samples scored
        self._vias: dict[tuple[int, str], np.ndarray] = {}
        self.kern = kern
        self.minx = minx
        self.groups = groups

    @property
    def tree(self) -> Any:
        """The KD tree of the echoes (scipy's cKDTree)."""
        if self._tree is None:
            from scipy.spatial import cKDTree

            self._tree = cKDTree(self.loc)
        return self._tree

    @property
    def members(self) -> dict[int, np.ndarray]:
        """Cluster label -> its echoes (k, 2), in the order of ``loc``, by increasing label."""
        if self._members is None:
            self._members = {int(lab): self.loc[self.labels == lab]
                             for lab in np.unique(self.labels)}
        return self._members

    def vias(self, lab: int, side: str) -> np.ndarray:
        """Via points (k, 2) passing cluster ``lab`` on ``side``, start-goal frame, m
        (:func:`.viapoints.via_points`, computed once per cluster and side)."""
        key = (lab, side)
        if key not in self._vias:
            if self.groups is not None:  # loc[labels == lab], grouped by the kernel
                m = self.groups[0][self.groups[1][lab]:self.groups[1][lab + 1]]
            else:
                m = self.members[lab]
            self._vias[key] = via_points(m, self.length, self.prm.c_s, side)
        return self._vias[key]

    def fit(self, assign: list[tuple[int, str]]) -> tuple[NaturalSpline, np.ndarray]:
        """The natural spline through the start (0, 0), the via points of every (cluster,
        side) of ``assign`` by increasing x, and the goal (``length``, 0), with its knots
        (k, 2); start-goal frame, m. A via point less than 0.1 m in x after the previous
        knot, or before the goal, is left out (knots must be strictly increasing)."""
        length = self.length
        vp = [self.vias(lab, side) for lab, side in assign]
        allv = np.vstack([np.zeros((0, 2))] + vp)
        allv = allv[np.argsort(allv[:, 0], kind="stable")]
        knots = [(0.0, 0.0)]
        for vx, vy in allv.tolist():
            if vx - knots[-1][0] >= 0.1 and length - vx >= 0.1:
                knots.append((vx, vy))
        knots.append((length, 0.0))
        k = np.array(knots)
        return natural_spline(k[:, 0], k[:, 1]), k

    def score(self, spl: NaturalSpline) -> tuple[np.ndarray, float]:
        """The spline's samples (n_samples, 2) at ``sx``, and its clearance: the least
        distance from a scored sample (beyond the first ``skip`` m) to any echo, i.e. J_s of
        eq. (5) over the planned path (inf if nothing is scored); start-goal frame, m."""
        compiled = jit.kernels()
        if compiled is not None and len(self.loc) <= compiled.CLEARANCE_MAX_ECHOES:
            return compiled.spline_clearance(self.sx, self.scored, spl.x, spl.c, self.loc)
        samp = np.column_stack([self.sx, spl(self.sx)])
        dist, _ = self.tree.query(samp[self.scored])
        return samp, float(np.min(dist)) if dist.size else math.inf

    def next_blocker(self, samp: np.ndarray, assign: list[tuple[int, str]]) -> int | None:
        """The cluster not yet in ``assign`` that the scored samples ``samp`` (start-goal
        frame, m) come within ``C_s + margin`` of, the one whose echoes reach nearest the
        start in x; None if there is none."""
        near = self.tree.query_ball_point(samp[self.scored], self.reach)
        hit = {int(self.labels[j]) for lst in near for j in lst} - {lab for lab, _ in assign}
        if not hit:
            return None
        return min(hit, key=lambda lab: float(self.members[lab][:, 0].min()))

    def search(self, assign: list[tuple[int, str]], passed: dict[int, str]
               ) -> tuple[tuple, tuple | None]:
        """The cheapest feasible way to go on from ``assign``: the next obstacle the path
        comes within ``C_s + margin`` of on either side, and so on, depth first, the cheaper
        side first, until none is left or ``max_obstacles`` are planned. Branch and bound:
        a natural spline through more knots never bends less (it minimises
        ``integral f''^2`` over the curves through its knots), so a branch whose cost already
        reaches the best feasible combination's is cut. (That superset argument holds up
        to :meth:`fit` dropping knots closer than 0.1 m in x, which can make a
        deeper branch bend a little less; the cut is then slightly too eager.) Returns the
        best combination and the best one keeping the sides of ``passed`` (None if there
        is none), each as (infeasible, cost 1/m, sides, spline, knots, clearance m)."""
        ok = self.prm.feasible_frac * self.prm.c_s
        best: list[tuple | None] = [None, None]  # overall, keeping the sides of ``passed``

        def cut(cost: float, keeps: bool) -> bool:
            b, k = best
            over = b is not None and not b[0] and cost >= b[1]
            return over and (not keeps or (k is not None and not k[0] and cost >= k[1]))

        def visit(a: list[tuple[int, str]], nd: tuple, keeps: bool) -> None:
            spl, knots, samp, clear, cost, nxt = nd  # cost: eq. (7), integral of f''^2, 1/m
            if cut(cost, keeps):
                return
            if len(a) >= self.prm.max_obstacles:
                nxt = None
            elif nxt is None or nxt < 0:  # not known yet (numpy), or left to the KD tree
                nxt = None if nxt == -1 else self.next_blocker(samp, a)
            if nxt is None:
                leaf = (clear < ok, cost, a, spl, knots, clear)
                if best[0] is None or leaf[:2] < best[0][:2]:
                    best[0] = leaf
                if keeps and (best[1] is None or leaf[:2] < best[1][:2]):
                    best[1] = leaf
                return
            kids = []
            for s2 in SIDES:
                a2 = a + [(nxt, s2)]
                nd2 = self.node(a2)
                kids.append((nd2[4], a2, nd2, keeps and passed.get(nxt, s2) == s2))
            for _, a2, nd2, k2 in sorted(kids, key=lambda t: t[0]):
                visit(a2, nd2, k2)

        visit(assign, self.node(assign), True)
        assert best[0] is not None
        return best[0], best[1]

    def node(self, assign: list[tuple[int, str]]) -> tuple:
        """The spline of ``assign`` (:meth:`fit`), its samples and clearance
        (:meth:`score`), its cost (eq. (7), 1/m) and the next blocking cluster: None when
        not computed yet (numpy: :meth:`next_blocker` asks the KD tree when the search
        needs it), -1 none, -2 left to the KD tree, else the label (the kernels, which
        find it with the clearance in one pass)."""
        kern = self.kern
        if kern is None:
            spl, knots = self.fit(assign)
            samp, clear = self.score(spl)
            return spl, knots, samp, clear, bending_cost(spl), None
        vp = [self.vias(lab, side) for lab, side in assign]
        knots, c, h = kern.fit(vp[0] if len(vp) == 1 else np.concatenate(vp), self.length)
        spl = NaturalSpline(np.ascontiguousarray(knots[:, 0]), c)
        taken = np.array([lab for lab, _ in assign], dtype=np.int64)
        # numpy's h**3 (bending_cost's: SVML's pow where numpy has it, not the kernel's)
        samp, clear, nxt, cost = kern.score(self.sx, self.scored, spl.x, c, h, h**3,
                                            self.loc, self.labels, self.minx, taken,
                                            self.reach)
        if h.size > kern.PW_BLOCK:  # a longer sum than _np_sum's
            cost = bending_cost(spl)
        return spl, knots, samp, clear, cost, nxt

    def candidate(self, first: int, side: str, start: tuple[float, float], theta: float,
                  passed: dict[int, str] | None = None) -> Candidate:
        """The candidate passing cluster ``first`` on ``side``: of the combinations of sides
        for the obstacles after it (:meth:`search`, at most ``max_obstacles`` in all) the
        feasible one of least cost (eq. (7)), but the best one keeping the sides of
        ``passed`` (cluster -> the side the path being driven passes it) unless another is
        cheaper than ``1 - tie`` times it; its path in the odometry frame of ``start`` (m)
        and ``theta`` (rad, the start-goal axis), its knots in the start-goal frame, m."""
        passed = passed or {}
        best, keep = self.search([(first, side)], passed)
        if keep is not None and not (best[0] < keep[0]
                                     or best[1] < (1.0 - self.prm.tie) * keep[1]):
            best = keep
        infeasible, cost, assign, spl, knots, clear = best
        changes = sum(passed.get(lab, s) != s for lab, s in assign[1:])
        length = self.length
        return Candidate(side, cost, clear, not infeasible, knots,
                         lambda: spline_path(spl, start, theta, length=length),
                         tuple(s for _, s in assign), changes)

    def passed_sides(self, prev: np.ndarray) -> dict[int, str]:
        """The side on which the path being driven (``prev``, (n, 2) points, start-goal
        frame, m) passes each cluster it spans in x: "above" where it runs above the
        cluster's highest echo there, "below" where below its lowest; clusters it does not
        clear either way are left out."""
        if len(prev) < 2:
            return {}
        order = np.argsort(prev[:, 0], kind="stable")
        px, py = prev[order, 0], prev[order, 1]
        out = {}
        for lab, m in self.members.items():
            inside = (m[:, 0] >= px[0]) & (m[:, 0] <= px[-1])
            if not inside.any():
                continue
            dy = np.interp(m[inside, 0], px, py) - m[inside, 1]
            if np.all(dy > 0.0):
                out[lab] = "above"
            elif np.all(dy < 0.0):
                out[lab] = "below"
        return out


def _near_line(points: np.ndarray, sigma: np.ndarray | None, start: tuple[float, float],
               theta: float, length: float, prm: PlanParams
               ) -> tuple[np.ndarray, np.ndarray]:
    """The echoes ``points`` (n, 2; odometry frame, m) that may matter to a plan from
    ``start`` along ``theta`` (rad) over ``length`` (m): within ``link`` of the segment's
    extent in x and ``lateral`` of its line, in the start-goal frame (k, 2), m, and their
    lateral uncertainties (k,), m (zeros when ``sigma`` is None)."""
    loc = to_local(points, start, theta)
    keep = (loc[:, 0] > -prm.link) & (loc[:, 0] < length + prm.link)
    keep &= np.abs(loc[:, 1]) < prm.lateral
    loc = loc[keep]
    sig = np.zeros(len(loc)) if sigma is None else np.asarray(sigma, dtype=float)[keep]
    return loc, sig


def _blocking(loc: np.ndarray, length: float, reach: float) -> np.ndarray:
    """Which echoes ``loc`` (n, 2; start-goal frame, m) lie within ``reach`` (m) of the
    straight segment from the start (0, 0) to the goal (``length``, 0): (n,) bool."""
    xs = np.clip(loc[:, 0], 0.0, length)
    dseg = np.hypot(loc[:, 0] - xs, loc[:, 1])
    return dseg < reach


def _klass(c: Candidate, clear: float) -> tuple[bool, bool]:
    """The class of a candidate, best first when sorted: (infeasible, clearance under
    ``clear`` m)."""
    return (not c.feasible, c.clearance < clear)


def _choose(cands: list[Candidate], prm: PlanParams, prefer: str | None
            ) -> tuple[Candidate, bool]:
    """The chosen one of the two candidates and whether they are a near-tie. The best
    class wins (:func:`_klass`, a departure: the side keeping ``C_s - clear_slack`` m), then
    the cost (or, of two infeasible ones, the clearance); on a near-tie (same class,
    feasible, costs within ``prm.tie`` of the larger) ``prefer`` is kept if it is a side."""
    clear = prm.c_s - prm.clear_slack  # a departure: prefer the side that keeps the clearance
    best = min(cands, key=lambda c: (*_klass(c, clear),
                                     c.cost if c.feasible else -c.clearance))
    a, b = cands
    tie = (_klass(a, clear) == _klass(b, clear) and a.feasible
           and abs(a.cost - b.cost) <= prm.tie * max(a.cost, b.cost))
    if tie and prefer in SIDES:  # keep the side being driven (none yet: the cheaper)
        best = next(c for c in cands if c.side == prefer)
    return best, tie


def plan(points: np.ndarray, start: tuple[float, float], goal: tuple[float, float],
         prm: PlanParams, sigma: np.ndarray | None = None, prefer: str | None = None,
         driven: np.ndarray | None = None) -> Plan | None:
    """Plan from ``start`` to ``goal`` (odometry frame, m) around the echoes ``points``
    (n, 2) with lateral uncertainties ``sigma`` (n,), m (None: exact). Returns None when no
    obstacle blocks the straight segment.

    The choice is *tentative* when the sides are a near-tie (costs within ``prm.tie`` of
    each other, same feasibility class), or when every echo of the first blocking obstacle
    that lies within ``C_s + margin`` of the line is nearer the line than its lateral
    uncertainty (the side of the line the obstacle is on is not known yet). On a near-tie
    ``prefer`` (the side being driven) is kept; with none, the cheaper side is taken.
    ``driven`` (n, 2; odometry frame, m): points of the path being driven, whose sides of
    the obstacles after the first are kept unless another combination is clearly cheaper
    (:meth:`_PlanProblem.candidate`)."""
    theta = math.atan2(goal[1] - start[1], goal[0] - start[0])
    length = math.hypot(goal[0] - start[0], goal[1] - start[1])
    if length < 2.0 * prm.skip or len(points) == 0:
        return None
    kern = _plan_kernels()
    if kern is not None:
        done, p = _plan_compiled(kern, points, start, theta, length, prm, sigma, prefer,
                                 driven)
        if done:
            return p
    loc, sig = _near_line(points, sigma, start, theta, length, prm)
    if len(loc) == 0:
        return None
    blocking = _blocking(loc, length, prm.c_s + prm.margin)
    if not blocking.any():
        return None
    labels, tree = cluster_labels(loc, prm.link)
    idx = np.flatnonzero(blocking)
    first = int(labels[idx[np.argmin(loc[idx, 0])]])  # the blocking cluster nearest the start
    problem = _PlanProblem(loc, labels, tree, length, prm)
    passed = (problem.passed_sides(to_local(driven, start, theta))
              if driven is not None else None)
    return _finish(problem, first, blocking, sig, start, theta, passed, prefer)


def _finish(problem: _PlanProblem, first: int, blocking: np.ndarray, sig: np.ndarray,
            start: tuple[float, float], theta: float, passed: dict[int, str] | None,
            prefer: str | None, unknown: bool | None = None) -> Plan:
    """The plan of ``problem`` once its first blocking cluster ``first``, the blocking
    echoes (n,) bool, their lateral uncertainties (n,), m, and the sides ``passed`` are
    known: both candidates, the choice and whether it is tentative (:func:`plan`);
    ``unknown``: whether the first cluster's blocking echoes all lie within their
    uncertainty of the line (None: computed here)."""
    labels, loc = problem.labels, problem.loc
    cands = [problem.candidate(first, s, start, theta, passed) for s in SIDES]
    best, tie = _choose(cands, problem.prm, prefer)
    if unknown is None:
        on_line = (labels == first) & blocking
        unknown = bool(np.all(np.abs(loc[on_line, 1]) <= sig[on_line]))
    n_obst = len(np.unique(labels)) if problem.minx is None else len(problem.minx)
    return Plan(cands, best.side, n_obst, tentative=tie or unknown)


_NO_SIGMA = np.zeros(0)
_NO_POINTS = np.zeros((0, 2))


def _plan_kernels() -> Any:
    """:mod:`.plankernels` when the compiled kernels are on (:func:`.jit.kernels`), else
    None (:func:`.tracking.plan_kernels`)."""
    return plan_kernels()


def _plan_compiled(kern: Any, points: np.ndarray, start: tuple[float, float], theta: float,
                   length: float, prm: PlanParams, sigma: np.ndarray | None,
                   prefer: str | None, driven: np.ndarray | None) -> tuple[bool, Plan | None]:
    """:func:`plan` on the compiled kernels (:mod:`.plankernels`): (True, the plan or None)
    with the same floats and decisions, or (False, None) where they hand the plan back to
    numpy (a value that is not finite, more echoes than
    :data:`.kernels.CLEARANCE_MAX_ECHOES` near the line)."""
    ox, oy = float(start[0]), float(start[1])
    c, s = math.cos(theta), math.sin(theta)  # to_local's
    sg = _NO_SIGMA if sigma is None else np.ascontiguousarray(sigma, dtype=float)
    loc, sig, blocking, finite = kern.near_line(
        np.ascontiguousarray(points, dtype=float), sg, sigma is not None, ox, oy, c, s,
        -prm.link, length + prm.link, prm.lateral, length, prm.c_s + prm.margin)
    if not finite or len(loc) > jit.kernels().CLEARANCE_MAX_ECHOES:
        return False, None
    if len(loc) == 0 or not blocking.any():
        return True, None
    drv = _NO_POINTS if driven is None else np.ascontiguousarray(driven, dtype=float)
    status, labels, minx, grouped, off, first, unknown, codes = kern.problem(
        loc, sig, blocking, prm.link, drv, ox, oy, c, s)
    if status:  # a pair at the link distance, to rounding: the KD tree decides
        return False, None
    problem = _PlanProblem(loc, labels, None, length, prm, kern, minx, (grouped, off))
    passed = None
    if driven is not None:
        if len(codes) and codes[0] < 0:  # repeated abscissae: np.interp decides
            passed = problem.passed_sides(to_local(driven, start, theta))
        else:
            passed = {lab: SIDES[k - 1] for lab, k in enumerate(codes.tolist()) if k}
    return True, _finish(problem, first, blocking, sig, start, theta, passed, prefer,
                         unknown)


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
    _hyp: list[tuple[float, tuple[np.ndarray, ...]]] | None = field(init=False, default=None)
    _hyp_scans: list[tuple[float, tuple[np.ndarray, ...]]] = field(init=False,
                                                                   default_factory=list)
    _sample_s: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        self.echo_map = EchoMap(self.prm.echo_cell, self.prm.echo_capacity, self.map_range,
                                self.vague_ratio, self.prm.echo_half_cone)
        self._set_path(self.path)

    def _set_path(self, path: Path) -> None:
        self.path = path
        n = max(2, min(120, int(path.length / 0.05) + 2))
        kern = _plan_kernels()
        if kern is not None and path.length / (n - 1) != 0.0:  # np.linspace's floats
            self._sample_s = kern.linspace(0.0, path.length, n)
        else:
            self._sample_s = np.linspace(0.0, path.length, n)
        self._samples = path.points(self._sample_s)

    def update(self, obs: Observation, s_ref: float) -> tuple[Path | None, list[dict[str, Any]]]:
        """Map this scan, and plan or replan if it calls for it."""
        x, y, _ = obs.pose
        # face hypotheses only until the first plan, the one plan that uses them (_plan)
        step = self.prm.echo_hedge_step if self.side is None else 0.0
        placed = place_echoes(obs.ranges, obs.bearings, obs.pose, obs.turret_radius,
                              obs.max_range, obs.fov, obs.fresh, self.map_range,
                              self.prm.echo_same_abs, self.prm.echo_same_rel, spread=True,
                              range_sigma=obs.range_sigma, range_quantum=obs.range_quantum,
                              face_margin=self.prm.echo_face_margin, hedge_step=step,
                              guesses=True, edge_ratio=self.prm.echo_edge_ratio)
        pts, rng, sig, guess = placed[:4]
        self._hyp = self._remember_hypotheses(obs.t, placed[4:]) if step > 0.0 else None
        if len(pts) == 0:
            new = pts
        else:
            self.echo_map.carve(obs, self.prm.carve_tol_abs, self.prm.carve_tol_rel)
            new = self.echo_map.add(pts, rng, (x, y), sig, guess)
        events: list[dict[str, Any]] = []
        reason = self.pending
        if math.hypot(self.goal[0] - x, self.goal[1] - y) < 2.0 * self.prm.skip:
            return None, events
        if len(new):
            dmin = self._nearest_ahead(new, s_ref - 0.3)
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

    def _nearest_ahead(self, new: np.ndarray, s_from: float) -> float:
        """The least distance from the echoes ``new`` (k, 2) to the path samples from
        ``s_from`` on (m; inf if none): numpy's, or :func:`.kernels.nearest_ahead`'s (the
        same float)."""
        compiled = jit.kernels()
        if compiled is not None:
            return compiled.nearest_ahead(new, self._samples, self._sample_s, s_from)
        ahead = self._samples[self._sample_s >= s_from]
        if not len(ahead):
            return math.inf
        dd = np.hypot(new[:, None, 0] - ahead[None, :, 0], new[:, None, 1] - ahead[None, :, 1])
        return float(dd.min())

    def _remember_hypotheses(self, t: float, hyp: tuple[np.ndarray, ...]
                             ) -> list[tuple[float, tuple[np.ndarray, ...]]]:
        """The face hypotheses (points (h, 2), ranges, uncertainties (h,); odometry frame,
        m) of this scan and of the scans less than ``echo_hedge_memory`` s older (a
        departure): a pair of beams reads "the same" in one scan and not in the next, as
        the noise goes, and the face that scan suggested is no less possible for that.
        Measured on fig6 with noise on: seeds 18 and 23 ran their first plan through the
        face with this scan's hypotheses alone, neither with 0.5 s of them. Returns the
        scans kept; :meth:`_plan` joins them (:meth:`_joined`) only when it plans, not at
        every tick on the way to the first plan."""
        mem = self.prm.echo_hedge_memory
        self._hyp_scans = [(t0, h) for t0, h in self._hyp_scans if t - t0 < mem - 1e-9]
        self._hyp_scans.append((t, hyp))
        return self._hyp_scans

    @staticmethod
    def _joined(scans: list[tuple[float, tuple[np.ndarray, ...]]]) -> tuple[np.ndarray, ...]:
        """The hypotheses of the kept ``scans`` as one (points, ranges, uncertainties)."""
        if len(scans) == 1:
            return scans[0][1]
        return tuple(np.concatenate([h[q] for _, h in scans]) for q in range(3))

    def _plan(self, x: float, y: float) -> Plan | None:
        pts, sig = self.echo_map.points(), self.echo_map.sigmas()
        # The first plan also goes round the face hypotheses of the recent scans
        # (place_echoes, _remember_hypotheses): it is made from the first scans of the
        # obstacle, when a head-on face and a pole read alike. Later plans use echoes only:
        # with the hypotheses in every plan fig6's noisy fused run came within d_OA and the
        # paper's switching claim there fell to 1.17x; with those of readings beyond 2.5 m
        # in replans too, 1.17x again, and fig3's fell below its pin (measured, issue 11;
        # tests/test_plans_respect_echoes.py has the counts).
        hyp = self._joined(self._hyp) if self.side is None and self._hyp else None
        if hyp is not None and len(hyp[1]):
            pts, sig = np.vstack([pts, hyp[0]]), np.concatenate([sig, hyp[2]])
        return plan(pts, (x, y), self.goal, self.prm, sig, self.side,
                    self._samples if self.side is not None else None)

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
