"""Chipmunk's sonar queries, re-done over a whole scan at once: the same doubles.

The sonar casts 80 thick sub-rays a scan and solves the round and thin obstacles' cones
exactly (:mod:`.sonar`). Through cffi each query is one call into Chipmunk plus Python
around it (~2 us a ray on the 100-obstacle benchmark, most of it Python). Here the static
shapes near the robot are culled once per scan (their boxes against the rays' box, then
per beam) and every ray is intersected with the survivors in compiled loops (numba, the
optional ``fast`` extra; without it every function here runs as plain Python, which is how
CI tests them): :func:`sonar_cast` (the sub-rays and each beam's reading),
:func:`poles_in_cones`, :func:`near_pieces` and :func:`thin_solve` (the exact cones), and
:func:`echo_noise` (the readings' noise, on numpy's draws).

Same result, bit for bit, by construction (checked against Chipmunk on random worlds in
tests/test_raycast.py):

* the per-shape arithmetic is Chipmunk 7's as pymunk 7.4 builds it
  (``cpCircleShapeSegmentQuery``, ``cpSegmentShapeSegmentQuery``,
  ``cpPolyShapeSegmentQuery`` with its bevelled corners, the point query
  ``cpShapeSegmentQuery`` makes first, which gives a ray starting within its sweep radius
  of a shape a hit at alpha 0, and ``cpBBSegmentQuery``), operation for operation:
  ``+ - * /`` and ``sqrt`` in the same order, no fused multiply-add (numba does not
  contract without ``fastmath``);
* which shape ``cpSpaceSegmentQueryFirst`` returns also depends on its bounding-box tree:
  a leaf is visited only when the ray's centre line enters the shape's box, grown by the
  sweep radius, before the best hit found so far (measured on pymunk 7.4: a thick ray
  meets a box its centre line passes within the radius of). The nearest hit S is the
  answer whenever its entry lies before every other hit and before alpha = 1: then S is
  visited whatever the tree's order, and nothing beats it. Otherwise (two hits within a
  sweep radius of each other along the ray, a tie, or a decision within :data:`SLACK`)
  the ray is flagged and the caller asks Chipmunk itself, unless every shape hit that
  early gives the same hit to the bit (pieces of a rasterised map sharing a corner): then
  the reading is the same whichever Chipmunk returns (:func:`tie_answer`);
* the shapes are tried in order of a lower bound on their hit, the later of the box
  entry and, for a polygon, its grown face planes' (:func:`poly_entry_bound`), and no
  more once that bound lies beyond the best hit: which shapes are tried changes no answer,
  and the map's long pieces, whose boxes are loose, are not hit-tested behind a wall;
* Python's ``math.hypot`` is not the C library's ``hypot``: :func:`py_hypot` is CPython's
  algorithm; numba's ``math.hypot``, ``cos`` and ``sin`` are the C library's, as numpy's
  ``hypot`` and Python's ``cos`` and ``sin`` are.

Shapes are read once from the space (:class:`ShapeTable`): static circles, segments and
convex polygons whose body sits at the origin unrotated (the world frame is then the
shapes' own, with no transform rounding). A space holding anything else the sense filter
lets through (a moving obstacle) gets no table and keeps Chipmunk's queries.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pymunk
from pymunk._chipmunk_cffi import lib

from ..pyhypot import py_hypot

try:  # the optional 'fast' extra; without it these functions run as plain Python
    import numba

    _jit = numba.njit(cache=True, nogil=True)
    #: The small helpers and the per-ray loop, inlined into their callers: a call that
    #: passes arrays costs numba reference counting (the per-ray loop as a call made the
    #: cast 1.4x slower). The per-shape queries stay calls: inlined too, they doubled the
    #: compile time (~15 s of CPU for the cast alone) for no measurable speed.
    _inl = numba.njit(cache=True, nogil=True, inline="always")
    #: The C library's hypot (np.hypot's): compiled, numba's math.hypot is it.
    c_hypot = math.hypot
except ImportError:  # pragma: no cover - CI has no numba
    def _jit(f):  # type: ignore[no-untyped-def]  # noqa: ANN001, ANN202
        return f

    _inl = _jit

    def c_hypot(x: float, y: float) -> float:
        """The C library's hypot as plain Python: np.hypot (Python's math.hypot is
        CPython's own algorithm and differs in the last bit now and then)."""
        return float(np.hypot(x, y))

#: C's DBL_MIN (CPFLOAT_MIN), added to a length before Chipmunk divides by it.
DBL_MIN = 2.2250738585072014e-308

CIRCLE, SEGMENT, POLY = 0, 1, 2

#: How far (in alpha) the entry into a shape's grown box, as computed here, may be from
#: Chipmunk's own: decisions closer than this to a tie are left to Chipmunk.
SLACK = 1e-9


@dataclass(frozen=True)
class ShapeTable:
    """The static shapes a query can meet, as arrays (world frame, m).

    ``kind`` (K,): CIRCLE / SEGMENT / POLY; ``bb`` (K, 4): Chipmunk's cached box l, b, r, t;
    ``geo`` (K, 7): circle centre x, y, radius; segment a x, y, b x, y, normal x, y (radius
    in ``rad``); ``rad`` (K,): shape radius; ``vptr`` (K + 1,): each polygon's vertices
    ``verts[vptr[k]:vptr[k + 1]]`` (V, 2) and its edge normals ``norms`` (V, 2), Chipmunk's
    planes (normal i on the edge from vertex i - 1 to vertex i); ``keys``: the C shape
    pointers in table order, ``index`` the other way round. ``cells``, ``cell_ptr``,
    ``cell_items``: the boxes binned on a uniform grid (:func:`shape_grid`), which the
    thin line-of-sight queries read instead of every box (:func:`thin_first`).
    """

    kind: np.ndarray
    bb: np.ndarray
    geo: np.ndarray
    rad: np.ndarray
    vptr: np.ndarray
    verts: np.ndarray
    norms: np.ndarray
    keys: list
    index: dict
    cells: np.ndarray
    cell_ptr: np.ndarray
    cell_items: np.ndarray


@_inl
def normalize(x: float, y: float) -> tuple[float, float]:
    """``cpvnormalize``: the vector times the reciprocal of its length (plus DBL_MIN)."""
    s = 1.0 / (math.sqrt(x * x + y * y) + DBL_MIN)
    return x * s, y * s


def shape_table(space: pymunk.Space, filt: pymunk.ShapeFilter) -> ShapeTable | None:
    """The table of ``space``'s shapes that ``filt`` senses, or None when one of them is
    not a static shape on an unmoved body. (Chipmunk's tree visits a lone root leaf
    without testing its box; the rules of :func:`first_hit` still give its answer then,
    since no hit lies outside the grown box.)"""
    shapes = [s for s in space.shapes if not s.sensor and not _rejects(s.filter, filt)]
    kind, bb, geo, rad, vptr, verts, norms = [], [], [], [], [0], [], []
    for s in shapes:
        body = s.body
        if (body.body_type != pymunk.Body.STATIC or tuple(body.position) != (0.0, 0.0)
                or body.angle != 0.0):
            return None
        b = s.bb
        bb.append((b.left, b.bottom, b.right, b.top))
        row = [0.0] * 7
        if isinstance(s, pymunk.Circle):
            kind.append(CIRCLE)
            c = lib.cpCircleShapeGetOffset(s._shape)
            row[:3] = c.x, c.y, s.radius
            rad.append(s.radius)
        elif isinstance(s, pymunk.Segment):
            kind.append(SEGMENT)
            a, e = lib.cpSegmentShapeGetA(s._shape), lib.cpSegmentShapeGetB(s._shape)
            n = lib.cpSegmentShapeGetNormal(s._shape)
            row[:] = a.x, a.y, e.x, e.y, n.x, n.y, s.radius
            rad.append(s.radius)
        elif isinstance(s, pymunk.Poly):
            kind.append(POLY)
            vs = [(v.x, v.y) for v in (lib.cpPolyShapeGetVert(s._shape, i)
                                       for i in range(lib.cpPolyShapeGetCount(s._shape)))]
            for i, (bx, by) in enumerate(vs):
                ax, ay = vs[i - 1]
                norms.append(normalize(by - ay, -(bx - ax)))  # cpvrperp(b - a)
                verts.append((bx, by))
            rad.append(lib.cpPolyShapeGetRadius(s._shape))
        else:
            return None
        geo.append(row)
        vptr.append(len(verts))
    keys = [s._shape for s in shapes]
    boxes = np.array(bb, float).reshape(-1, 4)
    return ShapeTable(
        np.array(kind, np.int64), boxes,
        np.array(geo, float).reshape(-1, 7), np.array(rad, float), np.array(vptr, np.int64),
        np.array(verts, float).reshape(-1, 2), np.array(norms, float).reshape(-1, 2),
        keys, {k: i for i, k in enumerate(keys)}, *shape_grid(boxes))


#: Side of a :func:`shape_grid` cell, m.
CELL = 0.5
#: How far (m) the grid's boxes and queries are grown: far more than any rounding of the
#: box tests at world coordinates (1e-13 m), so no box a query could meet is left out.
GRID_MARGIN = 1e-6


def shape_grid(bb: np.ndarray, cell: float = CELL) -> tuple[np.ndarray, np.ndarray,
                                                              np.ndarray]:
    """The boxes ``bb`` (K, 4: l, b, r, t; m) binned on a uniform grid of ``cell`` m from
    their lowest corner: (x0, y0, cell, columns, rows) as floats; per cell (row-major) the
    start of its run in the items (cells + 1,); the items, table indices ascending within
    each cell. A box is in every cell its box grown by :data:`GRID_MARGIN` overlaps, a
    cell's column being ``floor((x - x0) / cell)`` (:func:`grid_candidates` computes the
    same)."""
    if len(bb) == 0:
        return (np.array([0.0, 0.0, cell, 0.0, 0.0]), np.zeros(1, np.int64),
                np.zeros(0, np.int64))
    g = GRID_MARGIN
    x0, y0 = float(bb[:, 0].min()) - g, float(bb[:, 1].min()) - g
    nx = int(math.floor((float(bb[:, 2].max()) + g - x0) / cell)) + 1
    ny = int(math.floor((float(bb[:, 3].max()) + g - y0) / cell)) + 1
    i0 = np.clip(np.floor((bb[:, 0] - g - x0) / cell).astype(np.int64), 0, nx - 1)
    i1 = np.clip(np.floor((bb[:, 2] + g - x0) / cell).astype(np.int64), 0, nx - 1)
    j0 = np.clip(np.floor((bb[:, 1] - g - y0) / cell).astype(np.int64), 0, ny - 1)
    j1 = np.clip(np.floor((bb[:, 3] + g - y0) / cell).astype(np.int64), 0, ny - 1)
    cells, items = [], []
    for k in range(len(bb)):
        jj, ii = np.mgrid[j0[k]:j1[k] + 1, i0[k]:i1[k] + 1]
        cells.append((jj * nx + ii).ravel())
        items.append(np.full(jj.size, k, np.int64))
    c, it = np.concatenate(cells), np.concatenate(items)
    order = np.lexsort((it, c))  # by cell, then table index
    ptr = np.zeros(nx * ny + 1, np.int64)
    np.cumsum(np.bincount(c, minlength=nx * ny), out=ptr[1:])
    return np.array([x0, y0, cell, float(nx), float(ny)]), ptr, it[order]


@_jit
def grid_candidates(ax: float, ay: float, bx: float, by: float, cells: np.ndarray,
                    ptr: np.ndarray, items: np.ndarray, seen: np.ndarray, out: np.ndarray
                    ) -> int:
    """The table indices of the shapes binned (:func:`shape_grid`) in the cells near the
    segment a -> b (m, world), ascending, each once, into ``out``; returns how many. A
    cell counts when it overlaps the segment's box and its centre lies within half its
    diagonal of the line (both grown by twice :data:`GRID_MARGIN`): every box the segment
    (or its extension by :data:`SLACK`) enters is among them, as a point of the segment
    in the box lies in a cell the box was binned in. ``seen`` (K,) bool: all False, as
    it is left."""
    x0, y0, cell = cells[0], cells[1], cells[2]
    nx, ny = int(cells[3]), int(cells[4])
    g = 2.0 * GRID_MARGIN
    i0 = max(int(math.floor((_fmin(ax, bx) - g - x0) / cell)), 0)
    i1 = min(int(math.floor((_fmax(ax, bx) + g - x0) / cell)), nx - 1)
    j0 = max(int(math.floor((_fmin(ay, by) - g - y0) / cell)), 0)
    j1 = min(int(math.floor((_fmax(ay, by) + g - y0) / cell)), ny - 1)
    dx, dy = bx - ax, by - ay
    reach = (0.5 * math.sqrt(2.0) * cell + g) * math.sqrt(dx * dx + dy * dy)
    n = 0
    for j in range(j0, j1 + 1):
        cy = y0 + (j + 0.5) * cell - ay
        for i in range(i0, i1 + 1):
            cx = x0 + (i + 0.5) * cell - ax
            if abs(dx * cy - dy * cx) > reach:
                continue
            c = j * nx + i
            for p in range(ptr[c], ptr[c + 1]):
                k = items[p]
                if not seen[k]:
                    seen[k] = True
                    out[n] = k
                    n += 1
    for p in range(n):
        seen[out[p]] = False
    out[:n].sort()
    return n


def _rejects(a: pymunk.ShapeFilter, b: pymunk.ShapeFilter) -> bool:
    """``cpShapeFilterReject``."""
    return ((a.group != 0 and a.group == b.group) or (a.categories & b.mask) == 0
            or (b.categories & a.mask) == 0)


@_inl
def _fmin(a: float, b: float) -> float:
    return a if a < b else b


@_inl
def _fmax(a: float, b: float) -> float:
    return a if a > b else b


@_inl
def bb_entry(left: float, b: float, r: float, t: float, ax: float, ay: float, bx: float,
             by: float) -> float:
    """``cpBBSegmentQuery``: the fraction of a -> b where it enters the box (0 when it starts
    inside), ``inf`` when it misses."""
    dx, dy = bx - ax, by - ay
    tmin, tmax = -math.inf, math.inf
    if dx == 0.0:
        if ax < left or r < ax:
            return math.inf
    else:
        t1, t2 = (left - ax) / dx, (r - ax) / dx
        tmin = _fmax(tmin, _fmin(t1, t2))
        tmax = _fmin(tmax, _fmax(t1, t2))
    if dy == 0.0:
        if ay < b or t < ay:
            return math.inf
    else:
        t1, t2 = (b - ay) / dy, (t - ay) / dy
        tmin = _fmax(tmin, _fmin(t1, t2))
        tmax = _fmin(tmax, _fmax(t1, t2))
    if tmin <= tmax and 0.0 <= tmax and tmin <= 1.0:
        return _fmax(tmin, 0.0)
    return math.inf


@_inl
def circle_hit(cx: float, cy: float, r1: float, ax: float, ay: float, bx: float, by: float,
               r2: float, buf: np.ndarray, o: int) -> bool:
    """``CircleSegmentQuery``: writes alpha, point x, y, normal x, y into ``buf[o:o+5]``
    and returns True on a hit (untouched otherwise). (Offsets into one scratch buffer,
    not array views: a view costs numba reference counting.)"""
    dax, day = ax - cx, ay - cy
    dbx, dby = bx - cx, by - cy
    rsum = r1 + r2
    dd = dax * dax + day * day
    de = dax * dbx + day * dby
    qa = dd - 2.0 * de + (dbx * dbx + dby * dby)
    qb = de - dd
    det = qb * qb - qa * (dd - rsum * rsum)
    if det >= 0.0:
        t = (-qb - math.sqrt(det)) / qa
        if 0.0 <= t and t <= 1.0:
            u = 1.0 - t
            lx, ly = dax * u + dbx * t, day * u + dby * t
            s = 1.0 / (math.sqrt(lx * lx + ly * ly) + DBL_MIN)
            nx, ny = lx * s, ly * s
            buf[o] = t
            buf[o + 1] = (ax * u + bx * t) - nx * r2
            buf[o + 2] = (ay * u + by * t) - ny * r2
            buf[o + 3] = nx
            buf[o + 4] = ny
            return True
    return False


@_jit
def segment_hit(geo: np.ndarray, k: int, sr: float, ax: float, ay: float, bx: float,
                by: float, r2: float, buf: np.ndarray, o: int, t0: int) -> bool:
    """``cpSegmentShapeSegmentQuery`` for the segment ``geo[k]`` (a, b, normal) of radius
    ``sr``; as :func:`circle_hit` (``buf[t0:t0+10]``: scratch)."""
    tax, tay, tbx, tby = geo[k, 0], geo[k, 1], geo[k, 2], geo[k, 3]
    nx, ny = geo[k, 4], geo[k, 5]
    d = (tax - ax) * nx + (tay - ay) * ny
    r = sr + r2
    fx, fy = (-nx, -ny) if d > 0.0 else (nx, ny)
    ox, oy = fx * r - ax, fy * r - ay
    sax, say = tax + ox, tay + oy
    sbx, sby = tbx + ox, tby + oy
    dx, dy = bx - ax, by - ay
    if (dx * say - dy * sax) * (dx * sby - dy * sbx) <= 0.0:
        d_offset = d + (-r if d > 0.0 else r)
        ad = -d_offset
        bd = (dx * nx + dy * ny) - d_offset
        if ad * bd < 0.0:
            t = ad / (ad - bd)
            u = 1.0 - t
            buf[o] = t
            buf[o + 1] = (ax * u + bx * t) - fx * r2
            buf[o + 2] = (ay * u + by * t) - fy * r2
            buf[o + 3] = fx
            buf[o + 4] = fy
            return True
        return False
    if r != 0.0:
        buf[t0] = 1.0
        h1 = circle_hit(tax, tay, sr, ax, ay, bx, by, r2, buf, t0)
        buf[t0 + 5] = 1.0
        h2 = circle_hit(tbx, tby, sr, ax, ay, bx, by, r2, buf, t0 + 5)
        w = t0 if buf[t0] < buf[t0 + 5] else t0 + 5  # info1.alpha < info2.alpha: the first
        if w == t0 and h1 or w != t0 and h2:
            for e in range(5):
                buf[o + e] = buf[w + e]
            return True
        return False
    return False


@_jit
def poly_hit(verts: np.ndarray, norms: np.ndarray, lo: int, hi: int, pr: float, ax: float,
             ay: float, bx: float, by: float, r2: float, buf: np.ndarray, o: int, t0: int
             ) -> bool:
    """``cpPolyShapeSegmentQuery`` for the convex polygon ``verts[lo:hi]`` (its planes'
    normals ``norms[lo:hi]``, radius ``pr``): the faces (the last one crossed wins, as in
    C), then the bevelled corners; as :func:`segment_hit`. ``buf[o]`` must hold 1.0 (the
    blank alpha)."""
    count = hi - lo
    rsum = pr + r2
    hit = False
    for i in range(count):
        v = lo + i
        nx, ny = norms[v, 0], norms[v, 1]
        an = ax * nx + ay * ny
        d = an - (verts[v, 0] * nx + verts[v, 1] * ny) - rsum
        if d < 0.0:
            continue
        bn = bx * nx + by * ny
        t = d / _fmax(an - bn, DBL_MIN)
        if t < 0.0 or 1.0 < t:
            continue
        u = 1.0 - t
        px, py = ax * u + bx * t, ay * u + by * t
        dt = nx * py - ny * px
        w = lo + (i - 1 + count) % count
        dt_min = nx * verts[w, 1] - ny * verts[w, 0]
        dt_max = nx * verts[v, 1] - ny * verts[v, 0]
        if dt_min <= dt and dt <= dt_max:
            buf[o] = t
            buf[o + 1] = (ax * u + bx * t) - nx * r2
            buf[o + 2] = (ay * u + by * t) - ny * r2
            buf[o + 3] = nx
            buf[o + 4] = ny
            hit = True
    if rsum > 0.0:
        for v in range(lo, hi):
            buf[t0] = 1.0
            circle_hit(verts[v, 0], verts[v, 1], pr, ax, ay, bx, by, r2, buf, t0)
            if buf[t0] < buf[o]:
                for e in range(5):
                    buf[o + e] = buf[t0 + e]
                hit = True
    return hit


#: How far (in alpha) beyond the best hit :func:`poly_entry_bound` must put a polygon for
#: :func:`first_hit` to skip it: far above the bound's rounding (1e-12 at the faces it
#: reads) and a grazing corner hit's (1e-8).
BOUND_SLACK = 1e-6
#: The faces :func:`poly_entry_bound` reads: the ray approaching them at this fraction of
#: its length or more (0.06 deg and up), so that their crossing is well conditioned.
BOUND_MIN_APPROACH = 1e-3


@_inl
def poly_entry_bound(verts: np.ndarray, norms: np.ndarray, lo: int, hi: int, pr: float,
                     ax: float, ay: float, bx: float, by: float, r2: float) -> float:
    """A lower bound on the alpha at which the ray a -> b of sweep radius ``r2`` meets the
    convex polygon ``verts[lo:hi]`` of radius ``pr`` (:func:`poly_hit`'s alpha, faces or
    bevelled corners): the latest crossing of a face plane grown by ``pr + r2`` that a
    starts outside of, over the faces it approaches at ``BOUND_MIN_APPROACH`` of its length
    or more (the polygon grown by ``pr + r2``, corners and all, lies inside every such
    plane); -inf when no face counts."""
    rsum = pr + r2
    dx, dy = bx - ax, by - ay
    need = BOUND_MIN_APPROACH * math.sqrt(dx * dx + dy * dy)
    lb = -math.inf
    for v in range(lo, hi):
        nx, ny = norms[v, 0], norms[v, 1]
        d = (ax - verts[v, 0]) * nx + (ay - verts[v, 1]) * ny - rsum
        den = -(dx * nx + dy * ny)
        if d >= 0.0 and den >= need:
            t = d / den
            if t > lb:
                lb = t
    return lb


@_inl
def closest_on_segment(px: float, py: float, ax: float, ay: float, bx: float, by: float
                       ) -> tuple[float, float]:
    """``cpClosetPointOnSegment``: the point of segment a-b nearest p."""
    dx, dy = ax - bx, ay - by
    t = (dx * (px - bx) + dy * (py - by)) / (dx * dx + dy * dy)
    t = _fmax(0.0, _fmin(t, 1.0))
    return bx + dx * t, by + dy * t


@_jit
def nearest_point(k: int, kind: np.ndarray, geo: np.ndarray, rad: np.ndarray,
                  vptr: np.ndarray, verts: np.ndarray, norms: np.ndarray, px: float,
                  py: float) -> tuple[float, float, float]:
    """Shape ``k``'s ``cpShapePointQuery`` at p: (distance m, negative inside; nearest
    surface point x, y)."""
    if kind[k] == 0:
        cx, cy, r = geo[k, 0], geo[k, 1], geo[k, 2]
        dx, dy = px - cx, py - cy
        d = math.sqrt(dx * dx + dy * dy)
        f = r / d
        return d - r, cx + dx * f, cy + dy * f
    if kind[k] == 1:
        r = rad[k]
        qx, qy = closest_on_segment(px, py, geo[k, 0], geo[k, 1], geo[k, 2], geo[k, 3])
        dx, dy = px - qx, py - qy
        d = math.sqrt(dx * dx + dy * dy)
        if d != 0.0:
            g = 1.0 / d
            return d - r, qx + (dx * g) * r, qy + (dy * g) * r
        return d - r, qx, qy
    lo, hi = vptr[k], vptr[k + 1]
    v0x, v0y = verts[hi - 1, 0], verts[hi - 1, 1]
    min_dist = math.inf
    cx, cy = 0.0, 0.0
    outside = False
    for i in range(lo, hi):
        v1x, v1y = verts[i, 0], verts[i, 1]
        outside = outside or (norms[i, 0] * (px - v1x) + norms[i, 1] * (py - v1y) > 0.0)
        qx, qy = closest_on_segment(px, py, v0x, v0y, v1x, v1y)
        dx, dy = px - qx, py - qy
        dist = math.sqrt(dx * dx + dy * dy)
        if dist < min_dist:
            min_dist, cx, cy = dist, qx, qy
        v0x, v0y = v1x, v1y
    dist = min_dist if outside else -min_dist
    g = 1.0 / dist
    r = rad[k]
    return dist - r, cx + ((px - cx) * g) * r, cy + ((py - cy) * g) * r


@_jit
def shape_hit(k: int, kind: np.ndarray, geo: np.ndarray, rad: np.ndarray, vptr: np.ndarray,
              verts: np.ndarray, norms: np.ndarray, ax: float, ay: float, bx: float,
              by: float, r2: float, inside: bool, buf: np.ndarray, o: int) -> bool:
    """Shape ``k``'s ``cpShapeSegmentQuery`` (a -> b, sweep radius ``r2``): True on a hit,
    with alpha, point, normal in ``buf[o:o+5]`` (``buf[0:10]``: scratch, ``o`` >= 10).
    ``inside``: a lies in the shape's box grown by more than ``r2`` (elsewhere no point of
    the shape is within ``r2`` of it, and Chipmunk's point query there is skipped)."""
    buf[o] = 1.0  # the blank result's alpha
    if inside:  # a start this near may lie within the sweep radius: then a hit at alpha 0
        dist, qx, qy = nearest_point(k, kind, geo, rad, vptr, verts, norms, ax, ay)
        if dist <= r2:  # (the point is left at b, as Chipmunk leaves it)
            nx, ny = normalize(ax - qx, ay - qy)
            buf[o], buf[o + 1], buf[o + 2], buf[o + 3], buf[o + 4] = 0.0, bx, by, nx, ny
            return True
    if kind[k] == 0:
        return circle_hit(geo[k, 0], geo[k, 1], geo[k, 2], ax, ay, bx, by, r2, buf, o)
    if kind[k] == 1:
        return segment_hit(geo, k, rad[k], ax, ay, bx, by, r2, buf, o, 0)
    return poly_hit(verts, norms, vptr[k], vptr[k + 1], rad[k], ax, ay, bx, by, r2, buf, o, 0)

@_jit
def _cull(starts: np.ndarray, ends: np.ndarray, lo: int, hi: int, idx: np.ndarray, n: int,
          box: np.ndarray, keep: np.ndarray) -> int:
    """Of the ``n`` shapes ``idx[:n]`` (their grown boxes ``box[q]`` l, b, r, t, in the
    same slots), those whose box meets the box of rays ``lo..hi``: their slots, into
    ``keep``; returns how many."""
    lx, ly, hx, hy = math.inf, math.inf, -math.inf, -math.inf
    for j in range(lo, hi):
        lx = _fmin(lx, _fmin(starts[j, 0], ends[j, 0]))
        hx = _fmax(hx, _fmax(starts[j, 0], ends[j, 0]))
        ly = _fmin(ly, _fmin(starts[j, 1], ends[j, 1]))
        hy = _fmax(hy, _fmax(starts[j, 1], ends[j, 1]))
    c = 0
    for q in range(n):
        if not (box[q, 0] > hx or box[q, 2] < lx or box[q, 1] > hy or box[q, 3] < ly):
            keep[c] = q
            c += 1
    return c


@_jit
def cast_first(starts: np.ndarray, ends: np.ndarray, r2: float, group: int,
               kind: np.ndarray, bb: np.ndarray, geo: np.ndarray, rad: np.ndarray,
               vptr: np.ndarray, verts: np.ndarray, norms: np.ndarray,
               ) -> tuple[np.ndarray, np.ndarray]:
    """``cpSpaceSegmentQueryFirst`` for each ray ``starts[j] -> ends[j]`` (m, world) of
    sweep radius ``r2`` over the table's shapes: (shape index per ray, -1 for no hit and
    -2 where the tree's visiting order could decide, see the module docstring; (R, 5)
    alpha, point x, y, normal x, y). The shapes are culled by box once for all the rays,
    then once per ``group`` consecutive rays (a beam's sub-rays), then per ray."""
    n_rays = starts.shape[0]
    k_all = kind.shape[0]
    # Every shape's box grown by the sweep radius, as the tree's segment query meets it.
    grown = np.empty((k_all, 4))
    for k in range(k_all):
        grown[k, 0], grown[k, 1] = bb[k, 0] - r2, bb[k, 1] - r2
        grown[k, 2], grown[k, 3] = bb[k, 2] + r2, bb[k, 3] + r2
    every = np.arange(k_all)
    slots = np.empty(k_all, np.int64)
    n_near = _cull(starts, ends, 0, n_rays, every, k_all, grown, slots)
    near = slots[:n_near].copy()
    box = np.empty((n_near, 4))
    for q in range(n_near):
        box[q, :] = grown[near[q]]
    shape = np.full(n_rays, -1, np.int64)
    res = np.zeros((n_rays, 5))
    tmp = np.empty(15)
    entry = np.empty(n_near)
    entry_k = np.empty(n_near, np.int64)
    mine = np.empty(n_near, np.int64)
    n_mine = 0
    for j in range(n_rays):
        if j % group == 0:
            n_mine = _cull(starts, ends, j, min(j + group, n_rays), near, n_near, box, mine)
        shape[j] = first_hit(starts[j, 0], starts[j, 1], ends[j, 0], ends[j, 1], r2, mine,
                             n_mine, near, box, kind, bb, geo, rad, vptr, verts, norms,
                             res, j, tmp, entry, entry_k)
    return shape, res


@_inl
def first_hit(ax: float, ay: float, bx: float, by: float, r2: float, mine: np.ndarray,
              n_mine: int, near: np.ndarray, box: np.ndarray, kind: np.ndarray,
              bb: np.ndarray, geo: np.ndarray, rad: np.ndarray, vptr: np.ndarray,
              verts: np.ndarray, norms: np.ndarray, res: np.ndarray, row: int,
              tmp: np.ndarray, entry: np.ndarray, entry_k: np.ndarray) -> int:
    """``cpSpaceSegmentQueryFirst`` for one ray a -> b (m, world, sweep radius ``r2``) over
    the shapes ``near[mine[:n_mine]]`` (grown boxes ``box`` in ``near``'s slots): the table
    index of the shape hit (alpha, point, normal in ``res[row]``), -1 for none, -2 where
    the tree's order could decide. ``tmp`` (15,), ``entry``, ``entry_k`` (>= n_mine,):
    scratch."""
    lx, hx = _fmin(ax, bx), _fmax(ax, bx)
    ly, hy = _fmin(ay, by), _fmax(ay, by)
    best, second, best_bb, best_k = 2.0, 2.0, 2.0, -1
    # The entries into the grown boxes the centre line meets before alpha = 1 (a box it
    # never enters is never visited: the tree's bound starts at 1)...
    dx, dy = bx - ax, by - ay
    adx, ady = abs(dx), abs(dy)
    c = 0
    for p in range(n_mine):
        q = mine[p]
        if box[q, 0] > hx or box[q, 2] < lx or box[q, 1] > hy or box[q, 3] < ly:
            continue
        # The line a-b passes the box's centre farther than its half-extent along the
        # line's normal (by a clear margin over rounding): it never enters the box.
        ex, ey = 0.5 * (box[q, 0] + box[q, 2]) - ax, 0.5 * (box[q, 1] + box[q, 3]) - ay
        reach = 0.5 * ((box[q, 2] - box[q, 0]) * ady + (box[q, 3] - box[q, 1]) * adx)
        if abs(dx * ey - dy * ex) > reach * (1.0 + 1e-9) + 1e-9 * (adx + ady):
            continue
        t_bb = bb_entry(box[q, 0], box[q, 1], box[q, 2], box[q, 3], ax, ay, bx, by)
        if t_bb < 1.0 + SLACK:
            # the key: no hit of the shape lies before it. A polygon's faces often bound
            # it far better than its box (the map's long rack pieces, the arena's large
            # triangles), BOUND_SLACK below what they give (their rounding)
            key, k = t_bb, near[q]
            if kind[k] == POLY:
                lb = poly_entry_bound(verts, norms, vptr[k], vptr[k + 1], rad[k], ax, ay,
                                      bx, by, r2) - BOUND_SLACK
                if lb > key:
                    key = lb
            entry[c], entry_k[c] = key, k
            c += 1
    # ... then the shapes in order of key, until the next key lies beyond the second-best
    # hit (no hit nearer than that can come of it), or beyond the best hit and its box
    # entry by 2 SLACK: its hit, if any, lies beyond both by more than SLACK, so it
    # neither beats the best nor decides ``safe`` below (a second hit there leaves it as
    # it is). The order among the keys changes nothing but which of exactly tied hits
    # is kept, and a tie is left to Chipmunk (or to :func:`tie_answer`) whichever it is.
    for _ in range(c):
        q = 0
        for p in range(1, c):
            if entry[p] < entry[q]:
                q = p
        key, k = entry[q], entry_k[q]
        if not key < _fmin(1.0, second) + SLACK:
            break
        if key > best + 2.0 * SLACK and key > best_bb + 2.0 * SLACK:
            break
        entry[q] = math.inf
        g = r2 + SLACK
        inside = (bb[k, 0] - g <= ax and ax <= bb[k, 2] + g and bb[k, 1] - g <= ay
                  and ay <= bb[k, 3] + g)
        if not shape_hit(k, kind, geo, rad, vptr, verts, norms, ax, ay, bx, by, r2, inside,
                         tmp, 10):
            continue
        # its grown box's entry, as above (``box`` holds bb grown by r2: the same floats)
        t_bb = bb_entry(bb[k, 0] - r2, bb[k, 1] - r2, bb[k, 2] + r2, bb[k, 3] + r2, ax, ay,
                        bx, by)
        a = tmp[10]
        if a < best:
            second, best, best_bb, best_k = best, a, t_bb, k
            for e in range(5):
                res[row, e] = tmp[10 + e]
        elif a < second:
            second = a
    if best_k < 0:
        return -1
    safe = best_bb + SLACK < _fmin(1.0, second) and best < second
    return best_k if safe else -2


@_jit
def beam_echoes(shape: np.ndarray, res: np.ndarray, starts: np.ndarray, m: int,
                dirs: np.ndarray, cos_spec: float, roundish: np.ndarray, max_range: float
                ) -> tuple[np.ndarray, np.ndarray]:
    """Each beam's nearest echo (m) over its ``m`` consecutive sub-rays of
    :func:`cast_first`'s answer, as :meth:`.sonar.SonarRing._cast` reads it (Python's
    hypot, :func:`py_hypot`): (readings, per beam True where a sub-ray was left to
    Chipmunk and the caller must read that beam itself).

    A round shape (``roundish[k]`` = centre x, y, radius, else NaN) echoes from its point
    nearest the transducer; another from the hit point unless, with ``dirs`` (sub-ray
    directions, one row per ray; empty with noise off), its normal is more than the
    specular angle (cosine ``cos_spec``) off the ray."""
    n_beams = shape.shape[0] // m
    out = np.full(n_beams, max_range)
    hand = np.zeros(n_beams, np.bool_)
    spec = dirs.shape[0] > 0
    for b in range(n_beams):
        best = max_range
        for i in range(b * m, b * m + m):
            k = shape[i]
            if k == -1:
                continue
            if k == -2:
                hand[b] = True
                break
            ox, oy = starts[i, 0], starts[i, 1]
            if roundish[k, 2] == roundish[k, 2]:  # not NaN: a round obstacle
                r = py_hypot(roundish[k, 0] - ox, roundish[k, 1] - oy) - roundish[k, 2]
            else:
                if spec and -(dirs[i, 0] * res[i, 3] + dirs[i, 1] * res[i, 4]) < cos_spec:
                    continue
                r = py_hypot(res[i, 1] - ox, res[i, 2] - oy)
            if r < best:
                best = r
        out[b] = best
    return out, hand


@_jit
def sonar_cast(starts: np.ndarray, ends: np.ndarray, r2: float, m: int, kind: np.ndarray,
               bb: np.ndarray, geo: np.ndarray, rad: np.ndarray, vptr: np.ndarray,
               verts: np.ndarray, norms: np.ndarray, dirs: np.ndarray, cos_spec: float,
               roundish: np.ndarray, max_range: float
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """:func:`cast_first` over beams of ``m`` sub-rays, then :func:`beam_echoes`, in one
    call: (shape, res, readings, hand)."""
    shape, res = cast_first(starts, ends, r2, m, kind, bb, geo, rad, vptr, verts, norms)
    tmp = np.empty(15)
    for j in range(shape.shape[0]):
        if shape[j] == -2:  # a tie: one answer whichever shape Chipmunk's tree picks?
            shape[j] = tie_answer(starts[j, 0], starts[j, 1], ends[j, 0], ends[j, 1], r2,
                                  kind, bb, geo, rad, vptr, verts, norms, roundish, res, j,
                                  tmp)
    out, hand = beam_echoes(shape, res, starts, m, dirs, cos_spec, roundish, max_range)
    return shape, res, out, hand


@_jit
def tie_answer(ax: float, ay: float, bx: float, by: float, r2: float, kind: np.ndarray,
               bb: np.ndarray, geo: np.ndarray, rad: np.ndarray, vptr: np.ndarray,
               verts: np.ndarray, norms: np.ndarray, roundish: np.ndarray, res: np.ndarray,
               row: int, tmp: np.ndarray) -> int:
    """For a ray :func:`cast_first` left to Chipmunk (-2; its best hit in ``res[row]``): a
    shape whose answer is the reading's whichever shape Chipmunk returns, else -2 still.

    Chipmunk returns the least alpha among the shapes its tree visits, and a shape is left
    unvisited only once a hit no later than its box entry is found: its answer is a hit
    within 2 SLACK of the best (rounding of the entries aside, far below SLACK), provided
    the best's box lies before alpha = 1. When every shape hit that early (all shapes'
    grown boxes, tested here) gives the best's alpha, point and normal to the bit and none
    is round, the beam's reading (:func:`beam_echoes`: point, normal) is the same whichever
    of them it is: one of them is returned. Seen in the warehouse map: pieces of a rack
    that share a corner, a beam in 14 read by hand (with Chipmunk's queries, in Python)."""
    best = res[row, 0]
    if not best + 2.0 * SLACK < 1.0:
        return -2
    lx, hx = _fmin(ax, bx), _fmax(ax, bx)
    ly, hy = _fmin(ay, by), _fmax(ay, by)
    g = r2 + SLACK
    answer = -2
    for k in range(kind.shape[0]):
        left, low, right, top = bb[k, 0] - r2, bb[k, 1] - r2, bb[k, 2] + r2, bb[k, 3] + r2
        if left > hx or right < lx or low > hy or top < ly:
            continue
        if not bb_entry(left, low, right, top, ax, ay, bx, by) <= best + 3.0 * SLACK:
            continue  # its hit, if any, lies beyond best + 2 SLACK
        inside = (bb[k, 0] - g <= ax and ax <= bb[k, 2] + g and bb[k, 1] - g <= ay
                  and ay <= bb[k, 3] + g)
        if not shape_hit(k, kind, geo, rad, vptr, verts, norms, ax, ay, bx, by, r2, inside,
                         tmp, 10):
            continue
        if not tmp[10] <= best + 2.0 * SLACK:
            continue
        if roundish[k, 2] == roundish[k, 2]:  # a round shape echoes from elsewhere
            return -2
        for e in range(5):
            if not (tmp[10 + e] == res[row, e]
                    and math.copysign(1.0, tmp[10 + e]) == math.copysign(1.0, res[row, e])):
                return -2
        if answer < 0:
            answer = k
    return answer


@_jit
def poles_in_cones(hits: np.ndarray, mount: np.ndarray, beams: np.ndarray,
                   cos_ax: np.ndarray, sin_ax: np.ndarray, x: float, y: float,
                   px: np.ndarray, py: np.ndarray, pr: np.ndarray, covered: np.ndarray,
                   reach: float, cos_half: float, pole_k: np.ndarray, kind: np.ndarray,
                   bb: np.ndarray, geo: np.ndarray, rad: np.ndarray, vptr: np.ndarray,
                   verts: np.ndarray, norms: np.ndarray, cells: np.ndarray,
                   cell_ptr: np.ndarray, cell_items: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """:meth:`.sonar.SonarRing._poles_in_cones` for the fired ``beams`` (their axes' cosines
    and sines, world frame): the same candidates compared in the same way (np.hypot is the
    C library's hypot, as numba's is), each beam's line-of-sight queries (thin,
    :func:`first_hit`) in the same order. Updates ``hits`` (m) in place; returns (beam
    slot, echo range m, pole index) of every candidate in the order the sonar tries them,
    and per beam slot True where a query was left to Chipmunk (that beam is not updated:
    the caller runs its candidates itself)."""
    n_p = px.shape[0]
    near = np.empty(n_p, np.int64)
    n_near = 0
    for k in range(n_p):
        d0 = c_hypot(px[k] - x, py[k] - y) - pr[k]
        if d0 < reach and d0 > covered[k]:
            near[n_near] = k
            n_near += 1
    nb = beams.shape[0]
    ci = np.empty(nb * n_near, np.int64)
    cr = np.empty(nb * n_near)
    cj = np.empty(nb * n_near, np.int64)
    hand = np.zeros(nb, np.bool_)
    c = 0
    for i in range(nb):
        b = beams[i]
        mx, my = mount[b, 0], mount[b, 1]
        lo = c
        for q in range(n_near):
            k = near[q]
            vx, vy = px[k] - mx, py[k] - my
            dist = c_hypot(vx, vy)
            r_echo = dist - pr[k]
            along = vx * cos_ax[i] + vy * sin_ax[i]
            if along >= dist * cos_half and r_echo < hits[b] - 1e-6:
                # insertion by (echo range, pole index): the order sorted() gives
                p = c
                while p > lo and (cr[p - 1] > r_echo or (cr[p - 1] == r_echo
                                                         and cj[p - 1] > k)):
                    ci[p], cr[p], cj[p] = ci[p - 1], cr[p - 1], cj[p - 1]
                    p -= 1
                ci[p], cr[p], cj[p] = i, r_echo, k
                c += 1
    if c == 0:
        return ci[:0], cr[:0], cj[:0], hand
    n_all = kind.shape[0]
    every = np.arange(n_all)
    grid = (cells, cell_ptr, cell_items, np.zeros(n_all, np.bool_), np.empty(n_all, np.int64))
    tmp = np.empty(15)
    res = np.empty((1, 5))
    entry = np.empty(n_all)
    entry_k = np.empty(n_all, np.int64)
    done = -1
    for p in range(c):
        i = ci[p]
        if i == done or hand[i]:
            continue
        b, k = beams[i], cj[p]
        got = thin_first(mount[b, 0], mount[b, 1], px[k], py[k], every, grid, kind, bb, geo,
                         rad, vptr, verts, norms, res, tmp, entry, entry_k)
        if got == -2:
            hand[i] = True
        elif got == pole_k[k]:
            hits[b] = cr[p]
            done = i
    return ci[:c], cr[:c], cj[:c], hand


@_jit
def thin_first(ax: float, ay: float, bx: float, by: float, every: np.ndarray,
               grid: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray],
               kind: np.ndarray, bb: np.ndarray, geo: np.ndarray, rad: np.ndarray,
               vptr: np.ndarray, verts: np.ndarray, norms: np.ndarray, res: np.ndarray,
               tmp: np.ndarray, entry: np.ndarray, entry_k: np.ndarray) -> int:
    """:func:`first_hit` for a thin ray a -> b over every shape (``every``: the slots
    0..K-1): the one compiled copy the cone solvers call (inlining it there too would
    double the compile time for a few queries a scan). ``grid``: the table's cells,
    cell_ptr and cell_items, then (K,) bool and int64 scratch; the shapes are those of
    :func:`grid_candidates`, in table order, which first_hit's box tests reduce to the
    same entries as from every shape (none it leaves out passes them)."""
    cells, ptr, items, seen, cand = grid
    n = grid_candidates(ax, ay, bx, by, cells, ptr, items, seen, cand)
    return first_hit(ax, ay, bx, by, 0.0, cand, n, every, bb, kind, bb, geo, rad, vptr,
                     verts, norms, res, 0, tmp, entry, entry_k)


@_jit
def _blocked(ax: float, ay: float, bx: float, by: float, every: np.ndarray,
             grid: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray],
             kind: np.ndarray, bb: np.ndarray, geo: np.ndarray, rad: np.ndarray,
             vptr: np.ndarray, verts: np.ndarray, norms: np.ndarray, res: np.ndarray,
             tmp: np.ndarray,
             entry: np.ndarray, entry_k: np.ndarray) -> int:
    """A thin line-of-sight query a -> b over every shape: 1 when Chipmunk's would meet
    something, 0 when nothing, -2 when that could depend on the tree's order."""
    got = thin_first(ax, ay, bx, by, every, grid, kind, bb, geo, rad, vptr, verts, norms, res,
                     tmp, entry, entry_k)
    return -2 if got == -2 else (0 if got == -1 else 1)


@_inl
def _tuple_less(a: np.ndarray, b: np.ndarray) -> bool:
    """(a0, a1, a2) < (b0, b1, b2) as Python compares tuples of floats (no NaN here)."""
    if a[0] != b[0]:
        return a[0] < b[0]
    if a[1] != b[1]:
        return a[1] < b[1]
    return a[2] < b[2]


@_jit
def thin_in_cones(hits: np.ndarray, slots: np.ndarray, pieces: np.ndarray,
                  beams: np.ndarray, mount: np.ndarray, cos_ax: np.ndarray,
                  sin_ax: np.ndarray, cx: np.ndarray, cy: np.ndarray, cr: np.ndarray,
                  piece_k: np.ndarray, ch: float, sh: float, noise: bool, cos_spec: float,
                  max_range: float, los_short: float, kind: np.ndarray, bb: np.ndarray,
                  geo: np.ndarray, rad: np.ndarray, vptr: np.ndarray, verts: np.ndarray,
                  norms: np.ndarray, cells: np.ndarray, cell_ptr: np.ndarray,
                  cell_items: np.ndarray) -> np.ndarray:
    """The candidate loop of :meth:`.sonar.SonarRing._thin_in_cones` over its ``order``
    (beam ``slots``, thin ``pieces``; by beam slot), Chipmunk's point, shape and
    line-of-sight queries re-done (:func:`nearest_point`, :func:`shape_hit`,
    :func:`first_hit`). Updates ``hits`` (m) in place. A candidate whose line-of-sight
    query is left to Chipmunk (the tree's order could decide) is left to the caller,
    which goes on from it.

    ``cos_ax``, ``sin_ax``: the fired beams' axes (world frame; Python's cos and sin);
    ``cx``, ``cy``, ``cr``: the pieces' bounding circles (m); ``piece_k``: their table
    index.

    Returns per beam slot -1, or the position in the order where the caller takes over
    (that beam's reading in ``hits`` is then the one before that candidate)."""
    nb = beams.shape[0]
    hand = np.zeros(nb, np.bool_)
    at = np.full(nb, -1, np.int64)
    n_all = kind.shape[0]
    every = np.arange(n_all)
    grid = (cells, cell_ptr, cell_items, np.zeros(n_all, np.bool_), np.empty(n_all, np.int64))
    tmp = np.empty(15)
    res = np.empty((1, 5))
    entry = np.empty(n_all)
    entry_k = np.empty(n_all, np.int64)
    slot, b, best = -1, -1, math.inf
    ox = oy = ca = sa = 0.0
    keep = 0.0  # best before the candidate under way
    most = 1
    for q in range(vptr.shape[0] - 1):
        most = max(most, vptr[q + 1] - vptr[q])
    corner = np.empty((most, 3))  # a piece's corners in the wedge: range, x, y (m)
    for p in range(slots.shape[0]):
        i, j = slots[p], pieces[p]
        if i != slot:
            if slot >= 0:
                hits[b] = keep if hand[slot] else best
            slot, b = i, beams[i]
            best = hits[b]
            ox, oy = mount[b, 0], mount[b, 1]
            ca, sa = cos_ax[i], sin_ax[i]
        if hand[i]:
            continue
        at[i] = p  # where the caller takes over if this candidate is left to it
        keep = best
        if py_hypot(cx[j] - ox, cy[j] - oy) - cr[j] >= best - 1e-6:
            continue
        k = piece_k[j]
        r, nx_, ny_ = nearest_point(k, kind, geo, rad, vptr, verts, norms, ox, oy)
        if r <= 0.0 or r >= best - 1e-6:
            continue
        px, py = nx_ - ox, ny_ - oy
        if (px * ca + py * sa) * sh >= abs(py * ca - px * sa) * ch:
            f = _fmax(r - los_short, 0.0) / r
            seen = _blocked(ox, oy, ox + px * f, oy + py * f, every, grid, kind, bb, geo, rad,
                            vptr, verts, norms, res, tmp, entry, entry_k)
            if seen == -2:
                hand[i] = True
            elif seen == 0:
                best = r
            continue
        # The nearest point in the wedge is where one of its bounding rays enters it.
        found = math.inf
        reach = _fmin(best, max_range)
        for side in (-1.0, 1.0):
            dx, dy = ca * ch - side * sa * sh, sa * ch + side * ca * sh
            if not shape_hit(k, kind, geo, rad, vptr, verts, norms, ox, oy, ox + dx * reach,
                             oy + dy * reach, 0.0, True, tmp, 10):
                continue
            rr = tmp[10] * reach
            if not rr < found:
                continue
            audible = not noise or -(dx * tmp[13] + dy * tmp[14]) >= cos_spec
            if not audible:  # a vertex is heard from anywhere
                for v in range(vptr[k], vptr[k + 1]):
                    if py_hypot(verts[v, 0] - tmp[11], verts[v, 1] - tmp[12]) < 1e-9:
                        audible = True
                        break
            if audible:
                if rr <= 2.0 * los_short:
                    found = _fmin(found, rr)
                    continue
                f = (rr - los_short) / rr
                seen = _blocked(ox, oy, ox + dx * rr * f, oy + dy * rr * f, every, grid, kind,
                                bb, geo, rad, vptr, verts, norms, res, tmp, entry, entry_k)
                if seen == -2:
                    hand[i] = True
                    break
                if seen == 0:
                    found = _fmin(found, rr)
        if hand[i]:
            continue
        if found == math.inf and noise:
            # Both crossings mute: the nearest visible corner in the wedge, if any, tried
            # in the order of sorted((range, x, y)).
            lo, hi = vptr[k], vptr[k + 1]
            n_c = 0
            for v in range(lo, hi):
                qx, qy = verts[v, 0] - ox, verts[v, 1] - oy
                if (qx * ca + qy * sa) * sh >= abs(qy * ca - qx * sa) * ch:
                    corner[n_c, 0], corner[n_c, 1] = py_hypot(qx, qy), qx
                    corner[n_c, 2] = qy
                    c = n_c
                    while c > 0 and _tuple_less(corner[c], corner[c - 1]):
                        for e in range(3):
                            corner[c, e], corner[c - 1, e] = corner[c - 1, e], corner[c, e]
                        c -= 1
                    n_c += 1
            for c in range(n_c):
                rr, qx, qy = corner[c, 0], corner[c, 1], corner[c, 2]
                if rr >= best:
                    break
                if rr <= 2.0 * los_short:
                    found = rr
                    break
                f = (rr - los_short) / rr
                seen = _blocked(ox, oy, ox + qx * f, oy + qy * f, every, grid, kind, bb, geo,
                                rad, vptr, verts, norms, res, tmp, entry, entry_k)
                if seen == -2:
                    hand[i] = True
                    break
                if seen == 0:
                    found = rr
                    break
            if hand[i]:
                continue
        if found < best:
            best = found
    if slot >= 0:
        hits[b] = keep if hand[slot] else best
    for q in range(nb):
        if not hand[q]:
            at[q] = -1
    return at


@_jit
def thin_order(proj: np.ndarray, neg: np.ndarray, near: np.ndarray, fired: np.ndarray,
               hits: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """The cull of :meth:`.sonar.SonarRing._thin_in_cones` after its matrix products:
    ``proj`` (pieces, 3n) the pieces' signed distances from each beam's two bounding lines
    and along its axis, ``neg`` (pieces, 1) minus their radii, ``near`` their piece
    indices, ``fired`` the beams fired. Returns the candidates (beam slot, piece) in the
    order ``sorted((slot, bound, piece))`` gives: by slot, lowest bound first, ties by
    piece."""
    n_p, nb = proj.shape[0], fired.shape[0]
    slots = np.empty(n_p * nb, np.int64)
    pieces = np.empty(n_p * nb, np.int64)
    bound = np.empty(n_p * nb)
    c = 0
    for i in range(nb):
        b = fired[i]
        lo = c
        for q in range(n_p):
            g = neg[q, 0]
            low = proj[q, 2 * n + b] + g
            if (proj[q, b] >= g and proj[q, n + b] >= g and proj[q, 2 * n + b] >= g
                    and low < hits[b] - 1e-6):
                k = near[q]
                p = c
                while p > lo and (bound[p - 1] > low or (bound[p - 1] == low
                                                         and pieces[p - 1] > k)):
                    slots[p], bound[p], pieces[p] = slots[p - 1], bound[p - 1], pieces[p - 1]
                    p -= 1
                slots[p], bound[p], pieces[p] = i, low, k
                c += 1
    return slots[:c], pieces[:c]


@_jit
def thin_solve(proj: np.ndarray, neg: np.ndarray, near: np.ndarray, hits: np.ndarray,
               fired: np.ndarray, axes: np.ndarray, mount: np.ndarray, cx: np.ndarray,
               cy: np.ndarray, cr: np.ndarray, piece_k: np.ndarray, ch: float, sh: float,
               noise: bool, cos_spec: float, max_range: float, los_short: float,
               kind: np.ndarray, bb: np.ndarray, geo: np.ndarray, rad: np.ndarray,
               vptr: np.ndarray, verts: np.ndarray, norms: np.ndarray, cells: np.ndarray,
               cell_ptr: np.ndarray, cell_items: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`thin_order` then :func:`thin_in_cones` (the beams' ``axes``, world frame rad:
    numba's cos and sin are the C library's, as Python's are): (slots, pieces, where the
    caller takes over per slot)."""
    slots, pieces = thin_order(proj, neg, near, fired, hits, proj.shape[1] // 3)
    if slots.shape[0] == 0:
        return slots, pieces, np.full(fired.shape[0], -1, np.int64)
    cos_ax, sin_ax = np.empty(axes.shape[0]), np.empty(axes.shape[0])
    for i in range(axes.shape[0]):
        cos_ax[i], sin_ax[i] = math.cos(axes[i]), math.sin(axes[i])
    at = thin_in_cones(hits, slots, pieces, fired, mount, cos_ax, sin_ax, cx, cy, cr,
                       piece_k, ch, sh, noise, cos_spec, max_range, los_short, kind, bb, geo,
                       rad, vptr, verts, norms, cells, cell_ptr, cell_items)
    return slots, pieces, at


@_jit
def near_pieces(cx: np.ndarray, cy: np.ndarray, cr: np.ndarray, x: float, y: float,
                reach: float, rel: np.ndarray, near: np.ndarray) -> int:
    """The range cut of :meth:`.sonar.SonarRing._thin_in_cones`: the thin pieces whose
    bounding circle (centres ``cx, cy``, radii ``cr``; m) comes nearer than ``reach`` m to
    the robot centre (x, y), ``hypot(centre - robot) - radius < reach`` (np.hypot is the C
    library's, as numba's is): their indices, ascending, into ``near`` and their centres
    from the robot centre (``centre - (x, y)``, m) into the rows of ``rel``; returns how
    many. A piece whose larger coordinate offset alone puts it a nanometre beyond reach is
    out without its hypot (which is never below that offset by more than an ulp)."""
    n = 0
    beyond = reach + 1e-9
    for k in range(cx.shape[0]):
        dx, dy = cx[k] - x, cy[k] - y
        if _fmax(abs(dx), abs(dy)) - cr[k] >= beyond:
            continue
        if c_hypot(dx, dy) - cr[k] < reach:
            near[n] = k
            rel[n, 0], rel[n, 1] = dx, dy
            n += 1
    return n


@_jit
def echo_noise(r: np.ndarray, gauss: np.ndarray, uniform: np.ndarray, dropout: float,
               sigma: float, quantum: float, max_range: float) -> np.ndarray:
    """:meth:`.sonar.SonarRing._noisy`'s arithmetic on the readings ``r`` (m) with its
    draws (``gauss`` standard normal, ``uniform`` in [0, 1), one each per beam): an echo
    (below ``max_range``) reads r (1 + sigma g) rounded to whole ``quantum`` (np.rint:
    halves to even, as numba's rint is), a dropout (u < ``dropout``) reads ``max_range``,
    the rest keep r. The same doubles as the numpy expression, element by element."""
    out = np.empty_like(r)
    for i in range(r.shape[0]):
        v = r[i]
        if uniform[i] < dropout:
            out[i] = max_range
        elif v < max_range:
            e = v * (1.0 + sigma * gauss[i])
            if quantum > 0:
                e = np.rint(e / quantum) * quantum
            out[i] = e
        else:
            out[i] = v
    return out
