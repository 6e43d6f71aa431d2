"""The Nomad 200's ring of 16 Polaroid 6500 sonars, as ray casts in the pymunk space.

Each transducer sits on the turret rim (radius = robot radius) at 22.5 deg spacing and
turns with the heading. Its beam is a cone (nominal full angle 30 deg) sampled by
``rays_per_beam`` sub-rays. Each sub-ray is a *thick* ray, Chipmunk's segment query with a
sweep radius ``ray_radius``, so that a thin obstacle (a 5 cm pole) lying between two
sub-rays is still found: at range R the sub-rays are ``R * tan(spacing)`` apart and the
swept corridors close that gap up to ``R_cover = 2 * (ray_radius + w/2) / tan(spacing)``
for an obstacle of width w (1.15 m for a 5 cm pole with the defaults, i.e. everywhere
inside the avoidance zone). The reading is the nearest echo over the cone, measured from
the transducer to the surface point hit.

A round obstacle (a pole) echoes from its point nearest the transducer, where the surface
faces the transducer squarely, whichever part of it a sub-ray met; and beyond the range
where the sub-rays' corridors close the gaps for its radius, a pole whose centre lies in
the cone is found by exact geometry (one line-of-sight query), so a cylinder in the cone
is always heard at every range, as on the real robot.

With ``noise = true`` a reading also has: specular loss on flat faces (a sub-ray meeting
a face more than ``specular_deg`` from its normal returns no echo, so a beam whose every
sub-ray grazes a wall reads max range), Gaussian range error (sigma = ``range_noise`` x
range), random dropouts (read max range) and the Nomad's whole-inch resolution. With
``noise = false`` the reading is the exact nearest hit in the cone and no random number
is drawn.

Ranges below the blanking distance read ``min_range``; no echo reads ``max_range``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pymunk
from pymunk._chipmunk_cffi import ffi, lib

from .world import SENSE_FILTER, shape_key
from .worldfile import SonarSpec


@dataclass(frozen=True, slots=True)
class Range:
    """One transducer's reading in the shape of ROS ``sensor_msgs/Range``.

    bearing: beam axis relative to the heading, rad; field_of_view: full cone, rad;
    min_range, max_range, range: m.
    """

    bearing: float
    field_of_view: float
    min_range: float
    max_range: float
    range: float


class SonarRing:
    """The ring: fixed geometry plus a random stream for the noise model.

    ``scan(x, y, heading)`` fires (all beams, or the next group in sequential mode) from
    the true pose and returns the ranges array (m) and the mask of beams fired.
    """

    def __init__(self, space: pymunk.Space, spec: SonarSpec, turret_radius: float,
                 rng: np.random.Generator,
                 circles: dict[int, tuple[float, float, float]] | None = None):
        self.space = space
        self.circles = circles or {}
        self.spec = spec
        self.rng = rng
        self.turret_radius = turret_radius
        n, m = spec.count, spec.rays_per_beam
        self.bearings = np.arange(n) * (2.0 * math.pi / n)
        self.bearings.setflags(write=False)  # handed to controllers: they must not bend it
        self.fov = math.radians(spec.fov_deg)
        half = self.fov / 2.0
        offsets = np.linspace(-half, half, m) if m > 1 else np.zeros(1)
        rel = (self.bearings[:, None] + offsets[None, :]).ravel()  # (n*m,) sub-ray angles
        self._beam_of_ray = np.repeat(np.arange(n), m)
        self._mount = np.stack([np.cos(self.bearings), np.sin(self.bearings)], 1) * turret_radius
        self._dir = np.stack([np.cos(rel), np.sin(rel)], 1)
        self._cos_specular = math.cos(math.radians(spec.specular_deg))
        self._cos_half = math.cos(self.fov / 2.0)
        self._info = ffi.new("cpSegmentQueryInfo *")
        self._pq_info = ffi.new("cpPointQueryInfo *")
        self.ranges = np.full(n, spec.max_range)
        self.fresh = np.ones(n, dtype=bool)
        self._group = 0
        self._groups = max(1, n // 4) if spec.firing == "sequential" else 1
        # Round obstacles for the exact cone geometry: (K, 3) centre x, y, radius (m).
        self._pole_keys = list(self.circles)
        self._poles = np.array([self.circles[k] for k in self._pole_keys]).reshape(-1, 3)
        self._pole_xy = [(float(px), float(py)) for px, py, _ in self._poles]
        # Inside this range (m from the robot centre) the thick sub-rays cannot miss a
        # pole of that radius whose centre is in a cone: they pass within r + R of it.
        spacing = self.fov / max(1, m - 1)
        self._pole_covered = (2.0 * (spec.ray_radius + self._poles[:, 2]) / math.tan(spacing)
                              if m > 1 else np.zeros(len(self._poles)))

    def scan(self, x: float, y: float, heading: float) -> tuple[np.ndarray, np.ndarray]:
        """Fire from the true pose; return (ranges m, fresh mask). Arrays are reused."""
        spec = self.spec
        beams = self._next_beams()
        c, s = math.cos(heading), math.sin(heading)
        rot = np.array([[c, s], [-s, c]])  # row vectors times rot = rotate by heading
        mount = self._mount @ rot + (x, y)
        dirs = self._dir @ rot
        ends = mount[self._beam_of_ray] + dirs * spec.max_range
        hits = self._cast(mount.tolist(), dirs.tolist(), ends.tolist(), beams)
        self._touching(hits, mount, x, y, beams)
        if len(self._poles):
            self._poles_in_cones(hits, mount, x, y, heading, beams)
        if spec.noise:
            hits = self._noisy(hits, beams)
        r = np.clip(hits, spec.min_range, spec.max_range)
        self.ranges[beams] = r[beams]
        self.fresh[:] = False
        self.fresh[beams] = True
        return self.ranges, self.fresh

    def _next_beams(self) -> np.ndarray:
        n = self.spec.count
        if self._groups == 1:
            return np.arange(n)
        g = self._group
        self._group = (g + 1) % self._groups
        return np.arange(g, n, self._groups)

    def _cast(self, mount: list, dirs: list, ends: list, beams: np.ndarray) -> np.ndarray:
        """Nearest echo (m) per beam over its sub-rays; max_range where nothing echoes."""
        spec = self.spec
        m = spec.rays_per_beam
        space = self.space._space
        info = self._info
        radius = spec.ray_radius
        specular = spec.noise
        cos_spec = self._cos_specular
        query = lib.cpSpaceSegmentQueryFirst
        null = ffi.NULL
        out = np.full(spec.count, spec.max_range)
        circles = self.circles
        for b in beams.tolist():
            ox, oy = mount[b]
            best = spec.max_range
            for j in range(b * m, b * m + m):
                shape = query(space, (ox, oy), ends[j], radius, SENSE_FILTER, info)
                if shape == null:
                    continue
                round_ = circles.get(shape_key(shape)) if circles else None
                if round_ is not None:
                    # A cylinder has a normal-incidence point facing the transducer: it
                    # echoes from there, whatever part of it the sub-ray met.
                    r = math.hypot(round_[0] - ox, round_[1] - oy) - round_[2]
                else:
                    dx, dy = dirs[j]
                    if specular and -(dx * info.normal.x + dy * info.normal.y) < cos_spec:
                        continue  # specular: the echo is reflected away from the transducer
                    r = math.hypot(info.point.x - ox, info.point.y - oy)
                if r < best:
                    best = r
            out[b] = best
        return out

    def _touching(self, hits: np.ndarray, mount: np.ndarray, x: float, y: float,
                  beams: np.ndarray) -> None:
        """A thick sub-ray that starts within its sweep radius of a surface finds nothing
        (Chipmunk reports no hit from inside the swept radius), so a transducer that
        touches a wall would read max range. Point queries catch it: such a beam reads the
        distance to the surface (then clamped to ``min_range``). One query per scan when
        nothing is that close to the robot."""
        r = self.spec.ray_radius
        space, pq = self.space._space, self._pq_info
        if r <= 0.0 or lib.cpSpacePointQueryNearest(
                space, (x, y), self.turret_radius + r, SENSE_FILTER, pq) == ffi.NULL:
            return
        for b in beams.tolist():
            if lib.cpSpacePointQueryNearest(space, (float(mount[b, 0]), float(mount[b, 1])), r,
                                            SENSE_FILTER, pq) != ffi.NULL:
                hits[b] = min(hits[b], max(pq.distance, 0.0))
    def _poles_in_cones(self, hits: np.ndarray, mount: np.ndarray, x: float, y: float,
                        heading: float, beams: np.ndarray) -> None:
        """Exact nearest echo of round obstacles: a pole whose centre lies inside a beam's
        cone echoes from its nearest point (range = centre distance - radius) if nothing
        stands between, however thin it is and wherever it falls between sub-rays. Updates
        ``hits`` (m) in place; one line-of-sight query per pole the sub-rays missed."""
        spec, P = self.spec, self._poles
        reach = spec.max_range + self.turret_radius
        d0 = np.hypot(P[:, 0] - x, P[:, 1] - y) - P[:, 2]
        near = np.flatnonzero((d0 < reach) & (d0 > self._pole_covered))
        if len(near) == 0:
            return
        Q = P[near]
        vx = Q[None, :, 0] - mount[beams, 0:1]
        vy = Q[None, :, 1] - mount[beams, 1:2]
        dist = np.hypot(vx, vy)
        r_echo = dist - Q[None, :, 2]
        ax = self.bearings[beams] + heading  # beam axes, world frame
        along = vx * np.cos(ax)[:, None] + vy * np.sin(ax)[:, None]
        cand = (along >= dist * self._cos_half) & (r_echo < hits[beams][:, None] - 1e-6)
        if not cand.any():
            return
        space, info, null = self.space._space, self._info, ffi.NULL
        mount_l, poles_l = mount.tolist(), self._pole_xy
        ii, jj = np.nonzero(cand)
        rr = r_echo[ii, jj]
        order = np.lexsort((rr, ii))  # by beam, nearest pole first: the first seen wins
        done = -1
        for i, j, r in zip(ii[order].tolist(), jj[order].tolist(), rr[order].tolist(),
                           strict=True):
            if i == done:
                continue
            b, k = int(beams[i]), int(near[j])
            shape = lib.cpSpaceSegmentQueryFirst(space, mount_l[b], poles_l[k], 0.0,
                                                 SENSE_FILTER, info)
            if shape != null and shape_key(shape) == self._pole_keys[k]:
                hits[b] = r
                done = i

    def _noisy(self, r: np.ndarray, beams: np.ndarray) -> np.ndarray:
        spec = self.spec
        n = spec.count
        gauss = self.rng.standard_normal(n)
        drop = self.rng.random(n) < spec.dropout
        echo = r < spec.max_range
        r = np.where(echo, r * (1.0 + spec.range_noise * gauss), r)
        if spec.quantum > 0:
            r = np.where(echo, np.round(r / spec.quantum) * spec.quantum, r)
        return np.where(drop, spec.max_range, r)

    def readings(self) -> list[Range]:
        """The last scan as ROS-style Range messages."""
        s = self.spec
        return [
            Range(float(b), self.fov, s.min_range, s.max_range, float(r))
            for b, r in zip(self.bearings, self.ranges, strict=True)
        ]
