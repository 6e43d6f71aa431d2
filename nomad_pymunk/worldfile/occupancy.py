"""Occupancy maps as simple polygons: the cells of an :class:`~.mapserver.OccupancyGrid`
(read by :mod:`.mapserver`) vectorised into exact, simplified, hole-free polygons.

Pure functions returning data; nothing is written. World frame: x right, y up, metres.

Vectorising (:func:`vectorise`): unknown cells count as occupied unless told otherwise; free
space not 4-connected to ``fill_from`` (or, without a start, to the largest free region) is
filled as occupied; then the occupied cells become polygons.

Method, and why. Each row's runs of occupied cells become rectangles (numpy ``diff``) and
``shapely.union_all`` (GEOS cascaded union) merges them: the result is the EXACT pixel
outline with its holes, valid by construction, in integer pixel coordinates, so the
Hausdorff figure is measured against the truth and not against an approximation. (Marching
squares, ``skimage.measure.find_contours``, cuts every pixel corner at 45 degrees, i.e.
deviates by up to 0.35 px before any simplification, and leaves the shell/hole nesting and
orientation to be rebuilt by hand; rasterio is not a dependency.) On the warehouse map the
union of 7450 runs takes about 0.15 s.

The whole MultiPolygon is then simplified in one call of ``shapely.simplify(...,
preserve_topology=True)`` (GEOS TopologyPreservingSimplifier): unlike per-polygon
simplification this keeps the components from crossing or overlapping each other and keeps
every hole. Two guards: (1) the Douglas-Peucker tolerance is capped at 0.75 px, because at
1 px a one-pixel-thick wall loses a corner and becomes a wedge (a 1 x L px rectangle's corner
lies L/sqrt(L^2 + 1) < 1 px from the diagonal); 0.75 px still removes the 0.71 px steps of a
45-degree staircase; (2) the simplifier never reduces a ring below a triangle, so a small blob
can end up further than the tolerance from its pixels; such a component keeps its exact pixel
outline when that overlaps no other component (it is counted in the report). Holes are
removed by cutting: a vertical line at a half-pixel x through the hole, clipped to the
segments that touch the hole, splits the polygon (``shapely.ops.split``), repeated until no
piece has a hole; a polygon with k holes gives about k + 1 pieces, which share the cut edges
exactly (no overlap, no gap). scipy.ndimage.label finds the reachable free region.

The report's ``hausdorff_m`` is ``shapely.hausdorff_distance`` (segments densified into
quarters; computed by :mod:`.hausdorff`, the same figure bit for bit, 7x faster) between
each simplified component's boundary and the same component's exact pixel boundary,
maximised over components: an upper bound of the figure for the whole geometry (which may
match a point to a neighbouring component). It is measured when the report is first read
(a world file's load never reads it). Which components keep their exact outline needs
only each component's distance against the tolerance: a cheap bound, the largest
distance from an exact vertex to the simplified edge that replaced it (``_outline_bound``),
settles most (warehouse: 84 of 97); only the rest are measured. Cutting holes does not move the
outline, so it holds for the returned pieces. Components dropped by ``min_area`` are not in
it; they are counted apart.

Known limits: occupied cells that touch only at a corner are separate polygons touching at
a point (valid and simple; a one-pixel diagonal line of n cells gives n squares); nothing can
pass between them. A 45-degree staircase is smoothed only when the tolerance is >= 0.71 px.
"""


from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import shapely
import shapely.affinity
from scipy import ndimage
from shapely.geometry import LineString, MultiLineString, MultiPolygon, Polygon
from shapely.geometry.polygon import orient
from shapely.ops import split

from ..pages import small_pages
from .hausdorff import boundary_hausdorff, point_segment_distance
from .mapserver import MapError, OccupancyGrid, read_map_yaml

Point = tuple[float, float]
Ring = tuple[Point, ...]

MAX_SIMPLIFY_PX = 0.75  # cap on the Douglas-Peucker tolerance, pixels (see module docstring)
_FOUR = ndimage.generate_binary_structure(2, 1)  # 4-connectivity: no passage through corners


@dataclass(frozen=True)
class ImportReport:
    """What :func:`vectorise` made, and how far it is from the pixels. Units m and m^2."""

    polygons: int
    vertices: int
    hausdorff_m: float  # max over components: simplified vs exact pixel outline
    tolerance_m: float  # asked for
    simplify_tolerance_m: float  # used: min(tolerance, 0.75 px)
    extent: tuple[float, float, float, float]  # min x, min y, max x, max y
    occupied_area_m2: float  # area of the returned polygons
    pixel_occupied_area_m2: float  # occupied cells (after unknown and fill) x cell area
    unknown_area_m2: float  # unknown cells x cell area
    unknown_occupied: bool
    unreachable_area_m2: float  # free cells filled as occupied
    fill: str  # "off", "start", or "largest" (largest free region, no start given)
    fill_from: Point | None  # the start used (for "largest": one cell centre in it)
    min_area_m2: float  # components below this were dropped
    dropped_polygons: int
    dropped_area_m2: float
    kept_exact: int  # components left at their pixel outline (see module docstring)
    holes_cut: int
    overlap_m2: float  # total pairwise overlap of the returned polygons (0 up to rounding)


class MapImport:
    """Simple polygons (world m, counter-clockwise, no closing vertex) and the report.

    The report is made when first read (its Hausdorff figure and overlap are measured
    then): a world file's load uses the polygons alone."""

    def __init__(self, polygons: tuple[Ring, ...],
                 report: ImportReport | Callable[[], ImportReport]) -> None:
        self.polygons = polygons
        self._report = report

    @property
    def report(self) -> ImportReport:
        """What :func:`vectorise` made, and how far it is from the pixels."""
        if not isinstance(self._report, ImportReport):
            self._report = self._report()
        return self._report


# --------------------------------------------------------------------------- vectorising


def _fill_unreachable(grid: OccupancyGrid, blocked: np.ndarray,
                      fill_from: Point | None) -> tuple[np.ndarray, Point | None]:
    """Free cells not 4-connected to ``fill_from`` (or to the largest free region): mask."""
    free = ~blocked
    labels, n = ndimage.label(free, structure=_FOUR)
    if fill_from is not None:
        cell = grid.cell_of(*fill_from)
        if cell is None:
            x0, y0, x1, y1 = grid.extent()
            raise MapError(grid.source, "fill_from", f"start {fill_from} m is outside the map "
                                                     f"(x {x0:.3f}..{x1:.3f}, y {y0:.3f}.."
                                                     f"{y1:.3f} m); give a free point inside")
        if blocked[cell]:
            _, (ri, ci) = ndimage.distance_transform_edt(blocked, return_indices=True)
            near = grid.cell_centre(int(ri[cell]), int(ci[cell]))
            raise MapError(grid.source, "fill_from",
                           f"start {fill_from} m is in occupied space (cell row {cell[0]}, "
                           f"column {cell[1]}); give a free point, e.g. the nearest free "
                           f"cell centre ({near[0]:.3f}, {near[1]:.3f})")
        keep = labels[cell]
        used = fill_from
    else:
        if n == 0:
            return np.zeros_like(blocked), None
        keep = int(np.argmax(np.bincount(labels.ravel())[1:])) + 1
        r, c = divmod(int(np.argmax(labels.ravel() == keep)), labels.shape[1])  # 1st cell
        used = grid.cell_centre(r, c)
    return free & (labels != keep), used


def _runs_union(blocked: np.ndarray) -> list[Polygon]:
    """Exact pixel outline of the True cells (pixel coordinates u = col, v = H - row)."""
    h, w = blocked.shape
    padded = np.zeros((h, w + 2), dtype=np.int8)
    padded[:, 1:-1] = blocked
    d = np.diff(padded, axis=1)
    rows, starts = np.nonzero(d == 1)
    _, ends = np.nonzero(d == -1)  # same row-major order, one end per start
    v0 = (h - 1 - rows).astype(np.float64)
    union = shapely.union_all(shapely.box(starts, v0, ends, v0 + 1.0))
    return [g for g in shapely.get_parts(union) if isinstance(g, Polygon) and g.area > 0]


def _simplify(exact: list[Polygon], tol_px: float
              ) -> tuple[list[Polygon], int, Callable[[], float]]:
    """Topology-preserving simplification of all components together (see module docstring).

    Returns the components (same order), how many were left exact, and a function giving
    the largest Hausdorff distance (px) of a component's boundary from its exact pixel
    boundary (discrete, with every segment densified into quarters; the report's figure,
    measured only when asked for).

    Which components keep their exact outline needs only whether that distance exceeds the
    tolerance: a component whose :func:`_outline_bound` is within it cannot (it is measured
    only when the bound is not, and the same components are kept as when every one is).
    """
    if tol_px <= 0 or not exact:
        return list(exact), 0, lambda: 0.0
    simp = list(shapely.get_parts(shapely.simplify(MultiPolygon(exact), tol_px,
                                                   preserve_topology=True)))
    if len(simp) != len(exact):  # the simplifier keeps components; never seen otherwise
        raise RuntimeError("topology-preserving simplification changed the component count")
    unsure = [i for i, (s, e) in enumerate(zip(simp, exact, strict=True))
              if not _outline_bound(s, e) <= tol_px]
    h = np.zeros(len(exact))  # = shapely.hausdorff_distance's, where measured
    h[unsure] = boundary_hausdorff([simp[i] for i in unsure], [exact[i] for i in unsure],
                                   densify=0.25)
    kept = np.zeros(len(exact), dtype=bool)
    for i in np.nonzero(h > tol_px + 1e-9)[0]:
        others = shapely.STRtree(simp[:i] + simp[i + 1:])
        hits = others.query(exact[i], predicate="intersects")
        if all(shapely.area(shapely.intersection(exact[i], others.geometries[hits])) <= 1e-12):
            simp[i] = exact[i]
            kept[i] = True
    rest = np.nonzero(~kept)[0]  # a kept component is its exact outline: distance 0

    def largest() -> float:
        got = boundary_hausdorff([simp[i] for i in rest], [exact[i] for i in rest],
                                 densify=0.25)
        return float(np.max(got, initial=0.0))

    return simp, int(kept.sum()), largest


def _outline_bound(simp: Polygon, exact: Polygon) -> float:
    """An upper bound (px) of the discrete Hausdorff distance (any densification) between
    the boundaries of a simplified component and its exact outline; inf unless every
    simplified ring is its exact ring's vertices kept in their cyclic order.

    Then each simplified edge ``s_j -> s_j+1`` replaces the exact chain between the same two
    vertices, and the bound is the largest distance from a vertex of a chain to the edge
    replacing it. It holds both ways. A point of the chain is within it of the edge (the
    distance to a segment is convex along each straight piece of the chain). A point q of
    the edge is within it of the chain: the chain runs from one end of the edge to the
    other, so some point p of it projects onto the edge's line at q, and |p - q| is p's
    distance to that line, no more than its distance to the edge."""
    if len(simp.interiors) != len(exact.interiors):
        return math.inf
    bound = 0.0
    for s_ring, e_ring in zip(_rings(simp), _rings(exact), strict=True):
        bound = max(bound, _ring_bound(s_ring, e_ring))
    return bound


def _rings(poly: Polygon) -> list[np.ndarray]:
    """Exterior then interiors as (k, 2) arrays without the closing vertex."""
    return [np.asarray(r.coords)[:-1, :2] for r in (poly.exterior, *poly.interiors)]


def _ring_bound(s: np.ndarray, e: np.ndarray) -> float:
    """:func:`_outline_bound` for one ring ``s`` simplified from ring ``e`` (open vertex
    arrays, pixel corners: whole numbers); inf unless ``s`` is a subsequence of a rotation
    of ``e`` (or a coordinate is not a whole number: then the caller measures)."""
    m = len(e)
    lo = e.min(axis=0)
    span = e.max(axis=0) - lo + 1.0
    if len(s) < 3 or not (np.all(e == np.floor(e)) and span[0] * span[1] < 2.0**52):
        return math.inf
    ek = ((e[:, 0] - lo[0]) * span[1] + (e[:, 1] - lo[1])).astype(np.int64)  # one per vertex
    sk = ((s[:, 0] - lo[0]) * span[1] + (s[:, 1] - lo[1]))
    order = np.argsort(ek)
    sorted_keys = ek[order]
    if np.any(np.diff(sorted_keys) == 0):  # a repeated vertex: no unique correspondence
        return math.inf
    at = np.clip(np.searchsorted(sorted_keys, sk), 0, m - 1)
    pos = order[at]
    if not np.array_equal(ek[pos], sk):  # a vertex that is not one of e's
        return math.inf
    chain = np.roll(e, -int(pos[0]), axis=0)  # e from the vertex s starts at
    pos = (pos - pos[0]) % m
    if np.any(np.diff(pos) <= 0):
        return math.inf
    ends = np.append(pos, m)  # edge j replaces chain vertices ends[j] .. ends[j + 1]
    j = np.searchsorted(ends, np.arange(m), side="right") - 1
    a, b = s[j], s[(j + 1) % len(s)]
    return float(point_segment_distance(chain, a, b).max())


def _cut_holes(poly: Polygon) -> list[Polygon]:
    """Split a polygon with holes into polygons without, by vertical cuts through each hole."""
    done: list[Polygon] = []
    todo = [poly]
    while todo:
        p = todo.pop()
        if not p.interiors:
            done.append(p)
            continue
        hole = Polygon(p.interiors[0])
        px = hole.representative_point().x
        xs = [math.floor(px) + 0.5, px, px + 0.125, px - 0.125]
        _, y0, _, y1 = p.bounds
        line: LineString | None = None
        for x in xs:
            cand = LineString([(x, y0 - 1.0), (x, y1 + 1.0)])
            if cand.intersection(hole).length > 0:
                line = cand
                break
        if line is None:  # cannot happen for a hole with area; keep the polygon honest
            raise RuntimeError("no vertical line crosses the hole")
        inside = [s for s in shapely.get_parts(line.intersection(p))
                  if isinstance(s, LineString) and s.distance(hole.exterior) < 1e-9]
        pieces = [g for g in split(p, MultiLineString(inside)).geoms if g.area > 0]
        if len(pieces) < 2 or any(len(g.interiors) >= len(p.interiors) for g in pieces):
            pieces = [g for g in split(p, line).geoms if g.area > 0]  # the full line
        todo.extend(pieces)
    return done


def _ring(poly: Polygon, matrix: tuple[float, ...]) -> Ring:
    p = orient(shapely.affinity.affine_transform(poly, matrix), 1.0)
    return tuple((float(x), float(y)) for x, y in p.exterior.coords[:-1])


def vectorise(grid: OccupancyGrid, tolerance: float = 0.03, unknown_occupied: bool = True,
              fill_unreachable: bool = True, fill_from: Point | None = None,
              min_area: float = 0.0) -> MapImport:
    """Occupied cells as simple polygons in world coordinates (m).

    ``tolerance`` (m): simplification tolerance (0 = exact pixel outlines).
    ``unknown_occupied``: unknown cells are obstacles (default) or free.
    ``fill_unreachable``: free space not 4-connected to ``fill_from`` (world point, m) is
    filled as occupied; without ``fill_from`` the largest free region is kept.
    ``min_area`` (m^2): components (before hole cutting) smaller than this are dropped and
    counted in the report; default 0 keeps every speck (a one-cell speck is a square).
    """
    with small_pages():  # fresh grids: no huge-page compaction (see ..pages)
        return _vectorise(grid, tolerance, unknown_occupied, fill_unreachable, fill_from,
                          min_area)


def _vectorise(grid: OccupancyGrid, tolerance: float, unknown_occupied: bool,
               fill_unreachable: bool, fill_from: Point | None, min_area: float) -> MapImport:
    """:func:`vectorise`, its arguments all given."""
    src = grid.source
    if not (tolerance >= 0 and math.isfinite(tolerance)):
        raise MapError(src, "tolerance", f"{tolerance} m; must be >= 0")
    if not (min_area >= 0 and math.isfinite(min_area)):
        raise MapError(src, "min_area", f"{min_area} m^2; must be >= 0")
    if fill_from is not None and not fill_unreachable:
        raise MapError(src, "fill_from", "given with fill_unreachable off; drop one of them")
    cell_area = grid.resolution ** 2
    blocked = grid.occupied | grid.unknown if unknown_occupied else grid.occupied.copy()
    fill, used = "off", None
    filled_area = 0.0
    if fill_unreachable:
        filled, used = _fill_unreachable(grid, blocked, fill_from)
        fill = "start" if fill_from is not None else "largest"
        filled_area = float(filled.sum()) * cell_area
        blocked = blocked | filled

    exact = _runs_union(blocked)
    tol_px = min(tolerance / grid.resolution, MAX_SIMPLIFY_PX)
    simp, kept, h_px = _simplify(exact, tol_px)

    min_px = min_area / cell_area
    dropped = [g for g in simp if g.area < min_px]
    simp = [g for g in simp if g.area >= min_px]
    holes = sum(len(g.interiors) for g in simp)
    pieces = [q for g in simp for q in _cut_holes(g)]

    matrix = grid.affine()
    rings = tuple(_ring(q, matrix) for q in pieces)
    world = [Polygon(r) for r in rings]
    for r, g in zip(rings, world, strict=True):
        if not (g.is_valid and g.exterior.is_simple and g.area > 0):
            raise RuntimeError(f"internal error: polygon not simple/valid: {r[:4]}...")
    pixel_area = float(blocked.sum()) * cell_area

    def report() -> ImportReport:
        return ImportReport(
            polygons=len(rings),
            vertices=sum(len(r) for r in rings),
            hausdorff_m=h_px() * grid.resolution,
            tolerance_m=tolerance,
            simplify_tolerance_m=tol_px * grid.resolution,
            extent=grid.extent(),
            occupied_area_m2=float(sum(g.area for g in world)),
            pixel_occupied_area_m2=pixel_area,
            unknown_area_m2=float(grid.unknown.sum()) * cell_area,
            unknown_occupied=unknown_occupied,
            unreachable_area_m2=filled_area,
            fill=fill,
            fill_from=used,
            min_area_m2=min_area,
            dropped_polygons=len(dropped),
            dropped_area_m2=float(sum(g.area for g in dropped)) * cell_area,
            kept_exact=kept,
            holes_cut=holes,
            overlap_m2=_overlap(world),
        )

    return MapImport(rings, report)


def _overlap(world: list[Polygon]) -> float:
    """Total pairwise overlap (m^2) of the returned polygons."""
    if not world:
        return 0.0
    tree = shapely.STRtree(world)
    a, b = tree.query(world, predicate="intersects")
    pairs = a < b
    if not pairs.any():
        return 0.0
    return float(shapely.area(shapely.intersection(
        np.array(world)[a[pairs]], np.array(world)[b[pairs]])).sum())


def import_map(path: str | Path, tolerance: float = 0.03, unknown_occupied: bool = True,
               fill_unreachable: bool = True, fill_from: Point | None = None,
               min_area: float = 0.0) -> MapImport:
    """:func:`read_map_yaml` then :func:`vectorise` (same parameters)."""
    return vectorise(read_map_yaml(path), tolerance=tolerance,
                     unknown_occupied=unknown_occupied, fill_unreachable=fill_unreachable,
                     fill_from=fill_from, min_area=min_area)
