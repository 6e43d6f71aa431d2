"""Global route over a known floor plan: waypoints between rooms, for the local controller.

Everything is in the world frame (= the odometry frame at the start), metres. The robot is a
disc of radius ``radius`` (0.225 m, the Nomad 200); a route is a polyline of waypoints (start
first, goal last) along which the disc, grown by ``margin`` (0.1 m), touches no mapped
obstacle. The paper's controller drives each leg (start -> next waypoint) with its own spline
planner and reactive avoidance; this module only knows the *mapped* obstacles (the floor
plan), never the furniture.

**Method: a grid on a distance transform** (not a visibility graph), because

* the maps this serves go up to a 30 x 50 m warehouse with hundreds of polygons, many of them
  vectorised SLAM noise with many vertices: a visibility graph has O(n^2) edges in the number
  of vertices n (thousands here) and each edge needs a collision test; a grid's cost grows
  with the floor area only (600 k cells at 0.05 m for 30 x 50 m);
* a clearance-aware cost is a by-product of the distance transform, and the route should keep
  to the middle of corridors and doors (the controller keeps ``C_s`` from surfaces where it
  can), which a visibility graph (taut string, hugging every inflated corner) cannot;
* extra blocked regions (a box the sonar found across a corridor) are rasterised into the
  same grid: re-routing reuses the graph and only cuts the blocked cells out.

Steps (built once per map by :class:`RouteMap`, then :meth:`RouteMap.plan` per route):

1. Raster: a cell is occupied when its centre lies in (or on) a mapped polygon
   (``shapely.intersects_xy``'s answer, found by row scans: :func:`..raster.centres_covered`);
   a polygon thinner than two cells (2 area / perimeter) also occupies every cell its
   boundary passes, so thin walls stay closed. The bounds are a wall.
2. Signed distance field ``sdf`` (m, robot centre to the nearest mapped surface, negative
   inside): ``scipy.ndimage.distance_transform_edt`` of the free and of the occupied cells,
   each minus half a cell (the surface lies between a free and an occupied centre), so the
   error is about +-res/2. A cell is *free* for the disc when ``sdf >= radius + margin``.
3. Cost per metre (a clearance penalty like the inflation layer of ROS costmap_2d / Nav2,
   here quadratic): ``c(d) = 1 + w ((C - d) / (C - r_i))^2`` for ``r_i <= d < C`` and 1 beyond,
   ``r_i = radius + margin``, ``C`` = ``preferred_clearance`` (C_s, 0.5 m), ``w`` =
   ``clearance_weight``. Inside a corridor or a door narrower than ``2 C`` the cheapest line
   is the middle; in the open any line at ``C`` or more from surfaces costs its length.
4. Shortest path: Dijkstra (``scipy.sparse.csgraph.dijkstra``) on the 8-connected graph of
   the free cells, edge weight = mean cost of its two cells x step length (m). Blocked cells
   lose their out-edges (a copy of the weights per plan; the structure is reused).
5. String pulling: from each waypoint the farthest later grid node reachable by a straight leg
   whose every sample is free *and* whose cost is no more than the cost of the grid path it
   replaces (so a shortcut never trades clearance for length beyond what the Dijkstra path
   did). With polygons known, each kept leg is then checked exactly with shapely (an
   ``STRtree`` query) to be at least ``r_i - res/2`` from every mapped polygon and blocked
   region; a leg that is not is shortened.

**Start or goal near an obstacle** (decided here): a point *inside* a mapped polygon or a
blocked region, or outside the bounds, raises :class:`RouteError` naming the point and the
obstacle. A point outside every obstacle but within the inflation band (closer than
``r_i``) is connected by a straight leg to the nearest free cell (searched within ``r_i`` +
2 cells) and the route's ``notes`` say so; that first (or last) leg is the only one allowed
inside the band. No free cell near enough: :class:`RouteError`.

**No route**: :class:`NoRoute` (with ``reason``) when the free cells of start and goal are
not connected, e.g. when the only door is blocked.

Measured (``tools/bench_route.py``, 2-core machine shared with others): a 0.8 m door in a
0.1 m wall is passable at every resolution from 0.02 to 0.1 m for ten sub-cell placements of
the door each (the disc's centre has a 0.15 m band, the field's error is +-res/2), the route
keeps 0.36-0.38 m from the jambs. Around one square the route is 0.07 % longer than the hand
shortest path with ``clearance_weight=0`` and 2.2 % longer (clearance 0.49 m instead of
0.325 m) with the default 4. A corner-to-corner route (62-64 m) on 30 x 50 m floors: a
synthetic warehouse of 402 polygons at 0.05 m (0.6 M cells, build 0.6 s) 0.24 s; the Nav2
warehouse map as pixels at 0.03 m (1.7 M cells, build 3.1 s) 0.86 s, 2 x 2 pooled at 0.06 m
0.19 s; the same map vectorised to 380 polygons / 3839 vertices at 0.05 m 0.35 s. A re-route
with a box across the longest leg costs the same (Dijkstra over the whole grid dominates).

The grid maths (steps 1-4) are :mod:`.routegrid`, the string pulling (step 5)
:mod:`.stringpull`, the free width along a route :mod:`.routewidth`. One concept: the
route map and planning on it (start and goal placement, Dijkstra, exact leg checks, the
one-shot helpers); about 570 lines because this docstring (about 70 lines) is the
method's specification and ``plan``'s start/goal rules read best beside it.
"""

from __future__ import annotations

import itertools
import math
from collections import OrderedDict
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import shapely
from scipy import ndimage
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from .. import arraycache
from ..pages import small_pages
from . import jit, routewidth
from .routegrid import (
    Bounds,
    Point,
    build_graph,
    clearance_cost,
    grid_shape,
    raster,
    signed_distance,
    without_out_edges,
)
from .routewidth import samples
from .stringpull import string_pull


class RouteError(ValueError):
    """Start or goal cannot be used: inside an obstacle, outside the bounds, or boxed in.

    ``point`` is the offending point (m, world), ``which`` is ``"start"`` or ``"goal"``,
    ``obstacle`` is ``(kind, index)`` with kind ``"mapped"`` (index into the polygons),
    ``"blocked"`` (index into ``blocked``), ``"bounds"`` or ``"grid"`` (an occupied cell of
    an occupancy-grid map; index = flat cell index), or None.
    """

    def __init__(
        self, message: str, point: Point, which: str, obstacle: tuple[str, int] | None = None
    ) -> None:
        super().__init__(message)
        self.point = point
        self.which = which
        self.obstacle = obstacle


class NoRoute(Exception):  # named for the "no_route" end reason
    """No collision-free route for the inflated disc exists between start and goal."""

    def __init__(self, reason: str, start: Point, goal: Point) -> None:
        super().__init__(reason)
        self.reason = reason
        self.start = start
        self.goal = goal


@dataclass(frozen=True)
class Route:
    """A planned route (world frame, m).

    ``waypoints``: start first, goal last. ``length``: polyline length (m). ``cost``: its
    clearance-weighted length (m; equal to ``length`` where every leg keeps ``C``).
    ``clearance``: smallest distance from a leg to a mapped surface (m; exact with polygons,
    from the distance field on a grid map). ``notes``: what was decided on the way (snapped
    start or goal).
    """

    waypoints: tuple[Point, ...]
    length: float
    cost: float
    clearance: float
    notes: tuple[str, ...] = ()


#: Built maps by their constructor's arguments (polygons as WKB, every number by repr): a
#: sweep worker runs the same floor plan many times (seeds x controllers), and building
#: its grid, distance field and graph was 35-55 ms of a generated room's 60 ms set-up.
#: A map is never written after it is built (its arrays are made read-only, so that a
#: write would raise rather than reach the next run); a hit hands the new map the same
#: attributes, the same numbers as a fresh build. The last few maps only.
_BUILT: OrderedDict[tuple[Any, ...], dict[str, Any]] = OrderedDict()
_BUILT_KEPT = 4


def _keep_built(key: tuple[Any, ...], m: RouteMap) -> None:
    for name in ("occupied", "sdf", "free", "cell_cost"):
        getattr(m, name).flags.writeable = False
    for a in (m._graph.data, m._graph.indices, m._graph.indptr):
        a.flags.writeable = False
    _BUILT[key] = dict(m.__dict__)
    while len(_BUILT) > _BUILT_KEPT:
        _BUILT.popitem(last=False)


#: The modules whose code decides a route map's arrays (their source is in the disk key).
_SOURCES = ("control/route.py", "control/routegrid.py", "raster.py")


def _disk_key(key: tuple[Any, ...], bounds: Bounds) -> str:
    """The :mod:`..arraycache` entry of the map of constructor key ``key`` (polygons as
    WKB, the bounds given and the numbers) with the ``bounds`` used."""
    wkbs, given, numbers = key
    return arraycache.key("route map", [*wkbs, given.encode(), numbers.encode(),
                                        repr(bounds).encode()], _SOURCES)


#: Grid paths a map remembers (see :meth:`RouteMap._grid_path`).
_PATHS_KEPT = 16


def _dijkstra_path(graph: csr_matrix, s_idx: int, g_idx: int) -> list[int] | None:
    """The flat cells of the shortest path s_idx -> g_idx on ``graph`` (scipy's Dijkstra
    from s_idx over the whole graph, back along its predecessors), or None: unreachable."""
    dist, pred = dijkstra(graph, indices=s_idx, return_predecessors=True)
    if not math.isfinite(dist[g_idx]):
        return None
    cells = [g_idx]
    while cells[-1] != s_idx:
        cells.append(int(pred[cells[-1]]))
    cells.reverse()
    return cells


def _as_geometry(p: object) -> shapely.Geometry:
    g = p if isinstance(p, shapely.Geometry) else shapely.Polygon([tuple(v) for v in p])
    return g if g.is_valid else shapely.make_valid(g)


def polyline_length(points: Sequence[Point]) -> float:
    """Length (m) of the polyline through ``points``."""
    a = np.asarray(points, dtype=float)
    return float(np.hypot(*np.diff(a, axis=0).T).sum()) if len(a) > 1 else 0.0


class RouteMap:
    """The grid of one floor plan, built once, planned on many times.

    ``polygons``: the mapped obstacles, each a vertex list [(x, y), ...] in m (world frame)
    or a shapely geometry. ``bounds``: ((xmin, ymin), (xmax, ymax)) in m, a wall; default the
    polygons' box grown by ``r_i + max(1, 2 C)``. ``radius``, ``margin`` (m): the disc and
    the extra clearance, ``r_i = radius + margin``. ``resolution``: cell size (m).
    ``preferred_clearance`` (m, C_s) and ``clearance_weight`` (dimensionless): the cost of
    step 3 in the module docstring; weight 0 gives the plain shortest path.
    """

    def __init__(
        self,
        polygons: Iterable[object],
        bounds: Bounds | None = None,
        radius: float = 0.225,
        margin: float = 0.1,
        resolution: float = 0.05,
        preferred_clearance: float = 0.5,
        clearance_weight: float = 4.0,
    ) -> None:
        geoms = [_as_geometry(p) for p in polygons]
        key = (tuple(shapely.to_wkb(geoms)) if geoms else (), repr(bounds), repr(
            (float(radius), float(margin), float(resolution), float(preferred_clearance),
             float(clearance_weight))))
        built = _BUILT.get(key)
        if built is not None:  # this floor plan again (another seed, another controller)
            _BUILT.move_to_end(key)
            self.__dict__.update(built)
            return
        if bounds is None:
            if not geoms:
                raise ValueError("bounds are needed when there are no polygons")
            x0, y0, x1, y1 = shapely.total_bounds(geoms)
            pad = radius + margin + max(1.0, 2.0 * preferred_clearance)
            bounds = ((x0 - pad, y0 - pad), (x1 + pad, y1 + pad))
        (bx0, by0), (bx1, by1) = bounds
        if not (bx1 > bx0 and by1 > by0):
            raise ValueError(f"empty bounds {bounds}")
        res = float(resolution)
        self._setup_frame(res, (bx0 - res, by0 - res), bounds)
        self.polygons: tuple[shapely.Geometry, ...] = tuple(geoms)
        self._tree = shapely.STRtree(geoms) if geoms else None
        disk = _disk_key(key, bounds) if (
            arraycache.enabled() and math.prod(self._shape) >= arraycache.MIN_CELLS) else None
        self._disk: str | None = disk  # the map's entry on disk (None: not cached there)
        self._paths: dict[tuple[int, int], tuple[int, ...]] = {}  # shared by the kept maps
        hit = arraycache.load(disk) if disk is not None else None
        if hit is not None:  # built by an earlier process: the same arrays, bit for bit
            self._restore(hit, radius, margin, preferred_clearance, clearance_weight)
        else:
            with small_pages():  # fresh set-up arrays: no huge-page compaction (..pages)
                occ = np.zeros(self._shape, dtype=bool)  # one ring of wall cells outside
                occ[[0, -1], :] = True
                occ[:, [0, -1]] = True
                for g in geoms:
                    occ |= self._raster(g, thin=True)
                occ[[0, -1], :] = True
                occ[:, [0, -1]] = True
                self._finish(occ, radius, margin, preferred_clearance, clearance_weight)
            if disk is not None:
                arraycache.store(disk, self._arrays())
        _keep_built(key, self)

    @classmethod
    def from_occupancy(
        cls,
        occupied: np.ndarray,
        resolution: float,
        origin: Point,
        radius: float = 0.225,
        margin: float = 0.1,
        preferred_clearance: float = 0.5,
        clearance_weight: float = 4.0,
    ) -> RouteMap:
        """A map straight from an occupancy grid: ``occupied[i, j]`` is the cell whose lower
        left corner is ``origin + (j, i) * resolution`` (row 0 at the *bottom*, i.e. a ROS
        PGM flipped upside down). The cells outside the grid are a wall; there are no
        polygons, so clearances come from the distance field (+-res/2)."""
        self = cls.__new__(cls)
        occ = np.asarray(occupied, dtype=bool)
        ny, nx = occ.shape
        res = float(resolution)
        ox, oy = float(origin[0]), float(origin[1])
        bounds = ((ox, oy), (ox + nx * res, oy + ny * res))
        padded = np.ones((ny + 2, nx + 2), dtype=bool)
        padded[1:-1, 1:-1] = occ
        self._setup_frame(res, (ox - res, oy - res), bounds)
        self.polygons = ()
        self._tree = None
        self._disk, self._paths = None, {}
        with small_pages():
            self._finish(padded, radius, margin, preferred_clearance, clearance_weight)
        return self

    # --- construction -------------------------------------------------------------------

    def _setup_frame(self, res: float, corner: Point, bounds: Bounds) -> None:
        self.resolution = res
        self._x0, self._y0 = float(corner[0]), float(corner[1])
        self.bounds = (
            (float(bounds[0][0]), float(bounds[0][1])),
            (float(bounds[1][0]), float(bounds[1][1])),
        )
        self._shape = grid_shape(self.bounds, res)

    def _raster(self, g: shapely.Geometry, thin: bool) -> np.ndarray:
        """:func:`.routegrid.raster` of ``g`` on this map's grid."""
        return raster(g, (self._x0, self._y0), self.resolution, self._shape, thin)

    def _finish(
        self, occ: np.ndarray, radius: float, margin: float, clear: float, weight: float
    ) -> None:
        res = self.resolution
        self.radius, self.margin = float(radius), float(margin)
        self.inflation = self.radius + self.margin
        self.preferred_clearance, self.clearance_weight = float(clear), float(weight)
        self.occupied = occ
        # signed distance (m) from a cell centre to the nearest mapped surface
        self.sdf = signed_distance(occ, res)
        self.free = self.sdf >= self.inflation
        self.cell_cost = np.where(self.free, self.cost_of_clearance(self.sdf), np.inf)
        self._graph = build_graph(self.free, self.cell_cost, res)

    def _arrays(self) -> dict[str, np.ndarray]:
        """What :meth:`_finish` computed, as the disk cache keeps it."""
        g = self._graph
        return {"occupied": self.occupied, "sdf": self.sdf, "free": self.free,
                "cell_cost": self.cell_cost, "data": g.data, "indices": g.indices,
                "indptr": g.indptr}

    def _restore(self, a: dict[str, np.ndarray], radius: float, margin: float, clear: float,
                 weight: float) -> None:
        """:meth:`_finish` from the arrays :meth:`_arrays` gave (read-only, as a kept map's)."""
        self.radius, self.margin = float(radius), float(margin)
        self.inflation = self.radius + self.margin
        self.preferred_clearance, self.clearance_weight = float(clear), float(weight)
        self.occupied, self.sdf, self.free = a["occupied"], a["sdf"], a["free"]
        self.cell_cost = a["cell_cost"]
        n = self.occupied.size
        self._graph = csr_matrix((a["data"], a["indices"], a["indptr"]), shape=(n, n))

    def cost_of_clearance(self, d: np.ndarray | float) -> np.ndarray:
        """Cost per metre at clearance ``d`` (m): 1 at ``C`` or more, ``1 + w`` at ``r_i``."""
        return clearance_cost(d, self.inflation, self.preferred_clearance,
                              self.clearance_weight)

    # --- queries ------------------------------------------------------------------------

    def cell_of(self, p: Point) -> tuple[int, int]:
        """(row, col) of the cell holding the point p (m, world)."""
        return (
            int(math.floor((p[1] - self._y0) / self.resolution)),
            int(math.floor((p[0] - self._x0) / self.resolution)),
        )

    def centre_of(self, i: int, j: int) -> Point:
        """Centre (m, world) of cell (row i, col j)."""
        return (
            self._x0 + (j + 0.5) * self.resolution,
            self._y0 + (i + 0.5) * self.resolution,
        )

    def clearance_at(self, points: np.ndarray) -> np.ndarray:
        """Distance (m) from each point (N x 2, world) to the nearest mapped surface, from
        the distance field (bilinear, +-res/2; negative inside). Points off the grid: -1."""
        p = np.atleast_2d(np.asarray(points, dtype=float))
        rows = (p[:, 1] - self._y0) / self.resolution - 0.5
        cols = (p[:, 0] - self._x0) / self.resolution - 0.5
        compiled = jit.kernels()
        if compiled is not None:  # scipy's arithmetic, compiled: the same floats, 5-40x faster
            return compiled.bilinear(self.sdf, rows, cols, -1.0, np.empty(rows.size))
        return ndimage.map_coordinates(self.sdf, [rows, cols], order=1, mode="constant", cval=-1)

    def leg_clearance(self, a: Point, b: Point) -> float:
        """Smallest distance (m) from the segment a-b to a mapped surface (bounds included on
        a grid map): exact (shapely) when the map has polygons, else from the field."""
        if self._tree is not None:
            seg = shapely.LineString([a, b]) if a != b else shapely.Point(a)
            _, dist = self._tree.query_nearest(seg, return_distance=True, all_matches=False)
            return float(dist[0]) if len(dist) else math.inf
        return float(self.clearance_at(samples(a, b, 0.25 * self.resolution)).min())

    def _nearest_surface(self, pt: shapely.Point, blocked: Sequence[shapely.Geometry]) -> str:
        """What of the map and the blocked regions lies nearest ``pt``, and how far (m), as
        a note's words: the band a point lies in is a blocked region's as often as the
        map's (a start beside furniture the sonar found, metres from any wall)."""
        p = (pt.x, pt.y)
        mapped = self.leg_clearance(p, p)
        near = min(((float(g.distance(pt)), k) for k, g in enumerate(blocked)),
                   default=(math.inf, -1))
        if near[0] < mapped:
            return f"{near[0]:.3f} m from blocked region {near[1]}"
        return f"{mapped:.3f} m from a mapped surface"

    def _blocked_mask(self, blocked: Sequence[shapely.Geometry]) -> np.ndarray:
        mask = np.zeros(self._shape, dtype=bool)
        for g in blocked:
            mask |= self._raster(g.buffer(self.inflation), thin=False)
        return mask

    def _check_point(
        self, p: Point, which: str, blocked: Sequence[shapely.Geometry], ok: np.ndarray
    ) -> tuple[tuple[int, int], str | None]:
        """The cell a route from/to p starts/ends at, and a note if p had to be snapped."""
        (bx0, by0), (bx1, by1) = self.bounds
        if not (bx0 <= p[0] <= bx1 and by0 <= p[1] <= by1):
            raise RouteError(
                f"{which} {p} is outside the map bounds {self.bounds}", p, which, ("bounds", -1)
            )
        pt = shapely.Point(p)
        if self._tree is not None:
            hit = self._tree.query(pt, predicate="intersects")
            if len(hit):
                k = int(hit[0])
                raise RouteError(
                    f"{which} {p} is inside mapped polygon {k}: "
                    f"{shapely.get_coordinates(self.polygons[k].exterior).tolist()[:-1]}"
                    if isinstance(self.polygons[k], shapely.Polygon)
                    else f"{which} {p} is inside mapped obstacle {k}: {self.polygons[k].wkt}",
                    p,
                    which,
                    ("mapped", k),
                )
        i, j = self.cell_of(p)
        if self._tree is None and self.occupied[i, j]:
            raise RouteError(
                f"{which} {p} is in an occupied map cell",
                p,
                which,
                ("grid", i * self._shape[1] + j),
            )
        for k, g in enumerate(blocked):
            if g.intersects(pt):
                raise RouteError(
                    f"{which} {p} is inside blocked region {k}: {g.wkt}", p, which, ("blocked", k)
                )
        if ok[i, j]:
            return (i, j), None
        # within the inflation band only: the nearest free cell near enough
        reach = self.inflation + 2.0 * self.resolution
        n = int(math.ceil(reach / self.resolution)) + 1
        i0, i1 = max(i - n, 0), min(i + n + 1, self._shape[0])
        j0, j1 = max(j - n, 0), min(j + n + 1, self._shape[1])
        ii, jj = np.nonzero(ok[i0:i1, j0:j1])
        if not len(ii):
            raise RouteError(
                f"{which} {p} is {self.leg_clearance(p, p):.3f} m from a mapped surface and no "
                f"free cell (>= {self.inflation:.3f} m from every obstacle) lies within "
                f"{reach:.3f} m",
                p,
                which,
            )
        cx = self._x0 + (jj + j0 + 0.5) * self.resolution
        cy = self._y0 + (ii + i0 + 0.5) * self.resolution
        # the nearest free cell that the straight step from the point reaches without
        # crossing a mapped surface or a blocked region (the nearest alone could lie on the
        # far side of a thin wall: a start in a corner by a partition was routed through it)
        for k in np.argsort(np.hypot(cx - p[0], cy - p[1]), kind="stable").tolist():
            cell = (int(ii[k] + i0), int(jj[k] + j0))
            c = self.centre_of(*cell)
            if self._step_is_clear(p, c, blocked):
                break
        else:
            raise RouteError(
                f"{which} {p} is {self.leg_clearance(p, p):.3f} m from a mapped surface and "
                f"no free cell within {reach:.3f} m is reached without crossing one",
                p,
                which,
            )
        note = (
            f"{which} {p} lies within the inflation band ({self.inflation:.3f} m; "
            f"{self._nearest_surface(pt, blocked)}): connected to the "
            f"nearest free cell ({c[0]:.3f}, {c[1]:.3f}), "
            f"{math.hypot(c[0] - p[0], c[1] - p[1]):.3f} m away"
        )
        return cell, note

    def _grid_path(self, graph: csr_matrix, s_idx: int, g_idx: int, keep: bool
                   ) -> list[int] | None:
        """:func:`_dijkstra_path` on the map's own graph (no blocked cells), remembered:
        in the process for every pair of cells (a sweep worker plans the same first route
        for every seed), and with ``keep`` on disk too for a map the disk cache holds
        (:mod:`..arraycache`: the next run of the world plans it again). The same cells."""
        memo = self._paths
        found = memo.get((s_idx, g_idx))
        if found is not None:
            return list(found)
        name = None
        if keep and self._disk is not None and arraycache.enabled():
            name = arraycache.key("route path", [self._disk.encode(), repr(
                (s_idx, g_idx)).encode()], _SOURCES)
            hit = arraycache.load(name)
            if hit is not None:
                found = [int(c) for c in hit["cells"]]
        if found is None:
            found = _dijkstra_path(graph, s_idx, g_idx)
            if found is None:
                return None
            if name is not None:
                arraycache.store(name, {"cells": np.asarray(found, dtype=np.int64)})
        while len(memo) >= _PATHS_KEPT:
            memo.pop(next(iter(memo)))
        memo[(s_idx, g_idx)] = tuple(found)
        return found

    def plan(self, start: Point, goal: Point, blocked: Iterable[object] = (),
             keep: bool = False) -> Route:
        """Route from start to goal (m, world) avoiding the mapped obstacles and ``blocked``
        (shapely geometries or vertex lists, kept ``r_i`` away like a mapped obstacle but not
        counted as mapped surfaces). ``keep``: a route the next run will plan again (a
        run's first, from its given start), whose grid path is worth keeping on disk (see
        :meth:`_grid_path`; the same route either way). Raises :class:`RouteError` or
        :class:`NoRoute`."""
        start = (float(start[0]), float(start[1]))
        goal = (float(goal[0]), float(goal[1]))
        bl = [g if isinstance(g, shapely.Geometry) else _as_geometry(g) for g in blocked]
        bmask = self._blocked_mask(bl) if bl else None
        ok = self.free if bmask is None else self.free & ~bmask
        s_cell, s_note = self._check_point(start, "start", bl, ok)
        g_cell, g_note = self._check_point(goal, "goal", bl, ok)
        graph = self._graph
        if bmask is not None:
            # blocked cells lose their out-edges: a path may enter one but never leave it
            graph = without_out_edges(graph, bmask)
        nxc = self._shape[1]
        s_idx, g_idx = s_cell[0] * nxc + s_cell[1], g_cell[0] * nxc + g_cell[1]
        cells = [s_idx]
        if s_idx != g_idx:
            found = self._grid_path(graph, s_idx, g_idx, keep) if bmask is None else (
                _dijkstra_path(graph, s_idx, g_idx))
            if found is None:
                raise NoRoute(
                    f"no collision-free route for the disc grown to {self.inflation:.3f} m "
                    f"from {start} to {goal}"
                    + (f" with {len(bl)} blocked region(s)" if bl else ""),
                    start,
                    goal,
                )
            cells = found
        ci, cj = np.divmod(np.asarray(cells), nxc)
        pts = np.column_stack(
            [self._x0 + (cj + 0.5) * self.resolution, self._y0 + (ci + 0.5) * self.resolution]
        )
        # the exact start/goal replace their cells' centres unless snapped from the band
        if s_note is None:
            pts[0] = start
        if g_note is None:
            pts[-1] = goal
        if len(pts) == 1:
            pts = np.vstack([pts, pts])
            pts[-1] = goal if g_note is None else pts[0]
        inner = [tuple(map(float, p)) for p in self._string_pull(pts, ok, bl)]
        way = ([start] if s_note else []) + inner + ([goal] if g_note else [])
        waypoints = tuple((float(x), float(y)) for x, y in way)
        legs = list(zip(waypoints[:-1], waypoints[1:], strict=True))
        return Route(
            waypoints=waypoints,
            length=polyline_length(waypoints),
            cost=float(sum(self._segment_cost(a, b, ok) for a, b in itertools.pairwise(inner)))
            + (math.dist(start, inner[0]) if s_note else 0.0)
            + (math.dist(inner[-1], goal) if g_note else 0.0),
            clearance=min(self.leg_clearance(a, b) for a, b in legs),
            notes=tuple(n for n in (s_note, g_note) if n),
        )

    def _segment_cost(self, a: Sequence[float], b: Sequence[float], ok: np.ndarray) -> float:
        """Clearance-weighted length (m) of the segment a-b (see :meth:`_segment_costs`)."""
        return float(self._segment_costs(np.asarray([a]), np.asarray([b]), ok)[0])

    def _segment_costs(self, a: np.ndarray, b: np.ndarray, ok: np.ndarray) -> np.ndarray:
        """Clearance-weighted lengths (m) of the segments a[k]-b[k] (K x 2 each): the
        trapezoid rule over samples at most res/2 apart of ``cost_of_clearance`` of the
        (bilinear, continuous) distance field; inf where a sample lies in a cell that is not
        ``ok`` (free and not blocked) or off the grid."""
        a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
        length = np.hypot(*(b - a).T)
        n = np.maximum(np.ceil(length / (0.5 * self.resolution) - 1e-9).astype(int), 1) + 1
        first = np.cumsum(n) - n
        seg = np.repeat(np.arange(len(n)), n)
        t = (np.arange(int(n.sum())) - first[seg]) / (n[seg] - 1)
        q = a[seg] + t[:, None] * (b - a)[seg]
        i = np.floor((q[:, 1] - self._y0) / self.resolution).astype(int)
        j = np.floor((q[:, 0] - self._x0) / self.resolution).astype(int)
        ny, nx = ok.shape
        on = (i >= 0) & (j >= 0) & (i < ny) & (j < nx)
        good = np.zeros(len(q), dtype=bool)
        good[on] = ok[i[on], j[on]]
        c = self.cost_of_clearance(self.clearance_at(q))
        c[~good] = np.inf
        ends = c[first] + c[first + n - 1]
        with np.errstate(invalid="ignore"):
            out = length * (np.add.reduceat(c, first) - 0.5 * ends) / (n - 1)
        out[~np.logical_and.reduceat(good, first)] = np.inf
        return out

    def _step_is_clear(self, a: Point, b: Point, blocked: Sequence[shapely.Geometry]) -> bool:
        """Whether the straight step a -> b (m) crosses no mapped surface and no blocked
        region: shapely on the polygons, or on a raster map the occupied cells sampled every
        half cell along it."""
        seg = shapely.LineString([a, b]) if a != b else shapely.Point(a)
        if any(g.intersects(seg) for g in blocked):
            return False
        if self._tree is not None:
            return not len(self._tree.query(seg, "intersects"))
        n = max(2, int(math.ceil(2.0 * math.dist(a, b) / self.resolution)) + 1)
        for u in np.linspace(0.0, 1.0, n).tolist():
            i, j = self.cell_of((a[0] + u * (b[0] - a[0]), a[1] + u * (b[1] - a[1])))
            if self.occupied[i, j]:
                return False
        return True

    def _leg_is_clear(self, a: Point, b: Point, blocked: Sequence[shapely.Geometry]) -> bool:
        """Exact check (shapely): the leg keeps ``r_i - res/2`` from every mapped polygon
        and blocked region (no polygons: the grid check already made is all there is)."""
        d = self.inflation - 0.5 * self.resolution
        seg = shapely.LineString([a, b]) if a != b else shapely.Point(a)
        if self._tree is not None and len(self._tree.query(seg, "dwithin", distance=d)):
            return False
        return all(shapely.distance(seg, g) >= d for g in blocked)

    def _string_pull(
        self, pts: np.ndarray, ok: np.ndarray, blocked: Sequence[shapely.Geometry]
    ) -> list[np.ndarray]:
        """Few waypoints out of the grid path ``pts`` (step 5 of the module docstring):
        greedy farthest shortcuts that cost no more than the grid path they replace, then
        passes that move each waypoint along the grid path (or drop it) to lower the total
        cost of its two legs."""
        exact = bool(self.polygons or blocked)
        clear_memo: dict[tuple[int, int], bool] = {}

        def clear(i: int, j: int) -> bool:
            """The exact check of the leg i-j (adjacent grid nodes always pass)."""
            if j - i <= 1 or not exact:
                return True
            c = clear_memo.get((i, j))
            if c is None:
                c = clear_memo[(i, j)] = self._leg_is_clear(tuple(pts[i]), tuple(pts[j]), blocked)
            return c

        return string_pull(pts, lambda i, j: self._segment_costs(pts[i], pts[j], ok), clear)

    def narrow_spans(
        self, waypoints: Sequence[Point], threshold: float = 1.0, n_directions: int = 36
    ) -> list[tuple[float, float, float]]:
        """Intervals ``[(s0, s1, width), ...]`` (m) of the route where the free width is
        below ``threshold`` (m; e.g. ``2 C_s``): :func:`.routewidth.narrow_spans` on this
        map's distance field."""
        return routewidth.narrow_spans(self.clearance_at, self.resolution, waypoints,
                                       threshold, n_directions, self._rays())

    def _rays(self) -> routewidth.Rays | None:
        """:func:`.routewidth.ray_lengths` on this map's field, compiled (each ray stops at
        its first surface; the same floats), or None: the numpy code."""
        compiled = jit.kernels()
        if compiled is None:
            return None

        def rays(points: np.ndarray, u: np.ndarray, r: np.ndarray, step: float) -> np.ndarray:
            pts = np.asarray(points, dtype=float)
            return compiled.first_surface(
                self.sdf, self._x0, self._y0, self.resolution, pts[:, 0].copy(),
                pts[:, 1].copy(), u[:, 0].copy(), u[:, 1].copy(), r, step,
                np.empty((len(pts), len(u))))

        return rays


def plan_route(
    polygons: Iterable[object],
    start: Point,
    goal: Point,
    *,
    bounds: Bounds | None = None,
    radius: float = 0.225,
    margin: float = 0.1,
    blocked: Iterable[object] = (),
    resolution: float = 0.05,
    preferred_clearance: float = 0.5,
    clearance_weight: float = 4.0,
) -> list[Point]:
    """Waypoints (m, world; start first, goal last) of a shortest clearance-weighted
    collision-free route for the disc of ``radius`` grown by ``margin`` (see the module
    docstring). One-shot: builds a :class:`RouteMap` (default bounds include start and goal);
    build the map yourself to re-route cheaply. Raises :class:`RouteError`, :class:`NoRoute`.
    """
    geoms = [_as_geometry(p) for p in polygons]
    if bounds is None:
        pts = [start, goal]
        pad = radius + margin + max(1.0, 2.0 * preferred_clearance)
        if geoms:
            x0, y0, x1, y1 = shapely.total_bounds(geoms)
            pts += [(x0, y0), (x1, y1)]
        a = np.asarray(pts, dtype=float)
        lo, hi = a.min(axis=0) - pad, a.max(axis=0) + pad
        bounds = ((float(lo[0]), float(lo[1])), (float(hi[0]), float(hi[1])))
    m = RouteMap(
        geoms, bounds, radius, margin, resolution, preferred_clearance, clearance_weight
    )
    return list(m.plan(start, goal, blocked).waypoints)


def leg_clearance(route_or_map: RouteMap | Iterable[object], a: Point, b: Point) -> float:
    """Smallest distance (m) from the straight segment a-b to a mapped surface: a
    :class:`RouteMap` (exact with polygons, the distance field on a grid map) or the
    polygons themselves (exact, shapely)."""
    if isinstance(route_or_map, RouteMap):
        return route_or_map.leg_clearance(a, b)
    geoms = [_as_geometry(p) for p in route_or_map]
    if not geoms:
        return math.inf
    seg = shapely.LineString([a, b]) if tuple(a) != tuple(b) else shapely.Point(a)
    return float(min(shapely.distance(seg, g) for g in geoms))


def narrow_spans(
    route_or_map: RouteMap | Iterable[object],
    waypoints: Sequence[Point],
    threshold: float = 1.0,
    resolution: float = 0.05,
) -> list[tuple[float, float, float]]:
    """Narrow passages along the route through ``waypoints``: ``[(s0, s1, width)]`` (m), the
    arc-length intervals where the free width is below ``threshold`` (default 1.0 m =
    2 C_s) and the smallest width in each (see :meth:`RouteMap.narrow_spans`). Given
    polygons, a map at ``resolution`` (m) is built around them and the route."""
    if isinstance(route_or_map, RouteMap):
        return route_or_map.narrow_spans(waypoints, threshold)
    geoms = [_as_geometry(p) for p in route_or_map]
    a = np.asarray(list(waypoints), dtype=float)
    lo, hi = a.min(axis=0) - threshold - 1.0, a.max(axis=0) + threshold + 1.0
    if geoms:
        x0, y0, x1, y1 = shapely.total_bounds(geoms)
        lo, hi = np.minimum(lo, (x0, y0)), np.maximum(hi, (x1, y1))
    m = RouteMap(
        geoms, ((float(lo[0]), float(lo[1])), (float(hi[0]), float(hi[1]))),
        resolution=resolution,
    )
    return m.narrow_spans(waypoints, threshold)
