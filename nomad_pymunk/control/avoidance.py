"""Reactive obstacle avoidance, eq. (2)-(3), with the 16-sonar weighted vector sum.

For one point obstacle the paper's law is ``omega = C_OA * W_OA(d) * (phi_tilde - phi)``
with ``phi_tilde`` pointing from the obstacle through the robot. On the Nomad the paper sums
the weighted vectors that every sonar reading contributes, each pointing away from its echo,
and takes ``phi_tilde`` as the direction of that sum. The magnitude uses the nearest echo:
``W_OA(d_min)``, so that one echo gives exactly eq. (2), and ``d_min`` is also the ``d`` of the
smooth step s(d) of eq. (4).

An optional departure for cluttered worlds (``fused`` and ``switching``; off by default,
``oa_tangent = 0``, the paper's law; ``oa_tangent = 90`` deg turns it on, and with
``oa_tangent_delay`` > 0 the controller engages it only after eq. (2) has fought the path
following that long, see ``hybrid.py``): the *tangential bound*. Eq. (3) steers straight away
from the echoes, so a robot passing an obstacle at C_s < d_OA (a corridor bump, the passage
beside it 1.4 m wide) is turned round, away from its reference point, then pulled back by the
path following, and circles in front of the bump. With a bound ``beta`` the away direction is
replaced by the direction toward the reference point ``phi_ref`` when that is within ``beta``
of it, and otherwise by the direction ``beta`` from it toward ``phi_ref``
(:func:`tangential_heading`): with ``beta`` = 90 deg the avoidance never steers toward an echo
but lets the robot slide past it along the tangent. ``beta`` shrinks linearly to 0 (eq. (3)
again) as d falls from C_s to ``C_s - band``, so inside the safety region the paper's repulsion
is untouched; the controller fades it likewise as the reference point comes within C_s of an
echo (:func:`ring_clearance`), so a path through the safety region (Fig. 5) meets eq. (3) in
full.

Distances are from the robot centre (a sonar range plus the turret radius), m; angles rad,
in the odometry frame.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..geometry import wrap_angle
from . import jit
from .tracking import brake_shape

#: float64, the dtype the compiled ring laws take (an array of another dtype, or of a
#: float64 dtype object not this one, takes the Python loops)
_F8 = np.dtype(np.float64)


def w_oa(d: float, d_oa: float, eps: float) -> float:
    """The avoidance weight of eq. (2): ``(d_OA - d)/(d + eps)^3`` inside d_OA, else 0.

    d, d_oa, eps in m; the result in 1/m^2.
    """
    if d >= d_oa:
        return 0.0
    return (d_oa - d) / (d + eps) ** 3  # eq. (2)


def omega_oa(c_oa: float, w: float, phi_tilde: float, phi: float) -> float:
    """Eq. (2): ``C_OA * W_OA(d) * wrap(phi_tilde - phi)``, rad/s (angles in rad)."""
    return c_oa * w * wrap_angle(phi_tilde - phi)  # eq. (2)


def point_heading(x: float, y: float, x_ob: float, y_ob: float) -> float:
    """Eq. (3): ``phi_tilde = pi + atan2(y_ob - y, x_ob - x)``, wrapped, rad."""
    return wrap_angle(math.pi + math.atan2(y_ob - y, x_ob - x))  # eq. (3)


def tangent_bound(d: float, beta: float, c_s: float, band: float) -> float:
    """The tangential bound at distance d (m): ``beta`` (rad) at ``d >= C_s``, falling
    linearly to 0 at ``d <= C_s - band`` (band > 0, m); 0 if ``beta <= 0``."""
    if beta <= 0.0:
        return 0.0
    if band <= 0.0:
        return beta if d >= c_s else 0.0
    return beta * min(1.0, max(0.0, (d - (c_s - band)) / band))


def ring_clearance(
    ranges: Sequence[float],
    bearings: Sequence[float],
    pose: tuple[float, float, float],
    turret_radius: float,
    max_range: float,
    point: tuple[float, float],
) -> float:
    """Distance (m) from ``point`` (odometry frame, m) to the nearest echo of this scan, each
    echo put on its beam axis at ``range + turret_radius`` from the robot centre at ``pose``
    (x, y m, heading rad); inf if no beam has an echo."""
    x, y, th = pose
    no_echo = max_range - 1e-6
    best = math.inf
    for r, b in zip(ranges, bearings, strict=True):
        if r >= no_echo:
            continue
        d = r + turret_radius
        a = th + b
        best = min(best, math.hypot(x + d * math.cos(a) - point[0],
                                    y + d * math.sin(a) - point[1]))
    return best


def tangential_heading(phi_tilde: float, phi_ref: float, bound: float) -> float:
    """The avoidance direction with the tangential bound (a departure, module docstring):
    ``phi_ref`` (rad, toward the reference point) if it is within ``bound`` (rad) of the away
    direction ``phi_tilde`` of eq. (3), else ``phi_tilde +- bound`` on the side of ``phi_ref``;
    ``bound = 0`` gives ``phi_tilde`` (eq. (3)). Wrapped, rad."""
    if bound <= 0.0 or math.isnan(phi_ref):
        return phi_tilde
    dev = wrap_angle(phi_ref - phi_tilde)
    return wrap_angle(phi_tilde + max(-bound, min(bound, dev)))


@dataclass(frozen=True, slots=True)
class Avoidance:
    """What the ring says this tick.

    omega: eq. (2) steering rate, rad/s (0 when nothing is inside d_OA).
    phi_tilde: the away direction, rad, odometry frame (nan when nothing is inside d_OA).
    w: W_OA(d) of the nearest echo, 1/m^2.
    d: distance from the robot centre to the nearest echo, m (inf if no beam has an echo).
    """

    omega: float
    phi_tilde: float
    w: float
    d: float


def ring_avoidance(
    ranges: Sequence[float],
    bearings: Sequence[float],
    phi: float,
    turret_radius: float,
    max_range: float,
    d_oa: float,
    eps: float,
    c_oa: float,
    brake_accel: float = 0.0,
    phi_ref: float = math.nan,
    tangent: float = 0.0,
    c_s: float = 0.5,
    band: float = 0.1,
) -> Avoidance:
    """Eq. (2)-(3) for the sonar ring.

    ranges: sonar ranges from the turret rim, m; a reading at ``max_range`` is no echo and
    contributes nothing; ``brake_accel`` > 0 (rad/s^2) limits the result to the braking
    curve of :func:`~nomad_pymunk.control.tracking.brake_shape`. bearings: beam axes
    relative to the heading, rad. phi: heading, rad.
    Each echo at ``d_i = range_i + turret_radius`` contributes the vector
    ``W_OA(d_i) * (cos, sin)(phi + bearing_i + pi)`` (away from the echo).

    Ranges and bearings as float64 arrays of one length, with the compiled kernels
    (:mod:`.jit`): the sum is :func:`.kernels.ring_sum`'s, the same floats.
    """
    k = jit.kernels() if type(ranges) is np.ndarray and type(bearings) is np.ndarray else None
    if (k is not None and ranges.dtype is _F8 and bearings.dtype is _F8
            and ranges.shape == bearings.shape and ranges.ndim == 1):
        sx, sy, d_min = k.ring_sum(ranges, bearings, float(phi), float(turret_radius),
                                   float(max_range), float(d_oa), float(eps))
    else:
        sx, sy, d_min = _ring_sum(ranges, bearings, phi, turret_radius, max_range, d_oa, eps)
    w_min = w_oa(d_min, d_oa, eps) if d_min < math.inf else 0.0
    if w_min <= 0.0 or (sx == 0.0 and sy == 0.0):
        return Avoidance(0.0, math.nan, 0.0, d_min)
    phi_tilde = math.atan2(sy, sx)  # eq. (3), summed over the ring
    if tangent > 0.0:
        phi_tilde = tangential_heading(phi_tilde, phi_ref,
                                       tangent_bound(d_min, tangent, c_s, band))
    om = brake_shape(omega_oa(c_oa, w_min, phi_tilde, phi), wrap_angle(phi_tilde - phi),
                     brake_accel)
    return Avoidance(om, phi_tilde, w_min, d_min)


def _ring_sum(ranges: Sequence[float], bearings: Sequence[float], phi: float,
              turret_radius: float, max_range: float, d_oa: float, eps: float
              ) -> tuple[float, float, float]:
    """:func:`ring_avoidance`'s per-beam loop in Python: the summed away vectors (sx, sy),
    1/m^2, and the nearest echo's distance from the robot centre, m (inf: none)."""
    sx = sy = 0.0
    d_min = math.inf
    no_echo = max_range - 1e-6
    for r, b in zip(ranges, bearings, strict=True):
        if r >= no_echo:
            continue
        d = r + turret_radius
        if d < d_min:
            d_min = d
        if d >= d_oa:  # W_OA of eq. (2) is 0 (w_oa, inlined: this loop is per tick)
            continue
        w = (d_oa - d) / (d + eps) ** 3  # eq. (2)
        if w > 0.0:
            a = phi + b + math.pi
            sx += w * math.cos(a)
            sy += w * math.sin(a)
    return sx, sy, d_min


def forward_gap(
    ranges: Sequence[float],
    bearings: Sequence[float],
    turret_radius: float,
    max_range: float,
    fov: float,
    half_width: float,
) -> float:
    """Free distance ahead along the heading, m from the robot centre (inf if none).

    The robot driving straight sweeps a strip of half-width ``half_width`` (m; its radius
    plus a lateral margin). A reading is the nearest echo somewhere in the beam's cone
    (bearing ``b_i +- fov/2``, rad, relative to the heading), so take the point of the cone
    nearest the heading, ``b* = clamp(0, b_i - fov/2, b_i + fov/2)``, at ``d_i = range_i +
    turret_radius``: if it lies in the strip (``d_i |sin b*| < half_width``, ``cos b* > 0``)
    the robot can meet it after ``d_i cos b*``. The result is the smallest such distance
    (a conservative bound: the echo may lie farther out in the cone).

    Ranges and bearings as 1-D float64 arrays, with the compiled kernels (:mod:`.jit`):
    :func:`.kernels.forward_gap`, the same float.
    """
    if len(ranges) != len(bearings):
        raise ValueError(f"{len(ranges)} ranges but {len(bearings)} bearings")
    if type(ranges) is np.ndarray and type(bearings) is np.ndarray:
        k = jit.kernels()
        if (k is not None and ranges.dtype is _F8 and bearings.dtype is _F8
                and ranges.ndim == bearings.ndim == 1):
            return k.forward_gap(ranges, bearings, float(turret_radius), float(max_range),
                                 float(fov), float(half_width))
    no_echo = max_range - 1e-6
    best = math.inf
    for i, s, c in _gap_geometry(tuple(bearings), fov):
        r = ranges[i]
        if r >= no_echo:
            continue
        d = r + turret_radius
        if d * s < half_width:
            best = min(best, d * c)
    return best


@functools.lru_cache(maxsize=8)
def _gap_geometry(bearings: tuple[float, ...], fov: float
                  ) -> tuple[tuple[int, float, float], ...]:
    """The fixed geometry of :func:`forward_gap` for a ring (beam axes relative to the
    heading and cone angle, rad), computed once per ring: for each beam whose cone reaches
    ahead, ``(i, |sin b*|, cos b*)`` with ``b*`` the cone's angle nearest the heading."""
    half = 0.5 * fov
    out = []
    for i, b in enumerate(bearings):
        bw = wrap_angle(b)
        bs = min(max(0.0, bw - half), bw + half)  # the cone's angle nearest the heading
        c = math.cos(bs)
        if c > 0.0:
            out.append((i, abs(math.sin(bs)), c))
    return tuple(out)


def guard_speed(gap: float, stop_distance: float, decel: float) -> float:
    """The speed from which the body can still stop ``stop_distance`` (m) short of an echo
    ``gap`` m ahead (:func:`forward_gap`) braking at ``decel`` (m/s^2):
    ``sqrt(2 decel (gap - stop_distance))``, 0 inside ``stop_distance``, m/s."""
    if math.isinf(gap):
        return math.inf
    return math.sqrt(2.0 * decel * max(0.0, gap - stop_distance))
