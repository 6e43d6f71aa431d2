"""The Nomad 200: a round synchro-drive body driven the pymunk way.

A kinematic *control body* carries the wheel motion (speed ``v`` along the heading and
steering rate ``omega``); the dynamic robot body follows it through a ``PivotJoint`` and a
``GearJoint`` whose ``max_force`` is the wheels' traction (pymunk's ``examples/tank.py``).
Against a wall the joint force saturates, the wheels slip and the body stops, instead of
passing through. In a synchro drive all wheels steer together: the heading is the steering
angle and the sonar turret turns with it, so the body angle is the heading.

The encoders count what the motors achieved (the rate-limited wheel motion), not the
body's true motion: slip shows up as odometry error, as on the real robot.
"""

from __future__ import annotations

import math

import pymunk
from pymunk._chipmunk_cffi import lib

from ..control.base import Limits, saturate
from ..worldfile import RobotSpec
from .world import ROBOT_CATEGORY, ROBOT_TYPE


class Nomad200:
    """Body, control body and joints of one robot, plus its wheel encoders.

    State (world frame): ``position`` m, ``heading`` rad, wheel speeds ``v_w`` m/s and
    ``omega_w`` rad/s as achieved by the motors, encoder increments ``ds`` m and ``dth``
    rad of the last physics step.
    """

    def __init__(self, space: pymunk.Space, spec: RobotSpec):
        self.spec = spec
        self.limits = Limits(
            max_speed=spec.max_speed,
            max_steer_rate=math.radians(spec.max_steer_rate_deg),
            max_accel=spec.max_accel,
            max_steer_accel=math.radians(spec.max_steer_accel_deg),
            radius=spec.radius,
        )
        r = spec.radius
        self.body = pymunk.Body(spec.mass, pymunk.moment_for_circle(spec.mass, 0.0, r))
        self.body.position = spec.start
        self.body.angle = math.radians(spec.heading_deg)
        self.shape = pymunk.Circle(self.body, r)
        self.shape.friction = 0.3
        self.shape.elasticity = 0.0
        self.shape.collision_type = ROBOT_TYPE
        self.shape.filter = pymunk.ShapeFilter(categories=ROBOT_CATEGORY)

        self.control = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
        self.control.position = spec.start
        self.control.angle = self.body.angle
        pivot = pymunk.PivotJoint(self.control, self.body, (0.0, 0.0), (0.0, 0.0))
        pivot.max_bias = 0.0  # velocity-level only: no position correction
        pivot.max_force = spec.traction  # the wheels slip beyond this force, N
        gear = pymunk.GearJoint(self.control, self.body, 0.0, 1.0)
        gear.max_bias = 0.0
        gear.max_force = spec.traction * r  # slipping torque of the steering, N m
        space.add(self.body, self.shape, self.control, pivot, gear)
        self._cp_body, self._cp_control = self.body._body, self.control._body

        self.v_cmd = 0.0
        self.omega_cmd = 0.0
        self.v_w = 0.0
        self.omega_w = 0.0
        self.ds = 0.0
        self.dth = 0.0

    def command(self, v: float, omega: float) -> None:
        """Set the commanded speed (m/s) and steering rate (rad/s), clipped to the limits."""
        self.v_cmd, self.omega_cmd = saturate(v, omega, self.limits)

    def drive(self, dt: float) -> None:
        """Before a physics step of ``dt`` s: ramp the motors toward the command within the
        acceleration limits, set the control body and count the encoders."""
        # Chipmunk moves bodies with the velocity solved in the previous step, so the motion
        # of the coming step is the wheel motion set the step before: that is what the
        # encoders count now.
        self.ds = self.v_w * dt
        self.dth = self.omega_w * dt
        lim = self.limits
        # max(-dv, min(dv, change)) written out (the builtins' calls are most of the ramp):
        # the same value, as min and max return their first argument on a tie
        dv = lim.max_accel * dt
        change = self.v_cmd - self.v_w
        change = change if change < dv else dv
        self.v_w += change if change > -dv else -dv
        dw = lim.max_steer_accel * dt
        change = self.omega_cmd - self.omega_w
        change = change if change < dw else dw
        self.omega_w += change if change > -dw else -dw
        # Hot path: the C calls behind pymunk's angle/velocity properties, without the
        # property and __setattr__ overhead (10 calls per control tick).
        a = lib.cpBodyGetAngle(self._cp_body)
        lib.cpBodySetVelocity(self._cp_control, (self.v_w * math.cos(a), self.v_w * math.sin(a)))
        lib.cpBodySetAngularVelocity(self._cp_control, self.omega_w)

    @property
    def pose(self) -> tuple[float, float, float]:
        """True pose (x m, y m, heading rad), world frame."""
        p = lib.cpBodyGetPosition(self._cp_body)  # Body.position without its Vec2d
        return p.x, p.y, lib.cpBodyGetAngle(self._cp_body)
