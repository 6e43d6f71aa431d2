"""Scan conversion of polygons: which grid points a polygon covers, row by row.

The map's one-time set-up rasterises every mapped polygon twice (the likelihood field of
:mod:`.localization.likelihood` and the route grid of :mod:`.control.routegrid`). Testing
every grid point of a polygon's bounding box against every edge costs
O(box cells x vertices): 1.6 s for the 600-vertex outline of the warehouse map. Here the
crossing-number test is turned around: for every edge and every grid row the edge
straddles (O(perimeter in rows) pairs) the crossing abscissa is computed once, and the
points of the row left (or right) of it are toggled with one cumulative sum per row
(O(box cells)). Both functions give *exactly* the answer of the point test they replace
(``tests/test_raster.py`` compares them point for point, degenerate cases included):

* :func:`fill_like_skimage` is ``skimage.draw.polygon`` (O'Rourke's test, *Computational
  Geometry in C*, 1998, ch. 7, as skimage's ``point_in_polygon``: a point is drawn when it
  is inside, on an edge, or within 1e-12 of a vertex). The crossing test of a point
  within 1e-6 of a crossing is skimage's own floating-point expression, evaluated at that
  point; farther from it the sign cannot differ (the expression is ``x_c - x`` exactly in
  reals; its rounding error is below 1e-9 for coordinates under 1e4 cells).
* :func:`centres_covered` is ``shapely.intersects_xy`` (GEOS: inside or on the boundary)
  at the cell centres of a grid. The even-odd crossing count decides every centre farther
  than 1e-7 m (along the row) from every edge crossing and vertex of its row; the few
  nearer ones, and the centres under a horizontal edge, are asked of shapely itself.
  Only valid (Multi)Polygons are scanned; anything else goes to shapely whole.

Coordinates: ``fill_like_skimage`` takes skimage's (row, column) pixel coordinates
(pixel centres on the integers); ``centres_covered`` takes the world frame, m, with the
grid of :mod:`.control.routegrid` (cell (i, j) centred at ``corner + ((j + 0.5) res,
(i + 0.5) res)``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import shapely

#: skimage's vertex tolerance (pixels).
VERTEX_EPS = 1e-12
#: Distance (pixels) from a crossing within which skimage's own expression is evaluated.
SKIMAGE_NEAR = 1e-6
#: Distance (m, along a row) from a crossing or vertex within which shapely decides.
SHAPELY_NEAR = 1e-7


def _expand(first: np.ndarray, stop: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For ranges [first_k, stop_k) of integers: (k, value) of every member, k ascending."""
    n = np.maximum(stop - first, 0)
    k = np.repeat(np.arange(first.size), n)
    start = np.cumsum(n) - n
    return k, np.repeat(first, n) + (np.arange(int(n.sum())) - np.repeat(start, n))


def _parity(rows: np.ndarray, cut: np.ndarray, lead: bool, height: int, width: int
            ) -> np.ndarray:
    """(height, width) bool: the parity, per point, of the toggles of the (row, cut)
    pairs; a pair toggles the columns ``[0, cut)`` (``lead``) or ``[cut, width)``."""
    flat = rows * (width + 1)
    marks = flat + np.clip(cut, 0, width)
    if lead:
        marks = np.concatenate([flat, marks])
    count = np.bincount(marks, minlength=height * (width + 1)).reshape(height, width + 1)
    return (np.cumsum(count[:, :width], axis=1) & 1).astype(bool)


def fill_like_skimage(out: np.ndarray, r: Sequence[float], c: Sequence[float]) -> None:
    """``rr, cc = skimage.draw.polygon(r, c, shape=out.shape); out[rr, cc] = True``, the same
    pixels exactly. ``r, c``: the vertices' row and column coordinates (pixels; the pixel
    (i, j) is the point (row i, column j)); the last vertex joins the first."""
    rv = np.ascontiguousarray(r, dtype=np.float64)
    cv = np.ascontiguousarray(c, dtype=np.float64)
    if rv.size == 0:
        return
    minr, maxr = int(max(0.0, float(rv.min()))), int(math.ceil(float(rv.max())))
    minc, maxc = int(max(0.0, float(cv.min()))), int(math.ceil(float(cv.max())))
    maxr, maxc = min(out.shape[0] - 1, maxr), min(out.shape[1] - 1, maxc)
    if maxr < minr or maxc < minc:
        return
    h, w = maxr - minr + 1, maxc - minc + 1
    yi, xi = rv, cv  # edge e joins vertex e - 1 (j) to vertex e (i), as skimage walks it
    yj, xj = np.roll(rv, 1), np.roll(cv, 1)
    lo, hi = np.minimum(yi, yj), np.maximum(yi, yj)
    drawn = np.zeros((h, w), dtype=bool)
    # Right crossings: (y_i > row) != (y_j > row), i.e. lo <= row < hi; the point counts
    # one when q > 0. Left crossings: lo < row <= hi, when q < 0. q is skimage's
    # ((x_i - x) (y_j - y) - (x_j - x) (y_i - y)) / ((y_j - y) - (y_i - y)) = x_c - x.
    for lead, first, stop in (
            (True, np.ceil(lo), np.ceil(hi)), (False, np.floor(lo) + 1.0, np.floor(hi) + 1.0)):
        e, row = _expand(np.maximum(first, minr).astype(np.int64),
                         np.minimum(stop, maxr + 1).astype(np.int64))
        if e.size == 0:
            continue
        y = row.astype(np.float64)
        y0, y1, x0, x1 = yi[e] - y, yj[e] - y, xi[e], xj[e]
        xc = (x0 * y1 - x1 * y0) / (y1 - y0)
        m = np.rint(xc)
        near = np.abs(xc - m) < SKIMAGE_NEAR
        q = ((x0[near] - m[near]) * y1[near] - (x1[near] - m[near]) * y0[near]) \
            / (y1[near] - y0[near])
        if lead:  # columns with q > 0: x < x_c
            k = np.ceil(xc)
            k[near] = np.where(q > 0.0, m[near] + 1.0, m[near])
        else:  # columns with q < 0: x > x_c
            k = np.floor(xc) + 1.0
            k[near] = np.where(q < 0.0, m[near], m[near] + 1.0)
        cut = np.clip(k - minc, -1.0, w + 1.0).astype(np.int64)
        drawn |= _parity(row - minr, cut, lead, h, w)
    vr, vc = np.rint(rv), np.rint(cv)
    hit = ((-VERTEX_EPS < rv - vr) & (rv - vr < VERTEX_EPS) & (-VERTEX_EPS < cv - vc)
           & (cv - vc < VERTEX_EPS) & (vr >= minr) & (vr <= maxr) & (vc >= minc)
           & (vc <= maxc))
    drawn[vr[hit].astype(np.int64) - minr, vc[hit].astype(np.int64) - minc] = True
    out[minr:maxr + 1, minc:maxc + 1] |= drawn


def _rings(g: shapely.Geometry) -> list[np.ndarray] | None:
    """The rings (closed vertex arrays, m) of a valid (Multi)Polygon, else None."""
    if not isinstance(g, shapely.Polygon | shapely.MultiPolygon) or not g.is_valid:
        return None
    parts = g.geoms if isinstance(g, shapely.MultiPolygon) else (g,)
    return [shapely.get_coordinates(ring) for p in parts
            for ring in (p.exterior, *p.interiors)]


def centres_covered(g: shapely.Geometry, xs: np.ndarray, ys: np.ndarray) -> np.ndarray:
    """``shapely.intersects_xy(g, *np.meshgrid(xs, ys))`` (centres inside or on ``g``),
    the same booleans exactly. ``xs``, ``ys``: increasing centre coordinates of the
    columns and rows, m. ``g`` prepared as a side effect."""
    rings = _rings(g)
    h, w = ys.size, xs.size
    if rings is None or h == 0 or w == 0:
        shapely.prepare(g)
        gx, gy = np.meshgrid(xs, ys)
        return shapely.intersects_xy(g, gx, gy)
    a = np.concatenate([r[:-1] for r in rings])  # segment starts
    b = np.concatenate([r[1:] for r in rings])   # segment ends
    lo, hi = np.minimum(a[:, 1], b[:, 1]), np.maximum(a[:, 1], b[:, 1])
    # GEOS's ray crossing counter: a segment crosses row y when lo <= y < hi (a point not on
    # the boundary is inside iff an odd number of them cross it to its right).
    e, row = _expand(np.searchsorted(ys, lo, "left"), np.searchsorted(ys, hi, "left"))
    y = ys[row]
    ax, ay, bx, by = a[e, 0], a[e, 1], b[e, 0], b[e, 1]
    xc = ax + (bx - ax) * ((y - ay) / (by - ay))
    inside = _parity(row, np.searchsorted(xs, xc, "left"), True, h, w)
    # Doubtful centres: near a crossing, near a vertex of their row, under a flat edge.
    near = np.zeros((h, w), dtype=bool)
    j0 = np.searchsorted(xs, xc - SHAPELY_NEAR, "left")
    j1 = np.searchsorted(xs, xc + SHAPELY_NEAR, "right")
    v = np.concatenate([a, b])
    vi0 = np.searchsorted(ys, v[:, 1] - SHAPELY_NEAR, "left")
    vi1 = np.searchsorted(ys, v[:, 1] + SHAPELY_NEAR, "right")
    vk, vrow = _expand(vi0, vi1)
    flat = np.abs(b[:, 1] - a[:, 1]) <= 2.0 * SHAPELY_NEAR
    fk, frow = _expand(vi0[:len(a)][flat], vi1[:len(a)][flat])
    fx0 = np.minimum(a[flat, 0], b[flat, 0])[fk] - SHAPELY_NEAR
    fx1 = np.maximum(a[flat, 0], b[flat, 0])[fk] + SHAPELY_NEAR
    rows = np.concatenate([row, vrow, frow])
    first = np.concatenate([j0, np.searchsorted(xs, v[vk, 0] - SHAPELY_NEAR, "left"),
                            np.searchsorted(xs, fx0, "left")])
    stop = np.concatenate([j1, np.searchsorted(xs, v[vk, 0] + SHAPELY_NEAR, "right"),
                           np.searchsorted(xs, fx1, "right")])
    k, col = _expand(first, stop)
    near[rows[k], col] = True
    ii, jj = np.nonzero(near)
    if ii.size:
        shapely.prepare(g)
        inside[ii, jj] = shapely.intersects_xy(g, xs[jj], ys[ii])
    return inside
