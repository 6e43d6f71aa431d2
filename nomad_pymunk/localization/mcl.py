"""Monte Carlo localisation (Probabilistic Robotics, table 8.2) on a known floor plan.

Each :meth:`MonteCarloLocalization.update` takes the odometry pose and the sonar scan of
one control tick:

1. predict: the odometry increment since the last call, in the robot frame, moves every
   particle with sampled noise and its own systematic scale error and heading bias, drawn
   once at the start and carried through resampling (:mod:`.motion`);
2. weight: the weights are multiplied by the cone-aware likelihood field
   (:mod:`.likelihood`) of the readings that are due: fired this tick, and the robot has
   moved ``update_min_d`` m or turned ``update_min_a`` rad since that beam's reading last
   counted (AMCL's ``update_min_d`` / ``update_min_a``, kept per beam so that a
   sequentially fired ring counts each group as it fires; every beam on the first call).
   Standing still, the same echoes are not counted again and again. A due reading that
   the map cannot explain from the current estimate, because it is much shorter than the
   predicted range and ends in open floor (an unmapped pallet, post or person), is left
   out for every particle (:meth:`.SonarLikelihood.unexpected_short`, the distance filter
   of Fox, Burgard & Thrun 1999): a wrong pose that lines the obstacle up with a mapped
   rack would otherwise win, reading after reading;
3. resample: low-variance (systematic) resampling (table 4.4) when the effective sample
   size 1 / sum w^2 falls below ``resample_fraction`` N;
4. estimate: the weighted mean pose (circular mean for theta) and its spread.

All poses of the filter are in the world (map) frame, which the odometry frame equals at
t = 0 (the robot is told its start pose).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .likelihood import LikelihoodField, SensorParams, SonarGeometry, SonarLikelihood
from .motion import MotionNoise, draw_systematic, odometry_increment, sample_motion

MIN_PARTICLES, MAX_PARTICLES = 500, 2000


@dataclass(frozen=True, slots=True)
class Estimate:
    """The filter's belief after one update (world frame).

    pose: weighted mean (x m, y m, theta rad; theta by circular mean, in [-pi, pi)).
    spread_xy: sqrt of the trace of the weighted xy covariance, m.
    spread_theta: circular standard deviation sqrt(-2 ln R) of theta, rad.
    ess: effective sample size 1 / sum w^2 before any resampling this update.
    sensed: at least one reading was integrated this update; resampled: resampling happened.
    rejected: due readings left out as unexpected obstacles this update.
    """

    pose: tuple[float, float, float]
    spread_xy: float
    spread_theta: float
    ess: float
    sensed: bool
    resampled: bool
    rejected: int = 0


def low_variance_resample(weights: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Indices of the particles drawn by low-variance resampling (Probabilistic Robotics,
    table 4.4): N pointers 1/N apart from one uniform offset r in [0, 1/N) through the
    cumulative weights. Equal weights return every index once, in order.

    weights: (N,) non-negative, not all zero (normalised here).
    """
    w = np.asarray(weights, dtype=float)
    total = w.sum()
    if not (total > 0.0 and np.isfinite(total)) or (w < 0).any():
        raise ValueError("weights must be non-negative with a positive finite sum")
    n = w.size
    cum = np.cumsum(w / total)
    cum[-1] = 1.0  # no pointer falls past the end through rounding
    u = (rng.random() + np.arange(n)) / n
    return np.minimum(np.searchsorted(cum, u, side="right"), n - 1)


def effective_sample_size(weights: np.ndarray) -> float:
    """1 / sum w^2 of normalised weights (Kong, Liu & Wong 1994)."""
    w = np.asarray(weights, dtype=float)
    w = w / w.sum()
    return float(1.0 / np.dot(w, w))


def estimate(particles: np.ndarray, weights: np.ndarray,
             trig: tuple[np.ndarray, np.ndarray] | None = None
             ) -> tuple[tuple[float, float, float], float, float]:
    """Weighted mean pose, sqrt(trace of xy covariance) m, circular std of theta rad.

    trig: cos and sin of ``particles[:, 2]`` when the caller has them already (the filter
    estimates the same particles twice an update); computed here otherwise."""
    return _estimate(particles, weights / weights.sum(), trig)


def _estimate(particles: np.ndarray, w: np.ndarray,
              trig: tuple[np.ndarray, np.ndarray] | None, spread: bool = True
              ) -> tuple[tuple[float, float, float], float, float]:
    """:func:`estimate` with the weights ``w`` normalised already; without ``spread`` the
    pose only (both spreads nan: the filter's prior needs no more)."""
    x, y, th = particles[:, 0], particles[:, 1], particles[:, 2]
    mx, my = float(w @ x), float(w @ y)
    cos_th, sin_th = trig if trig is not None else (np.cos(th), np.sin(th))
    cs, sn = float(w @ cos_th), float(w @ sin_th)
    mt = math.atan2(sn, cs)
    if not spread:
        return (mx, my, mt), math.nan, math.nan
    var = float(w @ ((x - mx) ** 2 + (y - my) ** 2))
    R = min(1.0, math.hypot(cs, sn))
    s_t = math.sqrt(-2.0 * math.log(R)) if R > 0.0 else math.inf
    return (mx, my, mt), math.sqrt(max(var, 0.0)), s_t


class MonteCarloLocalization:
    """A particle filter over (x, y, theta) in the world frame.

    field: the floor plan's likelihood field; sonar: the ring geometry; motion: odometry
    noise; n_particles: 500 to 2000; start: known start pose (x m, y m, theta rad);
    start_sigma: (sigma_xy m, sigma_theta rad) of the start pose; rng: the filter's own
    seeded generator (no global RNG is used).
    """

    def __init__(self, field: LikelihoodField, sonar: SonarGeometry, motion: MotionNoise,
                 n_particles: int, start: tuple[float, float, float],
                 start_sigma: tuple[float, float], rng: np.random.Generator,
                 sensor: SensorParams | None = None, resample_fraction: float = 0.5,
                 update_min_d: float = 0.05, update_min_a: float = math.radians(5.0),
                 per_particle_systematic: bool = True):
        if not (isinstance(n_particles, int | np.integer)
                and MIN_PARTICLES <= n_particles <= MAX_PARTICLES):
            raise ValueError(f"n_particles must be an integer from {MIN_PARTICLES} to "
                             f"{MAX_PARTICLES}, got {n_particles!r}")
        if not 0.0 < resample_fraction <= 1.0:
            raise ValueError(f"resample_fraction must be in (0, 1], got {resample_fraction}")
        sxy, sth = start_sigma
        if sxy < 0.0 or sth < 0.0:
            raise ValueError(f"start_sigma must be >= 0, got {start_sigma}")
        self.model = SonarLikelihood(field, sonar, sensor)
        self.motion = motion
        self.rng = rng
        self.n = int(n_particles)
        self.resample_fraction = float(resample_fraction)
        self.update_min_d, self.update_min_a = float(update_min_d), float(update_min_a)
        g = rng.standard_normal((self.n, 3))
        self.particles = np.asarray(start, dtype=float)[None, :] + g * (sxy, sxy, sth)
        self.weights = np.full(self.n, 1.0 / self.n)
        # (2, N): each particle's scale error and heading bias (rad/m), or None: the white-
        # noise approximation of the systematic terms (see motion.py)
        self.systematic = (draw_systematic(motion, self.n, rng) if per_particle_systematic
                           else None)
        self._odom: tuple[float, float, float] | None = None
        # Per beam: m and rad moved since its reading last counted (None before the start).
        self._since_d: np.ndarray | None = None
        self._since_a: np.ndarray | None = None
        self._work = np.empty((6, self.n))  # sample_motion's scratch
        # (headings, their cos, their sin) of the last update: one pair of trig passes an
        # update serves the motion, the likelihood and both estimates; used only while
        # the particles still have exactly those headings (checked: 2 us)
        self._trig: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        self._moved = (np.empty(self.n), np.empty(self.n))  # the compiled move's cos, sin

    def _headings_trig(self) -> tuple[np.ndarray, np.ndarray] | None:
        """cos and sin of the particles' headings kept from the last update, if the
        particles still have those headings (None: compute them)."""
        t = self._trig
        # np.array_equal's test without its Python-level wrapper (the shapes are equal)
        if t is None or not (t[0] == self.particles[:, 2]).all():
            return None
        return t[1], t[2]

    def update(self, odom_pose: tuple[float, float, float], ranges: np.ndarray,
               fresh: np.ndarray | None = None) -> Estimate:
        """One filter step for a tick's odometry pose (odometry frame) and scan (ranges m
        from the rim, fresh mask or None for all fired); returns the estimate."""
        odom = (float(odom_pose[0]), float(odom_pose[1]), float(odom_pose[2]))
        n_beams = len(self.model.sonar.bearings)
        if np.shape(ranges) != (n_beams,):
            raise ValueError(f"ranges must have one reading per beam ({n_beams}), got shape "
                             f"{np.shape(ranges)}")
        if self._since_d is None or self._since_a is None:  # first call: every fired beam counts
            self._since_d = np.full(n_beams, math.inf)
            self._since_a = np.full(n_beams, math.inf)
        moved_trig = False
        if self._odom is not None:
            inc = odometry_increment(self._odom, odom)
            moved_trig = sample_motion(self.particles, inc, self.motion, self.rng, self._work,
                                       self._headings_trig(), self.systematic,
                                       self.model.compiled, self._moved)
            self._since_d += math.hypot(inc[0], inc[1])
            self._since_a += abs(inc[2])
        self._odom = odom
        # A beam's reading counts once per update_min_d / update_min_a of motion since that
        # beam last counted: standing still, the same echoes are not counted again; with
        # sequential firing each group counts when it fires, the robot having moved.
        due = (self._since_d >= self.update_min_d) | (self._since_a >= self.update_min_a)
        if fresh is not None:
            due &= np.asarray(fresh, dtype=bool)
        beams = self.model.used(ranges, due)
        rejected = 0
        th = self.particles[:, 2]
        # the moved headings' cos and sin: for all that follows (the compiled move wrote
        # them; fresh arrays, as the kept trig and resampling hold on to them)
        trig = ((self._moved[0].copy(), self._moved[1].copy()) if moved_trig
                else (np.cos(th), np.sin(th)))
        if beams.size:
            prior, _, _ = _estimate(self.particles, self.weights / self.weights.sum(), trig,
                                    spread=False)
            short = self.model.unexpected_short(prior, ranges, beams)
            rejected = int(short.sum())
            beams = beams[~short]
        sensed = beams.size > 0
        if sensed:  # the readings of ``beams``, as log_likelihood(..., fresh=those) uses them
            ll = self.model.beams_log_likelihood(self.particles, ranges, beams, trig)
            lw = np.log(self.weights) + ll
            lw -= lw.max()
            w = np.exp(lw)
            self.weights = w / w.sum()
        self._since_d[due] = 0.0  # max-range readings too: they were looked at
        self._since_a[due] = 0.0
        w = self.weights / self.weights.sum()  # as both functions normalise them
        ess = float(1.0 / np.dot(w, w))  # effective_sample_size(self.weights)
        pose, s_xy, s_th = _estimate(self.particles, w, trig)  # estimate(...)
        resampled = ess < self.resample_fraction * self.n
        if resampled:
            idx = low_variance_resample(self.weights, self.rng)
            self.particles = self.particles[idx]
            if self.systematic is not None:
                self.systematic = self.systematic[:, idx]
            self.weights = np.full(self.n, 1.0 / self.n)
            trig = (trig[0][idx], trig[1][idx])
        self._trig = (self.particles[:, 2].copy(), *trig)
        return Estimate(pose, s_xy, s_th, ess, bool(sensed), bool(resampled), rejected)
