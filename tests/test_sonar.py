"""The sonar ring against hand-computed geometry."""

from __future__ import annotations

import math

import numpy as np
import pytest
from helpers import box, circle, world

from nomad_pymunk.sim import Simulation

R = 0.225  # turret radius, m


def scan(spec, heading_deg=0.0):
    spec = spec.model_copy(update={"robot": spec.robot.model_copy(
        update={"heading_deg": heading_deg})})
    sim = Simulation(spec, 0, "go-to-goal")
    return sim.observe()


def test_box_ranges_match_geometry():
    # Box face at x = 2 in front, face y = 1.5 to the left.
    obs = scan(world([box(2.0, -0.5, 3.0, 0.5), box(-1.0, 1.5, 1.0, 2.0)]))
    assert obs.ranges[0] == pytest.approx(2.0 - R, abs=0.01)
    assert obs.ranges[4] == pytest.approx(1.5 - R, abs=0.01)  # beam 4 at +90 deg
    # Beam 1 (22.5 deg): nearest echo in its cone [7.5, 37.5] deg from the transducer is
    # along the 7.5 deg edge to the face x = 2 (the face spans y in [-0.5, 0.5]).
    mx = R * math.cos(math.radians(22.5))
    assert obs.ranges[1] == pytest.approx((2.0 - mx) / math.cos(math.radians(7.5)), abs=0.01)
    assert obs.ranges[8] == 6.5  # nothing behind


@pytest.mark.parametrize("gap", [0.0005, 0.03, 0.049, 0.06, 0.1])
def test_a_transducer_touching_a_wall_reads_the_blanking_range(gap):
    # Closer than the blanking distance reads min_range, even inside the sub-rays'
    # sweep radius (5 cm), where a thick ray query from inside finds nothing.
    obs = scan(world([box(R + gap, -1.0, R + gap + 0.3, 1.0)]))
    assert obs.ranges[0] == 0.15


def test_max_range_past_6_5_m():
    near = scan(world([box(6.5, -1.0, 7.0, 1.0)]))  # face 6.5 - 0.225 = 6.275 m away
    far = scan(world([box(6.8, -1.0, 7.5, 1.0)]))  # face 6.575 m away: beyond the sonar
    assert near.ranges[0] == pytest.approx(6.275, abs=0.01)
    assert far.ranges[0] == 6.5


def test_heading_turns_the_turret():
    obs = scan(world([box(-1.0, 1.5, 1.0, 2.0)]), heading_deg=90.0)
    assert obs.ranges[0] == pytest.approx(1.5 - R, abs=0.01)  # beam 0 now points up


def test_concave_u_is_seen_concave():
    # A U open toward the robot: bottom at x = 3, arms from x = 1.5 at y = +-0.6.
    # The arms are wide enough (y = +-1) that the whole cone reaches the bottom.
    u = {"polygon": [[1.5, 1.1], [3.2, 1.1], [3.2, -1.1], [1.5, -1.1], [1.5, -1.0],
                     [3.0, -1.0], [3.0, 1.0], [1.5, 1.0]]}
    obs = scan(world([u]))
    # The rays go into the mouth (convex hull front would be at x = 1.5).
    assert obs.ranges[0] == pytest.approx(3.0 - R, abs=0.01)


@pytest.mark.parametrize("offset_deg", [-14.0, -8.0, -3.0, 0.0, 5.0, 11.0, 14.0])
def test_thin_pole_seen_anywhere_in_the_cone(offset_deg):
    # A 5 cm pole 1 m from the transducer at any bearing inside beam 0's +-15 deg cone.
    a = math.radians(offset_deg)
    px, py = R + 1.0 * math.cos(a), 1.0 * math.sin(a)
    obs = scan(world([circle(px, py, 0.025)]))
    assert obs.ranges[0] == pytest.approx(1.0 - 0.025, abs=0.01)


@pytest.mark.parametrize("offset_deg", [-13.0, -6.0, 0.0, 4.0, 12.0])
def test_pole_is_not_lost_to_the_specular_rule(offset_deg):
    # With noise on, a sub-ray grazing a pole still hears it: a cylinder always has a
    # normal-incidence point toward the transducer. Ranges vary by ~1% and whole inches.
    a = math.radians(offset_deg)
    spec = world([circle(R + 1.2 * math.cos(a), 1.2 * math.sin(a), 0.025)], noise=True,
                 sonar={"dropout": 0.0})
    sim = Simulation(spec, 0, "go-to-goal")
    reads = [sim.observe().ranges[0] for _ in range(20)]
    assert max(reads) < 1.3 and min(reads) > 1.1


@pytest.mark.parametrize("rng, offset_deg", [(2.0, 11.0), (3.0, -6.0), (4.5, 3.5),
                                             (6.0, -12.0)])
def test_thin_pole_between_sub_rays_is_seen_at_every_range(rng, offset_deg):
    # Beyond 1.15 m the sub-rays' corridors leave gaps for a 5 cm pole (at 3 m they are
    # 0.39 m apart); the cone geometry still finds it at its true range.
    a = math.radians(offset_deg)
    obs = scan(world([circle(R + rng * math.cos(a), rng * math.sin(a), 0.025)]))
    assert obs.ranges[0] == pytest.approx(rng - 0.025, abs=1e-6)


def test_a_pole_behind_a_wall_is_not_heard():
    wall = box(2.0, -1.0, 2.1, 1.0)
    obs = scan(world([wall, circle(R + 3.0, 0.12, 0.025)]))
    assert obs.ranges[0] == pytest.approx(2.0 - R, abs=0.01)


def test_pole_outside_the_cone_is_not_seen_by_that_beam():
    a = math.radians(-30.0)  # 30 deg off beam 0's axis, 15 deg outside its cone
    obs = scan(world([circle(R + 1.0 * math.cos(a), math.sin(a), 0.025)]))
    assert obs.ranges[0] == 6.5


def test_specular_wall_reads_max_range_with_noise_on_only():
    # A wall face at 30 deg to the beam axis: every sub-ray meets it 45..75 deg from its
    # normal, beyond the 22.5 deg specular limit.
    # The face is the line y = tan(30 deg) (x - 2); the strip lies below it, its ends
    # outside beam 0's cone.
    t, n = math.tan(math.radians(30.0)), (0.05, -0.0866)
    a, b = (-1.0, -3.0 * t), (6.0, 4.0 * t)
    wall = {"polygon": [list(a), list(b), [b[0] + n[0], b[1] + n[1]],
                        [a[0] + n[0], a[1] + n[1]]]}
    quiet = scan(world([wall], noise=False))
    assert quiet.ranges[0] < 3.0
    spec = world([wall], noise=True, sonar={"dropout": 0.0})
    assert scan(spec).ranges[0] == 6.5


def test_noise_perturbs_and_quantises_ranges():
    spec = world([box(2.0, -3.0, 3.0, 3.0)], noise=True, sonar={"dropout": 0.0})
    sims = [Simulation(spec, seed, "go-to-goal").observe().ranges[0] for seed in range(30)]
    arr = np.array(sims)
    assert np.allclose(arr / 0.0254, np.round(arr / 0.0254))  # whole inches
    assert 0.005 < arr.std() < 0.05  # about 1% of 1.775 m
    assert abs(arr.mean() - 1.775) < 0.02


def test_dropouts_read_max_range_at_the_set_rate():
    spec = world([box(2.0, -3.0, 3.0, 3.0)], noise=True, sonar={"dropout": 0.3})
    sim = Simulation(spec, 1, "go-to-goal")
    front = [sim.observe().ranges[0] for _ in range(400)]
    share = np.mean(np.array(front) == 6.5)
    assert 0.22 < share < 0.38


def test_sequential_firing_fires_groups_in_turn():
    spec = world([box(2.0, -3.0, 3.0, 3.0)], sonar={"firing": "sequential"})
    sim = Simulation(spec, 0, "go-to-goal")
    masks = [sim.observe().fresh.copy() for _ in range(4)]
    assert all(m.sum() == 4 for m in masks)
    assert np.logical_or.reduce(masks).all()


def test_ranges_as_ros_messages():
    spec = world([box(2.0, -0.5, 3.0, 0.5)])
    sim = Simulation(spec, 0, "go-to-goal")
    sim.observe()
    msgs = sim.sonar.readings()
    assert len(msgs) == 16
    assert msgs[4].bearing == pytest.approx(math.pi / 2)
    assert msgs[0].field_of_view == pytest.approx(math.radians(30))
    assert (msgs[0].min_range, msgs[0].max_range) == (0.15, 6.5)
    assert msgs[0].range == pytest.approx(1.775, abs=0.01)
