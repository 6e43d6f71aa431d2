"""Odometry motion model for the particle filter, derived from the simulator's error model.

The odometry (``nomad_pymunk/odometry.py``) corrupts each encoder increment as

    ds'  = ds (1 + e) + sigma_d sqrt|ds| n1
    dth' = dth + b |ds| + sigma_h sqrt|dth| n2 + sigma_hm sqrt|ds| n3

so, summed over the physics steps of one control tick (all of one sign), the random part of
a tick's increment has variance sigma_d^2 |ds| along the path and
sigma_h^2 |dth| + sigma_hm^2 |ds| in heading. The systematic scale error e and heading bias
b are unknown to the robot in sign and size (a calibrated robot would have removed them),
so they enter as extra spread proportional to the increment: std ``|e| ds`` and ``|b| ds``
(``systematic`` scales them). This is sample_motion_model_odometry (Probabilistic Robotics,
table 5.6) with its alpha terms replaced by these variances, sampled in the robot frame.

A systematic error drawn afresh every increment averages out: after L m in n increments
its heading spread is |b| L / sqrt(n), not the |b| L the odometry really drifts by (0.1 rad
after 11 m at the default 0.5 deg/m, against 0.006 rad modelled at 10 Hz and 0.3 m/s).
So the filter gives each particle its own systematic errors instead, drawn once from the
same spreads (:func:`draw_systematic`; the robot knows the error's size, not its value)
and applied coherently, ``t += e_i ds`` and ``r += b_i ds`` every increment: the cloud's
heading then spreads as the odometry drifts, and the particles whose b_i the sonar
confirms survive resampling with their b_i (the filter estimates the bias, as an augmented
state). Passing them to :func:`sample_motion` drops the white-noise terms they replace.

Frames: odometry poses are in the odometry frame; their increment, expressed in the robot
frame of the earlier pose, is applied to every particle in its own frame (world frame).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np


class OdometryParams(Protocol):
    """What :meth:`MotionNoise.from_odometry` reads (an ``OdometrySpec`` has it)."""

    scale_error: float
    heading_bias_deg_per_m: float
    sigma_distance: float
    sigma_heading_deg: float
    sigma_heading_per_m_deg: float


@dataclass(frozen=True, slots=True)
class MotionNoise:
    """Odometry noise in SI units.

    sigma_distance: m per sqrt(m) travelled; sigma_heading: rad per sqrt(rad) turned;
    sigma_heading_per_m: rad per sqrt(m) travelled; scale_error: fraction (spread, any
    sign); heading_bias: rad per m (spread, any sign); floor_xy (m) and floor_theta (rad):
    extra std per increment while moving (wheel slip and unmodelled effects; keeps the
    cloud from collapsing onto a single pose).
    """

    sigma_distance: float = 0.01
    sigma_heading: float = math.radians(1.0)
    sigma_heading_per_m: float = math.radians(0.5)
    scale_error: float = 0.01
    heading_bias: float = math.radians(0.5)
    floor_xy: float = 0.002
    floor_theta: float = math.radians(0.2)

    @classmethod
    def from_odometry(cls, spec: OdometryParams, inflate: float = 1.5,
                      systematic: float = 1.0) -> MotionNoise:
        """From the odometry's error parameters (degrees as in the world file); random terms
        times ``inflate``, systematic terms times ``systematic``."""
        return cls(
            sigma_distance=inflate * spec.sigma_distance,
            sigma_heading=inflate * math.radians(spec.sigma_heading_deg),
            sigma_heading_per_m=inflate * math.radians(spec.sigma_heading_per_m_deg),
            scale_error=systematic * abs(spec.scale_error),
            heading_bias=systematic * abs(math.radians(spec.heading_bias_deg_per_m)),
        )

    @classmethod
    def zero(cls) -> MotionNoise:
        """No noise at all: every particle moves exactly by the increment."""
        return cls(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


def wrap(a: np.ndarray | float) -> np.ndarray | float:
    """Angle(s) wrapped to [-pi, pi), rad."""
    return (np.asarray(a) + math.pi) % (2.0 * math.pi) - math.pi


def odometry_increment(prev: tuple[float, float, float], cur: tuple[float, float, float]
                       ) -> tuple[float, float, float]:
    """The motion from odometry pose ``prev`` to ``cur`` (odometry frame) expressed in the
    robot frame of ``prev``: (dx forward m, dy left m, dtheta rad)."""
    c, s = math.cos(prev[2]), math.sin(prev[2])
    gx, gy = cur[0] - prev[0], cur[1] - prev[1]
    # wrap() on a Python float: Python's float % is numpy's remainder, the same float
    # (no 0-d arrays: 2 us an update)
    dth = (float(cur[2] - prev[2]) + math.pi) % (2.0 * math.pi) - math.pi
    return c * gx + s * gy, -s * gx + c * gy, dth


def draw_systematic(noise: MotionNoise, n: int, rng: np.random.Generator) -> np.ndarray:
    """Per-particle systematic errors (2, n): row 0 the scale error e_i (fraction), row 1
    the heading bias b_i (rad per m), each normal with the spread ``noise`` states (see the
    module doc)."""
    g = rng.standard_normal((2, n))
    g[0] *= noise.scale_error
    g[1] *= noise.heading_bias
    return g


def sample_motion(particles: np.ndarray, increment: tuple[float, float, float],
                  noise: MotionNoise, rng: np.random.Generator,
                  work: np.ndarray | None = None,
                  trig: tuple[np.ndarray, np.ndarray] | None = None,
                  systematic: np.ndarray | None = None, compiled: Any = None,
                  trig_out: tuple[np.ndarray, np.ndarray] | None = None) -> bool:
    """Move every particle (N, 3: x m, y m, theta rad, world frame) in place by the robot-
    frame ``increment`` (dx, dy m, dtheta rad), each with its own sampled error.

    Per particle: distance error t ~ N(0, sd_t) along the motion, heading error
    r ~ N(0, sd_r); the displacement turns by r / 2 (the heading error accrues along the
    increment, so on average half of it applies to the chord) and the heading by r.
    ``work``: optional (6, N) float64 scratch (the filter passes one, so that an update
    allocates nothing but the random draws); ``trig``: cos and sin of the headings before
    the move, if the caller has them (the filter keeps them from its last estimate). The
    numbers depend on neither. ``systematic``: the particles' own scale errors and heading
    biases (2, N) from :func:`draw_systematic`, applied as ``e_i ds`` along the motion and
    ``b_i ds`` in heading in place of the white-noise spreads ``noise.scale_error`` and
    ``noise.heading_bias`` (None: those spreads, drawn afresh per increment).
    ``compiled``: the kernels module with ``motion`` (:mod:`nomad_pymunk.control.kernels`,
    handed in by the simulator) or None; with it and ``trig_out`` ((N,) cosine and sine
    buffers), a noisy move runs as one compiled pass, the same floats, and also writes the
    moved headings' cosines and sines to ``trig_out``. Returns whether it did (False:
    ``trig_out`` untouched).
    """
    dx, dy, dth = increment
    ds = math.hypot(dx, dy)
    moving = ds > 0.0 or dth != 0.0
    n = particles.shape[0]
    th = particles[:, 2]
    if not moving:
        return False
    if work is None or work.shape != (6, n):
        work = np.empty((6, n))
    px, py, qx, qy, c, s = work
    if noise != _ZERO:
        # the systematic terms as white noise, unless each particle carries its own
        e2, b2 = ((noise.scale_error * ds) ** 2, (noise.heading_bias * ds) ** 2
                  ) if systematic is None else (0.0, 0.0)
        var_t = noise.sigma_distance**2 * ds + e2 + noise.floor_xy**2
        var_r = (noise.sigma_heading**2 * abs(dth) + noise.sigma_heading_per_m**2 * ds
                 + b2 + noise.floor_theta**2)
        g = rng.standard_normal((2, n))
        t, r = g
        if compiled is not None and trig_out is not None:
            ux, uy = (dx / ds, dy / ds) if ds > 0.0 else (1.0, 0.0)
            sys_e, sys_b = (systematic[0], systematic[1]) if systematic is not None else (t, r)
            tc, ts = trig if trig is not None else (c, s)
            compiled.motion(particles[:, 0], particles[:, 1], th, t, r, math.sqrt(var_t),
                            math.sqrt(var_r), sys_e, sys_b, systematic is not None, dx, dy,
                            dth, ds, ux, uy, tc, ts, trig is not None, *trig_out)
            return True
        t *= math.sqrt(var_t)
        r *= math.sqrt(var_r)
        if systematic is not None:  # t += e_i ds, r += b_i ds (qx, qy: scratch here)
            np.multiply(systematic[0], ds, out=qx)
            t += qx
            np.multiply(systematic[1], ds, out=qy)
            r += qy
        ux, uy = (dx / ds, dy / ds) if ds > 0.0 else (1.0, 0.0)
        np.multiply(t, ux, out=px)  # dx + t ux
        px += dx
        np.multiply(t, uy, out=py)  # dy + t uy
        py += dy
        np.multiply(r, 0.5, out=c)  # the chord turns by r / 2: (ch, sh) in (c, s)
        np.sin(c, out=s)
        np.cos(c, out=c)
        np.multiply(c, px, out=qx)  # ch px - sh py
        np.multiply(s, py, out=t)
        qx -= t
        np.multiply(s, px, out=qy)  # sh px + ch py
        np.multiply(c, py, out=t)
        qy += t
    else:
        qx.fill(dx)
        qy.fill(dy)
        r = None
    if trig is not None:
        c, s = trig
    else:
        np.cos(th, out=c)
        np.sin(th, out=s)
    np.multiply(c, qx, out=px)  # x += c qx - s qy
    np.multiply(s, qy, out=py)
    px -= py
    particles[:, 0] += px
    np.multiply(s, qx, out=px)  # y += s qx + c qy
    np.multiply(c, qy, out=py)
    px += py
    particles[:, 1] += px
    np.add(th, dth, out=px)  # wrap(th + dth + r), as wrap() computes it
    if r is not None:
        px += r
    px += math.pi
    # np.remainder changes nothing in [0, 2 pi) (fmod is exact; a -0.0 it would make +0.0
    # is -pi either way below): two reductions instead of its per-element division
    if not (px.min() >= 0.0 and px.max() < 2.0 * math.pi):
        np.remainder(px, 2.0 * math.pi, out=px)
    np.subtract(px, math.pi, out=th)
    return False


_ZERO = MotionNoise.zero()
