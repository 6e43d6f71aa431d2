"""Section 3: echo placement, spline cost, the above/below choice and replanning."""

import json
import math

import numpy as np
import pytest

from nomad_pymunk.control.base import Observation
from nomad_pymunk.control.echomap import EchoMap, place_echoes
from nomad_pymunk.control.planner import Planner, PlanParams, plan
from nomad_pymunk.control.spline import bending_cost, natural_spline
from nomad_pymunk.control.tracking import Path
from nomad_pymunk.control.viapoints import component_labels, upper_hull, via_points

BEARINGS = np.radians(22.5 * np.arange(16))
FOV = math.radians(30.0)
MAX = 6.5
R = 0.225


def _ranges(**echo):
    r = np.full(16, MAX)
    for k, v in echo.items():
        r[int(k[1:])] = v
    return r


# --------------------------------------------------------------------------- spline cost


def test_natural_spline_cost_single_via_point_by_hand():
    # knots (0,0), (a,h), (L,0), natural ends: M1 = -3h/(a(L-a)), f'' piecewise linear,
    # integral f''^2 = (a/3) M1^2 + ((L-a)/3) M1^2 = 3 L h^2 / (a^2 (L-a)^2)
    L, a, h = 6.0, 2.0, 0.5
    spl = natural_spline(np.array([0.0, a, L]), np.array([0.0, h, 0.0]))
    assert bending_cost(spl) == pytest.approx(3 * 6.0 * 0.25 / (4.0 * 16.0))  # 0.0703125
    spl = natural_spline(np.array([0.0, 3.0, 6.0]), np.array([0.0, 0.5, 0.0]))
    assert bending_cost(spl) == pytest.approx(48 * 0.25 / 216)  # 48 h^2 / L^3
    assert bending_cost(natural_spline(np.array([0.0, 3.0, 6.0]), np.zeros(3))) == 0.0


def test_bending_cost_equals_quadrature():
    from scipy.integrate import quad

    xs = np.array([0.0, 0.8, 1.5, 2.9, 4.0, 6.5])
    ys = np.array([0.0, 0.3, -0.2, 0.7, 0.6, 0.0])
    spl = natural_spline(xs, ys)

    def f2(x: float, i: int) -> float:  # f'' on piece i
        return 6.0 * spl.c[0, i] * (x - xs[i]) + 2.0 * spl.c[1, i]

    num = sum(quad(lambda x, i=i: f2(x, i) ** 2, xs[i], xs[i + 1])[0] for i in range(5))
    assert bending_cost(spl) == pytest.approx(num, rel=1e-9)


def test_natural_spline_by_hand():
    # knots (0,0), (1,1), (2,0), natural ends: by symmetry s1 = 0, and 2 s0 + s1 = 3 gives
    # s0 = 1.5; piece 0 is -0.5 t^3 + 1.5 t, piece 1 is 0.5 t^3 - 1.5 t^2 + 1
    spl = natural_spline(np.array([0.0, 1.0, 2.0]), np.array([0.0, 1.0, 0.0]))
    assert spl.c.tolist() == [[-0.5, 0.5], [0.0, -1.5], [1.5, 0.0], [0.0, 1.0]]
    assert spl(np.array([0.0, 0.5, 1.0, 2.0])).tolist() == [0.0, 0.6875, 1.0, 0.0]
    two = natural_spline(np.array([0.0, 2.0]), np.array([0.0, 1.0]))  # the chord
    assert two(np.array([1.0])).tolist() == [0.5]


def test_natural_spline_is_scipys_to_the_bit():
    # same coefficients and values, bit for bit, as CubicSpline(bc_type="natural"),
    # including knot spacings uneven enough to make LAPACK's dgtsv interchange rows
    from scipy.interpolate import CubicSpline

    rng = np.random.default_rng(3)
    for trial in range(500):
        n = int(rng.integers(2, 20))
        dx = np.exp(rng.uniform(-3.0, 3.0, n - 1)) if trial % 2 else rng.uniform(0.1, 2, n - 1)
        xs = np.concatenate([[0.0], np.cumsum(dx)])
        ys = rng.normal(size=n)
        ref, ours = CubicSpline(xs, ys, bc_type="natural"), natural_spline(xs, ys)
        at = np.linspace(-0.2, xs[-1] + 0.2, 61)
        assert np.array_equal(ours.c, ref.c) and np.array_equal(ours.x, ref.x)
        assert np.array_equal(ours(at), ref(at))


def test_component_labels_are_scipys():
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    assert component_labels(4, np.array([[1, 3]])).tolist() == [0, 1, 2, 1]
    assert component_labels(3, np.zeros((0, 2), dtype=int)).tolist() == [0, 1, 2]
    rng = np.random.default_rng(4)
    for _ in range(300):
        n = int(rng.integers(1, 200))
        pts = rng.uniform(0.0, rng.uniform(1.0, 12.0), size=(n, 2))
        pairs = cKDTree(pts).query_pairs(1.0, output_type="ndarray")
        g = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
        _, ref = connected_components(g, directed=False)
        assert np.array_equal(component_labels(n, pairs), ref)


def test_upper_hull():
    pts = np.array([[0.0, 0.0], [1.0, 0.5], [1.0, 1.0], [2.0, 0.0], [1.5, 0.2]])
    assert upper_hull(pts).tolist() == [[0.0, 0.0], [1.0, 1.0], [2.0, 0.0]]


def test_via_points_of_a_point_obstacle_clear_it_by_c_s():
    c = np.array([[3.0, 0.1]])
    above = via_points(c, 6.0, 0.5, "above")
    below = via_points(c, 6.0, 0.5, "below")
    assert [3.0, 0.6] in np.round(above, 9).tolist()
    assert [3.0, -0.4] in np.round(below, 9).tolist()
    for v in above:
        assert math.hypot(v[0] - 3.0, v[1] - 0.1) == pytest.approx(0.5)


# --------------------------------------------------------------------------- the choice


def _blob(cx, cy, r=0.2, n=9):
    a = np.linspace(math.pi / 2, 3 * math.pi / 2, n)  # the face seen from the start
    return np.column_stack([cx + r * np.cos(a), cy + r * np.sin(a)])


def test_choice_goes_round_the_side_with_less_bending():
    prm = PlanParams()
    p = plan(_blob(3.0, 0.15), (0.0, 0.0), (6.0, 0.0), prm)
    assert p is not None and p.chosen == "below"
    assert p.cost("below") < p.cost("above")
    p = plan(_blob(3.0, -0.15), (0.0, 0.0), (6.0, 0.0), prm)
    assert p is not None and p.chosen == "above"
    # a point obstacle on the line at x = L/2: one via point each side at C_s,
    # cost 48 C_s^2 / L^3 by the formula above
    p = plan(np.array([[3.0, 0.0]]), (0.0, 0.0), (6.0, 0.0), prm)
    assert p.cost("above") == pytest.approx(48 * 0.25 / 216, rel=1e-6)


def test_plan_in_a_rotated_frame_and_no_plan_when_clear():
    th = math.radians(40.0)
    c, s = math.cos(th), math.sin(th)
    blob = _blob(3.0, 0.15) @ np.array([[c, s], [-s, c]])  # rotate points by +40 deg
    p = plan(blob, (0.0, 0.0), (6.0 * c, 6.0 * s), PlanParams())
    assert p.chosen == "below"
    assert p.path.end == pytest.approx((6.0 * c, 6.0 * s))
    assert plan(_blob(3.0, 1.5), (0.0, 0.0), (6.0, 0.0), PlanParams()) is None


def test_planned_path_keeps_c_s_from_the_known_boundary():
    p = plan(_blob(3.0, 0.15, r=0.3, n=15), (0.0, 0.0), (6.0, 0.0), PlanParams())
    pts = p.path.sample(200)
    blob = _blob(3.0, 0.15, r=0.3, n=15)
    d = np.min(np.hypot(pts[:, None, 0] - blob[None, :, 0], pts[:, None, 1] - blob[None, :, 1]))
    assert d >= 0.5 - 0.03


def test_infeasible_side_through_a_wall_is_not_chosen():
    # obstacle just above the line, touching a long wall at y = 1.0 above it:
    # "above" has to pass through the wall
    wall = np.column_stack([np.linspace(0.0, 6.0, 61), np.full(61, 1.0)])
    pts = np.vstack([wall, np.array([[3.0, 0.9], [3.0, 0.7], [3.0, 0.5], [3.0, 0.3]])])
    p = plan(pts, (0.0, 0.0), (6.0, 0.0), PlanParams())
    assert p.chosen == "below"
    above = next(c for c in p.candidates if c.side == "above")
    assert not above.feasible or above.cost > p.cost("below")


def test_several_obstacles_one_spline_round_all():
    pts = np.vstack([_blob(2.0, 0.1), _blob(4.5, -0.1)])
    p = plan(pts, (0.0, 0.0), (7.0, 0.0), PlanParams())
    s = p.path.sample(300)
    for cx, cy in ((2.0, 0.1), (4.5, -0.1)):
        assert np.min(np.hypot(s[:, 0] - cx, s[:, 1] - cy)) > 0.5 + 0.2 - 0.05


def test_plan_in_clutter_goes_below_the_box_and_clears_every_echo():
    # A box face at x = 3 from y = -0.8 to 0.6 with its top edge, walls at y = +-3 and a blob
    # at (6, 1), 1 cm noise. Below, the box's foot at -0.8 is passed at -0.8 - C_s; above,
    # the path must also rise over the blob, so it bends far more (costs 0.178 vs 1.66).
    # (How long a plan takes is measured by tools/bench_controller.py, not here.)
    rng = np.random.default_rng(1)
    box = np.vstack([np.column_stack([np.full(15, 3.0), np.linspace(-0.8, 0.6, 15)]),
                     np.column_stack([np.linspace(3.0, 4.0, 10), np.full(10, 0.6)])])
    walls = np.vstack([np.column_stack([np.linspace(-1, 9, 100), np.full(100, 3.0)]),
                       np.column_stack([np.linspace(-1, 9, 100), np.full(100, -3.0)])])
    pts = np.vstack([box, walls, _blob(6.0, 1.0)])
    pts = pts + rng.normal(0, 0.01, pts.shape)
    p = plan(pts, (0.0, 0.0), (8.0, 0.0), PlanParams())
    assert p is not None and p.obstacles == 4  # box, two walls, blob
    assert p.chosen == "below" and p.cost("below") < 0.5 * p.cost("above")
    s = p.path.sample(400)
    d = np.min(np.hypot(s[:, None, 0] - pts[None, :, 0], s[:, None, 1] - pts[None, :, 1]), 1)
    assert d[s[:, 0] > PlanParams().skip].min() >= 0.5 - 0.02  # C_s, less the 1 cm noise
    at_box = np.interp(3.0, s[:, 0], s[:, 1])
    assert at_box <= -0.8 - 0.5 + 0.03  # round the foot at the safety distance
    assert s[:, 1].min() > -3.0 + 0.5  # and never near the wall below


# --------------------------------------------------------------------------- echo map


def test_lone_beam_echo_on_its_axis():
    pts, rng = place_echoes(_ranges(b2=1.0), BEARINGS, (1.0, 2.0, 0.0), R, MAX, FOV)
    a = math.radians(45.0)
    assert pts[0].tolist() == pytest.approx([1.0 + 1.225 * math.cos(a), 2.0 + 1.225 * math.sin(a)])
    assert rng.tolist() == [1.0]


def test_two_beams_same_range_put_the_echo_in_their_overlap():
    pts, _ = place_echoes(_ranges(b0=2.0, b1=2.0), BEARINGS, (0.0, 0.0, 0.0), R, MAX, FOV)
    # both on the bisector, 11.25 deg, each from its own transducer
    for (px, py), b in zip(pts, (0.0, math.radians(22.5)), strict=True):
        ox, oy = R * math.cos(b), R * math.sin(b)
        assert math.atan2(py - oy, px - ox) == pytest.approx(math.radians(11.25))


def test_shorter_neighbour_puts_the_echo_at_the_cone_edge():
    pts, _ = place_echoes(_ranges(b0=1.0, b1=1.3), BEARINGS, (0.0, 0.0, 0.0), R, MAX, FOV)
    (x0, y0), (x1, y1) = pts
    assert math.atan2(y0, x0 - R) == pytest.approx(0.0)  # beam 0: its neighbour reads longer
    ox, oy = R * math.cos(math.radians(22.5)), R * math.sin(math.radians(22.5))
    assert math.atan2(y1 - oy, x1 - ox) == pytest.approx(math.radians(22.5 - 15.0))


def test_max_range_and_stale_beams_insert_nothing():
    pts, _ = place_echoes(_ranges(), BEARINGS, (0.0, 0.0, 0.0), R, MAX, FOV)
    assert len(pts) == 0
    fresh = np.zeros(16, bool)
    pts, _ = place_echoes(_ranges(b3=1.0), BEARINGS, (0.0, 0.0, 0.0), R, MAX, FOV, fresh)
    assert len(pts) == 0
    pts, _ = place_echoes(_ranges(b3=4.0), BEARINGS, (0.0, 0.0, 0.0), R, MAX, FOV,
                          map_range=3.0)
    assert len(pts) == 0


def _obs(t, pose, ranges, goal=(6.0, 0.0)):
    return Observation(t, np.asarray(ranges, float), BEARINGS, FOV, 0.15, MAX, R,
                       np.ones(16, bool), pose, goal, 0.1)


def test_echo_map_new_cells_and_carving():
    m = EchoMap(map_range=3.0)
    new = m.add(np.array([[2.0, 0.0], [2.01, 0.02]]), np.array([2.0, 2.0]), (0.0, 0.0))
    assert len(new) == 1 and len(m) == 1  # the same 0.1 m cell
    assert m.points()[0] == pytest.approx([2.005, 0.01])
    # a nearer robot whose beam 0 reads 2.5 m through that cell: it is empty
    killed = m.carve(_obs(0.0, (0.5, 0.0, 0.0), _ranges(b0=2.5)))
    assert killed == 1 and len(m) == 0


def test_echo_map_is_bounded():
    m = EchoMap(capacity=100)
    pts = np.column_stack([np.arange(300) * 0.2, np.zeros(300)])
    m.add(pts, np.ones(300), (0.0, 0.0))
    assert len(m) <= 100
    assert m.points()[:, 0].max() > 50.0  # the latest, nearest to the robot, are kept


# --------------------------------------------------------------------------- replanning


def _beam_at(pose_xy, target):
    """A pose (facing the target) and ranges whose beam 0 echoes exactly at target."""
    th = math.atan2(target[1] - pose_xy[1], target[0] - pose_xy[0])
    d = math.hypot(target[0] - pose_xy[0], target[1] - pose_xy[1]) - R
    return (pose_xy[0], pose_xy[1], th), _ranges(b0=d)


def test_detection_plan_then_replan_from_the_robot_pose():
    goal = (6.0, 0.0)
    pl = Planner(PlanParams(), goal, Path.straight((0.0, 0.0), goal))
    pose, r = _beam_at((0.0, 0.0), (3.0, 0.2))
    path, ev = pl.update(_obs(0.0, pose, r), 0.0)
    assert [e["type"] for e in ev] == ["obstacle_detected", "plan"]
    p = ev[1]
    assert p["chosen"] == "below" and {c["side"] for c in p["candidates"]} == {"above", "below"}
    assert all(len(c["points"]) <= 50 for c in p["candidates"])
    json.dumps(ev, allow_nan=False)
    assert path is not None and path.point(0.0) == pytest.approx((0.0, 0.0))
    # the same echo again: nothing new, no replan
    path2, ev2 = pl.update(_obs(1.0, pose, r), 0.2)
    assert path2 is None and not ev2
    # the obstacle turns out to reach down to y = -0.45, right where the path goes
    below = np.array(pl.path.sample(60))
    assert np.min(np.hypot(below[:, 0] - 3.0, below[:, 1] + 0.45)) < 0.4
    pose, r = _beam_at((1.0, -0.1), (3.0, -0.45))
    path3, ev3 = pl.update(_obs(2.0, pose, r), 1.0)
    assert [e["type"] for e in ev3] == ["replan"]
    assert "new echoes" in ev3[0]["reason"]
    assert ev3[0]["start"] == pytest.approx([1.0, -0.1])  # the robot, not the reference
    assert path3.point(0.0) == pytest.approx((1.0, -0.1))
    s = path3.sample(200)
    for target in ((3.0, 0.2), (3.0, -0.45)):
        assert np.min(np.hypot(s[:, 0] - target[0], s[:, 1] - target[1])) > 0.45


def test_replans_are_rate_limited_but_not_lost():
    goal = (6.0, 0.0)
    pl = Planner(PlanParams(), goal, Path.straight((0.0, 0.0), goal), min_interval=0.5)
    pose, r = _beam_at((0.0, 0.0), (3.0, 0.2))
    pl.update(_obs(0.0, pose, r), 0.0)
    pose, r = _beam_at((0.1, 0.0), (3.0, -0.45))
    path, ev = pl.update(_obs(0.1, pose, r), 0.1)
    assert path is None and not ev  # too soon: pending
    path, ev = pl.update(_obs(0.6, pose, _ranges()), 0.1)
    assert path is not None and ev[0]["type"] == "replan"


def _disc(cx: float, cy: float, r: float, n: int = 12) -> list[tuple[float, float]]:
    return [(round(cx + r * math.cos(a), 2), round(cy + r * math.sin(a), 2))
            for a in np.linspace(0.0, 2.0 * math.pi, n, endpoint=False)]


def test_a_side_that_keeps_the_clearance_wins_over_a_cheaper_one_that_does_not():
    """clear_slack (a departure): "above" threads between a pole and a disc at 0.28 m
    (feasible: above 0.5 C_s) for a cost of 0.24; "below" keeps 0.49 m for 3.3. The paper's
    rule (cost alone, clear_slack = inf) takes above; the default takes below."""
    from dataclasses import replace

    pts = np.array(_disc(2.215, 0.985, 0.065) + _disc(3.47, -0.2, 0.34))
    prm = PlanParams(link=1.0)
    p = plan(pts, (0.0, 0.0), (5.0, 0.0), prm)
    assert p is not None
    above = next(c for c in p.candidates if c.side == "above")
    below = next(c for c in p.candidates if c.side == "below")
    assert above.feasible and below.feasible
    assert above.cost < below.cost and above.clearance < prm.c_s - prm.clear_slack
    assert below.clearance >= prm.c_s - prm.clear_slack
    assert p.chosen == "below"
    assert plan(pts, (0.0, 0.0), (5.0, 0.0), replace(prm, clear_slack=math.inf)).chosen == "above"


# --------------------------------------------------------------------------- vague echoes, ties


def test_echo_spread_by_hand():
    """Lateral uncertainty r tan(w): a lone beam keeps the 15 deg between its neighbours'
    cones (w = 7.5 deg), an overlap the 7.5 deg overlap (w = 3.75 deg), a cone-edge guess
    the whole cone (w = 15 deg)."""
    _, _, sig = place_echoes(_ranges(b2=2.0), BEARINGS, (0.0, 0.0, 0.0), R, MAX, FOV,
                             spread=True)
    assert sig.tolist() == pytest.approx([2.0 * math.tan(math.radians(7.5))])  # 0.263 m
    _, _, sig = place_echoes(_ranges(b0=2.0, b1=2.0), BEARINGS, (0.0, 0.0, 0.0), R, MAX, FOV,
                             spread=True)
    assert sig.tolist() == pytest.approx([2.0 * math.tan(math.radians(3.75))] * 2)  # 0.131
    _, _, sig = place_echoes(_ranges(b0=1.0, b1=1.3), BEARINGS, (0.0, 0.0, 0.0), R, MAX, FOV,
                             spread=True)
    assert sig[1] == pytest.approx(1.3 * math.tan(math.radians(15.0)))  # the edge guess


def test_overlap_echo_replaces_the_vague_ones_it_explains():
    m = EchoMap(map_range=3.0)
    robot = (0.0, 0.0)
    m.add(np.array([[2.9, 0.0]]), np.array([2.68]), robot, np.array([0.38]))  # lone beam
    m.add(np.array([[2.88, -0.30]]), np.array([2.66]), robot, np.array([0.19]))  # overlap
    assert m.replaced == 1 and m.points()[0].tolist() == pytest.approx([2.88, -0.30])
    # the lone beam again, 0.42 m above the overlap echo (inside its 15 deg cone at 2.68 m,
    # 2.68 tan 15 + 0.1 = 0.82 m): explained, not inserted, not new
    new = m.add(np.array([[2.9, 0.12]]), np.array([2.68]), robot, np.array([0.38]))
    assert len(new) == 0 and len(m) == 1
    # an echo at another range is not explained by it
    new = m.add(np.array([[2.0, 0.12]]), np.array([1.78]), robot, np.array([0.25]))
    assert len(new) == 1 and len(m) == 2
    # without the rule (vague_ratio = 0) all stay
    m0 = EchoMap(map_range=3.0, vague_ratio=0.0)
    m0.add(np.array([[2.9, 0.0]]), np.array([2.68]), robot, np.array([0.38]))
    m0.add(np.array([[2.88, -0.30]]), np.array([2.66]), robot, np.array([0.19]))
    assert len(m0) == 2


def test_simplify_chain_by_hand():
    from nomad_pymunk.control.viapoints import simplify_chain

    # (1, 0.03) is 0.03 m off the chord (0,0)-(2,0): dropped at tol 0.04, kept at 0.02
    chain = np.array([[0.0, 0.0], [1.0, 0.03], [2.0, 0.0]])
    assert simplify_chain(chain, 0.04).tolist() == [[0.0, 0.0], [2.0, 0.0]]
    assert len(simplify_chain(chain, 0.02)) == 3


def test_arc_samples_do_not_become_knots():
    """A tall obstacle 3 m ahead: one knot per side at its apex, and the side that must
    deviate less costs less (before, three arc samples 0.19 m apart made both cost ~1.25)."""
    pts = np.array([[2.9, y] for y in (-0.42, -0.34, 0.03, 0.12)])
    p = plan(pts, (0.0, 0.0), (6.0, 0.0), PlanParams())
    above = next(c for c in p.candidates if c.side == "above")
    below = next(c for c in p.candidates if c.side == "below")
    assert len(above.knots) == 3 and len(below.knots) == 3
    assert above.knots[1].tolist() == pytest.approx([2.9, 0.62])
    assert above.cost < 0.6 * below.cost < 0.2
    assert p.chosen == "above"


def test_lone_far_echo_on_the_line_does_not_fix_the_side():
    pts, sig = np.array([[2.9, 0.0]]), np.array([2.68 * math.tan(math.radians(7.5))])
    p = plan(pts, (0.0, 0.0), (6.0, 0.0), PlanParams(), sig)
    assert p.tentative and p.cost("above") == pytest.approx(p.cost("below"))
    assert plan(pts, (0.0, 0.0), (6.0, 0.0), PlanParams(), sig, prefer="below").chosen == "below"
    # the same echo 0.3 m off the line, localised to 0.1 m: the side is known
    p = plan(np.array([[2.9, -0.3]]), (0.0, 0.0), (6.0, 0.0), PlanParams(), np.array([0.1]),
             prefer="below")
    assert not p.tentative and p.chosen == "above"


def _pose_for_overlap(robot, target, beam_a, beam_b):
    """A pose at robot whose beams beam_a and beam_b (adjacent) bisect toward target."""
    mid = 0.5 * (BEARINGS[beam_a] + BEARINGS[beam_b])
    if beam_a == 15 and beam_b == 0:
        mid = -math.radians(11.25)
    th = math.atan2(target[1] - robot[1], target[0] - robot[0]) - mid
    return (robot[0], robot[1], th)


@pytest.mark.parametrize("y_pole, side", [(-0.15, "above"), (0.15, "below")])
def test_overlap_echoes_decide_after_a_tentative_tie(y_pole, side):
    """Fig. 2 with a far pole: beam 0 alone hears it 2.9 m ahead, 2.9 deg off the line, so
    its echo goes on the axis, on the line: a tie, taken tentatively. Then two beams
    hear it in their overlap, on the pole's side of the line: the planner re-decides, and
    ends on the side away from the pole, no longer tentative once the overlap's lateral
    uncertainty (r tan 3.75 deg, 0.06 m at 0.9 m) is below the pole's 0.15 m offset."""
    goal = (6.0, 0.0)
    pl = Planner(PlanParams(), goal, Path.straight((0.0, 0.0), goal))
    d = math.hypot(2.9, y_pole) - R
    pl.update(_obs(0.0, (0.0, 0.0, 0.0), _ranges(b0=d), goal), 0.0)
    assert pl.side in ("above", "below") and pl.tentative
    pl.side = "below" if side == "above" else "above"  # the tie went the wrong way
    pair = (15, 0) if y_pole < 0 else (0, 1)
    t = 0.5
    for k in range(4):  # a few scans of the overlap as the robot nears the pole
        robot = (0.5 * (k + 1), 0.0)
        pose = _pose_for_overlap(robot, (2.9, y_pole), *pair)
        dk = math.hypot(2.9 - robot[0], y_pole) - R
        pl.update(_obs(t, pose, _ranges(**{f"b{pair[0]}": dk, f"b{pair[1]}": dk}), goal),
                  0.5 * k)
        t += 0.5
    assert pl.side == side and not pl.tentative


# --------------------------------------------------------------------------- the steps of plan()


def test_blocking_is_distance_to_the_segment():
    from nomad_pymunk.control.planner import _blocking

    # segment (0, 0)-(5, 0), reach 0.55: behind the start 0.5 away, beside it 0.54 and
    # 0.56 away, beyond the goal hypot(0.3, 0.3) = 0.424 away
    loc = np.array([[-0.5, 0.0], [1.0, 0.54], [1.0, -0.56], [5.3, 0.3]])
    assert _blocking(loc, 5.0, 0.55).tolist() == [True, True, False, True]


def _cand(side, cost, clearance, feasible):
    from nomad_pymunk.control.planner import Candidate

    return Candidate(side, cost, clearance, feasible, np.zeros((2, 2)), None)


def test_choose_class_then_cost_and_the_near_tie():
    from nomad_pymunk.control.planner import _choose

    prm = PlanParams()  # C_s 0.5, clear_slack 0.1: the class line is at 0.4 m; tie 15 %
    # the cheaper side passes at 0.3 m, inside C_s - slack: the dearer one at 0.45 m wins
    best, tie = _choose([_cand("above", 1.0, 0.45, True), _cand("below", 0.5, 0.3, True)],
                        prm, None)
    assert (best.side, tie) == ("above", False)
    # costs 1.0 and 0.9: |1.0 - 0.9| = 0.1 <= 0.15 * 1.0, a near-tie; the cheaper unless a
    # side is being driven
    pair = [_cand("above", 1.0, 0.45, True), _cand("below", 0.9, 0.45, True)]
    assert (_choose(pair, prm, None)[0].side, _choose(pair, prm, None)[1]) == ("below", True)
    assert _choose(pair, prm, "above")[0].side == "above"
    # costs 1.0 and 0.8: 0.2 > 0.15, no tie, the side being driven does not count
    pair = [_cand("above", 1.0, 0.45, True), _cand("below", 0.8, 0.45, True)]
    assert (_choose(pair, prm, "above")[0].side, _choose(pair, prm, "above")[1]) == (
        "below", False)
    # both infeasible: the larger clearance, never a tie
    pair = [_cand("above", 0.1, 0.1, False), _cand("below", 5.0, 0.2, False)]
    assert (_choose(pair, prm, "above")[0].side, _choose(pair, prm, "above")[1]) == (
        "below", False)


def _problem(loc, length):
    from nomad_pymunk.control.planner import _PlanProblem
    from nomad_pymunk.control.viapoints import cluster_labels

    labels, tree = cluster_labels(loc, 1.0)
    return _PlanProblem(loc, labels, tree, length, PlanParams())


def test_fit_sorts_the_via_points_and_drops_those_too_near_a_knot():
    prob = _problem(np.array([[1.0, 0.0], [3.0, 0.0]]), 4.0)  # two clusters, 2 m apart
    assert prob.labels.tolist() == [0, 1]
    # seeded via points: 0.05 is within 0.1 m of the start, 2.05 of the knot at 2.0, 3.95
    # of the goal; the rest sorted by x whichever cluster they came from
    prob._vias[(0, "above")] = np.array([[2.05, 0.6], [0.05, 0.3], [3.95, 0.2]])
    prob._vias[(1, "above")] = np.array([[2.0, 0.5]])
    spl, knots = prob.fit([(0, "above"), (1, "above")])
    assert knots.tolist() == [[0.0, 0.0], [2.0, 0.5], [4.0, 0.0]]
    # one via point at x = a, height h: 3 L h^2 / (a^2 (L - a)^2) = 3 * 4 * 0.25 / 16
    assert bending_cost(spl) == pytest.approx(0.1875)
    spl, knots = prob.fit([])  # no via point: the chord, no bending
    assert knots.tolist() == [[0.0, 0.0], [4.0, 0.0]] and bending_cost(spl) == 0.0


def test_score_is_the_least_distance_of_the_scored_samples():
    prob = _problem(np.array([[2.0, 0.3], [0.0, 0.25]]), 4.0)
    spl, _ = prob.fit([])  # y = 0
    samp, clear = prob.score(spl)
    assert samp.shape == (80, 2) and not samp[:, 1].any()
    # the samples nearest x = 2 are 4 * 39 / 79 = 1.975 and 2.025 (80 over 4 m): 0.3011 m
    # from (2, 0.3); the sample at x = 0 is 0.25 m from (0, 0.25) but within the first
    # skip = 0.3 m, not scored; the first scored one, at 4 * 6 / 79 = 0.304, is 0.393 m away
    assert clear == pytest.approx(math.hypot(2.0 - 4.0 * 39 / 79, 0.3))
    # within C_s + margin = 0.55 m of the scored samples: both, the nearer in x first
    assert prob.next_blocker(samp, []) == 1
    assert prob.next_blocker(samp, [(1, "above")]) == 0
    assert prob.next_blocker(samp, [(1, "above"), (0, "below")]) is None


# --------------------------------------------------------------------------- parameters in force

#: ControllerSpec key -> (where it lands, a non-default value, what it becomes there)
_FED = {
    "plan_margin": ("prm.margin", 0.07, 0.07),
    "cluster_link": ("prm.link", 1.3, 1.3),
    "plan_lateral": ("prm.lateral", 3.5, 3.5),
    "plan_max_obstacles": ("prm.max_obstacles", 3, 3),
    "plan_feasible_fraction": ("prm.feasible_frac", 0.6, 0.6),
    "plan_skip": ("prm.skip", 0.25, 0.25),
    "plan_samples": ("prm.n_samples", 60, 60),
    "plan_clear_slack": ("prm.clear_slack", 0.2, 0.2),
    "plan_tie": ("prm.tie", 0.1, 0.1),
    "echo_cell": ("echo_map.cell", 0.15, 0.15),
    "echo_capacity": ("echo_map.capacity", 3000, 3000),
    "echo_replace_cone_deg": ("echo_map.tan_half", 10.0, math.tan(math.radians(10.0))),
    "echo_same_abs": ("prm.echo_same_abs", 0.04, 0.04),
    "echo_same_rel": ("prm.echo_same_rel", 0.03, 0.03),
    "echo_face_margin": ("prm.echo_face_margin", 0.03, 0.03),
    "echo_hedge_step": ("prm.echo_hedge_step", 0.2, 0.2),
    "echo_hedge_memory": ("prm.echo_hedge_memory", 0.8, 0.8),
    "carve_tol_abs": ("prm.carve_tol_abs", 0.06, 0.06),
    "carve_tol_rel": ("prm.carve_tol_rel", 0.04, 0.04),
    "echo_vague_ratio": ("echo_map.vague_ratio", 0.4, 0.4),
    "replan_min_interval": ("min_interval", 0.7, 0.7),
    "replan_eval_interval": ("eval_interval", 1.5, 1.5),
    "replan_tolerance": ("replan_tolerance", 0.15, 0.15),
    "switch_ratio": ("switch_ratio", 0.6, 0.6),
    "map_range": ("map_range", 2.5, 2.5),
}


def _planner_of(**controller):
    from nomad_pymunk.control.base import Limits
    from nomad_pymunk.control.hybrid import HybridController
    from nomad_pymunk.worldfile import ControllerSpec

    lim = Limits(max_speed=0.508, max_steer_rate=0.785, max_accel=0.762,
                 max_steer_accel=0.524, radius=R)
    ctl = HybridController("fused", ControllerSpec(**controller), lim, (0.0, 0.0), (6.0, 0.0))
    obs = Observation(0.0, np.full(16, MAX), BEARINGS, FOV, 0.15, MAX, R, np.ones(16, bool),
                      (0.0, 0.0, 0.0), (6.0, 0.0), 0.1)
    ctl.act(obs)
    return ctl.planner


def test_every_planner_setting_is_fed_from_the_world():
    pl = _planner_of(**{k: v for k, (_, v, _) in _FED.items()})
    for key, (where, _, want) in _FED.items():
        obj = pl
        for part in where.split("."):
            obj = getattr(obj, part)
        assert obj == pytest.approx(want), key
    # and every PlanParams field is one of them (c_s is safety_distance; the echo map's
    # cell, capacity and cone are checked in the echo map built from them)
    fed = {where.split(".")[1] for where, _, _ in _FED.values() if where.startswith("prm.")}
    assert set(PlanParams.__dataclass_fields__) - fed == {
        "c_s", "echo_cell", "echo_capacity", "echo_half_cone"}
    assert pl.prm.echo_half_cone == pytest.approx(math.radians(10.0))


def test_the_defaults_are_the_former_constants():
    pl = _planner_of()
    assert pl.prm == PlanParams(c_s=0.5, link=1.0)
    assert (pl.min_interval, pl.eval_interval, pl.vague_ratio) == (0.5, 1.0, 0.5)
    em = pl.echo_map
    assert (em.cell, em.capacity, em.tan_half) == (0.1, 4000, math.tan(math.radians(15.0)))


def test_the_settings_in_force_are_in_the_summary():
    from nomad_pymunk.sim import run_world
    from nomad_pymunk.worldfile import from_dict

    spec = from_dict({"name": "t", "robot": {"start": [0, 0], "goal": [1.0, 0]},
                      "sim": {"time_limit": 1.0}, "controller": {"plan_tie": 0.2}})
    params = run_world(spec, 0)["params"]["controller"]
    assert set(_FED) <= set(params)
    assert params["plan_tie"] == 0.2 and params["echo_capacity"] == 4000


def test_echo_placement_tolerance_reaches_place_echoes():
    # beams 0 and 1 (axes 0 and 22.5 deg) read 2.00 and 2.03 m: the same echo within the
    # default 0.03 + 0.02 r = 0.07 m, and (30 mm longer than one point allows) a face, so
    # beam 0's echo goes to the face's foot, 0.69 deg off its axis; with no tolerance beam 0
    # is a lone beam, its echo on its axis (beam 1's, a guess at its cone's edge toward
    # beam 0, is at 9.0 deg from the centre either way)
    def beam0_bearing(**controller):
        pl = _planner_of(**controller)
        obs = Observation(0.1, _ranges(b0=2.0, b1=2.03), BEARINGS, FOV, 0.15, MAX, R,
                          np.ones(16, bool), (0.0, 0.0, 0.0), (6.0, 0.0), 0.1)
        pl.update(obs, 0.0)
        b = np.degrees(np.arctan2(*pl.echo_map.points()[:, ::-1].T))
        return float(b.min())

    assert beam0_bearing() > 0.5
    assert beam0_bearing(echo_same_abs=0.0, echo_same_rel=0.0) == pytest.approx(0.0, abs=1e-9)


@pytest.mark.parametrize("sigma, carved", [(0.05, True), (0.2, False)])
def test_carving_needs_the_cells_uncertainty_inside_the_cone(sigma, carved):
    """A cell 1.5 m from the robot, 12 deg off beam 0's axis (half-cone 15 deg), beam 0
    reading 2.5 m through it: with sigma 0.05 m (1.9 deg at 1.5 m) all of where its echo
    may be is in the cone, and it is carved; with sigma 0.2 m (7.6 deg, counted up to an
    overlap echo's 3.75 deg) part of it is outside, the reading does not show it empty, and
    it stays."""
    a = math.radians(12.0)
    p = (0.5 + 1.5 * math.cos(a), 1.5 * math.sin(a))
    m = EchoMap(map_range=3.0)
    m.add(np.array([p]), np.array([math.hypot(*p)]), (0.0, 0.0), np.array([sigma]))
    assert len(m) == 1
    killed = m.carve(_obs(0.0, (0.5, 0.0, 0.0), _ranges(b0=2.5)))
    assert killed == (1 if carved else 0) and len(m) == (0 if carved else 1)
