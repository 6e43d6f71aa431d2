"""WorldSpec -> pymunk.Space with static obstacles, and the ground-truth queries.

Units are SI throughout (pymunk is unit-free; its pixel-sized defaults such as the
collision slop are set here for metres). Concave polygons are split into convex pieces
for pymunk (``Poly`` is the convex hull of its points); rays coming from outside meet the
outer boundary first, so they see the true concave outline.
"""

from __future__ import annotations

import functools
import math

import pymunk
from pymunk._chipmunk_cffi import ffi, lib

from .. import geometry
from ..worldfile import ObstacleSpec, WorldSpec

# Collision types and filter categories.
ROBOT_TYPE = 1
OBSTACLE_TYPE = 2
ROBOT_CATEGORY = 0b01
OBSTACLE_CATEGORY = 0b10

OBSTACLE_FILTER = pymunk.ShapeFilter(categories=OBSTACLE_CATEGORY)
#: What sensors and truth queries see: everything but the robot itself.
SENSE_FILTER = pymunk.ShapeFilter(mask=pymunk.ShapeFilter.ALL_MASKS() ^ ROBOT_CATEGORY)

OBSTACLE_FRICTION = 0.6
COLLISION_SLOP = 0.0005  # m; pymunk's default 0.1 is meant for pixels


class World:
    """The static world: a pymunk space holding every obstacle of a WorldSpec.

    ``space`` is shared with the robot body (robot.py) and the sonar ring (sonar.py).
    """

    def __init__(self, spec: WorldSpec):
        self.spec = spec
        self.space = pymunk.Space()
        self.space.gravity = (0.0, 0.0)
        self.space.collision_slop = COLLISION_SLOP
        self.space.iterations = 10
        self.obstacle_shapes: list[list[pymunk.Shape]] = []
        #: Round obstacles by Chipmunk shape address: (centre x m, centre y m, radius m),
        #: for the sonar's echo geometry (a cylinder echoes from its nearest point).
        self.circles: dict[int, tuple[float, float, float]] = {}
        for ob in spec.obstacle:
            shapes = obstacle_shapes(self.space.static_body, ob)
            self.space.add(*shapes)
            self.obstacle_shapes.append(shapes)
            if ob.circle is not None:
                c = ob.circle
                self.circles[shape_key(shapes[0]._shape)] = (*c.center, c.radius)
        if spec.bounds is not None:
            self.space.add(*bounds_shapes(self.space.static_body, spec.bounds.min,
                                          spec.bounds.max))
        self._pq_info = ffi.new("cpPointQueryInfo *")
        #: (x m, y m, clearance m) of the last :meth:`clearance`: its next search's hint
        self._last_clearance: tuple[float, float, float] | None = None
        # SENSE_FILTER as a C struct, made once: cffi would convert the tuple on every
        # query (clearance_within runs every physics step; ~0.5 us a call saved).
        self._sense_ref = ffi.new("cpShapeFilter *", SENSE_FILTER)
        self._sense = self._sense_ref[0]
        # The fast step below reads pymunk's own bookkeeping; any other pymunk keeps
        # Space.step.
        self._fast_step = not self.space.threaded and all(
            hasattr(self.space, a) for a in ("_bodies_to_check", "_locked", "_removed_shapes",
                                             "_add_later", "_remove_later",
                                             "_post_step_callbacks"))

    def step(self, dt: float) -> None:
        """One physics step of ``dt`` s: ``Space.step`` when it has bookkeeping to do (a
        body to check, objects or callbacks queued during the step), otherwise the same
        Chipmunk step without the Python around it. Hot path: 10 calls per control tick,
        ~2.5 us each saved (tools/bench.py tick)."""
        space = self.space
        if not self._fast_step or space._bodies_to_check:
            space.step(dt)
            return
        space._locked = True
        try:
            lib.cpSpaceStep(space._space, dt)
            space._removed_shapes.clear()
        finally:
            space._locked = False
        if space._add_later or space._remove_later or space._post_step_callbacks:
            self._finish_step()

    def _finish_step(self) -> None:
        """The end of ``Space.step`` (pymunk 7): what callbacks queued during the step."""
        space = self.space
        space.add(*space._add_later)
        space._add_later.clear()
        removed = set()
        while space._remove_later:
            to_remove, _ = space._remove_later.popitem()
            if to_remove not in removed:
                removed.add(to_remove)
                space._remove(to_remove)
        for key in space._post_step_callbacks:
            space._post_step_callbacks[key](space)
        space._post_step_callbacks.clear()

    def clearance(self, x: float, y: float, max_distance: float = 2.0) -> float:
        """True distance in m from (x, y) to the nearest obstacle surface (negative inside).

        Searches a radius hinted by the last call first: the distance to a static world
        changes by at most the distance moved (1-Lipschitz), so the last answer plus that
        (plus 1e-9 m for rounding) holds the nearest surface; a search of radius r answers
        the least distance below r, which is then the world's nearest whatever moved (a
        hint too small finds nothing and costs one cheap query). Then ``max_distance``
        (cheap in the BB tree) and then the whole world, which in an open warehouse floor
        more than 2 m from every wall took 0.6 ms of its 2600 shapes. The same distance
        either way; ``inf`` in a world with no obstacles at all.
        """
        info, space = self._pq_info, self.space._space
        last = self._last_clearance
        self._last_clearance = None
        if last is not None:
            r = last[2] + math.hypot(x - last[0], y - last[1]) + 1e-9
            if 0.0 < r < math.inf and lib.cpSpacePointQueryNearest(
                    space, (x, y), r, self._sense, info) != ffi.NULL:
                d = info.distance
                self._last_clearance = (x, y, d)
                return d
        if lib.cpSpacePointQueryNearest(space, (x, y), max_distance, self._sense,
                                        info) != ffi.NULL:
            d = info.distance
        elif lib.cpSpacePointQueryNearest(space, (x, y), math.inf, self._sense,
                                          info) != ffi.NULL:
            d = info.distance
        else:
            return math.inf
        self._last_clearance = (x, y, d)
        return d

    def clearance_within(self, x: float, y: float, radius: float) -> float:
        """Like :meth:`clearance`, but looking only ``radius`` m around: ``inf`` when no
        surface is that close (the per-step minimum needs nothing farther)."""
        info = self._pq_info
        if lib.cpSpacePointQueryNearest(self.space._space, (x, y), radius, self._sense,
                                        info) != ffi.NULL:
            return info.distance
        return math.inf

    def inside(self, x: float, y: float) -> bool:
        """True if (x, y) lies inside an obstacle."""
        return self.clearance(x, y, 0.0) < 0.0


def shape_key(cp_shape: object) -> int:
    """A Chipmunk shape's address, as returned in query results."""
    return int(ffi.cast("uintptr_t", cp_shape))


def obstacle_shapes(body: pymunk.Body, ob: ObstacleSpec) -> list[pymunk.Shape]:
    """Static pymunk shapes for one obstacle (convex pieces for a concave polygon)."""
    if ob.circle is not None:
        shapes: list[pymunk.Shape] = [pymunk.Circle(body, ob.circle.radius, ob.circle.center)]
    else:
        assert ob.polygon is not None
        pieces = [ob.polygon] if geometry.is_convex(ob.polygon) else [
            list(piece) for piece in _convex_pieces_of(tuple(map(tuple, ob.polygon)))]
        shapes = [pymunk.Poly(body, piece) for piece in pieces]
    for s in shapes:
        _as_obstacle(s)
    return shapes


@functools.lru_cache(maxsize=4096)
def _convex_pieces_of(poly: tuple[tuple[float, float], ...]
                      ) -> tuple[tuple[tuple[float, float], ...], ...]:
    """:func:`convex_pieces`, once per process for the same outline: a sweep worker builds
    the same world for every seed and controller, and the ear clipping of a floor plan's
    concave walls is most of a World's set-up (0.7 s for warehouse.toml)."""
    return tuple(tuple(map(tuple, piece)) for piece in convex_pieces(list(poly)))


def convex_pieces(poly: list[tuple[float, float]]) -> list[list[tuple[float, float]]]:
    """Exact convex decomposition of a simple concave polygon: its ear-clipped triangles
    (:func:`.geometry.ear_clip`), counter-clockwise.

    (This once tried ``pymunk.autogeometry.convex_decomposition`` first, but that module was
    never imported, so the call always failed and every run used the triangles; a process
    that imported it would have built other shapes for the same world. The dead branch is
    gone and the shapes are what every run has had.)
    """
    return geometry.ear_clip(geometry.ccw(poly))


def bounds_shapes(body: pymunk.Body, lo: tuple[float, float], hi: tuple[float, float],
                  thickness: float = 0.02) -> list[pymunk.Shape]:
    """Four wall segments around the rectangle lo..hi (inner faces on the rectangle)."""
    (x0, y0), (x1, y1) = lo, hi
    r = thickness / 2
    corners = [(x0 - r, y0 - r), (x1 + r, y0 - r), (x1 + r, y1 + r), (x0 - r, y1 + r)]
    walls = [pymunk.Segment(body, corners[i], corners[(i + 1) % 4], r) for i in range(4)]
    for w in walls:
        _as_obstacle(w)
    return walls


def _as_obstacle(shape: pymunk.Shape) -> None:
    shape.friction = OBSTACLE_FRICTION
    shape.elasticity = 0.0
    shape.collision_type = OBSTACLE_TYPE
    shape.filter = OBSTACLE_FILTER
