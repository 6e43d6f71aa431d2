"""Across a building: a route over the known map, legs for the paper's controller, doorways
and recovery (issue 13, items 1, 3 and 4).

The :class:`Navigator` wraps the paper's :class:`~.hybrid.HybridController` (``fused`` or
``switching``) when the world gives the robot a floor plan (``ControllerContext.known_map``:
the mapped obstacles and the bounds walls) or waypoints (``robot.waypoints``). In the paper's
worlds (neither) the registry builds the plain controller, so those runs are unchanged.

Frames: the known map is in the world frame; the pose the controller sees is the MCL estimate
(world frame) when anything is mapped, else the odometry pose, which starts at the known start
pose (the world frame at t = 0). Metres, seconds, radians. The controller never sees truth.

* **Route** (:mod:`.route`: a grid on the map's distance transform, Dijkstra with
  ``scipy.sparse.csgraph``, string pulling checked with shapely): from the pose to each given
  waypoint in turn, then to the goal, for the disc of ``radius + route_margin``, its
  clearance cost preferring ``max(C_s, d_OA)`` from the map (the middle of a corridor
  narrower than ``2 d_OA``: preferring only C_s = 0.3 m, office routes ran 0.31 m from a
  wall, inside the avoidance's reach, and robots stalled where they turned out of a door).
  Without a map the route is the waypoints themselves. Event ``{"type": "route"}`` with the
  waypoints.
* **Legs**: the paper's controller drives each leg; its start-goal frame is the leg (the inner
  controller sees an observation whose goal is the leg's end, :func:`dataclasses.replace`), a
  fresh start-goal frame per leg that keeps the previous leg's echo map and plans around it.
  An intermediate waypoint is *passed*, not stopped at: the next leg begins within
  ``pass_radius`` of it or once it is behind (the robot is past the line through it square to
  the leg), provided the straight line to the next waypoint keeps the route's inflation from
  the map (mapped worlds). Next to a narrow leg the pass radius is at most half the body's
  lateral slack there (:meth:`Navigator._axis_radius`), so doors are entered on their axis.
* **Doorways**: where the map shows a passage narrower than ``2 C_s`` along the route
  (:meth:`.route.RouteMap.narrow_spans`), the route is cut ``passage_lead`` before and after it
  into a passage leg. On it the C_s in force (``Action.safety_distance``) is lowered to
  ``width / 2 - passage_slack``, never below ``radius + min_margin``, d_OA with it in
  proportion, the speed to ``passage_speed``; the inner controller is built with those values,
  so that its avoidance and its planner keep the same C_s. Events ``passage`` (entering, with
  the width and the values in force) and ``passage_end``.
* **Blocked legs**: unmapped echoes (echo-map points farther than ``unmapped_tolerance`` +
  their lateral uncertainty from every mapped surface) within ``block_lookahead`` ahead on the
  route are checked at most every ``block_interval``: on a local grid (the map's free cells
  less the cells within ``radius + 0.05`` of an unmapped echo) the robot and the route point
  ``block_lookahead`` ahead must be connected (:func:`scipy.ndimage.label`); they are not, or
  the inner planner found no feasible side: the route is planned again with those echoes
  blocked (``{"type": "reroute", "reason": ...}``), and clear of every unmapped echo the
  echo map holds, however far (the furniture seen so far, :meth:`Navigator._furniture`;
  blocking only the echoes near the robot, scattered arrived 41 and 42 of 50 runs on two
  sets, blocking all of them 42 and 44). Routes keep ``C_s + BLOCK_WIDEN`` from
  blocked regions, else ``C_s - BLOCK_NARROW`` from their echoes (a gap the legs' planner
  passes), else the inflation alone: the widest that is no long detour
  (:meth:`Navigator._plan_wide`). Blocked regions are kept; when they leave no route they
  are dropped once (the echoes may have been wrong) before giving up.
* **Near echoes only**: the legs' planner maps readings up to ``leg_map_range`` (1.5 m):
  a gap between two pieces of furniture heard from farther is filled with echoes placed
  across the cone, and the planner went round the whole row instead of coming near
  enough to hear the gap (scattered arrived 43 and 42 of 50 runs on two sets before this
  and the route widths above, 44 and 46 after).
* **Leg speed**: eqs. (13) and (15) agree at ``gamma rho = c v0 exp(-alpha rho)``, so with the
  paper's gains a robot drives 0.19 m/s at v0 = 0.3 (1.58 x the route's time at v0). Each leg's
  controller gets the v0 at which the steady speed is the world's v0 (a passage's speed on
  slow legs), at most the body's top speed (:func:`leg_v0`). Each leg also uses the hybrid
  controller's tangential bound and near-speed cap (:data:`LEG_DEPARTURES`) unless the world
  sets those keys: without them robots circled in front of corridor bumps and door jambs.
  Where the route runs on within ``carry_turn_deg`` (20 deg) past a waypoint, the next leg's
  reference point starts as far ahead as the passed leg's was (at the robot eq. (15) gives
  v = 0); while tracking leads (s(d) < 0.5) the turn toward the reference point is braked to
  what the steering can stop in (:func:`braked_turn`).
* **Lost reference point**: when rho has been above ``lag_restart`` for ``lag_time`` (eq. (13)
  all but stops the point once the avoidance has pushed the robot past or off it), the leg
  restarts from the pose (``leg_restart``), or the route is planned again when the leg's end
  is not in sight on the map.
* **Blocked regions narrow the way**: a route between a blocked region and the map gets a
  passage leg too, its width the route point's distance to the map plus its distance to the
  region (:meth:`Navigator._blocked_spans`); between two blocked regions, the distance to
  the nearest plus the distance across to the other side (:meth:`Navigator._opposite_gap`):
  a gap between two pieces of furniture is a doorway too.
* **Plans into the map**: the inner planner sees only unmapped echoes, so a side may run
  through a mapped wall; an adopted plan nearer than ``radius + PLAN_MAP_SLACK`` to the map
  re-routes with the unmapped echoes ahead blocked (``reason: the adopted plan runs into the
  map``).
* **Blind ahead**: a beam within 0.5 rad of the heading reading the sonar's blanking range
  (``min_range``) means an echo nearer than ``turret_radius + min_range`` (0.375 m), its
  range unknown, which the speed guard would take for 0.375 m: the robot only turns
  (:func:`blind_ahead`; seen: office 7 seed 2 hit a jamb at 0.137 m/s with C_s 0.3 in force).
* **The C_s guard**: the speed is capped so that driving straight on does not bring the
  centre nearer than ``C_s in force - keep_slack`` to an echo (each reading anywhere on its
  cone's arc; the readings of the last ``keep_memory`` s too), braking at half the body's
  acceleration; an echo already that near is approached at most ``keep_rate`` x the depth
  left to ``C_s - keep_floor``, so the robot slides along it but goes no deeper
  (:func:`keep_speed`). The hybrid controller's speed guard watches only the strip the body
  sweeps: robots passed furniture beside their heading 0.05-0.12 m inside C_s at its
  0.15 m/s near-speed cap, and one accelerated into a box whose echo a dropout had hidden
  for one scan (before: 88-100% of runs per family within C_s - 0.05 m; after: 100%).
  After a passage the C_s in force is raised back no faster than the nearest echo allows
  (:func:`restore_c_s`; the ``passage_end`` event names the value it returns to).
* **No route**: an event ``{"type": "no_route", "reason": ...}``; the run ends ``no_route``.
* **Recovery**: from its own pose estimate, the controller finds it is *stalled* (moved less
  than ``stall_distance`` in ``stall_time`` while commanding less than ``loop_travel`` of
  travel) or *looping* (back within ``loop_radius`` after ``loop_time`` having commanded at
  least ``loop_travel``) or makes *no progress* (within ``loop_radius`` after ``stall_time``
  and the route not shorter by as much). Windows shorter than the simulator's (15 s stuck,
  15-30 s looping).
  First (``passage_refresh``, off by default; not counted) the remaining route's passages
  are re-judged with the furniture heard since it was planned, when that lowers what is in
  force (:meth:`Navigator._refresh_passages`: a route into the unknown meets its furniture
  later).
  Recoveries, in turn: the other side of the obstacle (the inner planner's other candidate),
  a route avoiding the blocked leg (the unmapped echoes near the robot blocked), a
  wall-following escape (the pieces of :mod:`.bug2`: obstacle on the right, then on the left)
  until the leg is clear or ``escape_time`` has passed; then the same four again, up to
  ``max_recoveries`` (8: a second round starts from what the first one heard and blocked).
  Each is an event ``recovery``; the count is restored when the remaining route has shrunk
  by ``progress_reset`` since the last one. When all are spent: an event ``give_up`` and the
  robot stops.

Navigation parameters are the world's ``[controller.navigation]`` table
(:meth:`NavParams.from_paper`; documented in the schema). One concept, a leg-by-leg state
machine whose parts (routes, passages, blocking, recovery) share its state: hence about 1000
lines; the route planning itself is in route.py and its helpers.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections import deque
from dataclasses import dataclass
from typing import Any

import numpy as np
import shapely
from scipy import ndimage

from ..geometry import wrap_angle
from . import jit
from .avoidance import forward_gap, guard_speed
from .base import Action, ControllerContext, Observation, saturate
from .bug2 import follow_heading, gap_toward, heading_rate, nearest_boundary
from .hybrid import HybridController, build
from .route import NoRoute, RouteError, RouteMap, polyline_length

Point = tuple[float, float]
#: What the navigator's legs use of the hybrid controller's departures from the paper (module
#: docstring of :mod:`.hybrid`) unless the world's ``[controller]`` sets the key itself: the
#: tangential bound from the first tick, and the speed cap inside C_s that goes with it.
LEG_DEPARTURES: dict[str, float] = {"oa_tangent": 90.0, "oa_tangent_delay": 0.0,
                                    "guard_near_speed": 0.15}


#: Beyond the blanking reach (turret radius + min_range) where the escape's speed guard stops,
#: m (seen: office 7 seed 2 drove into a jamb at 0.137 m/s while the front beam read its
#: 0.15 m minimum; a leg's guard stopping there instead of at C_s froze robots in 0.8 m doors).
BLANK_SLACK = 0.03
#: Beams this near the heading (rad) whose echo is blanked stop the robot (:func:`blind_ahead`).
BLIND_BEARING = 0.5
#: A leg's adopted plan nearer than radius + this to the map triggers a reroute around the
#: unmapped echoes (:meth:`Navigator._plan_hits_map`), m.
PLAN_MAP_SLACK = 0.05
#: Heading error (rad) the explained-echo test of :meth:`Navigator._hide_mapped` allows for:
#: its tolerance grows by this times the range. The pose is an estimate; a jamb heard at
#: 1.2 m with the estimate 0.14 m and 0.12 rad off put an echo on a 0.9 m door's axis, and
#: the planner's detour around it drove into the other jamb (seen: office 9 seed 0). Only
#: near a door or corridor of the floor plan (:meth:`Navigator._heading_slack`).
HEADING_SLACK = 0.1
#: Routes keep C_s + this from blocked regions (unmapped echoes) where they can, m.
BLOCK_WIDEN = 0.05
#: ... else C_s less this (a gap the legs' planner sees as two obstacles: its cluster link is
#: 2 C_s), else the inflation alone (:meth:`Navigator._plan_wide`), m.
BLOCK_NARROW = 0.02
#: A wider route around blocked regions is taken only if it is at most this times the
#: narrowest route's length plus ``DETOUR_SLACK`` (:meth:`Navigator._plan_wide`).
DETOUR_RATIO = 1.25
DETOUR_SLACK = 1.0  # m
#: Smallest pass radius near a narrow leg (:meth:`Navigator._axis_radius`), m.
AXIS_RADIUS_MIN = 0.15
#: No echoes to block: a re-route that only plans again (:meth:`Navigator._reroute`).
_NO_ECHOES = np.zeros((0, 2))


def blind_ahead(obs: Observation, bearing: float = BLIND_BEARING) -> bool:
    """Whether a beam within ``bearing`` (rad) of the heading reads the sonar's blanking range
    (``obs.min_range``): the echo is then somewhere nearer than ``turret_radius + min_range``
    (0.375 m from the centre for the Nomad), its true range unknown, so the speed guard's
    gap (:func:`~.avoidance.forward_gap`) overstates the room ahead; driving on is blind."""
    lim = obs.min_range + 1e-3
    compiled = jit.kernels()
    if compiled is not None and len(obs.ranges) == len(obs.bearings):  # one pass: 5 us less
        return compiled.blind_ahead(np.ascontiguousarray(obs.ranges, dtype=np.float64),
                                    np.ascontiguousarray(obs.bearings, dtype=np.float64),
                                    lim, bearing)
    return any(r <= lim and abs(wrap_angle(b)) <= bearing
               for r, b in zip(obs.ranges, obs.bearings, strict=True))


def echo_arcs(obs: Observation, samples: int = 5) -> np.ndarray:
    """Each fresh reading's cone arc (m, world frame of ``obs.pose``), (k, 2): ``samples``
    points across ``obs.fov`` at ``range + turret_radius`` from the centre (the echo may lie
    anywhere in the cone); readings at max range (no echo) give none, and nor do held ones
    (``firing = "sequential"``): taken at an earlier pose, they would be placed from this one
    (the C_s guard keeps the arcs of the last ``keep_memory`` s, 0.5 s, longer than the
    sequential ring's 0.4 s cycle)."""
    compiled = jit.kernels()
    if compiled is not None:  # the same points in one pass (the numpy code's 15 calls: 25 us)
        r = np.ascontiguousarray(obs.ranges, dtype=np.float64)
        out = np.empty((r.size * samples, 2))
        x, y, th = obs.pose
        m = compiled.echo_arcs(r, np.ascontiguousarray(obs.bearings, dtype=np.float64),
                               np.ascontiguousarray(obs.fresh, dtype=np.bool_), x, y, th,
                               obs.turret_radius, obs.max_range, arc_offsets(samples, obs.fov),
                               out)
        return out[:m]
    echo = (obs.ranges < obs.max_range - 1e-6) & obs.fresh
    if not echo.any():
        return np.zeros((0, 2))
    x, y, th = obs.pose
    d = (obs.ranges[echo] + obs.turret_radius)[:, None]
    ang = th + obs.bearings[echo][:, None] + arc_offsets(samples, obs.fov)[None, :]
    return np.column_stack([(x + d * np.cos(ang)).ravel(), (y + d * np.sin(ang)).ravel()])


@functools.lru_cache(maxsize=8)
def arc_offsets(samples: int, fov: float) -> np.ndarray:
    """``np.linspace(-0.5, 0.5, samples) * fov``: the offsets (rad) of a reading's arc
    points across its cone of ``fov`` rad, computed once (read-only)."""
    off = np.linspace(-0.5, 0.5, samples) * fov
    off.flags.writeable = False
    return off


def _observation(obs: Observation, fresh: np.ndarray | None = None,
                 goal: tuple[float, float] | None = None,
                 goal_tolerance: float | None = None) -> Observation:
    """``dataclasses.replace(obs, ...)`` of the fields the navigator changes (None: kept),
    written out: half the cost of replace's generic copy, twice a tick
    (tests/test_navigator_kernels.py checks that it copies every field)."""
    return type(obs)(obs.t, obs.ranges, obs.bearings, obs.fov, obs.min_range, obs.max_range,
                     obs.turret_radius, obs.fresh if fresh is None else fresh, obs.pose,
                     obs.goal if goal is None else goal,
                     obs.goal_tolerance if goal_tolerance is None else goal_tolerance,
                     obs.range_sigma, obs.range_quantum)


def keep_speed(points: np.ndarray, pose: tuple[float, float, float], target: float,
               floor: float, decel: float, rate: float) -> float:
    """The C_s guard's speed cap (m/s) for the robot at ``pose`` (world, m, rad) among echo
    ``points`` (m, world, (k, 2)), never below ``floor`` < ``target`` (m, from the centre):

    * a point at least ``target`` away, ``a`` ahead and ``l`` beside the heading (``a > 0``,
      ``|l| < target``), is met by a straight drive after ``a - sqrt(target^2 - l^2)``: the
      speed is the braking curve ``sqrt(2 decel gap)`` to it (the complement of the speed
      guard's strip, :func:`~.avoidance.forward_gap`, which is the body's width: furniture
      beside the path, which a straight drive passes nearer than C_s);
    * a point already within ``target`` at a distance ``r`` ahead of the beam (``a > 0``)
      is approached at ``v a / r``: that rate is at most ``rate (r - floor)`` (1/s x m), a
      barrier that lets the robot slide along it but not go deeper (a hard stop at
      ``target`` would hold a robot whose heading is tangent to the echo's cone arc).

    inf when no point constrains the speed."""
    if not len(points):
        return math.inf
    x, y, th = pose
    c, s = math.cos(th), math.sin(th)
    compiled = jit.kernels()
    if compiled is not None:  # the same floats in one pass (the numpy code's: 25 us)
        return compiled.keep_speed(np.ascontiguousarray(points, dtype=np.float64), x, y, c, s,
                                   target, floor, decel, rate)
    dx, dy = points[:, 0] - x, points[:, 1] - y
    a, lat = c * dx + s * dy, c * dy - s * dx
    r = np.hypot(a, lat)
    ahead = a > 0.0
    best = math.inf
    out = ahead & (r >= target) & (np.abs(lat) < target)
    if out.any():
        gap = float((a[out] - np.sqrt(target * target - lat[out] ** 2)).min())
        best = math.sqrt(2.0 * decel * max(0.0, gap))
    inside = ahead & (r < target)
    if inside.any():
        ri = r[inside]
        best = min(best, float((rate * np.maximum(0.0, ri - floor) * ri / a[inside]).min()))
    return best


def restore_c_s(leg_c_s: float, prev: float, nearest: float, rise: float = math.inf
                ) -> float:
    """The C_s in force (m) on a leg whose own is ``leg_c_s`` (m), the previous tick's in
    force ``prev`` (m), the nearest echo ``nearest`` (m from the centre) and the distance
    driven since ``rise`` (m): lowered at once, raised back no faster than the robot gets
    clear, ``min(leg_c_s, max(prev, min(nearest, prev + rise)))``. A re-route out of a
    doorway (its first leg not narrow) raised C_s from 0.4 to 0.5 m while a jamb was
    0.34 m away: the clearance then counted 0.16 m inside the C_s in force (seen: scattered
    12 seed 9). A robot that has not moved is no clearer, whatever the sonar hears: a
    stopped robot's C_s went from 0.38 to 0.48 m, 0.38 m from furniture whose nearest
    point no beam returned (scattered 2 seed 1)."""
    if leg_c_s <= prev:
        return leg_c_s
    return min(leg_c_s, max(prev, min(nearest, prev + rise)))


def leg_v0(speed: float, c: float, alpha: float, gamma: float, max_speed: float) -> float:
    """The v0 of eq. (13) (m/s) at which the robot's steady speed on a straight leg is
    ``speed`` (m/s): eqs. (13) and (15) agree at ``gamma rho = c v0 exp(-alpha rho)``, so the
    robot drives ``v = gamma rho`` below v0 (0.19 m/s at the paper's v0 = 0.3, c = 1,
    alpha = 2, gamma = 1: 1.58 x the time a route takes at v0). With ``rho = speed / gamma``
    the v0 is ``speed exp(alpha speed / gamma) / c``, at most ``max_speed``."""
    return min(max_speed, speed * math.exp(alpha * speed / gamma) / c)


#: Multiple of d_OA a centred robot keeps from narrow-passage walls (1.3 would put them where
#: s(d) of eq. (4) < 0.05; measured worse: 17% vs 42% arrived on 12 office/corridor/maze runs).
_STEP_REACH = 1.0


def braked_turn(omega: float, e_phi: float, accel: float) -> float:
    """The turn rate (rad/s) ``omega`` toward a heading ``e_phi`` rad away, capped where the
    steering, slowing at ``accel`` rad/s^2, could not stop by that heading: at most
    sqrt(2 accel |e_phi|) while turning toward it; a turn away is left as it is.

    The paper's tracking law (eq. (15)) asks for a turn rate in proportion to the heading
    error, which a synchro-drive that steers at 45 deg/s and accelerates its steering at
    30 deg/s^2 cannot follow: it overshoots. tb3-sandbox's first legs turn 50 and 25 deg
    within 0.6 m; the robot swung to 97 deg, made no progress for 6 s and spent 3 s in an
    escape (seed 0: 26.4 s; braked at 0.8 of the steering acceleration, 25.1 s and no
    recovery). Navigator only: the paper's worlds keep the paper's law.
    """
    if omega * e_phi <= 0.0:
        return omega
    cap = math.sqrt(2.0 * accel * abs(e_phi))
    return math.copysign(cap, omega) if abs(omega) > cap else omega


@dataclass(frozen=True)
class NavParams:
    """The navigation parameters (m, s, m/s unless noted); names as in ``[controller]``."""

    route_margin: float = 0.1  # route inflation beyond the radius, m
    route_resolution: float = 0.05  # route grid cell, m
    # the route's penalty below max(C_s, d_OA) from the map (route.py step 3; 4 before:
    # tb3-sandbox's pillars then bent the route so that it took 45 s, not 21, or looped)
    route_clearance_weight: float = 1.0
    pass_radius: float = 0.5  # the next leg begins this near a waypoint, m
    passage_speed: float = 0.2  # speed on a passage leg, m/s
    min_margin: float = 0.1  # C_s in force is never below radius + this, m
    passage_slack: float = 0.05  # C_s in a passage = width / 2 - this, m
    passage_lead: float = 0.6  # a passage leg starts/ends this before/after the span, m
    passage_guard_margin: float = 0.02  # the speed guard's strip beyond the radius there, m
    unmapped_tolerance: float = 0.2  # an echo this far from the map is unmapped, m
    block_interval: float = 1.0  # blocked-leg check period, s
    block_lookahead: float = 3.0  # route length checked ahead, m
    # the legs' planner maps sonar readings up to this range only (the world's map_range if
    # that is shorter), m: a 30 deg cone is 0.8 m wide at 1.5 m, so a gap between two pieces
    # of furniture heard from farther is filled with echoes placed across it, which only a
    # nearer reading carves (EchoMap.carve); the planner then went round the whole row
    leg_map_range: float = 1.5
    stall_time: float = 6.0  # s
    stall_distance: float = 0.15  # m
    loop_time: float = 8.0  # s (the simulator ends a run circling for 15 s)
    loop_radius: float = 0.5  # m
    loop_travel: float = 1.0  # m
    escape_time: float = 15.0  # longest wall-following escape, s
    # an escape that has not moved stall_distance for this long ends (0: never), s
    escape_stall: float = 3.0
    # recoveries before giving up: the ladder of four, taken twice (one round: scattered
    # arrived 44 and 45 of 50 on the bench's two sets, two rounds 45 and 46; three, the same)
    max_recoveries: int = 8
    progress_reset: float = 1.0  # route shrunk this much since the last recovery: count reset, m
    lag_restart: float = 0.8  # reference point this far (rho, m) for lag_time: leg restarted
    lag_time: float = 1.0  # s
    lag_interval: float = 3.0  # shortest time between two restarts, s
    # the C_s guard: no straight drive brings the centre nearer than C_s in force - this to an
    # echo (:func:`keep_speed`); < 0: off
    keep_slack: float = 0.02
    keep_floor: float = 0.045  # ... and never deeper than C_s in force - this, m
    keep_rate: float = 2.0  # ... approaching an echo within it at most this x the depth left, 1/s
    keep_memory: float = 0.5  # the C_s guard also keeps the echoes of this many s, s
    # a leg begun where the route turns by at most this keeps the passed leg's reference lead
    # (:meth:`Navigator._carried_lead`); at a sharper corner the point starts at the robot,
    # which slows for the turn; deg, < 0: never. Measured (bench's two sets, scattered of 50;
    # time / (route / v0)): never 45 / 46, tb3-sandbox 2.14; 10 deg 45 / 46; 15 deg 45 / 47;
    # 20 deg 46 / 48, tb3-sandbox 1.99, corridor and office 4-7% faster (scattered not);
    # 30 deg 45 / 46. At every
    # corner (a previous session): tb3-sandbox 1.97, but an office run touched a door jamb
    carry_turn_deg: float = 20.0
    # share of the steering acceleration the turn toward the reference point is braked with
    # (:func:`braked_turn`); 0: off
    steer_brake: float = 0.8
    # the first recovery: the remaining route's passages re-judged with the furniture heard
    # since it was planned (:meth:`Navigator._refresh_passages`). Off by default: measured,
    # scattered 44 -> 44 of 50 (set 1) but maze-lite 49 -> 46 (world 1 looped); at every
    # block check instead, scattered 44 -> 45 and 41 -> 45, maze-lite 49 -> 50, 50 -> 48
    passage_refresh: bool = False

    @classmethod
    def from_paper(cls, paper: Any) -> NavParams:
        """The world's values where its ``[controller.navigation]`` table (or, for a plain
        object, its own attributes) has them (not None)."""
        source = getattr(paper, "navigation", None) or paper
        kw = {}
        for f in dataclasses.fields(cls):
            v = getattr(source, f.name, None)
            if v is not None:
                kw[f.name] = type(f.default)(v)
        return cls(**kw)


class _Overrides:
    """The world's ControllerSpec with some parameters replaced (for one leg's controller)."""

    def __init__(self, base: Any, **changes: float):
        self._base, self._changes = base, changes

    def __getattr__(self, name: str) -> Any:
        if name in self._changes:
            return self._changes[name]
        return getattr(self._base, name, None)


@dataclass(frozen=True)
class Leg:
    """One leg: its end (m, world), whether the end is the goal, and what is in force on it
    where the map is narrow: ``c_s`` (nan: the world's C_s), ``d_oa`` (nan: the world's
    d_OA), ``slow`` (the passage speed), ``width`` the free width there (m)."""

    end: Point
    final: bool
    c_s: float = math.nan
    d_oa: float = math.nan
    width: float = math.nan
    slow: bool = False
    mapped: bool = False  # narrow on the floor plan itself (not only by blocked regions)

    @property
    def narrow(self) -> bool:
        return not math.isnan(self.width)

    @property
    def passage(self) -> bool:
        """A doorway: C_s lowered or the speed reduced."""
        return self.slow or not math.isnan(self.c_s)


def passage_safety(width: float, c_s: float, radius: float, min_margin: float,
                   slack: float) -> float:
    """The C_s (m) kept in a passage of free ``width`` (m): ``width / 2 - slack``, at most
    the world's ``c_s`` and never below ``radius + min_margin``."""
    return max(radius + min_margin, min(c_s, 0.5 * width - slack))


def cut_polyline(points: list[Point], cuts: list[float]) -> list[Point]:
    """The polyline (m) with a vertex inserted at each arc length in ``cuts`` (m, strictly
    inside it; duplicates of existing vertices are not inserted)."""
    out = [points[0]]
    s0 = 0.0
    todo = sorted(c for c in cuts)
    for a, b in zip(points[:-1], points[1:], strict=True):
        seg = math.dist(a, b)
        while todo and todo[0] < s0 + seg - 1e-6:
            c = todo.pop(0)
            if c > s0 + 1e-6:
                u = (c - s0) / seg
                out.append((a[0] + u * (b[0] - a[0]), a[1] + u * (b[1] - a[1])))
        out.append(b)
        s0 += seg
    return out


def merge_spans(spans: list[tuple[float, float, float]], lead: float, length: float
                ) -> list[tuple[float, float, float]]:
    """Narrow spans (s0, s1, width) grown by ``lead`` (m) and clipped to [0, length]; spans
    that then overlap are one, of the smaller width."""
    out: list[tuple[float, float, float]] = []
    for s0, s1, w in sorted(spans):
        a, b = max(0.0, s0 - lead), min(length, s1 + lead)
        if out and a <= out[-1][1]:
            p0, p1, pw = out[-1]
            out[-1] = (p0, max(p1, b), min(pw, w))
        else:
            out.append((a, b, w))
    return out


def _seg_dist(p: np.ndarray, a: Point, b: Point) -> np.ndarray:
    """Distance (m) from each point p (n, 2) to the segment a-b."""
    ax, ay = a
    dx, dy = b[0] - ax, b[1] - ay
    L2 = dx * dx + dy * dy
    if L2 <= 0.0:
        return np.hypot(p[:, 0] - ax, p[:, 1] - ay)
    u = np.clip(((p[:, 0] - ax) * dx + (p[:, 1] - ay) * dy) / L2, 0.0, 1.0)
    return np.hypot(p[:, 0] - (ax + u * dx), p[:, 1] - (ay + u * dy))


class Navigator:
    """Route-aware ``fused`` / ``switching`` controller (module docstring)."""

    def __init__(self, kind: str, ctx: ControllerContext):
        self.name = kind
        self.kind = kind
        self.paper = ctx.paper
        self.limits = ctx.limits
        self.radius = ctx.limits.radius
        self.p = NavParams.from_paper(ctx.paper)
        self.c_s = float(getattr(ctx.paper, "safety_distance", None) or 0.5)
        self.d_oa = float(getattr(ctx.paper, "activation_distance", None) or 1.0)
        self.v0 = float(getattr(ctx.paper, "v0", None) or 0.3)
        self._map_range = float(getattr(ctx.paper, "map_range", None) or 3.0)
        self.map: RouteMap | None = None
        if ctx.known_map:
            self.map = RouteMap(ctx.known_map, None, self.radius, self.p.route_margin,
                                self.p.route_resolution,
                                preferred_clearance=max(self.c_s, self.d_oa),
                                clearance_weight=self.p.route_clearance_weight)
        self.waypoints = tuple((float(x), float(y)) for x, y in ctx.waypoints)
        self.target = 0  # index of the next given waypoint (len: the goal)
        self.goal: Point | None = None
        self.legs: list[Leg] = []
        self.leg = 0
        self.route: list[Point] = []
        self.inner = HybridController(kind, ctx.paper, ctx.limits, ctx.start, ctx.goal)
        self._leg_started = False
        self._lead = 0.0  # rho of the leg passed this tick, m (0: none passed)
        self._leg_from: Point | None = None  # where the current leg began, m, world
        self._in_passage = False  # the leg begun last was narrow (a passage event was due)
        self.blocked: list[shapely.Geometry] = []
        self.furniture: shapely.Geometry | None = None
        self.failed = False
        self.gave_up = False
        self._last_block_t = -math.inf
        self._last_reroute_t = -math.inf
        self._hist: deque[tuple[float, float, float, float, float]] = deque()
        self._driven = 0.0  # commanded travel, m (own knowledge: the speeds it sent)
        self._t_prev: float | None = None
        self._v_prev = 0.0
        self.recoveries = 0
        self._remaining_at_recovery = math.inf
        self._escape: dict[str, Any] | None = None
        self._recovery_t = -math.inf  # when the last recovery began, s
        self.reroutes = 0
        self._lag_since: float | None = None
        self._last_restart_t = -math.inf
        self._c = float(getattr(ctx.paper, "c", None) or 1.0)
        self._alpha = float(getattr(ctx.paper, "alpha", None) or 2.0)
        self._gamma = float(getattr(ctx.paper, "gamma", None) or 1.0)
        given = getattr(ctx.paper, "model_fields_set", set())
        self._departures = {k: v for k, v in LEG_DEPARTURES.items() if k not in given}
        # the C_s guard's recent echoes: (t, arc points, m, world), :meth:`_keep_speed`
        self._keep_echoes: deque[tuple[float, np.ndarray]] = deque()
        self._c_s_prev = self.c_s  # the C_s in force on the last tick, m (:meth:`_c_s_force`)
        self._c_s_t = 0.0  # ... and when it was computed, s
        self._blank = 0.0  # m from the centre: nearer echoes read min_range (first obs.)

    # ------------------------------------------------------------------ routes

    def _stops(self) -> list[Point]:
        assert self.goal is not None
        return [*self.waypoints[self.target:], self.goal]

    def _plan(self, pose: Point, kind: str, reason: str, t: float
              ) -> list[dict[str, Any]]:
        """Plan the route from ``pose`` through the remaining stops; the legs; its event.
        No route: ``self.failed`` and a ``no_route`` event."""
        stops = self._stops()
        pts: list[Point] = [pose]
        notes: list[str] = []
        events: list[dict[str, Any]] = []
        if self.map is not None:
            try:
                for s in stops:
                    try:
                        r = self._plan_wide(pts[-1], s, keep=kind == "route")
                    except (NoRoute, RouteError):
                        if not self._regions():
                            raise
                        events.append({"type": "blocked_cleared", "t": round(t, 4),
                                       "reason": "no route with the blocked regions: the "
                                       "echoes may have been wrong",
                                       "regions": len(self._regions())})
                        self.blocked = []
                        self.furniture = None
                        r = self.map.plan(pts[-1], s)
                    pts += list(r.waypoints[1:])
                    notes += list(r.notes)
            except (NoRoute, RouteError) as e:
                self.failed = True
                events.append({"type": "no_route", "t": round(t, 4), "reason": str(e)})
                return events
        else:
            pts += stops
        pts = [p for i, p in enumerate(pts) if i == 0 or math.dist(p, pts[i - 1]) > 1e-6]
        if len(pts) == 1:
            pts.append(pts[0])
        stop_set = {len(pts) - 1}
        legs, passages = self._legs(pts)
        self.route = pts
        self._hist.clear()  # a new route: progress is judged afresh
        self.legs = legs
        self.leg = 0
        self._leg_started = False
        del stop_set
        ev: dict[str, Any] = {"type": kind, "t": round(t, 4), "reason": reason,
                              "waypoints": [[round(x, 4), round(y, 4)] for x, y in pts],
                              "length": round(polyline_length(pts), 4),
                              "blocked_regions": len(self._regions())}
        if notes:
            ev["notes"] = notes
        if passages:
            ev["passages"] = passages
        events.append(ev)
        return events

    def _plan_wide(self, a: Point, b: Point, keep: bool = False) -> Any:
        """A route a -> b (m) around the blocked regions (the echoes, grown by 0.05 m): the
        widest of three that is not a long detour. Keeping C_s + ``BLOCK_WIDEN`` from them,
        else C_s - ``BLOCK_NARROW`` from the echoes (a gap the legs' planner passes: its
        obstacles are the echo clusters linked at 2 C_s), each only if at most
        ``DETOUR_RATIO`` x the length of the third, the inflation alone, plus
        ``DETOUR_SLACK``; else that one (:meth:`.route.RouteMap.plan` raises). Taking the
        widest route whenever one existed sent robots the long way round the furniture past
        gaps the legs pass (seen: scattered 2 seed 0 went round a room corner, a 1.15 m gap
        between the echoes ahead, and ran out of time). ``keep``: the run's first route
        (:meth:`.route.RouteMap.plan`)."""
        assert self.map is not None
        regions = self._regions()
        narrow = self.map.plan(a, b, regions, keep=keep)
        if not regions:
            return narrow
        limit = DETOUR_RATIO * narrow.length + DETOUR_SLACK
        # from the regions, and from the echoes less the regions' own 0.05 m buffer
        for clear in (self.c_s + BLOCK_WIDEN, self.c_s - BLOCK_NARROW - 0.05):
            extra = clear - self.map.inflation
            if extra <= 0.0:
                continue
            try:
                r = self.map.plan(a, b, [g.buffer(extra) for g in regions])
            except (NoRoute, RouteError):
                continue
            if r.length <= limit:
                return r
        return narrow

    def _regions(self) -> list[shapely.Geometry]:
        """The blocked regions and the furniture seen (m, world)."""
        return self.blocked if self.furniture is None else [*self.blocked, self.furniture]

    def _narrow_values(self, width: float) -> dict[str, Any]:
        """What is in force where the map's free width is ``width`` (m): below ``2 C_s`` a
        lowered C_s and the passage speed (a doorway); below ``2 d_OA`` a d_OA that keeps the
        walls of a well-centred robot outside the avoidance's reach (``width / 2 -
        passage_slack``, at least C_s + passage_slack): in a 1.4 m corridor eq. (2) at the
        world's d_OA = 1 m would act on both walls all the way."""
        slack = self.p.passage_slack
        cs = passage_safety(width, self.c_s, self.radius, self.p.min_margin, slack)
        d_oa = min(self.d_oa, max(cs + slack, (0.5 * width - slack) / _STEP_REACH))
        return {"c_s": cs if cs < self.c_s else math.nan,
                "d_oa": d_oa if d_oa < self.d_oa else math.nan,
                "slow": width < 2.0 * self.c_s}

    def _legs(self, pts: list[Point], regions: list[shapely.Geometry] | None = None
              ) -> tuple[list[Leg], list[dict[str, Any]]]:
        """The route's legs, cut ``passage_lead`` before and after each narrow span (the
        blocked regions ``regions``, m, world; None: :meth:`_regions`)."""
        length = polyline_length(pts)
        spans: list[tuple[float, float, float]] = []
        mapped: list[bool] = []  # the span's width is the floor plan's (a door, a corridor)
        if self.map is not None and length > 0.0:
            threshold = 2.0 * max(self.c_s, _STEP_REACH * self.d_oa)
            raw = self.map.narrow_spans(pts, threshold)
            mapped = [True] * len(raw)
            blk = self._blocked_spans(pts, threshold, regions)
            raw += blk
            mapped += [False] * len(blk)
            lead = self.p.passage_lead
            spans = [(max(0.0, a - lead), min(length, b + lead), w) for a, b, w in raw]
        cuts = [s for a, b, _ in spans for s in (a, b) if 1e-6 < s < length - 1e-6]
        way = cut_polyline(pts, cuts) if cuts else list(pts)
        s_at = np.r_[0.0, np.cumsum([math.dist(a, b) for a, b in zip(way[:-1], way[1:],
                                                                        strict=True)])]
        legs: list[Leg] = []
        for k in range(1, len(way)):
            mid = 0.5 * (s_at[k - 1] + s_at[k])
            widths = [w for a, b, w in spans if a - 1e-6 <= mid <= b + 1e-6]
            door = any(a - 1e-6 <= mid <= b + 1e-6 and m
                       for (a, b, _), m in zip(spans, mapped, strict=True))
            final = k == len(way) - 1
            vals = self._narrow_values(min(widths)) if widths else None
            if vals is None or (math.isnan(vals["c_s"]) and math.isnan(vals["d_oa"])
                                and not vals["slow"]):
                legs.append(Leg(way[k], final))
            else:
                legs.append(Leg(way[k], final, width=min(widths), mapped=door, **vals))
        info = []
        for a, b, w in spans:
            v = self._narrow_values(w)
            info.append({"s0": round(a, 3), "s1": round(b, 3), "width": round(w, 3),
                         "c_s": None if math.isnan(v["c_s"]) else round(v["c_s"], 3),
                         "d_oa": None if math.isnan(v["d_oa"]) else round(v["d_oa"], 3),
                         "slow": v["slow"]})
        return legs, info

    def _blocked_spans(self, pts: list[Point], threshold: float,
                       regions: list[shapely.Geometry] | None = None
                       ) -> list[tuple[float, float, float]]:
        """Narrow spans (s0, s1, width), m, between a blocked region (unmapped echoes the
        sonar found) and the map: the width at a route point is approximated by its distance
        to the map plus its distance to the nearest blocked region (exact on the segment
        joining the two); only points within C_s of a blocked region are judged (seen: a
        pillar 0.95 m from a door jamb, passed at the world's C_s = 0.5 m only by circling).
        Between two blocked regions the width is the distance to the nearest plus the
        distance to the regions on the other side (:meth:`_opposite_gap`): a gap between
        two pieces of furniture is a doorway too. A point within the radius of a region (a
        route planned before that furniture was heard runs into it: the blocked-leg check's
        business) has no width. ``regions``: the blocked regions (None: :meth:`_regions`)."""
        regions = self._regions() if regions is None else regions
        if not regions or self.map is None:
            return []
        step = 0.05
        s, p = [0.0], [pts[0]]
        for a, b in zip(pts[:-1], pts[1:], strict=True):
            n = max(1, math.ceil(math.dist(a, b) / step))
            for k in range(1, n + 1):
                u = k / n
                p.append((a[0] + u * (b[0] - a[0]), a[1] + u * (b[1] - a[1])))
                s.append(s[-1] + math.dist(a, b) / n)
        arr = np.asarray(p)
        union = shapely.union_all(regions)
        pts_g = shapely.points(arr)
        d_blk = shapely.distance(union, pts_g)
        opposite = self._opposite_gap(arr, pts_g, union, threshold)
        width = np.minimum(self.map.clearance_at(arr), opposite) + d_blk
        bad = (d_blk < self.c_s) & (d_blk >= self.radius) & (width < threshold)
        spans: list[tuple[float, float, float]] = []
        k = 0
        while k < len(arr):
            if not bad[k]:
                k += 1
                continue
            j = k
            while j + 1 < len(arr) and bad[j + 1]:
                j += 1
            spans.append((s[k], s[j], float(width[k:j + 1].min())))
            k = j + 1
        return spans

    @staticmethod
    def _opposite_gap(arr: np.ndarray, pts: np.ndarray, union: shapely.Geometry,
                      reach: float) -> np.ndarray:
        """For each route point (m, world, (n, 2); ``pts`` the same as shapely points), the
        distance (m) to the blocked regions ``union`` on the side facing away from their
        nearest point: along the ray from the point away from that nearest point, up to
        ``reach`` m (inf beyond, or where the point touches a region). With the distance to
        the nearest point it is the free width of a gap between two pieces of furniture
        the sonar found, which the map's clearance alone does not see (seen: scattered 7,
        the goal behind a 0.8 m gap between a circle and a star: driven with the world's
        C_s and clusters linked at 2 C_s, the legs' planner saw one obstacle and went
        round it, into the wall)."""
        near = shapely.get_coordinates(shapely.shortest_line(pts, union)).reshape(-1, 2, 2)
        away = near[:, 0] - near[:, 1]
        norm = np.hypot(away[:, 0], away[:, 1])
        ok = norm > 1e-9
        out = np.full(len(arr), np.inf)
        if not ok.any():
            return out
        u = away[ok] / norm[ok, None]
        ends = arr[ok] + reach * u
        rays = shapely.linestrings(np.stack([arr[ok], ends], axis=1))
        hit = shapely.intersection(rays, union)
        d = shapely.distance(pts[ok], hit)
        d = np.where(shapely.is_empty(hit) | np.isnan(d), np.inf, d)
        out[ok] = d
        return out

    def _remaining(self, pose: Point) -> float:
        """Route length still to drive (m): to the current leg's end, then the rest."""
        if not self.legs:
            return math.inf
        rest = math.dist(pose, self.legs[self.leg].end)
        for a, b in zip(self.legs[self.leg:-1], self.legs[self.leg + 1:], strict=True):
            rest += math.dist(a.end, b.end)
        return rest

    # ------------------------------------------------------------------ legs

    def _leg_controller(self, leg: Leg) -> HybridController:
        change: dict[str, float] = dict(self._departures)
        change["map_range"] = min(self.p.leg_map_range, self._map_range)
        speed = min(self.v0, self.p.passage_speed) if leg.slow else self.v0
        change["v0"] = leg_v0(speed, self._c, self._alpha, self._gamma, self.limits.max_speed)
        if not math.isnan(leg.c_s):  # a doorway: the planner and the guard keep this C_s
            change.update(safety_distance=leg.c_s, plan_margin=-self.p.passage_slack,
                          cluster_link=2.0 * leg.c_s)
        if not math.isnan(leg.d_oa):
            change["activation_distance"] = leg.d_oa
        if leg.narrow:  # a jamb beside the body is not ahead of it (seen: frozen in a door)
            change["guard_margin"] = self.p.passage_guard_margin
        prm = _Overrides(self.paper, **change) if change else self.paper
        ctl = HybridController(self.kind, prm, self.limits)
        if self.map is not None:
            ctl.planner_view = self._hide_mapped
        return ctl

    def _hide_mapped(self, obs: Observation) -> Observation:
        """The observation with the beams the floor plan explains marked not fresh, so the
        inner planner maps (and plans around) only what the map does not know; the route
        already keeps clear of the map. A beam is explained when a mapped surface lies within
        ``unmapped_tolerance`` (plus :meth:`_heading_slack` times the range near a door:
        the pose is an estimate) of its reading's arc (the cone at that range, 5 samples)."""
        assert self.map is not None
        x, y, th = obs.pose
        compiled = jit.kernels()
        if compiled is not None:  # the same floats in one pass (the numpy code's: 45 us)
            m = self.map
            hide = np.empty(len(obs.ranges), dtype=np.bool_)
            if not compiled.hidden_beams(
                    np.ascontiguousarray(obs.ranges, dtype=np.float64),
                    np.ascontiguousarray(obs.bearings, dtype=np.float64), x, y, th,
                    obs.turret_radius, obs.max_range, arc_offsets(5, obs.fov), m.sdf, m._x0,
                    m._y0, m.resolution, self.p.unmapped_tolerance, self._heading_slack(),
                    hide):
                return obs
            return _observation(obs, fresh=obs.fresh & ~hide)
        r = obs.ranges + obs.turret_radius
        echo = obs.ranges < obs.max_range - 1e-6
        if not echo.any():
            return obs
        ang = th + obs.bearings[:, None] + arc_offsets(5, obs.fov)[None, :]
        px = x + r[:, None] * np.cos(ang)
        py = y + r[:, None] * np.sin(ang)
        c = self.map.clearance_at(np.column_stack([px.ravel(), py.ravel()]))
        tol = self.p.unmapped_tolerance + self._heading_slack() * r
        explained = c.reshape(px.shape).min(axis=1) < tol
        hide = echo & explained
        if not hide.any():
            return obs
        return _observation(obs, fresh=obs.fresh & ~hide)

    def _heading_slack(self) -> float:
        """:data:`HEADING_SLACK` (rad) while the current or the next leg is narrow on the
        floor plan (a door or a corridor ahead), else 0: in the open a wider test would hide
        furniture near the walls (measured: scattered 0/1, 2/0 and 7/0 arrive without it,
        not with it everywhere)."""
        legs = self.legs[self.leg:self.leg + 2]
        return HEADING_SLACK if any(leg.mapped for leg in legs) else 0.0

    def _begin_leg(self, obs: Observation) -> list[dict[str, Any]]:
        leg = self.legs[self.leg]
        old = self.inner.echo_map
        # whether the robot was on a narrow leg (not the previous leg's index: a re-route
        # starts its legs at 0, and several legs can pass in one tick)
        prev_passage, self._in_passage = self._in_passage, leg.narrow
        self.inner = self._leg_controller(leg)
        self.inner.start_leg(self._leg_obs(obs), old, self._carried_lead())
        self._lead, self._leg_from = 0.0, (obs.pose[0], obs.pose[1])
        self._leg_started = True
        ev: list[dict[str, Any]] = [{"type": "leg", "t": round(obs.t, 4), "index": self.leg,
                                     "end": [round(leg.end[0], 4), round(leg.end[1], 4)],
                                     "final": leg.final}]
        if leg.narrow:
            c_s = self.c_s if math.isnan(leg.c_s) else leg.c_s
            ev.append({"type": "passage", "t": round(obs.t, 4), "width": round(leg.width, 4),
                       "safety_distance": round(c_s, 4),
                       "activation_distance": round(self.d_oa if math.isnan(leg.d_oa)
                                                    else leg.d_oa, 4),
                       "speed": min(self.v0, self.p.passage_speed) if leg.slow else None})
        elif prev_passage:
            ev.append({"type": "passage_end", "t": round(obs.t, 4),
                       "safety_distance": self.c_s, "activation_distance": self.d_oa})
        return ev

    def _carried_lead(self) -> float:
        """The reference lead (m) the leg about to begin starts with: the passed leg's rho
        where the route runs on within ``carry_turn_deg`` (from where that leg began, over
        its end, to the new leg's end), else 0. A route of short legs (tb3-sandbox's lane
        between pillars: a leg end every 0.05-0.6 m) otherwise stopped the robot at every
        one: eq. (15)'s v = gamma rho is 0 with the point at the robot."""
        if self._lead <= 0.0 or self.leg == 0 or self._leg_from is None:
            return 0.0
        a, b, c = self._leg_from, self.legs[self.leg - 1].end, self.legs[self.leg].end
        if math.dist(a, b) < 1e-6 or math.dist(b, c) < 1e-6:
            return 0.0
        turn = wrap_angle(math.atan2(c[1] - b[1], c[0] - b[0])
                          - math.atan2(b[1] - a[1], b[0] - a[0]))
        return self._lead if abs(turn) <= math.radians(self.p.carry_turn_deg) else 0.0

    def _leg_obs(self, obs: Observation) -> Observation:
        leg = self.legs[self.leg]
        if leg.final:
            return _observation(obs, goal=leg.end)
        return _observation(obs, goal=leg.end, goal_tolerance=min(obs.goal_tolerance, 0.05))

    def _passed(self, pose: Point) -> bool:
        """Whether the current (intermediate) leg's end is passed (module docstring)."""
        leg = self.legs[self.leg]
        if leg.final:
            return False
        end = leg.end
        nxt = self.legs[self.leg + 1].end
        d = math.dist(pose, end)
        start = self.route[0] if self.leg == 0 else self.legs[self.leg - 1].end
        ux, uy = end[0] - start[0], end[1] - start[1]
        behind = (pose[0] - end[0]) * ux + (pose[1] - end[1]) * uy > 0.0
        if d < 0.1:
            return True
        # into, through or out of a passage the waypoints are the passage's axis: keep to it
        # (0.15 m in a doorway, 0.35 m on other narrow legs: 0.15 froze office robots facing
        # a corridor wall 0.3 m short of a leg's end)
        nxt_leg = self.legs[self.leg + 1]
        radius = 0.15 if leg.slow or nxt_leg.slow else \
            0.35 if leg.passage or nxt_leg.passage else self.p.pass_radius
        radius = min(radius, self._axis_radius(leg), self._axis_radius(nxt_leg))
        if not (d < radius or behind):
            return False
        if self.map is None:
            return True
        return self.map.leg_clearance(pose, nxt) >= self.map.inflation

    def _axis_radius(self, leg: Leg) -> float:
        """Pass radius (m) near a narrow leg of free width w: half the body's lateral slack
        ``w / 2 - radius``, at least ``AXIS_RADIUS_MIN``; inf on a leg that is not narrow.
        A door that lowers nothing (office, C_s 0.3: a 0.95 m door) is still only 0.25 m
        wider than the body on each side; passed at 0.5 m, the robot entered it 0.28 m off
        its axis and hit the jamb (seen: office 5 seed 0)."""
        if not leg.narrow:
            return math.inf
        return max(AXIS_RADIUS_MIN, 0.5 * (0.5 * leg.width - self.radius))

    # ------------------------------------------------------------------ blocked legs

    def _unmapped(self, pose: Point, reach: float) -> np.ndarray:
        """Echo-map points (m, world) within ``reach`` of the pose that the map does not
        explain (module docstring), (k, 2)."""
        em = self.inner.echo_map
        if em is None or not len(em) or self.map is None:
            return np.zeros((0, 2))
        pts, sig = em.points(), em.sigmas()
        near = np.hypot(pts[:, 0] - pose[0], pts[:, 1] - pose[1]) < reach
        pts, sig = pts[near], sig[near]
        if not len(pts):
            return pts
        far = self.map.clearance_at(pts) > self.p.unmapped_tolerance + sig
        return pts[far]

    def _ahead(self, pose: Point, length: float) -> list[Point]:
        """The route from the pose over the next ``length`` m (m, world)."""
        pts = [pose]
        left = length
        for leg in self.legs[self.leg:]:
            d = math.dist(pts[-1], leg.end)
            if d >= left:
                a = pts[-1]
                u = left / d if d > 0 else 0.0
                pts.append((a[0] + u * (leg.end[0] - a[0]), a[1] + u * (leg.end[1] - a[1])))
                return pts
            pts.append(leg.end)
            left -= d
        return pts

    def _leg_blocked(self, pose: Point) -> tuple[bool, np.ndarray]:
        """Whether unmapped echoes cut the route ahead (the local-grid test of the module
        docstring), and those echoes (k, 2), m."""
        assert self.map is not None
        ahead = self._ahead(pose, self.p.block_lookahead)
        echoes = self._unmapped(pose, self.p.block_lookahead + 1.0)
        if not len(echoes):
            return False, echoes
        dmin = np.full(len(echoes), np.inf)
        for a, b in zip(ahead[:-1], ahead[1:], strict=True):
            dmin = np.minimum(dmin, _seg_dist(echoes, a, b))
        near = echoes[dmin < self.map.inflation + 0.3]
        if not len(near):
            return False, near
        m = self.map
        res = m.resolution
        pad = 1.5
        arr = np.asarray(ahead)
        lo = arr.min(axis=0) - pad
        hi = arr.max(axis=0) + pad
        i0, j0 = m.cell_of((float(lo[0]), float(lo[1])))
        i1, j1 = m.cell_of((float(hi[0]), float(hi[1])))
        ny, nx = m.free.shape
        i0, j0, i1, j1 = max(i0, 0), max(j0, 0), min(i1 + 1, ny), min(j1 + 1, nx)
        free = m.free[i0:i1, j0:j1].copy()
        occ = np.zeros_like(free)
        ii = np.floor((echoes[:, 1] - m._y0) / res).astype(int) - i0
        jj = np.floor((echoes[:, 0] - m._x0) / res).astype(int) - j0
        ok = (ii >= 0) & (jj >= 0) & (ii < free.shape[0]) & (jj < free.shape[1])
        occ[ii[ok], jj[ok]] = True
        if not occ.any():
            return False, near
        dist = ndimage.distance_transform_edt(~occ) * res
        free &= dist >= self.radius + 0.05
        labels, _ = ndimage.label(free, structure=np.ones((3, 3)))

        def label_near(p: Point) -> set[int]:
            ci, cj = m.cell_of(p)
            ci, cj = ci - i0, cj - j0
            n = int(math.ceil(0.4 / res))
            win = labels[max(ci - n, 0):ci + n + 1, max(cj - n, 0):cj + n + 1]
            return set(np.unique(win[win > 0]).tolist())

        a_lab, b_lab = label_near(pose), label_near(ahead[-1])
        if not a_lab or not b_lab:
            return False, near  # the robot or the far point is in the band: undecided
        return not (a_lab & b_lab), near

    def _furniture(self, pose: Point) -> shapely.Geometry | None:
        """Every unmapped echo of the echo map, near or far (m, world), each grown by 0.05 m
        like a blocked region; None when there is none. A re-route keeps clear of it as of
        a blocked region: blocking only the echoes near the robot (within
        ``block_lookahead``) let the new route run through furniture the sonar had found
        farther away, and the leg's planner then found no feasible side, re-routed from the
        same place onto the same route, and circled (seen: scattered 12 seed 8, 5 seed 3)."""
        pts = self._unmapped(pose, math.inf)
        if not len(pts):
            return None
        return shapely.MultiPoint([tuple(p) for p in pts.tolist()]).buffer(0.05)

    def _reroute(self, pose: Point, echoes: np.ndarray, reason: str, t: float
                 ) -> list[dict[str, Any]]:
        """Block ``echoes`` (m, world; none: :data:`_NO_ECHOES`) and plan the route again from
        the pose, keeping clear of all the furniture seen so far (:meth:`_furniture`,
        replaced at each re-route). The re-plans after an escape and after a lost reference
        point are re-routes too: with the last re-route's furniture, the route after an
        escape ran through a disc heard during it (scattered 18, seeds 5-9, circling)."""
        if len(echoes):
            self.blocked.append(shapely.MultiPoint([tuple(p) for p in echoes.tolist()])
                                .buffer(0.05))
        self.furniture = self._furniture(pose)
        self._last_reroute_t = t
        self.reroutes += 1
        return self._plan(pose, "reroute", reason, t)

    def _refresh_passages(self, pose: Point, t: float) -> list[dict[str, Any]]:
        """The remaining route's legs cut again around the furniture heard since it was
        planned (every unmapped echo of the echo map, :meth:`_furniture`, with the blocked
        regions; the first recovery, :meth:`_recover`), when that lowers what is in force
        on the next ``block_lookahead`` m up to where the route runs into furniture
        (:meth:`_valid_length`): a lower C_s, or the passage speed where there was none (a
        lower d_OA alone, or the check at every ``block_interval`` instead of at the first
        recovery: measured worse, maze-lite 16 looped). The route (its
        polyline from the pose) is kept; an event ``passages`` with the spans. The passages
        were judged only when a route was planned, and a route into the unknown meets its
        furniture later: robots met a 0.98 m gap between a piece of furniture and the wall
        with the world's C_s = 0.5 m in force and its clusters linked at 2 C_s, which the
        C_s guard (0.48 m from each side) all but closed, and looped there (seen: scattered
        18, every seed). [] when nothing is lowered."""
        furniture = self._furniture(pose)
        if furniture is None or not self.legs:
            return []
        pts: list[Point] = [pose, *[leg.end for leg in self.legs[self.leg:]]]
        pts = [p for i, p in enumerate(pts) if i == 0 or math.dist(p, pts[i - 1]) > 1e-6]
        if len(pts) < 2:
            return []
        regions = [*self.blocked, furniture]
        reach = min(self.p.block_lookahead, self._valid_length(pts, regions))
        legs, info = self._legs(pts, regions)
        if not self._lowers(legs, pts, self.legs[self.leg:], reach):
            return []
        self.route = pts
        self.legs = legs
        self.leg = 0
        self._leg_started = False
        return [{"type": "passages", "t": round(t, 4),
                 "reason": "furniture heard along the route: what is in force re-judged",
                 "passages": info}]

    def _valid_length(self, pts: list[Point], regions: list[shapely.Geometry]) -> float:
        """Arc length (m) along the polyline ``pts`` (m, world) before it first comes nearer
        than a route keeps (the inflation less half a grid cell) to the ``regions`` (the
        grown echoes): beyond, the route runs into furniture heard after it was planned,
        and the legs' planner, not the route, says where the robot will drive (a gap judged
        there is not one the robot meets; with the radius + 0.05 m instead, a maze-lite
        robot was given a passage between a pillar and a wall the route grazed, and looped:
        maze-lite 16 seeds 5 and 7)."""
        assert self.map is not None
        step = 0.05
        s = 0.0
        union = shapely.union_all(regions)
        reach = self.map.inflation - 0.5 * self.map.resolution
        for a, b in zip(pts[:-1], pts[1:], strict=True):
            seg = math.dist(a, b)
            n = max(1, math.ceil(seg / step))
            u = np.arange(n + 1) / n
            q = np.column_stack([a[0] + u * (b[0] - a[0]), a[1] + u * (b[1] - a[1])])
            hit = np.flatnonzero(shapely.distance(union, shapely.points(q)) < reach)
            if hit.size:
                return s + float(u[hit[0]]) * seg
            s += seg
        return s

    def _lowers(self, new: list[Leg], pts: list[Point], old: list[Leg], reach: float
                ) -> bool:
        """Whether the legs ``new`` of the polyline ``pts`` (m, from the pose) lower what is
        in force on its first ``reach`` m compared with ``old`` (the same polyline's
        current legs, from the current one): C_s by more than 0.02 m, or the passage speed
        where there was none."""
        total = min(polyline_length(pts), reach)

        def values(legs: list[Leg]) -> list[tuple[float, float, bool]]:
            ends = np.cumsum([math.dist(a, b.end) for a, b in
                              zip([pts[0], *[leg.end for leg in legs[:-1]]], legs,
                                  strict=True)])
            out = []
            for s in np.arange(0.05, total, 0.1):
                leg = legs[min(int(np.searchsorted(ends, s)), len(legs) - 1)]
                out.append((self.c_s if math.isnan(leg.c_s) else leg.c_s,
                            self.d_oa if math.isnan(leg.d_oa) else leg.d_oa, leg.slow))
            return out
        for (c0, _, s0), (c1, _, s1) in zip(values(old), values(new), strict=False):
            if c1 < c0 - 0.02 or (s1 and not s0):
                return True
        return False

    # ------------------------------------------------------------------ recovery

    def _note_motion(self, obs: Observation) -> str | None:
        """Record this tick's own pose; 'stalled' / 'looping' when the windows say so."""
        t, (x, y, _) = obs.t, obs.pose
        if self._t_prev is not None:
            self._driven += abs(self._v_prev) * max(0.0, t - self._t_prev)
        self._t_prev = t
        h = self._hist
        h.append((t, x, y, self._driven, self._remaining((x, y))))
        while h and t - h[0][0] > max(self.p.stall_time, self.p.loop_time) + 1e-9:
            h.popleft()
        p = self.p
        rest = h[-1][4]
        stall_time, loop_time = p.stall_time, p.loop_time
        # the entry nearest each window's age: within half a control period (at least
        # 0.06 s, the 10 Hz figure); a fixed 0.06 s missed every window that is not a whole
        # number of periods below 8.3 Hz (6 s at 6.25 Hz: ages 5.92 and 6.08 s)
        tol = max(0.06, 0.5 * (t - h[-2][0]) + 1e-6) if len(h) > 1 else 0.06
        # entries younger than both windows (less the part of tol beyond 0.06 s: at 10 Hz
        # exactly the windows' ages, as before) cannot match
        cut = min(stall_time, loop_time) - (tol - 0.06) - 1e-9
        for t0, x0, y0, d0, rest0 in h:
            age = t - t0
            if age < cut:
                break
            at_stall, at_loop = abs(age - stall_time) < tol, abs(age - loop_time) < tol
            if not (at_stall or at_loop):  # no test below can pass (~20 entries a tick)
                continue
            moved, drove = math.hypot(x - x0, y - y0), self._driven - d0
            if at_stall and moved < p.stall_distance and drove < p.loop_travel:
                return "stalled"
            # dithering: the simulator calls a place revisited after 15 s with the path
            # since >= 3x the farthest excursion looping; this sees it in stall_time
            if at_stall and moved < p.loop_radius and rest > rest0 - p.loop_radius:
                return "no progress"
            # back where it was without getting nearer along the route (a re-route that turns
            # back shortens the route to drive: that is progress, not a loop)
            if at_loop and moved < p.loop_radius and drove >= p.loop_travel \
                    and rest > rest0 - p.loop_radius:
                return "looping"
        return None

    def _recover(self, obs: Observation, why: str) -> list[dict[str, Any]]:
        """The next recovery (module docstring); the count is restored first when the
        remaining route has shrunk by ``progress_reset`` since the last recovery, measured
        on the route in force once that recovery had acted (a re-route makes it longer: the
        shortest length seen on the old route, the reference before, could need the robot
        to gain more than ``progress_reset`` of the new one)."""
        pose = (obs.pose[0], obs.pose[1])
        if self._remaining(pose) < self._remaining_at_recovery - self.p.progress_reset:
            self.recoveries = 0
        out = self._recover_step(obs, why)
        self._remaining_at_recovery = self._remaining(pose)
        return out

    def _recover_step(self, obs: Observation, why: str) -> list[dict[str, Any]]:
        pose = (obs.pose[0], obs.pose[1])
        self._hist.clear()
        t = round(obs.t, 4)
        if self.p.passage_refresh and self.map is not None:
            # first, a gap the furniture heard since the route was planned makes narrow:
            # the same route with what is in force there lowered (not counted: it is taken
            # only when it lowers something, down to radius + min_margin at most)
            out = self._refresh_passages(pose, obs.t)
            if out:
                return [{"type": "recovery", "t": t, "reason": why, "action": "passage",
                         "attempt": self.recoveries}, *out]
        ladder = ["other_side", "reroute", "wall_follow_right", "wall_follow_left"]
        while self.recoveries < self.p.max_recoveries:
            step = ladder[self.recoveries % len(ladder)]
            self.recoveries += 1
            self._recovery_t = obs.t
            ev = {"type": "recovery", "t": t, "reason": why, "action": step,
                  "attempt": self.recoveries}
            if step == "other_side":
                # Its plan is not held to "a plan into the map re-routes" (_plan_hits_map):
                # 11 of 28 such plans on generated scattered and maze-lite worlds pass nearer
                # the map than that, yet re-routing there (or skipping to the next step)
                # brought home 6 of the 9 affected scattered runs instead of 8 (measured in the
                # audit of 2026-12-25 on scattered worlds 0-49, seeds 0-1).
                out = self.inner.force_other_side(self._leg_obs(obs))
                if out:
                    return [ev, *out]
            elif step == "reroute":
                if self.map is None:
                    continue
                echoes = self._unmapped(pose, 1.5)
                if not len(echoes):
                    continue
                out = self._reroute(pose, echoes, f"recovery ({why}): the blocked leg avoided",
                                    obs.t)
                return [ev, *out]
            else:
                self._escape = {"sign": 1 if step.endswith("right") else -1, "t0": obs.t,
                                "d0": math.dist(pose, self.legs[self.leg].end),
                                "follow": None, "moved_at": (pose, obs.t)}
                return [ev]
        self.gave_up = True
        return [{"type": "give_up", "t": t, "reason": f"{why}; recoveries spent "
                 f"({self.recoveries})"}]

    def _escape_act(self, obs: Observation) -> tuple[Action | None, list[dict[str, Any]]]:
        """One tick of the wall-following escape (Bug2's boundary following), or None when
        the leg is clear again (the escape ends)."""
        esc = self._escape
        assert esc is not None
        x, y, th = obs.pose
        end = self.legs[self.leg].end
        d_end = math.dist((x, y), end)
        half = self.radius + 0.1
        goal_dir = math.atan2(end[1] - y, end[0] - x)
        free = gap_toward(obs, goal_dir, half) >= min(1.0, d_end)
        t = round(obs.t, 4)
        stalled = self._escape_stalled(esc, (x, y), obs.t)
        clear = free and d_end < esc["d0"] - 0.3
        if clear or obs.t - esc["t0"] > self.p.escape_time or stalled:
            self._escape = None
            why = "leg clear" if clear else "escape stalled" if stalled else "escape time spent"
            self._hist.clear()
            evs = [{"type": "escape_end", "t": t, "reason": why}]
            evs += self._reroute((x, y), _NO_ECHOES, f"after the escape ({why})", obs.t) \
                if self.map is not None else []
            self._remaining_at_recovery = self._remaining((x, y))  # the escape has acted
            return None, evs
        sign = esc["sign"]
        d_b, psi = nearest_boundary(obs, sign)
        if math.isnan(psi) or d_b > 1.1:
            target = wrap_angle(th - sign * 0.5 * math.pi) if esc["follow"] is not None \
                else goal_dir
        else:
            target = follow_heading(psi, d_b, 0.6, 2.0, sign)
            if esc["follow"] is not None:
                target = wrap_angle(target + 0.5 * wrap_angle(esc["follow"] - target))
            esc["follow"] = target
        e = wrap_angle(target - th)
        omega = heading_rate(e, 1.5, 0.5 * self.limits.max_steer_accel)
        v = 0.25 * max(0.0, math.cos(e))
        gap = forward_gap(obs.ranges, obs.bearings, obs.turret_radius, obs.max_range, obs.fov,
                          self.radius + 0.05)
        v = min(v, guard_speed(gap, max(0.35, self._blank + BLANK_SLACK),
                                 0.5 * self.limits.max_accel))
        v, omega = saturate(v, omega, self.limits)
        return Action(v, omega), []

    def _escape_stalled(self, esc: dict[str, Any], pose: Point, t: float) -> bool:
        """Whether the escape has not moved ``stall_distance`` (m) from where it last had for
        ``escape_stall`` s (its guards can hold it still beside a pillar for the whole
        ``escape_time``: seen, tb3-sandbox seed 0 stood 15 s turning in place, then drove
        its leg at once)."""
        if self.p.escape_stall <= 0.0:
            return False
        at, t_at = esc["moved_at"]
        if math.dist(at, pose) >= self.p.stall_distance:
            esc["moved_at"] = (pose, t)
            return False
        return t - t_at > self.p.escape_stall

    # ------------------------------------------------------------------ the tick

    def recovering(self, t: float) -> bool:
        """At time ``t`` (s): an escape is under way, or a recovery began within the last
        two of its own loop windows (it would have begun the next one by then), and not
        all of them are spent."""
        if self.gave_up or self.failed or self.recoveries == 0:
            return False
        return self._escape is not None or t - self._recovery_t < 2.0 * self.p.loop_time

    def act(self, obs: Observation) -> Action:
        a = self._act(obs)
        return dataclasses.replace(a, recovering=True) if self.recovering(obs.t) else a

    def _act(self, obs: Observation) -> Action:
        pose = (float(obs.pose[0]), float(obs.pose[1]))
        events: list[dict[str, Any]] = []
        if self.goal is None:
            self.goal = (float(obs.goal[0]), float(obs.goal[1]))
            self._blank = float(obs.turret_radius + obs.min_range)
            events += self._plan(pose, "route", "start", obs.t)
        if self.failed or self.gave_up:
            return Action(0.0, 0.0, events=tuple(events))
        # stops passed (given waypoints are visited in order)
        while self.target < len(self.waypoints) and \
                math.dist(pose, self.waypoints[self.target]) < self.p.pass_radius:
            events.append({"type": "waypoint", "t": round(obs.t, 4), "index": self.target})
            self.target += 1
        while self.leg < len(self.legs) - 1 and self._passed(pose):
            self._mark_stop(self.legs[self.leg].end, obs.t, events)
            self.leg += 1
            self._leg_started = False
            self._lead = self.inner.reference_distance
            if self._escape is not None:  # "leg clear" is judged on the leg now driven
                self._escape["d0"] = math.dist(pose, self.legs[self.leg].end)
        if not self._leg_started:
            events += self._begin_leg(obs)
        why = self._note_motion(obs)
        if self._escape is None and why is not None:
            events += self._recover(obs, why)
            if self.failed or self.gave_up:
                return Action(0.0, 0.0, events=tuple(events))
            if not self._leg_started:
                events += self._begin_leg(obs)
        if self._escape is not None:
            act, evs = self._escape_act(obs)
            events += evs
            if act is not None:
                c_s = self._c_s_force(obs)
                v = self._capped(obs, act.v, c_s)
                self._v_prev = v
                return dataclasses.replace(act, v=v, events=tuple(events),
                                           safety_distance=self._commit_c_s(c_s))
            if self.failed:
                return Action(0.0, 0.0, events=tuple(events))
            if not self._leg_started:
                events += self._begin_leg(obs)
            else:
                events += self._restart_leg(obs)
        if self.map is not None and obs.t - self._last_block_t >= self.p.block_interval:
            self._last_block_t = obs.t
            blocked, echoes = self._leg_blocked(pose)
            if blocked and obs.t - self._last_reroute_t >= 2.0:
                events += self._reroute(pose, echoes, "unmapped echoes cut the route "
                                        f"ahead ({len(echoes)} echoes)", obs.t)
                if self.failed:
                    return Action(0.0, 0.0, events=tuple(events))
                events += self._begin_leg(obs)
        events += self._check_lag(obs)
        act = self.inner.act(self._leg_obs(obs))
        events += act.events
        if self.map is not None and self._infeasible(act.events) \
                and obs.t - self._last_reroute_t >= 2.0:
            echoes = self._unmapped(pose, self.p.block_lookahead)
            events += self._reroute(pose, echoes, "the planner found no feasible side", obs.t)
            if self.failed:
                return Action(0.0, 0.0, events=tuple(events))
            events += self._begin_leg(obs)
            act = self.inner.act(self._leg_obs(obs))
            events += act.events
        if self.map is not None and self._plan_hits_map(act.events) \
                and obs.t - self._last_reroute_t >= 2.0:
            echoes = self._unmapped(pose, self.p.block_lookahead + 1.0)
            if len(echoes):
                events += self._reroute(pose, echoes, "the adopted plan runs into the map",
                                        obs.t)
                if self.failed:
                    return Action(0.0, 0.0, events=tuple(events))
                events += self._begin_leg(obs)
                act = self.inner.act(self._leg_obs(obs))
                events += act.events
        leg = self.legs[self.leg]
        done = act.done and leg.final
        # the C_s in force this tick, before a leg ends below: the speed cap and the
        # report are both the leg's that this action was made on
        c_s = self._c_s_force(obs)
        v = self._capped(obs, act.v, c_s)
        if act.done and not leg.final:  # reached an intermediate point exactly: next leg
            self.leg += 1
            self._leg_started = False
        self._v_prev = v
        return Action(v, self._braked_omega(obs, act), s_d=act.s_d, ref=act.ref, d=act.d,
                      done=done, events=tuple(events), safety_distance=self._commit_c_s(c_s))

    def _braked_omega(self, obs: Observation, act: Action) -> float:
        """The leg controller's turn rate, braked (:func:`braked_turn`) while tracking leads
        (s(d) < 0.5; nan: no fusion) and the reference point is at least the tracker's blend
        (0.1 m) away: nearer, its heading leans to the path's tangent, not to the point
        (tracking.py)."""
        if self.p.steer_brake <= 0.0 or act.ref is None or act.s_d >= 0.5:
            return act.omega
        x, y, th = obs.pose
        if math.hypot(act.ref[0] - x, act.ref[1] - y) < 0.1:
            return act.omega
        e_phi = wrap_angle(math.atan2(act.ref[1] - y, act.ref[0] - x) - th)
        return braked_turn(act.omega, e_phi, self.p.steer_brake * self.limits.max_steer_accel)

    def _check_lag(self, obs: Observation) -> list[dict[str, Any]]:
        """Restart the leg from the pose when the reference point has been farther than
        ``lag_restart`` for ``lag_time``: eq. (13) slows the point as exp(-alpha rho), so a
        robot the avoidance pushed past or off it drives on with a point that has all but
        stopped (seen: 0.13 m/s along an office corridor, the point 4 m behind)."""
        rho = self.inner.reference_distance
        if rho <= self.p.lag_restart:
            self._lag_since = None
            return []
        if self._lag_since is None:
            self._lag_since = obs.t
        if obs.t - self._lag_since < self.p.lag_time - 1e-9 \
                or obs.t - self._last_restart_t < self.p.lag_interval:
            return []
        self._lag_since = None
        self._last_restart_t = obs.t
        pose = (float(obs.pose[0]), float(obs.pose[1]))
        ev = {"type": "leg_restart", "t": round(obs.t, 4), "index": self.leg,
              "reason": f"reference point {rho:.2f} m away", "rho": round(rho, 4)}
        if self.map is not None and \
                self.map.leg_clearance(pose, self.legs[self.leg].end) < self.map.inflation:
            evs = self._reroute(pose, _NO_ECHOES, "reference point lost; the leg's end is "
                                "not in sight on the map", obs.t)
            return [ev, *evs] if self.failed else [ev, *evs, *self._begin_leg(obs)]
        return [ev, *self._restart_leg(obs)]

    def _restart_leg(self, obs: Observation) -> list[dict[str, Any]]:
        old = self.inner.echo_map
        self.inner = self._leg_controller(self.legs[self.leg])
        self.inner.start_leg(self._leg_obs(obs), old)
        self._leg_from = (obs.pose[0], obs.pose[1])
        return []

    def _capped(self, obs: Observation, v: float, c_s: float) -> float:
        """The speed ``v`` (m/s) under the caps every drive keeps, the leg's and an escape's
        alike: the passage speed on a slow leg, 0 on a blind scan, the C_s guard for the C_s
        in force ``c_s`` (m; it also keeps this scan's arcs for the next ticks)."""
        if self.legs[self.leg].slow:
            v = min(v, self.p.passage_speed)
        if v > 0.0 and blind_ahead(obs):
            v = 0.0
        return min(v, self._keep_speed(obs, c_s))

    def _keep_speed(self, obs: Observation, c_s: float) -> float:
        """The C_s guard's speed cap (m/s): the braking curve of the hybrid controller's
        speed guard (half the body's acceleration), :func:`keep_speed` for the C_s in force
        ``c_s`` (m, :meth:`_c_s_force`); inf when off."""
        if self.p.keep_slack < 0.0:
            return math.inf
        mem = self._keep_echoes
        mem.append((obs.t, echo_arcs(obs)))
        while mem and obs.t - mem[0][0] > self.p.keep_memory + 1e-9:
            mem.popleft()
        p = self.p
        pts = np.concatenate([q for _, q in mem])
        pose = (float(obs.pose[0]), float(obs.pose[1]), float(obs.pose[2]))
        return keep_speed(pts, pose, c_s - p.keep_slack, c_s - max(p.keep_floor, p.keep_slack),
                          0.5 * self.limits.max_accel, p.keep_rate)

    def _c_s_force(self, obs: Observation) -> float:
        """The C_s in force this tick (m): the leg's (:meth:`_c_s_now`, nan: the world's),
        raised back after a passage no faster than the scan's nearest echo and the speed
        sent on the last tick allow (:func:`restore_c_s`)."""
        leg = self._c_s_now()
        leg = self.c_s if math.isnan(leg) else leg
        compiled = jit.kernels()
        if compiled is not None:  # the least echo in one pass (the numpy code's: 5 us)
            least = compiled.nearest_echo(np.ascontiguousarray(obs.ranges, dtype=np.float64),
                                          obs.max_range)
            nearest = least + obs.turret_radius if least < math.inf else math.inf
        else:
            echo = obs.ranges < obs.max_range - 1e-6
            nearest = (float(obs.ranges[echo].min()) + obs.turret_radius if echo.any()
                       else math.inf)
        rise = abs(self._v_prev) * max(0.0, obs.t - self._c_s_t)
        self._c_s_t = obs.t
        return restore_c_s(leg, self._c_s_prev, nearest, rise)

    def _commit_c_s(self, c: float) -> float:
        """The C_s in force ``c`` (m, :meth:`_c_s_force`), kept for the next tick; as
        ``Action.safety_distance`` (nan when it is the world's)."""
        self._c_s_prev = c
        return c if c < self.c_s else math.nan

    def _c_s_now(self) -> float:
        leg = self.legs[self.leg] if self.legs else None
        return leg.c_s if leg is not None else math.nan

    def _mark_stop(self, p: Point, t: float, events: list[dict[str, Any]]) -> None:
        if self.target < len(self.waypoints) and math.dist(p, self.waypoints[self.target]) < 1e-6:
            events.append({"type": "waypoint", "t": round(t, 4), "index": self.target})
            self.target += 1

    def _plan_hits_map(self, events: tuple[dict[str, Any], ...]) -> bool:
        """Whether the inner planner adopted a path (a ``plan``/``replan`` event this tick)
        that comes nearer than ``radius + PLAN_MAP_SLACK`` to a mapped surface: its planner
        sees only unmapped echoes (:meth:`_hide_mapped`), so a side may run through a wall
        (seen: scattered worlds, the 'below' side outside the room)."""
        assert self.map is not None
        if not any(e.get("type") in ("plan", "replan") for e in events):
            return False
        path = self.inner.path
        if path is None or path.length <= 0.0:
            return False
        pts = path.sample(max(10, int(path.length / 0.1)))
        return bool(np.min(self.map.clearance_at(pts)) < self.radius + PLAN_MAP_SLACK)

    @staticmethod
    def _infeasible(events: tuple[dict[str, Any], ...]) -> bool:
        """A plan or replan event all of whose candidates are infeasible."""
        for ev in events:
            if ev.get("type") in ("plan", "replan"):
                cands = ev.get("candidates", [])
                if cands and not any(c.get("feasible") for c in cands):
                    return True
        return False


def _factory(kind: str) -> Any:
    def factory(ctx: ControllerContext) -> HybridController | Navigator:
        """A :class:`Navigator` when the world gives a map or waypoints, else the paper's
        plain controller (:func:`.hybrid.build`: the paper's worlds are unchanged)."""
        if ctx.known_map or ctx.waypoints:
            return Navigator(kind, ctx)
        return build(kind, ctx.paper, ctx.limits, ctx.start, ctx.goal)

    factory.__name__ = f"{kind}_factory"
    return factory


# the registry's "fused" and "switching" (control/registry.py)
fused_factory = _factory("fused")
switching_factory = _factory("switching")
