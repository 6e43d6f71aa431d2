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


# --- Thin polygons: the nearest echo in the cone, whatever the outline ----------------------

HALF = math.radians(15.0)  # half cone, rad
QUANTUM = 0.0254  # the Nomad's 1-inch resolution, m


def _at(rng: float, offset_deg: float) -> tuple[float, float]:
    """World point ``rng`` m from beam 0's transducer (R, 0), ``offset_deg`` off its axis."""
    a = math.radians(offset_deg)
    return R + rng * math.cos(a), rng * math.sin(a)


def _rect(cx: float, cy: float, length: float, width: float, angle_deg: float) -> dict:
    """A length x width m rectangle centred on (cx, cy), long side at angle_deg to +x."""
    a = math.radians(angle_deg)
    ux, uy, vx, vy = math.cos(a), math.sin(a), -math.sin(a), math.cos(a)
    hl, hw = length / 2, width / 2
    return {"polygon": [[cx + sx * hl * ux + sy * hw * vx, cy + sx * hl * uy + sy * hw * vy]
                        for sx, sy in ((-1, -1), (1, -1), (1, 1), (-1, 1))]}


def _nearest_in_wedge(polygon: list[list[float]], widen: float = 0.0) -> float:
    """Oracle: distance (m) from beam 0's transducer to the polygon clipped to its +-15 deg
    wedge, by shapely (the wedge as a 20 m triangle: straight sides, nothing is that far),
    optionally widened by ``widen`` m all round (the sub-rays' sweep radius)."""
    from shapely.geometry import Point, Polygon

    far = 20.0
    wedge = Polygon([(R, 0.0), (R + far * math.cos(HALF), -far * math.sin(HALF)),
                     (R + far * math.cos(HALF), far * math.sin(HALF))]).buffer(widen)
    return Polygon(polygon).intersection(wedge).distance(Point(R, 0.0))


@pytest.mark.parametrize("rng", [1.0, 2.0, 3.0, 4.5, 6.0])
@pytest.mark.parametrize("offset_deg", [3.75, -5.5, 11.0, -11.0])
def test_square_pole_between_sub_rays_reads_its_nearest_corner(rng, offset_deg):
    # Sub-rays at 0, +-7.5, +-15 deg: 3.75 and 11 deg lie midway between two of them, where
    # at 3 m the thick corridors leave 0.29 m gaps. A 5 cm axis-aligned square wholly in the
    # cone echoes from its point nearest the transducer, here a corner:
    # hypot(|dx| - h, |dy| - h) for its centre (dx, dy) from the transducer.
    h = 0.025
    cx, cy = _at(rng, offset_deg)
    dx, dy = cx - R, cy
    for sx in (-1, 1):  # precondition: every corner inside the cone
        for sy in (-1, 1):
            assert abs(math.atan2(dy + sy * h, dx + sx * h)) < HALF
    expected = math.hypot(abs(dx) - h, abs(dy) - h)
    obs = scan(world([box(cx - h, cy - h, cx + h, cy + h)]))
    assert obs.ranges[0] == pytest.approx(expected, abs=1e-6)  # exact, far inside 1 inch


@pytest.mark.parametrize("rng", [1.0, 2.0, 3.0, 4.5, 6.0])
@pytest.mark.parametrize("offset_deg", [3.75, -11.0])
def test_diamond_pole_between_sub_rays(rng, offset_deg):
    # The same 5 cm square turned 45 deg: a corner points at the transducer or an edge faces it.
    cx, cy = _at(rng, offset_deg)
    pole = _rect(cx, cy, 0.05, 0.05, 45.0)
    obs = scan(world([pole]))
    assert obs.ranges[0] == pytest.approx(_nearest_in_wedge(pole["polygon"]), abs=1e-6)


@pytest.mark.parametrize("rng", [1.0, 2.0, 3.0, 4.5, 6.0])
@pytest.mark.parametrize("offset_deg", [3.75, -11.0, 13.0])
def test_slanted_thin_plate_reads_its_nearest_point_in_the_cone(rng, offset_deg):
    # 40 cm x 1 cm at 30 deg to the axis; at 13 deg off the axis it sticks out of the cone,
    # so the nearest point in the wedge is where the plate crosses the cone's edge.
    # Where the plate passes just outside the cone's edge, within the edge sub-ray's 5 cm
    # sweep, that sub-ray meets it there, a little nearer (at 1 m, -11 deg: 0.886 m against
    # 0.921 m in the wedge); elsewhere the reading is the wedge's exact nearest point.
    cx, cy = _at(rng, offset_deg)
    plate = _rect(cx, cy, 0.4, 0.01, 30.0)
    expected = _nearest_in_wedge(plate["polygon"])
    widened = _nearest_in_wedge(plate["polygon"], widen=0.05)
    assert expected < 6.5
    got = scan(world([plate])).ranges[0]
    assert widened - 1e-6 <= got <= expected + 1e-6
    if (offset_deg, rng) != (-11.0, 1.0):
        assert got == pytest.approx(expected, abs=1e-6)


@pytest.mark.parametrize("rng", [1.0, 2.0, 3.0, 4.5, 6.0])
@pytest.mark.parametrize("offset_deg", [3.75, -5.5, 11.0])
def test_edge_on_plate_reads_its_near_edge(rng, offset_deg):
    # 40 cm x 1 cm pointing radially at the transducer: its 1 cm near end faces it squarely
    # rng m away, and no sub-ray can meet it.
    a = math.radians(offset_deg)
    cx, cy = _at(rng + 0.2, offset_deg)
    plate = _rect(cx, cy, 0.4, 0.01, offset_deg)
    assert abs(math.atan2(cy, cx - R) - a) < 1e-12
    obs = scan(world([plate]))
    assert obs.ranges[0] == pytest.approx(rng, abs=1e-6)


@pytest.mark.parametrize("rng", [1.0, 2.0, 3.0, 4.5, 6.0])
@pytest.mark.parametrize("offset_deg", [3.75, -11.0])
def test_round_pole_between_sub_rays_at_every_range(rng, offset_deg):
    a = math.radians(offset_deg)
    obs = scan(world([circle(R + rng * math.cos(a), rng * math.sin(a), 0.025)]))
    assert obs.ranges[0] == pytest.approx(rng - 0.025, abs=1e-6)


@pytest.mark.parametrize("offset_deg", [17.5, -17.5, 30.0, 90.0, 180.0])
def test_square_pole_outside_the_cone_is_not_heard_by_that_beam(offset_deg):
    # At 3 m, 17.5 deg off the axis the square (0.67 deg across) lies 2.5 deg outside the
    # cone: 0.1 m beyond the edge sub-ray, farther than its 5 cm sweep radius.
    h = 0.025
    cx, cy = _at(3.0, offset_deg)
    obs = scan(world([box(cx - h, cy - h, cx + h, cy + h)]))
    assert obs.ranges[0] == 6.5


def test_a_box_far_off_the_cone_is_not_heard():
    obs = scan(world([box(1.0, 2.0, 1.3, 2.3)]))  # 60 deg off beam 0's axis
    assert obs.ranges[0] == 6.5
    assert obs.ranges[3] < 6.5  # beam 3 (67.5 deg) hears it


def test_a_square_pole_behind_a_wall_is_not_heard():
    h = 0.025
    cx, cy = _at(3.0, 3.75)
    obs = scan(world([box(2.0, -1.0, 2.1, 1.0), box(cx - h, cy - h, cx + h, cy + h)]))
    assert obs.ranges[0] == pytest.approx(2.0 - R, abs=0.01)


def test_a_square_pole_is_not_heard_through_a_wall_that_gives_no_echo():
    # The specular wall of test_specular_wall... (no echo with noise on) in front of a square
    # pole 3 m out, 3.75 deg off the axis: the wall hides the pole, the beam reads max range.
    t, n = math.tan(math.radians(30.0)), (0.05, -0.0866)
    a, b = (-1.0, -3.0 * t), (6.0, 4.0 * t)
    wall = {"polygon": [list(a), list(b), [b[0] + n[0], b[1] + n[1]],
                        [a[0] + n[0], a[1] + n[1]]]}
    h = 0.025
    cx, cy = _at(3.0, 3.75)
    pole = box(cx - h, cy - h, cx + h, cy + h)
    alone = world([pole], noise=True, sonar={"dropout": 0.0})
    assert scan(alone).ranges[0] == pytest.approx(math.hypot(cx - R - h, cy - h), abs=0.15)
    hidden = world([wall, pole], noise=True, sonar={"dropout": 0.0})
    assert scan(hidden).ranges[0] == 6.5


def test_corner_of_a_square_pole_echoes_with_noise_on():
    # With noise on, a corner echoes whatever the angle (a corner reflector), so the square
    # pole between sub-rays is heard at its nearest corner, to within ~1% + 1 inch.
    h = 0.025
    cx, cy = _at(4.5, 11.0)
    spec = world([box(cx - h, cy - h, cx + h, cy + h)], noise=True, sonar={"dropout": 0.0})
    sim = Simulation(spec, 0, "go-to-goal")
    reads = np.array([sim.observe().ranges[0] for _ in range(20)])
    expected = math.hypot(cx - R - h, cy - h)
    assert np.all(np.abs(reads - expected) < 0.05 * expected + QUANTUM)


def test_a_thin_plate_face_beyond_the_specular_angle_gives_no_echo():
    # Noise on: a 1 cm plate at 30 deg to the beam axis, crossing it 2 m out, its ends
    # outside the cone (it meets the -15 deg edge 0.73 m and the +15 deg edge 2 m along
    # from the axis, by the sine rule). Every point of it in the cone is seen 45..75 deg
    # from the face normal: no echo, and no corner in the cone to echo instead. With
    # noise off it is heard near where it crosses the -15 deg edge (1.41 m; the edge
    # sub-ray's 5 cm sweep meets it 3.5 cm nearer, just outside the cone).
    d = (math.cos(math.radians(30.0)), math.sin(math.radians(30.0)))
    cx, cy = R + 2.0 + 0.634 * d[0], 0.634 * d[1]
    plate = _rect(cx, cy, 3.4, 0.01, 30.0)
    assert _nearest_in_wedge(plate["polygon"]) == pytest.approx(
        2.0 * math.sin(math.radians(30)) / math.sin(math.radians(135)), abs=0.01)
    assert 1.3 < scan(world([plate])).ranges[0] < 1.45
    noisy = world([plate], noise=True, sonar={"dropout": 0.0})
    assert scan(noisy).ranges[0] == 6.5


@pytest.mark.parametrize("heading_deg, beam", [(37.0, 0), (90.0, 5), (-120.0, 11), (200.0, 3)])
def test_square_pole_heard_by_any_beam_at_any_heading(heading_deg, beam):
    # Beam `beam` of a turned robot, a 5 cm square 3 m from its transducer, 3.75 deg off its
    # axis (midway between two sub-rays): every other beam's cone misses it or reads it too.
    axis = math.radians(heading_deg + 22.5 * beam)
    tx, ty = R * math.cos(axis), R * math.sin(axis)
    a = axis + math.radians(3.75)
    cx, cy = tx + 3.0 * math.cos(a), ty + 3.0 * math.sin(a)
    h = 0.025
    # The square's nearest point: the transducer clamped into it, a corner here.
    nx, ny = min(max(tx, cx - h), cx + h), min(max(ty, cy - h), cy + h)
    expected = math.hypot(nx - tx, ny - ty)
    obs = scan(world([box(cx - h, cy - h, cx + h, cy + h)]), heading_deg=heading_deg)
    assert obs.ranges[beam] == pytest.approx(expected, abs=QUANTUM)
    assert obs.ranges[(beam + 8) % 16] == 6.5  # the opposite beam


def test_sequential_firing_hears_the_square_pole_when_its_beam_fires():
    h = 0.025
    cx, cy = _at(3.0, 3.75)
    spec = world([box(cx - h, cy - h, cx + h, cy + h)], sonar={"firing": "sequential"})
    sim = Simulation(spec, 0, "go-to-goal")
    obs = sim.observe()  # group 0 holds beam 0
    assert obs.fresh[0]
    assert obs.ranges[0] == pytest.approx(math.hypot(cx - R - h, cy - h), abs=1e-6)


@pytest.mark.parametrize("rng, offset_deg", [(2.0, 3.75), (4.5, -11.0)])
def test_thin_concave_bracket_reads_its_nearest_point_in_the_cone(rng, offset_deg):
    # An L of 1 cm thick, 30 cm arms (split into convex pieces for pymunk), its corner
    # toward the transducer: its hull (0.21 m across) is thin, so the exact geometry hears it.
    cx, cy = _at(rng, offset_deg)
    t, a = 0.01, 0.3
    bracket = {"polygon": [[cx, cy], [cx + a, cy], [cx + a, cy + t], [cx + t, cy + t],
                           [cx + t, cy + a], [cx, cy + a]]}
    expected = _nearest_in_wedge(bracket["polygon"])
    assert scan(world([bracket])).ranges[0] == pytest.approx(expected, abs=1e-6)


def test_thin_means_narrower_than_the_widest_gap_between_corridors():
    from nomad_pymunk.sim.sonar import corridor_gap, min_width

    # 2 D sin(spacing/2 - asin(r / D)) with D = 6.5 m, spacing 7.5 deg, r = 0.05 m.
    d, half, r = 6.5, math.radians(3.75), 0.05
    assert corridor_gap(d, 2 * half, r) == pytest.approx(2 * d * math.sin(half - math.asin(r / d)))
    assert corridor_gap(d, 2 * half, r) == pytest.approx(0.7504, abs=1e-4)
    assert corridor_gap(d, math.inf, r) == math.inf  # one sub-ray: everything is thin
    plate = _rect(1.0, 2.0, 0.4, 0.01, 30.0)["polygon"]
    assert min_width([tuple(p) for p in plate]) == pytest.approx(0.01)
    # A triangle's least width is its height over its longest side: 2 * area / longest.
    assert min_width([(0, 0), (1, 0), (0.1, 2)]) == pytest.approx(2.0 / math.hypot(0.9, 2.0))
    ring = Simulation(world([box(2, -1, 2.7, -0.3), box(2, 1, 2.8, 1.8)]), 0, "go-to-goal").sonar
    assert len(ring._thin_r) == 1  # the 0.7 m box only; the 0.8 m box keeps the sub-rays


def test_many_thin_polygons_take_the_range_cut_and_still_hear_the_near_one():
    # Beyond 64 thin pieces the scan first drops those out of reach; 80 far posts (10 m
    # behind the robot) and one square pole 3 m out, 3.75 deg off beam 0's axis.
    h = 0.025
    far = [box(-10.0 - 0.2 * i, -h, -10.0 - 0.2 * i + 2 * h, h) for i in range(80)]
    cx, cy = _at(3.0, 3.75)
    obs = scan(world(far + [box(cx - h, cy - h, cx + h, cy + h)]))
    assert obs.ranges[0] == pytest.approx(math.hypot(cx - R - h, cy - h), abs=1e-6)


def test_min_width_is_that_of_the_hull_shapely_builds_from_point_objects():
    """min_width builds its hull from the coordinate array in one call; the reference builds
    it through MultiPoint(list) as it did before: equal on random clouds of every scale,
    repeated points and collinear points (width 0)."""
    from shapely import MultiPoint

    from nomad_pymunk.sim.sonar import min_width

    def reference(points):
        hull = MultiPoint(points).convex_hull
        if hull.geom_type != "Polygon":
            return 0.0
        ring = list(hull.exterior.coords)[:-1]
        best = math.inf
        for (ax, ay), (bx, by) in zip(ring, ring[1:] + ring[:1], strict=True):
            ex, ey = bx - ax, by - ay
            if math.hypot(ex, ey) > 0.0:
                best = min(best, max(abs((px - ax) * ey - (py - ay) * ex) for px, py in ring)
                           / math.hypot(ex, ey))
        return best

    rng = np.random.default_rng(1)
    clouds = [[(0.0, 0.0), (1.0, 1.0), (2.0, 2.0)], [(0.5, 0.5)] * 3]
    for _ in range(200):
        n = int(rng.integers(1, 40))
        clouds.append([tuple(map(float, p))
                       for p in rng.normal(0, rng.choice([1e-3, 1.0, 100.0]), (n, 2))])
    for pts in clouds:
        assert min_width(pts) == reference(pts)
