"""The Nomad 200 body in the pymunk world, against geometry computed by hand."""

from __future__ import annotations

import math

import pytest
from helpers import Scripted, box, circle, world

from nomad_pymunk.sim import Simulation


def drive(spec, v, omega=0.0, seconds=8.0):
    sim = Simulation(spec, 0, Scripted(v, omega))
    worst = math.inf
    while sim.t < seconds:
        sim.tick()
        worst = min(worst, sim.world.clearance(*sim.robot.pose[:2]))
    return sim, worst


@pytest.mark.parametrize("speed", [0.2, 0.508])
def test_robot_driven_at_wall_stops_at_it(speed):
    # Wall face at x = 2.0; the robot centre must stop one radius (0.225 m) before it.
    sim, worst = drive(world([box(2.0, -2.0, 2.2, 2.0)]), speed, seconds=3.0 + 2.0 / speed)
    x, y, _ = sim.robot.pose
    assert x == pytest.approx(2.0 - 0.225, abs=0.003)
    assert abs(y) < 1e-6
    assert sim.min_clearance > 0.0 and worst > 0.0  # never inside the wall
    assert sim.collisions == 1


def test_pushing_a_wall_slips_the_wheels_into_odometry_error():
    sim, _ = drive(world([box(2.0, -2.0, 2.2, 2.0)]), 0.5, seconds=10.0)
    # The encoders counted the wheels turning for ~10 s, the body stopped at 1.775 m.
    assert sim.odometry.x > 4.0
    assert sim.robot.pose[0] < 1.78


def test_thin_wall_is_not_tunnelled_at_full_speed():
    sim, worst = drive(world([box(1.5, -1.0, 1.51, 1.0)]), 0.508)
    assert sim.robot.pose[0] < 1.5 - 0.2
    assert worst > 0.0


def test_speed_and_acceleration_limits():
    spec = world()
    sim = Simulation(spec, 0, Scripted(5.0, 0.0))
    sim.tick()  # 0.1 s at 0.762 m/s^2 from rest
    assert sim.robot.v_w == pytest.approx(0.0762, abs=1e-9)
    while sim.t < 3.0:
        sim.tick()
    assert sim.robot.v_w == pytest.approx(0.508)  # Player's Nomad driver figure
    assert sim.robot.body.velocity.length == pytest.approx(0.508, rel=1e-6)


def test_steering_rate_limit_turns_the_heading_and_turret():
    sim = Simulation(world(), 0, Scripted(0.0, 10.0))
    while sim.t < 4.0 - 1e-9:
        sim.tick()
    # 30 deg/s^2 ramp to 45 deg/s takes 1.5 s (33.75 deg), then 2.5 s at 45 deg/s; the
    # discrete integration may trail by one 10 ms step (0.45 deg).
    expected = math.radians(0.5 * 30.0 * 1.5**2 + 45.0 * 2.5)
    assert sim.robot.pose[2] == pytest.approx(expected, abs=math.radians(0.5))
    assert sim.odometry.theta == pytest.approx(sim.robot.pose[2], abs=1e-12)


def test_circle_robot_rounds_a_pole_it_is_pushed_along():
    # Aimed 0.1 m off a pole's centre: the contact deflects the robot sideways.
    sim, worst = drive(world([circle(1.5, 0.1, 0.05)]), 0.3, seconds=10.0)
    assert worst > -0.002
    assert sim.collisions >= 1


def test_one_contact_with_a_concave_obstacle_is_one_collision():
    """Driving into the inner corner of an L-shaped obstacle (two convex pieces in the
    physics) is one collision: the body touches both pieces of the one obstacle. Each
    piece's contact counted as one, so it was two; two separate boxes in the same two
    places are still two."""
    from nomad_pymunk.sim import Simulation

    ell = [(1.5, 0.3), (2.7, 0.3), (2.7, -1.5), (3.0, -1.5), (3.0, 0.6), (1.5, 0.6)]
    robot = {"start": [1.5, -0.9], "goal": [9.0, 3.0], "heading_deg": 45.0}
    sim = Simulation(world([{"polygon": ell}], robot=robot, sim={"time_limit": 8.0}), 0,
                     Scripted(0.3))
    pieces = set(sim.world.obstacle_shapes[0])
    assert len(pieces) >= 2
    s = sim.run()
    touched = {q.shape for q in sim.world.space.shape_query(sim.robot.shape)} & pieces
    assert len(touched) >= 2  # wedged in the corner, against pieces of both arms
    assert s["collisions"] == 1
    apart = [box(1.5, 0.3, 2.7, 0.6), box(2.7, -1.5, 3.0, 0.6)]
    s = Simulation(world(apart, robot=robot, sim={"time_limit": 8.0}), 0, Scripted(0.3)).run()
    assert s["collisions"] == 2
