"""Plane geometry: polygons, circles, distances, extents, on shapely 2.

Points are ``(x, y)`` in metres (world frame), polygons are vertex sequences (either
orientation, not closed: the last vertex joins the first), circles a centre and a radius.
This is the one module for it: the world-file checks, lint, the passage grid, the
renderer and the plots use it. Distances, containment, crossings, buffers and extents are
shapely's (GEOS, robust predicates; ``shapely.distance`` / ``shapely.contains_xy`` on
arrays of points for the distance fields). Hand-written routines are kept only where noted
beside them: what builds the physics shapes of a world (``signed_area``, ``ccw``,
``is_convex``, ``ear_clip``; their exact output decides the simulation's bytes) and the
editor's even-odd hit test. The tick's own clearance lives in ``sim/world.py``.

Obstacles are read duck-typed (``.circle`` with ``.center``/``.radius``, or ``.polygon``)
and worlds likewise (``.robot.start``, ``.robot.goal``, ``.obstacle``, ``.bounds``), so
this bottom layer imports nothing of the package.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np
import shapely

Point = tuple[float, float]
Extent = tuple[float, float, float, float]  # xmin, ymin, xmax, ymax, m


def wrap_angle(a: float) -> float:
    """Wrap an angle in rad to [-pi, pi)."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def signed_area(poly: Sequence[Point]) -> float:
    """Shoelace area in m^2, positive for counter-clockwise vertex order.

    Hand-written on purpose: the world builder orients and decomposes polygons with it, and
    its exact float sum is part of what keeps every run's bytes the same."""
    n = len(poly)
    s = 0.0
    for i in range(n):
        x0, y0 = poly[i]
        x1, y1 = poly[(i + 1) % n]
        s += x0 * y1 - x1 * y0
    return 0.5 * s


def ccw(poly: Sequence[Point]) -> list[Point]:
    """The polygon's vertices in counter-clockwise order."""
    pts = [(float(x), float(y)) for x, y in poly]
    return pts if signed_area(pts) >= 0.0 else pts[::-1]


def _orient(a: Point, b: Point, c: Point) -> float:
    return (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])


# --------------------------------------------------------------------------- shapes


def polygon(poly: Sequence[Point]) -> shapely.Polygon:
    """The shapely polygon of a vertex list, m."""
    return shapely.Polygon([(float(x), float(y)) for x, y in poly])


def self_intersection(poly: Sequence[Point]) -> tuple[int, int] | None:
    """Indices (i, j), i < j, of the first two non-adjacent edges that share a point, or
    None if the outline is simple. Edge i runs from vertex i to vertex i+1.

    ``shapely.LinearRing.is_simple`` answers the common case; only a ring that is not
    simple (or repeats a vertex, which GEOS would forgive) is searched for the pair, with
    an STRtree of its edges, so the message can name them."""
    pts = np.asarray(poly, dtype=float).reshape(-1, 2)
    n = len(pts)
    if n < 4:  # a triangle's edges are all adjacent
        return None
    nxt = np.roll(pts, -1, axis=0)
    degenerate = np.all(pts == nxt, axis=1)
    if not degenerate.any() and shapely.LinearRing(pts).is_simple:
        return None
    edges = shapely.linestrings(np.stack([pts, nxt], axis=1))
    edges[degenerate] = shapely.points(pts[degenerate])  # a zero-length edge is its point
    a, b = shapely.STRtree(edges).query(edges, predicate="intersects")
    gap = (b - a) % n
    keep = (a < b) & (gap != 1) & (gap != n - 1)
    if not keep.any():
        return None
    i, j = min(zip(a[keep].tolist(), b[keep].tolist(), strict=True))
    return int(i), int(j)


def polygon_signed_distance(p: Point, poly: Sequence[Point]) -> float:
    """Distance in m from p to the polygon's outline, negative strictly inside."""
    g = polygon(poly)
    d = float(shapely.distance(g.exterior, shapely.Point(p)))
    return -d if shapely.contains_xy(g, p[0], p[1]) else d


def circle_signed_distance(p: Point, center: Point, radius: float) -> float:
    """Distance in m from p to the circle's outline, negative inside."""
    return math.hypot(p[0] - center[0], p[1] - center[1]) - radius


def obstacle_signed_distance(p: Point, ob: Any) -> float:
    """Distance in m from p to an obstacle's outline (``ob.circle`` or ``ob.polygon``),
    negative inside."""
    if ob.circle is not None:
        return circle_signed_distance(p, ob.circle.center, ob.circle.radius)
    return polygon_signed_distance(p, ob.polygon)


def obstacle_distance_field(px: np.ndarray, py: np.ndarray, ob: Any,
                            points: np.ndarray | None = None) -> np.ndarray:
    """:func:`obstacle_signed_distance` at every point of the arrays ``px``, ``py`` (m,
    any equal shapes): ``shapely.distance`` to the outline and ``shapely.contains_xy`` of
    the prepared polygon. ``points``: ``shapely.points(px, py)`` if the caller has them
    (making them is most of the cost)."""
    px, py = np.asarray(px, dtype=float), np.asarray(py, dtype=float)
    if ob.circle is not None:
        (cx, cy), r = ob.circle.center, ob.circle.radius
        return np.hypot(px - cx, py - cy) - r
    g = polygon(ob.polygon)
    shapely.prepare(g)
    d = shapely.distance(g.exterior, shapely.points(px, py) if points is None else points)
    return np.where(shapely.contains_xy(g, px, py), -d, d)


def distance_field(obstacles: Iterable[Any], px: np.ndarray, py: np.ndarray,
                   cap: float | None = None) -> np.ndarray:
    """Signed distance (m, negative inside) from every point to the nearest obstacle
    surface; ``inf`` without obstacles. With ``cap`` (m) the result is ``min(field, cap)``
    and each obstacle is evaluated only within ``cap`` of its bounding box (making the
    points is most of the cost, so this is what keeps a large field fast)."""
    px, py = np.asarray(px, dtype=float), np.asarray(py, dtype=float)
    out = np.full(px.shape, np.inf if cap is None else float(cap))
    points = None
    for ob in obstacles:
        if cap is None:
            if ob.circle is None and points is None:
                points = shapely.points(px, py)
            np.minimum(out, obstacle_distance_field(px, py, ob, points), out=out)
            continue
        x0, y0, x1, y1 = obstacle_bbox(ob)
        near = (px >= x0 - cap) & (px <= x1 + cap) & (py >= y0 - cap) & (py <= y1 + cap)
        if near.any():
            out[near] = np.minimum(out[near], obstacle_distance_field(px[near], py[near], ob))
    return out


def obstacle_shape(ob: Any) -> shapely.Geometry:
    """The obstacle as a shapely geometry: its polygon, or a disc (a 64-gon: for
    buffering, bounds and drawing only; circle distances are exact elsewhere)."""
    if ob.circle is not None:
        return shapely.Point(ob.circle.center).buffer(ob.circle.radius, quad_segs=16)
    return polygon(ob.polygon)


def obstacle_bbox(ob: Any) -> Extent:
    """(xmin, ymin, xmax, ymax) of an obstacle, m (exact for circles)."""
    if ob.circle is not None:
        (cx, cy), r = ob.circle.center, ob.circle.radius
        return cx - r, cy - r, cx + r, cy + r
    v = np.asarray(ob.polygon, dtype=float)
    (x0, y0), (x1, y1) = v.min(axis=0), v.max(axis=0)
    return float(x0), float(y0), float(x1), float(y1)


def buffered(obstacles: Iterable[Any], distance: float) -> shapely.Geometry:
    """The union of the obstacles grown by ``distance`` m (e.g. C_s or d_OA): its outline
    is where the robot centre is that far from the nearest obstacle surface."""
    shapes = [obstacle_shape(ob) for ob in obstacles]
    if not shapes:
        return shapely.Polygon()
    return shapely.union_all(shapely.buffer(shapes, distance, quad_segs=16))


def world_extent(spec: Any, margin: float = 1.0, bounds_only: bool = False) -> Extent:
    """(xmin, ymin, xmax, ymax), m: the obstacles, start, goal and bounds walls plus
    ``margin`` on every side. ``bounds_only``: a world with bounds walls is exactly its
    bounds (no margin: nothing outside them can matter to a path)."""
    if spec.bounds is not None and bounds_only:
        (x0, y0), (x1, y1) = spec.bounds.min, spec.bounds.max
        return x0, y0, x1, y1
    boxes = [obstacle_bbox(ob) for ob in spec.obstacle]
    for p in (spec.robot.start, spec.robot.goal):
        boxes.append((p[0], p[1], p[0], p[1]))
    if spec.bounds is not None:
        boxes.append((*spec.bounds.min, *spec.bounds.max))
    b = np.asarray(boxes, dtype=float)
    return (float(b[:, 0].min()) - margin, float(b[:, 1].min()) - margin,
            float(b[:, 2].max()) + margin, float(b[:, 3].max()) + margin)


def segment_obstacle_distance(a: Point, b: Point, ob: Any) -> float:
    """Distance in m from segment ab to the obstacle (0 if they meet)."""
    seg = shapely.LineString([a, b]) if tuple(a) != tuple(b) else shapely.Point(a)
    if ob.circle is not None:
        return max(0.0, float(shapely.distance(seg, shapely.Point(ob.circle.center)))
                   - ob.circle.radius)
    return float(shapely.distance(seg, polygon(ob.polygon)))


def polygons_overlap(p: Sequence[Point], q: Sequence[Point], eps: float = 1e-9) -> bool:
    """True if two simple polygons' interiors share an area of more than ``eps`` m^2
    (touching along an edge or at a vertex, or float noise, is not an overlap)."""
    a, b = polygon(p), polygon(q)
    if not shapely.relate_pattern(a, b, "T********"):
        return False
    return float(shapely.intersection(a, b).area) > eps


def point_in_polygon(p: Point, poly: Sequence[Point]) -> bool:
    """Even-odd rule: True if p is strictly inside the (possibly concave) polygon.

    Hand-written on purpose: the editor hit-tests outlines while they are being drawn,
    self-intersecting ones included, where shapely's predicates need a valid polygon."""
    x, y = p
    inside = False
    n = len(poly)
    for i in range(n):
        x0, y0 = poly[i]
        x1, y1 = poly[(i + 1) % n]
        if (y0 > y) != (y1 > y):
            xc = x0 + (y - y0) * (x1 - x0) / (y1 - y0)
            if xc > x:
                inside = not inside
    return inside


# --------------------------------------------------------------------------- physics shapes
# Hand-written on purpose: the world builder (sim/world.py) makes its pymunk shapes from
# these, so their exact output is part of every run's bytes; shapely's triangulation would
# give other (equally valid) pieces and other trajectories.


def is_convex(poly: Sequence[Point]) -> bool:
    """True if the simple polygon has no reflex vertex."""
    n = len(poly)
    signs = set()
    for i in range(n):
        o = _orient(poly[i], poly[(i + 1) % n], poly[(i + 2) % n])
        if o:
            signs.add(o > 0)
    return len(signs) <= 1


def ear_clip(poly: Sequence[Point]) -> list[list[Point]]:
    """Triangulate a simple polygon by ear clipping; triangles are counter-clockwise
    (the world builder's fallback when pymunk's convex decomposition loses area). The first
    ear from the start of the remaining ring is clipped each time.

    Each pass re-tests the ring from its start, so a corner that was no ear is met again on
    every pass: what made it fail is kept and reused while it still holds (the same
    corner triple turned clockwise, or the same remaining vertex inside it), so only the
    corners whose answer can have changed are tested again: the same triangles, in the same
    order, without the quadratic re-testing."""
    pts = ccw(poly)
    idx = list(range(len(pts)))
    xy = np.asarray(pts, dtype=float).reshape(-1, 2)
    alive = np.ones(len(pts), dtype=bool)
    tris: list[list[Point]] = []
    # corner triple -> why it is no ear: -1 turned clockwise (a pure function of the
    # triple), else the index of a remaining vertex inside its triangle (holds while alive)
    no_ear: dict[tuple[int, int, int], int] = {}
    guard = 0
    while len(idx) > 3 and guard < 10 * len(pts) ** 2:
        guard += 1
        for k in range(len(idx)):
            i0, i1, i2 = idx[k - 1], idx[k], idx[(k + 1) % len(idx)]
            why = no_ear.get((i0, i1, i2))
            if why is not None and (why < 0 or alive[why]):
                continue
            a, b, c = pts[i0], pts[i1], pts[i2]
            if _orient(a, b, c) <= 0:
                no_ear[(i0, i1, i2)] = -1
                continue
            inside = _first_inside(pts, xy, alive, idx, (i0, i1, i2), a, b, c)
            if inside >= 0:
                no_ear[(i0, i1, i2)] = inside
                continue
            tris.append([a, b, c])
            idx.pop(k)
            alive[i1] = False
            break
        else:
            break
    if len(idx) == 3:
        tris.append([pts[i] for i in idx])
    return tris


def _any_inside(pts: list[Point], xy: np.ndarray, alive: np.ndarray, idx: list[int],
                own: tuple[int, int, int], a: Point, b: Point, c: Point) -> bool:
    """Whether a remaining vertex other than the triangle's own lies in triangle abc
    (boundary included)."""
    return _first_inside(pts, xy, alive, idx, own, a, b, c) >= 0


def _first_inside(pts: list[Point], xy: np.ndarray, alive: np.ndarray, idx: list[int],
                  own: tuple[int, int, int], a: Point, b: Point, c: Point) -> int:
    """A remaining vertex other than the triangle's own that lies in triangle abc (boundary
    included), or -1. Many vertices: the same three orientation tests in numpy, the same
    float operations in the same order, so the same answers, at a tenth of the time on a
    floor plan's walls (hand-vectorised: ear clipping is most of such a world's set-up)."""
    if len(idx) < 32:
        return next((j for j in idx if j not in own and _inside_triangle(pts[j], a, b, c)),
                    -1)
    keep = alive.copy()
    keep[list(own)] = False
    cand = np.flatnonzero(keep)
    px, py = xy[cand, 0], xy[cand, 1]
    inside = ((b[0] - a[0]) * (py - a[1]) - (b[1] - a[1]) * (px - a[0]) >= 0.0)
    inside &= ((c[0] - b[0]) * (py - b[1]) - (c[1] - b[1]) * (px - b[0]) >= 0.0)
    inside &= ((a[0] - c[0]) * (py - c[1]) - (a[1] - c[1]) * (px - c[0]) >= 0.0)
    hit = np.flatnonzero(inside)
    return int(cand[hit[0]]) if len(hit) else -1


def _inside_triangle(p: Point, a: Point, b: Point, c: Point) -> bool:
    return _orient(a, b, p) >= 0 and _orient(b, c, p) >= 0 and _orient(c, a, p) >= 0
