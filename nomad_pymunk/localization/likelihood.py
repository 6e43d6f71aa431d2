"""Sonar sensor model for Monte Carlo localisation: a cone-aware likelihood field.

The likelihood field (Thrun, Burgard & Fox, *Probabilistic Robotics*, 2005, sec. 6.4,
table 6.3) scores a reading by the distance from its end point to the nearest mapped
surface, looked up in a precomputed distance transform of the floor plan. Two changes make
it fit a Polaroid ring rather than a laser:

* **The cone.** A sonar reading is the nearest echo anywhere inside a +-15 deg cone, not on
  the beam axis. The end point is evaluated at ``cone_rays`` directions spread evenly over
  the cone, edges included, and the smallest distance wins (some point of the cone at range
  z lies on a surface). With 5 directions 7.5 deg apart, a wall at any tilt whose echo is
  inside the cone leaves at most 1 - cos(3.75 deg) = 0.2 % of the range between the best
  sampled end point and the wall (0.6 cm at 3 m); a point-like echo (a corner, a pole) at
  most sin(3.75 deg) = 6.5 % of the range, which the range-proportional sigma absorbs.
* **Max range and unmapped things.** A wall seen at a glancing angle (beyond the 22.5 deg
  specular limit) or a dropout reads max range, so a max-range reading carries no
  evidence: its likelihood z_max + z_rand / max_range is the same for every particle, so it
  is left out (sec. 6.4 does the same). A reading much shorter than the map predicts
  (unmapped furniture) has an end point far from every mapped surface; the z_rand floor
  z_rand / max_range keeps such a particle's weight from collapsing.

Mixture, per reading z with end-point distance d (sec. 6.4, eq. 6.33 with table 6.3):

    p(z) = z_hit N(d; 0, sigma(z)) + z_rand / z_max_range,  sigma(z) = sigma_hit + sigma_rel z

and the log-likelihood of a scan is ``temper`` times the sum over the used readings (a
tempering exponent < 1 is the usual remedy for beams that are not independent, as the
16 overlapping cones, read again every few centimetres of travel, are not; cf. AMCL's
ad-hoc combination of beams). Both the floor and the exponent are set for a furnished
room, where about half the readings come from things the map lacks (see
:class:`SensorParams`): a likelihood as peaked as a laser's made the filter confident,
to 2-8 cm, of poses metres wrong.

Frames: the field is in the world (map) frame, m; beam geometry is in the robot frame
(x forward, y left), m and rad.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy import ndimage

from ..control.base import Observation
from ..pages import small_pages
from ..raster import fill_like_skimage

Polygon = Sequence[tuple[float, float]]


class LikelihoodField:
    """Distance (m) from any point of the world frame to the nearest mapped surface.

    The polygons are rasterised at ``resolution`` m (a cell is occupied when its centre is
    inside a polygon or an outline passes through it, so that walls thinner than a cell are
    kept); ``scipy.ndimage.distance_transform_edt`` gives each free cell centre its distance
    to the nearest occupied cell centre; occupied cells read 0. A query reads the cell it
    falls in. Error against the exact geometry: every occupied centre lies within
    resolution / sqrt(2) of an obstacle and the outline point nearest a cell centre lies in
    an occupied cell, and a query point is within resolution / sqrt(2) of its cell centre,
    so |error| <= sqrt(2) resolution (+ the outline sampling step, 0.1 cell): 7.6 cm at
    5 cm; about 0.4 cell on average (see the tests).

    bounds: (xmin, ymin, xmax, ymax) m of the raster; None: the polygons' bounding box
        grown by ``margin`` m. Points outside read ``outside`` m (default inf: an end point
        off the map is explained only by the random component).
    """

    def __init__(self, polygons: Sequence[Polygon],
                 bounds: tuple[float, float, float, float] | None = None,
                 resolution: float = 0.05, margin: float = 1.0,
                 outside: float = math.inf, arrays: Mapping[str, np.ndarray] | None = None):
        """``arrays``: what :attr:`arrays` gave for the same arguments (a cached build: the
        caller vouches for them), taken as they are instead of rasterising."""
        polys = [np.asarray(p, dtype=float).reshape(-1, 2) for p in polygons]
        bounds, self.width, self.height = self.frame(polys, bounds, resolution, margin)
        x0, y0, x1, y1 = bounds
        self.resolution = float(resolution)
        self.bounds = (float(x0), float(y0), float(x1), float(y1))
        self.outside = float(outside)
        self._pw = self.width + 2
        self._inv = 1.0 / resolution
        if arrays is not None:
            self.occupied, self.grid = arrays["occupied"], arrays["grid"]
            self._flat = arrays["padded"].reshape(-1)
            return
        with small_pages():  # fresh set-up arrays: no huge-page compaction (..pages)
            self._build(polys, resolution)

    def _build(self, polys: Sequence[np.ndarray], resolution: float) -> None:
        """Rasterise ``polys`` ((K, 2) vertices, m) and take the distance transform."""
        x0, y0 = self.bounds[0], self.bounds[1]
        occ = np.zeros((self.height, self.width), dtype=bool)
        for p in polys:
            # Pixel coordinates with cell centres on the integers.
            c = (p[:, 0] - x0) / resolution - 0.5
            r = (p[:, 1] - y0) / resolution - 0.5
            fill_like_skimage(occ, r, c)  # = skimage.draw.polygon, scanned by rows
            rr, cc = _outline_cells(r + 0.5, c + 0.5, occ.shape)
            occ[rr, cc] = True
        self.occupied = occ
        if occ.any():
            dist = ndimage.distance_transform_edt(~occ, sampling=resolution)
        else:
            dist = np.full(occ.shape, math.inf)
        self.grid = np.asarray(dist, dtype=np.float64)  # (rows y, cols x), m
        # One cell of border reading `outside`: a clipped index lands there, one gather.
        # float32 halves the memory traffic of the hot gather (distances to 1e-7 relative).
        padded = np.full((self.height + 2, self.width + 2), self.outside, dtype=np.float32)
        padded[1:-1, 1:-1] = self.grid
        self._flat = padded.ravel()

    @staticmethod
    def frame(polygons: Sequence[np.ndarray], bounds: tuple[float, float, float, float] | None,
              resolution: float, margin: float
              ) -> tuple[tuple[float, float, float, float], int, int]:
        """The raster's bounds (m; given, or the polygons' (K, 2) vertices' box grown by
        ``margin`` m), columns and rows, as the constructor sets them. Raises ValueError
        for a resolution <= 0, empty bounds, or no bounds and no polygons."""
        if resolution <= 0.0:
            raise ValueError(f"resolution must be > 0 m, got {resolution}")
        if bounds is None:
            if not len(polygons):
                raise ValueError("give bounds when there are no polygons")
            allv = np.concatenate(polygons)
            lo, hi = allv.min(0) - margin, allv.max(0) + margin
            bounds = (float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1]))
        x0, y0, x1, y1 = bounds
        if not (x1 > x0 and y1 > y0):
            raise ValueError(f"bounds must be (xmin, ymin, xmax, ymax) with max > min, got "
                             f"{bounds}")
        return (bounds, max(1, math.ceil((x1 - x0) / resolution)),  # columns (x)
                max(1, math.ceil((y1 - y0) / resolution)))  # rows (y)

    @property
    def arrays(self) -> dict[str, np.ndarray]:
        """The built raster: occupied cells, distances (m) and the padded float32 copy the
        lookups read; what ``arrays=`` takes back."""
        return {"occupied": self.occupied, "grid": self.grid,
                "padded": self._flat.reshape(self.height + 2, self.width + 2)}

    def distance(self, xy: np.ndarray) -> np.ndarray:
        """Distance (m) to the nearest mapped surface for points ``xy`` (..., 2), world
        frame; 0 inside an obstacle, ``outside`` off the raster."""
        xy = np.asarray(xy, dtype=float)
        return self.lookup(xy[..., 0], xy[..., 1])

    def lookup(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """:meth:`distance` for separate coordinate arrays x, y (same shape), m."""
        gx = (np.asarray(x, dtype=float) - self.bounds[0]) * self._inv + 1.0
        gy = (np.asarray(y, dtype=float) - self.bounds[1]) * self._inv + 1.0
        return self.lookup_cells(gx, gy).astype(np.float64)

    def to_cells(self, x: np.ndarray | float, y: np.ndarray | float
                 ) -> tuple[np.ndarray, np.ndarray]:
        """World coordinates (m) as padded-raster cell coordinates (cells; the cell
        [i, i + 1) is padded column / row i), what :meth:`lookup_cells` reads."""
        return ((np.asarray(x) - self.bounds[0]) * self._inv + 1.0,
                (np.asarray(y) - self.bounds[1]) * self._inv + 1.0)

    def lookup_cells(self, gx: np.ndarray, gy: np.ndarray) -> np.ndarray:
        """Distances (m, float32) at padded cell coordinates ``gx, gy`` (see
        :meth:`to_cells`); overwrites neither input. Anything off the raster clips to the
        border, which reads ``outside``."""
        # Clipped to [0, size + 1] the coordinates are >= 0, so truncation is floor.
        ix = np.clip(gx, 0.0, self.width + 1).astype(np.int32)
        iy = np.clip(gy, 0.0, self.height + 1).astype(np.int32)
        iy *= self._pw
        iy += ix
        return self._flat.take(iy)

    def take_cells(self, g: np.ndarray, idx: np.ndarray, out: np.ndarray,
                   inside: bool = False) -> np.ndarray:
        """:meth:`lookup_cells` into caller-owned buffers, for the hot loops: ``g`` (2, ...)
        holds gx, gy (cells; clipped in place unless ``inside`` says that every point is
        known to lie on the padded raster, where the clip changes nothing), ``idx`` is an
        int32 buffer of ``g``'s shape, ``out`` a float32 buffer of ``g[0]``'s shape that
        receives the distances (m). The same numbers as :meth:`lookup_cells`."""
        if not inside:
            np.clip(g[0], 0.0, self.width + 1, out=g[0])
            np.clip(g[1], 0.0, self.height + 1, out=g[1])
        np.copyto(idx, g, casting="unsafe")  # truncation, as astype(int32)
        iy = idx[1]
        iy *= self._pw
        iy += idx[0]
        # Every index is on the raster, so mode="wrap" wraps nothing; it is the mode that
        # writes straight into ``out`` without a bounds check (2x to 3x faster than the
        # default "raise", which buffers; measured on 80 000 points).
        return self._flat.take(iy, out=out, mode="wrap")


def _outline_cells(r: np.ndarray, c: np.ndarray, shape: tuple[int, int]
                   ) -> tuple[np.ndarray, np.ndarray]:
    """Rows and columns of the cells a closed outline passes through, sampled every 0.1
    cell along each edge. ``r, c``: vertex coordinates in cells (cell i spans [i, i + 1))."""
    r0, c0 = r, c
    r1, c1 = np.roll(r, -1), np.roll(c, -1)
    n = np.maximum(2, np.ceil(np.hypot(r1 - r0, c1 - c0) / 0.1).astype(int) + 1)
    e = np.repeat(np.arange(r.size), n)
    t = _linspaces(n)
    rr = np.floor(r0[e] + t * (r1 - r0)[e]).astype(np.intp)
    cc = np.floor(c0[e] + t * (c1 - c0)[e]).astype(np.intp)
    ok = (rr >= 0) & (rr < shape[0]) & (cc >= 0) & (cc < shape[1])
    return rr[ok], cc[ok]


def _linspaces(n: np.ndarray) -> np.ndarray:
    """``np.concatenate([np.linspace(0.0, 1.0, k) for k in n])`` for counts ``k >= 2``, in
    one pass and bit for bit: linspace's ``i * (1 / (k - 1))``, its last sample set to 1."""
    ends = np.cumsum(n)
    first = np.repeat(ends - n, n)
    t = (np.arange(int(ends[-1]) if len(n) else 0) - first).astype(np.float64)
    t *= np.repeat(1.0 / (n - 1).astype(np.float64), n)
    t[ends - 1] = 1.0
    return t


@dataclass(frozen=True, slots=True)
class SonarGeometry:
    """The ring as the robot knows it (robot frame).

    bearings: (n,) beam axes relative to the heading, rad; fov: full cone, rad;
    turret_radius: ring radius, m (ranges are measured from the rim);
    min_range, max_range: m.
    """

    bearings: tuple[float, ...]
    fov: float
    turret_radius: float
    min_range: float
    max_range: float

    @classmethod
    def from_observation(cls, obs: Observation) -> SonarGeometry:
        """The geometry an observation states."""
        return cls(tuple(float(b) for b in obs.bearings), float(obs.fov),
                   float(obs.turret_radius), float(obs.min_range), float(obs.max_range))

    @classmethod
    def nomad200(cls) -> SonarGeometry:
        """16 transducers at 22.5 deg, 30 deg cones, 0.225 m ring, 0.15 to 6.5 m."""
        return cls(tuple(i * 2.0 * math.pi / 16 for i in range(16)), math.radians(30.0),
                   0.225, 0.15, 6.5)


@dataclass(frozen=True, slots=True)
class SensorParams:
    """Likelihood-field mixture parameters (defaults and their source).

    z_hit, z_rand: mixture weights (sec. 6.4). 0.45 / 0.55, far from AMCL's laser 0.95 /
        0.05: in a furnished room a sonar reading comes from something the map lacks about
        as often as from a mapped wall (measured on the generated ``scattered`` family: 38 to
        65 % of the readings integrated came from unmapped furniture), and the floor is what
        such a reading scores at the true pose. With 0.8 / 0.2 the hit peak stood 100 times
        above the floor, so a wrong pose that lined one furniture echo up with a wall gained
        4.6 nats per reading over the truth; now 15 times (2.7 nats).
    sigma_hit, sigma_rel: sigma(z) = sigma_hit + sigma_rel z, m. 5 cm covers the raster
        error (about a quarter to one cell at 5 cm), the 1-inch quantisation (std 0.7 cm)
        and the particle cloud's own spread; 2 % of the range is twice the sonar's 1 %
        range error plus the cone sampling error for point echoes (<= 6.5 % worst case).
    cone_rays: directions sampled across the cone, edges included (see module doc).
    temper: exponent on the scan likelihood, 0 < temper <= 1. The readings are far from
        independent: 16 overlapping cones, and the same echoes again every update_min_d
        (5 cm) of travel, so an update's 8 to 16 readings carry about one reading's worth of
        new evidence. 0.12 (about 1 / 8, one effective reading per update): at 0.5 the
        cloud collapsed to a 2 to 8 cm spread around poses 0.5 to 5 m wrong in the
        ``scattered`` family. Measured with the other defaults (short_margin then 0.75),
        the 95th percentile over runs of the run's p95 error (and the worst run's), for
        temper 0.5 / 0.25 / 0.12 / 0.06: worlds 0-9 with seeds 5 and 6, 1.50 (2.59) / 0.61
        (0.77) / 0.44 (0.90) / 0.38 (0.39) m; 20 other runs (13 the first filter lost, 7 it
        did not), - / 0.85 (1.04) / 0.35 (0.37) / 0.53 (0.85) m. Below 0.12 there is too
        little evidence to hold the heading against the furniture echoes that are kept.
    max_slack: a reading within this of max_range counts as "no echo", m.
    short_margin, short_clearance: the unexpected-obstacle gate (see
        :meth:`SonarLikelihood.unexpected_short`), m: a reading at least ``short_margin``
        shorter than the map predicts from the filter's estimate, whose end point is at
        least ``short_clearance`` from every mapped surface, is left out. 0.3 m: beyond the
        range noise and the cloud's usual spread (about 0.1 m), so a wall the estimate is
        merely a little off from is not taken for furniture, yet short enough to catch
        furniture standing half a metre in front of a wall, whose echoes, kept at 0.75 m,
        pulled the estimate 0.8 m towards the wall (``scattered`` world 9, seed 5). The
        95th percentile over runs of the run's p95 error (worst run) for margins 0.75 /
        0.5 / 0.35 / 0.3 / 0.25 m: worlds 0-9 with seeds 5 and 6, 0.44 (0.90) / 0.34
        (0.37) / 0.28 (0.33) / 0.24 (0.28) / 0.20 (0.26) m; the 20 other runs, 0.35 (0.37)
        / 0.38 (0.66) / 0.26 (0.29) / 0.22 (0.24) / 0.23 (0.24) m; the shipped warehouse,
        tb3-sandbox and office (seeds 0-3) and generated corridor and maze-lite (worlds
        0-1, seeds 0-4) alike at 0.75 and 0.25 (p95 within 0.02 m). 0.2 m of clearance:
        with 0.5 m, furniture within half a metre of a wall was kept and pulled (in
        ``scattered`` world 4, seed 3, a third of the furniture echoes kept were such).
        A margin below the estimate's error can lock it in (walls then look like
        furniture); what stands the gate down then is a reading ``short_margin`` longer
        than predicted, which the walls on the other side give. ``math.inf`` turns the
        gate off.
    min_explained: the gate stands down (leaves nothing out) when fewer than this share of
        the readings end within 2 sigma(z) of a mapped surface as seen from the estimate,
        a sign that the estimate itself is off. 0 (never), since in a furnished room the
        sign does not discriminate: with the estimate within 0.25 m of the truth 44 % of
        the updates had fewer than half explained, against 78 % with it 0.6 m off
        (``scattered`` worlds 2, 4, 6, 9); at 0.5 the gate was off most of the time and
        every furniture echo pulled. Recovery rests on the other safeguard: a reading
        longer than predicted still stands the gate down.
    march_steps: sphere-tracing iterations of the expected range (the march stops short,
        i.e. conservatively, on a beam that grazes a surface for longer).
    """

    z_hit: float = 0.45
    z_rand: float = 0.55
    sigma_hit: float = 0.05
    sigma_rel: float = 0.02
    cone_rays: int = 5
    temper: float = 0.12
    max_slack: float = 1e-6
    short_margin: float = 0.3
    short_clearance: float = 0.2
    march_steps: int = 48
    min_explained: float = 0.0

    def __post_init__(self) -> None:
        if not (self.z_hit > 0.0 and self.z_rand > 0.0):
            raise ValueError("z_hit and z_rand must be > 0 (z_rand keeps unmapped echoes "
                             "survivable)")
        if self.sigma_hit <= 0.0 or self.sigma_rel < 0.0:
            raise ValueError("sigma_hit must be > 0 m and sigma_rel >= 0")
        if self.cone_rays < 1:
            raise ValueError(f"cone_rays must be >= 1, got {self.cone_rays}")
        if not 0.0 < self.temper <= 1.0:
            raise ValueError(f"temper must be in (0, 1], got {self.temper}")
        if not 0.0 <= self.min_explained <= 1.0:
            raise ValueError(f"min_explained must be in [0, 1], got {self.min_explained}")
        if not (self.short_margin > 0.0 and self.short_clearance > 0.0):
            raise ValueError("short_margin and short_clearance must be > 0 m (math.inf: no "
                             "unexpected-obstacle gate)")
        if self.march_steps < 1:
            raise ValueError(f"march_steps must be >= 1, got {self.march_steps}")


class SonarLikelihood:
    """Scores particles against one scan: the cone-aware likelihood field.

    The beam geometry (transducer mounts and the cone directions, robot frame) is
    precomputed; :meth:`log_likelihood` vectorises over particles x beams x cone
    directions.
    """

    def __init__(self, field: LikelihoodField, sonar: SonarGeometry,
                 params: SensorParams | None = None):
        self.field = field
        self.sonar = sonar
        self.params = params or SensorParams()
        p = self.params
        b = np.asarray(sonar.bearings, dtype=float)
        half = sonar.fov / 2.0
        offs = np.linspace(-half, half, p.cone_rays) if p.cone_rays > 1 else np.zeros(1)
        ang = b[:, None] + offs[None, :]  # (n, K) directions, robot frame, rad
        self._mount = np.stack([np.cos(b), np.sin(b)], 1) * sonar.turret_radius  # (n, 2)
        self._ux, self._uy = np.cos(ang), np.sin(ang)  # (n, K)
        self._k = offs.size
        self._work = _Workspace()
        self._floor = p.z_rand / sonar.max_range  # density of a random reading, 1/m
        #: compiled kernels with ``march`` and ``cone_min`` (``nomad_pymunk.control.kernels``,
        #: set by the simulator's localiser when numba is there), or None: the numpy code.
        #: The same floats either way (tests/test_mcl_kernels.py).
        self.compiled: Any = None
        #: the per-update passes with ``end_clearance``, ``particle_cells``,
        #: ``square_scale``, ``scale_shift`` and ``tempered_row_sum``
        #: (``nomad_pymunk.sim.mcl_passes``, set with ``compiled``), or None: the numpy
        #: code. The same floats either way (tests/test_mcl_passes.py).
        self.passes: Any = None

    def used(self, ranges: np.ndarray, fresh: np.ndarray | None) -> np.ndarray:
        """Indices of the readings that carry evidence: fired this scan and not max range."""
        r = np.asarray(ranges, dtype=float)
        ok = r < self.sonar.max_range - self.params.max_slack
        if fresh is not None:
            ok &= np.asarray(fresh, dtype=bool)
        return np.flatnonzero(ok)

    def _cone_ends(self, pose: tuple[float, float, float], beams: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """World-frame mounts (M, 1) and unit cone directions (M, K) of ``beams`` at
        ``pose`` (x m, y m, theta rad): ox, oy (m), ux, uy."""
        c, s = math.cos(pose[2]), math.sin(pose[2])
        mx, my = self._mount[beams, 0], self._mount[beams, 1]
        ox = (pose[0] + c * mx - s * my)[:, None]
        oy = (pose[1] + s * mx + c * my)[:, None]
        ux, uy = self._ux[beams], self._uy[beams]
        return ox, oy, c * ux - s * uy, s * ux + c * uy

    def expected_ranges(self, pose: tuple[float, float, float], beams: np.ndarray
                        ) -> np.ndarray:
        """Range (m, from the rim) at which the map predicts the first echo of each of
        ``beams`` from ``pose`` (world frame): the nearest surface over the cone's sampled
        directions, ``max_range`` when none is nearer.

        Sphere tracing on the distance field (the field has no ray casting): a point whose
        cell reads d lies at least d - resolution / sqrt(2) from every occupied cell
        centre, so a step of d - resolution (at least half a cell) never jumps an occupied
        cell; a direction stops in an occupied cell (reads 0) or at max range. After
        ``march_steps`` a direction reports how far it got, which can only make the
        prediction shorter (fewer readings look short: the safe side).
        """
        return self._march(*self._cone_ends(pose, beams))

    def _march(self, ox: np.ndarray, oy: np.ndarray, ux: np.ndarray, uy: np.ndarray
               ) -> np.ndarray:
        """:meth:`expected_ranges` from :meth:`_cone_ends`' arrays (world frame, m).

        The arithmetic is :meth:`LikelihoodField.lookup`'s, step for step, on x and y
        stacked into one (2, M, K) array and preallocated buffers: about 16 numpy calls
        an iteration instead of 40 (the arrays are 80 elements; the call overhead was the
        cost)."""
        f = self.field
        zmax = self.sonar.max_range
        res = f.resolution
        half = 0.5 * res
        compiled = self.compiled
        if compiled is not None:  # the same floats, each direction stopping on its own
            # the mounts' column ((M, 1), as _cone_ends gives them: broadcast_to's wrapper
            # cost 6 us a call)
            mx, my = ((ox[:, 0], oy[:, 0]) if ox.shape == oy.shape == (ux.shape[0], 1)
                      else (np.broadcast_to(ox, ux.shape)[:, 0],
                            np.broadcast_to(oy, ux.shape)[:, 0]))
            return compiled.march(
                f._flat, f._pw, f.bounds[0], f.bounds[1], f._inv, f.width + 1.0,
                f.height + 1.0, np.ascontiguousarray(mx), np.ascontiguousarray(my),
                np.ascontiguousarray(ux), np.ascontiguousarray(uy), float(zmax), half, res,
                self.params.march_steps)
        m, k = ux.shape
        o = np.stack([np.broadcast_to(ox, (m, k)), np.broadcast_to(oy, (m, k))])
        u = np.stack([ux, uy])  # (2, M, K)
        lo = np.array(f.bounds[:2]).reshape(2, 1, 1)
        hi = np.array([f.width + 1.0, f.height + 1.0]).reshape(2, 1, 1)
        # float64 scalars: a float32 distance is compared and stepped in float64, as the
        # float64 copy lookup() makes would be
        half, res64 = np.float64(half), np.float64(res)
        t = np.zeros((m, k))
        g = np.empty((2, m, k))
        idx = np.empty((2, m, k), dtype=np.int32)
        d = np.empty((m, k), dtype=np.float32)
        step = np.empty((m, k))
        live = np.empty((m, k), dtype=bool)
        going = np.empty((m, k), dtype=bool)
        for _ in range(self.params.march_steps):
            np.multiply(t, u, out=g)  # t * u, then + o: the point o + t u
            g += o
            g -= lo  # (x - x0) / resolution + 1: padded cells, as to_cells
            g *= f._inv
            g += 1.0
            np.maximum(g, 0.0, out=g)  # np.clip's arithmetic, one call for x and y
            np.minimum(g, hi, out=g)
            f.take_cells(g, idx, d, inside=True)
            np.greater_equal(d, half, out=live)
            np.less(t, zmax, out=going)
            live &= going
            if not np.count_nonzero(live):
                break
            np.subtract(d, res64, out=step)
            np.maximum(step, half, out=step)
            np.add(t, step, out=t, where=live)  # a stopped direction keeps its t
        return np.minimum(t, zmax).min(axis=1)

    def unexpected_short(self, pose: tuple[float, float, float], ranges: np.ndarray,
                         beams: np.ndarray) -> np.ndarray:
        """For each of ``beams``: is its reading an unexpected obstacle as seen from
        ``pose`` (the filter's estimate, world frame)? (M,) bool.

        Probabilistic Robotics sec. 6.3 gives such readings the z_short component; the
        likelihood field has no expected range, and an unmapped post or pallet that one
        wrong pose can line up with a mapped rack pulls the cloud to that pose however
        small z_short is (the hit term is 2 orders of magnitude above it, evidence after
        evidence). So, as the distance filter of Fox, Burgard & Thrun (1999, "Markov
        localization for mobile robots in dynamic environments", sec. 4.2) does, a reading
        is left out for every particle when it is at least ``short_margin`` shorter than
        the range the map predicts from the estimate AND its end point (nearest over the
        cone) is at least ``short_clearance`` from every mapped surface. Only the beams
        passing the cheap clearance test are marched. Nothing is left out when the
        estimate itself looks wrong, since the readings that would correct it then look
        short too: when fewer than ``min_explained`` of ``beams`` end within 2 sigma(z) of
        a mapped surface (the default 0 never stands down on this count), or when a
        marched reading is at least ``short_margin`` LONGER than predicted (an echo from
        beyond a mapped surface, which no obstacle explains).
        """
        p = self.params
        beams = np.asarray(beams, dtype=np.intp)
        out = np.zeros(beams.size, dtype=bool)
        if beams.size == 0 or not (math.isfinite(p.short_margin)
                                   and math.isfinite(p.short_clearance)):
            return out
        z = np.asarray(ranges, dtype=float)[beams]
        if self.passes is not None:  # the same end points and clearances, one pass
            ox, oy, ux, uy, clear = self._clearance_compiled(pose, beams, z)
        else:
            ox, oy, ux, uy = self._cone_ends(pose, beams)
            clear = self.field.lookup(ox + z[:, None] * ux, oy + z[:, None] * uy).min(axis=1)
        # Consistency first: an estimate that leaves most readings unexplained (end point
        # beyond 2 sigma(z) of every mapped surface) is itself off, and then the readings
        # that would correct it look short too: gating them would lock the error in.
        explained = clear <= 2.0 * (p.sigma_hit + p.sigma_rel * z)
        if int(explained.sum()) < p.min_explained * beams.size:
            return out
        cand = np.flatnonzero(clear >= p.short_clearance)
        if cand.size:
            exp = self._march(ox[cand], oy[cand], ux[cand], uy[cand])
            if (z[cand] >= exp + p.short_margin).any():
                # An echo from beyond a surface the map puts in the way: no unmapped
                # obstacle explains that, the estimate itself is off; leaving out its
                # short readings would lock the error in. Nothing is left out.
                return out
            out[cand] = z[cand] <= exp - p.short_margin
        return out

    def _clearance_compiled(self, pose: tuple[float, float, float], beams: np.ndarray,
                            z: np.ndarray) -> tuple[np.ndarray, ...]:
        """:meth:`_cone_ends` of ``beams`` at ``pose`` and the least field distance (m)
        over each beam's cone end points at its reading ``z`` (m), by the passes'
        ``end_clearance``: ox, oy (M, 1), ux, uy (M, K), clearance (M,)."""
        f = self.field
        m = beams.size
        c, s = math.cos(pose[2]), math.sin(pose[2])
        ox, oy, clear = np.empty((m, 1)), np.empty((m, 1)), np.empty(m)
        ux, uy = np.empty((m, self._k)), np.empty((m, self._k))
        self.passes.end_clearance(
            f._flat, f._pw, f.bounds[0], f.bounds[1], f._inv, f.width + 1.0, f.height + 1.0,
            float(pose[0]), float(pose[1]), c, s, self._mount[beams, 0], self._mount[beams, 1],
            z, self._ux[beams], self._uy[beams], ox[:, 0], oy[:, 0], ux, uy, clear)
        return ox, oy, ux, uy, clear

    def log_likelihood(self, particles: np.ndarray, ranges: np.ndarray,
                       fresh: np.ndarray | None = None,
                       trig: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
        """Tempered log p(scan | pose) for each particle (N,), up to a constant.

        particles: (N, 3) x m, y m, theta rad, world frame; ranges: (n,) m from the rim;
        fresh: (n,) bool or None (all fired); trig: cos and sin of ``particles[:, 2]`` if
        the caller has them (the same numbers either way). Zeros when no reading carries
        evidence.
        """
        return self.beams_log_likelihood(particles, ranges, self.used(ranges, fresh), trig)

    def beams_log_likelihood(self, particles: np.ndarray, ranges: np.ndarray,
                             beams: np.ndarray,
                             trig: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
        """:meth:`log_likelihood` of the readings ``beams`` (ascending indices of
        :meth:`used` readings, intp), as ``fresh`` = those beams gives it."""
        n = particles.shape[0]
        if beams.size == 0:
            return np.zeros(n)
        f = self.field
        z = np.asarray(ranges, dtype=float)[beams]
        if self.passes is not None:  # the same float32 end points and reach, one pass
            ex = np.empty((self._k, beams.size), np.float32)
            ey = np.empty((self._k, beams.size), np.float32)
            reach = self.passes.end_cells(self._mount, self._ux, self._uy, beams, z, f._inv,
                                          ex, ey)
        else:
            ex = (self._mount[beams, 0] + z * self._ux[beams].T) * f._inv  # (K, M) cells
            ey = (self._mount[beams, 1] + z * self._uy[beams].T) * f._inv
            reach = float(np.sqrt(ex * ex + ey * ey).max())  # farthest end point, cells
            ex, ey = ex.astype(np.float32), ey.astype(np.float32)
        th = particles[:, 2]
        cos_th, sin_th = trig if trig is not None else (np.cos(th), np.sin(th))
        # Laid out (K, M, N): every elementwise pass runs along the particles (a long
        # inner axis, one operand a scalar), the min over the cone reduces the outer axis.
        g, idx, tmp, dk, dmin, a = self._work.views(self._k, beams.size, n)
        if self.passes is not None:  # the same cells and float32 copies, one pass
            c, s, px, py = (np.empty(n, np.float32) for _ in range(4))
            lo_x, hi_x, lo_y, hi_y = self.passes.particle_cells(
                particles[:, 0], particles[:, 1], cos_th, sin_th, f.bounds[0], f.bounds[1],
                f._inv, px, py, c, s)
        else:
            gx, gy = f.to_cells(particles[:, 0], particles[:, 1])
            lo_x, hi_x, lo_y, hi_y = gx.min(), gx.max(), gy.min(), gy.max()
            c, s = cos_th.astype(np.float32), sin_th.astype(np.float32)
            px, py = gx.astype(np.float32), gy.astype(np.float32)
        # Every end point on the padded raster (1 cell of slack for float32 rounding,
        # which is 1e-4 cell here): then the clip of the lookup changes nothing, skip it.
        inside = bool(lo_x - reach >= 1.0 and hi_x + reach <= f.width
                      and lo_y - reach >= 1.0 and hi_y + reach <= f.height)
        compiled = self.compiled
        if compiled is not None:  # the same float32 end points and distances, one pass
            compiled.cone_min(f._flat, f._pw, f.width + 1.0, f.height + 1.0, inside, c, s,
                              px, py, ex, ey, dmin)
            return self._score(dmin, a, z)
        ex, ey = ex[:, :, None], ey[:, :, None]
        gx, gy = g[0], g[1]  # (K, M, N) world end points in cells
        np.multiply(c, ex, out=gx)  # c ex - s ey + px, as float32, in this order
        np.multiply(s, ey, out=tmp)
        gx -= tmp
        gx += px
        np.multiply(s, ex, out=gy)  # s ex + c ey + py
        np.multiply(c, ey, out=tmp)
        gy += tmp
        gy += py
        f.take_cells(g, idx, dk, inside)
        np.minimum.reduce(dk, axis=0, out=dmin)  # (M, N) m
        return self._score(dmin, a, z)

    def _score(self, dmin: np.ndarray, a: np.ndarray, z: np.ndarray) -> np.ndarray:
        """The tempered log-likelihood (N,) from the least end-point distances ``dmin``
        (M, N; m, float32) of the readings ``z`` (M,; m); ``a``: (N, M) float64 scratch.

        Elementwise in the (M, N) layout of ``dmin`` (each pass runs along the particles),
        the sum over the beams as numpy's ``sum(axis=1)`` of the (N, M) layout adds (see
        :func:`row_sum`): the same floats as that sum, without its per-particle calls."""
        p = self.params
        m, n = dmin.shape
        b = a.reshape(-1)[:m * n].reshape(m, n)
        sig = (p.sigma_hit + p.sigma_rel * z)[:, None]  # (M, 1) m
        # Table 6.3: q *= z_hit prob(dist, sigma_hit) + z_random / z_max
        amp = p.z_hit / (math.sqrt(2.0 * math.pi) * sig)
        k = self.passes
        if k is not None and 1 <= m <= 128:  # the same floats, fewer passes
            k.square_scale(dmin, (-0.5 / (sig * sig))[:, 0], b)
            np.exp(b, out=b)
            k.scale_shift(b, amp[:, 0], self._floor)
            np.log(b, out=b)
            out = np.empty(n)
            k.tempered_row_sum(b, p.temper, out)
            return out
        b[...] = dmin  # m, float64 from here
        b *= b
        b *= -0.5 / (sig * sig)
        np.exp(b, out=b)
        b *= amp
        b += self._floor
        np.log(b, out=b)
        return p.temper * row_sum(b)


def row_sum(rows: np.ndarray) -> np.ndarray:
    """``rows.T.sum(axis=1)`` of a C-ordered copy, bit for bit, for (M, N) ``rows``: the
    sum over the M rows, each of the N sums added in the order numpy's pairwise summation
    adds a contiguous run of M doubles (the identity 0, then: M < 8 one after another; up
    to 128, eight running partial sums combined as ((r0 + r1) + (r2 + r3)) + ((r4 + r5) +
    (r6 + r7)), then the rest one after another; ``numpy/_core/src/umath/loops_utils.h``).
    One pass per row instead of one reduction call per column (16 x 1000: 8x faster)."""
    m = rows.shape[0]
    if not 1 <= m <= 128:
        return np.ascontiguousarray(rows.T).sum(axis=1)
    if m < 8:
        res = rows[0] + 0.0
        for i in range(1, m):
            res += rows[i]
    else:
        r = [rows[j].copy() for j in range(8)]
        i = 8
        while i < m - m % 8:
            for j in range(8):
                r[j] += rows[i + j]
            i += 8
        r[0] += r[1]
        r[2] += r[3]
        r[4] += r[5]
        r[6] += r[7]
        r[0] += r[2]
        r[4] += r[6]
        res = r[0]
        res += r[4]
        for rest in range(i, m):
            res += rows[rest]
    return 0.0 + res  # the identity the reduction starts from (-0.0 becomes 0.0, as there)


class _Workspace:
    """Reused buffers of :meth:`SonarLikelihood.log_likelihood` (K cone directions, M
    beams, N particles): 5 x 16 x 1000 is 80 000 end points, and allocating their arrays
    afresh every update is avoidable work on the hot path. Grown on demand."""

    def __init__(self) -> None:
        self._size = 0
        self._np = 0

    def views(self, k: int, m: int, n: int) -> tuple[np.ndarray, ...]:
        """(2, K, M, N) float32 coordinates and int32 indices, (K, M, N) float32 scratch and
        distances, an (M, N) float32 minimum and an (N, M) float64 work array."""
        size, npts = k * m * n, m * n
        if size > self._size or npts > self._np:
            self._size, self._np = max(size, self._size), max(npts, self._np)
            self._g = np.empty(2 * self._size, dtype=np.float32)
            self._i = np.empty(2 * self._size, dtype=np.int32)
            self._t = np.empty(self._size, dtype=np.float32)
            self._d = np.empty(self._size, dtype=np.float32)
            self._m = np.empty(self._np, dtype=np.float32)
            self._a = np.empty(self._np)
        shape = (k, m, n)
        return (self._g[:2 * size].reshape((2, *shape)), self._i[:2 * size].reshape((2, *shape)),
                self._t[:size].reshape(shape), self._d[:size].reshape(shape),
                self._m[:npts].reshape(m, n), self._a[:npts].reshape(n, m))
