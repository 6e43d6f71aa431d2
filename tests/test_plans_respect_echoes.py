"""No chosen plan runs through an obstacle: every plan and replan the fused controller
adopts, carried into the world frame, stays outside the TRUE obstacles grown by the robot
radius (ground truth is used here only to score, never handed to the controller).

The plan events give the sampled points of each candidate in the odometry frame; at the
tick of the event the run's record gives the true and the odometry pose, whose relative
transform puts the plan where it would lie in the world. Seen on fig3-hidden-extent: the
first scan placed the box's head-on face on the overlap bisector of the two beams that read
it (y = 0.54 and 0.64 m instead of the face's foot at y = 0), and the first plan ("below",
cost 0) was a straight line through the box.
"""

from __future__ import annotations

import math
from functools import cache

import numpy as np
import pytest
import shapely
from shapely.geometry import LineString, Point, Polygon

from nomad_pymunk.sim import Simulation
from nomad_pymunk.worldfile import load, resolve_world

CASES = ([("fig3-hidden-extent", False, 0), ("fig6-noisy", False, 0), ("several", False, 0)]
         + [(w, True, s) for w in ("fig6-noisy", "several") for s in (0, 1)])


def _to_world(odom: tuple[float, float, float], true: tuple[float, float, float],
              pts: list[list[float]]) -> list[tuple[float, float]]:
    """Odometry-frame points -> the world frame, by the transform taking the odometry pose
    ``odom`` to the true pose ``true`` (both (x, y, theta): m, rad)."""
    dth = true[2] - odom[2]
    c, s = math.cos(dth), math.sin(dth)
    out = []
    for px, py in pts:
        dx, dy = px - odom[0], py - odom[1]
        out.append((true[0] + c * dx - s * dy, true[1] + s * dx + c * dy))
    return out


def _outline_samples(spec, step: float = 0.02) -> np.ndarray:
    """Points every ``step`` m along the true outlines of the obstacles (world frame), (n, 2)."""
    pts = []
    for ob in spec.obstacle:
        if ob.circle is not None:
            ring = Point(*ob.circle.center).buffer(ob.circle.radius, quad_segs=64).exterior
        else:
            ring = Polygon(ob.polygon).exterior
        pts.extend(ring.segmentize(step).coords)
    return np.array(pts)


def _heard(outline: np.ndarray, rec, bearings: np.ndarray, fov: float, turret: float,
           map_range: float) -> np.ndarray:
    """Which outline points (n, 2) a reading of this tick echoed from: inside the beam's cone
    from the true transducer position at the reading's range (within 0.05 m + 3 %), for the
    readings the planner maps (below ``map_range``, m): the surface the sonar has seen."""
    out = np.zeros(len(outline), dtype=bool)
    for b, r in zip(bearings, rec.ranges, strict=True):
        if not r < map_range:
            continue
        a = rec.theta + b
        tx, ty = rec.x + turret * math.cos(a), rec.y + turret * math.sin(a)
        dx, dy = outline[:, 0] - tx, outline[:, 1] - ty
        off = np.abs((np.arctan2(dy, dx) - a + math.pi) % (2 * math.pi) - math.pi)
        out |= (off <= 0.5 * fov) & (np.abs(np.hypot(dx, dy) - r) <= 0.05 + 0.03 * r)
    return out


@cache
def chosen_plans(world: str, noise: bool, seed: int) -> list[tuple]:
    """Every adopted plan of a fused run as (time s, kind, world-frame LineString, the true
    surface heard so far grown by the robot radius: a shapely geometry, m)."""
    spec = load(resolve_world(world), {"sonar.noise": noise, "odometry.noise": noise})
    sim = Simulation(spec, seed, "fused")
    outline = _outline_samples(spec)
    seen = np.zeros(len(outline), dtype=bool)
    map_range = spec.controller.map_range
    plans: list[tuple] = []

    def on_record(rec, events):
        seen[:] |= _heard(outline, rec, sim.sonar.bearings, sim.sonar.fov, spec.robot.radius,
                          map_range)
        for ev in events:
            if ev.get("type") not in ("plan", "replan"):
                continue
            cand = next(c for c in ev["candidates"] if c["side"] == ev["chosen"])
            pts = _to_world((rec.odom_x, rec.odom_y, rec.odom_theta),
                            (rec.x, rec.y, rec.theta), cand["points"])
            heard = shapely.MultiPoint(outline[seen]).buffer(spec.robot.radius, quad_segs=16)
            plans.append((ev["t"], ev["type"], LineString(pts), heard))

    sim.run(on_record=on_record)
    return plans


# Known bug, not fixed yet: head-on faces are placed on the overlap bisector of the two beams
# that read them (control/echomap.py place_echoes), and a face read by one beam keeps only a
# point with its lateral uncertainty, which the planner does not keep C_s from. Strict: a
# fix makes this XPASS and the marker must go.
#
# Measured on 2026-12-20 with a flat-face inference in place_echoes (the nearer of two beams
# that read "the same" echo is put at the foot of the face that explains the farther one's
# reading at its cone edge, solved with the transducers' real positions; fig3's 2.775 and
# 2.815 m give a foot 0.15 deg off the axis, i.e. the face's real foot): fig3 passes this
# test (4 plans, none through the box). But a single scan cannot tell a face from a pole
# in the overlap under range noise (two readings of one point differ by up to 6 mm from the
# transducers' offset, by ~4 cm from 1 % noise and the 1 in quantum), so with a margin of 0
# a noisy pole's echoes spread and the Fig. 2b side choice flips (seed 2), and with a margin
# of 3 cm fig6's face (readings 2.638 / 2.650 m) is still taken for a point; and eight
# calibrated paper claims moved (fig3 replan reasons, switching-vs-fused on fig3 and fig6,
# the ideal-steering fig6 run). The `several` cases also fail for another reason: a plan
# around the nearest obstacle runs through a farther one already heard (one side is chosen
# per obstacle greedily, issue 13 item 2).
@pytest.mark.xfail(strict=True, reason="plans cross heard faces: echo placement, see module")
@pytest.mark.parametrize("world, noise, seed", CASES)
def test_no_chosen_plan_crosses_a_surface_already_heard(world, noise, seed):
    plans = chosen_plans(world, noise, seed)
    assert plans, "the run made no plan"
    bad = [(t, kind, round(line.intersection(heard).length, 3))
           for t, kind, line, heard in plans if line.intersects(heard)]
    assert not bad, f"plans through a heard surface (t, kind, length inside, m): {bad}"


def test_the_check_sees_a_plan_through_a_box():
    """The check itself can fail: a straight line through a box grown by the radius."""
    grown = Polygon([(3.0, -0.25), (5.5, -0.25), (5.5, 0.9), (3.0, 0.9)]).buffer(0.225)
    assert LineString([(0.0, 0.0), (8.0, 0.0)]).intersects(grown)
    assert not LineString([(0.0, -0.5), (8.0, -0.5)]).intersects(grown)  # 0.475 m below
