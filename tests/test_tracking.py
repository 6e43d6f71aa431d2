"""Path following, section 4: eq. (13) and eq. (15) against hand-computed values."""

import math

import pytest

from nomad_pymunk.control.tracking import Path, Tracker, brake_shape, s_dot, steady_lag, steer

# f(x) = 0.1 x^2 as one cubic piece (a, b, c, d) = (0, 0.1, 0, 0), axis along +x
PARABOLA = Path(0.0, 0.0, 0.0, 5.0, (0.0,), ((0.0, 0.1, 0.0, 0.0),))


def test_path_eval_on_a_known_curve():
    p, q, dp, dq, ddp, ddq = PARABOLA.eval(2.0)
    assert (p, q) == pytest.approx((2.0, 0.4))
    assert (dp, dq) == pytest.approx((1.0, 0.4))  # q' = 0.2 s
    assert (ddp, ddq) == pytest.approx((0.0, 0.2))
    # rotated by 90 deg and moved: x = 1 - f, y = 2 + s
    rot = Path(1.0, 2.0, math.pi / 2, 5.0, PARABOLA.breaks, PARABOLA.coeffs)
    p, q, dp, dq, _, _ = rot.eval(2.0)
    assert (p, q) == pytest.approx((1.0 - 0.4, 2.0 + 2.0))
    assert (dp, dq) == pytest.approx((-0.4, 1.0))


def test_straight_path():
    path = Path.straight((1.0, 1.0), (4.0, 5.0))
    assert path.length == pytest.approx(5.0)
    assert path.point(2.5) == pytest.approx((2.5, 3.0))
    assert path.end == pytest.approx((4.0, 5.0))


def test_eq13_reference_speed():
    # straight path: |p'| = 1, s_dot = c exp(-alpha rho) v0 = 1.5 * e^-1 * 0.3
    assert s_dot(1.5, 2.0, 0.3, 0.5, math.cos(0.3), math.sin(0.3)) == pytest.approx(
        0.45 * 0.36787944117)
    # the parabola at s = 2: |p'| = sqrt(1 + 0.16) = 1.0770330
    _, _, dp, dq, _, _ = PARABOLA.eval(2.0)
    assert s_dot(1.0, 2.0, 0.3, 0.25, dp, dq) == pytest.approx(
        0.3 * 0.60653065971 / 1.07703296143)


def test_eq15_known_configuration():
    # reference (1, 0) on the x axis, moving along +x; robot at (0.5, -0.5) facing +x.
    # dx = dy = 0.5, rho = 0.70710678, v = gamma rho; s_dot = 0.3 exp(-2 rho) = 0.07293502
    # dx_dot = 1 * s_dot - v = -0.63417176, dy_dot = 0
    # phi_d_dot = (dx dy_dot - dy dx_dot)/rho^2 = 0.5 * 0.63417176 / 0.5 = 0.63417176
    # omega = k e_phi + phi_d_dot = 2 * pi/4 + 0.63417176 = 2.20496809
    sd = 0.3 * math.exp(-2 * 0.70710678)
    assert sd == pytest.approx(0.07293502, abs=1e-8)
    r = steer(0.5, -0.5, 0.0, 1.0, 0.0, 1.0, 0.0, 0.0, 0.0, sd, gamma=1.0, k=2.0)
    assert r.rho == pytest.approx(0.70710678)
    assert r.v == pytest.approx(0.70710678)
    assert r.phi_d == pytest.approx(math.pi / 4)
    assert r.e_phi == pytest.approx(math.pi / 4)
    assert r.phi_d_dot == pytest.approx(0.63417176, abs=1e-7)
    assert r.omega == pytest.approx(2.20496809, abs=1e-7)
    # the speed limit enters phi_d_dot: v = 0.5, dx_dot = 0.07293502 - 0.5
    r = steer(0.5, -0.5, 0.0, 1.0, 0.0, 1.0, 0.0, 0.0, 0.0, sd, gamma=1.0, k=2.0,
              max_speed=0.5)
    assert r.v == 0.5
    assert r.phi_d_dot == pytest.approx(0.5 - 0.07293502, abs=1e-7)


def test_phi_d_dot_matches_the_numerical_derivative():
    """Advance robot (unicycle) and reference (eq. 13) by a tiny dt: atan2 moves by phi_d_dot."""
    x, y, phi, s = 0.3, 0.6, 0.4, 1.2
    h = 1e-6
    p, q, dp, dq, ddp, ddq = PARABOLA.eval(s)
    sd = s_dot(1.0, 2.0, 0.3, math.hypot(p - x, q - y), dp, dq)
    r0 = steer(x, y, phi, p, q, dp, dq, ddp, ddq, sd, 1.0, 2.0)
    x1, y1 = x + r0.v * math.cos(phi) * h, y + r0.v * math.sin(phi) * h
    p1, q1 = PARABOLA.point(s + sd * h)
    num = (math.atan2(q1 - y1, p1 - x1) - r0.phi_d) / h
    assert r0.phi_d_dot == pytest.approx(num, rel=1e-4)


def test_blend_near_rho_zero_aims_along_the_tangent():
    p, q, dp, dq, ddp, ddq = PARABOLA.eval(2.0)
    r = steer(p, q, 0.0, p, q, dp, dq, ddp, ddq, 0.2, 1.0, 2.0, blend=0.1)
    assert r.phi_d == pytest.approx(math.atan2(0.4, 1.0))  # the tangent
    assert math.isfinite(r.omega) and r.v == 0.0
    # continuity: just inside the blend radius phi_d is near atan2(e_y, e_x) at the edge
    a = steer(p, q - 0.1, math.pi / 2, p, q, dp, dq, ddp, ddq, 0.2, 1.0, 2.0, blend=0.1)
    b = steer(p, q - 0.0999999, math.pi / 2, p, q, dp, dq, ddp, ddq, 0.2, 1.0, 2.0, blend=0.1)
    assert a.phi_d == pytest.approx(b.phi_d, abs=1e-5)
    # and the blended rate is still the derivative of the blended angle
    x, y, phi, s, h = p - 0.03, q - 0.02, 0.2, 2.0, 1e-6
    r0 = steer(x, y, phi, p, q, dp, dq, ddp, ddq, 0.2, 1.0, 2.0, blend=0.1)
    x1, y1 = x + r0.v * math.cos(phi) * h, y + r0.v * math.sin(phi) * h
    p1, q1, dp1, dq1, ddp1, ddq1 = PARABOLA.eval(s + 0.2 * h)
    r1 = steer(x1, y1, phi, p1, q1, dp1, dq1, ddp1, ddq1, 0.2, 1.0, 2.0, blend=0.1)
    assert r0.phi_d_dot == pytest.approx((r1.phi_d - r0.phi_d) / h, rel=1e-3)


def test_brake_shape():
    assert brake_shape(2.0, 0.1, 0.5) == pytest.approx(math.sqrt(0.1))
    assert brake_shape(-2.0, -0.1, 0.5) == pytest.approx(-math.sqrt(0.1))
    assert brake_shape(0.2, 0.1, 0.5) == 0.2
    assert brake_shape(2.0, 0.1, 0.0) == 2.0


def test_steady_lag_solves_the_balance():
    rho = steady_lag(1.0, 2.0, 0.3, 1.0)
    assert 1.0 * rho == pytest.approx(0.3 * math.exp(-2.0 * rho), abs=1e-12)
    assert 0.19 < rho < 0.21  # 0.3 exp(-0.4) = 0.2011


def test_tracker_on_a_unicycle_follows_and_stops_at_the_goal():
    path = Path.straight((0.0, 0.0), (4.0, 0.0))
    tr = Tracker(path, 1.0, 2.0, 0.3, 1.0, 2.0, max_speed=0.5)
    x, y, phi, t = 0.0, 0.3, 0.5, 0.0  # off the path, heading away
    for _ in range(600):
        out = tr.step(t, x, y, phi)
        if math.hypot(4.0 - x, y) < 0.05:
            break
        for _ in range(10):
            x += out.v * math.cos(phi) * 0.01
            y += out.v * math.sin(phi) * 0.01
            phi += out.omega * 0.01
        t += 0.1
    assert math.hypot(4.0 - x, y) < 0.05
    assert out.at_end and out.ref == pytest.approx((4.0, 0.0))
