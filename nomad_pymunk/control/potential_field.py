"""Artificial potential field on the sonar echoes.

O. Khatib, "Real-time obstacle avoidance for manipulators and mobile robots", The
International Journal of Robotics Research 5(1), 1986, pp. 90-98.

The robot centre x (odometry frame, m) moves in the potential
``U = U_att + sum_i U_rep,i``:

* attraction to the goal x_d, Khatib's eq. (8)-(9) with his velocity limit (sec. 2.3):
  ``F_att = -k_p (x - x_d)`` with ``nu = min(1, V_max / |k_p/k_v (x_d - x)|)``, so the goal
  pulls proportionally when close and at the speed limit when far;
* repulsion from every echo, Khatib's FIRAS function (eq. 19-20):
  ``U_rep = 1/2 eta (1/rho - 1/rho_0)^2`` for ``rho <= rho_0``, else 0, giving
  ``F_rep = eta (1/rho - 1/rho_0) (1/rho^2) d rho / d x``, with ``rho`` the shortest
  distance from the robot to the obstacle (here: from the body's rim, ``|x - p_i| - r``)
  and ``rho_0`` the limit distance of the potential's influence.

Forces are divided by Khatib's k_v, so they are velocities (m/s): ``k_att = k_p / k_v``
(1/s), ``eta`` in m^4/s. Each sonar reading places one echo p_i on its beam axis at
``range + turret_radius`` from the robot centre at the odometry pose (a beam with no echo
places none); the field uses this scan's echoes only (no map; the vortex below keeps one
sign between ticks).

The robot cannot move sideways, so the force is a heading and a speed command: steer to the
force's direction (heading feedback shaped by
:func:`~nomad_pymunk.control.tracking.brake_shape`, because the Nomad steers at 30 deg/s^2 at
most and a plain proportional loop on it limit-cycles), speed ``|F|`` times
``max(0, cos e)``, at most V_max, and braking onto the goal.

Khatib's paper gives no numbers for a mobile robot; all values are chosen for this body:
``rho_0 = 0.8`` m (clearance; more and the walls of a 1.5 m passage repel from both sides),
``eta = 0.02`` m^4/s (a single echo at 0.3 m clearance pushes as hard as the saturated goal
pull, 0.4 m/s), ``k_att = 0.5`` 1/s, ``v_max = 0.4`` m/s.

Known limitation (Koren & Borenstein, "Potential field methods and their inherent
limitations for mobile robot navigation", ICRA 1991): the total force can vanish away from
the goal - in front of an obstacle straight across the way and inside a concave obstacle
that opens toward the goal - and the method then stops there (a local minimum; the run
ends ``stuck``). ``Params.vortex = False`` is the plain Khatib field with that flaw.

The remedy, on by default (``Params.vortex = True``): the vortex (circulation) field of
A. De Luca and G. Oriolo, "Local incremental planning for nonholonomic mobile robots",
IEEE ICRA 1994, pp. 104-110. The repulsive gradient is rotated by +-90 deg, so the
repulsion pushes along the obstacle's equipotential lines instead of straight back
against the attraction, and the robot circulates round a convex obstacle instead of
stalling in front of it. Here the rotated repulsion is ADDED to Khatib's (De Luca and
Oriolo replace it): ``F = F_att + F_r + g R(-s 90 deg) F_r`` with ``F_r`` this scan's summed
FIRAS force (a rotation is linear: the sum of the rotated echo forces) and ``g =
vortex_gain = 1``. Replacing it outright let the attraction press the robot onto the faces
it circulated round (measured: 1-5 contacts per run in ``box`` and ``several``, clearance
down to the rim), because the FIRAS barrier is what keeps rho > 0. With the radial part
kept, ``F_r + R F_r = sqrt(2) R(-s 45 deg) F_r``, and ``F`` can vanish only where the goal
lies on the side opposite to the chosen sense: in front of an obstacle across the way
(``F_r`` antiparallel to ``F_att``) it cannot, which was Khatib's minimum. The sense s
is De Luca and Oriolo's choice by the side the goal lies on: with ``n = -F_r`` the
direction to the obstacle, ``s = sign(n x (x_d - x))`` (+1: goal left of the obstacle,
pass it on the left; a tie, |sin| < ``vortex_tie``, takes +1). Sonar has no obstacle
identities, so "one obstacle" is one stretch of ticks with ``F_r != 0``: s is
chosen on the first tick an echo comes within rho_0 and kept until no echo is (else the
sense would flip with the scan's noise and cancel itself, the trap again). A head-on
approach is a tie: the first echo to come within rho_0 is the one dead ahead (in ``box``
beam 0's, on the start-goal line), so there the robot passes on the left whichever side is
shorter. Chosen over
random-walk escapes (Barraquand & Latombe 1991) because it is deterministic and needs no
memory but this one sign, and over wall following because it stays a potential field:
the command is still the (rotated) field's force. It does not escape a concave trap that
holds the goal direction on both sides (a U opening toward the robot): none of the
shipped worlds has one; the L of ``several`` is passed on its convex side.
"""

from __future__ import annotations

import math

import numpy as np
from pydantic import ConfigDict, Field

from ..geometry import wrap_angle
from ..strictmodel import StrictNumbers
from .base import Action, Controller, ControllerContext, Limits, Observation, saturate
from .tracking import heading_rate


class Params(StrictNumbers):
    """Potential-field parameters (all chosen for this robot, module docstring)."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    k_att: float = Field(0.5, gt=0.0, description="Attractive gain k_p / k_v, 1/s.")
    eta: float = Field(0.02, ge=0.0, description="FIRAS repulsive gain eta / k_v, m^4/s.")
    rho_0: float = Field(0.8, gt=0.0, description="Influence distance rho_0, m (clearance).")
    rho_min: float = Field(0.02, gt=0.0, description="Smallest rho used (contact), m.")
    v_max: float = Field(0.4, gt=0.0, description="Khatib's velocity limit V_max, m/s.")
    k_heading: float = Field(1.5, gt=0.0, description="Heading feedback gain, 1/s.")
    brake_fraction: float = Field(
        0.5, ge=0.0, le=1.0, description="Share of the steering acceleration the heading "
        "loop may use to brake (0: unshaped).")
    vortex: bool = Field(True, description="De Luca & Oriolo's vortex field (module "
                         "docstring): rotate the repulsion by 90 deg toward the goal's side; "
                         "False: Khatib's plain field, with its local minima.")
    vortex_gain: float = Field(1.0, gt=0.0, description="Weight g of the rotated "
                               "repulsion added to the radial one (dimensionless).")
    vortex_tie: float = Field(0.05, ge=0.0, le=1.0, description="|sin| of the angle "
                              "between obstacle and goal directions below which the sense "
                              "is a tie and +1 (counter-clockwise) is taken.")


def attractive_force(x: float, y: float, gx: float, gy: float, k_att: float,
                     v_max: float) -> tuple[float, float]:
    """Khatib eq. (8)-(9) with the velocity limit: ``nu k_att (x_d - x)``,
    ``nu = min(1, v_max / (k_att |x_d - x|))``; m/s, odometry frame."""
    dx, dy = gx - x, gy - y
    mag = k_att * math.hypot(dx, dy)
    nu = 1.0 if mag <= v_max else v_max / mag  # Khatib sec. 2.3, velocity limit
    return nu * k_att * dx, nu * k_att * dy


def firas_force(x: float, y: float, px: float, py: float, radius: float, eta: float,
                rho_0: float, rho_min: float) -> tuple[float, float]:
    """Khatib eq. (20) for a point obstacle p: ``eta (1/rho - 1/rho_0) / rho^2`` along the
    unit vector from p to x, ``rho = max(rho_min, |x - p| - radius)`` (m), 0 beyond rho_0;
    m/s with eta in m^4/s."""
    dx, dy = x - px, y - py
    dist = math.hypot(dx, dy)
    rho = max(rho_min, dist - radius)
    if rho > rho_0 or dist == 0.0:
        return 0.0, 0.0
    mag = eta * (1.0 / rho - 1.0 / rho_0) / (rho * rho)  # Khatib eq. (20)
    return mag * dx / dist, mag * dy / dist


def echo_points(obs: Observation) -> np.ndarray:
    """(N, 2) echoes of this scan, each on its beam axis at ``range + turret_radius`` from
    the robot centre at the odometry pose; odometry frame, m."""
    x, y, th = obs.pose
    hit = obs.ranges < obs.max_range - 1e-6
    d = obs.ranges[hit] + obs.turret_radius
    a = th + obs.bearings[hit]
    return np.column_stack([x + d * np.cos(a), y + d * np.sin(a)])


def repulsive_force(x: float, y: float, echoes: np.ndarray, radius: float,
                    p: Params) -> tuple[float, float]:
    """``sum_i F_rep,i`` (Khatib eq. 20) at the robot centre (x, y), m/s, odometry frame."""
    fx = fy = 0.0
    for px, py in echoes:
        rx, ry = firas_force(x, y, float(px), float(py), radius, p.eta, p.rho_0, p.rho_min)
        fx += rx
        fy += ry
    return fx, fy


def vortex_sense(fr: tuple[float, float], x: float, y: float, goal: tuple[float, float],
                 tie: float) -> int:
    """De Luca & Oriolo's sense of circulation: +1 (pass on the left, clockwise round the
    obstacle) when the goal lies left of the obstacle direction ``n = -F_r``, -1 when
    right, +1 on a tie (``|sin(n, x_d - x)| < tie``, goal straight behind or in front)."""
    gx, gy = goal[0] - x, goal[1] - y
    nx, ny = -fr[0], -fr[1]
    cross = nx * gy - ny * gx
    norm = math.hypot(nx, ny) * math.hypot(gx, gy)
    if norm == 0.0 or abs(cross) < tie * norm:
        return 1
    return 1 if cross > 0.0 else -1


def vortex_force(fr: tuple[float, float], sense: int) -> tuple[float, float]:
    """The repulsion rotated by ``-sense * 90 deg`` (De Luca & Oriolo 1994), m/s: sense +1
    maps (a, b) to (b, -a), -1 to (-b, a). With the obstacle ahead (+x, repulsion -x) and
    the goal left of it (sense +1) the vortex points +y: the robot turns to the goal's side
    and passes with the obstacle on its right (clockwise round it)."""
    a, b = fr
    return (b, -a) if sense > 0 else (-b, a)


def total_force(x: float, y: float, goal: tuple[float, float], echoes: np.ndarray,
                radius: float, p: Params, sense: int = 0) -> tuple[float, float]:
    """``F_att + F_r`` at the robot centre (x, y), m/s, odometry frame; with ``sense`` +-1
    the vortex ``g R(-sense 90 deg) F_r`` (:func:`vortex_force`) is added (0: Khatib's)."""
    fx, fy = attractive_force(x, y, goal[0], goal[1], p.k_att, p.v_max)
    for px, py in echoes:  # echo by echo onto F_att: vortex off, the bytes of before
        rx, ry = firas_force(x, y, float(px), float(py), radius, p.eta, p.rho_0, p.rho_min)
        fx += rx
        fy += ry
    if sense:
        vx, vy = vortex_force(repulsive_force(x, y, echoes, radius, p), sense)
        fx += p.vortex_gain * vx
        fy += p.vortex_gain * vy
    return fx, fy


class PotentialField:
    """Khatib's potential field on this scan's echoes (module docstring), with De Luca and
    Oriolo's vortex when ``params.vortex``. The only state between ticks is the vortex's
    sense (0 while no echo is within rho_0): a new force every observation."""

    name = "potential-field"

    def __init__(self, params: Params, limits: Limits, start: tuple[float, float],
                 goal: tuple[float, float]):
        self.p = params
        self.limits = limits
        self.start, self.goal = start, goal
        self.brake = params.brake_fraction * limits.max_steer_accel
        self.sense = 0  # vortex sense: +1 / -1 while near an obstacle, 0 away from all

    def act(self, obs: Observation) -> Action:
        p = self.p
        x, y, th = obs.pose
        gx, gy = obs.goal
        echoes = echo_points(obs)
        d_near = (float(np.min(np.hypot(echoes[:, 0] - x, echoes[:, 1] - y)))
                  if len(echoes) else math.inf)
        dist = math.hypot(gx - x, gy - y)
        if dist <= obs.goal_tolerance:
            return Action(0.0, 0.0, d=d_near, done=True)
        if p.vortex:
            fr = repulsive_force(x, y, echoes, self.limits.radius, p)
            if fr == (0.0, 0.0):
                self.sense = 0  # out of every echo's influence: the next obstacle chooses anew
            elif self.sense == 0:
                self.sense = vortex_sense(fr, x, y, obs.goal, p.vortex_tie)
        fx, fy = total_force(x, y, obs.goal, echoes, self.limits.radius, p, self.sense)
        mag = math.hypot(fx, fy)
        if mag < 1e-9:
            return Action(0.0, 0.0, d=d_near)
        e = wrap_angle(math.atan2(fy, fx) - th)
        omega = heading_rate(e, p.k_heading, self.brake)
        v = min(mag, p.v_max) * max(0.0, math.cos(e))
        v = min(v, math.sqrt(self.limits.max_accel * dist))  # brake onto the goal at a/2
        v, omega = saturate(v, omega, self.limits)
        return Action(v, omega, d=d_near)


def build(ctx: ControllerContext) -> Controller:
    """A :class:`PotentialField` from a controller context; ``ctx.params`` is None, a dict
    of :class:`Params` fields or a :class:`Params`."""
    prm = ctx.params
    if not isinstance(prm, Params):
        prm = Params(**(prm or {}))
    return PotentialField(prm, ctx.limits, ctx.start, ctx.goal)


build.Params = Params  # type: ignore[attr-defined]  # the registry validates [controller.params] with it
