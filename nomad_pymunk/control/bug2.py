"""Bug2 with sonar boundary following.

V. Lumelsky and A. Stepanov, "Path-planning strategies for a point mobile automaton moving
amidst unknown obstacles of arbitrary shape", Algorithmica 2, 1987, pp. 403-430.

The published algorithm, for a point automaton with a contact sensor:

1. **motion to goal** along the *m-line*, the segment from the start S to the target T,
   until T is reached or an obstacle is hit at a hit point H_j;
2. **boundary following** in a fixed local direction (here ``side = "left"``: turn left,
   keep the obstacle on the right) until a *leave point* L_j: a point of the m-line closer
   to T than H_j, ``d(L_j, T) < d(H_j, T)``, from which the automaton can move toward T;
   then back to 1. Coming back to H_j without such a point means T is unreachable.

On the Nomad (all in the odometry frame, m, rad; the m-line runs from the start given to the
constructor to the observation's goal):

* the m-line is followed by steering to its direction corrected by ``atan(k_line * e)``
  for the cross-track error e (chosen, as the tracking loop of any line follower);
* "hit" is an echo in the swept strip ahead (:func:`~nomad_pymunk.control.avoidance.forward_gap`,
  half-width radius + ``guard_margin``) nearer than ``hit_distance`` from the centre, and
  not beyond the goal;
* the contact sensor becomes sonar wall following at ``wall_distance`` from the robot
  centre: the nearest echo on the following side (and ahead) gives the direction ``psi`` to
  the boundary (an echo beyond ``lose_distance`` is not it: past a convex corner the robot
  arcs toward the obstacle side until it finds the boundary again); the robot steers to the
  tangent ``psi + pi/2`` (obstacle on the right)
  turned by ``atan(k_wall (d - wall_distance))`` toward the boundary when too far and away
  when too near. The nearest echo's bearing is refined between beams by a parabola through
  the smallest reading and its two neighbours (the beams are 22.5 deg apart);
* "on the m-line" is within ``line_tolerance`` of it or crossing it between two ticks,
  "closer" needs ``d(Q, T) < d(H, T) - leave_margin`` (a margin for odometry and sonar
  noise), "can move toward T" is a free strip toward T at least ``hit_distance`` long;
* back within ``return_radius`` of H after ``return_after`` m of boundary: target
  unreachable, the robot stops (state ``no_route``).

Each state change is an event ``{"type": "bug2", "state": ...}`` with the hit or leave
point. The paper's algorithm has no numeric parameters; the distances are chosen for this
body (radius 0.225 m): a wall distance of 0.6 m keeps 0.375 m of clearance, enough for the
steering lag (30 deg/s^2) at the convex corners of a box. The heading loop is shaped by the
braking curve of :func:`~nomad_pymunk.control.tracking.brake_shape` (the Nomad steers at
30 deg/s^2 at most; an unshaped proportional loop limit-cycles on it).
"""

from __future__ import annotations

import math
from typing import Any, Literal

import numpy as np
from pydantic import ConfigDict, Field

from ..geometry import wrap_angle
from ..strictmodel import StrictNumbers
from .avoidance import forward_gap, guard_speed
from .base import Action, Controller, ControllerContext, Limits, Observation, saturate
from .tracking import heading_rate

MOTION_TO_GOAL = "motion_to_goal"
BOUNDARY_FOLLOWING = "boundary_following"
AT_GOAL = "at_goal"
NO_ROUTE = "no_route"


class Params(StrictNumbers):
    """Bug2 parameters; all chosen for this body (the paper has none, module docstring)."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    side: Literal["left", "right"] = Field(
        "left", description="Local direction at a hit: left keeps the obstacle on the right.")
    hit_distance: float = Field(0.65, gt=0.0, description="Echo ahead this near: hit, m.")
    wall_distance: float = Field(0.6, gt=0.0, description="Boundary distance kept, m (centre).")
    k_wall: float = Field(2.0, gt=0.0, description="Wall-distance correction gain, rad/m.")
    k_line: float = Field(1.5, gt=0.0, description="m-line cross-track gain, rad/m.")
    line_tolerance: float = Field(0.05, gt=0.0, description="On the m-line within this, m.")
    leave_margin: float = Field(0.1, ge=0.0, description="Leave only this much closer, m.")
    return_radius: float = Field(0.3, gt=0.0, description="Back at the hit point within, m.")
    return_after: float = Field(1.5, gt=0.0, description="Boundary length before a return "
                                "counts, m.")
    v_max: float = Field(0.35, gt=0.0, description="Cruise speed, m/s.")
    v_follow: float = Field(0.25, gt=0.0, description="Boundary-following speed, m/s.")
    k_heading: float = Field(1.5, gt=0.0, description="Heading feedback gain, 1/s.")
    brake_fraction: float = Field(
        0.5, ge=0.0, le=1.0, description="Share of the steering acceleration the heading "
        "loop may use to brake (0: unshaped).")
    lose_distance: float = Field(1.1, gt=0.0, description="An echo farther than this "
                                 "(m, centre) is not the boundary being followed.")
    smoothing: float = Field(0.5, ge=0.0, lt=1.0, description="Share of the previous "
                             "boundary-following heading kept each tick (sonar noise "
                             "filter; 0: none).")
    guard_margin: float = Field(0.05, ge=0.0, description="Swept strip beyond the radius, m.")
    guard_stop: float = Field(0.35, ge=0.0, description="Stop this far short of an echo "
                              "ahead, m (robot centre; 0: off).")


# ----------------------------------------------------------------- pure pieces


def line_coordinates(x: float, y: float, start: tuple[float, float],
                     goal: tuple[float, float]) -> tuple[float, float, float]:
    """(along, cross, length) of point (x, y) in the m-line frame, m: ``along`` from the
    start toward the goal, ``cross`` positive to the left of the line."""
    dx, dy = goal[0] - start[0], goal[1] - start[1]
    length = math.hypot(dx, dy)
    ux, uy = (dx / length, dy / length) if length > 0.0 else (1.0, 0.0)
    px, py = x - start[0], y - start[1]
    return px * ux + py * uy, ux * py - uy * px, length


def on_m_line(cross: float, cross_prev: float | None, along: float, length: float,
              tolerance: float) -> bool:
    """On the m-line segment: within ``tolerance`` of it (m), or its cross-track error
    changed sign since the last tick, with the abscissa within [0, length]."""
    if not -tolerance <= along <= length + tolerance:
        return False
    crossed = cross_prev is not None and (cross > 0.0) != (cross_prev > 0.0)
    return abs(cross) <= tolerance or crossed


def leave_condition(on_line: bool, d_goal: float, d_hit: float, margin: float,
                    free_toward_goal: bool) -> bool:
    """Lumelsky & Stepanov's Bug2 leave point: on the m-line, closer to the target than the
    hit point (``d_goal < d_hit - margin``, m) and free to move toward the target."""
    return on_line and d_goal < d_hit - margin and free_toward_goal


def nearest_boundary(obs: Observation, side_sign: int) -> tuple[float, float]:
    """(d, psi): distance (m, robot centre) and direction (rad, odometry frame) of the
    nearest echo on the following side or ahead; (inf, nan) if none.

    ``side_sign`` +1 looks right (bearings in [-157.5, +67.5] deg relative to the heading),
    -1 mirrors it. The bearing is refined by the vertex of a parabola through the smallest
    reading and its two neighbours on the ring (when they have echoes).
    """
    r, b = obs.ranges, obs.bearings
    n = len(r)
    rel = np.array([wrap_angle(float(v)) for v in b]) * side_sign
    no_echo = obs.max_range - 1e-6
    ok = (r < no_echo) & (rel >= -math.radians(157.5) - 1e-9) & (rel <= math.radians(67.5) + 1e-9)
    if not ok.any():
        return math.inf, math.nan
    idx = np.flatnonzero(ok)
    i = int(idx[np.argmin(r[idx])])
    d = float(r[i]) + obs.turret_radius
    bearing = float(b[i])
    lo, hi = (i - 1) % n, (i + 1) % n
    if r[lo] < no_echo and r[hi] < no_echo:
        y0, y1, y2 = float(r[lo]), float(r[i]), float(r[hi])
        den = y0 - 2.0 * y1 + y2
        if den > 1e-9:
            step = wrap_angle(float(b[hi]) - float(b[i]))
            bearing += 0.5 * (y0 - y2) / den * step  # vertex of the parabola, in steps
    return d, wrap_angle(obs.pose[2] + bearing)


def follow_heading(psi: float, d: float, wall_distance: float, k_wall: float,
                   side_sign: int) -> float:
    """The boundary-following heading, rad: the tangent ``psi + side_sign pi/2`` turned by
    ``atan(k_wall (d - wall_distance))`` toward the boundary (too far) or away (too near)."""
    return wrap_angle(psi + side_sign * (0.5 * math.pi - math.atan(k_wall * (d - wall_distance))))


def gap_toward(obs: Observation, direction: float, half_width: float) -> float:
    """Free distance (m, robot centre) in the strip of ``half_width`` (m) along
    ``direction`` (rad, odometry frame): :func:`forward_gap` with the bearings turned."""
    turn = direction - obs.pose[2]
    return forward_gap(obs.ranges, obs.bearings - turn, obs.turret_radius, obs.max_range,
                       obs.fov, half_width)


# ----------------------------------------------------------------- the automaton


class Bug2:
    """Bug2's state machine on the sonar ring (module docstring)."""

    name = "bug2"

    def __init__(self, params: Params, limits: Limits, start: tuple[float, float],
                 goal: tuple[float, float]):
        self.p = params
        self.limits = limits
        self.start = (float(start[0]), float(start[1]))
        self.goal = (float(goal[0]), float(goal[1]))
        self.side_sign = 1 if params.side == "left" else -1
        self.brake = params.brake_fraction * limits.max_steer_accel
        self.half_width = limits.radius + params.guard_margin
        self.state: str | None = None
        self.hit: tuple[float, float] | None = None
        self.d_hit = math.inf
        self._cross_prev: float | None = None
        self._followed = 0.0
        self._last_xy: tuple[float, float] | None = None
        self._follow: float | None = None  # filtered boundary-following heading, rad

    def _enter(self, state: str, **info: Any) -> dict[str, Any]:
        self.state = state
        return {"type": "bug2", "state": state, **info}

    def act(self, obs: Observation) -> Action:
        p = self.p
        x, y, th = obs.pose
        goal = obs.goal
        r = obs.ranges[obs.ranges < obs.max_range - 1e-6]
        d_near = float(r.min()) + obs.turret_radius if len(r) else math.inf
        d_goal = math.hypot(goal[0] - x, goal[1] - y)
        events: list[dict[str, Any]] = []
        if self.state is None:
            events.append(self._enter(MOTION_TO_GOAL, x=x, y=y))
        if self._last_xy is not None and self.state == BOUNDARY_FOLLOWING:
            self._followed += math.hypot(x - self._last_xy[0], y - self._last_xy[1])
        self._last_xy = (x, y)
        along, cross, length = line_coordinates(x, y, self.start, goal)
        on_line = on_m_line(cross, self._cross_prev, along, length, p.line_tolerance)
        self._cross_prev = cross
        if d_goal <= obs.goal_tolerance:
            if self.state != AT_GOAL:
                events.append(self._enter(AT_GOAL, x=x, y=y))
            return Action(0.0, 0.0, d=d_near, done=True, events=tuple(events))
        if self.state == NO_ROUTE:
            return Action(0.0, 0.0, d=d_near)
        line_dir = math.atan2(goal[1] - self.start[1], goal[0] - self.start[0])
        gap = forward_gap(obs.ranges, obs.bearings, obs.turret_radius, obs.max_range,
                          obs.fov, self.half_width)
        if self.state == MOTION_TO_GOAL:
            e_head = wrap_angle(line_dir - th)
            aim_gap = gap if abs(e_head) < 0.3 else gap_toward(obs, line_dir, self.half_width)
            if aim_gap < p.hit_distance and aim_gap < d_goal:
                self.hit, self.d_hit, self._followed = (x, y), d_goal, 0.0
                events.append(self._enter(BOUNDARY_FOLLOWING, hit=[x, y], d_hit=d_goal))
        elif self.state == BOUNDARY_FOLLOWING:
            goal_dir = math.atan2(goal[1] - y, goal[0] - x)
            free = gap_toward(obs, goal_dir, self.half_width) >= min(p.hit_distance, d_goal)
            if leave_condition(on_line, d_goal, self.d_hit, p.leave_margin, free):
                events.append(self._enter(MOTION_TO_GOAL, leave=[x, y], d_leave=d_goal))
            elif (self.hit is not None and self._followed > p.return_after
                  and math.hypot(x - self.hit[0], y - self.hit[1]) < p.return_radius):
                events.append(self._enter(NO_ROUTE, x=x, y=y))
                return Action(0.0, 0.0, d=d_near, events=tuple(events))
        if self.state == MOTION_TO_GOAL:
            target = wrap_angle(line_dir - math.atan(p.k_line * cross))
            self._follow = None
            v_cruise = p.v_max
        else:
            d_b, psi = nearest_boundary(obs, self.side_sign)
            if math.isnan(psi) or d_b > p.lose_distance:
                # lost the boundary (past a convex corner): arc toward the obstacle side
                target = wrap_angle(th - self.side_sign * 0.5 * math.pi)
                self._follow = None
            else:
                target = follow_heading(psi, d_b, p.wall_distance, p.k_wall, self.side_sign)
                if self._follow is not None:  # first-order filter against range quantisation
                    target = wrap_angle(target + p.smoothing * wrap_angle(self._follow - target))
                self._follow = target
            v_cruise = p.v_follow
        e = wrap_angle(target - th)
        omega = heading_rate(e, p.k_heading, self.brake)
        v = min(v_cruise, self.limits.max_speed) * max(0.0, math.cos(e))
        v = min(v, guard_speed(d_goal, 0.0, 0.5 * self.limits.max_accel))
        if p.guard_stop > 0.0:
            v = min(v, guard_speed(gap, p.guard_stop, 0.5 * self.limits.max_accel))
        v, omega = saturate(v, omega, self.limits)
        return Action(v, omega, d=d_near, events=tuple(events))


def build(ctx: ControllerContext) -> Controller:
    """A :class:`Bug2` from a controller context; ``ctx.params`` is None, a dict of
    :class:`Params` fields or a :class:`Params`. The m-line runs from ``ctx.start``."""
    prm = ctx.params
    if not isinstance(prm, Params):
        prm = Params(**(prm or {}))
    return Bug2(prm, ctx.limits, ctx.start, ctx.goal)


build.Params = Params  # type: ignore[attr-defined]  # the registry validates [controller.params] with it
