"""No chosen plan runs through a surface the sonar has heard: every plan and replan the
fused controller adopts, carried into the world frame, stays outside the TRUE echo points
heard so far grown by the robot radius (ground truth is used here only to score, never
handed to the controller).

The echo point of a reading is what the sonar reports the range of: the point of the true
outlines nearest the transducer inside the beam's cone, when the reading matches it (within
0.05 m + 3 %); a face seen head-on echoes from its foot, a pole from its near side. The plan
events give the sampled points of each candidate in the odometry frame; at the tick of the
event the run's record gives the true and the odometry pose, whose relative transform puts
the plan where it would lie in the world.

Seen on fig3-hidden-extent before issue 11's fix: the first scan placed the box's head-on
face on the overlap bisector of the two beams that read it (y = 0.54 m, where its foot is
at y = 0), and the first plan ("below", cost 0) was a straight line through the box.

Measured with noise on, in fig3, box, fig6-noisy and several: a plan crossed a heard surface
in 16 of 32 runs (seeds 0-7) and 4 of 32 (seeds 8-15) with the overlap rule and the face rule
alone; in 0 and 2 with the face hypotheses in the first plan and the echo of a beam whose
two neighbours read the same on its axis (control/echomap.py place_echoes). Over seeds 0-31
(128 runs) that was 10 of 128, 4 of them first plans through the box in fig3 (seeds 23, 27,
28) and `box` (28) and 3 in fig6 (18, 24, 25); 7 of 128 with guesses kept from explanation
(EchoMap.add, ``firm``) and the first plan going round the hypotheses of 0.5 s of scans,
both beams' with noise on (the defaults): every first plan is clear; what is left are
replans in `several` (seeds 9, 10, 11, 14, 16, 21) and one in fig6 (23). 4 of 128 with a
guess at each edge of a cone whose two neighbours read shorter (place_echoes), and a cell
holding a guess replaced only from within two cells of it (EchoMap.add): `several` seeds 16,
21 and 27, fig6 seed 23. 3 of 128 with a cell carved only when the carving cone holds its
lateral uncertainty too, up to an overlap echo's (EchoMap.carve): `several` seeds 21 and 30,
fig6 seed 23.
"""

from __future__ import annotations

import math
from functools import cache
from unittest import mock

import numpy as np
import pytest
import shapely
from shapely.geometry import LineString, Point, Polygon

from nomad_pymunk.control.echomap import EchoMap
from nomad_pymunk.sim import Simulation
from nomad_pymunk.worldfile import load, resolve_world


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
    """Which outline points (n, 2) are the echo points of this tick's readings that the
    planner maps (below ``map_range``, m): for each, the outline point nearest the true
    transducer position inside the beam's cone, if its distance matches the reading within
    0.05 m + 3 % (else the echo came from elsewhere)."""
    out = np.zeros(len(outline), dtype=bool)
    for b, r in zip(bearings, rec.ranges, strict=True):
        if not r < map_range:
            continue
        a = rec.theta + b
        tx, ty = rec.x + turret * math.cos(a), rec.y + turret * math.sin(a)
        dx, dy = outline[:, 0] - tx, outline[:, 1] - ty
        off = np.abs((np.arctan2(dy, dx) - a + math.pi) % (2 * math.pi) - math.pi)
        d = np.where(off <= 0.5 * fov, np.hypot(dx, dy), np.inf)
        k = int(np.argmin(d))
        if abs(d[k] - r) <= 0.05 + 0.03 * r:
            out[k] = True
    return out


@cache
def chosen_plans(world: str, noise: bool, seed: int, face_margin: float | None = None,
                 hedge_step: float | None = None, hedge_memory: float | None = None,
                 keep_guesses: bool = True) -> list[tuple]:
    """Every adopted plan of a fused run as (time s, kind, world-frame LineString, the true
    echo points heard so far grown by the robot radius: a shapely geometry, m).
    ``face_margin``, ``hedge_step`` and ``hedge_memory`` override
    ``controller.echo_face_margin``, ``controller.echo_hedge_step`` (m) and
    ``controller.echo_hedge_memory`` (s); ``keep_guesses=False`` lets the echo map explain
    guesses away as before (``EchoMap.add`` without ``firm``)."""
    over = {"sonar.noise": noise, "odometry.noise": noise}
    if face_margin is not None:
        over["controller.echo_face_margin"] = face_margin
    if hedge_step is not None:
        over["controller.echo_hedge_step"] = hedge_step
    if hedge_memory is not None:
        over["controller.echo_hedge_memory"] = hedge_memory
    if not keep_guesses:
        add = EchoMap.add
        with mock.patch.object(EchoMap, "add", lambda self, pts, rng, robot, sig=None,
                               firm=None: add(self, pts, rng, robot, sig)):
            return _chosen_plans(world, seed, over)
    return _chosen_plans(world, seed, over)


def _chosen_plans(world: str, seed: int, over: dict) -> list[tuple]:
    """:func:`chosen_plans` of the world with the overrides ``over``."""
    spec = load(resolve_world(world), over)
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


def _through(plans: list[tuple]) -> list[tuple]:
    """(t, kind, length inside, m) of the plans that cross the heard echo points."""
    return [(t, kind, round(line.intersection(heard).length, 3))
            for t, kind, line, heard in plans if line.intersects(heard)]


# Open: in `several` with noise on, replans made mid-run from the echoes alone can still cut
# a heard surface (seed 21: 0.38 m into the box's grown outline at t = 8.1 s; seed 30 of
# 0-31 too, and fig6 seed 23). Strict: a fix makes it XPASS and the marker must go.
_NOISY_REPLAN = pytest.param("several", True, 21, marks=pytest.mark.xfail(
    strict=True, reason="with noise on a mid-run replan can still cut a heard surface"))


@pytest.mark.parametrize("world, noise, seed", [
    *[(w, False, 0) for w in ("fig3-hidden-extent", "fig6-noisy", "box", "several")],
    *[(w, True, s) for w in ("fig3-hidden-extent", "box", "fig6-noisy", "several")
      for s in (0, 1)], ("fig3-hidden-extent", True, 6), ("box", True, 3),
    ("fig3-hidden-extent", True, 23), ("fig6-noisy", True, 18), ("fig6-noisy", True, 24),
    ("several", True, 10), ("several", True, 11), ("several", True, 14), ("several", True, 16),
    ("several", True, 27), _NOISY_REPLAN])
def test_no_chosen_plan_crosses_a_surface_already_heard(world, noise, seed):
    plans = chosen_plans(world, noise, seed)
    assert plans, "the run made no plan"
    bad = _through(plans)
    assert not bad, f"plans through a heard surface (t, kind, length inside, m): {bad}"


def test_without_the_face_rule_the_first_plan_of_fig3_runs_through_the_box():
    """The check fails on the bug it was written for: with faces never told from points
    (``echo_face_margin`` huge, no face hypotheses: the overlap rule alone), fig3's first
    plan is the straight line "below" through the head-on face."""
    bad = _through(chosen_plans("fig3-hidden-extent", False, 0, face_margin=1e6,
                                hedge_step=0.0))
    assert bad and bad[0][:2] == (0.0, "plan") and bad[0][2] > 0.4, bad


@pytest.mark.parametrize("world, seed", [("fig3-hidden-extent", 1), ("fig6-noisy", None)])
def test_without_the_face_hypotheses_a_first_plan_runs_through_a_face(world, seed):
    """The hypotheses are what keeps these first plans off the face: fig3 with noise on
    (the face and a pole read alike), fig6 with an exact sonar (its face 3.6 deg off a
    beam's axis reads like a pole: 2.638 and 2.650 m)."""
    noise = seed is not None
    bad = _through(chosen_plans(world, noise, seed or 0, hedge_step=0.0))
    assert bad and bad[0][1] == "plan" and bad[0][2] > 0.3, bad


def test_the_check_sees_a_plan_through_a_box():
    """The check itself can fail: a straight line through a box grown by the radius."""
    grown = Polygon([(3.0, -0.25), (5.5, -0.25), (5.5, 0.9), (3.0, 0.9)]).buffer(0.225)
    assert LineString([(0.0, 0.0), (8.0, 0.0)]).intersects(grown)
    assert not LineString([(0.0, -0.5), (8.0, -0.5)]).intersects(grown)  # 0.475 m below


def test_without_the_guesses_kept_a_first_plan_of_fig3_runs_through_the_box():
    """fig3 with noise on, seed 23: beam 0 reads the face's foot (2.769 m), beam 1 0.10 m
    longer, too much for "the same"; beam 1's echo is a guess at its edge toward beam 0.
    Explained away by the foot's echo (as before), it leaves one point, and the first plan
    passes 0.5 m above it, 0.44 m through the box."""
    bad = _through(chosen_plans("fig3-hidden-extent", True, 23, keep_guesses=False))
    assert bad and bad[0][:2] == (0.0, "plan") and bad[0][2] > 0.3, bad


def test_with_this_scans_hypotheses_only_a_first_plan_of_fig6_runs_through_the_face():
    """fig6 with noise on, seed 18: the scan of the first plan reads the face 0.10 m longer
    in beam 15 than in beam 0 (not "the same"), so it gives no hypotheses; those of the
    scans just before it (0.5 s) keep the plan off the face."""
    bad = _through(chosen_plans("fig6-noisy", True, 18, hedge_memory=0.0))
    assert bad and bad[0][1] == "plan" and bad[0][2] > 0.2, bad
