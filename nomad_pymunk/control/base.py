"""What a controller sees and what it returns: the honest interface.

``Observation`` holds only what the Nomad 200 itself knows: its 16 sonar ranges with
their bearings, its odometry pose, the goal and the clock. There is no true pose and no
obstacle list in it, by type.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np


@dataclass(frozen=True, slots=True)
class Observation:
    """One sense step, all in the odometry frame.

    t: time since start, s.
    ranges: (n,) sonar ranges, m, from the turret rim (add ``turret_radius`` for the
        distance from the robot centre); a beam with no echo reads ``max_range``.
    bearings: (n,) beam axes relative to the heading, rad (the turret turns with it).
    fov: full cone angle of one beam, rad.
    min_range, max_range: the sonar's limits, m.
    turret_radius: radius of the ring the transducers sit on, m.
    fresh: (n,) bool, True for beams fired in this scan (all with simultaneous firing).
    pose: odometry pose (x m, y m, theta rad).
    goal: goal point in the odometry frame, m (odometry starts at the known start pose).
    goal_tolerance: m.
    range_sigma: the sonar's range noise as its datasheet gives it, a fraction of the range
        (1 sigma), and range_quantum its range resolution, m: both 0 for an exact sonar.
        A property of the sensor, like fov and max_range, not of the world.
    """

    t: float
    ranges: np.ndarray
    bearings: np.ndarray
    fov: float
    min_range: float
    max_range: float
    turret_radius: float
    fresh: np.ndarray
    pose: tuple[float, float, float]
    goal: tuple[float, float]
    goal_tolerance: float
    range_sigma: float = 0.0
    range_quantum: float = 0.0


@dataclass(frozen=True, slots=True)
class Limits:
    """The body's command limits the controller must respect."""

    max_speed: float  # m/s
    max_steer_rate: float  # rad/s
    max_accel: float  # m/s^2
    max_steer_accel: float  # rad/s^2
    radius: float  # m


@dataclass(frozen=True, slots=True)
class Action:
    """A command and what the controller wants logged with it.

    v: translational speed, m/s; omega: steering rate, rad/s.
    s_d: the smooth step s(d) of eq. (4) in force (nan if not used).
    ref: reference point (x, y) in the odometry frame, m (nan if none).
    d: distance from the robot centre to the nearest echo, m (inf if none).
    done: the controller believes it is at the goal.
    events: plan/replan/detection events, plain JSON-able dicts with a "type" key.
    safety_distance: the safety distance C_s the controller keeps now, m (nan: the world's
        ``controller.safety_distance``); lowered in a doorway, the clearance metrics judge
        each instant against it.
    recovering: the controller is recovering from no progress and has recoveries left
        (the navigator's): the simulator's stuck or looping verdict waits until it is
        False, so a run ends that way only after the recoveries are spent (the time limit
        still ends it).
    """

    v: float
    omega: float
    s_d: float = math.nan
    ref: tuple[float, float] = (math.nan, math.nan)
    d: float = math.inf
    done: bool = False
    events: tuple[dict[str, Any], ...] = field(default=())
    safety_distance: float = math.nan
    recovering: bool = False


class Controller(Protocol):
    """The protocol every controller follows.

    ``act`` is called once per control tick (10 Hz by default) with that tick's
    observation and returns the command to hold until the next tick. A controller keeps
    whatever state it needs between calls; a new run builds a new controller.
    """

    name: str

    def act(self, obs: Observation) -> Action:
        """Return the command for this sense step."""
        ...


@dataclass(frozen=True, slots=True)
class ControllerContext:
    """Everything a controller factory is given to build a controller for one run.

    paper: the world's ``[controller]`` table (the paper's parameters, m, rad, s), an
        object with attributes (a ``ControllerSpec``).
    params: the ``[controller.params]`` table for a custom controller: the class's own
        ``Params`` model instance when it defines one, else a plain dict.
    limits: the body's command limits.
    start, goal: start and goal in the odometry frame, m (the odometry starts at the
        known start pose, so at t = 0 this is the world frame).
    known_map: polygons the robot is given as prior knowledge (the world's mapped
        obstacles and, when anything is mapped, the bounds walls), each a tuple of (x, y)
        vertices in m; empty when nothing is mapped.
    waypoints: intermediate goals the world gives (``robot.waypoints``), m, in order.
    """

    paper: Any
    limits: Limits
    start: tuple[float, float]
    goal: tuple[float, float]
    params: Any = None
    known_map: tuple[tuple[tuple[float, float], ...], ...] = ()
    waypoints: tuple[tuple[float, float], ...] = ()


def saturate(v: float, omega: float, limits: Limits) -> tuple[float, float]:
    """Clip a command to the body's speed and steering-rate limits."""
    v = max(-limits.max_speed, min(limits.max_speed, v))
    omega = max(-limits.max_steer_rate, min(limits.max_steer_rate, omega))
    return v, omega
