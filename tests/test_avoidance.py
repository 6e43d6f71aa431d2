"""Reactive avoidance, eq. (2)-(3), against values worked out by hand."""

import math

import pytest

from nomad_pymunk.control.avoidance import (
    omega_oa,
    point_heading,
    ring_avoidance,
    tangent_bound,
    tangential_heading,
    w_oa,
)

D_OA, EPS, C_OA = 1.0, 0.05, 0.9
BEARINGS = [math.radians(22.5 * i) for i in range(16)]
MAX = 6.5
TURRET = 0.225


def test_w_oa_inside_and_outside():
    assert w_oa(0.5, D_OA, EPS) == pytest.approx(0.5 / 0.55**3)  # (1 - .5)/(.5 + .05)^3
    assert w_oa(0.5, D_OA, EPS) == pytest.approx(3.005259, rel=1e-6)
    assert w_oa(0.0, D_OA, EPS) == pytest.approx(8000.0)  # 1/0.05^3
    assert w_oa(0.8, D_OA, EPS) == pytest.approx(0.2 / 0.614125)  # 0.85^3 = 0.614125
    assert w_oa(1.0, D_OA, EPS) == 0.0
    assert w_oa(1.7, D_OA, EPS) == 0.0


def test_point_heading_points_away_from_the_obstacle():
    assert abs(point_heading(0.0, 0.0, 1.0, 0.0)) == pytest.approx(math.pi)
    assert point_heading(0.0, 0.0, 0.0, 1.0) == pytest.approx(-math.pi / 2)
    assert point_heading(2.0, 2.0, 1.0, 1.0) == pytest.approx(math.pi / 4)


def test_omega_oa_wraps_the_heading_error():
    assert omega_oa(0.9, 2.0, math.pi / 2, 0.0) == pytest.approx(0.9 * 2.0 * math.pi / 2)
    # 3.0 - (-3.0) = 6.0 rad is -0.28319 rad the short way round
    assert omega_oa(0.9, 1.0, 3.0, -3.0) == pytest.approx(0.9 * (6.0 - 2 * math.pi))


def _ranges(**echo):
    r = [MAX] * 16
    for k, v in echo.items():
        r[int(k[1:])] = v
    return r


def test_ring_single_echo_on_the_left_turns_right():
    # beam 4 looks left (90 deg); range 0.275 from the rim is d = 0.5 from the centre
    av = ring_avoidance(_ranges(b4=0.275), BEARINGS, 0.0, TURRET, MAX, D_OA, EPS, C_OA)
    assert av.d == pytest.approx(0.5)
    assert av.phi_tilde == pytest.approx(-math.pi / 2)
    assert av.w == pytest.approx(0.5 / 0.55**3)
    assert av.omega == pytest.approx(0.9 * (0.5 / 0.55**3) * (-math.pi / 2))


def test_ring_weighted_vector_sum_of_two_echoes():
    # ahead at d = 0.5 (W1 = 3.005259), left at d = 0.8 (W2 = 0.325666); the sum of the
    # away vectors is (-W1, -W2), so phi_tilde = -pi + atan(W2/W1) = -3.033657 rad
    av = ring_avoidance(_ranges(b0=0.275, b4=0.575), BEARINGS, 0.0, TURRET, MAX, D_OA, EPS,
                        C_OA)
    w1, w2 = 3.005259, 0.325666
    assert av.phi_tilde == pytest.approx(-math.pi + math.atan(w2 / w1), abs=1e-5)
    assert av.phi_tilde == pytest.approx(-3.033657, abs=1e-5)
    assert av.d == pytest.approx(0.5)
    assert av.omega == pytest.approx(0.9 * w1 * -3.033657, rel=1e-5)


def test_ring_heading_is_in_the_odometry_frame():
    # the same echo with the robot facing +y: the echo is at -x, away is +x (0 rad)
    av = ring_avoidance(_ranges(b4=0.275), BEARINGS, math.pi / 2, TURRET, MAX, D_OA, EPS, C_OA)
    assert av.phi_tilde == pytest.approx(0.0, abs=1e-12)
    assert av.omega == pytest.approx(0.9 * (0.5 / 0.55**3) * (-math.pi / 2))


def test_ring_ignores_max_range_and_far_echoes():
    av = ring_avoidance(_ranges(), BEARINGS, 0.0, TURRET, MAX, D_OA, EPS, C_OA)
    assert av.omega == 0.0 and math.isinf(av.d)
    av = ring_avoidance(_ranges(b2=1.5), BEARINGS, 0.0, TURRET, MAX, D_OA, EPS, C_OA)
    assert av.omega == 0.0 and av.d == pytest.approx(1.725) and math.isnan(av.phi_tilde)


def test_ring_braking_curve_limits_the_rate():
    av = ring_avoidance(_ranges(b4=0.275), BEARINGS, 0.0, TURRET, MAX, D_OA, EPS, C_OA,
                        brake_accel=0.25)
    assert av.omega == pytest.approx(-math.sqrt(2 * 0.25 * math.pi / 2))


# --------------------------------------------------------------------------- tangential bound
# (a departure, see control/avoidance.py; tangent = 0 is eq. (3))

def test_tangent_bound_fades_inside_the_safety_distance():
    beta = math.radians(90.0)
    assert tangent_bound(0.7, beta, 0.5, 0.1) == pytest.approx(beta)
    assert tangent_bound(0.5, beta, 0.5, 0.1) == pytest.approx(beta)
    assert tangent_bound(0.45, beta, 0.5, 0.1) == pytest.approx(beta / 2)  # halfway down
    assert tangent_bound(0.4, beta, 0.5, 0.1) == 0.0
    assert tangent_bound(0.2, beta, 0.5, 0.1) == 0.0
    assert tangent_bound(0.7, 0.0, 0.5, 0.1) == 0.0


def test_tangential_heading_by_hand():
    b90 = math.radians(90.0)
    # reference point within the bound of the away direction: head for it
    assert tangential_heading(math.radians(-90), math.radians(-30), b90) == pytest.approx(
        math.radians(-30))
    # away = -126 deg (a bump corner ahead-left), reference point straight ahead (0 deg):
    # 126 deg apart, clamped to -126 + 90 = -36 deg (the tangent), not the paper's -126 deg
    assert tangential_heading(math.radians(-126), 0.0, b90) == pytest.approx(math.radians(-36))
    # the other way round, across the +-pi cut: away 170 deg, reference -100 deg (90 deg
    # the short way) -> -100 deg; with a 45 deg bound -> 170 + 45 = 215 = -145 deg
    assert tangential_heading(math.radians(170), math.radians(-100), b90) == pytest.approx(
        math.radians(-100))
    assert tangential_heading(math.radians(170), math.radians(-100),
                              math.radians(45)) == pytest.approx(math.radians(-145))
    # neutral: eq. (3)
    assert tangential_heading(1.0, 0.0, 0.0) == 1.0
    assert tangential_heading(1.0, math.nan, b90) == 1.0


def test_ring_with_tangent_zero_is_the_paper_and_with_a_bound_slides_past():
    # one echo at bearing 45 deg (ahead-left), 0.475 m from the rim: d = 0.7 m
    r = _ranges(b2=0.475)
    paper = ring_avoidance(r, BEARINGS, 0.0, TURRET, MAX, D_OA, EPS, C_OA)
    same = ring_avoidance(r, BEARINGS, 0.0, TURRET, MAX, D_OA, EPS, C_OA, 0.0, 0.0, 0.0)
    assert same == paper
    assert paper.phi_tilde == pytest.approx(math.radians(-135))
    bound = ring_avoidance(r, BEARINGS, 0.0, TURRET, MAX, D_OA, EPS, C_OA, 0.0, 0.0,
                           math.radians(90), 0.5, 0.1)
    assert bound.phi_tilde == pytest.approx(math.radians(-45))  # the tangent, -135 + 90
    w = (1.0 - 0.7) / 0.75**3
    assert bound.omega == pytest.approx(C_OA * w * math.radians(-45))
    # inside C_s - band the paper's repulsion is untouched: d = 0.35 m
    r = _ranges(b2=0.125)
    near = ring_avoidance(r, BEARINGS, 0.0, TURRET, MAX, D_OA, EPS, C_OA, 0.0, 0.0,
                          math.radians(90), 0.5, 0.1)
    assert near.phi_tilde == pytest.approx(math.radians(-135))


def test_the_tangential_bound_engages_only_after_a_sustained_fight():
    """The bound's trigger (a departure, control/hybrid.py): eq. (2)'s rate and the path
    following's must have had opposite signs for ``oa_tangent_delay`` s while an echo is
    inside d_OA; a quick pass (Fig. 5) never engages it; once engaged it holds until no echo
    is inside d_OA."""
    from nomad_pymunk.control.base import Limits
    from nomad_pymunk.control.hybrid import HybridController
    from nomad_pymunk.worldfile import ControllerSpec

    lim = Limits(max_speed=0.508, max_steer_rate=math.radians(45), max_accel=0.762,
                 max_steer_accel=math.radians(30), radius=0.225)
    spec = ControllerSpec(oa_tangent=90.0, oa_tangent_delay=2.5)
    hc = HybridController("fused", spec, lim)
    assert hc.oa_delay == 2.5 and hc.oa_tangent == pytest.approx(math.pi / 2)
    dt = 0.1
    # fighting for 2.4 s, then agreeing: the count resets, no engagement
    assert not any(hc._fighting(0.7, -0.5, 0.5, dt) for _ in range(24))
    assert not hc._fighting(0.7, 0.5, 0.5, dt) and hc._fight == 0.0
    # fighting for 2.5 s engages it; it then holds while the two agree, inside d_OA
    on = [hc._fighting(0.7, -0.5, 0.5, dt) for _ in range(26)]
    assert not any(on[:24]) and all(on[25:])
    assert hc._fighting(0.7, 0.5, 0.5, dt) and hc._fighting(0.9, 0.0, 0.0, dt)
    # leaving d_OA releases it
    assert not hc._fighting(1.0, 0.0, 0.5, dt) and hc._fight == 0.0
    assert not hc._fighting(0.7, -0.5, 0.5, dt)
