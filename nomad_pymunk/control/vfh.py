"""VFH+: the vector field histogram with hysteresis, body enlargement, turning mask and cost.

I. Ulrich and J. Borenstein, "VFH+: Reliable Obstacle Avoidance for Fast Mobile Robots",
Proc. IEEE ICRA 1998, pp. 1572-1577; it builds on J. Borenstein and Y. Koren, "The Vector
Field Histogram - Fast Obstacle Avoidance for Mobile Robots", IEEE Trans. Robotics and
Automation 7(3), 1991 ("VFH 1991" below), whose histogram grid and speed law it keeps.

The stages, each a small pure function here (angles rad, distances m, odometry frame):

1. **Histogram grid** (:class:`HistogramGrid`, VFH 1991): square cells of ``cell_size`` in
   the odometry frame holding certainty values ``0..c_max``. Each fresh sonar reading adds
   ``increment`` to the cell on its beam axis at the measured range from the robot centre
   and takes ``decrement`` from the cells on the axis before it (the HIMM update of VFH
   1991; a beam with no echo clears its axis across the window). Only the active window
   matters, so cells farther than twice its radius from the robot are forgotten.
2. **Primary polar histogram** (VFH+ eq. 1-4): every cell of the circular active window
   (diameter ``window_cells``) with certainty ``c`` at distance ``d`` and direction ``beta``
   has magnitude ``m = c^2 (a - b d^2)`` with ``a - b d_max^2 = 1``, ``d_max`` the window
   radius, and is enlarged by ``gamma = arcsin(r_rs / d)``, ``r_rs = r_robot + d_s``: it
   adds ``m`` to every sector ``k`` whose direction ``k * alpha`` lies in
   ``[beta - gamma, beta + gamma]``.
3. **Binary polar histogram** (VFH+ eq. 5): 1 above ``tau_high``, 0 below ``tau_low``,
   the previous value in between (hysteresis).
4. **Masked polar histogram** (VFH+ eq. 6-8): the robot moves on arcs of radius
   ``r = v / omega_max`` to either side; a cell with certainty above ``mask_certainty``
   within ``r + r_rs`` of the right (left) turning circle's centre blocks all directions
   beyond it on that side; a sector is free if it is free in the binary histogram and lies
   between the two limit angles.
5. **Valleys and candidates** (VFH+ sec. 3.4): runs of free sectors; a narrow valley (at
   most ``s_max`` sectors) gives its centre, a wide one its two borders moved ``s_max / 2``
   sectors inward and the target direction if that lies between them.
6. **Cost** (VFH+ eq. 9): ``g(c) = mu1 D(c, k_t) + mu2 D(c, theta / alpha) + mu3 D(c,
   k_prev)`` with ``D`` the circular sector distance; the cheapest candidate is steered to.
   ``mu1 > mu2 + mu3`` makes the robot goal-oriented.
7. **Speed** (VFH 1991 eq. 9-10): ``V' = V_max (1 - min(h_c, h_m) / h_m)`` with ``h_c`` the
   primary histogram in the current direction of travel, then ``V = V' (1 - |Omega| /
   Omega_max) + V_min``.

The paper's values: ``sector_deg = 5`` (alpha), ``s_max = 16`` sectors, ``mu = (5, 2, 2)``.
VFH 1991's: ``cell_size = 0.1`` m, ``window_cells = 33``, ``c_max = 15``, ``increment = 3``,
``decrement = 1``. Chosen for this robot (the papers give no numbers or fit another robot):
``safety_distance`` d_s = 0.15 m (the GuideCane's d_s is not printed); ``a = 5`` (only
``a - b d_max^2 = 1`` is fixed); the thresholds ``tau_low = 100``, ``tau_high = 200`` (found
by experiment in the paper, here so that one cell seen twice within about 1.3 m blocks,
an isolated single reading does not), ``h_m = 1000``, ``v_min = 0.05`` m/s.

Concessions to this body, not in the paper: the heading feedback ``k_heading * e`` is shaped
by :func:`~nomad_pymunk.control.tracking.brake_shape` (the Nomad steers at 30 deg/s^2 at
most, and an unshaped proportional loop limit-cycles on it); the speed is multiplied by
``max(0, cos e)`` (a synchro drive turns on the spot rather than driving off sideways),
capped by the forward braking guard of :func:`~nomad_pymunk.control.avoidance.guard_speed`
(``guard_stop`` = 0 turns it off), and by a braking curve onto the goal.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from pydantic import ConfigDict, Field

from ..geometry import wrap_angle
from ..strictmodel import StrictNumbers
from .avoidance import forward_gap, guard_speed
from .base import Action, Controller, ControllerContext, Limits, Observation, saturate
from .tracking import heading_rate


class Params(StrictNumbers):
    """VFH+ parameters (module docstring says which are the paper's)."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    cell_size: float = Field(0.1, gt=0.0, description="Histogram-grid cell side, m (VFH 1991).")
    window_cells: int = Field(33, ge=3, description="Active window diameter, cells (VFH 1991).")
    c_max: int = Field(15, ge=1, description="Largest certainty value (VFH 1991).")
    increment: int = Field(3, ge=1, description="Certainty added at an echo (HIMM, VFH 1991).")
    decrement: int = Field(1, ge=0, description="Certainty taken along a beam (HIMM).")
    sector_deg: float = Field(5.0, gt=0.0, description="Sector width alpha, deg (VFH+).")
    safety_distance: float = Field(0.15, ge=0.0, description="d_s added to the radius, m.")
    a: float = Field(5.0, gt=1.0, description="Magnitude constant a (b from a - b d_max^2 = 1).")
    tau_low: float = Field(100.0, ge=0.0, description="Binary histogram low threshold.")
    tau_high: float = Field(200.0, ge=0.0, description="Binary histogram high threshold.")
    mask_certainty: int = Field(3, ge=0, description="Cells above this certainty mask arcs.")
    s_max: int = Field(16, ge=1, description="Wide-valley width, sectors (VFH+).")
    mu1: float = Field(5.0, ge=0.0, description="Cost weight of the target direction (VFH+).")
    mu2: float = Field(2.0, ge=0.0, description="Cost weight of the heading (VFH+).")
    mu3: float = Field(2.0, ge=0.0, description="Cost weight of the previous choice (VFH+).")
    h_m: float = Field(1000.0, gt=0.0, description="Speed-law density for a stop (VFH 1991).")
    v_max: float = Field(0.4, gt=0.0, description="V_max of the speed law, m/s.")
    v_min: float = Field(0.05, ge=0.0, description="V_min of the speed law, m/s.")
    k_heading: float = Field(1.5, gt=0.0, description="Heading feedback gain, 1/s.")
    brake_fraction: float = Field(
        0.5, ge=0.0, le=1.0, description="Share of the steering acceleration the heading "
        "loop may use to brake (0: unshaped).")
    guard_stop: float = Field(
        0.35, ge=0.0, description="Forward guard: stop this far (robot centre) short of an "
        "echo ahead, m (0: off).")
    guard_margin: float = Field(0.05, ge=0.0, description="Guard strip beyond the radius, m.")


# ----------------------------------------------------------------- pure pieces


def enlargement_angle(d: float, r_rs: float) -> float:
    """VFH+ eq. 3: ``gamma = arcsin(r_rs / d)``, rad; pi/2 when the cell is inside r_rs
    (d, r_rs in m)."""
    if d <= r_rs:
        return 0.5 * math.pi
    return math.asin(r_rs / d)  # VFH+ eq. (3)


def magnitude_constants(a: float, d_max: float) -> tuple[float, float]:
    """(a, b) with ``a - b d_max^2 = 1`` (VFH+ eq. 2); d_max m, b in 1/m^2."""
    return a, (a - 1.0) / (d_max * d_max)


def primary_histogram(
    cells: np.ndarray, certainty: np.ndarray, x: float, y: float, n_sectors: int,
    a: float, b: float, r_rs: float, d_max: float,
) -> np.ndarray:
    """The primary polar histogram H^p (VFH+ eq. 1-4), shape (n_sectors,).

    cells: (N, 2) cell centres, odometry frame, m; certainty: (N,) certainty values;
    (x, y): the robot centre, m. Sector k points at ``k * 2 pi / n_sectors`` rad in the
    odometry frame. Cells beyond ``d_max`` (the active window's radius, m) are left out.
    """
    hp = np.zeros(n_sectors)
    if len(cells) == 0:
        return hp
    dx, dy = cells[:, 0] - x, cells[:, 1] - y
    d = np.hypot(dx, dy)
    keep = (d <= d_max) & (certainty > 0)
    if not keep.any():
        return hp
    d, dx, dy, c = d[keep], dx[keep], dy[keep], certainty[keep].astype(float)
    beta = np.arctan2(dy, dx)  # VFH+ eq. (1)
    m = c * c * (a - b * d * d)  # VFH+ eq. (2)
    gamma = np.where(d > r_rs, np.arcsin(np.minimum(1.0, r_rs / np.maximum(d, 1e-12))),
                     0.5 * np.pi)  # VFH+ eq. (3)
    alpha = 2.0 * math.pi / n_sectors
    dirs = np.arange(n_sectors) * alpha
    diff = np.abs((dirs[None, :] - beta[:, None] + np.pi) % (2.0 * np.pi) - np.pi)
    hp += ((diff <= gamma[:, None] + 1e-12) * m[:, None]).sum(axis=0)  # VFH+ eq. (4)
    return hp


def binary_histogram(hp: np.ndarray, previous: np.ndarray | None, tau_low: float,
                     tau_high: float) -> np.ndarray:
    """VFH+ eq. 5: True (blocked) above tau_high, False below tau_low, else the previous
    value (False when there is none)."""
    prev = np.zeros(len(hp), bool) if previous is None else previous
    return np.where(hp > tau_high, True, np.where(hp < tau_low, False, prev))


def turning_limits(
    cells: np.ndarray, x: float, y: float, theta: float, r_turn: float, r_rs: float,
) -> tuple[float, float]:
    """The right and left limit angles phi_r, phi_l (VFH+ eq. 6-7), rad relative to the
    heading theta: the robot turning at its tightest radius ``r_turn`` (m) to the right
    (left) meets the nearest obstacle cell on that side; directions beyond it are blocked.
    Cells (N, 2), m, odometry frame (only those that count as obstacles). No blocking cell
    leaves the limit at -pi (right) or +pi (left), i.e. backwards."""
    phi_r, phi_l = -math.pi, math.pi
    if len(cells) == 0:
        return phi_r, phi_l
    st, ct = math.sin(theta), math.cos(theta)
    crx, cry = x + r_turn * st, y - r_turn * ct  # right circle centre, VFH+ eq. (6)
    clx, cly = x - r_turn * st, y + r_turn * ct  # left circle centre
    reach2 = (r_turn + r_rs) ** 2
    for cx, cy in cells:
        rel = wrap_angle(math.atan2(cy - y, cx - x) - theta)
        if rel < 0.0:
            if rel > phi_r and (cx - crx) ** 2 + (cy - cry) ** 2 < reach2:  # VFH+ eq. (7)
                phi_r = rel
        elif rel < phi_l and (cx - clx) ** 2 + (cy - cly) ** 2 < reach2:
            phi_l = rel
    return phi_r, phi_l


def masked_histogram(hb: np.ndarray, theta: float, phi_r: float, phi_l: float) -> np.ndarray:
    """VFH+ eq. 8: a sector is free (False) if it is free in the binary histogram ``hb``
    and its direction lies in ``[phi_r, phi_l]`` relative to the heading theta (rad)."""
    n = len(hb)
    rel = np.array([wrap_angle(k * 2.0 * math.pi / n - theta) for k in range(n)])
    return hb | (rel < phi_r) | (rel > phi_l)


def valleys(hm: np.ndarray) -> list[tuple[int, int]]:
    """The runs of free (False) sectors of a circular histogram: (first sector, count),
    counter-clockwise from the first (its right border); one run (0, n) if all are free."""
    n = len(hm)
    free = ~np.asarray(hm, bool)
    if free.all():
        return [(0, n)]
    if not free.any():
        return []
    start = int(np.argmin(free))  # a blocked sector: start scanning after it
    out: list[tuple[int, int]] = []
    run_start, run = -1, 0
    for i in range(1, n + 1):
        k = (start + i) % n
        if free[k]:
            if run == 0:
                run_start = k
            run += 1
        elif run:
            out.append((run_start, run))
            run = 0
    if run:
        out.append((run_start, run))
    return out


def sector_distance(c1: float, c2: float, n: int) -> float:
    """Delta of VFH+ eq. 9: ``min(|c1-c2|, |c1-c2-n|, |c1-c2+n|)``, sectors."""
    d = abs(c1 - c2) % n
    return min(d, n - d)


def candidates(vs: list[tuple[int, int]], k_t: float, s_max: int, n: int) -> list[float]:
    """Candidate directions, sectors (VFH+ sec. 3.4): the centre of a narrow valley
    (count <= s_max); the two borders moved s_max/2 inward, and the target k_t if between
    them, for a wide one; just k_t when every sector is free."""
    out: list[float] = []
    for k_r, count in vs:
        if count >= n:
            return [k_t % n]
        k_l = k_r + count - 1
        if count <= s_max:
            out.append(((k_r + k_l) / 2.0) % n)
            continue
        c_r, c_l = k_r + s_max / 2.0, k_l - s_max / 2.0
        out += [c_r % n, c_l % n]
        if (k_t - c_r) % n <= c_l - c_r:
            out.append(k_t % n)
    return out


def cost(c: float, k_t: float, k_theta: float, k_prev: float, n: int,
         mu: tuple[float, float, float]) -> float:
    """VFH+ eq. 9: ``mu1 D(c, k_t) + mu2 D(c, k_theta) + mu3 D(c, k_prev)``, sectors."""
    return (mu[0] * sector_distance(c, k_t, n) + mu[1] * sector_distance(c, k_theta, n)
            + mu[2] * sector_distance(c, k_prev, n))


def select(cands: list[float], k_t: float, k_theta: float, k_prev: float, n: int,
           mu: tuple[float, float, float]) -> float | None:
    """The cheapest candidate (sectors), the first on ties; None if there is none."""
    if not cands:
        return None
    return min(cands, key=lambda c: cost(c, k_t, k_theta, k_prev, n, mu))


def vfh_speed(v_max: float, v_min: float, h_c: float, h_m: float, omega: float,
              omega_max: float) -> float:
    """VFH 1991 eq. 9-10: ``V' = V_max (1 - min(h_c, h_m) / h_m)``, ``V = V' (1 - |Omega| /
    Omega_max) + V_min``, m/s (omega rad/s)."""
    v1 = v_max * (1.0 - min(h_c, h_m) / h_m)  # VFH 1991 eq. (9)
    return v1 * (1.0 - min(abs(omega), omega_max) / omega_max) + v_min  # VFH 1991 eq. (10)


def nearest_echo(obs: Observation) -> float:
    """Distance from the robot centre to the nearest echo of this scan, m (inf if none)."""
    r = obs.ranges[obs.ranges < obs.max_range - 1e-6]
    return float(r.min()) + obs.turret_radius if len(r) else math.inf


# ----------------------------------------------------------------- state


class HistogramGrid:
    """Certainty values on square cells of the odometry frame (VFH 1991's histogram grid,
    HIMM update). Sparse: a dict from cell index (i, j) to certainty; cell (i, j) covers
    ``[i s, (i+1) s) x [j s, (j+1) s)`` m."""

    def __init__(self, cell_size: float, c_max: int, increment: int, decrement: int):
        self.s = cell_size
        self.c_max, self.inc, self.dec = c_max, increment, decrement
        self.cells: dict[tuple[int, int], int] = {}

    def _cell(self, x: float, y: float) -> tuple[int, int]:
        return math.floor(x / self.s), math.floor(y / self.s)

    def update(self, obs: Observation, reach: float) -> None:
        """Add this scan's fresh readings, each on its beam axis from the robot centre at
        the odometry pose; cells beyond ``reach`` (m from the centre) are not touched."""
        x, y, th = obs.pose
        no_echo = obs.max_range - 1e-6
        step = 0.5 * self.s
        for r, b, fresh in zip(obs.ranges, obs.bearings, obs.fresh, strict=True):
            if not fresh:
                continue
            d = float(r) + obs.turret_radius
            echo = r < no_echo
            a = th + float(b)
            ca, sa = math.cos(a), math.sin(a)
            hit = self._cell(x + d * ca, y + d * sa) if echo and d <= reach else None
            end = min(d, reach)
            seen: set[tuple[int, int]] = set()
            t = obs.turret_radius
            while t < end:
                k = self._cell(x + t * ca, y + t * sa)
                if k != hit and k not in seen:
                    seen.add(k)
                    v = self.cells.get(k, 0) - self.dec
                    if v > 0:
                        self.cells[k] = v
                    else:
                        self.cells.pop(k, None)
                t += step
            if hit is not None:
                self.cells[hit] = min(self.c_max, self.cells.get(hit, 0) + self.inc)

    def forget(self, x: float, y: float, radius: float) -> None:
        """Drop cells whose centre is farther than ``radius`` (m) from (x, y)."""
        s = self.s
        r2 = radius * radius
        far = [k for k in self.cells
               if ((k[0] + 0.5) * s - x) ** 2 + ((k[1] + 0.5) * s - y) ** 2 > r2]
        for k in far:
            del self.cells[k]

    def arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """(N, 2) cell centres, m, and (N,) certainties."""
        if not self.cells:
            return np.zeros((0, 2)), np.zeros(0, int)
        keys = np.array(list(self.cells.keys()), float)
        return (keys + 0.5) * self.s, np.array(list(self.cells.values()), int)


class VFHPlus:
    """VFH+ on the sonar ring (module docstring); stateful: grid, binary histogram,
    previous direction, last speed."""

    name = "vfh+"

    def __init__(self, params: Params, limits: Limits, start: tuple[float, float],
                 goal: tuple[float, float]):
        self.p = params
        self.limits = limits
        self.start, self.goal = start, goal
        self.n = max(4, round(360.0 / params.sector_deg))
        self.d_max = 0.5 * (params.window_cells - 1) * params.cell_size  # window radius, m
        self.a, self.b = magnitude_constants(params.a, self.d_max)
        self.r_rs = limits.radius + params.safety_distance
        self.mu = (params.mu1, params.mu2, params.mu3)
        self.brake = params.brake_fraction * limits.max_steer_accel
        self.grid = HistogramGrid(params.cell_size, params.c_max, params.increment,
                                  params.decrement)
        self.hb: np.ndarray | None = None
        self.k_prev: float | None = None
        self.v_last = 0.0
        self.omega_last = 0.0
        self._blocked = False

    def act(self, obs: Observation) -> Action:
        p, n = self.p, self.n
        x, y, th = obs.pose
        gx, gy = obs.goal
        d_near = nearest_echo(obs)
        dist = math.hypot(gx - x, gy - y)
        self.grid.update(obs, self.d_max + p.cell_size)
        self.grid.forget(x, y, 2.0 * self.d_max)
        if dist <= obs.goal_tolerance:
            self.v_last = 0.0
            return Action(0.0, 0.0, d=d_near, done=True)
        cells, cert = self.grid.arrays()
        hp = primary_histogram(cells, cert, x, y, n, self.a, self.b, self.r_rs, self.d_max)
        self.hb = binary_histogram(hp, self.hb, p.tau_low, p.tau_high)
        obstacle = cert > p.mask_certainty
        if len(cells):
            near = np.hypot(cells[:, 0] - x, cells[:, 1] - y) <= self.d_max
            obstacle &= near
        r_turn = abs(self.v_last) / self.limits.max_steer_rate
        phi_r, phi_l = turning_limits(cells[obstacle], x, y, th, r_turn, self.r_rs)
        hm = masked_histogram(self.hb, th, phi_r, phi_l)
        alpha = 2.0 * math.pi / n
        k_t = (math.atan2(gy - y, gx - x) / alpha) % n
        k_theta = (th / alpha) % n
        k_prev = k_theta if self.k_prev is None else self.k_prev
        vs = valleys(hm)
        choice = select(candidates(vs, k_t, p.s_max, n), k_t, k_theta, k_prev, n, self.mu)
        events: list[dict[str, Any]] = []
        if choice is None:  # no free direction: stop and turn toward the target
            if not self._blocked:
                events.append({"type": "vfh", "state": "blocked"})
            self._blocked = True
            e = wrap_angle(k_t * alpha - th)
            v = 0.0
        else:
            if self._blocked:
                events.append({"type": "vfh", "state": "free"})
            self._blocked = False
            self.k_prev = choice
            e = wrap_angle(choice * alpha - th)
            v = math.nan
        omega = heading_rate(e, p.k_heading, self.brake)
        omega = max(-self.limits.max_steer_rate, min(self.limits.max_steer_rate, omega))
        if math.isnan(v):
            h_c = float(hp[round(k_theta) % n])
            v = vfh_speed(min(p.v_max, self.limits.max_speed), p.v_min, h_c, p.h_m, omega,
                          self.limits.max_steer_rate)
            v *= max(0.0, math.cos(e))
            v = min(v, guard_speed(dist, 0.0, 0.5 * self.limits.max_accel))
            if p.guard_stop > 0.0:
                gap = forward_gap(obs.ranges, obs.bearings, obs.turret_radius, obs.max_range,
                                  obs.fov, self.limits.radius + p.guard_margin)
                v = min(v, guard_speed(gap, p.guard_stop, 0.5 * self.limits.max_accel))
        v, omega = saturate(v, omega, self.limits)
        self.v_last, self.omega_last = v, omega
        return Action(v, omega, d=d_near, events=tuple(events))


def build(ctx: ControllerContext) -> Controller:
    """A :class:`VFHPlus` from a controller context; ``ctx.params`` is None, a dict of
    :class:`Params` fields or a :class:`Params`."""
    prm = ctx.params
    if not isinstance(prm, Params):
        prm = Params(**(prm or {}))
    return VFHPlus(prm, ctx.limits, ctx.start, ctx.goal)


build.Params = Params  # type: ignore[attr-defined]  # the registry validates [controller.params] with it
