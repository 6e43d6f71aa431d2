"""Failure modes of the navigator seen on the generated office family (issue 13), each on a
small hand-made world: the route's preferred clearance, the pass radius at a door that
lowers nothing, and the pose-error slack of the explained-echo test."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import shapely
from helpers import box, world

from nomad_pymunk.control.base import Observation
from nomad_pymunk.control.navigator import Navigator, polyline_length
from nomad_pymunk.sim import Simulation


def _first_route(spec) -> tuple[Navigator, dict]:
    sim = Simulation(spec, 0)
    sim.tick()
    nav = sim.controller
    assert isinstance(nav, Navigator)
    return nav, next(e for e in sim.events if e["type"] == "route")


def _at(points: list[list[float]], s: float) -> tuple[float, float]:
    """The point at arc length s (m) of the polyline."""
    for a, b in zip(points[:-1], points[1:], strict=True):
        d = math.dist(a, b)
        if s <= d:
            u = s / d
            return a[0] + u * (b[0] - a[0]), a[1] + u * (b[1] - a[1])
        s -= d
    return tuple(points[-1])


def test_route_keeps_to_the_middle_of_a_corridor_narrower_than_2_d_oa():
    """C_s 0.3 m (as in the office worlds), d_OA 1 m, a 2.2 m corridor: a route preferring
    only C_s ran 0.31 m from a wall, inside the avoidance's reach all the way; after a door
    the robot could not turn along it (office 8: stuck for 50 s on every seed)."""
    spec = world([dict(box(9.5, 2.0, 9.9, 2.2), mapped=True)], robot={
        "start": [0.8, 0.5], "goal": [9.2, 0.5]}, controller={"safety_distance": 0.3},
        bounds={"min": [0.0, 0.0], "max": [10.0, 2.2]})
    nav, route = _first_route(spec)
    pts = route["waypoints"]
    mid = _at(pts, 0.5 * polyline_length([tuple(p) for p in pts]))
    assert mid[1] > 0.9, route["waypoints"]  # the middle is y = 1.1; hugging: y = 0.5
    assert nav.map is not None and nav.map.preferred_clearance == 1.0


def test_door_that_lowers_nothing_is_entered_on_its_axis():
    """A 0.95 m door with C_s 0.3 m lowers neither C_s nor the speed, yet leaves the body
    only 0.25 m a side: passing the waypoint before it at the 0.5 m pass radius, the robot
    entered the door 0.28 m off its axis and hit the jamb (office 5 seed 0). Near a narrow
    leg a waypoint is passed within half the lateral slack (0.15 m at least)."""
    walls = [dict(box(3.95, -3.0, 4.05, 0.525), mapped=True),
             dict(box(3.95, 1.475, 4.05, 3.0), mapped=True)]
    spec = world(walls, robot={"start": [1.0, 1.0], "goal": [7.0, 1.0]},
                 controller={"safety_distance": 0.3},
                 bounds={"min": [0.0, -3.0], "max": [8.0, 3.0]})
    nav, _ = _first_route(spec)
    k = next(i for i, leg in enumerate(nav.legs[:-1]) if nav.legs[i + 1].narrow
             and not nav.legs[i].narrow)
    door = nav.legs[k + 1]
    assert not door.passage and door.width < 1.0  # nothing lowered: not a 'passage'
    nav.leg = k
    end = nav.legs[k].end
    start = nav.route[0] if k == 0 else nav.legs[k - 1].end
    ux, uy = end[0] - start[0], end[1] - start[1]
    n = math.hypot(ux, uy)
    short = (end[0] - 0.3 * ux / n, end[1] - 0.3 * uy / n)  # on the axis, 0.3 m short
    assert not nav._passed(short)
    near = (end[0] - 0.1 * ux / n, end[1] - 0.1 * uy / n)
    assert nav._passed(near)


def test_jamb_heard_with_a_pose_error_is_explained_by_the_map():
    """A jamb corner 0.26 m beside the cone's edge at 1.2 m (what a 0.12 rad heading error
    does to a jamb on the cone's edge): explained by the map, so the inner planner does not
    plan around a ghost on a door's axis (office 9 seed 0 drove into the other jamb). An
    echo 0.78 m from every mapped surface stays unmapped."""
    jambs = [dict(box(3.2, 2.52, 3.35, 5.0), mapped=True),
             dict(box(3.2, 0.0, 3.35, 1.2), mapped=True)]  # a 1.32 m door ahead
    spec = world(jambs, robot={"start": [2.0, 2.0], "goal": [5.0, 2.0]},
                 bounds={"min": [0.0, 0.0], "max": [6.0, 5.0]})
    nav, _ = _first_route(spec)
    n = 16
    ranges = np.full(n, 6.5)
    ranges[0] = 1.2 - 0.225  # ahead: the cone's +12.5 deg edge passes 0.26 m from the corner
    ranges[8] = 1.0  # behind: 0.78 m from the bounds wall at x = 0
    obs = Observation(0.0, ranges, np.arange(n) * 2 * math.pi / n, math.radians(25.0), 0.15,
                      6.5, 0.225, np.ones(n, bool), (2.0, 2.0, 0.0), (5.0, 2.0), 0.1)
    assert nav.legs[nav.leg].mapped or nav.legs[nav.leg + 1].mapped
    seen = nav._hide_mapped(obs)
    assert not seen.fresh[0]
    assert seen.fresh[8]
    # in the open (no door on the floor plan ahead) the test keeps its 0.2 m: furniture
    # near a wall stays visible to the planner
    nav.legs = [dataclasses.replace(leg, mapped=False) for leg in nav.legs]
    assert nav._hide_mapped(obs).fresh[0]


def test_reroute_keeps_c_s_from_blocked_echoes_where_a_wider_way_exists():
    """Blocked regions (unmapped echoes) leave a 0.9 m gap, wide enough for the route's
    inflation (2 x 0.325 m) but not for C_s = 0.5 m: routes keep C_s + 0.05 m from them when
    a wider way exists (seen: scattered 5 seed 2 circled 20 s in front of such a gap until
    the referee ended the run), and thread the gap only when it is the only way."""
    import shapely

    spec = world([dict(box(9.6, 5.6, 9.9, 5.9), mapped=True)],
                 robot={"start": [1.0, 3.0], "goal": [9.0, 3.0]},
                 bounds={"min": [0.0, 0.0], "max": [10.0, 6.0]})
    nav, _ = _first_route(spec)
    low = [(5.0, y) for y in np.arange(0.0, 2.56, 0.1)]
    high = [(5.0, y) for y in np.arange(3.45, 4.51, 0.1)]
    nav.blocked = [shapely.MultiPoint(low + high).buffer(0.05)]

    def crossing(ev: dict) -> float:
        pts = ev["waypoints"]
        return next(a[1] + (b[1] - a[1]) * (5.0 - a[0]) / (b[0] - a[0])
                    for a, b in zip(pts[:-1], pts[1:], strict=True)
                    if (a[0] - 5.0) * (b[0] - 5.0) <= 0 and a[0] != b[0])

    ev = next(e for e in nav._plan((1.0, 3.0), "reroute", "test", 1.0)
              if e["type"] == "reroute")
    assert crossing(ev) > 4.5 + 0.5  # round the top, C_s clear of the echoes
    # the top closed too: the gap is the only way, and the route takes it
    nav.blocked.append(shapely.MultiPoint([(5.0, y) for y in np.arange(4.5, 6.01, 0.1)])
                       .buffer(0.05))
    ev = next(e for e in nav._plan((1.0, 3.0), "reroute", "test", 2.0)
              if e["type"] == "reroute")
    assert 2.55 + 0.325 < crossing(ev) < 3.45 - 0.325


def test_c_s_guard_brakes_for_furniture_beside_the_path_and_lets_the_robot_slide():
    """The C_s guard (:func:`keep_speed`, C_s 0.5 m, slack 0.02, floor 0.045): a point 0.4 m
    beside the heading is outside the speed guard's strip (the body's width) but a straight
    drive would pass it 0.1 m inside C_s (seen: scattered and maze-lite runs 0.05-0.12 m
    inside C_s at the 0.15 m/s near-speed cap); a point square to the heading does not
    brake; a point already within C_s - slack is approached at most ``rate`` x the depth
    left, so the robot slides along it and never goes below the floor."""
    from nomad_pymunk.control.navigator import keep_speed

    pose = (0.0, 0.0, 0.0)

    def cap(*pts: tuple[float, float]) -> float:
        return keep_speed(np.array(pts), pose, 0.48, 0.455, 0.381, 2.0)

    gap = 0.6 - math.sqrt(0.48**2 - 0.4**2)  # met after 0.335 m
    assert cap((0.6, 0.4)) == pytest.approx(math.sqrt(2 * 0.381 * gap))
    assert cap((0.6, 0.5)) == math.inf  # passes beyond C_s - slack
    assert cap((0.0, 0.47)) == math.inf  # square to the heading: nothing nearer
    assert cap((-0.3, 0.3)) == math.inf  # behind
    # within the target, 75 deg off the heading (a cone's edge, heading tangent): slides
    r, phi = 0.47, math.radians(75.0)
    slide = cap((r * math.cos(phi), r * math.sin(phi)))
    assert slide == pytest.approx(2.0 * (r - 0.455) / math.cos(phi))
    assert slide > 0.1
    assert cap((0.45, 0.0)) == 0.0  # at the floor, straight ahead: no nearer


def test_c_s_guard_remembers_an_echo_through_a_dropout():
    """An echo 0.45 m ahead and 0.3 m aside, outside the speed guard's strip: the navigator's
    speed is capped by the C_s guard; on the next scan the reading drops out (a dropout or
    a face at grazing incidence) and the cap holds (seen: scattered 6 seed 0 accelerated to
    0.36 m/s when an echo 0.55 m ahead vanished for one scan and ended 0.08 m inside C_s)."""
    from nomad_pymunk.control.navigator import echo_arcs, keep_speed

    spec = world(robot={"start": [1.0, 3.0], "goal": [9.0, 3.0]},
                 bounds={"min": [0.0, 0.0], "max": [10.0, 6.0], "mapped": True})
    nav, _ = _first_route(spec)
    n = 16
    bearings = np.arange(n) * 2 * math.pi / n
    ranges = np.full(n, 6.5)
    ranges[1] = math.hypot(0.45, 0.3) - 0.225  # beam at 22.5 deg
    pose = (3.0, 3.0, 0.0)

    def obs(t: float, r: np.ndarray) -> Observation:
        return Observation(t, r, bearings, math.radians(30.0), 0.15, 6.5, 0.225,
                           np.ones(n, bool), pose, (9.0, 3.0), 0.1)

    first = obs(20.0, ranges)
    expect = keep_speed(echo_arcs(first), pose, 0.48, 0.455, 0.5 * nav.limits.max_accel, 2.0)
    assert expect < 0.3
    assert nav._keep_speed(first, 0.5) == pytest.approx(expect)
    assert nav._keep_speed(obs(20.1, np.full(n, 6.5)), 0.5) == pytest.approx(expect)
    assert nav._keep_speed(obs(21.0, np.full(n, 6.5)), 0.5) == math.inf  # forgotten after 0.5 s


def test_c_s_guard_places_only_fresh_readings():
    """With sequential firing a held reading was taken at an earlier pose: its arc is not
    placed again from this one (it would lie farther than the echo once the robot has moved
    toward it); the fresh readings' arcs are, and are those of the same ranges all fresh."""
    from nomad_pymunk.control.navigator import echo_arcs

    n = 16
    bearings = np.arange(n) * 2 * math.pi / n
    ranges = np.full(n, 6.5)
    ranges[0], ranges[4] = 1.0, 2.0
    fresh = np.zeros(n, bool)
    fresh[4] = True  # beam 0's 1.0 m is held from an earlier scan

    def obs(fr: np.ndarray) -> Observation:
        return Observation(0.0, ranges, bearings, math.radians(30.0), 0.15, 6.5, 0.225, fr,
                           (0.0, 0.0, 0.0), (9.0, 0.0), 0.1)

    held = echo_arcs(obs(fresh))
    assert len(held) == 5 and np.allclose(np.hypot(*held.T), 2.225)  # beam 4's only
    both = echo_arcs(obs(np.ones(n, bool)))
    assert len(both) == 10 and np.allclose(both[5:], held)


def test_c_s_in_force_is_raised_back_after_a_passage_only_as_the_robot_gets_clear():
    """A re-route out of a doorway whose first leg is not narrow raised the C_s in force
    from 0.4 to 0.5 m while a jamb was 0.34 m away: the clearance counted 0.16 m inside
    the C_s in force (scattered 12 seed 9). Lowering is at once; raising follows the
    nearest echo up to the leg's own, and no faster than the robot drives: a stopped robot
    0.38 m from furniture whose nearest point no beam returned had its C_s raised to
    0.48 m (scattered 2 seed 1)."""
    from nomad_pymunk.control.navigator import restore_c_s

    assert restore_c_s(0.4, 0.5, 0.3) == 0.4  # into a passage: at once
    assert restore_c_s(0.5, 0.4, 0.34) == 0.4  # out of it, the jamb still near: kept
    assert restore_c_s(0.5, 0.4, 0.45) == 0.45  # getting clear: follows the echo
    assert restore_c_s(0.5, 0.45, 0.9) == 0.5  # clear: the leg's own
    assert restore_c_s(0.5, 0.5, 0.3) == 0.5  # never lowered by an echo alone
    assert restore_c_s(0.5, 0.4, 0.9, 0.0) == 0.4  # not moved: no clearer
    assert restore_c_s(0.5, 0.4, 0.9, 0.05) == pytest.approx(0.45)  # as far as it drove

    spec = world(robot={"start": [1.0, 3.0], "goal": [9.0, 3.0]},
                 bounds={"min": [0.0, 0.0], "max": [10.0, 6.0], "mapped": True})
    nav, _ = _first_route(spec)
    n = 16
    ranges = np.full(n, 6.5)
    ranges[4] = 0.34 - 0.225  # a jamb 0.34 m to the left
    obs = Observation(5.0, ranges, np.arange(n) * 2 * math.pi / n, math.radians(30.0), 0.15,
                      6.5, 0.225, np.ones(n, bool), (3.0, 3.0, 0.0), (9.0, 3.0), 0.1)
    nav._c_s_prev = 0.4  # the last tick was in a doorway
    assert nav._commit_c_s(nav._c_s_force(obs)) == pytest.approx(0.4)
    ranges[4] = 6.5
    nav._v_prev = 0.0  # stopped: no echo near, and still no clearer
    obs = dataclasses.replace(obs, t=5.5)
    assert nav._commit_c_s(nav._c_s_force(obs)) == pytest.approx(0.4)
    ranges[4] = 0.47 - 0.225
    nav._v_prev = 0.3  # 0.15 m driven in the next 0.5 s
    obs = dataclasses.replace(obs, t=6.0)
    assert nav._commit_c_s(nav._c_s_force(obs)) == pytest.approx(0.47)
    ranges[4] = 6.5
    obs = dataclasses.replace(obs, t=7.0)
    assert math.isnan(nav._commit_c_s(nav._c_s_force(obs)))  # the world's C_s again


def test_reroute_keeps_clear_of_furniture_seen_far_from_the_robot():
    """A re-route blocks the echoes near the robot and keeps clear of all the furniture the
    sonar has found, however far: blocking only the echoes within ``block_lookahead`` let
    the new route run through a cluster heard earlier 3-4 m away; the leg's planner found
    no feasible side there, re-routed from the same place onto the same route, and the
    robot circled until the run ended ``looping`` (scattered 12 seed 8, 5 seed 3).

    A 10 x 4 m room, its walls mapped: the sonar has heard a row of furniture across the
    room at x = 6 (y 1.0-3.0), 5 m from the robot, and a box just ahead of it (x = 2.5)."""
    spec = world([], robot={"start": [1.0, 2.0], "goal": [9.0, 2.0]},
                 bounds={"min": [0.0, 0.0], "max": [10.0, 4.0], "mapped": True})
    nav, _ = _first_route(spec)
    far = np.column_stack([np.full(21, 6.0), np.linspace(1.0, 3.0, 21)])
    near = np.column_stack([np.full(5, 2.5), np.linspace(1.8, 2.2, 5)])
    em = nav.inner.echo_map
    assert em is not None
    pts = np.vstack([far, near])
    em.add(pts, np.full(len(pts), 1.0), (1.0, 2.0))
    assert len(nav._unmapped((1.0, 2.0), math.inf)) == len(pts)
    events = nav._reroute((1.0, 2.0), near, "test", 1.0)
    route = next(e for e in events if e["type"] == "reroute")
    line = shapely.LineString(route["waypoints"])
    assert nav.map is not None
    # both clusters are kept at the inflation (less half a grid cell) at least
    assert line.distance(shapely.MultiPoint(far)) >= nav.map.inflation - 0.025, route
    assert line.distance(shapely.MultiPoint(near)) >= nav.map.inflation - 0.025, route


def test_a_leg_that_ends_this_tick_reports_the_c_s_its_speed_cap_used():
    """On the tick a passage leg ends (the next leg has the world's C_s), the speed cap and
    the reported C_s in force are both the ending leg's: the action was made under it. The
    cap used the ending leg's C_s while the report gave the next leg's, before."""
    import dataclasses

    from nomad_pymunk.control.base import Action
    from nomad_pymunk.control.navigator import Leg

    spec = world(robot={"start": [1.0, 3.0], "goal": [9.0, 3.0]},
                 bounds={"min": [0.0, 0.0], "max": [10.0, 6.0], "mapped": True})
    nav, _ = _first_route(spec)
    nav.legs = [Leg((3.0, 3.0), False, c_s=0.4, width=0.8, slow=True), Leg((9.0, 3.0), True)]
    nav.leg, nav._leg_started, nav._c_s_prev = 0, True, 0.4
    n = 16
    obs = Observation(5.0, np.full(n, 6.5), np.arange(n) * 2 * math.pi / n,
                      math.radians(30.0), 0.15, 6.5, 0.225, np.ones(n, bool),
                      (2.0, 3.0, 0.0), (9.0, 3.0), 0.1)
    used: list[float] = []
    keep = nav._keep_speed

    def spy(o, c_s):
        used.append(c_s)
        return keep(o, c_s)

    nav._keep_speed = spy
    nav.inner.act = lambda o: dataclasses.replace(Action(0.3, 0.0), done=True)
    nav._note_motion = lambda o: None
    a = nav.act(obs)
    assert nav.leg == 1  # the passage leg ended this tick
    assert used == [pytest.approx(0.4)]
    assert a.safety_distance == pytest.approx(0.4)


def _gap_row(gap: float) -> list[dict]:
    """A row of two unmapped 0.6 m deep boxes across a 10 x 6 m room at x = 5.0-5.6 with a
    ``gap`` (m) between them centred on y = 3, the row's ends mapped (the only way is the
    gap)."""
    h = 0.5 * gap
    return [box(5.0, 3.0 + h, 5.6, 5.2), box(5.0, 0.8, 5.6, 3.0 - h),
            dict(box(5.0, 5.2, 5.6, 6.0), mapped=True), dict(box(5.0, 0.0, 5.6, 0.8), mapped=True)]


def _gap_room(**nav: float):
    """The 10 x 6 m mapped room of :func:`_gap_row` (1.5 m gap), from (1, 3) to (9, 3), with
    ``[controller.navigation]`` values ``nav``."""
    return world(_gap_row(1.5), robot={"start": [1.0, 3.0], "goal": [9.0, 3.0]},
                 bounds={"min": [0.0, 0.0], "max": [10.0, 6.0], "mapped": True},
                 controller={"navigation": nav})


def _run_gap_room(spec, seed: int = 0) -> tuple[Simulation, dict, list[dict]]:
    """Run ``spec`` with ``seed`` to its end: the simulation, its summary and every event."""
    sim = Simulation(spec, seed)
    events: list[dict] = []
    while sim.end_reason is None:
        sim.tick()
        events += sim.events
        sim.events.clear()
    return sim, sim.summary(0.0), events


def test_a_gap_between_furniture_wider_than_2_c_s_is_driven_through():
    """A 1.5 m gap between two unmapped boxes (C_s 0.5 m: 0.25 m to spare each side) is
    crossed without a re-route: the legs' planner maps readings up to 1.5 m only
    (``leg_map_range``). With the world's 3 m the gap, heard from 2-3 m where a 30 deg cone
    is 1.1-1.6 m wide, filled with echoes placed across it; the planner went round the row
    into the mapped ends, re-routed six times and the run ended looping (scattered 12, 18:
    robots circling in front of gaps between furniture)."""
    sim, s, events = _run_gap_room(_gap_room())
    assert s["arrived"] and s["collisions"] == 0, s["end_reason"]
    assert s["min_safety_margin_m"] >= 0.0
    assert sim.t < 40.0  # 8 m at about 0.3 m/s
    assert not [e for e in events if e["type"] in ("reroute", "recovery")]


# Open (issue 13): a gap between two pieces of furniture the robot does not know, narrower
# than about 1.2 m, is not driven even when it is the only way. Measured on this room, seeds
# 0-2, noise off / on: 0.85 m 0/3 and 0/3 arrived, 1.0 m 0/3 and 0/3, 1.2 m 2/3 and 2/3,
# 1.5 m arrives (above). The cones put the boxes' corners 0.15-0.2 m into the gap from 1 m
# (overlap echoes) and guesses across it, so the legs' planner, its clusters linked at
# 2 C_s = 1 m, sees one obstacle and goes round the row into the mapped ends; the passage
# rules (a lowered C_s, its link with it) act only where the route already knows the gap.
# Tried and measured no better (scattered sets 1 and 2, 50 runs each; the first also on
# this room): carving with the beams the map explains too, no re-route while the gap is
# more than 1.2 m away, the legs' planner ruling out sides into the map, leg_map_range 1.0
# to 1.8 m (every change moves which 2-5 scattered runs fail; none reaches 95%).
# Also tried (2026-12-25, scattered worlds/seeds 0/0, 10/5, 20/10, 30/15; 46, 49, 48 and 50
# of 50 arrive without it): a probe, the leg's straight line driven under the avoidance with
# the planner's plans held, where a passage judged from echoes looks closed (no feasible
# side, a plan into the map, the leg blocked), with the passages re-judged at every block
# check. This room: 6 of 6 at 1.0 m (noise off and on, seeds 0-2), 6 of 6 at 1.2 m, 0 of 6
# at 0.85 m. Scattered: 47, 46, 48, 50, and 30% more CPU. Far echoes make gaps that are not
# there: world 12 got a 0.89 m passage on its first straight route at t = 12 s and ran out
# of time on both seeds 8 and 9. The probe alone: the same 46, 49, 48, 50; this room 0 of 6.
# Strict: a fix makes these XPASS and the marker must go.
@pytest.mark.xfail(strict=True, reason="a 1 m gap between unknown furniture is not driven")
@pytest.mark.parametrize("noise", [False, True])
def test_a_one_metre_gap_between_unknown_furniture_is_driven_through(noise):
    spec = world(_gap_row(1.0), noise=noise, robot={"start": [1.0, 3.0], "goal": [9.0, 3.0]},
                 bounds={"min": [0.0, 0.0], "max": [10.0, 6.0], "mapped": True})
    _, s, _ = _run_gap_room(spec)
    assert s["arrived"] and s["collisions"] == 0, s["end_reason"]


def test_reroute_through_a_gap_the_legs_pass_rather_than_round_the_room():
    """Among the re-route's three widths (C_s + 0.05 m from the furniture, C_s - 0.02 m
    from its echoes, the inflation alone) the widest that is no long detour is taken: a
    1.05 m gap in a row of echoes across a 10 x 10 m room is driven through (the legs'
    planner, its clusters linked at 2 C_s = 1 m, sees two obstacles there), not the 15 m
    way round the row's end that the widest route takes (it took that whenever it
    existed: robots went round a room of furniture and ran out of time, scattered 2 and
    12)."""
    spec = world([], robot={"start": [1.0, 3.0], "goal": [9.0, 3.0]},
                 bounds={"min": [0.0, 0.0], "max": [10.0, 10.0], "mapped": True})
    nav, _ = _first_route(spec)
    ys = np.r_[np.arange(0.4, 2.475, 0.1), np.arange(3.525, 9.0, 0.1)]
    row = np.column_stack([np.full(len(ys), 5.0), ys])
    em = nav.inner.echo_map
    assert em is not None
    em.add(row, np.full(len(row), 1.0), (4.0, 3.0))
    pose = (1.0, 3.0)
    echoes = nav._unmapped(pose, math.inf)  # the echo map's cells (0.1 m) merge a few
    assert len(echoes) > 0.9 * len(row)
    events = nav._reroute(pose, echoes[np.abs(echoes[:, 1] - 3.0) < 1.5], "test", 1.0)
    route = next(e for e in events if e["type"] == "reroute")
    assert route["length"] < 9.0, route  # through the gap (8 m straight), not round (15 m)
    line = shapely.LineString(route["waypoints"])
    # the echoes are kept C_s - 0.02 m (less half a grid cell) at least
    assert line.distance(shapely.MultiPoint(echoes)) >= nav.c_s - 0.02 - 0.025, route


def test_with_far_echoes_mapped_the_gap_is_not_driven_through():
    """The same room with ``leg_map_range`` at the world's 3 m (the legs mapped what the
    world's planner maps): the gap fills with echoes and the robot does not cross it
    without re-routing or recovering (measured: it arrives only at 70.8 s, after five
    re-routes and two recoveries; with 1.5 m in under 40 s and none)."""
    sim, s, events = _run_gap_room(_gap_room(leg_map_range=3.0))
    rer = [e for e in events if e["type"] in ("reroute", "recovery")]
    assert not s["arrived"] or rer or sim.t >= 40.0, (s["end_reason"], sim.t)


def _furniture_row(gap: float, x: float = 5.0) -> np.ndarray:
    """Echo points (m) of a row of furniture across a 10 x 10 m room at ``x``, from 0.4 m
    off one wall to 0.4 m off the other (too little for the robot), with a ``gap`` (m)
    between echoes centred on y = 5."""
    h = 0.5 * gap
    ys = np.r_[np.arange(5.0 - h, 0.35, -0.1), np.arange(5.0 + h, 9.65, 0.1)]
    return np.column_stack([np.full(len(ys), x), ys])


def _room10(**nav: object):
    return world([], robot={"start": [1.0, 5.0], "goal": [9.0, 5.0]},
                 bounds={"min": [0.0, 0.0], "max": [10.0, 10.0], "mapped": True},
                 controller={"navigation": nav})


def test_a_gap_between_two_pieces_of_furniture_is_a_doorway():
    """A route through a 0.9 m gap between two rows of furniture the sonar found, far from
    every mapped wall, gets a passage leg: the passage speed and a C_s lowered to what the
    gap allows (issue 13, item 3: "where the map or the echoes show a passage narrower than
    2 C_s"). The width used to be the distance to the map plus the distance to the nearest
    region: here about 4.5 m, no passage, and the legs drove the gap with the world's
    C_s = 0.5 m and clusters linked at 1 m, one obstacle (seen: scattered 7, a 0.8 m gap
    between a circle and a star)."""
    nav, _ = _first_route(_room10())
    nav.blocked = [shapely.MultiPoint(_furniture_row(0.9)).buffer(0.05)]
    ev = next(e for e in nav._plan((1.0, 5.0), "reroute", "test", 1.0)
              if e["type"] == "reroute")
    assert ev["length"] < 8.5, ev  # through the gap
    slow = [leg for leg in nav.legs if leg.slow]
    assert slow, ev
    # the regions are the echoes grown by 0.05 m: 0.8 m between them
    assert min(leg.width for leg in slow) == pytest.approx(0.8, abs=0.03)
    assert nav.radius + nav.p.min_margin <= min(leg.c_s for leg in slow) < nav.c_s - 0.1
    assert any(p["slow"] for p in ev["passages"])


def _refreshed(**nav: object) -> tuple[Navigator, list[dict]]:
    """The room of :func:`_room10`: the route planned straight before anything was heard,
    then the 0.9 m gap's row of furniture in the echo map, and a recovery (no progress)
    at t = 20 s."""
    nav, _ = _first_route(_room10(**nav))
    em = nav.inner.echo_map
    assert em is not None
    row = _furniture_row(0.9)
    em.add(row, np.full(len(row), 1.0), (4.0, 5.0))
    return nav, nav._recover(_obs20(), "no progress")


def test_a_recovery_first_drives_a_gap_the_furniture_heard_since_makes_a_doorway():
    """The route was planned before the furniture was heard, so its legs had no passage;
    the first recovery re-judges them with the furniture heard since
    (``passage_refresh``): the same route, now with a passage leg at the gap (events
    ``recovery`` with the action ``passage``, and ``passages``), before the other side,
    a re-route or wall following. Without it the gap was met with the world's C_s: robots
    looped in front of a 0.98 m gap between furniture and a wall, the C_s guard keeping
    0.48 m from each side (scattered 18, every seed of the second set)."""
    nav, events = _refreshed(passage_refresh=True)
    assert [e["action"] for e in events if e["type"] == "recovery"] == ["passage"]
    assert [e for e in events if e["type"] == "passages"]
    assert [leg for leg in nav.legs if leg.slow and leg.c_s < nav.c_s - 0.1]
    assert all(abs(p[1] - 5.0) < 1e-6 for p in nav.route)  # the same straight route
    assert nav.recoveries == 0  # not counted
    # a second recovery with nothing new heard lowers nothing: the ladder goes on
    again = nav._recover(dataclasses.replace(_obs20(), t=30.0), "no progress")
    assert [e["action"] for e in again if e["type"] == "recovery"] != ["passage"]
    nav, events = _refreshed(passage_refresh=False)
    assert [e["action"] for e in events if e["type"] == "recovery"] != ["passage"]
    assert not [e for e in events if e["type"] == "passages"]


def _obs20() -> Observation:
    n = 16
    return Observation(20.0, np.full(n, 6.5), np.arange(n) * 2 * math.pi / n,
                       math.radians(30.0), 0.15, 6.5, 0.225, np.ones(n, bool),
                       (4.0, 5.0, 0.0), (9.0, 5.0), 0.1)


def _tb3_run(**nav: float) -> tuple[dict, list[dict]]:
    """tb3-sandbox, seed 0, with ``[controller.navigation]`` values ``nav``: the summary
    and every event."""
    from nomad_pymunk.worldfile import load, resolve_world

    sets = {f"controller.navigation.{k}": v for k, v in nav.items()}
    _, s, events = _run_gap_room(load(resolve_world("tb3-sandbox"), sets))
    return s, events


def test_an_escape_that_stands_still_ends_early():
    """tb3-sandbox, seed 0, its turns unbraked (``steer_brake = 0``): no progress at 8.8 s
    starts a wall-following escape, whose guards hold it turning in place beside a pillar. It
    ends after ``escape_stall`` (3 s) without moving ``stall_distance`` ("escape stalled"),
    and the leg is driven at once: the goal at 26.4 s. With ``escape_stall = 0`` it stood the
    whole ``escape_time`` (15 s) and arrived at 38.1 s."""
    s, events = _tb3_run(steer_brake=0.0)
    ends = [e for e in events if e["type"] == "escape_end"]
    began = [e["t"] for e in events if e["type"] == "recovery" and
             e["action"].startswith("wall_follow")]
    assert [e["reason"] for e in ends] == ["escape stalled"], ends
    assert ends[0]["t"] - began[0] < 4.0
    assert s["arrived"] and s["time_s"] < 32.0, s["time_s"]
    s0, events0 = _tb3_run(escape_stall=0.0, steer_brake=0.0)
    assert [e["reason"] for e in events0 if e["type"] == "escape_end"] == ["escape time spent"]
    assert s0["time_s"] > s["time_s"] + 8.0


def _escape_obs(t: float, pose: tuple[float, float]) -> Observation:
    """A scan at ``t`` (s) from ``pose`` (m, heading 0) in which every beam reads nothing
    (the way toward the goal (9, 3) is free)."""
    n = 16
    return Observation(t, np.full(n, 6.5), np.arange(n) * 2 * math.pi / n,
                       math.radians(30.0), 0.15, 6.5, 0.225, np.ones(n, bool),
                       (*pose, 0.0), (9.0, 3.0), 0.1)


@pytest.mark.parametrize("t, gained, moved_at, why", [
    (20.0, 0.0, 19.0, "escape time spent"),  # free ahead, but nothing gained in 15 s
    (5.0, 0.0, 0.0, "escape stalled"),  # has not moved for 5 s > escape_stall
    (5.0, 0.5, 4.0, "leg clear"),  # free ahead and 0.5 m nearer the leg's end
    (5.0, 0.2, 4.0, None),  # free ahead, 0.2 m gained: it goes on
])
def test_an_escape_end_names_what_ended_it(t, gained, moved_at, why):
    """An escape ends "leg clear" only when the gap toward the leg's end is free and 0.3 m
    were gained; "escape stalled" after ``escape_stall`` (3 s) without moving
    ``stall_distance``; "escape time spent" after ``escape_time`` (15 s). A stalled or
    timed-out escape with a free gap ahead used to be reported "leg clear" (generated
    maze-lite 1, seed 3)."""
    spec = world(robot={"start": [1.0, 3.0], "goal": [9.0, 3.0]},
                 bounds={"min": [0.0, 0.0], "max": [10.0, 6.0], "mapped": True})
    nav, _ = _first_route(spec)
    pose = (3.0, 3.0)
    d_end = math.dist(pose, nav.legs[nav.leg].end)
    nav._escape = {"sign": 1, "t0": 0.0, "d0": d_end + gained, "follow": None,
                   "moved_at": (pose, moved_at)}
    act, events = nav._escape_act(_escape_obs(t, pose))
    ends = [e["reason"] for e in events if e["type"] == "escape_end"]
    assert ends == ([why] if why else []), events
    assert (act is None) == (why is not None)


def test_the_route_after_an_escape_keeps_clear_of_the_furniture_heard_meanwhile():
    """An escape that ends re-plans the route from where it stopped, clear of all the
    furniture the echo map holds, as every re-route does: a row of unmapped echoes across
    a 10 x 6 m room (x = 5, y 1.5-4.5) heard during the escape. With the furniture of the
    last re-route instead (none here: this is the run's first), the new route ran straight
    through it (scattered 18: a disc heard during the escape, seeds 5-9 circling)."""
    spec = world(robot={"start": [1.0, 3.0], "goal": [9.0, 3.0]},
                 bounds={"min": [0.0, 0.0], "max": [10.0, 6.0], "mapped": True})
    nav, route = _first_route(spec)
    assert len(route["waypoints"]) == 2  # straight across the empty room
    ys = np.arange(1.5, 4.55, 0.1)
    row = np.column_stack([np.full(len(ys), 5.0), ys])
    em = nav.inner.echo_map
    assert em is not None
    em.add(row, np.full(len(row), 1.0), (4.0, 3.0))
    pose = (3.0, 3.0)
    nav._escape = {"sign": 1, "t0": 0.0, "d0": 6.0, "follow": None, "moved_at": (pose, 0.0)}
    act, events = nav._escape_act(_escape_obs(20.0, pose))  # not moved for 20 s: it ends
    assert act is None and nav._escape is None
    rer = next(e for e in events if e["type"] == "reroute")
    assert rer["reason"] == "after the escape (escape stalled)"
    line = shapely.LineString(rer["waypoints"])
    assert line.distance(shapely.MultiPoint(row)) >= nav.radius, rer["waypoints"]


def _room_nav():
    """The navigator of an empty mapped 10 x 6 m room from (1, 3) to (9, 3) after its first
    tick (its route planned)."""
    spec = world(robot={"start": [1.0, 3.0], "goal": [9.0, 3.0]},
                 bounds={"min": [0.0, 0.0], "max": [10.0, 6.0], "mapped": True})
    return _first_route(spec)[0]


def test_leaving_a_passage_by_a_re_route_ends_the_passage():
    """A passage leg, then a re-route whose first leg is not narrow: the passage ends
    (``passage_end``). It was judged from the previous leg's index, 0 after a re-route, so
    leaving a doorway by a re-route never said so (5 of 9 passage exits on generated
    scattered worlds)."""
    from nomad_pymunk.control.navigator import Leg

    nav = _room_nav()
    obs = _escape_obs(5.0, (2.0, 3.0))
    nav.legs, nav.leg = [Leg((3.0, 3.0), False, c_s=0.4, width=0.8, slow=True),
                         Leg((9.0, 3.0), True)], 0
    assert [e["type"] for e in nav._begin_leg(obs)] == ["leg", "passage"]
    nav.legs, nav.leg = [Leg((9.0, 3.0), True)], 0  # what a re-route leaves
    assert [e["type"] for e in nav._begin_leg(obs)] == ["leg", "passage_end"]
    assert [e["type"] for e in nav._begin_leg(obs)] == ["leg"]  # ended once


def test_an_escape_on_a_passage_leg_keeps_the_passage_speed():
    """The wall-following escape drives up to 0.25 m/s; on a slow (passage) leg the
    passage speed (0.2 m/s) caps it, as it caps the leg's own driving."""
    nav = _room_nav()
    pose = (3.0, 3.0)
    nav.legs[nav.leg] = dataclasses.replace(nav.legs[nav.leg], width=0.8, slow=True)
    d_end = math.dist(pose, nav.legs[nav.leg].end)
    nav._escape = {"sign": 1, "t0": 4.0, "d0": d_end, "follow": None, "moved_at": (pose, 4.9)}
    act = nav.act(_escape_obs(5.0, pose))
    assert nav._escape is not None  # still escaping: free ahead, but nothing gained yet
    assert 0.0 < act.v <= nav.p.passage_speed + 1e-12, act.v


def test_an_escape_judges_the_leg_it_is_on():
    """A leg passed during an escape: its "leg clear" test measures from there to the new
    leg's end. With the old leg's distance kept, an escape carried past a waypoint needed
    to come within (old distance - 0.3 m) of the next, far, waypoint and ran its whole
    ``escape_time`` (scattered 7 seed 0)."""
    from nomad_pymunk.control.navigator import Leg

    nav = _room_nav()
    nav.legs, nav.leg, nav._leg_started = [Leg((3.0, 3.0), False), Leg((9.0, 3.0), True)], 0, True
    pose = (3.05, 3.0)  # past the first leg's end
    nav._escape = {"sign": 1, "t0": 4.0, "d0": 0.8, "follow": None, "moved_at": (pose, 4.9)}
    nav.act(_escape_obs(5.0, pose))
    assert nav.leg == 1
    assert nav._escape is not None and nav._escape["d0"] == pytest.approx(5.95)


def test_a_route_planned_again_after_an_escape_counts_as_a_re_route():
    """The re-plan after an escape (and after a lost reference point) starts the 2 s guard
    every re-route starts: without it another re-route could follow in the same tick
    (maze-lite 23 seed 1: "after the escape" then "no feasible side" at 46.6 s)."""
    nav = _room_nav()
    before = nav.reroutes
    pose = (2.0, 3.0)
    nav._escape = {"sign": 1, "t0": 0.0, "d0": 7.0, "follow": None, "moved_at": (pose, 0.0)}
    act, events = nav._escape_act(_escape_obs(12.0, pose))  # stalled: it ends, re-plans
    assert act is None and any(e["type"] == "reroute" for e in events)
    assert nav._last_reroute_t == 12.0 and nav.reroutes == before + 1


def test_the_recovery_count_resets_on_progress_along_the_route_in_force():
    """The count of recoveries is restored once the remaining route has shrunk by
    ``progress_reset`` (1 m) since the last recovery, measured on the route that recovery
    left. A re-route recovery round a row of echoes makes the route longer; 1.1 m along
    the new route the next recovery starts the ladder again (a re-route, the first step
    that applies), not the escape that comes third. Measured before on the old route, the
    robot had to gain the whole detour first (scattered 17 seed 0 gave up 1.66 m into it)."""
    nav = _room_nav()
    ys = np.arange(1.0, 5.05, 0.1)
    row = np.column_stack([np.full(len(ys), 4.0), ys])
    nav.inner.echo_map.add(row, np.full(len(row), 1.0), (3.0, 3.0))
    pose = (3.0, 3.0)
    first = nav._recover(_escape_obs(5.0, pose), "stalled")
    rec = next(e for e in first if e["type"] == "recovery")
    assert rec["action"] == "reroute", first
    route = next(e for e in first if e["type"] == "reroute")["waypoints"]
    assert polyline_length(route) > 6.0 + 1.1  # longer than the 6 m left before
    on = _at(route, 1.1)
    assert math.dist(on, route[1]) > 0.1  # still on the first leg
    nav._escape = None
    second = nav._recover(_escape_obs(9.0, on), "stalled")
    assert next(e for e in second if e["type"] == "recovery")["action"] == "reroute", second


@pytest.mark.parametrize("hz", [10.0, 6.25])
def test_a_stall_is_seen_at_any_control_rate(hz):
    """A robot that does not move is "stalled" once ``stall_time`` (6 s) has passed, at
    10 Hz and at 6.25 Hz, whose ticks are 0.16 s apart (ages 5.92 and 6.08 s: the 0.06 s
    match the window had missed both, and the stall was never seen)."""
    nav = _room_nav()
    seen = None
    for k in range(80):
        t = 1.0 + k / hz
        why = nav._note_motion(_escape_obs(t, (3.0, 3.0)))
        if why is not None:
            seen = (why, t - 1.0)
            break
    assert seen is not None and seen[0] == "stalled"
    assert nav.p.stall_time - 1e-9 <= seen[1] < nav.p.stall_time + 1.0 / hz + 1e-9, seen


def _ladder(nav: Navigator, pose: tuple[float, float]) -> list[str]:
    """The recoveries a robot that gains nothing at ``pose`` takes, one every 6 s, until it
    gives up (each escape ended at once): their actions, then "give_up"."""
    taken: list[str] = []
    for k in range(20):
        nav._escape = None
        events = nav._recover(_escape_obs(5.0 + 6.0 * k, pose), "stalled")
        taken += [e["action"] for e in events if e["type"] == "recovery"]
        if any(e["type"] == "give_up" for e in events):
            return [*taken, "give_up"]
    return taken


def test_the_recovery_ladder_is_climbed_twice_before_giving_up():
    """With echoes across the way (a row at x = 4 m), a robot that gains nothing takes the
    four recoveries (a re-route, then wall following right and left; no side to swap on a
    straight leg), then the same again from what the first round heard and blocked, and only
    then gives up: ``max_recoveries`` = 8. Once through the ladder gave up after the fourth
    (scattered, the bench's two sets: 44 and 45 of 50 arrived, twice through 45 and 46)."""
    def navigator(**p: object) -> Navigator:
        nav = _room_nav()
        nav.p = dataclasses.replace(nav.p, **p)
        ys = np.arange(1.0, 5.05, 0.1)
        row = np.column_stack([np.full(len(ys), 4.0), ys])
        nav.inner.echo_map.add(row, np.full(len(row), 1.0), (3.0, 3.0))
        return nav

    once = ["reroute", "wall_follow_right", "wall_follow_left"]
    assert _ladder(navigator(), (3.0, 3.0)) == [*once, *once, "give_up"]
    assert _ladder(navigator(max_recoveries=4), (3.0, 3.0)) == [*once, "give_up"]


def _speed_at_leg_change(second_end: tuple[float, float], post: bool = False
                         ) -> tuple[float, float]:
    """A robot driven (pose by pose, 0.03 m a tick at 10 Hz) along a leg from (1, 3) to
    (3, 3) whose next leg ends at ``second_end``: the speed commanded on the last tick of
    the first leg and on the first tick of the second (m/s). ``post``: an unmapped post at
    (4.25, 3) heard dead ahead, so the new leg begins with a plan around it."""
    from nomad_pymunk.control.navigator import Leg

    nav = _room_nav()
    nav.legs = [Leg((3.0, 3.0), False), Leg(second_end, True)]
    nav.leg, nav._leg_started = 0, False
    speeds: list[tuple[int, float]] = []
    for k in range(80):
        x = 1.0 + 0.03 * k
        obs = _escape_obs(1.0 + 0.1 * k, (x, 3.0))
        if post:
            ranges = obs.ranges.copy()
            ranges[0] = 4.25 - x - 0.225 - 0.05  # the beam on the heading
            obs = dataclasses.replace(obs, ranges=ranges)
        act = nav.act(obs)
        speeds.append((nav.leg, act.v))
        if nav.leg == 1:
            break
    assert speeds[-1][0] == 1 and speeds[-2][0] == 0, speeds
    return speeds[-2][1], speeds[-1][1]


def test_a_leg_that_runs_straight_on_keeps_the_reference_points_lead():
    """Past a waypoint where the route runs straight on, the next leg's reference point of
    eq. (13) starts as far ahead as the passed leg's was, and the robot keeps its speed;
    it started at the robot, where eq. (15) gives v = 0: tb3-sandbox's lane, a leg end every
    0.05-0.6 m, took 2.14 x route / v0 (1.97 now). Where the route turns by more than
    20 deg the point starts at the robot again: the robot slows for the corner."""
    before, after = _speed_at_leg_change((9.0, 3.0))
    assert before > 0.15 and after > 0.8 * before, (before, after)
    # echoes ahead: the new leg's first plan keeps the lead too (it restarted the point at
    # the robot: v 0.254 -> 0)
    before, after = _speed_at_leg_change((9.0, 3.0), post=True)
    assert before > 0.15 and after > 0.8 * before, (before, after)
    before, after = _speed_at_leg_change((4.0, 5.5))  # a 68 deg turn
    assert before > 0.15 and after < 0.05, (before, after)


def test_the_turn_toward_the_reference_is_braked_to_what_the_steering_can_stop_in():
    """braked_turn against hand values: toward a heading 0.2 rad away with the steering
    slowing at 0.5 rad/s^2 the rate is at most sqrt(2 * 0.5 * 0.2) = 0.4472 rad/s; below
    that, or turning away, the rate is kept. On tb3-sandbox (seed 0) the first legs' 50 and
    25 deg turns are then taken without the overshoot (to 97 deg) that cost 6 s of no
    progress and an escape: no recovery, the goal at 25.1 s (26.4 s unbraked)."""
    from nomad_pymunk.control.navigator import braked_turn

    assert braked_turn(0.785, 0.2, 0.5) == pytest.approx(math.sqrt(0.2))
    assert braked_turn(-0.785, -0.2, 0.5) == pytest.approx(-math.sqrt(0.2))
    assert braked_turn(0.3, 0.2, 0.5) == 0.3
    assert braked_turn(-0.785, 0.2, 0.5) == -0.785  # turning away: not braked
    s, events = _tb3_run()
    assert s["arrived"] and s["time_s"] < 25.5, s["time_s"]
    assert not [e for e in events if e["type"] == "recovery"], events
    s0, events0 = _tb3_run(steer_brake=0.0)
    assert [e["action"] for e in events0 if e["type"] == "recovery"] == ["wall_follow_right"]
    assert s0["time_s"] > s["time_s"] + 1.0


def test_the_turn_is_not_braked_while_the_reference_point_is_at_the_robot():
    """On a leg's first tick the reference point is the pose itself: no heading to it, and
    within 0.1 m the tracker steers by the path's tangent. The brake then leaves the turn
    alone; it read atan2(0, 0) = 0 as the heading to reach, so a robot heading -0.05 rad
    turning 1.6 rad toward a leg due north was held to 0.2 rad/s instead of 0.785."""
    from nomad_pymunk.control.navigator import Leg

    def first_turn(brake: float) -> float:
        nav = _room_nav()
        nav.p = dataclasses.replace(nav.p, steer_brake=brake)
        nav.legs, nav.leg, nav._leg_started = [Leg((1.0, 5.5), True)], 0, False
        obs = _escape_obs(1.0, (1.0, 3.0))
        return nav.act(dataclasses.replace(obs, pose=(1.0, 3.0, -0.05))).omega

    assert first_turn(0.8) == first_turn(0.0) > 0.7
