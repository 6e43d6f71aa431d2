"""The discrete Hausdorff distance between polygon boundaries, pairwise, fast and exact.

:func:`boundary_hausdorff` returns, for each pair ``(a[i], b[i])`` of polygons, exactly what
``shapely.hausdorff_distance(shapely.boundary(a), shapely.boundary(b), densify=f)`` returns
(GEOS ``DiscreteHausdorffDistance``), bit for bit: the same sample points, the same
point-to-segment formula, in the same floating-point operations. Units are those of the
coordinates (pixels for the map import).

What GEOS computes. Each boundary is sampled at its vertices and, on every segment
``p0 -> p1``, at ``p0 + i (p1 - p0) / n`` for ``i = 0 .. n - 1`` (``n = round(1 / f)``).
Every sample's distance to the OTHER boundary is the smallest, over that boundary's
segments, of the distance to the segment's closest point (``LineSegment::closestPoint``:
the projection when its factor lies strictly inside (0, 1), else the nearer endpoint); the
result is the largest such distance, both ways. GEOS tries every segment for every sample:
on a map's 4,700-vertex outline that is most of a second.

What is done here instead: the same per-sample minimum, with GEOS's own formula, over the
segments that can attain it. A grid lists, per cell, the segments that pass near it; a
sample takes the segments of its own cell (and pair), and a segment left out is provably
farther than ``0.75 cell`` (see :func:`_nearest`); a sample with no candidate that near
tries every segment of its pair, as GEOS does. All pairs are done in one set of numpy
calls: the warehouse map's 97 components take 0.4 s in GEOS and about 0.05 s here.
"""

from __future__ import annotations

import numpy as np
from shapely.geometry import Polygon


def _rings(poly: Polygon) -> list[np.ndarray]:
    """The boundary's rings as (k, 2) float arrays, closing vertex included."""
    return [np.asarray(poly.exterior.coords)[:, :2]] + [
        np.asarray(r.coords)[:, :2] for r in poly.interiors]


class _Side:
    """One side's boundaries, all pairs at once: segments ``a -> b`` and GEOS's sample
    points (every vertex, and ``p0 + i * ((p1 - p0) / n)`` on each segment), each tagged
    with its pair's index."""

    def __init__(self, polys: list[Polygon], n_sub: int) -> None:
        rings = [(k, r) for k, p in enumerate(polys) for r in _rings(p)]
        a = np.concatenate([r[:-1] for _, r in rings])
        b = np.concatenate([r[1:] for _, r in rings])
        self.seg_pair = np.concatenate([np.full(len(r) - 1, k) for k, r in rings])
        verts = np.concatenate([r for _, r in rings])
        vert_pair = np.concatenate([np.full(len(r), k) for k, r in rings])
        step = (b - a) / float(n_sub)
        i = np.arange(n_sub, dtype=np.float64)
        dens = (a[:, None, :] + i[None, :, None] * step[:, None, :]).reshape(-1, 2)
        # GEOS's DistanceToPoint walks a ring with one LineSegment whose ends it overwrites
        # in turn: every second segment is measured from its far end (same distance, other
        # rounding), so the same is done here.
        back = np.concatenate([np.arange(len(r) - 1) % 2 == 1 for _, r in rings])
        self.a = np.where(back[:, None], b, a)
        self.b = np.where(back[:, None], a, b)
        self.pts = np.concatenate([verts, dens])
        self.pt_pair = np.concatenate([vert_pair, np.repeat(self.seg_pair, n_sub)])


def point_segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance from points ``p`` to segments ``a -> b`` (broadcast, (..., 2) arrays), as
    GEOS's ``LineSegment::closestPoint`` then ``Coordinate::distance`` computes it."""
    dx = b[..., 0] - a[..., 0]
    dy = b[..., 1] - a[..., 1]
    with np.errstate(invalid="ignore", divide="ignore"):
        r = ((p[..., 0] - a[..., 0]) * dx + (p[..., 1] - a[..., 1]) * dy) / (dx * dx + dy * dy)
    inside = (r > 0.0) & (r < 1.0)
    cx = a[..., 0] + r * dx
    cy = a[..., 1] + r * dy
    ex, ey = cx - p[..., 0], cy - p[..., 1]
    d_in = np.sqrt(ex * ex + ey * ey)
    ax, ay = a[..., 0] - p[..., 0], a[..., 1] - p[..., 1]
    bx, by = b[..., 0] - p[..., 0], b[..., 1] - p[..., 1]
    d_end = np.minimum(np.sqrt(ax * ax + ay * ay), np.sqrt(bx * bx + by * by))
    return np.where(inside, d_in, d_end)


def _nearest(pts: _Side, segs: _Side, n_pairs: int, cell: float) -> np.ndarray:
    """Per sample of ``pts``: the distance to the nearest segment of ``segs`` of the same
    pair (exactly GEOS's minimum over every segment).

    Candidates from a grid of side ``cell``: every segment is sampled every ``cell / 2`` or
    closer, and each sample's cell and its 8 neighbours list it. A point within
    ``0.75 cell`` of a segment is within ``sqrt((0.75 cell)^2 + (cell / 4)^2) < cell`` of
    one of its samples, so in one of those cells: a point whose nearest candidate is
    within ``0.75 cell`` has its exact minimum; any other point tries all its pair's
    segments."""
    a, b = segs.a, segs.b
    length = np.hypot(b[:, 0] - a[:, 0], b[:, 1] - a[:, 1])
    k = np.maximum(1, np.ceil(length / (0.5 * cell)).astype(np.int64))  # sub-segments
    seg = np.repeat(np.arange(len(a)), k + 1)
    first = np.repeat(np.cumsum(k + 1) - (k + 1), k + 1)
    t = (np.arange(len(seg)) - first) / np.repeat(k, k + 1)
    c = np.floor((a[seg] + t[:, None] * (b[seg] - a[seg])) / cell).astype(np.int64)
    again = np.zeros(len(seg), dtype=bool)  # a sample in the cell of its segment's last one
    again[1:] = (seg[1:] == seg[:-1]) & np.all(c[1:] == c[:-1], axis=1)
    c, seg = c[~again], seg[~again]
    origin = c.min(axis=0) - 1
    width = int(c[:, 1].max() - origin[1]) + 2
    base = ((c[:, 0] - origin[0]) * width + (c[:, 1] - origin[1])) * n_pairs + segs.seg_pair[seg]
    off = np.array([i * width + j for i in (-1, 0, 1) for j in (-1, 0, 1)]) * n_pairs
    keys = (base[:, None] + off[None, :]).ravel()
    seg = np.repeat(seg, len(off))
    if int(keys.max()) < (1 << 62) // max(len(a), 1):  # drop repeated (cell, segment)s
        both = np.sort(keys * len(a) + seg)
        both = both[np.r_[True, both[1:] != both[:-1]]]
        keys, seg = both // len(a), both % len(a)
    else:
        order = np.argsort(keys)
        keys, seg = keys[order], seg[order]
    pc = np.floor(pts.pts / cell).astype(np.int64)
    rx, ry = pc[:, 0] - origin[0], pc[:, 1] - origin[1]
    pk = np.where((ry >= 0) & (ry < width), (rx * width + ry) * n_pairs + pts.pt_pair, -1)
    lo = np.searchsorted(keys, pk, side="left")
    n = np.searchsorted(keys, pk, side="right") - lo
    pi = np.repeat(np.arange(len(pk)), n)
    si = seg[np.repeat(lo - (np.cumsum(n) - n), n) + np.arange(len(pi))]
    best = np.full(len(pk), np.inf)
    np.minimum.at(best, pi, point_segment_distance(pts.pts[pi], a[si], b[si]))
    for i in np.nonzero(~(best <= 0.75 * cell))[0]:  # rare: far from every candidate
        mine = segs.seg_pair == pts.pt_pair[i]
        best[i] = point_segment_distance(pts.pts[i], a[mine], b[mine]).min(initial=np.inf)
    return best


def boundary_hausdorff(a: list[Polygon], b: list[Polygon], densify: float,
                       cell: float = 2.0) -> np.ndarray:
    """Per pair ``(a[i], b[i])``: the discrete Hausdorff distance of their boundaries with
    each segment densified by fraction ``densify`` (0 < densify <= 1), equal to
    ``shapely.hausdorff_distance(shapely.boundary(a), shapely.boundary(b), densify)``.
    ``cell`` (coordinate units) sizes the search grid: any value gives the same result,
    one near the typical distance is fastest (2 for pixel outlines simplified by < 1 px)."""
    if not 0.0 < densify <= 1.0:
        raise ValueError(f"densify {densify}; must be in (0, 1]")
    if len(a) != len(b):
        raise ValueError(f"{len(a)} polygons against {len(b)}")
    out = np.zeros(len(a))
    if not a:
        return out
    n_sub = int(np.floor(1.0 / densify + 0.5))  # GEOS util::round
    sa, sb = _Side(a, n_sub), _Side(b, n_sub)
    np.maximum.at(out, sa.pt_pair, _nearest(sa, sb, len(a), cell))
    np.maximum.at(out, sb.pt_pair, _nearest(sb, sa, len(a), cell))
    return out
