"""The simulation loop: physics at 100 Hz, sense and control at 10 Hz, records out.

One control tick: the sonar ring fires from the true pose and the odometry is read into
an :class:`~nomad_pymunk.control.base.Observation` (no ground truth in it); the controller
returns an Action; the command is held for ``physics_hz / control_hz`` physics steps, each
of which ramps the motors, steps pymunk, integrates the encoders into the odometry and
tracks the true clearance for scoring. A run ends when the controller says it is at the
goal, at the time limit, or when the stuck detector fires.

Randomness: one ``SeedSequence(seed)`` per run, spawned into child streams for the sonar
and the odometry (the controllers are deterministic), so the same world and seed give the
same bytes.
"""

from __future__ import annotations

import math
import signal
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np
from pymunk._chipmunk_cffi import lib

from .. import __version__
from ..control import registry
from ..control.base import Action, Controller, ControllerContext, Observation
from ..worldfile import WorldSpec
from .localizer import Localizer, known_map
from .metrics import CurvatureCost, PathLength
from .odometry import Odometry
from .progress import NoProgress, ProgressWatch
from .records import TickRecord
from .robot import Nomad200
from .rundir import RunWriter
from .sonar import SonarRing
from .world import OBSTACLE_TYPE, ROBOT_TYPE, World


class ControllerError(Exception):
    """A controller returned something the body cannot execute (NaN or inf)."""


END_REASONS = ("goal", "time_limit", "stuck", "looping", "no_route", "interrupted", "error")


class Simulation:
    """One robot in one world, stepped a control tick at a time."""

    def __init__(self, spec: WorldSpec, seed: int = 0,
                 controller: str | Controller | None = None):
        self.spec = spec
        self.seed = int(seed)
        # children by index: adding the localiser's stream left the first two unchanged
        sonar_ss, odom_ss, loc_ss = np.random.SeedSequence(self.seed).spawn(3)
        self.world = World(spec)
        self.robot = Nomad200(self.world.space, spec.robot)
        self.sonar = SonarRing(self.world.space, spec.sonar, spec.robot.radius,
                               np.random.default_rng(sonar_ss), self.world.circles)
        self.odometry = Odometry(spec.odometry, self.robot.pose, np.random.default_rng(odom_ss))
        self.localizer = Localizer(spec, self.robot.pose, self.sonar.bearings, self.sonar.fov,
                                   np.random.default_rng(loc_ss))
        self._spread = math.nan
        self._loc_errors: list[float] = []
        if controller is None or isinstance(controller, str):
            self.controller_name = controller or spec.controller.kind
            self.controller = registry.build(self.controller_name, self.context(),
                                             spec.controller.params)
        else:  # an object of the caller's: reset() (optional) lets one object run many runs
            self.controller, self.controller_name = controller, controller.name
            if callable(getattr(controller, "reset", None)):
                controller.reset()
        self.dt = 1.0 / spec.sim.physics_hz
        self.substeps = max(1, round(spec.sim.physics_hz / spec.sim.control_hz))
        self._ds, self._dth = np.empty(self.substeps), np.empty(self.substeps)  # encoders'
        self.t = 0.0
        self.ticks = 0
        self.collisions = 0
        self.events: list[dict[str, Any]] = []  # drained by the caller each tick
        # A collision is a contact with an obstacle that the body was not touching: its
        # convex pieces (a concave outline's) are one obstacle, so a slide across a seam is
        # not two. The walls of the bounds are each their own.
        self._obstacle_of = {id(sh): k for k, shapes in enumerate(self.world.obstacle_shapes)
                             for sh in shapes}
        self._touching: dict[int, int] = {}  # obstacle -> pieces in contact
        self.world.space.on_collision(ROBOT_TYPE, OBSTACLE_TYPE, begin=self._on_contact,
                                      separate=self._on_separate)
        self.min_clearance = self.world.clearance(*self.robot.pose[:2])
        # the clearance judged against the C_s in force (lowered in doorways), m
        self.min_margin = self.min_clearance - spec.controller.safety_distance
        self.safety_lowered_s = 0.0
        self.path_length = PathLength()
        self.curvature = CurvatureCost()
        self.path_length.add(*spec.robot.start)
        self.curvature.add(*spec.robot.start)
        sim = spec.sim
        self._progress = ProgressWatch(sim.control_hz, sim.stuck_time, sim.stuck_distance,
                                       sim.loop_time, sim.loop_radius, sim.loop_travel)
        self._no_progress: NoProgress | None = None
        self.plans: list[dict[str, Any]] = []
        self.replans = 0
        self.end_reason: str | None = None
        self.error: str | None = None

    def context(self) -> ControllerContext:
        """What a controller of this run is given: the world's controller parameters, the
        body's limits, start and goal, the prior map (mapped obstacles, known walls) and the
        waypoints. Never the unmapped obstacles, never the truth after the start."""
        spec = self.spec
        return ControllerContext(paper=spec.controller, limits=self.robot.limits,
                                 start=spec.robot.start, goal=spec.robot.goal,
                                 known_map=known_map(spec),
                                 waypoints=tuple(spec.robot.waypoints))

    # ------------------------------------------------------------------ the tick

    def observe(self) -> Observation:
        """Fire the sonar from the true pose, read the odometry and localise: the
        observation carries the pose estimate, never the true pose."""
        x, y, th = self.robot.pose
        ranges, fresh = self.sonar.scan(x, y, th)
        pose, self._spread = self.localizer.update(self.odometry.pose, ranges, fresh)
        if self.localizer.mcl is not None:  # scored on the truth, never handed over
            self._loc_errors.append(math.hypot(pose[0] - x, pose[1] - y))
        s, r = self.spec.sonar, self.spec.robot
        return Observation(
            t=self.t, ranges=ranges.copy(), bearings=self.sonar.bearings, fov=self.sonar.fov,
            min_range=s.min_range, max_range=s.max_range, turret_radius=r.radius,
            fresh=fresh.copy(), pose=pose, goal=r.goal,
            goal_tolerance=r.goal_tolerance, range_sigma=s.range_noise if s.noise else 0.0,
            range_quantum=s.quantum if s.noise else 0.0,
        )

    def tick(self) -> TickRecord:
        """Sense, act, and advance physics by one control period; return the record."""
        obs = self.observe()
        return self.advance(obs, self.controller.act(obs))

    def advance(self, obs: Observation, action: Action) -> TickRecord:
        """Execute ``action`` (chosen for ``obs``, this tick's observation) for one control
        period and return the tick's record. ``tick()`` is ``observe()`` then this; a caller
        that chooses actions itself (a Gymnasium environment) calls the two in turn."""
        if not (math.isfinite(action.v) and math.isfinite(action.omega)):
            raise ControllerError(f"controller {self.controller_name!r} returned a non-finite "
                                  f"command v={action.v}, omega={action.omega} at t={self.t:g} s")
        x, y, th = self.robot.pose
        clearance = self.world.clearance(x, y)
        rec = TickRecord(
            self.t, x, y, th, *self.odometry.pose, action.v, action.omega, self.robot.v_w,
            self.robot.omega_w, action.s_d, action.d, clearance, *action.ref,
            ranges=tuple(obs.ranges.tolist()), est_x=obs.pose[0], est_y=obs.pose[1],
            est_theta=obs.pose[2], est_spread=self._spread,
        )
        self._note_events(action)
        self.robot.command(action.v, action.omega)
        c_s = self.spec.controller.safety_distance
        if action.safety_distance < c_s:  # nan compares False: the world's C_s
            self.safety_lowered_s += self.substeps * self.dt
            c_s = action.safety_distance
        self._physics(c_s, x, y, clearance)
        self.ticks += 1
        self.t = self.ticks * self.substeps * self.dt
        if action.done:
            self.end_reason = "goal"
            self.events.append({"type": "goal_reached", "t": self.t,
                                "odom_error_m": self.goal_error(odometry=True)})
        elif any(ev.get("type") == "no_route" for ev in action.events):
            self.end_reason = "no_route"  # the controller's route planner found none
        elif self.t >= self.spec.sim.time_limit - 1e-9:
            self.end_reason = "time_limit"
        elif self._no_progress is not None and not action.recovering:
            self.end_reason = self._no_progress.kind
            self.events.append(self._no_progress.event(self.t))
        return rec

    def _physics(self, c_s: float, x0: float, y0: float, c0: float) -> None:
        """The physics steps of one control period; ``c_s`` is the safety distance in force
        (m), against which each step's true clearance is judged; ``c0`` is the true
        clearance at (``x0``, ``y0``), where the robot began the period (m, world).

        A step's clearance query is skipped when it cannot lower either minimum: the
        obstacles are static, so the clearance is 1-Lipschitz in the position and at
        least ``c0`` less the distance from (x0, y0) (the query within that radius would
        find nothing). The same minima; the go-to-goal corridor run queries at 1 step in
        about 5 (tools/bench.py irsim)."""
        robot, odo, world, dt = self.robot, self.odometry, self.world, self.dt
        step, cp_body, drive, odo_update = world.step, robot._cp_body, robot.drive, odo.update
        within, get_position = world.clearance_within, lib.cpBodyGetPosition
        min_clearance, min_margin = self.min_clearance, self.min_margin
        hypot = math.hypot
        # the rounding of positions and distances grows with the coordinates (m)
        slack = 1e-9 * (1.0 + abs(x0) + abs(y0))
        # the encoder increments, integrated after the steps in one compiled call when the
        # kernels are on (nothing reads the odometry within a control period)
        batch = odo.kernel is not None
        ds, dth = self._ds, self._dth
        for k in range(self.substeps):
            drive(dt)
            step(dt)
            if batch:
                ds[k], dth[k] = robot.ds, robot.dth
            else:
                odo_update(robot.ds, robot.dth)
            p = get_position(cp_body)
            look = min_margin + c_s  # max(min_clearance, min_margin + c_s), m
            look = look if look > min_clearance else min_clearance
            if c0 - hypot(p.x - x0, p.y - y0) > look + slack:
                continue  # nothing within look of p (1-Lipschitz, above)
            c = within(p.x, p.y, look)
            if c < min_clearance:
                min_clearance = c
            if c - c_s < min_margin:
                min_margin = c - c_s
        if batch:
            odo.update_many(ds, dth, self.substeps)
        self.min_clearance, self.min_margin = min_clearance, min_margin
        p = get_position(cp_body)
        self.path_length.add(p.x, p.y)
        self.curvature.add(p.x, p.y)
        self._no_progress = self._progress.add(p.x, p.y, self.path_length.value)

    def _obstacle_key(self, arbiter: Any) -> int:
        """The obstacle of the contact's other shape (its index; a wall: its own id)."""
        other = next(sh for sh in arbiter.shapes if sh.collision_type == OBSTACLE_TYPE)
        return self._obstacle_of.get(id(other), -1 - id(other))

    def _on_contact(self, arbiter: Any, space: Any, data: Any) -> None:
        key = self._obstacle_key(arbiter)
        n = self._touching.get(key, 0)
        self._touching[key] = n + 1
        if n:  # another piece of an obstacle already in contact
            return
        self.collisions += 1
        x, y, _ = self.robot.pose
        self.events.append({"type": "collision", "t": self.t, "x": x, "y": y})

    def _on_separate(self, arbiter: Any, space: Any, data: Any) -> None:
        key = self._obstacle_key(arbiter)
        n = self._touching.get(key, 0) - 1
        if n > 0:
            self._touching[key] = n
        else:
            self._touching.pop(key, None)

    def _note_events(self, action: Action) -> None:
        for ev in action.events:
            ev = {"t": self.t, **ev}
            if ev.get("type") in ("plan", "replan"):
                self.replans += ev["type"] == "replan"
                self.plans.append({
                    "t": ev["t"], "type": ev["type"], "chosen": ev.get("chosen"),
                    "costs": {c.get("side"): c.get("cost") for c in ev.get("candidates", [])},
                })
            self.events.append(ev)

    # ------------------------------------------------------------------ results

    def goal_error(self, odometry: bool = False) -> float:
        """Distance in m from the goal: of the odometry pose, or of the true pose."""
        x, y, _ = self.odometry.pose if odometry else self.robot.pose
        gx, gy = self.spec.robot.goal
        return math.hypot(x - gx, y - gy)

    def summary(self, wall_time_s: float, complete: bool = True) -> dict[str, Any]:
        """summary.json (docs/architecture.md): the run's outcome, scores and every
        parameter in force."""
        spec = self.spec
        reached = self.end_reason == "goal"
        true_error = self.goal_error()
        arrived = reached and true_error <= spec.robot.arrival_tolerance
        # the map's polygons are in params["obstacle"] already (mapped = true), so that the
        # summary alone rebuilds the world (replay, plot); [map] is kept beside it
        params = spec.model_dump(mode="json", exclude={"name", "description", "map"})
        return {
            "world": spec.name,
            "seed": self.seed,
            "controller": self.controller_name,
            "complete": complete,
            "end_reason": self.end_reason,
            "reached_goal": reached,
            "arrived": arrived,
            "time_s": round(self.t, 6),
            "time_to_goal_s": round(self.t, 6) if arrived else None,  # the truth's
            "wall_time_s": round(wall_time_s, 4),
            "min_clearance_m": self.min_clearance,
            "J_s": self.min_clearance**2 if self.min_clearance > 0 else 0.0,  # eq. (5)
            "safety_distance_m": spec.controller.safety_distance,
            "min_safety_margin_m": self.min_margin,
            "safety_lowered_s": round(self.safety_lowered_s, 6),
            "collisions": self.collisions,
            "replans": self.replans,
            "plans": self.plans,
            "path_length_m": self.path_length.value,
            "curvature_cost": self.curvature.value,
            "final_goal_error_true_m": true_error,
            "final_goal_error_odom_m": self.goal_error(odometry=True),
            "odometry_distance_m": self.odometry.distance,
            "odometry_turned_rad": self.odometry.turned,
            "map": spec.map.model_dump(mode="json") if spec.map is not None else None,
            "localization": self.localizer.kind,
            **localization_errors(self._loc_errors),
            "error": self.error,
            "params": params,
            "version": __version__,
        }

    def run(self, out_dir: str | Path | None = None,
            on_record: Callable[[TickRecord, list[dict[str, Any]]], None] | None = None
            ) -> dict[str, Any]:
        """Run to the end; stream to ``out_dir`` if given; return the summary.

        ``on_record(record, events)`` is called every tick with the tick's events (the
        list is reused: copy what you keep), e.g. to draw frames live.

        Ctrl-C ends the run early: what is there is written and the summary says
        ``"complete": false``.
        """
        writer = RunWriter(out_dir, self.spec.sonar.count) if out_dir is not None else None
        t0 = time.perf_counter()
        complete = True
        try:
            with _ctrl_c_between_ticks() as stop:
                while self.end_reason is None and not stop:
                    rec = self.tick()
                    if writer is not None:
                        writer.tick(rec)
                        for ev in self.events:
                            writer.event(ev)
                    if on_record is not None:
                        on_record(rec, self.events)
                    self.events.clear()
            # a deferred Ctrl-C ends the run the way an immediate one does, unless the tick
            # it came in ended the run anyway (it stays a goal, a time limit, ...)
            if stop and self.end_reason is None:
                raise KeyboardInterrupt
        except KeyboardInterrupt:
            self.end_reason, complete = "interrupted", False
        except ControllerError as e:  # a controller bug ends the run, said so, files whole
            self.end_reason, complete = "error", False
            self.error = str(e)
            self.events.append({"type": "error", "t": self.t, "message": self.error})
            if writer is not None:
                for ev in self.events:
                    writer.event(ev)
            self.events.clear()
        except BaseException as e:  # files whole and saying why, then the error goes on up
            self.end_reason, complete = "error", False
            self.error = f"{type(e).__name__}: {e}"
            if writer is not None:
                writer.event({"type": "error", "t": self.t, "message": self.error})
                writer.finish(self.summary(time.perf_counter() - t0, complete))
            raise
        summary = self.summary(time.perf_counter() - t0, complete)
        if writer is not None:
            writer.event({"type": "end", "t": self.t, "reason": self.end_reason})
            writer.finish(summary)
        return summary


def localization_errors(errors: list[float]) -> dict[str, float]:
    """Median, 95th percentile and maximum of the per-tick position error of the pose
    estimate against the truth, m (empty without Monte Carlo localisation)."""
    if not errors:
        return {}
    e = np.asarray(errors)
    return {"localization_error_median_m": float(np.median(e)),
            "localization_error_p95_m": float(np.percentile(e, 95)),
            "localization_error_max_m": float(e.max())}


@contextmanager
def _ctrl_c_between_ticks() -> Iterator[list[bool]]:
    """While the block runs, Ctrl-C (SIGINT) appends to the yielded list instead of raising,
    so that a run stops between whole ticks: the trajectory then has a row for every tick
    the summary counts (an interrupt inside a tick left them one apart). Only where Python's
    own handler is in place, in the main thread: a handler someone else set (a sweep worker
    ignores Ctrl-C) is left alone, and elsewhere Ctrl-C raises as before."""
    stop: list[bool] = []
    if (threading.current_thread() is not threading.main_thread()
            or signal.getsignal(signal.SIGINT) is not signal.default_int_handler):
        yield stop
        return
    previous = signal.signal(signal.SIGINT, lambda signum, frame: stop.append(True))
    try:
        yield stop
    finally:
        signal.signal(signal.SIGINT, previous)


def run_world(spec: WorldSpec, seed: int = 0, controller: str | None = None,
              out_dir: str | Path | None = None) -> dict[str, Any]:
    """Run one world to its end and return the summary (see :meth:`Simulation.summary`)."""
    return Simulation(spec, seed, controller).run(out_dir)
