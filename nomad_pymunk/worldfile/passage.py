"""Is there a collision-free path for the robot disc from start to goal? Where is it?

The configuration space of a disc of radius r is the set of centres with clearance >= r
(clearance: distance to the nearest obstacle surface or bounds wall). This module samples
the clearance on a square grid of cell size h (:func:`nomad_pymunk.geometry.
obstacle_distance_field`, shapely on arrays of points; each obstacle only in the window of
its bounding box it can matter for) and searches the 8-connected grid of cells whose
centre has clearance >= r + h*sqrt(2)/2.

The answer is *sound*: clearance is 1-Lipschitz, so on the straight step between two such
neighbouring centres (length <= h*sqrt(2)) it never drops below r; the short legs from the
exact start and goal to their cells are checked by dense sampling. A path found is a real
collision-free path. It is not complete: gaps narrower than about 2r + h*sqrt(2) are
treated as closed, so "no path" means "no path with that margin". Grids are coarsened for
very large worlds (at most :data:`MAX_CELLS` per side), which only makes that margin
bigger.

Units: metres throughout.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from .. import geometry
from .schema import WorldSpec

Point = tuple[float, float]

#: Default cell size, m.
DEFAULT_H = 0.05
#: Largest number of cells along one side of a grid (the cell size grows beyond).
MAX_CELLS = 600

_SQRT2 = math.sqrt(2.0)
_NEIGHBOURS = [(-1, -1), (-1, 0), (-1, 1), (0, -1), (0, 1), (1, -1), (1, 0), (1, 1)]


@dataclass(frozen=True)
class Grid:
    """Clearance sampled at cell centres: ``clearance[iy, ix]`` at
    ``(x0 + ix*h, y0 + iy*h)``, m, capped at ``cap`` (larger clearances read ``cap``)."""

    x0: float
    y0: float
    h: float
    clearance: np.ndarray
    cap: float

    @property
    def shape(self) -> tuple[int, int]:
        return self.clearance.shape  # type: ignore[return-value]

    def center(self, iy: int, ix: int) -> Point:
        """Centre of a cell, m."""
        return (self.x0 + ix * self.h, self.y0 + iy * self.h)

    def cell(self, p: Point) -> tuple[int, int]:
        """The cell whose centre is nearest to p (clipped to the grid)."""
        ny, nx = self.shape
        ix = int(round((p[0] - self.x0) / self.h))
        iy = int(round((p[1] - self.y0) / self.h))
        return min(max(iy, 0), ny - 1), min(max(ix, 0), nx - 1)

    def free(self, radius: float) -> np.ndarray:
        """Cells whose centres a disc of ``radius`` m may use (with the step margin)."""
        need = radius + self.h * _SQRT2 / 2
        if need > self.cap:
            raise ValueError(f"grid capped at {self.cap} m, cannot test clearance {need} m")
        return self.clearance >= need


# --------------------------------------------------------------------------- clearance


def clearance_at(spec: WorldSpec, px: np.ndarray, py: np.ndarray) -> np.ndarray:
    """Exact clearance at arbitrary points (every obstacle and the bounds walls), m;
    ``inf`` in an empty unbounded world."""
    px, py = np.asarray(px, float), np.asarray(py, float)
    c = geometry.distance_field(spec.obstacle, px, py)
    if spec.bounds is not None:
        (x0, y0), (x1, y1) = spec.bounds.min, spec.bounds.max
        c = np.minimum(c, np.minimum(np.minimum(px - x0, x1 - px), np.minimum(py - y0, y1 - py)))
    return c


def clearance_grid(spec: WorldSpec, h: float = DEFAULT_H, cap: float | None = None) -> Grid:
    """Sample the clearance at cell centres, capped at ``cap`` m (default: enough for the
    robot radius and the safety distance)."""
    if cap is None:
        cap = max(spec.robot.radius, spec.controller.safety_distance) + 2 * h
    x0, y0, x1, y1 = geometry.world_extent(spec, cap + 2 * h, bounds_only=True)
    h = max(h, (x1 - x0) / MAX_CELLS, (y1 - y0) / MAX_CELLS)
    cap = max(cap, spec.robot.radius + h * _SQRT2)
    nx = int(math.floor((x1 - x0) / h)) + 1
    ny = int(math.floor((y1 - y0) / h)) + 1
    xs = x0 + h * np.arange(nx)
    ys = y0 + h * np.arange(ny)
    c = np.full((ny, nx), cap)
    for ob in spec.obstacle:
        bx0, by0, bx1, by1 = geometry.obstacle_bbox(ob)
        i0 = max(0, int(math.floor((bx0 - cap - x0) / h)))
        i1 = min(nx, int(math.ceil((bx1 + cap - x0) / h)) + 1)
        j0 = max(0, int(math.floor((by0 - cap - y0) / h)))
        j1 = min(ny, int(math.ceil((by1 + cap - y0) / h)) + 1)
        if i0 >= i1 or j0 >= j1:
            continue
        gx, gy = np.meshgrid(xs[i0:i1], ys[j0:j1])
        c[j0:j1, i0:i1] = np.minimum(c[j0:j1, i0:i1],
                                     geometry.obstacle_distance_field(gx, gy, ob))
    if spec.bounds is not None:
        gx, gy = np.meshgrid(xs, ys)
        walls = np.minimum(np.minimum(gx - x0, x1 - gx), np.minimum(gy - y0, y1 - gy))
        c = np.minimum(c, walls)
    return Grid(x0, y0, h, c, cap)


# --------------------------------------------------------------------------- search


def segment_clear(spec: WorldSpec, a: Point, b: Point, radius: float, step: float = 0.005
                  ) -> bool:
    """True if every sample (at most ``step`` m apart) of segment ab has clearance >= radius."""
    n = max(2, int(math.ceil(math.dist(a, b) / step)) + 1)
    t = np.linspace(0.0, 1.0, n)
    px = a[0] + t * (b[0] - a[0])
    py = a[1] + t * (b[1] - a[1])
    return bool(np.all(clearance_at(spec, px, py) >= radius))


def _entry(spec: WorldSpec, grid: Grid, free: np.ndarray, p: Point, radius: float
           ) -> tuple[int, int] | None:
    """A free cell near p joined to p by a clear straight leg, nearest first."""
    iy, ix = grid.cell(p)
    ny, nx = grid.shape
    cands = [
        (math.dist(p, grid.center(j, i)), j, i)
        for j in range(max(0, iy - 3), min(ny, iy + 4))
        for i in range(max(0, ix - 3), min(nx, ix + 4))
        if free[j, i]
    ]
    for _, j, i in sorted(cands):
        if segment_clear(spec, p, grid.center(j, i), radius):
            return j, i
    return None


@dataclass(frozen=True)
class Search:
    """The result of one search: the grid, the free cells, the component reached from
    the start (``reached``; all False if the start has no way into the grid)."""

    grid: Grid
    radius: float
    free: np.ndarray
    reached: np.ndarray
    start_cell: tuple[int, int] | None
    goal_cell: tuple[int, int] | None

    @property
    def connected(self) -> bool:
        """True if the goal is reachable from the start."""
        return self.goal_cell is not None and bool(self.reached[self.goal_cell])


def search(spec: WorldSpec, radius: float | None = None, h: float = DEFAULT_H,
           grid: Grid | None = None) -> Search:
    """Free cells for a disc of ``radius`` (default the robot's) and the start's component.
    ``grid``: a clearance grid of this world already made (capped high enough for the
    radius), to search it again for another radius without resampling it."""
    from scipy import ndimage

    r = spec.robot.radius if radius is None else radius
    if grid is None:
        grid = clearance_grid(spec, h, cap=max(spec.robot.radius,
                                               spec.controller.safety_distance, r) + 2 * h)
    free = grid.free(r)
    s = _entry(spec, grid, free, spec.robot.start, r)
    g = _entry(spec, grid, free, spec.robot.goal, r)
    reached = np.zeros(free.shape, dtype=bool)
    if s is not None:
        labels, _ = ndimage.label(free, structure=np.ones((3, 3), dtype=int))
        reached = labels == labels[s]
    return Search(grid, r, free, reached, s, g)


def connected(spec: WorldSpec, radius: float | None = None, h: float = DEFAULT_H) -> bool:
    """True if a collision-free path for the disc joins start and goal (sound, see above).

    A start or goal nearer than the radius to an obstacle or wall answers False at once, the
    answer :func:`search` gives (its entry legs begin there), without sampling the grid: a
    grid for a large radius takes about 0.4 s (``generate --clearance 20`` spent 80 s on
    200 draws to say no)."""
    if blocked_end(spec, radius) is not None:
        return False
    return search(spec, radius, h).connected


def blocked_end(spec: WorldSpec, radius: float | None = None) -> tuple[str, float] | None:
    """("start" or "goal", its clearance m) for the first end nearer than ``radius`` (the
    robot's by default) to an obstacle or wall, where no disc of that radius fits; None
    when both ends have room."""
    r = spec.robot.radius if radius is None else radius
    ends = np.array([spec.robot.start, spec.robot.goal], dtype=float)
    c = clearance_at(spec, ends[:, 0], ends[:, 1])
    for what, ci in zip(("start", "goal"), c.tolist(), strict=True):
        if ci < r:
            return what, ci
    return None


def find_path(spec: WorldSpec, radius: float | None = None, h: float = DEFAULT_H
              ) -> list[Point] | None:
    """A collision-free polyline from start to goal for a disc of ``radius`` m (default the
    robot's), or None if the grid finds none. Breadth-first over 8-neighbours, so the path
    has the fewest steps, not the shortest length."""
    res = search(spec, radius, h)
    if not res.connected:
        return None
    assert res.start_cell is not None and res.goal_cell is not None
    ny, nx = res.free.shape
    parent = np.full(ny * nx, -1, dtype=np.int64)
    sflat = res.start_cell[0] * nx + res.start_cell[1]
    gflat = res.goal_cell[0] * nx + res.goal_cell[1]
    parent[sflat] = sflat
    free = res.reached.ravel()
    queue = deque([sflat])
    while queue:
        k = queue.popleft()
        if k == gflat:
            break
        j, i = divmod(k, nx)
        for dj, di in _NEIGHBOURS:
            jj, ii = j + dj, i + di
            if 0 <= jj < ny and 0 <= ii < nx:
                kk = jj * nx + ii
                if free[kk] and parent[kk] < 0:
                    parent[kk] = k
                    queue.append(kk)
    cells = [gflat]
    while cells[-1] != sflat:
        cells.append(int(parent[cells[-1]]))
    pts = [res.grid.center(*divmod(k, nx)) for k in reversed(cells)]
    return [tuple(map(float, spec.robot.start))] + pts + [tuple(map(float, spec.robot.goal))]
