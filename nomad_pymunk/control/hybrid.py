"""The paper's controller and its baselines, assembled from the pure laws.

* ``fused`` (the paper, eq. (4)): planner + path following ``u_PF`` (section 3-4), fused with
  the reactive avoidance ``omega_OA`` (eq. (2)-(3)) by the smooth step s(d).
* ``switching`` (section 2.1): the same, but pure avoidance inside d_OA, pure path
  following outside.
* ``oa-only`` (Fig. 1): constant speed v0, avoidance only while an echo is inside d_OA;
  outside it the robot turns toward the goal (``k_phi`` times the bearing error) so that it
  can still arrive. No planner, no reference point.
* ``pf-only``: planner + path following, no avoidance.

All in the odometry frame (m, rad, s). The speed is eq. (15)'s ``v = gamma * rho`` (fusion
acts on the heading rate, as eq. (4) does), saturated to the body's limits.

Two concessions to the Nomad's slow steering (30 deg/s^2), which the paper's laws assume
away (it controls the heading rate directly, eq. (1)); set them to the paper's pure form
with ``brake_fraction = 0`` and ``heading_floor = 1``:

* ``brake_fraction`` (default 0.5): the heading feedbacks ``k * e_phi`` of eq. (15) and
  ``C_OA W_OA (phi_tilde - phi)`` of eq. (2) are limited to the braking curve
  ``sqrt(2 a |error|)`` with ``a`` this fraction of the body's steering acceleration, so the
  loop does not overshoot and limit-cycle (without it the robot circles its reference point).
* ``heading_floor`` (default 0.25): v is multiplied by ``max(heading_floor, cos)`` of the
  angle between the heading and the direction to the reference point, so the robot does not
  race away while it turns, yet keeps creeping so the avoidance can still move it.

A departure from the paper for cluttered worlds (``fused`` and ``switching``; off with
``speed_guard = 0``): eq. (15)'s ``v = gamma * rho`` grows with the distance to the reference
point and knows nothing of obstacles, so when the reference point has run ahead (the robot was
pushed off the path, or a replan put it across an obstacle) the robot drove at the body's 0.5
m/s into walls it was already turning away from, faster than its 30 deg/s^2 steering can turn
it. The *speed guard* caps v at the braking curve ``sqrt(2 a (gap - guard_stop))``
(:func:`~nomad_pymunk.control.avoidance.guard_speed`), ``a = speed_guard * max_accel``, where
``gap`` is the free distance ahead in the strip the body sweeps
(:func:`~nomad_pymunk.control.avoidance.forward_gap`); inside ``guard_stop`` (default C_s) the
robot stops translating and the heading laws turn it on the spot. While the nearest echo is
inside C_s, v is also capped at ``guard_near_speed`` (default 0: off; 0.15 m/s with
``oa_tangent``): after turning on the spot the run-ahead reference point otherwise sends the
robot off at full speed past the obstacle beside it, into the safety region.
Heading rates (eq. (2)-(4), (15)) are untouched.

A second, optional departure (``fused`` and ``switching``; off by default, ``oa_tangent = 0``:
the paper's eq. (3)): the avoidance heading of eq. (3) is bounded toward the reference point by
up to ``oa_tangent`` (90 deg: the tangent of the obstacle), fading back to eq. (3) between C_s
and ``C_s - oa_tangent_band`` (:func:`~nomad_pymunk.control.avoidance.tangential_heading`), and
likewise as the reference point comes within C_s of this scan's echoes. Without it the robot
circled in front of corridor bumps it had to pass at C_s < d_OA. With ``oa_tangent_delay`` > 0
it engages only once the avoidance has *fought* the path following: ``omega_OA`` of eq. (2) and
``u_PF`` of eq. (15) have had opposite signs for ``oa_tangent_delay`` s (default 0: at once) in
a row while an echo is inside d_OA; it then holds until no echo is inside d_OA
(:meth:`HybridController._fighting`). Circling is a slow fight, a single pass a short one, so
a delay keeps eq. (3)'s early repulsion in the Fig. 5 worst case. Why it is off by default,
and the measured trade-off of each delay: the README's "Where this departs from the paper".
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

from ..geometry import wrap_angle
from . import jit
from .avoidance import forward_gap, guard_speed, ring_avoidance, ring_clearance, tangent_bound
from .base import Action, ControllerContext, Limits, Observation, saturate
from .echomap import EchoMap
from .fusion import fused, smooth_step, switching
from .planner import Planner, PlanParams, warm_up
from .tracking import Path, Tracker, steady_lag

KINDS = ("fused", "switching", "oa-only", "pf-only")


def _floats(a: Any) -> list[float]:
    """A sequence of numbers (a numpy array or any sequence) as a list of floats."""
    return a.tolist() if isinstance(a, np.ndarray) else [float(v) for v in a]


def _ring(obs: Observation) -> tuple[Any, Any]:
    """The ranges (m) and bearings (rad) of ``obs`` for the ring's laws
    (:mod:`.avoidance`): float64 arrays when the compiled kernels are on (:mod:`.jit`),
    else lists of floats."""
    if jit.kernels() is None:
        return _floats(obs.ranges), _floats(obs.bearings)
    return (np.ascontiguousarray(obs.ranges, dtype=np.float64),
            np.ascontiguousarray(obs.bearings, dtype=np.float64))


def _p(params: Any, name: str, default: float) -> float:
    v = getattr(params, name, None)
    return float(default if v is None else v)


class HybridController:
    """One of :data:`KINDS`; stateful (planner, reference point, done latch)."""

    def __init__(self, kind: str, params: Any, limits: Limits,
                 start: tuple[float, float] | None = None,
                 goal: tuple[float, float] | None = None):
        if kind not in KINDS:
            raise ValueError(f"unknown controller kind {kind!r}; expected one of {KINDS}")
        self.name = kind
        self.limits = limits
        self.c_s = _p(params, "safety_distance", 0.5)  # C_s, m
        self.d_oa = _p(params, "activation_distance", 1.0)  # d_OA, m
        self.c_oa = _p(params, "C_OA", 0.9)
        self.eps = _p(params, "eps", 0.05)  # m
        self.step_k = _p(params, "step_k", 5.0)
        self.v0 = _p(params, "v0", 0.3)  # m/s
        self.c = _p(params, "c", 1.0)
        self.alpha = _p(params, "alpha", 2.0)  # 1/m
        self.gamma = _p(params, "gamma", 1.0)  # 1/s
        self.k_phi = _p(params, "k_phi", 2.0)  # 1/s
        self.blend = _p(params, "blend_radius", 0.1)  # m
        self.heading_floor = _p(params, "heading_floor", 0.25)
        # steering shaping: this fraction of the body's steering acceleration (0: off)
        self.brake_accel = _p(params, "brake_fraction", 0.5) * limits.max_steer_accel
        self.prm = PlanParams(
            c_s=self.c_s,
            margin=_p(params, "plan_margin", 0.05),
            link=_p(params, "cluster_link", 2.0 * self.c_s),
            lateral=_p(params, "plan_lateral", 4.0),
            max_obstacles=int(_p(params, "plan_max_obstacles", 4)),
            feasible_frac=_p(params, "plan_feasible_fraction", 0.5),
            skip=_p(params, "plan_skip", 0.3),
            n_samples=int(_p(params, "plan_samples", 80)),
            clear_slack=_p(params, "plan_clear_slack", 0.1),
            tie=_p(params, "plan_tie", 0.15),
            echo_cell=_p(params, "echo_cell", 0.1),
            echo_capacity=int(_p(params, "echo_capacity", 4000)),
            echo_half_cone=math.radians(_p(params, "echo_replace_cone_deg", 15.0)),
            echo_same_abs=_p(params, "echo_same_abs", 0.03),
            echo_same_rel=_p(params, "echo_same_rel", 0.02),
            echo_face_margin=_p(params, "echo_face_margin", 0.02),
            echo_hedge_step=_p(params, "echo_hedge_step", 0.15),
            echo_hedge_memory=_p(params, "echo_hedge_memory", 0.5),
            echo_edge_ratio=_p(params, "echo_edge_ratio", 0.15),
            carve_tol_abs=_p(params, "carve_tol_abs", 0.05),
            carve_tol_rel=_p(params, "carve_tol_rel", 0.03),
        )
        self.min_interval = _p(params, "replan_min_interval", 0.5)  # s
        self.eval_interval = _p(params, "replan_eval_interval", 1.0)  # s
        self.vague_ratio = _p(params, "echo_vague_ratio", 0.5)
        # speed guard (a departure, see the module docstring): braking share of max_accel
        self.guard_decel = _p(params, "speed_guard", 0.5) * limits.max_accel
        self.guard_stop = _p(params, "guard_stop", self.c_s)  # m, robot centre
        self.guard_width = limits.radius + _p(params, "guard_margin", 0.1)  # m
        self.near_speed = _p(params, "guard_near_speed", 0.0)  # m/s inside C_s (0: off)
        # tangential bound (a departure, see avoidance.py): rad, and its fade band, m
        self.oa_tangent = math.radians(_p(params, "oa_tangent", 0.0))
        self.oa_band = _p(params, "oa_tangent_band", 0.1)
        # it engages only after the avoidance has fought the path following this long, s
        self.oa_delay = _p(params, "oa_tangent_delay", 0.0)
        self._fight = 0.0  # s omega_OA and u_PF have had opposite signs (this encounter)
        self._t_prev: float | None = None
        self.replan_tolerance = _p(params, "replan_tolerance", 0.1)
        self.map_range = _p(params, "map_range", 3.0)
        self.switch_ratio = _p(params, "switch_ratio", 0.7)
        self.uses_planner = kind != "oa-only"
        self.uses_oa = kind != "pf-only"
        self._goal0 = goal
        self._tracker: Tracker | None = None
        self._planner: Planner | None = None
        self._rho = 0.0
        self._lag = steady_lag(self.c, self.alpha, self.v0, self.gamma)
        self._done = False
        # what the planner sees of each observation (a navigator hides the beams its floor
        # plan explains, control/navigator.py); None: the observation itself (the paper)
        self.planner_view: Callable[[Observation], Observation] | None = None
        if self.uses_planner:
            warm_up()

    @property
    def planner(self) -> Planner | None:
        return self._planner

    @property
    def path(self) -> Path | None:
        return self._tracker.path if self._tracker else None

    def _init(self, obs: Observation) -> None:
        x, y, _ = obs.pose
        goal = (float(obs.goal[0]), float(obs.goal[1]))
        path = Path.straight((x, y), goal)
        self._tracker = Tracker(path, self.c, self.alpha, self.v0, self.gamma, self.k_phi,
                                self.limits.max_speed, self.blend,
                                heading_floor=self.heading_floor, brake_accel=self.brake_accel)
        self._planner = Planner(self.prm, goal, path, replan_tolerance=self.replan_tolerance,
                                min_interval=self.min_interval,
                                eval_interval=self.eval_interval,
                                switch_ratio=self.switch_ratio, map_range=self.map_range,
                                vague_ratio=self.vague_ratio)

    def act(self, obs: Observation) -> Action:
        x, y, phi = obs.pose
        gx, gy = obs.goal
        dist_goal = math.hypot(gx - x, gy - y)
        if self._done or dist_goal <= obs.goal_tolerance:
            self._done = True
            return Action(0.0, 0.0, done=True)
        # the ring's per-beam laws loop in Python over floats, not numpy scalars (the same
        # values, several times cheaper), or in the compiled kernels over the arrays
        ranges, bearings = _ring(obs)
        if not self.uses_planner:  # oa-only, Fig. 1
            av = ring_avoidance(ranges, bearings, phi, obs.turret_radius,
                                obs.max_range, self.d_oa, self.eps, self.c_oa, self.brake_accel)
            if av.d < self.d_oa:
                omega = av.omega  # eq. (2)
            else:
                omega = self.k_phi * wrap_angle(math.atan2(gy - y, gx - x) - phi)
            v, omega = saturate(min(self.v0, dist_goal), omega, self.limits)
            return Action(v, omega, d=av.d)
        if self._tracker is None:
            self._init(obs)
        assert self._tracker is not None and self._planner is not None
        pobs = obs if self.planner_view is None else self.planner_view(obs)
        new_path, events = self._planner.update(pobs, self._tracker.s)
        if new_path is not None:
            self._tracker.reset(new_path, min(self._rho, self._lag))
        tr = self._tracker.step(obs.t, x, y, phi)
        self._rho = tr.rho
        rx, ry = tr.ref
        phi_ref = math.atan2(ry - y, rx - x) if math.hypot(rx - x, ry - y) > 1e-6 else phi
        dt = 0.0 if self._t_prev is None else max(0.0, obs.t - self._t_prev)
        self._t_prev = obs.t
        av = ring_avoidance(ranges, bearings, phi, obs.turret_radius, obs.max_range,
                            self.d_oa, self.eps, self.c_oa, self.brake_accel)  # eq. (2)-(3)
        if self.oa_tangent > 0.0 and self._fighting(av.d, av.omega, tr.omega, dt):
            # the bound fades as the reference point nears an echo too
            ref_clear = ring_clearance(ranges, bearings, obs.pose, obs.turret_radius,
                                       obs.max_range, (rx, ry))
            tangent = tangent_bound(ref_clear, self.oa_tangent, self.c_s, self.oa_band)
            if tangent > 0.0:
                av = ring_avoidance(ranges, bearings, phi, obs.turret_radius,
                                    obs.max_range, self.d_oa, self.eps, self.c_oa,
                                    self.brake_accel, phi_ref, tangent, self.c_s, self.oa_band)
        s_d = math.nan
        if self.name == "fused":
            s_d = smooth_step(av.d, self.d_oa, self.step_k)
            omega = fused(s_d, av.omega, tr.omega)  # eq. (4)
        elif self.name == "switching":
            omega = switching(av.d, self.d_oa, av.omega, tr.omega)
            s_d = 1.0 if av.d < self.d_oa else 0.0
        else:
            omega = tr.omega
        v = tr.v
        if self.uses_oa and self.guard_decel > 0.0:
            gap = forward_gap(ranges, bearings, obs.turret_radius, obs.max_range,
                              obs.fov, self.guard_width)
            v = min(v, guard_speed(gap, self.guard_stop, self.guard_decel))
            if self.near_speed > 0.0 and av.d < self.c_s:  # inside the safety region
                v = min(v, self.near_speed)
        v, omega = saturate(v, omega, self.limits)
        return Action(v, omega, s_d=s_d, ref=tr.ref, d=av.d, events=tuple(events))


    # --- what a navigator (control/navigator.py) changes; never called in a paper world ---

    @property
    def echo_map(self) -> EchoMap | None:
        """The planner's echo map (odometry frame), None before the first observation."""
        return self._planner.echo_map if self._planner is not None else None

    @property
    def reference_distance(self) -> float:
        """rho of eq. (13): robot to reference point at the last tick, m (0 before)."""
        return self._rho

    def start_leg(self, obs: Observation, echo_map: EchoMap | None = None,
                  lead: float = 0.0) -> None:
        """Begin a leg toward ``obs.goal`` (m, odometry frame) from ``obs.pose``: a straight
        path in a fresh start-goal frame, keeping the echoes of ``echo_map`` (the previous
        leg's) and planning around them at the next tick. The reference point of eq. (13)
        starts ``lead`` m along the leg (at most the steady lag of eqs. (13) and (15), as a
        replan keeps it), else at the robot, where eq. (15) gives v = 0."""
        self._done = False
        self._init(obs)
        assert self._planner is not None and self._tracker is not None
        if lead > 0.0:
            # rho too: a first plan on this leg (echoes ahead) restarts the point at
            # min(rho, lag) on its path, which would be the robot again
            self._rho = min(lead, self._lag)
            self._tracker.reset(self._tracker.path, self._rho)
        if echo_map is not None and len(echo_map):
            self._planner.echo_map = echo_map
            self._planner.pending = "new leg"

    def force_other_side(self, obs: Observation) -> list[dict[str, Any]]:
        """Replan from ``obs.pose`` and drive the side not driven now (a recovery); the
        plan event says why. No plan (nothing blocks the leg) or no side yet: nothing."""
        pl, tr = self._planner, self._tracker
        if pl is None or tr is None or pl.side is None:
            return []
        p = pl._plan(obs.pose[0], obs.pose[1])
        if p is None:
            return []
        other = next(c.side for c in p.candidates if c.side != pl.side)
        p.chosen = other
        path, events = pl._adopt(p, obs.t, "recovery: the other side", [])
        pl.last_plan_t = pl.last_eval_t = obs.t
        tr.reset(path, 0.0)
        self._rho = 0.0
        return events

    def _fighting(self, d: float, omega_oa: float, u_pf: float, dt: float) -> bool:
        """Whether the tangential bound is engaged this tick (a departure, module docstring).

        d: nearest echo, m; omega_oa: eq. (2)'s rate without the bound, u_pf: eq. (15)'s,
        rad/s; dt: time since the last tick, s. The time the two have had opposite signs
        accumulates while an echo is inside d_OA and resets when they agree; once it reaches
        ``oa_tangent_delay`` the bound stays engaged until no echo is inside d_OA.
        """
        if d >= self.d_oa:
            self._fight = 0.0
            return False
        if self._fight >= self.oa_delay or omega_oa * u_pf < 0.0:
            self._fight += dt
        else:
            self._fight = 0.0
        return self._fight >= self.oa_delay


def build(kind: str, params: Any, limits: Limits, start: tuple[float, float],
          goal: tuple[float, float]) -> HybridController:
    """The controller ``kind`` (one of :data:`KINDS`) with the world's ControllerSpec
    ``params``; start and goal (m) are informative, the controller starts from its first
    observation's odometry pose and goal."""
    return HybridController(kind, params, limits, start, goal)


def _factory(kind: str) -> Any:
    def factory(ctx: ControllerContext) -> HybridController:
        return build(kind, ctx.paper, ctx.limits, ctx.start, ctx.goal)

    factory.__name__ = f"{kind.replace('-', '_')}_factory"
    return factory


# the registry's factories (control/registry.py names them by import path)
fused_factory = _factory("fused")
switching_factory = _factory("switching")
oa_only_factory = _factory("oa-only")
pf_only_factory = _factory("pf-only")
