"""Path following, section 4: a reference point moved by eq. (13), steered to by eq. (15).

A :class:`Path` is ``x_d = p(s), y_d = q(s)`` of eq. (8) in the odometry frame, m. It is
either the straight segment to the goal or a spline ``y = f(x)`` in a start-to-goal frame;
in both the parameter ``s`` is the abscissa along the start-to-goal axis, m, so
``sqrt(p'^2 + q'^2) = sqrt(1 + f'^2)``. Time in s, angles in rad.
"""

from __future__ import annotations

import bisect
import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..geometry import wrap_angle
from . import jit


@dataclass(frozen=True)
class Path:
    """``p(s), q(s)`` for ``0 <= s <= length`` (m): origin (ox, oy) and axis angle ``theta``
    of the start-to-goal frame in the odometry frame, and the lateral offset ``f`` as a
    piecewise cubic (``breaks``, ``coeffs[i] = (a, b, c, d)`` giving
    ``a t^3 + b t^2 + c t + d`` with ``t = x - breaks[i]``); no pieces means f = 0."""

    ox: float
    oy: float
    theta: float
    length: float
    breaks: tuple[float, ...] = ()
    coeffs: tuple[tuple[float, float, float, float], ...] = ()

    @staticmethod
    def straight(start: Sequence[float], goal: Sequence[float]) -> Path:
        """The segment from start to goal (odometry frame, m)."""
        dx, dy = goal[0] - start[0], goal[1] - start[1]
        return Path(float(start[0]), float(start[1]), math.atan2(dy, dx), math.hypot(dx, dy))

    @property
    def end(self) -> tuple[float, float]:
        return self.point(self.length)

    def f(self, x: float) -> tuple[float, float, float]:
        """Lateral offset f, f', f'' at abscissa x (clamped to the path), m, -, 1/m."""
        if not self.coeffs:
            return 0.0, 0.0, 0.0
        x = min(max(x, 0.0), self.length)
        i = max(0, min(len(self.coeffs) - 1, bisect.bisect_right(self.breaks, x) - 1))
        a, b, c, d = self.coeffs[i]
        t = x - self.breaks[i]
        return ((a * t + b) * t + c) * t + d, (3.0 * a * t + 2.0 * b) * t + c, 6.0 * a * t + 2.0 * b

    def point(self, s: float) -> tuple[float, float]:
        """(p(s), q(s)), odometry frame, m."""
        f, _, _ = self.f(s)
        ct, st = math.cos(self.theta), math.sin(self.theta)
        return self.ox + ct * s - st * f, self.oy + st * s + ct * f

    def eval(self, s: float) -> tuple[float, float, float, float, float, float]:
        """p, q, p', q', p'', q'' at s (derivatives with respect to s)."""
        f, f1, f2 = self.f(s)
        ct, st = math.cos(self.theta), math.sin(self.theta)
        return (self.ox + ct * s - st * f, self.oy + st * s + ct * f,
                ct - st * f1, st + ct * f1, -st * f2, ct * f2)

    def points(self, ss: np.ndarray) -> np.ndarray:
        """(n, 2) points ``(p(s), q(s))`` at the parameters ``ss`` (n,), odometry frame, m:
        :meth:`point` at each, the same floats (the same operations, elementwise)."""
        ss = np.asarray(ss, dtype=float)
        ct, st = math.cos(self.theta), math.sin(self.theta)
        if self.coeffs and ss.ndim == 1 and (kern := plan_kernels()) is not None:
            br, co = self._pieces  # the same floats compiled (numba)
            return kern.path_points(np.ascontiguousarray(ss), self.ox, self.oy, ct, st,
                                           self.length, br, co)
        if not self.coeffs:
            f = np.zeros_like(ss)
        else:
            x = np.minimum(np.maximum(ss, 0.0), self.length)
            br, co = self._pieces
            i = np.clip(np.searchsorted(br, x, side="right") - 1, 0, len(co) - 1)
            a, b, c, d = co[i].T
            t = x - br[i]
            f = ((a * t + b) * t + c) * t + d
        return np.column_stack([self.ox + ct * ss - st * f, self.oy + st * ss + ct * f])

    @functools.cached_property
    def _pieces(self) -> tuple[np.ndarray, np.ndarray]:
        """``breaks`` (k,) and ``coeffs`` (k, 4) as arrays, for :meth:`points`."""
        return np.array(self.breaks, dtype=float), np.array(self.coeffs, dtype=float)

    def sample(self, n: int = 50, s_from: float = 0.0) -> np.ndarray:
        """(n, 2) points of the path from ``s_from`` to the end, odometry frame, m."""
        lo = min(max(s_from, 0.0), self.length)
        if n >= 2 and lo < self.length and (kern := plan_kernels()) is not None:
            if (self.length - lo) / (n - 1) != 0.0:  # np.linspace's floats, compiled
                return self.points(kern.linspace(lo, self.length, n))
        return self.points(np.linspace(lo, self.length, n))


_PLANKERNELS: list[Any] = []  # the module, once imported


def plan_kernels() -> Any:
    """:mod:`.plankernels` (numba) when the compiled kernels are on (:func:`.jit.kernels`),
    else None; imported on the first call (an import statement per call costs 1.7 us)."""
    if jit.kernels() is None:
        return None
    if not _PLANKERNELS:
        from . import plankernels

        _PLANKERNELS.append(plankernels)
    return _PLANKERNELS[0]


def s_dot(c: float, alpha: float, v0: float, rho: float, dp: float, dq: float) -> float:
    """Eq. (13): ``s_dot = c * exp(-alpha * rho) * v0 / sqrt(p'^2 + q'^2)``, m/s of s."""
    return c * math.exp(-alpha * rho) * v0 / math.hypot(dp, dq)  # eq. (13)


@dataclass(frozen=True, slots=True)
class Steer:
    """Eq. (15) for one configuration: v m/s, omega rad/s, phi_d and e_phi rad,
    phi_d_dot rad/s, rho m."""

    v: float
    omega: float
    phi_d: float
    e_phi: float
    phi_d_dot: float
    rho: float


def steer(
    x: float, y: float, phi: float,
    p: float, q: float, dp: float, dq: float, ddp: float, ddq: float,
    sd: float, gamma: float, k: float, max_speed: float = math.inf, blend: float = 0.0,
    heading_floor: float = 1.0, brake_accel: float = 0.0,
) -> Steer:
    """Eq. (15): ``v = gamma * rho``, ``omega = k * e_phi + phi_d_dot``.

    (x, y, phi): robot pose; (p, q), (p', q'), (p'', q''): the reference point and its
    s-derivatives; sd: s_dot of eq. (13). ``v`` is clipped to ``max_speed`` before it enters
    ``phi_d_dot``, which is exact: with ``dx = p - x``, ``dy = q - y``,
    ``dx_dot = p' s_dot - v cos(phi)``, ``dy_dot = q' s_dot - v sin(phi)``,
    ``phi_d_dot = (dx dy_dot - dy dx_dot) / rho^2``.

    Near rho = 0 the direction to the reference point is undefined; within ``blend`` (m) the
    aim vector is ``(dx, dy) + lam(rho) * t`` with t the unit path tangent and
    ``lam = blend * (1 - rho/blend)^2``, so phi_d tends to the tangent as rho -> 0 and is
    exactly eq. (15)'s ``atan2(e_y, e_x)`` for rho >= blend; its rate stays analytic.

    Two optional concessions to the real body, both off by default (pure eq. (15)):
    ``heading_floor`` < 1 multiplies v by ``max(heading_floor, cos(angle to the reference
    point))`` (do not race on while facing away from it, but keep creeping so that the
    avoidance can still move the robot), and ``brake_accel`` (rad/s^2) shapes the feedback
    ``k * e_phi`` by :func:`brake_shape`.
    """
    dx, dy = p - x, q - y
    rho = math.hypot(dx, dy)  # eq. (10)
    v = min(gamma * rho, max_speed)  # eq. (15)
    if heading_floor < 1.0 and rho > 0.0:
        v *= max(heading_floor, math.cos(wrap_angle(math.atan2(dy, dx) - phi)))
    dx_dot = dp * sd - v * math.cos(phi)
    dy_dot = dq * sd - v * math.sin(phi)
    ex, ey, ex_dot, ey_dot = dx, dy, dx_dot, dy_dot
    if blend > 0.0 and rho < blend:
        g = math.hypot(dp, dq)
        tx, ty = dp / g, dq / g
        g_s = (dp * ddp + dq * ddq) / g
        tx_dot = (ddp * g - dp * g_s) / (g * g) * sd
        ty_dot = (ddq * g - dq * g_s) / (g * g) * sd
        u = 1.0 - rho / blend
        lam = blend * u * u
        rho_dot = (dx * dx_dot + dy * dy_dot) / rho if rho > 1e-12 else 0.0
        lam_dot = -2.0 * u * rho_dot
        ex, ey = dx + lam * tx, dy + lam * ty
        ex_dot = dx_dot + lam_dot * tx + lam * tx_dot
        ey_dot = dy_dot + lam_dot * ty + lam * ty_dot
    e2 = ex * ex + ey * ey
    if e2 < 1e-18:
        phi_d, phi_d_dot = math.atan2(dq, dp), 0.0
    else:
        phi_d = math.atan2(ey, ex)
        phi_d_dot = (ex * ey_dot - ey * ex_dot) / e2
    e_phi = wrap_angle(phi_d - phi)
    fb = brake_shape(k * e_phi, e_phi, brake_accel)
    return Steer(v, fb + phi_d_dot, phi_d, e_phi, phi_d_dot, rho)  # eq. (15)


def brake_shape(u: float, e: float, accel: float) -> float:
    """Limit a heading-feedback rate ``u`` (rad/s) toward a heading error ``e`` (rad) to the
    braking curve ``sqrt(2 * accel * |e|)``: the largest steering rate from which a body
    whose steering acceleration is limited to ``accel`` (rad/s^2) can still stop at the
    target heading. Without it a proportional heading loop on the Nomad's slow steering
    (30 deg/s^2) overshoots and limit-cycles. ``accel <= 0`` disables the shaping."""
    if accel <= 0.0:
        return u
    cap = math.sqrt(2.0 * accel * abs(e))
    return max(-cap, min(cap, u))


def heading_rate(e: float, k: float, brake_accel: float) -> float:
    """The proportional heading feedback ``k * e`` (rad/s) shaped by :func:`brake_shape`
    with the steering acceleration ``brake_accel`` (rad/s^2; 0: off); the baselines'
    heading loop."""
    return brake_shape(k * e, e, brake_accel)


def steady_lag(c: float, alpha: float, v0: float, gamma: float) -> float:
    """The rho at which eq. (13) and eq. (15) agree on a straight path,
    ``gamma * rho = c * v0 * exp(-alpha * rho)``, m (Newton's method)."""
    rho = c * v0 / gamma
    for _ in range(20):
        g = gamma * rho - c * v0 * math.exp(-alpha * rho)
        rho -= g / (gamma + alpha * c * v0 * math.exp(-alpha * rho))
    return max(rho, 0.0)


@dataclass(frozen=True, slots=True)
class Track:
    """One tick of path following: the command before fusion (v m/s, omega rad/s), the
    reference point (odometry frame, m), rho m, s m, and whether the reference point sits
    at the end of the path."""

    v: float
    omega: float
    ref: tuple[float, float]
    rho: float
    s: float
    at_end: bool


class Tracker:
    """The reference point of eq. (13) on a :class:`Path`, integrated by explicit Euler at the
    control rate, and the steering law eq. (15) toward it. Stateful: s and the clock."""

    def __init__(self, path: Path, c: float, alpha: float, v0: float, gamma: float, k: float,
                 max_speed: float, blend: float = 0.1, s0: float = 0.0,
                 heading_floor: float = 1.0, brake_accel: float = 0.0):
        self.c, self.alpha, self.v0, self.gamma, self.k = c, alpha, v0, gamma, k
        self.max_speed = max_speed
        self.blend = blend
        self.heading_floor = heading_floor
        self.brake_accel = brake_accel
        self.path = path
        self.s = min(max(s0, 0.0), path.length)
        self._sd = 0.0
        self._t: float | None = None

    def reset(self, path: Path, s0: float = 0.0) -> None:
        """Follow a new path from parameter ``s0`` (m) on it."""
        self.path = path
        self.s = min(max(s0, 0.0), path.length)
        self._sd = 0.0

    def step(self, t: float, x: float, y: float, phi: float) -> Track:
        """Advance s to time t (s) with the last s_dot, then command eq. (15); with the
        compiled kernels (:mod:`.jit`) by :func:`.kernels.track`, the same floats."""
        compiled = jit.kernels()
        if compiled is not None:
            return self._step_jit(compiled, t, x, y, phi)
        if self._t is not None:
            dt = min(max(t - self._t, 0.0), 0.5)
            self.s = min(self.s + self._sd * dt, self.path.length)
        self._t = t
        p, q, dp, dq, ddp, ddq = self.path.eval(self.s)
        rho = math.hypot(p - x, q - y)
        at_end = self.s >= self.path.length - 1e-9
        sd = 0.0 if at_end else s_dot(self.c, self.alpha, self.v0, rho, dp, dq)  # eq. (13)
        self._sd = sd
        st = steer(x, y, phi, p, q, dp, dq, ddp, ddq, sd, self.gamma, self.k,
                   self.max_speed, self.blend, self.heading_floor, self.brake_accel)
        return Track(st.v, st.omega, (p, q), rho, self.s, at_end)

    def _step_jit(self, compiled: Any, t: float, x: float, y: float, phi: float) -> Track:
        """:meth:`step` by :func:`.kernels.track` (the path's pieces as arrays)."""
        path = self.path
        advance = self._t is not None
        dt = min(max(t - self._t, 0.0), 0.5) if self._t is not None else 0.0
        breaks, coeffs = path._pieces if path.coeffs else _NO_PIECES
        self.s, self._sd, p, q, rho, v, omega, at_end = compiled.track(
            self.s, self._sd, dt, advance, path.length, path.ox, path.oy, path.theta, breaks,
            coeffs, float(x), float(y), float(phi), self.c, self.alpha, self.v0, self.gamma,
            self.k, self.max_speed, self.blend, self.heading_floor, self.brake_accel)
        self._t = t
        return Track(v, omega, (p, q), rho, self.s, at_end)


#: The pieces of a straight path for :func:`.kernels.track`: none.
_NO_PIECES = (np.zeros(0), np.zeros((0, 4)))
