"""The pose the controller is given: dead reckoning, or Monte Carlo localisation.

``[localization] kind = "odometry"`` hands the controller the odometry pose (the paper's
setting). ``"mcl"`` (the default when anything is mapped) runs
:class:`~nomad_pymunk.localization.MonteCarloLocalization` on the robot's prior map (the
mapped obstacles and the bounds walls) from the 16 sonar ranges and the odometry
increments. Both see only what the robot has: the start pose it was given, its encoders,
its sonar and its map. Never the true pose.
"""

from __future__ import annotations

import math
from collections import OrderedDict

import numpy as np

from .. import arraycache
from ..control import jit
from ..localization import (
    LikelihoodField,
    MonteCarloLocalization,
    MotionNoise,
    SonarGeometry,
)
from ..worldfile import ObstacleSpec, WorldSpec

Polygon = tuple[tuple[float, float], ...]
#: A mapped circle is handed to the map as a polygon of this many sides.
CIRCLE_SIDES = 24


def obstacle_outline(ob: ObstacleSpec) -> Polygon:
    """The obstacle as a polygon (a circle as a regular polygon around it), m."""
    if ob.polygon is not None:
        return tuple((float(x), float(y)) for x, y in ob.polygon)
    assert ob.circle is not None
    (cx, cy), r = ob.circle.center, ob.circle.radius / math.cos(math.pi / CIRCLE_SIDES)
    return tuple((cx + r * math.cos(a), cy + r * math.sin(a))
                 for a in np.linspace(0.0, 2.0 * math.pi, CIRCLE_SIDES, endpoint=False))


def known_map(spec: WorldSpec) -> tuple[Polygon, ...]:
    """The robot's prior map: every mapped obstacle, plus the bounds walls when they are
    mapped or anything else is (a floor plan knows its outer walls), as polygons in the
    world frame, m."""
    mapped = tuple(obstacle_outline(ob) for ob in spec.obstacle if ob.mapped)
    if spec.bounds is None or not spec.has_map:
        return mapped
    (x0, y0), (x1, y1), w = spec.bounds.min, spec.bounds.max, 0.05
    walls = (((x0 - w, y0 - w), (x1 + w, y0 - w), (x1 + w, y0), (x0 - w, y0)),
             ((x0 - w, y1), (x1 + w, y1), (x1 + w, y1 + w), (x0 - w, y1 + w)),
             ((x0 - w, y0), (x0, y0), (x0, y1), (x0 - w, y1)),
             ((x1, y0), (x1 + w, y0), (x1 + w, y1), (x1, y1)))
    return mapped + walls


#: Likelihood fields by (map polygons, resolution): a sweep worker runs the same world many
#: times (seeds, controllers) and the field is read-only. Building it took 1.6 s of a
#: mapped world's 3 s set-up (warehouse.toml) before the polygons were scanned by rows
#: (:mod:`..raster`); now about 0.05 s. Kept for the last few maps only.
_FIELDS: OrderedDict[tuple[tuple[Polygon, ...], float], LikelihoodField] = OrderedDict()
_FIELDS_KEPT = 4


def likelihood_field(polygons: tuple[Polygon, ...], resolution: float) -> LikelihoodField:
    """The :class:`LikelihoodField` of ``polygons`` (world frame, m) at ``resolution`` m,
    built once per process for the same map (the field is never written after it is
    built, so every run gets the same numbers as from a fresh one)."""
    key = (polygons, float(resolution))
    field = _FIELDS.get(key)
    if field is None:
        field = _field_from_disk(polygons, float(resolution))
        _FIELDS[key] = field
        while len(_FIELDS) > _FIELDS_KEPT:
            _FIELDS.popitem(last=False)
    else:
        _FIELDS.move_to_end(key)
    return field


#: The modules whose code decides a likelihood field's arrays (their source is in the key).
_FIELD_SOURCES = ("localization/likelihood.py", "raster.py")


def _field_from_disk(polygons: tuple[Polygon, ...], resolution: float) -> LikelihoodField:
    """``LikelihoodField(polygons, resolution=resolution)``, read back from the
    :mod:`..arraycache` when an earlier process built it (a large map only), else built
    (and stored). The same arrays, bit for bit."""
    polys = [np.asarray(p, dtype=float).reshape(-1, 2) for p in polygons]
    _, w, h = LikelihoodField.frame(polys, None, resolution, 1.0)
    if not arraycache.enabled() or (w + 2) * (h + 2) < arraycache.MIN_CELLS:
        return LikelihoodField(polygons, resolution=resolution)
    name = arraycache.key("likelihood field", [repr((polygons, resolution)).encode()],
                          _FIELD_SOURCES)
    hit = arraycache.load(name)
    if hit is not None:
        return LikelihoodField(polygons, resolution=resolution, arrays=hit)
    field = LikelihoodField(polygons, resolution=resolution)
    for a in field.arrays.values():
        a.flags.writeable = False
    arraycache.store(name, field.arrays)
    return field


class Localizer:
    """Turns each tick's odometry pose and sonar scan into the controller's pose."""

    def __init__(self, spec: WorldSpec, start: tuple[float, float, float],
                 bearings: np.ndarray, fov: float, rng: np.random.Generator):
        self.kind = spec.localization_kind
        self.mcl: MonteCarloLocalization | None = None
        if self.kind == "mcl":
            loc, s = spec.localization, spec.sonar
            field = likelihood_field(known_map(spec), loc.resolution)
            sonar = SonarGeometry(tuple(float(b) for b in bearings), float(fov),
                                  spec.robot.radius, s.min_range, s.max_range)
            self.mcl = MonteCarloLocalization(
                field, sonar, MotionNoise.from_odometry(spec.odometry), loc.particles, start,
                (loc.start_sigma_xy, math.radians(loc.start_sigma_theta_deg)), rng)
            k = jit.kernels()  # the same numbers, compiled or not
            self.mcl.model.compiled = k
            if k is not None:  # numba is there: the likelihood's own compiled passes too
                from . import mcl_passes

                self.mcl.model.passes = mcl_passes

    def update(self, odom_pose: tuple[float, float, float], ranges: np.ndarray,
               fresh: np.ndarray) -> tuple[tuple[float, float, float], float]:
        """The pose for the controller (world frame, m, rad) and its spread (m; nan for
        dead reckoning)."""
        if self.mcl is None:
            return odom_pose, math.nan
        est = self.mcl.update(odom_pose, ranges, fresh)
        return est.pose, est.spread_xy
