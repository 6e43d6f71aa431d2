"""Dead reckoning from the wheel encoders, with systematic and random drift.

The encoders report, per physics step, the distance ``ds`` (m) the drive motor turned
the wheels and the angle ``dth`` (rad) the steering motor turned them. Integration uses
the same discretisation as Chipmunk's integrator (a step moves the body with the velocity
set the step before), so with ``noise = false`` and no slip the odometry pose equals the
true pose to rounding.

With ``noise = true`` each increment is corrupted as (systematic, then random):

    ds'  = ds (1 + scale_error) + sigma_distance sqrt|ds| n1
    dth' = dth + heading_bias |ds| + sigma_heading sqrt|dth| n2 + sigma_heading_per_m sqrt|ds| n3

with n1..n3 standard normal, so the random part grows with the square root of the distance
travelled and the angle turned, and the systematic part linearly (about 0.1 m of goal
error per 10 m travelled at 1% scale error). :func:`drift_bound` states the bound.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable

import numpy as np

from ..worldfile import OdometrySpec

_BLOCK = 4096  # normals drawn at a time (keeps the physics step free of RNG calls)


def integrate_steps(ds: np.ndarray, dth: np.ndarray, n: int, st: np.ndarray,
                    rows: np.ndarray, i: int, noise: bool, scale: float, s_d: float,
                    bias: float, s_h: float, s_hm: float) -> int:
    """:meth:`Odometry.update` for the increments ``ds[:n]`` (m), ``dth[:n]`` (rad) in
    turn, on the state ``st`` = (x, y, theta, lagged theta, distance, turned), updated in
    place, with the noise rows ``rows[i:]`` (n1, n2, n3); returns the next row. The same
    arithmetic in the same order, so the same doubles; compiled (:func:`_compiled`), one
    call a control period instead of ten Python calls."""
    x, y, th, lag, dist, turned = st[0], st[1], st[2], st[3], st[4], st[5]
    for k in range(n):
        a, b = ds[k], dth[k]
        a_ds, a_th = abs(a), abs(b)
        dist += a_ds
        turned += a_th
        if noise and (a != 0.0 or b != 0.0):
            n1, n2, n3 = rows[i, 0], rows[i, 1], rows[i, 2]
            i += 1
            a, b = (a * scale + s_d * math.sqrt(a_ds) * n1,
                    b + bias * a_ds + s_h * math.sqrt(a_th) * n2 + s_hm * math.sqrt(a_ds) * n3)
        x += a * math.cos(lag)
        y += a * math.sin(lag)
        lag = th
        th += b
    st[0], st[1], st[2], st[3], st[4], st[5] = x, y, th, lag, dist, turned
    return i


def _compiled() -> Callable[..., int] | None:
    """:func:`integrate_steps` compiled (numba), or None when the controller's kernels are
    off (:func:`..control.jit.kernels`, the one switch, asked at each call as the sonar
    asks it: numba not installed, or ``NOMAD_PYMUNK_JIT=0``)."""
    from ..control import jit

    return None if jit.kernels() is None else _njit()


@functools.cache
def _njit() -> Callable[..., int]:
    """:func:`integrate_steps` through numba, compiled (or read from its cache) once."""
    import numba

    return numba.njit(cache=True, nogil=True)(integrate_steps)  # type: ignore[no-any-return]


class Odometry:
    """Integrated odometry pose (x m, y m, theta rad) in the odometry frame.

    The odometry frame coincides with the world frame at t = 0: the robot is told its
    start pose, as a real robot is.
    """

    def __init__(self, spec: OdometrySpec, start: tuple[float, float, float],
                 rng: np.random.Generator):
        self.spec = spec
        self.rng = rng
        self.x, self.y, self.theta = start
        self._theta_lag = self.theta
        self.distance = 0.0  # m the wheels travelled (the uncorrupted encoder motion)
        self.turned = 0.0  # rad the steering turned (uncorrupted)
        self._bias = math.radians(spec.heading_bias_deg_per_m)
        self._s_h = math.radians(spec.sigma_heading_deg)
        self._s_hm = math.radians(spec.sigma_heading_per_m_deg)
        self._noise = spec.noise
        self._scale = 1.0 + spec.scale_error  # the systematic scale factor on ds
        self._s_d = spec.sigma_distance
        # the block's three columns n1, n2, n3 as lists of floats: a list per row (4096
        # small lists, each tracked by the garbage collector and outliving the young
        # generations) set off a full collection of the whole heap about every third run
        self._n1: list[float] = []
        self._n2: list[float] = []
        self._n3: list[float] = []
        self._rows = np.empty((0, 3))  # the same block as rows, for integrate_steps
        self._i = 0
        self._state = np.empty(6)
        #: the compiled :func:`integrate_steps`, or None (then :meth:`update_many` loops)
        self.kernel = _compiled()

    def _draw(self, keep: int, need: int = 0) -> None:
        """A new block of normals after the last ``keep`` rows of this one, ``need`` rows in
        all at least (the stream is the odometry's own, and the generator's normals run on
        across calls: when and in what sizes the rows are drawn does not change them)."""
        rows = self.rng.standard_normal((max(_BLOCK, need - keep), 3))
        if keep:
            rows = np.concatenate([self._rows[len(self._rows) - keep:], rows])
        self._rows = rows
        self._n1, self._n2, self._n3 = rows.T.tolist()
        self._i = 0

    def update_many(self, ds: np.ndarray, dth: np.ndarray, n: int) -> None:
        """:meth:`update` for ``ds[k]``, ``dth[k]`` (m, rad), k < n, in turn: the same
        pose to the bit, in one compiled call when the kernels are on."""
        kern = self.kernel
        if kern is None:
            for k in range(n):
                self.update(float(ds[k]), float(dth[k]))
            return
        if self._noise and len(self._rows) - self._i < n:  # numba checks no bounds
            self._draw(len(self._rows) - self._i, n)
        st = self._state
        st[0], st[1], st[2], st[3], st[4], st[5] = (self.x, self.y, self.theta,
                                                    self._theta_lag, self.distance, self.turned)
        self._i = kern(ds, dth, n, st, self._rows, self._i, self._noise, self._scale,
                       self._s_d, self._bias, self._s_h, self._s_hm)
        self.x, self.y, self.theta, self._theta_lag, self.distance, self.turned = st.tolist()

    def update(self, ds: float, dth: float) -> None:
        """Integrate one encoder increment: ds m along the heading, dth rad of steering.

        Hot path (10 calls per control tick): the corruption is written out here and the
        spec's numbers are read from attributes set once, the same arithmetic in the same
        order as the module docstring's formula."""
        a_ds, a_th = abs(ds), abs(dth)
        self.distance += a_ds  # the wheel motion itself, before its errors
        self.turned += a_th
        if self._noise and (ds or dth):
            i = self._i
            if i >= len(self._n1):
                self._draw(0)  # row i is (n1, n2, n3), as drawn; floats, not views
                i = 0
            n1, n2, n3 = self._n1[i], self._n2[i], self._n3[i]
            self._i = i + 1
            ds, dth = (ds * self._scale + self._s_d * math.sqrt(a_ds) * n1,
                       dth + self._bias * a_ds + self._s_h * math.sqrt(a_th) * n2
                       + self._s_hm * math.sqrt(a_ds) * n3)
        # The body's velocity direction was set one step before the heading it now has
        # (robot.py), hence the lagged heading in the position update.
        self.x += ds * math.cos(self._theta_lag)
        self.y += ds * math.sin(self._theta_lag)
        self._theta_lag = self.theta
        self.theta += dth

    @property
    def pose(self) -> tuple[float, float, float]:
        """Odometry pose (x m, y m, theta rad)."""
        return self.x, self.y, self.theta


def drift_bound(spec: OdometrySpec, distance: float, turned: float, sigmas: float = 5.0
                ) -> tuple[float, float]:
    """Bound on (position error m, heading error rad) after ``distance`` m and ``turned`` rad
    without slip: the systematic part plus ``sigmas`` standard deviations of the random part.

    Heading error: |bias| L + k sqrt(s_h^2 turned + s_hm^2 L). Position error: the scale
    error |e| L plus the distance random walk, plus the lateral error of a heading error that
    grows along the path, bounded by L times the final heading bound.
    """
    if not spec.noise:
        return 0.0, 0.0
    L = distance
    b = abs(math.radians(spec.heading_bias_deg_per_m))
    s_h, s_hm = math.radians(spec.sigma_heading_deg), math.radians(spec.sigma_heading_per_m_deg)
    e_th = b * L + sigmas * math.sqrt(s_h**2 * turned + s_hm**2 * L)
    e_pos = abs(spec.scale_error) * L + sigmas * spec.sigma_distance * math.sqrt(L) + L * e_th
    return e_pos, e_th
