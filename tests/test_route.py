"""The global route planner (control/route.py) against geometry computed by hand."""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely

from nomad_pymunk.control.route import (
    NoRoute,
    RouteError,
    RouteMap,
    leg_clearance,
    narrow_spans,
    plan_route,
)

RES = 0.05
R, MARGIN = 0.225, 0.1
INFL = R + MARGIN  # 0.325 m


def box(x0: float, y0: float, x1: float, y1: float) -> list[tuple[float, float]]:
    return [(x0, y0), (x1, y0), (x1, y1), (x0, y1)]


def wall_with_doors(doors: list[float], width: float = 0.8, x0: float = -5.0, x1: float = 5.0,
                    t: float = 0.1) -> list[list[tuple[float, float]]]:
    """A wall along y = 0 (thickness t, m) from x0 to x1 with doors of ``width`` centred at
    the given x: the wall pieces between the doors."""
    edges = [x0] + [e for c in sorted(doors) for e in (c - width / 2, c + width / 2)] + [x1]
    return [box(a, -t / 2, b, t / 2) for a, b in zip(edges[0::2], edges[1::2], strict=True)]


ROOMS = ((-5.0, -4.0), (5.0, 4.0))  # the bounds are walls: two 10 x 4 m rooms


def crossings(waypoints, y: float = 0.0) -> list[float]:
    """x (m) where the route polyline crosses the line at height y."""
    out = []
    for (ax, ay), (bx, by) in zip(waypoints[:-1], waypoints[1:], strict=True):
        if (ay - y) * (by - y) <= 0 and ay != by:
            out.append(ax + (y - ay) / (by - ay) * (bx - ax))
    return out


def shortest_around_square(half: float, rho: float, sx: float) -> float:
    """Length (m) of the shortest path from (-sx, 0) to (sx, 0) around the square
    [-half, half]^2 grown by rho (rounded corners): tangent, arc, top edge, arc, tangent."""
    cx, cy = -half, half
    d = math.hypot(cx + sx, cy)
    tangent = math.sqrt(d * d - rho * rho)
    phi = math.atan2(cy, cx + sx) + math.asin(rho / d)  # tangent heading = arc angle
    return 2.0 * (tangent + rho * phi) + 2.0 * half


def assert_legs_clear(waypoints, polygons, tol: float = RES) -> None:
    """Every leg keeps radius + margin - tol from every mapped polygon (shapely, exact)."""
    for a, b in zip(waypoints[:-1], waypoints[1:], strict=True):
        seg = shapely.LineString([a, b])
        for p in polygons:
            assert seg.distance(shapely.Polygon(p)) >= INFL - tol, (a, b, p)


def test_empty_world_is_the_straight_line():
    w = plan_route([], (0.3, -1.0), (6.1, 2.2), bounds=((-2.0, -3.0), (8.0, 4.0)))
    assert w == [(0.3, -1.0), (6.1, 2.2)]


@pytest.mark.parametrize("weight,upper", [(0.0, 1.01), (4.0, 1.05)])
def test_around_one_square_is_within_a_few_percent_of_the_hand_path(weight, upper):
    sq = [box(-0.5, -0.5, 0.5, 0.5)]
    m = RouteMap(sq, ((-4.0, -3.0), (4.0, 3.0)), R, MARGIN, RES, clearance_weight=weight)
    r = m.plan((-3.0, 0.0), (3.0, 0.0))
    hand = shortest_around_square(0.5, INFL, 3.0)  # 6.269 m
    assert r.waypoints[0] == (-3.0, 0.0) and r.waypoints[-1] == (3.0, 0.0)
    assert 0.99 * hand <= r.length <= upper * hand
    assert_legs_clear(r.waypoints, sq)
    # clearance preference: without it the route hugs the inflated square, with it it keeps
    # (about) the safety distance C_s = 0.5 m, which costs 2 % of length here
    if weight == 0.0:
        assert r.clearance < INFL + RES
    else:
        assert r.clearance > 0.45


def test_one_door_route_passes_its_middle_and_blocking_it_leaves_no_route():
    walls = wall_with_doors([0.0])
    m = RouteMap(walls, ROOMS, R, MARGIN, RES)
    r = m.plan((-2.0, -2.0), (2.0, 2.0))
    xs = crossings(r.waypoints)
    assert len(xs) == 1
    # the disc fits only with its centre within 0.4 - 0.325 = 0.075 m of the door's middle;
    # the clearance cost puts it in the middle (within a cell)
    assert abs(xs[0]) <= RES
    assert_legs_clear(r.waypoints, walls)
    for blocker in (shapely.LineString([(-0.4, 0.0), (0.4, 0.0)]),  # a segment to forbid
                    shapely.Point(0.0, 0.6).buffer(0.3)):  # a bin in front of the door
        with pytest.raises(NoRoute) as e:
            m.plan((-2.0, -2.0), (2.0, 2.0), blocked=[blocker])
        assert "blocked" in e.value.reason
    # the map is reused: planning again without the blocker gives the first route back
    assert m.plan((-2.0, -2.0), (2.0, 2.0)).waypoints == r.waypoints


def test_two_doors_blocking_one_routes_through_the_other():
    walls = wall_with_doors([-2.5, 2.5])
    m = RouteMap(walls, ROOMS, R, MARGIN, RES)
    start, goal = (-3.0, -2.0), (-3.0, 2.0)
    r = m.plan(start, goal)
    assert [round(x, 1) for x in crossings(r.waypoints)] == [-2.5]
    box_across = shapely.box(-3.2, -0.6, -1.8, 0.6)  # an unmapped box over the near door
    r2 = m.plan(start, goal, blocked=[box_across])
    xs = crossings(r2.waypoints)
    assert len(xs) == 1 and abs(xs[0] - 2.5) <= RES
    via_b = math.dist(start, (2.5, 0.0)) + math.dist((2.5, 0.0), goal)  # 11.70 m, by hand
    assert via_b - RES <= r2.length <= 1.06 * via_b
    assert_legs_clear(r2.waypoints, walls)
    for a, b in zip(r2.waypoints[:-1], r2.waypoints[1:], strict=True):
        assert shapely.LineString([a, b]).distance(box_across) >= INFL - RES


@pytest.mark.parametrize("offset", [0.0, 0.013, 0.025, 0.037])
def test_an_08_m_door_is_passable_wherever_it_falls_on_the_grid(offset):
    walls = wall_with_doors([offset])
    r = plan_route(walls, (-1.0, -2.0), (1.5, 2.0), bounds=ROOMS, resolution=RES)
    (x,) = crossings(r)
    assert abs(x - offset) <= 0.4 - INFL + 1e-9
    assert_legs_clear(r, walls)


def test_cluttered_room_legs_keep_the_inflated_clearance():
    rng = np.random.default_rng(7)
    obstacles = []
    while len(obstacles) < 14:
        x, y = rng.uniform(-4.0, 4.0), rng.uniform(-3.0, 3.0)
        w, h = rng.uniform(0.2, 1.2, size=2)
        p = box(x, y, x + w, y + h)
        if shapely.Polygon(p).distance(shapely.Point(-4.5, -3.5)) > 1.0 and shapely.Polygon(
            p
        ).distance(shapely.Point(4.5, 3.5)) > 1.0:
            obstacles.append(p)
    m = RouteMap(obstacles, ROOMS, R, MARGIN, RES)
    r = m.plan((-4.5, -3.5), (4.5, 3.5))
    assert_legs_clear(r.waypoints, obstacles)
    legs = zip(r.waypoints[:-1], r.waypoints[1:], strict=True)
    assert r.clearance == pytest.approx(min(leg_clearance(obstacles, a, b) for a, b in legs))
    assert r.length >= math.dist((-4.5, -3.5), (4.5, 3.5))


def test_leg_clearance_by_hand():
    wall = [box(0.0, 1.0, 4.0, 1.2)]
    assert leg_clearance(wall, (0.5, 0.3), (3.5, 0.3)) == pytest.approx(0.7)
    assert leg_clearance(wall, (-1.0, 1.1), (-0.4, 1.1)) == pytest.approx(0.4)
    m = RouteMap(wall, ((-2.0, -1.0), (6.0, 3.0)))
    assert m.leg_clearance((0.5, 0.3), (3.5, 0.3)) == pytest.approx(0.7)
    # a grid map: the distance field, within half a cell
    occ = np.zeros((80, 160), dtype=bool)  # origin (-2, -1), 0.05 m: wall rows y in [1, 1.2]
    occ[40:44, 40:120] = True
    g = RouteMap.from_occupancy(occ, RES, (-2.0, -1.0))
    assert abs(leg_clearance(g, (0.5, 0.3), (3.5, 0.3)) - 0.7) <= RES / 2


def test_narrow_spans_find_the_door_and_its_width():
    walls = wall_with_doors([0.0])
    m = RouteMap(walls, ROOMS, R, MARGIN, RES)
    r = m.plan((-2.0, -2.0), (2.0, 2.0))
    spans = m.narrow_spans(r.waypoints, threshold=1.0)
    assert len(spans) == 1
    s0, s1, width = spans[0]
    assert abs(width - 0.8) <= RES
    # where the route crosses the wall's middle line, by arc length
    w = np.asarray(r.waypoints)
    s = np.r_[0.0, np.cumsum(np.hypot(*np.diff(w, axis=0).T))]
    k = next(i for i in range(len(w) - 1) if w[i, 1] <= 0.0 < w[i + 1, 1])
    s_door = s[k] + (0.0 - w[k, 1]) / (w[k + 1, 1] - w[k, 1]) * (s[k + 1] - s[k])
    assert s0 - RES <= s_door <= s1 + RES
    assert s1 - s0 <= 0.1 + 2 * RES  # the wall is 0.1 m thick
    # below the door width there is no narrow span
    assert narrow_spans(walls, r.waypoints, threshold=0.7) == []


def test_a_corridor_is_one_span_of_its_width():
    # two rooms joined only by a 0.9 m wide corridor, x in [-1.5, 1.5]; closing walls
    # (x in [-1.6, -1.5] and [1.5, 1.6]) from the corridor to the bounds
    walls = [box(-1.5, -0.55, 1.5, -0.45), box(-1.5, 0.45, 1.5, 0.55),
             box(-1.6, 0.45, -1.5, 2.0), box(-1.6, -2.0, -1.5, -0.45),
             box(1.5, 0.45, 1.6, 2.0), box(1.5, -2.0, 1.6, -0.45)]
    m = RouteMap(walls, ((-4.0, -2.0), (4.0, 2.0)), R, MARGIN, RES)
    r = m.plan((-3.0, 0.0), (3.0, 0.0))
    assert r.waypoints == ((-3.0, 0.0), (3.0, 0.0))  # straight down the middle
    ((s0, s1, width),) = m.narrow_spans(r.waypoints, threshold=1.0)
    assert abs(width - 0.9) <= RES
    # from the closing walls' outer face to the other's: x = -1.6 .. 1.6
    assert abs(s0 - 1.4) <= 2 * RES and abs(s1 - 4.6) <= 2 * RES
    assert m.narrow_spans(r.waypoints, threshold=0.85) == []


def test_start_inside_a_wall_is_an_error_naming_both():
    walls = wall_with_doors([0.0])
    m = RouteMap(walls, ROOMS, R, MARGIN, RES)
    with pytest.raises(RouteError) as e:
        m.plan((-2.0, 0.0), (2.0, 2.0))
    assert e.value.point == (-2.0, 0.0) and e.value.which == "start"
    assert e.value.obstacle == ("mapped", 0)
    with pytest.raises(RouteError) as e:
        m.plan((-2.0, -2.0), (2.0, 2.0), blocked=[shapely.Point(2.0, 2.0).buffer(0.2)])
    assert e.value.which == "goal" and e.value.obstacle == ("blocked", 0)
    with pytest.raises(RouteError) as e:
        m.plan((-2.0, -2.0), (7.0, 2.0))
    assert e.value.obstacle == ("bounds", -1)


def test_start_in_the_inflation_band_is_connected_to_the_nearest_free_cell():
    walls = wall_with_doors([0.0])
    m = RouteMap(walls, ROOMS, R, MARGIN, RES)
    start = (-2.0, 0.2)  # 0.15 m from the wall face
    r = m.plan(start, (2.0, 2.0))
    assert r.waypoints[0] == start and r.notes and "inflation band" in r.notes[0]
    snap = r.waypoints[1]
    assert math.dist(snap, start) <= INFL - 0.15 + RES  # straight off the wall, ~0.175 m
    assert_legs_clear(r.waypoints[1:], walls)


def test_the_band_note_names_what_is_near_the_start():
    """A start 0.1 m from a blocked region, metres from every wall: its note gives that
    region and that distance (it gave the distance to the nearest wall, 1.8 m, as the
    reason the start was in a 0.325 m band); beside a wall it names the mapped surface."""
    walls = wall_with_doors([0.0])
    m = RouteMap(walls, ROOMS, R, MARGIN, RES)
    blocker = shapely.box(-2.1, -2.5, -1.9, -2.3)
    r = m.plan((-2.0, -2.2), (2.0, 2.0), blocked=[blocker])
    assert "0.100 m from blocked region 0" in r.notes[0], r.notes
    r = m.plan((-2.0, 0.2), (2.0, 2.0))
    assert "0.150 m from a mapped surface" in r.notes[0], r.notes


def test_grid_map_from_occupancy_routes_through_the_door():
    # the same two rooms as a pixel grid (row 0 at the bottom), 0.05 m, origin (-5, -4)
    occ = np.zeros((160, 200), dtype=bool)
    occ[79:81, :] = True  # the wall y in [-0.05, 0.05]
    occ[79:81, 92:108] = False  # door x in [-0.4, 0.4]
    g = RouteMap.from_occupancy(occ, RES, (-5.0, -4.0))
    r = g.plan((-2.0, -2.0), (2.0, 2.0))
    (x,) = crossings(r.waypoints)
    assert abs(x) <= RES
    assert r.clearance >= INFL - RES
    with pytest.raises(RouteError) as e:
        g.plan((-2.0, 0.0), (2.0, 2.0))
    assert e.value.obstacle is not None and e.value.obstacle[0] == "grid"


def test_a_start_in_the_band_is_not_snapped_through_a_wall():
    """A start in the corner between a shelf and a 0.1 m partition (0.01 m from both) is
    connected to the nearest free cell it reaches without crossing a surface: in its own
    room. The nearest free cell outright lies 0.435 m away through the wall, and the route
    ran from there through the next room and back through the door (3.83 m, not 2.26)."""
    wall, door_post = box(3.0, 0.0, 3.1, 2.0), box(3.0, 2.8, 3.1, 3.0)
    shelf = box(2.0, 1.0, 3.0, 1.5)
    m = RouteMap([wall, door_post, shelf], ((0.0, 0.0), (6.0, 3.0)))
    r = m.plan((2.99, 1.51), (1.0, 2.5))
    first = shapely.LineString(r.waypoints[:2])
    assert not first.intersects(shapely.Polygon(wall)), r.waypoints
    assert all(x < 3.0 for x, _ in r.waypoints), r.waypoints  # never in the other room
    assert r.length < 2.5 and "connected to the nearest free cell" in r.notes[0]
