"""Plane geometry on plain tuples: polygons, segments, distances.

Pure functions with no pymunk and no numpy, shared by the world-file checks, the world
builder and the controller. Points are ``(x, y)`` in metres, polygons are vertex
sequences (either orientation, not closed: the last vertex joins the first).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

Point = tuple[float, float]


def wrap_angle(a: float) -> float:
    """Wrap an angle in rad to [-pi, pi)."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def signed_area(poly: Sequence[Point]) -> float:
    """Shoelace area in m^2, positive for counter-clockwise vertex order."""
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


def _on_segment(a: Point, b: Point, p: Point) -> bool:
    return min(a[0], b[0]) <= p[0] <= max(a[0], b[0]) and min(a[1], b[1]) <= p[1] <= max(
        a[1], b[1]
    )


def segments_intersect(a: Point, b: Point, c: Point, d: Point) -> bool:
    """True if closed segments ab and cd share a point."""
    o1, o2, o3, o4 = _orient(a, b, c), _orient(a, b, d), _orient(c, d, a), _orient(c, d, b)
    if ((o1 > 0) != (o2 > 0)) and ((o3 > 0) != (o4 > 0)) and o1 and o2 and o3 and o4:
        return True
    return (
        (o1 == 0 and _on_segment(a, b, c))
        or (o2 == 0 and _on_segment(a, b, d))
        or (o3 == 0 and _on_segment(c, d, a))
        or (o4 == 0 and _on_segment(c, d, b))
    )


def self_intersection(poly: Sequence[Point]) -> tuple[int, int] | None:
    """Indices (i, j) of two non-adjacent edges that touch, or None if the polygon is simple.

    Edge i runs from vertex i to vertex i+1. O(n^2), fine for hand-written worlds.
    """
    n = len(poly)
    for i in range(n):
        a, b = poly[i], poly[(i + 1) % n]
        for j in range(i + 1, n):
            if j == i or (j + 1) % n == i or (i + 1) % n == j:
                continue
            if segments_intersect(a, b, poly[j], poly[(j + 1) % n]):
                return i, j
    return None


def point_segment_distance(p: Point, a: Point, b: Point) -> float:
    """Euclidean distance in m from point p to the closed segment ab."""
    ax, ay = a
    dx, dy = b[0] - ax, b[1] - ay
    L2 = dx * dx + dy * dy
    t = 0.0 if L2 == 0.0 else max(0.0, min(1.0, ((p[0] - ax) * dx + (p[1] - ay) * dy) / L2))
    return math.hypot(p[0] - (ax + t * dx), p[1] - (ay + t * dy))


def point_in_polygon(p: Point, poly: Sequence[Point]) -> bool:
    """Even-odd rule: True if p is strictly inside the (possibly concave) polygon."""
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


def polygon_signed_distance(p: Point, poly: Sequence[Point]) -> float:
    """Distance in m from p to the polygon's outline, negative inside."""
    n = len(poly)
    d = min(point_segment_distance(p, poly[i], poly[(i + 1) % n]) for i in range(n))
    return -d if point_in_polygon(p, poly) else d


def circle_signed_distance(p: Point, center: Point, radius: float) -> float:
    """Distance in m from p to the circle's outline, negative inside."""
    return math.hypot(p[0] - center[0], p[1] - center[1]) - radius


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
    """Triangulate a simple polygon by ear clipping; triangles are counter-clockwise."""
    pts = ccw(poly)
    idx = list(range(len(pts)))
    tris: list[list[Point]] = []
    guard = 0
    while len(idx) > 3 and guard < 10 * len(pts) ** 2:
        guard += 1
        for k in range(len(idx)):
            i0, i1, i2 = idx[k - 1], idx[k], idx[(k + 1) % len(idx)]
            a, b, c = pts[i0], pts[i1], pts[i2]
            if _orient(a, b, c) <= 0:
                continue
            if any(
                _inside_triangle(pts[j], a, b, c) for j in idx if j not in (i0, i1, i2)
            ):
                continue
            tris.append([a, b, c])
            idx.pop(k)
            break
        else:
            break
    if len(idx) == 3:
        tris.append([pts[i] for i in idx])
    return tris


def _inside_triangle(p: Point, a: Point, b: Point, c: Point) -> bool:
    return _orient(a, b, p) >= 0 and _orient(b, c, p) >= 0 and _orient(c, a, p) >= 0
